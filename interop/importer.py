"""``sphgrid import``: a peer code's snapshots into a run folder.

Every snapshot is opened by the format's backend, sorted by time and measured
with sphgrid's own definitions (particles: :mod:`interop.measure_particles`;
meshes: :mod:`interop.measure_mesh`); the series, the snapshots in sphgrid's
layout and run.toml (with a ``[peer]`` table: code, version, N or mesh, the
parameters as read) are written to a temporary folder beside ``out`` that is
renamed to ``out`` only when everything is written, so a failed import leaves
nothing behind.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import time
import tomllib
from pathlib import Path
from typing import Any

from cases.runfolder import RunWriter, atomic_write_bytes, folder_holds_run, toml_dumps
from cases.spec import CaseSpec
from cases.units import CodeUnits

from .backends import MeshSnapshot, ParticleSnapshot
from .errors import PeerFileError
from .formats import get_backend


def _spec_for(spec: CaseSpec, first: ParticleSnapshot | MeshSnapshot) -> CaseSpec:
    """The case with the peer's particle number (so rho_crit and run.toml say its N)."""
    if isinstance(first, ParticleSnapshot):
        return dataclasses.replace(spec, sph=dataclasses.replace(spec.sph, n_particles=first.n))
    return spec


def _with_all_levels(rows: list[dict[str, float]]) -> list[dict[str, float]]:
    """Rows that all hold ``mass_level_k`` for every level k of any row: 0 where a
    snapshot has no cell at that level (adaptive meshes gain and lose levels, and a
    level without cells holds no mass; the writer's NaN would read "not measured")."""
    keys = sorted({k for r in rows for k in r if k.startswith("mass_level_")},
                  key=lambda k: int(k.rsplit("_", 1)[1]))
    out = []
    for r in rows:
        base = {k: v for k, v in r.items() if not k.startswith("mass_level_")}
        out.append(base | {k: r.get(k, 0.0) for k in keys})
    return out


def _per_file(snaps) -> dict[str, list]:
    """Provenance values that differ between the files of an adaptive mesh (block count,
    deepest level, cycle), one per snapshot in time order."""
    out = {}
    for key in ("n_blocks", "max_level", "cycle"):
        vals = [s.provenance.get(key) for s in snaps]
        if all(v is not None for v in vals):
            out[f"{key}_per_file"] = vals
    return out


def _plain(v: Any) -> Any:
    """A TOML-writable copy of a provenance value."""
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if hasattr(v, "item"):
        return v.item()
    return v


def _resolution(snap: ParticleSnapshot | MeshSnapshot, code: str) -> str:
    if isinstance(snap, ParticleSnapshot):
        return f"{code.lower()} N={snap.n}"
    return f"{code.lower()} {snap.provenance.get('mesh', '')}".strip()


def _code(backend, snap) -> str:
    """The peer code's name: the backend's, or (yt, a backend of many codes) the file's."""
    return str(backend.code or snap.provenance.get("code", ""))


def _kind(backend, snap) -> str:
    """'sph' or 'grid': the backend's kind, or (a backend of both, yt) the snapshot's."""
    if backend.kind:
        return backend.kind
    return "sph" if isinstance(snap, ParticleSnapshot) else "grid"


def _measurers(kind: str, snap=None):
    if kind == "sph":
        from . import measure_particles as m
    elif snap is not None and not isinstance(snap, MeshSnapshot):
        from . import measure_cells as m
    else:
        from . import measure_mesh as m
    return m


def import_run(fmt: str, paths: list[str | Path], spec: CaseSpec, out: str | Path,
               force: bool = False, command: list[str] | None = None,
               log=print, units: CodeUnits | None = None,
               peer_seconds: dict[str, float] | None = None) -> Path:
    """Import the peer snapshots ``paths`` of format ``fmt`` into the run folder ``out``.

    Parameters
    ----------
    fmt : str
        A registered format (:func:`interop.formats.formats`).
    paths : list of path
        The peer's snapshot files, in any order (sorted by their time).
    spec : CaseSpec
        The case the peer ran (sets t_ff, N_neigh, h_min, the EOS for e_therm).
    out : path
        The run folder to create.
    force : bool
        Replace a run folder that already exists.
    units : CodeUnits or None
        The peer run's code units (cgs length, mass, time; e.g.
        :class:`interop.backends.PeerUnits`) for a format whose files carry none
        (``backend.accepts_units``); None: the format's default.
    peer_seconds : dict or None
        The peer run's own cost as measured by whoever ran it, keys ``wall_s`` and/or
        ``cpu_s`` [s]; written to status.json, where sphgrid's runs keep theirs.  Peer
        files do not record it, so without it the run has no cost: the series'
        ``wall_s`` is NaN (the import's own time is status ``import_s``).

    Returns
    -------
    Path of the run folder.  Raises :class:`PeerFileError` (a user error) for a
    file the backend cannot read, before anything is written.
    """
    backend = get_backend(fmt)
    if units is not None and not backend.accepts_units:
        raise PeerFileError(f"{fmt} files state their own units; --unit-length, "
                            "--unit-mass and --unit-time are for formats without units")
    out = Path(out)
    files = [Path(p) for p in paths]
    if not files:
        raise PeerFileError("no files to import")
    for p in files:
        if not p.is_file():
            raise PeerFileError(f"{p}: no such file")
    if folder_holds_run(out) and not force:
        raise PeerFileError(f"{out} already holds a run; use --force to replace it")
    t0 = time.perf_counter()
    extra = {"units": units} if units is not None else {}
    snaps = sorted((backend.open(p, spec, **extra) for p in files), key=lambda s: s.t)
    t_read = time.perf_counter() - t0
    times = [s.t for s in snaps]
    if len(set(times)) != len(times):
        raise PeerFileError(f"two of the {fmt} files hold the same time; give each once")
    spec = _spec_for(spec, snaps[0])
    kind = _kind(backend, snaps[0])
    m = _measurers(kind, snaps[0])
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.import-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        writer = _write(backend, kind, spec, snaps, tmp, m, command, log, t0, t_read,
                        peer_seconds or {})
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    del writer
    if out.exists():
        shutil.rmtree(out)
    os.replace(tmp, out)
    return out


def _write(backend, kind, spec, snaps, tmp, m, command, log, t0, t_read, peer_seconds):
    first = snaps[0]
    code = _code(backend, first)
    attrs = {"peer_code": code, "peer_format": backend.name}
    # an adaptive mesh is named by its deepest snapshot (levels come and go)
    deepest = max(snaps, key=lambda s: s.provenance.get("max_level", 0))
    writer = RunWriter(tmp, spec, kind, _resolution(deepest, code),
                       attrs=attrs, command=command)
    writer.log(f"import of {len(snaps)} {backend.name} snapshots ({code}), "
               f"read in {t_read:.2f} s")
    rows, sinks = [], []
    for i, snap in enumerate(snaps):
        ts = time.perf_counter()
        state = m.measure(spec, snap)
        row = m.series_row(state)
        row["t"] = snap.t
        row["t_tff"] = snap.t / spec.time.t_ff_quoted
        row["wall_s"] = math.nan  # the peer's run time at this snapshot is not in its files
        if i == 0:
            writer.attrs.update(m.series_attrs(state))
        sink_state = m.sinks(state) if hasattr(m, "sinks") else None
        row["n_sinks"] = sink_state.n if sink_state is not None else 0
        row["sink_mass"] = sink_state.total_mass if sink_state is not None else 0.0
        rows.append(row)
        sinks.append(sink_state)
        snap_attrs = {"case": spec.name, "solver": kind,
                      "resolution": writer.resolution, "peer_code": code,
                      "peer_file": str(snap.provenance.get("file", ""))}
        m.write(state, writer.snapshot_path(i), snap_attrs)
        msg = (f"{Path(snap.provenance.get('file', '?')).name}: t = {row['t_tff']:.4f} t_ff, "
               f"rho_max = {row['rho_max']:.4e}, {time.perf_counter() - ts:.2f} s")
        writer.log(msg)
        if log is not None:
            log(msg)
    for row, sink_state in zip(_with_all_levels(rows), sinks):
        writer.append(row, flush=False, sinks=sink_state)
    writer.close("complete", extra={"imported_snapshots": len(snaps),
                                    "import_s": time.perf_counter() - t0, **peer_seconds})
    meta = tomllib.loads((tmp / "run.toml").read_text())
    prov = dict(first.provenance)
    prov["files"] = [str(s.provenance.get("file", "")) for s in snaps]
    prov.pop("file", None)
    prov.update(_per_file(snaps))
    for key in ("mesh", "max_level"):
        if key in deepest.provenance:
            prov[key] = deepest.provenance[key]
    meta["peer"] = _plain(prov)
    atomic_write_bytes(tmp / "run.toml", toml_dumps(meta).encode())
    return writer
