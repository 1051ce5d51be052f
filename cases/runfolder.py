"""The run folder: its schema, writer, reader and validator (used by both solvers).

A run folder holds

- ``run.toml``: ``[run]`` (solver, case, resolution, provenance: package
  versions, git commit, command line, threads, start time) and ``[spec]`` (the
  resolved case, every key);
- ``series.nc``: an xarray Dataset with dimension ``time`` and the variables of
  :data:`SERIES_VARIABLES` (cgs), attributes ``case``, ``solver``,
  ``resolution`` (and the method's own, e.g. ``rho_crit`` for SPH, ``guard``), written
  as netCDF via h5netcdf;
- ``snapshots/``: HDF5 snapshots ``snapshot_NNNN.hdf5``;
- ``run.log``: the log; ``status.json``: state (running | complete | failed |
  interrupted), the time reached and the last message.

Files are written to a temporary name and renamed, so a reader never sees a
half-written file.
"""

from __future__ import annotations

import json
import math
import os
import platform
import shutil
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from .errors import UserError
from .spec import CaseSpec, SpecError, stored_spec_from_dict

#: Required series variables and their units.
SERIES_VARIABLES: dict[str, str] = {
    "t": "s",
    "t_tff": "1",
    "rho_max": "g/cm^3",
    "rho_cen": "g/cm^3",
    "mass": "g",
    "e_kin": "erg",
    "e_grav": "erg",
    "e_therm": "erg",
    "l_z": "g cm^2/s",
    "wall_s": "s",
}
#: Series variables the run loop adds to every new run, with their units (older run
#: folders may lack them).
LOOP_VARIABLES: dict[str, str] = {"guard_ratio": "1", "n_sinks": "1", "sink_mass": "g"}
#: The per-sink record of series.nc (dims (time, sink) and (time, sink, xyz); NaN
#: where a sink does not exist at that time): variable -> units.
SINK_VARIABLES: dict[str, str] = {"sink_m": "g", "sink_x": "cm", "sink_v": "cm/s"}
REQUIRED_ATTRS = ("case", "solver", "resolution")
STATES = ("running", "complete", "failed", "interrupted")
#: Wall-clock seconds between rewrites of series.nc during a run.
FLUSH_INTERVAL_S = 10.0
#: A rewrite of series.nc waits at least this many times the last rewrite's duration,
#: so that rewriting a long series costs at most ~2% of a run.
FLUSH_COST_FACTOR = 50.0


class RunFolderError(UserError, RuntimeError):
    """A run folder that is missing, malformed or inconsistent; one-line message."""


class StorageError(OSError):
    """A file of the run could not be written (full disk, unwritable folder)."""


def storage_error(path: Path, exc: BaseException) -> StorageError:
    """A one-line :class:`StorageError` from an OSError or an HDF5 write failure."""
    text = getattr(exc, "strerror", None) or str(exc)
    if "No space left on device" in str(exc):
        text = "No space left on device"
    elif "Permission denied" in str(exc) or "Read-only file system" in str(exc):
        text = "Permission denied" if "Permission" in str(exc) else "Read-only file system"
    return StorageError(f"cannot write {path}: {text}")


def toml_dumps(data: dict[str, Any]) -> str:
    """A minimal TOML writer for nested tables of scalars and lists of scalars."""

    def scalar(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (int, np.integer)):
            return str(int(v))
        if isinstance(v, (float, np.floating)):
            v = float(v)
            if v != v or v in (float("inf"), float("-inf")):
                return {True: "nan"}.get(v != v, "inf" if v > 0 else "-inf")
            return repr(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(scalar(x) for x in v) + "]"
        if v is None:
            return '""'
        return json.dumps(str(v))

    lines: list[str] = []

    def table(prefix: str, d: dict[str, Any]) -> None:
        subs = {k: v for k, v in d.items() if isinstance(v, dict)}
        plain = {k: v for k, v in d.items() if not isinstance(v, dict)}
        if prefix and (plain or not subs):
            lines.append(f"\n[{prefix}]")
        for k, v in plain.items():
            lines.append(f"{_key(k)} = {scalar(v)}")
        for k, v in subs.items():
            table(f"{prefix}.{_key(k)}" if prefix else _key(k), v)

    table("", data)
    return "\n".join(lines).lstrip("\n") + "\n"


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


#: Bytes kept free beyond every write's estimate (HDF5 metadata, the log).
SPACE_MARGIN = 64 * 1024


def ensure_space(path: Path, nbytes: int, what: str) -> None:
    """Refuse a write of about ``nbytes`` that would not fit on the disk of ``path``.

    HDF5 does not fail cleanly on a full disk (it may abort the process), so
    every file of a run is checked against the free space before it is written.
    """
    folder = path if path.is_dir() else path.parent
    free = shutil.disk_usage(folder).free
    if free < nbytes + SPACE_MARGIN:
        raise StorageError(f"cannot write {what} in {folder}: No space left on device "
                           f"(needs ~{(nbytes + SPACE_MARGIN) / 1024:.0f} kB, "
                           f"{free / 1024:.0f} kB free)")


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file, fsync and rename."""
    tmp = path.with_name(f".{path.name}.tmp")
    ensure_space(path.parent, len(data), path.name)
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def provenance(command: list[str] | None = None) -> dict[str, Any]:
    """Package versions, git commit, command line, threads, host and time."""
    versions = {"python": platform.python_version()}
    for mod in ("numpy", "numba", "scipy", "h5py", "xarray", "petsc4py"):
        # a module the run has loaded reports itself; any other is read from its installed
        # metadata, so that recording provenance never imports (and initialises) PETSc
        m = sys.modules.get(mod)
        if m is not None:
            versions[mod] = getattr(m, "__version__", "?")
            continue
        try:
            versions[mod] = metadata.version(mod)
        except metadata.PackageNotFoundError:
            continue
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
            text=True, timeout=5).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        commit = "unknown"
    threads = os.environ.get("NUMBA_NUM_THREADS") or str(os.cpu_count())
    return {
        "command": " ".join(command if command is not None else sys.argv),
        "git_commit": commit,
        "threads": int(threads) if threads.isdigit() else threads,
        "host": platform.node(),
        "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "versions": versions,
    }


def spec_differences(a: CaseSpec, b: CaseSpec) -> list[tuple[str, Any, Any]]:
    """(key, value in a, value in b) for every key that differs (names excluded)."""
    fa, fb = a.flat(), b.flat()
    return [(k, fa[k], fb[k]) for k in fa if fa[k] != fb[k]]


def folder_holds_run(path: Path) -> bool:
    """True when ``path`` already holds a run (a run.toml or a series)."""
    return (path / "run.toml").exists() or (path / "series.nc").exists()


#: The lock file a writer holds (an advisory flock) for as long as it writes the folder.
LOCK_FILE = "run.lock"


def lock_folder(path: Path):
    """Take the folder's exclusive lock or raise :class:`RunFolderError` naming its holder.

    The lock is an advisory ``flock`` on ``run.lock``: the kernel drops it when the
    holder exits, however it exits, so a killed run never leaves a stale lock.
    Returns the open lock file (closing it releases the lock).
    """
    import fcntl

    fh = open(path / LOCK_FILE, "a+")
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        fh.seek(0)
        holder = fh.read().strip() or "?"
        fh.close()
        raise RunFolderError(f"{path} is being written by another process (pid {holder}); "
                             "wait for it or stop it first") from None
    fh.seek(0)
    fh.truncate()
    fh.write(str(os.getpid()))
    fh.flush()
    return fh


class RunWriter:
    """Writes one run folder: run.toml at creation, series rows, snapshots, log, status.

    A writer holds the folder's lock (:func:`lock_folder`) from creation or resume
    until :meth:`close`, so two processes never write one folder."""

    def __init__(self, path: str | Path, spec: CaseSpec, solver: str, resolution: str,
                 attrs: dict[str, Any] | None = None, command: list[str] | None = None,
                 force: bool = False):
        if not solver.isidentifier():
            raise ValueError(f"solver {solver!r} is not a method's name")
        self.path = Path(path)
        if folder_holds_run(self.path) and not force:
            raise RunFolderError(
                f"{self.path} already holds a run; use --force to overwrite it or --resume "
                "to continue it")
        self.path.mkdir(parents=True, exist_ok=True)
        self._lock = lock_folder(self.path)
        (self.path / "snapshots").mkdir(exist_ok=True)
        if force:
            for stale in ("series.nc", "status.json"):
                (self.path / stale).unlink(missing_ok=True)
            for snap in (self.path / "snapshots").glob("*.hdf5"):
                snap.unlink()
        self.spec = spec
        self.solver = solver
        self.resolution = resolution
        self.attrs = dict(attrs or {})
        self.rows: list[dict[str, float]] = []
        self.sink_rows: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
        self._last_flush = -math.inf
        self._flush_cost = 0.0
        self.previous_status: dict[str, Any] = {}
        self.provenance = provenance(command)
        meta = {"run": {"solver": solver, "case": spec.name, "resolution": resolution,
                        **self.provenance}, "spec": spec.to_dict()}
        atomic_write_bytes(self.path / "run.toml", toml_dumps(meta).encode())
        self._log = open(self.path / "run.log", "a", buffering=1)
        self.set_status("running", t=0.0)

    @classmethod
    def resume(cls, path: str | Path, spec: CaseSpec, t_resume: float,
               snapshots_kept: int, record: dict[str, Any] | None = None) -> RunWriter:
        """Reopen a run folder to continue it from time ``t_resume`` [s].

        Refuses a folder whose spec differs from ``spec`` (naming the keys).
        The series rows are those of ``record`` (:meth:`series_record`, as the
        checkpoint holds them) or, without one, series.nc's; rows after
        ``t_resume`` and snapshots numbered ``snapshots_kept`` or higher (written
        after the checkpoint) are dropped, so that the continued run leaves no gaps
        and no duplicates.
        """
        import xarray as xr

        path = Path(path)
        try:
            meta = tomllib.loads((path / "run.toml").read_text())
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise RunFolderError(f"{path}: cannot resume, run.toml unreadable ({exc})") from None
        old = stored_spec_from_dict(meta["spec"], source=str(path / "run.toml"))
        diff = spec_differences(old, spec)
        if diff:
            raise RunFolderError(
                f"{path} holds a run of a different spec; differing keys: " + ", ".join(
                    f"{k} ({a!r} there, {b!r} requested)" for k, a, b in diff))
        self = cls.__new__(cls)
        self.path = path
        self._lock = lock_folder(path)
        self.spec = spec
        self.solver = meta["run"]["solver"]
        self.resolution = meta["run"]["resolution"]
        self.provenance = meta["run"]
        self.rows = []
        self.sink_rows = []
        self._last_flush = -math.inf
        self._flush_cost = 0.0
        with xr.open_dataset(path / "series.nc", engine="h5netcdf") as ds:
            self.attrs = {k: v for k, v in ds.attrs.items()
                          if k not in ("case", "solver", "resolution", "t_ff_quoted")}
            if record is None:
                keys = [k for k in ds.data_vars if ds[k].dims == ("time",)]
                values = np.stack([ds[k].values for k in keys], axis=1)
                records = read_sink_records(ds)
            else:
                keys, values, records = _rows_of_record(record)
        for i in range(values.shape[0]):
            row = {k: float(v) for k, v in zip(keys, values[i])}
            if row["t"] <= t_resume * (1 + 1e-12):
                self.rows.append(row)
                self.sink_rows.append(records[i])
        try:
            self.previous_status = json.loads((path / "status.json").read_text())
        except (OSError, ValueError):
            self.previous_status = {}
        for snap in sorted((path / "snapshots").glob("snapshot_*.hdf5")):
            if int(snap.stem.split("_")[1]) >= snapshots_kept:
                snap.unlink()
        self._log = open(path / "run.log", "a", buffering=1)
        self.flush(status=False)
        self.set_status("running", t=t_resume)
        return self

    @property
    def snapshot_dir(self) -> Path:
        """The snapshots folder."""
        return self.path / "snapshots"

    def snapshot_path(self, index: int) -> Path:
        """Path of snapshot number ``index``."""
        return self.snapshot_dir / f"snapshot_{index:04d}.hdf5"

    def log(self, message: str) -> None:
        """Append a time-stamped line to run.log."""
        self._log.write(f"{time.strftime('%H:%M:%S')} {message}\n")

    def set_status(self, state: str, t: float, message: str = "",
                   extra: dict[str, Any] | None = None) -> None:
        """Write status.json (state, t [s], message, and ``extra`` such as cpu_s)."""
        assert state in STATES
        data = {"state": state, "t": t, "t_tff": t / self.spec.time.t_ff_quoted,
                "message": message, "updated": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                **(extra or {})}
        atomic_write_bytes(self.path / "status.json", json.dumps(data, indent=1).encode())

    def append(self, row: dict[str, float], flush: bool | None = None,
               sinks: Any = None) -> None:
        """Add one series row (every required variable, cgs) and the sinks at its time.

        ``sinks`` is a :class:`cases.sinks.SinkState` (cgs) or None (no sinks); it feeds
        the per-sink record (:data:`SINK_VARIABLES`).

        series.nc is rewritten when ``flush`` is true, not when it is false, and by
        default when :data:`FLUSH_INTERVAL_S` of wall time, and at least
        :data:`FLUSH_COST_FACTOR` times the last rewrite's duration, have passed since
        the last write (a rewrite of a few hundred rows costs ~0.05 s); :meth:`flush`
        and :meth:`close` write it too.
        """
        missing = [k for k in SERIES_VARIABLES if k not in row]
        if missing:
            raise ValueError(f"series row lacks {missing}")
        if self.rows and row["t"] <= self.rows[-1]["t"]:
            raise ValueError("series times must increase")
        self.rows.append({k: float(v) for k, v in row.items()})
        self.sink_rows.append(_sink_record(sinks))
        if flush is None:
            flush = time.monotonic() - self._last_flush >= max(
                FLUSH_INTERVAL_S, FLUSH_COST_FACTOR * self._flush_cost)
        if flush:
            self.flush()

    def _row_keys(self) -> list[str]:
        """Every variable any row holds, in the order first seen."""
        return list(dict.fromkeys(k for r in self.rows for k in r))

    def series_record(self) -> dict[str, Any]:
        """The rows so far as arrays, for a checkpoint to hold (:meth:`resume` reads it).

        ``keys`` (K,) str, ``values`` (T, K) float64 (NaN where a row lacks a key), and
        the per-sink record ``sink_ids`` (S,), ``sink_m`` (T, S), ``sink_x``,
        ``sink_v`` (T, S, 3), cgs, NaN while a sink does not exist.
        """
        keys = self._row_keys()
        values = np.array([[r.get(k, np.nan) for k in keys] for r in self.rows],
                          dtype=np.float64).reshape(len(self.rows), len(keys))
        ids, m, x, v = _sink_arrays(self.sink_rows)
        return {"keys": np.array(keys, dtype="S"), "values": values,
                "sink_ids": ids, "sink_m": m, "sink_x": x, "sink_v": v}

    def columns(self) -> tuple[dict[str, np.ndarray], dict[str, str]]:
        """The series so far: {variable: (T,) float64} for every variable any row holds,
        in the order first seen, NaN in the rows that lack it (a quantity that starts to
        exist mid-run, such as the mass on a level an adaptive mesh creates later), and
        {variable: units}."""
        keys = self._row_keys() or list(SERIES_VARIABLES)
        cols = {k: np.array([r.get(k, np.nan) for r in self.rows], dtype=np.float64)
                for k in keys}
        units = {k: SERIES_VARIABLES.get(
            k, LOOP_VARIABLES.get(k, self.attrs.get(f"units_{k}", ""))) for k in keys}
        return cols, units

    def file_attrs(self) -> dict[str, Any]:
        """series.nc's global attributes: case, solver, resolution, t_ff_quoted [s] and
        the method's own (the writer's ``attrs`` without the ``units_*`` entries)."""
        attrs = {"case": self.spec.name, "solver": self.solver,
                 "resolution": self.resolution, "t_ff_quoted": self.spec.time.t_ff_quoted}
        attrs.update({k: v for k, v in self.attrs.items() if not k.startswith("units_")})
        return attrs

    def flush(self, status: bool = True) -> None:
        """Write series.nc atomically; with ``status``, status.json then says "running"
        at the time of the last row (so that it follows a long run, not only its start
        and end)."""
        cols, units = self.columns()
        sinks = _sink_arrays(self.sink_rows)
        nbytes = sum(c.nbytes for c in cols.values()) + sum(a.nbytes for a in sinks)
        tmp = self.path / ".series.nc.tmp"
        ensure_space(self.path, 2 * nbytes + 16 * 1024, "series.nc")
        start = time.monotonic()
        try:
            write_series_file(tmp, cols, units, sinks, self.file_attrs())
            os.replace(tmp, self.path / "series.nc")
            self._last_flush = time.monotonic()
            self._flush_cost = self._last_flush - start
        except (OSError, RuntimeError) as exc:
            tmp.unlink(missing_ok=True)
            raise storage_error(self.path / "series.nc", exc) from None
        if status and self.rows:
            self.set_status("running", self.rows[-1]["t"])

    def close(self, state: str = "complete", message: str = "",
              extra: dict[str, Any] | None = None) -> None:
        """Final status (with ``extra`` numbers such as cpu_s, peak_rss_mb) and close the log."""
        t = self.rows[-1]["t"] if self.rows else 0.0
        if self.rows:
            self.flush(status=False)
        self.set_status(state, t, message, extra)
        self.log(f"run {state}{': ' + message if message else ''}")
        self._log.close()
        self._lock.close()


def _sink_record(sinks: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(ids, mass, pos, vel) copies of a SinkState (empty arrays for None)."""
    if sinks is None or sinks.n == 0:
        return (np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)))
    return (sinks.ids.copy(), sinks.mass.copy(), sinks.pos.copy(), sinks.vel.copy())


def _sink_arrays(records):
    """(ids (S,), m (T, S), x (T, S, 3), v (T, S, 3)) of per-row sink records, NaN where
    a sink does not exist at a row; S = 0 when no sink ever existed."""
    ids = (np.unique(np.concatenate([r[0] for r in records])) if records
           else np.zeros(0, np.int64)).astype(np.int64)
    nt, ns = len(records), ids.size
    m = np.full((nt, ns), np.nan)
    x = np.full((nt, ns, 3), np.nan)
    v = np.full((nt, ns, 3), np.nan)
    for i, (rid, rm, rx, rv) in enumerate(records):
        col = np.searchsorted(ids, rid)
        m[i, col], x[i, col], v[i, col] = rm, rx, rv
    return ids, m, x, v


def _sink_records_of(ids, m, x, v):
    """Per row, the (ids, mass, pos, vel) of the sinks that exist then (inverse of
    :func:`_sink_arrays`)."""
    out = []
    for i in range(m.shape[0]):
        on = np.isfinite(m[i])
        out.append((ids[on].copy(), m[i, on].copy(), x[i, on].copy(), v[i, on].copy()))
    return out


def _rows_of_record(record: dict[str, Any]):
    """(keys, values (T, K), sink records) of a :meth:`RunWriter.series_record`."""
    keys = [k.decode() if isinstance(k, bytes) else str(k) for k in record["keys"]]
    values = np.asarray(record["values"], dtype=np.float64).reshape(-1, len(keys))
    records = _sink_records_of(np.asarray(record["sink_ids"], dtype=np.int64),
                               np.asarray(record["sink_m"]), np.asarray(record["sink_x"]),
                               np.asarray(record["sink_v"]))
    return keys, values, records


def write_series_file(path: Path, columns: dict[str, np.ndarray], units: dict[str, str],
                      sinks: tuple[np.ndarray, ...], attrs: dict[str, Any]) -> None:
    """Write a series as netCDF-4 with h5netcdf (xarray reads it back as the Dataset
    the module docstring describes).

    ``columns``: {name: (T,) float64} on dimension ``time``, each with its ``units``;
    ``sinks``: (ids (S,), m (T, S), x (T, S, 3), v (T, S, 3)) of :func:`_sink_arrays`,
    written as the variables of :data:`SINK_VARIABLES` with coordinates ``sink`` (ids)
    and ``xyz`` only when S > 0; ``attrs``: the global attributes.  h5netcdf without
    xarray, so that a run does not import xarray (about a second) to write its series.
    """
    import h5netcdf
    import h5py

    n = len(next(iter(columns.values()))) if columns else 0
    ids, m, x, v = sinks
    with h5netcdf.File(path, "w") as f:
        f.dimensions["time"] = n
        for k, col in columns.items():
            var = f.create_variable(k, ("time",), np.float64, data=col)
            var.attrs["units"] = units.get(k, "")
        if ids.size:
            f.dimensions["sink"] = ids.size
            f.dimensions["xyz"] = 3
            f.create_variable("sink", ("sink",), np.int64, data=ids)
            f.create_variable("xyz", ("xyz",), h5py.string_dtype(),
                              data=np.array(["x", "y", "z"], dtype=object))
            for k, data, dims in (("sink_m", m, ("time", "sink")),
                                  ("sink_x", x, ("time", "sink", "xyz")),
                                  ("sink_v", v, ("time", "sink", "xyz"))):
                var = f.create_variable(k, dims, np.float64, data=data)
                var.attrs["units"] = SINK_VARIABLES[k]
        for k, val in attrs.items():
            f.attrs[k] = val


def read_sink_records(ds) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Per series row, the (ids, mass [g], pos [cm], vel [cm/s]) of the sinks that exist
    then, from a series Dataset (empty arrays for a series without the record)."""
    nt = ds.sizes["time"]
    if "sink_m" not in ds:
        return [_sink_record(None) for _ in range(nt)]
    return _sink_records_of(np.asarray(ds["sink"].values, dtype=np.int64),
                            np.asarray(ds["sink_m"].values), np.asarray(ds["sink_x"].values),
                            np.asarray(ds["sink_v"].values))


@dataclass
class Run:
    """A run folder as read back: spec, metadata, series, status, snapshot paths."""

    path: Path
    spec: CaseSpec
    meta: dict[str, Any]
    series: Any  # xarray.Dataset
    status: dict[str, Any]
    snapshots: list[Path]

    @property
    def solver(self) -> str:
        """The method's registry name ('sph', 'grid', ...)."""
        return self.meta["solver"]

    @property
    def complete(self) -> bool:
        """True when the run reached its end."""
        return self.status.get("state") == "complete"

    @property
    def wall_seconds(self) -> float | None:
        """Wall time of the run [s]: the series' last ``wall_s``, else status.json's
        ``wall_s`` (an imported peer run's, as given at import), else None."""
        if self.series.sizes.get("time", 0):
            w = float(self.series["wall_s"].values[-1])
            if math.isfinite(w):
                return w
        w = self.status.get("wall_s")
        return float(w) if w is not None else None

    @property
    def cpu_seconds(self) -> float | None:
        """CPU time of the run [s] (status.json's ``cpu_s``), else its wall time."""
        c = self.status.get("cpu_s")
        return float(c) if c else self.wall_seconds


def read_run(path: str | Path) -> Run:
    """Read and validate a run folder; raises :class:`RunFolderError`."""
    import xarray as xr

    path = Path(path)
    problems = validate_run(path)
    if problems:
        raise RunFolderError(f"{path}: " + "; ".join(problems))
    meta = tomllib.loads((path / "run.toml").read_text())
    spec = stored_spec_from_dict(meta["spec"], source=str(path / "run.toml"))
    with xr.open_dataset(path / "series.nc", engine="h5netcdf") as ds:
        series = ds.load()
    status = json.loads((path / "status.json").read_text()) if (
        path / "status.json").exists() else {}
    snaps = sorted((path / "snapshots").glob("snapshot_*.hdf5"))
    return Run(path, spec, meta["run"], series, status, snaps)


def validate_run(path: str | Path) -> list[str]:
    """Every way ``path`` fails the run-folder schema (an empty list when valid)."""
    import xarray as xr

    path = Path(path)
    if not path.is_dir():
        return ["not a folder"]
    problems = []
    meta: dict[str, Any] = {}
    try:
        meta = tomllib.loads((path / "run.toml").read_text())
    except FileNotFoundError:
        problems.append("run.toml is missing")
    except tomllib.TOMLDecodeError as exc:
        problems.append(f"run.toml is not valid TOML ({exc})")
    if meta:
        run = meta.get("run", {})
        for k in ("solver", "case", "resolution", "command", "git_commit", "threads",
                  "versions"):
            if k not in run:
                problems.append(f"run.toml [run] lacks '{k}'")
        name = run.get("solver")
        if "solver" in run and not (isinstance(name, str) and name.isidentifier()):
            problems.append(f"run.toml solver {name!r} is not a method's name")
        try:
            stored_spec_from_dict(meta.get("spec", {}), source="run.toml [spec]")
        except SpecError as exc:
            problems.append(f"run.toml [spec] is invalid: {exc}")
    if not (path / "series.nc").exists():
        problems.append("series.nc is missing")
    else:
        try:
            with xr.open_dataset(path / "series.nc", engine="h5netcdf") as ds:
                for v in SERIES_VARIABLES:
                    if v not in ds:
                        problems.append(f"series.nc lacks variable '{v}'")
                    elif ds[v].dims != ("time",):
                        problems.append(f"series.nc '{v}' has dims {ds[v].dims}, not ('time',)")
                for a in REQUIRED_ATTRS:
                    if a not in ds.attrs:
                        problems.append(f"series.nc lacks attribute '{a}'")
                t = ds["t"].values if "t" in ds else np.array([])
                if t.size > 1 and np.any(np.diff(t) <= 0):
                    problems.append("series.nc times do not increase")
        except (OSError, ValueError) as exc:
            problems.append(f"series.nc cannot be read ({exc})")
    if not (path / "snapshots").is_dir():
        problems.append("snapshots/ is missing")
    return problems
