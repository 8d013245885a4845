"""Review 7: the safe preset's held rotations weighted ORIENTATION_WEIGHT (53e1a03) and the floor's margin
that no longer yields to the obstacles pressing a link (laws.yielded, kernel yielded).

Oracles independent of both backends: the smooth law's problem rebuilt here from tests/oracles.py
(Pinocchio on a Data of its own, the paper's formulas) for a low UR5 with a sphere above its forearm and
the forearm's lower end near the table, checked by the optimality conditions (KKT) of the bounded convex
problem; the floor pair's row held at r_min (not r_min (1 − a)).
"""

from __future__ import annotations

import numpy as np
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target, layout

from oracles import SEGMENTS, Arm, activation, closest_on_segment, damping, smooth_gradient

pytestmark = pytest.mark.usefixtures("kernel_built")

ROBOT = Robot.load("ur5")
ARM = Arm(ROBOT)
W = layout.PRIORITY_WEIGHT
#: A low UR5: the upper arm 0.15 rad above horizontal, the forearm tilted 0.1 rad down towards the wrist,
#: its capsule's lower end 3.3 cm above the table z = 0 (within r_min), the wrist's 5 cm, the tool turned up.
Q_LOW = np.array([0.0, -0.15, 0.25, -3.1, -2.9, 0.0])
FOREARM = 4
#: The smooth law without limits (K e and k_e d unshaped), the floor at z = 0, no self pairs (only the
#: floor and the obstacle meet on the forearm).
PARAMS = Params.preset("safe", qdd_max=None, qddd_max=None, self_clearance=False, floor_height=0.0)


def _rho(n: np.ndarray, J0p: np.ndarray) -> float:
    """The mobility of P_r along n (geometry.repulsion_direction's ρ = sqrt(nᵀ G n / tr G), G = J0p J0pᵀ)."""
    G = J0p @ J0p.T
    return float(np.sqrt(n @ G @ n / np.trace(G)))


def _oracle(q, target, sphere, link_r, mode: str, floor_hold):
    """The smooth law's rows rebuilt by hand: the still sphere's pair with every movable segment (hold 0,
    target −k_e d), the floor's pair with every segment whose lower end can move vertically (P_r that end,
    n̂ = +z, d = z − r_link, r = r_inf for a still P_o, hold ``floor_hold(a)``, a the sphere's a_v on that
    segment: target k_e (hold − d)), then the
    mode's held rotations at W_o W max a_v (targets the yielding task's); the task's feedback yields to the
    sphere by min(1, G a)."""
    P = PARAMS
    pts = ARM.points(q)
    centre, radius = sphere
    rows, targets, weights, ineq = [], [], [], []
    top = a_obstacle = 0.0
    floor_rows = {}
    for s, (i, j, joint) in enumerate(SEGMENTS):
        if joint <= 1:  # the base and the shoulder link turn about the vertical only
            continue
        p_r, _ = closest_on_segment(pts[i], pts[j], centre)
        dist = float(np.linalg.norm(p_r - centre))
        d = dist - radius - link_r[s]
        a_v = a_seg = activation(d, P.r_inf, P.r_min) if d < P.r_sup else 0.0
        if a_v > 0.0:
            n = (p_r - centre) / dist
            J0p = ARM.point_jacobian(q, joint, p_r)
            assert _rho(n, J0p) >= layout.RHO_BLOCKED  # not blocked: no escape row
            rows.append(n @ J0p), targets.append(-P.k_e * d), weights.append(W * a_v), ineq.append(True)
            top, a_obstacle = max(top, a_v), max(a_obstacle, a_v)
        low = pts[i] if pts[i][2] < pts[j][2] else pts[j]
        d = float(low[2]) - link_r[s]
        a_v = activation(d, P.r_inf, P.r_min)
        J0p = ARM.point_jacobian(q, joint, low)
        if d < P.r_sup and a_v > 0.0 and np.abs(J0p[2]).max() > layout.IMMOBILE_ROW:
            up = np.array([0.0, 0.0, 1.0])
            assert _rho(up, J0p) >= layout.RHO_BLOCKED
            gap = d - floor_hold(a_seg)
            # inside its hold the floor's row recovers the share a_v min(1, v / 0.1 m/s) of the gap, v the
            # obstacle's speed (laws.margin_recovery): 0 beside this still sphere, so it only stops the closing
            b_floor = -P.k_e * gap if gap >= 0.0 else 0.0
            rows.append(J0p[2]), targets.append(b_floor), weights.append(W * a_v)
            ineq.append(True)
            top = max(top, a_v)
            floor_rows[s] = len(rows) - 1
    J = ARM.ee_jacobian(q)
    p, _ = ARM.ee_pose(q)
    rhs = np.concatenate([target.linear_velocity + P.k_e * (target.position - p), np.zeros(3)])  # R_d = R
    ff = np.concatenate([target.linear_velocity, np.zeros(3)])
    rhs = ff + (1.0 - min(1.0, layout.TASK_YIELD_GAIN * a_obstacle)) * (rhs - ff)
    for k in range({"I": 0, "II": 2, "III": 3}[mode]):
        rows.append(J[3 + k]), targets.append(rhs[3 + k]), weights.append(layout.ORIENTATION_WEIGHT * W * top)
        ineq.append(False)
    lam2 = damping(float(np.linalg.svd(J, compute_uv=False)[-1]))
    return (np.array(rows), np.array(targets), np.array(weights), np.array(ineq), J, rhs, lam2), floor_rows, a_obstacle


def _kkt_residual(qd, problem, lo, hi) -> float:
    """The largest violation of the KKT conditions of min f(q̇) s.t. lo ≤ q̇ ≤ hi, relative to the rows' scale."""
    A, b, w, one_sided, J, rhs, lam2 = problem
    g = smooth_gradient(qd, A, b, w, one_sided, J, rhs, lam2)
    scale = np.abs(A.T * w).sum(axis=1) + 1.0
    g = np.where(((qd >= hi - 1e-12) & (g < 0.0)) | ((qd <= lo + 1e-12) & (g > 0.0)), 0.0, g)
    return float(np.max(np.abs(g) / scale))


def _low_state():
    """The sphere 2 cm above the forearm's capsule at 60 % of its length (a_v = 1 on the forearm), the tool
    held where it is."""
    pts = ARM.points(Q_LOW)
    link_r = Controller(ROBOT, PARAMS, "I", backend="numpy")._link_r  # the fitted radii, taken as given
    i, j, _ = SEGMENTS[FOREARM]
    radius = 0.03
    centre = pts[i] + 0.6 * (pts[j] - pts[i]) + np.array([0.0, 0.0, link_r[FOREARM] + 0.02 + radius])
    p, R = ARM.ee_pose(Q_LOW)
    return link_r, (centre, radius), Target.hold(p, R)


@pytest.mark.parametrize("backend", ["kernel", "numpy"])
@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_a_floor_pair_beside_a_pressing_sphere_is_held_at_r_min_in_both_backends(backend, mode):
    """The floor's pair on the forearm (d ≈ 0.03 m, a_v > 0) and the sphere's on the same link (a_v = 1):
    the command minimises the problem whose floor row holds r_min (the patch), where that row is active,
    and not the one whose floor row on the pressed link yields to r_min (1 − a) = 0 (the law before it).
    The sphere is still, so inside r_min the floor's row asks the forearm no closer (ḋ ≥ 0) rather than
    back up (tests/test_rest.py: an arm beside an obstacle at rest stays at rest); the yielding law's
    row would let it come down at k_e d."""
    link_r, sphere, target = _low_state()
    ctrl = Controller(ROBOT, PARAMS, mode, backend=backend)
    assert ctrl.backend == backend
    res = ctrl.step(Q_LOW, target, Obstacles.from_arrays([sphere[0]], radii=[sphere[1]]))
    qd = res.qd_unsaturated
    lo, hi = -np.full(6, np.pi), np.full(6, np.pi)
    holds, floor_rows, a_obstacle = _oracle(Q_LOW, target, sphere, link_r, mode, lambda a: PARAMS.r_min)
    yields, _, _ = _oracle(Q_LOW, target, sphere, link_r, mode, lambda a: PARAMS.r_min * (1.0 - a))
    assert FOREARM in floor_rows and a_obstacle == 1.0  # the state is what it claims
    assert _kkt_residual(qd, holds, lo, hi) < 1e-9
    A, b = holds[0], holds[1]
    k = floor_rows[FOREARM]
    assert b[k] == 0.0 and yields[1][k] == pytest.approx(-PARAMS.k_e * 0.0334, abs=0.01)  # no closer / down
    assert A[k] @ qd >= -1e-3  # and gets it (to the 1 mm/s the task may bend a row)
    # at rest the two laws coincide (q̇ = 0 meets both); the moving case below tells them apart


@pytest.mark.parametrize("backend", ["kernel", "numpy"])
@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_a_floor_pair_beside_a_moving_sphere_asks_the_forearm_back_up_to_r_min(backend, mode):
    """The low pose with a sphere 4 cm beside the forearm's capsule (horizontally, at 60 % of its length;
    a_v = 1) sliding along it at 0.3 m/s: the floor's margin recovers all of its gap (laws.margin_recovery:
    a_v · min(1, 0.3 / 0.1) = 1), so its row on the forearm asks it up at k_e (r_min − d) = 20 · (0.05 −
    0.0334) ≈ 0.33 m/s, d the forearm's lower end's height less its radius (oracle kinematics), and the
    command gets it (to the 1 % the task may bend a row). Up is across the sphere's normal, so its row
    does not fight it. A floor margin that yielded to the sphere (hold r_min (1 − a) = 0) would let the
    forearm come down at k_e d instead."""
    link_r = Controller(ROBOT, PARAMS, "I", backend="numpy")._link_r
    pts = ARM.points(Q_LOW)
    i, j, joint = SEGMENTS[FOREARM]
    axis = (pts[j] - pts[i]) / np.linalg.norm(pts[j] - pts[i])
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    radius = 0.03
    centre = pts[i] + 0.6 * (pts[j] - pts[i]) + side * (link_r[FOREARM] + 0.04 + radius)
    p, R = ARM.ee_pose(Q_LOW)
    ctrl = Controller(ROBOT, PARAMS, mode, backend=backend)
    res = ctrl.step(Q_LOW, Target.hold(p, R), Obstacles.from_arrays([centre], velocities=[0.3 * axis],
                                                                     radii=[radius]))
    qd = res.qd_unsaturated
    low = pts[i] if pts[i][2] < pts[j][2] else pts[j]
    d = float(low[2]) - link_r[FOREARM]
    assert d == pytest.approx(0.0334, abs=5e-4)
    want = PARAMS.k_e * (PARAMS.r_min - d)
    up = ARM.point_jacobian(Q_LOW, joint, low)[2] @ qd  # the forearm's lower end's vertical speed
    assert up >= want * 0.99


@pytest.mark.parametrize("mode", ["II", "III"])
def test_the_backends_agree_on_low_poses_with_spheres_pressing_down(mode):
    """Kernel against numpy (backend="numpy"), the safe preset with its limits, floor and self pairs, on
    low poses with 1-3 spheres above the forearm and wrist moving down at 0-0.5 m/s (the floor's and the
    obstacles' pairs on the same links): the command to 1e-9 rad/s."""
    rng = np.random.default_rng(7007)
    p = Params.preset("safe")
    fast, plain = Controller(ROBOT, p, mode, backend="kernel"), Controller(ROBOT, p, mode, backend="numpy")
    engaged_floor = 0
    for _ in range(40):
        lift = rng.uniform(-0.35, -0.05)
        q = np.array([rng.uniform(-1, 1), lift, -lift + rng.uniform(-0.1, 0.3), rng.uniform(-2.2, -1.0),
                      rng.uniform(-2.0, -1.2), rng.uniform(-1, 1)])
        pts = ARM.points(q)
        centres = [pts[4] + rng.uniform(0.2, 1.0) * (pts[5] - pts[4] if rng.random() < 0.6 else pts[6] - pts[4])
                   + np.array([0.0, 0.0, rng.uniform(0.1, 0.18)]) for _ in range(int(rng.integers(1, 4)))]
        vel = [np.array([0.0, 0.0, -rng.uniform(0.0, 0.5)]) for _ in centres]
        obstacles = Obstacles.from_arrays(centres, vel, radii=[0.05] * len(centres))
        pos, R = ARM.ee_pose(q)
        target = Target.hold(pos, R)
        fast._last, plain._last = np.zeros_like(fast._last), np.zeros_like(plain._last)  # from rest
        a = fast.step(q, target, obstacles).qd_unsaturated.copy()
        b = plain.step(q, target, obstacles).qd_unsaturated.copy()
        engaged_floor += any(c.obstacle == layout.FLOOR_CODE and c.activation > 0
                             for c in plain._extra_contacts(ROBOT.kinematics(q)))
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    assert engaged_floor >= 10, engaged_floor


# -- a sphere coming down on the forearm of a low arm, which then folds its wrist into it (mode III) -------

def _squeeze_run(mode: str):
    """The UR5 low (forearm 0.11 m above the table z = 0, tool turned up) holding its pose while a 5 cm
    sphere comes straight down at 0.45 m/s onto 70 % of the forearm and on through the table plane."""
    from cobot_avoidance.scenarios import scenario_from_dict
    from cobot_avoidance.simulate import simulate

    q0 = [0.0, -0.3, 0.4, -3.1, -2.9, 0.0]
    pts = ARM.points(q0)
    above = pts[4] + 0.7 * (pts[5] - pts[4]) + np.array([0.0, 0.0, 0.25])
    sc = scenario_from_dict({"name": "squeeze", "robot": "ur5", "duration": 1.583, "dt": 0.001, "q0": q0,
                             "task": {"kind": "hold"}, "world": {"floor": 0.0}, "params": {"preset": "safe"},
                             "obstacles": [{"position": above.tolist(), "velocity": [0.0, 0.0, -0.45],
                                            "radius": 0.05}]})
    return simulate(sc, mode=mode, robot=ROBOT, mesh_distance=False)


def _mesh_gap(q, a: str, b: str) -> float:
    """The distance between two of the UR5's collision meshes at q, in [m], by Coal (0 where they meet)."""
    import coal
    import pinocchio as pin

    cm = ROBOT.collision_model
    data, gdata = ROBOT.model.createData(), pin.GeometryData(cm)
    pin.updateGeometryPlacements(ROBOT.model, data, cm, gdata, np.asarray(q, dtype=float))
    i, j = cm.getGeometryId(a), cm.getGeometryId(b)
    return float(coal.distance(cm.geometryObjects[i].geometry, gdata.oMg[i], cm.geometryObjects[j].geometry,
                               gdata.oMg[j], coal.DistanceRequest(), coal.DistanceResult()))


def test_a_low_forearm_pressed_by_a_sphere_does_not_fold_the_wrist_into_it_in_mode_iii():
    """Review7 (a strict xfail until the UR5 got its self-only capsule pair, robots/ur5.toml): after a sphere
    pressed the low forearm down past the table (floor margin held at r_min, the held rotations at 0.01 of
    the floor's row), mode III's recovery folded wrist 3 into the forearm (meshes met at t = 1.48-1.58 s):
    the segment capsules F-G|C1-D are within r_min at q0, so no self pair watched them. The forearm-tube |
    wrist-3-axis pair now holds them apart (oracle: Coal's mesh distance)."""
    traj = _squeeze_run("III")
    gaps = [_mesh_gap(q, "forearm_link_0", "wrist_3_link_0") for q in traj.q[::4]]
    assert min(gaps) > 0.0, (min(gaps), 4 * int(np.argmin(gaps)))


@pytest.mark.parametrize("mode", ["I", "III"])
def test_the_backends_agree_where_an_obstacle_presses_one_link_of_a_self_pair(mode):
    """Kernel against numpy on folded UR5 configurations (a self pair engaged) with a sphere near one of
    the pair's two links, either one (laws.yielded scales the pair's hold by the larger activation of the
    two links; the kernel looks the other link up as SELF_CODE − code): the command to 1e-9 rad/s, and the
    states do press self pairs from both sides."""
    rng = np.random.default_rng(7100 + len(mode))
    p = Params.preset("safe", floor_height=None)
    fast, plain = Controller(ROBOT, p, mode, backend="kernel"), Controller(ROBOT, p, mode, backend="numpy")
    link_r = plain._link_r
    sides = {"segment": 0, "other": 0}
    tried = 0
    while min(sides.values()) < 8 and tried < 3000:
        tried += 1
        q = rng.uniform(-np.pi, np.pi, 6)
        kin = ROBOT.kinematics(q)
        selfs = [c for c in plain._extra_contacts(kin) if c.activation > 0 and c.obstacle <= layout.SELF_CODE]
        if not selfs:
            continue
        c = selfs[int(rng.integers(len(selfs)))]
        side = "segment" if rng.random() < 0.5 else "other"
        s = c.segment if side == "segment" else layout.SELF_CODE - c.obstacle
        i, j, _ = SEGMENTS[s]
        pts = ARM.points(q)
        centre = pts[i] + rng.uniform(0.0, 1.0) * (pts[j] - pts[i])
        u = rng.normal(size=3)
        centre = centre + (link_r[s] + 0.05 + rng.uniform(0.0, 0.04)) * u / np.linalg.norm(u)
        obstacles = Obstacles.from_arrays([centre], [rng.normal(0.0, 0.3, 3)], radii=[0.05])
        pressed = {k.segment for k in plain._pairs(kin, obstacles, p.r_sup) if k.activation > 0 and k.obstacle >= 0}
        if s not in pressed:
            continue
        sides[side] += 1
        pos, R = ARM.ee_pose(q)
        fast._last, plain._last = np.zeros_like(fast._last), np.zeros_like(plain._last)
        a = fast.step(q, Target.hold(pos, R), obstacles).qd_unsaturated.copy()
        b = plain.step(q, Target.hold(pos, R), obstacles).qd_unsaturated.copy()
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    assert min(sides.values()) >= 8, sides


# -- a person's forearm (a bar across the arm) coming down on a low forearm and stopping above it --------

BAR_RADIUS = 0.05


def _bar_run(mode: str):
    """The low UR5 (forearm axis ~0.17 m above the table z = 0) holding its pose while a bar (a capsule of
    radius 5 cm, 0.6 m long across the arm, along y) comes down at 0.15 m/s onto 40 % of the forearm and
    stops with its axis 0.20 m above the table (its surface 0.15 m: the forearm's capsule, 0.16 m across,
    cannot pass below it with r_min to the table, its mesh can). Returns the run and the bar's axis ends
    over time (a function of t)."""
    from cobot_avoidance.scenarios import scenario_from_dict
    from cobot_avoidance.simulate import simulate

    q0 = [0.0, -0.2, 0.3, -3.1, -2.9, 0.0]
    pts = ARM.points(q0)
    p = pts[4] + 0.4 * (pts[5] - pts[4])
    z0, v, stop = float(p[2]) + 0.25, 0.15, 0.20
    until = (z0 - stop) / v
    a, b = [float(p[0]), float(p[1]) - 0.3, z0], [float(p[0]), float(p[1]) + 0.3, z0]
    sc = scenario_from_dict({"name": "bar", "robot": "ur5", "duration": round(until + 1.0, 3), "dt": 0.001,
                             "q0": q0, "task": {"kind": "hold"}, "world": {"floor": 0.0}, "params": {"preset": "safe"},
                             "obstacles": [{"shape": "capsule", "a": a, "b": b, "radius": BAR_RADIUS,
                                            "velocity": [0.0, 0.0, -v], "until": until}]})

    def centre(t: float) -> np.ndarray:
        return np.array([float(p[0]), float(p[1]), z0 - v * min(t, until)])

    return simulate(sc, mode=mode, robot=ROBOT, mesh_distance=False), centre


def _bar_clearance(q, centre: np.ndarray) -> float:
    """The distance from the UR5's moving collision meshes at q to the bar (a Coal capsule along y through
    ``centre``, half length 0.3 m), in [m] (negative: penetration depth, Coal's signed distance)."""
    import coal
    import pinocchio as pin

    cm = ROBOT.collision_model
    data, gdata = ROBOT.model.createData(), pin.GeometryData(cm)
    pin.updateGeometryPlacements(ROBOT.model, data, cm, gdata, np.asarray(q, dtype=float))
    bar = coal.Capsule(BAR_RADIUS, 0.6)  # (radius, length): Coal's capsule lies along its local z
    pose = coal.Transform3s(pin.rpy.rpyToMatrix(np.pi / 2, 0.0, 0.0), centre)  # local z -> world -y
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    best = np.inf
    for k, g in enumerate(cm.geometryObjects):
        if g.parentJoint > 0:
            best = min(best, coal.distance(g.geometry, gdata.oMg[k], bar, pose, req, coal.DistanceResult()))
    return float(best)


@pytest.mark.parametrize("mode", ["I", "III"])
def test_a_bar_stopping_above_a_low_forearm_does_not_reach_it(mode):
    """Review 7's case (a strict xfail until the floor's region came from the link's own speed, merge 8f45004):
    the floor's margin, which does not yield, and the bar's row met halfway and the bar's surface came 1-2 mm
    into the forearm's mesh; with the floor's row engaging from r_sup as the forearm comes down it stays
    clear (0.4 mm in mode I, 2.1 mm in mode III, Coal), and off the table."""
    traj, centre = _bar_run(mode)
    clearance = min(_bar_clearance(q, centre(t)) for q, t in zip(traj.q[::10], traj.t[::10]))
    assert clearance > 0.0, clearance
