"""``sphgrid bench run``: the cost of a whole short run of one solver."""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

from cases.solver import SolverEntry
from cases.spec import CaseSpec
from runner.session import run_case


def bench_run(entry: SolverEntry, spec: CaseSpec, until: float | None) -> dict:
    """Run ``entry``'s solver on ``spec`` to ``until`` [t_ff] in a scratch folder and time it.

    Returns wall_s (the run's own wall time, set-up and compilation excluded),
    setup_s (initial conditions and compilation), cpu_s, steps,
    updates_per_second, peak_rss_mb, threads, the time reached and ``split``: the
    solver's own wall seconds per part of its steps (the ``*_seconds`` of status.json,
    e.g. gravity_seconds, transport_seconds for the grid).
    """
    with tempfile.TemporaryDirectory(prefix="sphgrid-bench-") as tmp:
        out = Path(tmp) / "run"
        t0 = time.perf_counter()
        code = run_case(entry, spec, out, until=until, quiet=True)
        total = time.perf_counter() - t0
        status = json.loads((out / "status.json").read_text())
        import xarray as xr

        with xr.open_dataset(out / "series.nc", engine="h5netcdf") as ds:
            wall = float(ds["wall_s"].values[-1])
            resolution = str(ds.attrs.get("resolution", ""))
    summary = {
        "case": spec.name, "solver": entry.name, "exit_status": code,
        "resolution": resolution, entry.axis.key.split(".")[-1]: spec.flat()[entry.axis.key],
        "t_tff": status["t_tff"], "wall_s": wall, "setup_s": status.get("setup_s"),
        "total_s": total, "cpu_s": status.get("cpu_s"), "steps": status.get("steps"),
        "peak_rss_mb": status.get("peak_rss_mb"),
        "threads": int(os.environ.get("NUMBA_NUM_THREADS", os.cpu_count() or 1)),
    }
    summary["split"] = {k: v for k, v in status.items()
                        if k.endswith("_seconds") and isinstance(v, (int, float))}
    updates = status.get("updates")
    summary["updates_per_second"] = updates / wall if updates and wall > 0 else None
    return summary
