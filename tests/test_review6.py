"""Review 6 of d75ce9a (the approach study judges the table and the arm itself) and ce25886 (the safe
presets' task yields to what may be a person, not to fixtures).

* defect 1: a numpy controller of the smooth law with ``task_yield`` (on in the safe presets) could not
  be built where the kernel cannot run (no C compiler): the kernel+numpy hand-over probed the paper
  law with the preset's ``task_yield`` still on, an InputError;
* defect 2: ``--resume`` accepted a campaign folder written by code with other columns (same package
  version, same spec: the chunks before d75ce9a lack floor_collided ...), and ``cobot-avoid report``
  then died in pyarrow with a traceback;
* defect 3 (not fixed): the yield is taken over the SMOOTH_MAX_PAIRS strongest pairs only, so 64
  fixture pairs stronger than a person's pair make the task ignore the person;
* defect 4 (not fixed): a box is a fixture only while its kind is "box" (``Box(kind="shelf")`` is not),
  though the docs say boxes are fixtures;
* defect 5 (not fixed): the viewer draws linear-path's fixture spheres in the capsules' colour and
  its caption lists "teal: capsules" for a scene of spheres only;
* defect 6: Obstacles.classes() looped in Python over every obstacle: with task_yield on in the safe
  presets it runs at every step whose kinds or counts change (a depth camera's cloud), 41 ms a step
  for 100 000 points and a box instead of 2.4 ms; now vectorized (its values by the rule, here);
* what held up: the compiled step equals the numpy step with mixed obstacle classes (people,
  fixtures, boxes of any kind, unlabelled spheres and capsules), the class cache follows kinds that
  change between steps with the same counts.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from cobot_avoidance import Controller, Obstacles, Params, Robot, Target
from cobot_avoidance.errors import InputError
from cobot_avoidance.obstacles import Box, Capsule, Sphere

from oracles import SEGMENTS, Arm

ROBOT = Robot.load("ur5")
ARM = Arm(ROBOT)
Q0 = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
FOREARM = 4  # segment C1-D, horizontal at Q0
#: The safe preset's law and its yielding task, without limits, floor and self pairs: the law's command is sent.
SAFE = Params.preset("safe", qdd_max=None, qddd_max=None, floor_height="off", self_clearance=False)


def _above_forearm(s: float, d: float, radius: float) -> np.ndarray:
    """A centre above the forearm at fraction s of its axis, its sphere's surface d [m] from the capsule."""
    pts = ARM.points(Q0)
    a, b = pts[SEGMENTS[FOREARM][0]], pts[SEGMENTS[FOREARM][1]]
    link_r = Controller(ROBOT, SAFE, "I", backend="numpy")._link_r
    return a + s * (b - a) + np.array([0.0, 0.0, 1.0]) * (radius + link_r[FOREARM] + d)


def _hold_off_pose() -> Target:
    p, R = ARM.ee_pose(Q0)
    return Target.hold(p + np.array([0.0, 0.05, 0.0]), R)


# -- defect 1: the numpy controller of the safe law without the kernel ----------------------------------

def test_without_the_kernel_the_smooth_law_with_task_yield_runs_on_numpy(monkeypatch):
    import cobot_avoidance.controller as controller

    assert SAFE.task_yield and SAFE.law == "smooth"
    scene = Obstacles.of([Sphere(_above_forearm(0.5, 0.075, 0.03), 0.03, kind="human:hand")])
    reference = Controller(ROBOT, SAFE, "I", backend="numpy").step(Q0, _hold_off_pose(), scene).qd
    monkeypatch.setattr(controller, "_KERNEL", None)  # a user without a C compiler
    ctrl = Controller(ROBOT, SAFE, "I")  # backend "auto"
    assert ctrl.backend == "numpy"
    np.testing.assert_array_equal(ctrl.step(Q0, _hold_off_pose(), scene).qd, reference)


# -- defect 2: a resume over chunks of other columns ---------------------------------------------------

TINY = """\
name = "tiny"
laws = ["none", "safe"]
modes = ["I"]
bands = [[2.0, 3.0]]
seeds = [0, 2]
[options]
dt = 0.004
"""


#: A row's required columns (campaign.schema.REQUIRED) besides the scenario's index, id, law and mode.
_ROW = {"robot": "ur5", "obstacle": "sphere", "task": "hold", "seed": 0, "band": "2-3", "collided": False,
        "min_mesh_distance_m": 0.1}


def _folder_of_older_code(tmp_path):
    """A campaign folder with one chunk as the code before d75ce9a wrote it (no table/self columns)."""
    pytest.importorskip("pyarrow")
    from cobot_avoidance.campaign.schema import arrow_schema, to_table
    from cobot_avoidance.campaign.spec import parse_spec
    from cobot_avoidance.campaign.store import Store, code_versions

    spec = parse_spec(TINY)
    store = Store.create(tmp_path / "run", spec, TINY, code_versions())
    old = arrow_schema(spec.obstacles, metadata={"spec_sha256": spec.sha256})
    for name in ("floor_collided", "min_floor_clearance_m", "self_collided", "min_self_distance_m"):
        old = old.remove(old.get_field_index(name))
    row = {f.name: None for f in old}
    row.update(_ROW, scenario_index=0, scenario_id="s0", law="none", mode="-")
    store.write_chunk(to_table([{k: v for k, v in row.items() if k in old.names}], old))
    return spec, store


def test_a_resume_over_chunks_of_other_columns_is_refused(tmp_path):
    from cobot_avoidance.campaign.store import code_versions

    spec, store = _folder_of_older_code(tmp_path)
    with pytest.raises(InputError, match=r"--resume: .*other columns.*without floor_collided"):
        store.check_resume(spec, code_versions())


def test_the_report_of_a_folder_of_mixed_columns_is_an_input_error(tmp_path):
    from cobot_avoidance.campaign.schema import arrow_schema, to_table

    spec, store = _folder_of_older_code(tmp_path)
    row = {**_ROW, "scenario_index": 1, "scenario_id": "s1", "law": "safe", "mode": "I", "floor_collided": False}
    store.write_chunk(to_table([row], arrow_schema(spec.obstacles, metadata={"spec_sha256": spec.sha256})))
    with pytest.raises(InputError, match=r"chunk-000002\.parquet has other columns .*with floor_collided"):
        store.read_rows()


# -- defect 3: the yield over the capped pairs -----------------------------------------------------------

@pytest.mark.xfail(strict=True, reason="review6 defect 3: the task's yield is taken over the SMOOTH_MAX_PAIRS "
                   "strongest pairs only; 70 fixture pairs at a_v = 1 hide a hand at a_v = 0.14 (y = 0.42)")
@pytest.mark.parametrize("backend", ["kernel", "numpy"])
def test_a_person_beside_many_fixture_pairs_still_makes_the_task_yield(backend):
    """A hand 7.5 cm above the forearm (a_v = 0.14: the feedback should yield by 0.42) beside 70 still
    fixture spheres within r_min of the forearm. Declaring the hand a fixture must change the command
    (as it does beside 30 fixtures): the hand's own row is beyond the cap either way, so only the yield
    can tell them apart."""
    from cobot_avoidance.layout import SMOOTH_MAX_PAIRS

    r = 0.01
    hand = _above_forearm(0.5, 0.075, 0.03)
    for count in (30, 70):
        fixtures = [Sphere(_above_forearm(s, 0.03, r), r, kind="fixture") for s in np.linspace(0.2, 0.8, count)]
        qd = {kind: Controller(ROBOT, SAFE, "I", backend=backend).step(
            Q0, _hold_off_pose(), Obstacles.of([*fixtures, Sphere(hand, 0.03, kind=kind)])).qd
            for kind in ("human:hand", "fixture")}
        assert np.linalg.norm(qd["fixture"]) > 1.0, count  # the task pulls in full beside fixtures
        assert np.abs(qd["human:hand"] - qd["fixture"]).max() > 0.1, (count, count > SMOOTH_MAX_PAIRS)


# -- defect 4: a box of another label ---------------------------------------------------------------------

def test_a_labelled_box_is_still_a_fixture():
    # review6 defect 4 (fixed: every box is a fixture unless it is a person's)
    obs = Obstacles.of([Sphere([1.0, 0.0, 0.0], 0.05), Box([0.5, 0.5, 0.5], [0.1, 0.1, 0.1], kind="shelf"),
                        Box([0.5, 0.5, 0.9], [0.1, 0.1, 0.1], kind="human:chest")])
    np.testing.assert_array_equal(obs.classes(), [0.0, -1.0, 1.0])


# -- defect 5: the viewer's colours and caption ------------------------------------------------------------

def test_the_viewer_draws_fixture_spheres_as_spheres():
    """review6 defect 5 (fixed: a fixture's label keeps its shape, "fixture:sphere")."""
    pytest.importorskip("meshcat")
    from cobot_avoidance.scenarios import load_scenario
    from cobot_avoidance.simulate import simulate
    from cobot_avoidance.viewer import obstacle_style
    from cobot_avoidance.viewer.recording import _caption

    sc = load_scenario("linear-path")
    traj = simulate(dataclasses.replace(sc, duration=0.01), "I", mesh_distance=False)
    assert [str(k) for k in traj.obstacle_kind] == ["sphere", "fixture:sphere", "fixture:sphere"]
    assert obstacle_style("fixture:sphere") == obstacle_style("sphere")  # three spheres, one look
    assert "teal: capsules" not in _caption(traj)


# -- defect 6: the classes of a large cloud, every step -----------------------------------------------------

def _class_by_hand(kind: str) -> float:
    if kind.startswith("human:"):
        return 1.0
    return -1.0 if kind in ("box", "fixture") or kind.startswith("fixture:") else 0.0


def test_obstacle_classes_of_clouds_and_labelled_sets_follow_the_rule():
    """Obstacles.classes() (the safe preset reads it every step whose kinds or counts change: a camera's
    cloud) by its rule, on a cloud with boxes and no labels, and on a combined labelled set."""
    rng = np.random.default_rng(3)
    cloud = Obstacles.from_points(rng.uniform(-1.0, 1.0, (500, 3)), 0.01)
    boxes = Obstacles.of([Box([1.5, 0.0, 0.5], [0.1, 0.1, 0.1]), Box([0.0, 1.5, 0.5], [0.1, 0.2, 0.1])])
    bare = dataclasses.replace(cloud, boxes=boxes.boxes, index=None)
    assert bare.kinds is None
    np.testing.assert_array_equal(bare.classes(), [0.0] * 500 + [-1.0, -1.0])
    labels = [str(k) for k in rng.choice(KINDS, 40)]
    mixed = cloud + Obstacles.of([Sphere(rng.normal(size=3), 0.05, kind=k) for k in labels]) + boxes
    np.testing.assert_array_equal(mixed.classes(), [0.0] * 500 + [_class_by_hand(k) for k in labels] + [-1.0, -1.0])
    assert Obstacles.empty().classes().shape == (0,)


# -- what held up -------------------------------------------------------------------------------------------

KINDS = ("sphere", "capsule", "fixture", "fixture:jig", "human:hand_finger", "human:torso", "point", "box",
         "fixtures")


def _mixed_scene(rng, q) -> Obstacles:
    pts = ARM.points(q)

    def near():
        i, j, _ = SEGMENTS[rng.integers(1, len(SEGMENTS))]
        return pts[i] + rng.uniform() * (pts[j] - pts[i]) + rng.normal(0.0, 0.1, 3)

    def kind():
        return str(rng.choice(KINDS))

    shapes: list = [Sphere(near(), float(rng.uniform(0.0, 0.08)), rng.normal(0.0, 0.3, 3), kind=kind())
                    for _ in range(rng.integers(1, 10))]
    for _ in range(rng.integers(0, 4)):
        a = near()
        shapes.append(Capsule(a, a + rng.normal(0.0, 0.2, 3), float(rng.uniform(0.0, 0.06)), kind=kind()))
    for _ in range(rng.integers(0, 3)):
        shapes.append(Box(near(), rng.uniform(0.01, 0.12, 3), rng.uniform(-np.pi, np.pi, 3), kind=kind()))
    rng.shuffle(shapes)
    return Obstacles.of(shapes)


@pytest.mark.usefixtures("kernel_built")
@pytest.mark.parametrize("preset", ["safe", "safe+ssm"])
@pytest.mark.parametrize("mode", ["I", "III"])
def test_the_kernel_equals_numpy_with_mixed_obstacle_classes_on_one_controller(preset, mode):
    """40 random scenes of people, fixtures, boxes of any label and unlabelled shapes, stepped one after
    the other on the same pair of controllers (the class cache sees kinds change at equal counts), the
    command to 1e-9; a box-only scene of no labels (kinds None) included."""
    p = Params.preset(preset, qdd_max=None, qddd_max=None)
    fast, plain = (Controller(ROBOT, p, mode, backend=b) for b in ("kernel", "numpy"))
    rng = np.random.default_rng(6)
    target_rng = np.random.default_rng(7)
    for it in range(40):
        q = Q0 + rng.normal(0.0, 0.4, 6)
        obs = _mixed_scene(rng, q)
        if it % 2:  # the same geometry and counts as the step before, other labels
            obs = dataclasses.replace(obs, kinds=tuple(reversed(obs.kinds)))
        if it == 39:
            obs = dataclasses.replace(Obstacles.of([Box(ARM.points(q)[4], [0.05, 0.05, 0.05])]), kinds=None)
        pos, R = ARM.ee_pose(q)
        target = Target.hold(pos + target_rng.normal(0.0, 0.05, 3), R)
        fast._last[:] = 0.0
        plain._last[:] = 0.0
        a, b = fast.step(q, target, obs).qd, plain.step(q, target, obs).qd
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9 * max(1.0, float(np.abs(b).max())), err_msg=str(it))


def test_the_presets_task_yield_goes_with_its_law_in_a_scenario_file(tmp_path):
    from cobot_avoidance.scenarios import load_scenario

    path = tmp_path / "s.toml"
    path.write_text('name = "x"\nrobot = "ur5"\nduration = 0.01\ndt = 0.001\n[params]\npreset = "safe"\n'
                    'law = "priority"\n[[obstacles]]\nposition = [1, 0, 0]\nfixture = true\n')
    sc = load_scenario(str(path))
    assert sc.params.law == "priority" and sc.params.task_yield is False
    assert sc.obstacles[0].kind == "fixture:sphere"
    assert load_scenario(str(path), preset="safe+ssm").params.task_yield is False  # the file's law still applies
    assert json.loads(json.dumps(sc.params.as_dict()))["task_yield"] is False
