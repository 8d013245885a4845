"""The compiled step's floor and self pairs (``_kernel.c``: self_candidates, extra_contacts) against the numpy
reference (``environment.Floor``/``SelfPairs``, ``controller._extra_contacts``), which measures every listed pair.

The kernel skips a self pair unmeasured when a lower bound on the distance of its two axes is at least
r_sup + r_fitted(o) + r_link(s) (+1e-9 m): the distance of the segments' bounding spheres (centre the middle,
radius half the length), or of segment s from o's middle less o's half length. The pair is then no
candidate. It also computes an environment contact's
repulsion direction only when a law reads it (the paper law's closest pair, the smooth law's engaged rows).
Oracles, the numpy reference in both tests:

* the candidates themselves (``_kernel.environment_candidates``): the same pairs in the same order, d_o to
  1e-12 m, on random and nearly straight configurations where the bound is close to tight (collinear
  segments end to end: it is exact there) for the pairs near the region's edge, on both sides of it;
* the whole step: every field of the result vector to 1e-9 (``test_kernel_smooth.assert_same_step``), on
  random states of the Panda (88 self pairs) and the UR5 whose pairs are skipped, kept, candidates engaged
  or not, and the law's engaged pair (counted by the test with its own bound and the reference's contacts).
  Far pairs barely move the command (their rows are weak and seldom active), hence the first test.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target, environment
from cobot_avoidance.controller import _KERNEL
from cobot_avoidance.controller import OUT_QD
from cobot_avoidance.obstacles import Sphere
from test_kernel_smooth import assert_same_step, reference_floor

VARIANTS = {
    "safe": lambda: Params.preset("safe"),
    "safe-relative": lambda: Params.preset("safe", radius_speed="relative"),
    "paper+floor+self": lambda: Params(floor_height=0.0, self_clearance=True, link_radius="capsule"),
}


@functools.lru_cache(maxsize=None)
def _pair(name: str, variant: str) -> tuple[Controller, Controller]:
    robot = Robot.load(name)
    p = VARIANTS[variant]()
    return Controller(robot, p, "I", backend="kernel"), Controller(robot, p, "I", backend="numpy")


def _bound_slack(ctrl: Controller, q: np.ndarray) -> dict[tuple[int, int], float]:
    """Per self pair (s, o) at q: the larger of the two lower bounds on its axes' distance (module docstring),
    computed here from the segments' ends, less the region and the two radii, in [m] (>= 0: skipped)."""
    src = next(s for s in ctrl._sources if isinstance(s, environment.SelfPairs))
    pts = ctrl.robot.kinematics(q).points
    a, b = pts[ctrl._seg_a], pts[ctrl._seg_b]
    centre, half = 0.5 * (a + b), 0.5 * np.linalg.norm(b - a, axis=1)
    out = {}
    for s, o in src.pairs:
        d = b[s] - a[s]
        t = np.clip(np.dot(centre[o] - a[s], d) / max(float(np.dot(d, d)), 1e-300), 0.0, 1.0)
        bound = max(np.linalg.norm(centre[s] - centre[o]) - half[s] - half[o],
                    np.linalg.norm(centre[o] - a[s] - t * d) - half[o])
        out[(s, o)] = float(bound - src.fitted[o] - ctrl._link_r[s] - ctrl._region)
    return out


def _state(robot: Robot, rng) -> tuple[np.ndarray, Target, Obstacles, np.ndarray]:
    lo, hi = np.maximum(robot.lower_limit, -np.pi), np.minimum(robot.upper_limit, np.pi)
    q = rng.uniform(lo, hi)
    pose = robot.ee_pose(q)
    target = Target(pose.translation + rng.normal(0.0, 0.05, 3), pose.rotation)
    pts = robot.kinematics(q).points
    spheres = [Sphere(pts[int(rng.integers(len(pts)))] + rng.normal(0.0, 0.15, 3), 0.05, rng.normal(0.0, 0.3, 3))
               for _ in range(int(rng.integers(0, 2)))]
    last_qd = rng.uniform(-1.5, 1.5, robot.nv) * (rng.random() < 0.7)
    return q, target, Obstacles.of(spheres), last_qd


@pytest.mark.usefixtures("kernel_built")
def _same_steps(fast: Controller, plain: Controller, q: np.ndarray, target: Target, obstacles: Obstacles,
                last_qd: np.ndarray, command_follows_pair: bool) -> np.ndarray:
    """One step of both backends from the previous command ``last_qd`` [rad/s]: the same engaged pair and
    the same result (tests/test_kernel_smooth.assert_same_step). Returns the previous result they started from."""
    last = np.zeros_like(fast._last)
    last[OUT_QD:OUT_QD + fast.robot.nv] = last_qd
    fast._last, plain._last = last.copy(), last.copy()
    a = fast.step(q, target, obstacles).out.copy()
    b = plain.step(q, target, obstacles).out.copy()
    assert fast.last_engaged == plain.last_engaged
    assert_same_step(a, b, fast.params.dt, command_follows_pair,
                     functools.partial(reference_floor, plain, q, target, obstacles, last))
    return last


@pytest.mark.parametrize("variant", list(VARIANTS))
@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_the_skipped_and_lazily_directed_pairs_change_no_field(name, variant):
    fast, plain = _pair(name, variant)
    assert fast.backend == "kernel" and plain.backend == "numpy"
    robot = fast.robot
    rng = np.random.default_rng([*VARIANTS].index(variant) * 10 + ["panda", "ur5"].index(name))
    seen = dict(skipped=0, kept=0, near=0, candidates=0, not_engaged=0, engaged=0, law_self=0)
    for _ in range(60):
        q, target, obstacles, last_qd = _state(robot, rng)
        last = _same_steps(fast, plain, q, target, obstacles, last_qd, fast.params.law == "paper")
        slack = np.array(list(_bound_slack(fast, q).values()))
        skipped, kept, near = int((slack >= 0.0).sum()), int((slack < 0.0).sum()), int((abs(slack) < 0.005).sum())
        plain._last = last.copy()
        extra = [c for c in plain._extra_contacts(robot.kinematics(q)) if c.obstacle <= environment.SELF]
        seen["skipped"] += skipped
        seen["kept"] += kept
        seen["near"] += near
        seen["candidates"] += len(extra)
        seen["engaged"] += sum(c.activation > 0.0 for c in extra)
        seen["not_engaged"] += sum(c.activation <= 0.0 for c in extra)
        seen["law_self"] += str(plain.last_engaged).startswith("self")
    # the states exercise every branch: pairs skipped, kept, near the bound, candidates engaged and not, and
    # a self pair as the law's engaged one
    assert min(seen.values()) >= 3, seen


@pytest.mark.usefixtures("kernel_built")
@pytest.mark.parametrize("r_sup", [0.15, 0.3])
@pytest.mark.parametrize("name", ["panda", "ur5", "ur5e"])
def test_the_kernel_lists_the_reference_candidates(name, r_sup):
    """Every candidate of environment.Floor and SelfPairs (which measure every pair), and no other, in order,
    d_o to 1e-12 m and x to 1e-9. On the Panda, pairs whose bound is within 1 cm of skipping them are among them
    (a bound too eager by that much would drop them; the UR arms' candidates seldom come near it, the bound is
    the same code); on every arm, skipped pairs within 1 cm of being kept."""
    robot = Robot.load(name)
    ctrl = Controller(robot, Params.preset("safe", r_sup=r_sup), "I", backend="kernel")
    rng = np.random.default_rng(int(r_sup * 100) + len(name))
    lo, hi = np.maximum(robot.lower_limit, -np.pi), np.minimum(robot.upper_limit, np.pi)
    at_risk = just_skipped = capsules = 0
    for k in range(300):
        # random, or nearly straight (every joint near 0 or pi: segments close to collinear)
        q = rng.uniform(lo, hi) if k % 2 else np.clip(rng.choice([0.0, np.pi], robot.nv)
                                                      + rng.normal(0.0, 0.15, robot.nv), lo, hi)
        pts = robot.kinematics(q).points
        ref = [c for src in ctrl._sources
               for c in src.candidates(pts, ctrl._seg_a, ctrl._seg_b, ctrl._link_r, ctrl._region)]
        got = _KERNEL.environment_candidates(ctrl._plan, ctrl._prm, q)
        assert [(c.segment, c.code) for c in ref] == [(s, code) for s, code, _, _ in got]
        np.testing.assert_allclose([d for _, _, d, _ in got], [c.distance for c in ref], rtol=0, atol=1e-12)
        np.testing.assert_allclose([x for _, _, _, x in got], [c.x for c in ref], rtol=0, atol=1e-9)
        slack = _bound_slack(ctrl, q)
        # the segment pairs' (the robot's self-only capsule pairs, which follow them, have no such bound)
        listed = {(c.segment, environment.SELF - c.code) for c in ref if c.code <= environment.SELF and c.hold is None}
        capsules += sum(c.hold is not None for c in ref)  # a capsule pair carries its own hold
        at_risk += sum(-0.01 < slack[p] < 0.0 for p in listed)
        just_skipped += sum(0.0 <= v < 0.01 for v in slack.values())
    assert (at_risk >= 5 or name != "panda") and just_skipped >= 5, (at_risk, just_skipped)
    # the UR5's self-only capsule pair (robots/ur5.toml) is among the compared candidates; no other arm has one
    assert (capsules >= 100) if name == "ur5" else capsules == 0, capsules


def _inside_the_capsule_hold(robot: Robot, pair: environment.CapsulePair, rng) -> np.ndarray:
    """A random UR5 configuration whose self-only capsule pair is within 1 cm of contact either way (its
    elbow-wrist joint q4 swept on a 0.5 deg grid for the first such value past a random one)."""
    seg = robot.segment_endpoints
    while True:
        q = rng.uniform(-np.pi, np.pi, robot.nv)
        start = rng.uniform(-np.pi, np.pi)
        for q4 in start + np.deg2rad(np.arange(0.0, 360.0, 0.5)):
            q[3] = q4
            if abs(pair.distance(robot.kinematics(q).points, *seg)) < 0.01:
                return q


@pytest.mark.usefixtures("kernel_built")
@pytest.mark.parametrize("variant", ["safe", "safe-relative"])
def test_the_capsule_pair_within_its_hold_steps_the_same_on_both_backends(variant):
    """Whole steps (every field to 1e-9) where the UR5's self-only capsule pair is inside its hold or its
    capsules overlap: the damper's gap below the hold, not recovered with nothing near and recovered by the
    share a_max while a sphere engages the arm (laws.yielded), is the same in both, and the law engages the
    pair (self:C1-D: F-G|C1-D is no segment pair, so only the capsule pair gives it)."""
    fast, plain = _pair("ur5", variant)
    robot = fast.robot
    (cap,) = environment.capsule_pairs(robot)
    rng = np.random.default_rng(29)
    seen = dict(inside=0, overlap=0, law_pair=0, pressed=0)
    for _ in range(40):
        q = _inside_the_capsule_hold(robot, cap, rng)
        _, target, obstacles, last_qd = _state(robot, rng)
        pose = robot.ee_pose(q)
        target = Target(pose.translation + rng.normal(0.0, 0.05, 3), pose.rotation)
        last = _same_steps(fast, plain, q, target, obstacles, last_qd, False)
        d = cap.distance(robot.kinematics(q).points, *robot.segment_endpoints)
        seen["inside"] += 0.0 <= d < cap.hold
        seen["overlap"] += d < 0.0
        seen["law_pair"] += plain.last_engaged == "self:C1-D"
        plain._last = last.copy()
        seen["pressed"] += d < cap.hold and any(
            c.activation > 0.0 for c in plain._contacts(robot.kinematics(q), obstacles, plain._region, []))
    assert min(seen.values()) >= 5, seen
