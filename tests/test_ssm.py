"""Speed and separation monitoring in the step (issue 9): S_p per pair, the speed scale, the
``ssm-stop`` and ``safe+ssm`` presets, time-scaling of the reference, and the PFL record of contacts.

Oracles: ISO/TS 15066 eq. (1) worked by hand; the safety package's scalar functions
(:func:`cobot_avoidance.safety.protective_separation_for_motion`, written separately) with a
bisection on the scale; a pseudo-inverse computed here with numpy for the task's motion; finite
differences of the robot's surface point for the speed at a contact; ISO/TS 15066 Annex A's
permissible speed.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target
from cobot_avoidance import separation
from cobot_avoidance.metrics import compute_metrics
from cobot_avoidance.safety import Margins, StopModel, permissible_speed, protective_separation_for_motion
from cobot_avoidance.scenarios import CapsuleSpec, ObstacleSpec, Scenario, load_scenario
from cobot_avoidance.simulate import simulate
from cobot_avoidance.tasks import ScaledReference, Task

Q0 = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])


# -- eq. (1) per pair ------------------------------------------------------------------------------


def test_protective_separation_by_hand():
    # v_h = 1.6, T_r = 0.05, τ = 0.02, α = 10 rad/s², q̇ = 1 rad/s, n̂ᵀJ = 0.5 m/rad, M = 0.02:
    # w = B = 0.5 m/s, D = 0.1 s; S_p = 1.6(0.05 + 0.02 + 0.1) + 0.5·0.05 + 0.5·0.02 + 0.5·0.1/2 + 0.02
    #     = 0.272 + 0.025 + 0.010 + 0.025 + 0.020 = 0.352 m
    stop = separation.StopData(np.array([10.0]), 0.02)
    args = (np.array([1.6]), np.array([[0.5]]), np.array([1.0]), stop, 0.05, 0.02)
    assert separation.protective_separation(1.0, *args)[0] == pytest.approx(0.352)
    # at standstill only the person's motion during T_r + τ and the margin: 1.6·0.07 + 0.02 = 0.132
    assert separation.protective_separation(0.0, *args)[0] == pytest.approx(0.132)
    scale = lambda d: separation.speed_scales(np.array([d]), *args)[0]  # noqa: E731
    assert scale(0.352) == pytest.approx(1.0) and scale(1.0) == 1.0
    assert scale(0.131) == 0.0
    # between: S_p(s) = 0.132 + s(0.16 + 0.025 + 0.010) + s²·0.025 = d  ->  s for d = 0.2
    s = scale(0.2)
    assert 0.132 + 0.195 * s + 0.025 * s * s == pytest.approx(0.2)


def test_human_speeds_follow_iso_13855_for_people_and_the_measurement_for_objects():
    v = separation.human_speeds(np.array([0.5, 0.5, 2.5, -0.3, 0.7]), np.array([0.4, 0.6, 0.6, 0.3, 0.3]),
                                np.array([True, True, True, False, False]))
    assert v.tolist() == [2.0, 1.6, 2.5, 0.0, 0.7]


@pytest.mark.parametrize("seed", range(12))
def test_speed_scale_is_the_largest_scale_that_keeps_s_p_by_the_safety_packages_formula(seed):
    rng = np.random.default_rng(seed)
    n = 6
    alpha = rng.uniform(5.0, 40.0, n)
    tau, t_r, margin = rng.uniform(0, 0.03), rng.uniform(0.001, 0.06), rng.uniform(0, 0.05)
    J = rng.normal(size=(3, n)) * 0.4
    normal = rng.normal(size=3)
    normal /= np.linalg.norm(normal)
    qd = rng.normal(size=n)
    d = rng.uniform(0.05, 0.8)
    measured = rng.uniform(0.0, 2.5)
    stop = StopModel(tuple(alpha), tau)
    v_h_distance = separation.human_speeds(np.array([measured]), np.array([d]), np.array([True]))[0]

    def s_p(s):  # the safety package's ISO rule for v_h: max(measured, 2.0 within 0.5 m, else 1.6)
        return protective_separation_for_motion(v_h_distance, t_r, stop, J, s * qd, normal, Margins(margin))

    got = separation.speed_scales(np.array([d]), np.array([v_h_distance]), (normal @ J)[None, :], qd,
                                  separation.StopData(alpha, tau), t_r, margin)[0]
    if s_p(0.0) > d:
        assert got == 0.0
    elif s_p(1.0) <= d:
        assert got == 1.0
    else:  # bisection on the scalar formula
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if s_p(mid) <= d else (lo, mid)
        assert got == pytest.approx(lo, abs=1e-9)


# -- the step --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ur5():
    return Robot.load("ur5")


@pytest.fixture(params=["kernel", "numpy"])
def backend(request) -> str:
    """Both backends of the step, each checked against the oracles (the kernel since issue 9's port)."""
    if request.param == "kernel":
        request.getfixturevalue("kernel_built")
    return request.param


def _person_hand(centre, velocity=(0.0, 0.0, 0.0), radius=0.0475):
    c = np.asarray(centre, float)[None, :]
    v = np.asarray(velocity, float)[None, :]
    return Obstacles(c, v, np.array([radius]), None, None, None, None, ("human:hand_finger",))


def test_a_still_person_near_the_moving_arm_slows_then_stops_it_and_a_still_object_does_not(ur5, backend):
    params = Params.preset("safe+ssm", qdd_max=None, qddd_max=None)
    pose = ur5.ee_pose(Q0)
    target = Target(pose.translation, pose.rotation, np.array([0.0, -0.2, 0.0]))
    statuses, scales = [], []
    for gap in (1.0, 0.35, 0.25, 0.12):
        ctrl = Controller(ur5, params, backend=backend)
        res = ctrl.step(Q0, target, _person_hand(pose.translation + [gap, 0.0, 0.0]))
        statuses.append(res.status)
        scales.append(res.speed_scale)
    assert statuses[0] == "ok" and scales[0] == 1.0
    assert scales == sorted(scales, reverse=True) and scales[-1] == 0.0 and statuses[-1] == "standstill"
    assert any(st == "slowing" for st in statuses)
    # the same sphere as a still object: not monitored (the avoidance law keeps off it)
    ctrl = Controller(ur5, params, backend=backend)
    still = Obstacles.from_arrays((pose.translation + [0.12, 0.0, 0.0])[None, :], np.zeros((1, 3)), np.array([0.0475]))
    assert ctrl.step(Q0, target, still).speed_scale == 1.0


def test_a_fast_object_beyond_the_range_does_not_hide_a_near_person(ur5, backend):
    """A review found the monitor choosing each segment's obstacle of least margin before its 2 m range
    check: an object just beyond 2 m coming at 40 m/s (margin d − v·h ≈ 2.1 − 40 × 0.089 s, far below the
    person's ≈ 0.03 − 2 × 0.089) was chosen, then dropped as out of range, and the person 0.12 m from the tool
    (standstill when alone, the test above) went unmonitored. Oracle: the person alone."""
    params = Params.preset("safe+ssm", qdd_max=None, qddd_max=None)
    pose = ur5.ee_pose(Q0)
    target = Target(pose.translation, pose.rotation, np.array([0.0, -0.2, 0.0]))
    person = pose.translation + [0.12, 0.0, 0.0]
    alone = Controller(ur5, params, backend=backend).step(Q0, target, _person_hand(person))
    far = pose.translation + [0.0, 0.0, 2.3]  # beyond 2 m of every segment of the arm at Q0
    both = Obstacles(np.array([far, person]), np.array([[0.0, 0.0, -40.0], [0.0, 0.0, 0.0]]),
                     np.array([0.05, 0.0475]), None, None, None, None, ("sphere", "human:hand_finger"))
    pts = ur5.kinematics(Q0).points
    assert np.linalg.norm(pts - far, axis=1).min() > 2.05
    res = Controller(ur5, params, backend=backend).step(Q0, target, both)
    assert alone.status == "standstill" and alone.speed_scale == 0.0
    assert res.status == "standstill" and res.speed_scale == 0.0


def test_the_scale_keeps_s_p_for_the_tasks_motion_computed_here(ur5, backend):
    """Oracle: q̇_task = J⁺ v from numpy's pseudo-inverse at a regular pose, and the safety package's
    S_p for the pair 'hand sphere – last segment' with the step's own reaction time."""
    params = Params.preset("ssm-stop", qdd_max=None, qddd_max=None, ssm="scale")
    pose = ur5.ee_pose(Q0)
    v = np.array([0.0, -0.25, 0.0])
    target = Target(pose.translation, pose.rotation, v)
    hand = pose.translation + np.array([0.0, -0.30, 0.0])  # ahead of the motion
    ctrl = Controller(ur5, params, backend=backend)
    res = ctrl.step(Q0, target, _person_hand(hand))
    assert 0.0 < res.speed_scale < 1.0
    J = pin.computeFrameJacobian(ur5.model, ur5.model.createData(), Q0, ur5.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
    qd_task = np.linalg.pinv(J) @ np.concatenate([v, np.zeros(3)])
    np.testing.assert_allclose(res.qd, res.speed_scale * qd_task, atol=1e-9)  # CLIK alone, scaled
    # the limiting pair's S_p at the returned scale equals its separation (the scale is the largest)
    assert res.pair.segment >= 0
    alphas = separation.StopData.for_robot(np.full(6, np.inf), 0.0).deceleration  # no limits: the CB3 data
    stop = StopModel(tuple(alphas), params.ssm_stop_latency)
    kin = ur5.kinematics(Q0)
    from cobot_avoidance.link_radii import link_radii
    from cobot_avoidance.robot import point_jacobian

    radii = link_radii(ur5)
    a_idx, b_idx = ur5.segment_endpoints
    best = None
    for s_ in range(len(ur5.segments)):
        a, b = kin.points[a_idx[s_]], kin.points[b_idx[s_]]
        x = np.clip((hand - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
        p = a + x * (b - a)
        d = np.linalg.norm(hand - p) - 0.0475 - radii[s_]
        n = (hand - p) / np.linalg.norm(hand - p)
        Jp = point_jacobian(kin, int(ur5.segment_joints[s_]), p)
        v_h = 2.0 if d < 0.5 else 1.6
        sp = protective_separation_for_motion(v_h, params.dt, stop, Jp, res.speed_scale * qd_task, n,
                                              Margins(params.ssm_margin))
        best = d - sp if best is None else min(best, d - sp)
    assert best == pytest.approx(0.0, abs=1e-6)


def test_scaled_reference_advances_by_scale_times_dt_and_reports_progress():
    task = Task("linear", np.zeros(3), np.eye(3), np.array([0.0, -0.6, 0.0]), 5.0)
    ref = ScaledReference(task)
    for s in (1.0, 0.5, 0.0, 2.0, -1.0):
        ref.advance(s, 0.1)
    assert ref.time == pytest.approx(0.1 + 0.05 + 0.0 + 0.1 + 0.0)
    assert ref.progress == pytest.approx(0.25 / 5.0)
    np.testing.assert_allclose(ref.target().position, task.target(0.25).position)


# -- runs ------------------------------------------------------------------------------------------


def _scenario(obstacles, duration=2.0, displacement=(0.0, -0.3, 0.0), preset="safe+ssm", **over):
    return Scenario("ssm", "ur5", duration, 1e-3, Q0, "linear", np.array(displacement), tuple(obstacles),
                    Params.preset(preset, **over))


def test_the_reference_waits_while_the_task_is_held_and_resumes_when_separation_returns(ur5):
    """A ball thrown at 1 m/s at the wrist's path, stopping 0.10 m short of its aim at t = 0.5 s (a still
    object is not monitored): the task slows while the ball comes, then runs on to the end."""
    aim = ur5.ee_pose(Q0).translation + np.array([0.0, -0.06, 0.0])
    ball = ObstacleSpec(aim + [0.6, 0.0, 0.0], np.array([-1.0, 0.0, 0.0]), 0.05, until=0.5)
    sc = _scenario([ball], duration=3.0)
    traj = simulate(sc)
    ref, s = traj.reference_time, traj.speed_scale
    np.testing.assert_allclose(np.diff(ref), s[:-1] * sc.dt, atol=1e-12)  # advanced by s·dt exactly
    assert s[traj.t < 0.5].min() < 0.5  # slowed hard while the ball came
    assert np.all(s[traj.t > 0.55] == 1.0)  # a still ball: the task runs at full speed again
    m = compute_metrics(traj)
    assert m.slowed_s + m.standstill_s > 0.0 and not m.collided
    assert m.task_progress == pytest.approx(1.0, abs=0.01) and m.final_position_error_mm < 5.0
    assert ref[-1] < traj.t[-1]  # the reference lost the time it waited


def test_a_contact_records_the_robots_speed_and_the_pfl_verdict_against_finite_differences(ur5):
    """The arm's own task drives it into a still hand (no avoidance, no monitoring): the contact's
    robot speed is checked against the finite difference of the touched surface point, and the
    verdict against ISO/TS 15066 Annex A's permissible speed for the hand."""
    pose = ur5.ee_pose(Q0)
    hand = CapsuleSpec(pose.translation + [0.0, -0.25, -0.02], pose.translation + [0.0, -0.25, -0.02], 0.0475,
                       np.zeros(3), np.zeros(3), kind="human:hand_finger")
    sc = _scenario([hand], duration=1.0, displacement=(0.0, -0.4, 0.0), preset="paper")
    traj = simulate(sc, avoidance=False)
    assert traj.contacts, "the task must drive the arm into the hand"
    c = traj.contacts[0]
    k = int(round(c.t_s / sc.dt))
    assert traj.mesh_distance[k] <= 0.0 and (k == 0 or traj.mesh_distance[k - 1] > 0.0)
    assert c.body_region == "hand_finger" and c.obstacle_kind == "human:hand_finger"
    # finite difference of the recorded surface point, carried by its joint over one step
    data = ur5.model.createData()
    j = int(traj.mesh_joint[k])
    pin.forwardKinematics(ur5.model, data, traj.q[k])
    local = data.oMi[j].actInv(traj.mesh_point[k])
    pin.forwardKinematics(ur5.model, data, traj.q[k] + traj.qd[k] * sc.dt)
    v_fd = (data.oMi[j].act(local) - traj.mesh_point[k]) / sc.dt
    assert c.robot_speed_towards_mps == pytest.approx(float(traj.mesh_normal[k] @ v_fd), abs=2e-3)
    assert c.robot_speed_towards_mps > 0.05  # the arm drove into the hand
    assert c.relative_speed_mps == pytest.approx(c.robot_speed_towards_mps)  # the hand is still
    assert c.permissible_speed_mps == pytest.approx(permissible_speed("hand_finger"))
    assert c.pfl_violation == (c.robot_speed_towards_mps > c.permissible_speed_mps)
    m = compute_metrics(traj)
    assert m.contacts[0]["body_region"] == "hand_finger" and m.pfl_violation == c.pfl_violation


def test_an_object_contact_has_no_region_and_never_violates_pfl():
    pose = Robot.load("ur5").ee_pose(Q0)
    ball = ObstacleSpec(pose.translation + [0.0, -0.25, -0.02], np.zeros(3), 0.05)
    traj = simulate(_scenario([ball], duration=1.0, displacement=(0.0, -0.4, 0.0), preset="paper"), avoidance=False)
    assert traj.contacts and all(c.body_region is None and c.permissible_speed_mps is None
                                 and not c.pfl_violation for c in traj.contacts)


def test_ssm_stop_stands_still_before_the_reaching_person_touches_it():
    """human-reach under the SaRA-like baseline: the arm never steers, so the reaching forearm does
    meet it, but the arm is at standstill then: PFL holds (robot speed ~0 at the contact)."""
    from cobot_avoidance.response import RobotResponse

    traj = simulate(load_scenario("human-reach", preset="ssm-stop"), robot_model=RobotResponse())
    assert traj.contacts
    for c in traj.contacts:
        k = int(round(c.t_s / traj.dt))
        assert traj.speed_scale[k] == 0.0
        assert abs(c.robot_speed_towards_mps) < 0.01 and not c.pfl_violation
    m = compute_metrics(traj)
    assert m.standstill_s > 1.0 and m.task_progress < 1.0
