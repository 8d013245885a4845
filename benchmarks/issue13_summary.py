"""The issue-13 rows of a benchmark JSON (``--benchmark-json``): the cloud step and the commands' wall
times, with their targets (reported, never asserted).

Usage: ``python benchmarks/issue13_summary.py bench.json``
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

CLOUD_TARGET_US = 2000.0  # one step with 100 000 points: median <= 2 ms


def rows_of(path: Path) -> list[dict]:
    data = json.loads(path.read_text())
    return [b["extra_info"] for b in data.get("benchmarks", [])
            if b.get("extra_info", {}).get("kind") in ("cloud-build", "cloud-step", "cli")]


def format_rows(rows: list[dict]) -> str:
    out = [f"{'case':34s} {'median':>10s} {'min':>10s} {'cpu':>9s} {'rounds':>6s} {'load':>5s}  target      result"]
    for r in rows:
        if r["kind"] == "cloud-build":  # no target: what a new frame's Obstacles.from_points costs
            out.append(f"{r['case']:34s} {r['median_us'] / 1e3:8.3f}ms {r['min_us'] / 1e3:8.3f}ms {'-':>9s} "
                       f"{r.get('rounds', 0):6d} {r.get('loadavg_1min', float('nan')):5.2f}  -")
            continue
        if r["kind"] == "cloud-step":
            med, low, target = r["median_us"] / 1e3, r["min_us"] / 1e3, CLOUD_TARGET_US / 1e3
            unit, cpu = "ms", "-"
        else:
            med, low, target, unit = r["wall_median_s"], r["wall_min_s"], r["target_s"], "s"
            cpu = f"{r['cpu_median_s']:.3f} s" if r.get("cpu_median_s") is not None else "-"
        verdict = "pass" if med <= target else "FAIL"
        out.append(f"{r['case']:34s} {med:8.3f}{unit:>2s} {low:8.3f}{unit:>2s} {cpu:>9s} {r.get('rounds', 0):6d} "
                   f"{r.get('loadavg_1min', float('nan')):5.2f}  <= {target:g} {unit:3s} {verdict}")
    return "\n".join(out)


if __name__ == "__main__":
    print(format_rows(rows_of(Path(sys.argv[1]))))
