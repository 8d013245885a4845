"""A campaign's folder: the spec as given, the versions, and the results in Parquet chunks.

::

    DIR/spec.toml                 the spec file, byte for byte
    DIR/meta.json                 the normalized spec, its SHA-256, the grid size, the versions
    DIR/results/chunk-000001.parquet, chunk-000002.parquet, ...
    DIR/.lock                     held (flock) by the process running the campaign

Each chunk holds the rows of the scenarios of one finished task. It is written under a temporary
name, flushed to disk and renamed (:func:`os.replace`, atomic on POSIX), so a crash or an
interrupt leaves only whole chunks; a leftover temporary file is removed by the next run, once it
holds the folder's lock (:meth:`Store.lock`). A resume reads the ``scenario_index`` column of the
chunks to know what is done.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import json
import os
import platform
import sys
from pathlib import Path
from typing import Any

from ..errors import InputError
from .spec import CampaignSpec, parse_spec

FORMAT = 1
#: Versions that change the rows: a resume under other versions of these is refused.
RESULT_VERSIONS = ("cobot_avoidance", "numpy", "pinocchio", "coal")


def code_versions() -> dict[str, str]:
    """Versions of what runs the scenarios (and what schedules and stores them), and the platform."""
    from importlib import metadata

    from .. import __version__

    def dist(name: str) -> str:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return "not installed"

    import numpy
    import pinocchio

    return {"cobot_avoidance": __version__, "numpy": numpy.__version__, "pinocchio": pinocchio.__version__,
            "coal": dist("coal"), "dask": dist("dask"), "distributed": dist("distributed"),
            "pyarrow": dist("pyarrow"), "python": platform.python_version(),
            "platform": f"{sys.platform}-{platform.machine()}"}


def version_mismatch(ours: dict[str, str], theirs: dict[str, str]) -> str | None:
    """The first of :data:`RESULT_VERSIONS` that differs, as ``"numpy 2.3.0 vs 2.4.6"``, else None."""
    for key in RESULT_VERSIONS:
        if ours.get(key) != theirs.get(key):
            return f"{key} {theirs.get(key)} vs {ours.get(key)}"
    return None


class Store:
    """The folder of one campaign (see the module docstring)."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.results = self.root / "results"
        self._next_seq: int | None = None  # number of the next chunk file, read once from the folder

    # -- creation and opening ---------------------------------------------------------------------------
    @property
    def meta_path(self) -> Path:
        return self.root / "meta.json"

    @property
    def spec_path(self) -> Path:
        return self.root / "spec.toml"

    def exists(self) -> bool:
        return self.meta_path.is_file()

    @classmethod
    def check_new(cls, root: Path) -> "Store":
        """Refuse (InputError on ``--out``) a folder that cannot hold a new campaign."""
        store = cls(root)
        if root.exists() and not root.is_dir():
            raise InputError("--out", f"{root} is a file", "a folder (created if missing)")
        if store.exists() or (store.results.is_dir() and any(store.results.iterdir())):
            raise InputError("--out", f"{root} already holds a campaign",
                             "--resume to continue it, or another --out folder")
        if not root.parent.is_dir():
            raise InputError("--out", f"folder {root.parent.resolve()} does not exist", "an existing parent folder")
        if not os.access(root if root.is_dir() else root.parent, os.W_OK):
            raise InputError("--out", f"{root.resolve()} cannot be written", "a writable folder")
        return store

    @classmethod
    def create(cls, root: Path, spec: CampaignSpec, text: str, versions: dict[str, str]) -> "Store":
        """A new campaign folder; refused (InputError on ``--out``) when ``root`` already holds one."""
        store = cls.check_new(root)
        store.results.mkdir(parents=True, exist_ok=True)
        _write_atomic(store.spec_path, text.encode("utf-8"))
        meta = {"format": FORMAT, "name": spec.name, "spec_sha256": spec.sha256, "scenarios": len(spec),
                "spec": spec.as_dict(), "versions": versions,
                "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")}
        _write_atomic(store.meta_path, (json.dumps(meta, indent=1) + "\n").encode())
        return store

    @classmethod
    def open(cls, root: Path, option: str = "DIR") -> "Store":
        """An existing campaign folder (InputError naming ``option`` if there is none)."""
        store = cls(root)
        if not store.exists():
            raise InputError(option, f"{root} holds no campaign (no meta.json)",
                             "the --out folder of a `cobot-avoid campaign` run")
        return store

    def meta(self) -> dict[str, Any]:
        return json.loads(self.meta_path.read_text())

    def spec(self) -> CampaignSpec:
        """The spec the campaign was started with (as stored in spec.toml)."""
        return parse_spec(self.spec_path.read_text(encoding="utf-8"), "spec.toml")

    def check_resume(self, spec: CampaignSpec, versions: dict[str, str]) -> None:
        """Refuse (InputError on ``--resume``) a spec or versions other than the stored ones."""
        meta = self.meta()
        if meta.get("spec_sha256") != spec.sha256:
            stored, given = meta.get("spec", {}), spec.as_dict()
            diff = next((k for k in given if stored.get(k) != given[k]), "spec")
            raise InputError("--resume", f"SPEC differs from the campaign in {self.root} ({diff}: "
                             f"{json.dumps(stored.get(diff))} there, {json.dumps(given.get(diff))} here)",
                             "the same spec, or a new --out folder")
        mismatch = version_mismatch(versions, meta.get("versions", {}))
        if mismatch:
            raise InputError("--resume", f"the campaign in {self.root} was run with {mismatch} here",
                             "the same versions (rows would differ), or a new --out folder")
        other = self.column_mismatch(spec)
        if other:  # written by other code under the same version number (its rows would differ too)
            raise InputError("--resume", f"the campaign in {self.root} has other columns than this code writes "
                             f"({other})", "a new --out folder")

    def column_mismatch(self, spec: CampaignSpec) -> str | None:
        """How the columns of the first chunk differ from the ones this code writes for ``spec``
        (``None``: the same, or no chunk yet)."""
        import pyarrow.parquet as pq

        from .schema import arrow_schema

        chunks = self.chunk_files()
        if not chunks:
            return None
        return _schema_difference(pq.read_schema(chunks[0]), arrow_schema(spec.obstacles))

    def lock(self) -> int:
        """Hold ``DIR/.lock`` until the returned descriptor is closed (or the process ends): a second
        process running the same campaign is refused (InputError on ``--out``). Once it is held,
        the temporary file a crashed run left behind is removed."""
        fd = os.open(self.root / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            raise InputError("--out", f"{self.root} is being written by another campaign process",
                             "wait for it to end, or another --out folder") from None
        for stale in self.results.glob(".chunk-*.tmp"):
            stale.unlink(missing_ok=True)
        return fd

    # -- chunks ---------------------------------------------------------------------------------------
    def chunk_files(self) -> list[Path]:
        return sorted(self.results.glob("chunk-*.parquet"))

    def done_indices(self) -> set[int]:
        """The scenario indices already in the chunks."""
        import pyarrow.parquet as pq

        done: set[int] = set()
        for path in self.chunk_files():
            try:
                column = pq.read_table(path, columns=["scenario_index"]).column(0)
            except Exception as err:  # noqa: BLE001 - pyarrow raises ArrowInvalid, OSError...
                raise InputError(str(path), f"cannot be read ({err})",
                                 "delete it and --resume to redo its scenarios") from None
            done.update(column.to_pylist())
        return done

    def write_chunk(self, table) -> Path:
        """Write one chunk atomically; returns its path."""
        import pyarrow.parquet as pq

        if self._next_seq is None:
            files = self.chunk_files()
            self._next_seq = 1 + (int(files[-1].stem.split("-")[1]) if files else 0)
        seq = self._next_seq
        self._next_seq += 1
        final = self.results / f"chunk-{seq:06d}.parquet"
        tmp = self.results / f".chunk-{seq:06d}.parquet.tmp"
        pq.write_table(table, tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, final)
        _fsync_dir(self.results)
        return final

    def read_table(self):
        """Every row written so far, as one pyarrow Table sorted by ``scenario_index``."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        paths = self.chunk_files()
        tables = [pq.read_table(p) for p in paths]
        if not tables:
            return None
        for path, t in zip(paths[1:], tables[1:]):
            other = _schema_difference(t.schema, tables[0].schema)
            if other:  # (a resume by code that writes other columns, before check_resume refused it)
                raise InputError("DIR", f"{path.name} has other columns than the first chunk ({other})",
                                 "a campaign folder written by one version of the code")
        table = pa.concat_tables(tables)
        return table.sort_by("scenario_index")

    def read_rows(self) -> list[dict[str, Any]]:
        """Every row written so far, as dicts, sorted by ``scenario_index``."""
        table = self.read_table()
        return [] if table is None else table.to_pylist()


def _schema_difference(ours, theirs) -> str | None:
    """The first difference between two pyarrow schemas' columns, as text (``None``: the same)."""
    a = {f.name: str(f.type) for f in ours}
    b = {f.name: str(f.type) for f in theirs}
    missing, extra = [k for k in b if k not in a], [k for k in a if k not in b]
    if missing:
        return "without " + ", ".join(missing)
    if extra:
        return "with " + ", ".join(extra) + " besides"
    changed = [k for k in a if a[k] != b[k]]
    if changed:
        return ", ".join(f"{k} {a[k]} vs {b[k]}" for k in changed)
    return None


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - a platform without directory descriptors
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
