"""Redundancy (issue 11): a 7-DOF arm avoids in its end-effector task's null space first."""

from __future__ import annotations

import numpy as np
import pytest

from cobot_avoidance import laws
from cobot_avoidance.inverse import damped_pinv
from cobot_avoidance.metrics import compute_metrics
from cobot_avoidance.robot import Robot, point_jacobian
from cobot_avoidance.scenarios import load_scenario
from cobot_avoidance.simulate import simulate


def _elbow_rows(name: str, point: str):
    robot = Robot.load(name)
    kin = robot.kinematics(np.array(robot.q0))
    k = robot.point_names.index(point)
    joint = next(s.joint for s in robot.segments if s.distal == k or s.proximal == k)
    return kin.ee_jacobian, point_jacobian(kin, joint, kin.points[k])


def test_a_push_the_self_motion_can_give_leaves_the_end_effector_still():
    J, J0p = _elbow_rows("panda", "D")
    push = np.array([0.0, 0.2, 0.0])  # across the arm's plane: the elbow's self-motion direction
    qd = laws.null_space_first(J0p, push, J, 0.05, 0.05)
    assert np.linalg.norm(J @ qd) < 1e-9 * max(1.0, np.linalg.norm(qd))  # the end-effector does not move
    assert J0p @ qd == pytest.approx(push, abs=0.02)  # the elbow gets the push (damped only slightly)
    # the paper's A* alone would move the end-effector
    assert np.linalg.norm(J @ damped_pinv(J0p, 0.05, 0.05).matrix @ push) > 1e-3


def test_what_the_null_space_cannot_give_still_comes_from_the_paper_term():
    J, J0p = _elbow_rows("panda", "D")
    push = np.array([0.0, 0.0, 0.2])  # along the arm's plane: not a self-motion
    N = laws.null_projector(J, 7)
    assert np.abs((J0p @ N)[2]).max() < 1e-9  # the self-motion cannot move the elbow vertically
    qd = laws.null_space_first(J0p, push, J, 0.05, 0.05)
    np.testing.assert_allclose(qd, damped_pinv(J0p, 0.05, 0.05).matrix @ push, atol=1e-12)  # the paper's term
    assert (J0p @ qd)[2] > 0.0 and np.linalg.norm(J @ qd) > 1e-3  # here the end-effector must give way


def test_a_six_joint_arm_keeps_the_paper_perturbation_exactly():
    J, J0p = _elbow_rows("ur5", "C1")
    law = laws.PaperLaw()
    contact = laws.Contact(3, 0, 0.06, np.zeros(3), np.zeros(3), J0p, np.array([0.0, 1.0, 0.0]), np.zeros(3), 0.0,
                           0.09, 0.5)
    inp = laws.LawInput("I", J, np.zeros(6), np.zeros(6), contact, lambda d: [], lambda d: [], 0.0, 4.0, 0.05, 0.15,
                        0.05, 0.05)
    out = law.command(inp)
    expected = damped_pinv(J0p, 0.05, 0.05).matrix @ (0.5 * 4.0 * np.array([0.0, 1.0, 0.0]))
    np.testing.assert_array_equal(out.repulsion, expected)


def test_panda_elbow_holds_its_end_effector_within_1_mm_without_contact():
    """The specification of issue 11: a sphere approaching the Panda's elbow at 0.25 m/s; the
    end-effector deviates by at most 1 mm and the collision meshes are never touched."""
    sc = load_scenario("panda-elbow")
    traj = simulate(sc)
    m = compute_metrics(traj)
    assert not m.collided and m.min_mesh_distance_m > 0.0
    assert not m.self_collided and not m.floor_collided
    assert m.max_position_deviation_mm <= 1.0
    # the elbow did move away: the obstacle stops where the unmoved elbow's capsule would hold it
    robot = Robot.load("panda")
    D = robot.point_names.index("D")
    moved = np.linalg.norm(robot.kinematics(traj.final_q).points[D] - robot.kinematics(np.array(sc.q0)).points[D])
    assert moved > 0.03


@pytest.mark.parametrize("backend", ["kernel", "numpy"])
def test_the_pandas_safe_command_is_continuous_where_a_pair_engages(backend):
    """The Panda (7 joints, the task's λ² = 0 away from singularities) with the safe law and no limits
    stage: a still sphere moved across the border of the forearm's region (d = r_inf, where a_v leaves 0)
    in 10 µm steps. Inside, the law's solve damps with at least layout.REDUNDANT_DAMPING (its minimiser
    is unique only then); outside, the same damping must apply, or the command jumps at the border by the
    damping's bias. Oracle outside: the damped least squares Jᵀ(J Jᵀ + λ² I)⁻¹ k_e e, by the normal
    equations here."""
    from cobot_avoidance import Controller, Obstacles, Params, Target
    from cobot_avoidance.layout import REDUNDANT_DAMPING

    robot = Robot.load("panda")
    # (the yielding task off: its own factor, 3 a_v, moves the command by ~6e-7 per 10 µm here, continuous
    # too, and would hide the damping's jump this test is about)
    params = Params.preset("safe", qdd_max=None, qddd_max=None, floor_height=None, self_clearance=False,
                           task_yield=False)
    q = np.array(robot.q0, dtype=float)
    kin = robot.kinematics(q)
    pose = robot.ee_pose(q)
    target = Target(pose.translation + np.array([0.0, 0.01, 0.0]), pose.rotation, np.zeros(3), np.zeros(3))
    ctrl = Controller(robot, params, "I", backend=backend)
    link_r = ctrl._link_r
    seg = [s.name for s in robot.segments].index("E0-E")  # the forearm: no other segment nearer on this side
    a, b = kin.points[robot.segments[seg].proximal], kin.points[robot.segments[seg].distal]
    side = np.cross(b - a, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    radius = 0.03
    commands, engaged = [], []
    for d in params.r_inf + np.arange(-5, 6) * 1e-5:  # a_v > 0 for d < r_inf
        centre = 0.5 * (a + b) + side * (radius + link_r[seg] + d)
        ctrl.reset()
        commands.append(ctrl.step(q, target, Obstacles.from_arrays([centre], radii=[radius])).qd.copy())
        engaged.append(ctrl.last_engaged is not None)
    commands = np.array(commands)
    assert engaged[0] and not engaged[-1]  # the border is crossed
    steps = np.abs(np.diff(commands, axis=0)).max(axis=1)
    assert steps.max() < 1e-7  # 10 µm of sphere moves the command by far less than the damping's jump
    J = kin.ee_jacobian
    e = np.concatenate([target.position - pose.translation, np.zeros(3)])
    expected = J.T @ np.linalg.solve(J @ J.T + REDUNDANT_DAMPING * np.eye(6), params.k_e * e)
    np.testing.assert_allclose(commands[-1], expected, atol=1e-9)  # outside the region
    assert np.abs(expected - np.linalg.pinv(J) @ (params.k_e * e)).max() > 1e-6  # the jump it would have been
