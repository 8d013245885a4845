"""Controller.step at its boundary: bad inputs, the repulsion's dead zone, overruns (issue 14).

Distances are recomputed here from the control points (closed form written in this file), never
read from the controller's own report.
"""

from __future__ import annotations

import numpy as np
import pytest

from cobot_avoidance import Controller, InputError, Obstacles, Params, Robot, Target

ROBOT = Robot.load("ur5")
Q0 = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
# q₀ with the upper arm tilted 1° forward: z × (upper-arm axis) is then the shoulder-lift axis
Q_TILT = Q0 + np.array([0.0, np.radians(1.0), 0.0, 0.0, 0.0, 0.0])


def point_segment_distance(p, a, b) -> float:
    ab = b - a
    t = min(1.0, max(0.0, float((p - a) @ ab / (ab @ ab))))
    return float(np.linalg.norm(a + t * ab - p))


def upper_arm(q):
    kin = ROBOT.kinematics(q)
    return kin.points[2], kin.points[3], kin  # B, C


def hold(q) -> Target:
    pose = ROBOT.ee_pose(q)
    return Target.hold(pose.translation, pose.rotation)


def run(ctrl, q, obstacles, steps):
    target = hold(q)
    for _ in range(steps):
        q = q + ctrl.step(q, target, obstacles).qd * ctrl.params.dt
    return q


@pytest.mark.parametrize("preset", ["paper", "safe"])
@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_obstacle_beside_the_upper_arm_along_the_shoulder_lift_axis_moves_the_arm(preset, mode):
    """At q₀ the upper arm is vertical above the shoulder offset: no joint moves it along the
    shoulder-lift axis, so d̂_o is blocked and the old law commanded exactly zero while
    'avoiding'. The escape must move the arm and increase d_o."""
    B, C, kin = upper_arm(Q0)
    axis2 = kin.joint_jacobians[2][3:, 1]  # world direction of joint 2's axis (column 1 of J_ω)
    axis2 = axis2 / np.linalg.norm(axis2)
    mid = 0.5 * (B + C)
    # the side of the upper arm away from the forearm (which is offset along −axis2 … or +axis2)
    forearm_mid = 0.5 * (kin.points[4] + kin.points[5])
    side = -np.sign((forearm_mid - mid) @ axis2)
    centre = mid + side * 0.11 * axis2
    obstacles = Obstacles.from_arrays(centre, None, 0.03)
    ctrl = Controller(ROBOT, Params.preset(preset), mode)
    res = ctrl.step(Q0, hold(Q0), obstacles)
    assert res.status == "avoiding" and res.pair.segment == 2  # B–C is the closest pair
    if preset == "paper":  # the safe law's first command is within one period's acceleration of rest
        assert np.abs(res.qd_unsaturated).max() > 0.05
    before = point_segment_distance(centre, B, C)
    q = run(ctrl, Q0, obstacles, 1000)
    B1, C1, _ = upper_arm(q)
    # the arm moves across the blocked direction, which raises d_o at second order only: with the
    # paper's sum CLIK holds the end-effector and the upper arm settles ~2 mm aside; the safe preset's
    # damper pushes the still obstacle (8 mm inside the fitted capsule) out to the capsule's surface,
    # its hold distance for a still obstacle, and stops there (measured: within 0.6 s, accelerating
    # from rest within the joints' limits).
    assert np.linalg.norm(0.5 * (B1 + C1) - mid) > 1e-3
    gain = point_segment_distance(centre, B1, C1) - before
    assert gain > 0.0
    if preset == "safe":
        from cobot_avoidance.link_radii import link_radii

        capsule_gap = point_segment_distance(centre, B1, C1) - 0.03 - float(link_radii(ROBOT)[2])
        assert before - 0.03 - float(link_radii(ROBOT)[2]) < -0.005 and capsule_gap > -1e-3


@pytest.mark.parametrize("preset", ["paper", "safe"])
@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_obstacle_centre_on_the_tilted_upper_arm_axis_is_pushed_off(preset, mode):
    """The old fallback z × axis is the shoulder-lift axis for a tilted upper arm, along which it
    can hardly move (only 1° of tilt lets joint 1 help): a near-zero command. The fallback is now
    the most mobile direction across the link."""
    B, C, _ = upper_arm(Q_TILT)
    centre = B + 0.5 * (C - B)
    obstacles = Obstacles.from_arrays(centre, None, 0.0)
    ctrl = Controller(ROBOT, Params.preset(preset), mode)
    res = ctrl.step(Q_TILT, hold(Q_TILT), obstacles)
    assert res.status == "avoiding"
    if preset == "paper":  # the safe law's first command is within one period's acceleration of rest
        assert np.abs(res.qd_unsaturated).max() > 0.5
    q = run(ctrl, Q_TILT, obstacles, 200)  # 0.2 s: the safe preset's arm accelerates within its limits
    B1, C1, _ = upper_arm(q)
    assert point_segment_distance(centre, B1, C1) > 0.02


@pytest.mark.parametrize("backend", ["kernel", "numpy"])
def test_wrong_length_q_is_an_input_error(backend):
    ctrl = Controller(ROBOT, Params(), "I", backend=backend)
    target = hold(Q_TILT)
    for q in (np.zeros(5), np.zeros(7), np.zeros((2, 6)), np.zeros((1, 6)), [0.0] * 5, "abc"):
        with pytest.raises(InputError, match="^q"):
            ctrl.step(q, target, Obstacles.empty())


def test_safe_preset_wrong_length_q_is_an_input_error():
    ctrl = Controller(ROBOT, Params.preset("safe"), "I")
    with pytest.raises(InputError, match="^q"):
        ctrl.step(np.zeros(5), hold(Q_TILT), Obstacles.from_arrays([0.4, 0.1, 0.4], None, 0.05))


def test_obstacles_of_another_type_are_an_input_error():
    ctrl = Controller(ROBOT, Params(), "I")
    with pytest.raises(InputError, match="^obstacles"):
        ctrl.step(Q_TILT, hold(Q_TILT), np.zeros((1, 3)))


@pytest.mark.parametrize("preset", ["paper", "safe"])
def test_a_negative_radius_that_bypasses_from_arrays_is_a_protective_stop(preset):
    B, C, _ = upper_arm(Q_TILT)
    bad = Obstacles(np.array([0.5 * (B + C)]), np.zeros((1, 3)), np.array([-0.2]))
    ctrl = Controller(ROBOT, Params.preset(preset), "I")
    res = ctrl.step(Q_TILT, hold(Q_TILT), bad)
    assert res.status == "protective-stop" and res.stop_reason == "obstacle data with a negative radius"
    assert not res.qd.any()


def test_each_step_reports_its_wall_time_and_whether_it_overran_the_period():
    # no step takes less than a nanosecond, and none of these takes a second
    for backend in ("kernel", "numpy"):
        tight = Controller(ROBOT, Params(dt=1e-9), "I", backend=backend)
        res = tight.step(Q_TILT, hold(Q_TILT), Obstacles.empty())
        assert res.cycle_time > 1e-9 and res.overrun
        loose = Controller(ROBOT, Params(dt=1.0, k_e=1.0), "I", backend=backend)
        res = loose.step(Q_TILT, hold(Q_TILT), Obstacles.empty())
        assert 0.0 < res.cycle_time < 1.0 and not res.overrun


def test_a_run_counts_its_overruns_in_the_metrics(monkeypatch):
    """A fake clock makes every third step last 1.5 periods: the run reports exactly those."""
    from cobot_avoidance import controller as controller_module
    from cobot_avoidance.metrics import compute_metrics
    from cobot_avoidance.scenarios import load_scenario
    from cobot_avoidance.simulate import simulate

    calls = {"n": 0}

    def fake_clock():
        calls["n"] += 1
        step, is_end = divmod(calls["n"] - 1, 2)
        return step * 1.0 + (0.0015 if (is_end and step % 3 == 0) else 0.0001 * is_end)

    monkeypatch.setattr(controller_module.time, "perf_counter", fake_clock)
    traj = simulate(load_scenario("fixed-pose"), "I", mesh_distance=False)
    m = compute_metrics(traj)
    expected = len(range(0, len(traj.t), 3))
    assert m.overruns == expected == int(traj.overrun.sum())
    assert m.as_dict()["overruns"] == expected
    np.testing.assert_allclose(traj.cycle_time[::3], 0.0015)
