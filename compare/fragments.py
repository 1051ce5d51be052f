"""The fragment finder: one definition for both methods.

Both representations are put onto the same uniform grid of the central region
(:mod:`compare.fields`).  A fragment is a connected region above a density
threshold holding a local maximum that stands at least ``contrast`` times above
its saddle to any other such region (or above the threshold when it is
isolated), holding at least ``min_mass``.  Connectivity is through cell faces.

Sinks are fragments too (:func:`add_sinks`): a sink within a gas fragment's
equivalent radius (3 m / (4 pi rho_saddle))^(1/3), at least two cells, of its peak is
that fragment (its mass adds to the fragment's); any other sink in the window is a
fragment of its own, whatever its mass (it is condensed by construction).  The sinks of
a snapshot are those of its run's series.nc at the snapshot's time.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cases.units import M_SUN

from .fields import Window, snapshot_to_window
from .fragment_kernels import merge_tree

#: Default density threshold [g/cm^3]: well above the quasi-static centre (~1e-16).
DEFAULT_THRESHOLD = 1e-15
#: Default peak-to-saddle factor.
DEFAULT_CONTRAST = 3.0
#: Default minimum fragment mass [g].
DEFAULT_MIN_MASS = 2e-3 * M_SUN


@dataclass(frozen=True)
class Fragments:
    """Fragments found in a field: count, peak positions (n, 3) [cm], peak densities,
    masses [g] and saddle densities [g/cm^3] (the density of each fragment's boundary)."""

    count: int
    positions: np.ndarray
    peak_density: np.ndarray
    mass: np.ndarray
    saddle: np.ndarray | None = None
    n_sinks: int = 0  # fragments that are or hold a sink


def find_fragments(rho: np.ndarray, window: Window, threshold: float = DEFAULT_THRESHOLD,
                   contrast: float = DEFAULT_CONTRAST,
                   min_mass: float = DEFAULT_MIN_MASS) -> Fragments:
    """Fragments of a density field on a :class:`Window` (rho shape = window.cells, g/cm^3)."""
    if rho.shape != tuple(window.cells):
        raise ValueError(f"field shape {rho.shape} does not match the window {window.cells}")
    n, peaks, masses, saddles = merge_tree(np.ascontiguousarray(rho, dtype=np.float64), threshold,
                                  contrast, min_mass, window.dx**3)
    ijk = np.column_stack(np.unravel_index(peaks, rho.shape)) if n else np.zeros((0, 3), int)
    pos = window.lower + (ijk + 0.5) * window.dx
    return Fragments(n, pos, rho.ravel()[peaks], masses, saddles)


def add_sinks(frags: Fragments, window: Window, sink_pos: np.ndarray,
              sink_mass: np.ndarray) -> Fragments:
    """``frags`` with the sinks (positions (S, 3) [cm], masses (S,) [g]) counted as
    fragments (module docstring)."""
    if sink_mass.size == 0:
        return frags
    lo, hi = window.lower, window.lower + np.asarray(window.cells) * window.dx
    inside = np.all((sink_pos >= lo) & (sink_pos < hi), axis=1)
    pos, peak = list(frags.positions), list(frags.peak_density)
    mass = list(frags.mass)
    saddle = list(frags.saddle) if frags.saddle is not None else [np.nan] * frags.count
    holds = [False] * frags.count
    for x, m in zip(sink_pos[inside], sink_mass[inside]):
        best, where = np.inf, -1
        for k in range(frags.count):
            sad = saddle[k] if np.isfinite(saddle[k]) and saddle[k] > 0 else np.nan
            r_eq = (3.0 * frags.mass[k] / (4.0 * np.pi * sad)) ** (1 / 3) if np.isfinite(
                sad) else 0.0
            d = float(np.linalg.norm(np.asarray(frags.positions[k]) - x))
            if d <= max(r_eq, 2.0 * window.dx) and d < best:
                best, where = d, k
        if where >= 0:
            mass[where] += m
            holds[where] = True
        else:
            pos.append(x)
            peak.append(np.nan)
            mass.append(m)
            saddle.append(np.nan)
            holds.append(True)
    n = len(mass)
    return Fragments(n, np.asarray(pos, dtype=float).reshape(n, 3), np.asarray(peak, float),
                     np.asarray(mass, float), np.asarray(saddle, float), int(sum(holds)))


def run_sinks_at(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """The sinks of a run folder's snapshot at its time (positions [cm], masses [g]),
    from the folder's series.nc; empty when there is none or it has no sinks."""
    import xarray as xr

    from .fields import snapshot_time
    from .sinks import sinks_at

    series = Path(path).parent.parent / "series.nc"
    if not series.exists():
        return np.zeros((0, 3)), np.zeros(0)
    with xr.open_dataset(series, engine="h5netcdf") as ds:
        if "sink_m" not in ds:
            return np.zeros((0, 3)), np.zeros(0)
        return sinks_at(ds.load(), snapshot_time(path))


def fragments_in_snapshot(path: str | Path, window: Window, **params) -> Fragments:
    """Fragments in an SPH or grid snapshot, its run's sinks counted (:func:`add_sinks`)."""
    frags = find_fragments(snapshot_to_window(path, window), window, **params)
    pos, mass = run_sinks_at(path)
    return add_sinks(frags, window, pos, mass) if mass.size else frags
