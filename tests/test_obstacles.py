"""Obstacle shapes (issue 8): distances against Coal and brute-force sampling, witnesses, the law
with any mix of shapes, and the compiled step against the numpy reference.

Oracles: Coal's capsule–capsule and capsule–box distances (GJK/EPA, a different algorithm), and dense
sampling of both segments (or of the segment against the box's signed distance written here).
"""

from __future__ import annotations

import coal
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cobot_avoidance import Box, Capsule, Controller, InputError, Obstacles, Params, Robot, Sphere, Target
from cobot_avoidance.controller import (OUT_CLEARANCE, OUT_CYCLE_TIME, OUT_DISTANCE, OUT_OBSTACLE, OUT_OVERRUN,
                                        OUT_SEGMENT, OUT_SIGMA_MIN, OUT_SIZE)
from cobot_avoidance.link_radii import link_radii
from cobot_avoidance.geometry import segment_box_distance, segment_segment_distances
from cobot_avoidance.obstacles import rpy_matrix

ROBOT = Robot.load("ur5")
Q0 = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])


def _rotation_z_to(u):
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ u)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(z, u)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def _coal_segment(p, q):
    """A zero-radius Coal capsule on [p, q] (a sphere of radius 0 when p = q) and its placement."""
    axis = q - p
    length = float(np.linalg.norm(axis))
    T = coal.Transform3s()
    T.setTranslation(0.5 * (p + q))
    if length < 1e-12:
        return coal.Sphere(0.0), T
    T.setRotation(_rotation_z_to(axis / length))
    return coal.Capsule(0.0, length), T


def coal_distance(shape1, T1, shape2, T2) -> float:
    """Coal's distance with a tight GJK tolerance: its default (1e-6 relative) left 1.06e-7 m on a 1e-6 m
    segment hypothesis found, above the comparisons' 1e-7 m."""
    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-12
    return float(coal.distance(shape1, T1, shape2, T2, req, coal.DistanceResult()))


def sampled_segment_segment(p1, q1, p2, q2, n=801) -> float:
    s = np.linspace(0.0, 1.0, n)
    A = p1 + s[:, None] * (q1 - p1)
    B = p2 + s[:, None] * (q2 - p2)
    return float(np.sqrt(((A[:, None, :] - B[None, :, :]) ** 2).sum(-1)).min())


def box_sd(p, c, R, h):
    """Signed distance of points p (N, 3) from a box (an SDF written independently of the library)."""
    local = (p - c) @ R
    q = np.abs(local) - h
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(q.max(axis=-1), 0.0)
    return outside + inside


# -- segment–segment -------------------------------------------------------------------------

CASES = {
    "crossing": ([0, 0, 0], [1, 0, 0], [0.5, -0.5, 0.2], [0.5, 0.5, 0.2]),
    "parallel-overlap": ([0, 0, 0], [1, 0, 0], [0.3, 0.1, 0], [1.6, 0.1, 0]),
    "parallel-apart": ([0, 0, 0], [1, 0, 0], [1.3, 0.2, 0], [2.0, 0.2, 0]),
    "collinear": ([0, 0, 0], [1, 0, 0], [1.5, 0, 0], [2.5, 0, 0]),
    "degenerate-obstacle": ([0, 0, 0], [1, 0, 0], [0.4, 0.3, 0], [0.4, 0.3, 0]),
    "degenerate-link": ([0.2, 0.2, 0.2], [0.2, 0.2, 0.2], [0, 0, 0], [1, 0, 0]),
    "both-degenerate": ([0.2, 0.2, 0.2], [0.2, 0.2, 0.2], [0.5, 0, 0], [0.5, 0, 0]),
    "end-to-end": ([0, 0, 0], [1, 0, 0], [1.2, 0.3, 0], [2, 1, 0]),
    "intersecting": ([0, 0, 0], [1, 0, 0], [0.5, -0.5, 0], [0.5, 0.5, 0]),
}


@pytest.mark.parametrize("case", CASES)
def test_segment_segment_distance_matches_coal_and_sampling(case):
    p1, q1, p2, q2 = (np.array(v, dtype=float) for v in CASES[case])
    d, s, t = segment_segment_distances(p1[None], q1[None], p2[None], q2[None])
    sampled = sampled_segment_segment(p1, q1, p2, q2)
    assert d[0, 0] <= sampled + 1e-12 and d[0, 0] == pytest.approx(sampled, abs=2e-3)
    # the returned points realise the distance
    P = p1 + s[0, 0] * (q1 - p1)
    Q = p2 + t[0, 0] * (q2 - p2)
    assert np.linalg.norm(P - Q) == pytest.approx(d[0, 0], abs=1e-12)
    c1, T1 = _coal_segment(p1, q1)
    c2, T2 = _coal_segment(p2, q2)
    assert d[0, 0] == pytest.approx(max(coal_distance(c1, T1, c2, T2), 0.0), abs=1e-7)


def test_parallel_overlap_takes_the_middle_of_the_contact():
    d, s, t = segment_segment_distances(np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]]),
                                        np.array([[0.3, 0.1, 0]]), np.array([[1.6, 0.1, 0]]))
    assert d[0, 0] == pytest.approx(0.1)
    assert s[0, 0] == pytest.approx(0.65)  # the overlap is x in [0.3, 1.0]


def test_a_sphere_is_the_paper_closed_form():
    from cobot_avoidance.geometry import segment_sphere_distances

    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(8, 3)), rng.normal(size=(8, 3))
    c = rng.normal(size=(20, 3))
    d, s, _ = segment_segment_distances(a, b, c, c)
    d0, x0 = segment_sphere_distances(a, b, c, np.zeros(20))
    np.testing.assert_allclose(d, d0, atol=1e-15)
    np.testing.assert_allclose(s, x0, atol=1e-15)


coord = st.floats(-1.0, 1.0, allow_nan=False)
point = st.tuples(coord, coord, coord).map(np.array)


@settings(max_examples=300, deadline=None)
@given(point, point, point, point, st.booleans())
def test_segment_segment_distance_is_coals_on_random_segments(p1, q1, p2, q2, parallel):
    if parallel:  # the hard case for closed forms: a parallel copy
        q2 = p2 + (q1 - p1) * 0.7
    d, s, t = segment_segment_distances(p1[None], q1[None], p2[None], q2[None])
    c1, T1 = _coal_segment(p1, q1)
    c2, T2 = _coal_segment(p2, q2)
    # 5e-6: Coal's GJK stops at its tolerance (seen: 1.4e-6 m off for a point on a 0.25 m segment)
    assert d[0, 0] == pytest.approx(max(coal_distance(c1, T1, c2, T2), 0.0), abs=5e-6)
    assert 0.0 <= s[0, 0] <= 1.0 and 0.0 <= t[0, 0] <= 1.0
    P, Q = p1 + s[0, 0] * (q1 - p1), p2 + t[0, 0] * (q2 - p2)
    assert np.linalg.norm(P - Q) == pytest.approx(d[0, 0], abs=1e-12)  # the points realise it


# -- segment–box -----------------------------------------------------------------------------

def _coal_box(c, R, h):
    T = coal.Transform3s()
    T.setTranslation(np.asarray(c, float))
    T.setRotation(R)
    return coal.Box(*(2.0 * np.asarray(h, float))), T


BOX = (np.array([0.5, 0.1, 0.3]), rpy_matrix([0.3, -0.2, 0.7]), np.array([0.2, 0.1, 0.15]))


@settings(max_examples=300, deadline=None)
@given(point, point, st.sampled_from(["random", "point", "parallel-face", "through"]))
def test_segment_box_distance_matches_coal_outside_and_sampling_everywhere(p, q, kind):
    c, R, h = BOX
    p = c + p * 0.6
    q = c + q * 0.6
    if kind == "point":
        q = p.copy()
    elif kind == "parallel-face":  # along the box's x axis, above its +z face
        p = c + R @ np.array([-0.5, 0.02, h[2] + 0.05])
        q = c + R @ np.array([0.5, 0.02, h[2] + 0.05])
    elif kind == "through":
        p, q = c - R @ np.array([0.5, 0.01, 0.02]), c + R @ np.array([0.5, 0.01, 0.02])
    d, t, w, n = segment_box_distance(p, q - p, c, R, h)
    ts = np.linspace(0.0, 1.0, 4001)
    sampled = box_sd(p + ts[:, None] * (q - p), c, R, h)
    assert d <= sampled.min() + 1e-12  # exact minimum: never above a sample
    assert d == pytest.approx(sampled.min(), abs=1e-3 * max(1.0, np.linalg.norm(q - p)))
    assert box_sd((p + t * (q - p))[None], c, R, h)[0] == pytest.approx(d, abs=1e-12)
    if kind == "parallel-face":
        assert d == pytest.approx(0.05) and t == pytest.approx(0.5)  # the middle of the contact
        np.testing.assert_allclose(n, R[:, 2], atol=1e-12)
    if d > 1e-6:  # separated: Coal's GJK agrees, the witness is on the box, the normal points at P_r
        cs, Ts = _coal_segment(p, q)
        cb, Tb = _coal_box(c, R, h)
        assert d == pytest.approx(coal_distance(cs, Ts, cb, Tb), abs=1e-7)
        assert abs(box_sd(w[None], c, R, h)[0]) < 1e-12
        np.testing.assert_allclose(n, (p + t * (q - p) - w) / d, atol=1e-9)
    else:  # P_r inside: the normal is that of the nearest face, the witness on that face
        assert abs(box_sd(w[None], c, R, h)[0]) < 1e-12
        local = R.T @ n  # a face normal, or at an edge the mean of the nearest faces' normals
        k = int(np.count_nonzero(np.abs(local) > 1e-9))
        assert np.linalg.norm(n) == pytest.approx(1.0) and np.abs(local).max() == pytest.approx(1.0 / np.sqrt(k))


# -- the set of obstacles --------------------------------------------------------------------

def test_shapes_pack_into_one_set_with_kinds_and_index_order():
    obs = Obstacles.of([Box([0.6, 0, 0.1], [0.3, 0.4, 0.1]), Sphere([0.5, 0, 0.4], 0.05, [0, 0.2, 0]),
                        Capsule([0.5, -0.3, 0.4], [0.5, -0.3, 0.7], 0.04, [0, 0.3, 0])])
    assert len(obs) == 3 and obs.n_capsules == 2 and obs.n_boxes == 1
    assert [obs.kind(k) for k in range(3)] == ["sphere", "capsule", "box"]  # capsules first
    np.testing.assert_allclose(obs.b[0], obs.positions[0])  # a sphere is a = b
    np.testing.assert_allclose(obs.vb[1], [0, 0.3, 0])  # velocity_b defaults to velocity_a
    moved = obs.moved(0.5)
    np.testing.assert_allclose(moved.positions[1], [0.5, -0.15, 0.4])
    np.testing.assert_allclose(moved.b[1], [0.5, -0.15, 0.7])
    both = obs + Obstacles.from_points([[1.0, 1.0, 1.0], [1.1, 1.0, 1.0]], 0.01)
    assert len(both) == 5 and [both.kind(k) for k in range(5)] == ["sphere", "capsule", "sphere", "sphere", "box"]


def test_bad_shapes_are_input_errors():
    with pytest.raises(InputError, match="half_extents"):
        Obstacles.of([Box([0, 0, 0], [0.1, 0.0, 0.1])])
    with pytest.raises(InputError, match=r"obstacles\[0\]\.a"):
        Obstacles.of([Capsule([0, 0], [0, 0, 1], 0.1)])
    with pytest.raises(InputError, match="negative"):
        Obstacles.of([Capsule([0, 0, 0], [0, 0, 1], -0.1)])
    with pytest.raises(InputError, match="unknown shape"):
        Obstacles.of(["sphere"])


def hold(q) -> Target:
    pose = ROBOT.ee_pose(q)
    return Target.hold(pose.translation, pose.rotation)


def test_the_radius_ramp_uses_the_speed_of_the_capsules_closest_point():
    """A bar swinging about its end a (v_a = 0, v_b = 0.5 m/s): near a the obstacle is slow
    (r = r_inf), near b fast (r = r_sup)."""
    kin = ROBOT.kinematics(Q0)
    tool = kin.points[8]
    ctrl = Controller(ROBOT, Params(), "I")
    far, near = tool + [0.0, -0.6, 0.0], tool + [0.0, -0.12, 0.0]
    for closest_end, expected in (("a", 0.09), ("b", 0.15)):
        a, b = (near, far) if closest_end == "a" else (far, near)
        va, vb = np.zeros(3), np.array([0.0, 0.0, 0.5])  # a still, b moving at 0.5 m/s = v_sup
        res = ctrl.step(Q0, hold(Q0), Obstacles.capsules(a[None], b[None], 0.03, va[None], vb[None]))
        assert res.safety_radius == pytest.approx(expected, abs=1e-9), closest_end
        np.testing.assert_allclose(res.pair.witness, near, atol=1e-12)  # P_o: the bar's near end


def test_a_capsule_through_a_link_has_a_negative_distance_and_is_pushed_off():
    kin = ROBOT.kinematics(Q0)
    C1, D = kin.points[4], kin.points[5]  # the forearm
    mid = 0.5 * (C1 + D)
    bar = Obstacles.capsules((mid + [0.0, 0.0, -0.3])[None], (mid + [0.0, 0.0, 0.3])[None], 0.02)
    for preset in ("paper", "safe"):
        ctrl = Controller(ROBOT, Params.preset(preset), "I")
        res = ctrl.step(Q0, hold(Q0), bar)
        assert res.pair.distance < 0.0 and res.status == "avoiding"
        q = Q0.copy()  # pushed off within 50 ms (the safe law accelerates from rest within its limits)
        for _ in range(50):
            q = q + ctrl.step(q, hold(Q0), bar).qd * ctrl.params.dt
        kin1 = ROBOT.kinematics(q)
        d = segment_segment_distances(kin1.points[4][None], kin1.points[5][None], (mid + [0.0, 0.0, -0.3])[None],
                                      (mid + [0.0, 0.0, 0.3])[None])
        assert float(np.ravel(d[0])[0]) > 1e-3, preset  # the forearm's axis has left the bar's


def test_a_box_under_the_wrist_pushes_it_up():
    kin = ROBOT.kinematics(Q0)
    wrist = kin.points[6]
    table = Obstacles.of([Box(wrist - [0.0, 0.0, 0.13], [0.3, 0.3, 0.05])])  # top face 8 cm below E
    ctrl = Controller(ROBOT, Params(), "III")
    res = ctrl.step(Q0, hold(Q0), table)
    assert res.status == "avoiding"
    np.testing.assert_allclose(res.pair.direction, [0.0, 0.0, 1.0], atol=1e-9)
    kin1 = ROBOT.kinematics(Q0 + res.qd * 1e-3)
    low = min(kin1.points[k][2] for k in (5, 6, 7, 8))
    assert low >= min(kin.points[k][2] for k in (5, 6, 7, 8)) - 1e-12


# -- the compiled step with any shapes -------------------------------------------------------

@st.composite
def mixed_scenes(draw):
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    q = rng.uniform(-np.pi, np.pi, 6)
    centre = ROBOT.kinematics(q).points.mean(axis=0)
    shapes = []
    for _ in range(draw(st.integers(0, 6))):
        kind = draw(st.sampled_from(["sphere", "capsule", "box"]))
        c = centre + rng.uniform(-0.5, 0.5, 3)
        v = rng.normal(0.0, 0.3, 3) * (rng.random() < 0.6)
        if kind == "sphere":
            shapes.append(Sphere(c, rng.uniform(0.0, 0.1), v))
        elif kind == "capsule":
            shapes.append(Capsule(c, c + rng.normal(0.0, 0.2, 3) * (rng.random() < 0.9), rng.uniform(0.0, 0.08), v,
                                  v + rng.normal(0.0, 0.2, 3)))
        else:
            shapes.append(Box(c, rng.uniform(0.02, 0.3, 3), rng.uniform(-np.pi, np.pi, 3), v, rng.normal(0.0, 0.5, 3)))
    pose = ROBOT.ee_pose(q)
    target = Target(pose.translation + rng.normal(0.0, 0.03, 3), pose.rotation, rng.normal(0.0, 0.1, 3))
    return q, target, Obstacles.of(shapes), rng.uniform(-3, 3, 6)


FIELDS = [i for i in range(OUT_SIZE) if i not in (OUT_SEGMENT, OUT_SIGMA_MIN, OUT_CYCLE_TIME, OUT_OVERRUN)]


@settings(max_examples=300, deadline=None)
@given(mixed_scenes(), st.sampled_from(["I", "II", "III"]), st.sampled_from(["obstacle", "relative"]),
       st.sampled_from(["axis", "capsule"]))
def test_kernel_matches_numpy_with_spheres_capsules_and_boxes(scene, mode, radius_speed, link_radius):
    q, target, obstacles, last = scene
    params = Params(radius_speed=radius_speed, link_radius=link_radius)
    fast = Controller(ROBOT, params, mode, backend="kernel")
    plain = Controller(ROBOT, params, mode, backend="numpy")
    fast.last_qd = last
    plain.last_qd = last
    a = fast.step(q, target, obstacles).out
    b = plain.step(q, target, obstacles).out
    assert np.array_equal(np.isfinite(a), np.isfinite(b))
    fin = np.isfinite(b)
    scale = np.where(fin, np.maximum(1.0, np.abs(np.where(fin, b, 0.0))), 1.0)
    if a[OUT_SEGMENT] != b[OUT_SEGMENT] or a[OUT_OBSTACLE] != b[OUT_OBSTACLE]:
        # A tie of two pairs within rounding (a thin box through two links: both at depth −half thickness,
        # 3e-17 apart): the paper law's closest-pair rule is discontinuous there, so the commands may differ.
        # Oracle: both picks are minimal pairs by the obstacles' own distances; the choice-free fields agree.
        pts = ROBOT.kinematics(q).points
        seg_a, seg_b = ROBOT.segment_endpoints
        d, _ = obstacles.distances(pts[seg_a], pts[seg_b])
        if link_radius == "capsule":
            d = d - link_radii(ROBOT)[:, None]
        d = np.where((ROBOT.segment_joints > 0)[:, None], d, np.inf)
        for out in (a, b):
            assert d[int(out[OUT_SEGMENT]), int(out[OUT_OBSTACLE])] == pytest.approx(d.min(), abs=1e-12)
        fields = [OUT_DISTANCE, OUT_CLEARANCE]
        np.testing.assert_allclose(a[fields], b[fields], rtol=0, atol=1e-12)
        return
    f = [i for i in FIELDS if fin[i]]
    np.testing.assert_allclose(a[f] / scale[f], b[f] / scale[f], rtol=0, atol=1e-9)
