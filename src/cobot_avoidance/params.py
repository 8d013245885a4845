"""Controller parameters: one frozen dataclass with the paper's names.

Defaults are Table 2 of the paper and, for what the paper leaves out, the choices documented with
their reasons in ``docs/parameters.md`` (r_min, v_rep, eps, lambda_max). Every field is checked once, when
the instance is built; a bad value raises :class:`~cobot_avoidance.errors.InputError` naming the
field and the allowed range.

Presets (:meth:`Params.preset`, TOML ``[params] preset = "safe"``):

* ``"paper"`` (the default, ``Params()``): distances d_o and the radii r_min, r_inf, r_sup are
  measured from each link's *axis* segment, and the perturbation is added to CLIK, eq. (11);
* ``"safe"``: d_o and the radii are measured from the surface of each link's capsule fitted to
  the robot's collision meshes (``link_radius = "capsule"``, :mod:`cobot_avoidance.link_radii`);
  the smooth law (``law = "smooth"``, :mod:`cobot_avoidance.laws`: every engaged pair a continuous
  one-sided damper row, within the joints' speed limit) and a command within the robot's
  acceleration and jerk limits (:mod:`cobot_avoidance.limits`). The numbers r_inf, r_sup, r_min,
  v_rep, k_e are the paper's.
* ``"safe+ssm"``: ``safe`` with speed and separation monitoring (ISO/TS 15066): r is each pair's
  protective separation distance S_p, and the task is time-scaled down to a standstill while S_p
  is violated (``ssm = "scale"``, :mod:`cobot_avoidance.separation`); the repulsion keeps acting.
* ``"ssm-stop"``: the SaRA-like baseline: CLIK alone (``law = "clik"``, it never steers) and a
  category-2 stop while the task's motion would violate S_p (``ssm = "stop"``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from .errors import InputError, check_number, kind_of, suggest

RADIUS_SPEEDS = ("obstacle", "relative")
SATURATIONS = ("clip", "scale")
#: Where d_o and the safety radii are measured from: the link's axis (the paper) or the surface of
#: the capsule fitted to the link's collision meshes.
LINK_RADII = ("axis", "capsule")
#: Combination of the end-effector task and the repulsion: ``"paper"`` adds them (eqs. 11, 14, 16);
#: ``"priority"`` gives the repulsion priority with the end-effector task in its null space.
LAWS = ("paper", "priority", "smooth", "clik")
#: Where the safety radius r comes from: the paper's speed ramp (Fig. 4a) or the protective separation
#: distance S_p of ISO/TS 15066 (:mod:`cobot_avoidance.separation`).
RADIUS_MODELS = ("ramp", "iso15066")
#: Speed and separation monitoring: none; a category-2 stop while S_p is violated ("stop", the
#: SaRA-like baseline); or the task time-scaled down to standstill ("scale").
SSM_MODES = ("off", "stop", "scale")

#: Named parameter sets; a preset is the defaults with these fields replaced.
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "safe": {"link_radius": "capsule", "law": "smooth", "saturation": "scale", "qdd_max": "robot", "qddd_max": "robot",
             "floor_height": 0.0, "self_clearance": True, "task_yield": True},
    # the safe law with speed and separation monitoring: r from S_p, the task slowed to standstill
    "safe+ssm": {"link_radius": "capsule", "law": "smooth", "saturation": "scale", "qdd_max": "robot",
                 "qddd_max": "robot", "radius_model": "iso15066", "ssm": "scale", "floor_height": 0.0,
                 "self_clearance": True, "task_yield": True},
    # the SaRA-like baseline: CLIK alone (never steers), a category-2 stop while S_p is violated
    "ssm-stop": {"link_radius": "capsule", "law": "clik", "saturation": "scale", "qdd_max": "robot",
                 "qddd_max": "robot", "ssm": "stop"},
}

def _with_preset(name: str, values: dict[str, Any]) -> dict[str, Any]:
    """The preset's values with ``values`` on top. The preset's own ``task_yield`` goes with its law:
    a law set over it that does not read it (``Params.preset("safe", law="priority")``) drops it, while
    ``task_yield = true`` set beside such a law is still an error."""
    out = {**PRESETS[name], **values}
    if "task_yield" not in values and out.get("law", "paper") != "smooth":
        out.pop("task_yield", None)
    return out


#: Allowed range of each real field: (lower, lower is strict, upper), in the field's SI unit.
#: The upper bounds only reject values that cannot be a setting for an arm (typing mistakes such as
#: 1e30), so that no product in the step overflows.
_RANGES: dict[str, tuple[float, bool, float]] = {
    "r_inf": (0.0, True, 10.0),
    "r_sup": (0.0, True, 10.0),
    "v_inf": (0.0, False, 100.0),
    "v_sup": (0.0, True, 100.0),
    "r_min": (0.0, True, 10.0),
    "v_rep": (0.0, False, 100.0),
    "k_e": (0.0, True, 1e4),
    "eps": (0.0, True, 10.0),
    "lambda_max": (0.0, False, 10.0),
    "qd_max": (0.0, True, 100.0),
    "dt": (0.0, True, 1.0),
    "sensor_timeout": (0.0, True, 3600.0),
    "ssm_latency": (0.0, False, 10.0),
    "ssm_stop_latency": (0.0, False, 10.0),
    "ssm_margin": (0.0, False, 10.0),
}
_UNITS = {"r_inf": "m", "r_sup": "m", "r_min": "m", "v_inf": "m/s", "v_sup": "m/s", "v_rep": "m/s",
          "k_e": "1/s", "eps": "", "lambda_max": "", "qd_max": "rad/s", "dt": "s", "sensor_timeout": "s",
          "ssm_latency": "s", "ssm_stop_latency": "s", "ssm_margin": "m"}
#: Per-joint limit fields of the command's last stage (:mod:`cobot_avoidance.limits`) and their units.
_LIMITS = {"qdd_max": "rad/s2", "qddd_max": "rad/s3"}
_LIMIT_ALLOWED = "none (no limit), \"robot\" (the robot's own), a number > 0 or one per joint, in {unit}"


def _checked_limit(value: Any, name: str):
    """None, "robot", a positive number, or a tuple of positive numbers (``name`` may carry a table
    prefix, e.g. ``robot_response.qdd_max``)."""
    allowed = _LIMIT_ALLOWED.format(unit=_LIMITS[name.rsplit(".", 1)[-1]])
    if value is None or value == "robot":
        return value
    if isinstance(value, str):
        raise InputError(name, f"unknown value {value!r}", allowed)
    if isinstance(value, (list, tuple)):
        if not value:
            raise InputError(name, "is an empty list", allowed)
        return tuple(check_number(v, f"{name}[{i}]", minimum=0.0, strict=True, maximum=1e7, allowed=allowed)
                     for i, v in enumerate(value))
    return check_number(value, name, minimum=0.0, strict=True, maximum=1e7, allowed=allowed)


_CHOICES = {"radius_speed": RADIUS_SPEEDS, "saturation": SATURATIONS, "link_radius": LINK_RADII, "law": LAWS,
            "radius_model": RADIUS_MODELS, "ssm": SSM_MODES}


def _range_text(name: str) -> str:
    lo, strict, hi = _RANGES[name]
    unit = _UNITS[name]
    return f"{lo:g} {'<' if strict else '<='} {name} <= {hi:g}" + (f" {unit}" if unit else "")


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
        k_e: CLIK gain, K = k_e I, in [1/s] (eq. 11). k_e·dt ≤ 1 so that the discrete loop does not
            overshoot.
        eps: Singular-value threshold below which damping starts, in the Jacobian's units (eq. 4).
        lambda_max: Maximum damping factor (eq. 4).
        qd_max: Joint-speed saturation threshold, in [rad/s].
        dt: Control period and integration step, in [s] (eq. 5).
        radius_speed: ``"obstacle"`` uses the obstacle's own speed v_0 in the ramp (the paper);
            ``"relative"`` uses the speed of the obstacle relative to the link point P_r.
        saturation: ``"clip"`` clips each joint speed to ±qd_max (the paper); ``"scale"`` scales
            the whole vector so its largest entry is qd_max, keeping its direction.
        link_radius: ``"axis"`` measures d_o and the radii from each link's axis segment (the
            paper); ``"capsule"`` from the surface of the capsule fitted to its collision meshes.
        law: ``"paper"`` adds the repulsion to CLIK (eqs. 11, 14, 16); ``"priority"`` gives the
            repulsion priority, with the end-effector task in its null space.
        sensor_timeout: Obstacle data older than this puts the controller in a protective stop,
            in [s].
        qdd_max: Joint acceleration limits of the command's last stage (:mod:`cobot_avoidance.limits`),
            in [rad/s²]: ``None`` (none, the paper), ``"robot"`` (the robot spec's), a number, or one
            per joint.
        qddd_max: Joint jerk limits of that stage, in [rad/s³], the same forms.
        radius_model: ``"ramp"``: r from the obstacle's speed (Fig. 4a, the paper); ``"iso15066"``: r
            is the pair's protective separation distance S_p (ISO/TS 15066 eq. 1,
            :mod:`cobot_avoidance.separation`), at least r_inf and at most
            :data:`~cobot_avoidance.separation.ISO_RADIUS_MAX`.
        ssm: Speed and separation monitoring: ``"off"``; ``"stop"``: the command is zero (a category-2
            stop, braked within the limits) while the task's motion would violate S_p on any pair;
            ``"scale"``: the task (its reference and its feedback) is time-scaled by the largest
            s ∈ [0, 1] that keeps S_p on every pair, down to a standstill; the repulsion keeps acting.
        ssm_latency: Sensor latency added to the data's own age in the reaction time T_r, in [s].
        ssm_stop_latency: The robot's delay from a stop command to its deceleration, τ, in [s]
            (default: the UR e-Series' 2 ms cycle, the 6.4 ms lag of a 25 Hz velocity loop and half of
            the 20 ms jerk-limited ramp to full deceleration).
        ssm_margin: C + Z_d + Z_r of eq. (1): intrusion distance and position uncertainties, in [m].
        floor_height: Height of the floor plane (z, world frame) the law keeps the links from, in [m];
            ``None`` (``"off"`` in a file): no floor (the paper). The ``safe`` presets set 0.0 (the
            base plane); a scenario's ``[world] floor`` replaces it when it is on
            (:mod:`cobot_avoidance.environment`).
        self_clearance: Whether the law keeps each link from the robot's own non-adjacent link
            capsules (:mod:`cobot_avoidance.environment`); ``False`` in the paper.
        task_yield: Whether the smooth law's task feedback yields to the obstacles pressing the arm
            that may be a person: the task asks ẋ_d plus (1 − y) times its feedback (K e, shaped to the
            joints' braking when acceleration limits are on), y = min(1, 3 a)
            (:data:`~cobot_avoidance.layout.TASK_YIELD_GAIN`), a the largest activation a_v of a pair
            with an obstacle that is not a fixture (:func:`~cobot_avoidance.obstacles.is_fixture`: a box,
            a kind ``"fixture"``) (:func:`laws.yielding_task`), so that an arm a person pushed off its
            task waits while they are within the region instead of pressing back towards them. ``True``
            in the safe presets; ``False``: the task recovers at the full CLIK rate. Only the smooth law
            reads it: a preset's own value is dropped when another law is set over it, and
            ``task_yield = true`` beside another law is an error rather than silently ignored.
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
    link_radius: str = "axis"
    law: str = "paper"
    sensor_timeout: float = 0.05
    qdd_max: Any = None
    qddd_max: Any = None
    radius_model: str = "ramp"
    ssm: str = "off"
    ssm_latency: float = 0.0
    ssm_stop_latency: float = 0.02
    ssm_margin: float = 0.02
    floor_height: float | None = None
    self_clearance: bool = False
    task_yield: bool = False

    def __post_init__(self) -> None:
        for f in fields(self):
            name, value = f.name, getattr(self, f.name)
            if name in _LIMITS:
                object.__setattr__(self, name, _checked_limit(value, name))
            elif name == "floor_height":
                value = None if value == "off" else value
                if value is not None:
                    value = check_number(value, name, minimum=-10.0, maximum=10.0,
                                         allowed="\"off\" (no floor) or -10 <= floor_height <= 10 m")
                object.__setattr__(self, name, value)
            elif name in ("self_clearance", "task_yield"):
                if not isinstance(value, bool):
                    raise InputError(name, f"must be true or false, got {kind_of(value)}", "true or false")
            elif name in _RANGES:
                lo, strict, hi = _RANGES[name]
                value = check_number(value, name, minimum=lo, strict=strict, maximum=hi, allowed=_range_text(name))
                object.__setattr__(self, name, value)
            else:
                choices = _CHOICES[name]
                if not isinstance(value, str):
                    raise InputError(name, f"must be a string, got {kind_of(value)}",
                                     "one of: " + ", ".join(choices))
                if value not in choices:
                    raise InputError(name, f"unknown value {value!r}", suggest(value, choices))
        if self.task_yield and self.law != "smooth":
            raise InputError("task_yield", f"only the smooth law reads it, got law = {self.law!r}",
                             'law = "smooth" (the safe presets) or task_yield = false')
        if not self.r_min < self.r_inf:
            raise InputError("r_min", f"must be below r_inf = {self.r_inf:g}, got {self.r_min:g}",
                             "0 < r_min < r_inf <= r_sup")
        if not self.r_inf <= self.r_sup:
            raise InputError("r_sup", f"must be >= r_inf = {self.r_inf:g}, got {self.r_sup:g}",
                             "0 < r_min < r_inf <= r_sup")
        if not self.v_inf < self.v_sup:
            raise InputError("v_sup", f"must be above v_inf = {self.v_inf:g}, got {self.v_sup:g}",
                             "0 <= v_inf < v_sup")
        if self.k_e * self.dt > 1.0:
            raise InputError("k_e", f"k_e·dt = {self.k_e * self.dt:g} makes the discrete CLIK loop overshoot",
                             f"k_e <= 1/dt = {1.0 / self.dt:g} 1/s")

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> "Params":
        """The named parameter set (:data:`PRESETS`), with ``overrides`` applied on top.

        ``Params.preset("paper")`` equals ``Params()``; ``Params.preset("safe")`` measures from the
        fitted capsules' surfaces and uses the smooth law within the robot's limits.
        """
        if not isinstance(name, str) or name not in PRESETS:
            raise InputError("preset", f"unknown preset {name!r}", suggest(str(name), PRESETS))
        return cls.from_mapping(_with_preset(name, overrides), prefix="")

    @classmethod
    def from_mapping(cls, values: dict[str, Any], base: "Params | None" = None, prefix: str = "params") -> "Params":
        """Build from a mapping (e.g. a TOML table), rejecting unknown keys by name.

        A ``preset`` key selects the starting values (:data:`PRESETS`); the other keys override it.
        """
        pre = f"{prefix}." if prefix else ""
        names = {f.name for f in fields(cls)}
        values = dict(values)
        if "preset" in values:
            name = values.pop("preset")
            if not isinstance(name, str) or name not in PRESETS:
                raise InputError(f"{pre}preset", f"unknown preset {name!r}", suggest(str(name), PRESETS))
            values = _with_preset(name, values)
        for key in values:
            if key not in names:
                hint = suggest(key, names | {"preset"})
                if key == "mode":
                    hint = "the mode is the scenario's top-level `mode` or --mode, not a parameter; " + hint
                raise InputError(f"{pre}{key}", "unknown parameter", hint)
        try:
            return replace(base or cls(), **values)
        except InputError as err:
            raise InputError(f"{pre}{err.field}", err.problem, err.allowed) from None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)
