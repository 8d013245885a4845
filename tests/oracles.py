"""Oracles for the tests: what cobot_avoidance computes, recomputed another way.

Nothing here calls cobot_avoidance's kinematics, geometry, shaping or inverse. Pinocchio's model is
read with a ``Data`` of its own; the control points O…G and the segments are rebuilt from their
definition (docs/parameters.md, Fig. 1 of the paper); velocities of material points are central
finite differences of their positions; distances, the radius ramp (Fig. 4a), the activation
(eq. 13) and the damping (eq. 4) are written out again from the paper. SI units: m, s, rad.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

#: Indices of the control points.
O, A, B, C, C1, D, E, F, G = range(9)  # noqa: E741 (the paper's point names)
#: The eight segments O–A … F–G: (proximal point, distal point, joint that carries it; 0 = fixed base).
SEGMENTS = ((O, A, 0), (A, B, 1), (B, C, 2), (C, C1, 2), (C1, D, 3), (D, E, 4), (E, F, 5), (F, G, 6))


class Arm:
    """Forward kinematics of a robot's Pinocchio model, on a ``Data`` of its own.

    Args:
        robot: A :class:`cobot_avoidance.Robot`; only its Pinocchio ``model`` and the name of its
            end-effector frame are read.
    """

    def __init__(self, robot):
        self.model = robot.model
        self.data = self.model.createData()
        self.ee = self.model.getFrameId(robot.ee_frame)
        # C is the point (0, 0, a2) of the upper-arm (shoulder_lift) frame, a2 the elbow's offset.
        self.a2 = float(self.model.jointPlacements[3].translation[2])

    def _fk(self, q) -> None:
        pin.forwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        pin.updateFramePlacements(self.model, self.data)

    def points(self, q) -> np.ndarray:
        """(9, 3) control points O, A, B, C, C1, D, E, F, G at ``q``, in [m]."""
        self._fk(q)
        oMi = self.data.oMi
        return np.array([
            np.zeros(3),                                   # O: the base (world) origin
            oMi[1].translation, oMi[2].translation,        # A, B
            oMi[2].act(np.array([0.0, 0.0, self.a2])),     # C
            oMi[3].translation, oMi[4].translation,        # C1, D
            oMi[5].translation, oMi[6].translation,        # E, F
            self.data.oMf[self.ee].translation,            # G
        ])

    def ee_pose(self, q) -> tuple[np.ndarray, np.ndarray]:
        """End-effector position [m] and rotation matrix at ``q``."""
        self._fk(q)
        M = self.data.oMf[self.ee]
        return M.translation.copy(), M.rotation.copy()

    def ee_jacobian(self, q) -> np.ndarray:
        """(6, 6) end-effector Jacobian, world-aligned: rows v [m/s per rad/s], then ω."""
        return pin.computeFrameJacobian(self.model, self.data, np.asarray(q, dtype=float), self.ee,
                                        pin.LOCAL_WORLD_ALIGNED)

    def ee_angular_velocity(self, q, qd) -> np.ndarray:
        """ω of the end-effector under q̇ = ``qd``, in [rad/s], world frame."""
        return self.ee_jacobian(q)[3:] @ np.asarray(qd, dtype=float)

    def point_velocity(self, q, joint: int, point, qd, h: float = 1e-6) -> np.ndarray:
        """Velocity, in [m/s], of the material point of joint ``joint``'s body that is at ``point``
        at ``q``, under q̇ = ``qd``: a central finite difference of its position along ``qd``."""
        qd = np.asarray(qd, dtype=float)
        speed = float(np.linalg.norm(qd))
        if speed == 0.0 or joint == 0:
            return np.zeros(3)
        q = np.asarray(q, dtype=float)
        self._fk(q)
        local = self.data.oMi[joint].actInv(np.asarray(point, dtype=float))
        u = qd / speed
        self._fk(q + h * u)
        ahead = self.data.oMi[joint].act(local)
        self._fk(q - h * u)
        behind = self.data.oMi[joint].act(local)
        return (ahead - behind) / (2.0 * h) * speed

    def point_jacobian(self, q, joint: int, point) -> np.ndarray:
        """(3, 6) Jacobian of that material point, from Pinocchio's WORLD-frame joint Jacobian:
        v_P = v_O + ω × P, with v_O the velocity of the body point at the world origin."""
        pin.computeJointJacobians(self.model, self.data, np.asarray(q, dtype=float))
        J = pin.getJointJacobian(self.model, self.data, joint, pin.WORLD)
        return J[:3] - pin.skew(np.asarray(point, dtype=float)) @ J[3:]


def closest_on_segment(a, b, c) -> tuple[np.ndarray, float]:
    """The point of segment [a, b] closest to ``c``, and its position x in [0, 1] along it."""
    a, b, c = (np.asarray(v, dtype=float) for v in (a, b, c))
    d = b - a
    x = float(np.clip((c - a) @ d / (d @ d), 0.0, 1.0))
    return a + x * d, x


def segment_distances(points: np.ndarray, centres, radii, link_radii=None) -> np.ndarray:
    """(8, M) distances from each segment's axis (or capsule surface) to each sphere surface, in [m].

    One segment at a time, by the projection clipped to the segment (the library vectorises
    differently, eqs. 6–8 with einsum).
    """
    centres = np.atleast_2d(np.asarray(centres, dtype=float))
    radii = np.broadcast_to(np.asarray(radii, dtype=float), (centres.shape[0],))
    out = np.empty((len(SEGMENTS), centres.shape[0]))
    for s, (i, j, _) in enumerate(SEGMENTS):
        a, d = points[i], points[j] - points[i]
        x = np.clip((centres - a) @ d / (d @ d), 0.0, 1.0)
        out[s] = np.linalg.norm(centres - (a + x[:, None] * d), axis=1) - radii
        if link_radii is not None:
            out[s] -= link_radii[s]
    return out


def safety_radius(speed: float, r_inf=0.09, r_sup=0.15, v_inf=0.1, v_sup=0.5) -> float:
    """r(v₀) of Fig. 4a, in [m]: r_inf up to v_inf, r_sup from v_sup, linear in between."""
    return float(np.interp(speed, [v_inf, v_sup], [r_inf, r_sup]))


def activation(d: float, r: float, r_min: float = 0.05) -> float:
    """a_v of eq. (13): 1 for d ≤ r_min, ((d − r)/(r_min − r))² for r_min < d < r, 0 from r on."""
    if d <= r_min:
        return 1.0
    return 0.0 if d >= r else ((d - r) / (r_min - r)) ** 2


def damping(sigma_min: float, eps: float = 0.05, lambda_max: float = 0.05) -> float:
    """λ² of eq. (4): 0 for σ_min ≥ ε, else (1 − (σ_min/ε)²) λ_max²."""
    return 0.0 if sigma_min >= eps else (1.0 - (sigma_min / eps) ** 2) * lambda_max**2


def smooth_gradient(qd, A, b, w, one_sided, J, rhs, lam2) -> np.ndarray:
    """Half the gradient of the smooth law's objective written out (laws.weighted_solve's f):
    Σ_eq w (A q̇ − b)² + Σ_ineq w min(0, A q̇ − b)² + ‖J q̇ − rhs‖² + λ²‖q̇‖²."""
    r = A @ qd - b
    r = np.where(one_sided, np.minimum(r, 0.0), r)
    return A.T @ (w * r) + J.T @ (J @ qd - rhs) + lam2 * qd
