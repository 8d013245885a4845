"""Scenarios: robot, initial configuration, task, obstacles and parameters of one run.

A scenario is read from a TOML file (Python's ``tomllib``); the built-in ones ship as TOML files in
this folder (``fixed-pose``, ``linear-path``). Every field is validated when the scenario is built,
and each error names its field (:class:`~cobot_avoidance.errors.InputError`). A scenario whose
recording would not fit in :data:`MAX_RECORDING_BYTES` is refused (:func:`recording_bytes`).

Values that are valid but unusual for a workcell (:data:`PLAUSIBLE`; typically a unit slip such as
``radius = 5`` meaning 5 cm) give an :class:`~cobot_avoidance.errors.ImplausibleValueWarning`
when a file is loaded; the ranges and their reasons are in ``docs/parameters.md``.
"""

from __future__ import annotations

import contextlib
import difflib
import os
import tomllib
import warnings
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..controller import OUT_SIZE, Mode
from ..errors import ImplausibleValueWarning, InputError, check_number, kind_of, suggest
from ..obstacles import FIXTURE_KIND, Box, Obstacles, box_set_of
from ..params import Params
from ..response import RobotResponse
from ..robot import kinematic_model
from ..robots import builtin_names
from ..tasks import TASK_KINDS
from ..tracks import BoxTrack, CapsuleTrack, HumanRecord, concat_capsules, obstacles_at
from .people import HumanSpec, human_from_mapping, humans_tracks

TOP_KEYS = ("name", "robot", "mode", "duration", "dt", "q0", "task", "obstacles", "point_clouds", "humans",
            "params", "robot_response", "world")
#: Keys of the ``[world]`` table: ``floor``, the height of the floor plane (table top), in [m].
WORLD_KEYS = ("floor",)
TASK_KEYS = ("kind", "displacement")
SHAPES = ("sphere", "capsule", "box")
#: The keys each obstacle shape takes (``shape`` selects one; ``"sphere"`` is the default).
OBSTACLE_KEYS = {
    "sphere": ("shape", "position", "velocity", "radius", "until", "fixture"),
    "capsule": ("shape", "a", "b", "radius", "velocity", "velocity_a", "velocity_b", "until", "fixture"),
    "box": ("shape", "position", "half_extents", "rpy", "velocity", "angular_velocity", "fixture"),
}

#: The keys of a ``[[point_clouds]]`` entry.
POINT_CLOUD_KEYS = ("file", "radius", "velocity", "voxel")


def builtin_scenarios() -> dict[str, Path]:
    """Built-in scenario names and their TOML files."""
    folder = resources.files(__package__)
    return {Path(str(p)).stem: Path(str(p)) for p in folder.iterdir() if str(p).endswith(".toml")}


@dataclass(frozen=True)
class ObstacleSpec:
    """One spherical obstacle moving at constant velocity.

    Attributes:
        position: Centre at t = 0, in [m].
        velocity: Constant velocity, in [m/s], until ``until``.
        radius: Radius, in [m].
        until: Time at which it stops, in [s] (``inf``: never).
    """

    position: np.ndarray
    velocity: np.ndarray
    radius: float
    kind: str = "sphere"
    until: float = float("inf")

    @property
    def ends(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(a, b, v_a, v_b) at t = 0, as a capsule with a = b."""
        return self.position, self.position, self.velocity, self.velocity


@dataclass(frozen=True)
class CapsuleSpec:
    """A capsule whose ends move at constant velocity (a limb, a tool, a bar).

    Attributes:
        a, b: Ends at t = 0, in [m].
        radius: Radius, in [m].
        velocity_a, velocity_b: The ends' velocities, in [m/s].
    """

    a: np.ndarray
    b: np.ndarray
    radius: float
    velocity_a: np.ndarray
    velocity_b: np.ndarray
    kind: str = "capsule"
    until: float = float("inf")

    @property
    def ends(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.a, self.b, self.velocity_a, self.velocity_b

    @property
    def position(self) -> np.ndarray:  # the first end, where reports need one point
        return self.a

    @property
    def velocity(self) -> np.ndarray:
        return self.velocity_a


@dataclass(frozen=True)
class BoxSpec:
    """An oriented box moving at constant linear and angular velocity (furniture, a fixture, a shelf).

    Attributes:
        position: Centre at t = 0, in [m].
        half_extents: Half sizes along the box's axes, in [m].
        rpy: Roll-pitch-yaw at t = 0, in [rad] (R = Rz Ry Rx).
        velocity: Velocity of the centre, in [m/s].
        angular_velocity: In [rad/s], world frame.
    """

    position: np.ndarray
    half_extents: np.ndarray
    rpy: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    kind: str = "box"

    @property
    def radius(self) -> float:  # the box's circumradius, where reports need a size
        return float(np.linalg.norm(self.half_extents))

    def shape(self) -> Box:
        return Box(self.position, self.half_extents, self.rpy, self.velocity, self.angular_velocity)


@dataclass(frozen=True, eq=False)
class PointCloudSpec:
    """A point cloud (``[[point_clouds]]``): P spheres of one radius, moving together.

    Attributes:
        positions: (P, 3) centres at t = 0, in [m] (after the entry's voxel downsampling, if any).
        velocity: (3,) the cloud's constant velocity, in [m/s].
        radius: The spheres' radius, in [m].
        source: The file it was read from (for messages).
    """

    positions: np.ndarray
    velocity: np.ndarray
    radius: float
    source: str = ""
    kind: str = "point"

    def __len__(self) -> int:
        return self.positions.shape[0]

    @property
    def moving(self) -> bool:
        return bool(np.any(self.velocity))

    def track(self, times: np.ndarray) -> CapsuleTrack:
        """The cloud's spheres at ``times`` [s]; a still cloud's are read-only views of its positions
        (no memory per step while the cloud is the scenario's only round obstacle)."""
        t = np.asarray(times, dtype=float)
        n, m = t.shape[0], len(self)
        if self.moving:
            a = self.positions[None] + t[:, None, None] * self.velocity[None, None, :]
        else:
            a = np.broadcast_to(self.positions, (n, m, 3))
        va = np.broadcast_to(self.velocity, (n, m, 3))
        return CapsuleTrack(a, a, va, va, np.broadcast_to(self.radius, (n, m)), (self.kind,) * m)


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
        robot_response: How the simulated robot follows its commands (``None``: exactly).
        humans: The people (:mod:`.people`): their limbs follow the spheres and capsules.
        floor: Height of the floor plane (z, world frame) the judge checks the arm against, in [m]
            (``[world] floor``, default 0: the plane the base stands on).
        point_clouds: Point clouds (:class:`PointCloudSpec`): their spheres follow the
            ``obstacles``' spheres and capsules, before the people's limbs.
    """

    name: str
    robot: str
    duration: float
    dt: float
    q0: np.ndarray
    task_kind: str = "hold"
    displacement: np.ndarray = field(default_factory=lambda: np.zeros(3))
    obstacles: tuple[ObstacleSpec | CapsuleSpec | BoxSpec, ...] = ()
    params: Params = field(default_factory=Params)
    mode: str = "I"
    robot_response: RobotResponse | None = None
    humans: tuple[HumanSpec, ...] = ()
    floor: float = 0.0
    point_clouds: tuple[PointCloudSpec, ...] = ()

    def __post_init__(self) -> None:
        # The size checks apply to every scenario, read from a file or generated (approach.py).
        dt = check_number(self.dt, "dt", minimum=0.0, strict=True, maximum=1.0, allowed="0 < dt <= 1 s")
        duration = check_number(self.duration, "duration", minimum=0.0, allowed="duration >= 0 s")
        check_run_size(duration, dt, recorded_obstacles(len(self.obstacles), self.point_clouds, len(self.humans)))

    @property
    def steps(self) -> int:
        """Number of control cycles, round(duration / dt)."""
        return int(round(self.duration / self.dt))

    def obstacles_at(self, t: float) -> Obstacles:
        """The obstacles at time ``t``, in [s]."""
        return obstacles_at(*self.tracks(np.array([float(t)])), 0)

    def tracks(self, times: np.ndarray) -> tuple[CapsuleTrack, BoxTrack]:
        """The scenario's obstacles at ``times`` [s]: spheres, capsules and the people's limbs (capsule
        track, in that order) and boxes."""
        caps, boxes = self._own_tracks(times)
        if not self.humans:
            return caps, boxes
        people, _ = humans_tracks(self.humans, np.asarray(times, dtype=float), caps.count)
        return concat_capsules([caps, *people], len(times)), boxes

    def people(self, times: np.ndarray) -> tuple[HumanRecord, ...]:
        """The scripted people's poses at ``times`` [s] (for the viewer), each with the indices of its
        capsules in :meth:`tracks`."""
        if not self.humans:
            return ()
        offset = sum(1 for o in self.obstacles if not isinstance(o, BoxSpec)) + sum(len(c) for c in self.point_clouds)
        return humans_tracks(self.humans, np.asarray(times, dtype=float), offset)[1]

    def _own_tracks(self, times: np.ndarray) -> tuple[CapsuleTrack, BoxTrack]:
        times = np.asarray(times, dtype=float)
        round_ = [o for o in self.obstacles if not isinstance(o, BoxSpec)]
        boxes = [o for o in self.obstacles if isinstance(o, BoxSpec)]
        if round_:
            a0, b0, va, vb = (np.array(x, dtype=float) for x in zip(*(o.ends for o in round_)))
            caps = CapsuleTrack.constant_velocity(times, a0, b0, va, vb, [o.radius for o in round_],
                                                  [o.kind for o in round_], [o.until for o in round_])
        else:
            caps = CapsuleTrack.empty(times.shape[0])
        box_track = (BoxTrack.constant_velocity(times, box_set_of([o.shape() for o in boxes]), [o.kind for o in boxes])
                     if boxes else BoxTrack.empty(times.shape[0]))
        if self.point_clouds:
            caps = concat_capsules([caps, *(c.track(times) for c in self.point_clouds)], times.shape[0])
        return caps, box_track


#: Largest accepted magnitudes: beyond them a value is a typing mistake, not a workcell.
MAX_POSITION = 100.0  # [m], any coordinate of an obstacle centre
MAX_SPEED = 100.0  # [m/s], an obstacle's speed
MAX_RADIUS = 10.0  # [m], an obstacle's radius
MAX_DISPLACEMENT = 10.0  # [m], the linear task's displacement
MAX_STEPS = 10_000_000
#: Most people in one scenario.
MAX_HUMANS = 8
#: Capsules of one person (:class:`~cobot_avoidance.humans.Human`'s limbs), for the memory estimate.
HUMAN_CAPSULES = 17
#: Largest recording a scenario may need (:func:`recording_bytes`), in bytes: 2 GiB.
MAX_RECORDING_BYTES = 2 * 1024**3


def recorded_obstacles(n_obstacles: int, clouds: tuple[PointCloudSpec, ...] = (), n_humans: int = 0) -> int:
    """The obstacle count :func:`recording_bytes` charges: every ``[[obstacles]]`` entry, every
    cloud's points and each person's capsules."""
    return int(n_obstacles) + sum(len(c) for c in clouds) + HUMAN_CAPSULES * int(n_humans)


def recording_bytes(steps: int, n_obstacles: int) -> int:
    """Peak memory of the arrays :func:`~cobot_avoidance.simulate.simulate` allocates, in bytes.

    Counted in 8-byte floats per step, from simulate(): the time axis (1), the desired positions
    and velocities (6), the result vectors (``OUT_SIZE``), q (6), the mesh distance (1), the 36
    columns copied out of the results for the trajectory (q̇ 6, end-effector position 3 and rotation
    9, r, a_v, d_o, clearance, pair obstacle, active link and its temporary, cycle time, P_r 3, P_o 3,
    d̂_o 3), the monitor's speed scale and gap (2), the reference time when it is scaled (1), the
    judge's contact record (9) and the obstacles' first ends (3 per obstacle; spheres
    share them as second ends, velocities and radii are views), plus one byte per flag. Before the
    loop, the obstacle ends and their temporary (6 per obstacle) coexist with the first 7 columns
    only; the peak is the larger of the two.
    """
    m = int(n_obstacles)
    during = 1 + 6 + OUT_SIZE + 6 + 1 + 36 + 2 + 1 + 9 + 3 * m
    before = 1 + 6 + 6 * m
    return int(steps) * (8 * max(during, before) + 1)


def check_run_size(duration: float, dt: float, n_obstacles: int | None = None) -> None:
    """Refuse a run of more than :data:`MAX_STEPS` steps or, when ``n_obstacles`` is given, one
    whose recording needs more than :data:`MAX_RECORDING_BYTES` (:func:`recording_bytes`).

    Raises :class:`InputError` on ``duration`` with the estimate and the longest duration that fits.
    """
    ratio = duration / dt
    if ratio > MAX_STEPS:
        raise InputError("duration", f"{duration:g} s at dt = {dt:g} s is more than {MAX_STEPS:g} steps",
                         f"duration/dt <= {MAX_STEPS:g}: a shorter duration or a larger dt")
    if n_obstacles is None:
        return
    steps = round(ratio)
    need = recording_bytes(steps, n_obstacles)
    if need > MAX_RECORDING_BYTES:
        fits = MAX_RECORDING_BYTES // recording_bytes(1, n_obstacles)
        plural = '' if n_obstacles == 1 else 's'
        raise InputError("duration", f"{duration:g} s at dt = {dt:g} s with {n_obstacles} obstacle{plural} "
                         "would record "
                         f"{steps:,} steps, about {need / 1024**3:.1f} GiB, above the "
                         f"{MAX_RECORDING_BYTES / 1024**3:g} GiB limit",
                         f"a shorter duration or a larger dt: at dt = {dt:g} s at most {fits * dt:.4g} s")


def _vector(value: Any, name: str, n: int, allowed: str, bound: float | None = None) -> np.ndarray:
    if not isinstance(value, list):
        raise InputError(name, f"must be an array of {n} numbers, got {kind_of(value)}", allowed)
    if len(value) != n:
        raise InputError(name, f"must have {n} entries, got {len(value)}", allowed)
    v = np.array([check_number(x, f"{name}[{i}]", allowed=allowed) for i, x in enumerate(value)])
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


def _robot_model(robot_name: Any, source: str) -> tuple[str, "pin.Model", np.ndarray | None]:
    """Resolve the ``robot`` field and parse its URDF kinematics (no meshes), with the spec's locked
    joints: (name or path, model, the robot's default q0 or ``None``)."""
    allowed = "a built-in name (" + ", ".join(builtin_names()) + "), a robot spec .toml or an existing .urdf path"
    if not isinstance(robot_name, str) or not robot_name:
        raise InputError("robot", f"must be a non-empty string, got {kind_of(robot_name)}", allowed)
    relative_to = None if source == "<dict>" else Path(source).parent
    try:
        with _quiet_stderr():
            resolved, spec, model = kinematic_model(robot_name, relative_to)
    except InputError as exc:
        if "could not be parsed" in exc.problem:
            raise InputError("robot", f"{Path(robot_name).name} is not a valid URDF", allowed) from None
        raise
    return resolved, model, None if spec is None or spec.q0 is None else np.array(spec.q0, dtype=float)


def _position(value: Any, name: str) -> np.ndarray:
    return _vector(value, name, 3, f"3 numbers in m, each within ±{MAX_POSITION:g}", MAX_POSITION)


def _velocity(value: Any, name: str) -> np.ndarray:
    v = _vector(value, name, 3, "3 numbers in m/s")
    speed = float(np.linalg.norm(v))
    if speed > MAX_SPEED:
        raise InputError(name, f"speed {speed:g} m/s is beyond {MAX_SPEED:g}", f"|velocity| <= {MAX_SPEED:g} m/s")
    return v


def _radius(value: Any, name: str) -> float:
    return check_number(value, name, minimum=0.0, maximum=MAX_RADIUS, allowed=f"0 <= radius <= {MAX_RADIUS:g} m")


def _until(ob: dict, pre: str) -> float:
    """The optional ``until`` key: the time the obstacle stops, in [s]."""
    if "until" not in ob:
        return float("inf")
    return check_number(ob["until"], pre + ".until", minimum=0.0, allowed="a time >= 0 s at which it stops")


def _kind(ob: dict, pre: str, shape: str) -> str:
    """The optional ``fixture`` key: ``true`` declares the obstacle part of the cell, not something that
    may be a person (kind ``"fixture:<shape>"``: the safe law's task does not yield to it, ``Params.task_yield``)."""
    fixture = ob.get("fixture", False)
    if not isinstance(fixture, bool):
        raise InputError(pre + ".fixture", f"must be true or false, got {kind_of(fixture)}",
                         "true (part of the cell, not a person) or false (default)")
    return f"{FIXTURE_KIND}:{shape}" if fixture else shape


def _obstacle(ob: Any, pre: str) -> ObstacleSpec | CapsuleSpec | BoxSpec:
    """One [[obstacles]] entry: ``shape = "sphere"`` (default), ``"capsule"`` or ``"box"``."""
    if not isinstance(ob, dict):
        raise InputError(pre, f"must be a table, got {kind_of(ob)}", "shape, position, velocity, radius, ...")
    shape = ob.get("shape", "sphere")
    if not isinstance(shape, str) or shape not in SHAPES:
        raise InputError(pre + ".shape", f"unknown shape {shape!r}", suggest(str(shape), SHAPES))
    _check_keys(ob, OBSTACLE_KEYS[shape], pre + ".")
    zero = [0.0, 0.0, 0.0]
    if shape == "sphere":
        if "position" not in ob:
            raise InputError(pre + ".position", "is missing", "3 numbers in m")
        return ObstacleSpec(_position(ob["position"], pre + ".position"),
                            _velocity(ob.get("velocity", zero), pre + ".velocity"),
                            _radius(ob.get("radius", 0.05), pre + ".radius"), kind=_kind(ob, pre, shape),
                            until=_until(ob, pre))
    if shape == "capsule":
        for key in ("a", "b", "radius"):
            if key not in ob:
                raise InputError(f"{pre}.{key}", "is missing", "a capsule needs a, b (3 numbers in m) and radius (m)")
        if "velocity" in ob and ("velocity_a" in ob or "velocity_b" in ob):
            raise InputError(pre + ".velocity", "is given with velocity_a/velocity_b",
                             "velocity (both ends) or velocity_a and velocity_b")
        va = _velocity(ob.get("velocity", ob.get("velocity_a", zero)), pre + ".velocity_a")
        vb = _velocity(ob["velocity_b"], pre + ".velocity_b") if "velocity_b" in ob else va
        return CapsuleSpec(_position(ob["a"], pre + ".a"), _position(ob["b"], pre + ".b"),
                           _radius(ob["radius"], pre + ".radius"), va, vb, kind=_kind(ob, pre, shape),
                           until=_until(ob, pre))
    if _kind(ob, pre, shape) == shape and "fixture" in ob:  # fixture = false on a box
        raise InputError(pre + ".fixture", "a box is always a fixture of the cell",
                         "true, or leave it out (a person is given as people, not as boxes)")
    for key in ("position", "half_extents"):
        if key not in ob:
            raise InputError(f"{pre}.{key}", "is missing", "a box needs position and half_extents (3 numbers in m)")
    half = _vector(ob["half_extents"], pre + ".half_extents", 3, f"3 numbers in m, each in (0, {MAX_RADIUS:g}]")
    for i, h in enumerate(half):
        if not 0.0 < h <= MAX_RADIUS:
            raise InputError(f"{pre}.half_extents[{i}]", f"must be in (0, {MAX_RADIUS:g}] m, got {h:g}",
                             f"half sizes > 0 m, at most {MAX_RADIUS:g} m")
    rpy = _vector(ob.get("rpy", zero), pre + ".rpy", 3, "roll, pitch, yaw in rad, each within ±2π", 2 * np.pi)
    w = _vector(ob.get("angular_velocity", zero), pre + ".angular_velocity", 3, "3 numbers in rad/s, each within ±100",
                100.0)
    return BoxSpec(_position(ob["position"], pre + ".position"), half, rpy,
                   _velocity(ob.get("velocity", zero), pre + ".velocity"), w)


def _world_floor(world: Any) -> float:
    """The ``[world]`` table's floor height, in [m] (0 without one)."""
    if not isinstance(world, dict):
        raise InputError("world", f"must be a table, got {kind_of(world)}", "[world] with floor = <height in m>")
    _check_keys(world, WORLD_KEYS, "world.")
    # Above z = 0 the floor would cut the robot's base and shoulder, which no command can lift: every
    # run would be judged floor_collided. The robot stands on the floor or on a table above it.
    return check_number(world.get("floor", 0.0), "world.floor", minimum=-10.0, maximum=0.0,
                        allowed="-10 <= floor <= 0 m, the floor plane's height (z) in the world frame, "
                                "at or below the robot's base plane z = 0")


def _point_clouds(raw: Any, source: str, duration: float, dt: float) -> tuple[PointCloudSpec, ...]:
    """The ``[[point_clouds]]`` entries: each a ``.npy`` file of (P, 3) points in m, relative to the
    scenario file, a radius (m), an optional velocity (m/s) and voxel (m); at most
    :data:`~cobot_avoidance.clouds.MAX_POINTS` points read in all."""
    if not isinstance(raw, list):
        raise InputError("point_clouds", f"must be an array of tables, got {kind_of(raw)}", "[[point_clouds]] entries")
    from ..clouds import MAX_POINTS, read_points, voxel_downsample

    out, budget = [], MAX_POINTS
    folder = Path(".") if source == "<dict>" else Path(source).parent
    for i, entry in enumerate(raw):
        pre = f"point_clouds[{i}]"
        if not isinstance(entry, dict):
            raise InputError(pre, f"must be a table, got {kind_of(entry)}", "file, radius, velocity, voxel")
        _check_keys(entry, POINT_CLOUD_KEYS, pre + ".")
        for key in ("file", "radius"):
            if key not in entry:
                raise InputError(f"{pre}.{key}", "is missing", "a cloud needs file (a .npy of (P, 3) points in m) "
                                 "and radius (m)")
        if not isinstance(entry["file"], str) or not entry["file"]:
            raise InputError(pre + ".file", f"must be a file name, got {kind_of(entry['file'])}",
                             "a .npy file of (P, 3) points in m, relative to the scenario file")
        path = folder / Path(entry["file"]).expanduser()
        points = read_points(path, pre + ".file", budget)
        budget -= points.shape[0]
        far = np.abs(points).max(axis=1) > MAX_POSITION if points.size else np.zeros(0, dtype=bool)
        if far.any():
            k = int(np.argmax(far))
            raise InputError(pre + ".file", f"{path.name} row {k} is beyond ±{MAX_POSITION:g} m",
                             f"points in m, each coordinate within ±{MAX_POSITION:g}")
        radius = _radius(entry["radius"], pre + ".radius")
        velocity = _velocity(entry.get("velocity", [0.0, 0.0, 0.0]), pre + ".velocity")
        if "voxel" in entry:
            voxel = check_number(entry["voxel"], pre + ".voxel", minimum=0.0, strict=True, maximum=MAX_RADIUS,
                                 allowed=f"0 < voxel <= {MAX_RADIUS:g} m")
            try:
                points, _ = voxel_downsample(points, voxel)
            except InputError as e:
                raise InputError(pre + "." + e.field, e.problem, e.allowed) from None
            # Each point lies in its voxel, within the voxel's diagonal voxel·√3 of the centroid that
            # replaces it: the sphere grows by that much so it still holds every point it stands for.
            radius += voxel * np.sqrt(3.0)
        out.append(PointCloudSpec(points, velocity, radius, str(path)))
        check_run_size(duration, dt, recorded_obstacles(0, tuple(out)))
    return tuple(out)


def scenario_from_dict(data: dict[str, Any], source: str = "<dict>", preset: str | None = None) -> Scenario:
    """Validate a parsed TOML mapping and build the :class:`Scenario`.

    Args:
        data: The parsed document.
        source: Its file (relative URDF paths are resolved beside it), or ``"<dict>"``.
        preset: Replaces the ``[params]`` table's ``preset`` (e.g. ``--preset safe``); the table's
            other fields still apply on top of it, and ``dt`` stays the scenario's.

    Values outside :data:`PLAUSIBLE` ranges give an :class:`ImplausibleValueWarning` each, once the
    scenario is valid.
    """
    if not isinstance(data, dict):
        raise InputError("scenario", "must be a table", "a TOML document")
    _check_keys(data, TOP_KEYS, "")
    for key in ("name", "robot", "duration", "dt"):
        if key not in data:
            raise InputError(key, "is missing", f"required keys: name, robot, duration, dt (in {source})")
    name = data["name"]
    if not isinstance(name, str) or not name.strip() or "\n" in name:
        raise InputError("name", f"must be a non-empty one-line string, got {kind_of(name)}", "e.g. name = \"my-case\"")
    robot_name, model, default_q0 = _robot_model(data["robot"], source)
    mode_raw = data.get("mode", "I")
    if not isinstance(mode_raw, str):
        raise InputError("mode", f"must be a string, got {kind_of(mode_raw)}", "one of: I, II, III")
    mode = Mode.parse(mode_raw).value
    dt = check_number(data["dt"], "dt", minimum=0.0, strict=True, maximum=1.0, allowed="0 < dt <= 1 s")
    duration = check_number(data["duration"], "duration", minimum=dt, allowed=f"dt = {dt:g} s <= duration")
    check_run_size(duration, dt)  # the step count now; the recording's size once the obstacles are known
    nv = model.nv
    if "q0" not in data and default_q0 is None:
        raise InputError("q0", "is missing", f"{nv} joint angles in rad: {robot_name} has no default q0")
    q0 = _vector(data["q0"], "q0", nv, f"{nv} joint angles in rad, the robot's nv") if "q0" in data else default_q0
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
        raise InputError("task.displacement", "is only meaningful for kind = \"linear\"",
                         "remove it or set kind = \"linear\"")

    obstacles_raw = data.get("obstacles", [])
    if not isinstance(obstacles_raw, list):
        raise InputError("obstacles", f"must be an array of tables, got {kind_of(obstacles_raw)}",
                         "[[obstacles]] entries")
    obstacles = tuple(_obstacle(ob, f"obstacles[{i}]") for i, ob in enumerate(obstacles_raw))
    clouds = _point_clouds(data.get("point_clouds", []), source, duration, dt)
    humans_raw = data.get("humans", [])
    if not isinstance(humans_raw, list):
        raise InputError("humans", f"must be an array of tables, got {kind_of(humans_raw)}", "[[humans]] entries")
    if len(humans_raw) > MAX_HUMANS:
        raise InputError("humans", f"{len(humans_raw)} people", f"at most {MAX_HUMANS}")
    check_run_size(duration, dt, recorded_obstacles(len(obstacles), clouds, len(humans_raw)))
    humans = tuple(human_from_mapping(h, f"humans[{i}]", source) for i, h in enumerate(humans_raw))

    raw_params = data.get("params", {})
    if not isinstance(raw_params, dict):
        raise InputError("params", f"must be a table, got {kind_of(raw_params)}", "[params] with fields of Params")
    if "dt" in raw_params:
        raise InputError("params.dt", "set the step with the top-level dt", "remove params.dt")
    if preset is not None:
        raw_params = {**raw_params, "preset": preset}
    params = Params.from_mapping({**raw_params, "dt": dt})
    floor = _world_floor(data.get("world", {}))
    if params.floor_height is not None and "floor_height" not in raw_params:  # the law's floor is the world's
        params = replace(params, floor_height=floor)
    response = None if "robot_response" not in data else RobotResponse.from_mapping(data["robot_response"])
    scenario = Scenario(name, robot_name, duration, dt, q0, kind, displacement, obstacles, params, mode, response,
                        humans, floor, clouds)
    for message in plausibility_warnings(scenario):
        warnings.warn(message, ImplausibleValueWarning, stacklevel=2)
    return scenario


#: Ranges outside which a valid value is unusual for a UR5 workcell (often a unit slip, cm typed
#: as m); each is explained in docs/parameters.md. Values beyond them only give a warning.
PLAUSIBLE = {
    "obstacle_radius": 0.5,  # [m] above it: larger than a torso (hand 0.05 m, fingertip 0.01 m)
    "box_half_extent": 2.0,  # [m] a box (table, shelf) larger than 4 m across
    "obstacle_speed": 2.0,  # [m/s] above it: faster than a hand (ISO 13855 uses 1.6 and 2 m/s)
    "obstacle_reach": 2.0,  # [m] a path that stays farther from the base never meets a UR5 (reach 0.85 m)
    "duration": 600.0,  # [s] above it: longer than 10 min (the paper's runs last 2 s and 5 s)
    "dt": (1e-5, 0.01),  # [s] UR control periods: e-Series 2 ms, CB3 8 ms; the paper 1 ms
    "displacement": 1.7,  # [m] the UR5's workspace is about 1.7 m across (reach 0.85 m)
}


def _closest_to_base(ob: ObstacleSpec, duration: float) -> float:
    """Smallest distance of the obstacle's centre from the base origin over [0, duration], in [m]."""
    v2 = float(ob.velocity @ ob.velocity)
    t = 0.0 if v2 == 0.0 else min(max(-float(ob.position @ ob.velocity) / v2, 0.0), duration)
    return float(np.linalg.norm(ob.position + t * ob.velocity))


def plausibility_warnings(scenario: Scenario) -> list[str]:
    """One message per value outside :data:`PLAUSIBLE`: field, value with its SI unit, typical range."""
    out = []
    for i, ob in enumerate(scenario.obstacles):
        pre = f"obstacles[{i}]"
        if isinstance(ob, BoxSpec):
            if float(ob.half_extents.max()) > PLAUSIBLE["box_half_extent"]:
                out.append(f"{pre}.half_extents: {float(ob.half_extents.max()):g} m is unusually large for a box in a "
                           f"workcell (typical up to {PLAUSIBLE['box_half_extent']:g} m; units are SI: m)")
        elif ob.radius > PLAUSIBLE["obstacle_radius"]:
            out.append(f"{pre}.radius: {ob.radius:g} m is unusually large for an obstacle "
                       f"(typical 0.01-{PLAUSIBLE['obstacle_radius']:g} m; units are SI: m)")
        speed = float(np.linalg.norm(ob.velocity))
        if speed > PLAUSIBLE["obstacle_speed"]:
            out.append(f"{pre}.velocity: {speed:g} m/s is unusually fast for an obstacle "
                       f"(typical 0-{PLAUSIBLE['obstacle_speed']:g} m/s, a hand's speed; units are SI: m/s)")
        closest = _closest_to_base(ob, scenario.duration)
        if closest > PLAUSIBLE["obstacle_reach"]:
            out.append(f"{pre}.position: the obstacle stays {closest:g} m or more from the robot's base, too far to "
                       f"meet the arm (typical within {PLAUSIBLE['obstacle_reach']:g} m, the UR5 reaches 0.85 m; "
                       "units are SI: m)")
    for i, cloud in enumerate(scenario.point_clouds):
        pre = f"point_clouds[{i}]"
        if cloud.radius > PLAUSIBLE["obstacle_radius"]:
            out.append(f"{pre}.radius: {cloud.radius:g} m is unusually large for a cloud's points "
                       f"(typical 0.005-0.05 m; units are SI: m)")
        speed = float(np.linalg.norm(cloud.velocity))
        if speed > PLAUSIBLE["obstacle_speed"]:
            out.append(f"{pre}.velocity: {speed:g} m/s is unusually fast for an obstacle "
                       f"(typical 0-{PLAUSIBLE['obstacle_speed']:g} m/s, a hand's speed; units are SI: m/s)")
        if len(cloud) and float(np.linalg.norm(cloud.positions, axis=1).min()) > PLAUSIBLE["obstacle_reach"] \
                and not cloud.moving:
            out.append(f"{pre}.file: every point is more than {PLAUSIBLE['obstacle_reach']:g} m from the robot's "
                       "base, too far to meet the arm (units are SI: m; a camera's points in its own frame?)")
    if scenario.duration > PLAUSIBLE["duration"]:
        out.append(f"duration: {scenario.duration:g} s is unusually long for a scenario "
                   f"(typical 1-{PLAUSIBLE['duration']:g} s; units are SI: s)")
    lo, hi = PLAUSIBLE["dt"]
    if not lo <= scenario.dt <= hi:
        out.append(f"dt: {scenario.dt:g} s is unusually {'small' if scenario.dt < lo else 'large'} for a control "
                   f"period (typical {lo:g}-{hi:g} s: UR e-Series 0.002 s, CB3 0.008 s; units are SI: s)")
    if scenario.task_kind == "linear":
        length = float(np.linalg.norm(scenario.displacement))
        if length > PLAUSIBLE["displacement"]:
            out.append(f"task.displacement: {length:g} m is unusually long for an end-effector path "
                       f"(typical up to {PLAUSIBLE['displacement']:g} m, the UR5's workspace; units are SI: m)")
    return out


def _scenario_path(key: str) -> Path:
    """The file of a built-in name or a path; InputError when there is none."""
    builtins = builtin_scenarios()
    if key in builtins:
        return builtins[key]
    path = Path(key).expanduser()
    if path.is_file():
        return path
    names = "a built-in name (" + ", ".join(sorted(builtins)) + ") or an existing .toml file"
    where = path.resolve()
    if path.is_dir():
        raise InputError("scenario", f"{where} is a directory", names)
    if path.parent == Path(".") and not path.suffix:  # a bare name: most likely a built-in mistyped
        raise InputError("scenario", f"unknown scenario {key!r}: no built-in of that name and no file {where}",
                         suggest(key, builtins) + ", or a path to a .toml file")
    close = difflib.get_close_matches(path.stem, builtins, n=1) if path.parent == Path(".") else []
    hint = (f"did you mean '{close[0]}'? " if close else "") + names
    raise InputError("scenario", f"file {where} does not exist", hint)


def load_scenario(name_or_path: str | Path, preset: str | None = None) -> Scenario:
    """Load a built-in scenario by name or a scenario TOML file by path.

    ``preset`` replaces the file's ``[params] preset`` (see :func:`scenario_from_dict`).
    """
    path = _scenario_path(str(name_or_path))
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError("scenario", f"{path.name} is not valid TOML: {exc}", "TOML 1.0") from None
    except UnicodeDecodeError:
        raise InputError("scenario", f"{path.name} is not UTF-8 text", "a UTF-8 TOML file") from None
    except RecursionError:  # tomllib recurses once per nesting level
        raise InputError("scenario", f"{path.name} nests arrays or tables too deeply to be read",
                         "the nesting of the scenario format: tables holding arrays of numbers") from None
    return scenario_from_dict(data, source=str(path), preset=preset)
