"""Sink-particle kernels of the grid solver: pure functions on arrays (docs/grid.md, 'Sinks').

The assignment of sink masses to a level's density over a spherical M4-spline cloud of
the softening radius, the interpolation of the cell-centred potential gradient back to a
sink with the same weights, the creation
tests of Federrath et al. (2010, ApJ 713, 269, Sect. 2.2) on the cells of one level,
and the accretion of the gas above the threshold density inside a sink's accretion
radius (their Sect. 2.3).  Arrays are the ghosted level fields of :mod:`grid.levels`
(``ng`` ghost layers, ZEUS staggering: ``vx[i, j, k]`` on the lower x-face of cell
``i``) unless stated otherwise; everything is cgs.

Using the same weights for the assignment and the interpolation, with the
antisymmetric centred difference of the potential, makes the force of a sink on itself
vanish and the sink-gas forces pairwise opposite on a uniform mesh (Hockney & Eastwood
1988, Sect. 5-6): this is why the gradient is taken at cell centres.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def spline_weight(r, h):
    """Unnormalised M4 (cubic B-spline) weight of radius h: 1 - 6q^2 + 6q^3 for
    q = r/h < 1/2, 2 (1 - q)^3 for 1/2 <= q < 1, 0 beyond."""
    q = r / h
    if q < 0.5:
        return 1.0 - 6.0 * q * q + 6.0 * q * q * q
    if q < 1.0:
        return 2.0 * (1.0 - q) ** 3
    return 0.0


@njit(cache=True)
def _cloud(pos, origin, dx, h, mirror):
    """Active-cell indices (m, 3) and normalised weights (m,) of the spline cloud of radius
    h around ``pos`` on a level with lower corner ``origin`` and cell size dx.  The weights
    are normalised over every cell of the cloud, the mirror images below z = 0 included
    (with ``mirror`` they are then left out), so that the stored cells carry exactly their
    share of the mass."""
    r = int(math.ceil(h / dx)) + 1
    c = np.empty(3, dtype=np.int64)
    for a in range(3):
        c[a] = int(math.floor((pos[a] - origin[a]) / dx))
    m = (2 * r + 1) ** 3
    idx = np.empty((m, 3), dtype=np.int64)
    w = np.empty(m)
    n = 0
    total = 0.0
    for a in range(-r, r + 1):
        for b in range(-r, r + 1):
            for d in range(-r, r + 1):
                i, j, k = c[0] + a, c[1] + b, c[2] + d
                x = origin[0] + (i + 0.5) * dx - pos[0]
                y = origin[1] + (j + 0.5) * dx - pos[1]
                z = origin[2] + (k + 0.5) * dx - pos[2]
                wt = spline_weight(math.sqrt(x * x + y * y + z * z), h)
                if wt <= 0.0:
                    continue
                total += wt
                if mirror and k < 0:
                    continue
                idx[n, 0], idx[n, 1], idx[n, 2] = i, j, k
                w[n] = wt
                n += 1
    return idx[:n], w[:n] / total


@njit(cache=True)
def deposit_spline(rho, mass, pos, origin, dx, h, mirror):
    """Add sink masses to an active density array, each spread over the cells of its
    spline cloud of radius h (:func:`_cloud`; the discrete weights sum to one, so the
    mass is exact).

    Parameters
    ----------
    rho : ndarray (nx, ny, nz)
        Active-cell density [g/cm^3], updated in place.
    mass : ndarray (n,)
        Sink masses [g].
    pos : ndarray (n, 3)
        Sink positions [cm].
    origin : ndarray (3,)
        Lower corner of the level [cm].
    dx, h : float
        Cell size and cloud radius [cm].
    mirror : bool
        z = 0 is a mirror plane: the part of the cloud below it is the mirror image's
        and is dropped (the Neumann condition of the Poisson solve supplies it).

    Returns
    -------
    float
        The mass that fell outside the array [g] (the caller refuses when it is not 0).
    """
    n0, n1, n2 = rho.shape
    inv_vol = 1.0 / (dx * dx * dx)
    lost = 0.0
    for s in range(mass.shape[0]):
        idx, w = _cloud(pos[s], origin, dx, h, mirror)
        for m in range(w.shape[0]):
            i, j, k = idx[m, 0], idx[m, 1], idx[m, 2]
            if 0 <= i < n0 and 0 <= j < n1 and 0 <= k < n2:
                rho[i, j, k] += mass[s] * w[m] * inv_vol
            else:
                lost += mass[s] * w[m]
    return lost


@njit(cache=True)
def spline_acceleration(phi, pos, origin, dx, ng, h, mirror):
    """-grad phi at each sink: centred differences at the cell centres of its spline
    cloud, averaged with the deposit's weights (:func:`_cloud`).

    Parameters
    ----------
    phi : ndarray
        Ghosted potential of the level [erg/g] (one ghost layer is read).
    pos : ndarray (n, 3)
        Positions [cm], the cloud inside the active region.
    origin : ndarray (3,)
        Lower corner of the level's active cells [cm].
    dx, h : float
        Cell size and cloud radius [cm].
    ng : int
        Ghost layers of ``phi``.
    mirror : bool
        Only the cells above z = 0 are used (the images give the same x, y components).

    Returns
    -------
    ndarray (n, 3)
        Accelerations [cm/s^2].
    """
    n = pos.shape[0]
    out = np.zeros((n, 3))
    f = 0.5 / dx
    for s in range(n):
        idx, w = _cloud(pos[s], origin, dx, h, mirror)
        norm = w.sum()
        for m in range(w.shape[0]):
            i, j, k = idx[m, 0] + ng, idx[m, 1] + ng, idx[m, 2] + ng
            wm = w[m] / norm
            out[s, 0] -= wm * f * (phi[i + 1, j, k] - phi[i - 1, j, k])
            out[s, 1] -= wm * f * (phi[i, j + 1, k] - phi[i, j - 1, k])
            out[s, 2] -= wm * f * (phi[i, j, k + 1] - phi[i, j, k - 1])
    return out


@njit(cache=True)
def creation_candidates(rho, vx, vy, vz, phi, rho_thr, r_cells, lo, hi):
    """Cells that pass the local creation tests of Federrath et al. (2010, Sect. 2.2).

    A cell in [lo, hi) (ghosted indices) is a candidate when its density exceeds
    ``rho_thr``, the flow converges along every axis (each of the three one-sided
    divergences v_d[n + 1] - v_d[n] is negative) and its potential is the minimum of
    every cell within ``r_cells`` cell widths of it (ghost cells included, so a mirror
    image or a parent's interpolated value takes part).

    Returns
    -------
    ndarray (m, 3) of int64
        Ghosted indices of the candidates.
    """
    r = int(math.ceil(r_cells))
    r2 = r_cells * r_cells
    out = np.empty((0, 3), dtype=np.int64)
    found = []
    for i in range(lo[0], hi[0]):
        for j in range(lo[1], hi[1]):
            for k in range(lo[2], hi[2]):
                if not rho[i, j, k] > rho_thr:
                    continue
                if not (vx[i + 1, j, k] - vx[i, j, k] < 0.0
                        and vy[i, j + 1, k] - vy[i, j, k] < 0.0
                        and vz[i, j, k + 1] - vz[i, j, k] < 0.0):
                    continue
                p0 = phi[i, j, k]
                ok = True
                for a in range(-r, r + 1):
                    for b in range(-r, r + 1):
                        for c in range(-r, r + 1):
                            if a * a + b * b + c * c > r2 or (a == 0 and b == 0 and c == 0):
                                continue
                            if phi[i + a, j + b, k + c] < p0:
                                ok = False
                if ok:
                    found.append((i, j, k))
    if found:
        out = np.empty((len(found), 3), dtype=np.int64)
        for m in range(len(found)):
            out[m, 0], out[m, 1], out[m, 2] = found[m]
    return out


@njit(cache=True)
def pair_potential_energy(pos, mass, g_const):
    """-G sum_{i<j} m_i m_j / |x_i - x_j| [erg] of a set of point masses (cell centres).

    Parameters
    ----------
    pos : ndarray (n, 3)
        Positions [cm], all distinct.
    mass : ndarray (n,)
        Masses [g].
    """
    e = 0.0
    n = mass.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            d = math.sqrt((pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2
                          + (pos[i, 2] - pos[j, 2]) ** 2)
            e -= g_const * mass[i] * mass[j] / d
    return e


@njit(cache=True)
def enclosed_mass(rho, origin, dx, ng, x_s, radius):
    """Gas mass [g] of the active cells whose centres lie within ``radius`` of ``x_s``
    (ghosted ``rho`` with ``ng`` layers; lower corner ``origin`` of the active cells)."""
    n = (rho.shape[0] - 2 * ng, rho.shape[1] - 2 * ng, rho.shape[2] - 2 * ng)
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    for a in range(3):
        lo[a] = max(0, int(math.floor((x_s[a] - radius - origin[a]) / dx)))
        hi[a] = min(n[a], int(math.ceil((x_s[a] + radius - origin[a]) / dx)) + 1)
    m = 0.0
    for ia in range(lo[0], hi[0]):
        x = origin[0] + (ia + 0.5) * dx - x_s[0]
        for ja in range(lo[1], hi[1]):
            y = origin[1] + (ja + 0.5) * dx - x_s[1]
            for ka in range(lo[2], hi[2]):
                z = origin[2] + (ka + 0.5) * dx - x_s[2]
                if x * x + y * y + z * z <= radius * radius:
                    m += rho[ia + ng, ja + ng, ka + ng]
    return m * dx * dx * dx


@njit(cache=True)
def accrete(rho, vx, vy, vz, origin, dx, ng, x_s, v_s, m_bind, r_acc, rho_thr, g_const,
            check_bound):
    """Remove the gas above ``rho_thr`` within ``r_acc`` of one sink (Federrath et al.
    2010, Sect. 2.3) and return what it carried.

    A cell whose centre lies within r_acc of the sink gives its excess mass
    dm = (rho - rho_thr) dx^3 when (``check_bound``) that mass is bound to the sink and
    the gas around it, |u - v_s|^2 / 2 < G m_bind / r, and falls towards it,
    (u - v_s).(x - x_s) < 0 (the tests are skipped for the cell under the sink,
    r < dx / 2, and for a new sink, whose whole control volume has passed the creation
    tests).  The face velocities
    are kept: the gas momentum as the solver counts it (cell-centred velocity u, the
    mean of the two faces, times the cell's mass) loses dm u exactly.

    Parameters
    ----------
    rho, vx, vy, vz : ndarray
        Ghosted fields of the level; ``rho`` is updated in place.
    origin : ndarray (3,)
        Lower corner of the active cells [cm].
    x_s, v_s : ndarray (3,)
        Sink position [cm] and velocity [cm/s].
    m_bind, r_acc, rho_thr, g_const : float
        Mass the gas must be bound to [g] (the sink's plus the gas within r_acc, see
        grid.sinks), accretion radius [cm], threshold [g/cm^3], G (cgs).

    Returns
    -------
    ndarray (10,)
        [dm, dm u (3), dm x (3), dm x cross u (3)] summed over the accreted cells (cgs).
    """
    out = np.zeros(10)
    n0 = rho.shape[0] - 2 * ng
    n1 = rho.shape[1] - 2 * ng
    n2 = rho.shape[2] - 2 * ng
    vol = dx * dx * dx
    lo = np.empty(3, dtype=np.int64)
    hi = np.empty(3, dtype=np.int64)
    n = (n0, n1, n2)
    for a in range(3):
        lo[a] = max(0, int(math.floor((x_s[a] - r_acc - origin[a]) / dx)))
        hi[a] = min(n[a], int(math.ceil((x_s[a] + r_acc - origin[a]) / dx)) + 1)
    for ia in range(lo[0], hi[0]):
        x = origin[0] + (ia + 0.5) * dx
        i = ia + ng
        for ja in range(lo[1], hi[1]):
            y = origin[1] + (ja + 0.5) * dx
            j = ja + ng
            for ka in range(lo[2], hi[2]):
                z = origin[2] + (ka + 0.5) * dx
                k = ka + ng
                rx, ry, rz = x - x_s[0], y - x_s[1], z - x_s[2]
                r = math.sqrt(rx * rx + ry * ry + rz * rz)
                if r > r_acc or not rho[i, j, k] > rho_thr:
                    continue
                ux = 0.5 * (vx[i, j, k] + vx[i + 1, j, k])
                uy = 0.5 * (vy[i, j, k] + vy[i, j + 1, k])
                uz = 0.5 * (vz[i, j, k] + vz[i, j, k + 1])
                if check_bound and r >= 0.5 * dx:
                    wx, wy, wz = ux - v_s[0], uy - v_s[1], uz - v_s[2]
                    if 0.5 * (wx * wx + wy * wy + wz * wz) >= g_const * m_bind / r:
                        continue
                    if wx * rx + wy * ry + wz * rz >= 0.0:
                        continue
                dm = (rho[i, j, k] - rho_thr) * vol
                rho[i, j, k] = rho_thr
                out[0] += dm
                out[1] += dm * ux
                out[2] += dm * uy
                out[3] += dm * uz
                out[4] += dm * x
                out[5] += dm * y
                out[6] += dm * z
                out[7] += dm * (y * uz - z * uy)
                out[8] += dm * (z * ux - x * uz)
                out[9] += dm * (x * uy - y * ux)
    return out
