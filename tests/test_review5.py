"""Review 5: attacks on three changes to the safe (smooth) law, on both backends.

1. ``Params.task_yield`` (laws.yielding_task, _kernel.c yielding_task): the task's feedback yields by the
   largest obstacle activation; the reference's own twist ẋ_d (the feedforward) goes on, and SSM scales it.
2. laws.solve_damping / _kernel.c solve_damping: at least layout.REDUNDANT_DAMPING on a redundant arm.
3. SmoothLaw's CLIK-alone shortcut skipped on an undamped redundant arm (continuity at engagement).

Each check has an oracle of its own: the other backend (to 1e-9), the option off (floor/self pairs must
not yield), the first-order optimality conditions of the solve built here from its rows, the numbers of
the command line's JSON. A defect found is a strict xfail with its reason.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target, laws, layout
from cobot_avoidance.controller import OUT_ACTIVATION, OUT_DISTANCE, OUT_ENGAGED, OUT_QD_RAW, OUT_SPEED_SCALE
from cobot_avoidance.layout import FLOOR_CODE, SELF_CODE
from cobot_avoidance.obstacles import Sphere
from test_kernel_smooth import _projected_gradient, _spy_on_solve

pytestmark = pytest.mark.usefixtures("kernel_built")

UR5 = Robot.load("ur5")
PANDA = Robot.load("panda")
ROBOTS = {"ur5": UR5, "panda": PANDA}
NO_OBSTACLES = Obstacles.from_arrays(np.zeros((0, 3)))


def _moving_run(robot: Robot, params: Params, mode: str, seed: int, steps: int) -> tuple[float, int]:
    """A closed-loop run from a random q near q0, the target moving (ẋ_d ≠ 0: a non-zero feedforward), two
    spheres 6-14 cm from the arm coming at it at up to 0.3 m/s: (the largest |q̇_kernel − q̇_numpy|, the
    steps where SSM's scale s was strictly between 0 and 1)."""
    rng = np.random.default_rng(seed)
    q = np.asarray(robot.q0, dtype=float) + rng.normal(0.0, 0.3, robot.nv)
    kin, pose = robot.kinematics(q), robot.ee_pose(q)
    v, w = rng.normal(0.0, 0.2, 3), rng.normal(0.0, 0.3, 3)
    p0 = pose.translation + rng.normal(0.0, 0.03, 3)
    ck = Controller(robot, params, mode, backend="kernel")
    cn = Controller(robot, params, mode, backend="numpy")
    probe = Controller(robot, params, mode, backend="numpy")
    centres: list[np.ndarray] = []
    speeds: list[np.ndarray] = []
    while len(centres) < 2:  # a sphere whose surface is 6-14 cm from the arm (0 < a_v < 1 or about to be)
        s = int(rng.integers(1, len(robot.segments)))
        a, b = kin.points[robot.segments[s].proximal], kin.points[robot.segments[s].distal]
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        c = a + rng.uniform(0.2, 0.8) * (b - a) + u * (0.03 + cn._link_r[s] + rng.uniform(0.06, 0.16))
        probe.reset()
        d = probe.step(q, Target(pose.translation, pose.rotation, np.zeros(3), np.zeros(3)),
                     Obstacles.of([Sphere(c, 0.03)])).out[OUT_DISTANCE]
        if 0.06 < d < 0.14:
            centres.append(c)
            speeds.append(-u * rng.uniform(0.0, 0.3))
    worst, scaled = 0.0, 0
    for k in range(steps):
        t = k * params.dt
        target = Target(p0 + v * t, pose.rotation, v, w)
        obstacles = Obstacles.of([Sphere(c + s * t, 0.03, s) for c, s in zip(centres, speeds)])
        rk, rn = ck.step(q, target, obstacles), cn.step(q, target, obstacles)
        worst = max(worst, float(np.abs(rk.qd - rn.qd).max()))
        scaled += bool(0.0 < rn.out[OUT_SPEED_SCALE] < 1.0)
        q = q + rk.qd * params.dt
    return worst, scaled


@pytest.mark.parametrize("robot", ["ur5", "panda"])
@pytest.mark.parametrize("preset", ["safe", "safe+ssm"])
@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_task_yield_runs_with_moving_targets_are_the_same_on_both_backends(robot, preset, mode, monkeypatch):
    """task_yield on, the safe presets with their floor, self pairs and limits: closed-loop runs with a
    moving reference (the feedforward the yield keeps, SSM's scale applied to it) agree to 1e-9, over runs
    where the yield acted with 0 < a < 1 and a non-zero feedforward (counted on the numpy side) and,
    with SSM, where 0 < s < 1."""
    partial = []
    yielding = laws.yielding_task

    def count(inp, engaged):
        a = max((c.activation for c in engaged if c.obstacle >= 0), default=0.0)
        if 0.0 < a < 1.0 and np.abs(inp.task_feedforward).max() > 0.0:
            partial.append(a)
        return yielding(inp, engaged)

    monkeypatch.setattr(laws, "yielding_task", count)
    params = Params.preset(preset, task_yield=True)
    scaled_total = 0
    for seed in range(3):
        worst, scaled = _moving_run(ROBOTS[robot], params, mode, seed, 60)
        assert worst < 1e-9
        scaled_total += scaled
    assert len(partial) >= 20
    assert scaled_total >= 5 or preset == "safe"


# A Panda state (found by a random sweep like the test above, the safe preset without its limits stage,
# mode III): three spheres moving into the arm, one pair at a_v = 1. The solve's Hessian there has a
# condition number of 3e9 with the held rotations at PRIORITY_WEIGHT (rows weighted up to 1e4 against
# λ² = REDUNDANT_DAMPING = 1e-5), and the two backends' minimisers differed by 2.8e-9 rad/s on the first
# step, 5.8e-9 on the second (task_yield off: 2e-9), though both met the optimality conditions to 5e-12;
# with them at ORIENTATION_WEIGHT · PRIORITY_WEIGHT, 2.8e8 and 1.2e-10.
PANDA_III = {
    "q": [0.4482904672151091, -0.6771785865358678, -0.13913301893905558, -1.9513107929179936, 0.36346980900004666,
          1.4587111731025135, 0.5073195048867383],
    "v": [0.1574128175197337, 0.5461268239242977, 0.050876951980110476],
    "w": [-0.10566689410622002, -0.33197163286816134, 0.2364873364719378],
    "p0": [0.25821539872684623, 0.17722119282486232, 0.6648143664246018],
    "centres": [[-0.05774378142894986, 0.2765154447011208, 0.3410002220308865],
                [0.5336854677474768, 0.12135048672482739, 0.8351360280494693],
                [0.40156145252409503, 0.06524403607128415, 0.6783046865425882]],
    "speeds": [[-0.4809835700255059, 0.048069439828539104, 0.8934290442776778],
               [0.7276439965368015, -0.050335467899175014, 0.7815400001771167],
               [0.07820195777570657, -0.3176348663971708, -0.020038336731371866]],
}


def _panda_iii_raw(monkeypatch) -> tuple[dict, tuple]:
    """The law's raw commands of both backends at PANDA_III's first step, and the numpy solve's arguments."""
    seen = _spy_on_solve(monkeypatch)
    s = PANDA_III
    q = np.array(s["q"])
    params = Params.preset("safe", task_yield=True, qdd_max=None, qddd_max=None)
    target = Target(np.array(s["p0"]), PANDA.ee_pose(q).rotation, np.array(s["v"]), np.array(s["w"]))
    obstacles = Obstacles.of([Sphere(np.array(c), 0.04, np.array(v)) for c, v in zip(s["centres"], s["speeds"])])
    raw = {}
    for backend in ("kernel", "numpy"):
        out = Controller(PANDA, params, "III", backend=backend).step(q, target, obstacles).out
        raw[backend] = out[OUT_QD_RAW:OUT_QD_RAW + 7].copy()
    return raw, seen["args"]


def test_panda_ill_conditioned_solve_both_backends_are_optimal(monkeypatch):
    """PANDA_III: both backends' commands meet the first-order conditions of the bounded convex problem
    (projected ½∇f from the solve's rows, written out here, with the damping floor), so the disagreement
    below is the conditioning's, not a wrong minimiser."""
    raw, args = _panda_iii_raw(monkeypatch)
    for x in raw.values():
        projected, _ = _projected_gradient(args, x)  # with the redundant arm's damping floor
        assert np.abs(projected).max() < 1e-9
    np.testing.assert_allclose(raw["kernel"], raw["numpy"], rtol=0, atol=1e-7)


def test_panda_ill_conditioned_solve_is_the_same_on_both_backends_to_1e_9(monkeypatch):
    """Review5 defect 1, a strict xfail until the held rotations were weighted below the repulsion
    (layout.ORIENTATION_WEIGHT = 0.01): with their three rows at 1e4 the Hessian's condition number was 3e9
    and the backends differed by 2.8e-9 rad/s; at 100 it is 2.8e8 and they differ by 1.2e-10 (measured
    2026-12-14). The cause (rows up to 1e4 against λ² = 1e-5) remains for the repulsion rows themselves."""
    raw, _ = _panda_iii_raw(monkeypatch)
    np.testing.assert_allclose(raw["kernel"], raw["numpy"], rtol=0, atol=1e-9)


# Configurations (from a random search) where the law's closest engaged pair is the floor's or a self
# pair, 0.2 < a_v < 1, with no obstacle at all. (The UR5's floor case was redrawn when the robot got its
# self-only capsule pair, which is the closer engaged pair at the former one.)
ENVIRONMENT_ONLY = {
    ("ur5", "floor"): [2.43861933, -1.72241318, -2.35899236, -1.32995708, 0.541127175, 0.339860649],
    ("ur5", "self"): [-1.53750142, -1.72364039, -2.50781662, -0.349305644, -1.08938708, -0.00119004659],
    ("panda", "floor"): [2.98367306, -0.07794612, -2.71951766, -2.65223036, 1.75332606, 2.50556371, 2.88917976],
    ("panda", "self"): [0.58396564, -1.50735219, 2.13553858, 0.05966438, 0.06841688, 1.58983568, -2.21217109],
}


@pytest.mark.parametrize("backend", ["kernel", "numpy"])
@pytest.mark.parametrize("case", list(ENVIRONMENT_ONLY), ids=lambda c: "-".join(c))
def test_floor_and_self_pairs_alone_do_not_yield_the_task(case, backend):
    """Only the floor's (or only self) pairs engaged, the arm 2 cm off a moving target: the command with
    task_yield on is the command with it off, exactly (a = 0 for them), on both backends."""
    robot = ROBOTS[case[0]]
    q = np.array(ENVIRONMENT_ONLY[case])
    pose = robot.ee_pose(q)
    target = Target(pose.translation + np.array([0.0, 0.02, 0.0]), pose.rotation, np.array([0.0, 0.03, 0.0]),
                    np.zeros(3))
    commands = {}
    for on in (True, False):
        params = Params.preset("safe", task_yield=on, qdd_max=None, qddd_max=None)
        r = Controller(robot, params, "I", backend=backend).step(q, target, NO_OBSTACLES)
        engaged = int(r.out[OUT_ENGAGED])
        assert (engaged == FLOOR_CODE) if case[1] == "floor" else (engaged <= SELF_CODE)
        assert 0.2 < r.out[OUT_ACTIVATION] < 1.0
        commands[on] = r.qd.copy()
    np.testing.assert_array_equal(commands[True], commands[False])


def test_task_yield_with_a_law_that_does_not_read_it_is_an_error():
    """Only the smooth law reads the option; with another law it would be silently ignored (the review
    found the paper law's command identical on and off), so it is an input error instead."""
    from cobot_avoidance.errors import InputError

    for law in ("paper", "priority", "clik"):
        with pytest.raises(InputError, match="task_yield: only the smooth law reads it"):
            Params(law=law, task_yield=True)
    with pytest.raises(InputError, match="task_yield"):
        Params.preset("ssm-stop", task_yield=True)
    assert Params(task_yield=False).task_yield is False and Params.preset("safe", task_yield=True).task_yield


def _panda_border_sweep(params: Params, backend: str) -> tuple[np.ndarray, list[bool]]:
    """The Panda's commands as a still sphere crosses the forearm's region border d = r_inf in 10 µm steps,
    each after 150 steps tracking a target moving at 5 cm/s (a steady, non-zero command: the limits stage
    and the reach box are in play) with the sphere far away."""
    q0 = np.asarray(PANDA.q0, dtype=float)
    pose = PANDA.ee_pose(q0)
    vel = np.array([0.0, 0.05, 0.0])

    def target(k: int) -> Target:
        return Target(pose.translation + vel * k * params.dt + np.array([0.0, 0.01, 0.0]), pose.rotation, vel,
                      np.zeros(3))

    far = Obstacles.from_arrays([[5.0, 5.0, 5.0]], radii=[0.03])
    seg = [s.name for s in PANDA.segments].index("E0-E")
    commands, engaged = [], []
    for d in params.r_inf + np.arange(-5, 6) * 1e-5:
        ctrl = Controller(PANDA, params, "I", backend=backend)
        q = q0.copy()
        for k in range(150):
            q = q + ctrl.step(q, target(k), far).qd * params.dt
        kin = PANDA.kinematics(q)
        a, b = kin.points[PANDA.segments[seg].proximal], kin.points[PANDA.segments[seg].distal]
        side = np.cross(b - a, [0.0, 0.0, 1.0])
        side /= np.linalg.norm(side)
        centre = 0.5 * (a + b) + side * (0.03 + ctrl._link_r[seg] + d)
        commands.append(ctrl.step(q, target(150), Obstacles.from_arrays([centre], radii=[0.03])).qd.copy())
        engaged.append(ctrl.last_engaged is not None)
    return np.array(commands), engaged


@pytest.mark.parametrize("backend", ["kernel", "numpy"])
@pytest.mark.parametrize("preset", ["safe", "safe+ssm"])
def test_the_pandas_command_is_continuous_at_engagement_with_limits_ssm_and_yield(preset, backend):
    """The continuity test of tests/test_redundancy.py with the limits stage on (the reach box replaces
    the speed box where a pair engages), the robot moving, SSM, and task_yield (a leaves 0 at the border):
    10 µm of sphere moves the command by < 1e-7 rad/s, across the border too."""
    params = Params.preset(preset, floor_height=None, self_clearance=False, task_yield=True)
    commands, engaged = _panda_border_sweep(params, backend)
    assert engaged[0] and not engaged[-1]
    assert np.abs(np.diff(commands, axis=0)).max() < 1e-7


def test_solve_damping_is_the_identity_on_six_joint_jacobians_and_floors_redundant_ones():
    """λ² unchanged for a 6×6 (and a 6×5) J, whatever its value, 0 included; at least REDUNDANT_DAMPING
    for 6×7; a larger λ² kept."""
    for n in (5, 6):
        J = np.ones((6, n))
        for lam2 in (0.0, 1e-9, 1e-5, 0.0025):
            assert laws.solve_damping(lam2, J) == lam2
    J7 = np.ones((6, 7))
    assert laws.solve_damping(0.0, J7) == layout.REDUNDANT_DAMPING
    assert laws.solve_damping(1e-3, J7) == 1e-3


@pytest.mark.parametrize("backend", ["kernel", "numpy"])
def test_ur5_solve_is_undamped_away_from_singularities(backend):
    """The UR5 at an engaged pair whose row is inactive (a still sphere 7 cm above the forearm) and σ_min
    above eps: the command is the undamped least squares J⁻¹ (1 − a)·k_e e to 1e-9, not the floor's
    damped one (which differs by > 1e-7 here): the damping floor leaves 6-joint arms alone."""
    q = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
    params = Params.preset("safe", floor_height=None, self_clearance=False, qdd_max=None, qddd_max=None,
                           task_yield=False)  # (the task whole: the damping is what is tested)
    kin, pose = UR5.kinematics(q), UR5.ee_pose(q)
    ctrl = Controller(UR5, params, "I", backend=backend)
    seg = 4
    a, b = kin.points[UR5.segments[seg].proximal], kin.points[UR5.segments[seg].distal]
    centre = 0.5 * (a + b) + np.array([0.0, 0.0, 0.03 + ctrl._link_r[seg] + 0.07])
    target = Target(pose.translation + np.array([0.0, 0.02, 0.0]), pose.rotation, np.zeros(3), np.zeros(3))
    r = ctrl.step(q, target, Obstacles.from_arrays([centre], radii=[0.03]))
    assert 0.0 < r.activation < 1.0
    J = kin.ee_jacobian
    assert np.linalg.svd(J, compute_uv=False)[-1] > params.eps  # λ² = 0 (eq. 4)
    rhs = params.k_e * np.concatenate([target.position - pose.translation, np.zeros(3)])
    undamped = np.linalg.solve(J, rhs)
    damped = np.linalg.solve(J.T @ J + layout.REDUNDANT_DAMPING * np.eye(6), J.T @ rhs)
    assert np.abs(undamped - damped).max() > 1e-7
    np.testing.assert_allclose(r.qd, undamped, rtol=0, atol=1e-9)


def test_params_task_yield_equality_hash_overrides_and_round_trip():
    """The option is part of Params' value: equality, hash, preset overrides, as_dict/from_mapping."""
    on, off = Params.preset("safe"), Params.preset("safe", task_yield=False)  # (on in the safe presets)
    assert on.task_yield is True and off.task_yield is False and on != off
    assert on == dataclasses.replace(off, task_yield=True)
    assert hash(on) == hash(dataclasses.replace(off, task_yield=True))
    assert Params.from_mapping(on.as_dict()) == on and Params.from_mapping(off.as_dict()) == off
    assert Params.from_mapping({"preset": "safe+ssm", "task_yield": False}) == \
        Params.preset("safe+ssm", task_yield=False)
    layout_index = layout.PARAMS.index("task_yield")
    assert Controller(UR5, on, backend="kernel")._prm[layout_index] == 1.0
    assert Controller(UR5, off, backend="kernel")._prm[layout_index] == 0.0


SCENE = """name = "review5"
robot = "ur5"
duration = 0.05
dt = 0.001
q0 = [0.0, -1.5707963267948966, 1.5707963267948966, -1.5707963267948966, -1.5707963267948966, 0.0]

[task]
kind = "hold"

[[obstacles]]
position = [0.4869, -0.20335, 0.43186]
velocity = [0.0, 0.25, 0.0]
radius = 0.05

[params]
preset = "safe"
"""


@pytest.mark.parametrize("value, preset_flag", [("true", []), ("false", []), ("true", ["--preset", "safe+ssm"])])
def test_run_takes_task_yield_from_the_file_and_reports_it(tmp_path, capsys, value, preset_flag):
    """``[params] task_yield`` through ``cobot-avoid run``: the JSON's params carry it, also when --preset
    replaces the file's preset (the file's other [params] fields still apply)."""
    from cobot_avoidance.cli import main

    path, out = tmp_path / "s.toml", tmp_path / "m.json"
    path.write_text(SCENE + f"task_yield = {value}\n")
    assert main(["run", str(path), *preset_flag, "--json", str(out)]) == 0
    params = json.loads(out.read_text())["params"]
    assert params["task_yield"] is (value == "true")
    assert params["law"] == "smooth"
    if preset_flag:
        assert params["ssm"] == "scale"


@pytest.mark.parametrize("value, kind", [('"yes"', "string"), ("1", "integer"), ("0", "integer"), ("[]", "")])
def test_run_rejects_a_task_yield_that_is_not_a_boolean(tmp_path, capsys, value, kind):
    from cobot_avoidance.cli import main

    path = tmp_path / "s.toml"
    path.write_text(SCENE + f"task_yield = {value}\n")
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: params.task_yield: must be true or false, got " + kind)
    assert err.endswith("(true or false)") and "\n" not in err
