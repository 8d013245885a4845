"""The randomized approach generator and the safety study (`cobot-avoid approach`)."""

from __future__ import annotations

import numpy as np
import pytest

from cobot_avoidance.approach import (AIMS, LEGACY, MESH_EXACT_BELOW, OBSTACLE_RADIUS, TARGET_SEGMENTS, _checker,
                                      approach_scenario, run_approach, summarize)
from cobot_avoidance.geometry import segment_sphere_distances
from cobot_avoidance.link_radii import link_radii
from cobot_avoidance.params import Params
from cobot_avoidance.robot import Robot


@pytest.mark.parametrize("seed", range(12))
def test_generated_approach_meets_its_specification(ur5, seed):
    """The generator before issue 9 (LEGACY: beyond the shoulder, base-crossing throws redrawn, no lead
    time), which the old figures were measured with; tests/test_study.py specifies the new defaults."""
    ap = approach_scenario(seed, (0.1, 0.5), ur5, **LEGACY)
    sc = ap.scenario
    assert sc.task_kind == "hold" and len(sc.obstacles) == 1 and sc.dt == 1e-3
    ob = sc.obstacles[0]
    assert ob.radius == OBSTACLE_RADIUS
    assert 0.1 <= ap.speed <= 0.5 and np.linalg.norm(ob.velocity) == pytest.approx(ap.speed)
    # reachable, non-singular, no self-intersection, nothing below the floor
    assert np.all(sc.q0 >= ur5.lower_limit) and np.all(sc.q0 <= ur5.upper_limit)
    kin = ur5.kinematics(sc.q0)
    assert np.linalg.svd(kin.ee_jacobian, compute_uv=False)[-1] >= 0.05
    assert _checker(ur5).self_distance(sc.q0) >= 0.01
    a, b = ur5.segment_endpoints
    assert np.all(np.minimum(kin.points[a, 2], kin.points[b, 2])[1:] - link_radii(ur5)[1:] >= 0.0)
    # aimed at a point of a movable segment beyond the shoulder
    assert ap.segment in TARGET_SEGMENTS
    s = ur5.segments[ap.segment]
    d, _ = segment_sphere_distances(kin.points[[s.proximal]], kin.points[[s.distal]], ap.target[None, :], np.zeros(1))
    assert d[0, 0] < 1e-12
    offset = ap.target - ob.position
    assert np.linalg.norm(np.cross(offset, ob.velocity)) < 1e-9 * np.linalg.norm(ob.velocity)
    assert offset @ ob.velocity > 0.0  # moving towards it
    # starting outside every region of influence, of both presets, and above the floor
    d0, _ = segment_sphere_distances(kin.points[a], kin.points[b], ob.position[None, :], np.array([ob.radius]))
    assert np.all(d0[:, 0] - link_radii(ur5) > Params().r_sup)
    assert ob.position[2] >= ob.radius
    # its straight path never touches the fixed base's capsule (no law can move the base)
    s_ = np.linspace(0.0, sc.duration, 2000)
    path = ob.position + s_[:, None] * ob.velocity
    base = ur5.segments[0]
    db, _ = segment_sphere_distances(kin.points[[base.proximal]], kin.points[[base.distal]], path,
                                     np.full(len(s_), ob.radius))
    assert db.min() - link_radii(ur5)[0] > -1e-3
    # the run lasts until the sphere is as far beyond the arm on the other side
    end = ob.position + ob.velocity * sc.duration
    d1, _ = segment_sphere_distances(kin.points[a], kin.points[b], end[None, :], np.array([ob.radius]))
    assert np.all(d1[:, 0] - link_radii(ur5) > Params().r_sup - 0.01)


def test_same_seed_same_scenario_and_different_seeds_differ(ur5):
    a, b, c = (approach_scenario(s, (0.1, 0.5), ur5) for s in (3, 3, 4))
    assert np.array_equal(a.scenario.q0, b.scenario.q0) and np.array_equal(a.target, b.target)
    assert a.speed == b.speed
    assert not np.array_equal(a.scenario.q0, c.scenario.q0)


def test_segments_aimed_at_cover_all_links_beyond_the_shoulder(ur5):
    seen = {approach_scenario(s, (0.1, 0.5), ur5, **LEGACY).segment for s in range(40)}
    assert seen == set(TARGET_SEGMENTS)


def test_by_default_the_shoulder_is_aimed_at_too(ur5):
    seen = {approach_scenario(s, (0.1, 0.5), ur5).segment for s in range(40)}
    assert seen == set(AIMS["any"]) == {1, *TARGET_SEGMENTS}


#: Throws of the generator before issue 9, recorded from it (commit 3723bfc, safe preset, 0.1-0.5 m/s):
#: (seed, segment, speed [m/s], duration [s], start [m]). The legacy options must reproduce them exactly.
OLD_THROWS = [
    (0, 7, 0.3516432606158837, 2.9290000000000003, [0.07859704234665915, -0.15572816051377647, 0.7884275546991836]),
    (5, 4, 0.10740688706808431, 6.098, [-0.07047526413384392, -0.5882094257526764, 0.5003567796136181]),
    (17, 7, 0.3416583418255721, 1.9020000000000001, [0.6035947841897342, -0.4361121776068445, 0.7086751246592968]),
]


@pytest.mark.parametrize("seed, segment, speed, duration, start", OLD_THROWS)
def test_the_legacy_options_reproduce_the_old_generator(ur5, seed, segment, speed, duration, start):
    ap = approach_scenario(seed, (0.1, 0.5), ur5, Params.preset("safe"), **LEGACY)
    ob = ap.scenario.obstacles[0]
    assert (ap.segment, ap.speed, ap.scenario.duration) == (segment, speed, duration)
    assert ob.position.tolist() == start


def test_without_avoidance_the_sphere_hits_the_still_arm(ur5):
    ap = approach_scenario(4, (0.4, 0.5), ur5, **LEGACY)
    res = run_approach(ap, "I", False, ur5)
    assert res.collided and res.min_mesh_distance_m < -0.01
    assert res.min_mesh_distance_m < MESH_EXACT_BELOW  # measured exactly, not bounded


def test_summary_counts_collisions_and_names_the_worst(ur5):
    from cobot_avoidance.approach import ApproachResult

    rows = [ApproachResult(s, "I", True, 0.3, 4, dist, dist <= 0, "forearm_link_0", 0.01, 1.0, 0.0)
            for s, dist in [(1, 0.02), (2, -0.01), (3, -0.03), (4, 0.05)]]
    s = summarize(rows)[("I", True)]
    assert (s["runs"], s["collisions"], s["rate"], s["worst_seed"]) == (4, 2, 0.5, 3)
    assert s["worst_distance_m"] == -0.03 and s["hit_links"] == ["forearm_link_0"]


#: The safety figure's batch: seeds 0..199 at 0.1-0.5 m/s (see `cobot-avoid approach`).
BATCH_SEEDS = range(200)


@pytest.fixture(scope="module")
def safe_batch(ur5):
    from cobot_avoidance.approach import run_batch, study_report

    results = run_batch(BATCH_SEEDS, (0.1, 0.5), ("I", "II", "III"), Params.preset("safe"), baseline=True, robot=ur5)
    print("\nsafe preset, seeds 0:200, 0.1-0.5 m/s\n" + study_report(results))  # shown with -s
    return results


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_safe_preset_collides_10x_less_than_without_avoidance(safe_batch, mode):
    s = summarize(safe_batch)
    without = s[("-", False)]
    with_ = s[(mode, True)]
    assert without["runs"] == with_["runs"] == len(BATCH_SEEDS)
    assert 10 * with_["collisions"] <= without["collisions"], (with_, without)


#: Issue 10's target: the safe preset's contact rates no worse than before issue 10, 0.5 / 1.0 / 0.5 % of
#: 200 throws at <= 0.5 m/s (modes I / II / III; ``cobot-avoid approach --seeds 0:200 --law safe --task hold
#: --speed 0.1:0.5 --aim beyond-shoulder --redraw-base --lead-time 0``).
SAFE_RATE_TARGET = {"I": 1, "II": 2, "III": 1}
#: Measured (2026-12-14): 1 / 1 / 1 of 200, the same throw (seed 188: a sphere at 0.10 m/s coming down on
#: the shoulder end of the upper arm, which the law moves down and away until the table stops it);
#: held-out seeds 200:400: 0 / 2 / 1 (the pre-issue-10 preset's: 0 / 2 / 0). Before the held rotations
#: weighed below the repulsion (layout.ORIENTATION_WEIGHT) and the floor's margin stopped yielding to the
#: obstacles' (laws.yielded): 2 / 1 / 4. The pre-issue-10 preset's 1 / 2 / 1 came with 41 % of its runs
#: driving the arm below the table top or into itself (it knew neither).


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["I", "II", "III"])
def test_safe_preset_collides_no_more_than_before_issue_10(safe_batch, mode):
    with_ = summarize(safe_batch)[(mode, True)]
    assert with_["runs"] == len(BATCH_SEEDS)
    assert with_["collisions"] <= SAFE_RATE_TARGET[mode], with_


def test_cli_approach_prints_the_study_and_writes_json(tmp_path, capsys):
    import json

    from cobot_avoidance.cli import main

    out = tmp_path / "study.json"
    assert main(["approach", "--seeds", "3:5", "--modes", "I", "--speed", "0.3:0.5", "--task", "hold", "--aim",
                 "beyond-shoulder", "--redraw-base", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "seeds 3:5" in text and "contacts" in text
    rows = json.loads(out.read_text())["runs"]
    assert len(rows) == 4 and {r["mode"] for r in rows} == {"-", "I"} and {r["law"] for r in rows} == {"none", "paper"}
    assert all(r["collided"] for r in rows if r["mode"] == "-")


def test_cli_approach_runs_with_a_robot_that_lags(ur5, tmp_path, capsys):
    """`approach --robot-response` (issue 10: the study can run with the lagging robot). Oracle: the same
    draw simulated directly with `simulate(..., robot_model=RobotResponse())` and judged by compute_metrics;
    and the lag shows (the run's figures differ from the exact integration's)."""
    import json
    from dataclasses import replace

    from cobot_avoidance.cli import main
    from cobot_avoidance.metrics import compute_metrics
    from cobot_avoidance.response import RobotResponse
    from cobot_avoidance.simulate import simulate

    out = tmp_path / "lag.json"
    args = ["approach", "--seeds", "4:5", "--modes", "I", "--law", "safe", "--no-baseline", "--speed", "0.3:0.5",
            "--task", "hold", "--aim", "beyond-shoulder", "--redraw-base", "--lead-time", "0", "--json", str(out)]
    assert main([*args, "--robot-response"]) == 0
    assert "a robot that lags" in capsys.readouterr().out
    lag = json.loads(out.read_text())["runs"][0]
    assert main(args) == 0
    exact = json.loads(out.read_text())["runs"][0]
    ap = approach_scenario(4, (0.3, 0.5), ur5, **LEGACY)
    sc = replace(ap.scenario, params=replace(Params.preset("safe"), dt=ap.scenario.dt))
    m = compute_metrics(simulate(sc, "I", True, params=sc.params, robot=ur5, robot_model=RobotResponse(),
                                 mesh_exact_below=MESH_EXACT_BELOW))
    assert lag["min_mesh_distance_m"] == pytest.approx(m.min_mesh_distance_m, abs=1e-12)
    assert lag["collided"] == m.collided
    assert lag["min_clearance_m"] != exact["min_clearance_m"]


@pytest.mark.parametrize("args, field", [(["--seeds", "5:2"], "--seeds"), (["--speed", "0.5"], "--speed"),
                                         (["--modes", "IV"], "mode"), (["--preset", "unsafe"], "preset")])
def test_cli_approach_rejects_bad_arguments(args, field, capfd):
    from cobot_avoidance.cli import main

    assert main(["approach", *args]) == 2
    err = capfd.readouterr().err
    assert err.startswith(f"error: {field}: ") and len(err.splitlines()) == 1


def _rows():
    from cobot_avoidance.approach import ApproachResult

    # (seed, law, mode, distance [m]): the baseline collides in 2 of 2, mode I in 1 of 4 (0.3 cm deep),
    # mode II never (closest miss 0.5 cm, exact)
    table = [(1, "none", "-", -0.04), (2, "none", "-", -0.01),
             (1, "paper", "I", 0.02), (2, "paper", "I", -0.003), (3, "paper", "I", 0.05), (4, "paper", "I", 0.07),
             (1, "paper", "II", 0.05), (2, "paper", "II", 0.005)]
    return [ApproachResult(s, m, m != "-", 0.3, 4, d, d <= 0, f"link_{s}", 0.01, 1.0, 0.0, law=law, band="0.1-0.5")
            for s, law, m, d in table]


def test_study_report_reads_rates_as_k_of_n_and_depths_as_positive():
    from cobot_avoidance.approach import study_report

    text = study_report(_rows())
    header, _, baseline, mode_i, mode_ii = text.splitlines()[:5]
    assert "contacts" in header and "worst [cm]" in header and "95 % CI [%]" in header
    assert baseline.split()[:7] == ["sphere", "hold", "0.1-0.5", "beyond-shoulder", "no", "none", "-"]
    assert "2/2 (100.0 %)" in baseline
    assert baseline.endswith("1: 4.00 deep")
    # 1 of 4, Wilson 95 % by hand (z² = 3.8415): centre (0.25 + z²/8) / (1 + z²/4) = 0.7302 / 1.9604 = 0.3725,
    # half-width z / 1.9604 * sqrt(0.25 * 0.75 / 4 + z²/64) = 0.3269: [4.56 %, 69.94 %]
    assert "1/4 (25.0 %)" in mode_i and " 4.6-69.9 " in mode_i and mode_i.endswith("2: 0.30 deep")
    assert "0/2 (0.0 %)" in mode_ii and mode_ii.endswith("2: 0.50 miss")
    assert "contacts:" in text and "worst:" in text  # the legend
    assert "seed 2, paper mode I" in text and "segment C1-D" in text and "penetration 0.30 cm" in text
    assert not any(tok.startswith(("-0", "-1")) for tok in text.split())  # no negative depths


@pytest.mark.parametrize("speeds", [(1e-6, 1e-6), (1e-300, 1e-300), (0.0, 0.5), (0.5, 0.1), (0.1, 11.0),
                                    (float("nan"), 0.5), (0.1,)])
def test_approach_speed_range_is_bounded(ur5, speeds):
    from cobot_avoidance.errors import InputError

    with pytest.raises(InputError) as exc:
        approach_scenario(0, speeds, ur5)
    assert exc.value.field == "speeds"


def test_slowest_accepted_speed_gives_a_scenario_within_the_step_and_memory_limits(ur5):
    from cobot_avoidance.approach import MIN_SPEED
    from cobot_avoidance.scenarios import MAX_RECORDING_BYTES, recording_bytes

    for seed in range(3):
        sc = approach_scenario(seed, (MIN_SPEED, MIN_SPEED), ur5).scenario
        assert recording_bytes(sc.steps, 1) < MAX_RECORDING_BYTES / 4


@pytest.mark.parametrize("speed", ["1e-6:1e-6", "1e-300:1e-300", "0:0.5", "inf:inf", "nan:0.5"])
def test_cli_approach_tiny_or_absurd_speed_is_one_error_line_not_a_traceback(speed, capfd):
    from cobot_avoidance.cli import main

    assert main(["approach", "--seeds", "0:1", "--speed", speed]) == 2
    err = capfd.readouterr().err
    assert err.startswith("error: --speed: ") and len(err.splitlines()) == 1 and "0.01 <= low" in err


@pytest.mark.parametrize(("name", "what"), [("panda", "has 7 joints"), ("ur10", "no start pose")])
def test_an_arm_the_study_cannot_draw_for_is_a_clear_input_error(name, what):
    """The Panda (seven joints) crashed in Pinocchio's Jacobian with a six-number q; the UR10's fitted
    upper-arm capsule reaches 2.7 cm below the table top at the shoulder-lift axis in every pose, so no
    draw passed and a bare RuntimeError came out (review 9). Both are an InputError naming the robot."""
    from cobot_avoidance.errors import InputError
    with pytest.raises(InputError, match=what) as err:
        approach_scenario(0, (0.1, 0.5), Robot.load(name))
    assert err.value.field == "robot"
