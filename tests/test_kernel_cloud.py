"""The compiled step's cloud index (issue 13): it skips the far points, and changes no result.

``Obstacles.from_points`` groups a large cloud by voxel (``clouds.CloudIndex``) and the kernel skips
the groups that cannot hold the closest pair (``_kernel.c``, ``cloud_pairs``). Oracles: the closest
pair by brute force over every point (``segment_sphere_distances``, numpy, independent of the
kernel), the same points without an index (``Obstacles.from_arrays``: the kernel's plain pass over
every point, in order) and the numpy backend.
"""

import numpy as np
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Target, segment_sphere_distances
from cobot_avoidance.clouds import INDEX_MIN_POINTS, cloud_index
from cobot_avoidance.controller import OUT_CYCLE_TIME, OUT_OVERRUN, OUT_SIZE

pytestmark = pytest.mark.usefixtures("kernel_built")

#: The result fields that are results of the law (the wall time and its overrun flag are not).
FIELDS = [i for i in range(OUT_SIZE) if i not in (OUT_CYCLE_TIME, OUT_OVERRUN)]


def far_cloud(robot, q, n, near, seed):
    """n points, all but `near` of them 0.4-2 m from every link axis, `near` within 0.05-0.3 m of a
    movable link; returned in random order, with random velocities."""
    rng = np.random.default_rng(seed)
    pts = robot.kinematics(q).points
    sa, sb = robot.segment_endpoints
    a, b = pts[sa], pts[sb]
    movable = np.flatnonzero(robot.segment_joints > 0)

    def around(count, segs, lo, hi):
        out = []
        while sum(len(o) for o in out) < count:
            s = rng.choice(segs, 4 * count)
            u = rng.normal(size=(4 * count, 3))
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            c = a[s] + rng.uniform(0.0, 1.0, (4 * count, 1)) * (b[s] - a[s]) + u * rng.uniform(lo, hi, (4 * count, 1))
            d = segment_sphere_distances(a, b, c, np.zeros(len(c)))[0].min(axis=0)
            out.append(c[(d >= lo) & (d <= hi)])
        return np.concatenate(out)[:count]

    p = np.concatenate([around(near, movable, 0.05, 0.3), around(n - near, np.arange(len(sa)), 0.4, 2.0)])
    order = rng.permutation(n)
    return p[order], rng.normal(0.0, 0.3, (n, 3))


def brute_force_pair(robot, q, points, radius, link_r):
    """(segment, obstacle, d_o, clearance) over every (segment, point) pair; ties to the lowest point
    index, then segment (the kernel's plain pass)."""
    pts = robot.kinematics(q).points
    sa, sb = robot.segment_endpoints
    d = segment_sphere_distances(pts[sa], pts[sb], points, np.full(len(points), radius))[0] - link_r[:, None]
    dm = np.where((robot.segment_joints > 0)[:, None], d, np.inf)
    best = dm.min()
    s_idx, m_idx = np.nonzero(dm == best)
    m = int(m_idx.min())
    return int(s_idx[m_idx == m].min()), m, float(best), float(d.min())


@pytest.fixture
def target(ur5, q0):
    pose = ur5.ee_pose(q0)
    return Target.hold(pose.translation.copy(), pose.rotation.copy())


@pytest.mark.parametrize("shape", ["flat", "line", "one point", "far"])
def test_cloud_index_covers_every_point_once_and_bounds_its_blocks(shape):
    rng = np.random.default_rng(1)
    p = rng.uniform(-2.0, 2.0, (20_000, 3)) * [1.0, 0.5, 0.1]  # a flat cloud: uneven voxels
    if shape == "line":  # one long voxel row: the grid is coarsened to at most 2 P / 4 + 8 voxels
        p[:, 1:] = 0.0
    elif shape == "one point":
        p[:] = [0.3, -0.2, 0.1]
    elif shape == "far":  # far from the origin: R_b's rounding margin scales with it
        p += 1e6
    r = np.full(len(p), 0.03)
    ix = cloud_index(np.ascontiguousarray(p), r)
    first, count = ix.blocks[:, 4].astype(int), ix.blocks[:, 5].astype(int)
    np.testing.assert_array_equal(np.sort(ix.order), np.arange(len(p)))  # a permutation
    np.testing.assert_array_equal(first, np.r_[0, np.cumsum(count)[:-1]])  # blocks in turn
    assert count.min() >= 1 and count.sum() == len(p)
    members = ix.order.astype(int)
    block = np.repeat(np.arange(len(count)), count)
    reach = np.linalg.norm(p[members] - ix.blocks[block, :3], axis=1) + r[members]
    assert (reach <= ix.blocks[block, 3]).all() and len(count) <= 2 * len(p) // 4 + 8
    assert not ix.blocks.flags.writeable and not ix.order.flags.writeable
    assert cloud_index(p[:INDEX_MIN_POINTS - 1], r[:INDEX_MIN_POINTS - 1]) is None


def test_from_points_is_read_only_and_indexed():
    p = np.random.default_rng(2).uniform(-1.0, 1.0, (INDEX_MIN_POINTS, 3))
    cloud = Obstacles.from_points(p, 0.01)
    assert cloud.index is not None and cloud.with_stamp(1.0).index is cloud.index
    assert cloud.moved(0.1).index is None  # other positions: no index
    with pytest.raises(ValueError):
        cloud.positions[0, 0] = 5.0
    p[0, 0] = 5.0  # the caller's array is not the cloud's
    assert cloud.positions[0, 0] != 5.0


@pytest.mark.parametrize("mode", ["I", "II", "III"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_indexed_step_is_the_brute_force_pair_and_the_plain_pass(ur5, q0, target, mode, seed):
    points, vel = far_cloud(ur5, q0, 20_000, 40, seed)
    radius = 0.02
    cloud = Obstacles.from_points(points, radius, vel)
    plain = Obstacles.from_arrays(points, vel, radius)  # no index
    assert cloud.index is not None and plain.index is None
    ctrl = Controller(ur5, Params.preset("paper"), mode, backend="kernel")
    s, m, d, clearance = brute_force_pair(ur5, q0, points, radius, ctrl._link_r)
    # the scene exercises the cull: most points are in blocks whose bound is beyond the closest pair
    pts = ur5.kinematics(q0).points
    sa, sb = ur5.segment_endpoints
    ix = cloud.index
    bound = (segment_sphere_distances(pts[sa], pts[sb], ix.blocks[:, :3], ix.blocks[:, 3])[0]
             - ctrl._link_r[:, None]).min(axis=0)
    assert ix.blocks[bound > d, 5].sum() > 0.9 * len(points)
    res = ctrl.step(q0, target, cloud)
    assert (res.pair.segment, res.pair.obstacle) == (s, m)
    assert res.pair.distance == pytest.approx(d, abs=1e-12)
    assert res.clearance == pytest.approx(clearance, abs=1e-12)
    ctrl_plain = Controller(ur5, Params.preset("paper"), mode, backend="kernel")
    ref = ctrl_plain.step(q0, target, plain)
    np.testing.assert_array_equal(res.out[FIELDS], ref.out[FIELDS])
    ctrl_np = Controller(ur5, Params.preset("paper"), mode, backend="numpy")
    np.testing.assert_allclose(res.out[FIELDS], ctrl_np.step(q0, target, cloud).out[FIELDS], atol=1e-9, rtol=0)


def test_indexed_step_breaks_exact_ties_by_index_as_the_plain_pass(ur5, q0, target):
    """Copies of the nearest point at random indices: the lowest index wins, as in the plain pass
    (quicksort leaves the copies of one voxel in any order inside the index)."""
    points, vel = far_cloud(ur5, q0, 20_000, 40, 3)
    s, m, d, _ = brute_force_pair(ur5, q0, points, 0.02, np.zeros(len(ur5.segment_endpoints[0])))
    rng = np.random.default_rng(3)
    copies = rng.choice(len(points), 30, replace=False)
    points[copies] = points[m]
    low = int(min(m, copies.min()))
    ctrl = Controller(ur5, Params.preset("paper"), "I", backend="kernel")
    res = ctrl.step(q0, target, Obstacles.from_points(points, 0.02, vel))
    ref = Controller(ur5, Params.preset("paper"), "I", backend="kernel").step(
        q0, target, Obstacles.from_arrays(points, vel, 0.02))
    assert res.pair.obstacle == ref.pair.obstacle == brute_force_pair(ur5, q0, points, 0.02, ctrl._link_r)[1]
    assert res.pair.obstacle == low or ctrl._link_r.any()  # (link radii may pick another segment's point)
    np.testing.assert_array_equal(res.out[FIELDS], ref.out[FIELDS])


@pytest.mark.parametrize("mode", ["I", "III"])
def test_indexed_safe_step_equals_the_plain_pass_and_numpy(ur5, q0, target, mode):
    """The smooth law collects every pair within r_sup: the cull keeps those blocks too."""
    points, vel = far_cloud(ur5, q0, 8_000, 60, 7)
    cloud = Obstacles.from_points(points, 0.01, vel)
    res = Controller(ur5, Params.preset("safe"), mode, backend="kernel").step(q0, target, cloud)
    ref = Controller(ur5, Params.preset("safe"), mode, backend="kernel").step(
        q0, target, Obstacles.from_arrays(points, vel, 0.01))
    np.testing.assert_array_equal(res.out[FIELDS], ref.out[FIELDS])
    by_numpy = Controller(ur5, Params.preset("safe"), mode, backend="numpy").step(q0, target, cloud)
    np.testing.assert_allclose(res.out[FIELDS], by_numpy.out[FIELDS], atol=1e-9, rtol=0)
    assert res.activation > 0.0


def test_an_index_beside_writable_arrays_is_not_used(ur5, q0, target):
    """An index is trusted only beside read-only arrays (they cannot have moved since it was built):
    with the cloud's index but other, writable positions, the step is still the brute-force pair."""
    points, vel = far_cloud(ur5, q0, 10_000, 20, 5)
    cloud = Obstacles.from_points(points, 0.02, vel)
    moved = points.copy()
    far = int(np.argmax(np.linalg.norm(moved - moved.mean(axis=0), axis=1)))
    moved[far] = ur5.kinematics(q0).points[3] + [0.0, 0.0, 0.04]  # a far point now on the arm
    stale = Obstacles(moved, vel.copy(), np.full(len(moved), 0.02), index=cloud.index)
    ctrl = Controller(ur5, Params.preset("paper"), "I", backend="kernel")
    s, m, d, clearance = brute_force_pair(ur5, q0, moved, 0.02, ctrl._link_r)
    res = ctrl.step(q0, target, stale)
    assert m == far and (res.pair.segment, res.pair.obstacle) == (s, m)
    assert res.pair.distance == pytest.approx(d, abs=1e-12) and res.clearance == pytest.approx(clearance, abs=1e-12)
