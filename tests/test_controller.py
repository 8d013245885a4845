"""Control law, eqs. (9)–(17): orientation error, perturbation modes, saturation."""

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobot_avoidance import Controller, Mode, Obstacles, Params, Target, orientation_error, saturate
from cobot_avoidance.robot import point_jacobian


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=6, max_size=6))
def test_orientation_error_eq_12_matches_explicit_cross_products(v):
    R = pin.exp3(np.array(v[:3]))
    R_d = pin.exp3(np.array(v[3:]))
    n, s, a = R.T
    ne, se, ae = R_d.T
    expected = 0.5 * (np.cross(n, ne) + np.cross(s, se) + np.cross(a, ae))
    np.testing.assert_allclose(orientation_error(R, R_d), expected, atol=1e-12)


def test_orientation_error_small_rotation_is_the_rotation_vector():
    R = np.eye(3)
    w = np.array([0.01, -0.02, 0.005])
    np.testing.assert_allclose(orientation_error(R, pin.exp3(w)), w, atol=1e-5)


def test_saturation_clip_and_scale():
    qd = np.array([6.0, -1.0, 0.5, 0, 0, -4.0])
    clipped, sat = saturate(qd, np.pi, "clip")
    assert sat and np.allclose(clipped, [np.pi, -1.0, 0.5, 0, 0, -np.pi])
    scaled, sat = saturate(qd, np.pi, "scale")
    assert sat and np.max(np.abs(scaled)) == pytest.approx(np.pi)
    np.testing.assert_allclose(scaled / np.linalg.norm(scaled), qd / np.linalg.norm(qd))
    same, sat = saturate(qd * 0.1, np.pi, "clip")
    assert not sat and np.array_equal(same, qd * 0.1)


def _pose(robot, q):
    M = robot.ee_pose(q)
    return Target.hold(M.translation, M.rotation)


def test_hold_without_obstacles_commands_zero(ur5, q0):
    res = Controller(ur5).step(q0, _pose(ur5, q0), Obstacles.empty())
    np.testing.assert_allclose(res.qd, 0.0, atol=1e-12)
    assert res.status == "ok" and res.active_segment == -1


def test_clik_term_drives_the_error_at_rate_k_e(ur5, q0):
    """Far from obstacles, J q̇ = K e (eq. 11 without the perturbation)."""
    target = _pose(ur5, q0)
    shifted = Target.hold(target.position + np.array([0.01, -0.005, 0.002]), target.rotation)
    ctrl = Controller(ur5, Params(qd_max=100.0))
    res = ctrl.step(q0, shifted, Obstacles.empty())
    J = ur5.kinematics(q0).ee_jacobian
    np.testing.assert_allclose(J @ res.qd, 20.0 * np.r_[0.01, -0.005, 0.002, 0, 0, 0], atol=1e-9)


def _perturbation(ur5, q0, mode):
    """q̇ with the obstacle minus q̇ without it: the perturbation term alone (no saturation)."""
    target = _pose(ur5, q0)
    kin = ur5.kinematics(q0)
    # an obstacle 0.06 m from the forearm axis (inside r(0) = 0.09), fixed
    obstacle = Obstacles.from_arrays([kin.points[5] + np.array([-0.15, -0.06 - 0.05, 0.0])], radii=0.05)
    ctrl = Controller(ur5, Params(qd_max=100.0), mode)
    res = ctrl.step(q0, target, obstacle)
    base = Controller(ur5, Params(qd_max=100.0), mode, avoidance=False).step(q0, target, obstacle)
    return res, res.qd - base.qd, kin


@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_perturbation_gives_P_r_the_repulsive_velocity(ur5, q0, mode):
    res, qd_rep, kin = _perturbation(ur5, q0, mode)
    assert res.pair.segment == 4  # C1-D, the forearm
    assert 0.0 < res.activation < 1.0
    assert res.status == "avoiding"
    seg = ur5.segments[res.pair.segment]
    J0p = point_jacobian(kin, seg.joint, res.pair.point)
    expected = res.activation * 4.0 * res.pair.direction
    np.testing.assert_allclose(J0p @ qd_rep, expected, atol=1e-6)


def test_mode_II_perturbation_has_zero_wx_wy_at_the_end_effector(ur5, q0):
    _, qd_rep, kin = _perturbation(ur5, q0, "II")
    w = kin.ee_jacobian[3:] @ qd_rep
    assert abs(w[0]) < 1e-9 and abs(w[1]) < 1e-9
    assert np.linalg.norm(qd_rep) > 0.1  # it does move


def test_mode_III_perturbation_has_zero_angular_velocity(ur5, q0):
    _, qd_rep, kin = _perturbation(ur5, q0, "III")
    np.testing.assert_allclose(kin.ee_jacobian[3:] @ qd_rep, 0.0, atol=1e-9)
    assert np.linalg.norm(qd_rep) > 0.1


def test_mode_I_perturbation_is_free_to_rotate(ur5, q0):
    _, qd_rep, kin = _perturbation(ur5, q0, "I")
    assert np.linalg.norm(kin.ee_jacobian[3:] @ qd_rep) > 0.1


def test_relative_speed_option_uses_obstacle_minus_link_point_speed(ur5, q0):
    target = _pose(ur5, q0)
    kin = ur5.kinematics(q0)
    # an obstacle moving with 0.3 m/s: r = 0.12 m by its own speed
    obs = Obstacles.from_arrays([kin.points[8] + [0.0, -0.3, 0.0]], [[0.0, 0.3, 0.0]], 0.05)
    r_obst = Controller(ur5, Params(), "I").step(q0, target, obs).safety_radius
    assert r_obst == pytest.approx(0.12)
    ctrl = Controller(ur5, Params(radius_speed="relative"), "I")
    # the link point moving with the obstacle: relative speed 0 → r_inf
    seg = ur5.segments[7]
    J0p = point_jacobian(kin, seg.joint, kin.points[8])
    ctrl.last_qd = np.linalg.lstsq(J0p, np.array([0.0, 0.3, 0.0]), rcond=None)[0]
    assert ctrl.step(q0, target, obs).safety_radius == pytest.approx(0.09, abs=1e-6)


def test_mode_parse_rejects_unknown():
    assert Mode.parse("ii") is Mode.II
    with pytest.raises(ValueError, match="mode"):
        Mode.parse("IV")
