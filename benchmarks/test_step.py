"""The controller step, per mode (I, II, III) and obstacle count N (1 … 10 000).

Fixed seeded scene (``bench_scene.make_scene``): q₀ of PARAMETERS.md, a hold target at the tool0
pose, N spheres of radius 0.05 m around the arm, ``max(1, N // 100)`` of them inside the influence
radius so that the avoidance term is computed. One ``Controller.step`` call per round.
"""

import pytest

from cobot_avoidance import Controller
from bench_scene import MODES, N_OBSTACLES


@pytest.mark.parametrize("n", N_OBSTACLES)
@pytest.mark.parametrize("mode", MODES)
def test_step(bench, robot, params, q0, target, scenes, mode, n):
    obstacles = scenes[n]
    ctrl = Controller(robot, params, mode, True)
    first = ctrl.step(q0, target, obstacles)
    # The scene is built so that the perturbation is part of the timed work.
    assert first.activation > 0.0, "scene must put an obstacle inside the influence radius"
    bench.benchmark.group = f"step N={n}"
    bench.measure(lambda: ctrl.step(q0, target, obstacles),
                  kind="step", case=f"step mode {mode} N={n}", mode=mode, n_obstacles=n,
                  active=True, activation=float(first.activation), active_segment=int(first.active_segment),
                  clearance_m=float(first.clearance), saturated=bool(first.saturated),
                  scene_checksum=float(obstacles.positions.sum()))
