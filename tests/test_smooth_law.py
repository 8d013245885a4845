"""The smooth law (issue 10): its damper rows, its continuity, its modes, the paper's CLIK far away.

Oracles: positions of P_r recomputed from Pinocchio's joint placements and moved by the command
(finite differences), the paper preset's own step (CLIK alone), and numerical continuity sweeps.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target
from cobot_avoidance.link_radii import link_radii

ROBOT = Robot.load("ur5")
Q0 = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
RADII = link_radii(ROBOT)
SMOOTH = Params(link_radius="capsule", law="smooth", saturation="scale")  # no acceleration limits


def hold(q) -> Target:
    pose = ROBOT.ee_pose(q)
    return Target.hold(pose.translation, pose.rotation)


def forearm_point(q, x=0.5):
    """P on the forearm axis C1–D at fraction x, from Pinocchio's placements (not the library's points)."""
    data = ROBOT.model.createData()
    pin.forwardKinematics(ROBOT.model, data, q)
    c1, d = data.oMi[3].translation, data.oMi[4].translation
    return c1 + x * (d - c1)


def normal_speed(q, qd, point_fn, n, dt=1e-6) -> float:
    """Finite-difference speed of a material point along n under the command qd."""
    return float(n @ (point_fn(q + qd * dt) - point_fn(q - qd * dt)) / (2 * dt))


DOWN = np.array([0.0, 0.0, -1.0])


def beside_forearm(gap, radius=0.03, side=DOWN):
    """A sphere centre below the forearm's middle whose surface is ``gap`` from the fitted capsule."""
    p = forearm_point(Q0)
    return p + side * (float(RADII[4]) + radius + gap)


def test_far_from_every_obstacle_it_is_the_papers_clik():
    target = Target(ROBOT.ee_pose(Q0).translation + [0.02, -0.01, 0.03], ROBOT.ee_pose(Q0).rotation, [0.05, 0, 0])
    far = Obstacles.from_arrays([[1.5, 1.5, 1.5]], None, 0.05)
    smooth = Controller(ROBOT, SMOOTH, "I").step(Q0, target, far)
    paper = Controller(ROBOT, Params(), "I").step(Q0, target, Obstacles.empty())
    np.testing.assert_allclose(smooth.qd, paper.qd, atol=1e-12)
    assert smooth.status == "ok"


@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_a_still_obstacle_inside_the_region_does_not_push_an_arm_that_holds_its_pose(mode):
    """The damper lets the link stay: P_r need not move away from a still obstacle above its hold
    distance (the push rows of the paper and priority laws move it, and can never hold the pose)."""
    centre = beside_forearm(0.04)  # 4 cm from the capsule: a_v > 0 (r_inf = 9 cm)
    obs = Obstacles.from_arrays([centre], None, 0.03)
    res = Controller(ROBOT, SMOOTH, mode).step(Q0, hold(Q0), obs)
    assert res.status == "avoiding" and res.activation > 0.0
    assert np.abs(res.qd).max() < 1e-9
    pushed = Controller(ROBOT, Params(link_radius="capsule", law="priority", saturation="scale"), mode).step(
        Q0, hold(Q0), obs)
    assert np.abs(pushed.qd).max() > 0.05


def test_an_approaching_obstacle_at_the_hold_distance_is_outpaced():
    """At the hold distance, P_r's normal speed is at least the obstacle's approach speed."""
    v = 0.3  # m/s towards the forearm from below; hold distance r_min (v - v_inf)/(v_sup - v_inf) = 0.025 m
    hold_d = 0.05 * (v - 0.1) / 0.4
    centre = beside_forearm(hold_d)
    obs = Obstacles.from_arrays([centre], [0.0, 0.0, v], 0.03)
    res = Controller(ROBOT, SMOOTH, "I").step(Q0, hold(Q0), obs)
    n = np.array([0.0, 0.0, 1.0])  # from the obstacle towards the forearm
    speed = normal_speed(Q0, res.qd_unsaturated, forearm_point, n)
    assert speed >= v * (1.0 - 2e-3)


def test_the_link_may_approach_a_still_obstacle_but_slower_the_closer_it_is():
    """A task pulling the forearm down towards a still sphere: the normal speed is at least −k_e·gap."""
    pose = ROBOT.ee_pose(Q0)
    target = Target.hold(pose.translation + [0.0, 0.0, -0.15], pose.rotation)  # pulls the arm down
    for gap in (0.06, 0.03, 0.01):
        obs = Obstacles.from_arrays([beside_forearm(gap)], None, 0.03)
        res = Controller(ROBOT, SMOOTH, "I").step(Q0, target, obs)
        n = np.array([0.0, 0.0, 1.0])
        speed = normal_speed(Q0, res.qd_unsaturated, forearm_point, n)
        # k_e = 20 1/s; 1 mm/s: the task's 3 m/s pull bends a soft row by ~1/W of it (W = 1e4)
        assert speed >= -20.0 * gap - 1e-3, gap
    free = Controller(ROBOT, Params(), "I").step(Q0, target, Obstacles.empty())
    assert normal_speed(Q0, free.qd, forearm_point, n) < -20.0 * 0.01  # the task alone would go faster


def test_the_command_is_continuous_when_an_obstacle_enters_and_when_two_pairs_are_as_near():
    """Sweep a sphere along a line that crosses a region's border and passes between the forearm and
    the wrist: the smooth law's command moves by a bounded amount per 0.1 mm; the paper law jumps."""
    kin = ROBOT.kinematics(Q0)
    D = kin.points[5]
    start = D + np.array([0.0, -0.25, -0.12])
    end = D + np.array([0.0, 0.25, -0.12])
    path = start + np.linspace(0.0, 1.0, 5001)[:, None] * (end - start)  # 0.1 mm steps
    smooth = Controller(ROBOT, SMOOTH, "I")
    paper = Controller(ROBOT, Params(), "I")
    target = hold(Q0)
    jumps = {"smooth": 0.0, "paper": 0.0}
    prev = {"smooth": None, "paper": None}
    for c in path:
        for name, ctrl in (("smooth", smooth), ("paper", paper)):
            ctrl.reset()
            qd = ctrl.step(Q0, target, Obstacles.from_arrays([c], [0.0, 0.25, 0.0], 0.05)).qd_unsaturated.copy()
            if prev[name] is not None:
                jumps[name] = max(jumps[name], float(np.abs(qd - prev[name]).max()))
            prev[name] = qd
    assert jumps["smooth"] < 0.05  # rad/s per 0.1 mm
    assert jumps["paper"] > 0.5  # the closest-pair switch


@pytest.mark.parametrize("mode, held", [("II", [3, 4]), ("III", [3, 4, 5])])
def test_the_modes_rotations_follow_the_task_while_avoiding(mode, held):
    centre = beside_forearm(0.05 * (0.3 - 0.1) / 0.4)  # at the hold distance of a 0.3 m/s obstacle
    obs = Obstacles.from_arrays([centre], [0.0, 0.0, 0.3], 0.03)  # approaching: the row is active
    res = Controller(ROBOT, SMOOTH, mode).step(Q0, hold(Q0), obs)
    assert res.status == "avoiding" and not res.saturated and np.abs(res.qd_unsaturated).max() > 0.1
    omega = (ROBOT.kinematics(Q0).ee_jacobian @ res.qd_unsaturated)[held]
    assert np.abs(omega).max() < 1e-3 * max(1.0, float(np.abs(res.qd_unsaturated).max()))
    free = Controller(ROBOT, SMOOTH, "I").step(Q0, hold(Q0), obs)
    assert np.abs((ROBOT.kinematics(Q0).ee_jacobian @ free.qd_unsaturated)[held]).max() > 0.05  # mode I turns


def test_the_speed_limit_is_a_bound_of_the_law():
    centre = beside_forearm(-0.02)  # inside the hold distance of a fast obstacle: a strong push
    obs = Obstacles.from_arrays([centre], [0.0, 0.0, 1.5], 0.03)
    res = Controller(ROBOT, SMOOTH, "I").step(Q0, hold(Q0), obs)
    assert np.abs(res.qd).max() <= np.pi + 1e-12 and res.saturated


# --- the solve itself: the minimiser of the weighted objective over the box -------------------------

def _objective_and_gradient(x, A, b, w, one_sided, J, rhs, damping):
    """f and ∇f of laws.weighted_solve's objective, written out here (not the library's)."""
    r = A @ x - b
    r = np.where(one_sided, np.minimum(r, 0.0), r)
    e = J @ x - rhs
    return float(w @ (r * r) + e @ e + damping * x @ x), 2.0 * (A.T @ (w * r) + J.T @ e + damping * x)


def _hard_instance(rng, n=6, k=4):
    """Rows and a task pulling hard against each other (weights 1e4, targets of metres per second), so
    that the minimiser has several joints at their speed limit, as an arm pinned by an obstacle has."""
    J = rng.normal(size=(6, n)) * 0.5
    A = rng.normal(size=(k, n)) * 0.5
    b = rng.normal(size=k) * 6.0
    w = 1e4 * rng.uniform(0.2, 1.0, size=k)
    one_sided = rng.uniform(size=k) < 0.75
    rhs = rng.normal(size=6) * 10.0
    return A, b, w, one_sided, J, rhs, 2.5e-3


def _by_enumeration(A, b, w, one_sided, J, rhs, damping, lo, hi):
    """The minimiser by brute force: every choice of (each joint at its lower bound, free or at its upper
    bound) x (each one-sided row counted or not) solved as a linear least-squares problem; the one that
    satisfies all the optimality conditions (strict convexity: exactly one does)."""
    import itertools
    n, best = J.shape[1], None
    for status in itertools.product((-1, 0, 1), repeat=n):
        fixed = np.array(status) != 0
        x0 = np.where(np.array(status) < 0, lo, np.where(np.array(status) > 0, hi, 0.0))
        for rows in itertools.product((False, True), repeat=int(one_sided.sum())):
            use = ~one_sided.copy()
            use[np.flatnonzero(one_sided)] = rows
            sw = np.sqrt(w[use])
            M = np.vstack([J, np.sqrt(damping) * np.eye(n), A[use] * sw[:, None]])
            y = np.concatenate([rhs, np.zeros(n), b[use] * sw]) - M @ x0
            x = x0.copy()
            if (~fixed).any():
                x[~fixed] = np.linalg.lstsq(M[:, ~fixed], y, rcond=None)[0]
            if np.any(x < lo - 1e-12) or np.any(x > hi + 1e-12):
                continue
            violated = A @ x < b
            if np.any(violated[one_sided] != use[one_sided]):
                continue
            _, g = _objective_and_gradient(x, A, b, w, one_sided, J, rhs, damping)
            tol = 1e-7 * max(1.0, np.abs(g).max())
            ok = np.where(np.array(status) < 0, g >= -tol, np.where(np.array(status) > 0, g <= tol, np.abs(g) <= tol))
            if ok.all():
                best = x
    return best


def test_the_solve_finds_the_minimiser_with_joints_at_their_limits_where_projected_newton_stalled():
    """Independent oracle: brute-force enumeration of the pieces and bounds. The projected Newton solve this
    replaced returned, on the states of an approach study (seed 119 mode II: an arm pinned at its speed
    limits), a command whose objective was 2·10⁴ times the minimum: the repulsion rows were ignored."""
    from cobot_avoidance.laws import weighted_solve

    rng = np.random.default_rng(7)
    lo, hi = np.full(6, -np.pi), np.full(6, np.pi)
    at_bounds = []
    for _ in range(12):
        inst = _hard_instance(rng)
        x, _, bounded = weighted_solve(*inst, lo, hi)
        ref = _by_enumeration(*inst, lo, hi)
        assert ref is not None
        f, _ = _objective_and_gradient(x, *inst)
        f_ref, _ = _objective_and_gradient(ref, *inst)
        assert f <= f_ref * (1 + 1e-9) + 1e-9
        np.testing.assert_allclose(x, ref, atol=1e-6)
        at_bounds.append(int(np.sum((ref <= lo) | (ref >= hi))))
    assert max(at_bounds) >= 3 and sum(a >= 2 for a in at_bounds) >= 4  # the instances do pin joints


def test_the_solve_meets_the_optimality_conditions_on_many_pinned_instances():
    """First-order optimality (the projected gradient vanishes) on 300 hard instances, 6 and 7 joints."""
    from cobot_avoidance.laws import weighted_solve

    rng = np.random.default_rng(11)
    for i in range(300):
        n = 6 if i % 2 else 7
        inst = _hard_instance(rng, n=n, k=int(rng.integers(1, 7)))
        lo, hi = np.full(n, -np.pi), np.full(n, np.pi)
        x, _, _ = weighted_solve(*inst, lo, hi)
        _, g = _objective_and_gradient(x, *inst)
        scale = max(1.0, np.abs(g).max(), float(np.abs(2 * inst[4].T @ inst[5]).max()))
        assert np.linalg.norm(x - np.clip(x - g / scale, lo, hi)) <= 1e-7, i


def test_the_solve_finds_the_minimiser_within_a_reach_box_around_the_previous_command():
    """The box the law solves in while pairs are engaged: the velocities reachable in one period from the
    previous command, v ± q̈max·τ within ±θ̇max (Controller._reach), which need not contain 0 and is
    asymmetric. Oracle: brute-force enumeration, as above. The boxes are narrow (the Panda's 7.5 rad/s²
    over its 5 ms reaction time is 0.04 rad/s) to wide (the UR5's 40 rad/s² over 41 ms: 1.6 rad/s), and
    the rows pull far outside them, so joints end at a bound."""
    from cobot_avoidance.laws import weighted_solve

    rng = np.random.default_rng(17)
    at_bounds = []
    for _ in range(10):
        inst = _hard_instance(rng)
        v = rng.uniform(-3.3, 3.3, 6)  # (a previous command beyond the speed limit only clips the box)
        step = rng.choice([0.04, 0.3, 1.6], 6)
        lo, hi = np.clip(v - step, -np.pi, np.pi), np.clip(v + step, -np.pi, np.pi)
        x, _, _ = weighted_solve(*inst, lo, hi)
        ref = _by_enumeration(*inst, lo, hi)
        assert ref is not None
        np.testing.assert_allclose(x, ref, atol=1e-6)
        assert np.all(x >= lo) and np.all(x <= hi)
        at_bounds.append(int(np.sum((ref <= lo) | (ref >= hi))))
    assert min(at_bounds) >= 1 and max(at_bounds) >= 4


def test_the_self_margins_yield_to_an_obstacles_activation_and_the_floors_holds():
    """laws.smooth_rows' targets by hand (no acceleration limits: the damper is k_e·gap): a self pair of
    segment 1 with segment 3 at d = 0.03 m held at r_min = 0.05 m asks the links apart at
    k_e (0.05 − 0.03) = 0.4 m/s alone; with an obstacle's pair engaged at a_v = 0.6 on segment 1 — or on
    segment 3, the pair's other link — its hold is r_min (1 − 0.6) = 0.02 m, so it lets them approach at
    k_e (0.03 − 0.02) = 0.2 m/s; at a_v = 1 the hold is 0 (0.6 m/s). The floor's margin does not yield
    (the table does not move): 0.4 m/s away with the obstacle as without it. The obstacle's own row is
    unchanged (still, hold 0: −k_e·d)."""
    from cobot_avoidance.environment import FLOOR
    from cobot_avoidance.laws import Contact, LawInput, smooth_rows
    from cobot_avoidance.layout import SELF_CODE

    n = 6
    J0p = np.eye(3, n)
    up = np.array([0.0, 0.0, 1.0])

    def contact(obstacle, d, a_v, hold, segment=1):
        return Contact(segment, obstacle, d, np.zeros(3), np.zeros(3), J0p, up, np.zeros(3), 0.0, 0.1, a_v,
                       np.zeros(3), hold)

    inp = LawInput("I", np.eye(6, n), np.zeros(6), np.zeros(n), None, lambda d: [], lambda d: [], 1e-3, 0.1,
                   0.05, 0.3, 0.01, 0.1, k_e=20.0)
    own, floor = contact(SELF_CODE - 3, 0.03, 0.8, 0.05), contact(FLOOR, 0.03, 0.8, 0.05)
    for margin in (own, floor):
        _, b, _, _ = smooth_rows(inp, [margin])
        assert b[0] == pytest.approx(20.0 * (0.05 - 0.03))
    for pressed in (1, 3):
        for a_v, hold in ((0.6, 0.02), (1.0, 0.0)):
            _, b, _, _ = smooth_rows(inp, [own, floor, contact(0, 0.04, a_v, None, pressed)])
            assert b[0] == pytest.approx(-20.0 * (0.03 - hold))  # the self pair yields
            assert b[1] == pytest.approx(20.0 * (0.05 - 0.03))  # the floor holds r_min
            assert b[2] == pytest.approx(-20.0 * 0.04)
    _, b, _, _ = smooth_rows(inp, [own, contact(0, 0.04, 1.0, None, 2)])  # a third segment pressed: no yield
    assert b[0] == pytest.approx(20.0 * (0.05 - 0.03))


@pytest.mark.parametrize("mode", ["II", "III"])
def test_a_row_the_held_rotations_cannot_meet_turns_the_tool(mode):
    """A repulsion row that only a held rotation can serve (its row n̂ᵀJ_0p is joint 4's, and J = I makes
    joint 4 the rotation ω_x the mode holds at 0): the minimiser of the law's objective, by hand, is
    q̇_4 = W a b / (W a + W_o W a + 1 + λ²) — the rotation rows weigh W_o = 0.01 of the repulsion
    (layout.ORIENTATION_WEIGHT), so P_r gets 99 % of the normal speed b = k_e (d_hold − d) it asks,
    where equal weights gave it half. The other held rotations and the free joints stay at the task's 0."""
    from cobot_avoidance.laws import Contact, LawInput, SmoothLaw
    from cobot_avoidance.layout import ORIENTATION_WEIGHT, PRIORITY_WEIGHT

    assert ORIENTATION_WEIGHT == 0.01
    n, k_e, d, hold_d, lam2 = 6, 20.0, 0.04, 0.05, 1e-3
    J0p = np.zeros((3, n))
    J0p[0, 3] = 1.0  # P_r moves along x only through joint 4, which J = I makes the rotation ω_x
    contact = Contact(2, 0, d, np.zeros(3), np.zeros(3), J0p, np.array([1.0, 0.0, 0.0]), np.zeros(3), 0.0, 0.1,
                      1.0, np.zeros(3), hold_d)
    inp = LawInput(mode, np.eye(6, n), np.zeros(6), np.zeros(n), contact, lambda r: [contact], lambda r: [contact],
                   lam2, 0.1, 0.05, 0.3, 0.01, 0.1, k_e=k_e)
    qd = SmoothLaw().command(inp).qd
    b, W = k_e * (hold_d - d), PRIORITY_WEIGHT
    assert qd[3] == pytest.approx(W * b / (W + ORIENTATION_WEIGHT * W + 1.0 + lam2), rel=1e-9)
    assert qd[3] > 0.99 * b  # equal weights: W b / (2 W + 1 + λ²) ≈ b / 2
    np.testing.assert_allclose(np.delete(qd, 3), 0.0, atol=1e-12)


@pytest.mark.parametrize("backend", ["numpy", "kernel"])
def test_a_persons_slow_hand_is_kept_at_r_min_a_slow_objects_is_not(backend):
    """A point 3 cm from the forearm's capsule (inside r_min = 5 cm), creeping towards it at 0.05 m/s,
    below v_inf = 0.1 m/s, the arm holding its pose. A plain object that slow is let in (the damper's
    hold ramps to 0 at v_inf, laws.hold_distance): the command is zero. A person's hand (kind
    ``human:*``) is held at r_min whatever its speed: by finite differences of the capsule distance
    (tests/oracles.py), the forearm moves away at the damper's b = 0.05 + k_e (r_min − d) = 0.45 m/s,
    less the task's share of the weighted solve (weight 1 against W = 100: within 1 %)."""
    from test_kernel_smooth import safe_params

    from cobot_avoidance.obstacles import Sphere
    from oracles import SEGMENTS, Arm, segment_distances

    robot, arm = ROBOT, Arm(ROBOT)
    params = safe_params(qdd_max=None, qddd_max=None)  # the law's command is the command sent
    link_r = RADII  # the fitted capsules, taken as given
    points = arm.points(Q0)
    i, j, _ = SEGMENTS[4]  # the forearm C1-D
    axis = points[j] - points[i]
    u = np.cross(axis, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    d, speed = 0.03, 0.05
    centre = points[i] + 0.5 * axis + (link_r[4] + d) * u
    distances = segment_distances(points, centre[None], 0.0, link_r)[:, 0]
    assert distances[4] == pytest.approx(d) and np.delete(distances, 4).min() > 0.15  # only the forearm's pair
    assert speed < params.v_inf and d < params.r_min
    p, R = arm.ee_pose(Q0)
    h = 1e-6

    def rate(kind: str) -> tuple[float, np.ndarray]:
        ctrl = Controller(robot, params, "I", backend=backend)
        qd = ctrl.step(Q0, Target.hold(p, R), Obstacles.of([Sphere(centre, 0.0, -speed * u, kind=kind)])).qd.copy()
        after = segment_distances(arm.points(Q0 + h * qd), centre[None], 0.0, link_r)[4, 0]
        return (after - distances[4]) / h, qd

    ddot, qd = rate("sphere")
    np.testing.assert_allclose(qd, 0.0, atol=1e-12)
    ddot, _ = rate("human:hand_finger")
    b = speed + params.k_e * (params.r_min - d)
    assert 0.99 * b <= ddot <= b * (1.0 + 1e-6)
