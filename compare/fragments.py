"""The fragment finder: one definition for both methods.

Both representations are put onto the same uniform grid of the central region
(:mod:`compare.fields`).  A fragment is a connected region above a density
threshold holding a local maximum that stands at least ``contrast`` times above
its saddle to any other such region (or above the threshold when it is
isolated), holding at least ``min_mass``.  Connectivity is through cell faces.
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


def fragments_in_snapshot(path: str | Path, window: Window, **params) -> Fragments:
    """Fragments in an SPH or grid snapshot."""
    return find_fragments(snapshot_to_window(path, window), window, **params)
