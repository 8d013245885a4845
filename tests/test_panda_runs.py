"""Issue 11's acceptance runs: `cobot-avoid run fixed-pose|linear-path --robot R` on every built-in arm,
with the paper and safe presets, judged on the collision meshes.

The oracle is the mesh judge (:class:`~cobot_avoidance.collision.MeshDistance`, Coal's distances from
each obstacle to the URDF's collision meshes), independent of the control points, segments and capsule
radii that the law measures its distances with. A run collides when that distance goes below zero at
any step. Each run takes 5-45 s (the safe law and the 7-joint Panda run on the numpy step), hence
``slow``.
"""

from __future__ import annotations

import pytest

from cobot_avoidance.metrics import compute_metrics
from cobot_avoidance.scenarios import load_scenario
from cobot_avoidance.scenarios.relocate import on_robot
from cobot_avoidance.simulate import simulate

ROBOTS = ("ur3", "ur10", "ur5e", "panda", "ur5")
SCENARIOS = ("fixed-pose", "linear-path")
PRESETS = ("paper", "safe")

#: Runs that still collide, with the measured reason (docs/robots.md, "The Panda in the paper's scenarios").
KNOWN = {
    ("panda", "linear-path", "paper"): (
        "sphere 2, relocated by the tool-point shift, is dead ahead of the Panda's link 6 at its axis height "
        "(z 0.693 vs 0.697 m; the wrist is 0.21 m above the TCP: -0.086 m mesh distance without avoidance, "
        "+0.022 m on the UR5) "
        "while sphere 1 is beside the fingers at the same time; the single closest pair switches between them "
        "(234/s), the joints saturate, and link 6's housing meets sphere 2 (mesh -0.0036 m) at an axis distance "
        "of 0.052 m (the law's pair: F-G and sphere 2): the paper's axis distances keep r_min = 0.05 m from "
        "axes that the housings' meshes reach 0.07 m from (their capsules E-F, F-F6: 0.070, 0.069 m)"),
}


def _case(robot: str, scenario: str, preset: str):
    marks = []
    if (robot, scenario, preset) in KNOWN:
        marks.append(pytest.mark.xfail(reason=KNOWN[(robot, scenario, preset)], strict=True))
    return pytest.param(robot, scenario, preset, id=f"{scenario}-{robot}-{preset}", marks=marks)


@pytest.mark.slow
@pytest.mark.parametrize(("robot", "scenario", "preset"),
                         [_case(r, s, p) for r in ROBOTS for s in SCENARIOS for p in PRESETS])
def test_built_in_scenario_runs_without_collision_on_every_robot(robot, scenario, preset):
    """As `cobot-avoid run SCENARIO --robot ROBOT --preset PRESET` builds it (cli._cmd_run)."""
    sc = load_scenario(scenario, preset=preset)
    if robot != sc.robot:
        sc = on_robot(sc, robot)
    m = compute_metrics(simulate(sc, "I"))
    assert m.min_mesh_distance_m > 0.0, f"mesh distance {m.min_mesh_distance_m:+.4f} m"
    assert not m.collided
