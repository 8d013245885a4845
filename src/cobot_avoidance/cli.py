"""``cobot-avoid``: run the paper's scenarios from the command line.

Exit status: 0 on success, 2 on bad input (one line ``error: <field>: <what> (<allowed>)``),
1 on an internal error. This module parses, dispatches and prints; the work is in the library.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import traceback
from pathlib import Path

from .errors import InputError

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT = 0, 1, 2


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
    parser = _Parser(prog="cobot-avoid", description="Adaptive obstacle avoidance for UR-class cobots (Scalera et al. 2021).")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    sub.required = True
    run = sub.add_parser("run", help="run one scenario and print its metrics")
    run.add_argument("scenario", help="built-in name (fixed-pose, linear-path) or a scenario TOML path")
    run.add_argument("--mode", default=None, help="perturbation mode: I, II or III (default: the scenario's, else I)")
    run.add_argument("--no-avoidance", action="store_true", help="same law without the perturbation term")
    run.add_argument("--saturation", default=None, help="clip (per joint, the paper) or scale (keep direction)")
    run.add_argument("--json", type=Path, help="write the metrics as one JSON object")
    run.add_argument("--trajectory", type=Path, help="write the recorded arrays to an .npz file")
    run.add_argument("--view", action="store_true", help="stream the run to a meshcat viewer on 127.0.0.1 (prints its URL)")
    run.add_argument("--speed", type=_replay_speed, default=1.0, help="replay speed of --view, times real time (default 1)")
    run.add_argument("--zmq-url", default=None, metavar="URL",
                     help="stream to a running meshcat server at this ZMQ address instead of starting one")
    run.add_argument("--html", type=Path, metavar="PATH", help="write a self-contained meshcat animation of the run")
    run.add_argument("--plot", type=Path, metavar="PATH.png", help="write joints, speeds, distances and 3D path as a figure")
    table = sub.add_parser("table", help="run both scenarios in the three modes; print Tables 3 and 4 beside the paper's")
    table.add_argument("--json", type=Path, help="write all metrics as a JSON list")
    study = sub.add_parser("approach", help="randomized approaches (issue 5): collision rates with and without avoidance")
    study.add_argument("--seeds", default="0:200", help="seeds first:last, last excluded (default 0:200)")
    study.add_argument("--speed", default="0.1:0.5", help="obstacle speed range low:high in m/s (default 0.1:0.5)")
    study.add_argument("--preset", default="paper", help="parameter preset: paper (default) or safe")
    study.add_argument("--modes", default="I,II,III", help="comma-separated modes (default I,II,III)")
    study.add_argument("--no-baseline", action="store_true", help="skip the runs without avoidance")
    study.add_argument("--json", type=Path, help="write every run as a JSON list")
    return parser


def _range(text: str, name: str, kind, allowed: str):
    parts = str(text).split(":")
    try:
        lo, hi = (kind(x) for x in parts) if len(parts) == 2 else (None, None)
    except ValueError:
        lo = hi = None
    if lo is None or not (lo <= hi if kind is float else lo < hi) or (kind is float and not 0.0 < lo <= hi <= 10.0) \
            or (kind is int and lo < 0):
        raise InputError(name, f"bad range {text!r}", allowed)
    return lo, hi


def _cmd_approach(args) -> int:
    from dataclasses import asdict

    from .approach import run_batch, study_report
    from .controller import Mode
    from .params import Params

    first, last = _range(args.seeds, "--seeds", int, "first:last integers, 0 <= first < last")
    speeds = _range(args.speed, "--speed", float, "low:high in m/s, 0 < low <= high <= 10")
    modes = [Mode.parse(m.strip()).value for m in args.modes.split(",") if m.strip()]
    if not modes:
        raise InputError("--modes", "is empty", "e.g. I,II,III")
    params = Params.preset(args.preset)
    results = run_batch(range(first, last), speeds, modes, params, baseline=not args.no_baseline)
    print(f"approaches: seeds {first}:{last}, speed {speeds[0]:g}-{speeds[1]:g} m/s, preset {args.preset}")
    print(study_report(results))
    if args.json:
        args.json.write_text(json.dumps([{k: _json_value(v) for k, v in asdict(r).items()} for r in results],
                                        indent=1) + "\n")
    return EXIT_OK


def _json_value(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _run_one(scenario_name: str, mode: str | None, avoidance: bool, saturation: str | None):
    from dataclasses import replace

    from .controller import Mode
    from .metrics import compute_metrics
    from .params import SATURATIONS
    from .scenarios import load_scenario
    from .simulate import simulate

    scenario = load_scenario(scenario_name)
    mode = Mode.parse(mode if mode is not None else scenario.mode).value
    params = scenario.params
    if saturation is not None:
        if saturation not in SATURATIONS:
            raise InputError("--saturation", f"unknown value {saturation!r}", "clip or scale")
        params = replace(params, saturation=saturation)
    traj = simulate(scenario, mode, avoidance, params=params)
    return traj, compute_metrics(traj)


def _cmd_run(args) -> int:
    from .report import run_table

    traj, metrics = _run_one(args.scenario, args.mode, not args.no_avoidance, args.saturation)
    print(run_table([metrics]))
    if args.json:
        args.json.write_text(json.dumps({k: _json_value(v) for k, v in metrics.as_dict().items()}, indent=2) + "\n")
    if args.trajectory:
        traj.save_npz(args.trajectory)
    _show(args, traj)
    return EXIT_OK


def _show(args, traj) -> None:
    """The optional outputs of `run` that look at the trajectory: --html, --plot, --view/--zmq-url."""
    if not (args.html or args.plot or args.view or args.zmq_url):
        return
    from .scenarios import load_scenario

    scenario = load_scenario(args.scenario)
    if args.html:
        from .viewer import record_html

        record_html(traj, args.html, robot=scenario.robot)
        print(f"wrote {args.html} ({args.html.stat().st_size / 1e6:.1f} MB)")
    if args.plot:
        from .plots import plot_run, save_figure

        save_figure(plot_run(traj, params=scenario.params), args.plot)
        print(f"wrote {args.plot}")
    if args.view or args.zmq_url:
        from .viewer import view_run

        view_run(traj, scenario.robot, speed=args.speed, zmq_url=args.zmq_url, interactive=sys.stdin.isatty())


def _cmd_table(args) -> int:
    from .report import paper_comparison_table

    everything = []
    for k, scenario in enumerate(("fixed-pose", "linear-path")):
        rows = [_run_one(scenario, mode, True, None)[1] for mode in ("I", "II", "III")]
        everything.extend(rows)
        if k:
            print()
        print(paper_comparison_table(scenario, rows))
    print("\nL: end-effector path length; |qd|, |qdd|: maxima of the joint speed and acceleration norms "
          "(q̈ by finite difference);\ncycle: mean wall time of one controller step (the paper: Matlab, i7 1.8 GHz); "
          "mesh dist: minimum distance obstacle - UR5 collision meshes.")
    if args.json:
        args.json.write_text(json.dumps([{k: _json_value(v) for k, v in m.as_dict().items()} for m in everything], indent=2) + "\n")
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    try:
        args = _build_parser().parse_args(argv)
        if args.command == "run":
            return _cmd_run(args)
        if args.command == "approach":
            return _cmd_approach(args)
        return _cmd_table(args)
    except InputError as err:
        print("error: " + " ".join(str(err).split()), file=sys.stderr)  # always one line
        return EXIT_INPUT
    except OSError as err:  # unwritable output path and the like: the user's to fix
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
