"""The step with speed and separation monitoring compiled (issue 9): the `safe+ssm` and `ssm-stop` presets.

``Controller(robot, Params.preset(P), M)`` in the kernel, P = ``safe+ssm`` (the smooth law, r = S_p, the
task time-scaled) or ``ssm-stop`` (CLIK, a category-2 stop while S_p is violated), on N = 1 and N = 1 000
spheres of ``bench_scene.make_scene`` labelled as a person's hands (``human:hand_finger``: every sphere is
monitored, at ISO 13855's speeds at least). The monitor checks every (segment, obstacle) pair of a step.

Beside each case, the same preset without monitoring (``ssm = "off"``, ``radius_model = "ramp"``) is
timed on the same scene and mode just before and after (``off_median_us``, ``ratio_to_off``): what the
monitor costs. ``test_ssm_step_numpy`` times the numpy reference (what the kernel replaces; before
issue 9's port the presets ran only there).
"""

from __future__ import annotations

import numpy as np
import pytest

from bench_scene import MODES, SEED, make_scene, per_call
from cobot_avoidance import Controller, Obstacles, Params

PRESETS = ("safe+ssm", "ssm-stop")
SSM_N = (1, 1000)


def people(spheres: Obstacles) -> Obstacles:
    """The spheres as a person's hands (monitored at ISO 13855's speeds, 2.0 m/s within 0.5 m)."""
    return Obstacles(spheres.positions, spheres.velocities, spheres.radii,
                     kinds=("human:hand_finger",) * spheres.n_capsules)


@pytest.fixture(scope="session")
def people_scenes(robot, q0, params) -> dict[int, Obstacles]:
    return {n: people(make_scene(robot, q0, n, params, SEED + 11 * n)) for n in SSM_N}


def _off(preset: str) -> Params:
    return Params.preset(preset, ssm="off", radius_model="ramp")


@pytest.mark.parametrize("n", SSM_N)
@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("mode", MODES)
def test_ssm_step(bench, robot, q0, target, people_scenes, mode, preset, n):
    obstacles = people_scenes[n]
    ctrl = Controller(robot, Params.preset(preset), mode)
    off = Controller(robot, _off(preset), mode)
    assert ctrl.backend == "kernel" and off.backend == "kernel"
    first = ctrl.step(q0, target, obstacles)
    assert np.isfinite(first.separation_gap), "the scene must be within the monitor's range"
    run = (lambda: ctrl.step(q0, target, obstacles))  # noqa: E731
    run_off = (lambda: off.step(q0, target, obstacles))  # noqa: E731
    for _ in range(bench.config.getoption("--bench-warmup")):
        run_off()
    rounds = max(bench.rounds_for(run), 20)
    before = per_call(run_off, rounds)
    bench.benchmark.group = f"ssm step N={n}"
    row = bench.measure(run, kind="ssm-step", case=f"{preset} step mode {mode} N={n}", mode=mode, preset=preset,
                        n_obstacles=n, backend=ctrl.backend, speed_scale=first.speed_scale,
                        separation_gap=first.separation_gap, scene_checksum=float(obstacles.positions.sum()))
    after = per_call(run_off, rounds)
    if "median_us" in row:
        off_us = float(np.median(before + after)) * 1e6
        drift = abs(np.median(before) - np.median(after)) / np.median(before + after)
        row.update(off_median_us=off_us, ratio_to_off=row["median_us"] / off_us, off_drift=float(drift))
        bench.benchmark.extra_info.update(row)


@pytest.mark.parametrize("preset", PRESETS)
def test_ssm_step_numpy(bench, robot, q0, target, people_scenes, preset):
    """The numpy reference of the same step (N = 1, mode I): what the kernel replaces."""
    obstacles = people_scenes[1]
    ctrl = Controller(robot, Params.preset(preset), "I", backend="numpy")
    bench.benchmark.group = "ssm step N=1"
    bench.measure(lambda: ctrl.step(q0, target, obstacles), kind="ssm-step-alt",
                  case=f"{preset} step[numpy] mode I N=1", mode="I", preset=preset, n_obstacles=1, backend="numpy")
