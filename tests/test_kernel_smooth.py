"""The compiled step runs the `safe` preset: the smooth law and the acceleration/jerk limits (issue 13).

* the compiled step equals the numpy step on random states, obstacle mixes, modes and limits;
* both stop taking rows at the static capacity layout.SMOOTH_MAX_PAIRS the same way (an oracle: the
  pairs the cap drops do not change the command);
* both commands are the minimiser of the smooth law's problem, with its rows rebuilt here from
  tests/oracles.py (Pinocchio on a Data of its own, the paper's formulas), checked by the optimality
  conditions: an oracle that shares no code with either backend;
* both limits stages reach a constant target in the minimum time a jerk-limited profile allows;
* a whole `fixed-pose` run with the safe preset gives the same trajectory on both backends.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import os

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target, laws, layout
from cobot_avoidance.controller import (OUT_ACTIVATION, OUT_CYCLE_TIME, OUT_DIRECTION, OUT_DISTANCE, OUT_ENGAGED,
                                        OUT_HELD, OUT_JOINT_LIMITED, OUT_LIMITED,
                                        OUT_OBSTACLE, OUT_OVERRUN, OUT_POINT, OUT_QD, OUT_QD_RAW, OUT_QDD, OUT_RADIUS,
                                        OUT_SATURATED, OUT_SEGMENT, OUT_SIGMA_MIN, OUT_SIZE, OUT_WITNESS, OUT_X,
                                        _kernel_for)
from cobot_avoidance.obstacles import Box, Capsule, Sphere

from oracles import SEGMENTS, Arm, activation, closest_on_segment, damping, segment_distances, smooth_gradient

ROBOT = Robot.load("ur5")
ARM = Arm(ROBOT)
Q0 = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])


pytestmark = pytest.mark.usefixtures("kernel_built")


#: The parameter sets compared: the safe preset; its smooth law without limits; its law with the
#: acceleration limit only (no jerk limit: the other branch of limits.track); the paper's law with the
#: robot's limits (the compiled limits stage after the paper's saturation).
VARIANTS = {
    "safe": {},
    "smooth-no-limits": {"qdd_max": None, "qddd_max": None},
    "safe-accel-only": {"qddd_max": None},
    "paper-with-limits": None,
    "safe-task-yield": {"task_yield": True},  # the task's feedback yielding to the obstacles (laws.yielding_task)
}


#: The safe preset's law, radii and limits without its floor and self-clearance pairs (floor_height,
#: self_clearance): the obstacle scenes of this module (the pairs with the floor and the arm's own links
#: are compared below, test_kernel_matches_numpy_near_the_floor_and_folded).
NO_ENVIRONMENT = {"floor_height": None, "self_clearance": False}


def safe_params(**overrides) -> Params:
    """Params.preset("safe") without its floor and self pairs (:data:`NO_ENVIRONMENT`), with ``overrides``."""
    return Params.preset("safe", **{**NO_ENVIRONMENT, **overrides})


def _params(variant: str, radius_speed: str) -> Params:
    if VARIANTS[variant] is None:
        return Params(qdd_max="robot", qddd_max="robot", radius_speed=radius_speed, saturation="scale")
    return safe_params(radius_speed=radius_speed, **VARIANTS[variant])


@functools.lru_cache(maxsize=None)
def _pair(variant: str, mode: str, radius_speed: str, avoidance: bool) -> tuple[Controller, Controller]:
    p = _params(variant, radius_speed)
    return (Controller(ROBOT, p, mode, avoidance, backend="kernel"),
            Controller(ROBOT, p, mode, avoidance, backend="numpy"))


def _last(qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """A previous result vector: its command and acceleration feed the ramp and the limits stage."""
    out = np.zeros(OUT_SIZE)
    out[OUT_QD:OUT_QD + 6] = qd
    out[OUT_QDD:OUT_QDD + 6] = qdd
    return out


def _on_axis(pts: np.ndarray, rng) -> np.ndarray:
    """A point exactly on a random movable segment's axis."""
    i, j, _ = SEGMENTS[rng.integers(1, len(SEGMENTS))]
    return pts[i] + rng.uniform(0.0, 1.0) * (pts[j] - pts[i])


def _near(pts: np.ndarray, rng, spread: float) -> np.ndarray:
    """A point within ``spread`` of a random movable segment's axis (sometimes exactly on it)."""
    p = _on_axis(pts, rng)
    return p if rng.random() < 0.15 else p + rng.normal(0.0, spread, 3)


def _velocity(rng, scale=0.4) -> np.ndarray:
    return rng.normal(0.0, scale, 3) * (rng.random() < 0.6)


@st.composite
def states(draw):
    """A configuration, a target offset from the pose there, 0-60 spheres, capsules and boxes around
    the arm (some inside the links' capsules, some centred exactly on an axis), a previous command."""
    q = np.array(draw(st.lists(st.floats(-2 * np.pi, 2 * np.pi), min_size=6, max_size=6)))
    n_sph, n_cap, n_box = draw(st.integers(0, 40)), draw(st.integers(0, 12)), draw(st.integers(0, 8))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    pts = ARM.points(q)
    shapes = []
    for _ in range(n_sph):
        shapes.append(Sphere(_near(pts, rng, 0.15), float(rng.uniform(0.0, 0.1)), _velocity(rng)))
    for _ in range(n_cap):
        a = _near(pts, rng, 0.15)
        b = _on_axis(pts, rng) if rng.random() < 0.2 else a + rng.normal(0.0, 0.2, 3)
        va = _velocity(rng)
        shapes.append(Capsule(a, b, float(rng.uniform(0.0, 0.08)), va, va + _velocity(rng, 0.2)))
    for _ in range(n_box):
        shapes.append(Box(_near(pts, rng, 0.2), rng.uniform(0.01, 0.15, 3), rng.uniform(-np.pi, np.pi, 3),
                          _velocity(rng), _velocity(rng, 1.0)))
    rng.shuffle(shapes)
    dp = rng.normal(0.0, 0.05, 3)
    dv = rng.normal(0.0, 0.2, 3) * draw(st.booleans())
    w = rng.normal(0.0, 0.3, 3) * draw(st.booleans())
    last = _last(rng.uniform(-3.0, 3.0, 6) * draw(st.booleans()), rng.uniform(-40.0, 40.0, 6) * draw(st.booleans()))
    return q, Obstacles.of(shapes), dp, dv, w, last


# Compared to 1e-9 (relative to max(1, |value|)) like tests/test_kernel.py, with the same exceptions
# (σ_min's eigenvalue accuracy, the wall time) and two more:
# * the acceleration q̈ = (q̇ − q̇_prev)/dt divides the command's rounding by dt, so it is compared as
#   the velocity increment q̈·dt [rad/s], to the same 1e-9 as q̇ itself;
# * the closest pair is an argmin: where two pairs are as close (to 1e-12 m) either is right. At a shared
#   control point (x = 1 on one segment, x = 0 on the next) only x differs. Elsewhere (an obstacle whose
#   core crosses two link axes) the pair's own fields differ (obstacle, x, P_r, P_o, d̂_o, r, the law's engaged
#   pair), and so does
#   the paper law's command, which acts on that pair alone, and everything that follows from the command (the
#   joints the position limits then changed, the bounds the solve ended at); the smooth law's does not (every
#   pair is a row).
FIELDS = [i for i in range(OUT_SIZE) if i not in (OUT_SEGMENT, OUT_SIGMA_MIN, OUT_CYCLE_TIME, OUT_OVERRUN)]
QDD = slice(OUT_QDD, OUT_QDD + 6)
PAIR_FIELDS = {OUT_OBSTACLE, OUT_X, OUT_RADIUS, OUT_ENGAGED, *range(OUT_POINT, OUT_POINT + 3),
               *range(OUT_WITNESS, OUT_WITNESS + 3), *range(OUT_DIRECTION, OUT_DIRECTION + 3)}
COMMAND_FIELDS = {OUT_SATURATED, OUT_LIMITED, OUT_ACTIVATION, *range(OUT_QD, OUT_QD + 7),
                  *range(OUT_QD_RAW, OUT_QD_RAW + 7), *range(OUT_QDD, OUT_QDD + 7)}
#: What a different command changes besides itself: which joints the position limits then held, and at which
#: bounds the solve ended (bit masks: compared exactly, never against the reference's floor).
FOLLOWS_COMMAND = COMMAND_FIELDS | {OUT_JOINT_LIMITED, OUT_HELD}


def _compared(a: np.ndarray, b: np.ndarray, dt: float, command_follows_pair: bool) -> tuple[list[int], np.ndarray,
                                                                                          np.ndarray, np.ndarray]:
    """The fields to compare, both vectors (q̈ as q̈·dt) and the scale of each field."""
    a, b = a.copy(), b.copy()
    a[QDD] *= dt
    b[QDD] *= dt
    finite = np.isfinite(b)
    assert np.array_equal(finite, np.isfinite(a))
    scale = np.where(finite, np.maximum(1.0, np.abs(np.where(finite, b, 0.0))), 1.0)
    skip: set[int] = set()
    if a[OUT_SEGMENT] != b[OUT_SEGMENT] or a[OUT_OBSTACLE] != b[OUT_OBSTACLE]:
        assert abs(a[OUT_DISTANCE] - b[OUT_DISTANCE]) <= 1e-12  # a tie of the argmin, nothing else
        lo, hi = (a, b) if a[OUT_SEGMENT] < b[OUT_SEGMENT] else (b, a)
        shared = (a[OUT_OBSTACLE] == b[OUT_OBSTACLE] and hi[OUT_SEGMENT] - lo[OUT_SEGMENT] == 1
                  and lo[OUT_X] == 1.0 and hi[OUT_X] == 0.0)
        skip = {OUT_X} if shared else PAIR_FIELDS | (FOLLOWS_COMMAND if command_follows_pair else set())
    return [i for i in FIELDS if finite[i] and i not in skip], a, b, scale


def assert_same_step(a: np.ndarray, b: np.ndarray, dt: float, command_follows_pair: bool, floor=None) -> None:
    """a equals b to 1e-9 (module comment); where ``floor`` (a callable) is given and the command
    differs by more, the command fields to 4x the floor it returns instead."""
    f, a, b, scale = _compared(a, b, dt, command_follows_pair)
    tol = np.full(OUT_SIZE, 1e-9)
    if floor is not None and np.any(np.abs(a[f] - b[f]) / scale[f] > 1e-9):
        noise = floor()
        command = sorted(COMMAND_FIELDS)
        assert noise[command].max() < 1e-6  # the reference itself is sound
        tol[command] = np.maximum(1e-9, 4.0 * noise[command] / scale[command])
    np.testing.assert_array_less(np.abs(a[f] - b[f]) / scale[f], tol[f] + 1e-300)
    assert abs(a[OUT_SIGMA_MIN] - b[OUT_SIGMA_MIN]) < 1e-7


def _perturbed(q: np.ndarray, obstacles: Obstacles, rng, rel: float = 1e-15) -> tuple[np.ndarray, Obstacles]:
    """q and the obstacles moved by ``rel`` of their size: the level at which the two backends' own
    computations (kinematics, distances) already differ."""
    def jig(x):
        return x + rel * np.maximum(1.0, np.abs(x)) * rng.standard_normal(x.shape)

    o = obstacles
    boxes = o.boxes if o.boxes is None else dataclasses.replace(o.boxes, centres=jig(o.boxes.centres))
    return jig(q), Obstacles(jig(o.positions), o.velocities, o.radii, o.stamp,
                             None if o.ends is None else jig(o.ends), o.end_velocities, boxes, o.kinds)


def reference_floor(ctrl: Controller, q, target, obstacles, last, trials: int = 4) -> np.ndarray:
    """Per field, how far the numpy reference's result moves when its inputs move by 1e-15 (q̈ as q̈·dt):
    the part of a difference that the state's own conditioning explains (a least-squares problem whose
    rows conflict has a solution sensitive as cond(M)²·residual; an obstacle end exactly on a link axis
    leaves P_r's closest-point branch to rounding)."""
    rng = np.random.default_rng(0)
    ctrl._last = last.copy()
    base = ctrl.step(q, target, obstacles).out.copy()
    spread = np.zeros(OUT_SIZE)
    for _ in range(trials):
        qp, op = _perturbed(q, obstacles, rng)
        ctrl._last = last.copy()
        out = ctrl.step(qp, target, op).out
        spread = np.maximum(spread, np.nan_to_num(np.abs(out - base), nan=0.0, posinf=0.0))
    spread[QDD] *= ctrl.params.dt
    return spread


#: Examples of the main comparison; KERNEL_SMOOTH_EXAMPLES=3000 searches longer (5 x 3000 seeds ran clean).
EXAMPLES = int(os.environ.get("KERNEL_SMOOTH_EXAMPLES", "300"))


@settings(max_examples=EXAMPLES, deadline=None, print_blob=True)
@given(states(), st.sampled_from(list(VARIANTS)), st.sampled_from(["I", "II", "III"]),
       st.sampled_from(["obstacle", "relative"]), st.booleans())
def test_kernel_matches_numpy_for_the_smooth_law_and_the_limits(state, variant, mode, radius_speed, avoidance):
    """Every field of the result vector, as the module comment above says; the hypothesis statistics
    (--hypothesis-show-statistics) tell how often the reference's floor was needed (0.03-0.13 %)."""
    q, obstacles, dp, dv, w, last = state
    fast, plain = _pair(variant, mode, radius_speed, avoidance)
    assert fast.backend == "kernel" and plain.backend == "numpy"
    p, R = ARM.ee_pose(q)
    target = Target(p + dp, R, dv, w)
    fast._last, plain._last = last.copy(), last.copy()
    a = fast.step(q, target, obstacles).out
    b = plain.step(q, target, obstacles).out
    used = []

    def floor():
        used.append(True)
        return reference_floor(plain, q, target, obstacles, last)

    assert_same_step(a, b, fast.params.dt, fast.params.law == "paper" and avoidance, floor)
    event("compared to the reference's floor" if used else "compared to 1e-9")
    assert np.all(np.abs(a[OUT_QD:OUT_QD + 6]) <= np.pi + 1e-12)


# -- the row capacity (layout.SMOOTH_MAX_PAIRS), with an oracle: the pairs it drops change nothing ---------

SAFE = safe_params(qdd_max=None, qddd_max=None)  # the law's command is the command sent
FOREARM = 4  # segment C1-D, carried by joint 3, horizontal at Q0


def _forearm_points(n: int, d_lo: float, d_hi: float, seed: int) -> Obstacles:
    """n points whose distance from the forearm's capsule surface is in [d_lo, d_hi] m, farther than r_sup
    from every other movable link's capsule (oracles.segment_distances), so that each engages exactly one
    (segment, obstacle) pair, moving straight at the forearm's axis at 0.6 m/s (above v_sup: the damper
    rows of the ones within r_min ask P_r to move away, so they are active)."""
    rng = np.random.default_rng(seed)
    pts = ARM.points(Q0)
    i, j, _ = SEGMENTS[FOREARM]
    link_r = Controller(ROBOT, SAFE, "I", backend="numpy")._link_r  # the fitted radii, taken as given
    a, axis = pts[i], pts[j] - pts[i]
    u = np.cross(axis, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    w = np.cross(axis / np.linalg.norm(axis), u)
    found, towards = [], []
    while len(found) < n:
        th = rng.uniform(0.0, 2.0 * np.pi)
        normal = np.cos(th) * u + np.sin(th) * w
        p = a + rng.uniform(0.3, 0.7) * axis + (link_r[FOREARM] + rng.uniform(d_lo, d_hi)) * normal
        d = segment_distances(pts, p[None], 0.0, link_r)[:, 0]
        others = np.delete(d, [0, FOREARM])  # the base (segment 0) is never pushed
        if others.min() > SAFE.r_sup:
            found.append(p)
            towards.append(-0.6 * normal)
    return Obstacles.from_points(np.array(found), 0.0, np.array(towards))


def _command(backend: str, mode: str, obstacles: Obstacles) -> np.ndarray:
    ctrl = Controller(ROBOT, SAFE, mode, backend=backend)
    p, R = ARM.ee_pose(Q0)
    return ctrl.step(Q0, Target.hold(p + [0.0, 0.03, 0.0], R), obstacles).qd_unsaturated.copy()


def _subset(obstacles: Obstacles, index) -> Obstacles:
    return Obstacles.from_points(obstacles.positions[index], 0.0, obstacles.velocities[index])


@pytest.mark.parametrize("mode", ["I", "II"])
def test_beyond_the_capacity_the_weakest_pairs_are_dropped_and_change_nothing(mode):
    """64 points within r_min of the forearm (a_v = 1) and 30 farther (0 < a_v < 1): the law takes the
    64 strongest, so the 30 weaker ones change nothing, on both backends; below the capacity they do."""
    assert layout.SMOOTH_MAX_PAIRS == 64
    strong = _forearm_points(64, 0.0, SAFE.r_min - 0.005, seed=1)
    weak = _forearm_points(30, SAFE.r_min + 0.005, 0.075, seed=2)
    cloud = _subset(strong + weak, np.r_[64:79, 0:64, 79:94])  # weak ones before and after the strong ones
    fewer = _subset(strong + weak, np.r_[0:40, 64:94])  # 70 pairs, 40 strong: 24 of the weak ones are rows
    for backend in ("kernel", "numpy"):
        np.testing.assert_allclose(_command(backend, mode, cloud), _command(backend, mode, strong), atol=1e-12)
        forty = _command(backend, mode, _subset(strong, np.r_[0:40]))
        assert np.abs(_command(backend, mode, fewer) - forty).max() > 1e-6
    np.testing.assert_allclose(_command("kernel", mode, cloud), _command("numpy", mode, cloud), atol=1e-9)


def test_among_equal_activations_the_lower_obstacle_indices_are_kept():
    """80 points all within r_min (a_v = 1 for all, one segment): the 64 of lowest index are the rows."""
    cloud = _forearm_points(80, 0.0, SAFE.r_min - 0.005, seed=3)
    for backend in ("kernel", "numpy"):
        first = _command(backend, "I", _subset(cloud, np.r_[0:64]))
        np.testing.assert_allclose(_command(backend, "I", cloud), first, atol=1e-12)
        assert np.abs(_command(backend, "I", _subset(cloud, np.r_[16:80])) - first).max() > 1e-6


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["I", "II", "III"]), st.sampled_from(list(VARIANTS)[:3]))
def test_kernel_matches_numpy_on_point_clouds_beyond_the_capacity(seed, mode, variant):
    """A few hundred points around the arm (hundreds of engaged pairs): both take the same 64 rows."""
    rng = np.random.default_rng(seed)
    q = Q0 + rng.normal(0.0, 0.3, 6)
    pts = ARM.points(q)
    cloud = np.array([_near(pts, rng, 0.12) for _ in range(int(rng.integers(100, 400)))])
    obstacles = Obstacles.from_points(cloud, float(rng.uniform(0.0, 0.02)), rng.normal(0.0, 0.2, (len(cloud), 3)))
    fast, plain = _pair(variant, mode, "obstacle", True)
    p, R = ARM.ee_pose(q)
    target = Target(p + rng.normal(0.0, 0.03, 3), R)
    last = _last(rng.uniform(-1.0, 1.0, 6), rng.uniform(-20.0, 20.0, 6))
    fast._last, plain._last = last.copy(), last.copy()
    a = fast.step(q, target, obstacles).out
    b = plain.step(q, target, obstacles).out
    engaged = [c for c in plain._pairs(ROBOT.kinematics(q), obstacles, SAFE.r_sup) if c.activation > 0]
    event(f"{'more' if len(engaged) > 64 else 'at most'} than 64 engaged pairs")
    assert_same_step(a, b, fast.params.dt, False, lambda: reference_floor(plain, q, target, obstacles, last))


# -- an oracle of the whole smooth step: its command minimises the law's problem ---------------------------

W = 1e4  # the weight of a fully active row against the task (laws.py's module docstring)


def _oracle_problem(q, target, obstacles_at, link_r, mode: str, params: Params | None = None):
    """The smooth law's problem rebuilt from tests/oracles.py: still spheres only (approach speed 0,
    hold distance 0, r = r_inf), no acceleration limits (K e and k_e d unshaped). Returns the rows
    (A, b, w, one_sided), J, the task's rhs and λ²."""
    SAFE_ = SAFE if params is None else params
    pts = ARM.points(q)
    rows, targets, weights, ineq = [], [], [], []
    top = 0.0
    for centre, radius in obstacles_at:
        for s, (i, j, joint) in enumerate(SEGMENTS):
            if joint == 0:
                continue
            p_r, _ = closest_on_segment(pts[i], pts[j], centre)
            dist = float(np.linalg.norm(p_r - centre))
            d = dist - radius - link_r[s]
            a_v = activation(d, SAFE.r_inf, SAFE.r_min)
            if d >= SAFE.r_sup or a_v <= 0.0:
                continue
            n = (p_r - centre) / dist
            J0p = ARM.point_jacobian(q, joint, p_r)
            assert np.linalg.norm(n @ J0p) / np.linalg.norm(J0p) >= 0.05  # not blocked: no escape row
            rows.append(n @ J0p)
            targets.append(-SAFE.k_e * d)  # 0 - sign(d) k_e |d|: the damper of a still obstacle
            weights.append(W * a_v)
            ineq.append(True)
            top = max(top, a_v)
    J = ARM.ee_jacobian(q)
    p, _ = ARM.ee_pose(q)
    rhs = np.concatenate([target.linear_velocity + SAFE.k_e * (target.position - p), np.zeros(3)])  # R_d = R
    if SAFE_.task_yield:  # the feedback yields by min(1, G a), a the largest obstacle activation (none is a fixture)
        ff = np.concatenate([target.linear_velocity, np.zeros(3)])
        rhs = ff + (1.0 - min(1.0, layout.TASK_YIELD_GAIN * top)) * (rhs - ff)
    held = {"I": 0, "II": 2, "III": 3}[mode]
    for k in range(held):
        rows.append(J[3 + k])
        targets.append(rhs[3 + k])
        weights.append(layout.ORIENTATION_WEIGHT * W * top)  # the held rotations, below the repulsion
        ineq.append(False)
    lam2 = damping(float(np.linalg.svd(J, compute_uv=False)[-1]))
    return np.array(rows), np.array(targets), np.array(weights), np.array(ineq), J, rhs, lam2


@pytest.mark.parametrize("backend", ["kernel", "numpy"])
@pytest.mark.parametrize("mode", ["I", "II", "III"])
@pytest.mark.parametrize("pull, task_yield", [(0.02, True), (0.02, False), (0.6, False)],
                         ids=["within-bounds", "within-bounds-no-yield", "a-bound-active"])
def test_the_smooth_command_minimises_the_laws_problem(backend, mode, pull, task_yield):
    """KKT conditions of min f(q̇) s.t. |q̇_j| ≤ θ̇max, f rebuilt by the oracles: ∇f_j = 0 on free joints,
    ∇f_j ≤ 0 at +θ̇max and ≥ 0 at −θ̇max. f is strictly convex, so this is the one minimiser. With the
    yielding task (the preset's) the sphere within r_min (a = 1) takes the task's feedback away; the
    bound-active case pulls the end-effector 0.6 m without it, so that the pull reaches a joint's bound."""
    params = dataclasses.replace(SAFE, task_yield=task_yield)
    pts = ARM.points(Q0)
    ctrl = Controller(ROBOT, params, mode, backend=backend)
    link_r = ctrl._link_r
    up = np.array([0.0, 0.0, 1.0])
    fore = pts[SEGMENTS[FOREARM][0]] + 0.5 * (pts[SEGMENTS[FOREARM][1]] - pts[SEGMENTS[FOREARM][0]])
    wrist = pts[SEGMENTS[5][0]] + 0.5 * (pts[SEGMENTS[5][1]] - pts[SEGMENTS[5][0]])
    spheres = [(fore + up * (0.03 + link_r[FOREARM] + 0.07), 0.03),   # r_min < d = 0.07 < r_inf: 0 < a_v < 1
               (wrist - np.array([0.0, 1.0, 0.0]) * (0.02 + link_r[5] + 0.03), 0.02)]  # d = 0.03 < r_min
    p, R = ARM.ee_pose(Q0)
    target = Target.hold(p + np.array([pull, 0.0, 0.0]), R)
    obstacles = Obstacles.from_arrays([c for c, _ in spheres], radii=[r for _, r in spheres])
    res = ctrl.step(Q0, target, obstacles)
    A, b, w, one_sided, J, rhs, lam2 = _oracle_problem(Q0, target, spheres, link_r, mode, params)
    assert len(A) >= 2 and res.activation == pytest.approx(w[:2].max() / W, rel=1e-12)
    qd = res.qd_unsaturated
    g = smooth_gradient(qd, A, b, w, one_sided, J, rhs, lam2)
    scale = np.abs(A.T * w).sum(axis=1) + 1.0
    at_hi, at_lo = qd >= np.pi - 1e-12, qd <= -np.pi + 1e-12
    free = ~(at_hi | at_lo)
    np.testing.assert_allclose(g[free] / scale[free], 0.0, atol=1e-9)
    assert np.all(g[at_hi] <= 1e-9 * scale[at_hi]) and np.all(g[at_lo] >= -1e-9 * scale[at_lo])
    assert res.saturated == bool((at_hi | at_lo).any()) == (pull > 0.1)


# -- the limits stage against the jerk-limited minimum time ----------------------------------------------

def _minimum_time(dv: float, a_max: float, j_max: float) -> float:
    """The shortest rest-to-rest change of velocity by dv under |a| ≤ a_max, |ȧ| ≤ j_max, in [s]: a
    trapezoidal acceleration if it reaches a_max, else a triangular one."""
    dv = abs(dv)
    return dv / a_max + a_max / j_max if dv >= a_max**2 / j_max else 2.0 * np.sqrt(dv / j_max)


@pytest.mark.parametrize("backend", ["kernel", "numpy"])
def test_the_limits_stage_reaches_a_constant_target_in_the_minimum_time_within_the_limits(backend):
    """The arm held at Q0 with a constant law command (CLIK alone, no obstacle): each joint's command goes
    from rest to it within |q̈| ≤ qdd_max and |q⃛| ≤ qddd_max, without overshoot, never sooner than the
    minimum time T of a rest-to-rest jerk-limited profile, within 0.1 % of it by T + 2 periods, and onto it
    (to 1e-12 rad/s) by T + 5 periods (the per-step landing rule converges geometrically at the end)."""
    params = safe_params()
    ctrl = Controller(ROBOT, params, "I", backend=backend)
    p, R = ARM.ee_pose(Q0)
    target = Target.hold(p + np.array([0.01, -0.02, 0.015]), R)
    dt, a_max, j_max = params.dt, ctrl._qdd_max, ctrl._qddd_max
    goal = ctrl.step(Q0, target, Obstacles.empty()).qd_unsaturated.copy()
    moving = np.abs(goal) > 1e-3  # (joint 5 is at rest in this pose's CLIK command)
    assert np.all(np.abs(goal) < np.pi) and moving.sum() >= 5
    ctrl.reset()
    qd, qdd = [np.zeros(6)], [np.zeros(6)]
    near, onto = np.full(6, -1), np.full(6, -1)
    for k in range(1, 400):
        res = ctrl.step(Q0, target, Obstacles.empty())
        np.testing.assert_allclose(res.qd_unsaturated, goal, atol=1e-12)
        qd.append(res.qd.copy())
        qdd.append(res.qdd.copy())
        near = np.where((near < 0) & (np.abs(res.qd - goal) <= 1e-3 * np.abs(goal)), k, near)
        onto = np.where((onto < 0) & (np.abs(res.qd - goal) <= 1e-12), k, onto)
    qd, qdd = np.array(qd), np.array(qdd)
    assert np.all(np.abs(qdd) <= a_max * (1 + 1e-12))
    assert np.all(np.abs(np.diff(qdd, axis=0)) <= j_max * dt * (1 + 1e-9))
    assert np.all((goal - qd) * np.sign(goal) >= -1e-12)  # never beyond the target
    np.testing.assert_allclose(qd[1:] - qd[:-1], qdd[1:] * dt, atol=1e-12)  # q̈ is the command's rate
    for j in np.flatnonzero(moving):
        t_min = _minimum_time(goal[j], a_max[j], j_max[j])
        assert t_min - dt <= near[j] * dt <= t_min + 2 * dt, j
        assert 0 < onto[j] * dt <= t_min + 5 * dt, j


# -- a whole run, and the backend choice ----------------------------------------------------------------

def test_a_safe_fixed_pose_run_is_the_same_on_both_backends(monkeypatch):
    """simulate(fixed-pose, safe preset, mode II) through the kernel and through numpy: the same
    trajectory, step by step, to 1e-9. The speed limit is lowered to 1.5 rad/s so that the run engages
    the law's speed bounds as well as its acceleration reach (at 2 rad/s it peaks at 1.83 rad/s). The
    yielding task is off: with it the arm is pushed ahead of the sphere without pulling back, below the
    bounds (its backends are compared in tests/test_task_yield.py)."""
    import cobot_avoidance.simulate as simulate_module
    from cobot_avoidance.scenarios import load_scenario

    scenario = load_scenario("fixed-pose", preset="safe")
    scenario = dataclasses.replace(scenario, params=dataclasses.replace(scenario.params, qd_max=1.5, task_yield=False,
                                                                        **NO_ENVIRONMENT))
    runs = {}
    for backend in ("kernel", "numpy"):
        monkeypatch.setattr(simulate_module, "Controller", functools.partial(Controller, backend=backend))
        runs[backend] = simulate_module.simulate(scenario, "II", robot=ROBOT, mesh_distance=False)
    a, b = runs["kernel"], runs["numpy"]
    assert a.activation.max() == 1.0 and a.saturated.any()  # the run engages the law and its bounds
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.qd, b.qd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.clearance, b.clearance, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.activation, b.activation, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(a.saturated, b.saturated)


def test_the_continuity_sweep_that_made_the_active_set_cycle_is_the_same_on_both_backends():
    """test_smooth_law's sweep (a sphere passing between the forearm and the wrist in 0.1 mm steps, where
    the old active-set solve cycled between two sets): the kernel's projected Newton solve gives numpy's
    command at every one of the 5001 points, to 1e-9 rad/s (measured: 4e-14; 4609 points engage the law)."""
    D = ARM.points(Q0)[5]
    start, end = D + np.array([0.0, -0.25, -0.12]), D + np.array([0.0, 0.25, -0.12])
    params = Params(link_radius="capsule", law="smooth", saturation="scale")
    fast, plain = (Controller(ROBOT, params, "I", backend=b) for b in ("kernel", "numpy"))
    p, R = ARM.ee_pose(Q0)
    target = Target.hold(p, R)
    worst, engaged = 0.0, 0
    for c in start + np.linspace(0.0, 1.0, 5001)[:, None] * (end - start):
        obstacles = Obstacles.from_arrays([c], [0.0, 0.25, 0.0], 0.05)
        fast.reset(), plain.reset()
        a, b = fast.step(Q0, target, obstacles), plain.step(Q0, target, obstacles)
        worst = max(worst, float(np.abs(a.qd_unsaturated - b.qd_unsaturated).max()))
        engaged += a.activation > 0.0
    assert engaged > 1000  # the sweep engages the law along much of its length
    assert worst <= 1e-9, worst


@pytest.mark.parametrize("overrides", [{}, {"qdd_max": None, "qddd_max": None}, {"law": "paper"}])
def test_the_safe_preset_and_the_limits_run_compiled(overrides):
    params = safe_params(**overrides)
    kernel, why = _kernel_for(ROBOT, params)
    assert kernel is not None, why
    assert Controller(ROBOT, params).backend == "kernel"
    assert Controller(ROBOT, safe_params(law="priority")).backend == "numpy"  # still numpy-only
    kernel, why = _kernel_for(ROBOT, Params.preset("safe", **overrides))  # with the floor and self pairs
    assert kernel is not None, why
    assert Controller(ROBOT, Params.preset("safe", **overrides), "I").backend == "kernel"
    assert Controller(ROBOT, Params.preset("safe"), "I").backend == "kernel"
    # the ISO/TS 15066 monitor is compiled too (issue 9, tests/test_kernel_ssm.py), floor and self pairs included
    kernel, why = _kernel_for(ROBOT, Params.preset("safe+ssm", **overrides))
    assert kernel is not None, why


def test_a_kernel_built_with_other_constants_is_refused():
    kernel = importlib.import_module("cobot_avoidance._kernel")
    layout.check_kernel_layout(kernel)  # the build in use matches

    class Stale:
        LAYOUT = kernel.LAYOUT
        LAWS = kernel.LAWS
        CONSTANTS = tuple((k, 32.0 if k == "SMOOTH_MAX_PAIRS" else v) for k, v in kernel.CONSTANTS)

    with pytest.raises(ImportError, match="other constants"):
        layout.check_kernel_layout(Stale)


# -- the floor and the arm's own links (environment.py) ---------------------------------------------------

#: The parameter sets with the environment's pair sources on: the safe preset (radii from the fitted
#: capsules, held at r_min by the smooth law) and the paper law with the floor and self pairs (from the
#: axes: floor candidates of segments sharing their lowest point tie exactly).
ENVIRONMENT_VARIANTS = {
    "safe": lambda rs: Params.preset("safe", radius_speed=rs),
    "safe-no-limits": lambda rs: Params.preset("safe", radius_speed=rs, qdd_max=None, qddd_max=None),
    "paper+floor+self": lambda rs: Params(floor_height=0.0, self_clearance=True, radius_speed=rs),
    "paper+floor+self-capsules": lambda rs: Params(floor_height=0.05, self_clearance=True, radius_speed=rs,
                                                   link_radius="capsule"),
}


@functools.lru_cache(maxsize=None)
def _environment_pair(variant: str, mode: str, radius_speed: str) -> tuple[Controller, Controller]:
    p = ENVIRONMENT_VARIANTS[variant](radius_speed)
    return (Controller(ROBOT, p, mode, backend="kernel"), Controller(ROBOT, p, mode, backend="numpy"))


def _near_floor_or_folded(rng, folded_only: bool) -> np.ndarray:
    """A configuration whose arm is within 0.2 m of the plane z = 0 (some links below it), or folded
    (a control point of the wrist within 0.25 m of one three points back), from random ones; with
    ``folded_only``, a folded one clear of the floor (so that the self pairs are the closest)."""
    while True:
        q = rng.uniform(-2 * np.pi, 2 * np.pi, 6)
        pts = ARM.points(q)
        low = float(pts[3:, 2].min())
        folded = min(float(np.linalg.norm(pts[i] - pts[j])) for i in range(5, len(pts)) for j in range(1, i - 2))
        if (folded < 0.25 and low > 0.1) if folded_only else (folded < 0.25 or -0.3 < low < 0.2):
            return q


@pytest.mark.parametrize("variant", list(ENVIRONMENT_VARIANTS))
@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_kernel_matches_numpy_near_the_floor_and_folded(variant, mode):
    """Random states near the floor and folded configurations, with 0-5 spheres around the arm (the
    floor and self contacts compete with the obstacles' for the paper law's closest pair and among the
    smooth law's rows): every field of the result vector to 1e-9, as the module comment above says, the
    law's engaged pair (an obstacle, the floor or a link) included; the states engage the floor and the
    self pairs often."""
    rng = np.random.default_rng(["I", "II", "III"].index(mode) * 10 + list(ENVIRONMENT_VARIANTS).index(variant))
    engaged = {"floor": 0, "self": 0, "obstacle": 0}
    for k in range(100):
        fast, plain = _environment_pair(variant, mode, ("obstacle", "relative")[k % 2])
        assert fast.backend == "kernel" and plain.backend == "numpy"
        q = _near_floor_or_folded(rng, k % 2 == 1)
        pts = ARM.points(q)
        n = int(rng.integers(0, 6)) if k % 4 != 3 else 0  # every other folded state without obstacles
        obstacles = Obstacles.of([Sphere(_near(pts, rng, 0.15), float(rng.uniform(0.0, 0.08)), _velocity(rng))
                                  for _ in range(n)])
        p, R = ARM.ee_pose(q)
        target = Target(p + rng.normal(0.0, 0.05, 3), R, rng.normal(0.0, 0.2, 3) * (k % 3 == 0))
        last = _last(rng.uniform(-2.0, 2.0, 6) * (k % 4 != 0), rng.uniform(-30.0, 30.0, 6) * (k % 5 == 0))
        fast._last, plain._last = last.copy(), last.copy()
        a = fast.step(q, target, obstacles).out.copy()
        b = plain.step(q, target, obstacles).out.copy()
        assert fast.last_engaged == plain.last_engaged
        if plain.last_engaged is not None:
            engaged[plain.last_engaged.split(":")[0].split(" ")[0]] += 1
        assert_same_step(a, b, fast.params.dt, fast.params.law == "paper",
                         functools.partial(reference_floor, plain, q, target, obstacles, last))
    assert engaged["floor"] >= 15 and engaged["self"] >= 5, engaged  # (measured: 24-43 and 7-14 of 100)


# -- a redundant arm without damping, joints at the speed bound (issue 13 review) --------------------

PANDA_STATE = dict(
    q=[-0.3449397877154152, -1.762714867347079, -0.9995582844913874, -1.0926554043921188, 1.9019608045366079,
       1.311159271756191, -2.8973],
    last_qd=[0.5690449837188755, -0.0863337646005146, 0.795332984971636, -1.4922363125754308, -1.5039146046688068,
             -0.9982659046699235, 0.0],
    position=[-0.743202238473234, 0.06632767857067495, 0.5868662696300054],
    rotation=[[0.9954420425162938, -0.09367707058107727, 0.017881455151556248],
              [0.03493363779073397, 0.5326322286950478, 0.845625537638293],
              [-0.08873996248418764, -0.8411465481131657, 0.5334769944951805]],
    linear=[-0.2606316843837991, -0.10869029942499409, -0.2220509394692478],
    angular=[0.2983670919417927, -0.018602505240107668, -0.031026910790524973],
    hand=[-0.7835871532251033, 0.11831632694342492, 0.5886946747253088],
    hand_velocity=[-0.2047654497072485, -0.30857224199483657, -0.013143357012307814],
    hand_radius=0.04263419567577981,
)

def _spy_on_solve(monkeypatch) -> dict:
    """Record the arguments of the numpy backend's last laws.weighted_solve call in ``seen["args"]``."""
    seen: dict = {}
    solve = laws.weighted_solve

    def spy(*args, **kwargs):
        seen["args"] = args
        return solve(*args, **kwargs)

    monkeypatch.setattr(laws, "weighted_solve", spy)
    return seen


def _projected_gradient(args, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(projected ½∇f, ½∇f) at x of the bounded convex problem laws.weighted_solve was given (``args``),
    written out here from its rows: zero where x is optimal (the first-order conditions)."""
    A, b, w, one_sided, J, rhs, damping, lo, hi = args
    if J.shape[1] > J.shape[0]:  # the solve's least damping on a redundant arm (laws.solve_damping)
        damping = max(damping, layout.REDUNDANT_DAMPING)
    grad = smooth_gradient(x, A, b, w, one_sided, J, rhs, damping)
    return np.where(((x <= lo) & (grad > 0.0)) | ((x >= hi) & (grad < 0.0)), 0.0, grad), grad



def test_safe_solve_reaches_the_minimiser_with_a_singular_hessian(monkeypatch):
    """The Panda (7 joints, λ = 0 here: JᵀJ singular) with three joints driven onto the speed bound: the
    projected Newton iterations used to crawl along the bound (f 3.0792 against 3.0672, |Δq̇| 0.14 rad/s
    between the backends). Oracle: the first-order optimality of the bounded convex problem — the
    projected gradient of f (laws._objective's terms, computed here from the law's rows) vanishes at the
    command of both backends, which then agree."""
    s = PANDA_STATE
    robot = Robot.load("panda")
    params = Params.preset("safe", floor_height=None, self_clearance=False, qdd_max=29.178292093376147)
    target = Target(np.array(s["position"]), np.array(s["rotation"]), np.array(s["linear"]), np.array(s["angular"]))
    hand = Obstacles.of([Sphere(s["hand"], s["hand_radius"], s["hand_velocity"], kind="human:hand")])
    seen = _spy_on_solve(monkeypatch)
    raw = {}
    for backend in ("numpy", "kernel"):
        ctrl = Controller(robot, params, "I", backend=backend)
        ctrl.last_qd = np.array(s["last_qd"])
        raw[backend] = ctrl.step(np.array(s["q"]), target, hand).out[OUT_QD_RAW:OUT_QD_RAW + 7].copy()
    _, _, _, _, J, _, damping_, _, _ = seen["args"]
    assert damping_ == 0.0 and np.linalg.matrix_rank(J.T @ J) < 7  # the singular case
    for backend, x in raw.items():
        projected, _ = _projected_gradient(seen["args"], x)
        assert np.abs(projected).max() < 1e-8, backend
    np.testing.assert_allclose(raw["kernel"], raw["numpy"], atol=1e-9, rtol=0)


PANDA = Robot.load("panda")


def _beside_panda_link(q: np.ndarray, rng) -> Obstacles:
    """A sphere (r 0.03-0.06 m, moving up to 0.4 m/s) 0-0.1 m beside a random point of one of the Panda's
    middle segments at q."""
    kin = PANDA.kinematics(q)
    seg = PANDA.segments[int(rng.integers(len(PANDA.segments) // 3, len(PANDA.segments)))]
    a, b = kin.points[seg.proximal], kin.points[seg.distal]
    side = rng.normal(size=3)
    side -= side @ (b - a) * (b - a) / max(float((b - a) @ (b - a)), 1e-12)
    radius = rng.uniform(0.03, 0.06)
    centre = a + rng.uniform(0.1, 0.9) * (b - a) + (0.06 + radius + rng.uniform(0.0, 0.1)) * side / np.linalg.norm(side)
    return Obstacles.of([Sphere(centre, radius, _velocity(rng))])


@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_kernel_matches_numpy_on_the_panda_where_the_task_rows_are_fewer_than_the_joints(monkeypatch, mode):
    """The Panda (7 joints, 6 task rows) with the safe preset (floor and self pairs too): with λ = 0 and no
    row active (mode I's first solve, any iteration where the rows are satisfied) the stacked system has
    fewer rows than joints, which the kernel solves as a minimum-norm problem through the QR of Mᵀ
    (_kernel.c min_norm_solve) and numpy by lstsq's SVD. Both commands are the same to 1e-9, and both meet
    the first-order optimality conditions of the bounded convex problem built from the law's rows (the
    projected gradient vanishes): an oracle independent of either solver."""
    rng = np.random.default_rng({"I": 11, "II": 12, "III": 13}[mode])
    seen = _spy_on_solve(monkeypatch)
    params = Params.preset("safe")
    numpy_ctrl = Controller(PANDA, params, mode, backend="numpy")
    kernel_ctrl = Controller(PANDA, params, mode, backend="kernel")
    q0 = np.asarray(PANDA.q0, dtype=float)
    undamped = 0
    for _ in range(12):
        q = q0 + rng.normal(0.0, 0.25, size=7)
        pose = PANDA.ee_pose(q)
        target = Target(pose.translation + rng.normal(0.0, 0.02, size=3), pose.rotation, rng.normal(0.0, 0.1, size=3),
                        np.zeros(3))
        obstacles = _beside_panda_link(q, rng)
        seen.clear()
        raw = {}
        for backend, ctrl in (("numpy", numpy_ctrl), ("kernel", kernel_ctrl)):
            ctrl.reset()
            raw[backend] = ctrl.step(q, target, obstacles).out[OUT_QD_RAW:OUT_QD_RAW + 7].copy()
        np.testing.assert_allclose(raw["kernel"], raw["numpy"], atol=1e-9, rtol=0)
        if "args" not in seen:  # CLIK alone, within the limits
            continue
        damping_ = seen["args"][6]
        undamped += damping_ == 0.0
        projected, grad = _projected_gradient(seen["args"], raw["kernel"])
        assert np.abs(projected).max() < 1e-7 * max(1.0, float(np.abs(grad).max()))
    assert undamped >= 6  # the λ = 0 case this test is about (measured: 12 of 12)


@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_the_pandas_null_space_first_paper_step_is_compiled_and_equals_numpy(mode):
    """The paper law on a redundant arm (laws.null_space_first: N (A N)*[ẋ₀; 0] from the SVD of J and of
    A N, then A* of the rest) runs in the kernel under backend "auto", and its command equals numpy's
    (numpy.linalg.svd there, one-sided Jacobi rotations in _kernel.c) to 1e-9 on random states with the
    obstacle near any of the Panda's links, straight-armed (J near singular: damping and rank decisions)
    ones included."""
    rng = np.random.default_rng({"I": 21, "II": 22, "III": 23}[mode])
    params = Params()
    assert Controller(PANDA, params, mode).backend == "kernel"
    numpy_ctrl = Controller(PANDA, params, mode, backend="numpy")
    kernel_ctrl = Controller(PANDA, params, mode, backend="kernel")
    q0 = np.asarray(PANDA.q0, dtype=float)
    straight = q0.copy()
    straight[[1, 3, 5]] = [0.0, -0.0698, 0.0]  # joint 4 at its upper limit: the arm almost straight
    active = 0
    for k in range(40):
        q = (straight if k % 4 == 0 else q0) + rng.normal(0.0, 0.3 if k % 4 else 0.01, size=7)
        pose = PANDA.ee_pose(q)
        target = Target(pose.translation + rng.normal(0.0, 0.02, size=3), pose.rotation, np.zeros(3), np.zeros(3))
        obstacles = _beside_panda_link(q, rng)
        out = {}
        for backend, ctrl in (("numpy", numpy_ctrl), ("kernel", kernel_ctrl)):
            ctrl.reset()
            out[backend] = ctrl.step(q, target, obstacles).out.copy()
        active += out["numpy"][OUT_ACTIVATION] > 0.0
        np.testing.assert_allclose(out["kernel"][OUT_QD_RAW:OUT_QD_RAW + 7], out["numpy"][OUT_QD_RAW:OUT_QD_RAW + 7],
                                   atol=1e-9, rtol=0)
    assert active >= 20  # the perturbation is part of most commands (measured: 31-38 of 40; 28 of the 120
    # states have σ_min(J) < ε, where eq. (4) damps)


@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_with_pairs_engaged_the_command_is_the_minimiser_within_the_reaction_times_reach(monkeypatch, mode):
    """With acceleration limits and a pair engaged, the law chooses among the velocities reachable from the
    previous command v within the reaction time τ: |q̇_j − v_j| <= q̈max_j τ, within ±θ̇max, τ = dt +
    2 max_j(q̈max_j / q⃛max_j) (docs/parameters.md). The box is built here from the robot's tables
    (Robot.acceleration_limit, jerk_limit: the safe preset's "robot"), not read from the controller;
    both backends' commands lie in it, meet the first-order optimality conditions of
    the law's problem over it (the projected gradient vanishes) and agree to 1e-9. Random UR5 states
    with a sphere beside a link and a previous command of up to 2 rad/s per joint."""
    rng = np.random.default_rng({"I": 21, "II": 22, "III": 23}[mode])
    seen = _spy_on_solve(monkeypatch)
    params = Params.preset("safe")
    qdd, qddd = np.asarray(ROBOT.acceleration_limit, float), np.asarray(ROBOT.jerk_limit, float)
    reach = qdd * (params.dt + 2.0 * float(np.max(qdd / qddd)))
    pinned = 0
    for _ in range(15):
        q = Q0 + rng.normal(0.0, 0.3, size=6)
        pts = ARM.points(q)
        obstacles = Obstacles.of([Sphere(_near(pts, rng, 0.08), 0.04, _velocity(rng))])
        pose = ROBOT.ee_pose(q)
        target = Target(pose.translation + rng.normal(0.0, 0.05, size=3), pose.rotation, rng.normal(0.0, 0.2, 3),
                        np.zeros(3))
        v = rng.uniform(-3.0, 3.0, 6)
        lo, hi = np.clip(v - reach, -np.pi, np.pi), np.clip(v + reach, -np.pi, np.pi)
        raw = {}
        seen.clear()
        for backend in ("numpy", "kernel"):
            ctrl = Controller(ROBOT, params, mode, backend=backend)
            ctrl._last = _last(v, np.zeros(6))
            res = ctrl.step(q, target, obstacles)
            raw[backend] = res.out[OUT_QD_RAW:OUT_QD_RAW + 6].copy()
        if "args" not in seen or not res.activation > 0.0:
            continue
        A, b, w, one_sided, J, rhs, damping_, _, _ = seen["args"]
        for backend, x in raw.items():
            assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12), backend
            projected, grad = _projected_gradient((A, b, w, one_sided, J, rhs, damping_, lo, hi), x)
            assert np.abs(projected).max() < 1e-7 * max(1.0, float(np.abs(grad).max())), backend
        np.testing.assert_allclose(raw["kernel"], raw["numpy"], atol=1e-9, rtol=0)
        pinned += int(np.sum((raw["numpy"] <= lo + 1e-12) | (raw["numpy"] >= hi - 1e-12)) >= 1)
    assert pinned >= 5  # the reach binds (a pair asks for more than one period's acceleration)
