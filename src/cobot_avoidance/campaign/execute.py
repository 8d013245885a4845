"""Running a campaign: chunks of scenarios as Dask tasks, on a local cluster or an existing one.

* :func:`local_client`: a ``distributed.LocalCluster`` of N worker *processes* with one thread
  each (the simulation holds the GIL), every server bound to 127.0.0.1, no dashboard;
* :func:`remote_client`: a ``distributed.Client`` connected to a running scheduler;
* :func:`execute`: the same code for both (``client=None`` runs in this process, serially: the
  reference a distributed run is compared with). Each finished chunk is written at once
  (:meth:`~cobot_avoidance.campaign.store.Store.write_chunk`); on Ctrl-C or SIGTERM the pending
  tasks are cancelled and :class:`Interrupted` is raised, the chunks written so far staying valid
  (a chunk being written when the signal comes is finished and counted first).

Rows do not depend on where or in which chunk a scenario ran: each is a function of its
:class:`~cobot_avoidance.campaign.spec.Case` alone (and of the code's versions, checked on every
worker before the first task), except the timings ``wall_s`` and ``cpu_s``.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import signal
import time
import uuid
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import InputError
from .schema import arrow_schema
from .spec import CampaignSpec
from .store import RESULT_VERSIONS, Store, code_versions, version_mismatch

#: Largest chunk, in scenarios: at about 1 s each, a crash loses at most this many seconds of work
#: per worker.
MAX_CHUNK = 32
#: Chunks per worker when the size is chosen automatically: enough to balance the load.
CHUNKS_PER_WORKER = 8


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM stopped the campaign; the chunks written are valid.

    Attributes:
        signum: The signal (``signal.SIGINT`` or ``signal.SIGTERM``).
        summary: What was done.
    """

    def __init__(self, signum: int, summary: "Summary"):
        super().__init__(signum)
        self.signum = signum
        self.summary = summary


@dataclass
class Plan:
    """What a run has to do.

    Attributes:
        spec: The campaign.
        store: Its folder.
        todo: Scenario indices still to run, in grid order.
        done_before: Scenarios already in the folder (a resume).
        lock_fd: The descriptor holding the folder's lock (:meth:`Store.lock`); :meth:`release`
            closes it.
    """

    spec: CampaignSpec
    store: Store
    todo: list[int]
    done_before: int = 0
    lock_fd: int | None = None

    def release(self) -> None:
        """Let another process run this campaign's folder."""
        if self.lock_fd is not None:
            os.close(self.lock_fd)
            self.lock_fd = None


@dataclass
class Summary:
    """Outcome of :func:`execute`.

    Attributes:
        total: Scenarios in the grid.
        done_before: Already done before this run.
        written: Written by this run.
        chunks: Chunk files written by this run.
        collided: Collisions among the rows written by this run.
        avoiding, avoiding_collided: Rows of this run with avoidance on (law other than "none"),
            and their collisions.
        elapsed_s: Wall time of the execution, in [s].
        workers: Worker threads used (1 for the in-process run).
    """

    total: int
    done_before: int
    written: int = 0
    chunks: int = 0
    collided: int = 0
    avoiding: int = 0
    avoiding_collided: int = 0
    elapsed_s: float = 0.0
    workers: int = 1

    @property
    def rate(self) -> float:
        """Scenarios per second of this run."""
        return self.written / self.elapsed_s if self.elapsed_s > 0 else math.nan


def check_plan(spec: CampaignSpec, out: Path, resume: bool) -> int:
    """The refusals of :func:`prepare`, without creating anything (before a cluster is started);
    returns the number of scenarios left to run."""
    if not resume:
        Store.check_new(out)
        return len(spec)
    store = Store.open(out, "--resume")
    store.check_resume(spec, code_versions())
    return len(spec) - len(store.done_indices())


def prepare(spec: CampaignSpec, text: str, out: Path, resume: bool) -> Plan:
    """Create the folder (or check it for a resume) and list the scenarios to run."""
    versions = code_versions()
    if resume:
        store = Store.open(out, "--resume")
        fd = store.lock()
        store.check_resume(spec, versions)
        done = store.done_indices()
    else:
        store = Store.create(out, spec, text, versions)
        fd = store.lock()
        done = set()
    todo = [i for i in range(len(spec)) if i not in done]
    return Plan(spec, store, todo, len(done), fd)


def run_chunk(spec: CampaignSpec, indices: Sequence[int]) -> list[dict[str, Any]]:
    """Run the scenarios ``indices`` of ``spec`` (on a worker); their rows, in order."""
    from .. import __version__
    from .runners import runner

    rows = []
    sha = spec.sha256
    for index in indices:
        case = spec.case(index)
        t0, c0 = time.perf_counter(), time.thread_time()
        try:
            row = dict(runner(case.obstacle)(case))
        except Exception as err:  # name the scenario: the traceback alone comes from a worker
            raise RuntimeError(f"scenario {case.scenario_id} (index {case.index}) failed: "
                               f"{type(err).__name__}: {err}") from err
        row.update(scenario_index=case.index, scenario_id=case.scenario_id, robot=case.robot, obstacle=case.obstacle,
                   task=case.task, law=case.law, mode=case.mode, band=case.band_label, band_low_mps=case.band[0],
                   band_high_mps=case.band[1], seed=case.seed, spec_sha256=sha, cobot_avoidance_version=__version__,
                   wall_s=time.perf_counter() - t0, cpu_s=time.thread_time() - c0)
        rows.append(row)
    return rows


def chunks_of(todo: Sequence[int], workers: int, size: int | None = None) -> list[list[int]]:
    """``todo`` cut in chunks of ``size`` scenarios (default: about :data:`CHUNKS_PER_WORKER` per
    worker, at most :data:`MAX_CHUNK`)."""
    if size is None:
        size = max(1, min(MAX_CHUNK, math.ceil(len(todo) / (CHUNKS_PER_WORKER * max(1, workers)))))
    return [list(todo[i:i + size]) for i in range(0, len(todo), size)]


# --- clusters --------------------------------------------------------------------------------------

def default_workers() -> int:
    """The number of cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def local_client(workers: int) -> Iterator[Any]:
    """A Client of a new LocalCluster: ``workers`` processes of one thread, on 127.0.0.1 only.

    The scheduler, the nannies and the workers listen on 127.0.0.1 (``host``). Dask starts an HTTP
    server (health and metrics routes) in the scheduler and in each worker even without a
    dashboard, on every interface unless told otherwise (distributed 2023.1 does so for the
    workers): both are put on 127.0.0.1 at a free port, the scheduler's dashboard off (a worker's
    would need bokeh, and would be on 127.0.0.1 too). Nothing listens on another interface
    (tests/test_campaign.py checks the sockets).
    """
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0", worker_dashboard_address="127.0.0.1:0",
                           scheduler_kwargs={"dashboard": False},
                           silence_logs=logging.ERROR)
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


@contextlib.contextmanager
def remote_client(address: str, timeout_s: float = 10.0) -> Iterator[Any]:
    """A Client connected to the scheduler at ``address`` (InputError on ``--scheduler`` if none answers)."""
    from distributed import Client

    if "://" not in address or not address.split("://", 1)[1]:
        raise InputError("--scheduler", f"bad address {address!r}", "tcp://HOST:PORT, as `dask scheduler` prints it")
    try:
        client = Client(address, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError) as err:
        raise InputError("--scheduler", f"no scheduler answers at {address} ({err.__class__.__name__})",
                         "the address a running `dask scheduler` prints, e.g. tcp://127.0.0.1:8786") from None
    try:
        yield client
    finally:
        client.close()


def worker_threads(client: Any) -> int:
    """Threads of all the workers the scheduler knows."""
    return sum(client.nthreads().values())


def check_workers(client: Any, option: str = "--scheduler", wait_s: float = 30.0) -> int:
    """Wait for at least one worker, check that every worker runs our versions; their threads.

    InputError naming ``option`` when no worker comes within ``wait_s`` or one has other versions
    of :data:`~cobot_avoidance.campaign.store.RESULT_VERSIONS` (its rows would differ).
    """
    try:
        client.wait_for_workers(1, timeout=wait_s)
    except TimeoutError:
        raise InputError(option, f"the scheduler has no worker after {wait_s:g} s",
                         "start one: dask worker tcp://HOST:PORT --nthreads 1") from None
    ours = code_versions()
    try:
        theirs = client.run(code_versions)
    except ImportError as err:
        raise InputError(option, f"a worker cannot import cobot_avoidance ({err})",
                         "install the same cobot_avoidance on every worker") from None
    for address, versions in sorted(theirs.items()):
        mismatch = version_mismatch(ours, versions)
        if mismatch:
            raise InputError(option, f"worker {address} has {mismatch} here",
                             "the same " + ", ".join(RESULT_VERSIONS) + " on every worker")
    return worker_threads(client)


# --- signals -------------------------------------------------------------------------------------

@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[list[int]]:
    """Inside, SIGTERM raises KeyboardInterrupt like Ctrl-C; yields a list that records the signal."""
    seen: list[int] = []

    def on_term(signum, frame):
        seen.append(signum)
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, on_term)
    except ValueError:  # not the main thread: no handler, SIGTERM keeps its default
        yield seen
        return
    try:
        yield seen
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def signals_held(seen: list[int]) -> Iterator[None]:
    """Inside, Ctrl-C and SIGTERM wait: they raise KeyboardInterrupt on exit (recorded in ``seen``), so what
    the block does (write a chunk and count it) is done whole. A signal ignored or left at its default
    stays so; outside the main thread nothing changes."""
    held: list[int] = []

    def hold(signum, frame):
        held.append(signum)

    previous: dict[int, Any] = {}
    try:
        for signum in (signal.SIGINT, signal.SIGTERM):
            handler = signal.getsignal(signum)
            if callable(handler):  # a Python handler: default_int_handler, sigterm_as_interrupt's
                previous[signum] = signal.signal(signum, hold)
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    if held:
        seen.append(held[0])
        raise KeyboardInterrupt


# --- execution -------------------------------------------------------------------------------------

def execute(plan: Plan, client: Any = None, *, workers: int = 1, chunk_size: int | None = None,
            bar: Any = None) -> Summary:
    """Run ``plan`` on ``client`` (None: in this process), writing each chunk when it finishes.

    Args:
        plan: From :func:`prepare`.
        client: A ``distributed.Client``, or None for the serial in-process run.
        workers: Worker threads (to size the chunks).
        chunk_size: Scenarios per chunk (default: :func:`chunks_of`).
        bar: A tqdm-like progress bar (``update``, ``set_postfix_str``), or None.

    Raises:
        Interrupted: On Ctrl-C or SIGTERM, after cancelling the pending tasks.
    """
    spec, store = plan.spec, plan.store
    schema = arrow_schema(spec.obstacles, metadata={"spec_sha256": spec.sha256})
    summary = Summary(len(spec), plan.done_before, workers=workers if client is not None else 1)
    chunks = chunks_of(plan.todo, workers, chunk_size)
    t0 = time.perf_counter()

    def finished(rows: list[dict[str, Any]]) -> None:
        with signals_held(seen):  # a chunk on disk is a chunk counted: the interrupt message tells the truth
            record(rows)

    def record(rows: list[dict[str, Any]]) -> None:
        from .schema import to_table

        store.write_chunk(to_table(rows, schema))
        summary.chunks += 1
        summary.written += len(rows)
        for r in rows:
            summary.collided += bool(r.get("collided"))
            if r["law"] != "none":
                summary.avoiding += 1
                summary.avoiding_collided += bool(r.get("collided"))
        summary.elapsed_s = time.perf_counter() - t0
        if bar is not None:
            bar.set_postfix_str(_postfix(summary), refresh=False)
            bar.update(len(rows))

    with sigterm_as_interrupt() as seen:
        try:
            if client is None:
                for chunk in chunks:
                    finished(run_chunk(spec, chunk))
            else:
                _distributed(client, spec, chunks, finished)
        except KeyboardInterrupt:
            summary.elapsed_s = time.perf_counter() - t0
            raise Interrupted(seen[0] if seen else signal.SIGINT, summary) from None
    summary.elapsed_s = time.perf_counter() - t0
    return summary


def _distributed(client: Any, spec: CampaignSpec, chunks: list[list[int]], finished) -> None:
    from distributed import as_completed

    if not chunks:
        return
    token = uuid.uuid4().hex[:12]
    keys = [f"cobot-campaign-{token}-{k}" for k in range(len(chunks))]
    futures = client.map(run_chunk, [spec] * len(chunks), chunks, key=keys, pure=False)
    try:
        for future in as_completed(futures):
            rows = future.result()
            future.release()
            finished(rows)
    except BaseException:
        client.cancel(futures, force=True)
        raise


def _postfix(s: Summary) -> str:
    text = f"collided {s.collided}/{s.written}"
    if s.avoiding and s.avoiding < s.written:
        pct = 100.0 * s.avoiding_collided / s.avoiding
        text += f", with avoidance {s.avoiding_collided}/{s.avoiding} ({pct:.1f} %)"
    elif s.written:
        text += f" ({100.0 * s.collided / s.written:.1f} %)"
    return text
