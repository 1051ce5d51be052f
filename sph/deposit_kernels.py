"""Numba kernel that spreads SPH particles onto the cells of a uniform grid (the SPH
snapshot reader's sampling)."""

from __future__ import annotations

import numpy as np
from numba import njit

from .kernel import w_cubic


@njit(cache=True)
def deposit_sph(pos, mass, h, lower, dx, shape, h_floor):
    """Kernel-interpolated density on the cell centres of a uniform grid.

    rho(x_c) = sum_j m_j W(|x_c - x_j|, max(h_j, h_floor)).

    pos (N,3) [cm], mass (N,) [g], h (N,) [cm], lower (3,) [cm] lower corner,
    dx [cm], shape (3,) cells; returns rho, shape ``shape`` [g/cm^3].
    ``h_floor`` (typically dx) keeps particles smaller than a cell from falling
    between cell centres.
    """
    nx, ny, nz = shape[0], shape[1], shape[2]
    rho = np.zeros((nx, ny, nz))
    for j in range(pos.shape[0]):
        hj = max(h[j], h_floor)
        r2max = 4.0 * hj * hj
        norm = mass[j] / (np.pi * hj * hj * hj)
        i0 = max(int(np.floor((pos[j, 0] - 2 * hj - lower[0]) / dx - 0.5)), 0)
        i1 = min(int(np.ceil((pos[j, 0] + 2 * hj - lower[0]) / dx - 0.5)), nx - 1)
        j0 = max(int(np.floor((pos[j, 1] - 2 * hj - lower[1]) / dx - 0.5)), 0)
        j1 = min(int(np.ceil((pos[j, 1] + 2 * hj - lower[1]) / dx - 0.5)), ny - 1)
        k0 = max(int(np.floor((pos[j, 2] - 2 * hj - lower[2]) / dx - 0.5)), 0)
        k1 = min(int(np.ceil((pos[j, 2] + 2 * hj - lower[2]) / dx - 0.5)), nz - 1)
        for a in range(i0, i1 + 1):
            x = lower[0] + (a + 0.5) * dx - pos[j, 0]
            for b in range(j0, j1 + 1):
                y = lower[1] + (b + 0.5) * dx - pos[j, 1]
                for c in range(k0, k1 + 1):
                    z = lower[2] + (c + 0.5) * dx - pos[j, 2]
                    r2 = x * x + y * y + z * z
                    if r2 < r2max:
                        rho[a, b, c] += norm * w_cubic(np.sqrt(r2) / hj)
    return rho
