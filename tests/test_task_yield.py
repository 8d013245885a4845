"""With ``Params.task_yield`` (on in the safe presets) the smooth law's task feedback yields to the
obstacles pressing the arm that may be a person (laws.yielding_task, for issue 10's "an obstacle that
stops inside the region leaves the arm at rest"): the task's right-hand side is ẋ_d + (1 − y) K e,
y = min(1, G a) with G = layout.TASK_YIELD_GAIN (3), a the largest activation a_v of an engaged pair
with an obstacle that is not a fixture (a box, or kind "fixture": ``[[obstacles]] fixture = true``); the
floor's and the self pairs' do not count. Off: ẋ_d + K e unchanged.

* the formula by hand, on contacts made up for it;
* on both backends, where the repulsion rows are inactive, the command against one computed here in
  closed form from tests/oracles.py (Pinocchio on a Data of its own, the paper's formulas): the damped
  least squares of the yielded task, no command at all within r_min of a still sphere, and the task's
  full pull beside a still fixture;
* a whole run: a sphere comes at the forearm and stops within r_min of it; the arm, pushed off its hold
  pose, is at rest (‖q̇‖ ≤ 0.01 rad/s) 0.3 s after the sphere stops, on the lagging robot too; the same
  run step by step on both backends;
* the presets, the scenario file's ``fixture`` key and the preset's option under another law.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target, laws
from cobot_avoidance.layout import SELF_CODE, TASK_YIELD_GAIN
from cobot_avoidance.response import RobotResponse
from cobot_avoidance.scenarios import ObstacleSpec, Scenario
from cobot_avoidance.simulate import simulate

from oracles import SEGMENTS, Arm, activation, closest_on_segment, damping

ROBOT = Robot.load("ur5")
ARM = Arm(ROBOT)
Q0 = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
FOREARM = 4  # segment C1-D, horizontal at Q0
#: The safe preset's law and capsule radii, without the floor and self pairs and without acceleration
#: limits, so that the task's right-hand side is exactly ẋ_d + k_e e (eq. 11) and the law's command is
#: the command sent.
SAFE = dataclasses.replace(Params.preset("safe"), floor_height=None, self_clearance=False, qdd_max=None,
                           qddd_max=None, task_yield=True)
#: The safe preset with the option on.
YIELDING = Params.preset("safe", task_yield=True)

pytestmark = pytest.mark.usefixtures("kernel_built")


def _contact(obstacle: int, a: float) -> laws.Contact:
    z = np.zeros(3)
    return laws.Contact(FOREARM, obstacle, 0.06, z, z, np.zeros((3, 6)), np.array([0.0, 0.0, 1.0]), z, 0.0, 0.09, a)


def _input(rhs: np.ndarray, feedforward: np.ndarray | None, on: bool = True,
           fixtures: np.ndarray | None = None) -> laws.LawInput:
    return laws.LawInput("I", np.eye(6), rhs, rhs, None, lambda d: [], lambda d: [], 0.0, 4.0, 0.05, 0.15, 0.05,
                         0.05, task_feedforward=feedforward, task_yield=on, fixtures=fixtures)


def test_the_feedback_yields_by_the_strongest_obstacle_pair_and_the_reference_goes_on():
    assert TASK_YIELD_GAIN == 3.0
    rhs = np.array([0.3, -0.2, 0.1, 0.05, 0.0, -0.1])
    ff = np.array([0.1, 0.0, 0.0, 0.0, 0.02, 0.0])
    inp = _input(rhs, ff)
    floor, own = _contact(-1, 0.9), _contact(SELF_CODE - 2, 1.0)
    # a = 0.2, the strongest obstacle pair's: y = 3 a = 0.6; the floor's 0.9 and the self pair's 1.0 do not count
    got = laws.yielding_task(inp, [_contact(0, 0.1), floor, _contact(2, 0.2), own])
    np.testing.assert_allclose(got, ff + 0.4 * (rhs - ff), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(laws.yielding_task(inp, [floor, own]), rhs)  # no obstacle: unchanged
    # from a = 1/3 on the whole feedback yields: the reference's own motion alone
    for a in (1.0 / 3.0, 0.5, 1.0):
        np.testing.assert_allclose(laws.yielding_task(inp, [_contact(1, a)]), ff, rtol=0, atol=1e-15)
    # without a feedforward (a law input built by hand) the whole right-hand side is feedback: y = 0.75
    np.testing.assert_allclose(laws.yielding_task(_input(rhs, None), [_contact(0, 0.25)]), 0.25 * rhs, atol=1e-15)
    # a fixture (obstacle 2 here) does not count, however close: a = 0.1 of obstacle 0, y = 0.3
    fixed = np.array([False, False, True])
    got = laws.yielding_task(_input(rhs, ff, fixtures=fixed), [_contact(0, 0.1), _contact(2, 1.0)])
    np.testing.assert_allclose(got, ff + 0.7 * (rhs - ff), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(laws.yielding_task(_input(rhs, ff, fixtures=fixed), [_contact(2, 1.0)]), rhs)
    # the option off: the task is the paper's ẋ_d + K e whatever presses the arm
    np.testing.assert_array_equal(laws.yielding_task(_input(rhs, ff, on=False), [_contact(1, 1.0)]), rhs)
    assert [Params.preset(name).task_yield for name in ("paper", "safe", "safe+ssm", "ssm-stop")] == \
        [False, True, True, False]


def _sphere_above_forearm(d: float, radius: float = 0.03) -> tuple[np.ndarray, float]:
    """A still sphere above the forearm's middle with its surface d [m] from the forearm's capsule."""
    pts = ARM.points(Q0)
    a, b = pts[SEGMENTS[FOREARM][0]], pts[SEGMENTS[FOREARM][1]]
    link_r = Controller(ROBOT, SAFE, "I", backend="numpy")._link_r
    return 0.5 * (a + b) + np.array([0.0, 0.0, 1.0]) * (radius + link_r[FOREARM] + d), radius


def _activation(centre: np.ndarray, radius: float) -> float:
    """The largest a_v over the movable segments (eq. 13, r = r_inf for a still obstacle), by the oracle."""
    pts = ARM.points(Q0)
    link_r = Controller(ROBOT, SAFE, "I", backend="numpy")._link_r
    best = 0.0
    for s, (i, j, joint) in enumerate(SEGMENTS):
        if joint:
            p_r, _ = closest_on_segment(pts[i], pts[j], centre)
            best = max(best, activation(float(np.linalg.norm(p_r - centre)) - radius - link_r[s], SAFE.r_inf,
                                        SAFE.r_min))
    return best


@pytest.mark.parametrize("backend", ["kernel", "numpy"])
def test_within_r_min_of_a_still_sphere_a_hold_task_off_its_pose_sends_no_command(backend):
    """The arm 5 cm off its hold pose and a still sphere 3 cm above the forearm (a_v = 1): the task's
    feedback yields entirely and the still sphere's damper asks nothing (d > its hold distance 0), so the
    minimiser of the law's problem is q̇ = 0. Without the sphere the same step moves the arm."""
    centre, radius = _sphere_above_forearm(0.03)
    assert _activation(centre, radius) == 1.0
    p, R = ARM.ee_pose(Q0)
    target = Target.hold(p + np.array([0.0, 0.05, 0.0]), R)
    sphere = Obstacles.from_arrays([centre], radii=[radius])
    qd = Controller(ROBOT, SAFE, "I", backend=backend).step(Q0, target, sphere).qd
    np.testing.assert_allclose(qd, 0.0, rtol=0, atol=1e-12)
    free = Controller(ROBOT, SAFE, "I", backend=backend).step(Q0, target, Obstacles.from_arrays(np.zeros((0, 3)))).qd
    assert np.linalg.norm(free) > 0.1
    off = dataclasses.replace(SAFE, task_yield=False)  # the option off: the task pulls the arm back
    assert np.linalg.norm(Controller(ROBOT, off, "I", backend=backend).step(Q0, target, sphere).qd) > 0.1


@pytest.mark.parametrize("backend", ["kernel", "numpy"])
def test_between_r_min_and_r_the_command_is_the_damped_least_squares_of_the_yielded_task(backend):
    """A still sphere 7.5 cm above the forearm (r_min < d < r_inf: a_v = 0.14) and the arm 2 cm off its
    hold pose: the sphere's damper row is inactive (it asks −k_e d of a link that barely moves), so the
    command is argmin ‖J q̇ − (1 − 3 a) k_e e‖² + λ²‖q̇‖², by the normal equations with J, e and λ² (eq. 4)
    from the oracles."""
    centre, radius = _sphere_above_forearm(0.075)
    a = _activation(centre, radius)
    assert 0.05 < a < 1.0 / 3.0  # y = 3 a < 1: part of the feedback yields
    p, R = ARM.ee_pose(Q0)
    target = Target.hold(p + np.array([0.0, 0.02, 0.0]), R)
    qd = Controller(ROBOT, SAFE, "I", backend=backend).step(Q0, target, Obstacles.from_arrays([centre],
                                                                                              radii=[radius])).qd
    J = ARM.ee_jacobian(Q0)
    lam2 = damping(float(np.linalg.svd(J, compute_uv=False)[-1]))
    rhs = (1.0 - 3.0 * a) * SAFE.k_e * np.concatenate([target.position - p, np.zeros(3)])
    expected = np.linalg.solve(J.T @ J + lam2 * np.eye(6), J.T @ rhs)
    np.testing.assert_allclose(qd, expected, rtol=0, atol=1e-9)
    assert np.linalg.norm(expected - np.linalg.solve(J.T @ J + lam2 * np.eye(6), J.T @ rhs / (1.0 - 3.0 * a))) > 1e-3


@pytest.mark.parametrize("backend", ["kernel", "numpy"])
def test_beside_a_still_fixture_the_task_pulls_the_arm_back_in_full(backend):
    """The scene of the r_min test with the sphere declared a fixture (kind "fixture"): the task does not
    yield to it, so the command is the one with the option off (the damper asks nothing of a still
    obstacle the link does not approach), and a box is a fixture too (Obstacles.classes). A person's
    hand there, still, 3 cm from the forearm: the task yields to it, and the damper holds it at r_min
    whatever its speed (laws.hold_distance): the forearm moves straight away from it (the capsule
    distance's rate by finite differences, oracles), neither pulled towards the target beside it nor
    left inside r_min."""
    centre, radius = _sphere_above_forearm(0.03)
    p, R = ARM.ee_pose(Q0)
    target = Target.hold(p + np.array([0.0, 0.05, 0.0]), R)
    fixture = Obstacles.from_arrays([centre], radii=[radius])
    fixture = dataclasses.replace(fixture, kinds=("fixture",))
    got = Controller(ROBOT, SAFE, "I", backend=backend).step(Q0, target, fixture).qd
    off = Controller(ROBOT, dataclasses.replace(SAFE, task_yield=False), "I", backend=backend)
    expected = off.step(Q0, target, Obstacles.from_arrays([centre], radii=[radius])).qd
    assert np.linalg.norm(expected) > 0.1
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    person = dataclasses.replace(fixture, kinds=("human:hand",))
    qd = Controller(ROBOT, SAFE, "I", backend=backend).step(Q0, target, person).qd
    link_r = Controller(ROBOT, SAFE, "I", backend="numpy")._link_r
    h = 1e-6

    def distance(q: np.ndarray) -> float:
        p_ = ARM.points(q)
        nearest, _ = closest_on_segment(p_[SEGMENTS[FOREARM][0]], p_[SEGMENTS[FOREARM][1]], centre)
        return float(np.linalg.norm(centre - nearest) - radius - link_r[FOREARM])

    assert distance(Q0) == pytest.approx(0.03)
    away = (distance(Q0 + h * qd) - distance(Q0)) / h
    b = SAFE.k_e * (SAFE.r_min - 0.03)  # the damper's target, m/s (a still hand: no approach speed)
    assert 0.99 * b <= away <= b * (1.0 + 1e-6)  # the task, fully yielded, asks 0 with weight 1 against W
    assert np.linalg.norm(qd - expected) > 0.1  # not the pull of the fixture's case


def test_obstacle_classes_and_the_scenario_files_fixture_key(tmp_path):
    from cobot_avoidance.errors import InputError
    from cobot_avoidance.obstacles import Box, Sphere, is_fixture
    from cobot_avoidance.scenarios import load_scenario

    assert is_fixture("box") and is_fixture("fixture") and is_fixture("fixture:jig")
    assert not any(is_fixture(k) for k in ("sphere", "capsule", "point", "human:hand", "fixtures"))
    obs = Obstacles.of([Sphere(np.zeros(3), 0.05), Sphere(np.ones(3), 0.05, kind="fixture"),
                        Sphere(-np.ones(3), 0.05, kind="human:hand"), Box(np.ones(3), np.full(3, 0.1))])
    np.testing.assert_array_equal(obs.classes(), [0.0, -1.0, 1.0, -1.0])
    linear = load_scenario("linear-path")
    assert [o.kind for o in linear.obstacles] == ["sphere", "fixture:sphere", "fixture:sphere"]  # the paper's fixed
    text = (tmp_path / "s.toml")
    text.write_text('name = "x"\nrobot = "ur5"\nduration = 0.01\ndt = 0.001\n[[obstacles]]\nposition = [1, 0, 0]\n'
                    'fixture = "yes"\n')
    with pytest.raises(InputError, match=r"obstacles\[0\]\.fixture: must be true or false"):
        load_scenario(str(text))
    # a box is a fixture anyway: fixture = true is accepted and changes nothing, false is an error
    box = 'name = "x"\nrobot = "ur5"\nduration = 0.01\ndt = 0.001\n[[obstacles]]\nshape = "box"\n' \
          'position = [1, 0, 0]\nhalf_extents = [0.1, 0.1, 0.1]\n'
    text.write_text(box)
    plain = load_scenario(str(text))
    text.write_text(box + "fixture = true\n")
    again = load_scenario(str(text)).obstacles
    assert len(again) == len(plain.obstacles) == 1 and again[0].kind == plain.obstacles[0].kind == "box"
    np.testing.assert_array_equal(again[0].position, plain.obstacles[0].position)
    text.write_text(box + "fixture = false\n")
    with pytest.raises(InputError, match=r"obstacles\[0\]\.fixture: a box is always a fixture"):
        load_scenario(str(text))


def test_the_presets_option_goes_with_its_law():
    from cobot_avoidance.errors import InputError

    assert Params.preset("safe", law="priority").task_yield is False  # the preset's own yield is dropped
    assert Params.from_mapping({"preset": "safe", "law": "paper"}).task_yield is False
    with pytest.raises(InputError, match="task_yield: only the smooth law reads it"):
        Params.preset("safe", law="priority", task_yield=True)  # asked for beside a law that ignores it
    assert Params.preset("safe", task_yield=False).task_yield is False


def _stop_scene(response: RobotResponse | None) -> tuple[Scenario, float]:
    """A 5 cm sphere coming down onto the forearm at 0.3 m/s and stopping 3 cm above its capsule."""
    speed, radius, stop_d = 0.3, 0.05, 0.03
    stop_centre, _ = _sphere_above_forearm(stop_d, radius)
    start = stop_centre + np.array([0.0, 0.0, 0.3])
    t_stop = 0.3 / speed
    return Scenario("stop-above-forearm", "ur5", t_stop + 1.5, SAFE.dt, Q0,
                    obstacles=(ObstacleSpec(start, np.array([0.0, 0.0, -speed]), radius, until=t_stop),),
                    params=YIELDING, robot_response=response), t_stop


@pytest.mark.parametrize("response", [None, RobotResponse()], ids=["ideal", "lagging"])
def test_a_sphere_that_stops_within_r_min_of_the_forearm_leaves_the_arm_at_rest_within_0_3_s(response):
    """A 5 cm sphere comes down onto the forearm at 0.3 m/s and stops 3 cm above its capsule (within
    r_min); the repulsion pushes the arm off its hold pose on the way. 0.3 s after the stop the arm is at
    rest, ‖q̇‖ ≤ 0.01 rad/s for good (issue 10's target), it does not touch the sphere, and it stays off
    its pose (the task waits while the sphere is there) rather than pressing back towards it."""
    scenario, t_stop = _stop_scene(response)
    tr = simulate(scenario, "I", mesh_distance=False)
    qd = tr.qd_robot if tr.qd_robot is not None else tr.qd
    moving = np.nonzero(np.linalg.norm(qd, axis=1) > 0.01)[0]
    assert len(moving) and tr.t[moving[0]] < t_stop  # the sphere did make the arm move
    assert tr.t[moving[-1]] <= t_stop + 0.3
    assert tr.clearance.min() > 0.0
    assert np.linalg.norm(tr.ee_pos[-1] - tr.ee_pos_desired[-1]) > 1e-3


def test_the_stop_run_is_the_same_on_both_backends(monkeypatch):
    """The stop scene with the option on, through the kernel and through numpy: the same trajectory, step
    by step, to 1e-9 (the compiled yielding_task mirrors the Python one where it acts)."""
    import functools

    import cobot_avoidance.simulate as simulate_module

    scenario, _ = _stop_scene(None)
    runs = {}
    for backend in ("kernel", "numpy"):
        monkeypatch.setattr(simulate_module, "Controller", functools.partial(Controller, backend=backend))
        runs[backend] = simulate_module.simulate(scenario, "I", mesh_distance=False)
    a, b = runs["kernel"], runs["numpy"]
    assert a.activation.max() == 1.0
    np.testing.assert_allclose(a.q, b.q, rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.qd, b.qd, rtol=0, atol=1e-9)


def test_the_option_is_a_boolean():
    from cobot_avoidance.errors import InputError

    for bad in ("yes", 1, None):
        with pytest.raises(InputError, match="task_yield: must be true or false"):
            Params(task_yield=bad)
    assert Params.preset("safe", task_yield=True).task_yield is True


#: Issue 10's stop test: seeds of the approach study's draw whose sphere stops 8 cm short of the
#: segment it was thrown at (its surface 8 cm from that segment's capsule as it was at t = 0).
STOP_SEEDS = range(30)
STOP_SHORT = 0.08


def _stop_study_run(seed: int, mode: str):
    from cobot_avoidance.approach import OBSTACLE_RADIUS, approach_scenario
    from cobot_avoidance.link_radii import link_radii

    params = Params.preset("safe")
    ap = approach_scenario(seed, (0.1, 0.5), ROBOT, params)
    ob, u = ap.scenario.obstacles[0], ap.direction
    stop_centre = ap.target - u * (link_radii(ROBOT)[ap.segment] + OBSTACLE_RADIUS + STOP_SHORT)
    t_stop = float((stop_centre - ob.position) @ u / ap.speed)
    sc = dataclasses.replace(ap.scenario, duration=round(t_stop + 2.0, 3),
                             obstacles=(ObstacleSpec(ob.position, ob.velocity, ob.radius, until=t_stop),))
    steerable = ap.aim == "beyond-shoulder" and not ap.crosses_base
    return simulate(sc, mode, params=params, mesh_exact_below=0.01, robot_model=RobotResponse()), t_stop, steerable


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_an_obstacle_that_stops_inside_the_region_leaves_the_arm_at_rest_within_0_3_s(mode):
    """Issue 10: 30 throws of the approach study (0.1-0.5 m/s, the hold task), each sphere stopping 8 cm
    short of the segment it was thrown at, the safe preset on the lagging robot. The robot's own joint
    velocities (the response model's state, not the command) are at most 0.01 rad/s in norm from 0.3 s
    after the stop to the end (2 s after it), in every run; and where the throw is aimed beyond the
    shoulder and its path misses the base (25 of the 30: what steering can clear), the arm never touches
    the sphere (collision meshes). The other five stop in or at the shoulder or the base."""
    late = []
    steerable_runs = 0
    for seed in STOP_SEEDS:
        tr, t_stop, steerable = _stop_study_run(seed, mode)
        speed = np.linalg.norm(tr.qd_robot, axis=1)
        after = tr.t > t_stop + 0.3
        if steerable:
            steerable_runs += 1
            assert tr.mesh_distance.min() > 0.0, seed
        if speed[after].max() > 0.01:
            late.append((seed, float(speed[after].max())))
    assert not late, late
    assert steerable_runs == 25
