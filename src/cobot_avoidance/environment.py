"""What the law keeps its distance from besides the obstacles: the floor and the robot's own links.

Each is a *pair source*: at one configuration it lists candidate pairs (:class:`Candidate`: a
movable segment, its distance d_o, P_r on the segment's axis, the nearest point P_o of the other
thing, the unit normal n̂ from P_o towards P_r, and the joint carrying P_o: 0, the world, for a still
one). The controller turns each candidate into a :class:`~cobot_avoidance.laws.Contact` with the
*relative* Jacobian J_0p = J_r(P_r) − J_o(P_o) of the two points (J_o: the carrier's point Jacobian,
zero for the world), so that n̂ᵀ J_0p q̇ = ḋ_o: both points move under the same q̇, and the row
constrains how fast they close, not P_r's speed against a P_o frozen at the previous command's
velocity (that made the Panda's wrist-vs-upper-arm row at rest feed on itself: each push moved the
proximal link towards the distal one, the next step's "obstacle velocity", and the row asked for
more). The Contact's witness velocity is then zero (the approach is in the row); the radius of
Fig. 4a is from P_o's speed (absolute, or relative to P_r with ``radius_speed = "relative"``), a_v of
eq. 13 with r_min as the margin, d̂_o from :func:`~cobot_avoidance.geometry.repulsion_direction`
with the relative Jacobian. Every law sees them like obstacles: the paper law when one is the
closest pair, the smooth law as one more one-sided row. A new kind of surrounding is one more class
with a ``candidates`` method, listed by :func:`sources`; neither the controller nor the laws change.

* :class:`Floor` (``Params.floor_height``): the plane z = h. For a segment [a, b], the distance from
  its lower end to the plane, closed form: d_o = min(a_z, b_z) − h − r_link, n̂ = +z, P_o = P_r
  projected on the plane; P_o is still. Segments the floor cannot approach (those moved only by
  joints about the vertical, e.g. the base and the shoulder) are left out.
* :class:`SelfPairs` (``Params.self_clearance``): pairs of segments carried by joints at least two
  apart (adjacent links share a joint and touch by construction), except those whose fitted capsules
  are already within r_min of each other at the robot's default q₀ (for the UR arms the wrists 1-3
  and the forearm-wrist 2, base-upper arm; for the Panda the wrist links 5-7 and the folded elbow:
  the capsules are coarser than the meshes there, and a short link between them keeps them so). The
  segment–segment closest points (:func:`~cobot_avoidance.geometry.segment_segment_distances`) give
  d_o = ‖P_r − P‖ − r_other − r_link, with r_other the other link's fitted capsule radius; the
  repulsion row is the relative normal velocity of the two closest points, n̂ᵀ(J_r(P_r) − J_o(P_o)) q̇
  (P_r on the segment further along the chain, P_o on the other one's capsule surface; the normal
  component of P_o's velocity is the same as its axis point's, the link being rigid).
* The robot's self-only capsule pairs (:class:`CapsulePair`, from its spec's ``self_capsules``, listed by
  :class:`SelfPairs` after the segment pairs): where a robot's segment capsules are too coarse to see two
  of its links meet (the UR5's wrist folding into its forearm), a pair of capsules fitted to the
  collision meshes of those parts, each on the line of one of the robot's segments, seen by the self
  clearance only (obstacles keep measuring the segment capsules). Same d_o, normal and witness as a
  segment pair, with the pair's own radii; the damper keeps the pair's ``hold`` but does not push it
  apart by itself: the capsules bound the meshes from outside, so a configuration inside the hold, or
  with the capsules overlapping, is not a collision.

No source pushes the arm out of its margin by itself (``Contact.recover`` 0): a floor's or a self pair's
margin r_min is a margin, not a contact, and an arm at rest inside one (a start pose, or where an
obstacle pushed it and stopped) must not move with nothing moving near it. Inside the hold the row only
forbids closing further (ḋ_o ≥ 0); while a *moving* obstacle engages the arm, which moves anyway, the
margins recover the share of the gap :func:`~cobot_avoidance.laws.margin_recovery` gives (a_v times the
obstacle's speed over :data:`~cobot_avoidance.layout.MARGIN_RECOVER_SPEED`, at most 1). With full
recovery always, 32 of the approach study's 200 start poses (seeds 0:200) moved with no obstacle at
all, up to 3.9 rad/s; with the share a_v alone, an arm beside a sphere that had stopped 8 cm off crept
out of the floor's margin at ~0.06 of the rate for seconds (issue 10's stop test). The price: the row
is one term of a weighted least-squares problem, so a task that keeps pulling a link into a margin leaks
through ḋ_o ≥ 0 (0.025 mm/s with a hold 0.3 m below the tool of the UR5's study start 7; docs/parameters.md).

Distances in [m]; the ``code`` of a candidate becomes ``Contact.obstacle``: :data:`FLOOR` for the
floor, ``SELF - k`` for segment k of the robot itself (always negative: never an obstacle index).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .geometry import segment_segment_distances
from .layout import FLOOR_CODE, IMMOBILE_ROW, SELF_CODE, SELF_GAP_EPS

#: ``Contact.obstacle`` of a floor contact (declared in :mod:`cobot_avoidance.layout`, which the compiled step shares).
FLOOR = FLOOR_CODE
#: ``Contact.obstacle`` of a self contact with segment k is ``SELF - k``.
SELF = SELF_CODE
#: A candidate whose normal row n̂ᵀJ_0p has no entry above this is left out (controller._extra_contacts).
IMMOBILE = IMMOBILE_ROW
_UP = np.array([0.0, 0.0, 1.0])
_UP.setflags(write=False)


@dataclass(frozen=True)
class Candidate:
    """One pair of a source (world frame, SI units).

    Attributes:
        segment: The segment pushed (index into ``Robot.segments``).
        code: ``Contact.obstacle`` of the pair (:data:`FLOOR`, or ``SELF - k``).
        distance: d_o, in [m].
        x: P_r = a + x (b − a) on the segment.
        point: P_r, in [m].
        witness: P_o, in [m].
        normal: Unit normal from P_o towards P_r.
        carrier: Joint carrying P_o (its velocity is that joint's point velocity); 0, the world, for a still P_o.
        hold: The gap the smooth law's damper keeps, in [m]; ``None``: r_min (the controller's).
        recover: The share of the gap below ``hold`` the damper pushes back out of by itself
            (``laws.Contact.recover``): 0 for every source (module docstring); the law raises it while a
            moving obstacle engages the arm (:func:`~cobot_avoidance.laws.yielded`).
    """

    segment: int
    code: int
    distance: float
    x: float
    point: np.ndarray
    witness: np.ndarray
    normal: np.ndarray
    carrier: int = 0
    hold: float | None = None
    recover: float = 0.0


@dataclass(frozen=True)
class CapsulePair:
    """A self-only capsule pair of the robot (module docstring; spec ``self_capsules``), resolved.

    Capsule k lies on the line of segment ``segment[k]``, a + t (b − a) for t in [``t0[k]``, ``t1[k]``]
    (fractions of the segment's length, either may lie outside [0, 1]), with radius ``radius[k]`` [m];
    index 0 is the distal capsule (P_r on it is pushed), 1 the proximal one. ``hold``: the gap the damper
    keeps, in [m], without ever pushing the two apart.
    """

    segment: tuple[int, int]
    t0: tuple[float, float]
    t1: tuple[float, float]
    radius: tuple[float, float]
    hold: float

    def cores(self, points: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray) -> tuple[np.ndarray, ...]:
        """The two capsules' core ends (p0, q0, p1, q1), in [m], at the control points ``points``."""
        out = []
        for k in range(2):
            a, b = points[seg_a[self.segment[k]]], points[seg_b[self.segment[k]]]
            out += [a + self.t0[k] * (b - a), a + self.t1[k] * (b - a)]
        return tuple(out)

    def closest(self, points: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray) -> tuple[float, float, np.ndarray,
                                                                                          np.ndarray]:
        """(the capsules' surface distance [m], negative where they overlap; the place x in [0, 1] of the
        closest point along the distal core; the closest points of the distal and the proximal core [m])."""
        p0, q0, p1, q1 = self.cores(points, seg_a, seg_b)
        g, xs, ys = segment_segment_distances(p0[None], q0[None], p1[None], q1[None])
        x, y = float(xs[0, 0]), float(ys[0, 0])
        return float(g[0, 0]) - self.radius[0] - self.radius[1], x, p0 + x * (q0 - p0), p1 + y * (q1 - p1)

    def distance(self, points: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray) -> float:
        """The capsules' surface distance, in [m] (negative: they overlap)."""
        return self.closest(points, seg_a, seg_b)[0]


def capsule_pairs(robot) -> tuple[CapsulePair, ...]:
    """The robot's self-only capsule pairs (its spec's ``self_capsules``), with segment indices and the
    ranges as fractions of each segment's length (a segment is rigid: its length is read at q₀).

    Raises:
        InputError: a pair's distal segment is not carried by a joint at least two after the proximal one's.
    """
    spec = getattr(robot, "spec", None)
    if spec is None or not spec.self_capsules:
        return ()
    from .errors import InputError

    names = [s.name for s in robot.segments]
    joints = robot.segment_joints
    seg_a, seg_b = robot.segment_endpoints
    pts = robot.kinematics(np.asarray(robot.q0 if robot.q0 is not None else np.zeros(robot.nv), dtype=float)).points
    out = []
    for i, c in enumerate(spec.self_capsules):
        s, o = names.index(c.distal), names.index(c.proximal)
        if joints[s] - joints[o] < 2:
            raise InputError("robot", f"{robot.name}: self_capsules[{i}]: segment {c.distal!r} (joint {joints[s]}) is "
                             f"not two joints past {c.proximal!r} (joint {joints[o]})",
                             "a distal segment carried by a joint at least two after the proximal one's")
        length = [float(np.linalg.norm(pts[seg_b[k]] - pts[seg_a[k]])) for k in (s, o)]
        if min(length) <= 0.0:
            raise InputError("robot", f"{robot.name}: self_capsules[{i}]: a segment has no length",
                             "segments of non-zero length")
        out.append(CapsulePair((s, o), (c.distal_along[0] / length[0], c.proximal_along[0] / length[1]),
                               (c.distal_along[1] / length[0], c.proximal_along[1] / length[1]),
                               (c.distal_radius, c.proximal_radius), c.hold))
    return tuple(out)


def describe(code: int, segment_names: tuple[str, ...]) -> str:
    """``"floor"``, ``"self:<segment>"`` or ``"obstacle <k>"`` for a ``Contact.obstacle`` value."""
    if code == FLOOR:
        return "floor"
    if code <= SELF:
        return f"self:{segment_names[SELF - code]}"
    return f"obstacle {code}"


class Floor:
    """The floor plane z = ``height`` [m] as a pair source (module docstring)."""

    def __init__(self, height: float, reaches: np.ndarray):
        self.height = float(height)
        self._segments = np.flatnonzero(reaches)

    @property
    def segments(self) -> np.ndarray:
        """The segments the floor can approach (:func:`floor_reaching`), ascending (the compiled step's list)."""
        return self._segments

    def candidates(self, points: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, link_r: np.ndarray,
                   below: float) -> list[Candidate]:
        out = []
        for s in self._segments:
            a, b = points[seg_a[s]], points[seg_b[s]]
            x = 0.0 if a[2] < b[2] else 1.0 if b[2] < a[2] else 0.5
            p = a + x * (b - a)
            d = float(p[2]) - self.height - float(link_r[s])
            if d < below:
                out.append(Candidate(int(s), FLOOR, d, x, p, np.array([p[0], p[1], self.height]), _UP))
        return out


class SelfPairs:
    """The robot's own non-adjacent link capsules as a pair source (module docstring).

    Args:
        pairs: (distal segment, proximal segment) index pairs.
        fitted: (S,) the fitted capsule radii, in [m] (the other link's size).
        joints: (S,) the joint carrying each segment.
        capsules: The robot's self-only capsule pairs (:func:`capsule_pairs`), listed after the segment pairs.
    """

    def __init__(self, pairs: list[tuple[int, int]], fitted: np.ndarray, joints: np.ndarray,
                 capsules: tuple[CapsulePair, ...] = ()):
        self.pairs = tuple(pairs)
        self.capsules = tuple(capsules)
        self._near = np.array([p[0] for p in pairs], dtype=int)
        self._far = np.array([p[1] for p in pairs], dtype=int)
        self._fitted = np.asarray(fitted, dtype=float)
        self._joints = np.asarray(joints, dtype=int)

    @property
    def fitted(self) -> np.ndarray:
        """(S,) the fitted capsule radii, in [m] (the compiled step's copy)."""
        return self._fitted

    def candidates(self, points: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, link_r: np.ndarray,
                   below: float) -> list[Candidate]:
        return self._pair_candidates(points, seg_a, seg_b, link_r, below) + self._capsule_candidates(
            points, seg_a, seg_b, below)

    def _pair_candidates(self, points, seg_a, seg_b, link_r, below) -> list[Candidate]:
        if not self.pairs:
            return []
        a, b = points[seg_a], points[seg_b]
        _, xs, ys = segment_segment_distances(a, b, a, b)  # (S, S): every segment against every other
        x, y = xs[self._near, self._far], ys[self._near, self._far]
        a1, b1, a2, b2 = a[self._near], b[self._near], a[self._far], b[self._far]
        p1 = a1 + x[:, None] * (b1 - a1)
        p2 = a2 + y[:, None] * (b2 - a2)
        gap = np.linalg.norm(p1 - p2, axis=1)
        d = gap - self._fitted[self._far] - link_r[self._near]
        out = []
        for k in np.flatnonzero(d < below):
            s, o = int(self._near[k]), int(self._far[k])
            n = (p1[k] - p2[k]) / gap[k] if gap[k] > SELF_GAP_EPS else np.zeros(3)
            w = p2[k] + n * self._fitted[o]  # the other capsule's surface point nearest P_r
            out.append(Candidate(s, SELF - o, float(d[k]), float(x[k]), p1[k], w, n, int(self._joints[o])))
        return out

    def _capsule_candidates(self, points, seg_a, seg_b, below) -> list[Candidate]:
        """The self-only capsule pairs nearer than ``below`` [m]: P_r on the distal core, P_o on the
        proximal capsule's surface, x = P_r's place on the distal segment's line (module docstring)."""
        out = []
        for c in self.capsules:
            d, x, pr, po = c.closest(points, seg_a, seg_b)
            if not d < below:
                continue
            gap = float(np.linalg.norm(pr - po))
            n = (pr - po) / gap if gap > SELF_GAP_EPS else np.zeros(3)
            s, o = c.segment
            out.append(Candidate(s, SELF - o, d, c.t0[0] + x * (c.t1[0] - c.t0[0]), pr, po + n * c.radius[1], n,
                                 int(self._joints[o]), c.hold, 0.0))
        return out


def self_pairs(robot, fitted: np.ndarray, r_min: float) -> list[tuple[int, int]]:
    """The (distal, proximal) segment pairs :class:`SelfPairs` watches for ``robot`` (module
    docstring): joints at least two apart, fitted capsules at least r_min [m] apart at the default q₀
    (the neutral configuration without one)."""
    q = np.asarray(robot.q0 if robot.q0 is not None else np.zeros(robot.nv), dtype=float)
    pts = robot.kinematics(q).points
    seg_a, seg_b = robot.segment_endpoints
    joints = robot.segment_joints
    out = []
    for s in range(len(joints)):
        for o in range(len(joints)):
            if joints[s] - joints[o] < 2:  # s must be at least two joints further along the chain
                continue
            d, _, _ = segment_segment_distances(pts[seg_a[s]][None], pts[seg_b[s]][None], pts[seg_a[o]][None],
                                                pts[seg_b[o]][None])
            if float(d[0, 0]) - fitted[s] - fitted[o] >= r_min:
                out.append((s, o))
    return out


def floor_reaching(robot, samples: int = 8) -> np.ndarray:
    """(S,) whether each segment can move vertically at all (its ends' vertical velocity is not zero at
    every one of ``samples`` random configurations): the base and links turned only about the vertical
    axis cannot approach the floor."""
    rng = np.random.default_rng(0)
    lo = np.maximum(robot.lower_limit, -np.pi)
    hi = np.minimum(robot.upper_limit, np.pi)
    seg_a, seg_b = robot.segment_endpoints
    joints = robot.segment_joints
    from .robot import point_jacobian

    reach = np.zeros(len(joints), dtype=bool)
    for _ in range(samples):
        kin = robot.kinematics(rng.uniform(lo, hi))
        for s, j in enumerate(joints):
            if j > 0:
                for e in (seg_a[s], seg_b[s]):
                    reach[s] |= bool(np.abs(point_jacobian(kin, int(j), kin.points[e])[2]).max() > 1e-9)
    return reach


def sources(robot, params, fitted: np.ndarray) -> tuple:
    """The pair sources ``params`` switches on for ``robot`` (``fitted``: its capsule radii, in [m])."""
    out: list = []
    if params.floor_height is not None:
        out.append(Floor(params.floor_height, floor_reaching(robot)))
    if params.self_clearance:
        out.append(SelfPairs(self_pairs(robot, fitted, params.r_min), fitted, robot.segment_joints,
                             capsule_pairs(robot)))
    return tuple(out)
