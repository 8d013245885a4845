"""End-effector tasks: what the CLIK term tracks over time."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .controller import Target

TASK_KINDS = ("hold", "linear")


def min_jerk(tau: float) -> tuple[float, float]:
    """Quintic time law s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ on τ ∈ [0, 1] and its derivative ds/dτ.

    Starts and ends at rest with zero acceleration; τ is clipped to [0, 1].
    """
    if tau <= 0.0:
        return 0.0, 0.0
    if tau >= 1.0:
        return 1.0, 0.0
    t2 = tau * tau
    return t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2), 30.0 * t2 * (1.0 - 2.0 * tau + t2)


@dataclass(frozen=True)
class Task:
    """An end-effector task: hold the initial pose, or a straight line with the orientation held.

    Attributes:
        kind: ``"hold"`` or ``"linear"``.
        start_position: Position at t = 0, in [m].
        rotation: Orientation held throughout (3×3).
        displacement: Straight-line displacement, base frame, in [m] (zero for ``"hold"``).
        duration: Time to cover the line, in [s]; the end pose is held afterwards.
    """

    kind: str
    start_position: np.ndarray
    rotation: np.ndarray
    displacement: np.ndarray
    duration: float

    def target(self, t: float) -> Target:
        """Desired pose and twist at time ``t``, in [s]."""
        if self.kind == "hold" or self.duration <= 0.0:
            return Target.hold(self.start_position, self.rotation)
        s, ds = min_jerk(t / self.duration)
        return Target(self.start_position + s * self.displacement, self.rotation,
                      self.displacement * (ds / self.duration), np.zeros(3))

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Desired positions (n, 3), in [m], and linear velocities (n, 3), in [m/s], at ``times``.

        The vectorised form of :meth:`target` (same time law), for simulations.
        """
        times = np.asarray(times, dtype=float)
        n = times.shape[0]
        if self.kind == "hold" or self.duration <= 0.0:
            return np.tile(self.start_position, (n, 1)), np.zeros((n, 3))
        tau = np.clip(times / self.duration, 0.0, 1.0)
        t2 = tau * tau
        s = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2)
        ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2)
        return (self.start_position + s[:, None] * self.displacement,
                (ds / self.duration)[:, None] * self.displacement)

    @property
    def end_position(self) -> np.ndarray:
        return self.start_position + (self.displacement if self.kind == "linear" else 0.0)
