"""Side by side with pink: the ``fixed-pose`` scene through pink and through our Controller.

Both run in this process, on the same robot model, for the 2000 steps of ``fixed-pose`` (dt = 1 ms,
joint-speed limit π rad/s, the obstacle sphere of radius 0.05 m crossing the end-effector at
0.25 m/s). Each loop times its own control step with ``time.perf_counter`` and, outside the timing,
judges the result the same way for both: the Coal distance from the obstacle to the UR5's collision
meshes (:class:`cobot_avoidance.collision.MeshDistance`) and the end-effector deviation from the held
pose.

pink's problem (pink 4.4, QP solved by daqp through qpsolvers):

* ``FrameTask("tool0")`` holding the initial pose, task gain k_e·dt = 0.02 (one step of a
  first-order CLIK with k_e = 20 s⁻¹, as ours), position and orientation costs 1;
* ``ConfigurationLimit`` and ``VelocityLimit`` at π rad/s per joint;
* ``SelfCollisionBarrier`` on a collision model to which the obstacle is added as a ``coal.Sphere``
  geometry attached to the universe (joint 0), with one collision pair per *movable* link geometry
  (the fixed base cannot be pushed, as in our law); barrier gain 20 s⁻¹. Two link geometries:

  - ``pink meshes``: a copy of the URDF collision meshes (what a pink user would load);
    d_min = r(0.25 m/s) − r_min = 0.0625 m between mesh and sphere surface (our safety radius,
    measured from the link's axis, less the link tube radius r_min = 0.05 m);
  - ``pink capsules``: our seven movable segments A–B … F–G as ``coal.Capsule(r_min, length)``
    on the joint that carries each, with the same d_min, so that the barrier's zero set is our
    safety radius r from the axis exactly (smooth convex shapes, as the barrier's docstring asks).

What pink cannot express as it is, and what we did instead:

* a *moving* obstacle. pink's barriers are functions h(q) of the configuration only: there is no
  ∂h/∂t term for the obstacle's velocity, so the obstacle is treated as static within each step.
  We move it by writing the sphere's ``placement`` in the collision model before each step, and
  ``Configuration.update`` recomputes the distances.
* the barrier caches h and ∂h/∂q keyed on q alone (``np.allclose(q_cache, q)``); with the arm at
  rest while the obstacle approaches, that cache would keep the obstacle where it first was. We
  build a fresh ``SelfCollisionBarrier`` every step (cheap: no computation in its constructor),
  inside the timed step.
* when the QP is infeasible (the obstacle pushes faster than the barrier and the speed limit let
  the arm retreat), ``solve_ik`` raises ``NoSolutionFound``; we then command zero velocity for that
  step and count it (``qp_failures``).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

pink = pytest.importorskip("pink")
qpsolvers = pytest.importorskip("qpsolvers")

import coal  # noqa: E402
import pinocchio as pin  # noqa: E402
from pink import Configuration, solve_ik  # noqa: E402
from pink.barriers import SelfCollisionBarrier  # noqa: E402
from pink.exceptions import NoSolutionFound  # noqa: E402
from pink.limits import ConfigurationLimit, VelocityLimit  # noqa: E402
from pink.tasks import FrameTask  # noqa: E402

from cobot_avoidance import Controller  # noqa: E402
from cobot_avoidance.collision import MeshDistance  # noqa: E402
from cobot_avoidance.shaping import safety_radius  # noqa: E402

SOLVER = next((s for s in ("daqp", "proxqp") if s in qpsolvers.available_solvers), None)
if SOLVER is None:
    pytest.skip("no daqp/proxsuite QP solver for pink", allow_module_level=True)

WARMUP_STEPS = 50
BARRIER_GAIN = 20.0  # [1/s]
OURS = ("ours mode I", "ours mode II", "ours mode III")
PINK = ("pink meshes", "pink capsules")


def _rotation_angle_deg(R: np.ndarray, R0: np.ndarray) -> float:
    c = (np.trace(R0.T @ R) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _judge(robot, mesh, q, obstacles, pose0):
    ee = robot.ee_pose(q)
    return (mesh.distance(q, obstacles.positions), float(np.linalg.norm(ee.translation - pose0.translation)),
            _rotation_angle_deg(ee.rotation, pose0.rotation))


def run_ours(robot, scenario, mode: str) -> dict:
    """The fixed-pose scene through ``Controller.step``; per-step times and the judged outcome."""
    params = scenario.params
    dt, n = params.dt, scenario.steps
    q = np.array(scenario.q0, dtype=float)
    pose0 = robot.ee_pose(q)
    from cobot_avoidance import Target

    target = Target.hold(pose0.translation.copy(), pose0.rotation.copy())
    ctrl = Controller(robot, params, mode, True)
    obs0 = scenario.obstacles_at(0.0)
    for _ in range(WARMUP_STEPS):
        ctrl.step(q, target, obs0)
    ctrl.reset()
    mesh = MeshDistance(robot, obs0.radii)
    times, clear, dev, rot = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    clock = time.perf_counter
    for k in range(n):
        obstacles = scenario.obstacles_at(k * dt)
        t0 = clock()
        res = ctrl.step(q, target, obstacles)
        times[k] = clock() - t0
        clear[k], dev[k], rot[k] = _judge(robot, mesh, q, obstacles, pose0)
        q = q + res.qd * dt
    return {"times": times, "clearance": clear, "deviation": dev, "rotation": rot, "failures": 0}


class PinkFixedPose:
    """pink's version of the scene: see the module docstring for every choice."""

    def __init__(self, robot, scenario, geometry: str = "meshes"):
        params = scenario.params
        self.dt = params.dt
        self.model = robot.model
        q0 = np.array(scenario.q0, dtype=float)
        geom = robot.collision_model.copy() if geometry == "meshes" else segment_capsules(robot, q0, params.r_min)
        movable = [g for g in range(geom.ngeoms) if geom.geometryObjects[g].parentJoint > 0]
        radius = float(scenario.obstacles[0].radius)
        self.obstacle_id = geom.addGeometryObject(
            pin.GeometryObject("obstacle", 0, 0, pin.SE3.Identity(), coal.Sphere(radius)))
        for g in movable:
            geom.addCollisionPair(pin.CollisionPair(g, self.obstacle_id))
        self.geom = geom
        self.n_pairs = len(movable)
        self.d_min = safety_radius(float(np.linalg.norm(scenario.obstacles[0].velocity)), params) - params.r_min
        self._place(scenario.obstacles_at(0.0).positions[0])
        self.configuration = Configuration(self.model, self.model.createData(), q0,
                                           collision_model=geom, collision_data=pin.GeometryData(geom))
        self.task = FrameTask(robot.ee_frame, position_cost=1.0, orientation_cost=1.0, gain=params.k_e * self.dt)
        self.task.set_target(self.configuration.get_transform_frame_to_world(robot.ee_frame))
        self.limits = [ConfigurationLimit(self.model), VelocityLimit(self.model, np.full(self.model.nv, params.qd_max))]
        self.failures = 0

    def _place(self, position) -> None:
        self.geom.geometryObjects[self.obstacle_id].placement = pin.SE3(np.eye(3), np.asarray(position, float))

    def step(self, q: np.ndarray, obstacle_position: np.ndarray) -> tuple[np.ndarray, float]:
        """One control step: obstacle placement, kinematics + distances, QP. Returns (v, update time)."""
        t0 = time.perf_counter()
        self._place(obstacle_position)
        self.configuration.update(q)
        t_update = time.perf_counter() - t0
        barrier = SelfCollisionBarrier(n_collision_pairs=self.n_pairs, gain=BARRIER_GAIN, d_min=self.d_min)
        try:
            v = solve_ik(self.configuration, [self.task], self.dt, solver=SOLVER, limits=self.limits,
                         barriers=[barrier], safety_break=False)
        except NoSolutionFound:
            self.failures += 1
            v = np.zeros(self.model.nv)
        return v, t_update


def segment_capsules(robot, q0: np.ndarray, radius: float) -> pin.GeometryModel:
    """Our movable link segments as Coal capsules of ``radius`` (in [m]) on their carrying joints.

    Built from the public control points at ``q0`` (world) and the joint placements there.
    """
    data = robot.model.createData()
    pin.forwardKinematics(robot.model, data, q0)
    pts = robot.kinematics(q0).points
    geom = pin.GeometryModel()
    for seg in robot.segments:
        if seg.joint == 0:
            continue
        a, b = pts[seg.proximal], pts[seg.distal]
        axis = b - a
        length = float(np.linalg.norm(axis))
        z = axis / length
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
        x /= np.linalg.norm(x)
        world = pin.SE3(np.column_stack([x, np.cross(z, x), z]), 0.5 * (a + b))
        local = data.oMi[seg.joint].actInv(world)
        geom.addGeometryObject(pin.GeometryObject(f"capsule_{seg.name}", seg.joint, 0, local,
                                                  coal.Capsule(radius, length)))
    return geom


def run_pink(robot, scenario, geometry: str = "meshes") -> dict:
    """The fixed-pose scene through pink; per-step times and the judged outcome."""
    dt, n = scenario.params.dt, scenario.steps
    q = np.array(scenario.q0, dtype=float)
    pose0 = robot.ee_pose(q)
    peer = PinkFixedPose(robot, scenario, geometry)
    obs0 = scenario.obstacles_at(0.0)
    for _ in range(WARMUP_STEPS):
        peer.step(q, obs0.positions[0])
    peer.failures = 0
    mesh = MeshDistance(robot, obs0.radii)
    times, upd = np.empty(n), np.empty(n)
    clear, dev, rot = np.empty(n), np.empty(n), np.empty(n)
    clock = time.perf_counter
    for k in range(n):
        obstacles = scenario.obstacles_at(k * dt)
        t0 = clock()
        v, upd[k] = peer.step(q, obstacles.positions[0])
        times[k] = clock() - t0
        clear[k], dev[k], rot[k] = _judge(robot, mesh, q, obstacles, pose0)
        q = q + v * dt
    return {"times": times, "update": upd, "clearance": clear, "deviation": dev, "rotation": rot,
            "failures": peer.failures}


@pytest.fixture(scope="module")
def runs() -> dict:
    return {}


@pytest.mark.parametrize("who", OURS + PINK)
def test_fixed_pose_side_by_side(bench, robot, scenario, runs, who):
    """Whole loop timed by pytest-benchmark (judging included); per-step figures in extra_info."""
    if who in PINK:
        geometry = who.split()[1]
        fn = lambda: run_pink(robot, scenario, geometry)  # noqa: E731
    else:
        mode = who.rsplit(" ", 1)[1]
        fn = lambda: run_ours(robot, scenario, mode)  # noqa: E731
    bench.benchmark.group = "pink side by side"
    r = bench.benchmark.pedantic(fn, rounds=1, iterations=1, warmup_rounds=0)
    runs[who] = r
    t = r["times"] * 1e6
    row = {
        "kind": "peer", "case": f"fixed-pose {who}", "controller": who, "steps": int(t.size),
        "step_median_us": float(np.median(t)), "step_p95_us": float(np.percentile(t, 95)),
        "step_p99_us": float(np.percentile(t, 99)), "step_mean_us": float(t.mean()),
        "min_mesh_clearance_m": float(r["clearance"].min()), "max_ee_deviation_m": float(r["deviation"].max()),
        "max_rotation_deviation_deg": float(r["rotation"].max()), "qp_failures": int(r["failures"]),
        "reference_us": bench.reference_us, "ratio_to_reference": float(np.median(t)) / bench.reference_us,
    }
    if who in PINK:
        row["solver"] = SOLVER
        row["pink_version"] = getattr(pink, "__version__", "?")
        row["pink_update_median_us"] = float(np.median(r["update"])) * 1e6
        row["pink_solve_median_us"] = float(np.median(r["times"] - r["update"])) * 1e6
        row["barrier_d_min_m"] = safety_radius(0.25, scenario.params) - scenario.params.r_min
        row["barrier_gain"] = BARRIER_GAIN
        ours = runs.get("ours mode I")
        if ours is not None:
            row["ratio_against"] = "ours mode I"
            row["ratio_pink_over_ours"] = row["step_median_us"] / float(np.median(ours["times"] * 1e6))
            for name in OURS:
                if name in runs:
                    row[f"ratio_pink_over_{name.replace(' ', '_')}"] = (
                        row["step_median_us"] / float(np.median(runs[name]["times"] * 1e6)))
    bench.commit(row)
