"""Numba kernels of the periodic glass relaxation (``cases.ic_glass``): equal-mass SPH
particles in the periodic unit cube, one fixed smoothing length.

The M4 cubic spline of :mod:`cases.kernel` (the solver's kernel), support 2h,
``W = w(q) / (pi h^3)``.  Neighbours come from a periodic cell list of cells at
least 2h wide (minimum-image distances).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .kernel import dw_cubic, w_cubic


@njit(cache=True)
def cell_list(pos, ncell):
    """Particles sorted by cell of a periodic ``ncell^3`` grid over [0, 1)^3.

    Returns (order (N,), cell_start (ncell^3 + 1,)): the particles of cell c are
    ``order[cell_start[c]:cell_start[c + 1]]``.
    """
    n = pos.shape[0]
    cell = np.empty(n, dtype=np.int64)
    for i in range(n):
        cx = min(int(pos[i, 0] * ncell), ncell - 1)
        cy = min(int(pos[i, 1] * ncell), ncell - 1)
        cz = min(int(pos[i, 2] * ncell), ncell - 1)
        cell[i] = (cx * ncell + cy) * ncell + cz
    order = np.argsort(cell, kind="mergesort")
    counts = np.zeros(ncell ** 3 + 1, dtype=np.int64)
    for i in range(n):
        counts[cell[i] + 1] += 1
    return order, np.cumsum(counts)


@njit(cache=True, inline="always")
def _wrap(d):
    """Minimum-image difference in the unit periodic box."""
    return d - math.floor(d + 0.5)


@njit(cache=True, parallel=True)
def periodic_density(pos, mass, h, ncell, order, cell_start, rho):
    """rho_i = sum_j m_j W(r_ij, h) over periodic images (self term included)."""
    n = pos.shape[0]
    norm = 1.0 / (math.pi * h ** 3)
    for i in prange(n):
        cx = min(int(pos[i, 0] * ncell), ncell - 1)
        cy = min(int(pos[i, 1] * ncell), ncell - 1)
        cz = min(int(pos[i, 2] * ncell), ncell - 1)
        s = 0.0
        for ox in range(-1, 2):
            for oy in range(-1, 2):
                for oz in range(-1, 2):
                    c = (((cx + ox) % ncell) * ncell + (cy + oy) % ncell) * ncell \
                        + (cz + oz) % ncell
                    for k in range(cell_start[c], cell_start[c + 1]):
                        j = order[k]
                        dx = _wrap(pos[i, 0] - pos[j, 0])
                        dy = _wrap(pos[i, 1] - pos[j, 1])
                        dz = _wrap(pos[i, 2] - pos[j, 2])
                        q = math.sqrt(dx * dx + dy * dy + dz * dz) / h
                        s += mass[j] * w_cubic(q)
        rho[i] = s * norm


@njit(cache=True, parallel=True)
def periodic_pressure_acc(pos, mass, rho, h, cs2, ncell, order, cell_start, acc):
    """Isothermal SPH pressure accelerations ``-sum_j m_j (P_i/rho_i^2 + P_j/rho_j^2) grad W``
    with P = cs2 rho, over periodic images."""
    n = pos.shape[0]
    norm = 1.0 / (math.pi * h ** 4)
    for i in prange(n):
        cx = min(int(pos[i, 0] * ncell), ncell - 1)
        cy = min(int(pos[i, 1] * ncell), ncell - 1)
        cz = min(int(pos[i, 2] * ncell), ncell - 1)
        fi = cs2 / rho[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for ox in range(-1, 2):
            for oy in range(-1, 2):
                for oz in range(-1, 2):
                    c = (((cx + ox) % ncell) * ncell + (cy + oy) % ncell) * ncell \
                        + (cz + oz) % ncell
                    for k in range(cell_start[c], cell_start[c + 1]):
                        j = order[k]
                        dx = _wrap(pos[i, 0] - pos[j, 0])
                        dy = _wrap(pos[i, 1] - pos[j, 1])
                        dz = _wrap(pos[i, 2] - pos[j, 2])
                        r = math.sqrt(dx * dx + dy * dy + dz * dz)
                        if r <= 0.0:
                            continue
                        g = mass[j] * (fi + cs2 / rho[j]) * dw_cubic(r / h) * norm / r
                        ax -= g * dx
                        ay -= g * dy
                        az -= g * dz
        acc[i, 0] = ax
        acc[i, 1] = ay
        acc[i, 2] = az
