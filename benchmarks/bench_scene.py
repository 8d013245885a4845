"""The benchmark scene: obstacle counts, modes, and the fixed seeded obstacle set around the arm.

Kept apart from ``conftest.py`` under a name of its own, so that test files and scripts import it
without clashing with ``tests/conftest.py`` when both folders run in one session.
"""

from __future__ import annotations

import time

import numpy as np

from cobot_avoidance import Obstacles, Params, Robot, segment_sphere_distances
from cobot_avoidance.shaping import safety_radius

#: Obstacle counts of the step benchmarks.
N_OBSTACLES = (1, 10, 100, 1000, 10000)
MODES = ("I", "II", "III")
#: Seed of the obstacle scenes; scene N uses SEED + N.
SEED = 20210601
OBSTACLE_RADIUS = 0.05     # [m], docs/parameters.md
ACTIVE_SPEED = 0.25        # [m/s], speed of the obstacles placed inside the influence radius
SPREAD = (0.1, 1.0)        # [m], d_o of the other obstacles from the nearest link axis


def make_scene(robot: Robot, q: np.ndarray, n: int, params: Params, seed: int = SEED) -> Obstacles:
    """A fixed, seeded set of ``n`` spheres (radius 0.05 m) around the arm at ``q``.

    ``max(1, n // 100)`` obstacles are inside the influence radius of a movable link: d_o in
    [r_min + 0.01, r(0.25 m/s) − 0.01] m from its axis, moving towards it at 0.25 m/s, so the
    avoidance term is active. The others have d_o in [0.1, 1] m from the nearest link axis (rejection
    sampling on the exact distance) and random velocities of 0–0.5 m/s.
    """
    rng = np.random.default_rng(seed + n)
    pts = robot.kinematics(q).points
    sa, sb = robot.segment_endpoints
    a, b = pts[sa], pts[sb]
    movable = np.flatnonzero(robot.segment_joints > 0)
    r_active = safety_radius(ACTIVE_SPEED, params)
    lo_active, hi_active = params.r_min + 0.01, r_active - 0.01

    def sample(count, segs, d_lo, d_hi):
        s = rng.choice(segs, count)
        x = rng.uniform(0.1, 0.9, count)
        u = rng.normal(size=(count, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        centre = a[s] + x[:, None] * (b[s] - a[s]) + u * (OBSTACLE_RADIUS + rng.uniform(d_lo, d_hi, count))[:, None]
        return centre, u

    n_active = max(1, n // 100)
    pos, vel = [], []
    while sum(len(p) for p in pos) < n_active:
        c, u = sample(4 * n_active, movable, lo_active, hi_active)
        d = segment_sphere_distances(a, b, c, np.full(len(c), OBSTACLE_RADIUS))[0].min(axis=0)
        keep = (d >= lo_active - 1e-9) & (d <= hi_active + 1e-9)
        pos.append(c[keep])
        vel.append(-ACTIVE_SPEED * u[keep])
    n_rest = n - n_active
    rest_p, rest_v = [], []
    while sum(len(p) for p in rest_p) < n_rest:
        c, _ = sample(2 * n_rest + 8, np.arange(len(sa)), *SPREAD)
        d = segment_sphere_distances(a, b, c, np.full(len(c), OBSTACLE_RADIUS))[0].min(axis=0)
        c = c[d >= SPREAD[0]]
        w = rng.normal(size=c.shape)
        w *= (rng.uniform(0.0, 0.5, len(c)) / np.linalg.norm(w, axis=1))[:, None]
        rest_p.append(c)
        rest_v.append(w)
    P = np.concatenate(pos)[:n_active]
    V = np.concatenate(vel)[:n_active]
    if n_rest:
        P = np.concatenate([P, np.concatenate(rest_p)[:n_rest]])
        V = np.concatenate([V, np.concatenate(rest_v)[:n_rest]])
    order = rng.permutation(n)  # the active ones are not all at the front
    return Obstacles.from_arrays(P[order], V[order], OBSTACLE_RADIUS)


def per_call(fn, rounds: int) -> list[float]:
    """Wall time of each of ``rounds`` calls of ``fn``, in [s] (perf_counter): the reference step timed
    beside a case, before and after it, in the same test."""
    clock = time.perf_counter
    samples = []
    for _ in range(rounds):
        t0 = clock()
        fn()
        samples.append(clock() - t0)
    return samples
