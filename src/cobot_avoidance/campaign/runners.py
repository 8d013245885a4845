"""The obstacle kinds a campaign can run: one runner per kind, looked up by name in :data:`RUNNERS`.

A runner simulates one scenario of the grid (a :class:`~cobot_avoidance.campaign.spec.Case`) and
returns its row: a mapping whose keys are columns of the campaign's schema
(:mod:`cobot_avoidance.campaign.schema`). Keys it does not produce are stored as null; a key that
is not a column is a bug of the runner and fails the campaign.

The approach study's kinds (``sphere``, ``spheres3``, ``human-reach``, ``human-walk``) share one
runner, :func:`run_approach_case`. To add another obstacle kind, write a function
``run_x(case) -> dict`` and add ``"x": Runner(run_x, tasks=(...), options={...})`` to
:data:`RUNNERS`; the spec's validation, the execution, the store and the report take it from
there. A runner must be deterministic in ``case`` (seed included): a resumed or distributed
campaign must give the same rows as a serial one.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from ..errors import InputError, check_number

if TYPE_CHECKING:  # pragma: no cover
    from ..params import Params
    from ..robot import Robot
    from .spec import Case

#: The law that switches avoidance off: CLIK alone (the arm holds its task, whatever the mode).
NO_AVOIDANCE = "none"
#: The mode recorded for runs without avoidance: the mode does not enter the law then.
NO_MODE = "-"


@dataclass(frozen=True)
class Option:
    """One scenario option a runner accepts in the spec's ``[options]`` table.

    Attributes:
        check: ``check(value, field) -> value``: the validated value, else :class:`InputError`
            naming ``field``.
        default: The value when the spec does not give it.
        doc: One line, with the unit.
    """

    check: Callable[[Any, str], Any]
    default: Any
    doc: str


@dataclass(frozen=True)
class Runner:
    """An obstacle kind: how to run one case, and what the spec may ask of it.

    Attributes:
        run: ``run(case) -> row`` (a mapping of column name to value).
        tasks: The tasks it implements (the spec's ``tasks`` axis), e.g. ``("hold",)``.
        options: The ``[options]`` keys it accepts.
        check_band: ``check_band((low, high), field) -> (low, high)``: a speed band it can draw
            from, in [m/s], else :class:`InputError` naming ``field``.
        columns: Columns its rows carry beyond the common ones (:data:`~.schema.COMMON_COLUMNS`),
            name -> pyarrow type name (``"string"``, ``"float64"``, ``"int64"``, ``"bool"``).
        doc: One line describing the kind.
    """

    run: Callable[["Case"], Mapping[str, Any]]
    tasks: tuple[str, ...] = ("hold",)
    options: Mapping[str, Option] = field(default_factory=dict)
    check_band: Callable[[tuple[float, float], str], tuple[float, float]] | None = None
    columns: Mapping[str, str] = field(default_factory=dict)
    doc: str = ""

    def __call__(self, case: "Case") -> Mapping[str, Any]:
        return self.run(case)


# --- what every runner needs: the robot, the law ---------------------------------------------------

_ROBOTS: dict[str, "Robot"] = {}


def load_robot(name: str) -> "Robot":
    """The robot ``name``, loaded once per process (a worker keeps it for all its scenarios)."""
    from ..robot import Robot

    robot = _ROBOTS.get(name)
    if robot is None:
        robot = _ROBOTS[name] = Robot.load(name)
    return robot


def law_params(law: str) -> tuple["Params", bool]:
    """(parameters, avoidance on) of a law: a preset of :data:`~cobot_avoidance.params.PRESETS`, or
    ``"none"`` (the paper's parameters, avoidance off): :func:`cobot_avoidance.approach.law_setup`."""
    from ..approach import law_setup

    return law_setup(law)


# --- the approach study (approach.py): spheres, people --------------------------------------------

def _check_band(band: tuple[float, float], name: str) -> tuple[float, float]:
    """A band the approach study draws from: (low, high) in m/s with 0.01 <= low <= high <= 10, or
    low = 0 (drawn from 0.01)."""
    from ..approach import draw_range

    try:
        draw_range(band)
    except InputError as err:
        raise InputError(name, err.problem, err.allowed + " (or low = 0: drawn from 0.01)") from None
    return float(band[0]), float(band[1])


def _check_dt(value: Any, name: str) -> float:
    return check_number(value, name, minimum=1e-4, maximum=0.01, allowed="1e-4 <= dt <= 0.01 s (the paper: 0.001)")


def _check_aim(value: Any, name: str) -> str:
    from ..approach import AIMS
    from ..errors import suggest

    if not isinstance(value, str) or value not in AIMS:
        raise InputError(name, f"unknown aim {value!r}", suggest(str(value), AIMS))
    return value


def _check_flag(value: Any, name: str) -> bool:
    if not isinstance(value, bool):
        raise InputError(name, f"must be true or false, got {value!r}", "a boolean")
    return value


def _check_lead(value: Any, name: str) -> float:
    return check_number(value, name, minimum=0.0, maximum=10.0,
                        allowed="0 to 10 s (0: start at r_sup + 2 cm, as before issue 9)")


def _draw(robot: str, obstacle: str, task: str, band: tuple[float, float], seed: int, options: tuple):
    """The approach of one (robot, kind, task, band, seed, options), kept for the next cases: the grid
    runs a seed's laws and modes one after the other, and they all run the same draw."""
    key = (robot, obstacle, task, band, seed, options)
    if _LAST_DRAW and _LAST_DRAW[0] == key:
        return _LAST_DRAW[1]
    from ..approach import approach_scenario, draw_range

    opts = dict(options)
    ap = approach_scenario(seed, draw_range(band), load_robot(robot), None, opts["dt"], obstacle=obstacle, task=task,
                           aim=opts["aim"], redraw_base=opts["redraw_base"], lead_time=opts["lead_time"])
    _LAST_DRAW[:] = [key, ap]
    return ap


_LAST_DRAW: list = []


def run_approach_case(case: "Case") -> dict[str, Any]:
    """One approach of :mod:`cobot_avoidance.approach` (``approach_scenario`` of ``case.seed``, kind
    and task, drawing from the band, then ``run_approach`` under the case's law).

    The same seed, kind, task, band and options give the same approach under every law and mode (the
    draw does not depend on the law), so laws are compared on the same approaches. Without
    avoidance the run is reported with mode ``"-"``.
    """
    from dataclasses import replace

    from .. import approach as study
    from ..robot import SEGMENT_TABLE

    robot = load_robot(case.robot)
    params, avoidance = law_params(case.law)
    ap = _draw(case.robot, case.obstacle, case.task, tuple(case.band), case.seed,
               tuple(sorted(case.options.items())))
    ap = replace(ap, band=tuple(case.band), scenario=replace(ap.scenario, params=replace(params, dt=ap.scenario.dt)))
    res = study.run_approach(ap, "I" if case.mode == NO_MODE else case.mode, avoidance, robot)
    row: dict[str, Any] = {"speed_mps": ap.speed, "target_segment": SEGMENT_TABLE[ap.segment][0],
                           "mesh_exact_below_m": study.MESH_EXACT_BELOW, "aim": ap.aim,
                           "crosses_base": ap.crosses_base, "task_peak_speed_mps": ap.task_peak_speed_mps,
                           "task_length_m": None if ap.task_path is None else ap.task_path.length}
    # Every other field of the result whose name is a column goes in as it is: min_mesh_distance_m,
    # collided, hit_link, min_clearance_m, time_s, saturated_fraction, the contact fields of issue 9
    # (pfl_violation, robot_speed_at_contact_mps, permissible_speed_mps, body_region), task_progress
    # and contact_episodes (null while the metrics do not give them).
    from .schema import CASE_COLUMNS, column_names

    names = column_names((case.obstacle,))
    for key, value in vars(res).items():
        if key in names and key not in row and key not in CASE_COLUMNS:
            row[key] = value
    return row


run_sphere_approach = run_approach_case  # the name before issue 9

#: Options every approach kind takes (``[options]`` of a campaign spec).
_APPROACH_OPTIONS = {
    "dt": Option(_check_dt, 1e-3, "control period and integration step, in s"),
    "aim": Option(_check_aim, "any", "segments aimed at: any (A-B and beyond), beyond-shoulder, shoulder"),
    "redraw_base": Option(_check_flag, False, "redraw approaches whose path crosses the base (before issue 9)"),
    "lead_time": Option(_check_lead, 0.5, "an obstacle of speed v starts v * lead_time beyond the capsules, in s"),
}
#: Columns the approach kinds add to the common ones.
_APPROACH_COLUMNS = {"target_segment": "string", "aim": "string", "crosses_base": "bool",
                     "min_clearance_m": "float64", "saturated_fraction": "float64", "contact_episodes": "int64",
                     "task_length_m": "float64", "task_peak_speed_mps": "float64",
                     # the arm against the table its base stands on and against itself (collision meshes)
                     "floor_collided": "bool", "min_floor_clearance_m": "float64", "self_collided": "bool",
                     "min_self_distance_m": "float64"}


def _approach_runner(doc: str) -> Runner:
    return Runner(run_approach_case, tasks=("hold", "moving"), options=_APPROACH_OPTIONS, check_band=_check_band,
                  columns=_APPROACH_COLUMNS, doc=doc)


#: Obstacle kinds by name (the spec's ``obstacles`` axis).
RUNNERS: dict[str, Runner] = {
    "sphere": _approach_runner("a 5 cm sphere (a hand) thrown at the arm (cobot_avoidance.approach)"),
    "spheres3": _approach_runner("two hands and an elbow of one person thrown at three points of the arm"),
    "human-reach": _approach_runner("a person at the table reaching with a hand at a point of the arm"),
    "human-walk": _approach_runner("a person walking past or into the arm"),
}


def runner(kind: str) -> Runner:
    """The runner of an obstacle kind (KeyError if unknown: the spec has checked it)."""
    return RUNNERS[kind]
