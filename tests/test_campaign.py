"""Campaigns: the spec's validation, the grid, the Wilson interval, the store, serial vs distributed
execution (a real `dask scheduler` and two `dask worker` processes on 127.0.0.1), interruption and
resume, the local cluster's addresses, the progress bar and the report's files.

The simulated scenarios are short on purpose (2-3 m/s throws at dt = 4 ms, about 0.1 s each): the
tests are about the campaign machinery, not the safety figures.
"""

from __future__ import annotations

import base64
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cobot_avoidance.cli import main
from cobot_avoidance.errors import InputError

ON_CI = os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")  # as in conftest.py
if not ON_CI:  # under CI (.ci/run installs the dev extras) a missing package is a failure, not a skip
    pytest.importorskip("distributed")
    pytest.importorskip("pyarrow")

from cobot_avoidance.campaign import execute as ex  # noqa: E402
from cobot_avoidance.campaign import runners  # noqa: E402
from cobot_avoidance.campaign.spec import parse_spec, spec_from_dict  # noqa: E402
from cobot_avoidance.campaign.stats import wilson_interval  # noqa: E402
from cobot_avoidance.campaign.store import Store  # noqa: E402
from terminal import read_terminal  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "campaigns" / "smoke.toml"

#: 10 seeds x (none + paper I + safe I) = 30 scenarios of about 0.1 s.
TINY = """\
name = "tiny"
laws = ["none", "paper", "safe"]
modes = ["I"]
bands = [[2.0, 3.0]]   # m/s: fast throws, short runs
seeds = [0, 10]
[options]
dt = 0.004
"""


def _env() -> dict[str, str]:
    """The environment of a subprocess that imports this checkout's cobot_avoidance."""
    src = str(Path(__import__("cobot_avoidance").__file__).resolve().parents[1])
    return {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "cobot_avoidance.cli", *args]


#: Runs ``python ARGS...`` in place of itself (same pid) with SIGINT at its default first, so that Python
#: installs its Ctrl-C handler as it does under a terminal. A process started as ``cmd &`` by a
#: non-interactive shell (a script, a CI step, a tool's shell) has SIGINT ignored; Python keeps an ignored
#: SIGINT ignored and every child inherits it: the CLI started by the test would then never see the
#: interrupt and run to its end (exit 0).
WITH_CTRL_C = ("import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_DFL); "
               "os.execv(sys.executable, [sys.executable, *sys.argv[1:]])")


def _sigint_caught(pid: int) -> bool:
    """Whether process ``pid`` has a handler for SIGINT (Linux: the SigCgt mask in /proc/PID/status)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (signal.SIGINT - 1) & 1)
    raise AssertionError(f"no SigCgt in /proc/{pid}/status")


def _rows(folder: Path) -> list[dict]:
    """The rows of a campaign folder without the timings (the only columns allowed to differ between runs)."""
    rows = Store(folder).read_rows()
    for r in rows:
        assert r.pop("wall_s") > 0 and r.pop("cpu_s") > 0
    return rows


def _spec_error(text: str) -> str:
    with pytest.raises(InputError) as info:
        parse_spec(text)
    return str(info.value)


# --- the spec ------------------------------------------------------------------------------------------

BASE = {"name": "t", "laws": ["paper"], "bands": [[0.1, 0.5]], "seeds": [0, 2]}


@pytest.mark.parametrize(("change", "field", "words"), [
    ({"lawz": ["paper"]}, "lawz", "did you mean 'laws'"),
    ({"laws": ["saef"]}, "laws[0]", "did you mean 'safe'"),
    ({"laws": []}, "laws", "is empty"),
    ({"laws": ["paper", "paper"]}, "laws[1]", "listed twice"),
    ({"modes": ["IV"]}, "modes[0]", "unknown mode"),
    ({"robots": ["ur6"]}, "robots[0]", "did you mean 'ur5'"),
    ({"obstacles": ["sphear"]}, "obstacles[0]", "did you mean 'sphere'"),
    ({"tasks": ["mooving"]}, "tasks[0]", "did you mean 'moving'"),
    ({"bands": [[0.001, 0.5]]}, "bands[0]", "out of range"),
    ({"bands": [[0.5, 0.1]]}, "bands[0]", "out of range"),
    ({"bands": [[0.1, 0.5], [0.1, 0.5]]}, "bands[1]", "listed twice"),
    ({"bands": [0.1, 0.5]}, "bands[0]", "pair"),
    ({"seeds": [3, 3]}, "seeds", "bad range"),
    ({"seeds": [[0, 5], [4, 8]]}, "seeds[1]", "overlaps"),
    ({"seeds": [0.5, 2]}, "seeds", "integers"),
    ({"seeds": [0, 10_000_000]}, "seeds", "at most 10,000,000"),
    ({"options": {"dtt": 0.002}}, "options.dtt", "did you mean 'dt'"),
    ({"options": {"dt": 0.5}}, "options.dt", "out of range"),
    ({"name": ""}, "name", "non-empty"),
])
def test_a_bad_spec_names_its_field(change, field, words):
    with pytest.raises(InputError) as info:
        spec_from_dict({**BASE, **change})
    assert info.value.field == field and words in str(info.value), str(info.value)


@pytest.mark.parametrize("missing", ["name", "laws", "bands", "seeds"])
def test_a_required_key_missing_is_named(missing):
    with pytest.raises(InputError) as info:
        spec_from_dict({k: v for k, v in BASE.items() if k != missing})
    assert info.value.field == missing and "is missing" in str(info.value)


def test_the_cli_prints_a_spec_error_as_one_line_and_exits_2(tmp_path, capfd):
    spec = tmp_path / "bad.toml"
    spec.write_text(TINY.replace("laws =", "lawz ="))
    assert main(["campaign", str(spec), "--out", str(tmp_path / "out")]) == 2
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: lawz: unknown key (did you mean 'laws'?"), err
    assert not (tmp_path / "out").exists()  # refused before anything is created
    spec.write_text("name = [")
    assert main(["campaign", str(spec), "--out", str(tmp_path / "out")]) == 2
    assert capfd.readouterr().err.startswith("error: bad.toml: is not valid TOML")
    assert main(["campaign", str(tmp_path / "none.toml"), "--out", str(tmp_path / "out")]) == 2
    assert capfd.readouterr().err.startswith("error: SPEC: no such file")


@pytest.mark.parametrize(("args", "field"), [
    (["--workers", "0"], "arguments"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "--workers"),
    (["--scheduler", "127.0.0.1:8786"], "--scheduler"),
    (["--chunk-size", "x"], "arguments"),
])
def test_bad_options_are_refused_before_any_work(tmp_path, capfd, args, field):
    spec = tmp_path / "tiny.toml"
    spec.write_text(TINY)
    assert main(["campaign", str(spec), "--out", str(tmp_path / "out"), *args]) == 2
    err = capfd.readouterr().err
    assert err.startswith(f"error: {field}:") and err.count("\n") == 1, err


def test_laws_come_from_the_presets_at_run_time(monkeypatch):
    from cobot_avoidance import params

    monkeypatch.setitem(params.PRESETS, "slow", {"v_rep": 1.0})
    spec = spec_from_dict({**BASE, "laws": ["none", "slow"]})
    assert spec.laws == ("none", "slow")
    assert runners.law_params("slow")[0].v_rep == 1.0 and runners.law_params("none")[1] is False


def test_a_registered_obstacle_kind_brings_its_tasks_options_and_columns(monkeypatch):
    """What the lead's "human-reach" runner will need: registered in RUNNERS, nothing else changed."""
    from cobot_avoidance.campaign.schema import column_names

    def fake(case):
        return {"collided": case.seed % 2 == 1, "min_mesh_distance_m": 0.01 * case.seed, "body_region": "hand",
                "reach_arm": "left"}

    kind = runners.Runner(fake, tasks=("hold", "moving"),
                          options={"reach_speed": runners.Option(lambda v, f: float(v), 1.0, "m/s")},
                          columns={"reach_arm": "string"})
    monkeypatch.setitem(runners.RUNNERS, "human-reach", kind)
    spec = spec_from_dict({**BASE, "modes": ["I"], "obstacles": ["human-reach"], "tasks": ["hold", "moving"],
                           "options": {"reach_speed": 2}})
    assert spec.case(0).options == {"reach_speed": 2.0}
    assert "reach_arm" in column_names(spec.obstacles)
    rows = ex.run_chunk(spec, range(len(spec)))
    assert [r["task"] for r in rows] == ["hold", "moving"] * 2 and rows[3]["collided"] is True
    monkeypatch.setitem(runners.RUNNERS, "still", runners.Runner(fake, tasks=("hold",)))
    with pytest.raises(InputError) as info:  # a task one of the kinds does not implement
        spec_from_dict({**BASE, "obstacles": ["still", "human-reach"], "tasks": ["moving"]})
    assert info.value.field == "tasks[0]" and "'still' has no task 'moving'" in str(info.value)


# --- the grid ------------------------------------------------------------------------------------------

def test_the_grid_is_the_product_of_its_axes_with_one_run_without_avoidance_per_throw():
    spec = spec_from_dict({"name": "g", "robots": ["ur5", "ur5-paper"], "laws": ["none", "paper", "safe"],
                           "modes": ["I", "III"], "bands": [[0.1, 0.5], [0.5, 1.0]], "seeds": [[0, 2], [10, 11]]})
    # hand count: 3 seeds x 2 bands x 2 robots x (1 without avoidance + 2 laws x 2 modes)
    assert len(spec) == 3 * 2 * 2 * 5
    cases = [spec.case(i) for i in range(len(spec))]
    expected = {(robot, law, mode, band, seed)
                for robot in ("ur5", "ur5-paper") for band in ((0.1, 0.5), (0.5, 1.0)) for seed in (0, 1, 10)
                for law, mode in [("none", "-"), ("paper", "I"), ("paper", "III"), ("safe", "I"), ("safe", "III")]}
    assert {(c.robot, c.law, c.mode, c.band, c.seed) for c in cases} == expected
    assert len({c.scenario_id for c in cases}) == len(cases)
    assert [c.seed for c in cases[:20]] == [0] * 20 and cases[-1].seed == 10  # seeds vary slowest
    assert [(c.law, c.mode) for c in cases[:5]] == [("none", "-"), ("paper", "I"), ("paper", "III"),
                                                    ("safe", "I"), ("safe", "III")]
    assert cases[0].scenario_id == "ur5/sphere/hold/none/-/0.1-0.5/0"
    with pytest.raises(IndexError):
        spec.case(len(spec))


def test_the_spec_identity_ignores_layout_but_not_content():
    a = parse_spec(TINY)
    b = parse_spec("# a comment\n" + TINY.replace("seeds = [0, 10]", "seeds=[0,10]"))
    c = parse_spec(TINY.replace("seeds = [0, 10]", "seeds = [0, 11]"))
    assert a.sha256 == b.sha256 != c.sha256


# --- the Wilson interval -------------------------------------------------------------------------------

def test_wilson_interval_by_hand():
    # 0/10, z = 1.959964: z² = 3.841459, 1 + z²/n = 1.3841459,
    # centre = (0 + 3.841459/20) / 1.3841459 = 0.192073 / 1.3841459 = 0.138767,
    # half = 1.959964 / 1.3841459 * sqrt(0 + 3.841459/400) = 1.416010 * 0.0979982 = 0.138767
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.277533, abs=2e-6)
    # 1/4: p = 0.25, 1 + z²/4 = 1.9603647, centre = (0.25 + 3.841459/8) / 1.9603647 = 0.7301824 / 1.9603647
    # = 0.372473, half = 1.959964 / 1.9603647 * sqrt(0.1875/4 + 3.841459/64) = 0.999796 * sqrt(0.1068978)
    # = 0.999796 * 0.326952 = 0.326885: [0.045588, 0.699358]
    lo, hi = wilson_interval(1, 4)
    assert lo == pytest.approx(0.045588, abs=2e-6) and hi == pytest.approx(0.699358, abs=2e-6)


@pytest.mark.parametrize(("k", "n", "lo", "hi"), [(81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605),
                                                  (0, 20, 0.0, 0.1611), (1, 29, 0.0061, 0.1718)])
def test_wilson_interval_matches_newcombe_1998(k, n, lo, hi):
    """The published examples of Newcombe, Statistics in Medicine 17 (1998), Table II, method 3."""
    got = wilson_interval(k, n)
    assert got[0] == pytest.approx(lo, abs=5e-5) and got[1] == pytest.approx(hi, abs=5e-5)


def test_wilson_interval_is_symmetric_and_undefined_without_runs():
    lo, hi = wilson_interval(3, 17)
    lo2, hi2 = wilson_interval(14, 17)
    assert lo == pytest.approx(1 - hi2) and hi == pytest.approx(1 - lo2)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))
    with pytest.raises(ValueError):
        wilson_interval(5, 4)


# --- schema and store ----------------------------------------------------------------------------------

def _row(index: int, collided: bool = False, **more) -> dict:
    """A row with the required columns."""
    return {"scenario_index": index, "scenario_id": f"s{index}", "robot": "ur5", "obstacle": "sphere",
            "task": "hold", "law": "paper", "mode": "I", "band": "2-3", "seed": index, "collided": collided,
            "min_mesh_distance_m": 0.1, **more}


def test_rows_are_typed_and_what_a_runner_does_not_produce_is_null():
    import pyarrow as pa

    from cobot_avoidance.campaign.schema import arrow_schema, to_table

    schema = arrow_schema(["sphere"])
    table = to_table([_row(0, True, min_mesh_distance_m=-0.01)], schema)
    assert table.schema.field("pfl_violation").type == pa.bool_()
    assert table.schema.field("permissible_speed_mps").type == pa.float64()
    row = table.to_pylist()[0]
    assert row["pfl_violation"] is None and row["body_region"] is None and row["collided"] is True
    assert row["min_mesh_distance_m"] == -0.01
    with pytest.raises(RuntimeError, match="not columns"):
        to_table([_row(0, colided=True)], schema)
    with pytest.raises(RuntimeError, match="has no collided"):
        to_table([{**_row(0), "collided": None}], schema)


def test_chunks_are_written_atomically_and_numbered_on(tmp_path):
    from cobot_avoidance.campaign.schema import arrow_schema, to_table

    spec = parse_spec(TINY)
    store = Store.create(tmp_path / "c", spec, TINY, {"numpy": "x"})
    schema = arrow_schema(spec.obstacles)
    store.write_chunk(to_table([_row(3)], schema))
    (store.results / ".chunk-000002.parquet.tmp").write_bytes(b"half a file")  # a crash during a write
    reopened = Store.open(tmp_path / "c")
    os.close(reopened.lock())  # the next run holds the folder: the leftover goes
    assert [p.name for p in reopened.results.iterdir()] == ["chunk-000001.parquet"]
    reopened.write_chunk(to_table([_row(1, True)], schema))
    assert [p.name for p in reopened.chunk_files()] == ["chunk-000001.parquet", "chunk-000002.parquet"]
    assert reopened.done_indices() == {1, 3}
    assert [r["scenario_id"] for r in reopened.read_rows()] == ["s1", "s3"]  # sorted by scenario_index
    assert (tmp_path / "c" / "spec.toml").read_text() == TINY
    with pytest.raises(InputError, match="already holds a campaign"):
        Store.create(tmp_path / "c", spec, TINY, {})


def test_sigterm_raises_keyboard_interrupt_inside_the_execution():
    with pytest.raises(KeyboardInterrupt), ex.sigterm_as_interrupt() as seen:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
    assert seen == [signal.SIGTERM]
    assert signal.getsignal(signal.SIGTERM) is not None  # restored


def test_a_chunk_written_when_ctrl_c_comes_is_counted(tmp_path, monkeypatch):
    """Ctrl-C right after a chunk's file is in place (before the run has counted it): the chunk is counted,
    so that the interrupt's summary (the CLI's 'interrupted: N of M scenarios are in DIR') matches the
    folder."""
    spec = parse_spec(TINY)
    write = Store.write_chunk
    calls = []

    def write_then_ctrl_c(store, table):
        path = write(store, table)
        calls.append(path)
        if len(calls) == 2:
            signal.raise_signal(signal.SIGINT)  # the handler runs here, in this thread, before the return
        return path

    monkeypatch.setattr(Store, "write_chunk", write_then_ctrl_c)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # Python's own, even if pytest's is not
    try:
        with pytest.raises(ex.Interrupted) as info:
            ex.execute(ex.prepare(spec, TINY, tmp_path / "run", resume=False), None, chunk_size=2)
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    finally:
        signal.signal(signal.SIGINT, previous)
    on_disk = Store(tmp_path / "run").read_rows()
    assert len(calls) == 2 and len(on_disk) == 4  # two chunks of two, nothing after the Ctrl-C
    assert info.value.signum == signal.SIGINT
    assert (info.value.summary.chunks, info.value.summary.written) == (2, 4)


# --- execution: serial reference, local cluster, remote cluster, interrupt, resume ---------------------

@pytest.fixture(scope="module")
def tiny_spec(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("spec") / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def serial(tmp_path_factory) -> tuple[Path, list[dict]]:
    """The tiny campaign run in this process, one scenario after another: the reference."""
    out = tmp_path_factory.mktemp("serial") / "run"
    spec = parse_spec(TINY)
    summary = ex.execute(ex.prepare(spec, TINY, out, resume=False), None, chunk_size=4)
    assert summary.written == len(spec) == 30 and summary.chunks == 8
    return out, _rows(out)


def test_the_serial_reference_is_the_approach_study(serial):
    """Independent of the campaign code: the same throw through approach.py directly."""
    from dataclasses import replace

    from cobot_avoidance.approach import approach_scenario, run_approach
    from cobot_avoidance.params import Params
    from cobot_avoidance.robot import Robot

    rows = serial[1]
    robot = Robot.load("ur5")
    ap = approach_scenario(7, (2.0, 3.0), robot, Params.preset("safe"), dt=0.004)
    res = run_approach(ap, "I", True, robot)
    row = next(r for r in rows if r["seed"] == 7 and r["law"] == "safe")
    assert (row["collided"], row["min_mesh_distance_m"], row["hit_link"], row["speed_mps"]) == \
        (res.collided, res.min_mesh_distance_m, res.hit_link, ap.speed)
    assert (row["pfl_violation"], row["task_progress"]) == (res.pfl_violation, res.task_progress)
    base = replace(run_approach(approach_scenario(7, (2.0, 3.0), robot, Params(), dt=0.004), "I", False, robot))
    row = next(r for r in rows if r["seed"] == 7 and r["law"] == "none")
    assert row["mode"] == "-" and row["min_mesh_distance_m"] == base.min_mesh_distance_m
    # the contact judge and the task progress of the metrics reach every row (the hold task: progress 1)
    assert all(r["pfl_violation"] is not None and r["task_progress"] is not None for r in rows)
    assert [r["scenario_index"] for r in rows] == list(range(30))


def _listening(pids: list[int]) -> list[tuple[int, str, int]]:
    import psutil

    out = []
    for pid in pids:
        for conn in psutil.Process(pid).net_connections(kind="inet"):
            if conn.status == psutil.CONN_LISTEN:
                out.append((pid, conn.laddr.ip, conn.laddr.port))
    return out


def test_the_local_cluster_listens_on_127_0_0_1_only_and_gives_the_serial_rows(tmp_path, serial):
    import psutil

    spec = parse_spec(TINY)
    with ex.local_client(2) as client:
        cluster = client.cluster
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        assert client.nthreads() and all(a.startswith("tcp://127.0.0.1:") for a in client.nthreads())
        assert sorted(client.nthreads().values()) == [1, 1]  # two processes of one thread
        me = psutil.Process()
        sockets = _listening([me.pid, *(p.pid for p in me.children(recursive=True))])
        assert sockets and all(ip == "127.0.0.1" for _, ip, _ in sockets), sockets
        threads = ex.check_workers(client)
        summary = ex.execute(ex.prepare(spec, TINY, tmp_path / "local", False), client, workers=threads)
    assert summary.written == 30 and threads == 2
    assert _rows(tmp_path / "local") == serial[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(predicate, timeout: float, what: str) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            raise TimeoutError(what)
        time.sleep(0.05)


@pytest.fixture(scope="module")
def dask_cluster():
    """A `dask scheduler` and two `dask worker` processes (one thread each) on 127.0.0.1; stopped on exit."""
    from distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs: list[subprocess.Popen] = []
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "stdin": subprocess.DEVNULL, "env": _env()}
    try:
        # --dashboard-address: without it Dask's HTTP server listens on 0.0.0.0 even with --no-dashboard
        local = ["--host", "127.0.0.1", "--dashboard-address", "127.0.0.1:0", "--no-dashboard"]
        procs.append(subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--port", str(port), *local],
                                      **quiet))

        def up() -> bool:
            with socket.socket() as s:
                return s.connect_ex(("127.0.0.1", port)) == 0

        _wait(up, 60, "the scheduler did not start")
        for k in range(2):
            procs.append(subprocess.Popen([sys.executable, "-m", "dask", "worker", address, *local, "--nthreads", "1",
                                           "--no-nanny", "--name", f"w{k}"], **quiet))
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            assert sorted(client.nthreads().values()) == [1, 1]
        sockets = _listening([p.pid for p in procs])
        assert len(sockets) >= 4 and all(ip == "127.0.0.1" for _, ip, _ in sockets), sockets
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_a_campaign_on_an_existing_cluster_equals_the_serial_run(dask_cluster, tiny_spec, tmp_path, serial):
    out = tmp_path / "remote"
    proc = subprocess.run(_cli("campaign", str(tiny_spec), "--out", str(out), "--scheduler", dask_cluster,
                               "--chunk-size", "3"), capture_output=True, text=True, env=_env(), timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""  # not a terminal: no progress bar, no log lines
    assert "30 scenarios in" in proc.stdout and f"on {dask_cluster}" in proc.stdout
    assert len(Store(out).chunk_files()) == 10
    assert _rows(out) == serial[1]
    meta = json.loads((out / "meta.json").read_text())
    assert meta["scenarios"] == 30 and meta["spec_sha256"] == parse_spec(TINY).sha256
    assert set(meta["versions"]) >= {"cobot_avoidance", "numpy", "pinocchio", "coal", "dask", "python"}
    assert (out / "spec.toml").read_text() == TINY


def test_an_interrupted_campaign_resumes_to_the_serial_rows(dask_cluster, tiny_spec, tmp_path, serial):
    out = tmp_path / "interrupted"
    # WITH_CTRL_C: whatever SIGINT's disposition in this process (ignored when pytest was started as `cmd &`)
    cli = [sys.executable, "-c", WITH_CTRL_C, *_cli("campaign", str(tiny_spec), "--out", str(out), "--scheduler",
                                                    dask_cluster, "--chunk-size", "1")[1:]]
    proc = subprocess.Popen(cli, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
    try:
        _wait(lambda: len(list((out / "results").glob("chunk-*.parquet"))) >= 2 or proc.poll() is not None, 120,
              "no chunk written")
        assert proc.poll() is None and _sigint_caught(proc.pid), "the CLI does not catch Ctrl-C"
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, (stdout, stderr)
    assert stderr.startswith("interrupted: ") and "--resume" in stderr and "Traceback" not in stderr, stderr
    partial = _rows(out)
    assert 2 <= len(partial) < 30
    reference = {r["scenario_index"]: r for r in serial[1]}
    assert all(r == reference[r["scenario_index"]] for r in partial)  # every chunk written is whole and right

    # a different spec is refused; the same one resumes
    other = tmp_path / "other.toml"
    other.write_text(TINY.replace("seeds = [0, 10]", "seeds = [0, 12]"))
    refused = subprocess.run(_cli("campaign", str(other), "--out", str(out), "--resume", "--scheduler", dask_cluster),
                             capture_output=True, text=True, env=_env(), timeout=120)
    assert refused.returncode == 2 and refused.stderr.startswith("error: --resume: SPEC differs") \
        and "seeds" in refused.stderr, refused.stderr
    again = subprocess.run(_cli("campaign", str(tiny_spec), "--out", str(out), "--scheduler", dask_cluster),
                           capture_output=True, text=True, env=_env(), timeout=120)
    assert again.returncode == 2 and "already holds a campaign" in again.stderr
    resumed = subprocess.run(_cli("campaign", str(tiny_spec), "--out", str(out), "--resume", "--scheduler",
                                  dask_cluster), capture_output=True, text=True, env=_env(), timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert f"{30 - len(partial)} of 30 scenarios to run" in resumed.stdout
    rows = _rows(out)
    assert rows == serial[1]  # row for row, no scenario twice
    done = subprocess.run(_cli("campaign", str(tiny_spec), "--out", str(out), "--resume", "--scheduler",
                               dask_cluster), capture_output=True, text=True, env=_env(), timeout=120)
    assert done.returncode == 0 and "all 30 scenarios are already in" in done.stdout


def test_resume_without_a_campaign_is_refused(tmp_path, tiny_spec, capfd):
    assert main(["campaign", str(tiny_spec), "--out", str(tmp_path / "nothing"), "--resume"]) == 2
    assert capfd.readouterr().err.startswith("error: --resume: ")


def test_progress_is_shown_on_a_terminal(tmp_path, tiny_spec, serial):
    """The CLI with a local cluster of one worker, its stderr a pseudo-terminal: a tqdm bar with the
    collisions in its postfix; the rows again equal the serial ones."""
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 160, 0, 0))
    out = tmp_path / "tty"
    proc = subprocess.Popen(_cli("campaign", str(tiny_spec), "--out", str(out), "--workers", "1", "--chunk-size", "5"),
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave, env=_env())
    os.close(slave)
    seen = read_terminal(master)
    stdout = proc.stdout.read().decode()
    assert proc.wait(timeout=300) == 0, seen
    os.close(master)
    text = seen.decode(errors="replace")
    assert "scenarios" in text and "30/30" in text and re.search(r"collided \d+/\d+, with avoidance \d+/20", text), text
    assert "scn/s" in text or "s/scn" in text  # the rate
    assert "on 1 local worker" in stdout
    assert _rows(out) == serial[1]


# --- the report ----------------------------------------------------------------------------------------

def test_the_report_counts_the_rows_and_writes_a_self_contained_page(serial, tmp_path, capfd):
    folder, rows = serial
    target = tmp_path / "report"
    assert main(["report", str(folder), "--out", str(target)]) == 0
    out = capfd.readouterr().out
    for name in ("summary.txt", "summary.json", "rates.png", "clearance.png", "index.html"):
        assert (target / name).is_file() and (target / name).stat().st_size > 0, name
    # the rates, counted here from the rows
    summary = json.loads((target / "summary.json").read_text())
    for law in ("none", "paper", "safe"):
        mine = [r for r in rows if r["law"] == law]
        k = sum(r["collided"] for r in mine)
        cell = next(c for c in summary["cells"] if c["law"] == law)
        assert (cell["runs"], cell["collisions"]) == (len(mine), k)
        assert cell["collision_ci"] == pytest.approx(list(wilson_interval(k, len(mine))))
        assert f"{k}/{len(mine)} " in out
        worst = min(mine, key=lambda r: r["min_mesh_distance_m"])
        assert cell["min_distance_m"] == worst["min_mesh_distance_m"] and cell["min_distance_seed"] == worst["seed"]
        arm = sum(bool(r["floor_collided"]) or bool(r["self_collided"]) for r in mine)  # the table or itself
        assert (cell["arm_runs"], cell["arm_contacts"]) == (len(mine), arm)
        assert cell["arm_ci"] == pytest.approx(list(wilson_interval(arm, len(mine))))
    deepest = min(r["min_mesh_distance_m"] for r in rows if r["law"] != "none")
    assert summary["worst"][0]["min_mesh_distance_m"] == deepest
    assert "campaign tiny: 30 of 30 scenarios" in out and "table/self [95 % CI] %" in out
    page = (target / "index.html").read_text()
    sources = re.findall(r'(?:src|href)\s*=\s*"([^"]*)"', page)
    assert len(sources) == 2 and all(s.startswith("data:image/png;base64,") for s in sources)
    assert all(base64.b64decode(s.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n" for s in sources)
    assert not re.search(r"<(link|script)\b|url\(|https?://", page)
    assert (target / "rates.png").read_bytes() == base64.b64decode(sources[0].split(",", 1)[1])


def test_the_report_of_a_folder_without_a_campaign_is_refused(tmp_path, capfd):
    assert main(["report", str(tmp_path)]) == 2
    assert capfd.readouterr().err.startswith("error: DIR: ")


def test_the_smoke_campaign_is_valid_and_about_40_scenarios():
    from cobot_avoidance.campaign.spec import load_spec

    spec, text = load_spec(SMOKE)
    assert len(spec) == 40 and spec.name == "smoke"
    for name in sorted((REPO / "campaigns").glob("*.toml")):  # every shipped spec validates
        load_spec(name)


def test_a_failing_runner_names_its_scenario(monkeypatch):
    def broken(case):
        raise ValueError("no such joint")

    monkeypatch.setitem(runners.RUNNERS, "broken", runners.Runner(broken))
    spec = spec_from_dict({**BASE, "obstacles": ["broken"], "modes": ["I"]})
    with pytest.raises(RuntimeError, match=r"scenario ur5/broken/hold/paper/I/0.1-0.5/1 \(index 1\) failed: "
                                           r"ValueError: no such joint"):
        ex.run_chunk(spec, [1])


def test_a_missing_campaign_extra_is_reported_before_the_run(tmp_path, tiny_spec, capfd, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "distributed" else real(name, *a))
    assert main(["campaign", str(tiny_spec), "--out", str(tmp_path / "out")]) == 2
    err = capfd.readouterr().err
    assert err.startswith("error: campaign: needs distributed") and "cobot_avoidance[campaign]" in err
    assert not (tmp_path / "out").exists()


def test_a_second_process_on_the_same_folder_is_refused(tmp_path):
    spec = parse_spec(TINY)
    plan = ex.prepare(spec, TINY, tmp_path / "c", resume=False)
    holder = subprocess.run([sys.executable, "-c", "import fcntl, os, sys; fd = os.open(sys.argv[1], os.O_RDWR); "
                             "fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)", str(tmp_path / "c" / ".lock")],
                            capture_output=True, text=True)
    assert holder.returncode != 0 and "BlockingIOError" in holder.stderr  # the lock is held by this process
    with pytest.raises(InputError, match="being written by another campaign process"):
        Store(tmp_path / "c").lock()  # flock locks are per open file: a second open conflicts here too
    plan.release()
    again = ex.prepare(spec, TINY, tmp_path / "c", resume=True)
    assert len(again.todo) == 30
    again.release()


def test_fields_the_approach_result_gains_flow_into_the_row(monkeypatch):
    """When approach.py's result gets issue 9's contact fields, the sphere rows carry them unchanged."""
    from dataclasses import dataclass

    from cobot_avoidance import approach

    real = approach.run_approach

    @dataclass(frozen=True)
    class WithContact:
        seed: int
        mode: str
        collided: bool
        min_mesh_distance_m: float
        hit_link: str
        pfl_violation: bool
        task_progress: float

    def run(ap, mode, avoidance, robot):
        r = real(ap, mode, avoidance, robot)
        return WithContact(r.seed, r.mode, r.collided, r.min_mesh_distance_m, r.hit_link, True, 0.25)

    monkeypatch.setattr(approach, "run_approach", run)
    spec = parse_spec(TINY)
    row = ex.run_chunk(spec, [1])[0]
    assert row["pfl_violation"] is True and row["task_progress"] == 0.25 and row["law"] == "paper"


def test_the_summary_counts_the_arm_into_the_table_or_itself_and_dashes_rows_without_it():
    """summarize(): the table/self column over the rows that record it, by hand; rows written before the
    columns existed give '-' rather than 0 %."""
    from cobot_avoidance.campaign.report import summarize, table_rows

    def row(seed, floor, own, law="safe"):
        return {"robot": "ur5", "obstacle": "sphere", "task": "hold", "law": law, "mode": "I", "band": "0-0.5",
                "band_low_mps": 0.0, "band_high_mps": 0.5, "seed": seed, "collided": False,
                "min_mesh_distance_m": 0.05, "floor_collided": floor, "self_collided": own}

    rows = [row(0, False, False), row(1, True, False), row(2, False, True), row(3, True, True),
            row(4, None, None, law="paper"), row(5, None, None, law="paper")]
    safe, paper = summarize(rows)
    assert (safe.arm_runs, safe.arm_contacts, safe.arm_rate) == (4, 3, 0.75)
    assert safe.arm_ci == pytest.approx(wilson_interval(3, 4))
    assert (paper.arm_runs, paper.arm_contacts, paper.arm_rate) == (0, 0, None)
    headers, body = table_rows([safe, paper])
    col = headers.index("table/self [95 % CI] %")
    assert body[0][col].startswith("3/4 75.0 %") and body[1][col] == "-"
