"""The floor and the robot's own links: the judge (on the collision meshes) and the law that keeps its
distance from them (environment.py). Oracles: brute-force vertex distances and Coal's own plane and
mesh queries, never a quantity the controller reports."""

from __future__ import annotations

import dataclasses
import functools

import coal
import numpy as np
import pinocchio as pin
import pytest

from cobot_avoidance import environment
from cobot_avoidance.collision import BodyJudge, adjacent_joints
from cobot_avoidance.controller import Controller, Target, _kernel_for
from cobot_avoidance.errors import InputError
from cobot_avoidance.link_radii import geometry_triangles
from cobot_avoidance.metrics import compute_metrics
from cobot_avoidance.obstacles import Obstacles
from cobot_avoidance.params import Params
from cobot_avoidance.robot import Robot
from cobot_avoidance.scenarios import scenario_from_dict
from cobot_avoidance.simulate import simulate


def _world_vertices(robot: Robot, q: np.ndarray) -> list[np.ndarray]:
    data = robot.model.createData()
    gdata = pin.GeometryData(robot.collision_model)
    pin.updateGeometryPlacements(robot.model, data, robot.collision_model, gdata, q)
    out = []
    for g, M in zip(robot.collision_model.geometryObjects, gdata.oMg):
        v = geometry_triangles(g.geometry).reshape(-1, 3)
        out.append(v @ M.rotation.T + M.translation)
    return out


@pytest.mark.parametrize("name", ["ur5", "panda", "ur5e"])
def test_no_non_adjacent_pair_touches_at_the_default_pose(name):
    robot = Robot.load(name)
    judge = BodyJudge(robot)
    d = judge.self_distance(np.array(robot.q0))
    assert d > 0.005, judge.last_pair
    # every non-adjacent joint pair is judged, and no adjacent one
    joints = [g.parentJoint for g in robot.collision_model.geometryObjects]
    assert all(not adjacent_joints(joints[i], joints[j]) for i, j in judge.pairs)
    assert len(judge.pairs) == sum(abs(a - b) >= 2 for i, a in enumerate(joints) for b in joints[i + 1:])


def test_panda_hand_and_fingers_count_as_adjacent_to_link7():
    robot = Robot.load("panda")
    names = BodyJudge(robot).names
    pairs = {(names[i], names[j]) for i, j in BodyJudge(robot).pairs}
    assert not any("link7" in a and ("hand" in b or "finger" in b) for a, b in pairs)
    assert ("panda_link5_0", "panda_hand_0") in pairs


def test_self_distance_of_a_folded_ur5_matches_brute_force_vertices():
    """Elbow folded until the wrist meets the upper arm: the judge's Coal mesh distance agrees with the
    least vertex-to-vertex distance (an upper bound of the mesh distance, exact to the mesh's sampling)."""
    robot = Robot.load("ur5")
    judge = BodyJudge(robot)
    q = np.array(robot.q0, dtype=float)
    gaps = []
    for elbow in np.linspace(1.57, 3.1, 12):  # fold the elbow: the wrist comes back over the upper arm
        q[2] = elbow
        d = judge.self_distance(q)
        V = _world_vertices(robot, q)
        brute = min(float(np.min(np.linalg.norm(V[i][::7, None, :] - V[j][None, ::7, :], axis=2)))
                    for i, j in judge.pairs)
        gaps.append((d, brute))
        if d < 0.01:  # exact there: never above the vertex distance, and within the vertex spacing
            assert d <= brute + 1e-6
            assert brute - d < 0.03
    assert gaps[-1][0] <= 0.0  # folded all the way: contact
    assert gaps[0][0] > 0.0


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_a_whole_run_judged_at_once_equals_the_judge_called_step_by_step(name):
    """BodyJudge.run (placements gathered, bounds as arrays) makes the same Coal queries and gives the
    same values as self_distance / floor_clearance called at each configuration in turn, on a random
    walk that folds the arm towards itself and the floor."""
    robot = Robot.load(name)
    rng = np.random.default_rng(3)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    q = np.array(robot.q0, dtype=float)
    qs = []
    for _ in range(600):
        q = np.clip(q + rng.normal(0.0, 0.02, robot.nv), lo, hi)
        qs.append(q.copy())
    qs = np.array(qs)
    step, whole = BodyJudge(robot, floor=0.05), BodyJudge(robot, floor=0.05)
    expected_self = np.array([step.self_distance(q) for q in qs])
    expected_floor = np.array([step.floor_clearance(q) for q in qs])
    got_self, got_floor = whole.run(qs)
    assert whole.queries == step.queries > len(whole.pairs)
    np.testing.assert_allclose(got_self, expected_self, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got_floor, expected_floor, rtol=0, atol=1e-12)


def test_floor_clearance_is_the_lowest_mesh_point_and_agrees_with_coal_halfspace():
    robot = Robot.load("ur5")
    q = np.array(robot.q0, dtype=float)
    q[1] = 0.9  # shoulder down: the forearm and wrist dip below the base plane
    judge = BodyJudge(robot, floor=0.05)
    h = judge.floor_clearance(q)
    V = _world_vertices(robot, q)
    moving = [k for k, g in enumerate(robot.collision_model.geometryObjects) if g.parentJoint > 0]
    assert h == pytest.approx(min(float(V[k][:, 2].min()) for k in moving) - 0.05, abs=1e-12)
    assert h < 0.0
    # Coal: the signed distance of each mesh to the half-space z <= 0.05 (negative: penetrating)
    data = robot.model.createData()
    gdata = pin.GeometryData(robot.collision_model)
    pin.updateGeometryPlacements(robot.model, data, robot.collision_model, gdata, q)
    floor = coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.05)
    deepest = min(coal.distance(robot.collision_model.geometryObjects[k].geometry, gdata.oMg[k], floor,
                                coal.Transform3s(), coal.DistanceRequest(), coal.DistanceResult()) for k in moving)
    assert deepest == pytest.approx(h, abs=2e-3)


def test_floor_candidate_is_the_closed_form_plane_distance():
    points = np.array([[0.0, 0.0, 0.3], [0.2, 0.1, 0.12], [0.4, 0.0, 0.12]])
    floor = environment.Floor(0.02, np.array([True, True]))
    found = floor.candidates(points, np.array([0, 1]), np.array([1, 2]), np.array([0.05, 0.04]), 1.0)
    by_seg = {c.segment: c for c in found}
    assert by_seg[0].distance == pytest.approx(0.12 - 0.02 - 0.05) and by_seg[0].x == 1.0
    assert by_seg[1].distance == pytest.approx(0.12 - 0.02 - 0.04) and by_seg[1].x == 0.5  # level: the middle
    np.testing.assert_allclose(by_seg[0].witness, [0.2, 0.1, 0.02])
    np.testing.assert_allclose(by_seg[0].normal, [0.0, 0.0, 1.0])


def test_self_pairs_skip_adjacent_links_and_ones_within_r_min_at_q0():
    from cobot_avoidance.link_radii import link_radii
    from cobot_avoidance.geometry import segment_segment_distances

    robot = Robot.load("ur5")
    fitted = np.asarray(link_radii(robot))
    pairs = environment.self_pairs(robot, fitted, 0.05)
    joints = robot.segment_joints
    pts = robot.kinematics(np.array(robot.q0)).points
    a, b = robot.segment_endpoints
    for s, o in pairs:
        assert joints[s] - joints[o] >= 2
        d, _, _ = segment_segment_distances(pts[a[s]][None], pts[b[s]][None], pts[a[o]][None], pts[b[o]][None])
        assert d[0, 0] - fitted[s] - fitted[o] >= 0.05
    names = {(robot.segments[s].name, robot.segments[o].name) for s, o in pairs}
    assert ("F-G", "B-C") in names and ("E-F", "C1-D") not in names  # wrist vs upper arm; wrist 2 vs forearm: no


def test_params_fields_and_the_kernel_runs_them():
    assert Params().floor_height is None and Params().self_clearance is False
    safe = Params.preset("safe")
    assert safe.floor_height == 0.0 and safe.self_clearance is True
    assert Params(floor_height="off").floor_height is None
    with pytest.raises(InputError, match="floor_height"):
        Params(floor_height=50.0)
    with pytest.raises(InputError, match="self_clearance"):
        Params(self_clearance="yes")
    for params in (Params(floor_height=0.0), Params(self_clearance=True), safe):
        kernel, why = _kernel_for(Robot.load("ur5"), params)
        assert kernel is not None, why
        assert Controller("ur5", params).backend == "kernel"
    assert Controller("ur5", safe, "I").backend == "kernel"
    # the priority law's hybrid (kernel far from obstacles) would let the paper law act on the floor: numpy
    assert Controller("ur5", Params(law="priority", floor_height=0.0)).backend == "numpy"


def test_world_floor_key_is_validated_and_feeds_the_law():
    base = {"name": "w", "robot": "ur5", "duration": 0.01, "dt": 0.001}
    sc = scenario_from_dict({**base, "world": {"floor": -0.1}, "params": {"preset": "safe"}})
    assert sc.floor == -0.1 and sc.params.floor_height == -0.1
    assert scenario_from_dict({**base, "world": {"floor": -0.1}}).params.floor_height is None  # paper: off
    with pytest.raises(InputError, match="world.floor"):
        scenario_from_dict({**base, "world": {"floor": "low"}})
    # above the base plane the floor would cut the base and the shoulder, which no command can lift
    with pytest.raises(InputError, match="world.floor.*base plane"):
        scenario_from_dict({**base, "world": {"floor": 0.1}})
    with pytest.raises(InputError, match="world.height"):
        scenario_from_dict({**base, "world": {"height": 0.1}})


def _down(preset: str, backend: str = "auto", monkeypatch=None, **over) -> tuple:
    data = {"name": "down", "robot": "ur5", "duration": 1.5, "dt": 0.001,
            "task": {"kind": "linear", "displacement": [0.0, 0.0, -1.0]}, "params": {"preset": preset, **over}}
    if backend != "auto":
        import cobot_avoidance.simulate as simulate_module

        monkeypatch.setattr(simulate_module, "Controller", functools.partial(Controller, backend=backend))
    traj = simulate(scenario_from_dict(data))
    return traj, compute_metrics(traj)


def test_a_task_through_the_floor_is_judged_and_the_law_stops_it():
    """Issue 11: a −1 m z task put the arm 0.57 m below the base plane with status ok."""
    traj, m = _down("safe", floor_height="off")
    assert m.floor_collided and m.min_floor_clearance_m < -0.3
    traj, m = _down("safe")
    assert not m.floor_collided and not m.collided
    # the oracle: the lowest mesh vertex of the moving links, recomputed at the final configuration
    robot = Robot.load("ur5")
    moving = [k for k, g in enumerate(robot.collision_model.geometryObjects) if g.parentJoint > 0]
    V = _world_vertices(robot, traj.final_q)
    assert min(float(V[k][:, 2].min()) for k in moving) > 0.0
    assert m.final_position_error_mm > 300.0  # the task could not be done, and the arm stopped above the floor


@pytest.mark.parametrize("preset", ["safe", "paper"])
def test_the_floor_run_is_the_same_on_both_backends(preset, monkeypatch):
    """The −1 m z task above through the compiled step and through numpy, with the floor and self pairs
    on (the safe preset; the paper law with them): the same trajectory, step by step, to 1e-9, and the
    floor engages the law in it."""
    runs = {}
    for backend in ("kernel", "numpy"):
        with monkeypatch.context() as m:
            runs[backend] = _down(preset, backend, m, floor_height=0.0, self_clearance=True)[0]
    a, b = runs["kernel"], runs["numpy"]
    assert a.activation.max() == 1.0  # the floor holds the arm (nothing else is near)
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.qd, b.qd, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.final_q, b.final_q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.activation, b.activation, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.floor_clearance, b.floor_clearance, rtol=0, atol=1e-9)


@pytest.mark.parametrize("backend", ["kernel", "numpy"])
def test_the_status_says_the_floor_holds_the_arm(backend):
    robot = Robot.load("ur5")
    ctrl = Controller(robot, Params.preset("safe"), backend=backend)
    q = np.array(robot.q0, dtype=float)
    pose = robot.ee_pose(q)
    target = Target(pose.translation - np.array([0.0, 0.0, 1.0]), pose.rotation)
    statuses, engaged = set(), set()
    for _ in range(800):
        res = ctrl.step(q, target, Obstacles.empty())
        statuses.add(res.status)
        engaged.add(ctrl.last_engaged)
        q = q + res.qd * 1e-3
    assert "avoiding" in statuses and "floor" in engaged
    assert res.status == "avoiding" and ctrl.last_engaged == "floor"


def test_a_task_folding_the_wrist_into_the_shoulder_is_judged_and_the_law_prevents_it():
    """The tool pulled into the UR5's shoulder link: without self-clearance the wrist meets the shoulder
    or upper arm (the judge's Coal distance reaches 0), with it the meshes stay apart."""
    data = {"name": "fold", "robot": "ur5", "duration": 2.0, "dt": 0.001,
            "task": {"kind": "linear", "displacement": [-0.487, -0.039, -0.312]}, "params": {"preset": "safe"}}
    off = compute_metrics(simulate(scenario_from_dict({**data, "params": {"preset": "safe", "self_clearance": False}})))
    assert off.self_collided and off.min_self_distance_m <= 0.0
    traj = simulate(scenario_from_dict(data))
    on = compute_metrics(traj)
    assert not on.self_collided and not on.floor_collided
    # the oracle: Coal between every non-adjacent mesh pair at the closest recorded configuration, exactly
    robot = Robot.load("ur5")
    k = int(np.argmin(traj.self_distance))
    q = np.vstack([traj.q, traj.final_q[None, :]])[k]
    data_ = robot.model.createData()
    gdata = pin.GeometryData(robot.collision_model)
    pin.updateGeometryPlacements(robot.model, data_, robot.collision_model, gdata, q)
    objs = robot.collision_model.geometryObjects
    exact = min(coal.distance(objs[i].geometry, gdata.oMg[i], objs[j].geometry, gdata.oMg[j], coal.DistanceRequest(),
                              coal.DistanceResult()) for i, j in BodyJudge(robot).pairs)
    assert exact > 0.0


# -- the self pairs' rows: the relative velocity of the two closest points -----------------------------

def _capsule_on(a: np.ndarray, b: np.ndarray, radius: float) -> tuple:
    """A Coal capsule of ``radius`` [m] whose axis is the segment [a, b], and its placement."""
    u = b - a
    z = u / np.linalg.norm(u)
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return coal.Capsule(radius, float(np.linalg.norm(u))), coal.Transform3s(R, 0.5 * (a + b))  # (radius, length)


def _axis_distance(robot: Robot, q: np.ndarray, s: int, o: int, capsule=None) -> float:
    """Distance between the axes of segments s and o at q, in [m], from Coal's capsule-capsule query (thin
    capsules of 0.1 mm, their radii added back): a second method beside geometry.segment_segment_distances.
    With ``capsule`` (an environment.CapsulePair), between the cores of its two capsules on those lines."""
    pts = robot.kinematics(q).points
    seg_a, seg_b = robot.segment_endpoints
    ends = ((pts[seg_a[s]], pts[seg_b[s]]), (pts[seg_a[o]], pts[seg_b[o]]))
    if capsule is not None:
        p0, q0, p1, q1 = capsule.cores(pts, seg_a, seg_b)
        ends = ((p0, q0), (p1, q1))
    thin = 1e-4
    g1, t1 = _capsule_on(*ends[0], thin)
    g2, t2 = _capsule_on(*ends[1], thin)
    return float(coal.distance(g1, t1, g2, t2, coal.DistanceRequest(), coal.DistanceResult())) + 2.0 * thin


def _folded(robot: Robot, rng) -> np.ndarray:
    lo = np.maximum(robot.lower_limit, -np.pi)
    hi = np.minimum(robot.upper_limit, np.pi)
    return rng.uniform(lo, hi)


@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_a_self_pair_row_is_the_rate_of_change_of_the_distance_between_the_two_links(name):
    """The review's runaway (the Panda's wrist pushed off its upper arm, the upper arm treated as an
    obstacle moving with the previous command): the row of a self pair must be n̂ᵀ(J_b − J_a) q̇, the
    rate at which the two links' axes approach under the same q̇. Oracle: central finite differences of
    Coal's distance between the two axes along q̇, at random configurations and velocities, with a
    random previous command (which must not enter the row); for the robot's self-only capsule pair (the
    UR5's, listed after the segment pairs), between its capsules' cores."""
    robot = Robot.load(name)
    ctrl = Controller(robot, Params.preset("safe"), backend="numpy")
    capsules = environment.capsule_pairs(robot)
    rng = np.random.default_rng(5)
    h, checked, on_capsules = 1e-6, 0, 0
    while checked < 60:
        q = _folded(robot, rng)
        qd = rng.normal(0.0, 1.0, robot.nv)
        ctrl.last_qd = rng.normal(0.0, 2.0, robot.nv)
        for c in ctrl._extra_contacts(robot.kinematics(q)):
            if c.obstacle > environment.SELF:  # the floor
                continue
            o = environment.SELF - c.obstacle
            # a capsule pair's segments are a pair the segment pairs leave out (within r_min at q0)
            cap = next((p for p in capsules if p.segment == (c.segment, o)), None)
            if _axis_distance(robot, q, c.segment, o, cap) < 1e-3:  # the axes meet: no derivative
                continue
            rate = (_axis_distance(robot, q + h * qd, c.segment, o, cap)
                    - _axis_distance(robot, q - h * qd, c.segment, o, cap)) / (2.0 * h)
            assert float(c.direction @ c.J0p @ qd) == pytest.approx(rate, abs=1e-6 * max(1.0, abs(rate)))
            assert not np.any(c.witness_velocity)  # the approach is in the row, not in its target
            checked += 1
            on_capsules += cap is not None
    assert on_capsules >= 3 if capsules else on_capsules == 0, on_capsules


def test_a_floor_row_is_the_rate_of_change_of_the_lowest_end_height():
    """The floor's row n̂ᵀ J_0p q̇ (P_o still) is the vertical speed of the segment's lower end: finite
    differences of min(a_z, b_z) from the kinematics."""
    robot = Robot.load("ur5")
    ctrl = Controller(robot, Params.preset("safe", radius_speed="relative"), backend="numpy")
    rng = np.random.default_rng(2)
    seg_a, seg_b = robot.segment_endpoints
    h, checked = 1e-6, 0
    while checked < 20:
        q = _folded(robot, rng)
        qd = rng.normal(0.0, 1.0, robot.nv)
        ctrl.last_qd = rng.normal(0.0, 2.0, robot.nv)
        for c in ctrl._extra_contacts(robot.kinematics(q)):
            pts = robot.kinematics(q).points
            za, zb = pts[seg_a[c.segment], 2], pts[seg_b[c.segment], 2]
            if c.obstacle != environment.FLOOR or abs(za - zb) < 1e-3:  # a level segment: min() has no derivative
                continue
            end = seg_a[c.segment] if za < zb else seg_b[c.segment]
            rate = (robot.kinematics(q + h * qd).points[end, 2] - robot.kinematics(q - h * qd).points[end, 2]) / (2 * h)
            assert float(c.direction @ c.J0p @ qd) == pytest.approx(rate, abs=1e-6)
            assert not np.any(c.witness_velocity)
            checked += 1


@pytest.mark.usefixtures("kernel_built")
@pytest.mark.parametrize("radius_speed", ["obstacle", "relative"])
def test_the_panda_self_pairs_are_the_same_on_both_backends(radius_speed):
    """Random Panda configurations with self pairs engaged (7 joints), a random previous command and
    target: the compiled step's command, activation and engaged pair equal numpy's to 1e-9."""
    from cobot_avoidance.controller import OUT_ACTIVATION, OUT_QD, OUT_QD_RAW

    robot = Robot.load("panda")
    p = Params.preset("safe", radius_speed=radius_speed)
    fast, plain = Controller(robot, p, backend="kernel"), Controller(robot, p, backend="numpy")
    assert fast.backend == "kernel"
    rng = np.random.default_rng(["obstacle", "relative"].index(radius_speed))
    engaged = 0
    for _ in range(60):
        q = _folded(robot, rng)
        pose = robot.ee_pose(q)
        target = Target(pose.translation + rng.normal(0.0, 0.05, 3), pose.rotation)
        last = np.zeros_like(fast._last)
        last[OUT_QD:OUT_QD + 7] = rng.uniform(-1.5, 1.5, 7)
        fast._last, plain._last = last.copy(), last.copy()
        a = fast.step(q, target, Obstacles.empty()).out
        b = plain.step(q, target, Obstacles.empty()).out
        assert fast.last_engaged == plain.last_engaged
        engaged += str(plain.last_engaged).startswith("self")
        for f in (slice(OUT_QD, OUT_QD + 7), slice(OUT_QD_RAW, OUT_QD_RAW + 7), slice(OUT_ACTIVATION,
                                                                                       OUT_ACTIVATION + 1)):
            np.testing.assert_allclose(a[f], b[f], rtol=1e-9, atol=1e-9)
    assert engaged >= 10, engaged


def _panda_line(displacement, **params) -> tuple:
    data = {"name": "line", "robot": "panda", "duration": 3.0, "dt": 0.001,
            "task": {"kind": "linear", "displacement": list(displacement)}, "params": {"preset": "safe", **params}}
    traj = simulate(scenario_from_dict(data))
    return traj, compute_metrics(traj)


def test_the_panda_goes_straight_down_with_self_clearance_on():
    """The review's case (issue 11): from the ready pose, the TCP 0.3 m straight down in 3 s, safe preset.
    With the proximal link treated as an obstacle moving with the previous command, and link 5 one
    0.13 m capsule, the forearm-vs-upper-arm row engaged at rest pushed the arm off the line: 183 mm
    from the goal, 425 mm of path. Oracles: the run without self-clearance (which reaches the goal and
    never brings the meshes into contact), a straight line's length, Coal on the final configuration."""
    off_traj, off = _panda_line([0.0, 0.0, -0.3], self_clearance=False)
    assert off.final_position_error_mm < 1.0 and not off.self_collided  # the task needs no self avoidance
    traj, on = _panda_line([0.0, 0.0, -0.3])
    assert not on.self_collided and not on.floor_collided
    assert on.final_position_error_mm < 1.0
    assert on.path_length_mm == pytest.approx(300.0, rel=0.01)  # a straight line, no detour
    np.testing.assert_allclose(traj.final_q, off_traj.final_q, atol=1e-3)


def test_the_panda_no_longer_runs_away_on_a_diagonal_line():
    """(−0.3, −0.3, −0.3) m in 3 s: before, 1.79 m of path for a 0.52 m line, 534 mm from the goal, through
    the floor; the relative rows hold the capsules at r_min instead of pushing: no floor or self contact
    and a path well short of the runaway's, within 1.5x the straight line's (measured 534 mm at the merge,
    623 mm since the braking plans a reaction time, 18-24 mm from the goal: the forearm held at r_min from
    the upper arm near the end)."""
    traj, m = _panda_line([-0.3, -0.3, -0.3])
    assert not m.self_collided and not m.floor_collided
    assert m.path_length_mm < 1.5 * 1000.0 * np.sqrt(3 * 0.3**2)
    assert m.final_position_error_mm < 50.0


def test_a_self_pair_the_arm_cannot_close_does_not_hold_the_task():
    """The UR5e in linear-path (safe preset): its tool and forearm (F-G, C1-D) move together near sphere 1,
    so their relative normal row is small against their relative tangential mobility ("blocked"); an
    escape row for it, one-sided along a tangent whose sign no relative motion sets, held the tool beside
    the sphere and the task ended 132 mm short. Environment pairs get no escape; oracle: the same run
    without self-clearance (its goal reached, the meshes never in self contact)."""
    from cobot_avoidance.scenarios import load_scenario
    from cobot_avoidance.scenarios.relocate import on_robot

    sc = on_robot(load_scenario("linear-path", preset="safe"), "ur5e")
    off = compute_metrics(simulate(dataclasses.replace(sc, params=dataclasses.replace(sc.params,
                                                                                       self_clearance=False))))
    on = compute_metrics(simulate(sc))
    assert off.final_position_error_mm < 1.0 and not off.self_collided
    assert on.final_position_error_mm < 1.0 and not on.self_collided and not on.collided
    robot = Robot.load("ur5e")
    ctrl = Controller(robot, Params.preset("safe"), backend="numpy")
    q = np.array(robot.q0, dtype=float)
    q[2] = 2.6  # folded: the wrist near the upper arm
    found = ctrl._extra_contacts(robot.kinematics(q))
    assert found and all(c.escape_weight == 0.0 and not np.any(c.escape) for c in found)
