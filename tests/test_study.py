"""The approach study of issue 9 (`cobot-avoid approach`): the draws of every obstacle kind and task,
checked against geometry computed here by other means (dense sampling, the humans' own motions, the
meshes), the JSON runs, the report, the CLI's errors and the campaign runners."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cobot_avoidance.approach import (AIMS, BANDS, FLOOR_Z, HAND_KIND, ELBOW_KIND, MIN_SPEED, ROW_KEYS,
                                      SPHERES3_CONE, SPHERES3_WINDOW, TABLE_RADIUS, TASK_LENGTH, TASK_PEAK_SPEED,
                                      ApproachResult, approach_scenario, draw_range, study_report, worst_contact)
from cobot_avoidance.errors import InputError
from cobot_avoidance.geometry import segment_sphere_distances
from cobot_avoidance.link_radii import link_radii


def _segment_samples(kin, robot, seg: int, n: int = 2001) -> np.ndarray:
    s = robot.segments[seg]
    a, b = kin.points[s.proximal], kin.points[s.distal]
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def _line_distance(points: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    u = direction / np.linalg.norm(direction)
    rel = points - origin
    return np.linalg.norm(rel - (rel @ u)[:, None] * u, axis=1)


def _base_gap_sampled(robot, kin, start: np.ndarray, velocity: np.ndarray, duration: float, radius: float,
                      step: float = 5e-4) -> float:
    """Brute force: the sphere's centre every 0.5 mm of its path against the base capsule O-A."""
    length = float(np.linalg.norm(velocity)) * duration
    t = np.linspace(0.0, duration, max(2, int(length / step) + 1))
    path = start + t[:, None] * velocity
    base = robot.segments[0]
    d, _ = segment_sphere_distances(kin.points[[base.proximal]], kin.points[[base.distal]], path,
                                    np.full(len(t), radius))
    return float(d.min() - link_radii(robot)[0])


# --- spheres -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", range(6))
def test_a_shoulder_aimed_throw_passes_through_segment_a_b(ur5, seed):
    ap = approach_scenario(seed, (0.5, 1.0), ur5, aim="shoulder")
    ob = ap.scenario.obstacles[0]
    kin = ur5.kinematics(ap.scenario.q0)
    # the throw's line comes within 1 mm of a point of A-B's axis (2001 samples 0.07 mm apart)
    assert _line_distance(_segment_samples(kin, ur5, 1), ob.position, ob.velocity).min() < 1e-3
    assert ap.segment == 1 and ap.aim == "shoulder"
    assert ob.radius == 0.05 and ob.kind == HAND_KIND


def test_base_crossing_throws_are_kept_flagged_and_redrawn_on_request(ur5):
    flags, gaps = [], []
    for seed in range(30):
        ap = approach_scenario(seed, (0.5, 1.0), ur5)
        ob = ap.scenario.obstacles[0]
        gap = _base_gap_sampled(ur5, ur5.kinematics(ap.scenario.q0), ob.position, ob.velocity, ap.scenario.duration,
                                ob.radius)
        if abs(gap) > 1e-4:  # sampling 0.5 mm apart cannot decide closer than that
            assert ap.crosses_base == (gap <= 0.0), (seed, gap)
        flags.append(ap.crosses_base)
        gaps.append(gap)
    assert 0 < sum(flags) < len(flags)  # some kept, not all
    for seed in range(10):
        ap = approach_scenario(seed, (0.5, 1.0), ur5, redraw_base=True)
        ob = ap.scenario.obstacles[0]
        assert not ap.crosses_base
        assert _base_gap_sampled(ur5, ur5.kinematics(ap.scenario.q0), ob.position, ob.velocity, ap.scenario.duration,
                                 ob.radius) > -1e-4


@pytest.mark.parametrize("seed", range(4))
def test_a_moving_task_goes_against_the_throw_and_the_throw_meets_the_arm_halfway(ur5, seed):
    from cobot_avoidance.tasks import Task

    ap = approach_scenario(seed, (1.0, 1.6), ur5, task="moving")
    sc = ap.scenario
    ob = sc.obstacles[0]
    d = np.asarray(sc.displacement)
    assert sc.task_kind == "linear"
    assert TASK_LENGTH[0] <= np.linalg.norm(d) <= TASK_LENGTH[1]
    cos = d @ ob.velocity / (np.linalg.norm(d) * np.linalg.norm(ob.velocity))
    assert cos == pytest.approx(-1.0, abs=1e-12)  # straight towards where the sphere comes from
    # peak speed of the task's reference, sampled every ms: at most 0.5 m/s
    pose = ur5.ee_pose(sc.q0)
    task = Task("linear", pose.translation, pose.rotation, d, sc.duration)
    _, v = task.sample(np.arange(0.0, sc.duration, 1e-3))
    assert np.linalg.norm(v, axis=1).max() <= TASK_PEAK_SPEED + 1e-9
    # the path's end pose: forward kinematics of the last IK node is the line's end, orientation held
    end = ur5.ee_pose(ap.task_path.q_end)
    assert np.linalg.norm(end.translation - (pose.translation + d)) < 1e-8
    assert np.linalg.norm(end.rotation - pose.rotation) < 1e-8
    assert np.all(ap.task_path.nodes >= ur5.lower_limit) and np.all(ap.task_path.nodes <= ur5.upper_limit)
    # at T/2 the sphere's centre is on the aimed segment of the arm halfway along the path
    half = ur5.kinematics(ap.task_path.q_mid)
    centre = ob.position + ob.velocity * sc.duration / 2
    seg_points = _segment_samples(half, ur5, ap.segment)
    assert np.linalg.norm(seg_points - centre, axis=1).min() < 1e-3
    # and it started outside every capsule's region of influence at q0
    kin = ur5.kinematics(sc.q0)
    a, b = ur5.segment_endpoints
    d0, _ = segment_sphere_distances(kin.points[a], kin.points[b], ob.position[None], np.array([ob.radius]))
    assert np.all(d0[:, 0] - link_radii(ur5) > 0.15)


@pytest.mark.slow
def test_the_clik_follows_the_moving_task_to_its_end(ur5):
    from dataclasses import replace

    from cobot_avoidance.params import Params
    from cobot_avoidance.simulate import simulate

    ap = approach_scenario(2, (1.0, 1.6), ur5, task="moving")
    sc = replace(ap.scenario, obstacles=(), params=Params())
    traj = simulate(sc, "I", False, robot=ur5, mesh_distance=False)
    target = ur5.ee_pose(sc.q0).translation + sc.displacement
    assert np.linalg.norm(traj.final_ee_pos - target) < 1e-3


@pytest.mark.parametrize("task", ["hold", "moving"])
@pytest.mark.parametrize("seed", range(3))
def test_three_spheres_two_hands_and_an_elbow_arrive_within_the_window(ur5, seed, task):
    ap = approach_scenario(seed, (0.5, 1.0), ur5, obstacle="spheres3", task=task)
    obs = ap.scenario.obstacles
    assert [(o.radius, o.kind) for o in obs] == [(0.05, HAND_KIND), (0.05, HAND_KIND), (0.07, ELBOW_KIND)]
    speeds = [float(np.linalg.norm(o.velocity)) for o in obs]
    assert all(0.5 <= v <= 1.0 for v in speeds) and ap.speed == pytest.approx(max(speeds), rel=1e-12)
    # each line passes through its aimed point; the time of closest approach is the arrival
    arrivals = []
    for o, target in zip(obs, ap.targets):
        rel = target - o.position
        t = rel @ o.velocity / (o.velocity @ o.velocity)
        assert np.linalg.norm(o.position + t * o.velocity - target) < 1e-9
        arrivals.append(t)
    assert max(arrivals) - min(arrivals) <= SPHERES3_WINDOW + 1e-9
    assert len(set(ap.segments)) == 3  # three different segments of the arm
    # one person's limbs: every direction within 2 x 45 degrees of every other
    dirs = [o.velocity / np.linalg.norm(o.velocity) for o in obs]
    assert min(a @ b for a in dirs for b in dirs) >= math.cos(2 * SPHERES3_CONE) - 1e-12
    assert ap.aim == ("shoulder" if 1 in ap.segments else "beyond-shoulder")


# --- people ------------------------------------------------------------------------------------------

def _mesh_distance_at_start(ur5, sc) -> float:
    from cobot_avoidance.collision import MeshDistance

    return MeshDistance(ur5).distance(sc.q0, sc.obstacles_at(0.0))


@pytest.mark.parametrize("task", ["hold", "moving"])
@pytest.mark.parametrize("seed", range(3))
def test_a_person_reaches_at_the_arm_in_the_band(ur5, seed, task):
    ap = approach_scenario(seed, (0.5, 1.0), ur5, obstacle="human-reach", task=task)
    sc = ap.scenario
    (person,) = sc.humans
    assert person.motion == "reach" and person.base[2] == FLOOR_Z
    assert math.hypot(person.base[0], person.base[1]) >= TABLE_RADIUS
    motion = person.build()
    # the palm ends at the aimed point, which is on the aimed segment (at q0, or halfway for moving)
    q_end, _ = motion.joints(np.array([motion.end + 0.1]))
    assert np.linalg.norm(motion.hand_position(q_end[0]) - ap.target) < 1e-6
    kin = ur5.kinematics(sc.q0 if task == "hold" else ap.task_path.q_mid)
    assert np.linalg.norm(_segment_samples(kin, ur5, ap.segment) - ap.target, axis=1).min() < 1e-3
    # the palm's peak speed, by central differences of the motion's own hand position: in the band
    t = np.linspace(motion.start, motion.end, 401)
    q, _ = motion.joints(t)
    p = np.array([motion.hand_position(qk) for qk in q])
    v = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    assert v.max() == pytest.approx(ap.speed, rel=0.01) and 0.5 <= ap.speed <= 1.0
    assert motion.end <= sc.duration  # the run sees the whole reach
    assert _mesh_distance_at_start(ur5, sc) > 0.0  # not in contact at the start (the meshes)
    if task == "moving":  # straight towards the reaching hand's rest position, from the aimed point at q0
        rest = motion.hand_position(motion.human.q_rest)
        seg = ur5.segments[ap.segment]
        p = ur5.kinematics(sc.q0).points
        p0 = p[seg.proximal] + ap.fractions[0] * (p[seg.distal] - p[seg.proximal])
        d = np.asarray(sc.displacement)
        assert d @ (rest - p0) / (np.linalg.norm(d) * np.linalg.norm(rest - p0)) == pytest.approx(1.0, abs=1e-12)
        assert motion.end == pytest.approx(sc.duration / 2, abs=1e-9)  # the hand arrives at T/2


@pytest.mark.parametrize("task", ["hold", "moving"])
@pytest.mark.parametrize("seed", range(3))
def test_a_person_walks_past_or_into_the_arm_in_the_band(ur5, seed, task):
    ap = approach_scenario(seed, (1.0, 1.6), ur5, obstacle="human-walk", task=task)
    sc = ap.scenario
    (person,) = sc.humans
    assert person.motion == "walk" and person.base[2] == FLOOR_Z
    w = np.array(person.option("direction"))
    start = np.array(person.base[:2])
    # the line's distance from the robot's base axis: the table is not walked through
    n = np.array([-w[1], w[0]])
    assert abs(start @ n) >= TABLE_RADIUS - 1e-9
    # the walking speed, from the pelvis capsule's ends between two times of the motion
    track = person.track(np.array([0.5, 0.7]))
    v = np.linalg.norm(track.a[1, 0] - track.a[0, 0]) / 0.2
    assert v == pytest.approx(ap.speed, rel=1e-6) and 1.0 <= ap.speed <= 1.6
    assert _mesh_distance_at_start(ur5, sc) > 0.0
    assert ap.aim in ("into", "past") and not ap.crosses_base
    if task == "moving":
        d = np.asarray(sc.displacement)
        assert d[2] == pytest.approx(0.0, abs=1e-12) and d[:2] @ w[:2] < 0.0  # against the walk


@pytest.mark.slow
def test_a_walk_past_the_still_arm_touches_nothing(ur5):
    """'past': the walker's swept rest-pose capsules never meet the arm's; without avoidance (hold) the
    arm stays at q0, so its meshes (inside the capsules) are not touched."""
    from cobot_avoidance.approach import run_law

    for seed in range(12):
        ap = approach_scenario(seed, (1.0, 1.6), ur5, obstacle="human-walk")
        if ap.aim == "past":
            break
    else:  # pragma: no cover
        pytest.fail("no walk past in 12 seeds")
    res = run_law(ap, "none", "I", ur5)
    assert not res.collided and res.min_mesh_distance_m > 0.0


# --- bands, laws, the generator's inputs ---------------------------------------------------------------

def test_bands_and_their_draw_ranges():
    assert BANDS == ((0.0, 0.5), (0.5, 1.0), (1.0, 1.6), (1.6, 2.0))
    assert draw_range((0.0, 0.5)) == (MIN_SPEED, 0.5) == (0.01, 0.5)
    assert draw_range((1.6, 2.0)) == (1.6, 2.0)
    for bad in [(0.001, 0.5), (0.5, 0.1), (-0.1, 0.5), (0.0, 11.0)]:
        with pytest.raises(InputError):
            draw_range(bad)


@pytest.mark.parametrize("obstacle", ["sphere", "spheres3", "human-reach", "human-walk"])
def test_the_lowest_band_draws_from_one_centimetre_per_second(ur5, obstacle):
    for seed in range(2):
        ap = approach_scenario(seed, draw_range((0.0, 0.5)), ur5, obstacle=obstacle)
        assert all(0.01 <= v <= 0.5 for v in ap.speeds)


@pytest.mark.parametrize("kw, field", [({"obstacle": "cube"}, "obstacle"), ({"task": "wave"}, "task"),
                                       ({"aim": "elbow"}, "aim"), ({"lead_time": -1.0}, "lead_time")])
def test_the_generator_names_a_bad_input(ur5, kw, field):
    with pytest.raises(InputError) as info:
        approach_scenario(0, (0.5, 1.0), ur5, **kw)
    assert info.value.field == field


def test_the_draw_does_not_depend_on_the_law(ur5):
    from cobot_avoidance.params import Params

    a = approach_scenario(3, (0.5, 1.0), ur5, Params())
    b = approach_scenario(3, (0.5, 1.0), ur5, Params.preset("safe"))
    assert np.array_equal(a.scenario.obstacles[0].position, b.scenario.obstacles[0].position)
    assert a.scenario.duration == b.scenario.duration


def test_laws_are_read_from_the_presets_at_run_time(monkeypatch):
    from cobot_avoidance import params
    from cobot_avoidance.approach import law_names, law_setup

    monkeypatch.setitem(params.PRESETS, "slow", {"v_rep": 1.0})
    assert law_names()[0] == "none" and "slow" in law_names()
    p, on = law_setup("slow")
    assert p.v_rep == 1.0 and on
    assert law_setup("none")[1] is False
    with pytest.raises(InputError) as info:
        law_setup("fast")
    assert info.value.field == "law"


def test_aims():
    assert AIMS["shoulder"] == (1,) and AIMS["beyond-shoulder"] == (2, 3, 4, 5, 6, 7)
    assert AIMS["any"] == (1, 2, 3, 4, 5, 6, 7)


# --- runs, JSON, report ----------------------------------------------------------------------------------

def test_the_most_severe_contact_is_the_largest_excess_over_the_permissible_speed():
    contacts = [
        {"t_s": 0.5, "robot_speed_towards_mps": 0.30, "permissible_speed_mps": 0.50, "body_region": "chest"},
        {"t_s": 0.9, "robot_speed_towards_mps": 0.75, "permissible_speed_mps": 0.5, "body_region": "face"},
        {"t_s": 1.2, "robot_speed_towards_mps": 0.5, "permissible_speed_mps": 0.25, "body_region": "hand_finger"},
    ]
    # excesses -0.2, +0.25, +0.25 (exact in binary): the earliest of the two largest
    assert worst_contact(contacts)["body_region"] == "face"
    assert worst_contact([]) is None and worst_contact(None) is None
    # without permissible speeds (no body region), the largest robot speed
    assert worst_contact([{"robot_speed_towards_mps": 0.1, "permissible_speed_mps": None},
                          {"robot_speed_towards_mps": 0.2, "permissible_speed_mps": None}])["robot_speed_towards_mps"] \
        == 0.2


def _result(seed, collided, **kw):
    base = dict(law="safe", band="0.5-1", obstacle="sphere", task="hold", aim="beyond-shoulder")
    base.update(kw)
    return ApproachResult(seed, "I", True, 0.7, 4, -0.01 if collided else 0.05, collided, "forearm_link_0", 0.02,
                          1.0, 0.0, **base)


def test_the_report_gives_base_crossing_and_shoulder_throws_their_own_rows():
    rows = [_result(1, False, task_progress=1.0, pfl_violation=False),
            _result(2, True, task_progress=0.5, pfl_violation=True, robot_speed_at_contact_mps=0.6,
                    permissible_speed_mps=0.4, body_region="hand_finger"),
            _result(3, True, crosses_base=True, aim="shoulder", pfl_violation=False, task_progress=0.2),
            _result(4, False, task_progress=0.7, pfl_violation=False)]
    text = study_report(rows)
    lines = text.splitlines()
    beyond = next(ln for ln in lines if "beyond-shoulder" in ln and " no " in ln)
    shoulder = next(ln for ln in lines if " shoulder " in ln and " yes " in ln)
    assert "1/3 (33.3 %)" in beyond and "0.700" in beyond  # median progress of 1.0, 0.5, 0.7
    assert beyond.count("1/3 (33.3 %)") == 2  # contacts and PFL violations
    assert "1/1 (100.0 %)" in shoulder and "0/1 (0.0 %)" in shoulder and "0.200" in shoulder
    assert "PFL violations, largest excess first:" in text
    assert "seed 2, safe mode I, sphere hold band 0.5-1: robot at 0.600 m/s towards the hand_finger" in text
    # without verdicts (metrics that do not judge contacts) the PFL columns read '-'
    plain = study_report([_result(5, True)])
    assert plain.splitlines()[2].split()[-7:-3] == ["-", "-", "-", "-"]  # PFL, its CI, table/self, progress


def test_a_run_row_has_the_study_keys_and_null_where_there_is_no_value():
    row = _result(7, False).as_row()
    required = ("seed", "mode", "law", "obstacle", "task", "band", "aim", "crosses_base", "speed_mps", "collided",
                "pfl_violation", "robot_speed_at_contact_mps", "permissible_speed_mps", "body_region",
                "min_mesh_distance_m", "task_progress")
    assert set(required) <= set(row) and list(row) == list(ROW_KEYS)
    assert row["robot_speed_at_contact_mps"] is None and row["body_region"] is None and row["segment"] == "C1-D"
    json.dumps(row)  # plain JSON


def test_cli_writes_runs_with_every_key(tmp_path, capsys):
    from cobot_avoidance.cli import main

    out = tmp_path / "s.json"
    assert main(["approach", "--seeds", "0:1", "--modes", "I", "--law", "none", "--obstacle", "sphere,spheres3",
                 "--task", "hold", "--task", "moving", "--band", "1.6-2.0", "--json", str(out)]) == 0
    runs = json.loads(out.read_text())["runs"]
    assert len(runs) == 1 * 2 * 2 * 1 * 1  # seeds x obstacles x tasks x bands x (none: once)
    assert {(r["obstacle"], r["task"]) for r in runs} == {(o, t) for o in ("sphere", "spheres3")
                                                          for t in ("hold", "moving")}
    for r in runs:
        assert list(r) == list(ROW_KEYS) and r["band"] == "1.6-2" and r["mode"] == "-" and r["law"] == "none"
        assert 1.6 <= r["speed_mps"] <= 2.0
        assert (r["task_length_m"] is None) == (r["task"] == "hold")
        if not r["collided"]:
            assert r["robot_speed_at_contact_mps"] is None and r["body_region"] is None
    assert "1.6-2" in capsys.readouterr().out


@pytest.mark.parametrize("args, field, hint", [
    (["--obstacle", "cube"], "--obstacle", "valid: human-reach"),
    (["--obstacle", "sphere,,human-walk"], "--obstacle", "comma-separated"),
    (["--law", "saef"], "--law", "did you mean 'safe'"),
    (["--task", "wave"], "--task", "valid: hold, moving"),
    (["--band", "0.3-0.6"], "--band", "0.0-0.5, 0.5-1.0, 1.0-1.6, 1.6-2.0"),
    (["--band", "fast"], "--band", "m/s"),
    (["--band", "0-0.5", "--speed", "0.1:0.5"], "--speed", "one of them"),
    (["--aim", "elbow"], "--aim", "beyond-shoulder"),
    (["--lead-time", "-1"], "--lead-time", "0 to 10 s"),
    (["--lead-time", "soon"], "--lead-time", "0 to 10 s"),
    (["--preset", "safe", "--law", "paper"], "--preset", "--law none,NAME"),
    (["--law", "none", "--no-baseline"], "--law", "a preset besides none"),
])
def test_cli_approach_bad_input_is_one_line(args, field, hint, capfd):
    from cobot_avoidance.cli import main

    assert main(["approach", "--seeds", "0:1", *args]) == 2
    err = capfd.readouterr().err
    assert err.startswith(f"error: {field}: ") and len(err.splitlines()) == 1 and hint in err, err


def test_cli_takes_the_laws_and_bands_it_is_given(monkeypatch, capsys):
    from cobot_avoidance import approach, params
    from cobot_avoidance.cli import main

    seen = {}

    def fake(seeds, laws, modes, obstacles, tasks, bands, robot, **kw):
        seen.update(seeds=list(seeds), laws=laws, modes=modes, obstacles=obstacles, tasks=tasks, bands=bands, **kw)
        return []

    monkeypatch.setattr(approach, "run_study", fake)
    monkeypatch.setitem(params.PRESETS, "ssm-test", {})
    assert main(["approach", "--seeds", "4:6", "--law", "none,ssm-test", "--law", "safe", "--modes", "II"]) == 0
    assert seen["laws"] == ["none", "ssm-test", "safe"] and seen["modes"] == ["II"]
    assert seen["tasks"] == ["hold", "moving"] and seen["bands"] == list(BANDS) and seen["obstacles"] == ["sphere"]
    assert seen["aim"] == "any" and seen["redraw_base"] is False and seen["lead_time"] == 0.5
    assert main(["approach", "--seeds", "0:1", "--speeds", "0.2", "0.4", "--preset", "safe", "--aim",
                 "beyond-shoulder", "--redraw-base", "--lead-time", "0"]) == 0
    assert seen["bands"] == [(0.2, 0.4)] and seen["laws"] == ["none", "safe"]
    assert (seen["aim"], seen["redraw_base"], seen["lead_time"]) == ("beyond-shoulder", True, 0.0)
    assert "seeds 0:1" in capsys.readouterr().out


# --- campaign runners ----------------------------------------------------------------------------------

def test_the_campaign_runs_every_kind_and_task_and_its_rows_are_columns():
    from cobot_avoidance.campaign import runners
    from cobot_avoidance.campaign.schema import CASE_COLUMNS, column_names
    from cobot_avoidance.campaign.spec import spec_from_dict

    assert set(runners.RUNNERS) >= {"sphere", "spheres3", "human-reach", "human-walk"}
    spec = spec_from_dict({"name": "t", "laws": ["none"], "obstacles": ["sphere", "spheres3", "human-walk"],
                           "tasks": ["hold", "moving"], "bands": [[0.0, 0.5], [1.6, 2.0]], "seeds": [0, 1],
                           "options": {"dt": 0.004, "aim": "shoulder", "lead_time": 0.0}})
    assert spec.bands == ((0.0, 0.5), (1.6, 2.0))
    case = next(spec.case(i) for i in range(len(spec)) if spec.case(i).obstacle == "spheres3"
                and spec.case(i).task == "moving" and spec.case(i).band == (1.6, 2.0))
    row = runners.runner(case.obstacle)(case)
    assert set(row) <= column_names(spec.obstacles) and not set(row) & CASE_COLUMNS
    assert row["aim"] == "shoulder" and row["task_length_m"] is not None and 1.6 <= row["speed_mps"] <= 2.0
    assert isinstance(row["crosses_base"], bool)
