"""The avoidance controller: CLIK plus a repulsive perturbation, eqs. (9)–(17).

One call of :meth:`Controller.step` is one control cycle: arrays in, a joint-velocity command out.
It does no I/O and keeps no state besides the previous command (used only by the optional
relative-speed radius ramp and reported back in the result).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np

from .errors import InputError, suggest
from .geometry import ClosestPair, Obstacles, closest_pair
from .inverse import damped_pinv
from .params import Params
from .robot import Kinematics, Robot, point_jacobian
from .shaping import activation, safety_radius


class Mode(enum.Enum):
    """Admitted perturbation of the end-effector."""

    I = "I"  # noqa: E741  6-DOF perturbation, eq. (11)
    II = "II"  # 4-DOF Schoenflies: translations + rotation about world z, eqs. (14)-(15)
    III = "III"  # translations only, orientation fixed, eqs. (16)-(17)

    @classmethod
    def parse(cls, value: "str | Mode") -> "Mode":
        if isinstance(value, Mode):
            return value
        try:
            return cls(str(value).upper())
        except ValueError:
            raise InputError("mode", f"unknown mode {value!r}", suggest(str(value), [m.value for m in cls])) from None


@dataclass(frozen=True)
class Target:
    """Desired end-effector motion at one instant, world frame.

    Attributes:
        position: p_e, in [m].
        rotation: R_e = [n_e s_e a_e], a 3×3 rotation matrix.
        linear_velocity: ẋ_ep, in [m/s].
        angular_velocity: ω_e, in [rad/s].
    """

    position: np.ndarray
    rotation: np.ndarray
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray

    @classmethod
    def hold(cls, position: np.ndarray, rotation: np.ndarray) -> "Target":
        return cls(np.asarray(position, float), np.asarray(rotation, float), np.zeros(3), np.zeros(3))


@dataclass(frozen=True)
class StepResult:
    """Output of one control cycle.

    Attributes:
        qd: Joint-velocity command q̇ to apply over the next period, in [rad/s].
        qd_unsaturated: The command before saturation, in [rad/s].
        saturated: Whether saturation changed the command.
        pair: The obstacle–link pair at minimum distance (``None`` without obstacles).
        safety_radius: r of the pair, in [m] (0 without obstacles).
        activation: a_v of the pair (0 without obstacles or with avoidance off).
        clearance: Minimum d_o over all segments and obstacles, in [m] (inf without obstacles).
        error: CLIK error e = [e_p; e_o] of eq. (12), in [m] and [rad].
        sigma_min: Smallest singular value of the end-effector Jacobian.
        damped: Whether the end-effector Jacobian's inversion used λ > 0 (near a singularity).
        ee_position: End-effector position at the input q, in [m].
        ee_rotation: End-effector orientation at the input q.
    """

    qd: np.ndarray
    qd_unsaturated: np.ndarray
    saturated: bool
    pair: ClosestPair | None
    safety_radius: float
    activation: float
    clearance: float
    error: np.ndarray
    sigma_min: float
    damped: bool
    ee_position: np.ndarray
    ee_rotation: np.ndarray

    @property
    def active_segment(self) -> int:
        """Index (0–7) of the segment receiving the repulsion, −1 when none does."""
        return self.pair.segment if (self.pair is not None and self.activation > 0.0) else -1

    @property
    def status(self) -> str:
        """``"avoiding"``, ``"saturated"``, ``"singular-damped"`` or ``"ok"`` (first that holds)."""
        if self.activation > 0.0:
            return "avoiding"
        if self.saturated:
            return "saturated"
        if self.damped:
            return "singular-damped"
        return "ok"


def orientation_error(R: np.ndarray, R_d: np.ndarray) -> np.ndarray:
    """e_o = ½ (n × n_e + s × s_e + a × a_e), eq. (12), for R = [n s a] and R_d = [n_e s_e a_e].

    Computed without cross products: Σᵢ rᵢ × dᵢ is the axial vector of M − Mᵀ with M = R_d Rᵀ.
    """
    M = R_d @ R.T
    return 0.5 * np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])


def saturate(qd: np.ndarray, qd_max: float, how: str) -> tuple[np.ndarray, bool]:
    """Joint-speed saturation at ±qd_max, in [rad/s].

    ``"clip"`` clips each joint (the paper); ``"scale"`` divides the whole vector by
    max|q̇ᵢ|/qd_max so its direction in joint space is kept.
    """
    peak = float(np.max(np.abs(qd)))
    if peak <= qd_max:
        return qd, False
    if how == "scale":
        return qd * (qd_max / peak), True
    return np.clip(qd, -qd_max, qd_max), True


class Controller:
    """CLIK with adaptive obstacle avoidance, modes I–III.

    Args:
        robot: The arm (a :class:`Robot` or a name/URDF path for :meth:`Robot.load`).
        params: Controller parameters.
        mode: Admitted end-effector perturbation (:class:`Mode` or ``"I"``/``"II"``/``"III"``).
        avoidance: ``False`` runs the same law without the perturbation term.

    Typical loop::

        ctrl = Controller(Robot.load("ur5"), Params(), "II")
        for each tick:
            res = ctrl.step(q, target, obstacles)
            q = q + res.qd * dt
    """

    def __init__(self, robot: "Robot | str" = "ur5", params: Params | None = None,
                 mode: "Mode | str" = Mode.I, avoidance: bool = True):
        self.robot = Robot.load(robot)
        self.params = params if params is not None else Params()
        self.mode = Mode.parse(mode)
        self.avoidance = bool(avoidance)
        self._seg_a, self._seg_b = self.robot.segment_endpoints
        self._seg_joint = self.robot.segment_joints
        self._movable = self._seg_joint > 0
        self.last_qd = np.zeros(self.robot.nv)

    def reset(self) -> None:
        """Forget the previous command."""
        self.last_qd = np.zeros(self.robot.nv)

    def step(self, q: np.ndarray, target: Target, obstacles: Obstacles) -> StepResult:
        """One control cycle.

        Args:
            q: Joint configuration, in [rad].
            target: Desired end-effector pose and twist.
            obstacles: Obstacles at this instant.

        Returns:
            The saturated command and what the controller saw (:class:`StepResult`).
        """
        p = self.params
        kin = self.robot.kinematics(q)
        # CLIK term, eqs. (11) and (12).
        e = np.concatenate([target.position - kin.ee_position, orientation_error(kin.ee_rotation, target.rotation)])
        xdot = np.concatenate([target.linear_velocity, target.angular_velocity]) + p.k_e * e
        J = kin.ee_jacobian
        inv = damped_pinv(J, p.eps, p.lambda_max)
        qd = inv.matrix @ xdot
        damped = inv.damping > 0.0

        pair = closest_pair(kin.points, self._seg_a, self._seg_b, self._movable, obstacles)
        r = 0.0
        a_v = 0.0
        clearance = np.inf
        if pair is not None:
            clearance = pair.clearance
            J0p = point_jacobian(kin, int(self._seg_joint[pair.segment]), pair.point)
            speed_vec = obstacles.velocities[pair.obstacle]
            if p.radius_speed == "relative":
                speed_vec = speed_vec - J0p @ self.last_qd
            r = safety_radius(float(np.linalg.norm(speed_vec)), p)
            if self.avoidance:
                a_v = activation(pair.distance, r, p.r_min)
            if a_v > 0.0:
                qd = qd + self._perturbation(J, J0p, a_v * p.v_rep * pair.direction)

        qd_sat, saturated = saturate(qd, p.qd_max, p.saturation)
        self.last_qd = qd_sat
        return StepResult(qd_sat, qd, saturated, pair, r, a_v, clearance, e, inv.sigma_min, damped,
                          kin.ee_position, kin.ee_rotation)

    def _perturbation(self, J: np.ndarray, J0p: np.ndarray, xdot0: np.ndarray) -> np.ndarray:
        """Perturbation term of mode I (eq. 11), II (eqs. 14–15) or III (eqs. 16–17).

        J_0p of a point on a proximal link has rank < 3 (A–B moves with joint 1 only), so this
        inversion is routinely damped; that is expected and not reported as a singularity.
        """
        p = self.params
        if self.mode is Mode.I:
            A, rhs = J0p, xdot0
        elif self.mode is Mode.II:
            A, rhs = np.vstack([J0p, J[3:5]]), np.concatenate([xdot0, np.zeros(2)])
        else:
            A, rhs = np.vstack([J0p, J[3:6]]), np.concatenate([xdot0, np.zeros(3)])
        return damped_pinv(A, p.eps, p.lambda_max).matrix @ rhs
