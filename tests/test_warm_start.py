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
