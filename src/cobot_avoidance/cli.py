"""``cobot-avoid``: run the paper's scenarios from the command line.

Exit status: 0 on success, 2 on bad input (one line ``error: <field>: <what> (<allowed>)``),
1 on an internal error. Implausible but valid values print ``warning: ...`` lines on stderr and
keep the exit status. Output paths are checked before any simulation starts. Long commands
(``table``, ``approach``) show progress on stderr when it is a terminal, and nothing otherwise.
This module parses, dispatches and prints; the work is in the library.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import sys
import tempfile
import traceback
import warnings
from pathlib import Path

from . import __version__
from .errors import ImplausibleValueWarning, InputError

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT = 0, 1, 2

#: Suffixes of the figure formats matplotlib writes with its built-in backends (``--plot``).
PLOT_SUFFIXES = (".png", ".pdf", ".svg", ".svgz", ".eps", ".ps", ".jpg", ".jpeg", ".tif", ".tiff", ".webp")

PAPER = ("Chiriatti, Palmieri, Scoccia, Palpacelli, Callegari, \"Adaptive Obstacle Avoidance for a Class of "
         "Collaborative Robots\", Machines 2021, 9(6), 113")

RUN_DESCRIPTION = """\
Simulate one scenario (a built-in name or a TOML file), print its metrics, and optionally write
them (--json), the recorded arrays (--trajectory), a figure (--plot) or an animation (--html), or
stream the run to meshcat (--view).

Parameters, from lowest to highest precedence: the preset (the scenario's [params] preset, or
--preset, which replaces it), then the scenario file's other [params] fields, then --saturation.
dt is always the scenario's top-level dt."""

TABLE_DESCRIPTION = """\
Run the paper's two scenarios (fixed-pose: Figs. 5-7; linear-path: Fig. 11) in modes I, II and III
and print our metrics beside the paper's Tables 3 and 4."""

APPROACH_DESCRIPTION = """\
The safety study: for each seed, obstacle kind, task and speed band, a random non-singular
UR5 configuration and an approach drawn once, then run under every law (none: avoidance off, and each
preset) and mode:
  sphere       a 5 cm sphere (a hand) thrown at a point of the arm
  spheres3     two hands and an elbow of one person, arriving within 0.2 s at three points
  human-reach  a person at the table reaching with a hand at a point of the arm
  human-walk   a person walking past or into the arm
The task holds the start pose (hold) or moves the end-effector 0.3-0.6 m at up to 0.5 m/s towards
where the obstacle comes from (moving). Prints, per law x mode x obstacle x task x band x aim x
base-crossing, the contact rate and the PFL-violation rate (k/n, 95 % Wilson interval), the runs in
which the arm went below the table top it stands on or into itself, the median task progress and the
worst case with its seed, measured against the UR5's collision meshes.
--aim beyond-shoulder --redraw-base --lead-time 0 --task hold --speed 0.1:0.5 reproduces the first
version of this study (spheres beyond the shoulder only). About 1-3 s per run (a person: up to 3 times
more)."""


CAMPAIGN_DESCRIPTION = """\
Run a grid of seeded scenarios (robots x laws x modes x obstacle kinds x tasks x speed bands x
seeds, from SPEC.toml) on a local Dask cluster of --workers processes bound to 127.0.0.1, or on
the existing cluster at --scheduler. Each finished chunk of scenarios is written at once to
DIR/results/ as Parquet, beside DIR/spec.toml and DIR/meta.json (the versions). Ctrl-C or SIGTERM
stops it with the written chunks intact; --resume runs only the scenarios not yet in DIR, and
refuses a different spec. `cobot-avoid report DIR` summarizes the results."""

REPORT_DESCRIPTION = """\
Summarize a campaign folder: collision and PFL-violation rates per robot, obstacle, task, law,
mode and speed band with 95 % Wilson intervals, the median task progress and the worst cases with
their seeds (printed, and written to REPORT/summary.txt and summary.json), plots of the rates
against speed and of the clearance (PNG), and one self-contained HTML page (REPORT/index.html).
REPORT is DIR/report unless --out is given."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage mistake as one ``error:`` line and exit status 2."""

    def error(self, message: str):  # type: ignore[override]
        raise InputError("arguments", message, f"see `{self.prog} --help`")


def _replay_speed(text: str) -> float:
    """argparse type of --speed: a finite factor > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be > 0, got {text} (a replay factor such as 0.5, 1 or 4)")
    return value


def _build_parser() -> argparse.ArgumentParser:
    from .params import PRESETS

    presets = ", ".join(PRESETS)
    parser = _Parser(prog="cobot-avoid", description="Adaptive obstacle avoidance for UR-class cobots, after "
                     f"{PAPER}.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="{run,table,approach,campaign,report}")
    sub.required = True
    fmt = argparse.RawDescriptionHelpFormatter
    run = sub.add_parser("run", help="run one scenario and print its metrics", description=RUN_DESCRIPTION,
                         formatter_class=fmt)
    builtins = sorted(p.stem for p in (Path(__file__).parent / "scenarios").glob("*.toml"))  # no heavy import
    run.add_argument("scenario", help=f"built-in name ({', '.join(builtins)}) or a scenario TOML path")
    run.add_argument("--mode", default=None, help="perturbation mode: I, II or III (default: the scenario's, else I)")
    run.add_argument("--preset", default=None, metavar="NAME",
                     help=f"parameter preset ({presets}); replaces the scenario's [params] preset, the file's "
                          "other [params] fields still apply on top")
    run.add_argument("--robot", default=None, metavar="NAME",
                     help="run on another robot (a built-in name, a robot spec .toml or a URDF path), from its "
                          "default q0, the task and the obstacles placed relative to its tool point as they are "
                          "to the scenario's robot's")
    run.add_argument("--no-avoidance", action="store_true", help="same law without the perturbation term")
    run.add_argument("--saturation", default=None, help="clip (per joint, the paper) or scale (keep direction)")
    run.add_argument("--robot-response", action="store_true",
                     help="simulate a robot that lags: 2 ms latency, 25 Hz velocity bandwidth, its acceleration limits "
                          "(a scenario's [robot_response] sets them)")
    run.add_argument("--json", type=Path, metavar="PATH", help="write the metrics as one JSON object")
    run.add_argument("--trajectory", type=Path, metavar="PATH.npz", help="write the recorded arrays to an .npz file")
    run.add_argument("--view", action="store_true",
                     help="stream the run to a meshcat viewer on 127.0.0.1 (prints its URL)")
    run.add_argument("--speed", type=_replay_speed, default=1.0,
                     help="replay speed of --view, times real time (default 1)")
    run.add_argument("--zmq-url", default=None, metavar="URL",
                     help="stream to a running meshcat server at this ZMQ address instead of starting one")
    run.add_argument("--html", type=Path, metavar="PATH.html",
                     help="write a self-contained meshcat animation of the run")
    run.add_argument("--plot", type=Path, metavar="PATH.png",
                     help="write joints, speeds, distances and 3D path as a figure (.png, .pdf, .svg, ...)")
    run.add_argument("--capsules", action="store_true",
                     help="with --html, --view or --zmq-url: also draw the people's limb capsules over their meshes")
    table = sub.add_parser("table",
                           help="run both scenarios in the three modes; print Tables 3 and 4 beside the paper's",
                           description=TABLE_DESCRIPTION, formatter_class=fmt)
    table.add_argument("--json", type=Path, metavar="PATH", help="write all metrics as a JSON list")
    _add_approach_parser(sub, fmt, presets)
    _add_campaign_parsers(sub, fmt)
    return parser


def _add_approach_parser(sub, fmt, presets: str) -> None:
    study = sub.add_parser("approach", help="random approaches at the arm: contact and PFL rates per law and band",
                           description=APPROACH_DESCRIPTION, formatter_class=fmt)
    study.add_argument("--seeds", default="0:200", help="seeds first:last, last excluded (default 0:200)")
    study.add_argument("--obstacle", action="append", metavar="KIND[,KIND]",
                       help="obstacle kinds: sphere, spheres3, human-reach, human-walk (default sphere; a comma "
                            "list, or repeat the option)")
    study.add_argument("--law", action="append", metavar="LAW[,LAW]",
                       help=f"laws: none (avoidance off) or a preset ({presets}); default none,paper")
    study.add_argument("--task", action="append", metavar="TASK[,TASK]", help="tasks: hold, moving (default both)")
    study.add_argument("--band", action="append", metavar="BAND[,BAND]",
                       help="speed bands in m/s: 0-0.5, 0.5-1.0, 1.0-1.6, 1.6-2.0 (default all; 0-0.5 draws from "
                            "0.01)")
    study.add_argument("--speed", "--speeds", nargs="+", default=None, metavar="RANGE",
                       help="one speed range instead of the bands: LOW:HIGH (or LOW HIGH) in m/s")
    study.add_argument("--preset", default=None, metavar="NAME",
                       help="one preset, run beside the baseline: the same as --law none,NAME")
    study.add_argument("--modes", default="I,II,III", help="comma-separated modes (default I,II,III)")
    study.add_argument("--aim", default="any", metavar="AIM",
                       help="segments aimed at: any (the shoulder A-B and beyond, default), beyond-shoulder, shoulder")
    study.add_argument("--redraw-base", action="store_true",
                       help="redraw approaches whose path crosses the base's capsule O-A (as the first version of "
                            "the study did; by default they are kept and reported in their own rows)")
    study.add_argument("--lead-time", default="0.5", metavar="S",
                       help="an obstacle of speed v starts at least v*S beyond the arm (default 0.5 s; 0: at "
                            "r_sup + 2 cm, as the first version of the study did)")
    study.add_argument("--no-baseline", action="store_true", help="skip the runs without avoidance (law none)")
    study.add_argument("--robot-response", action="store_true",
                       help="simulate a robot that lags: 2 ms latency, 25 Hz velocity bandwidth, its acceleration "
                            "limits (as run --robot-response)")
    study.add_argument("--json", type=Path, metavar="PATH", help='write every run as JSON: {"runs": [...]}')


def _add_campaign_parsers(sub, fmt) -> None:
    camp = sub.add_parser("campaign", help="run a grid of seeded scenarios on Dask, resumable, results in Parquet",
                          description=CAMPAIGN_DESCRIPTION, formatter_class=fmt)
    camp.add_argument("spec", metavar="SPEC.toml", type=Path, help="the campaign's grid (e.g. campaigns/smoke.toml)")
    camp.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder of the results (created)")
    camp.add_argument("--workers", type=_positive_int, default=None, metavar="N",
                      help="local worker processes (default: the number of cores)")
    camp.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                      help="run on this existing Dask cluster instead of a local one")
    camp.add_argument("--resume", action="store_true", help="continue the campaign in DIR: run what is missing")
    camp.add_argument("--chunk-size", type=_positive_int, default=None, metavar="K",
                      help="scenarios per task and per Parquet file (default: about 8 chunks per worker, at most 32)")
    rep = sub.add_parser("report", help="summary table, plots and an HTML page of a campaign folder",
                         description=REPORT_DESCRIPTION, formatter_class=fmt)
    rep.add_argument("dir", metavar="DIR", type=Path, help="the --out folder of a campaign")
    rep.add_argument("--out", type=Path, default=None, metavar="REPORT",
                     help="folder of the report (default DIR/report)")


def _positive_int(text: str) -> int:
    """argparse type of --workers, --chunk-size: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


# --- output paths, checked before any work ---------------------------------------------------------

def check_output(path: Path | None, option: str, suffixes: tuple[str, ...] = ()) -> None:
    """Refuse an output path that cannot be written, before the run: InputError naming ``option``.

    The target must not be a directory, must end in one of ``suffixes`` (when given; NumPy would
    otherwise append ``.npz`` silently), and its folder must exist and accept a new file (or the
    existing file must open for writing). The probes create and remove a temporary file, or open
    the existing one for appending without writing, so nothing is changed.
    """
    if path is None:
        return
    ends = suffixes[0] if len(suffixes) == 1 else "one of " + ", ".join(suffixes)
    allowed = "a file path" + (f" ending in {ends}" if suffixes else "")
    if path.is_dir():
        raise InputError(option, f"{path} is a directory", allowed)
    if suffixes and path.suffix.lower() not in suffixes:
        raise InputError(option, f"{path} ends in {path.suffix!r}" if path.suffix else f"{path} has no suffix", allowed)
    folder = path.parent
    if not folder.is_dir():
        raise InputError(option, f"folder {folder.resolve()} does not exist", "an existing folder")
    try:
        if path.exists():
            with open(path, "ab"):
                pass
        else:
            with tempfile.NamedTemporaryFile(dir=folder, prefix=".cobot-avoid-probe-"):
                pass
    except OSError as err:
        raise InputError(option, f"{path.resolve()} cannot be written: {err.strerror or err}",
                         "a writable path") from None


def _needs(module: str, option: str, extra: str) -> None:
    if importlib.util.find_spec(module) is None:
        raise InputError(option, f"needs {module}, which is not installed", f"pip install 'cobot_avoidance[{extra}]'")


def _check_run_outputs(args) -> None:
    check_output(args.json, "--json")
    check_output(args.trajectory, "--trajectory", (".npz",))
    check_output(args.html, "--html", (".html",))
    check_output(args.plot, "--plot", PLOT_SUFFIXES)
    if args.plot:
        _needs("matplotlib", "--plot", "plots")
    if args.html or args.view or args.zmq_url:
        _needs("meshcat", "--html" if args.html else ("--view" if args.view else "--zmq-url"), "viewer")
    elif args.capsules:
        raise InputError("--capsules", "draws limb capsules in a viewer output, and none was asked",
                         "use it with --html, --view or --zmq-url")


# --- progress --------------------------------------------------------------------------------------

def _progress(total: int, desc: str, unit: str):
    """A tqdm bar on stderr when stderr is a terminal; disabled (prints nothing) otherwise.

    A terminal that reports a size of zero (a fresh pseudo-terminal) gets an 80 x 24 one: tqdm
    would otherwise draw nothing.
    """
    from tqdm import tqdm

    try:
        columns = os.get_terminal_size(sys.stderr.fileno()).columns
    except (OSError, ValueError, AttributeError):  # not a terminal, or no file descriptor
        columns = 0
    width = {"dynamic_ncols": True} if columns else {"ncols": 80, "nrows": 24}
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, disable=None, leave=False, **width)


# --- approach --------------------------------------------------------------------------------------

def _pair(text: str, kind):
    parts = str(text).split(":")
    if len(parts) != 2:
        return None
    try:
        return kind(parts[0]), kind(parts[1])
    except ValueError:
        return None


def _names(values: list[str] | None, option: str, valid, default: tuple[str, ...]) -> list[str]:
    """The names of a repeatable comma-list option, each one of ``valid``, each once."""
    from .errors import suggest

    if values is None:
        return list(default)
    out: list[str] = []
    for item in (x.strip() for v in values for x in v.split(",")):
        if not item:
            raise InputError(option, "has an empty name", "a comma-separated list: " + ", ".join(valid))
        if item not in valid:
            raise InputError(option, f"unknown value {item!r}", suggest(item, valid))
        if item not in out:
            out.append(item)
    return out


def _bands(args) -> list[tuple[float, float]]:
    """The speed ranges of `approach`: --speed's one range, else the named bands."""
    from .approach import BANDS, MAX_SPEED, MIN_SPEED, check_speeds

    if args.speed is not None:
        if args.band is not None:
            raise InputError("--speed", "cannot be given with --band", "one of them")
        text = ":".join(args.speed)
        speed_text = f"low:high in m/s, {MIN_SPEED:g} <= low <= high <= {MAX_SPEED:g}"
        pair = _pair(text, float)
        if pair is None:
            raise InputError("--speed", f"bad range {text!r}", speed_text)
        try:
            return [check_speeds(pair)]
        except InputError as err:
            raise InputError("--speed", f"bad range {text!r}: {err.problem}", speed_text) from None
    labels = {f"{lo:g}-{hi:g}": (lo, hi) for lo, hi in BANDS}
    allowed = ", ".join(f"{lo:.1f}-{hi:.1f}" for lo, hi in BANDS)
    if args.band is None:
        return list(BANDS)
    out = []
    for item in (x.strip() for v in args.band for x in v.split(",")):
        parts = item.split("-")
        try:
            key = f"{float(parts[0]):g}-{float(parts[1]):g}" if len(parts) == 2 else None
        except ValueError:
            key = None
        if key not in labels:
            raise InputError("--band", f"unknown band {item!r}", f"m/s: {allowed}")
        if labels[key] not in out:
            out.append(labels[key])
    return out


def _laws(args) -> list[str]:
    from .approach import NO_LAW, law_names

    valid = law_names()
    if args.preset is not None:
        if args.law is not None:
            raise InputError("--preset", "cannot be given with --law", "--law none,NAME")
        from .params import Params

        Params.preset(args.preset)  # an unknown name: error on `preset`, as `cobot-avoid run --preset`
        laws = [NO_LAW, args.preset]
    else:
        laws = _names(args.law, "--law", valid, (NO_LAW, "paper"))
    if args.no_baseline:
        laws = [law for law in laws if law != NO_LAW]
    if not laws:
        raise InputError("--law", "leaves no law to run", "a preset besides none, or drop --no-baseline")
    return laws


def _cmd_approach(args) -> int:
    from .approach import AIMS, OBSTACLE_KINDS, TASKS, law_modes, run_study, study_report
    from .controller import Mode
    from .errors import check_number
    from .robot import Robot

    seeds = _pair(args.seeds, int)
    if seeds is None or not 0 <= seeds[0] < seeds[1]:
        raise InputError("--seeds", f"bad range {args.seeds!r}", "first:last integers, 0 <= first < last")
    first, last = seeds
    bands = _bands(args)
    modes = [Mode.parse(m.strip()).value for m in args.modes.split(",") if m.strip()]
    if not modes:
        raise InputError("--modes", "is empty", "e.g. I,II,III")
    laws = _laws(args)
    obstacles = _names(args.obstacle, "--obstacle", OBSTACLE_KINDS, ("sphere",))
    tasks = _names(args.task, "--task", TASKS, TASKS)
    aim = _names([args.aim], "--aim", tuple(AIMS), ())[0]
    try:
        lead = float(args.lead_time)
    except ValueError:
        raise InputError("--lead-time", f"not a number: {args.lead_time!r}", "0 to 10 s") from None
    lead = check_number(lead, "--lead-time", minimum=0.0, maximum=10.0, allowed="0 to 10 s")
    check_output(args.json, "--json")
    robot = Robot.load("ur5")
    robot_model = "scenario"
    if args.robot_response:
        from .response import RobotResponse

        robot_model = RobotResponse()
    per_seed = len(obstacles) * len(tasks) * len(bands) * len(law_modes(laws, modes))
    results = []
    with _progress(last - first, "approaches", "seed") as bar:
        for seed in range(first, last):
            results.extend(run_study([seed], laws, modes, obstacles, tasks, bands, robot, aim=aim,
                                     redraw_base=args.redraw_base, lead_time=lead, robot_model=robot_model))
            bar.update()
    band_text = ", ".join(f"{lo:g}-{hi:g}" for lo, hi in bands)
    print(f"approaches: seeds {first}:{last}, obstacles {','.join(obstacles)}, tasks {','.join(tasks)}, speed bands "
          f"{band_text} m/s, laws {','.join(laws)}, modes {','.join(modes)}, aim {aim}, base-crossing approaches "
          f"{'redrawn' if args.redraw_base else 'kept'}, lead time {lead:g} s"
          f"{', a robot that lags (response.RobotResponse)' if args.robot_response else ''}: {len(results)} runs "
          f"({per_seed} per seed)")
    print(study_report(results))
    if args.json:
        args.json.write_text(json.dumps({"runs": [r.as_row() for r in results]}, indent=1) + "\n")
    return EXIT_OK


def _json_value(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


# --- campaign and report ---------------------------------------------------------------------------

def _cmd_campaign(args) -> int:
    for module in ("distributed", "pyarrow"):
        _needs(module, "campaign", "campaign")
    from .campaign.execute import (Interrupted, check_plan, check_workers, default_workers, execute, local_client,
                                   prepare, remote_client)
    from .campaign.spec import load_spec

    spec, text = load_spec(args.spec)
    if args.scheduler is not None and args.workers is not None:
        raise InputError("--workers", "cannot be given with --scheduler", "the cluster's workers are its own: drop one")
    if not check_plan(spec, args.out, args.resume):
        print(f"campaign {spec.name}: all {len(spec)} scenarios are already in {args.out}")
        return EXIT_OK
    option = "--scheduler" if args.scheduler else "--workers"
    connect = remote_client(args.scheduler) if args.scheduler else local_client(args.workers or default_workers())
    with connect as client:
        threads = check_workers(client, option)
        plan = prepare(spec, text, args.out, args.resume)
        where = args.scheduler or f"{threads} local worker{'s' * (threads != 1)}"
        print(f"campaign {spec.name}: {len(plan.todo)} of {len(spec)} scenarios to run on {where}"
              + (f" ({plan.done_before} already done)" if plan.done_before else ""), flush=True)
        try:
            with _progress(len(plan.todo), "scenarios", "scn") as bar:
                summary = execute(plan, client, workers=threads, chunk_size=args.chunk_size, bar=bar)
        except Interrupted as stop:
            plan.release()
            s = stop.summary
            print(f"interrupted: {s.done_before + s.written} of {s.total} scenarios are in {args.out} "
                  f"({s.chunks} chunks written by this run); continue with: cobot-avoid campaign {args.spec} "
                  f"--out {args.out} --resume", file=sys.stderr)
            return 128 + int(stop.signum)
        plan.release()
    print(f"campaign {spec.name}: {summary.written} scenarios in {summary.elapsed_s:.1f} s "
          f"({summary.rate:.2f} per s on {threads} worker{'s' * (threads != 1)}), {summary.collided} collided; "
          f"{summary.done_before + summary.written} of {summary.total} in {args.out}")
    print(f"next: cobot-avoid report {args.out}")
    return EXIT_OK


def _cmd_report(args) -> int:
    _needs("pyarrow", "report", "campaign")
    _needs("matplotlib", "report", "campaign")
    from .campaign.report import write_report
    from .campaign.store import Store

    store = Store.open(args.dir, "DIR")
    report = write_report(store, args.out)
    print(report.text)
    print("\nwrote " + ", ".join(str(p) for p in report.files))
    return EXIT_OK


# --- run and table ---------------------------------------------------------------------------------

def _run_one(scenario, mode: str | None, avoidance: bool, saturation: str | None, robot_model="scenario",
             robot=None, mesh_steps: str = "all"):
    """Simulate ``scenario`` (on ``robot`` when given, a loaded robot to reuse); returns (trajectory,
    metrics, the parameters used). ``mesh_steps``: see :func:`~cobot_avoidance.simulate.simulate`."""
    from dataclasses import replace

    from .controller import Mode
    from .metrics import compute_metrics
    from .params import SATURATIONS
    from .simulate import simulate

    mode = Mode.parse(mode if mode is not None else scenario.mode).value
    params = scenario.params
    if saturation is not None:
        if saturation not in SATURATIONS:
            raise InputError("--saturation", f"unknown value {saturation!r}", "clip or scale")
        params = replace(params, saturation=saturation)
    traj = simulate(scenario, mode, avoidance, params=params, robot=robot, robot_model=robot_model,
                    mesh_steps=mesh_steps)
    return traj, compute_metrics(traj), params


def _cmd_run(args) -> int:
    from .params import Params
    from .report import run_table
    from .scenarios import load_scenario

    _check_run_outputs(args)
    if args.preset is not None:
        Params.preset(args.preset)  # an unknown name is the option's mistake, not the file's
    scenario = load_scenario(args.scenario, preset=args.preset)
    if args.robot is not None:
        from .scenarios.relocate import on_robot

        scenario = on_robot(scenario, args.robot)
    robot_model = "scenario"
    if args.robot_response:
        from .response import RobotResponse

        robot_model = RobotResponse()
    # the mesh distance of every step only where it is looked at; the metrics are the same either way
    per_step = bool(args.trajectory or args.plot or args.html or args.view or args.zmq_url)
    traj, metrics, params = _run_one(scenario, args.mode, not args.no_avoidance, args.saturation, robot_model,
                                     mesh_steps="all" if per_step else "metrics")
    print(run_table([metrics]))
    if args.json:
        args.json.write_text(json.dumps({k: _json_value(v) for k, v in metrics.as_dict().items()}, indent=2) + "\n")
    if args.trajectory:
        traj.save_npz(args.trajectory)
    _show(args, traj, scenario, params)
    return EXIT_OK


def _show(args, traj, scenario, params) -> None:
    """The optional outputs of `run` that look at the trajectory: --html, --plot, --view/--zmq-url."""
    if args.html:
        from .viewer import record_html

        record_html(traj, args.html, robot=scenario.robot, capsules=args.capsules)
        print(f"wrote {args.html} ({args.html.stat().st_size / 1e6:.1f} MB)")
    if args.plot:
        from .plots import plot_run, save_figure

        save_figure(plot_run(traj, params=params), args.plot)
        print(f"wrote {args.plot}")
    if args.view or args.zmq_url:
        from .viewer import view_run

        view_run(traj, scenario.robot, speed=args.speed, zmq_url=args.zmq_url, interactive=sys.stdin.isatty(),
                 capsules=args.capsules)


def _cmd_table(args) -> int:
    from .report import paper_comparison_table
    from .scenarios import load_scenario

    check_output(args.json, "--json")
    from .response import RobotResponse

    from .robot import Robot

    everything = []
    robots: dict[str, Robot] = {}  # the 12 runs share one robot (and so one mesh judge) per model
    safe = " - safe preset (smooth law, joint limits, simulated robot response)"
    for k, name in enumerate(("fixed-pose", "linear-path")):
        for preset, subtitle, robot_model in (("paper", "", None), ("safe", safe, RobotResponse())):
            scenario = load_scenario(name, preset=preset)
            robot = robots.get(scenario.robot) or robots.setdefault(scenario.robot, Robot.load(scenario.robot))
            rows = []
            with _progress(3, f"{name} {preset}", "run") as bar:
                for mode in ("I", "II", "III"):
                    bar.set_postfix_str(f"mode {mode}")
                    rows.append(_run_one(scenario, mode, True, None, robot_model, robot, mesh_steps="metrics")[1])
                    bar.update()
            everything.extend(rows)
            if k or preset != "paper":
                print()
            print(paper_comparison_table(name, rows, subtitle), flush=True)
    print("\nL: end-effector path length; |qd|, |qdd|: maxima of the joint speed and acceleration norms "
          "(q̈ by finite difference);\ncycle: mean wall time of one controller step (the paper: Matlab, i7 1.8 GHz); "
          "mesh dist: minimum distance obstacle - UR5 collision meshes. The paper preset reproduces the paper "
          "(its robot follows every command exactly);\nthe safe preset runs on a simulated robot that lags "
          "(response.RobotResponse).")
    if args.json:
        rows = [{k: _json_value(v) for k, v in m.as_dict().items()} for m in everything]
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return EXIT_OK


# --- entry point -----------------------------------------------------------------------------------

def _printer(previous):
    """A ``warnings.showwarning`` that prints ours as one ``warning:`` line and passes others on."""
    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, ImplausibleValueWarning):
            print("warning: " + " ".join(str(message).split()), file=sys.stderr)
        else:
            previous(message, category, filename, lineno, file, line)
    return show


def main(argv: list[str] | None = None) -> int:
    with warnings.catch_warnings():
        warnings.simplefilter("always", ImplausibleValueWarning)
        warnings.showwarning = _printer(warnings.showwarning)
        return _main(argv)


def _main(argv: list[str] | None) -> int:
    try:
        try:
            args = _build_parser().parse_args(argv)
        except SystemExit as stop:  # --help, --version
            return stop.code if isinstance(stop.code, int) else EXIT_OK
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "approach":
            return _cmd_approach(args)
        if args.command == "campaign":
            return _cmd_campaign(args)
        if args.command == "report":
            return _cmd_report(args)
        return _cmd_table(args)
    except InputError as err:
        print("error: " + " ".join(str(err).split()), file=sys.stderr)  # always one line
        return EXIT_INPUT
    except OSError as err:  # an output that failed after all (disk full...): the user's to fix
        name = getattr(err, "filename", None) or "file"
        print(f"error: {name}: {err.strerror or err} (a writable path)", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        return 130
    except Exception:  # noqa: BLE001 - a bug of ours, not the user's
        print("internal error (please report):", file=sys.stderr)
        traceback.print_exc()
        return EXIT_INTERNAL


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
