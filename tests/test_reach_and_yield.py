"""Regression tests of the safe law's reach box and yielding margins, from an adversarial review.

While a pair is engaged the smooth law solves within the joint velocities reachable from the previous
command within the reaction time τ, clip(q̇_prev ± q̈max·τ, ±θ̇max) (Controller._reach, _kernel.c reach),
and the floor/self margins r_min shrink with the activation of the obstacles on the same links
(laws.yielded). The review's cases, each against an oracle of its own:

* a joint whose box has no width (lo = hi: a previous command beyond the speed limit by more than the
  reach, e.g. a measured velocity given through ``Controller.last_qd``) must not be freed by the
  active-set solve, which then returned its clipped start (a 2-joint case by hand; brute-force
  enumeration on the UR5's safe step);
* a fast obstacle needs the joints' full acceleration (a reach of one period capped it at ~0.27 q̈max
  through the jerk-limited tracking, and a 1.49 m/s sphere went 55 mm into a link);
* a still box beside the shoulder must not drop the tool's floor margin (a yield by the largest
  activation anywhere did).
"""
from __future__ import annotations

import numpy as np

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target, laws
from cobot_avoidance.controller import OUT_QD_RAW
from cobot_avoidance.obstacles import Sphere
from test_smooth_law import _by_enumeration, _objective_and_gradient


def _f(x):
    """The objective of the instance below, by hand: ‖J x − rhs‖², J = [[1.3, 0.8], [0.3, −0.3]]."""
    return (1.3 * x[0] + 0.8 * x[1] - 4.4) ** 2 + (0.3 * x[0] - 0.3 * x[1] - 5.9) ** 2


def test_the_solve_finds_the_minimiser_when_a_joint_box_has_zero_width():
    """Joint 0 fixed at 1 (lo = hi = 1), joint 1 in [−1, 1], no rows, λ = 0. With x0 = 1,
    f(1, x1) = (0.8 x1 − 3.1)² + (0.3 x1 + 5.6)², df/dx1 = 1.46 x1 − 1.6 < 0 on [−1, 1]: the minimiser
    is x1 = 1 (f = 40.10), not the clipped start x1 = −1 (f = 43.30)."""
    J = np.array([[1.3, 0.8], [0.3, -0.3]])
    rhs = np.array([4.4, 5.9])
    none = np.zeros((0, 2))
    lo, hi = np.array([1.0, -1.0]), np.array([1.0, 1.0])
    x, _, _ = laws.weighted_solve(none, np.zeros(0), np.zeros(0), np.zeros(0, bool), J, rhs, 0.0, lo, hi)
    assert abs(_f(np.array([1.0, 1.0])) - 40.10) < 1e-9 and abs(_f(np.array([1.0, -1.0])) - 43.30) < 1e-9
    np.testing.assert_allclose(x, [1.0, 1.0], atol=1e-9)


def test_the_safe_command_is_the_minimiser_after_last_qd_is_set_beyond_the_speed_limit():
    """The UR5, safe preset, a sphere 0.1-0.18 m beside a moving link, the previous command set through
    ``last_qd`` with one joint at 3.3 rad/s (beyond θ̇max + q̈max·dt = π + 0.04): the law's command
    (both backends) is the minimiser of the problem it built (laws.weighted_solve's arguments, recorded),
    found by brute-force enumeration (tests/test_smooth_law.py _by_enumeration)."""
    seen: dict = {}
    solve = laws.weighted_solve

    def spy(*args, **kwargs):
        seen["args"] = args
        return solve(*args, **kwargs)

    robot, params = Robot.load("ur5"), Params.preset("safe")
    rng = np.random.default_rng(0)
    checked = 0
    laws.weighted_solve = spy
    try:
        for _ in range(12):
            q = np.asarray(robot.q0, float) + rng.normal(0, 0.3, 6)
            kin = robot.kinematics(q)
            seg = robot.segments[int(rng.integers(len(robot.segments) // 2, len(robot.segments)))]
            a, b = kin.points[seg.proximal], kin.points[seg.distal]
            side = rng.normal(size=3)
            side -= side @ (b - a) * (b - a) / max(float((b - a) @ (b - a)), 1e-12)
            centre = a + rng.uniform(0.2, 0.9) * (b - a) + (0.1 + rng.uniform(0, 0.08)) * side / np.linalg.norm(side)
            obstacles = Obstacles.of([Sphere(centre, 0.05, rng.normal(0, 0.5, 3))])
            pose = robot.ee_pose(q)
            target = Target(pose.translation + rng.normal(0, 0.05, 3), pose.rotation, rng.normal(0, 0.2, 3),
                            np.zeros(3))
            last = rng.uniform(-1.0, 1.0, 6)
            last[rng.integers(6)] = np.sign(rng.normal()) * 3.3
            raw = {}
            for backend in ("numpy", "kernel"):
                seen.clear()
                ctrl = Controller(robot, params, "I", backend=backend)
                ctrl.last_qd = last
                raw[backend] = ctrl.step(q, target, obstacles).out[OUT_QD_RAW:OUT_QD_RAW + 6].copy()
                if backend == "numpy":
                    args = seen.get("args")
            if args is None:
                continue
            ref = _by_enumeration(*args)
            assert ref is not None
            f_ref, _ = _objective_and_gradient(ref, *args[:7])
            for backend, x in raw.items():
                f, _ = _objective_and_gradient(x, *args[:7])
                assert f <= f_ref * (1 + 1e-9) + 1e-9, (backend, f, f_ref)
                np.testing.assert_allclose(x, ref, atol=1e-6)
            checked += 1
    finally:
        laws.weighted_solve = solve
    assert checked >= 8


def test_the_safe_law_uses_the_acceleration_limit_to_evade_a_fast_obstacle():
    """approach_scenario seed 1 (a sphere driven at a UR5 link at 1.49 m/s), safe preset, exact robot.
    The acceleration the command actually shows, (q̇_k+1 − q̇_k)/dt from the recorded commands, is compared
    with the robot's own table (Robot.acceleration_limit). Before the reach box the joints braked and
    escaped at their limit (max |q̈_j|/q̈max_j = 1.0 on five joints, clearance +52 mm); with a box of one
    period's reach (v ± q̈max·dt) no joint exceeded 0.27 of its limit and the sphere went 55 mm into the
    link's capsule: the jerk-limited tracking (limits.track) towards a target that near never builds its
    acceleration past ~0.27 q̈max (it plans to arrive there without overshoot). The reach of the reaction
    time leaves the tracker its full acceleration."""
    from cobot_avoidance.approach import approach_scenario
    from cobot_avoidance.simulate import simulate

    robot, params = Robot.load("ur5"), Params.preset("safe")
    ap = approach_scenario(1, (1.0, 2.0), robot, params)
    tr = simulate(ap.scenario, "I", params=params, robot=robot, mesh_distance=False, robot_model=None)
    k0, k = int(np.argmax(tr.activation > 0)), int(np.argmin(tr.clearance))
    ratio = np.abs(np.diff(tr.qd, axis=0) / tr.dt)[k0:k].max(axis=0) / np.asarray(robot.acceleration_limit)
    assert ratio.max() >= 0.9, ratio
    assert tr.clearance.min() > 0.0


def test_a_still_box_beside_the_shoulder_does_not_drop_the_tools_floor_margin(tmp_path):
    """The UR5 tracks a line 0.40 m straight down from q0 (its target ends below the floor's margin)
    while a still box stands 11 mm beside the shoulder link (segment 1, which only the base joint moves:
    a_v = 1 all run, on a link the task does not bring near the floor). The tool capsule's floor clearance,
    computed here from the recorded q (Robot.kinematics, link_radii), stayed at r_min = 50 mm before the
    yield; with a yield by the largest activation anywhere the floor's hold became r_min (1 − 1) = 0 and the
    tool capsule went down to the floor (0.0 mm), although nothing pushed it there. The yield now counts
    only obstacles on the same link. Asserted: at least half the margin is kept."""
    from cobot_avoidance.link_radii import link_radii
    from cobot_avoidance.scenarios import load_scenario
    from cobot_avoidance.simulate import simulate

    toml = """name = "still-box-floor"
robot = "ur5"
duration = 4.0
dt = 0.001
q0 = [0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, -1.5707963267948966, 0.0]
[task]
kind = "linear"
displacement = [0.0, 0.0, -0.40]
[[obstacles]]
shape = "box"
position = [-0.17, 0.068, 0.089]
half_extents = [0.05, 0.05, 0.05]
"""
    path = tmp_path / "still-box-floor.toml"
    path.write_text(toml)
    sc = load_scenario(path)
    robot, params = Robot.load("ur5"), Params.preset("safe")
    tr = simulate(sc, "I", params=params, robot=robot, mesh_distance=False, robot_model=None)
    assert tr.activation[len(tr.t) // 2:].min() == 1.0  # the box is engaged throughout the descent
    radii, tool = link_radii(robot), robot.segments[-1]
    lowest = min(min(robot.kinematics(q).points[tool.proximal][2], robot.kinematics(q).points[tool.distal][2])
                 for q in tr.q[::20]) - radii[len(robot.segments) - 1]
    assert lowest >= 0.5 * params.r_min, lowest
