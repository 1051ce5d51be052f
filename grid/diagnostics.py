"""Global diagnostics of a level hierarchy: each cell counted once (finest level wins).

``weights`` per level are 0 on cells covered by a child and 1 elsewhere (times 2 with
mirror symmetry, where the stored half stands for the whole domain).  Cell-centred
velocities are the means of the two face values.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from cases.eos import internal_energy

from .levels import Level


def coverage_weights(levels: list[Level], mirror: bool) -> list[np.ndarray]:
    """Per-level weights (shape geometry.shape): 0 under a child, else 1 (2 with mirror)."""
    out = []
    for k, lev in enumerate(levels):
        w = np.full(lev.n, 2.0 if mirror else 1.0)
        if k + 1 < len(levels):
            child = levels[k + 1]
            s = child.start - lev.ng
            m = [c // child.ratio for c in child.n]
            w[s[0]:s[0] + m[0], s[1]:s[1] + m[1], s[2]:s[2] + m[2]] = 0.0
        out.append(w)
    return out


def cell_velocities(lev: Level) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cell-centred velocities [cm/s], each shape geometry.shape."""
    g = lev.ng
    nx, ny, nz = lev.n
    ux = 0.5 * (lev.vx[g:g + nx, g:g + ny, g:g + nz] + lev.vx[g + 1:g + nx + 1, g:g + ny, g:g + nz])
    uy = 0.5 * (lev.vy[g:g + nx, g:g + ny, g:g + nz] + lev.vy[g:g + nx, g + 1:g + ny + 1, g:g + nz])
    uz = 0.5 * (lev.vz[g:g + nx, g:g + ny, g:g + nz] + lev.vz[g:g + nx, g:g + ny, g + 1:g + nz + 1])
    return ux, uy, uz


@njit(cache=True, parallel=True, error_model="numpy")
def _thermal_energy_rows(rho, weights, eos):
    """Per x-row sums of w rho u(rho), shape (nx,) [erg per cm^3 of cell volume]."""
    n0, n1, n2 = rho.shape
    part = np.zeros(n0)
    for i in prange(n0):
        s = 0.0
        for j in range(n1):
            for k in range(n2):
                r = rho[i, j, k]
                s += weights[i, j, k] * r * internal_energy(r, eos)
        part[i] = s
    return part


def thermal_energy_sum(rho, weights, eos):
    """sum over cells of w rho u(rho) [erg per cm^3 of cell volume].  The rows are summed
    outside the parallel kernel: a reduction inside it depends on the thread count, which
    the solver changes between steps, and a resumed run must give the same bits."""
    return float(_thermal_energy_rows(rho, weights, eos).sum())


def centre_density(lev: Level, mirror: bool) -> float:
    """Mean density of the 8 (4 with mirror) cells touching the origin [g/cm^3]."""
    idx = []
    for ax in range(3):
        i0 = int(round(-lev.geometry.origin[ax] / lev.dx))
        if mirror and ax == 2:
            idx.append(slice(0, 1))
        else:
            idx.append(slice(i0 - 1, i0 + 1))
    return float(lev.active("rho")[tuple(idx)].mean())


def hierarchy_diagnostics(levels: list[Level], weights: list[np.ndarray], eos: np.ndarray,
                          mirror: bool) -> dict[str, float]:
    """rho_max, rho_cen, mass, e_kin, e_grav, e_therm, l_z and mass_level_k (cgs)."""
    out = {"rho_max": 0.0, "mass": 0.0, "e_kin": 0.0, "e_grav": 0.0, "e_therm": 0.0, "l_z": 0.0}
    for k, (lev, w) in enumerate(zip(levels, weights)):
        dv = lev.dx**3
        rho = lev.active("rho")
        ux, uy, uz = cell_velocities(lev)
        geo = lev.geometry
        x = geo.centres(0)[:, None, None]
        y = geo.centres(1)[None, :, None]
        wr = w * rho
        out["rho_max"] = max(out["rho_max"], float(rho.max()))
        out["mass"] += float(wr.sum()) * dv
        out["e_kin"] += 0.5 * float((wr * (ux * ux + uy * uy + uz * uz)).sum()) * dv
        out["e_grav"] += 0.5 * float((wr * lev.active("phi")).sum()) * dv
        out["e_therm"] += thermal_energy_sum(np.ascontiguousarray(rho), w, eos) * dv
        out["l_z"] += float((wr * (x * uy - y * ux)).sum()) * dv
        out[f"mass_level_{k}"] = float(rho.sum()) * dv * (2.0 if mirror else 1.0)
    out["rho_cen"] = centre_density(levels[-1], mirror)
    return out
