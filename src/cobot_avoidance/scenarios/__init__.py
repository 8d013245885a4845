"""Scenarios: robot, initial configuration, task, obstacles and parameters of one run.

A scenario is read from a TOML file (Python's ``tomllib``); the built-in ones ship as TOML files in
this folder (``fixed-pose``, ``linear-path``). Every field is validated when the scenario is built,
and each error names its field (:class:`~cobot_avoidance.errors.InputError`).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, suggest
from ..geometry import Obstacles
from ..params import Params
from ..tasks import TASK_KINDS

TOP_KEYS = ("name", "robot", "duration", "dt", "q0", "task", "obstacles", "params")
TASK_KEYS = ("kind", "displacement")
OBSTACLE_KEYS = ("position", "velocity", "radius")


def builtin_scenarios() -> dict[str, Path]:
    """Built-in scenario names and their TOML files."""
    folder = resources.files(__package__)
    return {Path(str(p)).stem: Path(str(p)) for p in folder.iterdir() if str(p).endswith(".toml")}


@dataclass(frozen=True)
class ObstacleSpec:
    """One spherical obstacle moving at constant velocity.

    Attributes:
        position: Centre at t = 0, in [m].
        velocity: Constant velocity, in [m/s].
        radius: Radius, in [m].
    """

    position: np.ndarray
    velocity: np.ndarray
    radius: float


@dataclass(frozen=True)
class Scenario:
    """A complete simulation case.

    Attributes:
        name: Scenario name.
        robot: Built-in robot name or URDF path.
        duration: Simulated time, in [s].
        dt: Control period and integration step, in [s].
        q0: Initial joint configuration, in [rad].
        task_kind: ``"hold"`` or ``"linear"``.
        displacement: Linear task displacement in the base frame, in [m].
        obstacles: The obstacles.
        params: Controller parameters (``dt`` equals the scenario's).
    """

    name: str
    robot: str
    duration: float
    dt: float
    q0: np.ndarray
    task_kind: str = "hold"
    displacement: np.ndarray = field(default_factory=lambda: np.zeros(3))
    obstacles: tuple[ObstacleSpec, ...] = ()
    params: Params = field(default_factory=Params)

    @property
    def steps(self) -> int:
        """Number of control cycles, round(duration / dt)."""
        return int(round(self.duration / self.dt))

    def obstacles_at(self, t: float) -> Obstacles:
        """Obstacle set at time ``t``, in [s]."""
        if not self.obstacles:
            return Obstacles.empty()
        p0 = np.array([o.position for o in self.obstacles])
        v = np.array([o.velocity for o in self.obstacles])
        r = np.array([o.radius for o in self.obstacles])
        return Obstacles(p0 + v * t, v, r)


def _number(value: Any, name: str, *, minimum: float | None = None, strict: bool = False,
            allowed: str = "a finite number") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(name, f"must be a number, got {type(value).__name__}", allowed)
    value = float(value)
    if not math.isfinite(value):
        raise InputError(name, f"must be finite, got {value}", allowed)
    if minimum is not None and (value <= minimum if strict else value < minimum):
        raise InputError(name, f"must be {'>' if strict else '>='} {minimum:g}, got {value:g}", allowed)
    return value


def _vector(value: Any, name: str, n: int, allowed: str) -> np.ndarray:
    if not isinstance(value, list):
        raise InputError(name, f"must be a list of {n} numbers, got {type(value).__name__}", allowed)
    if len(value) != n:
        raise InputError(name, f"must have {n} entries, got {len(value)}", allowed)
    return np.array([_number(v, f"{name}[{i}]", allowed=allowed) for i, v in enumerate(value)])


def _check_keys(table: dict, valid: tuple[str, ...], prefix: str) -> None:
    for key in table:
        if key not in valid:
            raise InputError(f"{prefix}{key}", "unknown key", suggest(key, valid))


def scenario_from_dict(data: dict[str, Any], source: str = "<dict>") -> Scenario:
    """Validate a parsed TOML mapping and build the :class:`Scenario`."""
    if not isinstance(data, dict):
        raise InputError("scenario", "must be a table", "a TOML document")
    _check_keys(data, TOP_KEYS, "")
    for key in ("name", "robot", "duration", "dt", "q0"):
        if key not in data:
            raise InputError(key, "is missing", f"required keys: name, robot, duration, dt, q0 (in {source})")
    name = data["name"]
    if not isinstance(name, str) or not name:
        raise InputError("name", "must be a non-empty string", "e.g. name = \"my-case\"")
    robot_name = data["robot"]
    if not isinstance(robot_name, str) or not robot_name:
        raise InputError("robot", "must be a string", "a built-in name (ur5, ur5-paper) or a URDF path")
    if robot_name not in ("ur5", "ur5-paper"):
        path = Path(robot_name)
        if not path.is_absolute() and source not in ("<dict>",):
            path = Path(source).parent / path
        if not path.is_file():
            raise InputError("robot", f"no such robot or URDF file {robot_name!r}",
                             "a built-in name (ur5, ur5-paper) or an existing .urdf path")
        robot_name = str(path)
    dt = _number(data["dt"], "dt", minimum=0.0, strict=True, allowed="0 < dt <= 1 s")
    if dt > 1.0:
        raise InputError("dt", f"{dt:g} s is not a control period", "0 < dt <= 1 s")
    duration = _number(data["duration"], "duration", minimum=dt, allowed=f"duration >= dt = {dt:g} s")
    if duration / dt > 10_000_000:
        raise InputError("duration", f"{duration:g} s at dt = {dt:g} s is more than 1e7 steps", "duration/dt <= 1e7")
    q0 = _vector(data["q0"], "q0", 6, "6 joint angles in rad")

    task = data.get("task", {"kind": "hold"})
    if not isinstance(task, dict):
        raise InputError("task", "must be a table", "[task] with kind = \"hold\" or \"linear\"")
    _check_keys(task, TASK_KEYS, "task.")
    kind = task.get("kind", "hold")
    if kind not in TASK_KINDS:
        raise InputError("task.kind", f"unknown task kind {kind!r}", suggest(str(kind), TASK_KINDS))
    displacement = np.zeros(3)
    if kind == "linear":
        if "displacement" not in task:
            raise InputError("task.displacement", "is missing", "3 numbers in m, required for kind = \"linear\"")
        displacement = _vector(task["displacement"], "task.displacement", 3, "3 numbers in m")
    elif "displacement" in task:
        raise InputError("task.displacement", "is only meaningful for kind = \"linear\"", "remove it or set kind = \"linear\"")

    obstacles_raw = data.get("obstacles", [])
    if not isinstance(obstacles_raw, list):
        raise InputError("obstacles", "must be an array of tables", "[[obstacles]] entries")
    obstacles = []
    for i, ob in enumerate(obstacles_raw):
        pre = f"obstacles[{i}]"
        if not isinstance(ob, dict):
            raise InputError(pre, "must be a table", "position, velocity, radius")
        _check_keys(ob, OBSTACLE_KEYS, pre + ".")
        if "position" not in ob:
            raise InputError(pre + ".position", "is missing", "3 numbers in m")
        pos = _vector(ob["position"], pre + ".position", 3, "3 numbers in m")
        vel = _vector(ob.get("velocity", [0.0, 0.0, 0.0]), pre + ".velocity", 3, "3 numbers in m/s")
        rad = _number(ob.get("radius", 0.05), pre + ".radius", minimum=0.0, allowed="radius >= 0 m")
        obstacles.append(ObstacleSpec(pos, vel, rad))

    raw_params = data.get("params", {})
    if not isinstance(raw_params, dict):
        raise InputError("params", "must be a table", "[params] with fields of Params")
    if "dt" in raw_params:
        raise InputError("params.dt", "set the step with the top-level dt", "remove params.dt")
    params = Params.from_mapping({**raw_params, "dt": dt})
    return Scenario(name, robot_name, duration, dt, q0, kind, displacement, tuple(obstacles), params)


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a built-in scenario by name or a scenario TOML file by path."""
    key = str(name_or_path)
    builtins = builtin_scenarios()
    if key in builtins:
        path = builtins[key]
    else:
        path = Path(key)
        if not path.is_file():
            raise InputError("scenario", f"unknown scenario {key!r}",
                             suggest(key, builtins) + ", or a path to a .toml file")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError("scenario", f"{path.name} is not valid TOML: {exc}", "TOML 1.0") from None
    except UnicodeDecodeError:
        raise InputError("scenario", f"{path.name} is not UTF-8 text", "a UTF-8 TOML file") from None
    return scenario_from_dict(data, source=str(path))
