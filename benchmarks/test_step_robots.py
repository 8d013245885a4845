"""The controller step on every built-in robot (issue 11: N = 1 median <= 10 µs for each).

One sphere (radius 0.05 m, at rest) placed 0.06 m beside the middle of the robot's forearm-side
segment at its default q₀, so the avoidance term is part of the timed work; a hold target at the
tool pose; the paper preset (``Params()``) and the ``safe`` preset, as users build them
(``Controller(robot, params, "I")``, backend "auto"; the safe preset with its floor and self-clearance
pairs, compiled; the Panda's paper step with its null-space-first perturbation, compiled too). The row
records which backend ran: a robot or preset the compiled kernel refused would run on numpy, and its
figure would say so.
"""

from __future__ import annotations

import numpy as np
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target
from cobot_avoidance.robots import builtin_names

PRESETS = {"paper": Params(), "safe": Params.preset("safe")}


def one_sphere_scene(robot: Robot) -> tuple[np.ndarray, Target, Obstacles]:
    q0 = np.asarray(robot.q0, dtype=float)
    kin = robot.kinematics(q0)
    seg = robot.segments[len(robot.segments) // 2 + 1]
    a, b = kin.points[seg.proximal], kin.points[seg.distal]
    mid = 0.5 * (a + b)
    axis = (b - a) / max(np.linalg.norm(b - a), 1e-9)
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([1.0, 0.0, 0.0])
    pose = robot.ee_pose(q0)
    target = Target(pose.translation, pose.rotation, np.zeros(3), np.zeros(3))
    return q0, target, Obstacles.from_arrays(mid + 0.06 * side, None, 0.05)


@pytest.mark.parametrize("preset", sorted(PRESETS))
@pytest.mark.parametrize("name", builtin_names())
def test_step_on_robot(bench, name, preset):
    robot = Robot.load(name)
    q0, target, obstacles = one_sphere_scene(robot)
    ctrl = Controller(robot, PRESETS[preset], "I")
    first = ctrl.step(q0, target, obstacles)
    assert np.all(np.isfinite(first.qd))
    bench.benchmark.group = f"step per robot, {preset}"
    bench.measure(lambda: ctrl.step(q0, target, obstacles), kind="step-robot",
                  case=f"step {preset} {name} N=1", robot=name, preset=preset, nv=robot.nv, n_obstacles=1,
                  backend=ctrl.backend, activation=float(first.activation))
