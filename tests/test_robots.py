"""Built-in robots and robot specs (docs/robots.md): every oracle is computed here, independently of
the spec loader: Pinocchio frame placements, UR's DH table, the URDF's XML, finite differences,
Coal distances, and the numpy step for the compiled one."""

from __future__ import annotations

import functools
import tomllib
import warnings
import xml.etree.ElementTree as ET
from importlib import resources

import coal
import numpy as np
import pinocchio as pin
import pytest

from cobot_avoidance import Controller, InputError, Obstacles, Params, Robot, Target, point_jacobian
from cobot_avoidance.controller import (OUT_CYCLE_TIME, OUT_OVERRUN, OUT_POINT, OUT_SEGMENT, OUT_SIGMA_MIN, OUT_SIZE,
                                        OUT_X)
from cobot_avoidance.link_radii import fit_link_radii, point_segment_distance
from cobot_avoidance.robot import GenericControlPointsWarning, builtin_urdfs
from cobot_avoidance.robots import builtin_names
from cobot_avoidance.scenarios import scenario_from_dict

NAMES = ("panda", "ur10", "ur3", "ur5", "ur5-paper", "ur5e")


@functools.cache
def robot(name: str) -> Robot:
    return Robot.load(name)


def spec_table(name: str) -> dict:
    """The spec file, parsed here with tomllib (not through the package's loader)."""
    return tomllib.loads((resources.files("cobot_avoidance.robots") / f"{name}.toml").read_text())


def random_q(r: Robot, rng, span: float = np.pi) -> np.ndarray:
    return rng.uniform(np.maximum(r.lower_limit, -span), np.minimum(r.upper_limit, span))


def test_the_built_in_robots_are_the_six_of_issue_11():
    assert builtin_names() == NAMES
    assert set(builtin_urdfs()) == set(NAMES)
    assert all(path.is_file() for path in builtin_urdfs().values())


@pytest.mark.parametrize("name", NAMES)
def test_control_points_are_the_spec_frames_placements(name):
    """Each point is `offset` in its frame, read from the file and placed with Pinocchio's oMf."""
    r = robot(name)
    table = spec_table(name)
    data = r.model.createData()
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = random_q(r, rng)
        pin.framesForwardKinematics(r.model, data, q)
        expected = [data.oMf[r.model.getFrameId(p["frame"])].act(np.array(p.get("offset", [0.0, 0.0, 0.0])))
                    for p in table["points"]]
        np.testing.assert_allclose(r.kinematics(q).points, expected, rtol=0, atol=1e-12)
    names = [p["name"] for p in table["points"]]
    assert [(s.name, names[s.proximal], names[s.distal], s.joint) for s in r.segments] == \
        [(s["name"], s["from"], s["to"], s["joint"]) for s in table["segments"]]


@pytest.mark.parametrize("name", NAMES)
def test_segments_are_rigid_in_the_frame_of_their_joint(name):
    r = robot(name)
    rng = np.random.default_rng(2)
    data = r.model.createData()
    local = []
    for _ in range(5):
        q = random_q(r, rng)
        pin.forwardKinematics(r.model, data, q)
        P = r.kinematics(q).points
        local.append([[data.oMi[s.joint].actInv(P[k]) for k in (s.proximal, s.distal)] for s in r.segments])
    np.testing.assert_allclose(np.array(local) - local[0], 0.0, atol=1e-12)


def dh_pose(q, d, a, alpha):
    """Classic Denavit-Hartenberg forward kinematics, as UR's table defines it."""
    T = np.eye(4)
    for qi, di, ai, al in zip(q, d, a, alpha):
        ct, st, ca, sa = np.cos(qi), np.sin(qi), np.cos(al), np.sin(al)
        T = T @ np.array([[ct, -st * ca, st * sa, ai * ct], [st, ct * ca, -ct * sa, ai * st],
                          [0, sa, ca, di], [0, 0, 0, 1]])
    return T


def test_ur5e_is_urs_published_dh_table():
    """UR support article 45257: d1 0.1625, a2 -0.425, a3 -0.3922, d4 0.1333, d5 0.0997, d6 0.0996 m.
    The URDF's base_link is UR's base frame turned by π about z (the ROS-Industrial convention)."""
    r = robot("ur5e")
    d, a = [0.1625, 0, 0, 0.1333, 0.0997, 0.0996], [0, -0.425, -0.3922, 0, 0, 0]
    alpha = [np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0]
    turn = np.diag([-1.0, -1.0, 1.0])
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.uniform(-2 * np.pi, 2 * np.pi, 6)
        T = dh_pose(q, d, a, alpha)
        pose = r.ee_pose(q)
        np.testing.assert_allclose(pose.translation, turn @ T[:3, 3], atol=1e-12)
        np.testing.assert_allclose(pose.rotation, turn @ T[:3, :3], atol=1e-12)


def test_ur5e_limits_are_urs_spec():
    r = robot("ur5e")
    np.testing.assert_array_equal(r.lower_limit, -2 * np.pi)
    np.testing.assert_array_equal(r.upper_limit, 2 * np.pi)
    np.testing.assert_array_equal(r.velocity_limit, np.pi)  # 180 deg/s, every joint


def urdf_limits(path, joints):
    root = ET.parse(path).getroot()
    limits = {j.get("name"): j.find("limit") for j in root.findall("joint")}  # not the transmissions' <joint>
    return np.array([[float(limits[n].get(k)) for n in joints] for k in ("lower", "upper", "velocity")])


def test_panda_is_its_seven_arm_joints_with_the_urdfs_limits_and_the_fingers_locked():
    r = robot("panda")
    joints = [f"panda_joint{i}" for i in range(1, 8)]
    assert r.nv == r.model.nq == 7 and list(r.model.names)[1:] == joints
    lo, hi, vel = urdf_limits(builtin_urdfs()["panda"], joints)
    np.testing.assert_array_equal(r.lower_limit, lo)
    np.testing.assert_array_equal(r.upper_limit, hi)
    np.testing.assert_array_equal(r.velocity_limit, vel)
    assert lo[3] == -3.0718 and hi[3] == -0.0698  # joint 4 never straightens (from the URDF)
    # the fingers' boxes now ride on joint 7, 0.04 m open either side of the hand's axis
    fingers = [g for g in r.collision_model.geometryObjects if "finger" in g.name]
    assert len(fingers) == 8 and {g.parentJoint for g in fingers} == {7}
    # the TCP is 0.107 + 0.1034 m beyond joint 7 along its axis
    data = r.model.createData()
    q = r.q0
    pin.framesForwardKinematics(r.model, data, q)
    M7 = data.oMi[7]
    np.testing.assert_allclose(r.ee_pose(q).translation, M7.act(np.array([0.0, 0.0, 0.107 + 0.1034])), atol=1e-12)


@pytest.mark.parametrize("name", ["ur3", "ur10", "ur5"])
def test_ur_limits_are_read_from_the_urdf(name):
    r = robot(name)
    joints = [r.model.names[j] for j in range(1, 7)]
    lo, hi, vel = urdf_limits(builtin_urdfs()[name], joints)
    np.testing.assert_allclose(r.lower_limit, lo)
    np.testing.assert_allclose(r.upper_limit, hi)
    np.testing.assert_allclose(r.velocity_limit, vel)


@pytest.mark.parametrize("name", ["panda", "ur3", "ur10", "ur5e"])
def test_jacobians_match_finite_differences(name):
    r = robot(name)
    rng = np.random.default_rng(4)
    h = 1e-6
    for _ in range(10):
        q = random_q(r, rng)
        kin = r.kinematics(q)
        J_fd = np.zeros((6, r.nv))
        for i, e in enumerate(np.eye(r.nv)):
            kp, km = r.kinematics(q + h * e), r.kinematics(q - h * e)
            J_fd[:3, i] = (kp.ee_position - km.ee_position) / (2 * h)
            J_fd[3:, i] = pin.log3(kp.ee_rotation @ km.ee_rotation.T) / (2 * h)
        np.testing.assert_allclose(kin.ee_jacobian, J_fd, atol=1e-6)
        s = r.segments[rng.integers(1, len(r.segments))]
        x = rng.random()

        def p_r(qq, s=s, x=x):
            P = r.kinematics(qq).points
            return P[s.proximal] + x * (P[s.distal] - P[s.proximal])

        J = point_jacobian(kin, s.joint, p_r(q))
        J_fd = np.column_stack([(p_r(q + h * e) - p_r(q - h * e)) / (2 * h) for e in np.eye(r.nv)])
        np.testing.assert_allclose(J, J_fd, atol=1e-6)
        assert np.all(J[:, s.joint:] == 0.0)


def self_distances(r: Robot, q) -> list[tuple[float, str, str]]:
    """Coal distances between the collision geometries of links at least two joints apart."""
    gm = r.collision_model.copy()
    objects = gm.geometryObjects
    for i in range(gm.ngeoms):
        for j in range(i + 1, gm.ngeoms):
            if abs(objects[i].parentJoint - objects[j].parentJoint) >= 2:
                gm.addCollisionPair(pin.CollisionPair(i, j))
    gd = pin.GeometryData(gm)
    pin.computeDistances(r.model, r.model.createData(), gm, gd, q)
    return sorted((res.min_distance, objects[p.first].name, objects[p.second].name)
                  for res, p in zip(gd.distanceResults, gm.collisionPairs))


@pytest.mark.parametrize("name", NAMES)
def test_default_q0_is_well_conditioned_tool_down_and_free_of_self_contact(name):
    r = robot(name)
    q0 = r.q0
    assert q0.shape == (r.nv,) and np.all(q0 >= r.lower_limit) and np.all(q0 <= r.upper_limit)
    kin = r.kinematics(q0)
    assert np.linalg.svd(kin.ee_jacobian, compute_uv=False).min() >= 0.05
    np.testing.assert_allclose(kin.ee_rotation[:, 2], [0.0, 0.0, -1.0], atol=1e-9)  # tool pointing down
    assert kin.points[1:, 2].min() > 0.05  # every moving control point above the base plane
    assert self_distances(r, q0)[0][0] > 0.005


def surface_samples(geometry, rng, n: int = 400) -> np.ndarray:
    """Points on a primitive's real surface (not on the polyhedron the fit uses), in its frame."""
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    if isinstance(geometry, coal.Sphere):
        return geometry.radius * u
    r, h = geometry.radius, geometry.halfLength
    a = rng.uniform(0, 2 * np.pi, n)
    side = np.column_stack([r * np.cos(a), r * np.sin(a), rng.uniform(-h, h, n)])
    if isinstance(geometry, coal.Capsule):
        caps = r * u + np.where(u[:, 2:] > 0, h, -h) * np.array([0.0, 0.0, 1.0])
    else:  # cylinder: its two discs
        rad = r * np.sqrt(rng.random(n))
        caps = np.column_stack([rad * np.cos(a), rad * np.sin(a), np.where(rng.random(n) < 0.5, -h, h)])
    return np.vstack([side, caps])


def geometry_points(geometry, rng) -> np.ndarray:
    if hasattr(geometry, "vertices"):
        return np.asarray(geometry.vertices(), dtype=float)
    if isinstance(geometry, coal.Box):
        hs = np.asarray(geometry.halfSide)
        return np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * hs
    return surface_samples(geometry, rng)


@pytest.mark.parametrize("name", NAMES)
def test_every_collision_geometry_lies_inside_its_joints_capsules(name):
    """Mesh vertices, box corners and points on the primitives' surfaces, at random q, in the world."""
    r = robot(name)
    R = fit_link_radii(r)
    rng = np.random.default_rng(5)
    data = r.model.createData()
    for _ in range(3):
        q = random_q(r, rng)
        pin.forwardKinematics(r.model, data, q)
        P = r.kinematics(q).points
        for geom in r.collision_model.geometryObjects:
            M = data.oMi[geom.parentJoint] * geom.placement
            v = geometry_points(geom.geometry, rng) @ M.rotation.T + M.translation
            inside = np.zeros(len(v), dtype=bool)
            for k, s in enumerate(r.segments):
                if s.joint == geom.parentJoint:
                    inside |= point_segment_distance(v, P[s.proximal], P[s.distal]) <= R[k] + 1e-9
            assert inside.all(), f"{name}: {geom.name}"


@pytest.mark.parametrize("name", NAMES)
def test_every_fitted_radius_is_reached_by_its_geometry(name):
    """The fit is tight: some vertex of the geometries of each segment's joint lies within 3 mm of
    the capsule's surface (the polyhedra of primitives add at most 0.45 %)."""
    r = robot(name)
    R = fit_link_radii(r)
    q = pin.neutral(r.model)
    data = r.model.createData()
    pin.forwardKinematics(r.model, data, q)
    P = r.kinematics(q).points
    rng = np.random.default_rng(6)
    for k, s in enumerate(r.segments):
        geoms = [g for g in r.collision_model.geometryObjects if g.parentJoint == s.joint]
        if R[k] == 0.0:
            continue
        far = 0.0
        for g in geoms:
            M = data.oMi[s.joint] * g.placement
            v = geometry_points(g.geometry, rng) @ M.rotation.T + M.translation
            far = max(far, point_segment_distance(v, P[s.proximal], P[s.distal]).max())
        assert far >= R[k] - 3e-3, f"{name}: {s.name}"


def test_fitted_radii_per_robot():
    """The figures docs/robots.md reports (measured on example-robot-data 6.0.0's meshes)."""
    expected = {
        "ur3": [0.1002, 0.0798, 0.0797, 0.0392, 0.0617, 0.0528, 0.0526, 0.0360],
        "ur10": [0.0950, 0.1165, 0.1541, 0.0949, 0.0888, 0.0766, 0.0765, 0.0460],
        "ur5e": [0.0746, 0.0603, 0.0603, 0.0603, 0.0583, 0.0452, 0.0452, 0.0432],
        # the hand is its own segment H1-H2 across the fingers: F-G (link 7, fingers) 0.067 and the hand
        # 0.068 instead of one 0.104 m capsule about the flange axis
        # link 5's rib and joint-6 housing (E6-E5) and link 6's joint-7 housing (F-F6) are their own
        # segments: E0-E 0.068 instead of 0.130, E-F 0.070 instead of 0.083
        "panda": [0.1546, 0.0632, 0.0638, 0.0632, 0.0591, 0.0686, 0.0704, 0.0753, 0.0598, 0.0755, 0.0894, 0.0970,
                  0.0678, 0.0658, 0.0700, 0.0693, 0.0672, 0.0682],
    }
    for name, radii in expected.items():
        assert fit_link_radii(robot(name)) == pytest.approx(radii, abs=5e-4), name


# --- the compiled step on every robot -------------------------------------------------------------

FIELDS = [i for i in range(OUT_SIZE) if i not in (OUT_SEGMENT, OUT_X, OUT_SIGMA_MIN, OUT_CYCLE_TIME, OUT_OVERRUN)]


@pytest.mark.parametrize("name", NAMES)
def test_kernel_matches_the_numpy_step_on_every_robot(name, kernel_built):
    """The compiled chain (controller._chain_array) of 6 or 7 joints and up to 20 segments (the Panda: 18) gives the
    numpy/Pinocchio step's result on random states (the segment index may differ at a shared point:
    P_r, the command and everything else are compared)."""
    r = robot(name)
    rng = np.random.default_rng(7)
    centre = r.kinematics(r.q0).ee_position * 0.5
    for k in range(60):
        q = random_q(r, rng, 2 * np.pi)
        n = int(rng.integers(0, 20))
        obstacles = Obstacles(centre + rng.uniform(-0.7, 0.7, (n, 3)), rng.normal(0, 0.3, (n, 3)),
                              rng.uniform(0, 0.1, n))
        pose = r.ee_pose(q)
        target = Target(pose.translation + rng.normal(0, 0.05, 3), pose.rotation, rng.normal(0, 0.2, 3),
                        rng.normal(0, 0.3, 3))
        params = Params(link_radius=("axis", "capsule")[k % 2], saturation=("clip", "scale")[(k // 2) % 2],
                        radius_speed=("obstacle", "relative")[(k // 4) % 2])
        mode = ("I", "II", "III")[k % 3]
        fast = Controller(r, params, mode, backend="kernel")
        plain = Controller(r, params, mode, backend="numpy")
        last = rng.uniform(-3, 3, r.nv)
        fast.last_qd, plain.last_qd = last.copy(), last.copy()
        a, b = fast.step(q, target, obstacles).out, plain.step(q, target, obstacles).out
        finite = np.isfinite(b)
        assert np.array_equal(finite, np.isfinite(a))
        f = [i for i in FIELDS if finite[i]]
        scale = np.maximum(1.0, np.abs(b[f]))
        np.testing.assert_allclose(a[f] / scale, b[f] / scale, rtol=0, atol=1e-9)
        assert abs(a[OUT_SIGMA_MIN] - b[OUT_SIGMA_MIN]) < 1e-7
        if a[OUT_SEGMENT] != b[OUT_SEGMENT]:  # a tie: the same P_r on two segments sharing a point
            np.testing.assert_allclose(a[OUT_POINT:OUT_POINT + 3], b[OUT_POINT:OUT_POINT + 3], atol=1e-9)


# --- any serial revolute URDF ---------------------------------------------------------------------

def test_a_bare_urdf_gets_generic_points_with_a_warning():
    path = builtin_urdfs()["ur5-paper"]
    with pytest.warns(GenericControlPointsWarning, match="generic") as caught:
        r = Robot.load(str(path))
    assert issubclass(caught[0].category, UserWarning)
    assert r.point_names == ("O", "J1", "J2", "J3", "J4", "J5", "J6", "G") and r.q0 is None
    assert [(s.proximal, s.distal, s.joint) for s in r.segments] == [(k, k + 1, k) for k in range(7)]
    q = np.array([0.3, -1.0, 1.2, -0.4, 0.9, 2.0])
    data = r.model.createData()
    pin.framesForwardKinematics(r.model, data, q)
    expected = [data.oMi[j].translation for j in range(7)] + [data.oMf[r.model.getFrameId("tool0")].translation]
    np.testing.assert_allclose(r.kinematics(q).points, expected, atol=1e-12)


def chain_urdf(joints: list[tuple[str, str, str]], limits: str = 'lower="-3" upper="3"') -> str:
    """A URDF of boxes joined by (name, type, parent link) joints, each 0.1 m along z."""
    links = {"base"} | {f"l_{n}" for n, _, _ in joints}
    box = '<collision><geometry><box size="0.02 0.02 0.1"/></geometry></collision>'
    body = "".join(f'<link name="{lk}">{box}</link>' for lk in sorted(links))
    for name, kind, parent in joints:
        limit = f'<limit effort="1" velocity="1" {limits if kind != "continuous" else ""}/>'
        body += (f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="l_{name}"/>'
                 f'<origin xyz="0 0 0.1"/><axis xyz="0 1 0"/>{limit}</joint>')
    return f'<?xml version="1.0"?><robot name="t">{body}</robot>'


def write(tmp_path, text, name="arm.urdf"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_two_joint_arm_loads_and_its_kernel_matches_numpy(tmp_path):
    path = write(tmp_path, chain_urdf([("j1", "revolute", "base"), ("j2", "revolute", "l_j1")]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GenericControlPointsWarning)
        r = Robot(path, ee_frame="l_j2")
    assert r.nv == 2 and len(r.segments) == 3
    q = np.array([0.4, -0.7])
    target = Target.hold(r.ee_pose(q).translation + 0.01, r.ee_pose(q).rotation)
    obstacles = Obstacles.from_arrays([[0.05, 0.0, 0.25]], radii=0.02)
    a = Controller(r, Params(), "I", backend="auto").step(q, target, obstacles)
    b = Controller(r, Params(), "I", backend="numpy").step(q, target, obstacles)
    np.testing.assert_allclose(a.qd, b.qd, atol=1e-9)


@pytest.mark.parametrize("joints, limits, words", [
    ([("j1", "revolute", "base"), ("j2", "prismatic", "l_j1")], 'lower="-3" upper="3"', "joint 'j2' is JointModelP"),
    ([("j1", "revolute", "base"), ("j2", "continuous", "l_j1")], None, "joint 'j2' is continuous"),
    ([("j1", "revolute", "base"), ("j2", "revolute", "l_j1"), ("j3", "revolute", "l_j1")], 'lower="-3" upper="3"',
     "joint 'j3' hangs from 'j1'"),
    ([("j1", "revolute", "base")], 'lower="1" upper="1"', "joint 'j1' has limits [1, 1] rad"),
    ([(f"j{i}", "revolute", "base" if i == 1 else f"l_j{i - 1}") for i in range(1, 9)], 'lower="-3" upper="3"',
     "nv = 8"),
])
def test_a_urdf_that_is_not_a_serial_revolute_chain_is_refused_naming_the_joint(tmp_path, joints, limits, words):
    path = write(tmp_path, chain_urdf(joints, limits or ""))
    with pytest.raises(InputError) as exc:
        Robot(path, ee_frame="base")
    assert exc.value.field == "robot" and words in exc.value.problem, exc.value.problem


def test_the_panda_urdf_without_its_spec_names_its_first_finger_joint():
    with pytest.raises(InputError, match="joint 'panda_finger_joint1' is JointModelPY, not revolute"):
        Robot(builtin_urdfs()["panda"], ee_frame="panda_hand_tcp")


def spec_file(tmp_path, edit=lambda t: t) -> str:
    text = (resources.files("cobot_avoidance.robots") / "ur5.toml").read_text()
    return str(write(tmp_path, edit(text), "arm.toml"))


def test_a_spec_file_path_loads_like_a_built_in(tmp_path):
    r = Robot.load(spec_file(tmp_path))
    q = np.array([0.3, -1.0, 1.2, -0.4, 0.9, 2.0])
    np.testing.assert_array_equal(r.kinematics(q).points, robot("ur5").kinematics(q).points)


@pytest.mark.parametrize("edit, words", [
    (lambda t: t.replace('frame = "wrist_1_joint"', 'frame = "wrist_one"'), "frame 'wrist_one' is not in the model"),
    (lambda t: t.replace('{ name = "C1-D",  from = "C1", to = "D",  joint = 3 }',
                         '{ name = "C1-D",  from = "C1", to = "D",  joint = 2 }'), "segment 'C1-D' is not rigid"),
    (lambda t: t.replace('to = "G",  joint = 6', 'to = "Z",  joint = 6'), "names no point ('Z')"),
    (lambda t: t.replace('q0 = [0.0, ', 'q0 = ['), "q0 has 5 angles"),
    (lambda t: t + '\nlock = { elbow = 0.0 }\n', "lock names no joint 'elbow'"),
])
def test_a_broken_spec_is_refused_naming_what_is_wrong(tmp_path, edit, words):
    with pytest.raises(InputError) as exc:
        Robot.load(spec_file(tmp_path, edit))
    assert exc.value.field == "robot" and words in exc.value.problem, exc.value.problem


# --- scenarios: the robot's default q0 and its nv ---------------------------------------------------

@pytest.mark.parametrize("name", NAMES)
def test_a_scenario_without_q0_starts_at_the_robots_default(name):
    sc = scenario_from_dict({"name": "x", "robot": name, "duration": 0.01, "dt": 0.001})
    np.testing.assert_array_equal(sc.q0, np.array(spec_table(name)["q0"]))


def test_a_panda_scenario_names_its_seven_joints():
    with pytest.raises(InputError) as exc:
        scenario_from_dict({"name": "x", "robot": "panda", "duration": 0.01, "dt": 0.001, "q0": [0.0] * 6})
    assert exc.value.field == "q0" and "must have 7 entries" in exc.value.problem
    assert "7 joint angles" in exc.value.allowed
    with pytest.raises(InputError) as exc:
        scenario_from_dict({"name": "x", "robot": "panda", "duration": 0.01, "dt": 0.001, "q0": [0.0] * 7})
    assert exc.value.field == "q0[3]" and "outside the joint limits" in exc.value.problem
