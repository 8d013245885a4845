"""The compiled step runs speed and separation monitoring (issue 9): the `safe+ssm` and `ssm-stop` presets.

* the compiled step equals the numpy step (the readable reference) on random states of both presets, in
  the three modes: people's spheres and capsules (kinds ``human:*``), moving and still spheres, capsules
  and boxes, some within S_p at standstill (scale 0), some between (0 < scale < 1), some beyond it
  (scale 1), with a data age in T_r and a previous command (r = S_p of the safe+ssm preset);
* the gap slot equals d − S_p of ISO/TS 15066 eq. (1) worked by hand, d from tests/oracles.py;
* a closed-loop approach gives the same verdict (contact or not, PFL) and the same task progress on
  both backends: the trajectories differ by rounding (~1e-12 per step) that the closed loop may grow,
  so the figures are compared, not the arrays.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target, controller, separation
from cobot_avoidance.approach import approach_scenario, run_law
from cobot_avoidance.controller import OUT_QD, OUT_QDD, OUT_SIZE, OUT_SPEED_SCALE, OUT_SSM_GAP
from cobot_avoidance.link_radii import link_radii
from cobot_avoidance.obstacles import Box, Capsule, Sphere

from oracles import SEGMENTS, Arm, closest_on_segment, segment_distances
from test_kernel_smooth import assert_same_step, reference_floor

ROBOT = Robot.load("ur5")
ARM = Arm(ROBOT)
Q0 = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
PRESETS = ("safe+ssm", "ssm-stop")
MODES = ("I", "II", "III")

pytestmark = pytest.mark.usefixtures("kernel_built")


@functools.lru_cache(maxsize=None)
def _pair(preset: str, mode: str) -> tuple[Controller, Controller]:
    p = Params.preset(preset)
    return Controller(ROBOT, p, mode, backend="kernel"), Controller(ROBOT, p, mode, backend="numpy")


def test_both_presets_run_in_the_kernel_by_default():
    for preset in PRESETS:
        assert Controller(ROBOT, Params.preset(preset)).backend == "kernel"
    # what is still only in numpy says why
    kernel, why = controller._kernel_for(ROBOT, Params.preset("safe+ssm", radius_speed="relative"))
    assert kernel is None and "numpy" in why


def _around(pts: np.ndarray, rng, gap: float) -> np.ndarray:
    """A point about ``gap`` [m] from a random movable segment's axis."""
    i, j, _ = SEGMENTS[rng.integers(1, len(SEGMENTS))]
    p = pts[i] + rng.uniform(0.0, 1.0) * (pts[j] - pts[i])
    u = rng.normal(size=3)
    return p + gap * u / np.linalg.norm(u)


def _scene(rng, q: np.ndarray) -> Obstacles:
    """People's hands (spheres) and forearms (capsules), labelled ``human:*``, 0.1-1.6 m from an axis
    (within and beyond S_p), still or approaching at up to 2.5 m/s; moving and still objects."""
    pts = ARM.points(q)
    shapes = []
    for _ in range(rng.integers(0, 3)):
        c = _around(pts, rng, rng.uniform(0.1, 1.6))
        v = rng.normal(0.0, 1.0, 3) * (rng.random() < 0.6)
        shapes.append(Sphere(c, 0.0475, v, kind="human:hand_finger"))
    for _ in range(rng.integers(0, 2)):
        a = _around(pts, rng, rng.uniform(0.1, 1.6))
        v = rng.normal(0.0, 0.8, 3) * (rng.random() < 0.6)
        shapes.append(Capsule(a, a + rng.normal(0.0, 0.15, 3), 0.04, v, v + rng.normal(0.0, 0.2, 3),
                              kind="human:lower_arm"))
    for _ in range(rng.integers(0, 4)):
        c = _around(pts, rng, rng.uniform(0.02, 0.8))
        v = rng.normal(0.0, 0.5, 3) * (rng.random() < 0.5)
        kind = rng.integers(3)
        if kind == 0:
            shapes.append(Sphere(c, float(rng.uniform(0.0, 0.08)), v))
        elif kind == 1:
            shapes.append(Capsule(c, c + rng.normal(0.0, 0.2, 3), float(rng.uniform(0.0, 0.06)), v, v))
        else:
            shapes.append(Box(c, rng.uniform(0.01, 0.12, 3), rng.uniform(-np.pi, np.pi, 3), v,
                              rng.normal(0.0, 1.0, 3) * (rng.random() < 0.5)))
    rng.shuffle(shapes)
    return Obstacles.of(shapes) if shapes else Obstacles.empty()


def _state(seed: int):
    """A configuration near the UR5's home, a target that moves the task (or holds), a scene, a previous
    command and acceleration, an age of the obstacle data."""
    rng = np.random.default_rng(seed)
    q = Q0 + rng.normal(0.0, 0.6, 6)
    pos, rot = ARM.ee_pose(q)
    target = Target(pos + rng.normal(0.0, 0.03, 3), rot, rng.normal(0.0, 0.3, 3) * (rng.random() < 0.8),
                    rng.normal(0.0, 0.3, 3) * (rng.random() < 0.5))
    last = np.zeros(OUT_SIZE)
    last[OUT_QD:OUT_QD + 6] = rng.uniform(-1.5, 1.5, 6) * (rng.random() < 0.7)
    last[OUT_QDD:OUT_QDD + 6] = rng.uniform(-10.0, 10.0, 6) * (rng.random() < 0.5)
    return q, target, _scene(rng, q), last, float(rng.uniform(0.0, 0.04))


def _step(ctrl: Controller, q, target, obstacles: Obstacles, last, age: float) -> np.ndarray:
    ctrl.reset()
    ctrl._last = last.copy()
    return ctrl.step(q, target, obstacles.with_stamp(1.0), now=1.0 + age).out.copy()


SEEDS = range(100)


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("mode", MODES)
def test_kernel_matches_numpy_on_random_states(preset, mode):
    fast, plain = _pair(preset, mode)
    scales = []
    for seed in SEEDS:
        q, target, obstacles, last, age = _state(seed)
        a = _step(fast, q, target, obstacles, last, age)
        b = _step(plain, q, target, obstacles, last, age)
        assert a[OUT_SPEED_SCALE] == pytest.approx(b[OUT_SPEED_SCALE], abs=1e-9), seed
        assert (a[OUT_SSM_GAP] == b[OUT_SSM_GAP]) or abs(a[OUT_SSM_GAP] - b[OUT_SSM_GAP]) < 1e-9, seed
        # where the smooth law's problem is ill-conditioned, the command to 4x the reference's own sensitivity
        floor = functools.partial(reference_floor, plain, q, target, obstacles.with_stamp(None), last)
        assert_same_step(a, b, plain.params.dt, command_follows_pair=preset == "ssm-stop", floor=floor)
        scales.append(b[OUT_SPEED_SCALE])
    scales = np.array(scales)
    # the states cover every case of the monitor: standstill, slowed (scale mode only), unlimited
    assert (scales == 0.0).any() and (scales == 1.0).any()
    if preset == "safe+ssm":
        assert ((scales > 0.0) & (scales < 1.0)).any()
    else:
        assert np.isin(scales, (0.0, 1.0)).all()


def test_kernel_gap_is_iso_ts_15066_eq_1_by_hand():
    """The arm holds its pose (q̇ = 0: w = B = D = 0), a still hand 0.8 m away and a hand 0.3 m away
    coming straight at its closest point at 2.5 m/s: S_p = v_h (T_r + τ) + M, T_r = dt + age + latency,
    v_h = 1.6 m/s beyond 0.5 m (ISO 13855), the measured 2.5 m/s within it (above 2.0)."""
    dt, age, latency, tau, margin = 0.002, 0.01, 0.03, 0.02, 0.02
    params = Params.preset("ssm-stop", dt=dt, ssm_latency=latency, ssm_stop_latency=tau, ssm_margin=margin)
    ctrl = Controller(ROBOT, params, backend="kernel")
    pos, rot = ARM.ee_pose(Q0)
    pts = ARM.points(Q0)
    link_r = np.asarray(link_radii(ROBOT), dtype=float)
    t_r = dt + age + latency
    for gap, speed, v_h in ((0.8, 0.0, 1.6), (0.3, 2.5, 2.5)):
        centre = pos + np.array([0.0, gap + 0.0475 + link_r[-1], 0.05])  # beside the wrist
        d_all = segment_distances(pts, centre[None, :], np.array([0.0475]), link_r)[:, 0]
        k = int(np.argmin(d_all))
        i, j, _ = SEGMENTS[k]
        closest, _ = closest_on_segment(pts[i], pts[j], centre)
        toward = (closest - centre) / np.linalg.norm(closest - centre)
        hand = Obstacles(centre[None, :], speed * toward[None, :], np.array([0.0475]), 1.0,
                         kinds=("human:hand_finger",))
        ctrl.reset()
        res = ctrl.step(Q0, Target.hold(pos, rot), hand, now=1.0 + age)
        s_p = v_h * (t_r + tau) + margin
        assert 0.0 < d_all[k] - s_p  # beyond S_p: the least gap is the closest pair's
        assert res.separation_gap == pytest.approx(d_all[k] - s_p, abs=1e-9)
        assert res.speed_scale == 1.0 and np.abs(res.qd).max() < 1e-12
    # within S_p at standstill: the stop (scale 0), the gap negative by the hand's intrusion
    centre = pos + np.array([0.0, 0.1 + 0.0475 + link_r[-1], 0.05])
    d = float(segment_distances(pts, centre[None, :], np.array([0.0475]), link_r).min())
    moving = Target(pos, rot, np.array([0.1, 0.0, 0.0]))
    still = Obstacles(centre[None, :], np.zeros((1, 3)), np.array([0.0475]), 1.0, kinds=("human:hand_finger",))
    ctrl.reset()
    res = ctrl.step(Q0, moving, still, now=1.0 + age)
    assert d - (2.0 * (t_r + tau) + margin) < 0.0
    assert res.speed_scale == 0.0 and res.status == "standstill" and np.abs(res.qd).max() < 1e-12
    assert res.separation_gap < d - (2.0 * (t_r + tau) + margin)  # S_p(1) adds the task's motion


def _figures(res) -> tuple:
    return (res.collided, res.pfl_violation, res.contact_episodes,
            None if res.task_progress is None else round(res.task_progress, 3))


@pytest.mark.parametrize("preset,task", [("ssm-stop", "moving"), ("safe+ssm", "hold")])
def test_closed_loop_approach_gives_the_same_figures_on_both_backends(preset, task, monkeypatch):
    approach = approach_scenario(1, (0.1, 0.5), ROBOT, task=task)
    fast = run_law(approach, preset, "I", ROBOT)
    monkeypatch.setattr(controller, "_KERNEL", None)  # the numpy reference
    assert Controller(ROBOT, Params.preset(preset)).backend == "numpy"
    plain = run_law(approach, preset, "I", ROBOT)
    assert _figures(fast) == _figures(plain)
    assert fast.min_mesh_distance_m == pytest.approx(plain.min_mesh_distance_m, abs=1e-3)


def test_separation_constants_are_declared_once():
    from cobot_avoidance import layout
    from cobot_avoidance.safety import ssm

    assert separation.SSM_RANGE is layout.SSM_RANGE and separation.ISO_RADIUS_MAX is layout.ISO_RADIUS_MAX
    assert ssm.REACHING_SPEED_M_S is layout.REACHING_SPEED_M_S
