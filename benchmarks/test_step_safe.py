"""The `safe` preset's step (issue 13): the smooth law and the limits, compiled, beside the paper law's.

``Controller(robot, SAFE, M)``, SAFE = ``Params.preset("safe")`` as users build it, in the kernel:
capsule radii, the smooth law, scale saturation, the UR5's acceleration and jerk limits, the joint
position limits, the floor (z = 0) and self-clearance pairs, on N = 1 and N = 1 000 obstacles of each shape:

* ``spheres``: ``bench_scene.make_scene`` (radius 0.05 m, ``max(1, N // 100)`` moving at a link);
* ``capsules``: the same centres and velocities, each a capsule of radius 0.03 m and core length 0.1 m
  along a random direction;
* ``boxes``: the same centres and velocities, boxes of half extents 0.02-0.05 m at a random orientation;
* ``mixed``: a third of each, in turn.

The paper law's step (``Params()``, the kernel) is timed on the same scene and mode in the same test,
just before and just after (``paper_median_us``, and how much it drifted between the two, a sign of the
load), so that the ratio of issue 13 (safe ≤ 2× paper at N = 1) is measured in the same run.
"""

from __future__ import annotations

import numpy as np
import pytest

import summarize
from bench_scene import MODES, SEED, make_scene, per_call
from cobot_avoidance import Controller, Obstacles, Params
from cobot_avoidance.obstacles import Box, Capsule, Sphere

SHAPES = ("spheres", "capsules", "boxes", "mixed")
SAFE = Params.preset("safe")
SAFE_N = (1, 1000)


def shaped(spheres: Obstacles, shape: str, seed: int) -> Obstacles:
    """The sphere scene with each obstacle made a sphere, a capsule or a box of about its size."""
    if shape == "spheres":
        return spheres
    rng = np.random.default_rng(seed)
    kinds = {"capsules": ("capsule",), "boxes": ("box",), "mixed": ("sphere", "capsule", "box")}[shape]
    out = []
    for k, (c, v) in enumerate(zip(spheres.positions, spheres.velocities)):
        kind = kinds[k % len(kinds)]
        u = rng.normal(size=3)
        u *= 0.05 / np.linalg.norm(u)
        if kind == "sphere":
            out.append(Sphere(c, 0.05, v))
        elif kind == "capsule":
            out.append(Capsule(c - u, c + u, 0.03, v))
        else:
            out.append(Box(c, rng.uniform(0.02, 0.05, 3), rng.uniform(-np.pi, np.pi, 3), v))
    return Obstacles.of(out)


@pytest.fixture(scope="session")
def shaped_scenes(robot, q0, params) -> dict[tuple[str, int], Obstacles]:
    return {(shape, n): shaped(make_scene(robot, q0, n, params), shape, SEED + 7 * n)
            for shape in SHAPES for n in SAFE_N}


@pytest.mark.parametrize("n", SAFE_N)
@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("mode", MODES)
def test_safe_step(bench, robot, q0, target, shaped_scenes, mode, shape, n):
    obstacles = shaped_scenes[shape, n]
    safe = Controller(robot, SAFE, mode)
    paper = Controller(robot, Params(), mode)
    assert safe.backend == "kernel" and paper.backend == "kernel"
    first = safe.step(q0, target, obstacles)
    assert first.activation > 0.0, "the scene must engage the smooth law"
    run_safe = (lambda: safe.step(q0, target, obstacles))  # noqa: E731
    run_paper = (lambda: paper.step(q0, target, obstacles))  # noqa: E731
    warmup = bench.config.getoption("--bench-warmup")
    rounds = max(bench.rounds_for(run_safe), 20)
    for _ in range(warmup):
        run_paper()
    before = per_call(run_paper, rounds)
    bench.benchmark.group = f"safe step N={n}"
    row = bench.measure(run_safe, kind="safe-step", case=f"safe step mode {mode} {shape} N={n}", mode=mode,
                        shape=shape, n_obstacles=n, backend=safe.backend, activation=float(first.activation),
                        saturated=bool(first.saturated), scene_checksum=float(obstacles.positions.sum()))
    after = per_call(run_paper, rounds)
    if "median_us" in row:
        paper_us = float(np.median(before + after)) * 1e6
        drift = abs(np.median(before) - np.median(after)) / np.median(before + after)
        row.update(paper_median_us=paper_us, ratio_to_paper=row["median_us"] / paper_us, paper_drift=float(drift))
        row["targets"] = {d: bool(ok) for d, ok in summarize.check_targets(row)}  # the row already recorded
        bench.benchmark.extra_info.update(row)


def test_safe_step_numpy(bench, robot, q0, target, shaped_scenes):
    """The numpy reference of the same step (N = 1 spheres, mode II): what the kernel replaces."""
    obstacles = shaped_scenes["spheres", 1]
    ctrl = Controller(robot, SAFE, "II", backend="numpy")
    bench.benchmark.group = "safe step N=1"
    bench.measure(lambda: ctrl.step(q0, target, obstacles), kind="safe-step-alt",
                  case="safe step[numpy] mode II spheres N=1", mode="II", shape="spheres", n_obstacles=1,
                  backend="numpy")
