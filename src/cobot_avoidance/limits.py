"""The last stage of the command: joint acceleration and jerk limits.

The law's command (after the joint-speed saturation) is the *target* joint velocity; the command
sent is the previous one moved towards it, joint by joint, as fast as the acceleration limit
``qdd_max`` and the jerk limit ``qddd_max`` allow without overshooting it: the time-optimal
jerk-limited velocity profile that an online trajectory generator such as Ruckig computes on its
velocity interface (Berscheid & Kröger, RSS 2021), one control step at a time:

* with the current acceleration a, ramping it to zero at the jerk limit j changes the velocity by
  a|a|/(2j); the acceleration to apply now is the one whose step plus that ramp lands exactly on
  the target, a* = sgn(e) j (√(dt² + 2|e|/j) − dt), e the remaining velocity error;
* it is clipped to what the jerk limit allows from the previous acceleration (a ± j dt) and to
  ± qdd_max; without a jerk limit a* = e/dt, clipped to ± qdd_max.

Per joint, so each joint reaches its target as early as it can; the command is continuous (its
acceleration bounded) and its acceleration continuous (its jerk bounded). Units: q̇ in [rad/s],
q̈ in [rad/s²], jerk in [rad/s³], dt in [s]. The compiled step implements the same function.

Last of all, for every preset, the joint position limits [lo, hi] (the URDF's, ``Robot.lower_limit`` and
``upper_limit``) bound each joint's velocity (:func:`position_limit`): the command never takes q past
a limit, q + q̇·dt ∈ [lo, hi], and near one it follows the discrete braking curve, the largest speed from
which the joint still stops exactly at the limit decelerating by at most a·dt per step
(:func:`braking_speed`, ≤ √(2·a·(hi − q))). a is the joint's acceleration limit (``Params.qdd_max``),
else the robot's table (``Robot.acceleration_limit``), else :data:`DEFAULT_BRAKING`. Away from the limits
(farther than the braking distance of the command's speed) the bound is inactive and the command is
unchanged. The bound has priority over the jerk limit: where it engages the acceleration can jump (from
the tracked one to −a), never beyond a; a joint it held restarts the next step's tracking from zero
acceleration (continuing the bound's braking at the jerk limit would overshoot the rest it reached and
bounce at the limit). A joint already outside its range may only move back inside (the
bound on the outward side is 0), so a measured q that drifted past a limit still gets a command.
"""

from __future__ import annotations

import numpy as np

# BRAKING_SHARE: the share of a direction's acceleration capacity that one feedback term may plan to use
# for braking (the capacity is shared between the task and the repulsion rows). Declared in layout.py,
# once for both backends.
from .layout import BRAKING_SHARE, LIMITED_TOL


def track(v: np.ndarray, a: np.ndarray, target: np.ndarray, qdd_max: np.ndarray, qddd_max: np.ndarray,
          dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One step of jerk-limited velocity tracking, per joint.

    Args:
        v: Previous command, in [rad/s].
        a: Previous commanded acceleration, in [rad/s²].
        target: The velocity to reach, in [rad/s].
        qdd_max: Acceleration limits, in [rad/s²] (``inf``: none).
        qddd_max: Jerk limits, in [rad/s³] (``inf``: none).
        dt: Control period, in [s].

    Returns:
        (v_next, a_next): the command and its acceleration.
    """
    e = target - v
    with np.errstate(invalid="ignore", over="ignore"):
        finite = np.isfinite(qddd_max)
        j = np.where(finite, qddd_max, 1.0)
        landing = np.sign(e) * j * (np.sqrt(dt * dt + 2.0 * np.abs(e) / j) - dt)
    a_star = np.where(finite, landing, e / dt)
    a_lo = np.maximum(a - qddd_max * dt, -qdd_max)
    a_hi = np.minimum(a + qddd_max * dt, qdd_max)
    a_next = np.minimum(np.maximum(a_star, a_lo), a_hi)
    return v + a_next * dt, a_next


def limited(sent: np.ndarray, target: np.ndarray) -> bool:
    """Whether the tracking changed the command: some joint differs from the target by more than
    LIMITED_TOL [rad/s]."""
    return bool(np.any(np.abs(sent - target) > LIMITED_TOL))


#: Braking deceleration of the position limits for a joint whose acceleration limit neither the params
#: nor the robot's spec give, in [rad/s²]: below every table the package ships (the Panda's lowest is
#: 7.5 rad/s², the UR5's 22), so any of those arms can brake as the bound plans; braking more gently than
#: the hardware could only makes the bound engage earlier (π rad/s stops within π²/(2·5) ≈ 1 rad).
DEFAULT_BRAKING = 5.0


def braking_speed(distance: np.ndarray, accel: np.ndarray, dt: float) -> np.ndarray:
    """Largest speed towards a limit ``distance`` [rad] away that still stops at it, per joint.

    Commanding v for this step and then slowing by a·dt per step covers D(v) = dt Σ_{i≥0} max(v − i·a·dt, 0)
    (a = ``accel`` [rad/s²], dt [s]); the speed returned is the v with D(v) = distance: with
    s = distance/(a·dt²), m the largest integer with m(m+1)/2 ≤ s and θ = (s − m(m+1)/2)/(m+1) ∈ [0, 1),
    v = (m + θ)·a·dt. D is continuous and increasing, so is v; v·dt ≤ distance and v ≤ √(2·a·distance).
    Following it step by step loses exactly a·dt per step and lands on the limit. ``accel`` inf: only
    v·dt ≤ distance; distance ≤ 0 gives 0; an infinite distance (no limit) gives inf.
    """
    d = np.maximum(distance, 0.0)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        per_step = accel * dt
        s = d / (per_step * dt)
        m = np.floor((np.sqrt(1.0 + 8.0 * s) - 1.0) / 2.0)
        m = np.where((m + 1.0) * (m + 2.0) / 2.0 <= s, m + 1.0, m)  # the float floor, made exact
        m = np.where(m * (m + 1.0) / 2.0 > s, m - 1.0, m)
        v = (m + (s - m * (m + 1.0) / 2.0) / (m + 1.0)) * per_step
    v = np.where(np.isfinite(accel), v, d / dt)
    return np.where(np.isinf(d), np.inf, v)


def position_limit(qd: np.ndarray, q: np.ndarray, lower: np.ndarray, upper: np.ndarray, accel: np.ndarray,
                   dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The command within the joint position limits: q̇_j clipped to [−braking_speed(q − lo),
    braking_speed(hi − q)] (module docstring), and which joints the bound changed.

    Args:
        qd: The command, in [rad/s].
        q: Joint positions, in [rad].
        lower, upper: Position limits, in [rad] (±inf: none).
        accel: Braking deceleration per joint, in [rad/s²] (:func:`braking`).
        dt: Control period, in [s].
    """
    hi = braking_speed(upper - q, accel, dt)
    lo = -braking_speed(q - lower, accel, dt)
    changed = (qd > hi) | (qd < lo)
    return np.where(qd > hi, hi, np.where(qd < lo, lo, qd)), changed


def braking(qdd_max: np.ndarray, robot_limit: np.ndarray | None) -> np.ndarray:
    """The position limits' braking deceleration per joint, in [rad/s²]: the params' acceleration limit
    where finite, else the robot's table (``Robot.acceleration_limit``), else DEFAULT_BRAKING."""
    fallback = np.full(len(qdd_max), DEFAULT_BRAKING) if robot_limit is None else np.asarray(robot_limit, float)
    return np.where(np.isfinite(qdd_max), qdd_max, fallback)


def resolve(value, robot_limit: np.ndarray | None, n: int, name: str) -> np.ndarray:
    """A ``Params`` limit field as an (n,) array: ``None`` -> no limit (inf), ``"robot"`` -> the
    robot's own, a number -> every joint, a sequence -> per joint."""
    from .errors import InputError

    if value is None:
        return np.full(n, np.inf)
    if isinstance(value, str):  # "robot" (Params validates the word)
        if robot_limit is None:
            raise InputError(name, "is 'robot' but this robot's spec gives no such limit",
                             f"numbers in the field's unit, or a robot spec with {name}")
        return np.array(robot_limit, dtype=float)
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise InputError(name, f"has {arr.shape[0]} values for {n} joints", "one per joint, or a single number")
    return arr




def capacity(row: np.ndarray, qdd_max: np.ndarray) -> float:
    """Largest acceleration along a task row r (r q̈) the joints can produce within |q̈_j| <= qdd_max_j:
    Σ_j qdd_max_j |r_j| (q̈_j = qdd_max_j sgn r_j), in the row's unit per second."""
    return float(np.sum(qdd_max * np.abs(row)))


def reaction_time(qdd_max: np.ndarray, qddd_max: np.ndarray, dt: float) -> float:
    """How long a feedback term must plan to coast before its braking acts, in [s]: one control period
    (the command acts from the next step) plus the time the jerk-limited tracking (:func:`track`) needs
    to turn a joint's acceleration from +qdd_max to −qdd_max, 2·qdd_max/qddd_max, for the slowest
    joint (0 without a jerk limit; 0 in all without acceleration limits, where braking is immediate).

    Counting that time as coasting (no braking at all) over-estimates the stopping distance of the
    jerk ramp, which does brake during its second half: the bound is conservative. The UR5's table
    (34–40 rad/s², 1 100–2 000 rad/s³) gives 2·0.02 s + dt = 0.041 s at dt = 1 ms."""
    finite = np.isfinite(qdd_max) & np.isfinite(qddd_max) & (qddd_max > 0)
    if not np.isfinite(qdd_max).any():
        return 0.0
    ramp = float(np.max(2.0 * qdd_max[finite] / qddd_max[finite])) if finite.any() else 0.0
    return float(dt) + ramp


def shaped_gain(error: float, gain: float, accel: float, delay: float = 0.0) -> float:
    """The feedback speed for an error of size ``error`` >= 0 [m or rad]: ``gain·error`` near zero, and
    no more than the speed v from which ``accel`` can still brake to rest exactly at the target after
    coasting ``delay`` [s] first, v·delay + v²/(2·accel) = error, i.e.
    v = accel·(√(delay² + 2·error/accel) − delay) (√(2·accel·error) without delay: the time-optimal
    braking curve). Continuous and increasing in ``error``; equal to the linear law when accel is
    infinite."""
    if not np.isfinite(accel):
        return gain * error
    a = max(accel, 0.0)
    if a == 0.0:
        return 0.0
    e = max(error, 0.0)
    return min(gain * error, a * (float(np.sqrt(delay * delay + 2.0 * e / a)) - delay))


def shaped_task_rhs(error: np.ndarray, feedforward: np.ndarray, k_e: float, J: np.ndarray,
                    qdd_max: np.ndarray, delay: float = 0.0) -> np.ndarray:
    """ẋ_d + K e of eq. (11) with each of the position and orientation errors' feedback speed shaped by
    :func:`shaped_gain` with the acceleration the joints can give along it (times BRAKING_SHARE), after
    coasting ``delay`` [s] (:func:`reaction_time`). Without acceleration limits it is exactly the
    paper's ẋ_d + k_e e."""
    rhs = feedforward.copy()
    for rows in (slice(0, 3), slice(3, 6)):
        e = error[rows]
        size = float(np.linalg.norm(e))
        if size == 0.0:
            continue
        u = e / size
        accel = BRAKING_SHARE * capacity(u @ J[rows], qdd_max) if np.isfinite(qdd_max).all() else np.inf
        rhs[rows] += u * shaped_gain(size, k_e, accel, delay)
    return rhs
