"""Controller parameters: one frozen dataclass with the paper's names.

Defaults are Table 2 of the paper and, for what the paper leaves out, the choices recorded in
``shared/paper/PARAMETERS.md`` (r_min, v_rep, eps, lambda_max).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from .errors import InputError, suggest

RADIUS_SPEEDS = ("obstacle", "relative")
SATURATIONS = ("clip", "scale")


@dataclass(frozen=True)
class Params:
    """Parameters of the avoidance controller, all in SI units.

    Attributes:
        r_inf: Safety radius for obstacle speeds at or below ``v_inf``, in [m] (Fig. 4a).
        r_sup: Safety radius for obstacle speeds at or above ``v_sup``, in [m] (Fig. 4a).
        v_inf: Lower speed of the radius ramp, in [m/s].
        v_sup: Upper speed of the radius ramp, in [m/s].
        r_min: Distance at and below which the activation factor is 1, in [m] (eq. 13).
        v_rep: Magnitude of the repulsive velocity, in [m/s] (eq. 11).
        k_e: CLIK gain, K = k_e I, in [1/s] (eq. 11).
        eps: Singular-value threshold below which damping starts, in the Jacobian's units (eq. 4).
        lambda_max: Maximum damping factor (eq. 4).
        qd_max: Joint-speed saturation threshold, in [rad/s].
        dt: Control period and integration step, in [s] (eq. 5).
        radius_speed: ``"obstacle"`` uses the obstacle's own speed v_0 in the ramp (the paper);
            ``"relative"`` uses the speed of the obstacle relative to the link point P_r.
        saturation: ``"clip"`` clips each joint speed to ±qd_max (the paper); ``"scale"`` scales
            the whole vector so its largest entry is qd_max, keeping its direction.
    """

    r_inf: float = 0.09
    r_sup: float = 0.15
    v_inf: float = 0.1
    v_sup: float = 0.5
    r_min: float = 0.05
    v_rep: float = 4.0
    k_e: float = 20.0
    eps: float = 0.05
    lambda_max: float = 0.05
    qd_max: float = math.pi
    dt: float = 1e-3
    radius_speed: str = "obstacle"
    saturation: str = "clip"

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type == "float" or f.type is float:
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise InputError(f.name, f"must be a number, got {type(value).__name__}", "a finite real")
                if not math.isfinite(value):
                    raise InputError(f.name, f"must be finite, got {value}", "a finite real")
                object.__setattr__(self, f.name, float(value))
        positive = ("r_inf", "r_sup", "r_min", "k_e", "eps", "qd_max", "dt", "v_sup")
        for name in positive:
            if getattr(self, name) <= 0:
                raise InputError(name, f"must be > 0, got {getattr(self, name)}", "> 0")
        for name in ("v_inf", "v_rep", "lambda_max"):
            if getattr(self, name) < 0:
                raise InputError(name, f"must be >= 0, got {getattr(self, name)}", ">= 0")
        if not self.r_min < self.r_inf:
            raise InputError("r_min", f"must be below r_inf = {self.r_inf}, got {self.r_min}",
                             "0 < r_min < r_inf <= r_sup")
        if not self.r_inf <= self.r_sup:
            raise InputError("r_sup", f"must be >= r_inf = {self.r_inf}, got {self.r_sup}",
                             "0 < r_min < r_inf <= r_sup")
        if not self.v_inf < self.v_sup:
            raise InputError("v_sup", f"must be above v_inf = {self.v_inf}, got {self.v_sup}",
                             "0 <= v_inf < v_sup")
        if self.dt > 1.0:
            raise InputError("dt", f"{self.dt} s is not a control period", "0 < dt <= 1 s")
        if self.radius_speed not in RADIUS_SPEEDS:
            raise InputError("radius_speed", f"unknown value {self.radius_speed!r}",
                             suggest(str(self.radius_speed), RADIUS_SPEEDS))
        if self.saturation not in SATURATIONS:
            raise InputError("saturation", f"unknown value {self.saturation!r}",
                             suggest(str(self.saturation), SATURATIONS))

    @classmethod
    def from_mapping(cls, values: dict[str, Any], base: "Params | None" = None, prefix: str = "params") -> "Params":
        """Build from a mapping (e.g. a TOML table), rejecting unknown keys by name."""
        names = {f.name for f in fields(cls)}
        for key in values:
            if key not in names:
                raise InputError(f"{prefix}.{key}", "unknown parameter", suggest(key, names))
        try:
            return replace(base or cls(), **values)
        except InputError as err:
            raise InputError(f"{prefix}.{err.field}", err.problem, err.allowed) from None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)
