"""Robot model: URDF into Pinocchio, control points and link segments from a robot spec, kinematics.

The control points and segments are data (:mod:`cobot_avoidance.robots`: one TOML file per built-in
robot). Each point is fixed in a frame of the model; here it becomes (joint index, offset in that
joint's frame). For the UR5, the paper's Fig. 1 (``docs/parameters.md``):

====  =====================================================================
O     base origin (world frame)
A     shoulder_pan joint origin
B     shoulder_lift joint origin
C     point (0, 0, a2) in the shoulder_lift frame, a2 = z of the elbow joint placement
C1    elbow joint origin
D     wrist_1 joint origin
E     wrist_2 joint origin
F     wrist_3 joint origin
G     end-effector frame origin (``tool0``)
====  =====================================================================

and the eight segments O–A (fixed base), A–B, B–C, C–C1, C1–D, D–E, E–F, F–G, each carried by
one joint (the joint whose frame moves it). Other robots: ``docs/robots.md``.
"""

from __future__ import annotations

import atexit
import functools
import warnings
from contextlib import ExitStack
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import InputError, suggest
from .layout import NJ_MAX
from .robots import RobotSpec, builtin_names, generic_spec, load_builtin, load_spec_file

#: The UR5's control points (``robots/ur5.toml``); other robots name theirs in ``Robot.point_names``.
CONTROL_POINTS = ("O", "A", "B", "C", "C1", "D", "E", "F", "G")

#: The UR5's segments (``robots/ur5.toml``): (name, proximal point index, distal point index, index
#: of the joint (1..6) that carries it; 0 is the fixed base). Other robots: ``Robot.segments``.
SEGMENT_TABLE = (
    ("O-A", 0, 1, 0),
    ("A-B", 1, 2, 1),
    ("B-C", 2, 3, 2),
    ("C-C1", 3, 4, 2),
    ("C1-D", 4, 5, 3),
    ("D-E", 5, 6, 4),
    ("E-F", 6, 7, 5),
    ("F-G", 7, 8, 6),
)

#: Most control points and segments a robot may have: the compiled kernel's NP_MAX and NS_MAX.
MAX_POINTS = 20
MAX_SEGMENTS = 20

# Files extracted from a zipped install stay on disk until the interpreter exits.
_extracted = ExitStack()
atexit.register(_extracted.close)


class GenericControlPointsWarning(UserWarning):
    """A URDF was loaded without a robot spec: its control points are one per joint origin, which
    need not lie on the links' axes (``docs/robots.md`` says how to write a spec file)."""


@functools.cache
def _package_urdf(filename: str) -> Path:
    """Path on disk of a URDF shipped in ``cobot_avoidance/urdf/``.

    Read through :mod:`importlib.resources`, so it works from a wheel as from the source tree. Pinocchio
    needs a real file: from a regular install this is the installed file itself; from a zipped package
    ``as_file`` extracts it once to a temporary file, removed at exit.
    """
    resource = resources.files(__package__) / "urdf" / filename
    return _extracted.enter_context(resources.as_file(resource))


def example_robot_data_share() -> Path:
    """Folder holding example-robot-data's ``robots/`` tree (it ships no Python module)."""
    candidates = [Path(pin.__file__).parents[4] / "share"]
    try:  # pragma: no cover - depends on the install layout
        import cmeel  # type: ignore

        candidates.append(Path(cmeel.__file__).parent.parent / "cmeel.prefix" / "share")
    except Exception:
        pass
    for c in candidates:
        if (c / "example-robot-data" / "robots").is_dir():
            return c
    raise FileNotFoundError(
        "example-robot-data's share folder was not found next to Pinocchio; "
        "install it with `pip install example-robot-data`"
    )


def builtin_urdfs() -> dict[str, Path]:
    """Built-in robot names and their URDF files."""
    return {name: load_builtin(name).urdf_path() for name in builtin_names()}


def resolve_robot(robot: str | Path, relative_to: Path | None = None) -> tuple[str, RobotSpec | None, Path]:
    """What a ``robot`` value names: (built-in name or resolved path, its spec, its URDF file).

    ``robot`` is a built-in name (:func:`~cobot_avoidance.robots.builtin_names`), a robot spec file
    (``.toml``) or a URDF file; a relative path is taken from ``relative_to`` when given. A bare URDF
    has no spec (``None``): :class:`Robot` then generates one.

    Raises:
        InputError: ``robot`` names nothing that exists.
    """
    key = str(robot)
    names = builtin_names()
    if key in names:
        spec = load_builtin(key)
        return key, spec, spec.urdf_path()
    path = Path(key).expanduser()
    if not path.is_absolute() and relative_to is not None:
        path = relative_to / path
    if not path.is_file():
        if path.suffix.lower() in (".urdf", ".toml") or path.parent != Path("."):
            raise InputError("robot", f"URDF file {key!r} does not exist" if path.suffix.lower() != ".toml"
                             else f"robot spec file {key!r} does not exist",
                             "a built-in name (" + ", ".join(names) + ") or an existing .urdf or .toml path")
        raise InputError("robot", f"unknown robot {key!r}", suggest(key, names) + ", or a path to a .urdf file")
    if path.suffix.lower() == ".toml":
        spec = load_spec_file(path)
        return str(path), spec, spec.urdf_path()
    return str(path), None, path


#: Pinocchio joint models of a bounded revolute joint (about x, y, z or an unaligned axis).
REVOLUTE_JOINTS = ("JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned")


def check_serial_revolute(model: "pin.Model", label: str) -> None:
    """Reject a model that is not a serial chain of 1 to :data:`~cobot_avoidance.layout.NJ_MAX`
    bounded revolute joints that can move.

    Raises :class:`InputError` (field ``robot``) naming the URDF ``label`` and the first offending
    joint: a prismatic (or other non-revolute) joint, a continuous joint (no position limits: the
    controller and the joint-limit checks need a range; declare it revolute with limits, e.g. ±2π
    as UR does), a joint that does not follow the one before it (a tree), a joint whose limits
    leave no range (upper <= lower, e.g. [0, 0] rad), or too many or no joints.
    """
    chain = f"a serial chain of 1 to {NJ_MAX} revolute joints; lock the others (a gripper's) in a robot spec file"
    for j in range(1, model.njoints):
        kind = model.joints[j].shortname()
        name = model.names[j]
        if kind.startswith("JointModelRUB") or "Unbounded" in kind:
            raise InputError("robot", f"{label}: joint {name!r} is continuous ({kind}), without position limits",
                             "revolute joints with <limit lower upper>, e.g. ±6.2832 rad")
        if kind not in REVOLUTE_JOINTS:
            raise InputError("robot", f"{label}: joint {name!r} is {kind}, not revolute", chain)
        if model.parents[j] != j - 1:
            raise InputError("robot", f"{label}: joint {name!r} hangs from {model.names[model.parents[j]]!r}, "
                             f"not from the joint before it ({model.names[j - 1]!r}): the chain branches", chain)
    if not 1 <= model.nv <= NJ_MAX or model.nq != model.nv:
        raise InputError("robot", f"{label} has nq = {model.nq}, nv = {model.nv}", chain)
    for j in range(1, model.njoints):
        lo, hi = float(model.lowerPositionLimit[j - 1]), float(model.upperPositionLimit[j - 1])
        if not hi > lo:
            raise InputError("robot", f"{label}: joint {model.names[j]!r} has limits [{lo:g}, {hi:g}] rad "
                             "and cannot move", "lower < upper for every joint")


def build_models(urdf: Path, lock: tuple[tuple[str, float], ...] = (), package_dirs: list | None = None,
                 geometry: bool = True, label: str | None = None, visual: bool = True):
    """Parse ``urdf`` into (model, collision model, visual model) and lock the ``lock`` joints.

    With ``geometry=False`` only the kinematic model is built (no meshes are read) and the two
    geometry models are ``None``; with ``visual=False`` the visual model is ``None`` (its meshes,
    often COLLADA, take most of the parsing time). Locked joints are fixed at their value with
    ``pin.buildReducedModel``; the geometries they carried move to the joint before them.
    """
    label = label or f"URDF {str(urdf)!r}"
    try:
        if geometry:
            dirs = [str(p) for p in (package_dirs or [])]
            model = pin.buildModelFromUrdf(str(urdf))
            collision = pin.buildGeomFromUrdf(model, str(urdf), pin.COLLISION, package_dirs=dirs)
            visual = pin.buildGeomFromUrdf(model, str(urdf), pin.VISUAL, package_dirs=dirs) if visual else None
        else:
            model, collision, visual = pin.buildModelFromUrdf(str(urdf)), None, None
    except Exception as exc:  # Pinocchio raises RuntimeError / ValueError with long messages
        raise InputError("robot", f"{label} could not be parsed: {str(exc).splitlines()[0]}",
                         "a valid URDF of a serial revolute arm") from None
    if not lock:
        return model, collision, visual
    q_ref = pin.neutral(model)
    ids = []
    for name, value in lock:
        if not model.existJointName(name):
            raise InputError("robot", f"{label}: lock names no joint {name!r}",
                             suggest(name, [model.names[j] for j in range(1, model.njoints)]))
        j = model.getJointId(name)
        q_ref[model.idx_qs[j]] = value
        ids.append(j)
    if geometry:
        geometries = [collision] if visual is None else [collision, visual]
        model, reduced = pin.buildReducedModel(model, geometries, ids, q_ref)
        collision, visual = reduced[0], (None if visual is None else reduced[1])
    else:
        model = pin.buildReducedModel(model, ids, q_ref)
    return model, collision, visual


def kinematic_model(robot: str | Path, relative_to: Path | None = None) -> tuple[str, RobotSpec | None, "pin.Model"]:
    """The checked kinematic model of a ``robot`` value, without reading meshes (for validation):
    (built-in name or resolved path, its spec or ``None`` for a bare URDF, the Pinocchio model)."""
    resolved, spec, urdf = resolve_robot(robot, relative_to)
    if not urdf.is_file():
        raise InputError("robot", f"URDF file {str(urdf)!r} does not exist", "an existing .urdf path")
    model, _, _ = build_models(urdf, spec.lock if spec else (), geometry=False, label=urdf.name)
    check_serial_revolute(model, urdf.name)
    return resolved, spec, model


@dataclass(frozen=True)
class Segment:
    """One link segment between two control points.

    Attributes:
        name: e.g. ``"C1-D"``.
        proximal: Index of the proximal control point (into ``Robot.point_names``).
        distal: Index of the distal control point.
        joint: Pinocchio joint index that carries the segment (0: the fixed base).
    """

    name: str
    proximal: int
    distal: int
    joint: int

    @property
    def movable(self) -> bool:
        return self.joint > 0


@dataclass
class Kinematics:
    """Kinematic quantities of one configuration, in the world frame, SI units.

    Attributes:
        q: Joint configuration, in [rad].
        points: (n_points, 3) control points (for the UR5: O…G), in [m].
        joint_origins: (nj, 3) joint frame origins (index 0 is the world origin), in [m].
        ee_position: (3,) end-effector position, in [m].
        ee_rotation: (3, 3) end-effector orientation R = [n s a].
        ee_jacobian: (6, nv) geometric Jacobian of the end-effector, world-aligned
            (rows: linear velocity, then angular velocity ω), eq. (2).
        joint_jacobians: (nj, 6, nv) world-aligned Jacobians of each joint frame.
    """

    q: np.ndarray
    points: np.ndarray
    joint_origins: np.ndarray
    ee_position: np.ndarray
    ee_rotation: np.ndarray
    ee_jacobian: np.ndarray
    joint_jacobians: np.ndarray


def resolve_points(model: "pin.Model", spec: RobotSpec, label: str) -> tuple[tuple[tuple[int, np.ndarray], ...],
                                                                              tuple[Segment, ...]]:
    """The spec's points as (joint index, offset in that joint's frame, in [m]) and its segments
    with point indices, checked against the model.

    Raises :class:`InputError` when a frame is missing, a segment's joint is beyond the chain, there
    are more than :data:`MAX_POINTS` points or :data:`MAX_SEGMENTS` segments, or a segment's ends
    are not rigid in the frame of the joint said to carry it (checked at random configurations).
    """
    frames = [f.name for f in model.frames]
    if len(spec.points) > MAX_POINTS or len(spec.segments) > MAX_SEGMENTS:
        raise InputError("robot", f"{label}: {len(spec.points)} points, {len(spec.segments)} segments",
                         f"at most {MAX_POINTS} points and {MAX_SEGMENTS} segments")
    specs = []
    for p in spec.points:
        if not model.existFrame(p.frame):
            raise InputError("robot", f"{label}: point {p.name!r}: frame {p.frame!r} is not in the model",
                             suggest(p.frame, frames))
        f = model.frames[model.getFrameId(p.frame)]
        specs.append((int(f.parentJoint), f.placement.act(np.asarray(p.offset, dtype=float))))
    index = {p.name: k for k, p in enumerate(spec.points)}
    segments = []
    for s in spec.segments:
        if s.joint >= model.njoints:
            raise InputError("robot", f"{label}: segment {s.name!r} is carried by joint {s.joint}",
                             f"0 (fixed base) to {model.njoints - 1}")
        segments.append(Segment(s.name, index[s.proximal], index[s.distal], s.joint))
    _check_rigid(model, specs, segments, label)
    return tuple(specs), tuple(segments)


def _check_rigid(model, specs, segments, label: str, samples: int = 4) -> None:
    """Each segment's ends keep their position in the carrying joint's frame at random q."""
    data = model.createData()
    rng = np.random.default_rng(0)
    lo = np.maximum(model.lowerPositionLimit, -np.pi)
    hi = np.minimum(model.upperPositionLimit, np.pi)
    local = []
    for _ in range(samples):
        pin.forwardKinematics(model, data, rng.uniform(lo, hi))
        pts = [data.oMi[j].act(off) for j, off in specs]
        local.append([[data.oMi[s.joint].actInv(pts[k]) for k in (s.proximal, s.distal)] for s in segments])
    local = np.array(local)  # (samples, segments, 2, 3)
    drift = np.abs(local - local[0]).max(axis=(0, 2, 3))
    for s, d in zip(segments, drift):
        if d > 1e-9:
            raise InputError("robot", f"{label}: segment {s.name!r} is not rigid in the frame of joint {s.joint} "
                             f"(its ends move by {d:.3g} m in it)", "both ends fixed in the carrying joint's frame")


class Robot:
    """A serial arm of 1 to 7 revolute joints, loaded from a URDF with its control points.

    Args:
        urdf: Path to the URDF file.
        package_dirs: Folders where ``package://`` mesh paths are resolved.
        ee_frame: Name of the end-effector frame (the paper's point G); a spec's ``ee_frame``
            replaces it.
        name: Display name.
        spec: Control points, segments, locked joints and default q₀
            (:class:`~cobot_avoidance.robots.RobotSpec`). Without one, a generic spec is made
            (one point per joint origin) and a :class:`GenericControlPointsWarning` is issued.

    Attributes:
        nv: Number of joints.
        lower_limit, upper_limit: Joint position limits from the URDF, in [rad].
        velocity_limit: Joint velocity limits from the URDF, in [rad/s].
        q0: The spec's default initial configuration, in [rad], or ``None``.
        point_names: Names of the control points, in order.
        point_specs: Each point as (joint index, offset in that joint's frame, in [m]).
        segments: The link segments (:class:`Segment`).

    The instance keeps a Pinocchio ``Data`` as a cache and is therefore not thread-safe; build one
    per thread.
    """

    def __init__(self, urdf: str | Path, package_dirs: list[str | Path] | None = None,
                 ee_frame: str = "tool0", name: str | None = None, spec: RobotSpec | None = None):
        urdf = Path(urdf)
        if not urdf.is_file():
            raise InputError("robot", f"URDF file {str(urdf)!r} does not exist",
                             "a built-in name (" + ", ".join(builtin_names()) + ") or an existing URDF path")
        if package_dirs is None:
            package_dirs = [example_robot_data_share(), urdf.parent]
        self.urdf = urdf
        self.name = name or (spec.name if spec else urdf.stem)
        label = f"URDF {str(urdf)!r}"
        self._visual_source = (urdf, spec.lock if spec else (), package_dirs, label)
        model, collision, _ = build_models(urdf, spec.lock if spec else (), package_dirs, label=label, visual=False)
        self._visual = None
        check_serial_revolute(model, label)
        ee_frame = spec.ee_frame if spec else ee_frame
        if not model.existFrame(ee_frame):
            raise InputError("ee_frame", f"frame {ee_frame!r} is not in {urdf.name}",
                             suggest(ee_frame, [f.name for f in model.frames]))
        self.ee_frame_id = model.getFrameId(ee_frame)
        if model.frames[self.ee_frame_id].parentJoint != model.njoints - 1:
            raise InputError("ee_frame", f"frame {ee_frame!r} is not carried by the last joint",
                             f"a frame fixed to {model.names[model.njoints - 1]!r}")
        if spec is None:
            spec = generic_spec([model.names[j] for j in range(1, model.njoints)], ee_frame, urdf, self.name)
            warnings.warn(f"robot: {urdf.name} has no robot spec: its control points are generic, one per joint "
                          "origin (write a spec file to place them on the links' axes; docs/robots.md)",
                          GenericControlPointsWarning, stacklevel=2)
        self.spec = spec
        self.model = model
        self.data = model.createData()
        self.collision_model = collision
        self.ee_frame = ee_frame
        self.nv = model.nv
        self.point_names = tuple(p.name for p in spec.points)
        self.point_specs, self.segments = resolve_points(model, spec, label)
        self.velocity_limit = np.array(model.velocityLimit, dtype=float)
        self.lower_limit = np.array(model.lowerPositionLimit, dtype=float)
        self.upper_limit = np.array(model.upperPositionLimit, dtype=float)
        self.q0 = None if spec.q0 is None else self._checked_q0(spec.q0, label)
        #: Per-joint acceleration and jerk limits, in [rad/s²] and [rad/s³] (``None``: not known).
        self.acceleration_limit = self._checked_limits(spec.qdd_max, "qdd_max", label)
        self.jerk_limit = self._checked_limits(spec.qddd_max, "qddd_max", label)

    @property
    def visual_model(self) -> "pin.GeometryModel":
        """The URDF's visual geometries (for the viewer), read on first use: their meshes take most
        of a URDF's parsing time and only a viewer needs them."""
        if self._visual is None:
            urdf, lock, package_dirs, label = self._visual_source
            self._visual = build_models(urdf, lock, package_dirs, label=label)[2]
        return self._visual

    def _checked_limits(self, values, key: str, label: str) -> np.ndarray | None:
        if values is None:
            return None
        if len(values) != self.nv:
            raise InputError("robot", f"{label}: {key} has {len(values)} values for {self.nv} joints",
                             "one limit per joint")
        return np.array(values, dtype=float)

    def _checked_q0(self, q0: tuple[float, ...], label: str) -> np.ndarray:
        q = np.array(q0, dtype=float)
        if q.shape != (self.nv,):
            raise InputError("robot", f"{label}: the spec's q0 has {q.size} angles", f"{self.nv}, the robot's nv")
        bad = np.flatnonzero((q < self.lower_limit - 1e-9) | (q > self.upper_limit + 1e-9))
        if bad.size:
            i = int(bad[0])
            raise InputError("robot", f"{label}: the spec's q0[{i}] = {q[i]:g} rad is outside the joint limits",
                             f"{self.lower_limit[i]:.4f} <= q0[{i}] <= {self.upper_limit[i]:.4f} rad")
        return q

    @classmethod
    def load(cls, robot: "str | Path | Robot" = "ur5") -> "Robot":
        """Load a built-in robot (:func:`~cobot_avoidance.robots.builtin_names`: ``"ur5"``,
        ``"ur5-paper"``, ``"ur3"``, ``"ur10"``, ``"ur5e"``, ``"panda"``), a robot spec file
        (``.toml``) or a URDF path (generic control points, with a warning)."""
        if isinstance(robot, Robot):
            return robot
        resolved, spec, urdf = resolve_robot(robot)
        if spec is None:
            return cls(urdf)
        return cls(urdf, name=spec.name, spec=spec)

    @property
    def segment_joints(self) -> np.ndarray:
        return np.array([s.joint for s in self.segments])

    @property
    def segment_endpoints(self) -> tuple[np.ndarray, np.ndarray]:
        """Indices of proximal and distal control points of each segment."""
        return (np.array([s.proximal for s in self.segments]), np.array([s.distal for s in self.segments]))

    def kinematics(self, q: np.ndarray) -> Kinematics:
        """Forward kinematics, control points and Jacobians at ``q`` (in [rad])."""
        model, data = self.model, self.data
        q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(model, data, q)  # also runs forward kinematics
        pin.updateFramePlacement(model, data, self.ee_frame_id)
        joint_origins = np.array([data.oMi[j].translation for j in range(model.njoints)])
        points = np.empty((len(self.point_specs), 3))
        for k, (j, off) in enumerate(self.point_specs):
            M = data.oMi[j]
            points[k] = M.translation + M.rotation @ off
        oMee = data.oMf[self.ee_frame_id]
        J_ee = pin.getFrameJacobian(model, data, self.ee_frame_id, pin.LOCAL_WORLD_ALIGNED)
        joint_jacobians = np.array(
            [pin.getJointJacobian(model, data, j, pin.LOCAL_WORLD_ALIGNED) for j in range(model.njoints)]
        )
        return Kinematics(
            q=q.copy(),
            points=points,
            joint_origins=joint_origins,
            ee_position=oMee.translation.copy(),
            ee_rotation=oMee.rotation.copy(),
            ee_jacobian=J_ee.copy(),
            joint_jacobians=joint_jacobians,
        )

    def ee_pose(self, q: np.ndarray) -> pin.SE3:
        """End-effector pose in the world frame at ``q``."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        return self.data.oMf[self.ee_frame_id].copy()


def point_jacobian(kin: Kinematics, joint: int, point: np.ndarray) -> np.ndarray:
    """Translational Jacobian J_0p (3×nv) of a point rigidly attached to ``joint`` (eq. 10).

    v_P = v_joint + ω_joint × (P − o_joint) = (J_v − [P − o]× J_ω) q̇, all world-aligned.
    """
    J = kin.joint_jacobians[joint]
    r = np.asarray(point, dtype=float) - kin.joint_origins[joint]
    return J[:3] - pin.skew(r) @ J[3:]
