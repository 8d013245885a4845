"""Scenarios: robot, initial configuration, task, obstacles and parameters of one run.

A scenario is read from a TOML file (Python's ``tomllib``); the built-in ones ship as TOML files in
this folder (``fixed-pose``, ``linear-path``). Every field is validated when the scenario is built,
and each error names its field (:class:`~cobot_avoidance.errors.InputError`).
"""

from __future__ import annotations

import contextlib
import math
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

import pinocchio as pin

from ..controller import Mode
from ..errors import InputError, kind_of, suggest
from ..geometry import Obstacles
from ..params import Params
from ..robot import builtin_urdfs
from ..tasks import TASK_KINDS

TOP_KEYS = ("name", "robot", "mode", "duration", "dt", "q0", "task", "obstacles", "params")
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
        mode: Perturbation mode ``"I"``, ``"II"`` or ``"III"`` used when the caller gives none.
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
    mode: str = "I"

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


#: Largest accepted magnitudes: beyond them a value is a typing mistake, not a workcell.
MAX_POSITION = 100.0  # [m], any coordinate of an obstacle centre
MAX_SPEED = 100.0  # [m/s], an obstacle's speed
MAX_RADIUS = 10.0  # [m], an obstacle's radius
MAX_DISPLACEMENT = 10.0  # [m], the linear task's displacement
MAX_STEPS = 10_000_000


def _number(value: Any, name: str, *, minimum: float | None = None, strict: bool = False,
            maximum: float | None = None, allowed: str = "a finite number") -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(name, f"must be a number, got {kind_of(value)}", allowed)
    try:
        value = float(value)
    except OverflowError:
        raise InputError(name, "is too large", allowed) from None
    if not math.isfinite(value):
        raise InputError(name, f"must be finite, got {value}", allowed)
    if minimum is not None and (value <= minimum if strict else value < minimum):
        raise InputError(name, f"must be {'>' if strict else '>='} {minimum:g}, got {value:g}", allowed)
    if maximum is not None and value > maximum:
        raise InputError(name, f"must be <= {maximum:g}, got {value:g}", allowed)
    return value


def _vector(value: Any, name: str, n: int, allowed: str, bound: float | None = None) -> np.ndarray:
    if not isinstance(value, list):
        raise InputError(name, f"must be an array of {n} numbers, got {kind_of(value)}", allowed)
    if len(value) != n:
        raise InputError(name, f"must have {n} entries, got {len(value)}", allowed)
    v = np.array([_number(x, f"{name}[{i}]", allowed=allowed) for i, x in enumerate(value)])
    if bound is not None:
        for i, x in enumerate(v):
            if abs(x) > bound:
                raise InputError(f"{name}[{i}]", f"|{x:g}| is beyond {bound:g}", allowed)
    return v


def _check_keys(table: dict, valid: tuple[str, ...], prefix: str) -> None:
    for key in table:
        if key not in valid:
            raise InputError(f"{prefix}{key}", "unknown key", suggest(key, valid))


@contextlib.contextmanager
def _quiet_stderr():
    """Silence what C++ (urdfdom) prints on file descriptor 2 while parsing a user's file."""
    try:
        fd = os.dup(2)
    except OSError:  # pragma: no cover - no stderr at all
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            yield
    finally:
        os.dup2(fd, 2)
        os.close(fd)


def _robot_model(robot_name: Any, source: str) -> tuple[str, "pin.Model"]:
    """Resolve the ``robot`` field and parse its URDF kinematics (no meshes): (name or path, model)."""
    allowed = "a built-in name (" + ", ".join(sorted(builtin_urdfs())) + ") or an existing .urdf path"
    if not isinstance(robot_name, str) or not robot_name:
        raise InputError("robot", f"must be a non-empty string, got {kind_of(robot_name)}", allowed)
    builtins = builtin_urdfs()
    if robot_name in builtins:
        path = builtins[robot_name]
        resolved = robot_name
    else:
        path = Path(robot_name)
        if not path.is_absolute() and source != "<dict>":
            path = Path(source).parent / path
        if not path.is_file():
            hint = suggest(robot_name, builtins) + ", or an existing .urdf path"
            raise InputError("robot", f"no such robot or URDF file {robot_name!r}", hint)
        resolved = str(path)
    try:
        with _quiet_stderr():
            model = pin.buildModelFromUrdf(str(path))
    except Exception:  # noqa: BLE001 - urdfdom raises ValueError/RuntimeError with C++ text
        raise InputError("robot", f"{path.name} is not a valid URDF", allowed) from None
    if model.nq != 6 or model.nv != 6 or model.njoints != 7:
        raise InputError("robot", f"{path.name} has nq = {model.nq}, nv = {model.nv}",
                         "a serial chain of six revolute joints (UR family)")
    return resolved, model


def scenario_from_dict(data: dict[str, Any], source: str = "<dict>") -> Scenario:
    """Validate a parsed TOML mapping and build the :class:`Scenario`."""
    if not isinstance(data, dict):
        raise InputError("scenario", "must be a table", "a TOML document")
    _check_keys(data, TOP_KEYS, "")
    for key in ("name", "robot", "duration", "dt", "q0"):
        if key not in data:
            raise InputError(key, "is missing", f"required keys: name, robot, duration, dt, q0 (in {source})")
    name = data["name"]
    if not isinstance(name, str) or not name.strip() or "\n" in name:
        raise InputError("name", f"must be a non-empty one-line string, got {kind_of(name)}", "e.g. name = \"my-case\"")
    robot_name, model = _robot_model(data["robot"], source)
    mode_raw = data.get("mode", "I")
    if not isinstance(mode_raw, str):
        raise InputError("mode", f"must be a string, got {kind_of(mode_raw)}", "one of: I, II, III")
    mode = Mode.parse(mode_raw).value
    dt = _number(data["dt"], "dt", minimum=0.0, strict=True, maximum=1.0, allowed="0 < dt <= 1 s")
    duration = _number(data["duration"], "duration", minimum=dt, allowed=f"dt = {dt:g} s <= duration")
    if duration / dt > MAX_STEPS:
        raise InputError("duration", f"{duration:g} s at dt = {dt:g} s is more than {MAX_STEPS:g} steps",
                         f"duration/dt <= {MAX_STEPS:g}")
    nv = model.nv
    q0 = _vector(data["q0"], "q0", nv, f"{nv} joint angles in rad, the robot's nv")
    lo, hi = np.asarray(model.lowerPositionLimit), np.asarray(model.upperPositionLimit)
    for i, (x, a, b) in enumerate(zip(q0, lo, hi)):
        if not a - 1e-9 <= x <= b + 1e-9:
            raise InputError(f"q0[{i}]", f"{x:g} rad is outside the joint limits", f"{a:.4f} <= q0[{i}] <= {b:.4f} rad")

    task = data.get("task", {"kind": "hold"})
    if not isinstance(task, dict):
        raise InputError("task", f"must be a table, got {kind_of(task)}", "[task] with kind = \"hold\" or \"linear\"")
    _check_keys(task, TASK_KEYS, "task.")
    kind = task.get("kind", "hold")
    if not isinstance(kind, str):
        raise InputError("task.kind", f"must be a string, got {kind_of(kind)}", "one of: " + ", ".join(TASK_KINDS))
    if kind not in TASK_KINDS:
        raise InputError("task.kind", f"unknown task kind {kind!r}", suggest(kind, TASK_KINDS))
    displacement = np.zeros(3)
    if kind == "linear":
        if "displacement" not in task:
            raise InputError("task.displacement", "is missing", "3 numbers in m, required for kind = \"linear\"")
        displacement = _vector(task["displacement"], "task.displacement", 3,
                               f"3 numbers in m, each within ±{MAX_DISPLACEMENT:g}", MAX_DISPLACEMENT)
    elif "displacement" in task:
        raise InputError("task.displacement", "is only meaningful for kind = \"linear\"", "remove it or set kind = \"linear\"")

    obstacles_raw = data.get("obstacles", [])
    if not isinstance(obstacles_raw, list):
        raise InputError("obstacles", f"must be an array of tables, got {kind_of(obstacles_raw)}", "[[obstacles]] entries")
    obstacles = []
    for i, ob in enumerate(obstacles_raw):
        pre = f"obstacles[{i}]"
        if not isinstance(ob, dict):
            raise InputError(pre, f"must be a table, got {kind_of(ob)}", "position, velocity, radius")
        _check_keys(ob, OBSTACLE_KEYS, pre + ".")
        if "position" not in ob:
            raise InputError(pre + ".position", "is missing", "3 numbers in m")
        pos = _vector(ob["position"], pre + ".position", 3, f"3 numbers in m, each within ±{MAX_POSITION:g}",
                      MAX_POSITION)
        vel = _vector(ob.get("velocity", [0.0, 0.0, 0.0]), pre + ".velocity", 3, "3 numbers in m/s")
        speed = float(np.linalg.norm(vel))
        if speed > MAX_SPEED:
            raise InputError(pre + ".velocity", f"speed {speed:g} m/s is beyond {MAX_SPEED:g}",
                             f"|velocity| <= {MAX_SPEED:g} m/s")
        rad = _number(ob.get("radius", 0.05), pre + ".radius", minimum=0.0, maximum=MAX_RADIUS,
                      allowed=f"0 <= radius <= {MAX_RADIUS:g} m")
        obstacles.append(ObstacleSpec(pos, vel, rad))

    raw_params = data.get("params", {})
    if not isinstance(raw_params, dict):
        raise InputError("params", f"must be a table, got {kind_of(raw_params)}", "[params] with fields of Params")
    if "dt" in raw_params:
        raise InputError("params.dt", "set the step with the top-level dt", "remove params.dt")
    params = Params.from_mapping({**raw_params, "dt": dt})
    return Scenario(name, robot_name, duration, dt, q0, kind, displacement, tuple(obstacles), params, mode)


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
