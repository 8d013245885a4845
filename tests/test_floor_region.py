"""The floor's region of influence grows with the link's own speed (the ramp of Fig. 4a on P_r's speed).

The floor is still, so the ramp of *its* speed gave every floor pair r = r_inf (9 cm in the safe presets)
however fast a link came down; a link fleeing a 1.9 m/s throw at the joints' speed limit crossed the
region in ~20 ms and went up to 9.6 cm into the table (the issue-9 campaign, band 1.6–2.0 m/s, mode I:
83 of 1 000 runs below the table top). The floor's pairs now take r from P_r's own speed under the
previous command, as every environment pair does with ``radius_speed = "relative"``.

Oracle: the rate of the forearm's floor distance (its capsule's lower end height less its radius, from
the kinematics) under the command, by central finite differences; the same step without the floor as the
reference. Both backends.
"""

from __future__ import annotations

import numpy as np
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target
from cobot_avoidance.controller import OUT_QD

ROBOT = Robot.load("ur5")
SAFE = Params.preset("safe")
FOREARM = 4  # C1–D
#: The low UR5 of tests/test_rest.py, its shoulder lifted so that the forearm's capsule is 12 cm above the
#: table: between r_inf (9 cm) and r_sup (15 cm).
Q = np.array([0.0, -0.15, 0.25, -3.1, -2.9, 0.0])


def _floor_distance(q: np.ndarray, link_r: float) -> float:
    a, b = ROBOT.segment_endpoints
    pts = ROBOT.kinematics(q).points
    return float(min(pts[a[FOREARM], 2], pts[b[FOREARM], 2])) - link_r


def _start() -> tuple[np.ndarray, float]:
    link_r = float(Controller(ROBOT, SAFE, "I", backend="numpy")._link_r[FOREARM])
    q = Q.copy()
    for _ in range(60):  # lift the shoulder until the forearm's capsule is 12 cm above the table
        d = _floor_distance(q, link_r)
        if abs(d - 0.12) < 1e-4:
            break
        h = 1e-6
        e = np.zeros(6)
        e[1] = h
        rate = (_floor_distance(q + e, link_r) - _floor_distance(q - e, link_r)) / (2 * h)
        q[1] += (0.12 - d) / rate
    return q, link_r


def _descent(backend: str, speed: float) -> float:
    """The least height [m] of the forearm's capsule above the table over 0.5 s: the arm starts with the
    shoulder lift turning at ``speed`` [rad/s] (the previous command), the forearm coming down, and a hold
    target 0.3 m below the tool keeps pulling it down."""
    q, link_r = _start()
    ctrl = Controller(ROBOT, SAFE, "I", backend=backend)
    last = np.zeros_like(ctrl._last)
    last[OUT_QD + 1] = speed
    ctrl._last = last
    pose = ROBOT.ee_pose(q)
    target = Target.hold(pose.translation - np.array([0.0, 0.0, 0.3]), pose.rotation)
    low = np.inf
    for _ in range(500):
        q = q + ctrl.step(q, target, Obstacles.empty()).qd * SAFE.dt
        low = min(low, _floor_distance(q, link_r))
    return low


def test_the_start_is_between_r_inf_and_r_sup_and_comes_down_fast():
    q, link_r = _start()
    assert _floor_distance(q, link_r) == pytest.approx(0.12, abs=1e-3)
    assert SAFE.r_inf < 0.12 < SAFE.r_sup
    h, e = 1e-6, np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    rate = (_floor_distance(q + h * e, link_r) - _floor_distance(q - h * e, link_r)) / (2 * h)
    assert rate < -0.25  # per rad/s of the shoulder lift: >= v_sup = 0.5 m/s down from 2 rad/s


@pytest.mark.parametrize("speed", [1.0, 2.0, 3.0])
@pytest.mark.parametrize("backend", ["numpy", "kernel"])
def test_a_forearm_coming_down_fast_stops_above_the_table(backend, speed, request):
    """From 12 cm above the table, coming down at 0.3–0.9 m/s with the task pulling it down, the forearm's
    capsule never goes below the table top (with the floor's region at r_inf it did: −1.3 cm at 1 rad/s,
    −3.3 cm at 3 rad/s, kernel)."""
    if backend == "kernel":
        request.getfixturevalue("kernel_built")
    assert _descent(backend, speed) >= 0.0
