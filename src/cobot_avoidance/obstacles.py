"""Obstacle shapes, and the set of them the controller sees at one instant.

Shapes (world frame, SI units):

* :class:`Sphere`: a centre, a radius, a velocity (the paper's obstacle);
* :class:`Capsule`: a segment a–b swept by a radius, a velocity for each end (a limb, a tool, a
  bar); a sphere is a capsule with a = b;
* :class:`Box`: an oriented box (centre, half extents, roll-pitch-yaw), with a linear and an angular
  velocity (furniture, a fixture, a shelf).

:class:`Obstacles` packs any mix of them into arrays: every sphere and capsule as a capsule
(``positions``/``ends``, their velocities, ``radii``), every box in a :class:`BoxSet`. Obstacle index
``k`` counts the capsules first, then the boxes.

The law never asks which shape it deals with. Each kind of shape is a *group* (:class:`CapsuleGroup`,
:class:`BoxGroup`) behind one small protocol, like mink's ``Contact``: the distance from every link
segment to every element (``distances``) and, for a pair, the element's point closest to P_r, the
unit normal from the element towards P_r and the velocity of that point (``witness``). A new shape is
a new group in :func:`Obstacles.groups`; the controller and the laws do not change.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from .errors import InputError

if TYPE_CHECKING:
    from .clouds import CloudIndex
from .geometry import segment_box_distance, segment_segment_distances


#: The kind of a still object declared part of the cell (a fixture: ``[[obstacles]] fixture = true``).
FIXTURE_KIND = "fixture"


def is_fixture(kind: str) -> bool:
    """Whether an obstacle of this kind is a fixture of the cell, not something that may be a person:
    a kind ``"box"``, ``"fixture"`` or ``"fixture:..."`` (a scenario's ``fixture = true`` sphere is
    ``"fixture:sphere"``). :meth:`Obstacles.classes` also counts every box of another label as a fixture
    (shelves, tables, walls), unless it is a person's (``"human:*"``). The safe law's task does not
    yield to a fixture (``Params.task_yield``): the arm works beside it."""
    return kind == "box" or kind == FIXTURE_KIND or kind.startswith(FIXTURE_KIND + ":")


def _vec3(value, field: str, unit: str) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(field, "must be 3 numbers", f"3 numbers in {unit}") from None
    if v.shape != (3,):
        raise InputError(field, f"must be 3 numbers, got {v.size}", f"3 numbers in {unit}")
    return v


def rpy_matrix(rpy: Sequence[float]) -> np.ndarray:
    """Rotation matrix of roll-pitch-yaw angles (rad), R = Rz(yaw) Ry(pitch) Rx(roll) (URDF's convention)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


@dataclass(frozen=True)
class Sphere:
    """A sphere: centre in [m], radius in [m], velocity in [m/s]."""

    centre: Sequence[float]
    radius: float
    velocity: Sequence[float] = (0.0, 0.0, 0.0)
    kind: str = "sphere"


@dataclass(frozen=True)
class Capsule:
    """A capsule: the segment a–b in [m] swept by ``radius`` [m]; each end's velocity in [m/s]
    (``velocity_b`` defaults to ``velocity_a``: a rigid translation)."""

    a: Sequence[float]
    b: Sequence[float]
    radius: float
    velocity_a: Sequence[float] = (0.0, 0.0, 0.0)
    velocity_b: Sequence[float] | None = None
    kind: str = "capsule"


@dataclass(frozen=True)
class Box:
    """An oriented box: centre in [m], half extents in [m], orientation as roll-pitch-yaw in [rad]
    (R = Rz Ry Rx), linear velocity of the centre in [m/s], angular velocity in [rad/s] (world)."""

    centre: Sequence[float]
    half_extents: Sequence[float]
    rpy: Sequence[float] = (0.0, 0.0, 0.0)
    velocity: Sequence[float] = (0.0, 0.0, 0.0)
    angular_velocity: Sequence[float] = (0.0, 0.0, 0.0)
    kind: str = "box"


@dataclass(frozen=True)
class BoxSet:
    """K oriented boxes as arrays (world frame, SI units).

    Attributes:
        centres: (K, 3), in [m].
        rotations: (K, 3, 3) box-to-world rotations.
        half_extents: (K, 3), in [m], > 0.
        velocities: (K, 3) of the centres, in [m/s].
        angular_velocities: (K, 3), in [rad/s].
    """

    centres: np.ndarray
    rotations: np.ndarray
    half_extents: np.ndarray
    velocities: np.ndarray
    angular_velocities: np.ndarray

    def __len__(self) -> int:
        return self.centres.shape[0]

    def packed(self) -> np.ndarray:
        """(K, 21) rows [centre, R row-major, half extents, v, ω] (the compiled step reads the five arrays
        themselves)."""
        k = len(self)
        return np.ascontiguousarray(np.hstack([self.centres, self.rotations.reshape(k, 9), self.half_extents,
                                               self.velocities, self.angular_velocities]))

    def moved(self, dt: float) -> "BoxSet":
        """The boxes after ``dt`` [s] at constant linear and angular velocity."""
        import pinocchio as pin

        rots = np.array([pin.exp3(w * dt) @ R for w, R in zip(self.angular_velocities, self.rotations)]) \
            if len(self) else self.rotations
        return BoxSet(self.centres + self.velocities * dt, rots.reshape(-1, 3, 3), self.half_extents,
                      self.velocities, self.angular_velocities)

    def finite(self) -> bool:
        return bool(all(np.isfinite(a).all() for a in (self.centres, self.rotations, self.half_extents,
                                                        self.velocities, self.angular_velocities)))


def _empty_boxes() -> BoxSet:
    z = np.zeros((0, 3))
    return BoxSet(z, np.zeros((0, 3, 3)), z, z, z)


@dataclass(frozen=True)
class Obstacles:
    """The obstacles at one instant: capsules (spheres are capsules with a = b) and boxes.

    Attributes:
        positions: (M, 3) first ends a (a sphere's centre), in [m].
        velocities: (M, 3) velocities of the first ends, in [m/s].
        radii: (M,) radii, in [m] (>= 0; NaN is a sensor fault, see :meth:`Controller.step`).
        stamp: Time at which the data was measured, in [s] on the caller's clock, or ``None``
            (simulation: always current). With a stamp, :meth:`Controller.step` needs ``now`` and
            stops the arm when the data is older than ``Params.sensor_timeout``.
        ends: (M, 3) second ends b, in [m]; ``None`` for spheres only (b = a).
        end_velocities: (M, 3) velocities of the second ends, in [m/s]; ``None``: as the first ends.
        boxes: The boxes (``None``: none).
        kinds: One label per obstacle, capsules then boxes (``"sphere"``, ``"capsule"``, ``"box"``,
            ``"human:<body region>"``...); ``None``: spheres and boxes.
        index: A large cloud's :class:`~cobot_avoidance.clouds.CloudIndex`, built by :meth:`from_points`
            (which makes the arrays read-only); ``None`` otherwise. It only saves the compiled step
            work: its result is the same without it.

    Build it with :meth:`from_arrays` (spheres), :meth:`capsules`, :meth:`of` (any shapes) or
    :meth:`from_points`; these check shapes and values. The plain constructor only checks shapes (the
    simulation loop calls it every cycle).
    """

    positions: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray
    stamp: float | None = None
    ends: np.ndarray | None = None
    end_velocities: np.ndarray | None = None
    boxes: BoxSet | None = None
    kinds: tuple[str, ...] | None = None
    index: "CloudIndex | None" = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        p, v, r = self.positions, self.velocities, self.radii
        try:
            ok = r.ndim == 1 and p.shape == (r.shape[0], 3) and v.shape == p.shape
            ok = ok and (self.ends is None or self.ends.shape == p.shape)
            ok = ok and (self.end_velocities is None or self.end_velocities.shape == p.shape)
        except AttributeError:  # not arrays
            ok = False
        if not ok:
            raise InputError("obstacles", f"positions {np.shape(p)}, velocities {np.shape(v)} and radii "
                             f"{np.shape(r)} disagree", "positions and velocities (M, 3), radii (M,), in m and m/s")

    # -- construction ------------------------------------------------------------------------

    @classmethod
    def empty(cls, stamp: float | None = None) -> "Obstacles":
        return cls(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), stamp)

    @classmethod
    def from_arrays(cls, positions, velocities=None, radii=0.05, stamp: float | None = None) -> "Obstacles":
        """Spheres from array-likes, checked.

        Args:
            positions: (M, 3) centres in [m], or (3,) for one obstacle. A (3, M) array is refused
                (it is not transposed silently).
            velocities: (M, 3) in [m/s], or (3,) for one obstacle; zero when ``None``.
            radii: (M,) or a scalar, in [m], >= 0.
            stamp: Measurement time, in [s] (see the class).

        Raises:
            InputError: on a shape that is not (M, 3), a velocity shape that differs, a radius
                count that differs or a negative radius. (NaN/inf values are accepted: they are a
                sensor fault, which :meth:`Controller.step` answers with a protective stop.)
        """
        p = _points_array(positions, "obstacles.positions", "m")
        v = np.zeros_like(p) if velocities is None else _points_array(velocities, "obstacles.velocities", "m/s")
        if v.shape != p.shape:
            raise InputError("obstacles.velocities", f"shape {v.shape} does not match positions {p.shape}",
                             "one velocity (3 numbers, m/s) per obstacle")
        return cls(p, v, _radii(radii, p.shape[0]), _stamp(stamp))

    @classmethod
    def from_points(cls, points, radius: float, velocities=None, stamp: float | None = None) -> "Obstacles":
        """A point cloud as spheres of one radius (e.g. a depth camera's points).

        Args:
            points: (P, 3) positions, in [m], finite (drop a camera's invalid pixels first).
            radius: One radius for every sphere, in [m], >= 0 (a point's own size plus the sensor's
                noise; see :mod:`cobot_avoidance.clouds` for what a voxel-downsampled cloud needs).
            velocities: (P, 3) per point, one (3,) for the whole cloud, or ``None`` (at rest), in [m/s].
            stamp: Measurement time, in [s] (see the class).

        The arrays are copies, read-only; a cloud of :data:`~cobot_avoidance.clouds.INDEX_MIN_POINTS`
        points or more is also grouped by voxel (:class:`~cobot_avoidance.clouds.CloudIndex`, a few ms
        per 10⁵ points, once), which lets the compiled step skip the groups far from the arm.

        Thin a large cloud with :func:`cobot_avoidance.clouds.voxel_downsample` first. Unlike
        :meth:`from_arrays` (a sensor's obstacles, where NaN is a fault the controller answers with a
        protective stop), a cloud with NaN or inf is refused here.

        Raises:
            InputError: on a shape that is not (P, 3), velocities of another shape, non-finite values, or
                a radius that is not one finite number >= 0.
        """
        from .clouds import _finite_points, cloud_index

        p = _finite_points(points, "points", "m")
        if velocities is None:
            v = np.zeros_like(p)
        else:
            try:
                v = np.asarray(velocities, dtype=float)
            except (TypeError, ValueError):
                raise InputError("velocities", "must be numbers", "(P, 3) or (3,) in m/s") from None
            if v.shape == (3,):
                v = np.broadcast_to(v, p.shape)
            v = _finite_points(v, "velocities", "m/s")
            if v.shape != p.shape:
                raise InputError("velocities", f"shape {v.shape} does not match points {p.shape}",
                                 "(P, 3): one velocity per point, or (3,) for the whole cloud, in m/s")
        if np.ndim(radius) != 0:
            raise InputError("radius", f"must be one number, got shape {np.shape(radius)}", "one radius >= 0 m")
        try:
            r = float(radius)
        except (TypeError, ValueError):
            raise InputError("radius", f"must be a number, got {type(radius).__name__}", "one radius >= 0 m") from None
        if not (r >= 0.0 and np.isfinite(r)):
            raise InputError("radius", f"must be finite and >= 0, got {r:g}", "one radius >= 0 m")
        p, v, radii = np.array(p, dtype=float), np.array(v, dtype=float), np.full(p.shape[0], r)
        for a in (p, v, radii):
            a.setflags(write=False)
        return cls(p, v, radii, _stamp(stamp), index=cloud_index(p, radii))

    @classmethod
    def capsules(cls, a, b, radii, velocity_a=None, velocity_b=None, kinds: Sequence[str] | None = None,
                 stamp: float | None = None) -> "Obstacles":
        """Capsules a–b (each (M, 3) in [m]), radii (M,) or scalar in [m], end velocities in [m/s]
        (``velocity_b`` defaults to ``velocity_a``, which defaults to zero)."""
        pa = _points_array(a, "obstacles.a", "m")
        pb = _points_array(b, "obstacles.b", "m")
        if pb.shape != pa.shape:
            raise InputError("obstacles.b", f"shape {pb.shape} does not match a {pa.shape}", "one b per a")
        va = np.zeros_like(pa) if velocity_a is None else _points_array(velocity_a, "obstacles.velocity_a", "m/s")
        vb = va.copy() if velocity_b is None else _points_array(velocity_b, "obstacles.velocity_b", "m/s")
        if va.shape != pa.shape or vb.shape != pa.shape:
            raise InputError("obstacles.velocity_a", f"shapes {va.shape}, {vb.shape} do not match {pa.shape}",
                             "one velocity (3 numbers, m/s) per end")
        labels = None if kinds is None else tuple(str(k) for k in kinds)
        if labels is not None and len(labels) != pa.shape[0]:
            raise InputError("obstacles.kinds", f"{len(labels)} labels for {pa.shape[0]} capsules", "one per capsule")
        return cls(pa, va, _radii(radii, pa.shape[0]), _stamp(stamp), pb, vb, None,
                   labels if labels is not None else ("capsule",) * pa.shape[0])

    @classmethod
    def of(cls, shapes: Iterable[Sphere | Capsule | Box], stamp: float | None = None) -> "Obstacles":
        """Any mix of :class:`Sphere`, :class:`Capsule` and :class:`Box`, checked, in one set."""
        a, b, va, vb, r, kinds = [], [], [], [], [], []
        boxes: list[Box] = []
        for i, s in enumerate(shapes):
            pre = f"obstacles[{i}]"
            if isinstance(s, Sphere):
                c = _vec3(s.centre, pre + ".position", "m")
                v = _vec3(s.velocity, pre + ".velocity", "m/s")
                a.append(c), b.append(c), va.append(v), vb.append(v), r.append(s.radius), kinds.append(s.kind)
            elif isinstance(s, Capsule):
                v_a = _vec3(s.velocity_a, pre + ".velocity_a", "m/s")
                v_b = v_a if s.velocity_b is None else _vec3(s.velocity_b, pre + ".velocity_b", "m/s")
                a.append(_vec3(s.a, pre + ".a", "m")), b.append(_vec3(s.b, pre + ".b", "m"))
                va.append(v_a), vb.append(v_b), r.append(s.radius), kinds.append(s.kind)
            elif isinstance(s, Box):
                boxes.append(s)
            else:
                raise InputError(pre, f"unknown shape {type(s).__name__}", "Sphere, Capsule or Box")
        m = len(a)
        def arr(x):
            return np.array(x, dtype=float).reshape(m, 3)
        radii = _radii(np.array(r, dtype=float) if m else np.zeros(0), m)
        box_set = box_set_of(boxes, first_index=m) if boxes else None
        all_kinds = tuple(kinds) + tuple(bx.kind for bx in boxes)
        pa, pb = arr(a), arr(b)
        spheres_only = m == 0 or (np.array_equal(pa, pb) and np.array_equal(arr(va), arr(vb)))
        return cls(pa, arr(va), radii, _stamp(stamp), None if spheres_only else pb,
                   None if spheres_only else arr(vb), box_set, all_kinds)

    # -- views -------------------------------------------------------------------------------

    def __len__(self) -> int:
        return self.positions.shape[0] + (len(self.boxes) if self.boxes is not None else 0)

    @property
    def n_capsules(self) -> int:
        return self.positions.shape[0]

    @property
    def n_boxes(self) -> int:
        return len(self.boxes) if self.boxes is not None else 0

    @property
    def b(self) -> np.ndarray:
        """(M, 3) second ends (a sphere's centre again), in [m]."""
        return self.positions if self.ends is None else self.ends

    @property
    def vb(self) -> np.ndarray:
        """(M, 3) velocities of the second ends, in [m/s]."""
        return self.velocities if self.end_velocities is None else self.end_velocities

    def kind(self, k: int) -> str:
        """The label of obstacle ``k`` (capsules first, then boxes)."""
        if self.kinds is not None:
            return self.kinds[k]
        return "sphere" if k < self.n_capsules else "box"

    def classes(self) -> np.ndarray:
        """(len(self),) one code per obstacle, capsules then boxes: 1.0 a person's limb (kind
        ``human:*``), −1.0 a fixture of the cell (:func:`is_fixture`, and every box that is not a
        person's), 0.0 anything else."""
        if self.kinds is None:  # spheres, then boxes (a camera's cloud: no loop over its points)
            return np.concatenate([np.zeros(self.n_capsules), np.full(self.n_boxes, -1.0)])
        code = {k: 1.0 if k.startswith("human:") else (-1.0 if is_fixture(k) else 0.0) for k in set(self.kinds)}
        out = np.fromiter(map(code.__getitem__, self.kinds), dtype=float, count=len(self.kinds))
        out[self.n_capsules:] = np.where(out[self.n_capsules:] > 0.0, 1.0, -1.0)  # a box of any label but a person's
        return out

    def speed_bounds(self) -> np.ndarray:
        """(len(self),) an upper bound of the speed of any point of each obstacle, in [m/s]: the faster
        end of a capsule (its points move at the ends' interpolated velocity); a box's centre speed plus
        |ω| times its half diagonal."""
        caps = np.maximum(np.linalg.norm(self.velocities, axis=1), np.linalg.norm(self.vb, axis=1))
        if not self.n_boxes:
            return caps
        bx = self.boxes
        spin = np.linalg.norm(bx.angular_velocities, axis=1) * np.linalg.norm(bx.half_extents, axis=1)
        return np.concatenate([caps, np.linalg.norm(bx.velocities, axis=1) + spin])

    def distances(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d, x), each (S, len(self)): every group's :meth:`ShapeGroup.distances`, in index order."""
        parts = [g.distances(a, b) for g in self.groups()]
        return np.hstack([p[0] for p in parts]), np.hstack([p[1] for p in parts])

    def witness(self, k: int, a: np.ndarray, b: np.ndarray, x: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`ShapeGroup.witness` of obstacle ``k`` (capsules first, then boxes)."""
        for g in self.groups():
            if k < len(g):
                return g.witness(k, a, b, x)
            k -= len(g)
        raise IndexError("obstacle index out of range")

    def groups(self) -> list["ShapeGroup"]:
        """The shape groups, in index order (capsules, then boxes)."""
        out: list[ShapeGroup] = [CapsuleGroup(self)]
        if self.n_boxes:
            out.append(BoxGroup(self.boxes))
        return out

    def moved(self, dt: float) -> "Obstacles":
        """The same obstacles after ``dt`` seconds at constant velocity (a prediction: same stamp)."""
        return Obstacles(self.positions + self.velocities * dt, self.velocities, self.radii, self.stamp,
                         None if self.ends is None else self.ends + self.vb * dt, self.end_velocities,
                         None if self.boxes is None else self.boxes.moved(dt), self.kinds)

    def with_stamp(self, stamp: float | None) -> "Obstacles":
        return Obstacles(self.positions, self.velocities, self.radii, stamp, self.ends, self.end_velocities,
                         self.boxes, self.kinds, self.index)

    def __add__(self, other: "Obstacles") -> "Obstacles":
        """Both sets in one (capsules of both, then boxes of both); the stamp of the older set."""
        if not isinstance(other, Obstacles):
            return NotImplemented
        def cat(x, y):
            return np.vstack([x, y])
        mixed = self.ends is not None or other.ends is not None
        kinds = tuple(self.kind(k) for k in range(self.n_capsules)) + \
            tuple(other.kind(k) for k in range(other.n_capsules)) + \
            tuple(self.kind(self.n_capsules + k) for k in range(self.n_boxes)) + \
            tuple(other.kind(other.n_capsules + k) for k in range(other.n_boxes))
        boxes = None
        if self.n_boxes or other.n_boxes:
            parts = [x for x in (self.boxes, other.boxes) if x is not None]
            boxes = BoxSet(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                             ("centres", "rotations", "half_extents", "velocities", "angular_velocities")))
        stamps = [s for s in (self.stamp, other.stamp) if s is not None]
        return Obstacles(cat(self.positions, other.positions), cat(self.velocities, other.velocities),
                         np.concatenate([self.radii, other.radii]), min(stamps) if stamps else None,
                         cat(self.b, other.b) if mixed else None, cat(self.vb, other.vb) if mixed else None,
                         boxes, kinds)

    def finite(self) -> bool:
        ok = bool(np.isfinite(self.positions).all() and np.isfinite(self.velocities).all()
                  and np.isfinite(self.radii).all())
        if self.ends is not None:
            ok = ok and bool(np.isfinite(self.ends).all() and np.isfinite(self.vb).all())
        if self.boxes is not None:
            ok = ok and self.boxes.finite()
        return ok


def box_set_of(boxes: Sequence[Box], first_index: int = 0) -> BoxSet:
    """Check :class:`Box` shapes and pack them into a :class:`BoxSet`."""
    cs, rs, hs, vs, ws = [], [], [], [], []
    for i, bx in enumerate(boxes):
        pre = f"obstacles[{first_index + i}]"
        h = _vec3(bx.half_extents, pre + ".half_extents", "m")
        if not (h > 0.0).all():
            raise InputError(pre + ".half_extents", f"must be > 0, got {h.tolist()}", "3 half extents > 0 m")
        cs.append(_vec3(bx.centre, pre + ".position", "m"))
        rs.append(rpy_matrix(_vec3(bx.rpy, pre + ".rpy", "rad")))
        hs.append(h)
        vs.append(_vec3(bx.velocity, pre + ".velocity", "m/s"))
        ws.append(_vec3(bx.angular_velocity, pre + ".angular_velocity", "rad/s"))
    k = len(boxes)
    return BoxSet(np.array(cs).reshape(k, 3), np.array(rs).reshape(k, 3, 3), np.array(hs).reshape(k, 3),
                  np.array(vs).reshape(k, 3), np.array(ws).reshape(k, 3))


def _radii(radii, m: int) -> np.ndarray:
    try:
        r = np.asarray(radii, dtype=float)
    except (TypeError, ValueError):
        raise InputError("obstacles.radii", "must be numbers", "a radius in m, or one per obstacle") from None
    if r.ndim > 1 or (r.ndim == 1 and r.shape[0] != m):
        raise InputError("obstacles.radii", f"shape {r.shape} does not match {m} obstacles",
                         "a radius in m, or one per obstacle")
    r = np.broadcast_to(r, (m,)).copy()
    if (r < 0.0).any():
        k = int(np.argmax(r < 0.0))
        raise InputError(f"obstacles.radii[{k}]", f"is negative ({r[k]:g} m)", "radius >= 0 m")
    return r


def _stamp(stamp) -> float | None:
    if stamp is not None and (isinstance(stamp, bool) or not isinstance(stamp, (int, float, np.floating))):
        raise InputError("obstacles.stamp", f"must be a number, got {type(stamp).__name__}", "a time in s, or None")
    return None if stamp is None else float(stamp)


def _points_array(values, field: str, unit: str) -> np.ndarray:
    """(M, 3) float array from (M, 3) or (3,) input; anything else is an :class:`InputError`."""
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field, "must be numbers", f"an (M, 3) array in {unit}") from None
    if a.ndim == 1 and a.shape[0] == 3:
        return a.reshape(1, 3).copy()
    if a.ndim == 2 and a.shape[1] == 3:
        return np.ascontiguousarray(a)
    if a.ndim == 1 and a.shape[0] == 0:
        return np.zeros((0, 3))
    hint = " (transposed? pass one row per obstacle)" if a.ndim == 2 and a.shape[0] == 3 else ""
    raise InputError(field, f"has shape {a.shape}{hint}", f"an (M, 3) array in {unit}, or (3,) for one obstacle")


# -- the shape protocol --------------------------------------------------------------------------


class ShapeGroup(Protocol):
    """One kind of obstacle shape, as the controller sees it (mink's ``Contact`` in spirit)."""

    def __len__(self) -> int: ...

    def distances(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(d, x), each (S, K): distance from each link segment [a_s, b_s] (its axis) to each element's
        surface, in [m] (negative inside), and the position x ∈ [0, 1] of P_r along the segment."""
        ...

    def witness(self, k: int, a: np.ndarray, b: np.ndarray, x: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For element ``k`` and P_r = a + x (b − a): the element's point P_o closest to P_r, in [m]; the
        unit normal from the element towards P_r (zero when it is undefined: P_r on a capsule's core);
        and the velocity of P_o, in [m/s]."""
        ...


class CapsuleGroup:
    """Spheres and capsules: the segment–segment closed form (geometry.segment_segment_distances)."""

    def __init__(self, obstacles: Obstacles):
        self.o = obstacles

    def __len__(self) -> int:
        return self.o.n_capsules

    def distances(self, a, b):
        o = self.o
        d, x, _ = segment_segment_distances(a, b, o.positions, o.b)
        return d - o.radii[None, :], x

    def witness(self, k, a, b, x):
        o = self.o
        p_r = a + x * (b - a)
        pa, pb = o.positions[k], o.b[k]
        dl = pb - pa
        L2 = float(dl @ dl)
        t = 0.0 if L2 <= 0.0 else min(1.0, max(0.0, float((p_r - pa) @ dl) / L2))
        core = pa + t * dl
        v = p_r - core
        n = float(np.sqrt(v @ v))
        from .layout import DIRECTION_EPS

        normal = v / n if n > DIRECTION_EPS else np.zeros(3)
        return core, normal, o.velocities[k] + t * (o.vb[k] - o.velocities[k])


class BoxGroup:
    """Oriented boxes: the exact segment–box signed distance (geometry.segment_box_distance)."""

    def __init__(self, boxes: BoxSet):
        self.boxes = boxes

    def __len__(self) -> int:
        return len(self.boxes)

    def distances(self, a, b):
        bx = self.boxes
        S, K = a.shape[0], len(bx)
        d, x = np.empty((S, K)), np.empty((S, K))
        for s in range(S):
            for k in range(K):
                d[s, k], x[s, k], _, _ = segment_box_distance(a[s], b[s] - a[s], bx.centres[k], bx.rotations[k],
                                                              bx.half_extents[k])
        return d, x

    def witness(self, k, a, b, x):
        bx = self.boxes
        _, _, w, normal = segment_box_distance(a + x * (b - a), np.zeros(3), bx.centres[k], bx.rotations[k],
                                               bx.half_extents[k])
        v = bx.velocities[k] + np.cross(bx.angular_velocities[k], w - bx.centres[k])
        return w, normal, v
