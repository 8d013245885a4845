"""The avoidance controller: CLIK plus a repulsive perturbation, eqs. (9)–(17).

One call of :meth:`Controller.step` is one control cycle: arrays in, a joint-velocity command out.
It does no I/O and keeps no state besides the previous command (used only by the optional
relative-speed radius ramp and reported back in the result).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, replace

import numpy as np

import time

from . import environment, laws, layout, limits, separation
from .errors import InputError, suggest
from .geometry import ClosestPair, closest_pair, repulsion_direction
from .obstacles import Obstacles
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
        self.angular_velocity = (_ZERO3 if angular_velocity is None
                                 else np.ascontiguousarray(angular_velocity, dtype=float))

    @classmethod
    def hold(cls, position: np.ndarray, rotation: np.ndarray) -> "Target":
        """Hold a pose: zero feed-forward twist."""
        return cls(position, rotation)

    def __repr__(self) -> str:
        return (f"Target(position={self.position.tolist()}, linear_velocity={self.linear_velocity.tolist()}, "
                f"angular_velocity={self.angular_velocity.tolist()})")


_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)

#: The result layout (declared once in :mod:`cobot_avoidance.layout`), as OUT_<FIELD> offsets.
_OFF = layout.offsets()
OUT_QD, OUT_QD_RAW, OUT_SATURATED = _OFF["qd"][0], _OFF["qd_raw"][0], _OFF["saturated"][0]
OUT_QDD, OUT_LIMITED = _OFF["qdd"][0], _OFF["limited"][0]
OUT_SEGMENT, OUT_OBSTACLE, OUT_DISTANCE, OUT_X = (_OFF[k][0] for k in ("segment", "obstacle", "distance", "x"))
OUT_POINT, OUT_WITNESS, OUT_DIRECTION = _OFF["point"][0], _OFF["witness"][0], _OFF["direction"][0]
OUT_CLEARANCE = _OFF["clearance"][0]
OUT_RADIUS, OUT_ACTIVATION, OUT_ERROR = _OFF["radius"][0], _OFF["activation"][0], _OFF["error"][0]
OUT_SIGMA_MIN, OUT_DAMPED, OUT_EE_POS, OUT_EE_ROT = (_OFF[k][0] for k in ("sigma_min", "damped", "ee_pos", "ee_rot"))
OUT_NONFINITE, OUT_STOP, OUT_CYCLE_TIME, OUT_OVERRUN = (_OFF[k][0] for k in ("nonfinite", "stop", "cycle_time",
                                                                               "overrun"))
OUT_SPEED_SCALE, OUT_SSM_GAP = _OFF["speed_scale"][0], _OFF["ssm_gap"][0]
OUT_JOINT_LIMITED, OUT_ENGAGED = _OFF["joint_limited"][0], _OFF["engaged"][0]
OUT_HELD = _OFF["held"][0]
_BITS = 2.0 ** np.arange(layout.NJ_MAX)  # joint j's bit in the joint_limited slot


def joint_bits(mask: float | np.ndarray, n: int) -> np.ndarray:
    """The joint_limited slot(s) (bit j: joint j) as booleans, shape (..., n)."""
    return (np.asarray(mask, dtype=np.int64)[..., None] >> np.arange(n)) & 1 > 0
OUT_SIZE = layout.SIZE

#: Why a step commanded a protective stop (zero joint velocity). Codes 1-4 and 6 latch: the stop
#: lasts until obstacle data that is valid, fresh and newer than the faulty sample arrives.
STOP_NONE, STOP_STALE, STOP_NONFINITE, STOP_FUTURE, STOP_NO_STAMP, STOP_COMMAND, STOP_NEGATIVE = 0, 1, 2, 3, 4, 5, 6
STOP_REASONS = {
    STOP_STALE: "stale obstacle data",
    STOP_NONFINITE: "non-finite obstacle data",
    STOP_FUTURE: "obstacle data stamped in the future",
    STOP_NO_STAMP: "obstacle data without a timestamp",
    STOP_COMMAND: "non-finite command (non-finite q or target)",
    STOP_NEGATIVE: "obstacle data with a negative radius",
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
        cycle_time: Wall time of this step, in [s].
        overrun: Whether the step took longer than the control period ``Params.dt``.
    """

    __slots__ = ("out", "nv")

    def __init__(self, out: np.ndarray, nv: int = 6):
        self.out = out
        self.nv = nv

    @property
    def qd(self) -> np.ndarray:
        return self.out[OUT_QD:OUT_QD + self.nv]

    @property
    def qd_unsaturated(self) -> np.ndarray:
        return self.out[OUT_QD_RAW:OUT_QD_RAW + self.nv]

    @property
    def saturated(self) -> bool:
        return bool(self.out[OUT_SATURATED])

    @property
    def qdd(self) -> np.ndarray:
        """The command's acceleration, (q̇ − q̇_previous)/dt, in [rad/s²]."""
        return self.out[OUT_QDD:OUT_QDD + self.nv]

    @property
    def limited(self) -> bool:
        """Whether the acceleration/jerk limits changed the command (it lags the law's target)."""
        return bool(self.out[OUT_LIMITED])

    @property
    def joint_limited(self) -> bool:
        """Whether the joint position limits changed the command (a joint brakes towards its limit or is
        held at it, :func:`limits.position_limit`); :attr:`joints_limited` tells which joints."""
        return bool(self.out[OUT_JOINT_LIMITED])

    @property
    def joints_limited(self) -> np.ndarray:
        """(n,) bool: the joints whose command the position limits changed."""
        return joint_bits(self.out[OUT_JOINT_LIMITED], self.nv)

    @property
    def pair(self) -> ClosestPair | None:
        o = self.out
        if o[OUT_SEGMENT] < 0:
            return None
        return ClosestPair(int(o[OUT_SEGMENT]), int(o[OUT_OBSTACLE]), float(o[OUT_DISTANCE]), float(o[OUT_X]),
                           o[OUT_POINT:OUT_POINT + 3].copy(), o[OUT_DIRECTION:OUT_DIRECTION + 3].copy(),
                           float(o[OUT_CLEARANCE]), o[OUT_WITNESS:OUT_WITNESS + 3].copy())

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
        """Index of the segment receiving the repulsion, −1 when none does."""
        return int(self.out[OUT_SEGMENT]) if self.out[OUT_ACTIVATION] > 0.0 else -1

    @property
    def cycle_time(self) -> float:
        return float(self.out[OUT_CYCLE_TIME])

    @property
    def overrun(self) -> bool:
        return bool(self.out[OUT_OVERRUN])

    @property
    def stop_reason(self) -> str | None:
        """Why the command is a protective stop (:data:`STOP_REASONS`), ``None`` when it is not."""
        return STOP_REASONS.get(int(self.out[OUT_STOP]))

    @property
    def speed_scale(self) -> float:
        """The speed scale s ∈ [0, 1] that speed and separation monitoring applied to the task (1: not
        limited, 0: standstill or a protective stop): the caller advances the task's reference time
        by s·dt (:class:`~cobot_avoidance.tasks.ScaledReference`)."""
        return float(self.out[OUT_SPEED_SCALE])

    @property
    def separation_gap(self) -> float:
        """d − S_p of the monitor's most limiting pair for the unscaled task motion, in [m] (negative:
        S_p violated; inf: nothing in range or monitoring off)."""
        return float(self.out[OUT_SSM_GAP])

    @property
    def status(self) -> str:
        """``"protective-stop"``, ``"joint-limit"`` (the joint position limits changed the command: it is
        not what the law asked), ``"standstill"`` (separation monitoring stopped the task), ``"slowing"``
        (it slowed the task), ``"avoiding"``, ``"saturated"``, ``"singular-damped"`` or ``"ok"`` (the
        first that holds); :attr:`stop_reason` tells why a stop happened."""
        if self.out[OUT_STOP] != STOP_NONE:
            return "protective-stop"
        if self.joint_limited:
            return "joint-limit"
        if self.out[OUT_SPEED_SCALE] <= 0.0:
            return "standstill"
        if self.out[OUT_SPEED_SCALE] < 1.0:
            return "slowing"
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


@dataclass(frozen=True)
class TaskTerm:
    """The CLIK term of one step, eqs. (11)-(12).

    Attributes:
        error: e = [e_p; e_o], in [m] and [rad].
        rhs: ẋ_e + K e, in [m/s] and [rad/s].
        qd: J*(ẋ_e + K e), in [rad/s].
        sigma_min: σ_min of J.
        damping: λ² used (eq. 4).
        feedforward: ẋ_e, the reference's own twist within ``rhs``, in [m/s] and [rad/s].
    """

    error: np.ndarray
    rhs: np.ndarray
    qd: np.ndarray
    sigma_min: float
    damping: float
    feedforward: np.ndarray | None = None


def task_term(kin: Kinematics, target: "Target", k_e: float, eps: float, lambda_max: float,
              qdd_max: np.ndarray | None = None, delay: float = 0.0) -> TaskTerm:
    """CLIK term, eqs. (11)-(12): q̇_task = J*(ẋ_d + K e), K = k_e I.

    With ``qdd_max`` (a law that honours acceleration limits), the feedback K e is shaped so that the
    joints can brake it after coasting ``delay`` [s] (:func:`limits.shaped_task_rhs`); it equals k_e e
    for small errors."""
    e = np.concatenate([target.position - kin.ee_position, orientation_error(kin.ee_rotation, target.rotation)])
    feedforward = np.concatenate([target.linear_velocity, target.angular_velocity])
    if qdd_max is None:
        rhs = feedforward + k_e * e
    else:
        rhs = limits.shaped_task_rhs(e, feedforward, k_e, kin.ee_jacobian, qdd_max, delay)
    inv = damped_pinv(kin.ee_jacobian, eps, lambda_max)
    return TaskTerm(e, rhs, inv.matrix @ rhs, inv.sigma_min, inv.damping, feedforward)


def obstacle_flags(obstacles: Obstacles) -> int:
    """Bit 0: some obstacle value is NaN or infinite; bit 2: some radius is negative."""
    if not len(obstacles):
        return 0
    return (0 if obstacles.finite() else 1) | (4 if (obstacles.radii < 0.0).any() else 0)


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
        self.nv = self.robot.nv
        self._seg_a, self._seg_b = self.robot.segment_endpoints
        self._seg_joint = self.robot.segment_joints
        self._segment_names = tuple(seg.name for seg in self.robot.segments)
        self._movable = self._seg_joint > 0
        p = self.params
        self.law = laws.REGISTRY[p.law]()
        if p.link_radius == "capsule":
            from .link_radii import link_radii

            self._link_r = np.ascontiguousarray(link_radii(self.robot), dtype=float)
        else:
            self._link_r = np.zeros(len(self.robot.segments))
        self._link_r_or_none = self._link_r if self._link_r.any() else None
        #: What the law keeps its distance from besides the obstacles (:mod:`cobot_avoidance.environment`).
        self._sources = ()
        if p.floor_height is not None or p.self_clearance:
            from .link_radii import link_radii

            self._sources = environment.sources(self.robot, p, np.asarray(link_radii(self.robot), dtype=float))
        #: What the law's closest engaged pair was at the last step: ``"floor"``, ``"self:<segment>"``,
        #: ``"obstacle <k>"``, or ``None`` when nothing engaged it (the result's ``engaged`` slot).
        self.last_engaged: str | None = None
        self._engaged_names: dict[float, str] = {}  # describe() of the codes seen (_engaged_name)
        self._prm = np.array([np.nan if getattr(p, name) is None else getattr(p, name) for name in layout.PARAMS]
                             + [0.0] * len(layout.STEP_PARAMS), dtype=float)  # floor_height None: NaN; data_age
        self._qdd_max = np.ascontiguousarray(limits.resolve(p.qdd_max, self.robot.acceleration_limit, self.nv,
                                                            "qdd_max"), dtype=float)
        self._qddd_max = np.ascontiguousarray(limits.resolve(p.qddd_max, self.robot.jerk_limit, self.nv, "qddd_max"),
                                              dtype=float)
        self._limits_on = bool(np.isfinite(self._qdd_max).any() or np.isfinite(self._qddd_max).any())
        #: How long the law's feedback terms plan to coast before braking, in [s] (limits.reaction_time).
        self._delay = limits.reaction_time(self._qdd_max, self._qddd_max, p.dt) if self._limits_on else 0.0
        # The joint position limits of every preset (limits.position_limit): lower, upper [rad], braking
        # deceleration [rad/s²], one contiguous (3·nv,) vector as the kernel reads it.
        self._joint_range = np.ascontiguousarray(np.concatenate([
            self.robot.lower_limit[:self.nv], self.robot.upper_limit[:self.nv],
            limits.braking(self._qdd_max, self.robot.acceleration_limit)]), dtype=float)
        self._stop_data = separation.StopData.for_robot(self._qdd_max, p.ssm_stop_latency)
        self._stop_decel = np.ascontiguousarray(self._stop_data.deceleration, dtype=float)  # the kernel's
        self._person_of: tuple[object, np.ndarray] = (None, _NO_PERSON)  # kinds (or counts) -> classes
        self._region = p.r_sup if p.radius_model == "ramp" else separation.ISO_RADIUS_MAX
        self._age = 0.0  # age of this step's obstacle data, in [s] (now − stamp)
        # The kernel's flags: mode, avoidance, relative ramp, scale saturation, law (layout.KERNEL_LAWS; the
        # hybrid priority law runs its far steps as the paper law), limits stage on, speed and separation
        # monitoring (layout.KERNEL_SSM), r = S_p (radius_model "iso15066").
        self._flags = ({Mode.I: 1, Mode.II: 2, Mode.III: 3}[self.mode], int(self.avoidance),
                       int(p.radius_speed == "relative"), int(p.saturation == "scale"),
                       KERNEL_LAWS.index(p.law) if p.law in KERNEL_LAWS else 0, int(self._limits_on),
                       layout.KERNEL_SSM.index(p.ssm), int(p.radius_model == "iso15066"))
        #: Whether any phase reads the obstacles' classes (persons: monitoring, r = S_p, the smooth law's
        #: hold distance; fixtures: the yielding task).
        self._reads_classes = bool(self._flags[6] or self._flags[7] or p.task_yield or p.law == "smooth")
        kernel, why = _kernel_for(self.robot, p)
        if backend == "kernel" and kernel is None:
            raise InputError("backend", f"the compiled kernel cannot run this controller: {why}",
                             "backend='numpy' or 'auto'")
        self.backend = "kernel" if (kernel is not None and backend != "numpy") else "numpy"
        # The priority law equals CLIK alone while no movable capsule has an obstacle within r_sup:
        # with backend "auto", the kernel (paper law, a_v = 0 there) runs those steps and numpy the rest.
        self._hybrid = False
        if (self.backend == "numpy" and backend == "auto" and p.law in ("priority", "smooth")
                and p.qdd_max is None and p.qddd_max is None and not self._sources  # floor, self: the paper law acts
                and p.radius_model == "ramp"):  # (the hand-over test below is on r_sup)
            kernel, _ = _kernel_for(self.robot, replace(p, law="paper", task_yield=False))  # (only smooth reads it)
            if kernel is not None:
                self.backend, self._hybrid = "kernel+numpy", True
        self._kernel_step = kernel.step if self.backend != "numpy" else None
        self._chain = (np.concatenate([_chain_array(self.robot), _environment_array(self.robot, self._sources)])
                       if self.backend != "numpy" else None)
        #: The kernel's copy of this controller's constants (_kernel.c plan): checked once, not every step.
        self._plan = (kernel.plan(self._chain, self._link_r, self._qdd_max, self._qddd_max, self._joint_range,
                                  self._stop_decel, *self._flags) if self.backend != "numpy" else None)
        self._last = np.zeros(OUT_SIZE)  # the previous result vector (its q̇ feeds the relative ramp)
        self._stopped = STOP_NONE
        self._stop_stamp: float | None = None  # newest finite stamp seen up to the fault
        self._stop_timed = False  # whether the fault was judged against a clock (now given)
        self._newest_stamp: float | None = None
        #: Repulsive term q̇_rep of the last step, in [rad/s] (numpy backend only; ``None`` with the
        #: kernel, where it equals q̇_unsaturated − J*(ẋ_e + K e)).
        self.last_repulsion: np.ndarray | None = None

    @property
    def last_qd(self) -> np.ndarray:
        """The previous command, in [rad/s] (used by the relative-speed radius ramp)."""
        return self._last[OUT_QD:OUT_QD + self.nv]

    @last_qd.setter
    def last_qd(self, value) -> None:
        last = np.zeros(OUT_SIZE)
        last[OUT_QD:OUT_QD + self.nv] = value
        self._last = last

    def reset(self) -> None:
        """Forget the previous command and any protective stop."""
        self._last = np.zeros(OUT_SIZE)
        self._stopped, self._stop_stamp, self._newest_stamp, self._stop_timed = STOP_NONE, None, None, False

    @property
    def stopped(self) -> bool:
        """Whether a latched protective stop is in force (:meth:`step`)."""
        return self._stopped != STOP_NONE

    def step(self, q: np.ndarray, target: Target, obstacles: Obstacles, now: float | None = None) -> StepResult:
        """One control cycle.

        Args:
            q: Joint configuration, in [rad] (``robot.nv`` values).
            target: Desired end-effector pose and twist.
            obstacles: Obstacles at this instant, optionally with the time they were measured
                (``obstacles.stamp``, in [s]).
            now: The controller's clock, in [s], to judge the age of ``obstacles.stamp``. Give
                both or neither; with neither (simulation), the data is taken as current.

        Returns:
            The saturated command and what the controller saw (:class:`StepResult`), with the
            step's wall time and whether it overran the period ``params.dt``.

        Raises:
            InputError: ``q``, the target or the obstacle arrays have the wrong shape or type.

        Sensor faults: obstacle data older than ``params.sensor_timeout``, stamped more than that
        in the future, without a stamp while ``now`` is given, containing NaN/inf or a negative
        radius, command a protective stop (q̇ = 0, status ``"protective-stop"`` with
        :attr:`StepResult.stop_reason`) from that step on, until a sample arrives that is valid,
        fresh and stamped later than every sample seen before the fault (a step without ``now``
        cannot end a stop of stamped data). A non-finite command (non-finite q or target) is also
        replaced by zero and reported as a stop, for that step only.
        """
        t0 = time.perf_counter()
        if not isinstance(obstacles, Obstacles) or not isinstance(target, Target):
            bad = "obstacles" if not isinstance(obstacles, Obstacles) else "target"
            raise InputError(bad, f"must be {'an Obstacles' if bad == 'obstacles' else 'a Target'}, got "
                             f"{type(obstacles if bad == 'obstacles' else target).__name__}",
                             "Obstacles.from_arrays(...)" if bad == "obstacles" else "Target(position, rotation, ...)")
        stamp = getattr(obstacles, "stamp", None)
        if now is None and stamp is None:  # simulation: the data is current (what _sensor_fault says then)
            fault, self._age = STOP_NONE, 0.0
        else:
            fault = self._sensor_fault(obstacles, now)
            age = 0.0 if now is None or stamp is None else float(now) - float(stamp)
            self._age = age if 0.0 < age < _INF else 0.0  # finite and positive, else 0
        if self._kernel_step is not None:
            if (type(q) is not _ndarray or q.ndim != 1) and np.ndim(q) != 1:  # the kernel checks the size only:
                raise InputError("q", f"has shape {np.shape(q)}",  # a (1, nv) q would pass there
                                 f"{self.nv} joint angles in rad (the robot's nv)")
            self._prm[_PRM_DATA_AGE] = self._age
            person = self._person_flags(obstacles)
            bx = obstacles.boxes
            boxes = _NO_BOXES if bx is None else (bx.centres, bx.rotations, bx.half_extents, bx.velocities,
                                                   bx.angular_velocities)
            b_c, b_R, b_h, b_v, b_w = boxes  # (passed one by one: a call without * unpacking is faster)
            cloud = obstacles.index
            blocks, order = _NO_INDEX if cloud is None else (cloud.blocks, cloud.order)  # (clouds.CloudIndex)
            pos, vel = obstacles.positions, obstacles.velocities
            ends, end_vel = obstacles.ends, obstacles.end_velocities  # (obstacles.b, .vb without the properties)
            try:
                out = self._kernel_step(self._plan, self._prm, q, target.position, target.rotation,
                                        target.linear_velocity, target.angular_velocity, pos,
                                        pos if ends is None else ends, vel, vel if end_vel is None else end_vel,
                                        obstacles.radii, b_c, b_R, b_h, b_v, b_w, blocks, order, person, self._last)
            except TypeError:  # not float64 / not contiguous / wrong size: convert, validate, retry
                args = _as_kernel_args((q, target.position, target.rotation, target.linear_velocity,
                                        target.angular_velocity, obstacles.positions, obstacles.velocities,
                                        obstacles.radii), self.nv)
                b, vb = (args[5], args[6]) if obstacles.ends is None else (
                    np.ascontiguousarray(obstacles.b, float), np.ascontiguousarray(obstacles.vb, float))
                boxes = tuple(np.ascontiguousarray(a, dtype=float) for a in boxes)
                out = self._kernel_step(self._plan, self._prm, *args[:6], b, args[6], vb, args[7], *boxes, *_NO_INDEX,
                                        person, self._last)
            self.last_repulsion = None
            if self._hybrid:
                self.last_repulsion = np.zeros(self.nv)
                if (self.avoidance and out[OUT_DISTANCE] < self.params.r_sup and not int(out[OUT_NONFINITE])
                        and fault == STOP_NONE):
                    self._step_numpy(q, target, obstacles, out)
        else:
            out = np.zeros(OUT_SIZE)  # (the stop field stays 0 unless a fault sets it, as the kernel's)
            q = _as_kernel_args((q, target.position, target.rotation, target.linear_velocity,
                                 target.angular_velocity, obstacles.positions, obstacles.velocities,
                                 obstacles.radii), self.nv)[0]
            flags = obstacle_flags(obstacles)  # judged by _latch; keep NaN out of the linear algebra
            self._step_numpy(q, target, Obstacles.empty() if flags else obstacles, out)
            out[OUT_NONFINITE] = float(int(out[OUT_NONFINITE]) | flags)
        flags = out.item(OUT_NONFINITE)
        if fault != STOP_NONE or flags != 0.0 or stamp is not None or self._stopped != STOP_NONE:
            fault = self._latch(fault, int(flags), stamp, now)  # (with none of these, _latch returns STOP_NONE)
        if fault != STOP_NONE:
            out[OUT_QDD:OUT_QDD + self.nv] = -self.last_qd / self.params.dt
            out[OUT_QD:OUT_QD + layout.NJ_MAX] = 0.0
            out[OUT_SATURATED] = out[OUT_LIMITED] = out[OUT_JOINT_LIMITED] = 0.0
            out[OUT_SPEED_SCALE] = 0.0  # the task's reference waits
            out[OUT_STOP] = fault  # (0 otherwise: both backends write it so)
        code = out.item(OUT_ENGAGED)
        if code == -1.0:
            self.last_engaged = None
        else:
            name = self._engaged_names.get(code)
            self.last_engaged = name if name is not None else self._engaged_name(code)
        self._last = out
        elapsed = time.perf_counter() - t0
        out[OUT_CYCLE_TIME] = elapsed
        out[OUT_OVERRUN] = elapsed > self.params.dt
        return StepResult(out, self.nv)

    def _engaged_name(self, code: float) -> str:
        """:func:`environment.describe` of a ``Contact.obstacle`` code (the result's float), remembered in
        ``_engaged_names`` (the step reports it every cycle)."""
        if len(self._engaged_names) >= _ENGAGED_NAMES_MAX:
            self._engaged_names.clear()
        name = self._engaged_names[code] = environment.describe(int(code), self._segment_names)
        return name

    def _person_flags(self, obstacles: Obstacles) -> np.ndarray:
        """The kernel's obstacle classes, one per obstacle (:meth:`Obstacles.classes`: 1.0 a kind
        ``human:*``, −1.0 a fixture, 0.0 else), empty when none is a person or a fixture or nothing reads
        them (monitoring, r = S_p and the yielding task off). Cached: for labelled obstacles by their
        ``kinds`` tuple (the same object, or an equal one), for unlabelled ones (spheres, boxes) by the
        counts of each."""
        if not self._reads_classes:
            return _NO_PERSON
        kinds = obstacles.kinds
        if kinds is None:  # spheres, then boxes: only the boxes can be fixtures
            boxes = obstacles.boxes
            if boxes is None or not self.params.task_yield:
                return _NO_PERSON
            key: object = (obstacles.positions.shape[0], len(boxes))
        else:
            key = kinds
        cached = self._person_of[0]
        if cached is not key and cached != key:
            codes = obstacles.classes()
            if not self.params.task_yield:
                codes = np.maximum(codes, 0.0)  # (fixtures are read only by the yielding task)
            self._person_of = (key, codes if codes.any() else _NO_PERSON)
        return self._person_of[1]

    def _fixtures(self, obstacles: Obstacles) -> np.ndarray | None:
        """Which obstacles are fixtures, for the yielding task (``None``: none, or it is off)."""
        if not self.params.task_yield:
            return None
        codes = self._person_flags(obstacles)
        return codes < 0.0 if codes.size else None

    def _latch(self, fault: int, flags: int, stamp: float | None, now: float | None) -> int:
        """Update the protective-stop latch with this step's fault; returns the stop code to apply."""
        if fault == STOP_NONE and flags & 1:
            fault = STOP_NONFINITE
        if fault == STOP_NONE and flags & 4:
            fault = STOP_NEGATIVE
        finite_stamp = stamp is not None and bool(np.isfinite(stamp))
        if fault != STOP_NONE:
            newest = self._newest_stamp
            if finite_stamp:
                newest = float(stamp) if newest is None else max(newest, float(stamp))
            self._stopped, self._stop_stamp, self._newest_stamp = fault, newest, newest
            self._stop_timed = self._stop_timed or now is not None
            return fault
        if finite_stamp:
            self._newest_stamp = float(stamp) if self._newest_stamp is None else max(self._newest_stamp, float(stamp))
        if self._stopped != STOP_NONE:
            if self._stop_timed:  # only fresh data stamped after every sample seen up to the fault
                cleared = now is not None and finite_stamp and (self._stop_stamp is None
                                                                or float(stamp) > self._stop_stamp)
            else:  # a non-finite sample of unstamped simulation data: the next valid sample ends it
                cleared = True
            if not cleared:
                return self._stopped
            self._stopped, self._stop_stamp, self._stop_timed = STOP_NONE, None, False
        if flags & 2:
            return STOP_COMMAND
        return STOP_NONE

    def _sensor_fault(self, obstacles: Obstacles, now: float | None) -> int:
        """Stop code for the timing of the obstacle data (0 when it is usable)."""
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

    # -- the numpy reference: the phases of _kernel.c, with the same names ----------------------

    def _step_numpy(self, q: np.ndarray, target: Target, obstacles: Obstacles, out: np.ndarray) -> None:
        """The plain implementation of the law with numpy and Pinocchio (the reference)."""
        p = self.params
        out[:] = 0.0
        flags = obstacle_flags(obstacles)
        if not (np.isfinite(q).all() and np.isfinite(target.position).all() and np.isfinite(target.rotation).all()
                and np.isfinite(target.linear_velocity).all() and np.isfinite(target.angular_velocity).all()):
            out[OUT_SEGMENT] = out[OUT_OBSTACLE] = -1  # nothing can be computed from a non-finite state
            out[OUT_DISTANCE] = out[OUT_CLEARANCE] = np.inf
            out[OUT_SIGMA_MIN] = np.nan
            out[OUT_EE_POS:OUT_EE_POS + 3] = np.nan
            out[OUT_EE_ROT:OUT_EE_ROT + 9] = np.nan
            out[OUT_ERROR:OUT_ERROR + 6] = np.nan
            out[OUT_NONFINITE] = 2 | flags
            out[OUT_ENGAGED] = -1
            return
        kin = self.robot.kinematics(q)                                   # kinematics
        task = task_term(kin, target, p.k_e, p.eps, p.lambda_max,        # task_term
                         self._qdd_max if self.law.bounded and self._limits_on else None, self._delay)
        scale, gap = 1.0, np.inf
        if p.ssm != "off" and len(obstacles):                            # separation (ISO/TS 15066)
            watch = self._monitor(kin, obstacles, task.qd)
            scale = watch.scale if p.ssm == "scale" else float(watch.scale >= 1.0)
            gap = watch.gap
            if scale < 1.0:
                task = TaskTerm(task.error, scale * task.rhs, scale * task.qd, task.sigma_min, task.damping,
                                scale * task.feedforward)
        pair = closest_pair(kin.points, self._seg_a, self._seg_b, self._movable, obstacles,
                            self._link_r_or_none)                        # closest_pair
        closest = None if pair is None else self._contact(kin, obstacles, pair.segment, pair.obstacle,
                                                          pair.distance, pair.x)
        extra = self._extra_contacts(kin) if self._sources else []          # floor, self (environment)
        law_closest = min([closest, *extra] if closest is not None else extra, key=lambda c: c.distance,
                          default=None)
        bounds = (-p.qd_max * _ONES[:self.nv], p.qd_max * _ONES[:self.nv]) if self.law.bounded else None
        reach = self._reach(bounds)
        law_input = laws.LawInput(self.mode.value, kin.ee_jacobian, task.rhs, task.qd, law_closest,
                                  lambda below: self._contacts(kin, obstacles, below, extra),
                                  lambda below: self._pairs(kin, obstacles, below, extra), task.damping, p.v_rep,
                                  p.r_min, self._region, p.eps, p.lambda_max, bounds, self._qdd_max, p.k_e, p.v_inf,
                                  p.v_sup, self._delay, reach, self._warm(), task.feedforward, p.task_yield,
                                  self._fixtures(obstacles))
        result = self.law.command(law_input)                            # law
        self.last_repulsion = result.repulsion
        qd = result.qd
        qd_raw = qd.copy()
        if not np.isfinite(qd).all():  # never send a non-finite command
            qd = np.zeros_like(qd)
            flags |= 2
        if self.law.bounded:  # the law kept q̇ within the speed and acceleration limits
            saturated = result.bounded
        else:
            qd, saturated = saturate(qd, p.qd_max, p.saturation)        # saturate
        qd, qdd, limited = self._limit(qd)                               # limits
        qd, qdd, joint_limited = self._position_limit(q, qd, qdd)        # position_limit
        self._pack(out, kin, task, pair, closest, result.activation, qd_raw, qd, saturated, flags)
        out[OUT_QDD:OUT_QDD + self.nv] = qdd
        out[OUT_LIMITED] = limited
        out[OUT_JOINT_LIMITED] = float(joint_limited @ _BITS[:self.nv]) if joint_limited.any() else 0.0
        out[OUT_SPEED_SCALE], out[OUT_SSM_GAP] = scale, gap
        out[OUT_ENGAGED] = -1 if result.activation <= 0.0 or law_closest is None else law_closest.obstacle
        if result.held is not None:
            out[OUT_HELD] = laws.held_mask(result.held)

    def _reaction_time(self) -> float:
        """T_r of eq. (1): one control period, the obstacle data's age and the stated sensor latency, in [s]."""
        return self.params.dt + self._age + self.params.ssm_latency

    def _monitor(self, kin: Kinematics, obstacles: Obstacles, qd: np.ndarray) -> separation.Monitor:
        """Speed and separation monitoring of the candidate ``qd`` [rad/s]: for every segment (the base
        included), the watched obstacle within SSM_RANGE with the least margin d − v_h (T_r + τ + T_dec),
        then :func:`separation.monitor` on those pairs."""
        p = self.params
        a, b = kin.points[self._seg_a], kin.points[self._seg_b]
        d, x = obstacles.distances(a, b)
        d = d - self._link_r[:, None]
        person = np.array([obstacles.kind(k).startswith("human:") for k in range(len(obstacles))], dtype=bool)
        speeds = obstacles.speed_bounds()
        watched = person | (speeds > separation.STILL_SPEED)  # a still object is the law's to avoid
        if not watched.any():
            return separation.NO_MONITOR
        reaction, stop = self._reaction_time(), self._stop_data
        horizon = reaction + stop.latency + float(np.max(np.abs(qd) / stop.deceleration, initial=0.0))
        bound = np.where(person, np.maximum(speeds, separation.REACHING_SPEED_M_S), speeds)
        # the least margin among the watched obstacles within range: an obstacle beyond SSM_RANGE never
        # hides a nearer one on the same segment
        in_range = watched[None, :] & (d < separation.SSM_RANGE)
        worst = np.argmin(np.where(in_range, d - bound[None, :] * horizon, np.inf), axis=1)
        pairs, dist, approach, rows, people = [], [], [], [], []
        for s_, m in enumerate(worst):
            if not watched[m] or d[s_, m] >= separation.SSM_RANGE:
                continue
            point = a[s_] + x[s_, m] * (b[s_] - a[s_])
            _, normal, velocity = obstacles.witness(int(m), a[s_], b[s_], float(x[s_, m]))
            J0p = point_jacobian(kin, int(self._seg_joint[s_]), point)
            pairs.append((s_, int(m)))
            dist.append(d[s_, m])
            approach.append(float(normal @ velocity))
            rows.append(-normal @ J0p)  # n̂ from the robot point towards the obstacle
            people.append(person[m])
        if not pairs:
            return separation.NO_MONITOR
        return separation.monitor(np.array(dist), np.array(approach), np.array(people, dtype=bool),
                                  np.array(rows), pairs, qd, stop, reaction, p.ssm_margin)

    def _warm(self) -> tuple[np.ndarray, np.ndarray]:
        """The previous step's solve, where the smooth law's starts (laws.warm_start): its command
        ``qd_raw`` [rad/s] and the bound each joint ended at (the ``held`` slot, laws.mask_sides)."""
        return self._last[OUT_QD_RAW:OUT_QD_RAW + self.nv], laws.mask_sides(self._last[OUT_HELD], self.nv)

    def _reach(self, bounds: tuple[np.ndarray, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray] | None:
        """The joint velocities [rad/s] reachable from the previous command within the reaction time τ
        [s] under the acceleration limits, q̇_prev ± q̈_max·τ, within the speed ``bounds`` (``None``
        without limits). τ (limits.reaction_time: a period plus the jerk-limited reversal of the
        acceleration) is the horizon the braking of every feedback term already plans with; one period
        would be too short a horizon: the jerk-limited tracking, which lands on its target without
        overshoot, then never builds up more than ~0.27 q̈_max on the UR5 towards a target that near."""
        if bounds is None or not self._limits_on:
            return None
        step = self._qdd_max * self._delay
        v = self.last_qd
        return np.clip(v - step, *bounds), np.clip(v + step, *bounds)

    def _limit(self, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """The last stage: the jerk-limited tracking of the law's command (:func:`limits.track`) from
        the previous command; without limits the command itself, its acceleration by finite
        difference."""
        p = self.params
        v, a = self.last_qd, self._last[OUT_QDD:OUT_QDD + self.nv]
        if not self._limits_on:
            return target, (target - v) / p.dt, False
        # A joint the position limits held in the previous step restarts from zero acceleration: the
        # bound braked it, and the jerk-limited continuation of that braking would overshoot the rest it
        # brought the joint to (a limit cycle at the limit).
        if self._last[OUT_JOINT_LIMITED]:
            a = np.where(joint_bits(self._last[OUT_JOINT_LIMITED], self.nv), 0.0, a)
        qd, qdd = limits.track(v, a, target, self._qdd_max, self._qddd_max, p.dt)
        return qd, qdd, limits.limited(qd, target)

    def _position_limit(self, q: np.ndarray, qd: np.ndarray,
                        qdd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The command within the joint position limits (:func:`limits.position_limit`), its acceleration
        (a joint it changed gets (q̇ − q̇_previous)/dt of the command sent) and which joints it changed."""
        n, dt = self.nv, self.params.dt
        r = self._joint_range
        sent, changed = limits.position_limit(qd, q, r[:n], r[n:2 * n], r[2 * n:], dt)
        if not changed.any():
            return qd, qdd, changed
        return sent, np.where(changed, (sent - self.last_qd) / dt, qdd), changed

    def _contact(self, kin: Kinematics, obstacles: Obstacles, s: int, m: int, distance: float,
                 x: float) -> laws.Contact:
        """The :class:`laws.Contact` of segment ``s`` and obstacle ``m``: P_r, P_o, J_0p, shaping, d̂_o."""
        p = self.params
        a, b = kin.points[self._seg_a[s]], kin.points[self._seg_b[s]]
        point = a + x * (b - a)
        witness, normal, speed_vec = obstacles.witness(m, a, b, x)  # speed of the obstacle's closest point
        J0p = point_jacobian(kin, int(self._seg_joint[s]), point)
        if p.radius_speed == "relative":  # relative to P_r under the previous command
            speed_vec = speed_vec - J0p @ self.last_qd
        person = self._is_person(obstacles, m)
        if p.radius_model == "iso15066":                                            # shaping: r = S_p
            r = self._iso_radius(person, distance, normal, speed_vec, J0p)
        else:
            r = safety_radius(float(np.linalg.norm(speed_vec)), p)                  # shaping, Fig. 4a
        a_v = activation(distance, r, p.r_min) if self.avoidance else 0.0
        direction, esc, w = repulsion_direction(normal, b - a, J0p, speed_vec)
        hold = p.r_min if person else None                          # a person: r_min (laws.hold_distance)
        return laws.Contact(s, m, distance, point, witness, J0p, direction, esc, w, r, a_v, speed_vec, hold=hold)

    def _is_person(self, obstacles: Obstacles, m: int) -> bool:
        """Whether obstacle ``m`` is a person's limb (kind ``human:*``) as the step's phases see it (the
        kernel's class flags: only read when a phase uses them, :meth:`_person_flags`)."""
        flags = self._person_flags(obstacles)
        return bool(flags.size and flags[m] > 0.0)

    def _iso_radius(self, person: bool, distance: float, normal: np.ndarray, velocity: np.ndarray,
                    J0p: np.ndarray) -> float:
        """r = S_p of the pair for the arm's current motion (the previous command), eq. (1), within
        [r_inf, ISO_RADIUS_MAX], in [m]. ``normal`` points from the obstacle towards P_r."""
        p = self.params
        v_h = separation.human_speeds(np.array([normal @ velocity]), np.array([distance]), np.array([person]))
        s_p = separation.protective_separation(1.0, v_h, (-normal @ J0p)[None, :], self.last_qd, self._stop_data,
                                               self._reaction_time(), p.ssm_margin)
        return float(min(max(s_p[0], p.r_inf), separation.ISO_RADIUS_MAX))

    def _floor_radius(self, normal: np.ndarray, J0p: np.ndarray) -> float:
        """r_min + S_p(1) of a floor pair (eq. 1 with v_h = 0: the table does not move), within
        [r_inf, ISO_RADIUS_MAX], in [m]: the arm's own reaction and stopping distance towards the table under
        the previous command, beyond the hold r_min. With ``radius_model = "iso15066"`` a floor pair's
        region is at least this, so that its row engages where braking must begin; the ramp of Fig. 4a
        on P_r's speed stops at r_sup (15 cm), short of a link coming down at 1-2 m/s."""
        p = self.params
        s_p = separation.protective_separation(1.0, np.zeros(1), (-normal @ J0p)[None, :], self.last_qd,
                                               self._stop_data, self._reaction_time(), p.ssm_margin)
        return float(min(max(p.r_min + s_p[0], p.r_inf), separation.ISO_RADIUS_MAX))

    def _iso_radius_bounds(self, kin: Kinematics, obstacles: Obstacles) -> np.ndarray:
        """(S, M) upper bounds of each pair's r = S_p (:meth:`_iso_radius`), in [m], from bounds of its
        terms: a rigid segment's points move no faster than its faster end (the velocity is affine
        along it), so w ≤ max(‖v_a‖, ‖v_b‖) and B ≤ Σ_j max(‖J_j(a)‖, ‖J_j(b)‖)|q̇_j|; v_h ≤ the
        obstacle's speed bound (at least 2.0 m/s for a person)."""
        p, stop, qd = self.params, self._stop_data, self.last_qd
        reaction = self._reaction_time()
        D = float(np.max(np.abs(qd) / stop.deceleration, initial=0.0))
        n_seg = len(self._seg_a)
        speed, B = np.zeros(n_seg), np.zeros(n_seg)
        for s_ in range(n_seg):
            j = int(self._seg_joint[s_])
            cols = [np.linalg.norm(point_jacobian(kin, j, kin.points[e]), axis=0)
                    for e in (self._seg_a[s_], self._seg_b[s_])]
            ends = [np.linalg.norm(point_jacobian(kin, j, kin.points[e]) @ qd)
                    for e in (self._seg_a[s_], self._seg_b[s_])]
            speed[s_] = max(ends)
            B[s_] = float(np.maximum(cols[0], cols[1]) @ np.abs(qd))
        person = np.array([obstacles.kind(k).startswith("human:") for k in range(len(obstacles))], dtype=bool)
        v_h = np.where(person, np.maximum(obstacles.speed_bounds(), separation.REACHING_SPEED_M_S),
                       obstacles.speed_bounds())
        tau = stop.latency
        s_p = (v_h[None, :] * (reaction + tau + D) + (speed * reaction + B * tau + B * D / 2.0)[:, None]
               + p.ssm_margin)
        return np.maximum(np.minimum(s_p, separation.ISO_RADIUS_MAX), p.r_inf)

    def _contacts(self, kin: Kinematics, obstacles: Obstacles, below: float,
                  extra: list[laws.Contact] = ()) -> list[laws.Contact]:
        """The closest contact of every movable segment with d_o < ``below`` [m], closest first (the
        ``extra`` contacts of the environment's sources compete with the obstacles)."""
        found = []
        if len(obstacles):
            d, x = obstacles.distances(kin.points[self._seg_a], kin.points[self._seg_b])
            d = d - self._link_r[:, None]
            nearest = d.min(axis=1)
            for s in np.argsort(nearest, kind="stable"):
                if nearest[s] >= below:
                    break
                if self._movable[s]:
                    m = int(np.argmin(d[s]))
                    found.append(self._contact(kin, obstacles, int(s), m, float(d[s, m]), float(x[s, m])))
        if not extra:
            return found
        best: dict[int, laws.Contact] = {c.segment: c for c in found}
        for c in extra:
            if c.distance < below and (c.segment not in best or c.distance < best[c.segment].distance):
                best[c.segment] = c
        return sorted(best.values(), key=lambda c: c.distance)

    def _pairs(self, kin: Kinematics, obstacles: Obstacles, below: float,
               extra: list[laws.Contact] = ()) -> list[laws.Contact]:
        """Every (movable segment, obstacle) contact with d_o < ``below`` [m], segment-major order, then
        the ``extra`` contacts of the environment's sources nearer than ``below``."""
        found = []
        if len(obstacles):
            d, x = obstacles.distances(kin.points[self._seg_a], kin.points[self._seg_b])
            d = d - self._link_r[:, None]
            lim = below
            if self.params.radius_model == "iso15066":  # only pairs that S_p's upper bound can engage
                lim = np.minimum(below, self._iso_radius_bounds(kin, obstacles))
            for s, m in zip(*np.nonzero((d < lim) & self._movable[:, None])):
                found.append(self._contact(kin, obstacles, int(s), int(m), float(d[s, m]), float(x[s, m])))
        return found + [c for c in extra if c.distance < below]

    def _extra_contacts(self, kin: Kinematics) -> list[laws.Contact]:
        """The contacts of the environment's sources (floor, self) within the region r_sup
        (:mod:`cobot_avoidance.environment`): J_0p is the relative Jacobian J_r(P_r) − J_o(P_o) of the
        two points under the same q̇ (J_o zero for the floor), so the row n̂ᵀ J_0p q̇ is ḋ_o and the
        witness velocity is zero; r from P_o's speed under the previous command (Fig. 4a; relative to
        P_r's with ``radius_speed = "relative"``) — the floor's from P_r's own speed always (the floor is
        still: the ramp of its speed gave r_inf however fast a link came down, and a link fleeing a
        fast throw at the speed limit crossed that region in ~20 ms and went into the table) —, a_v
        (eq. 13), d̂_o; the damper of the smooth law keeps r_min from them. A pair whose normal row
        n̂ᵀJ_0p is zero (no command can change d_o, e.g. a point on the shoulder axis above the floor) is
        left out. They get no escape row (that of a
        blocked direction, :func:`~cobot_avoidance.geometry.repulsion_direction`): sliding along a plane
        never changes its distance, and a self pair whose relative normal row is blocked is one the arm
        cannot close either (both links move together); its escape, one-sided along a tangent whose sign
        no relative motion sets, held the UR5e's tool beside sphere 1 in linear-path (132 mm short)."""
        p = self.params
        out = []
        for src in self._sources:
            for c in src.candidates(kin.points, self._seg_a, self._seg_b, self._link_r, self._region):
                s = c.segment
                J_o = point_jacobian(kin, c.carrier, c.witness)  # P_o's; zero for the world (the floor)
                J_rel = point_jacobian(kin, int(self._seg_joint[s]), c.point) - J_o  # n̂ᵀ J_rel q̇ = ḋ_o
                if float(np.abs(c.normal @ J_rel).max(initial=0.0)) < environment.IMMOBILE:
                    continue
                relative = p.radius_speed == "relative" or c.code == environment.FLOOR  # the floor: P_r's own
                speed_vec = -J_rel @ self.last_qd if relative else J_o @ self.last_qd
                r = safety_radius(float(np.linalg.norm(speed_vec)), p)
                if c.code == environment.FLOOR and p.radius_model == "iso15066":  # and its stopping distance
                    r = max(r, self._floor_radius(c.normal, J_rel))
                a_v = activation(c.distance, r, p.r_min) if self.avoidance else 0.0
                axis = kin.points[self._seg_b[s]] - kin.points[self._seg_a[s]]
                direction = repulsion_direction(c.normal, axis, J_rel, speed_vec)[0]  # no escape (docstring)
                out.append(laws.Contact(s, c.code, c.distance, c.point, c.witness, J_rel, direction, _ZERO3, 0.0, r,
                                        a_v, _ZERO3, hold=p.r_min if c.hold is None else c.hold, recover=c.recover))
        return out

    def _pack(self, out, kin, task, pair, closest, a_v, qd_raw, qd, saturated, flags) -> None:
        """Write the result vector (layout.FIELDS)."""
        n = self.nv
        out[OUT_QD:OUT_QD + n] = qd
        out[OUT_QD_RAW:OUT_QD_RAW + n] = qd_raw
        out[OUT_SATURATED] = saturated
        out[OUT_SEGMENT] = out[OUT_OBSTACLE] = -1
        out[OUT_DISTANCE] = out[OUT_CLEARANCE] = np.inf
        if pair is not None:
            out[OUT_SEGMENT], out[OUT_OBSTACLE] = pair.segment, pair.obstacle
            out[OUT_DISTANCE], out[OUT_X], out[OUT_CLEARANCE] = pair.distance, pair.x, pair.clearance
            out[OUT_POINT:OUT_POINT + 3] = pair.point
            out[OUT_WITNESS:OUT_WITNESS + 3] = closest.witness
            out[OUT_DIRECTION:OUT_DIRECTION + 3] = closest.direction
            out[OUT_RADIUS] = closest.radius
        out[OUT_ACTIVATION] = a_v
        out[OUT_ERROR:OUT_ERROR + 6] = task.error
        out[OUT_SIGMA_MIN] = task.sigma_min
        out[OUT_DAMPED] = task.damping > 0.0
        out[OUT_EE_POS:OUT_EE_POS + 3] = kin.ee_position
        out[OUT_EE_ROT:OUT_EE_ROT + 9] = kin.ee_rotation.ravel()
        out[OUT_NONFINITE] = flags


def _as_kernel_args(args, nv: int):
    """Convert step inputs to C-contiguous float64 and check their shapes (the kernel's slow path)."""
    names = ("q", "target.position", "target.rotation", "target.linear_velocity", "target.angular_velocity",
             "obstacles.positions", "obstacles.velocities", "obstacles.radii")
    shapes = ((nv,), (3,), (3, 3), (3,), (3,), None, None, None)
    allowed = (f"{nv} joint angles in rad (the robot's nv)", "3 numbers in m", "a 3x3 rotation matrix",
               "3 numbers in m/s", "3 numbers in rad/s", None, None, None)
    converted = []
    for name, shape, value, what in zip(names, shapes, args, allowed):
        try:
            arr = np.ascontiguousarray(value, dtype=float)
        except (TypeError, ValueError):
            raise InputError(name, "must be an array of numbers", what or "float64 array-like") from None
        if shape is not None and arr.shape != shape:
            raise InputError(name, f"has shape {arr.shape}", what)
        converted.append(arr)
    pos, vel, rad = converted[5:8]
    m = rad.reshape(-1).shape[0]
    if rad.ndim != 1 or pos.shape != (m, 3) or vel.shape != (m, 3):
        raise InputError("obstacles", f"positions {pos.shape}, velocities {vel.shape}, radii {rad.shape} disagree",
                         "positions and velocities (M, 3), radii (M,)")
    return converted


_ndarray = np.ndarray
_INF = float("inf")
_ENGAGED_NAMES_MAX = 4096  # _engaged_name's memory: cleared when full (a cloud's capsules are many)
_ONES = np.ones(layout.NJ_MAX)
_ONES.setflags(write=False)
_NO_BOXES = (np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))
_NO_INDEX = (np.zeros((0, 6)), np.zeros(0))  # no clouds.CloudIndex
_NO_PERSON = np.zeros(0)  # no obstacle is a person
#: Where the controller writes the obstacle data's age into the kernel's parameter vector.
_PRM_DATA_AGE = len(layout.PARAMS) + layout.STEP_PARAMS.index("data_age")
for _a in (*_NO_BOXES, *_NO_INDEX, _NO_PERSON):
    _a.setflags(write=False)

#: Laws the compiled step implements (declared in layout.py; the kernel's law code is the index).
KERNEL_LAWS = layout.KERNEL_LAWS


def _load_kernel():
    """The compiled module, checked against the declared result layout; ``None`` if not built."""
    try:
        from . import _kernel  # type: ignore[attr-defined]
    except ImportError:
        return None
    layout.check_kernel_layout(_kernel)  # a stale build fails loudly
    return _kernel


_KERNEL = _load_kernel()


def _kernel_for(robot: Robot, params: Params):
    """The compiled kernel module if it can run this robot and these parameters, else (None, why)."""
    if _KERNEL is None:
        return None, "the extension is not built (no C compiler at install time)"
    if params.law not in KERNEL_LAWS:
        return None, f"law {params.law!r} is only in the numpy backend"
    if params.radius_model == "iso15066" and params.radius_speed == "relative":
        return None, "r = S_p (radius_model iso15066) with radius_speed 'relative' is only in the numpy backend"
    try:
        _chain_array(robot)
    except ValueError as exc:
        return None, str(exc)
    return _KERNEL, ""


def _environment_array(robot: Robot, sources: tuple) -> np.ndarray:
    """The chain's environment tail (layout in _kernel.c): per segment (the floor can approach it, fitted
    capsule radius [m]), then the number of self pairs and the (distal, proximal) pairs, then the number
    of self-only capsule pairs and, per pair, its 9 numbers (distal segment, t0, t1, radius [m], proximal
    segment, t0, t1, radius [m], hold [m]; :class:`environment.CapsulePair`), from the controller's pair
    sources (:func:`environment.sources`); zeros for a source that is off."""
    n_seg = len(robot.segments)
    per_segment = np.zeros((n_seg, 2))
    pairs: tuple = ()
    caps: list[list[float]] = []
    for src in sources:
        if isinstance(src, environment.Floor):
            per_segment[src.segments, 0] = 1.0
        elif isinstance(src, environment.SelfPairs):
            per_segment[:, 1] = src.fitted
            pairs = src.pairs
            caps = [[c.segment[0], c.t0[0], c.t1[0], c.radius[0], c.segment[1], c.t0[1], c.t1[1], c.radius[1], c.hold]
                    for c in src.capsules]
    if len(pairs) > layout.SELF_PAIRS_MAX:
        raise ValueError(f"the kernel handles at most {layout.SELF_PAIRS_MAX} self pairs")
    if len(caps) > layout.SELF_CAPSULES_MAX:
        raise ValueError(f"the kernel handles at most {layout.SELF_CAPSULES_MAX} self-only capsule pairs")
    return np.concatenate([per_segment.ravel(), [float(len(pairs))], np.asarray(pairs, dtype=float).reshape(-1),
                           [float(len(caps))], np.asarray(caps, dtype=float).reshape(-1)])


def _chain_array(robot: Robot) -> np.ndarray:
    """The kinematic constants the kernel needs, read from the Pinocchio model (layout in _kernel.c)."""
    cached = getattr(robot, "_kernel_chain", None)
    if cached is not None:
        return cached
    model = robot.model
    nj = model.njoints - 1
    if not 1 <= nj <= layout.NJ_MAX or list(model.parents)[1:] != list(range(nj)) or model.nq != nj:
        raise ValueError(f"the kernel handles serial chains of 1 to {layout.NJ_MAX} one-axis revolute joints")
    n_points, n_segments = len(robot.point_specs), len(robot.segments)
    chain = np.zeros(3 + 15 * nj + 12 + 4 * n_points + 3 * n_segments)
    chain[:3] = nj, n_points, n_segments
    axes = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}
    k = 3
    for j in range(1, nj + 1):
        joint = model.joints[j]
        name = joint.shortname()
        if name in axes:
            axis = np.array(axes[name])
        elif name == "JointModelRevoluteUnaligned":
            axis = np.asarray(joint.extract().axis, dtype=float)
        else:
            raise ValueError(f"joint {j} is a {name}, the kernel handles revolute joints")
        M = model.jointPlacements[j]
        chain[k:k + 9] = np.asarray(M.rotation).ravel()
        chain[k + 9:k + 12] = M.translation
        chain[k + 12:k + 15] = axis
        k += 15
    ee = model.frames[robot.ee_frame_id].placement
    chain[k:k + 9] = np.asarray(ee.rotation).ravel()
    chain[k + 9:k + 12] = ee.translation
    k += 12
    for j, off in robot.point_specs:
        chain[k] = j
        chain[k + 1:k + 4] = off
        k += 4
    for seg in robot.segments:
        chain[k:k + 3] = (seg.proximal, seg.distal, seg.joint)
        k += 3
    robot._kernel_chain = chain
    return chain
