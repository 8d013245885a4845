"""One control step with a 100 000-point cloud (issue 13: median <= 2 ms).

The scene: ``bench_scene.make_scene``'s 100 000 spheres of 0.05 m around the fixed-pose arm (1 000 of
them inside the influence radius, moving towards a link at 0.25 m/s; the others 0.1-1 m from the
nearest link axis), given to the controller as a cloud: ``Obstacles.from_points`` of their centres,
radius and velocities. One ``Controller(robot, Params.preset("paper"), mode).step`` per round, the
compiled kernel (the default backend); the obstacle set is built once, outside the timing, as a
camera driver would build it once per frame. Building it (``from_points``: the checks, read-only
copies and the voxel index the step uses to skip far points, ``clouds.CloudIndex``) is timed apart
(``test_cloud_build``): a frame's cost, shared by the steps until the next frame.
"""

import pytest

from bench_scene import MODES, OBSTACLE_RADIUS, make_scene
from cobot_avoidance import Controller, Obstacles, Params

N_POINTS = 100_000


@pytest.fixture(scope="module")
def cloud(robot, q0, params):
    scene = make_scene(robot, q0, N_POINTS, params)
    return Obstacles.from_points(scene.positions, OBSTACLE_RADIUS, scene.velocities)


@pytest.fixture(scope="module")
def cloud_arrays(robot, q0, params):
    scene = make_scene(robot, q0, N_POINTS, params)
    return scene.positions.copy(), scene.velocities.copy()


def test_cloud_build(bench, cloud_arrays):
    points, velocities = cloud_arrays
    built = Obstacles.from_points(points, OBSTACLE_RADIUS, velocities)
    assert built.index is not None and len(built) == N_POINTS
    bench.benchmark.group = f"cloud build N={N_POINTS}"
    bench.measure(lambda: Obstacles.from_points(points, OBSTACLE_RADIUS, velocities), kind="cloud-build",
                  case=f"cloud build N={N_POINTS}", n_obstacles=N_POINTS, blocks=int(built.index.blocks.shape[0]))


@pytest.mark.parametrize("mode", MODES)
def test_cloud_step(bench, robot, q0, target, cloud, mode):
    ctrl = Controller(robot, Params.preset("paper"), mode)
    first = ctrl.step(q0, target, cloud)
    assert first.activation > 0.0, "the cloud must put points inside the influence radius"
    bench.benchmark.group = f"cloud step N={N_POINTS}"
    bench.measure(lambda: ctrl.step(q0, target, cloud), kind="cloud-step", case=f"cloud step mode {mode} N={N_POINTS}",
                  mode=mode, n_obstacles=N_POINTS, backend=getattr(ctrl, "backend", "default"),
                  activation=float(first.activation), clearance_m=float(first.clearance),
                  scene_checksum=float(cloud.positions.sum()), target_median_us=2000.0)
