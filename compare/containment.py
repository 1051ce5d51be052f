"""Where the gas above rho_crit lies relative to the fragments: the spatial measures of the
paper's Section 7 ("the *locations* where the density exceeds the critical density
should be considered").

A fragment's region is the face-connected set of window cells denser than its saddle
that holds its peak (:func:`compare.fragment_kernels.merge_tree`).  Particles are placed
in the window cell that holds them.  All cgs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from .fields import Window
from .fragments import Fragments

#: Astronomical unit [cm] (for reporting distances only).
AU = 1.495978707e13


def fragment_labels(rho: np.ndarray, window: Window, frag: Fragments) -> np.ndarray:
    """Label of every window cell: 0 outside every fragment, i + 1 inside fragment i.

    Parameters
    ----------
    rho : ndarray, shape window.cells
        Density on the window [g/cm^3].
    frag : Fragments
        The fragments found on that field (with their saddle densities).
    """
    out = np.zeros(rho.shape, dtype=np.int32)
    if frag.count == 0:
        return out
    ijk = np.floor((frag.positions - window.lower) / window.dx).astype(int)
    for i in range(frag.count):
        comp, _ = ndimage.label(rho > frag.saddle[i])
        lab = comp[tuple(ijk[i])]
        if lab:
            out[(comp == lab) & (out == 0)] = i + 1
    return out


def cell_of(points: np.ndarray, window: Window) -> tuple[np.ndarray, np.ndarray]:
    """Window cell indices (M, 3) of points (M, 3) [cm] and a mask of those inside it."""
    idx = np.floor((points - window.lower) / window.dx).astype(np.int64)
    inside = np.all((idx >= 0) & (idx < np.array(window.cells)), axis=1)
    return idx, inside


@dataclass(frozen=True)
class Containment:
    """Mass above rho_crit split by where it lies (fractions of that mass) and the median
    distance [AU] of the part outside every fragment from the nearest fragment peak."""

    mass_above: float
    inside: float
    window_outside: float
    beyond_window: float
    median_distance_au: float | None


def containment(parts: dict[str, np.ndarray], rho_crit: float, window: Window,
                labels: np.ndarray, frag: Fragments) -> Containment:
    """How much of the particle mass above ``rho_crit`` lies inside fragment regions.

    ``parts`` holds ``pos`` (N, 3) [cm], ``mass`` (N,) [g], ``rho`` (N,) [g/cm^3].
    """
    sel = parts["rho"] > rho_crit
    m = parts["mass"][sel]
    pos = parts["pos"][sel]
    total = float(m.sum())
    if total == 0.0:
        return Containment(0.0, 1.0, 0.0, 0.0, None)
    idx, inw = cell_of(pos, window)
    lab = np.zeros(pos.shape[0], dtype=np.int32)
    lab[inw] = labels[idx[inw, 0], idx[inw, 1], idx[inw, 2]]
    inside = lab > 0
    rest = ~inside
    dist = None
    if np.any(rest) and frag.count:
        d = np.linalg.norm(pos[rest][:, None, :] - frag.positions[None, :, :], axis=2).min(1)
        dist = float(np.median(d) / AU)
    return Containment(total, float(m[inside].sum() / total),
                       float(m[inw & rest].sum() / total), float(m[~inw].sum() / total), dist)


def segment_fraction_above(rho: np.ndarray, window: Window, a: np.ndarray, b: np.ndarray,
                           level: float, samples: int = 201) -> float:
    """Fraction of the segment a-b [cm] (each shape (3,)) where the window density
    exceeds ``level`` [g/cm^3] (nearest cell)."""
    s = np.linspace(0.0, 1.0, samples)[:, None]
    pts = a[None, :] * (1 - s) + b[None, :] * s
    idx, inw = cell_of(pts, window)
    vals = np.zeros(samples)
    vals[inw] = rho[idx[inw, 0], idx[inw, 1], idx[inw, 2]]
    return float(np.mean(vals > level))


def centre_fraction_above(parts: dict[str, np.ndarray], rho_crit: float,
                          r_centre: float) -> float:
    """Fraction of the particle mass within ``r_centre`` [cm] of the origin whose density
    exceeds ``rho_crit``."""
    r = np.linalg.norm(parts["pos"], axis=1)
    sel = r < r_centre
    m = parts["mass"][sel]
    return float(m[parts["rho"][sel] > rho_crit].sum() / m.sum()) if m.size else 0.0
