"""The command's last stage (issue 10): jerk-limited velocity tracking, the braking curve, the limits
as parameters, and what a run reports about them.

Oracles: the textbook time-optimal jerk-limited velocity change (a trapezoidal or triangular
acceleration profile: T = v/A + A/J if v >= A²/J, else 2√(v/J)), hand-computed values, and
finite differences of recorded commands.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cobot_avoidance import Controller, InputError, Obstacles, Params, Robot, Target
from cobot_avoidance.limits import capacity, reaction_time, resolve, shaped_gain, shaped_task_rhs, track
from cobot_avoidance.metrics import compute_metrics
from cobot_avoidance.scenarios import load_scenario
from cobot_avoidance.simulate import simulate

DT = 1e-3


def run_track(v_target, A, J, steps=2000, v0=0.0, a0=0.0):
    v, a = np.array([v0]), np.array([a0])
    vs, as_ = [], []
    for _ in range(steps):
        v, a = track(v, a, np.array([v_target]), np.array([A]), np.array([J]), DT)
        vs.append(v[0])
        as_.append(a[0])
    return np.array(vs), np.array(as_)


@pytest.mark.parametrize("v_target, A, J", [(1.0, 22.0, 1100.0), (0.2, 40.0, 2000.0), (3.0, 34.0, 1700.0),
                                            (0.01, 22.0, 1100.0)])
def test_tracking_reaches_the_target_in_the_time_optimal_jerk_limited_time(v_target, A, J):
    vs, as_ = run_track(v_target, A, J)
    optimal = v_target / A + A / J if v_target >= A * A / J else 2.0 * math.sqrt(v_target / J)
    reached = int(np.argmax(np.abs(vs - v_target) < 1e-9)) + 1
    assert np.abs(vs[reached - 1:] - v_target).max() < 1e-9  # and stays there: no overshoot
    # the continuous optimum, up to discretisation: each of the (up to) four jerk ramps ends on a
    # whole step, and the landing step is the first one within 1e-9 (measured: +3.6 ms, +3.8 ms)
    assert optimal - DT <= reached * DT <= optimal + 5 * DT
    assert np.abs(as_).max() <= A + 1e-12
    jerk = np.diff(np.concatenate([[0.0], as_])) / DT
    assert np.abs(jerk).max() <= J * (1 + 1e-12)
    assert vs.max() <= v_target + 1e-12  # never beyond the target


def test_tracking_from_motion_brakes_within_the_limits_and_does_not_overshoot():
    vs, as_ = run_track(-0.5, 22.0, 1100.0, v0=2.0, a0=15.0)  # moving up fast and still accelerating
    assert abs(vs[-1] + 0.5) < 1e-9 and vs.min() >= -0.5 - 1e-9
    assert np.abs(as_).max() <= 22.0 + 1e-12
    jerk = np.diff(np.concatenate([[15.0], as_])) / DT
    assert np.abs(jerk).max() <= 1100.0 * (1 + 1e-12)


def test_without_limits_the_stage_is_the_identity():
    v, a = track(np.array([0.3]), np.array([0.0]), np.array([-2.0]), np.array([np.inf]), np.array([np.inf]), DT)
    assert v[0] == pytest.approx(-2.0) and a[0] == pytest.approx(-2300.0)


def test_shaped_gain_is_linear_near_the_target_and_the_braking_curve_far_from_it():
    k, a = 20.0, 2.0
    for e in (1e-4, 1e-3, 2 * a / k**2 * 0.99):  # below 2a/k² = 1 cm the linear law is the slower
        assert shaped_gain(e, k, a) == pytest.approx(k * e)
    for e in (0.02, 0.1, 1.0):
        assert shaped_gain(e, k, a) == pytest.approx(math.sqrt(2 * a * e))  # stops at the target at a
    assert shaped_gain(0.3, k, math.inf) == pytest.approx(k * 0.3)
    # continuous at the switch
    e0 = 2 * a / k**2
    assert abs(shaped_gain(e0 * (1 - 1e-9), k, a) - shaped_gain(e0 * (1 + 1e-9), k, a)) < 1e-8


def test_shaped_gain_with_a_delay_coasts_then_brakes_to_rest_exactly_at_the_target():
    # Hand-solved: a = 2 m/s², τ = 0.5 s, e = 1.25 m: v·0.5 + v²/4 = 1.25 -> v² + 2v − 5 = 0 -> v = √6 − 1.
    assert shaped_gain(1.25, 1e9, 2.0, 0.5) == pytest.approx(math.sqrt(6.0) - 1.0, rel=1e-12)
    # Simulation oracle: coast τ at v, then brake at a, in small steps: the distance covered is e.
    a, tau, dt = 3.0, 0.041, 1e-6
    for e in (0.005, 0.02, 0.1):
        v = shaped_gain(e, 1e9, a, tau)
        t_brake = v / a
        covered = v * tau + sum((v - a * (i + 0.5) * dt) * dt for i in range(int(t_brake / dt)))
        assert covered == pytest.approx(e, rel=1e-3)
    # No delay: the braking curve √(2ae) of before; a delay only ever lowers the speed; continuous, increasing.
    assert shaped_gain(0.1, 1e9, 2.0, 0.0) == pytest.approx(math.sqrt(0.4))
    es = np.linspace(0.0, 0.2, 2001)
    vs = np.array([shaped_gain(e, 20.0, 2.0, 0.041) for e in es])
    assert np.all(np.diff(vs) >= 0.0) and np.max(np.diff(vs)) <= 20.0 * (es[1] - es[0]) + 1e-12  # Lipschitz: gain
    assert np.all(vs <= np.array([shaped_gain(e, 20.0, 2.0) for e in es]) + 1e-15)
    assert shaped_gain(0.1, 20.0, 0.0, 0.041) == 0.0 and shaped_gain(0.1, 20.0, math.inf, 0.041) == pytest.approx(2.0)


def test_reaction_time_is_a_period_plus_the_slowest_jerk_limited_reversal():
    # The UR5's table (robots/ur5.toml): 2·34/1700 = 2·22/1100 = 2·40/2000 = 0.04 s, plus dt = 1 ms.
    ur5 = Robot.load("ur5")
    assert reaction_time(ur5.acceleration_limit, ur5.jerk_limit, 1e-3) == pytest.approx(0.041)
    qdd, qddd = np.array([10.0, 40.0]), np.array([1000.0, 1000.0])
    assert reaction_time(qdd, qddd, 2e-3) == pytest.approx(2e-3 + 0.08)
    assert reaction_time(qdd, np.full(2, np.inf), 2e-3) == pytest.approx(2e-3)  # no jerk limit: the period
    assert reaction_time(np.full(2, np.inf), qddd, 2e-3) == 0.0  # no acceleration limit: nothing to shape


def test_capacity_is_the_largest_row_acceleration_within_the_joint_limits():
    row = np.array([0.5, -0.2, 0.0, 0.1])
    limits = np.array([10.0, 20.0, 30.0, 40.0])
    assert capacity(row, limits) == pytest.approx(0.5 * 10 + 0.2 * 20 + 0.1 * 40)


def test_shaped_task_rhs_without_limits_is_the_papers_clik_and_with_them_brakes():
    J = np.eye(6)
    e = np.array([0.1, 0.0, 0.0, 0.0, 0.2, 0.0])
    ff = np.array([0.01, 0, 0, 0, 0, 0.0])
    np.testing.assert_allclose(shaped_task_rhs(e, ff, 20.0, J, np.full(6, np.inf)), ff + 20.0 * e)
    limited = shaped_task_rhs(e, ff, 20.0, J, np.full(6, 1.0))  # capacity 1 m/s² along x, braking share 0.5
    assert limited[0] == pytest.approx(0.01 + math.sqrt(2 * 0.5 * 0.1))
    assert limited[4] == pytest.approx(math.sqrt(2 * 0.5 * 0.2))


def test_limit_fields_accept_none_robot_numbers_and_lists_and_refuse_the_rest():
    assert Params(qdd_max=None).qdd_max is None and Params(qdd_max="robot").qdd_max == "robot"
    assert Params(qdd_max=5).qdd_max == 5.0 and Params(qddd_max=[1, 2, 3, 4, 5, 6]).qddd_max == (1, 2, 3, 4, 5, 6)
    for bad in (0.0, -1.0, "fast", [1.0, -2.0], [], float("nan")):
        with pytest.raises(InputError):
            Params(qdd_max=bad)
    ur5 = Robot.load("ur5")
    np.testing.assert_array_equal(resolve("robot", ur5.acceleration_limit, 6, "qdd_max"), [34, 22, 40, 40, 40, 40])
    np.testing.assert_array_equal(resolve(3.0, None, 6, "qdd_max"), np.full(6, 3.0))
    with pytest.raises(InputError, match="qdd_max"):
        resolve([1.0, 2.0], None, 6, "qdd_max")
    with pytest.raises(InputError, match="robot"):
        resolve("robot", None, 6, "qdd_max")


@pytest.mark.parametrize("law", ["paper", "smooth"])
def test_every_command_respects_the_acceleration_and_jerk_limits(law):
    """Measured on the recorded commands (finite differences), fixed-pose with the limits on."""
    sc = load_scenario("fixed-pose")
    params = Params.preset("safe", dt=0.001) if law == "smooth" else Params(qdd_max="robot", qddd_max="robot")
    traj = simulate(sc, "I", params=params, mesh_distance=False)
    qdd = np.diff(np.vstack([np.zeros((1, 6)), traj.qd]), axis=0) / traj.dt
    jerk = np.diff(np.vstack([np.zeros((1, 6)), qdd]), axis=0) / traj.dt
    ur5 = Robot.load("ur5")
    assert np.all(np.abs(qdd) <= ur5.acceleration_limit * (1 + 1e-9))
    assert np.all(np.abs(jerk) <= ur5.jerk_limit * (1 + 1e-9))
    assert np.abs(traj.qd).max() <= np.pi + 1e-12
    m = compute_metrics(traj)
    assert m.qdd_max_joint == pytest.approx(float(np.abs(qdd).max()))
    assert m.jerk_max_joint == pytest.approx(float(np.abs(jerk).max()))
    assert m.params["qdd_max"] == "robot" and m.params["law"] == law


def test_run_metrics_count_pair_switches_per_second():
    sc = load_scenario("fixed-pose")
    traj = simulate(sc, "I", mesh_distance=False)  # the paper law switches between F-G and C1-D
    seg = traj.active_link
    switches = sum(1 for k in range(1, len(seg)) if seg[k] >= 0 and seg[k - 1] >= 0 and seg[k] != seg[k - 1])
    m = compute_metrics(traj)
    assert switches > 20 and m.pair_switches_per_s == pytest.approx(switches / 2.0)


def test_the_first_command_from_rest_is_held_back_by_the_jerk_limit():
    ctrl = Controller(Robot.load("ur5"), Params.preset("safe"), "I")
    q0 = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
    pose = Robot.load("ur5").ee_pose(q0)
    res = ctrl.step(q0, Target.hold(pose.translation + [0.0, 0.0, 0.1], pose.rotation), Obstacles.empty())
    jerk = np.array([1700.0, 1100.0, 2000.0, 2000.0, 2000.0, 2000.0])
    assert np.all(np.abs(res.qdd) <= jerk * 1e-3 + 1e-12) and res.limited
    assert np.abs(res.qd_unsaturated).max() > 0.1  # what the law asked
