"""The resolution guard of any run, read from its series: the ratio per output and the
time it first exceeds 1 (see :mod:`cases.solver`)."""

from __future__ import annotations

import numpy as np

from cases import registry
from cases.runfolder import Run

from .align import first_crossing


def guard_ratio(run: Run) -> np.ndarray | None:
    """The guard ratio per series row (> 1: not resolved); None when the run's method
    has no guard.  Series written before ``guard_ratio`` existed are recomputed by the
    method's registry entry."""
    ds = run.series
    if "guard_ratio" in ds:
        return ds["guard_ratio"].values.astype(float)
    entry = registry.find(run.solver)
    if entry is None or entry.guard is None:
        return None
    return entry.guard.from_series(ds, run.spec)


def guard_broken_at(run: Run) -> float | None:
    """First time [t_ff] the guard ratio reaches 1 (log-linear between outputs), None if
    it never does."""
    r = guard_ratio(run)
    if r is None:
        return None
    return first_crossing(run.series["t_tff"].values, r, 1.0)


def guard_label(run: Run) -> str:
    """What the run's guard measures, e.g. 'rho_max / rho_crit' ('' without a guard)."""
    label = run.series.attrs.get("guard")
    if label:
        return str(label)
    entry = registry.find(run.solver)
    return entry.guard.ratio if entry is not None and entry.guard is not None else ""
