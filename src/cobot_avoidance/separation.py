"""Speed and separation monitoring inside the controller step (ISO/TS 15066:2016, 5.5.4.2.3, eq. 1).

The protective separation distance of one (robot segment, obstacle) pair, for the arm moving at
s·q̇ (s ∈ [0, 1] a scale of a candidate command q̇), is

    S_p(s) = v_h (T_r + τ + s D) + s w T_r + s B τ + s² B D / 2 + M                         (eq. 1)

with (see :mod:`cobot_avoidance.safety.ssm`, whose scalar functions this vectorizes):

* v_h the person's speed towards the robot: for a person's limb (kind ``human:*``) ISO 13855's
  2.0 m/s within 0.5 m, else 1.6 m/s, or the measured speed if larger; for any other obstacle its
  measured speed towards the robot (a moving object is monitored at the speed it is seen moving;
  one that is still, :data:`STILL_SPEED`, is not monitored: the avoidance law keeps the arm off it);
* T_r the reaction time: one control period plus the age of the obstacle data (``now − stamp``)
  plus ``Params.ssm_latency``;
* the robot's stop: a latency τ (``Params.ssm_stop_latency``), then every joint decelerating at
  its limit α_j (``Params.qdd_max``, else the UR5/CB3 manual's category-0 data), T_dec = D =
  max_j |q̇_j| / α_j;
* w = max(0, n̂·J q̇) the speed of the segment's closest point towards the obstacle, B = Σ_j
  max(0, n̂·J_j q̇_j) the bound on the stopping distance's rate (S_s = (τ + D/2)·B);
* M = C + Z_d + Z_r, ``Params.ssm_margin``.

The largest s with S_p(s) ≤ d (d the pair's separation) is the pair's *speed scale*; the step's is
the smallest over all pairs. It is 0 when even a robot at standstill violates S_p (a person within
v_h (T_r + τ) + M): the task must stop (category 2: the drives stay powered, the command is zero).

Units: m, s, rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .safety.ssm import REACH_DISTANCE_M, REACHING_SPEED_M_S, WALKING_SPEED_M_S

__all__ = ["ISO_RADIUS_MAX", "REACHING_SPEED_M_S", "SSM_RANGE", "STILL_SPEED", "Monitor", "StopData", "human_speeds",
           "largest_feasible", "monitor", "protective_separation", "speed_scales", "WALKING_SPEED_M_S"]
from .safety.stopping import StopModel

#: SSM_RANGE: separation below which a pair is checked at all, in [m]; STILL_SPEED: an obstacle that is
#: not a person and whose every point moves slower than this, in [m/s], is not monitored;
#: ISO_RADIUS_MAX: largest safety radius r with ``radius_model = "iso15066"``, in [m] (declared in
#: :mod:`cobot_avoidance.layout`, which the compiled step shares).
from .layout import ISO_RADIUS_MAX, SSM_RANGE, STILL_SPEED  # noqa: E402


@dataclass(frozen=True)
class StopData:
    """The robot's stop as the monitor assumes it: per-joint decelerations α, in [rad/s²], and a
    latency τ, in [s]."""

    deceleration: np.ndarray
    latency: float

    @classmethod
    def for_robot(cls, qdd_max: np.ndarray, latency: float) -> "StopData":
        """α = the command's acceleration limits where finite, else the UR5/CB3 category-0 data
        (time-matched, :meth:`~cobot_avoidance.safety.stopping.StopModel.ur5_cb3`)."""
        qdd = np.asarray(qdd_max, dtype=float)
        cb3 = np.asarray(StopModel.ur5_cb3(len(qdd)).joint_deceleration_rad_s2, dtype=float)
        return cls(np.where(np.isfinite(qdd), qdd, cb3), float(latency))


def human_speeds(approach: np.ndarray, distance: np.ndarray, is_person: np.ndarray) -> np.ndarray:
    """v_h per pair, in [m/s]: max(measured approach speed, ISO 13855's 2.0 m/s within 0.5 m else
    1.6 m/s) for a person's limb; the measured approach speed (≥ 0) for any other obstacle."""
    measured = np.maximum(np.asarray(approach, dtype=float), 0.0)
    iso = np.where(np.asarray(distance) < REACH_DISTANCE_M, REACHING_SPEED_M_S, WALKING_SPEED_M_S)
    return np.where(is_person, np.maximum(measured, iso), measured)


def largest_feasible(a2: np.ndarray, a1: np.ndarray, a0: np.ndarray) -> np.ndarray:
    """Per entry, the largest x ≥ 0 with a2 x² + a1 x + a0 ≤ 0 (a2, a1 ≥ 0): 0 where a0 > 0, inf where
    nothing bounds x (a2 = a1 = 0 and a0 ≤ 0)."""
    a2, a1, a0 = (np.asarray(x, dtype=float) for x in (a2, a1, a0))
    denom = a1 + np.sqrt(np.maximum(a1 * a1 - 4.0 * a2 * a0, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(denom > 0.0, -2.0 * a0 / np.where(denom > 0.0, denom, 1.0), np.inf)
    return np.where(a0 > 0.0, 0.0, x)


def protective_separation(s: np.ndarray | float, v_h: np.ndarray, rows: np.ndarray, qd: np.ndarray,
                          stop: StopData, reaction: float, margin: float) -> np.ndarray:
    """S_p(s) of eq. (1) per pair, in [m], for the arm moving at s·q̇.

    Args:
        s: Scale(s) of the command.
        v_h: (P,) person speeds, in [m/s].
        rows: (P, n) the rows n̂ᵀ J_0p of each pair (n̂ from the robot point towards the obstacle).
        qd: (n,) the candidate command, in [rad/s].
        stop: The stop model.
        reaction: T_r, in [s].
        margin: C + Z_d + Z_r, in [m].
    """
    w, B, D = _motion_terms(rows, qd, stop)
    s = np.asarray(s, dtype=float)
    tau = stop.latency
    return v_h * (reaction + tau + s * D) + s * w * reaction + s * B * tau + s * s * B * D / 2.0 + margin


def _motion_terms(rows: np.ndarray, qd: np.ndarray, stop: StopData) -> tuple[np.ndarray, np.ndarray, float]:
    contributions = rows * qd[None, :]                      # (P, n): n̂·J_j q̇_j
    w = np.maximum(contributions.sum(axis=1), 0.0)
    B = np.maximum(contributions, 0.0).sum(axis=1)
    D = float(np.max(np.abs(qd) / stop.deceleration, initial=0.0))
    return w, B, D


def speed_scales(distance: np.ndarray, v_h: np.ndarray, rows: np.ndarray, qd: np.ndarray, stop: StopData,
                 reaction: float, margin: float) -> np.ndarray:
    """Per pair, the largest s ∈ [0, 1] with S_p(s) ≤ d (module docstring)."""
    w, B, D = _motion_terms(rows, qd, stop)
    tau = stop.latency
    s = largest_feasible(0.5 * B * D, v_h * D + w * reaction + B * tau,
                         v_h * (reaction + tau) + margin - np.asarray(distance, dtype=float))
    return np.minimum(s, 1.0)


@dataclass(frozen=True)
class Monitor:
    """What the step's monitor concluded.

    Attributes:
        scale: The speed scale s ∈ [0, 1] of the candidate command (1: no pair limits it).
        gap: d − S_p(1) of the most limiting pair, in [m] (inf without obstacles in range): negative
            where the candidate violates S_p.
        pair: (segment, obstacle) of that pair, or None.
    """

    scale: float
    gap: float
    pair: tuple[int, int] | None


NO_MONITOR = Monitor(1.0, float("inf"), None)


def monitor(distance: np.ndarray, approach: np.ndarray, is_person: np.ndarray, rows: np.ndarray,
            pairs: list[tuple[int, int]], qd: np.ndarray, stop: StopData, reaction: float,
            margin: float) -> Monitor:
    """The speed scale of a candidate command ``qd`` [rad/s] over the pairs (``distance`` d [m],
    ``approach`` speed of the obstacle's closest point towards the robot [m/s], ``rows`` n̂ᵀ J_0p)."""
    if len(pairs) == 0:
        return NO_MONITOR
    v_h = human_speeds(approach, distance, is_person)
    scales = speed_scales(distance, v_h, rows, qd, stop, reaction, margin)
    gaps = np.asarray(distance) - protective_separation(1.0, v_h, rows, qd, stop, reaction, margin)
    k = int(np.argmin(scales)) if scales.min() < 1.0 else int(np.argmin(gaps))
    return Monitor(float(scales.min()), float(gaps[k]), pairs[k])
