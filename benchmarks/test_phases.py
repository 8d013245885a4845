"""Per-phase breakdown of the step: the public building blocks that ``Controller.step`` calls.

Phases: kinematics (``Robot.kinematics``), distances + closest pair (``geometry.closest_pair``,
per N), inversion (``inverse.damped_pinv`` of the end-effector Jacobian, and of the mode's
perturbation matrix: J_0p for mode I, [J_0p; J_ω,xy] for II, [J_0p; J_ω] for III) and the point
Jacobian (``robot.point_jacobian``). "The rest" of the step (CLIK error, shaping, saturation, the
result object) is the step's median minus these, computed by ``summarize.py``.

These call the same public functions as the step, on the same scene, but each alone: their sum is
an estimate (medians do not add exactly), good to see where the time goes.
"""

import numpy as np
import pytest

from cobot_avoidance import closest_pair, damped_pinv, point_jacobian
from bench_scene import MODES, N_OBSTACLES


@pytest.fixture(scope="module")
def seg(robot):
    sa, sb = robot.segment_endpoints
    return sa, sb, robot.segment_joints > 0, robot.segment_joints


def test_phase_kinematics(bench, robot, q0):
    bench.benchmark.group = "phases"
    bench.measure(lambda: robot.kinematics(q0), kind="phase", case="phase kinematics")


@pytest.mark.parametrize("n", N_OBSTACLES)
def test_phase_closest_pair(bench, robot, q0, scenes, seg, n):
    sa, sb, movable, _ = seg
    pts = robot.kinematics(q0).points
    obstacles = scenes[n]
    bench.benchmark.group = "phases"
    bench.measure(lambda: closest_pair(pts, sa, sb, movable, obstacles),
                  kind="phase", case=f"phase closest_pair N={n}", n_obstacles=n)


def test_phase_damped_pinv_ee(bench, robot, q0, params):
    J = robot.kinematics(q0).ee_jacobian
    bench.benchmark.group = "phases"
    bench.measure(lambda: damped_pinv(J, params.eps, params.lambda_max),
                  kind="phase", case="phase damped_pinv ee")


def _pair(robot, q0, scenes, seg):
    sa, sb, movable, joints = seg
    kin = robot.kinematics(q0)
    pair = closest_pair(kin.points, sa, sb, movable, scenes[1])
    return kin, int(joints[pair.segment]), pair.point


def test_phase_point_jacobian(bench, robot, q0, scenes, seg):
    kin, joint, point = _pair(robot, q0, scenes, seg)
    bench.benchmark.group = "phases"
    bench.measure(lambda: point_jacobian(kin, joint, point), kind="phase", case="phase point_jacobian")


@pytest.mark.parametrize("mode", MODES)
def test_phase_damped_pinv_perturbation(bench, robot, q0, scenes, seg, params, mode):
    kin, joint, point = _pair(robot, q0, scenes, seg)
    J0p = point_jacobian(kin, joint, point)
    J = kin.ee_jacobian
    A = {"I": J0p, "II": np.vstack([J0p, J[3:5]]), "III": np.vstack([J0p, J[3:6]])}[mode]
    bench.benchmark.group = "phases"
    bench.measure(lambda: damped_pinv(A, params.eps, params.lambda_max),
                  kind="phase", case=f"phase damped_pinv perturbation mode={mode}", mode=mode)
