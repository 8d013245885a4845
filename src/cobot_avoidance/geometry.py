"""Obstacle–link distances, the closest pair, P_r and d̂_o (eqs. 6–8).

Each link segment is the axis of a capsule (cylinder plus two hemispheres); obstacles are spheres.
The distance d_o of an obstacle from a link is measured from the link's *axis segment* to the
obstacle's *surface*: d_o = |P_r − P_o| − R_o, where P_r is the point of the segment closest to the
obstacle's centre P_o. Two implementations agree to rounding and are tested against each other:

* :func:`segment_sphere_distances`: the paper's closed form (eqs. 6–8), vectorised over all
  segment/obstacle pairs with numpy;
* :class:`CoalSegmentDistance`: Coal's capsule–sphere distance (zero-radius capsules), as the
  second method.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np

#: Below this centre-to-axis distance, in [m], the direction d̂_o is not defined by the geometry.
DIRECTION_EPS = 1e-9


@dataclass(frozen=True)
class Obstacles:
    """A set of spherical obstacles, world frame, SI units.

    Attributes:
        positions: (M, 3) centres, in [m].
        velocities: (M, 3) velocities, in [m/s].
        radii: (M,) radii, in [m].
        stamp: Time at which the data was measured, in [s] on the caller's clock, or ``None``
            (simulation: always current). With a stamp, :meth:`Controller.step` needs ``now`` and
            stops the arm when the data is older than ``Params.sensor_timeout``.
    """

    positions: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray
    stamp: float | None = None

    @classmethod
    def empty(cls, stamp: float | None = None) -> "Obstacles":
        return cls(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), stamp)

    @classmethod
    def from_arrays(cls, positions, velocities=None, radii=0.05, stamp: float | None = None) -> "Obstacles":
        """Build from array-likes; ``velocities`` defaults to zero, ``radii`` may be a scalar."""
        p = np.atleast_2d(np.asarray(positions, dtype=float)).reshape(-1, 3)
        v = np.zeros_like(p) if velocities is None else np.atleast_2d(np.asarray(velocities, dtype=float)).reshape(-1, 3)
        r = np.broadcast_to(np.asarray(radii, dtype=float), (p.shape[0],)).copy()
        if v.shape != p.shape:
            raise ValueError(f"velocities: shape {v.shape} does not match positions {p.shape}")
        return cls(p, v, r, stamp)

    def __len__(self) -> int:
        return self.positions.shape[0]

    def moved(self, dt: float) -> "Obstacles":
        """The same obstacles after ``dt`` seconds at constant velocity (a prediction: same stamp)."""
        return Obstacles(self.positions + self.velocities * dt, self.velocities, self.radii, self.stamp)


def segment_sphere_distances(a: np.ndarray, b: np.ndarray, centres: np.ndarray, radii: np.ndarray):
    """Distances from S segments to M sphere surfaces, eqs. (6)–(8).

    Args:
        a: (S, 3) proximal extremities, in [m].
        b: (S, 3) distal extremities, in [m].
        centres: (M, 3) obstacle centres P_o, in [m].
        radii: (M,) obstacle radii, in [m].

    Returns:
        d_o: (S, M) distance from the axis segment to the sphere surface, in [m] (negative when
            the centre is closer to the axis than the sphere's radius).
        x: (S, M) position of P_r along the segment, 0 at the proximal, 1 at the distal end.

    With d_l = b − a and d_p = P_o − a, case (a) cos α ≥ 0 and cos β ≥ 0 gives
    x = d_p cos α / d_l = d_l·d_p / d_l² in [0, 1]; case (b) cos β < 0 gives x = 1 (eq. 7); case (c)
    cos α < 0 gives x = 0 (eq. 8). Clipping d_l·d_p / d_l² to [0, 1] is all three cases at once.
    """
    dl = b - a                                          # (S, 3)
    dp = centres[None, :, :] - a[:, None, :]            # (S, M, 3)
    dl2 = np.einsum("si,si->s", dl, dl)                 # (S,)
    x = np.einsum("si,smi->sm", dl, dp) / dl2[:, None]
    np.clip(x, 0.0, 1.0, out=x)
    diff = dp - x[:, :, None] * dl[:, None, :]          # P_o − P_r
    dist = np.sqrt(np.einsum("smi,smi->sm", diff, diff))
    return dist - radii[None, :], x


@dataclass(frozen=True)
class ClosestPair:
    """The obstacle–link pair at minimum d_o, and the overall clearance.

    Attributes:
        segment: Index (0–7) of the segment in the pair.
        obstacle: Index of the obstacle in the pair.
        distance: d_o of the pair, in [m].
        x: Position of P_r along the segment (0 proximal … 1 distal).
        point: P_r, the closest point of the link's axis, in [m].
        direction: d̂_o, unit vector from the obstacle towards P_r.
        clearance: Minimum d_o over all obstacles and all segments, the fixed base included, in [m].
    """

    segment: int
    obstacle: int
    distance: float
    x: float
    point: np.ndarray
    direction: np.ndarray
    clearance: float


def fallback_direction(segment_axis: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to a segment, used when the obstacle's centre lies on its axis.

    The geometry then gives no direction; any perpendicular pushes the axis off the centre. We take
    the horizontal perpendicular (z × axis) so that the push does not fight gravity-aligned tasks,
    and world x when the segment is vertical.
    """
    n = np.array([-segment_axis[1], segment_axis[0], 0.0])
    norm = np.hypot(n[0], n[1])
    if norm < 1e-12:
        return np.array([1.0, 0.0, 0.0])
    return n / norm


def closest_pair(points: np.ndarray, segments_a: np.ndarray, segments_b: np.ndarray,
                 movable: np.ndarray, obstacles: Obstacles, link_radii: np.ndarray | None = None) -> ClosestPair | None:
    """Find the obstacle–link pair of minimum d_o over the movable segments.

    Args:
        points: (P, 3) control points, in [m].
        segments_a, segments_b: (S,) indices into ``points`` of each segment's extremities.
        movable: (S,) bool, which segments can be pushed (the base O–A cannot).
        obstacles: The obstacle set.
        link_radii: (S,) radius of each link's capsule, in [m], subtracted from d_o so that it is
            measured from the capsule's surface (``None``: from the axis, as in the paper).

    Returns ``None`` when there is no obstacle.
    """
    if len(obstacles) == 0:
        return None
    a = points[segments_a]
    b = points[segments_b]
    d, x = segment_sphere_distances(a, b, obstacles.positions, obstacles.radii)
    if link_radii is not None:
        d = d - link_radii[:, None]
    clearance = float(d.min())
    dm = np.where(movable[:, None], d, np.inf)
    s, m = np.unravel_index(int(np.argmin(dm)), dm.shape)
    xs = float(x[s, m])
    p_r = a[s] + xs * (b[s] - a[s])
    v = p_r - obstacles.positions[m]
    n = float(np.sqrt(v @ v))
    direction = v / n if n > DIRECTION_EPS else fallback_direction(b[s] - a[s])
    return ClosestPair(int(s), int(m), float(d[s, m]), xs, p_r, direction, clearance)


class CoalSegmentDistance:
    """Segment–sphere distances through Coal (zero-radius capsules against spheres).

    The second method beside :func:`segment_sphere_distances`. ``coal.Capsule(radius, length)``
    takes the full cylinder length, centred on its local z axis.
    """

    def __init__(self) -> None:
        self._request = coal.DistanceRequest()

    def distance(self, a: np.ndarray, b: np.ndarray, centre: np.ndarray, radius: float):
        """Distance from segment [a, b] to a sphere's surface, and the closest point on the segment.

        Returns:
            (d_o, P_r) with d_o in [m] (signed, negative inside) and P_r (3,) in [m].
        """
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        axis = b - a
        length = float(np.linalg.norm(axis))
        capsule = coal.Capsule(0.0, length)
        T1 = coal.Transform3s()
        T1.setTranslation(0.5 * (a + b))
        T1.setRotation(_rotation_z_to(axis / length))
        sphere = coal.Sphere(float(radius))
        T2 = coal.Transform3s()
        T2.setTranslation(np.asarray(centre, dtype=float))
        result = coal.DistanceResult()
        d = coal.distance(capsule, T1, sphere, T2, self._request, result)
        return float(d), np.array(result.getNearestPoint1())


def _rotation_z_to(u: np.ndarray) -> np.ndarray:
    """A rotation matrix whose z axis is the unit vector ``u``."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ u)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(z, u)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)
