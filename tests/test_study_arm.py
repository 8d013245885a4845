"""The study judges the arm against the table its base stands on and against itself, beside the
obstacle: an approach avoided by driving the arm through the table was not avoided.

Oracle: the lowest collision-mesh vertex of the moving links, from Pinocchio's geometry placements
and the meshes' own vertices (not the study's BodyJudge), over the same deterministic run."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from cobot_avoidance.approach import LEGACY, ApproachResult, approach_scenario, run_approach, study_report
from cobot_avoidance.link_radii import geometry_triangles
from cobot_avoidance.params import Params
from cobot_avoidance.simulate import simulate

#: The pre-issue-10 safe preset (priority law, no acceleration limits), which knows no table.
TABLE_BLIND = Params.preset("safe", law="priority", qdd_max=None, qddd_max=None, floor_height="off",
                            self_clearance=False)


def _lowest_vertex_z(robot, qs: np.ndarray) -> np.ndarray:
    """Per configuration, the lowest world z of any vertex of the moving links' collision meshes."""
    model, geom = robot.model, robot.collision_model
    data, gdata = model.createData(), pin.GeometryData(geom)
    moving = [k for k, g in enumerate(geom.geometryObjects) if g.parentJoint > 0]
    verts = {k: np.unique(geometry_triangles(geom.geometryObjects[k].geometry).reshape(-1, 3), axis=0) for k in moving}
    out = np.empty(len(qs))
    for i, q in enumerate(qs):
        pin.framesForwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, geom, gdata)
        out[i] = min(float((gdata.oMg[k].rotation @ verts[k].T)[2].min() + gdata.oMg[k].translation[2])
                     for k in moving)
    return out


def _judged(ur5, seed, params):
    ap = approach_scenario(seed, (0.1, 0.5), ur5, **LEGACY)
    res = run_approach(ap, "I", True, ur5, params=params, robot_model=None)
    tr = simulate(ap.scenario, "I", True, params=replace(params, dt=ap.scenario.dt), robot=ur5,
                  mesh_distance=False, robot_model=None)
    return res, _lowest_vertex_z(ur5, tr.q[::5]).min()


def test_a_law_that_escapes_through_the_table_is_judged_in_the_table(ur5):
    # seed 0: a 0.35 m/s throw at the wrist with the upper arm low over the table. The table-blind
    # law clears the sphere by driving the upper arm below the table top.
    blind, lowest = _judged(ur5, 0, TABLE_BLIND)
    assert lowest < -0.05  # well below the table top z = 0
    assert blind.floor_collided is True and blind.arm_collided and not blind.collided
    # the study's figure is over every step: at most the subsampled oracle's, and near it
    assert blind.min_floor_clearance_m <= lowest + 1e-9
    assert blind.min_floor_clearance_m == pytest.approx(lowest, abs=0.01)
    row = blind.as_row()
    assert row["floor_collided"] is True and row["min_floor_clearance_m"] < 0.0


def test_a_run_that_stays_above_the_table_is_judged_above_it(ur5):
    safe, lowest = _judged(ur5, 3, Params.preset("safe"))
    assert lowest > 0.0
    assert safe.floor_collided is False and safe.min_floor_clearance_m <= lowest + 1e-9
    assert safe.min_floor_clearance_m == pytest.approx(lowest, abs=0.01)
    assert safe.self_collided is False and safe.min_self_distance_m > 0.0 and not safe.arm_collided


def _res(seed, floor=None, selfc=None, collided=False):
    return ApproachResult(seed, "I", True, 0.3, 4, 0.05, collided, "forearm_link_0", 0.02, 1.0, 0.0, law="safe",
                          band="0-0.5", floor_collided=floor, min_floor_clearance_m=None if floor is None else
                          (-0.02 if floor else 0.1), self_collided=selfc,
                          min_self_distance_m=None if selfc is None else (0.0 if selfc else 0.1))


def test_the_report_counts_table_and_self_contacts_in_their_own_column():
    text = study_report([_res(1, False, False), _res(2, True, False), _res(3, False, True), _res(4, False, False)])
    row = text.splitlines()[2]
    assert "2/4 (50.0 %)" in row and "0/4 (0.0 %)" in row  # table/self 2 of 4; no obstacle contact
    assert "seed 2, safe mode I, sphere hold at 0.300 m/s: 2.00 cm below the table" in text
    assert "seed 3, safe mode I, sphere hold at 0.300 m/s: links touching each other" in text
    # not measured: '-'
    assert study_report([_res(5)]).splitlines()[2].split()[-4] == "-"
