"""Adversarial review of the warm-started solve of the smooth law (laws.weighted_solve, _kernel.c).

The claim under test (6ce77f9): the warm start "changes only the path: the minimiser is unique". Oracles,
none of them the library's own: the brute-force enumeration of tests/test_smooth_law.py (6 joints);
the objective and gradient written out there (projected-gradient optimality); and, where the claim is
that the start does not matter, the cold solve of the very same problem (the behaviour before the warm
start), as tests/test_warm_start.py uses it.

Two defects were found, written as failing tests, and fixed (both backends: laws.solve_damping, the
last Newton step taken in laws.weighted_solve); the tests now pass:

* For a 7-joint arm (the Panda) the task term ‖J q̇ − t‖² has a null space and the safe law's damping
  λ² is 0 away from singularities, so with no row active f is *not* strictly convex: the set of
  minimisers is a segment of J's null space in the box, and the warm start keeps the previous step's
  self-motion where the cold start took the point nearest the clipped minimum-norm solution. In the
  controller this keeps a Panda spinning joint 0 at the speed limit (π rad/s) in pure self-motion
  after the obstacle has stopped, where the cold start brakes it at the reach rate.
* The solve stops when the Newton step is below NEWTON_TOL without taking it, so a start within
  NEWTON_TOL of the minimiser is returned as it is: the warm start carries each step's tolerance-sized
  error into the next, and the two backends, each warm-started from its own previous result, drift
  apart by more than the 1e-9 they are held to on long pinned runs.
"""

from __future__ import annotations

import numpy as np
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, laws
from cobot_avoidance.controller import OUT_CYCLE_TIME, OUT_HELD, OUT_OVERRUN, OUT_QD, OUT_QD_RAW, OUT_QDD
from cobot_avoidance.layout import NEWTON_ITERATIONS, NJ_MAX, REDUNDANT_DAMPING
from test_smooth_law import _by_enumeration, _hard_instance, _objective_and_gradient
from test_warm_start import one_sphere_scene


def _sides(x, lo, hi):
    """The bound each joint is at, written out here: −1 lower, +1 upper, 0 inside."""
    return np.array([-1.0 if x[j] <= lo[j] else (1.0 if x[j] >= hi[j] else 0.0) for j in range(len(x))])


def _projected_gradient(x, args):
    """|x − clip(x − ∇f/s, lo, hi)| with ∇f written out in test_smooth_law (0 at a minimiser over the box),
    f with the damping the solve uses: at least REDUNDANT_DAMPING on a redundant arm (the fix of defect 1)."""
    args = list(args)
    if args[4].shape[1] > args[4].shape[0]:
        args[6] = max(args[6], REDUNDANT_DAMPING)
    _, g = _objective_and_gradient(x, *args[:7])
    scale = max(1.0, np.abs(g).max(), float(np.abs(2 * args[4].T @ args[5]).max()))
    return float(np.linalg.norm(x - np.clip(x - g / scale, args[7], args[8])))


def _box(rng, n):
    """A reach-like box, or one with a one-sided infinite side, or of no width at all."""
    v = rng.uniform(-3.3, 3.3, n)
    step = rng.choice([0.0, 1e-12, 0.04, 0.3, 1.6], n)
    lo, hi = np.clip(v - step, -np.pi, np.pi), np.clip(v + step, -np.pi, np.pi)
    kind = rng.integers(0, 4)
    if kind == 1:
        lo = np.where(rng.uniform(size=n) < 0.5, -np.inf, lo)
    elif kind == 2:
        hi = np.where(rng.uniform(size=n) < 0.5, np.inf, hi)
    elif kind == 3:
        lo = hi.copy()
    return lo, hi


# --- what held ------------------------------------------------------------------------------------

def test_adversarial_warm_starts_on_six_joints_reach_the_enumerated_minimiser(monkeypatch):
    """40 pinned 6-joint problems in boxes that are reach-like, one-sided infinite or of no width, each
    started cold and from: ±inf, points of ±1e6, every joint on a wrong bound, the minimiser with a
    random held mask (mask_sides of any 14-bit value), the minimiser with its held set, and a random
    point with random sides. Every start ends at the enumerated minimiser, inside the box, well within
    NEWTON_ITERATIONS (counted by a spy on newton_step: one call per iteration)."""
    calls: list = []
    newton = laws.newton_step
    monkeypatch.setattr(laws, "newton_step", lambda *a: calls.append(1) or newton(*a))
    rng = np.random.default_rng(404)
    for trial in range(40):
        n = 6
        inst = _hard_instance(rng, n=n, k=int(rng.integers(1, 5)))
        lo, hi = _box(rng, n)
        with np.errstate(invalid="ignore"):  # (the enumeration meets inf bounds)
            ref = _by_enumeration(*inst, lo, hi)
        assert ref is not None
        finite_lo, finite_hi = np.where(np.isfinite(lo), lo, 0.0), np.where(np.isfinite(hi), hi, 0.0)
        starts = [None, (np.full(n, np.inf), np.ones(n)), (rng.uniform(-1e6, 1e6, n), rng.integers(-1, 2, n) * 1.0),
                  (finite_lo, -np.ones(n)), (finite_hi, np.ones(n)), (ref, _sides(ref, lo, hi)),
                  (ref, laws.mask_sides(float(rng.integers(0, 2 ** (2 * NJ_MAX))), n)),
                  (rng.uniform(-4.0, 4.0, n), laws.mask_sides(rng.uniform(-1e300, 1e300), n))]
        for s, warm in enumerate(starts):
            calls.clear()
            x, _, _ = laws.weighted_solve(*inst, lo, hi, warm=warm)
            assert len(calls) < NEWTON_ITERATIONS, (trial, s)
            assert np.all(x >= lo) and np.all(x <= hi), (trial, s)
            np.testing.assert_allclose(x, ref, atol=1e-7, rtol=0, err_msg=f"trial {trial} start {s}")


def test_random_warm_starts_on_seven_joints_meet_the_optimality_conditions_before_the_cap(monkeypatch):
    """7 joints, damped (so f is strictly convex), 1-8 rows, random starts and sides: the projected
    gradient vanishes and the iteration cap is never what ends the solve (3000 such solves of a review
    run took at most 22 iterations; 300 here)."""
    calls: list = []
    newton = laws.newton_step
    monkeypatch.setattr(laws, "newton_step", lambda *a: calls.append(1) or newton(*a))
    rng = np.random.default_rng(405)
    for trial in range(300):
        inst = list(_hard_instance(rng, n=7, k=int(rng.integers(1, 9))))
        inst[6] = float(rng.choice([2.5e-3, 1e-6]))
        lo, hi = _box(rng, 7)
        lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
        calls.clear()
        x, _, _ = laws.weighted_solve(*inst, lo, hi, warm=(rng.uniform(-4, 4, 7), rng.integers(-1, 2, 7) * 1.0))
        assert len(calls) < NEWTON_ITERATIONS, trial
        assert _projected_gradient(x, (*inst, lo, hi)) <= 1e-7, trial


def test_mask_sides_reads_any_slot_value_as_a_mask_or_as_none_held():
    """The held slot as the next step reads it: NaN, ±inf, negatives and values of 2^14 and above hold
    nothing; a 14-bit value holds joint j low for bit j and high for bit 7 + j (both set: low)."""
    for bad in (np.nan, np.inf, -np.inf, -1.0, -0.5, 2.0 ** 14, 1e300):
        assert not laws.mask_sides(bad, 7).any()
    assert list(laws.mask_sides(float(2 ** 13 + 2 ** 0 + 2 ** 7), 7)) == [-1, 0, 0, 0, 0, 0, 1]
    assert list(laws.mask_sides(float(2 ** 6), 6)) == [0, 0, 0, 0, 0, 0]  # (bit 6 is a 7th joint's)


# --- defect 1: seven joints, no damping, no active row: the minimiser is not unique ----------------

def _redundant_problem():
    """A 7-joint problem with λ² = 0 (the safe law's damping away from singularities) and one one-sided
    row that no command near the task violates (b = −100): f = ‖J q̇ − t‖² has a line of minimisers,
    q̇* + s·v with J v = 0, inside the box ±π."""
    rng = np.random.default_rng(1)
    n = 7
    J = rng.normal(size=(6, n)) * 0.5
    A, b = rng.normal(size=(1, n)), np.array([-100.0])
    args = (A, b, np.array([1e4]), np.array([True]), J, rng.normal(size=6) * 0.2, 0.0,
            np.full(n, -np.pi), np.full(n, np.pi))
    v = np.linalg.svd(J)[2][-1]
    return args, v / np.abs(v).max()


def test_the_start_does_not_change_a_seven_joint_solve_without_damping():
    """Without the fix both starts were minimisers of the undamped f (f = 0) 0.5 rad/s apart, the warm
    one carrying the self-motion. With the solve's least damping λ² = REDUNDANT_DAMPING both are the one
    minimiser, Jᵀ(J Jᵀ + λ² I)⁻¹ t (the row is inactive), by the normal equations here."""
    args, v = _redundant_problem()
    x_cold, _, _ = laws.weighted_solve(*args)
    x_warm, _, _ = laws.weighted_solve(*args, warm=(x_cold + 0.5 * v, np.zeros(7)))
    J, t = args[4], args[5]
    expected = J.T @ np.linalg.solve(J @ J.T + REDUNDANT_DAMPING * np.eye(6), t)
    assert np.all(args[0] @ expected >= args[1])  # the one-sided row is inactive there
    np.testing.assert_allclose(x_cold, expected, atol=1e-9, rtol=0)
    np.testing.assert_allclose(x_warm, x_cold, atol=1e-9, rtol=0)  # was 0.5 apart: the warm start's self-motion
    assert abs(float(v @ x_cold)) < 1e-6  # no self-motion left


# The Panda (safe preset, mode I, numpy) of the benchmark scene, with the sphere moved 0.2 m onto its
# forearm-side segment at 0.4 m/s, back 0.08 m, then still (review run, 1 ms steps): its state after
# 1001 steps. No row is active and the task is met; joint 0 commands π rad/s of self-motion.
_Q = np.array([0.539959699234986, -0.8533781772161948, -0.33820833876908996, -2.3468673107106564,
               -0.2526467457744928, 1.5252623750015128, 1.0863567049257319])
_P = np.array([-0.35510943340705886, -0.029999999999999975, 0.6147820523028392])
_QD = np.array([3.141592653589793, -0.8077393802693047, -1.7819782227358298, 0.12272617371596847,
                -1.4992758020652768, -0.5892315332871726, 1.8614089423844342])
_QDD = np.array([0.0, 7.5, 1.6915063819560245, 9.436850296949622, 1.3912719691903106, -0.7053426249862085,
                 -0.9563889883199461])
_RAW = np.array([3.141592653589793, -0.7777393802693047, -1.78169210335181, 0.12985050519813152,
                 -1.4991467595524597, -0.5892564086981037, 1.8613632083895852])
_HELD = 384.0  # joint 0 at its upper bound (bit 7)


def _spinning_panda():
    robot, params = Robot.load("panda"), Params.preset("safe")
    _, target, _ = one_sphere_scene(robot)
    c = Controller(robot, params, "I", backend="numpy")
    last = np.zeros_like(c._last)
    last[OUT_QD:OUT_QD + 7], last[OUT_QDD:OUT_QDD + 7], last[OUT_QD_RAW:OUT_QD_RAW + 7] = _QD, _QDD, _RAW
    last[OUT_HELD] = _HELD
    c._last = last
    return c, target, Obstacles.from_arrays(_P[None], None, 0.05), params.dt


def test_the_pandas_warm_started_command_is_the_cold_solve_when_no_row_is_active(monkeypatch):
    """Every step's command, of both backends (fed the same q), is the cold solve of the problem the law
    built (the claim: the start changes only the path), over 0.2 s from the spinning state. Got: 0.024
    rad/s apart at the first step, up to 0.075 (the reach box's width) after."""
    seen: list = []
    solve = laws.weighted_solve
    monkeypatch.setattr(laws, "weighted_solve", lambda *a, **k: seen.append(a) or solve(*a, **k))
    c, target, obstacles, dt = _spinning_panda()
    ck = Controller(c.robot, c.params, "I", backend="kernel")
    ck._last = c._last.copy()
    q = _Q.copy()
    for k in range(200):
        out = c.step(q, target, obstacles).out
        out_k = ck.step(q, target, obstacles).out
        assert seen, k
        x_cold, _, _ = solve(*seen[-1])
        for name, o in (("numpy", out), ("kernel", out_k)):
            np.testing.assert_allclose(o[OUT_QD_RAW:OUT_QD_RAW + 7], x_cold, atol=1e-9, rtol=0,
                                       err_msg=f"{name} step {k}")
        q = q + dt * out[OUT_QD:OUT_QD + 7]
        seen.clear()


def _steps_to_rest(c, target, obstacles, dt, steps=1000) -> int | None:
    """The first step whose command has max |q̇| < 0.01 rad/s (None: none within ``steps``)."""
    q = _Q.copy()
    for k in range(steps):
        qd = c.step(q, target, obstacles).out[OUT_QD:OUT_QD + 7].copy()
        if np.abs(qd).max() < 0.01:
            return k
        q = q + dt * qd
    return None


def test_the_spinning_panda_started_cold_comes_to_rest(monkeypatch):
    """The rest asked of the next test is reachable from that state: with laws.warm_start patched to
    start cold (the solve as before 6ce77f9; numpy) the arm is at rest within 0.4 s."""
    monkeypatch.setattr(laws, "warm_start", lambda lo, hi, warm: None)
    k = _steps_to_rest(*_spinning_panda())
    assert k is not None and k < 400, k


@pytest.mark.parametrize("backend", ["numpy", "kernel"])
def test_the_panda_comes_to_rest_beside_a_still_sphere_when_its_task_is_met(backend):
    """From the spinning state (task met, hold target, the sphere still, no row active), nothing asks
    for motion and q̇ = 0 is a minimiser of every step's problem: the arm must come to rest (max |q̇| <
    0.01 rad/s) within 1 s. The cold start (laws.warm_start patched to None, numpy) does at step 257
    (0.26 s, 0.12 m from the sphere); so does a damping floor λ² >= 1e-6 in the solve. Got: warm-started,
    neither backend is at rest after 4 s: joint 0 swings between ±1.5 rad at up to π rad/s (31 rad of
    joint travel), back to 0.047 m from the still sphere, activation 1."""
    c, target, obstacles, dt = _spinning_panda()
    if backend == "kernel":
        ck = Controller(c.robot, c.params, "I", backend="kernel")
        ck._last, c = c._last.copy(), ck
    assert _steps_to_rest(c, target, obstacles, dt) is not None


# --- defect 2: a start within NEWTON_TOL of the minimiser is returned as it is ----------------------

def test_a_warm_start_a_rounding_error_off_the_minimiser_ends_on_it():
    """Pinned 6-joint problems: started from the enumerated minimiser with its held set but each free
    joint 8e-10 rad/s off, the solve should end on the minimiser to rounding, as the cold start does
    (its errors ~1e-15); got 8e-10: the step to it is below NEWTON_TOL, taken for optimality, and not
    applied. In the controller each backend's warm start carries its own error forward: on a pinned
    Panda (the sphere pushed onto the forearm and left there, ~1900 steps) numpy and the kernel drifted
    2.5e-9 apart and from the cold solve 3.5e-9, over the 1e-9 they are held to."""
    rng = np.random.default_rng(3)
    for trial in range(5):
        inst = _hard_instance(rng)
        lo, hi = np.full(6, -np.pi), np.full(6, np.pi)
        ref = _by_enumeration(*inst, lo, hi)
        side = _sides(ref, lo, hi)
        x_cold, _, _ = laws.weighted_solve(*inst, lo, hi)
        np.testing.assert_allclose(x_cold, ref, atol=1e-12, rtol=0)
        off = np.where(side == 0, rng.choice([-1.0, 1.0], 6) * 8e-10, 0.0)
        x, _, _ = laws.weighted_solve(*inst, lo, hi, warm=(ref + off, side))
        np.testing.assert_allclose(x, ref, atol=1e-12, rtol=0, err_msg=f"trial {trial}")


def test_a_reset_controller_carries_no_warm_start_into_its_next_run():
    """A controller that ran (spinning Panda state: held bounds and a fast qd_raw in its last result)
    and was reset then steps the benchmark scene exactly as a new controller does, both backends: the
    warm start does not leak from one run into the next."""
    for backend in ("numpy", "kernel"):
        used, target, obstacles, dt = _spinning_panda()
        if backend == "kernel":
            ck = Controller(used.robot, used.params, "I", backend="kernel")
            ck._last, used = used._last.copy(), ck
        q = _Q.copy()
        for _ in range(30):
            q = q + dt * used.step(q, target, obstacles).out[OUT_QD:OUT_QD + 7]
        assert used._last[OUT_HELD] != 0.0  # (something to leak)
        used.reset()
        fresh = Controller(used.robot, used.params, "I", backend=backend)
        q0, target0, obstacles0 = one_sphere_scene(used.robot)
        for k in range(20):
            a, b = used.step(q0, target0, obstacles0).out, fresh.step(q0, target0, obstacles0).out
            keep = np.ones(len(a), bool)
            keep[[OUT_CYCLE_TIME, OUT_OVERRUN]] = False  # (wall time)
            np.testing.assert_array_equal(a[keep], b[keep], err_msg=f"{backend} step {k}")
