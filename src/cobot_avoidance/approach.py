"""Randomized approach scenarios: spheres thrown and people reaching or walking at the arm.

The safety study of `cobot-avoid approach` (issue 9). For one integer seed, one *obstacle kind*,
one *task* and one speed band, :func:`approach_scenario` draws

* a configuration q₀ uniformly within the joint ranges θ₁, θ₄…θ₆ ∈ [−π, π], θ₂ ∈ [−π, 0]
  (upper arm above the horizontal), θ₃ ∈ [−π, π], rejected while σ_min of the end-effector
  Jacobian is below ``sigma_min`` (default 0.05, the damping threshold ε: the start is not near a
  singularity), while two non-adjacent links' collision meshes are closer than 1 cm, or while a
  fitted link capsule reaches below the table top z = 0 (:mod:`cobot_avoidance.link_radii`);
* an aimed point uniformly on the axis of one segment of :data:`AIMS` [``aim``]: ``"any"`` (the
  shoulder A–B and every segment beyond it, one chosen uniformly), ``"beyond-shoulder"`` (B–C …
  F–G, the generator before issue 9) or ``"shoulder"`` (A–B only);
* the obstacle (:data:`OBSTACLE_KINDS`):

  - ``sphere``: one sphere of radius 0.05 m (a hand: kind ``human:hand_finger``) moving at a speed
    drawn uniformly in the band, along a direction uniform on the sphere, through the aimed point;
  - ``spheres3``: two hands (r = 0.05 m) and an elbow (r = 0.07 m, ``human:upper_arm_elbow``) of
    one person: a common direction uniform on the sphere, each sphere's own within 45° of it, each
    aimed at a point of its own segment (three different segments when the aim allows), each at
    its own speed in the band, arriving at their points within :data:`SPHERES3_WINDOW` (0.2 s) of
    each other;
  - ``human-reach``: a person (:class:`cobot_avoidance.humans.Human`) standing on the floor
    z = −0.75 m (the robot on a 0.75 m table), the pelvis 0.25–0.6 m from the aimed point
    horizontally and at least :data:`TABLE_RADIUS` from the robot's base axis, facing the point
    within ±0.4 rad, reaches with the right or left hand (the forearm follows) at the point, with a
    minimum-jerk profile at a peak hand speed drawn in the band, from a start drawn in 0.2–0.6 s;
  - ``human-walk``: a person walking at a speed drawn in the band along a horizontal line in a
    uniform direction that passes the aimed point at a lateral offset uniform in ±0.6 m (the line
    at least :data:`TABLE_RADIUS` from the base axis): some walk past, some into the arm.

  Every obstacle starts clear of every fitted capsule by max(r_sup + 2 cm, v · ``lead_time``)
  (``r_sup``: the largest of the presets'; ``lead_time`` 0.5 s by default, so a fast obstacle is seen
  at least that long before it could touch; 0 gives the generator before issue 9) and the run lasts
  until it is as far beyond the arm on the other side (a reach: until 0.5 s after the hand arrived).
  A sphere does not come from under the table (its start is above z = its radius), and draws that
  start in contact are redrawn. A throw whose straight path crosses the fixed base's capsule
  (segment O–A) is *kept* and flagged ``crosses_base`` (``redraw_base=True`` redraws it, as before
  issue 9): no law can move the base out of the way, so there the figure that must hold is PFL;
* the task (:data:`TASKS`): ``hold`` keeps q₀'s pose; ``moving`` moves the end-effector along a
  straight line of length L uniform in 0.3–0.6 m (orientation held, the quintic of
  :mod:`cobot_avoidance.tasks` over the whole run, peak speed 1.875 L / T ≤ 0.5 m/s) *towards the
  region the obstacle comes from* (against the sphere's velocity; from the aimed point to the
  reaching hand's rest position; against the walking direction), so that the robot's own task can
  carry it into the person. The obstacle then aims at where the arm is halfway along the path and
  arrives there at T/2, when the task is at its peak speed. The line must be reachable: it is
  followed by inverse kinematics in 1 cm steps (:func:`task_path`), within the joint limits, with
  σ_min ≥ 0.05, above the table and without self-contact, or the draw is redrawn.

The same seed gives the same approach under every law (the draw does not depend on the law).
:func:`run_approach` simulates one approach and measures it against the UR5's collision meshes;
:func:`run_study` runs a grid of laws × modes × kinds × tasks × bands; :func:`study_report` prints it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pinocchio as pin

from .collision import MeshDistance
from .errors import InputError, check_number, suggest
from .geometry import segment_segment_distances, segment_sphere_distances
from .link_radii import link_radii
from .metrics import compute_metrics
from .params import Params
from .robot import SEGMENT_TABLE, Robot
from .scenarios import ObstacleSpec, Scenario
from .simulate import simulate
from .tracks import obstacles_at

#: Segments beyond the shoulder (indices into robot.segments): B–C, C–C1, C1–D, D–E, E–F, F–G.
TARGET_SEGMENTS = (2, 3, 4, 5, 6, 7)
#: The shoulder segment A–B and the fixed base O–A.
SHOULDER_SEGMENT, BASE_SEGMENT = 1, 0
#: Segments each ``aim`` draws from (uniformly).
AIMS: dict[str, tuple[int, ...]] = {"any": (SHOULDER_SEGMENT, *TARGET_SEGMENTS),
                                    "beyond-shoulder": TARGET_SEGMENTS, "shoulder": (SHOULDER_SEGMENT,)}
#: Obstacle kinds and tasks of the study.
OBSTACLE_KINDS = ("sphere", "spheres3", "human-reach", "human-walk")
TASKS = ("hold", "moving")
#: The study's speed bands, in [m/s]: up to a walking person (1.6) and a reaching hand (2.0, ISO 13855).
BANDS: tuple[tuple[float, float], ...] = ((0.0, 0.5), (0.5, 1.0), (1.0, 1.6), (1.6, 2.0))
#: The law that switches avoidance off (CLIK alone), and the mode its runs are reported with.
NO_LAW, NO_MODE = "none", "-"

OBSTACLE_RADIUS = 0.05  # [m] a hand
HAND_KIND, ELBOW_KIND = "human:hand_finger", "human:upper_arm_elbow"
#: The three spheres of ``spheres3``: (radius [m], kind).
SPHERES3 = ((OBSTACLE_RADIUS, HAND_KIND), (OBSTACLE_RADIUS, HAND_KIND), (0.07, ELBOW_KIND))
SPHERES3_WINDOW = 0.2  # [s] the three arrivals fall within this window
SPHERES3_CONE = math.pi / 4  # [rad] half-angle of the cone of the three directions
START_MARGIN = 0.02  # [m] beyond r_sup + fitted radius
#: Default lead time, in [s]: an obstacle starts at least v · LEAD_TIME beyond the capsules.
LEAD_TIME = 0.5
FLOOR_Z = -0.75  # [m] the people's floor: the robot stands on a 0.75 m table
#: People keep the pelvis at least this far from the robot's base axis (the table), in [m].
TABLE_RADIUS = 0.45
REACH_DISTANCE = (0.25, 0.6)  # [m] horizontal pelvis - aimed point
REACH_YAW = 0.4  # [rad] the person faces the aimed point within ±this
REACH_START = (0.2, 0.6)  # [s] when the reach starts (hold task)
HOLD_AFTER = 0.5  # [s] a reach run lasts this long after the hand arrived
WALK_OFFSET = 0.6  # [m] |lateral offset| of the walking line from the aimed point
SWING_MARGIN = 0.2  # [m] the walker's swinging hands reach this far beyond the rest pose's capsules
TASK_LENGTH = (0.3, 0.6)  # [m] the moving task's line
TASK_PEAK_SPEED = 0.5  # [m/s] its largest peak speed: 1.875 L / T <= this
MIN_JERK_PEAK = 1.875  # peak of ds/dτ of the quintic 10τ³ − 15τ⁴ + 6τ⁵
#: The mesh query runs only when the capsule bound is below this, in [m]; above it the bound is
#: recorded (exact skip: the meshes lie inside the capsules).
MESH_EXACT_BELOW = 0.01
#: Accepted obstacle speeds, in [m/s]. Below 1 cm/s a throw lasts minutes of simulated time per
#: seed (the path is up to ~3 m); above 10 m/s nothing in a workcell moves.
MIN_SPEED, MAX_SPEED = 0.01, 10.0
#: Redraws of one seed before giving up (a band, aim or kind that cannot be drawn).
MAX_DRAWS = 2000
#: The options of the generator before issue 9 (its figures reproduce with them).
LEGACY = {"aim": "beyond-shoulder", "redraw_base": True, "lead_time": 0.0}


# --- inputs ----------------------------------------------------------------------------------------

def check_speeds(speeds) -> tuple[float, float]:
    """The (low, high) speed range as floats, ``MIN_SPEED <= low <= high <= MAX_SPEED``, else InputError."""
    allowed = f"(low, high) in m/s with {MIN_SPEED:g} <= low <= high <= {MAX_SPEED:g}"
    try:
        lo, hi = speeds
    except (TypeError, ValueError):
        raise InputError("speeds", "must be a pair (low, high)", allowed) from None
    lo = check_number(lo, "speeds", minimum=MIN_SPEED, maximum=MAX_SPEED, allowed=allowed)
    hi = check_number(hi, "speeds", minimum=lo, maximum=MAX_SPEED, allowed=allowed)
    return lo, hi


def draw_range(band) -> tuple[float, float]:
    """The speeds a band draws from, in [m/s]: the band itself (:func:`check_speeds`), except that a
    band starting at 0 draws from :data:`MIN_SPEED` (band 0–0.5 draws from 0.01–0.5)."""
    try:
        lo, hi = band
    except (TypeError, ValueError):
        return check_speeds(band)  # the same error
    if isinstance(lo, (int, float)) and not isinstance(lo, bool) and lo == 0:
        lo = MIN_SPEED
    return check_speeds((lo, hi))


def band_label(band) -> str:
    """``"0.5-1"`` for (0.5, 1.0) m/s (as the campaigns label them)."""
    return f"{band[0]:g}-{band[1]:g}"


def _choice(value: str, name: str, valid: Sequence[str]) -> str:
    if not isinstance(value, str) or value not in valid:
        raise InputError(name, f"unknown value {value!r}", suggest(str(value), valid))
    return value


def law_names() -> tuple[str, ...]:
    """The laws: ``"none"`` (avoidance off) and every preset of :data:`~cobot_avoidance.params.PRESETS`,
    read when called (presets added later are laws too)."""
    from .params import PRESETS

    return (NO_LAW, *PRESETS)


def law_setup(law: str) -> tuple[Params, bool]:
    """(parameters, avoidance on) of a law: a preset, or ``"none"`` (the paper's parameters, avoidance
    off); InputError on field ``law`` otherwise."""
    _choice(law, "law", law_names())
    return (Params(), False) if law == NO_LAW else (Params.preset(law), True)


def _r_sup_max(params: Params | None) -> float:
    """The largest r_sup of the presets (and of ``params``): the draw is the same under every law."""
    from .params import PRESETS

    values = [Params.preset(name).r_sup for name in PRESETS] + [Params().r_sup]
    if params is not None:
        values.append(params.r_sup)
    return max(values)


# --- results ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TaskPath:
    """The moving task's line, followed by inverse kinematics.

    Attributes:
        displacement: The end-effector's straight displacement, base frame, in [m].
        nodes: (N + 1, nv) configurations at s = i / N of the line (N even), in [rad].
    """

    displacement: np.ndarray
    nodes: np.ndarray

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.displacement))

    @property
    def q_mid(self) -> np.ndarray:
        """The configuration halfway (s = 1/2: the quintic's state at T/2)."""
        return self.nodes[(len(self.nodes) - 1) // 2]

    @property
    def q_end(self) -> np.ndarray:
        return self.nodes[-1]


@dataclass(frozen=True)
class Approach:
    """One generated approach.

    Attributes:
        seed: The seed it was drawn from.
        scenario: The scenario.
        segment: Index of the segment aimed at (the first sphere's for ``spheres3``).
        target: The aimed point on that segment's axis, in [m] (at q₀; for the moving task, where
            the arm is halfway along its path).
        direction: Unit direction of the obstacle's approach (the first sphere's; the reaching
            hand's; the walking direction).
        speed: Obstacle speed, in [m/s] (the fastest sphere; the peak hand speed; the walking speed).
        sigma_min: σ_min of the end-effector Jacobian at q₀.
        obstacle, task: Kind and task (:data:`OBSTACLE_KINDS`, :data:`TASKS`).
        band: The speeds drawn from, (low, high) in [m/s].
        aim: ``"shoulder"`` or ``"beyond-shoulder"`` (``spheres3``: ``"shoulder"`` when any sphere
            is aimed at A–B); a walk: ``"into"`` when the walking person's capsules (the track,
            sampled every 10 ms) meet the arm's fitted capsules held where the person arrives,
            ``"past"`` otherwise.
        crosses_base: The obstacle's path (a sphere's straight path; a person's capsules, sampled
            every 10 ms) meets the fixed base's capsule O–A.
        segments, speeds, targets: Every sphere's segment, speed and aimed point.
        fractions: Where each aimed point is along its segment (0: proximal end, 1: distal end).
        arrival_s: When the (first) obstacle reaches its aimed point, in [s].
        origin: Where the obstacle comes from at t = 0, in [m] (the first sphere's centre, the
            reaching hand's palm, the walker's pelvis point on the floor).
        task_path: The moving task's line (``None`` for ``hold``).
        task_peak_speed_mps: The moving task's peak speed 1.875 L / T, in [m/s] (``None`` for hold).
    """

    seed: int
    scenario: Scenario
    segment: int
    target: np.ndarray
    direction: np.ndarray
    speed: float
    sigma_min: float
    obstacle: str = "sphere"
    task: str = "hold"
    band: tuple[float, float] = (0.1, 0.5)
    aim: str = "beyond-shoulder"
    crosses_base: bool = False
    segments: tuple[int, ...] = ()
    speeds: tuple[float, ...] = ()
    targets: tuple[np.ndarray, ...] = ()
    fractions: tuple[float, ...] = ()
    arrival_s: float = math.nan
    origin: np.ndarray | None = None
    task_path: TaskPath | None = None
    task_peak_speed_mps: float | None = None


@dataclass(frozen=True)
class ApproachResult:
    """Outcome of one simulated approach.

    Attributes:
        seed, mode, avoidance, speed, segment: As run (``segment`` is the one aimed at).
        min_mesh_distance_m: Minimum signed distance obstacle – collision meshes, in [m].
        collided: ``min_mesh_distance_m <= 0``.
        hit_link: Name of the collision geometry nearest at that minimum (e.g. ``forearm_link_0``).
        min_clearance_m: Minimum axis (or capsule, safe preset) clearance seen by the controller, in [m].
        time_s: Time of the minimum, in [s].
        saturated_fraction: Fraction of steps where saturation acted.
        law, obstacle, task, band, aim, crosses_base: The study's cell (``band`` as ``"0.5-1"``).
        pfl_violation: Some contact's robot speed towards the person exceeded its permissible speed
            (ISO/TS 15066 Annex A); ``None`` when the metrics do not judge contacts.
        robot_speed_at_contact_mps, permissible_speed_mps, body_region: Of the most severe contact
            (:func:`worst_contact`); ``None`` without contact.
        task_progress: Fraction of the task completed, 0–1 (``None`` when the metrics do not give it).
        contact_episodes: Number of contact episodes (``None`` when the metrics do not give them).
        task_length_m, task_peak_speed_mps: The moving task's line (``None`` for hold).
        min_floor_clearance_m, floor_collided: The lowest collision-mesh point of the moving links above
            the table the base stands on (z = 0), in [m], and whether it went below it; ``None`` when
            not measured. A law that escapes an obstacle through the table has not escaped it.
        min_self_distance_m, self_collided: The least distance between non-adjacent links' collision
            meshes, in [m], and whether they touched; ``None`` when not measured.
    """

    seed: int
    mode: str
    avoidance: bool
    speed: float
    segment: int
    min_mesh_distance_m: float
    collided: bool
    hit_link: str
    min_clearance_m: float
    time_s: float
    saturated_fraction: float
    law: str = ""
    obstacle: str = "sphere"
    task: str = "hold"
    band: str = ""
    aim: str = "beyond-shoulder"
    crosses_base: bool = False
    pfl_violation: bool | None = None
    robot_speed_at_contact_mps: float | None = None
    permissible_speed_mps: float | None = None
    body_region: str | None = None
    task_progress: float | None = None
    contact_episodes: int | None = None
    task_length_m: float | None = None
    task_peak_speed_mps: float | None = None
    min_floor_clearance_m: float | None = None
    floor_collided: bool | None = None
    min_self_distance_m: float | None = None
    self_collided: bool | None = None

    @property
    def arm_collided(self) -> bool:
        """Whether the arm went into the table or into itself (on its collision meshes)."""
        return bool(self.floor_collided) or bool(self.self_collided)

    def as_row(self) -> dict[str, Any]:
        """The run as one JSON object (:data:`ROW_KEYS` in order; non-finite floats as ``None``)."""
        values = {**{k: getattr(self, k) for k in _FIELDS}, "speed_mps": self.speed,
                  "segment": SEGMENT_TABLE[self.segment][0] if 0 <= self.segment < len(SEGMENT_TABLE) else None}
        return {k: _plain(values[k]) for k in ROW_KEYS}


#: Keys of one run in ``--json`` (``{"runs": [...]}``), in order.
ROW_KEYS = ("seed", "mode", "law", "obstacle", "task", "band", "aim", "crosses_base", "speed_mps", "collided",
            "pfl_violation", "robot_speed_at_contact_mps", "permissible_speed_mps", "body_region",
            "min_mesh_distance_m", "task_progress", "contact_episodes", "hit_link", "segment", "time_s",
            "min_clearance_m", "saturated_fraction", "task_length_m", "task_peak_speed_mps", "avoidance",
            "floor_collided", "min_floor_clearance_m", "self_collided", "min_self_distance_m")
_FIELDS = tuple(k for k in ROW_KEYS if k not in ("speed_mps", "segment"))


def _plain(v: Any) -> Any:
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


# --- q0 --------------------------------------------------------------------------------------------

class _Checker:
    """Rejection tests for q₀: self-intersection (non-adjacent links) and floor."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.geom = robot.collision_model.copy()
        objs = self.geom.geometryObjects
        for i in range(len(objs)):
            for j in range(i + 1, len(objs)):
                if abs(objs[i].parentJoint - objs[j].parentJoint) >= 2:
                    self.geom.addCollisionPair(pin.CollisionPair(i, j))
        self.gdata = pin.GeometryData(self.geom)
        self.data = robot.model.createData()
        self.radii = link_radii(robot)

    def self_distance(self, q: np.ndarray) -> float:
        pin.updateGeometryPlacements(self.robot.model, self.data, self.geom, self.gdata, q)
        pin.computeDistances(self.geom, self.gdata)
        return float(min(r.min_distance for r in self.gdata.distanceResults))

    def above_floor(self, points: np.ndarray) -> bool:
        """Whether every movable segment's fitted capsule is above z = 0 (the base stands on it)."""
        a, b = self.robot.segment_endpoints
        lowest = np.minimum(points[a, 2], points[b, 2]) - self.radii
        return bool(np.all(lowest[1:] >= 0.0))


_CHECKERS: dict[int, _Checker] = {}


def _checker(robot: Robot) -> _Checker:
    c = _CHECKERS.get(id(robot))
    if c is None or c.robot is not robot:
        c = _CHECKERS[id(robot)] = _Checker(robot)
    return c


def random_configuration(robot: Robot, rng: np.random.Generator, sigma_min: float = 0.05,
                         self_margin: float = 0.01, max_tries: int = 10_000) -> tuple[np.ndarray, float]:
    """A random q₀ away from singularities, self-intersection and the floor; returns (q₀, σ_min). An arm
    with none in ``max_tries`` draws is an InputError naming the robot."""
    check = _checker(robot)
    for _ in range(max_tries):
        q = np.concatenate([rng.uniform(-np.pi, np.pi, 1), rng.uniform(-np.pi, 0.0, 1), rng.uniform(-np.pi, np.pi, 4)])
        kin = robot.kinematics(q)
        s = float(np.linalg.svd(kin.ee_jacobian, compute_uv=False)[-1])
        if s < sigma_min:
            continue
        if not check.above_floor(kin.points):
            continue
        if check.self_distance(q) < self_margin:
            continue
        return q, s
    raise InputError("robot", f"no start pose of {robot.name!r} in {max_tries:,} draws passes the study's checks "
                     f"(sigma_min >= {sigma_min}, every movable segment's fitted capsule above the table, meshes "
                     f"{self_margin * 100:g} cm apart)".replace(",", " ", 1),
                     "an arm whose capsules can clear the table, e.g. ur5")


# --- the moving task's line ------------------------------------------------------------------------

def task_path(robot: Robot, q0: np.ndarray, displacement: np.ndarray, sigma_min: float = 0.05,
              self_margin: float = 0.01, step: float = 0.01) -> TaskPath | None:
    """Follow the end-effector's straight line ``displacement`` [m] from q₀ (orientation held) by
    inverse kinematics, in steps of at most ``step`` [m]: at each node, Newton steps on the 6-D pose
    error (position, log₃ of the rotation error; the world-aligned Jacobian of eq. 2) until it is
    below 1e-9. ``None`` when the line leaves the joint limits, comes within σ_min < ``sigma_min`` of a
    singularity, takes a capsule below the table or brings two links within ``self_margin`` [m]
    (checked every 10 nodes and at the end): then the CLIK could not follow it as drawn.
    """
    check = _checker(robot)
    d = np.asarray(displacement, float)
    n = 2 * max(1, math.ceil(float(np.linalg.norm(d)) / step / 2))
    kin = robot.kinematics(q0)
    p0, R0 = kin.ee_position.copy(), kin.ee_rotation.copy()
    q = np.array(q0, float)
    nodes = [q.copy()]
    for i in range(1, n + 1):
        p = p0 + (i / n) * d
        for _ in range(30):
            kin = robot.kinematics(q)
            e = np.concatenate([p - kin.ee_position, pin.log3(R0 @ kin.ee_rotation.T)])
            if float(np.linalg.norm(e)) < 1e-9:
                break
            q = q + np.linalg.lstsq(kin.ee_jacobian, e, rcond=None)[0]
        else:
            return None
        if np.any(q < robot.lower_limit) or np.any(q > robot.upper_limit):
            return None
        if float(np.linalg.svd(kin.ee_jacobian, compute_uv=False)[-1]) < sigma_min:
            return None
        if not check.above_floor(kin.points):
            return None
        if (i % 10 == 0 or i == n) and check.self_distance(q) < self_margin:
            return None
        nodes.append(q.copy())
    return TaskPath(d, np.array(nodes))


# --- geometry of a draw ----------------------------------------------------------------------------

def _robot_capsules(robot: Robot, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a, b = robot.segment_endpoints
    return points[a], points[b]


def _gaps(robot: Robot, points: np.ndarray, a: np.ndarray, b: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(S, M) surface gaps between the robot's fitted capsules at ``points`` and M capsules, in [m]."""
    pa, pb = _robot_capsules(robot, points)
    a, b = np.asarray(a, float).reshape(-1, 3), np.asarray(b, float).reshape(-1, 3)
    d, _, _ = segment_segment_distances(pa, pb, a, b)
    return d - link_radii(robot)[:, None] - np.asarray(r, float).reshape(1, -1)


def _clear_of_all(points: np.ndarray, robot: Robot, centre: np.ndarray, need: np.ndarray,
                  radius: float = OBSTACLE_RADIUS) -> bool:
    a, b = robot.segment_endpoints
    d, _ = segment_sphere_distances(points[a], points[b], centre[None, :], np.array([radius]))
    return bool(np.all(d[:, 0] > need))


def _clear_distance(points: np.ndarray, robot: Robot, target: np.ndarray, u: np.ndarray, need: np.ndarray,
                    radius: float, step: float = 0.005) -> float:
    """The first multiple of ``step`` [m] along ``u`` from ``target`` where a sphere is clear by ``need``."""
    s = step
    while not _clear_of_all(points, robot, target + s * u, need, radius):
        s += step
    return s


def crosses_capsule(start: np.ndarray, end: np.ndarray, radius: float, a: np.ndarray, b: np.ndarray,
                    capsule_radius: float) -> bool:
    """Whether a sphere of ``radius`` moving straight from ``start`` to ``end`` touches the capsule
    a–b of ``capsule_radius`` (exact: the distance between the two segments, Ericson §5.1.9)."""
    d, _, _ = segment_segment_distances(np.asarray(a, float)[None], np.asarray(b, float)[None],
                                        np.asarray(start, float)[None], np.asarray(end, float)[None])
    return bool(d[0, 0] - radius - capsule_radius <= 0.0)


def _segment_point(points: np.ndarray, robot: Robot, seg: int, fraction: float) -> np.ndarray:
    s = robot.segments[seg]
    return points[s.proximal] + fraction * (points[s.distal] - points[s.proximal])


def _aim_label(segments: Iterable[int]) -> str:
    return "shoulder" if SHOULDER_SEGMENT in set(segments) else "beyond-shoulder"


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _in_cone(rng: np.random.Generator, axis: np.ndarray, half_angle: float) -> np.ndarray:
    """A direction uniform on the spherical cap of ``half_angle`` [rad] about the unit ``axis``."""
    cos_t = 1.0 - rng.uniform() * (1.0 - math.cos(half_angle))
    phi = rng.uniform(0.0, 2 * math.pi)
    e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    sin_t = math.sqrt(max(0.0, 1.0 - cos_t * cos_t))
    return cos_t * axis + sin_t * (math.cos(phi) * e1 + math.sin(phi) * e2)


def _duration(t: float, dt: float) -> float:
    """A run's duration: ``t`` [s] rounded up to whole steps."""
    return max(dt, math.ceil(t / dt - 1e-9) * dt)


@dataclass
class _Draw:
    """What a kind's draw gives the scenario (internal)."""

    duration: float
    obstacles: tuple = ()
    humans: tuple = ()
    segments: tuple[int, ...] = ()
    target: np.ndarray = field(default_factory=lambda: np.zeros(3))
    direction: np.ndarray = field(default_factory=lambda: np.zeros(3))
    speeds: tuple[float, ...] = ()
    aim: str = "beyond-shoulder"
    crosses_base: bool = False
    arrival: float = math.nan
    origin: np.ndarray | None = None
    targets: tuple[np.ndarray, ...] = ()
    fractions: tuple[float, ...] = ()


@dataclass
class _Context:
    """One draw's fixed inputs (internal)."""

    robot: Robot
    rng: np.random.Generator
    speeds: tuple[float, float]
    aim: str
    task: str
    dt: float
    lead_time: float
    r_sup: float
    q0: np.ndarray
    points0: np.ndarray

    def clearance(self, speed: float) -> float:
        """How far beyond the fitted capsules an obstacle of ``speed`` [m/s] starts, in [m]."""
        return max(self.r_sup + START_MARGIN, speed * self.lead_time)

    def need(self, speed: float) -> np.ndarray:
        """:meth:`clearance` from each segment's axis, per segment, in [m] (with ``lead_time`` = 0
        exactly the generator's before issue 9: r_sup + radius + 2 cm)."""
        radii = link_radii(self.robot)
        return np.maximum(self.r_sup + radii + START_MARGIN, speed * self.lead_time + radii)

    def moving_path(self, direction: np.ndarray) -> TaskPath | None:
        length = float(self.rng.uniform(*TASK_LENGTH))
        return task_path(self.robot, self.q0, length * _unit(np.asarray(direction, float)))


def _min_task_time(path: TaskPath | None) -> float:
    return 0.0 if path is None else MIN_JERK_PEAK * path.length / TASK_PEAK_SPEED


# --- spheres ---------------------------------------------------------------------------------------

def _draw_spheres(ctx: _Context, count: int) -> tuple[_Draw, TaskPath | None] | None:
    """``count`` = 1: ``sphere``; 3: ``spheres3`` (see the module docstring). ``None``: redraw."""
    robot, rng = ctx.robot, ctx.rng
    pool = AIMS[ctx.aim]
    if count == 1:  # the order of the draws of the generator before issue 9
        segs = [int(rng.choice(pool))]
        fractions = [rng.uniform()]
        u = rng.normal(size=3)
        dirs = [u / np.linalg.norm(u)]
        speeds = [float(rng.uniform(*ctx.speeds))]
        kinds = [(OBSTACLE_RADIUS, HAND_KIND)]
    else:
        segs = [int(s) for s in rng.choice(pool, size=count, replace=len(pool) < count)]
        fractions = list(rng.uniform(size=count))
        u = rng.normal(size=3)
        common = u / np.linalg.norm(u)
        dirs = [_in_cone(rng, common, SPHERES3_CONE) for _ in range(count)]
        speeds = [float(v) for v in rng.uniform(*ctx.speeds, size=count)]
        kinds = list(SPHERES3[:count])
    path = None
    aim_points = ctx.points0
    end_points = ctx.points0
    if ctx.task == "moving":
        approach = dirs[0] if count == 1 else common
        path = ctx.moving_path(-approach)
        if path is None:
            return None
        aim_points = robot.kinematics(path.q_mid).points
        end_points = robot.kinematics(path.q_end).points
    radii = link_radii(robot)
    targets = [_segment_point(aim_points, robot, s, f) for s, f in zip(segs, fractions)]
    needs = [ctx.need(v) for v in speeds]
    s0 = [_clear_distance(ctx.points0, robot, t, -d, n, r) for t, d, n, (r, _) in zip(targets, dirs, needs, kinds)]
    s1 = [_clear_distance(end_points, robot, t, d, n, r) for t, d, n, (r, _) in zip(targets, dirs, needs, kinds)]
    window = SPHERES3_WINDOW if count > 1 else 0.0
    delays = [float(x) for x in rng.uniform(0.0, window, size=count)] if count > 1 else [0.0]
    if ctx.task == "hold" and count == 1:  # exactly the generator before issue 9
        duration = max(ctx.dt, round((s0[0] + s1[0]) / speeds[0] / ctx.dt) * ctx.dt)
        arrivals = [s0[0] / speeds[0]]
        starts = [targets[0] - s0[0] * dirs[0]]
    else:
        if ctx.task == "hold":
            t0 = max(a / v for a, v in zip(s0, speeds))
            arrivals = [t0 + dl for dl in delays]
            duration = _duration(max(a + b / v for a, b, v in zip(arrivals, s1, speeds)), ctx.dt)
        else:  # arrive around T/2, when the task is at its peak speed
            half = max([_min_task_time(path) / 2]
                       + [a / v + window / 2 - dl for a, v, dl in zip(s0, speeds, delays)]
                       + [b / v + dl - window / 2 for b, v, dl in zip(s1, speeds, delays)])
            duration = _duration(2 * half, ctx.dt)
            arrivals = [duration / 2 - window / 2 + dl for dl in delays]
        starts = [t - v * a * d for t, v, a, d in zip(targets, speeds, arrivals, dirs)]
        if not all(_clear_of_all(ctx.points0, robot, p, n, r) for p, n, (r, _) in zip(starts, needs, kinds)):
            return None  # a start further back along the line came near another link: draw again
    if any(p[2] < r for p, (r, _) in zip(starts, kinds)):  # a hand does not come from under the table
        return None
    base = robot.segments[BASE_SEGMENT]
    crosses = any(crosses_capsule(p, p + v * duration * d, r, ctx.points0[base.proximal], ctx.points0[base.distal],
                                  radii[BASE_SEGMENT]) for p, v, d, (r, _) in zip(starts, speeds, dirs, kinds))
    obstacles = tuple(ObstacleSpec(p, v * d, r, kind) for p, v, d, (r, kind) in zip(starts, speeds, dirs, kinds))
    draw = _Draw(duration, obstacles, (), tuple(segs), targets[0], dirs[0], tuple(speeds), _aim_label(segs),
                 crosses, arrivals[0], starts[0].copy(), tuple(targets), tuple(float(f) for f in fractions))
    return draw, path


# --- people ----------------------------------------------------------------------------------------

def _person_gaps(robot: Robot, points: np.ndarray, track, k: slice = slice(None)) -> np.ndarray:
    """Smallest surface gap between the robot's fitted capsules at ``points`` and the person's capsules,
    per sample ``k`` of the track, in [m]."""
    a, b, r = track.a[k], track.b[k], np.asarray(track.radius)[k]
    n, m = a.shape[:2]
    g = _gaps(robot, points, a.reshape(-1, 3), b.reshape(-1, 3), r.reshape(-1))
    return g.reshape(-1, n, m).min(axis=(0, 2))


def _base_gap(robot: Robot, points: np.ndarray, track) -> float:
    """Smallest gap between the base capsule O–A and any of the person's capsules over the track."""
    base = robot.segments[BASE_SEGMENT]
    pa, pb = points[[base.proximal]], points[[base.distal]]
    r0 = link_radii(robot)[BASE_SEGMENT]
    d, _, _ = segment_segment_distances(pa, pb, track.a.reshape(-1, 3), track.b.reshape(-1, 3))
    return float((d[0] - r0 - np.asarray(track.radius).reshape(-1)).min())


def _hand_rest(base: tuple[float, float, float], yaw: float, hand: str) -> np.ndarray:
    """World position of the reaching hand's palm point at rest, in [m] (:func:`~.humans.motions.hand_point`)."""
    from .humans import Human
    from .humans.motions import hand_point

    human = Human(base=base, yaw=yaw)
    joint, local = hand_point(human, hand)
    return human.point(joint, local, human.q_rest, human.placement())


def _draw_reach(ctx: _Context) -> tuple[_Draw, TaskPath | None] | None:
    """``human-reach`` (see the module docstring). ``None``: redraw."""
    from .scenarios.people import HumanSpec

    robot, rng = ctx.robot, ctx.rng
    seg = int(rng.choice(AIMS[ctx.aim]))
    fraction = rng.uniform()
    phi = rng.uniform(0.0, 2 * math.pi)
    rho = rng.uniform(*REACH_DISTANCE)
    yaw = phi + math.pi + rng.uniform(-REACH_YAW, REACH_YAW)
    hand = ("right", "left")[int(rng.integers(2))]
    speed = float(rng.uniform(*ctx.speeds))
    start = float(rng.uniform(*REACH_START))
    p0 = _segment_point(ctx.points0, robot, seg, fraction)
    xy = p0[:2] + rho * np.array([math.cos(phi), math.sin(phi)])
    if float(np.hypot(*xy)) < TABLE_RADIUS:
        return None
    base = (float(xy[0]), float(xy[1]), FLOOR_Z)
    h0 = _hand_rest(base, yaw, hand)
    path, target = None, p0
    if ctx.task == "moving":
        path = ctx.moving_path(h0 - p0)
        if path is None:
            return None
        target = _segment_point(robot.kinematics(path.q_mid).points, robot, seg, fraction)
    reach_time = MIN_JERK_PEAK * float(np.linalg.norm(target - h0)) / speed  # T = 1.875 D / v_peak
    if ctx.task == "hold":
        duration = _duration(start + reach_time + HOLD_AFTER, ctx.dt)
    else:  # the hand arrives at T/2
        duration = _duration(2 * max(_min_task_time(path) / 2, REACH_START[0] + reach_time, HOLD_AFTER), ctx.dt)
        start = duration / 2 - reach_time
    spec = HumanSpec(base, float(yaw), "reach", start, (("target", tuple(float(x) for x in target)),
                                                         ("speed", speed), ("hand", hand), ("torso", "auto")))
    try:
        spec.build()
    except InputError:
        return None  # out of the person's reach: draw again
    times = np.arange(0.0, duration + 1e-9, 0.01)
    track = spec.track(times)
    if _person_gaps(robot, ctx.points0, track, slice(0, 1))[0] <= START_MARGIN:
        return None  # starts in contact
    draw = _Draw(duration, (), (spec,), (seg,), target, _unit(target - h0), (speed,), _aim_label([seg]),
                 _base_gap(robot, ctx.points0, track) <= 0.0, start + reach_time, h0, (target,), (float(fraction),))
    return draw, path


def _walker_rest(yaw: float):
    """The walking person's capsules at rest with the base at (0, 0, FLOOR_Z), heading ``yaw``."""
    from .humans import Human

    human = Human(base=(0.0, 0.0, FLOOR_Z), yaw=yaw)
    a, b, _, _ = human.limb_kinematics(human.q_rest, np.zeros(human.model.nv), human.placement())
    return a, b, np.array([lb.radius_m for lb in human.limbs])


def _walk_clear(robot: Robot, points: np.ndarray, rest, at: np.ndarray, need: float) -> bool:
    a, b, r = rest
    offset = np.array([at[0], at[1], 0.0])
    return bool(_gaps(robot, points, a + offset, b + offset, r).min() > need)


def _draw_walk(ctx: _Context) -> tuple[_Draw, TaskPath | None] | None:
    """``human-walk`` (see the module docstring). ``None``: redraw."""
    from .scenarios.people import HumanSpec

    robot, rng = ctx.robot, ctx.rng
    seg = int(rng.choice(AIMS[ctx.aim]))
    fraction = rng.uniform()
    psi = rng.uniform(0.0, 2 * math.pi)
    offset = rng.uniform(-WALK_OFFSET, WALK_OFFSET)
    speed = float(rng.uniform(*ctx.speeds))
    w = np.array([math.cos(psi), math.sin(psi), 0.0])
    n = np.array([-w[1], w[0], 0.0])
    path = None
    aim_points, end_points = ctx.points0, ctx.points0
    if ctx.task == "moving":
        path = ctx.moving_path(-w)
        if path is None:
            return None
        aim_points = robot.kinematics(path.q_mid).points
        end_points = robot.kinematics(path.q_end).points
    target = _segment_point(aim_points, robot, seg, fraction)
    centre = np.array([target[0], target[1], 0.0]) + offset * n  # the line's point beside the aimed point
    if abs(float(centre @ n)) < TABLE_RADIUS:  # the line's distance from the base axis: through the table
        return None
    rest = _walker_rest(psi)
    need = ctx.clearance(speed) + SWING_MARGIN
    step = 0.01
    s0 = step
    while not _walk_clear(robot, ctx.points0, rest, centre - s0 * w, need):
        s0 += step
    s1 = step
    while not _walk_clear(robot, end_points, rest, centre + s1 * w, need):
        s1 += step
    if ctx.task == "hold":
        duration = _duration((s0 + s1) / speed, ctx.dt)
        back = s0
    else:
        duration = _duration(2 * max(_min_task_time(path) / 2, s0 / speed, s1 / speed), ctx.dt)
        back = speed * duration / 2
        if not _walk_clear(robot, ctx.points0, rest, centre - back * w, need):
            return None
    start = centre - back * w
    spec = HumanSpec((float(start[0]), float(start[1]), FLOOR_Z), float(psi), "walk", 0.0,
                     (("direction", (float(w[0]), float(w[1]), 0.0)), ("speed", speed), ("duration", duration)))
    times = np.arange(0.0, duration + 1e-9, 0.01)
    track = spec.track(times)
    if _person_gaps(robot, ctx.points0, track, slice(0, 1))[0] <= START_MARGIN:
        return None  # starts in contact
    into = bool(_person_gaps(robot, aim_points, track).min() <= 0.0)
    draw = _Draw(duration, (), (spec,), (seg,), target, w, (speed,), "into" if into else "past",
                 _base_gap(robot, ctx.points0, track) <= 0.0, back / speed, np.array([start[0], start[1], FLOOR_Z]),
                 (target,), (float(fraction),))
    return draw, path


_DRAWERS: dict[str, Callable[[_Context], tuple[_Draw, TaskPath | None] | None]] = {
    "sphere": lambda ctx: _draw_spheres(ctx, 1),
    "spheres3": lambda ctx: _draw_spheres(ctx, 3),
    "human-reach": _draw_reach,
    "human-walk": _draw_walk,
}


# --- the generator ---------------------------------------------------------------------------------

def approach_scenario(seed: int, speeds: tuple[float, float] = (0.1, 0.5), robot: Robot | None = None,
                      params: Params | None = None, dt: float = 1e-3, *, obstacle: str = "sphere",
                      task: str = "hold", aim: str = "any", redraw_base: bool = False,
                      lead_time: float = LEAD_TIME) -> Approach:
    """Draw the approach of ``seed`` (see the module docstring).

    Args:
        seed: Seed of ``numpy.random.default_rng``; the same seed gives the same approach.
        speeds: (low, high) range of the obstacle speed, in [m/s] (:func:`check_speeds`).
        robot: The arm (default: the UR5).
        params: Controller parameters put in the scenario (default: the paper's); ``dt`` is set.
            The draw does not depend on them (unless their r_sup exceeds every preset's).
        dt: Control period, in [s].
        obstacle, task: :data:`OBSTACLE_KINDS`, :data:`TASKS`.
        aim: A key of :data:`AIMS`.
        redraw_base: Redraw approaches whose path crosses the base's capsule (before issue 9) instead
            of keeping and flagging them.
        lead_time: An obstacle of speed v starts at least v · lead_time beyond the capsules, in [s].

    ``approach_scenario(seed, speeds, robot, params, dt, **LEGACY)`` is the generator before issue 9.
    """
    speeds = check_speeds(speeds)
    _choice(obstacle, "obstacle", OBSTACLE_KINDS)
    _choice(task, "task", TASKS)
    _choice(aim, "aim", tuple(AIMS))
    lead_time = check_number(lead_time, "lead_time", minimum=0.0, maximum=10.0, allowed="0 to 10 s")
    robot = robot if robot is not None else Robot.load("ur5")
    if robot.nv != 6:  # the draw of q0 and the segments aimed at are the UR arms' (six joints, SEGMENT_TABLE)
        raise InputError("robot", f"{robot.name!r} has {robot.nv} joints", "a six-joint UR arm: the study draws its "
                         "start poses and aimed segments for those (ur5, the default)")
    params = replace(params if params is not None else Params(), dt=dt)
    rng = np.random.default_rng(seed)
    r_sup = _r_sup_max(params)
    for _ in range(MAX_DRAWS):
        q0, s_min = random_configuration(robot, rng)
        ctx = _Context(robot, rng, speeds, aim, task, dt, lead_time, r_sup, q0, robot.kinematics(q0).points)
        got = _DRAWERS[obstacle](ctx)
        if got is None:
            continue
        draw, path = got
        if redraw_base and draw.crosses_base:
            continue
        displacement = np.zeros(3) if path is None else path.displacement
        sc = Scenario(f"approach-{obstacle}-{task}-{seed}", robot.name, draw.duration, dt, q0,
                      "linear" if path is not None else "hold", displacement, draw.obstacles, params,
                      humans=draw.humans)
        peak = None if path is None else MIN_JERK_PEAK * path.length / sc.duration
        return Approach(seed, sc, draw.segments[0], draw.target, draw.direction, max(draw.speeds), s_min,
                        obstacle, task, speeds, draw.aim, draw.crosses_base, draw.segments, draw.speeds,
                        draw.targets, draw.fractions, draw.arrival, draw.origin, path, peak)
    raise InputError("seed", f"no {obstacle} approach with task {task!r}, aim {aim!r} found in {MAX_DRAWS} draws "
                     f"of seed {seed}", "another aim, band or task")


# --- running ---------------------------------------------------------------------------------------

def worst_contact(contacts: Sequence[dict] | None) -> dict | None:
    """The most severe contact episode: the largest robot speed towards the person less the
    permissible speed (0 where a contact has none), the earliest among equals; ``None`` without one."""
    if not contacts:
        return None

    def excess(c: dict) -> float:
        v = c.get("robot_speed_towards_mps")
        v = -math.inf if v is None else float(v)
        return v - float(c.get("permissible_speed_mps") or 0.0)

    best = max(excess(c) for c in contacts)
    return next(c for c in contacts if excess(c) == best)


def run_approach(approach: Approach, mode: str = "I", avoidance: bool = True, robot: Robot | None = None,
                 params: Params | None = None, robot_model="scenario") -> ApproachResult:
    """Simulate one approach and measure it against the collision meshes; ``robot_model`` a
    :class:`~cobot_avoidance.response.RobotResponse` for a robot that lags (``None``: the command is
    integrated exactly; ``"scenario"``, the default: the scenario's ``[robot_response]``, if any).

    The contact fields come from :func:`~cobot_avoidance.metrics.compute_metrics` when it reports them
    (``contacts``, ``pfl_violation``, ``task_progress``; ``None`` otherwise); the robot speed,
    permissible speed and body region are those of :func:`worst_contact`.
    """
    robot = robot if robot is not None else Robot.load(approach.scenario.robot)
    sc = approach.scenario
    params = replace(params, dt=sc.dt) if params is not None else sc.params
    traj = simulate(sc, mode, avoidance, params=params, robot=robot, mesh_exact_below=MESH_EXACT_BELOW,
                    robot_model=robot_model)
    m = compute_metrics(traj)
    k = int(np.argmin(traj.mesh_distance))
    g = int(traj.mesh_geometry[k])
    if g < 0:  # the minimum was a bound (nothing came within MESH_EXACT_BELOW): name the nearest link anyway
        md = MeshDistance(robot)
        md.distance(traj.q[k], obstacles_at(*sc.tracks(traj.t[k:k + 1]), 0))
        hit = md.nearest_geometry()
    else:
        hit = str(traj.mesh_geometry_names[g])
    contacts = getattr(m, "contacts", None)
    worst = worst_contact(contacts)
    pfl = getattr(m, "pfl_violation", None)
    progress = getattr(m, "task_progress", None)
    path = approach.task_path
    return ApproachResult(
        approach.seed, traj.mode, avoidance, approach.speed, approach.segment, m.min_mesh_distance_m, m.collided,
        hit, m.min_clearance_m, float(traj.t[k]), float(traj.saturated.mean()),
        obstacle=approach.obstacle, task=approach.task, band=band_label(approach.band), aim=approach.aim,
        crosses_base=approach.crosses_base, pfl_violation=None if pfl is None else bool(pfl),
        robot_speed_at_contact_mps=None if worst is None else worst.get("robot_speed_towards_mps"),
        permissible_speed_mps=None if worst is None else worst.get("permissible_speed_mps"),
        body_region=None if worst is None else worst.get("body_region"),
        task_progress=None if progress is None else float(progress),
        contact_episodes=None if contacts is None else len(contacts),
        task_length_m=None if path is None else path.length, task_peak_speed_mps=approach.task_peak_speed_mps,
        min_floor_clearance_m=m.min_floor_clearance_m,
        floor_collided=None if m.min_floor_clearance_m is None else bool(m.floor_collided),
        min_self_distance_m=m.min_self_distance_m,
        self_collided=None if m.min_self_distance_m is None else bool(m.self_collided))


def run_law(approach: Approach, law: str, mode: str, robot: Robot | None = None,
            robot_model="scenario") -> ApproachResult:
    """One approach under one law (``"none"``: avoidance off, reported with mode ``"-"``): the law's
    parameters go in the scenario, so every law runs the same draw."""
    params, avoidance = law_setup(law)
    sc = approach.scenario
    approach = replace(approach, scenario=replace(sc, params=replace(params, dt=sc.dt)))
    res = run_approach(approach, "I" if law == NO_LAW else mode, avoidance, robot, robot_model=robot_model)
    return replace(res, law=law, mode=NO_MODE if law == NO_LAW else res.mode)


def law_modes(laws: Sequence[str], modes: Sequence[str]) -> list[tuple[str, str]]:
    """(law, mode) pairs: ``"none"`` once with mode ``"-"``, every other law in each mode."""
    return [(law, NO_MODE) if law == NO_LAW else (law, m) for law in laws
            for m in ((NO_MODE,) if law == NO_LAW else modes)]


def run_study(seeds: Iterable[int], laws: Sequence[str] = (NO_LAW, "paper"), modes: Sequence[str] = ("I",),
              obstacles: Sequence[str] = ("sphere",), tasks: Sequence[str] = ("hold",),
              bands: Sequence[tuple[float, float]] = ((0.1, 0.5),), robot: Robot | None = None, *,
              aim: str = "any", redraw_base: bool = False, lead_time: float = LEAD_TIME, dt: float = 1e-3,
              on_run: Callable[[ApproachResult], None] | None = None, robot_model="scenario") -> list[ApproachResult]:
    """Every seed × obstacle kind × task × band, drawn once and run under every (law, mode)
    (:func:`law_modes`); bands as in :func:`draw_range`. ``on_run`` is called after each run;
    ``robot_model`` as in :func:`run_approach`."""
    robot = robot if robot is not None else Robot.load("ur5")
    for law in laws:
        law_setup(law)
    pairs = law_modes(laws, modes)
    out = []
    for seed in seeds:
        for obstacle in obstacles:
            for task in tasks:
                for band in bands:
                    ap = approach_scenario(seed, draw_range(band), robot, None, dt, obstacle=obstacle, task=task,
                                           aim=aim, redraw_base=redraw_base, lead_time=lead_time)
                    ap = replace(ap, band=tuple(band))
                    for law, mode in pairs:
                        res = run_law(ap, law, mode, robot, robot_model)
                        out.append(res)
                        if on_run is not None:
                            on_run(res)
    return out


def run_batch(seeds, speeds: tuple[float, float], modes=("I",), params: Params | None = None,
              baseline: bool = True, robot: Robot | None = None) -> list[ApproachResult]:
    """The study before issue 9: sphere throws of the old generator (:data:`LEGACY`), hold task; each
    mode with avoidance under ``params``, and once without.

    Without avoidance the law is CLIK alone, the same in every mode (the arm holds still), so the
    baseline runs once per seed, reported with mode ``"-"``.
    """
    robot = robot if robot is not None else Robot.load("ur5")
    out = []
    for seed in seeds:
        ap = approach_scenario(seed, speeds, robot, params, **LEGACY)
        if baseline:
            out.append(replace(run_approach(ap, "I", False, robot), mode="-"))
        for mode in modes:
            out.append(run_approach(ap, mode, True, robot))
    return out


# --- summaries -------------------------------------------------------------------------------------

def summarize(results: list[ApproachResult]) -> dict[tuple[str, bool], dict]:
    """Per (mode, avoidance): runs, collisions, rate, and the worst case (seed, distance, link)."""
    groups: dict[tuple[str, bool], list[ApproachResult]] = {}
    for r in results:
        groups.setdefault((r.mode, r.avoidance), []).append(r)
    out = {}
    for key, rows in groups.items():
        worst = min(rows, key=lambda r: r.min_mesh_distance_m)
        hits = [r for r in rows if r.collided]
        misses = [r.min_mesh_distance_m for r in rows if not r.collided]
        out[key] = {"runs": len(rows), "collisions": len(hits), "rate": len(hits) / len(rows),
                    "worst_seed": worst.seed, "worst_distance_m": worst.min_mesh_distance_m,
                    "worst_link": worst.hit_link, "worst_speed": worst.speed,
                    "closest_miss_m": min(misses) if misses else None,
                    "hit_links": sorted({r.hit_link for r in hits})}
    return out


#: The columns a row of :func:`study_report` groups by.
CELL_KEYS = ("law", "mode", "obstacle", "task", "band", "aim", "crosses_base")


@dataclass
class Cell:
    """The runs of one law × mode × obstacle × task × band × aim × crosses_base.

    Rates are k/n with 95 % Wilson intervals (:func:`~cobot_avoidance.campaign.stats.wilson_interval`);
    the PFL rate counts the runs that have a verdict. Distances in [m].
    """

    key: tuple
    runs: int = 0
    contacts: int = 0
    pfl_runs: int = 0
    pfl_violations: int = 0
    arm_runs: int = 0
    arm_contacts: int = 0
    progress: list[float] = field(default_factory=list)
    worst: ApproachResult | None = None
    worst_pfl: ApproachResult | None = None

    @property
    def progress_median(self) -> float | None:
        import statistics

        return statistics.median(self.progress) if self.progress else None


def _excess(r: ApproachResult) -> float:
    if r.robot_speed_at_contact_mps is None:
        return -math.inf
    return r.robot_speed_at_contact_mps - (r.permissible_speed_mps or 0.0)


def cells(results: Sequence[ApproachResult]) -> list[Cell]:
    """One :class:`Cell` per combination of :data:`CELL_KEYS`, in order of first appearance."""
    out: dict[tuple, Cell] = {}
    for r in results:
        key = tuple(getattr(r, k) for k in CELL_KEYS)
        c = out.setdefault(key, Cell(key))
        c.runs += 1
        c.contacts += bool(r.collided)
        if r.pfl_violation is not None:
            c.pfl_runs += 1
            c.pfl_violations += bool(r.pfl_violation)
            if r.pfl_violation and (c.worst_pfl is None or _excess(r) > _excess(c.worst_pfl)):
                c.worst_pfl = r
        if r.floor_collided is not None or r.self_collided is not None:
            c.arm_runs += 1
            c.arm_contacts += r.arm_collided
        if r.task_progress is not None:
            c.progress.append(r.task_progress)
        if c.worst is None or r.min_mesh_distance_m < c.worst.min_mesh_distance_m:
            c.worst = r
    return list(out.values())


def _rate(k: int, n: int) -> str:
    return f"{k}/{n} ({100.0 * k / n:.1f} %)"


def _ci(k: int, n: int) -> str:
    from .campaign.stats import wilson_interval

    lo, hi = wilson_interval(k, n)
    return f"{100 * lo:.1f}-{100 * hi:.1f}"


#: Printed under the table: what each column means.
REPORT_LEGEND = """\
contacts: runs where an obstacle touched the UR5's collision meshes, as contacts/runs (percent), with the
95 % Wilson score interval in percent. PFL: runs where a contact's robot speed towards the person exceeded
the ISO/TS 15066 Annex A permissible speed of the body region, over the runs with a verdict ('-': the
metrics give none). progress: median fraction of the task completed (1: as planned). worst: the run with
the smallest obstacle-mesh distance: its seed and its penetration depth, or its distance for a miss
('>=1.00' cm: the meshes are queried only below 1 cm, the fitted capsules bound them above).
aim: the segment aimed at (shoulder A-B, or beyond it); a walk goes into the arm or past it. base: the
obstacle's path crosses the fixed base's capsule O-A: no law can move the base, so there the figure that
must hold is PFL, not 'no contact'. Without avoidance (law none) the mode is '-'.
table/self: runs where the arm's collision meshes went below the table top its base stands on (z = 0) or
touched each other (non-adjacent links), over the runs measured ('-': none): an obstacle avoided by driving
the arm into the table or into itself was not avoided."""


def _depth(r: ApproachResult) -> str:
    d = r.min_mesh_distance_m
    if d <= 0.0:
        return f"{100.0 * -d:.2f} deep"
    return f">={100.0 * MESH_EXACT_BELOW:.2f}" if d >= MESH_EXACT_BELOW else f"{100.0 * d:.2f} miss"


#: Order of the aim labels in the report.
_AIM_ORDER = ("beyond-shoulder", "shoulder", "past", "into")


def _sorted_cells(results: Sequence[ApproachResult]) -> list[Cell]:
    """The cells grouped by approach (obstacle, task, band, aim, base) and, within, by law and mode;
    obstacles, tasks, bands and laws in the order they first appear."""
    seen: dict[str, list] = {k: [] for k in ("law", "obstacle", "task", "band")}
    for r in results:
        for k, values in seen.items():
            if getattr(r, k) not in values:
                values.append(getattr(r, k))

    def rank(c: Cell) -> tuple:
        law, mode, obstacle, task, band, aim, base = c.key
        return (seen["obstacle"].index(obstacle), seen["task"].index(task), seen["band"].index(band),
                _AIM_ORDER.index(aim) if aim in _AIM_ORDER else len(_AIM_ORDER), bool(base),
                seen["law"].index(law), mode)

    return sorted(cells(results), key=rank)


def study_report(results: Sequence[ApproachResult], max_cases: int = 20) -> str:
    """The table per obstacle × task × band × aim × crosses_base × law × mode, its legend, and the
    contacts with avoidance (deepest first) and PFL violations (largest excess first).

    Distances are printed in cm, depths as positive quantities; every rate reads k/n (percent).
    """
    from .report import format_table

    rows = []
    for c in _sorted_cells(results):
        law, mode, obstacle, task, band, aim, base = c.key
        med = c.progress_median
        w = c.worst
        rows.append((obstacle, task, band, aim, base, law, mode, _rate(c.contacts, c.runs), _ci(c.contacts, c.runs),
                     _rate(c.pfl_violations, c.pfl_runs) if c.pfl_runs else "-",
                     _ci(c.pfl_violations, c.pfl_runs) if c.pfl_runs else "-",
                     _rate(c.arm_contacts, c.arm_runs) if c.arm_runs else "-",
                     "-" if med is None else f"{med:.3f}", f"{w.seed}: {_depth(w)}"))
    lines = [format_table(("obstacle", "task", "band [m/s]", "aim", "base", "law", "mode", "contacts", "95 % CI [%]",
                           "PFL violations", "95 % CI [%]", "table/self", "progress", "worst [cm]"), rows),
             REPORT_LEGEND]
    hits = sorted((r for r in results if r.collided and r.avoidance), key=lambda r: r.min_mesh_distance_m)
    if hits:
        lines.append("contacts with avoidance, deepest first:")
    for r in hits[:max_cases]:
        seg = SEGMENT_TABLE[r.segment][0] if 0 <= r.segment < len(SEGMENT_TABLE) else str(r.segment)
        lines.append(f"  seed {r.seed}, {r.law or '-'} mode {r.mode}, {r.obstacle} {r.task} at {r.speed:.3f} m/s aimed "
                     f"at segment {seg}: touched {r.hit_link}, penetration {100.0 * -r.min_mesh_distance_m:.2f} cm "
                     f"at t = {r.time_s:.3f} s")
    if len(hits) > max_cases:
        lines.append(f"  ... and {len(hits) - max_cases} more")
    arm = sorted((r for r in results if r.arm_collided and r.avoidance),
                 key=lambda r: min(r.min_floor_clearance_m or 0.0, r.min_self_distance_m or 0.0))
    if arm:
        lines.append("table or self contacts with avoidance, deepest below the table first:")
    for r in arm[:max_cases]:
        what = []
        if r.floor_collided:
            what.append(f"{100.0 * -r.min_floor_clearance_m:.2f} cm below the table")
        if r.self_collided:
            what.append("links touching each other")
        lines.append(f"  seed {r.seed}, {r.law or '-'} mode {r.mode}, {r.obstacle} {r.task} at {r.speed:.3f} m/s: "
                     + ", ".join(what))
    if len(arm) > max_cases:
        lines.append(f"  ... and {len(arm) - max_cases} more")
    bad = sorted((r for r in results if r.pfl_violation), key=_excess, reverse=True)
    if bad:
        lines.append("PFL violations, largest excess first:")
    for r in bad[:max_cases]:
        lines.append(f"  seed {r.seed}, {r.law} mode {r.mode}, {r.obstacle} {r.task} band {r.band}: robot at "
                     f"{r.robot_speed_at_contact_mps:.3f} m/s towards the {r.body_region}, permissible "
                     f"{r.permissible_speed_mps:.3f} m/s")
    if len(bad) > max_cases:
        lines.append(f"  ... and {len(bad) - max_cases} more")
    return "\n".join(lines)
