"""Recorded views: a meshcat "window" that keeps the commands and writes them into one HTML file."""

from __future__ import annotations

import base64
import html as html_lib
import os
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..robot import Robot
from ._meshcat import animation as mc_animation
from ._meshcat import meshcat, umsgpack
from .frames import decimate, frame_at, sample_indices, scene_contents, view_of
from .scene import AnimationSink, CobotScene, LiveSink, shape_label
from .style import BACKGROUND_CSS, CAMERA_OFFSET, DEFAULT_FPS

if TYPE_CHECKING:
    from ..simulate import Trajectory

_MESHCAT_JS = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"

_HTML = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; background: {background}; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#caption {{ position: absolute; left: 8px; bottom: 8px; font: 13px sans-serif; color: #222;
  background: rgba(255,255,255,0.75); padding: 4px 8px; border-radius: 4px; pointer-events: none; }}
</style></head>
<body>
<div id="meshcat-pane"></div>
{caption}
<script>{js}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var commands = [{commands}];
for (var i = 0; i < commands.length; i++) {{
  var bin = atob(commands[i]);
  var bytes = new Uint8Array(bin.length);
  for (var j = 0; j < bin.length; j++) bytes[j] = bin.charCodeAt(j);
  viewer.handle_command_bytearray(bytes);
}}
</script>
</body>
</html>
"""


class Recording:
    """A stand-in for meshcat's server window that records commands instead of sending them.

    ``meshcat.Visualizer(window=Recording())`` behaves as a live visualizer; :meth:`html` then
    replays the commands, in order, in a self-contained page (meshcat's JavaScript inlined, the
    commands as base64 msgpack, decoded synchronously so that their order is kept). Numbers are
    packed in single precision, as three.js holds them.
    """

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command) -> None:
        self.commands.append(umsgpack.packb(command.lower(), force_float_precision="single"))

    def visualizer(self):
        return meshcat.Visualizer(window=self)

    def html(self, title: str = "cobot_avoidance", caption: str = "") -> str:
        js = _MESHCAT_JS.read_text(encoding="utf-8")
        cmds = ",\n".join('"' + base64.b64encode(c).decode("ascii") + '"' for c in self.commands)
        cap = f'<div id="caption">{html_lib.escape(caption)}</div>' if caption else ""
        return _HTML.format(title=html_lib.escape(title), caption=cap, js=js, commands=cmds,
                            background=BACKGROUND_CSS)


def compress_tracks(animation) -> None:
    """Drop keys equal to both neighbours (static objects keep two keys instead of one per frame)."""
    for clip in animation.clips.values():
        for track in clip.tracks.values():
            if track.jstype == "boolean" or len(track.values) < 3:
                continue
            keep_f, keep_v = [track.frames[0]], [track.values[0]]
            for i in range(1, len(track.values) - 1):
                if not (track.values[i] == track.values[i - 1] == track.values[i + 1]):
                    keep_f.append(track.frames[i])
                    keep_v.append(track.values[i])
            keep_f.append(track.frames[-1])
            keep_v.append(track.values[-1])
            track.frames, track.values = keep_f, keep_v


def _caption(traj: Trajectory, capsules: bool = False) -> str:
    avoid = "avoidance on" if traj.avoidance else "avoidance off"
    contents = scene_contents(traj, capsules)
    shown = [shape_label(kind) for kind, drawn in zip(contents.kinds, contents.drawn) if drawn]
    legend = ["magenta: spheres" if "sphere" in shown else "",
              "teal: capsules" if any(not (k == "sphere" or k.startswith("human:")) for k in shown) else "",
              "taupe: boxes" if len(contents.box_half_extents) else "",
              "tan: people" if contents.humans else "",
              "lime: limb capsules" if any(k.startswith("human:") for k in shown) else ""]
    obstacles = "; ".join(x for x in legend if x)
    return (f"{traj.scenario}, mode {traj.mode}, {avoid}, {len(traj.t) * traj.dt:g} s. "
            "Safety capsules: blue inactive, yellow to red a_v from 0 to 1; "
            + (f"{obstacles}; " if obstacles else "")
            + "red arrow: repulsion at P_r; black: end-effector trail; green: desired path. "
            "Open Controls > Animations to scrub time.")


def record_scene(traj: Trajectory, robot: Robot | str = "ur5", *, fps: float = DEFAULT_FPS,
                 collision_as_visual: bool = True, autoplay: bool = True, capsules: bool = False,
                 recording: Recording | None = None) -> Recording:
    """Record ``traj`` as a meshcat animation (time scrubber in the controls) into a :class:`Recording`.

    Animation frame i shows sample ``sample_indices(len(traj.t), traj.dt, fps)[i]``, at
    i / fps seconds of the animation's clock.

    Args:
        traj: The run.
        robot: Its robot (a :class:`Robot` or a name for :meth:`Robot.load`).
        fps: Animation keyframes per simulated second.
        collision_as_visual: Draw the collision meshes (≈ 1.6 MB file) instead of the visual
            meshes (≈ 10 MB).
        autoplay: Start playing when the page opens.
        capsules: Also draw the people's limb capsules (those of ``traj.humans``).
        recording: Record into this (empty) recording instead of a new one.
    """
    robot = Robot.load(robot)
    rec = Recording() if recording is None else recording
    vis = rec.visualizer()
    centre, offset = view_of(traj, robot)
    scene = CobotScene(vis, robot, scene_contents(traj, capsules), collision_as_visual=collision_as_visual,
                       centre=centre, camera_offset=offset)
    scene.load(desired_path=decimate(traj.ee_pos_desired, 200))
    idx = sample_indices(len(traj.t), traj.dt, fps)
    if len(idx) == 0:
        return rec
    anim = mc_animation.Animation(default_framerate=fps)
    sink = AnimationSink(anim, vis)
    trail_points = np.vstack([traj.ee_pos, traj.final_ee_pos[None, :]])
    prev = 0
    trail_paths = []
    for i, k in enumerate(idx):
        sink.frame = i
        scene.show(frame_at(traj, robot, int(k)), sink)
        path = scene.add_trail(trail_points[prev:k + 1])
        if path is not None:
            trail_paths.append((i, path))
        prev = int(k) + 1
    # each piece of trail appears at its frame
    for i, path in trail_paths:
        clip = mc_animation.AnimationFrameVisualizer(anim, vis[path].path, 0).get_clip()
        if i > 0:
            clip.set_property(0, "visible", "boolean", False)
        clip.set_property(i, "visible", "boolean", True)
    compress_tracks(anim)
    # the still scene (before the animation starts, or without JavaScript animation) is frame 0
    scene.show(frame_at(traj, robot, int(idx[0])), LiveSink(vis))
    vis.set_animation(anim, play=autoplay, repetitions=1)
    return rec


def record_html(traj: Trajectory, path: str | os.PathLike | None = None, robot: Robot | str = "ur5", *,
                fps: float = DEFAULT_FPS, collision_as_visual: bool = True, autoplay: bool = True,
                capsules: bool = False) -> str:
    """Self-contained HTML animation of ``traj``; written to ``path`` when given, and returned.

    The page needs no server: it holds meshcat's viewer and every command. See :func:`record_scene`.
    """
    rec = record_scene(traj, robot, fps=fps, collision_as_visual=collision_as_visual, autoplay=autoplay,
                       capsules=capsules)
    text = rec.html(title=f"{traj.scenario} mode {traj.mode}", caption=_caption(traj, capsules))
    if path is not None:
        Path(path).write_text(text, encoding="utf-8")
    return text


def empty_scene_html(centre: ArrayLike = (0.25, 0.0, 0.3), camera_offset: ArrayLike = CAMERA_OFFSET) -> str:
    """The page of :func:`record_html` with nothing in it: same background, grid, camera."""
    rec = Recording()
    vis = rec.visualizer()
    scene = CobotScene(vis, Robot.load("ur5"), [], centre=centre, camera_offset=camera_offset)
    scene.setup_view()
    return rec.html(title="empty scene")


def notebook_html(html: str, height: int = 480):
    """An IPython object showing a recorded page inline in a notebook (an iframe with ``srcdoc``)."""
    from IPython.display import HTML

    doc = html.replace("&", "&amp;").replace('"', "&quot;")
    with warnings.catch_warnings():  # IPython suggests IFrame, which needs a URL; srcdoc needs none
        warnings.simplefilter("ignore", UserWarning)
        return HTML(f'<iframe srcdoc="{doc}" style="width: 100%; height: {int(height)}px; border: none"></iframe>')
