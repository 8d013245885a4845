"""A campaign's report: rates with confidence intervals per cell of the grid, worst cases, plots.

:func:`write_report` reads a campaign folder and writes, in ``DIR/report/`` (or another folder):

* ``summary.txt`` and ``summary.json``: per robot × obstacle × task × law × mode × band, the
  collision rate and the PFL-violation rate with their 95 % Wilson score intervals
  (:func:`~cobot_avoidance.campaign.stats.wilson_interval`), the median task progress and the
  worst clearance with its seed; then the worst cases (smallest minimum distance with avoidance,
  largest PFL excess) with the seeds that reproduce them;
* ``rates.png``: the rates against the obstacle speed (band centres), one line per law and mode,
  with the intervals as error bars;
* ``clearance.png``: histograms of the minimum obstacle - mesh distance per law, one per mode;
* ``index.html``: all of it in one self-contained page (the images inlined as base64 data URIs,
  no external resource).

A PFL rate is computed over the rows that have a verdict (``pfl_violation`` not null); a cell
with none shows ``-``. The report also reads a campaign that is not finished: it says how many of
the grid's scenarios it covers.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import statistics
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from .runners import NO_AVOIDANCE
from .stats import Z95, wilson_interval
from .store import Store

#: Grid axes a cell of the table is made of, in order.
AXES = ("robot", "obstacle", "task", "law", "mode", "band")
#: Worst cases listed.
WORST = 10


@dataclass
class Cell:
    """The rows of one robot × obstacle × task × law × mode × band.

    Rates are fractions (0-1); intervals are 95 % Wilson score intervals; distances in [m].
    """

    robot: str
    obstacle: str
    task: str
    law: str
    mode: str
    band: str
    band_low_mps: float
    band_high_mps: float
    runs: int = 0
    collisions: int = 0
    collision_rate: float = math.nan
    collision_ci: tuple[float, float] = (math.nan, math.nan)
    pfl_runs: int = 0
    pfl_violations: int = 0
    pfl_rate: float | None = None
    pfl_ci: tuple[float, float] | None = None
    task_progress_median: float | None = None
    arm_runs: int = 0
    arm_contacts: int = 0
    arm_rate: float | None = None
    arm_ci: tuple[float, float] | None = None
    min_distance_m: float | None = None
    min_distance_seed: int | None = None
    min_distance_is_bound: bool = False
    seeds: list[int] = field(default_factory=list, repr=False)


def summarize(rows: Sequence[dict[str, Any]], order: dict[str, list[str]] | None = None) -> list[Cell]:
    """One :class:`Cell` per combination of :data:`AXES` present in ``rows``, in the spec's order
    (``order``: axis -> values as listed in the spec; otherwise as first seen)."""
    cells: dict[tuple, Cell] = {}
    for r in rows:
        key = tuple(r[a] for a in AXES)
        cell = cells.get(key)
        if cell is None:
            cell = cells[key] = Cell(**dict(zip(AXES, key)), band_low_mps=r["band_low_mps"],
                                     band_high_mps=r["band_high_mps"])
        cell.runs += 1
        cell.collisions += bool(r["collided"])
        if r.get("pfl_violation") is not None:
            cell.pfl_runs += 1
            cell.pfl_violations += bool(r["pfl_violation"])
        floor, own = r.get("floor_collided"), r.get("self_collided")
        if floor is not None or own is not None:  # the arm into the table or into itself (rows since issue 10)
            cell.arm_runs += 1
            cell.arm_contacts += bool(floor) or bool(own)
        d = r.get("min_mesh_distance_m")
        if d is not None and (cell.min_distance_m is None or d < cell.min_distance_m):
            cell.min_distance_m, cell.min_distance_seed = d, r["seed"]
            cell.min_distance_is_bound = is_bound(r)
        cell.seeds.append(r["seed"])
    progress: dict[tuple, list[float]] = {}
    for r in rows:
        if r.get("task_progress") is not None:
            progress.setdefault(tuple(r[a] for a in AXES), []).append(r["task_progress"])
    for key, cell in cells.items():
        cell.collision_rate = cell.collisions / cell.runs
        cell.collision_ci = wilson_interval(cell.collisions, cell.runs)
        if cell.pfl_runs:
            cell.pfl_rate = cell.pfl_violations / cell.pfl_runs
            cell.pfl_ci = wilson_interval(cell.pfl_violations, cell.pfl_runs)
        if cell.arm_runs:
            cell.arm_rate = cell.arm_contacts / cell.arm_runs
            cell.arm_ci = wilson_interval(cell.arm_contacts, cell.arm_runs)
        if key in progress:
            cell.task_progress_median = statistics.median(progress[key])
    out = list(cells.values())
    if order:
        def rank(c: Cell) -> tuple:
            return tuple(order[a].index(getattr(c, a)) if getattr(c, a) in order.get(a, ()) else len(order.get(a, ()))
                         for a in AXES if a in order)
        out.sort(key=rank)
    return out


def is_bound(row: dict[str, Any]) -> bool:
    """Whether the row's minimum distance is only a lower bound (above its ``mesh_exact_below_m``)."""
    limit, d = row.get("mesh_exact_below_m"), row.get("min_mesh_distance_m")
    return limit is not None and d is not None and d >= limit


def costs(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per law: runs, mean and median wall and CPU time of one scenario on its worker, in [s]."""
    out = []
    for law in dict.fromkeys(r["law"] for r in rows):
        mine = [r for r in rows if r["law"] == law]
        wall = [r["wall_s"] for r in mine if r.get("wall_s") is not None]
        cpu = [r["cpu_s"] for r in mine if r.get("cpu_s") is not None]
        out.append({"law": law, "runs": len(mine),
                    "wall_mean_s": statistics.fmean(wall) if wall else None,
                    "wall_median_s": statistics.median(wall) if wall else None,
                    "cpu_mean_s": statistics.fmean(cpu) if cpu else None,
                    "cpu_median_s": statistics.median(cpu) if cpu else None,
                    "cpu_total_s": sum(cpu) if cpu else None})
    return out


def worst_cases(rows: Sequence[dict[str, Any]], n: int = WORST) -> list[dict[str, Any]]:
    """The ``n`` rows with avoidance with the smallest minimum distance (deepest contact first)."""
    with_avoidance = [r for r in rows if r["law"] != NO_AVOIDANCE and r.get("min_mesh_distance_m") is not None]
    return sorted(with_avoidance, key=lambda r: (r["min_mesh_distance_m"], r["scenario_index"]))[:n]


def worst_pfl(rows: Sequence[dict[str, Any]], n: int = WORST) -> list[dict[str, Any]]:
    """The ``n`` PFL violations with the largest excess of robot speed over the permissible one."""
    bad = [r for r in rows if r.get("pfl_violation")]

    def excess(r: dict[str, Any]) -> float:
        v, p = r.get("robot_speed_at_contact_mps"), r.get("permissible_speed_mps")
        return -math.inf if v is None or p is None else v - p

    return sorted(bad, key=lambda r: (-excess(r), r["scenario_index"]))[:n]


# --- text --------------------------------------------------------------------------------------------

def _pct(x: float | None) -> str:
    return "-" if x is None or x != x else f"{100.0 * x:.1f}"


def _rate(k: int, n: int, ci: tuple[float, float] | None) -> str:
    if not n or ci is None:
        return "-"
    return f"{k}/{n} {_pct(k / n)} % [{_pct(ci[0])}, {_pct(ci[1])}]"


def _cm(x: float | None) -> str:
    return "-" if x is None else f"{100.0 * x:.2f}"


def _varying(cells: Sequence[Cell]) -> list[str]:
    """The axes that take more than one value (the others go in the header)."""
    return [a for a in AXES if len({getattr(c, a) for c in cells}) > 1 or a in ("law", "mode", "band")]


def table_rows(cells: Sequence[Cell]) -> tuple[list[str], list[list[str]]]:
    """Headers and rows of the summary table (text and HTML)."""
    axes = _varying(cells)
    headers = [*axes, "runs", "collisions [95 % CI] %", "PFL violations [95 % CI] %", "table/self [95 % CI] %",
               "task progress (median)", "min distance [cm] (seed)"]
    body = []
    for c in cells:
        body.append([*(str(getattr(c, a)) for a in axes), str(c.runs), _rate(c.collisions, c.runs, c.collision_ci),
                     _rate(c.pfl_violations, c.pfl_runs, c.pfl_ci), _rate(c.arm_contacts, c.arm_runs, c.arm_ci),
                     "-" if c.task_progress_median is None else f"{c.task_progress_median:.3f}",
                     f"{'>=' if c.min_distance_is_bound else ''}{_cm(c.min_distance_m)} ({c.min_distance_seed})"])
    return headers, body


WORST_HEADERS = ("seed", "robot", "obstacle", "task", "law", "mode", "band", "speed [m/s]", "min distance [cm]",
                 "link", "t [s]")


def _worst_row(r: dict[str, Any]) -> list[str]:
    return [str(r["seed"]), r["robot"], r["obstacle"], r["task"], r["law"], r["mode"], r["band"],
            "-" if r.get("speed_mps") is None else f"{r['speed_mps']:.3f}",
            (">=" if is_bound(r) else "") + _cm(r["min_mesh_distance_m"]),
            r.get("hit_link") or "-", "-" if r.get("time_s") is None else f"{r['time_s']:.3f}"]


PFL_HEADERS = ("seed", "robot", "obstacle", "task", "law", "mode", "band", "body region", "robot speed [m/s]",
               "permissible [m/s]")


def _pfl_row(r: dict[str, Any]) -> list[str]:
    def f(x):
        return "-" if x is None else f"{x:.3f}"
    return [str(r["seed"]), r["robot"], r["obstacle"], r["task"], r["law"], r["mode"], r["band"],
            r.get("body_region") or "-", f(r.get("robot_speed_at_contact_mps")), f(r.get("permissible_speed_mps"))]


LEGEND = """\
collisions: runs where the obstacle touched the robot's collision meshes, as collided/runs, percent and
the 95 % Wilson score interval. PFL violations: runs whose contact exceeded the ISO/TS 15066 permissible
speed, over the runs that have a verdict ('-': the obstacle kind does not judge contacts yet).
table/self: runs where the robot's collision meshes went below the table top its base stands on or
touched each other, over the runs that record it ('-': rows written before issue 10's columns); an
obstacle avoided by driving the arm into the table or into itself was not avoided.
task progress: fraction of the end-effector path completed ('-': a hold task has no path).
min distance: the smallest obstacle - mesh distance of the cell (negative: penetration depth) and its
seed; '>=' marks a lower bound (the meshes are queried only near contact, below 1 cm for the sphere
throws; farther, the fitted capsules bound the distance). Law 'none' is avoidance off (mode '-')."""


def header_lines(meta: dict[str, Any], rows: Sequence[dict[str, Any]], cells: Sequence[Cell]) -> list[str]:
    v = meta.get("versions", {})
    fixed = [f"{a} {getattr(cells[0], a)}" for a in AXES if cells and a not in _varying(cells)]
    done = len(rows)
    total = meta.get("scenarios", done)
    lines = [f"campaign {meta.get('name')}: {done} of {total} scenarios"
             + ("" if done == total else " (not finished: resume it with --resume)")
             + (", " + ", ".join(fixed) if fixed else ""),
             f"spec sha256 {str(meta.get('spec_sha256'))[:16]}, cobot_avoidance {v.get('cobot_avoidance')}, "
             f"numpy {v.get('numpy')}, pinocchio {v.get('pinocchio')}, coal {v.get('coal')}, python {v.get('python')}"]
    return lines


def text_report(meta: dict[str, Any], rows: Sequence[dict[str, Any]], cells: Sequence[Cell]) -> str:
    from ..report import format_table

    headers, body = table_rows(cells)
    lines = header_lines(meta, rows, cells) + ["", format_table(headers, body), LEGEND]
    worst = worst_cases(rows)
    if worst:
        lines += ["", "closest approaches with avoidance (deepest contact first):",
                  format_table(WORST_HEADERS, [_worst_row(r) for r in worst])]
    pfl = worst_pfl(rows)
    if pfl:
        lines += ["", "PFL violations, largest excess first:", format_table(PFL_HEADERS, [_pfl_row(r) for r in pfl])]
    lines += ["", "cost of one scenario on its worker:", format_table(*_cost_table(rows))]
    return "\n".join(lines)


def _cost_table(rows: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[str]]]:
    def s(x: float | None) -> str:
        return "-" if x is None else f"{x:.3f}"

    headers = ["law", "runs", "wall mean [s]", "wall median [s]", "CPU mean [s]", "CPU median [s]", "CPU total [s]"]
    return headers, [[c["law"], str(c["runs"]), s(c["wall_mean_s"]), s(c["wall_median_s"]), s(c["cpu_mean_s"]),
                      s(c["cpu_median_s"]), s(c["cpu_total_s"])] for c in costs(rows)]


def json_report(meta: dict[str, Any], rows: Sequence[dict[str, Any]], cells: Sequence[Cell]) -> dict[str, Any]:
    def clean(x: Any) -> Any:
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, (list, tuple)):
            return [clean(v) for v in x]
        if isinstance(x, dict):
            return {k: clean(v) for k, v in x.items()}
        return x

    groups = []
    for c in cells:
        d = asdict(c)
        d.pop("seeds")
        groups.append(d)
    return clean({"campaign": meta.get("name"), "spec_sha256": meta.get("spec_sha256"),
                  "scenarios": meta.get("scenarios"), "done": len(rows), "versions": meta.get("versions"),
                  "interval": f"Wilson score, 95 % (z = {Z95:.6f})", "cells": groups,
                  "worst": [{k: r.get(k) for k in ("scenario_id", "seed", *AXES, "speed_mps", "min_mesh_distance_m",
                                                    "hit_link", "time_s")} for r in worst_cases(rows)],
                  "pfl_worst": [{k: r.get(k) for k in ("scenario_id", "seed", *AXES, "body_region",
                                                        "robot_speed_at_contact_mps", "permissible_speed_mps")}
                                for r in worst_pfl(rows)],
                  "cost": costs(rows)})


# --- plots -------------------------------------------------------------------------------------------

def _series_style(laws: list[str], modes: list[str]):
    colours = ["#444444", "#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2"]
    markers = {"-": "s", "I": "o", "II": "^", "III": "D"}
    lines = {"-": ":", "I": "-", "II": "--", "III": "-."}

    def style(law: str, mode: str) -> dict[str, Any]:
        colour = colours[laws.index(law) % len(colours)] if law in laws else "k"
        return {"color": colour, "marker": markers.get(mode, "o"), "linestyle": lines.get(mode, "-")}

    return style


def plot_rates(cells: Sequence[Cell]):
    """Collision (and PFL-violation) rate against the band centre, per law and mode, with 95 % CIs."""
    from matplotlib.figure import Figure

    panels = list(dict.fromkeys((c.robot, c.obstacle, c.task) for c in cells))
    with_pfl = any(c.pfl_runs for c in cells)
    nrows = 2 if with_pfl else 1
    fig = Figure(figsize=(6.4 * len(panels), 4.2 * nrows), layout="constrained")
    axes = fig.subplots(nrows, len(panels), squeeze=False)
    laws = list(dict.fromkeys(c.law for c in cells))
    modes = list(dict.fromkeys(c.mode for c in cells))
    style = _series_style(laws, modes)
    series = list(dict.fromkeys((c.law, c.mode) for c in cells))
    bands = sorted({(c.band_low_mps, c.band_high_mps) for c in cells})
    width = min(b - a for a, b in bands) if bands else 1.0
    for j, panel in enumerate(panels):
        kinds = [("collision", "collision rate [%]"), ("pfl", "PFL-violation rate [%]")][:nrows]
        for row, (what, label) in enumerate(kinds):
            ax = axes[row][j]
            for s, (law, mode) in enumerate(series):
                pts = [c for c in cells if (c.robot, c.obstacle, c.task, c.law, c.mode) == (*panel, law, mode)]
                xs, ys, lo, hi = [], [], [], []
                for c in sorted(pts, key=lambda c: c.band_low_mps):
                    rate, ci = (c.collision_rate, c.collision_ci) if what == "collision" else (c.pfl_rate, c.pfl_ci)
                    if rate is None or ci is None:
                        continue
                    offset = (s - (len(series) - 1) / 2) * 0.5 * width / max(1, len(series))
                    xs.append(0.5 * (c.band_low_mps + c.band_high_mps) + offset)
                    ys.append(100 * rate)
                    lo.append(100 * max(0.0, rate - ci[0]))  # max: rounding at k = 0 or k = n
                    hi.append(100 * max(0.0, ci[1] - rate))
                if xs:
                    ax.errorbar(xs, ys, yerr=[lo, hi], capsize=3, label=f"{law} {mode}" if mode != "-" else law,
                                **style(law, mode))
            ax.set_xticks([0.5 * (a + b) for a, b in bands], [f"{a:g}-{b:g}" for a, b in bands])
            ax.set_xlabel("obstacle speed band [m/s]")
            ax.set_ylabel(label)
            ax.set_ylim(-3, 103)
            ax.grid(alpha=0.3)
            ax.set_title(f"{panel[0]}, {panel[1]}, {panel[2]} task")
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=8, title="law, mode", title_fontsize=8)
    fig.suptitle("rates with 95 % Wilson intervals")
    return fig


def plot_clearance(rows: Sequence[dict[str, Any]]):
    """Histograms of the minimum obstacle - mesh distance, one panel per law, one curve per mode."""
    from matplotlib.figure import Figure

    laws = list(dict.fromkeys(r["law"] for r in rows))
    modes = list(dict.fromkeys(r["mode"] for r in rows))
    style = _series_style(laws, modes)
    values = [100 * r["min_mesh_distance_m"] for r in rows if r.get("min_mesh_distance_m") is not None]
    lo, hi = (min(values), max(values)) if values else (-1.0, 1.0)
    if hi <= lo:
        lo, hi = lo - 1.0, hi + 1.0
    bins = [lo + (hi - lo) * k / 40 for k in range(41)]
    cols = min(3, len(laws)) or 1
    nrows = math.ceil(len(laws) / cols) or 1
    fig = Figure(figsize=(4.6 * cols, 3.4 * nrows), layout="constrained")
    axes = fig.subplots(nrows, cols, squeeze=False)
    for k, law in enumerate(laws):
        ax = axes[k // cols][k % cols]
        for mode in modes:
            d = [100 * r["min_mesh_distance_m"] for r in rows if r["law"] == law and r["mode"] == mode
                 and r.get("min_mesh_distance_m") is not None]
            if d:
                st = style(law, mode)
                ax.hist(d, bins=bins, histtype="step", linewidth=2.2 if mode in ("-", "I") else 1.4,
                        color=st["color"], linestyle=st["linestyle"],
                        label=f"mode {mode} ({len(d)})" if mode != "-" else f"avoidance off ({len(d)})")
        ax.axvline(0.0, color="k", linewidth=0.8)
        limits = {r["mesh_exact_below_m"] for r in rows if r["law"] == law and r.get("mesh_exact_below_m") is not None}
        if limits:
            edge = 100 * min(limits)
            ax.axvspan(edge, hi, color="0.85", zorder=0, label=f">= {edge:g} cm: lower bounds")
        ax.set_title(f"law {law}")
        ax.set_xlabel("min distance obstacle - meshes [cm] (< 0: contact)")
        ax.set_ylabel("runs")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for k in range(len(laws), nrows * cols):
        axes[k // cols][k % cols].set_visible(False)
    fig.suptitle("clearance: minimum distance per run")
    return fig


def _png(fig, path: Path) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    data = buf.getvalue()
    path.write_bytes(data)
    return data


# --- html --------------------------------------------------------------------------------------------

def _html_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def html_page(meta: dict[str, Any], rows, cells, images: dict[str, bytes]) -> str:
    """One page, no external resource: inline CSS, images as data URIs."""
    headers, body = table_rows(cells)
    parts = [f"<h1>campaign {html.escape(str(meta.get('name')))}</h1>"]
    parts += [f"<p>{html.escape(line)}</p>" for line in header_lines(meta, rows, cells)]
    parts += ["<h2>rates</h2>", _html_table(headers, body), f"<pre>{html.escape(LEGEND)}</pre>"]
    for title, data in images.items():
        uri = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
        parts += [f"<h2>{html.escape(title)}</h2>", f'<img alt="{html.escape(title)}" src="{uri}">']
    worst = worst_cases(rows)
    if worst:
        parts += ["<h2>closest approaches with avoidance</h2>",
                  _html_table(WORST_HEADERS, [_worst_row(r) for r in worst])]
    pfl = worst_pfl(rows)
    if pfl:
        parts += ["<h2>PFL violations</h2>", _html_table(PFL_HEADERS, [_pfl_row(r) for r in pfl])]
    parts += ["<h2>cost of one scenario</h2>", _html_table(*_cost_table(rows))]
    style = ("body{font-family:sans-serif;margin:2em;max-width:110em}table{border-collapse:collapse;font-size:0.85em}"
             "td,th{border:1px solid #ccc;padding:0.2em 0.5em;text-align:right}th{background:#eee}"
             "img{max-width:100%}pre{font-size:0.85em}")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>campaign {html.escape(str(meta.get('name')))}</title><style>{style}</style></head>"
            "<body>" + "\n".join(parts) + "</body></html>\n")


# --- all of it ---------------------------------------------------------------------------------------

@dataclass
class Report:
    """What :func:`write_report` wrote (paths) and the text it printed."""

    text: str
    files: list[Path]


def write_report(store: Store, out: Path | None = None) -> Report:
    """Write the report of the campaign in ``store`` to ``out`` (default ``DIR/report``)."""
    out = Path(out) if out is not None else store.root / "report"
    out.mkdir(parents=True, exist_ok=True)
    meta = store.meta()
    rows = store.read_rows()
    spec = meta.get("spec", {})
    order = {a: spec.get(a + "s", []) for a in ("robot", "obstacle", "task", "law", "mode")}
    order["mode"] = ["-", *order["mode"]]
    order["band"] = [f"{a:g}-{b:g}" for a, b in spec.get("bands", [])]
    cells = summarize(rows, order)
    text = text_report(meta, rows, cells) if rows else "\n".join([
        f"campaign {meta.get('name')}: 0 of {meta.get('scenarios')} scenarios done"])
    files = [out / "summary.txt", out / "summary.json"]
    files[0].write_text(text + "\n")
    files[1].write_text(json.dumps(json_report(meta, rows, cells), indent=1) + "\n")
    images: dict[str, bytes] = {}
    if rows:
        images["rates against speed"] = _png(plot_rates(cells), out / "rates.png")
        images["clearance"] = _png(plot_clearance(rows), out / "clearance.png")
        files += [out / "rates.png", out / "clearance.png"]
    page = out / "index.html"
    page.write_text(html_page(meta, rows, cells, images), encoding="utf-8")
    files.append(page)
    return Report(text, files)
