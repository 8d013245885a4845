"""The robot's self-only capsule pairs (spec ``self_capsules``, :class:`environment.CapsulePair`): the UR5's
forearm tube T (on C1-D) and wrist-3 axis W (on F-G, over the wrist_2 housing).

Oracles, none of them the controller's own figures:

* the collision meshes (the URDF's vertices, placed by Pinocchio): every vertex of the parts a capsule
  stands for lies inside it, and the radii are the least that do so (to 1 mm: the fit is tight);
* Coal, a second distance method: the capsule pair's distance is at most the mesh distance of the parts
  it bounds (wrist_2, wrist_3, ee_link against the forearm's tube), at random configurations and the
  approach study's starts, and wherever the whole forearm mesh touches those links the capsules overlap
  (the pair sees every fold of the wrist into the forearm); the capsule distance itself from
  ``coal.Capsule`` shapes, not from the project's segment-segment code;
* at rest (no obstacle, a hold task) an arm started inside the pair's hold or with the capsules
  overlapping does not move, on both backends (q̇ exactly 0 meets the rows);
* a task that folds the wrist into the forearm: the capsule distance (Coal) never closes below where the
  damper holds it, while the same task without the pair does close it.
"""

from __future__ import annotations

import functools
from dataclasses import replace

import coal
import numpy as np
import pinocchio as pin
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target, environment
from cobot_avoidance.approach import LEGACY, approach_scenario
from cobot_avoidance.errors import InputError
from cobot_avoidance.link_radii import geometry_triangles
from cobot_avoidance.robots import load_builtin, spec_from_text

WRIST = ("wrist_2_link_0", "wrist_3_link_0", "ee_link_0")  # the parts W stands for
FOREARM = "forearm_link_0"                               # T stands for its tube


@functools.lru_cache(maxsize=None)
def ur5() -> Robot:
    return Robot.load("ur5")


@functools.lru_cache(maxsize=None)
def ur5_without_pair() -> Robot:
    robot = Robot.load("ur5")
    robot.spec = replace(robot.spec, self_capsules=())
    return robot


def _pair() -> environment.CapsulePair:
    (pair,) = environment.capsule_pairs(ur5())
    return pair


def _objects(robot: Robot) -> dict:
    return {g.name: (k, g) for k, g in enumerate(robot.collision_model.geometryObjects)}


def _placements(robot: Robot, q: np.ndarray) -> pin.GeometryData:
    gd = pin.GeometryData(robot.collision_model)
    pin.updateGeometryPlacements(robot.model, robot.model.createData(), robot.collision_model, gd, q)
    return gd


def _world_vertices(robot: Robot, name: str, gd) -> np.ndarray:
    k, g = _objects(robot)[name]
    v = np.unique(geometry_triangles(g.geometry).reshape(-1, 3), axis=0)
    M = gd.oMg[k]
    return v @ M.rotation.T + M.translation


def _distance_to_core(v: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    d = q - p
    t = np.clip((v - p) @ d / (d @ d), 0.0, 1.0)
    return np.linalg.norm(v - (p + t[:, None] * d), axis=1)


def _clip(poly: list, f) -> list:
    """Sutherland-Hodgman: the part of a convex polygon where f(v) >= 0."""
    out = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        fa, fb = f(a), f(b)
        if fa >= 0.0:
            out.append(a)
        if (fa >= 0.0) != (fb >= 0.0):
            out.append(a + (b - a) * fa / (fa - fb))
    return out


def _tube_triangles(robot: Robot, q: np.ndarray) -> np.ndarray:
    """(N, 3, 3) the forearm mesh's surface cut to T's slab of C1-D (between the planes through its core's
    ends, normal to the axis), in the world frame at q, in [m]: the part of the forearm T stands for."""
    k, g = _objects(robot)[FOREARM]
    M = _placements(robot, q).oMg[k]
    tris = geometry_triangles(g.geometry) @ M.rotation.T + M.translation
    p, e = _pair().cores(robot.kinematics(q).points, *robot.segment_endpoints)[2:]
    u, length = (e - p) / np.linalg.norm(e - p), float(np.linalg.norm(e - p))
    out = []
    for t in tris:
        poly = _clip(_clip(list(t), lambda v: float((v - p) @ u)), lambda v: length - float((v - p) @ u))
        out += [[poly[0], poly[i], poly[i + 1]] for i in range(1, len(poly) - 1)]
    return np.array(out)


def _capsule_shape(p: np.ndarray, q: np.ndarray, r: float) -> tuple[coal.Capsule, coal.Transform3s]:
    axis = q - p
    length = float(np.linalg.norm(axis))
    z = axis / length
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return coal.Capsule(r, length), coal.Transform3s(R, 0.5 * (p + q))


def coal_capsule_distance(robot: Robot, q: np.ndarray) -> float:
    """The pair's surface distance [m] by Coal (two coal.Capsule shapes on the cores)."""
    pair = environment.capsule_pairs(ur5())[0]
    p0, q0, p1, q1 = pair.cores(robot.kinematics(q).points, *robot.segment_endpoints)
    (s0, M0), (s1, M1) = _capsule_shape(p0, q0, pair.radius[0]), _capsule_shape(p1, q1, pair.radius[1])
    return coal.distance(s0, M0, s1, M1, coal.DistanceRequest(), coal.DistanceResult())


@functools.lru_cache(maxsize=None)
def _tube_mesh() -> tuple[coal.BVHModelOBBRSS, int]:
    """:func:`_tube_triangles` as a Coal BVH in the forearm geometry's frame (cut at q₀: the forearm is
    rigid), and the geometry's index."""
    robot = ur5()
    k, _ = _objects(robot)[FOREARM]
    M = _placements(robot, robot.q0).oMg[k]
    local = (_tube_triangles(robot, robot.q0) - M.translation) @ M.rotation  # back into the geometry's frame
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(local), 3 * len(local))
    for t in local:
        bvh.addTriangle(t[0], t[1], t[2])
    bvh.endModel()
    return bvh, k


def _mesh_distances(robot: Robot, q: np.ndarray) -> tuple[float, float]:
    """(Coal: wrist parts vs the forearm's tube triangles, wrist parts vs the whole forearm mesh), in [m]."""
    gd = _placements(robot, q)
    objs = _objects(robot)
    tube, k_fa = _tube_mesh()
    fa = objs[FOREARM][1]
    to_tube, to_all = np.inf, np.inf
    for name in WRIST:
        k, g = objs[name]
        req = coal.DistanceRequest()
        to_tube = min(to_tube, coal.distance(g.geometry, gd.oMg[k], tube, gd.oMg[k_fa], req, coal.DistanceResult()))
        to_all = min(to_all, coal.distance(g.geometry, gd.oMg[k], fa.geometry, gd.oMg[k_fa], req,
                                           coal.DistanceResult()))
    return to_tube, to_all


@functools.lru_cache(maxsize=None)
def study_starts(n: int = 40) -> tuple[np.ndarray, ...]:
    """The first n starts of the approach study (seeds 0.., legacy generator, 0.1-0.5 m/s)."""
    robot = ur5()
    return tuple(approach_scenario(s, (0.1, 0.5), robot, **LEGACY).scenario.q0 for s in range(n))


# --- the record -----------------------------------------------------------------------------------

def test_only_the_ur5_specs_carry_a_pair_and_its_ranges_are_in_metres_along_the_segments():
    assert len(load_builtin("ur5").self_capsules) == 1
    for name in ("ur5-paper", "ur3", "ur10", "ur5e", "panda"):
        assert load_builtin(name).self_capsules == ()
    pair = _pair()
    robot = ur5()
    names = [s.name for s in robot.segments]
    assert pair.segment == (names.index("F-G"), names.index("C1-D"))
    # F-G = 0.0823 m and C1-D = 0.39225 m on this URDF (wrist_3 -> tool0, elbow -> wrist_1 placements)
    np.testing.assert_allclose([pair.t0[0], pair.t1[0]], np.array([-0.0075, 0.033]) / 0.0823, atol=1e-12)
    np.testing.assert_allclose([pair.t0[1], pair.t1[1]], np.array([0.06, 0.30]) / 0.39225, atol=1e-12)
    assert pair.radius == (0.0592, 0.0406) and pair.hold == 0.01


_SPEC = """
name = "two"
urdf = "x.urdf"
ee_frame = "tool0"
points = [{ name = "O", frame = "universe" }, { name = "A", frame = "j1" }, { name = "B", frame = "j2" }]
segments = [{ name = "O-A", from = "O", to = "A", joint = 1 }, { name = "A-B", from = "A", to = "B", joint = 3 }]
[[self_capsules]]
distal = "A-B"
distal_along = [0.0, 0.1]
distal_radius = 0.05
proximal = "O-A"
proximal_along = [0.0, 0.2]
proximal_radius = 0.04
hold = 0.01
"""


@pytest.mark.parametrize("old, new, says", [
    ('distal = "A-B"', 'distal = "A-C"', "self_capsules[0].distal names no segment ('A-C')"),
    ("distal_along = [0.0, 0.1]", "distal_along = [0.1, 0.0]", "self_capsules[0].distal_along must rise"),
    ("proximal_radius = 0.04", "proximal_radius = 0", "self_capsules[0].proximal_radius must be a finite number > 0"),
    ("hold = 0.01", "hold = -0.01", "self_capsules[0].hold must be a finite number >= 0"),
    ("hold = 0.01", "hold = 0.01\nradius = 1", "self_capsules[0].radius is an unknown key"),
])
def test_a_bad_record_is_a_one_line_input_error(old, new, says):
    spec = spec_from_text(_SPEC, "two.toml")
    assert spec.self_capsules[0].distal_along == (0.0, 0.1)
    with pytest.raises(InputError) as err:
        spec_from_text(_SPEC.replace(old, new), "two.toml")
    assert err.value.field == "robot" and says in str(err.value) and "\n" not in str(err.value)


# --- the fit: the meshes -------------------------------------------------------------------------

def test_the_capsules_hold_their_meshes_with_the_least_radii_rounded_up():
    """W holds every vertex of wrist_2, wrist_3 and ee_link, T every vertex of the forearm's surface cut to
    its slab (a capsule is convex: the triangles between the vertices are inside too), at any q (the parts
    are rigid on the capsules' lines); each radius is the least that does, rounded up by under 0.2 mm."""
    robot = ur5()
    pair = _pair()
    rng = np.random.default_rng(11)
    for q in [robot.q0, *rng.uniform(-np.pi, np.pi, (4, 6))]:
        p0, q0, p1, q1 = pair.cores(robot.kinematics(q).points, *robot.segment_endpoints)
        gd = _placements(robot, q)
        wrist = np.vstack([_world_vertices(robot, n, gd) for n in WRIST])
        tube = _tube_triangles(robot, q).reshape(-1, 3)
        w, t = _distance_to_core(wrist, p0, q0).max(), _distance_to_core(tube, p1, q1).max()
        assert pair.radius[0] - 2e-4 < w <= pair.radius[0], w
        assert pair.radius[1] - 2e-4 < t <= pair.radius[1], t
        assert len(tube) > 300


def test_the_capsule_distance_bounds_the_coal_mesh_distance_and_sees_every_fold():
    """At random configurations (half of them with the elbow-wrist angle q4 in 20-160 deg, where the wrist
    folds onto the forearm) and at the study's first 40 starts."""
    robot = ur5()
    rng = np.random.default_rng(5)
    qs = []
    for k in range(240):
        q = rng.uniform(-np.pi, np.pi, 6)
        if k % 2:
            q[3] = np.deg2rad(rng.uniform(20.0, 160.0))
        qs.append(q)
    qs += list(study_starts())
    folds = 0
    for q in qs:
        d_caps = coal_capsule_distance(robot, q)
        to_tube, to_all = _mesh_distances(robot, q)
        assert abs(d_caps - _pair().distance(robot.kinematics(q).points, *robot.segment_endpoints)) < 1e-9
        assert d_caps <= to_tube + 1e-6, (q, d_caps, to_tube)
        if to_all <= 0.0:  # the wrist touches the forearm's mesh anywhere
            folds += 1
            assert d_caps <= 0.0, (q, d_caps, to_all)
    assert folds >= 10, folds


# --- the law: no push at rest; no closing ------------------------------------------------------------

def _rest_run(robot: Robot, q: np.ndarray, backend: str, steps: int) -> float:
    ctrl = Controller(robot, Params.preset("safe"), "I", backend=backend)
    kin = robot.kinematics(q)
    target = Target.hold(kin.ee_position, kin.ee_rotation)
    worst = 0.0
    for _ in range(steps):
        r = ctrl.step(q, target, Obstacles.empty())
        worst = max(worst, float(np.abs(r.qd).max()))
        q = q + ctrl.params.dt * r.qd
    return worst


@pytest.mark.parametrize("backend", ["numpy", "kernel"])
def test_an_arm_at_rest_inside_the_hold_does_not_move(backend, request):
    """Study starts 9 (capsules 4.9 mm into each other, meshes apart) and 24 (1.1 mm apart, inside the
    1 cm hold); nothing else engages the law there."""
    if backend == "kernel":
        request.getfixturevalue("kernel_built")
    robot = ur5()
    starts = study_starts(25)
    for seed, inside in ((9, "overlap"), (24, "hold")):
        q = starts[seed]
        d = coal_capsule_distance(robot, q)
        assert (d < 0.0) if inside == "overlap" else (0.0 <= d < _pair().hold), d
        assert _mesh_distances(robot, q)[1] > 0.0
        assert _rest_run(robot, q, backend, 300) < 1e-9


def _folding_target(robot: Robot, q: np.ndarray, turn: float) -> Target:
    """The tool pose with the wrist-1 joint turned by ``turn`` [rad] further into the fold."""
    qt = q.copy()
    qt[3] += turn
    pose = robot.ee_pose(qt)
    return Target(pose.translation, pose.rotation)


def _fold_run(robot: Robot, q: np.ndarray, target: Target, backend: str, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(capsule distance by Coal, mesh distance wrist parts - whole forearm by Coal) every 20 steps, in [m]."""
    ctrl = Controller(robot, Params.preset("safe"), "I", backend=backend)
    caps, mesh = [], []
    for k in range(steps + 1):
        if k % 20 == 0:
            caps.append(coal_capsule_distance(ur5(), q))
            mesh.append(_mesh_distances(ur5(), q)[1])
        q = q + ctrl.params.dt * ctrl.step(q, target, Obstacles.empty()).qd
    return np.array(caps), np.array(mesh)


@pytest.mark.parametrize("backend", ["numpy", "kernel"])
def test_a_task_folding_the_wrist_into_the_forearm_is_held_off_the_forearm_mesh(backend, request):
    """From study start 24 (capsules 0.5 mm apart, inside the 1 cm hold; meshes 14 mm apart), a target 1 rad
    further into the fold (the sign of q4 that closes the capsules, by finite difference): without the pair
    the task brings the wrist meshes 8 mm nearer the forearm's within 0.6 s; with it the Coal mesh distance
    closes by under 1 mm. The capsules do creep closer (the row is weighted, W = 1e4 against a task asking
    2 rad/s; with nothing near, nothing pushes back: 2.4 mm in 1 s, docs/robots.md)."""
    if backend == "kernel":
        request.getfixturevalue("kernel_built")
    robot = ur5()
    q = study_starts(25)[24]
    d0 = coal_capsule_distance(robot, q)
    turn = -1.0 if coal_capsule_distance(robot, q + np.eye(6)[3] * 1e-4) > d0 else 1.0
    target = _folding_target(robot, q, turn)
    free_caps, free_mesh = _fold_run(ur5_without_pair(), q, target, backend, 600)
    held_caps, held_mesh = _fold_run(robot, q, target, backend, 600)
    m0 = free_mesh[0]
    assert m0 > 0.01 and 0.0 < d0 < _pair().hold
    assert free_mesh.min() < m0 - 0.005 and free_caps.min() < d0 - 0.005, (free_mesh.min(), free_caps.min())
    assert held_mesh.min() > m0 - 0.001, (held_mesh.min(), m0)
    assert held_caps.min() > d0 - 0.005, (held_caps.min(), d0)


@pytest.mark.usefixtures("kernel_built")
@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_an_overlapping_start_pressed_by_a_sphere_keeps_the_wrist_off_the_forearm(mode):
    """Study start 184: the capsules 5.7 mm into each other, the meshes 14 mm apart. Under the sphere's push
    a pair that only stopped its capsules closing let the wrist_2 mesh slide into the forearm's (in contact
    from t = 1.63 s, the capsule distance held at -6 mm: the bound is loose by 2 cm there); recovering the
    share a_max of the gap while the sphere engages keeps the meshes apart (the study's judge, Coal)."""
    from cobot_avoidance.approach import law_setup, run_approach

    robot = ur5()
    ap = approach_scenario(184, (0.1, 0.5), robot, **LEGACY)
    assert coal_capsule_distance(robot, ap.scenario.q0) < 0.0 < _mesh_distances(robot, ap.scenario.q0)[1]
    params, _ = law_setup("safe")
    r = run_approach(ap, mode, True, robot, params=params, robot_model=None)
    assert not r.self_collided and r.min_self_distance_m > 0.0, r.min_self_distance_m
