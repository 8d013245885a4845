"""The smooth law's box-constrained solve (laws.weighted_solve, _kernel.c weighted_solve): it ends at the
minimiser of its objective over the box.

Oracle: the brute-force enumeration of tests/test_smooth_law.py (every choice of each joint at a bound
or free and of each one-sided row counted or not, solved as least squares, the one meeting the
optimality conditions) and the objective and gradient written out there, not the library's.
"""

from __future__ import annotations

import numpy as np

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target, laws
from cobot_avoidance.controller import OUT_QD_RAW
from test_smooth_law import _by_enumeration, _objective_and_gradient

# The UR5 (safe preset, benchmarks/test_step_robots.py's scene) at its 108th step from rest: the
# rows pull the arm far out of the reach box (f ~ 1.8e3), and the active-set method, after freeing
# joint 3, met joint 5 free on its upper bound with a Newton step leaving it (a feasible step of length
# 0). It took that for optimality and stopped with f = 1764.658 (projected gradient 0.41); the
# minimiser has f = 1764.323.
_A = np.array([[-2.2751603267329304e-01, -3.3592639717599676e-01, -1.5181389925879825e-12, 0.0, 0.0, 0.0],
               [6.2649999999999997e-02, -4.2500000000192073e-01, -1.9206858326015208e-12, 0.0, 0.0, 0.0],
               [4.5224999999791893e-01, -5.7152830854778855e-12, -5.7152830855041849e-12,
                -7.5824651217302620e-13, -4.8082861382452642e-17, 0.0],
               [3.2520627092572396e-01, 2.5394342229397981e-01, -1.4983458703893658e-12,
                -3.5104244375011237e-13, 4.7120498443921525e-13, 4.6145907247479485e-24]])
_b = np.array([0.6466880785363132, 0.5849387895228252, 0.7495373210031713, 0.4964326367915789])
_J = np.array([[-1.0915e-01, 3.4270000000284767e-01, -8.2299999997152373e-02, -8.2299999999073059e-02, 0.0, 0.0],
               [4.8689999999872491e-01, 0.0, 0.0, 0.0, 8.2299999999999984e-02, 0.0],
               [0.0, -4.8689999999872491e-01, -4.8690000000080597e-01, -9.4650000000805978e-02, 0.0, 0.0],
               [0.0, 0.0, 0.0, 0.0, 1.0, 9.7932160678785488e-12],
               [0.0, 1.0, 1.0, 1.0, 0.0, 6.1232339957367660e-17],
               [1.0, 0.0, 0.0, 0.0, 9.7932160678785488e-12, -1.0]])
_LO = np.array([1.5943685057064108, -3.047, 1.2925352371137486, -1.804902275520013, -1.7648744948079944,
                1.3788732330827327])
_HI = np.array([np.pi, -1.2429999999999999, np.pi, 1.4750977244799872, 1.5151255051920058, np.pi])
BLOCKED = (_A, _b, np.full(4, 1e4), np.ones(4, bool), _J, np.zeros(6), 0.0, _LO, _HI)


def one_sphere_scene(robot: Robot) -> tuple[np.ndarray, Target, Obstacles]:
    """benchmarks/test_step_robots.py's scene: a still sphere (0.05 m) 0.06 m beside the middle of the
    segment after the middle one, at q₀; a hold target at the tool pose."""
    q0 = np.asarray(robot.q0, dtype=float)
    kin = robot.kinematics(q0)
    seg = robot.segments[len(robot.segments) // 2 + 1]
    a, b = kin.points[seg.proximal], kin.points[seg.distal]
    axis = (b - a) / np.linalg.norm(b - a)
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else np.array([1.0, 0.0, 0.0])
    pose = robot.ee_pose(q0)
    return q0, Target(pose.translation, pose.rotation, np.zeros(3), np.zeros(3)), \
        Obstacles.from_arrays(0.5 * (a + b) + 0.06 * side, None, 0.05)


def _spy(seen: list):
    """laws.weighted_solve recording its arguments (positional, then the keywords) in ``seen``."""
    solve = laws.weighted_solve

    def spy(*args, **kwargs):
        seen.append((args, kwargs))
        return solve(*args, **kwargs)
    return spy


def test_a_free_joint_on_its_bound_that_the_step_would_leave_is_held_and_the_solve_goes_on():
    x, _, _ = laws.weighted_solve(*BLOCKED)
    ref = _by_enumeration(*BLOCKED)
    assert ref is not None
    f, _ = _objective_and_gradient(x, *BLOCKED[:7])
    f_ref, _ = _objective_and_gradient(ref, *BLOCKED[:7])
    assert f_ref < 1764.33 and f <= f_ref * (1 + 1e-12)  # (the stop had 1764.658)
    np.testing.assert_allclose(x, ref, atol=1e-9)


def test_both_backends_reach_the_minimiser_on_the_blocked_step_of_the_benchmark_scene(monkeypatch):
    """The same problem as the controller meets it, steps 104-110 of the UR5's safe benchmark scene:
    numpy and the compiled step each command the enumerated minimiser of the problem the law built."""
    robot, params = Robot.load("ur5"), Params.preset("safe")
    q0, target, obstacles = one_sphere_scene(robot)
    seen: list = []
    monkeypatch.setattr(laws, "weighted_solve", _spy(seen))
    ctrls = {b: Controller(robot, params, "I", backend=b) for b in ("numpy", "kernel")}
    for k in range(111):
        raw = {b: c.step(q0, target, obstacles).out[OUT_QD_RAW:OUT_QD_RAW + 6].copy() for b, c in ctrls.items()}
        if k < 104:
            continue
        args = seen[-1][0]
        ref = _by_enumeration(*args)
        assert ref is not None
        for backend, x in raw.items():
            np.testing.assert_allclose(x, ref, atol=1e-7, err_msg=f"{backend} step {k}")


# --- the warm start: the previous step's solution and held bounds change only the path ---------------

def _reach_box(rng, n):
    """A box like Controller._reach's: v ± q̈max·τ within ±θ̇max (narrow to wide, some of no width)."""
    v = rng.uniform(-3.3, 3.3, n)
    step = rng.choice([0.0, 0.04, 0.3, 1.6], n, p=[0.1, 0.3, 0.3, 0.3])
    return np.clip(v - step, -np.pi, np.pi), np.clip(v + step, -np.pi, np.pi)


def _sides(x, lo, hi):
    """The bound each joint is at, written out here: −1 lower (a box of no width too), +1 upper, 0 inside."""
    return np.array([-1.0 if x[j] <= lo[j] else (1.0 if x[j] >= hi[j] else 0.0) for j in range(len(x))])


def _mask(side):
    """The result vector's held slot, written out here: bit j lower bound, bit 7 + j upper (NJ_MAX = 7)."""
    return float(sum(2 ** j if s < 0 else (2 ** (7 + j) if s > 0 else 0) for j, s in enumerate(side)))


def test_warm_starts_right_wrong_or_unusable_reach_the_enumerated_minimiser():
    """Random pinned problems in reach boxes (test_smooth_law._hard_instance): started cold, from the
    minimiser's own held set, from wrong held sets and points (outside the box too), and from a
    non-finite point (which starts cold), the solve ends at the one minimiser."""
    from test_smooth_law import _hard_instance

    rng = np.random.default_rng(23)
    pinned = []
    for _ in range(8):
        inst = _hard_instance(rng)
        lo, hi = _reach_box(rng, 6)
        ref = _by_enumeration(*inst, lo, hi)
        assert ref is not None
        starts = [None, (ref, _sides(ref, lo, hi)), (np.full(6, np.nan), np.zeros(6))]
        starts += [(rng.uniform(-4.0, 4.0, 6), rng.integers(-1, 2, 6).astype(float)) for _ in range(4)]
        starts.append((ref, -_sides(ref, lo, hi)))  # every held joint on its other bound
        for warm in starts:
            x, _, _ = laws.weighted_solve(*inst, lo, hi, warm=warm)
            assert np.all(x >= lo) and np.all(x <= hi)
            np.testing.assert_allclose(x, ref, atol=1e-6, err_msg=str(warm))
        pinned.append(int(np.sum((ref <= lo) | (ref >= hi))))
    assert min(pinned) >= 1 and max(pinned) >= 3  # the warm starts have held joints to get right


def test_a_warm_start_at_the_minimiser_ends_after_its_one_check(monkeypatch):
    """What the warm start is for: started from the minimiser and its held bounds, the solve takes one
    Newton step (of length 0) and frees no joint, instead of the cold start's several."""
    from test_smooth_law import _hard_instance

    calls = []
    newton = laws.newton_step
    monkeypatch.setattr(laws, "newton_step", lambda *a: calls.append(1) or newton(*a))
    rng = np.random.default_rng(29)
    cold_counts = []
    for _ in range(20):
        inst = _hard_instance(rng)
        lo, hi = _reach_box(rng, 6)
        calls.clear()
        x, _, _ = laws.weighted_solve(*inst, lo, hi)
        cold_counts.append(len(calls))
        calls.clear()
        x_warm, _, _ = laws.weighted_solve(*inst, lo, hi, warm=(x, _sides(x, lo, hi)))
        assert len(calls) == 1
        np.testing.assert_allclose(x_warm, x, atol=1e-12)
    assert max(cold_counts) >= 5


def _projected_gradient_norm(x, args):
    """|x − clip(x − ∇f/s, lo, hi)| with ∇f written out here (0 at the minimiser over the box)."""
    _, g = _objective_and_gradient(x, *args[:7])
    scale = max(1.0, np.abs(g).max())
    return float(np.linalg.norm(x - np.clip(x - g / scale, args[7], args[8])))


def test_both_backends_warm_started_along_the_benchmark_scenes_command_the_minimiser(monkeypatch):
    """The Panda and the UR5 on the benchmark scene for 300 steps (the command accelerates, the reach
    box binds every step, the warm start carries over): numpy and the compiled step agree to 1e-9, each
    step's command is the cold solve of the problem the law built and meets its optimality conditions,
    and the result's held slot marks the joints at that box's bounds."""
    from cobot_avoidance.controller import OUT_HELD

    for name in ("panda", "ur5"):
        robot, params = Robot.load(name), Params.preset("safe")
        n = robot.nv
        q0, target, obstacles = one_sphere_scene(robot)
        ctrls = {b: Controller(robot, params, "I", backend=b) for b in ("numpy", "kernel")}
        seen: list = []
        solve = laws.weighted_solve
        monkeypatch.setattr(laws, "weighted_solve", _spy(seen))
        held_steps = 0
        for k in range(300):
            outs = {b: c.step(q0, target, obstacles).out.copy() for b, c in ctrls.items()}
            args = seen[-1][0]
            x_cold, _, _ = solve(*args)
            for backend, out in outs.items():
                x = out[OUT_QD_RAW:OUT_QD_RAW + n]
                np.testing.assert_allclose(x, x_cold, atol=1e-9, err_msg=f"{name} {backend} step {k}")
                assert _projected_gradient_norm(x, args) <= 1e-7, (name, backend, k)
            np.testing.assert_allclose(outs["kernel"][:OUT_QD_RAW + n], outs["numpy"][:OUT_QD_RAW + n], atol=1e-9)
            x = outs["numpy"][OUT_QD_RAW:OUT_QD_RAW + n]
            assert outs["numpy"][OUT_HELD] == _mask(_sides(x, args[7], args[8]))
            held_steps += outs["numpy"][OUT_HELD] != 0.0
            x, m = outs["kernel"][OUT_QD_RAW:OUT_QD_RAW + n], int(outs["kernel"][OUT_HELD])
            for j in range(n):  # the kernel's slot: its joints on the bounds of (to rounding) the same box
                if (m >> j) & 1:
                    assert abs(x[j] - args[7][j]) <= 1e-9, (name, k, j)
                if (m >> (7 + j)) & 1:
                    assert abs(x[j] - args[8][j]) <= 1e-9, (name, k, j)
            assert m == 0 or outs["numpy"][OUT_HELD] != 0.0
        monkeypatch.undo()
        assert held_steps >= 250, name  # the box binds: the warm start has held joints to carry


def test_a_wrong_warm_start_in_the_result_vector_still_gives_the_minimiser(monkeypatch):
    """The previous result vector's qd_raw and held slots overwritten with nonsense (held on the wrong
    bounds, a point far outside the box, NaN): both backends still command the minimiser (UR5: the
    enumerated one; Panda: the cold solve, meeting the optimality conditions)."""
    from cobot_avoidance.controller import OUT_HELD

    rng = np.random.default_rng(31)
    for name in ("ur5", "panda"):
        robot, params = Robot.load(name), Params.preset("safe")
        n = robot.nv
        q0, target, obstacles = one_sphere_scene(robot)
        solve = laws.weighted_solve
        ctrls = {b: Controller(robot, params, "I", backend=b) for b in ("numpy", "kernel")}
        for _ in range(60):  # a moving command: the box away from 0, joints held
            for c in ctrls.values():
                c.step(q0, target, obstacles)
        last = ctrls["numpy"]._last.copy()
        for trial in range(4):
            wrong = last.copy()
            wrong[OUT_QD_RAW:OUT_QD_RAW + n] = np.nan if trial == 3 else rng.uniform(-6.0, 6.0, n)
            wrong[OUT_HELD] = np.nan if trial == 2 else _mask(rng.integers(-1, 2, n))
            seen: list = []
            monkeypatch.setattr(laws, "weighted_solve", _spy(seen))
            raw = {}
            for backend, c in ctrls.items():
                c._last = wrong.copy()
                raw[backend] = c.step(q0, target, obstacles).out[OUT_QD_RAW:OUT_QD_RAW + n].copy()
            monkeypatch.undo()
            args = seen[-1][0]
            assert seen[-1][1]["warm"] is not None
            ref = _by_enumeration(*args) if n == 6 else solve(*args)[0]
            assert ref is not None
            for backend, x in raw.items():
                np.testing.assert_allclose(x, ref, atol=1e-7, err_msg=f"{name} {backend} trial {trial}")
                assert _projected_gradient_norm(x, args) <= 1e-7
