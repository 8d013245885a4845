"""The arm's own margins (the floor's and the self pairs') do not move an arm at rest (ISO 10218-1: no
unexpected motion at start-up), and recover only while an obstacle engages the arm (``Contact.recover`` 0,
raised to a_max by ``laws.yielded``; the kernel's ``yielded``), without letting an obstacle press a link into
the table.

Oracles, none of them the controller's own figures: the control points by forward kinematics on a Pinocchio
``Data`` of their own (tests/oracles.py); the floor distance of a segment, min(a_z, b_z) − r_link, and its
rate by central finite differences of it along the command; a self pair's axis distance by brute force over
points sampled along both axes; the activation of eq. (13) and the radius of Fig. 4a written out again
(oracles.py); the lowest collision-mesh vertex of the moving links, placed by Pinocchio (the campaign's
``table``). The link radii (the fitted capsules) are taken as given.
"""

from __future__ import annotations

import functools

import numpy as np
import pinocchio as pin
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target
from cobot_avoidance.approach import LEGACY, approach_scenario
from cobot_avoidance.link_radii import geometry_triangles

from oracles import SEGMENTS, Arm, activation, closest_on_segment, safety_radius

ROBOT = Robot.load("ur5")
ARM = Arm(ROBOT)
SAFE = Params.preset("safe")
R_MIN = SAFE.r_min
LINK_R = Controller(ROBOT, SAFE, "I", backend="numpy")._link_r  # the fitted capsule radii, taken as given
NAMES = [s.name for s in ROBOT.segments]


def _backend(backend: str, request) -> str:
    if backend == "kernel":
        request.getfixturevalue("kernel_built")
    return backend


@functools.lru_cache(maxsize=None)
def study_start(seed: int) -> np.ndarray:
    """The approach study's start of ``seed`` (legacy generator, band 0.1-0.5 m/s), in [rad]."""
    return np.array(approach_scenario(seed, (0.1, 0.5), ROBOT, **LEGACY).scenario.q0, dtype=float)


def floor_distance(q: np.ndarray, s: int) -> float:
    """Height of segment s's capsule above the table z = 0 at q: its lower end's z less its radius, in [m]."""
    i, j, _ = SEGMENTS[s]
    pts = ARM.points(q)
    return float(min(pts[i][2], pts[j][2])) - float(LINK_R[s])


def axis_distance(q: np.ndarray, s: int, o: int, samples: int = 1001) -> float:
    """Least distance between segments s and o's axes at q, in [m], over ``samples`` points on each."""
    pts = ARM.points(q)
    t = np.linspace(0.0, 1.0, samples)[:, None]
    (i, j, _), (k, m, _) = SEGMENTS[s], SEGMENTS[o]
    u, v = pts[i] + t * (pts[j] - pts[i]), pts[k] + t * (pts[m] - pts[k])
    return float(np.sqrt(((u[:, None, :] - v[None, :, :]) ** 2).sum(axis=2).min()))


def lowest_mesh_point(q: np.ndarray) -> float:
    """z of the lowest collision-mesh vertex of the links a joint moves (not the base), in [m]."""
    cm = ROBOT.collision_model
    data, gdata = ROBOT.model.createData(), pin.GeometryData(cm)
    pin.updateGeometryPlacements(ROBOT.model, data, cm, gdata, np.asarray(q, dtype=float))
    return min(float((geometry_triangles(g.geometry).reshape(-1, 3) @ M.rotation.T + M.translation)[:, 2].min())
               for g, M in zip(cm.geometryObjects, gdata.oMg) if g.parentJoint > 0)


def _hold(q: np.ndarray) -> Target:
    p, R = ARM.ee_pose(q)
    return Target.hold(p, R)


# --- at rest: nothing moves -----------------------------------------------------------------------------

#: Study starts inside a margin, as (seed, the margins by hand: ("floor", s) or ("self", s, o)). Before the
#: rule each moved with no obstacle (max |q̇| in 1 s): 7 0.73 rad/s, 86 0.74, 186 1.11, 64 3.07 (the worst).
INSIDE = {
    7: (("floor", 4),),                                    # C1-D 2.4 cm above the table
    86: (("self", 4, 0),),                                 # C1-D within r_min of the base O-A
    186: (("self", 6, 2),),                                # E-F within r_min of the upper arm B-C
    64: (("floor", 7), ("self", 4, 0), ("self", 5, 2)),    # the tool low; the forearm's capsule in the base's
}                                                          # (overlapping), the wrist by the upper arm


def _margin(q: np.ndarray, m: tuple) -> float:
    """The margin's distance by hand, in [m]: a floor distance or a self pair's capsule gap."""
    if m[0] == "floor":
        return floor_distance(q, m[1])
    _, s, o = m
    return axis_distance(q, s, o) - float(LINK_R[s]) - float(LINK_R[o])


@pytest.mark.parametrize("backend", ["numpy", "kernel"])
@pytest.mark.parametrize("seed", sorted(INSIDE))
def test_a_start_inside_the_arms_own_margins_does_not_move_with_nothing_near(seed, backend, request):
    """Inside the floor's hold or a self pair's r_min (or with the two capsules overlapping: they bound the
    meshes from outside), with no obstacle and a hold task, every row asks only ḋ_o ≥ 0 and the task
    nothing: q̇ = 0 meets them all, so the command is 0 (to rounding) for 0.3 s. The start is a legitimate
    one: no capsule below the table, the meshes above it and apart (Coal, the campaign's judge)."""
    from cobot_avoidance.collision import BodyJudge

    q = study_start(seed)
    for m in INSIDE[seed]:
        assert _margin(q, m) < R_MIN and (m[0] != "floor" or _margin(q, m) >= 0.0), (m, _margin(q, m))
    assert lowest_mesh_point(q) > 0.0 and BodyJudge(ROBOT).self_distance(q) > 0.0
    ctrl = Controller(ROBOT, SAFE, "I", backend=_backend(backend, request))
    target, worst = _hold(q), 0.0
    for _ in range(300):
        r = ctrl.step(q, target, Obstacles.empty())
        worst = max(worst, float(np.abs(r.qd).max()))
        q = q + SAFE.dt * r.qd
    assert worst < 1e-9, worst


# --- an obstacle engages: the margin recovers, at the engaged share -------------------------------------

#: The smooth law without acceleration limits (k_e d unshaped, the command not ramped), the floor at z = 0.
UNLIMITED = Params.preset("safe", qdd_max=None, qddd_max=None)


def _still_sphere_near_the_wrist(q: np.ndarray, gap: float, radius: float = 0.05) -> np.ndarray:
    """A sphere's centre ``gap`` [m] from the tool segment F-G's capsule, on its axis beyond the tool point G."""
    i, j, _ = SEGMENTS[7]
    pts = ARM.points(q)
    u = (pts[j] - pts[i]) / np.linalg.norm(pts[j] - pts[i])
    return pts[j] + (LINK_R[7] + radius + gap) * u


def _a_max(q: np.ndarray, centre: np.ndarray, radius: float) -> float:
    """The largest activation (eq. 13) of the still sphere over the movable segments, r = r_inf (Fig. 4a)."""
    pts, r = ARM.points(q), safety_radius(0.0)
    out = 0.0
    for s, (i, j, joint) in enumerate(SEGMENTS):
        if joint == 0:
            continue
        p, _ = closest_on_segment(pts[i], pts[j], centre)
        out = max(out, activation(float(np.linalg.norm(p - centre)) - radius - float(LINK_R[s]), r, R_MIN))
    return out


@pytest.mark.parametrize("backend", ["numpy", "kernel"])
@pytest.mark.parametrize("gap", [0.065, 0.075])
def test_the_floor_margin_recovers_the_engaged_share_while_an_obstacle_engages(gap, backend, request):
    """Study start 7 (the forearm C1-D 2.4 cm above the table, C-C1 4.2 cm), a still sphere beyond the tool
    (a_max = 0.39 or 0.14, by hand): the floor rows now ask ḋ ≥ a_max k_e (r_min − d), and q̇ meets them
    (their weight W = 1e4 against the task's 1, which the sphere's presence yields; ‖Jq̇‖² bends each by
    under 1 %): the forearm's floor distance rises at that rate (central finite difference along q̇),
    a share a_max of the rate k_e (r_min − d) at which it recovered before. Without the sphere: at rest."""
    q = study_start(7)
    radius = 0.05
    centre = _still_sphere_near_the_wrist(q, gap, radius)
    a_max = _a_max(q, centre, radius)
    assert 0.1 < a_max < 0.5, a_max  # an engaged share well below 1: the old rule's rate is excluded
    ctrl = Controller(ROBOT, UNLIMITED, "I", backend=_backend(backend, request))
    qd = ctrl.step(q, _hold(q), Obstacles.from_arrays([centre], radii=[radius])).qd
    h = 1e-6
    for s in (4, 3):  # C1-D, C-C1
        d = floor_distance(q, s)
        assert d < R_MIN
        rate = (floor_distance(q + h * qd, s) - floor_distance(q - h * qd, s)) / (2.0 * h)
        target = a_max * UNLIMITED.k_e * (R_MIN - d)
        if s == 4:  # the lower one sets the motion: met, to the 1 % the task bends it
            assert rate == pytest.approx(target, rel=0.01), (rate, target, UNLIMITED.k_e * (R_MIN - d))
        else:  # C-C1 rises with it, at least as fast as its own row asks
            assert rate >= 0.99 * target, (rate, target)
    still = Controller(ROBOT, UNLIMITED, "I", backend=backend).step(q, _hold(q), Obstacles.empty()).qd
    assert float(np.abs(still).max()) < 1e-12


@pytest.mark.parametrize("backend", ["numpy", "kernel"])
def test_a_self_margin_recovers_only_while_an_obstacle_engages(backend, request):
    """Study start 86 (the forearm within r_min of the base O-A): no motion alone; with the still sphere beyond
    the tool (a_max from eq. 13 by hand) the pair's capsule gap opens at a_max k_e (r_min − d) (finite
    difference of the brute-force axis distance along q̇), to the 1 % the task bends it."""
    q = study_start(86)
    radius = 0.05
    centre = _still_sphere_near_the_wrist(q, 0.065, radius)
    a_max = _a_max(q, centre, radius)
    assert 0.1 < a_max < 0.5, a_max
    ctrl = Controller(ROBOT, UNLIMITED, "I", backend=_backend(backend, request))
    assert float(np.abs(ctrl.step(q, _hold(q), Obstacles.empty()).qd).max()) < 1e-12
    ctrl.reset()
    qd = ctrl.step(q, _hold(q), Obstacles.from_arrays([centre], radii=[radius])).qd
    m = ("self", 4, 0)
    d, h = _margin(q, m), 1e-6
    rate = (_margin(q + h * qd, m) - _margin(q - h * qd, m)) / (2.0 * h)
    assert rate == pytest.approx(a_max * UNLIMITED.k_e * (R_MIN - d), rel=0.01), rate


# --- an obstacle presses a link towards the table: the table is not entered ------------------------------

BAR_RADIUS, BAR_SPEED = 0.05, 0.45
#: A low UR5 (tests/test_review7.py): the forearm's capsule 3.3 cm above the table z = 0 (inside the floor's
#: hold), the wrist's 5.0 cm, the tool turned up.
Q_LOW = np.array([0.0, -0.15, 0.25, -3.1, -2.9, 0.0])


def _bar_through_the_table(backend: str, monkeypatch):
    """The low UR5 holding its pose while a bar (a capsule of radius 5 cm, 0.6 m long along y) comes down
    at 0.45 m/s from 0.45 m above 40 % of its forearm and on through the table (to z = −0.5 m): it cannot be
    avoided sideways, and pushes the forearm towards the table. Returns the run and the bar's axis height
    over time."""
    import cobot_avoidance.simulate as simulate_module
    from cobot_avoidance.scenarios import scenario_from_dict

    monkeypatch.setattr(simulate_module, "Controller", functools.partial(Controller, backend=backend))
    pts = ARM.points(Q_LOW)
    p = pts[4] + 0.4 * (pts[5] - pts[4])
    z0 = float(p[2]) + 0.45
    until = (z0 + 0.5) / BAR_SPEED
    sc = scenario_from_dict({"name": "press", "robot": "ur5", "duration": 1.2, "dt": 0.001,
                             "q0": Q_LOW.tolist(), "task": {"kind": "hold"}, "world": {"floor": 0.0},
                             "params": {"preset": "safe"},
                             "obstacles": [{"shape": "capsule", "a": [float(p[0]), float(p[1]) - 0.3, z0],
                                            "b": [float(p[0]), float(p[1]) + 0.3, z0], "radius": BAR_RADIUS,
                                            "velocity": [0.0, 0.0, -BAR_SPEED], "until": until}]})
    traj = simulate_module.simulate(sc, mode="I", robot=ROBOT, mesh_distance=False)
    return traj, lambda t: (p, z0 - BAR_SPEED * t)


def _bar_gap(q: np.ndarray, axis) -> float:
    """Least distance from the bar's capsule (axis along y through ``axis`` = (point, z)) to any movable
    segment's capsule at q, in [m], by brute force along both axes."""
    (p, z) = axis
    pts = ARM.points(q)
    t = np.linspace(0.0, 1.0, 401)[:, None]
    bar = np.array([p[0], p[1] - 0.3, z]) + t * np.array([0.0, 0.6, 0.0])
    best = np.inf
    for s, (i, j, joint) in enumerate(SEGMENTS):
        if joint == 0:
            continue
        u = pts[i] + t * (pts[j] - pts[i])
        d = float(np.sqrt(((u[:, None, :] - bar[None, :, :]) ** 2).sum(axis=2).min()))
        best = min(best, d - BAR_RADIUS - float(LINK_R[s]))
    return best


@pytest.mark.parametrize("backend", ["numpy", "kernel"])
def test_a_link_a_bar_presses_towards_the_table_does_not_enter_it(backend, request, monkeypatch):
    """Before the bar comes within the largest region (r_sup = 0.15 m of a capsule, by hand) the arm, inside the
    floor's hold, does not move at all; then the bar presses the forearm down (its floor distance falls: the
    margin is a weighted row, and the bar's row asks the link away from it) but neither the forearm's nor
    the wrist's capsule goes below the table top, nor any collision-mesh vertex (the campaign's ``table``)."""
    traj, axis = _bar_through_the_table(_backend(backend, request), monkeypatch)
    far = np.array([_bar_gap(q, axis(t)) >= SAFE.r_sup for q, t in zip(traj.q[::5], traj.t[::5])])
    rest = int(np.argmin(far)) * 5  # the first (sampled) step with the bar within the region
    assert rest > 300 and not far[-1]
    assert float(np.abs(traj.qd[:rest - 5]).max()) < 1e-9
    floor = np.array([[floor_distance(q, s) for s in (4, 5, 6, 7)] for q in traj.q[::5]])
    assert floor[0, 0] < R_MIN  # the forearm starts inside the hold
    assert floor[:, 0].min() < floor[0, 0] - 0.005  # the bar did press it down
    assert floor.min() >= 0.0, floor.min()
    assert min(lowest_mesh_point(q) for q in traj.q[::10]) > 0.0
