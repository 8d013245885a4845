"""An arm at rest inside one of its own margins stays at rest with nothing moving near it.

The floor's and the self pairs' margins (r_min = 5 cm, :mod:`cobot_avoidance.environment`) are margins,
not contacts. With the damper recovering all of a gap below them at the CLIK rate, 32 of the approach
study's 200 start poses (seeds 0:200, the hold task at q0, no obstacle) moved by themselves, up to
3.9 rad/s. Inside a margin the row now only stops the gap closing; the margins recover the share
a_v · min(1, v_o / 0.1 m/s) of their gap while an obstacle moving at v_o engages the arm
(:func:`cobot_avoidance.laws.margin_recovery`), so an arm beside an obstacle that stopped comes to rest
too (issue 10's stop test, tests/test_task_yield.py).

Oracles: the margins are measured here from the control points of tests/oracles.py (Pinocchio on a
Data of its own) and the fitted link radii — the floor distance as the lower end's height less the
link's radius, a self distance by sampling both segments —; the share and the row's target by hand.
Both backends.
"""

from __future__ import annotations

import numpy as np
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target, laws
from cobot_avoidance.approach import approach_scenario
from cobot_avoidance.layout import FLOOR_CODE, MARGIN_RECOVER_SPEED, SELF_CODE
from cobot_avoidance.link_radii import link_radii

from oracles import B, SEGMENTS, Arm

ROBOT = Robot.load("ur5")
ARM = Arm(ROBOT)
SAFE = Params.preset("safe")
SSM = Params.preset("safe+ssm")
LINK_R = link_radii(ROBOT)
#: Study starts (approach_scenario seeds, band 0.1–0.5 m/s) inside the floor's margin (7, 8: the elbow end
#: of the forearm 1.6 / 2.3 cm above the table) and inside self margins (35, 64: the forearm's capsule
#: 2 cm into the base's).
FLOOR_STARTS = (7, 8)
SELF_STARTS = (35, 64)


def _q0(seed: int) -> np.ndarray:
    return np.array(approach_scenario(seed, (0.1, 0.5), ROBOT, SAFE).scenario.q0, dtype=float)


def _floor_distance(q: np.ndarray) -> float:
    """Least height above the table (z = 0) of a movable segment's capsule, in [m]: each segment's lower end
    less its link's radius (the floor's d_o, environment.Floor), leaving out a segment whose lower end is
    B (on the shoulder-lift axis: its height is fixed, and no command changes that distance; B–C's
    capsule is 1.3 mm above the table there)."""
    pts = ARM.points(q)
    out = np.inf
    for k, (a, b, j) in enumerate(SEGMENTS):
        low = a if pts[a, 2] <= pts[b, 2] else b
        if j >= 2 and low != B:
            out = min(out, float(pts[low, 2] - LINK_R[k]))
    return out


def _segment_gap(pts: np.ndarray, i: int, k: int) -> float:
    """Capsule–capsule distance of segments i and k, in [m], by sampling 401 points on each axis (the
    closest points of two segments are within 1/400 of a length of two samples)."""
    (a1, b1, _), (a2, b2, _) = SEGMENTS[i], SEGMENTS[k]
    t = np.linspace(0.0, 1.0, 401)[:, None]
    p = pts[a1] + t * (pts[b1] - pts[a1])
    r = pts[a2] + t * (pts[b2] - pts[a2])
    return float(np.sqrt(((p[:, None, :] - r[None, :, :]) ** 2).sum(-1)).min()) - LINK_R[i] - LINK_R[k]


def _varying_pairs() -> list[tuple[int, int]]:
    """Segment pairs carried by joints at least two apart whose distance changes with q (over 6 random
    configurations): O–A|B–C, C1–D|E–F and D–E|F–G keep a constant distance, which no command changes."""
    rng = np.random.default_rng(0)
    qs = [rng.uniform(-np.pi, np.pi, 6) for _ in range(6)]
    out = []
    for i, (_, _, j1) in enumerate(SEGMENTS):
        for k, (_, _, j2) in enumerate(SEGMENTS):
            if k > i and abs(j1 - j2) >= 2:
                gaps = [_segment_gap(ARM.points(q), i, k) for q in qs]
                if max(gaps) - min(gaps) > 1e-6:
                    out.append((i, k))
    return out


def _self_distance(q: np.ndarray) -> float:
    """Least capsule–capsule distance of two segments that can move relative to each other, in [m]."""
    pts = ARM.points(q)
    return min(_segment_gap(pts, i, k) for i, k in _varying_pairs())


def _hold_run(q: np.ndarray, params: Params, backend: str, steps: int = 1000) -> float:
    """Largest ‖q̇‖ [rad/s] over ``steps`` closed-loop steps holding the pose at q, no obstacle."""
    pose = ROBOT.ee_pose(q)
    target = Target.hold(pose.translation, pose.rotation)
    ctrl = Controller(ROBOT, params, "I", backend=backend)
    top = 0.0
    for _ in range(steps):
        qd = ctrl.step(q, target, Obstacles.empty()).qd
        top = max(top, float(np.linalg.norm(qd)))
        q = q + qd * params.dt
    return top


@pytest.fixture(params=["numpy", "kernel"])
def backend(request):
    if request.param == "kernel":
        request.getfixturevalue("kernel_built")
    return request.param


@pytest.mark.parametrize("seed", FLOOR_STARTS)
def test_the_floor_starts_are_inside_the_floor_margin(seed):
    assert 0.0 < _floor_distance(_q0(seed)) < SAFE.r_min


@pytest.mark.parametrize("seed", SELF_STARTS)
def test_the_self_starts_are_inside_a_self_margin(seed):
    assert _self_distance(_q0(seed)) < SAFE.r_min


@pytest.mark.parametrize("preset", [SAFE, SSM], ids=["safe", "safe+ssm"])
@pytest.mark.parametrize("seed", FLOOR_STARTS + SELF_STARTS)
def test_an_arm_at_rest_inside_its_own_margin_stays_at_rest(seed, preset, backend):
    """Holding its pose with nothing near, the command stays below 1e-9 rad/s for 1 s (it was 0.9–3.9 rad/s)."""
    assert _hold_run(_q0(seed), preset, backend) < 1e-9  # rounding: the kernel holds to ~1e-14


def test_the_study_starts_never_move_with_nothing_near(kernel_built):
    """All 200 study starts (seeds 0:200), the hold task, no obstacle, 1 s: the command stays below 1e-9 rad/s."""
    moving = [s for s in range(200) if _hold_run(_q0(s), SSM, "kernel") > 1e-9]
    assert moving == []


def test_a_task_pulling_the_arm_into_the_table_is_held_near_where_it_was(backend):
    """From seed 7's start (the forearm 2.4 cm above the table), a hold target 0.3 m below the tool: the
    margin does not push the arm up (nothing moves near it), and the task does not pull it down by more
    than 0.1 mm in 1 s. Not zero: the row is one term of a weighted least-squares problem, and the task's
    pull leaks through it (0.025 mm/s on the kernel, measured over 20 s; docs/parameters.md)."""
    q = _q0(7)
    pose = ROBOT.ee_pose(q)
    target = Target.hold(pose.translation - np.array([0.0, 0.0, 0.3]), pose.rotation)
    ctrl = Controller(ROBOT, SAFE, "I", backend=backend)
    d0 = _floor_distance(q)
    lowest = highest = d0
    for _ in range(1000):
        q = q + ctrl.step(q, target, Obstacles.empty()).qd * SAFE.dt
        d = _floor_distance(q)
        lowest, highest = min(lowest, d), max(highest, d)
    assert d0 < SAFE.r_min - 0.02
    assert lowest > d0 - 1e-4
    assert highest < d0 + 1e-4


# ---- the share, by hand ------------------------------------------------------------------------------

def _contact(obstacle: int, activation: float, velocity, distance: float = 0.1, hold: float | None = None,
             recover: float = 1.0) -> laws.Contact:
    z = np.zeros(3)
    return laws.Contact(4, obstacle, distance, z, z, np.zeros((3, 6)), np.array([0.0, 0.0, 1.0]), z, 0.0, 0.15,
                        activation, np.asarray(velocity, dtype=float), hold=hold, recover=recover)


@pytest.mark.parametrize(("a", "v", "share"), [
    (0.5, 0.0, 0.0),     # an obstacle at rest: nothing
    (0.5, 0.05, 0.25),   # half of MARGIN_RECOVER_SPEED: half of a_v
    (0.5, 0.1, 0.5),     # at it: a_v
    (0.5, 1.9, 0.5),     # faster: still a_v
    (1.0, 3.0, 1.0),
    (0.0, 1.0, 0.0),     # at the region's border
])
def test_the_share_is_the_activation_times_the_obstacle_speed_over_0_1_m_s(a, v, share):
    assert MARGIN_RECOVER_SPEED == 0.1
    assert laws.margin_recovery([_contact(0, a, [0.0, v, 0.0])]) == pytest.approx(share, abs=1e-15)


def test_the_share_is_the_largest_over_the_obstacles_and_ignores_the_margins_themselves():
    engaged = [_contact(0, 0.9, [0.0, 0.0, 0.0]),         # close but still: 0
               _contact(1, 0.3, [0.2, 0.0, 0.0]),         # 0.3
               _contact(2, 0.6, [0.0, 0.03, 0.04]),       # 0.6 * 0.5 = 0.3
               _contact(3, 0.4, [0.0, 0.0, -0.09]),       # 0.36
               _contact(FLOOR_CODE, 1.0, [1.0, 0.0, 0.0]),  # the floor's own pair: not an obstacle
               _contact(SELF_CODE, 1.0, [1.0, 0.0, 0.0])]
    assert laws.margin_recovery(engaged) == pytest.approx(0.36, abs=1e-15)


def test_inside_the_hold_a_margin_row_asks_the_share_of_the_gap_back_and_an_obstacle_row_all_of_it():
    """Row targets with k_e = 20/s and no acceleration limits (shaped_gain is k_e·gap): a floor pair 2 cm
    inside its hold asks ḋ ≥ 0 with a sphere at rest, 0.5·20·0.02 = 0.2 m/s with a sphere at 0.1 m/s and
    a_v = 0.5; the sphere's own pair, 3 cm inside a hold of 5 cm, asks its approach speed plus all of
    its gap back, 0.1 + 20·0.03."""
    inp = laws.LawInput(mode="I", J=np.eye(6), task_rhs=np.zeros(6), qd_task=np.zeros(6), closest=None,
                        contacts=lambda d: [], pairs=lambda d: [], damping=0.0, v_rep=0.5, r_min=0.05, r_sup=0.15,
                        eps=0.05, lambda_max=0.05, k_e=20.0)
    floor = _contact(FLOOR_CODE, 1.0, [0.0, 0.0, 0.0], distance=0.03, hold=0.05, recover=0.0)
    for v, want in ((0.0, 0.0), (0.1, 0.2)):
        sphere = _contact(0, 0.5, [0.0, 0.0, v], distance=0.02, hold=0.05)  # along d̂_o: towards P_r
        floor_y, sphere_y = laws.yielded([floor, sphere])
        assert laws.row_target(floor_y, inp) == pytest.approx(want, abs=1e-12)
        assert laws.row_target(sphere_y, inp) == pytest.approx(v + 20.0 * 0.03, abs=1e-12)
