"""Controller invariants for any input (issue 5), property-based with hypothesis.

For random joint configurations (the UR5's wrist θ₅ = 0, elbow θ₃ = 0 and shoulder singularities,
values far outside ±2π), random obstacle sets (0 to 1 000 spheres, an obstacle exactly on a link
axis, inside a link, coincident obstacles, zero radius), random tasks, both presets and every mode:

* the command is finite;
* each |q̇ᵢ| ≤ θ̇max;
* the repulsion is on when a link is inside r_inf of an obstacle and off beyond r_sup, and it pushes
  a closest pair;
* the repulsive term never moves P_r towards the obstacle to first order: d̂_o · J_0p q̇_rep ≥ 0,
  and with the priority law at h = 1 (d_o ≤ r_min) neither does the whole command.

The oracles are independent of the controller's output (tests/oracles.py): the distances, P_r and
d̂_o are recomputed from the obstacle's centre and the segment (closest point, closed form), J_0p
from Pinocchio's WORLD joint Jacobian; for the paper law, q̇_rep is the command minus that of the
same controller without avoidance.

``test_step_invariants`` runs the profile's examples (tests/conftest.py: 150 by default);
``test_step_invariants_10k`` runs 10 000 and is marked slow.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from oracles import SEGMENTS, Arm, closest_on_segment, segment_distances

from cobot_avoidance import Controller, Obstacles, Params, Target
from cobot_avoidance.link_radii import link_radii
from cobot_avoidance.robot import Robot

ROBOT = Robot.load("ur5")
ARM = Arm(ROBOT)
RADII = link_radii(ROBOT)
STATUSES = {"ok", "avoiding", "saturated", "singular-damped", "joint-limit", "protective-stop"}  # q may be past a limit


def _shoulder_singularity() -> np.ndarray:
    """A configuration with the wrist on the shoulder's singular surface (σ_min < 1e-6), found
    by bisection on θ₂ of the sign of the wrist's distance to the base axis plane."""
    def sig(t2):
        q = np.array([0.0, t2, 1.0, -0.5, 1.0, 0.0])
        return float(np.linalg.svd(ROBOT.kinematics(q).ee_jacobian, compute_uv=False)[-1]), q

    grid = np.linspace(-np.pi, 0.0, 721)
    s = [sig(t)[0] for t in grid]
    k = int(np.argmin(s))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    for _ in range(80):  # golden-section on σ_min (unimodal near its zero)
        m1, m2 = lo + 0.382 * (hi - lo), lo + 0.618 * (hi - lo)
        if sig(m1)[0] < sig(m2)[0]:
            hi = m2
        else:
            lo = m1
    val, q = sig(0.5 * (lo + hi))
    assert val < 1e-6, val
    return q


SHOULDER_Q = _shoulder_singularity()
CONTROLLERS: dict = {}


def _params(name: str, **overrides) -> Params:
    """A preset, or ``"priority"``: the priority law from the capsules' surfaces (the safe preset
    before the smooth law), without acceleration limits. The floor and self-clearance pairs are off:
    these invariants are about the obstacles (random q put the arm through the floor or into itself,
    where those pairs rightly engage; tests/test_floor_self.py specifies them)."""
    if name == "priority":
        return Params(**{"link_radius": "capsule", "law": "priority", "saturation": "scale", **overrides})
    return Params.preset(name, **{"floor_height": None, "self_clearance": False, **overrides})


def controller(preset: str, mode: str, saturation: str, radius_speed: str) -> tuple[Controller, Controller]:
    """The controller of these settings, and its twin without avoidance (both reset)."""
    key = (preset, mode, saturation, radius_speed)
    if key not in CONTROLLERS:
        params = _params(preset, saturation=saturation, radius_speed=radius_speed)
        CONTROLLERS[key] = (Controller(ROBOT, params, mode), Controller(ROBOT, params, mode, avoidance=False))
    for c in CONTROLLERS[key]:
        c.reset()
    return CONTROLLERS[key]


angle = st.floats(-2 * np.pi, 2 * np.pi, allow_nan=False)


@st.composite
def configurations(draw):
    kind = draw(st.sampled_from(["random", "far", "wrist", "elbow", "shoulder", "straight-up"]))
    if kind == "far":
        return np.array(draw(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=6, max_size=6)))
    if kind == "shoulder":
        q = SHOULDER_Q.copy()
        q[0], q[5] = draw(angle), draw(angle)  # base and tool rotations keep the singularity
        return q
    if kind == "straight-up":
        return np.array([draw(angle), -np.pi / 2, 0.0, -np.pi / 2, 0.0, draw(angle)])
    q = np.array(draw(st.lists(angle, min_size=6, max_size=6)))
    if kind == "wrist":
        q[4] = draw(st.sampled_from([0.0, np.pi, -np.pi]))
    elif kind == "elbow":
        q[2] = draw(st.sampled_from([0.0, np.pi]))
    return q


@st.composite
def obstacle_sets(draw, q):
    n = draw(st.one_of(st.integers(0, 4), st.integers(5, 60), st.just(1000)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    kin = ROBOT.kinematics(q)
    centre = kin.points.mean(axis=0)
    pos = centre + rng.uniform(-0.8, 0.8, (n, 3))
    vel = rng.normal(0.0, 0.5, (n, 3)) * (rng.random((n, 1)) < 0.6)
    rad = rng.uniform(0.0, 0.12, n) * (rng.random(n) < 0.9)  # a tenth of them with zero radius
    specials = draw(st.lists(st.sampled_from(["on-axis", "inside", "coincident", "zero-radius", "at-point"]),
                             max_size=4))
    a, b = ROBOT.segment_endpoints
    extra_p, extra_v, extra_r = [], [], []
    for kind in specials:
        s = int(rng.integers(0, 8))
        x = float(rng.uniform())
        on = kin.points[a[s]] + x * (kin.points[b[s]] - kin.points[a[s]])
        if kind == "on-axis":
            p = on
        elif kind == "at-point":
            p = kin.points[int(rng.integers(0, 9))].copy()
        elif kind == "inside":
            off = rng.normal(size=3)
            p = on + off / np.linalg.norm(off) * rng.uniform(0.0, RADII[s])
        elif kind == "coincident" and (n or extra_p):
            p = (pos[0] if n else extra_p[0]).copy()
        else:
            p = on + rng.normal(0.0, 0.05, 3)
        extra_p.append(p)
        extra_v.append(rng.normal(0.0, 0.5, 3))
        extra_r.append(0.0 if kind == "zero-radius" else float(rng.uniform(0.0, 0.1)))
    if extra_p:
        pos = np.vstack([pos, extra_p])
        vel = np.vstack([vel, extra_v])
        rad = np.concatenate([rad, extra_r])
        if "coincident" in specials and len(pos) > 1:  # and a full duplicate of one obstacle
            pos, vel, rad = np.vstack([pos, pos[-1]]), np.vstack([vel, vel[-1]]), np.append(rad, rad[-1])
    return Obstacles(pos, vel, rad)


@st.composite
def cases(draw):
    q = draw(configurations())
    obstacles = draw(obstacle_sets(q))
    pose = ROBOT.ee_pose(q)
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    dp = rng.normal(0.0, 0.1, 3) * draw(st.booleans())
    R = pose.rotation @ pin.exp3(rng.normal(0.0, 0.5, 3) * draw(st.booleans()))
    v = rng.normal(0.0, 0.3, 3) * draw(st.booleans())
    w = rng.normal(0.0, 0.5, 3) * draw(st.booleans())
    target = Target(pose.translation + dp, R, v, w)
    params = (draw(st.sampled_from(["paper", "priority", "safe"])), draw(st.sampled_from(["I", "II", "III"])),
              draw(st.sampled_from(["clip", "scale"])), draw(st.sampled_from(["obstacle", "relative"])))
    last = rng.uniform(-np.pi, np.pi, 6)
    return q, target, obstacles, params, last


def _repulsion(ctrl: Controller, twin: Controller, res, q, target, obstacles) -> np.ndarray | None:
    """The repulsive term q̇_rep of the step just made, in [rad/s].

    Paper law: q̇ is CLIK plus the perturbation (eq. 11), so q̇_rep is the unsaturated command
    minus that of the same controller with the avoidance off. Priority law: the terms do not add
    up that way; its own q̇_rep (``last_repulsion``) is used.
    """
    if ctrl.params.law == "paper":
        return res.qd_unsaturated - twin.step(q, target, obstacles).qd_unsaturated
    return getattr(ctrl, "last_repulsion", None)


def check_invariants(case) -> None:
    q, target, obstacles, (preset, mode, saturation, radius_speed), last = case
    ctrl, twin = controller(preset, mode, saturation, radius_speed)
    ctrl.last_qd = twin.last_qd = last
    res = ctrl.step(q, target, obstacles)
    p = ctrl.params
    assert np.isfinite(res.qd).all()
    assert np.max(np.abs(res.qd)) <= p.qd_max
    assert res.status in STATUSES and res.status != "protective-stop"  # all inputs here are valid
    if not len(obstacles):
        assert res.activation == 0.0
        return
    # Distances recomputed here: from each link's axis (paper) or its fitted capsule's surface (safe).
    points = ARM.points(q)
    d = segment_distances(points, obstacles.positions, obstacles.radii, RADII if p.link_radius == "capsule" else None)
    d_min = float(d[1:].min())  # O-A, the fixed base, is never pushed
    if d_min < p.r_inf - 1e-9:  # r ≥ r_inf for any speed (Fig. 4a)
        assert res.activation > 0.0, d_min
    if d_min >= p.r_sup + 1e-9:  # r ≤ r_sup
        assert res.activation == 0.0, d_min
    if res.activation <= 0.0:
        return
    s, m = res.pair.segment, res.pair.obstacle
    assert s >= 1 and d[s, m] == pytest.approx(d_min, abs=1e-9)  # the pushed pair is a closest one
    i, j, joint = SEGMENTS[s]
    centre = obstacles.positions[m]
    p_r, _ = closest_on_segment(points[i], points[j], centre)
    v = p_r - centre
    if np.linalg.norm(v) < 1e-6:  # the centre on the axis: no direction from the geometry
        return
    n = v / np.linalg.norm(v)  # d̂_o from the obstacle's centre and the segment, not from the result
    J_P = ARM.point_jacobian(q, joint, p_r)
    if p.law == "smooth":
        _check_damper(ctrl, res, q, obstacles, d, s, m, n, J_P, mode)
        return
    rep = _repulsion(ctrl, twin, res, q, target, obstacles)
    if rep is not None:
        scale = 1.0 + np.linalg.norm(J_P) * np.linalg.norm(rep)
        normal_speed = float(n @ (J_P @ rep))
        assert normal_speed >= -1e-9 * scale, (normal_speed, res.pair)
    if p.law == "priority" and d[s, m] <= p.r_min:  # h = 1: the whole command obeys the repulsion
        qd = res.qd_unsaturated
        assert float(n @ (J_P @ qd)) >= -1e-9 * (1.0 + np.linalg.norm(J_P) * np.linalg.norm(qd))


def _hold(speed: float, p: Params) -> float:
    """The smooth law's hold distance (laws.hold_distance), written out again from its docstring."""
    return p.r_min * min(1.0, max(0.0, (speed - p.v_inf) / (p.v_sup - p.v_inf)))


def _check_damper(ctrl, res, q, obstacles, d, s, m, n, J_P, mode) -> None:
    """The smooth law's row, for a lone fully active pair in mode I (no other row to compromise with):
    P_r's normal speed under the law's command is at least the obstacle's approach speed less
    k_e·(d − d_hold), as far as the joints can brake it, up to the 1/W the task may bend it by."""
    p = ctrl.params
    others = np.delete(d[1:].ravel(), (s - 1) * d.shape[1] + m)
    qd = res.qd_unsaturated
    if mode != "I" or d[s, m] > p.r_min or (others.size and others.min() < p.r_sup) or \
            np.max(np.abs(qd)) >= p.qd_max - 1e-9 or res.pair.x in (0.0, 1.0):
        return
    v_o = obstacles.velocities[m]
    gap = d[s, m] - _hold(float(np.linalg.norm(v_o)), p)
    if gap < 0.0:  # inside the hold distance the target grows with the braking curve: only its sign here
        need = float(n @ v_o)
    else:
        need = float(n @ v_o) - p.k_e * gap  # the linear law bounds the shaped one from below
    normal_speed = float(n @ (J_P @ qd))
    assert normal_speed >= need - 1e-3 * (1.0 + np.linalg.norm(J_P) * np.linalg.norm(qd)), (normal_speed, need)


@given(cases())
def test_step_invariants(case):
    check_invariants(case)


@pytest.mark.slow
@settings(max_examples=10_000, deadline=None)
@given(cases())
def test_step_invariants_10k(case):
    check_invariants(case)


def test_shoulder_singularity_is_one():
    s = np.linalg.svd(ROBOT.kinematics(SHOULDER_Q).ee_jacobian, compute_uv=False)
    assert s[-1] < 1e-6 and s[-2] > 1e-3  # rank 5: a single singular direction
    assert abs(SHOULDER_Q[2]) > 0.5 and abs(SHOULDER_Q[4]) > 0.5  # neither elbow nor wrist


@pytest.mark.parametrize("preset", ["paper", "safe"])
@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_obstacle_centre_exactly_on_the_axis_is_pushed_off(preset, mode, q0):
    """No direction from the geometry: the fallback perpendicular still gives a finite push away."""
    kin = ROBOT.kinematics(q0)
    mid = 0.5 * (kin.points[4] + kin.points[5])  # forearm C1-D
    ctrl = Controller(ROBOT, Params.preset(preset), mode)
    pose = ROBOT.ee_pose(q0)
    target, obstacle = Target.hold(pose.translation, pose.rotation), Obstacles.from_arrays(mid, None, 0.0)
    res = ctrl.step(q0, target, obstacle)
    assert res.status == "avoiding" and np.isfinite(res.qd).all()
    assert np.linalg.norm(res.pair.direction) == pytest.approx(1.0)
    # pushed off within 50 ms: the forearm's axis (by the oracle's projection) moves away from the centre
    # (the safe law's first command is within one period's acceleration of rest, so look a little later)
    q = q0.copy()
    for _ in range(50):
        q = q + ctrl.step(q, target, obstacle).qd * ctrl.params.dt
    kin1 = ROBOT.kinematics(q)
    foot, _ = closest_on_segment(kin1.points[4], kin1.points[5], mid)
    assert np.linalg.norm(foot - mid) > 1e-3
