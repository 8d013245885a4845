"""Speed and separation monitoring: the protective separation distance of ISO/TS 15066:2016, 5.5.4.2.3,
eq. (1), and its inverse, the largest robot speed allowed at a given separation.

    S_p(t₀) = S_h + S_r + S_s + C + Z_d + Z_r                                   (eq. 1)
    S_h = v_h (T_r + T_s)     the person's motion while the robot reacts and stops
    S_r = v_r T_r             the robot's motion during its reaction time
    S_s                       the robot's stopping distance (see :mod:`.stopping`)
    C                         intrusion distance (the part of a body a sensor can miss)
    Z_d, Z_r                  position uncertainty of the person (sensor) and of the robot

with T_r the reaction time (control cycle + sensor latency) and T_s the stopping time; eq. (1) is the
standard's form for constant speeds over T_r + T_s. The robot's speed v_r is its directed speed
towards the person; a robot moving away is counted as still (v_r = 0, conservative).

Human speed v_h (ISO 13855:2010, whose values ISO/TS 15066 refers to): 2.0 m/s for a hand or arm
reaching into a zone within 0.5 m, 1.6 m/s for a whole-body (walking) approach. ISO 13855's rule for a
distance S = K T + C: compute S with K = 2000 mm/s; if S ≤ 500 mm, use it; if S > 500 mm, recompute with
K = 1600 mm/s and use the larger of that and 500 mm. :func:`protective_separation_for_obstacle` applies
that rule to S_p, with v_h = max(measured speed towards the robot, K): a person seen approaching faster
than the standard's value is taken at the speed seen, and one seen slower or still is taken at the
standard's value, because the measurement is of one instant and the person can speed up within
T_r + T_s (ISO/TS 15066 allows the measured speed when it is monitored; taking the larger of the two is
never less safe than either).

For the inverse, the rule is equivalent to v_h = max(measured, 2.0 m/s if the separation is below
0.5 m, else 1.6 m/s) (:func:`human_speed_at`): both give the same verdict "separation < S_p" for every
separation (tested in tests/test_safety.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ._inputs import array, finite, nonnegative, unit_vector
from .stopping import LinearStop, StopModel

# ISO 13855: K = 1600 mm/s whole-body approach (WALKING_SPEED_M_S), 2000 mm/s hand/arm approach
# (REACHING_SPEED_M_S) while S <= 500 mm (REACH_DISTANCE_M; also the floor with 1600); declared in
# cobot_avoidance.layout, which the compiled step shares.
from ..layout import REACH_DISTANCE_M, REACHING_SPEED_M_S, WALKING_SPEED_M_S  # noqa: E402


@dataclass(frozen=True)
class Margins:
    """The constant terms of eq. (1), in [m] (each ≥ 0).

    Attributes:
        intrusion_m: C, intrusion distance.
        human_uncertainty_m: Z_d, position uncertainty of the person (the sensor's).
        robot_uncertainty_m: Z_r, position uncertainty of the robot.
    """

    intrusion_m: float = 0.0
    human_uncertainty_m: float = 0.0
    robot_uncertainty_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("intrusion_m", "human_uncertainty_m", "robot_uncertainty_m"):
            object.__setattr__(self, name, nonnegative(getattr(self, name), name, "m"))

    @property
    def total_m(self) -> float:
        """C + Z_d + Z_r, in [m]."""
        return self.intrusion_m + self.human_uncertainty_m + self.robot_uncertainty_m


NO_MARGINS = Margins()


def reaction_time(cycle_s: float, sensor_latency_s: float) -> float:
    """T_r = control cycle + sensor latency, in [s] (both ≥ 0)."""
    return nonnegative(cycle_s, "cycle_s", "s") + nonnegative(sensor_latency_s, "sensor_latency_s", "s")


def protective_separation(human_speed_m_s: float, robot_speed_m_s: float, reaction_time_s: float,
                          stopping_time_s: float, stopping_distance_m: float,
                          margins: Margins = NO_MARGINS) -> float:
    """S_p of eq. (1), in [m], for a given human speed v_h.

    Args:
        human_speed_m_s: v_h, the person's speed towards the robot, in [m/s] (≥ 0).
        robot_speed_m_s: v_r, the robot's speed towards the person, in [m/s]; negative (moving away)
            counts as 0.
        reaction_time_s: T_r, in [s].
        stopping_time_s: T_s, in [s].
        stopping_distance_m: S_s, in [m].
        margins: C, Z_d, Z_r.
    """
    v_h = nonnegative(human_speed_m_s, "human_speed_m_s", "m/s")
    v_r = max(0.0, finite(robot_speed_m_s, "robot_speed_m_s", "m/s"))
    t_r = nonnegative(reaction_time_s, "reaction_time_s", "s")
    t_s = nonnegative(stopping_time_s, "stopping_time_s", "s")
    s_s = nonnegative(stopping_distance_m, "stopping_distance_m", "m")
    return v_h * (t_r + t_s) + v_r * t_r + s_s + margins.total_m


def human_speed(measured_speed_m_s: float | None, within_reach: bool) -> float:
    """v_h = max(measured speed towards the robot, ISO 13855's 2.0 m/s within reach or 1.6 m/s), in [m/s].

    ``measured_speed_m_s`` None means unknown (the ISO value alone); a negative one (moving away) counts as 0.
    """
    default = REACHING_SPEED_M_S if within_reach else WALKING_SPEED_M_S
    if measured_speed_m_s is None:
        return default
    return max(default, finite(measured_speed_m_s, "measured_speed_m_s", "m/s"))


def protective_separation_for_obstacle(measured_speed_m_s: float | None, robot_speed_m_s: float,
                                       reaction_time_s: float, stopping_time_s: float,
                                       stopping_distance_m: float, margins: Margins = NO_MARGINS) -> float:
    """S_p of one obstacle, in [m], with v_h chosen by ISO 13855's rule (module docstring).

    S_p with v_h = max(measured, 2.0 m/s) if that is ≤ 0.5 m; else the larger of 0.5 m and S_p with
    v_h = max(measured, 1.6 m/s). Arguments as :func:`protective_separation`; ``measured_speed_m_s``
    is the obstacle's speed towards the robot (None: unknown).
    """
    args = (robot_speed_m_s, reaction_time_s, stopping_time_s, stopping_distance_m, margins)
    reach = protective_separation(human_speed(measured_speed_m_s, True), *args)
    if reach <= REACH_DISTANCE_M:
        return reach
    return max(REACH_DISTANCE_M, protective_separation(human_speed(measured_speed_m_s, False), *args))


def human_speed_at(separation_m: float, measured_speed_m_s: float | None) -> float:
    """The v_h that ISO 13855's rule amounts to at a separation d, in [m/s]: within reach (d < 0.5 m)
    max(measured, 2.0), else max(measured, 1.6)."""
    d = finite(separation_m, "separation_m", "m")
    return human_speed(measured_speed_m_s, within_reach=d < REACH_DISTANCE_M)


def _motion_terms(stop: StopModel, jacobian: np.ndarray, qd: np.ndarray,
                  normal: np.ndarray) -> tuple[float, float, float]:
    """(v_n = n̂·J q̇ [m/s], T_dec [s], B = Σ_j max(0, n̂·J_j q̇_j) [m/s]), the inputs checked once."""
    J = array(jacobian, "jacobian", (3, None), "m/rad")
    v = array(qd, "qd", (J.shape[1],), "rad/s")
    n = unit_vector(normal, "normal")
    if len(stop.joint_deceleration_rad_s2) != len(v):
        raise InputError("qd", f"has {len(v)} joints, the stop model {len(stop.joint_deceleration_rad_s2)}",
                         "one velocity per joint of the stop model, in rad/s")
    contributions = (n @ J) * v
    t_dec = float(np.max(np.abs(v) / np.asarray(stop.joint_deceleration_rad_s2)))
    return float(np.sum(contributions)), t_dec, float(np.sum(np.maximum(contributions, 0.0)))


def protective_separation_for_motion(measured_speed_m_s: float | None, reaction_time_s: float, stop: StopModel,
                                     jacobian: np.ndarray, qd: np.ndarray, normal: np.ndarray,
                                     margins: Margins = NO_MARGINS) -> float:
    """S_p of one obstacle for the arm's current motion, in [m]: v_r = n̂·J q̇, T_s and S_s from ``stop``.

    Equals :func:`protective_separation_for_obstacle` with v_r = n̂·J q̇ (:func:`.severity.robot_speed_towards`),
    T_s = ``stop.time(qd)`` and S_s = ``stop.distance(jacobian, qd, normal)``.

    Args:
        measured_speed_m_s: The obstacle's speed towards the robot, in [m/s] (None: unknown).
        reaction_time_s: T_r, in [s].
        stop: The arm's stopping model (e.g. :meth:`StopModel.ur5_cb3`).
        jacobian: Translational Jacobian J_0p (3, n) of the robot point closest to the obstacle, in [m/rad].
        qd: Joint velocities q̇ (n,), in [rad/s].
        normal: Unit normal from the robot point towards the obstacle, (3,).
        margins: C, Z_d, Z_r.
    """
    v_n, t_dec, b = _motion_terms(stop, jacobian, qd, normal)
    tau = stop.latency_s
    return protective_separation_for_obstacle(measured_speed_m_s, v_n, reaction_time_s, tau + t_dec,
                                              (tau + t_dec / 2.0) * b, margins)


def _largest_feasible(a2: float, a1: float, a0: float) -> float:
    """The largest x ≥ 0 with a2 x² + a1 x + a0 ≤ 0 (a2, a1 ≥ 0); 0 if none (a0 > 0), inf if unbounded."""
    if a0 > 0.0:
        return 0.0
    denom = a1 + math.sqrt(a1 * a1 - 4.0 * a2 * a0)
    if denom == 0.0:  # a1 = 0 and a2·a0 = 0
        return math.inf if a2 == 0.0 else 0.0
    return -2.0 * a0 / denom  # = (−a1 + sqrt(a1² − 4 a2 a0)) / (2 a2), without the cancellation


def max_robot_speed(separation_m: float, measured_speed_m_s: float | None, reaction_time_s: float,
                    stop: LinearStop, margins: Margins = NO_MARGINS) -> float:
    """The largest robot speed towards the person, in [m/s], for which S_p ≤ d (inverse of eq. 1).

    With the Cartesian stop T_s = τ + v/a, S_s = v τ + v²/(2a) (:class:`.stopping.LinearStop`), S_p ≤ d is
    v²/(2a) + (v_h/a + T_r + τ) v + v_h (T_r + τ) + C + Z_d + Z_r − d ≤ 0. Returns 0 when even a robot
    at standstill violates S_p (d < v_h (T_r + τ) + C + Z_d + Z_r): the robot must stop.
    """
    d = finite(separation_m, "separation_m", "m")
    v_h = human_speed_at(d, measured_speed_m_s)
    t_r = nonnegative(reaction_time_s, "reaction_time_s", "s")
    a, tau = stop.deceleration_m_s2, stop.latency_s
    return _largest_feasible(0.5 / a, v_h / a + t_r + tau, v_h * (t_r + tau) + margins.total_m - d)


def max_speed_scale(separation_m: float, measured_speed_m_s: float | None, reaction_time_s: float,
                    stop: StopModel, jacobian: np.ndarray, qd: np.ndarray, normal: np.ndarray,
                    margins: Margins = NO_MARGINS) -> float:
    """The largest factor s ∈ [0, 1] by which the joint velocities q̇ may be scaled so that S_p ≤ d.

    Inverse of :func:`protective_separation_for_motion` along s q̇: with D = T_dec(q̇), w = max(0, n̂·J q̇)
    and B = Σ_j max(0, n̂·J_j q̇_j), S_p(s) = v_h (T_r + τ + s D) + s w T_r + s B τ + s² B D/2 + C + Z_d + Z_r.
    Returns 0 when even standstill violates S_p, 1 when the full q̇ keeps S_p ≤ d.
    """
    d = finite(separation_m, "separation_m", "m")
    v_h = human_speed_at(d, measured_speed_m_s)
    t_r = nonnegative(reaction_time_s, "reaction_time_s", "s")
    v_n, D, B = _motion_terms(stop, jacobian, qd, normal)
    w = max(0.0, v_n)
    tau = stop.latency_s
    s = _largest_feasible(0.5 * B * D, v_h * D + w * t_r + B * tau, v_h * (t_r + tau) + margins.total_m - d)
    return min(1.0, s)
