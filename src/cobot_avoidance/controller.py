"""The avoidance controller: CLIK plus a repulsive perturbation, eqs. (9)–(17).

One call of :meth:`Controller.step` is one control cycle: arrays in, a joint-velocity command out.
It does no I/O and keeps no state besides the previous command (used only by the optional
relative-speed radius ramp and reported back in the result).
"""

from __future__ import annotations

import enum
from dataclasses import replace

import numpy as np

from . import laws
from .errors import InputError, suggest
from .geometry import DIRECTION_EPS, ClosestPair, Obstacles, closest_pair, fallback_direction, segment_sphere_distances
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


class Target:
    """Desired end-effector motion at one instant, world frame.

    Attributes:
        position: p_e, in [m].
        rotation: R_e = [n_e s_e a_e], a 3×3 rotation matrix.
        linear_velocity: ẋ_ep, in [m/s].
        angular_velocity: ω_e, in [rad/s].

    The arrays are stored as C-contiguous float64 (what the compiled step reads without copying).
    """

    __slots__ = ("position", "rotation", "linear_velocity", "angular_velocity")

    def __init__(self, position, rotation, linear_velocity=None, angular_velocity=None):
        self.position = np.ascontiguousarray(position, dtype=float)
        self.rotation = np.ascontiguousarray(rotation, dtype=float)
        self.linear_velocity = _ZERO3 if linear_velocity is None else np.ascontiguousarray(linear_velocity, dtype=float)
        self.angular_velocity = _ZERO3 if angular_velocity is None else np.ascontiguousarray(angular_velocity, dtype=float)

    @classmethod
    def hold(cls, position: np.ndarray, rotation: np.ndarray) -> "Target":
        """Hold a pose: zero feed-forward twist."""
        return cls(position, rotation)

    def __repr__(self) -> str:
        return (f"Target(position={self.position.tolist()}, linear_velocity={self.linear_velocity.tolist()}, "
                f"angular_velocity={self.angular_velocity.tolist()})")


_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)

# Layout of the result vector shared by both backends (and by _kernel.c).
OUT_QD, OUT_QD_RAW, OUT_SATURATED, OUT_SEGMENT, OUT_OBSTACLE, OUT_DISTANCE = 0, 6, 12, 13, 14, 15
OUT_X, OUT_POINT, OUT_DIRECTION, OUT_CLEARANCE, OUT_RADIUS, OUT_ACTIVATION = 16, 17, 20, 23, 24, 25
OUT_ERROR, OUT_SIGMA_MIN, OUT_DAMPED, OUT_EE_POS, OUT_EE_ROT, OUT_NONFINITE, OUT_SIZE = 26, 32, 33, 34, 37, 46, 48
#: Protective-stop code (:data:`STOP_REASONS`), in the slot both backends leave at 0.
OUT_STOP = OUT_SIZE - 1

#: Why a step commanded a protective stop (zero joint velocity). Codes 1-4 latch: the stop lasts
#: until obstacle data that is valid, fresh and newer than the faulty sample arrives.
STOP_NONE, STOP_STALE, STOP_NONFINITE, STOP_FUTURE, STOP_NO_STAMP, STOP_COMMAND = 0, 1, 2, 3, 4, 5
STOP_REASONS = {
    STOP_STALE: "stale obstacle data",
    STOP_NONFINITE: "non-finite obstacle data",
    STOP_FUTURE: "obstacle data stamped in the future",
    STOP_NO_STAMP: "obstacle data without a timestamp",
    STOP_COMMAND: "non-finite command (non-finite q or target)",
}


class StepResult:
    """Output of one control cycle (a thin view over one float64 vector; fields are read lazily).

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

    __slots__ = ("out",)

    def __init__(self, out: np.ndarray):
        self.out = out

    @property
    def qd(self) -> np.ndarray:
        return self.out[OUT_QD:OUT_QD + 6]

    @property
    def qd_unsaturated(self) -> np.ndarray:
        return self.out[OUT_QD_RAW:OUT_QD_RAW + 6]

    @property
    def saturated(self) -> bool:
        return bool(self.out[OUT_SATURATED])

    @property
    def pair(self) -> ClosestPair | None:
        o = self.out
        if o[OUT_SEGMENT] < 0:
            return None
        return ClosestPair(int(o[OUT_SEGMENT]), int(o[OUT_OBSTACLE]), float(o[OUT_DISTANCE]), float(o[OUT_X]),
                           o[OUT_POINT:OUT_POINT + 3].copy(), o[OUT_DIRECTION:OUT_DIRECTION + 3].copy(),
                           float(o[OUT_CLEARANCE]))

    @property
    def safety_radius(self) -> float:
        return float(self.out[OUT_RADIUS])

    @property
    def activation(self) -> float:
        return float(self.out[OUT_ACTIVATION])

    @property
    def clearance(self) -> float:
        return float(self.out[OUT_CLEARANCE])

    @property
    def error(self) -> np.ndarray:
        return self.out[OUT_ERROR:OUT_ERROR + 6]

    @property
    def sigma_min(self) -> float:
        return float(self.out[OUT_SIGMA_MIN])

    @property
    def damped(self) -> bool:
        return bool(self.out[OUT_DAMPED])

    @property
    def ee_position(self) -> np.ndarray:
        return self.out[OUT_EE_POS:OUT_EE_POS + 3]

    @property
    def ee_rotation(self) -> np.ndarray:
        return self.out[OUT_EE_ROT:OUT_EE_ROT + 9].reshape(3, 3)

    @property
    def nonfinite_command(self) -> bool:
        """The law produced a non-finite command (non-finite q or target); it was replaced by zero."""
        return bool(int(self.out[OUT_NONFINITE]) & 2)

    @property
    def nonfinite_obstacles(self) -> bool:
        """Some obstacle position, velocity or radius was NaN or infinite."""
        return bool(int(self.out[OUT_NONFINITE]) & 1)

    @property
    def active_segment(self) -> int:
        """Index (0–7) of the segment receiving the repulsion, −1 when none does."""
        return int(self.out[OUT_SEGMENT]) if self.out[OUT_ACTIVATION] > 0.0 else -1

    @property
    def stop_reason(self) -> str | None:
        """Why the command is a protective stop (:data:`STOP_REASONS`), ``None`` when it is not."""
        return STOP_REASONS.get(int(self.out[OUT_STOP]))

    @property
    def status(self) -> str:
        """``"protective-stop"``, ``"avoiding"``, ``"saturated"``, ``"singular-damped"`` or ``"ok"``
        (the first that holds); :attr:`stop_reason` tells why a stop happened."""
        if self.out[OUT_STOP] != STOP_NONE:
            return "protective-stop"
        if self.activation > 0.0:
            return "avoiding"
        if self.saturated:
            return "saturated"
        if self.damped:
            return "singular-damped"
        return "ok"

    def __repr__(self) -> str:
        reason = f", reason={self.stop_reason!r}" if self.stop_reason else ""
        return f"StepResult(status={self.status!r}{reason}, qd={self.qd.round(6).tolist()})"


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
    if how == "scale":  # the clip only removes the rounding of the division
        return np.clip(qd * (qd_max / peak), -qd_max, qd_max), True
    return np.clip(qd, -qd_max, qd_max), True


BACKENDS = ("auto", "kernel", "numpy")


class Controller:
    """CLIK with adaptive obstacle avoidance, modes I–III.

    Args:
        robot: The arm (a :class:`Robot` or a name/URDF path for :meth:`Robot.load`).
        params: Controller parameters.
        mode: Admitted end-effector perturbation (:class:`Mode` or ``"I"``/``"II"``/``"III"``).
        avoidance: ``False`` runs the same law without the perturbation term.
        backend: ``"kernel"``: the compiled step (``_kernel.c``, the same law in one call);
            ``"numpy"``: the plain numpy/Pinocchio step, the reference the kernel is tested against;
            ``"auto"`` (default): the kernel when it is built and supports the parameters, else numpy.

    Typical loop::

        ctrl = Controller(Robot.load("ur5"), Params(), "II")
        for each tick:
            res = ctrl.step(q, target, obstacles)
            q = q + res.qd * dt
    """

    def __init__(self, robot: "Robot | str" = "ur5", params: Params | None = None,
                 mode: "Mode | str" = Mode.I, avoidance: bool = True, backend: str = "auto"):
        self.robot = Robot.load(robot)
        self.params = params if params is not None else Params()
        self.mode = Mode.parse(mode)
        self.avoidance = bool(avoidance)
        if backend not in BACKENDS:
            raise InputError("backend", f"unknown backend {backend!r}", suggest(str(backend), BACKENDS))
        self._seg_a, self._seg_b = self.robot.segment_endpoints
        self._seg_joint = self.robot.segment_joints
        self._movable = self._seg_joint > 0
        p = self.params
        if getattr(p, "link_radius", "axis") == "capsule":
            from .link_radii import link_radii

            self._link_r = np.ascontiguousarray(link_radii(self.robot), dtype=float)
        else:
            self._link_r = np.zeros(len(self.robot.segments))
        self._link_r_or_none = self._link_r if self._link_r.any() else None
        self._prm = np.array([p.r_inf, p.r_sup, p.v_inf, p.v_sup, p.r_min, p.v_rep, p.k_e, p.eps, p.lambda_max,
                              p.qd_max])
        self._flags = ({Mode.I: 1, Mode.II: 2, Mode.III: 3}[self.mode], int(self.avoidance),
                       int(p.radius_speed == "relative"), int(p.saturation == "scale"))
        kernel, why = _kernel_for(self.robot, p)
        if backend == "kernel" and kernel is None:
            raise InputError("backend", f"the compiled kernel cannot run this controller: {why}", "backend='numpy' or 'auto'")
        self.backend = "kernel" if (kernel is not None and backend != "numpy") else "numpy"
        # The priority law equals CLIK alone while no movable capsule has an obstacle within r_sup:
        # with backend "auto", the kernel (paper law, a_v = 0 there) runs those steps and numpy the rest.
        self._hybrid = False
        if self.backend == "numpy" and backend == "auto" and p.law == "priority":
            kernel, _ = _kernel_for(self.robot, replace(p, law="paper"))
            if kernel is not None:
                self.backend, self._hybrid = "kernel+numpy", True
        self._kernel_step = kernel.step if self.backend != "numpy" else None
        self._consts = (np.concatenate([_chain_array(self.robot), self._prm, self._link_r])
                        if self.backend != "numpy" else None)
        self._last = np.zeros(OUT_SIZE)  # the previous result vector (its q̇ feeds the relative ramp)
        self._stopped, self._stop_stamp = STOP_NONE, None
        #: Repulsive term q̇_rep of the last step, in [rad/s] (numpy backend only; ``None`` with the
        #: kernel, where it equals q̇_unsaturated − J*(ẋ_e + K e)).
        self.last_repulsion: np.ndarray | None = None

    @property
    def last_qd(self) -> np.ndarray:
        """The previous command, in [rad/s] (used by the relative-speed radius ramp)."""
        return self._last[OUT_QD:OUT_QD + 6]

    @last_qd.setter
    def last_qd(self, value) -> None:
        last = np.zeros(OUT_SIZE)
        last[OUT_QD:OUT_QD + 6] = value
        self._last = last

    def reset(self) -> None:
        """Forget the previous command and any protective stop."""
        self._last = np.zeros(OUT_SIZE)
        self._stopped, self._stop_stamp = STOP_NONE, None

    @property
    def stopped(self) -> bool:
        """Whether a latched protective stop is in force (:meth:`step`)."""
        return self._stopped != STOP_NONE

    def step(self, q: np.ndarray, target: Target, obstacles: Obstacles, now: float | None = None) -> StepResult:
        """One control cycle.

        Args:
            q: Joint configuration, in [rad].
            target: Desired end-effector pose and twist.
            obstacles: Obstacles at this instant, optionally with the time they were measured
                (``obstacles.stamp``, in [s]).
            now: The controller's clock, in [s], to judge the age of ``obstacles.stamp``. Give
                both or neither; with neither (simulation), the data is taken as current.

        Returns:
            The saturated command and what the controller saw (:class:`StepResult`).

        Sensor faults: obstacle data older than ``params.sensor_timeout``, stamped more than that
        in the future, without a stamp while ``now`` is given, or containing NaN/inf, command a
        protective stop (q̇ = 0, status ``"protective-stop"`` with :attr:`StepResult.stop_reason`)
        from that step on, until a sample arrives that is valid, fresh and newer than the faulty
        one. A non-finite command (non-finite q or target) is also replaced by zero and reported
        as a stop, for that step only.
        """
        fault = self._sensor_fault(obstacles, now)
        if fault == STOP_NONE and self._kernel_step is None and not _finite_obstacles(obstacles):
            fault = STOP_NONFINITE
        out = np.empty(OUT_SIZE)
        stamp = getattr(obstacles, "stamp", None)
        if fault == STOP_NONFINITE and self._kernel_step is None:
            obstacles = Obstacles.empty()  # judged already; keep NaN out of the linear algebra
        if self._kernel_step is not None:
            mode, avoid, relative, scale = self._flags
            try:
                self._kernel_step(self._consts, q, target.position, target.rotation, target.linear_velocity,
                                  target.angular_velocity, obstacles.positions, obstacles.velocities, obstacles.radii,
                                  self._last, out, mode, avoid, relative, scale)
            except TypeError:  # not float64 / not contiguous / wrong size: convert, validate, retry
                args = _as_kernel_args((q, target.position, target.rotation, target.linear_velocity,
                                        target.angular_velocity, obstacles.positions, obstacles.velocities,
                                        obstacles.radii))
                self._kernel_step(self._consts, *args, self._last, out, mode, avoid, relative, scale)
            self.last_repulsion = None
            if self._hybrid:
                self.last_repulsion = np.zeros(6)
                if avoid and out[OUT_DISTANCE] < self.params.r_sup and not int(out[OUT_NONFINITE]) and fault == STOP_NONE:
                    self._step_numpy(q, target, obstacles, out)
        else:
            self._step_numpy(q, target, obstacles, out)
        flags = int(out[OUT_NONFINITE])
        if fault == STOP_NONFINITE:
            flags |= 1
            out[OUT_NONFINITE] = flags
        elif flags & 1:
            fault = STOP_NONFINITE
        if fault != STOP_NONE:
            self._stopped = fault
            self._stop_stamp = float(stamp) if stamp is not None and np.isfinite(stamp) else None
        elif self._stopped != STOP_NONE:
            if stamp is not None and self._stop_stamp is not None and not stamp > self._stop_stamp:
                fault = self._stopped  # no fresh sample since the fault yet
            else:
                self._stopped, self._stop_stamp = STOP_NONE, None
        if fault == STOP_NONE and flags & 2:
            fault = STOP_COMMAND
        if fault != STOP_NONE:
            out[OUT_QD:OUT_QD + 6] = 0.0
            out[OUT_SATURATED] = 0.0
        out[OUT_STOP] = fault
        self._last = out
        return StepResult(out)

    def _sensor_fault(self, obstacles: Obstacles, now: float | None) -> int:
        """Stop code for the timing and finiteness of the obstacle data (0 when it is usable)."""
        stamp = getattr(obstacles, "stamp", None)
        if now is None:
            if stamp is not None:
                raise InputError("now", "is needed when the obstacle data carries a stamp",
                                 "the controller's clock in s, or obstacles without a stamp")
            return STOP_NONE
        if stamp is None:
            return STOP_NO_STAMP
        age = float(now) - float(stamp)
        if not np.isfinite(age):
            return STOP_NONFINITE
        if age > self.params.sensor_timeout:
            return STOP_STALE
        if age < -self.params.sensor_timeout:
            return STOP_FUTURE
        return STOP_NONE

    def _step_numpy(self, q: np.ndarray, target: Target, obstacles: Obstacles, out: np.ndarray) -> None:
        """The plain implementation of the law with numpy and Pinocchio (the reference)."""
        p = self.params
        q = np.asarray(q, dtype=float)
        if not (np.isfinite(q).all() and np.isfinite(target.position).all() and np.isfinite(target.rotation).all()
                and np.isfinite(target.linear_velocity).all() and np.isfinite(target.angular_velocity).all()):
            out[:] = 0.0  # nothing can be computed from a non-finite state: a zero command, flagged
            out[OUT_SEGMENT] = out[OUT_OBSTACLE] = -1
            out[OUT_DISTANCE] = out[OUT_CLEARANCE] = np.inf
            out[OUT_SIGMA_MIN] = np.nan
            out[OUT_EE_POS:OUT_EE_POS + 3] = np.nan
            out[OUT_EE_ROT:OUT_EE_ROT + 9] = np.nan
            out[OUT_ERROR:OUT_ERROR + 6] = np.nan
            out[OUT_NONFINITE] = 2 | (0 if _finite_obstacles(obstacles) else 1)
            return
        self.last_repulsion = np.zeros(6)
        kin = self.robot.kinematics(q)
        # CLIK term, eqs. (11) and (12).
        e = np.concatenate([target.position - kin.ee_position, orientation_error(kin.ee_rotation, target.rotation)])
        xdot = np.concatenate([target.linear_velocity, target.angular_velocity]) + p.k_e * e
        J = kin.ee_jacobian
        inv = damped_pinv(J, p.eps, p.lambda_max)
        qd = inv.matrix @ xdot

        nonfinite = 0 if _finite_obstacles(obstacles) else 1
        pair = closest_pair(kin.points, self._seg_a, self._seg_b, self._movable, obstacles, self._link_r_or_none)
        r = 0.0
        a_v = 0.0
        out[OUT_SEGMENT] = -1
        out[OUT_OBSTACLE] = -1
        out[OUT_DISTANCE] = np.inf
        out[OUT_X] = 0.0
        out[OUT_POINT:OUT_POINT + 3] = 0.0
        out[OUT_DIRECTION:OUT_DIRECTION + 3] = 0.0
        out[OUT_CLEARANCE] = np.inf
        if pair is not None:
            out[OUT_SEGMENT] = pair.segment
            out[OUT_OBSTACLE] = pair.obstacle
            out[OUT_DISTANCE] = pair.distance
            out[OUT_X] = pair.x
            out[OUT_POINT:OUT_POINT + 3] = pair.point
            out[OUT_DIRECTION:OUT_DIRECTION + 3] = pair.direction
            out[OUT_CLEARANCE] = pair.clearance
            J0p = point_jacobian(kin, int(self._seg_joint[pair.segment]), pair.point)
            speed_vec = obstacles.velocities[pair.obstacle]
            if p.radius_speed == "relative":
                speed_vec = speed_vec - J0p @ self.last_qd
            r = safety_radius(float(np.linalg.norm(speed_vec)), p)
            if self.avoidance:
                a_v = activation(pair.distance, r, p.r_min)
            if p.law == "priority":
                if self.avoidance:
                    qd, a_v = self._priority(kin, J, xdot, qd, obstacles, pair, J0p, r, a_v)
            elif a_v > 0.0:
                self.last_repulsion = self._perturbation(J, J0p, a_v * p.v_rep * pair.direction)
                qd = qd + self.last_repulsion

        out[OUT_QD_RAW:OUT_QD_RAW + 6] = qd
        if not np.isfinite(qd).all():  # never send a non-finite command
            qd = np.zeros_like(qd)
            nonfinite |= 2
        qd_sat, saturated = saturate(qd, p.qd_max, p.saturation)
        out[OUT_QD:OUT_QD + 6] = qd_sat
        out[OUT_SATURATED] = saturated
        out[OUT_RADIUS] = r
        out[OUT_ACTIVATION] = a_v
        out[OUT_ERROR:OUT_ERROR + 6] = e
        out[OUT_SIGMA_MIN] = inv.sigma_min
        out[OUT_DAMPED] = inv.damping > 0.0
        out[OUT_EE_POS:OUT_EE_POS + 3] = kin.ee_position
        out[OUT_EE_ROT:OUT_EE_ROT + 9] = kin.ee_rotation.ravel()
        out[OUT_NONFINITE] = nonfinite
        out[OUT_SIZE - 1] = 0.0  # spare

    def _priority(self, kin: Kinematics, J: np.ndarray, task_rhs: np.ndarray, qd_task: np.ndarray,
                  obstacles: Obstacles, pair: ClosestPair, J0p: np.ndarray, r: float, a_v: float):
        """The priority law (:mod:`cobot_avoidance.laws`): one repulsion row per movable segment with
        an obstacle in its region, closest pair first, the end-effector task in their null space.

        Returns the command before saturation and the largest a_v among the rows (reported as the
        activation).
        """
        p = self.params
        if pair.distance >= p.r_sup:  # the closest movable pair is outside every region: CLIK alone
            return qd_task, 0.0
        a_pts, b_pts = kin.points[self._seg_a], kin.points[self._seg_b]
        d, x = segment_sphere_distances(a_pts, b_pts, obstacles.positions, obstacles.radii)
        d = d - self._link_r[:, None]
        rows = [pair.direction @ J0p]
        speeds = [a_v * p.v_rep]
        h = laws.priority_blend(pair.distance, r, p.r_min)
        order = np.argsort(d.min(axis=1))
        for s in order:
            if not self._movable[s] or s == pair.segment:
                continue
            m = int(np.argmin(d[s]))
            if d[s, m] >= p.r_sup:  # outside any region of influence, and so are the next ones
                break
            point = a_pts[s] + x[s, m] * (b_pts[s] - a_pts[s])
            Js = point_jacobian(kin, int(self._seg_joint[s]), point)
            speed_vec = obstacles.velocities[m]
            if p.radius_speed == "relative":
                speed_vec = speed_vec - Js @ self.last_qd
            rs = safety_radius(float(np.linalg.norm(speed_vec)), p)
            a_s = activation(float(d[s, m]), rs, p.r_min)
            if a_s <= 0.0:
                continue
            v = point - obstacles.positions[m]
            n = float(np.sqrt(v @ v))
            direction = v / n if n > DIRECTION_EPS else fallback_direction(b_pts[s] - a_pts[s])
            rows.append(direction @ Js)
            speeds.append(a_s * p.v_rep)
            h = max(h, laws.priority_blend(float(d[s, m]), rs, p.r_min))
            a_v = max(a_v, a_s)
        if a_v <= 0.0:
            return qd_task, 0.0
        qd_rep, N = laws.repulsion_hierarchy(np.array(rows), np.array(speeds),
                                             laws.mode_orientation_rows(self.mode.value, J), p.eps, p.lambda_max)
        self.last_repulsion = qd_rep
        return laws.priority_combination(qd_task, task_rhs, J, qd_rep, N, h, p.eps, p.lambda_max), a_v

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


def _finite_obstacles(obstacles: Obstacles) -> bool:
    return not len(obstacles) or bool(np.isfinite(obstacles.positions).all() and np.isfinite(obstacles.velocities).all()
                                      and np.isfinite(obstacles.radii).all())


def _as_kernel_args(args):
    """Convert step inputs to C-contiguous float64 and check their shapes (the kernel's slow path)."""
    names = ("q", "target.position", "target.rotation", "target.linear_velocity", "target.angular_velocity",
             "obstacles.positions", "obstacles.velocities", "obstacles.radii")
    shapes = ((6,), (3,), (3, 3), (3,), (3,), None, None, None)
    converted = []
    for name, shape, value in zip(names, shapes, args):
        try:
            arr = np.ascontiguousarray(value, dtype=float)
        except (TypeError, ValueError):
            raise InputError(name, "must be an array of numbers", "float64 array-like") from None
        if shape is not None and arr.shape != shape:
            raise InputError(name, f"has shape {arr.shape}", f"shape {shape}")
        converted.append(arr)
    pos, vel, rad = converted[5:8]
    m = rad.reshape(-1).shape[0]
    if pos.shape != (m, 3) or vel.shape != (m, 3):
        raise InputError("obstacles", f"positions {pos.shape}, velocities {vel.shape}, radii {rad.shape} disagree",
                         "positions and velocities (M, 3), radii (M,)")
    converted[7] = rad.reshape(-1)
    return converted


def _kernel_for(robot: Robot, params: Params):
    """The compiled kernel module if it can run this robot and these parameters, else (None, why)."""
    try:
        from . import _kernel  # type: ignore[attr-defined]
    except ImportError:
        return None, "the extension is not built (no C compiler at install time)"
    if getattr(params, "law", "paper") != "paper":
        return None, f"law {params.law!r} is only in the numpy backend"
    try:
        _chain_array(robot)
    except ValueError as exc:
        return None, str(exc)
    return _kernel, ""


def _chain_array(robot: Robot) -> np.ndarray:
    """The kinematic constants the kernel needs, read from the Pinocchio model (see _kernel.c)."""
    cached = getattr(robot, "_kernel_chain", None)
    if cached is not None:
        return cached
    model = robot.model
    if model.njoints != 7 or list(model.parents) != [0, 0, 1, 2, 3, 4, 5]:
        raise ValueError("the kernel handles a serial chain of six joints")
    chain = np.zeros(162)
    axes = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}
    for j in range(1, 7):
        joint = model.joints[j]
        name = joint.shortname()
        if name in axes:
            axis = np.array(axes[name])
        elif name == "JointModelRevoluteUnaligned":
            axis = np.asarray(joint.extract().axis, dtype=float)
        else:
            raise ValueError(f"joint {j} is a {name}, the kernel handles revolute joints")
        M = model.jointPlacements[j]
        chain[15 * (j - 1):15 * (j - 1) + 9] = np.asarray(M.rotation).ravel()
        chain[15 * (j - 1) + 9:15 * (j - 1) + 12] = M.translation
        chain[15 * (j - 1) + 12:15 * j] = axis
    ee = model.frames[robot.ee_frame_id].placement
    chain[90:99] = np.asarray(ee.rotation).ravel()
    chain[99:102] = ee.translation
    for k, (j, off) in enumerate(robot.point_specs):
        chain[102 + 4 * k] = j
        chain[103 + 4 * k:106 + 4 * k] = off
    for s, seg in enumerate(robot.segments):
        chain[138 + 3 * s:141 + 3 * s] = (seg.proximal, seg.distal, seg.joint)
    robot._kernel_chain = chain
    return chain
