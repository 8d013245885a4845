"""The meshcat scene of a run: its objects, loaded once, and the sinks that place them per frame.

What is drawn (world frame, SI units):

* the robot, through Pinocchio's :class:`~pinocchio.visualize.MeshcatVisualizer` (URDF visual meshes
  live; the collision meshes in recordings, which keeps a file at about 1.6 MB instead of 10 MB);
* each link segment's safety capsule of the current radius r (Fig. 3), built from a unit cylinder
  and two unit spheres whose transforms and scales change per frame, so the caps stay round and
  no mesh is ever re-sent; coloured by the activation a_v of eq. (13): ``INACTIVE_COLOR`` when
  the segment receives no repulsion, then ``ACTIVE_COLORS`` from a_v ≤ ¼ to a_v = 1;
* the obstacles: spheres (a = b all along) as translucent unit spheres scaled to their radius
  (``OBSTACLE_COLOR``); capsules of any length and orientation as a unit cylinder and two unit
  spheres, like the safety capsules, in the colour of their kind (``CAPSULE_COLOR`` for tools and
  bars, ``LIMB_COLOR`` for a person's limbs, these only when asked); the radius is the step's;
* the boxes as unit cubes scaled to their size along their own axes, with their edges
  (``BOX_COLOR``, ``BOX_EDGE_COLOR``);
* the people: example-robot-data's human model, one mesh object per visual geometry sent once
  (simplified: :mod:`.people`), placed per frame at base · oMg (``HUMAN_COLOR``);
* the end-effector trail (the path travelled so far) and the desired path with a marker at the
  current desired position;
* the repulsive vector of the active pair: an arrow at P_r along d̂_o, of length
  a_v · ``ARROW_LENGTH`` (the direction and the activation of eq. 11, not the speed v_rep).

Meshcat 0.3.2 caveats handled here: its ``set_property`` cannot change a material colour, so each
capsule part carries one child per colour level and only the visibility is switched;
``MeshcatVisualizer.setCameraPreset`` fails, so the camera's properties are set directly; the
orbit controls always look at the origin, so the whole scene is shifted to put the robot there.
"""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..robot import Robot
from ._meshcat import geometry as mg
from ._meshcat import umsgpack
from .frames import (CAPSULE_PARTS, UNIT_CUBE_EDGES, Contents, Frame, arrow_placements, box_placement,
                     capsule_placements, homogeneous, obstacle_placement, trail_piece)
from .people import human_model, simplified_mesh
from .style import (ACTIVE_COLORS, ACTIVE_OPACITY, ARROW_COLOR, ARROW_HEAD, BOX_COLOR, BOX_EDGE_COLOR, BOX_OPACITY,
                    CAMERA_OFFSET, CAPSULE_COLOR, CAPSULE_OPACITY, DESIRED_COLOR, HUMAN_COLOR, INACTIVE_COLOR,
                    INACTIVE_OPACITY, LIMB_COLOR, LIMB_OPACITY, OBSTACLE_COLOR, OBSTACLE_OPACITY, ROBOT_COLOR,
                    TRAIL_COLOR)

ROOT = "cobot"


# --------------------------------------------------------------------------------------------
# Sinks: where placements go (a live viewer, or one frame of a recorded animation)
# --------------------------------------------------------------------------------------------

class LiveSink:
    """Sends placements to a meshcat visualizer, skipping those that did not change."""

    def __init__(self, vis) -> None:
        self.vis = vis
        self._last: dict[str, object] = {}

    def place(self, path: str, position, rotation, scale=None) -> None:
        T = homogeneous(position, rotation, scale)
        last = self._last.get(path)
        if isinstance(last, np.ndarray) and np.array_equal(last, T):
            return
        self._last[path] = T
        self.vis[path].set_transform(T)

    def visible(self, path: str, flag: bool) -> None:
        flag = bool(flag)
        key = path + "#visible"
        if self._last.get(key) is flag:
            return
        self._last[key] = flag
        self.vis[path].set_property("visible", flag)

    def forget(self) -> None:
        self._last.clear()


class AnimationSink:
    """Writes placements as keyframes of a meshcat animation (position, quaternion, scale, visible).

    Boolean ``visible`` tracks get a key only where the value changes; they are discrete.
    """

    def __init__(self, animation, vis) -> None:
        self.animation = animation
        self.vis = vis
        self.frame = 0
        self._visible: dict[str, bool] = {}

    def _clip(self, path: str):
        return self.animation.at_frame(self.vis, self.frame)[path].get_clip()

    def place(self, path: str, position, rotation, scale=None) -> None:
        clip = self._clip(path)
        x, y, z, w = pin.Quaternion(np.asarray(rotation, dtype=float)).coeffs()
        clip.set_property(self.frame, "position", "vector3", [float(v) for v in position])
        clip.set_property(self.frame, "quaternion", "quaternion", [float(x), float(y), float(z), float(w)])
        if scale is not None:
            clip.set_property(self.frame, "scale", "vector3", [float(v) for v in scale])

    def visible(self, path: str, flag: bool) -> None:
        flag = bool(flag)
        if self._visible.get(path) is flag:
            return
        self._visible[path] = flag
        self._clip(path).set_property(self.frame, "visible", "boolean", flag)


# --------------------------------------------------------------------------------------------
# Objects
# --------------------------------------------------------------------------------------------

def _material(color: int, opacity: float = 1.0):
    return mg.MeshLambertMaterial(color=color, opacity=opacity, transparent=opacity < 1.0,
                                  depthWrite=opacity >= 1.0)


def stl_with_normals(data: bytes) -> bytes:
    """A binary STL with its facet normals recomputed from the vertices.

    The UR5 collision meshes of example-robot-data store zero normals, which three.js keeps and
    lights as black.
    """
    if len(data) < 84:
        return data
    n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
    if len(data) != 84 + 50 * n:  # ASCII STL: three.js computes normals itself
        return data
    dtype = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attr", "<u2")])
    tri = np.frombuffer(data, dtype=dtype, count=n, offset=84).copy()
    v = tri["vertices"].astype(float)
    nrm = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    length = np.linalg.norm(nrm, axis=1, keepdims=True)
    tri["normal"] = np.where(length > 0, nrm / np.where(length > 0, length, 1.0), 0.0)
    return data[:84] + tri.tobytes()


def _robot_visualizer_class():
    """Pinocchio's MeshcatVisualizer, loading STL meshes with proper normals."""
    from pinocchio.visualize import MeshcatVisualizer

    class _Visualizer(MeshcatVisualizer):
        def loadMeshFromFile(self, geometry_object):
            if Path(geometry_object.meshPath).suffix.lower() == ".stl":
                data = Path(geometry_object.meshPath).read_bytes()
                return mg.StlMeshGeometry.from_stream(io.BytesIO(stl_with_normals(data)))
            return super().loadMeshFromFile(geometry_object)

    return _Visualizer


class _OverlayMesh(mg.Mesh):
    """A mesh drawn after everything else and through it (the arrow sits inside a capsule)."""

    def lower(self):
        data = super().lower()
        data["object"]["renderOrder"] = 10
        return data


def _overlay(geometry, color: int):
    return _OverlayMesh(geometry, mg.MeshLambertMaterial(color=color, transparent=True, opacity=1.0,
                                                         depthTest=False, depthWrite=False))


def _line(points: np.ndarray, color: int):
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    return mg.Line(mg.PointsGeometry(pts.T), mg.LineBasicMaterial(color=color, linewidth=2))


def shape_label(kind: str) -> str:
    """The shape part of an obstacle label: ``"fixture:sphere"`` -> ``"sphere"``; others unchanged."""
    return kind.split(":", 1)[1] if kind.startswith("fixture:") else kind


def obstacle_style(kind: str) -> tuple[int, float]:
    """(colour 0xRRGGBB, opacity) of an obstacle capsule of label ``kind`` (a fixture,
    ``"fixture:<shape>"``, looks like its shape)."""
    kind = shape_label(kind)
    if kind == "sphere":
        return OBSTACLE_COLOR, OBSTACLE_OPACITY
    if kind.startswith("human:"):
        return LIMB_COLOR, LIMB_OPACITY
    return CAPSULE_COLOR, CAPSULE_OPACITY


class IndexedMesh(mg.Geometry):
    """A triangle mesh as a three.js indexed BufferGeometry: float32 positions, 16-bit indices when
    they fit (half the bytes of meshcat's 32-bit ones). three.js computes the smooth normals."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        super().__init__()
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        wide = len(self.vertices) > np.iinfo(np.uint16).max
        self.faces = np.ascontiguousarray(faces, dtype=np.uint32 if wide else np.uint16).reshape(-1)

    def lower(self, object_data):
        typename, code = ("Uint32Array", 0x16) if self.faces.dtype == np.uint32 else ("Uint16Array", 0x14)
        return {
            "uuid": self.uuid,
            "type": "BufferGeometry",
            "data": {
                "attributes": {"position": {"itemSize": 3, "type": "Float32Array", "normalized": False,
                                            "array": umsgpack.Ext(0x17, self.vertices.tobytes())}},
                "index": {"itemSize": 1, "type": typename, "normalized": False,
                          "array": umsgpack.Ext(code, self.faces.tobytes())},
            },
        }


class CobotScene:
    """The meshcat scene of a run, loaded once; :meth:`show` only moves and toggles its nodes.

    Args:
        vis: A ``meshcat.Visualizer`` (live, or recording through :class:`~.recording.Recording`).
        robot: The robot of the run.
        contents: What the scene holds (:func:`~.frames.scene_contents`), or the (M,) radii [m] of
            M spheres (the paper's scenes).
        collision_as_visual: Draw the URDF collision meshes instead of the visual ones (small files).
        centre: World point put at the viewer's origin, where the orbit controls look, in [m].
        camera_offset: Camera position relative to ``centre``, world frame, in [m].
    """

    def __init__(self, vis, robot: Robot, contents: Contents | ArrayLike, *,
                 collision_as_visual: bool = False, centre: ArrayLike = (0.25, 0.0, 0.3),
                 camera_offset: ArrayLike = CAMERA_OFFSET) -> None:
        self.vis = vis
        self.robot = robot
        if not isinstance(contents, Contents):
            contents = Contents.spheres_only(len(np.asarray(contents, dtype=float).reshape(-1)))
        self.contents = contents
        self.centre = np.asarray(centre, dtype=float)
        self.camera_offset = np.asarray(camera_offset, dtype=float)
        visual = robot.collision_model if collision_as_visual else robot.visual_model
        self.collision_as_visual = collision_as_visual
        self.pin_viz = _robot_visualizer_class()(robot.model, None, visual)
        self._geom_model = visual
        self._geom_data = self.pin_viz.visual_data
        self._data = robot.model.createData()
        self._trail_count = 0
        self._trail_last: np.ndarray | None = None
        self._visual_paths: list[str] = []

    # paths -----------------------------------------------------------------------------------
    @staticmethod
    def capsule_path(segment: str, part: str, level: int | None = None) -> str:
        path = f"{ROOT}/capsules/{segment}/{part}"
        return path if level is None else f"{path}/L{level}"

    @staticmethod
    def obstacle_path(m: int, part: str | None = None) -> str:
        """Obstacle m: a sphere's node, or with ``part`` (:data:`CAPSULE_PARTS`) a capsule's part."""
        return f"{ROOT}/obstacles/{m}" if part is None else f"{ROOT}/obstacles/{m}/{part}"

    @staticmethod
    def box_path(j: int) -> str:
        return f"{ROOT}/boxes/{j}"

    @staticmethod
    def human_path(h: int, geometry: str | None = None) -> str:
        """Person h, or the node of one of its visual geometries (``middle_head_0``, ...)."""
        return f"{ROOT}/humans/{h}" if geometry is None else f"{ROOT}/humans/{h}/{geometry}"

    # loading ---------------------------------------------------------------------------------
    def setup_view(self) -> None:
        """Background, camera, and the shift that puts :attr:`centre` at the orbit target."""
        vis = self.vis
        # meshcat's gradient texture renders black in current Chromium (a 1x2 RGB texture with the
        # default 4-byte row alignment): hide it; the canvas is transparent, the page shows through.
        vis["/Background"].set_property("visible", False)
        shift = np.eye(4)
        shift[:3, 3] = -self.centre
        for path in ("/meshcat", "/Grid", "/Axes"):
            vis[path].set_transform(shift)
        X, Y, Z = self.camera_offset
        # The default camera sits in a frame rotated +90° about x: world (X, Y, Z) is (X, Z, -Y) there.
        vis["/Cameras/default/rotated/<object>"].set_property("position", [X, Z, -Y])

    def load(self, desired_path: np.ndarray | None = None, n_trail_expected: int = 0) -> None:
        """Send every object once: robot meshes, capsule parts, obstacles, boxes, people, markers,
        desired path."""
        vis = self.vis
        vis[ROOT].delete()
        self.setup_view()
        viz = self.pin_viz
        viz.initViewer(viewer=vis)
        with contextlib.redirect_stderr(io.StringIO()):
            viz.loadViewerModel(rootNodeName=f"{ROOT}/robot",
                                visual_color=list(ROBOT_COLOR) if self.collision_as_visual else None)
        self._visual_paths = [viz.getViewerNodeName(g, pin.GeometryType.VISUAL)
                              for g in self._geom_model.geometryObjects]
        unit_cylinder = mg.Cylinder(1.0, 1.0)
        unit_sphere = mg.Sphere(1.0)
        materials = [_material(INACTIVE_COLOR, INACTIVE_OPACITY)]
        materials += [_material(c, ACTIVE_OPACITY) for c in ACTIVE_COLORS]
        for seg in self.robot.segments:
            for part in CAPSULE_PARTS:
                geom = unit_cylinder if part == "cylinder" else unit_sphere
                for level, mat in enumerate(materials):
                    vis[self.capsule_path(seg.name, part, level)].set_object(geom, mat)
        self._load_obstacles(unit_cylinder, unit_sphere)
        vis[f"{ROOT}/desired/target"].set_object(mg.Sphere(0.008), _material(DESIRED_COLOR))
        if desired_path is not None and len(desired_path) > 1:
            vis[f"{ROOT}/desired/path"].set_object(_line(desired_path, DESIRED_COLOR))
        vis[f"{ROOT}/repulsion/shaft"].set_object(_overlay(mg.Cylinder(1.0, 0.007), ARROW_COLOR))
        vis[f"{ROOT}/repulsion/head"].set_object(_overlay(mg.Cylinder(ARROW_HEAD, radiusTop=0.0, radiusBottom=0.018),
                                                          ARROW_COLOR))
        self._trail_count = 0
        self._trail_last = None

    def _load_obstacles(self, unit_cylinder, unit_sphere) -> None:
        """Obstacles, boxes and people: every mesh a unit primitive or sent once, placed per frame."""
        vis, contents = self.vis, self.contents
        for m, kind in enumerate(contents.kinds):  # the radius is the scale of the placements
            if not contents.drawn[m]:
                continue
            material = _material(*obstacle_style(kind))
            if contents.spheres[m]:
                vis[self.obstacle_path(m)].set_object(unit_sphere, material)
                continue
            for part in CAPSULE_PARTS:
                vis[self.obstacle_path(m, part)].set_object(unit_cylinder if part == "cylinder" else unit_sphere,
                                                            material)
        cube, edges = mg.Box([1.0, 1.0, 1.0]), mg.PointsGeometry(UNIT_CUBE_EDGES.T.astype(np.float32))
        for j in range(len(contents.box_half_extents)):
            vis[f"{self.box_path(j)}/solid"].set_object(cube, _material(BOX_COLOR, BOX_OPACITY))
            outline = mg.LineSegments(edges, mg.LineBasicMaterial(color=BOX_EDGE_COLOR))
            vis[f"{self.box_path(j)}/edges"].set_object(outline)
        if contents.humans:
            model = human_model()
            meshes = [IndexedMesh(*simplified_mesh(g.meshPath, tuple(float(v) for v in g.meshScale)))
                      for g in model.visual.geometryObjects]
            for h in range(contents.humans):
                for g, mesh in zip(model.visual.geometryObjects, meshes):
                    vis[self.human_path(h, g.name)].set_object(mesh, _material(HUMAN_COLOR))

    # per frame -------------------------------------------------------------------------------
    def add_trail(self, points: np.ndarray) -> str | None:
        """Add one piece of end-effector trail (a new line object; earlier pieces are not re-sent)."""
        piece, self._trail_last = trail_piece(self._trail_last, points)
        if piece is None:
            return None
        path = f"{ROOT}/trail/{self._trail_count:04d}"
        self.vis[path].set_object(_line(piece, TRAIL_COLOR))
        self._trail_count += 1
        return path

    def show(self, frame: Frame, sink) -> None:
        """Place every node for ``frame`` through ``sink`` (transforms, scales and visibility only)."""
        pin.forwardKinematics(self.robot.model, self._data, frame.q)
        pin.updateGeometryPlacements(self.robot.model, self._data, self._geom_model, self._geom_data)
        for path, g, M in zip(self._visual_paths, self._geom_model.geometryObjects, self._geom_data.oMg):
            scale = None if np.allclose(g.meshScale, 1.0) else np.asarray(g.meshScale, float)
            sink.place(path, M.translation, M.rotation, scale)
        show_capsules = frame.radius > 0.0
        for s, seg in enumerate(self.robot.segments):
            placements = capsule_placements(frame.points[seg.proximal], frame.points[seg.distal], frame.radius)
            level = int(frame.levels[s])
            for part, (p, rot, sc) in placements.items():
                sink.place(self.capsule_path(seg.name, part), p, rot, sc)
                for lv in range(1 + len(ACTIVE_COLORS)):
                    sink.visible(self.capsule_path(seg.name, part, lv), show_capsules and lv == level)
        self._show_obstacles(frame, sink)
        sink.place(f"{ROOT}/desired/target", frame.desired, np.eye(3))
        self._show_arrow(frame, sink)

    def _show_obstacles(self, frame: Frame, sink) -> None:
        contents = self.contents
        for m, (a, b, r) in enumerate(zip(frame.obstacles, frame.obstacle_b, frame.obstacle_radius)):
            if not contents.drawn[m]:
                continue
            if contents.spheres[m]:
                sink.place(self.obstacle_path(m), *obstacle_placement(a, r))
                continue
            for part, placement in capsule_placements(a, b, float(r)).items():
                sink.place(self.obstacle_path(m, part), *placement)
        for j, (pose, half) in enumerate(zip(frame.box_pose, contents.box_half_extents)):
            sink.place(self.box_path(j), *box_placement(pose, half))
        if frame.humans:
            model = human_model()
            scales = [np.asarray(g.meshScale, dtype=float) for g in model.visual.geometryObjects]
            for h, (base, q) in enumerate(frame.humans):
                B = pin.SE3(np.asarray(base, dtype=float))
                for g, M, scale in zip(model.visual.geometryObjects, model.geometry_placements(q), scales):
                    W = B * M
                    sink.place(self.human_path(h, g.name), W.translation, W.rotation, scale)

    def _show_arrow(self, frame: Frame, sink) -> None:
        group = f"{ROOT}/repulsion"
        if frame.repulsion is None:
            sink.visible(group, False)
            return
        for part, placement in arrow_placements(*frame.repulsion).items():
            sink.place(f"{group}/{part}", *placement)
        sink.visible(group, True)
