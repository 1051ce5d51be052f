"""Numba kernels of the matrix-free Poisson operators on cell-centred arrays.

The 7-point operator A = -dx^2 del^2 and the multigrid transfers of
:mod:`grid.poisson_kernels` applied directly to (nx, ny, nz) C-ordered arrays,
without an assembled matrix: the operators of :func:`laplacian_csr` and
:func:`prolongation_csr`, which they reproduce to round-off (the transfers apply
the tensor product one axis at a time, so their sums run in another order).
The boundary codes are those of :mod:`grid.poisson_kernels`.

Transfers along one axis are tables made once per level pair
(:func:`prolongation_table`, :func:`restriction_table`): entry counts, cell
indices and weights per cell; the 3-D weights are their products.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .poisson_kernels import DIRICHLET, NEUMANN, PERIODIC, _prolong_weights_1d

#: Most coarse cells a fine cell draws on along one axis (linear interpolation).
PROLONG_WIDTH = 2
#: Most fine cells that draw on one coarse cell along one axis (2I-1 .. 2I+2).
RESTRICT_WIDTH = 4


@njit(cache=True)
def face_diagonal(bc):
    """Diagonal change of a boundary cell per face: +1 Dirichlet, -1 Neumann, 0 periodic.

    Parameters
    ----------
    bc : int64 array (6,)
        Face codes (x-, x+, y-, y+, z-, z+).

    Returns
    -------
    float64 array (6,)
    """
    out = np.zeros(6, np.float64)
    for f in range(6):
        if bc[f] == DIRICHLET:
            out[f] = 1.0
        elif bc[f] == NEUMANN:
            out[f] = -1.0
    return out


@njit(cache=True, inline="always")
def _diagonal(i, j, k, nx, ny, nz, dface):
    """a_ii of cell (i, j, k): 6 plus the boundary faces' changes."""
    d = 6.0
    if i == 0:
        d += dface[0]
    if i == nx - 1:
        d += dface[1]
    if j == 0:
        d += dface[2]
    if j == ny - 1:
        d += dface[3]
    if k == 0:
        d += dface[4]
    if k == nz - 1:
        d += dface[5]
    return d


@njit(cache=True, parallel=True)
def apply_laplacian(x, bc, y):
    """y = A x for the dimensionless 7-point operator of :func:`laplacian_csr`.

    Parameters
    ----------
    x : float64 array (nx, ny, nz)
        Cell values.
    bc : int64 array (6,)
        Face codes; a periodic face couples to the opposite edge cell.
    y : float64 array (nx, ny, nz)
        Output (not aliasing ``x``).
    """
    nx, ny, nz = x.shape
    dface = face_diagonal(bc)
    px, py, pz = bc[0] == PERIODIC, bc[2] == PERIODIC, bc[4] == PERIODIC
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                diag = _diagonal(i, j, k, nx, ny, nz, dface)
                # the row order of laplacian_csr: x-, y-, z-, centre, z+, y+, x+
                s = 0.0
                if i > 0:
                    s -= x[i - 1, j, k]
                elif px:
                    s -= x[nx - 1, j, k]
                if j > 0:
                    s -= x[i, j - 1, k]
                elif py:
                    s -= x[i, ny - 1, k]
                if k > 0:
                    s -= x[i, j, k - 1]
                elif pz:
                    s -= x[i, j, nz - 1]
                s += diag * x[i, j, k]
                if k < nz - 1:
                    s -= x[i, j, k + 1]
                elif pz:
                    s -= x[i, j, 0]
                if j < ny - 1:
                    s -= x[i, j + 1, k]
                elif py:
                    s -= x[i, 0, k]
                if i < nx - 1:
                    s -= x[i + 1, j, k]
                elif px:
                    s -= x[0, j, k]
                y[i, j, k] = s


@njit(cache=True)
def prolongation_table(n_fine, n_coarse, lower_bc, upper_bc):
    """Coarse cells and weights of each fine cell along one axis.

    Returns
    -------
    count : int64 array (n_fine,)
        Entries of each fine cell (1 or 2).
    index : int64 array (n_fine, PROLONG_WIDTH)
        Coarse cells, in the order of :func:`prolongation_csr`'s entries.
    weight : float64 array (n_fine, PROLONG_WIDTH)
    """
    count = np.zeros(n_fine, np.int64)
    index = np.zeros((n_fine, PROLONG_WIDTH), np.int64)
    weight = np.zeros((n_fine, PROLONG_WIDTH), np.float64)
    idx = np.empty(PROLONG_WIDTH, np.int64)
    wts = np.empty(PROLONG_WIDTH, np.float64)
    for m in range(n_fine):
        n = _prolong_weights_1d(m, n_fine, n_coarse, lower_bc, upper_bc, idx, wts)
        count[m] = n
        for e in range(n):
            index[m, e] = idx[e]
            weight[m, e] = wts[e]
    return count, index, weight


@njit(cache=True)
def restriction_table(n_fine, n_coarse, lower_bc, upper_bc):
    """The transpose of :func:`prolongation_table`: fine cells and weights per coarse cell.

    Returns
    -------
    count : int64 array (n_coarse,)
        Entries of each coarse cell (1 to RESTRICT_WIDTH).
    index : int64 array (n_coarse, RESTRICT_WIDTH)
        Fine cells, ascending (the column order of the assembled transpose).
    weight : float64 array (n_coarse, RESTRICT_WIDTH)
    """
    p_count, p_index, p_weight = prolongation_table(n_fine, n_coarse, lower_bc, upper_bc)
    count = np.zeros(n_coarse, np.int64)
    index = np.zeros((n_coarse, RESTRICT_WIDTH), np.int64)
    weight = np.zeros((n_coarse, RESTRICT_WIDTH), np.float64)
    for m in range(n_fine):
        for e in range(p_count[m]):
            c = p_index[m, e]
            index[c, count[c]] = m
            weight[c, count[c]] = p_weight[m, e]
            count[c] += 1
    return count, index, weight


@njit(cache=True, parallel=True)
def prolong_add(xc, cx, ix, wx, cy, iy, wy, cz, iz, wz, t1, t2, v, y):
    """y = v + P xc: trilinear cell-centred prolongation of a coarse correction.

    P is the tensor product of the axes' linear interpolations, applied one axis at a
    time (z, y, then x).

    Parameters
    ----------
    xc : float64 array (mx, my, mz)
        Coarse values.
    cx, ix, wx, cy, iy, wy, cz, iz, wz
        :func:`prolongation_table` of each axis (fine extents nx, ny, nz).
    t1, t2 : float64 arrays (mx, my, nz) and (mx, ny, nz)
        Work space.
    v : float64 array (nx, ny, nz)
        Added fine values (may be ``y`` itself).
    y : float64 array (nx, ny, nz)
        Output.
    """
    nx, ny, nz = y.shape
    mx, my = xc.shape[0], xc.shape[1]
    for i in prange(mx):
        for j in range(my):
            for k in range(nz):
                s = 0.0
                for c in range(cz[k]):
                    s += wz[k, c] * xc[i, j, iz[k, c]]
                t1[i, j, k] = s
    for i in prange(mx):
        for j in range(ny):
            for k in range(nz):
                s = 0.0
                for b in range(cy[j]):
                    s += wy[j, b] * t1[i, iy[j, b], k]
                t2[i, j, k] = s
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                s = v[i, j, k]
                for a in range(cx[i]):
                    s += wx[i, a] * t2[ix[i, a], j, k]
                y[i, j, k] = s


@njit(cache=True, parallel=True)
def restrict(xf, cx, ix, wx, cy, iy, wy, cz, iz, wz, scale, t1, t2, yc):
    """yc = scale P^T xf: the transpose of :func:`prolong_add` (without the sum),
    one axis at a time (x, y, then z).

    Parameters
    ----------
    xf : float64 array (nx, ny, nz)
        Fine values.
    cx, ix, wx, cy, iy, wy, cz, iz, wz
        :func:`restriction_table` of each axis (coarse extents mx, my, mz).
    scale : float
        Factor of the transpose (1/2 with rediscretised operators, :class:`LevelPoisson`).
    t1, t2 : float64 arrays (mx, ny, nz) and (mx, my, nz)
        Work space.
    yc : float64 array (mx, my, mz)
        Output.
    """
    mx, my, mz = yc.shape
    ny, nz = xf.shape[1], xf.shape[2]
    for i in prange(mx):
        for j in range(ny):
            for k in range(nz):
                s = 0.0
                for a in range(cx[i]):
                    s += wx[i, a] * xf[ix[i, a], j, k]
                t1[i, j, k] = s
    for i in prange(mx):
        for j in range(my):
            for k in range(nz):
                s = 0.0
                for b in range(cy[j]):
                    s += wy[j, b] * t1[i, iy[j, b], k]
                t2[i, j, k] = s
    for i in prange(mx):
        for j in range(my):
            for k in range(mz):
                s = 0.0
                for c in range(cz[k]):
                    s += wz[k, c] * t2[i, j, iz[k, c]]
                yc[i, j, k] = scale * s


@njit(cache=True, parallel=True)
def red_black_sweep(b, bc, first, zero_guess, x):
    """One red-black Gauss-Seidel sweep of A x = b, in place.

    The cells of colour ``first`` ((i + j + k) % 2 == first) are relaxed, then the
    other colour with their new values.  From a zero guess the first colour gets
    b / a_ii (its neighbours, of the other colour, are zero).  Forward (first = 0)
    and backward (first = 1) sweeps are each other's transpose, so a V-cycle with
    one before and the other after the coarse correction is symmetric.  Periodic
    axes need even extents (the colours must alternate across the wrap), as every
    smoothed level of a rediscretised hierarchy has.

    Parameters
    ----------
    b : float64 array (nx, ny, nz)
        Right-hand side (a residual, in the multigrid).
    bc : int64 array (6,)
        Face codes.
    first : int
        Colour relaxed first (0 or 1).
    zero_guess : bool
        Start from x = 0 (``x`` is not read).
    x : float64 array (nx, ny, nz)
        The iterate, updated (not aliasing ``b``).
    """
    nx, ny, nz = b.shape
    dface = face_diagonal(bc)
    if zero_guess:
        for i in prange(nx):
            for j in range(ny):
                for k in range(nz):
                    if (i + j + k) % 2 == first:
                        x[i, j, k] = b[i, j, k] / _diagonal(i, j, k, nx, ny, nz, dface)
                    else:
                        x[i, j, k] = 0.0
    else:
        _relax_colour(b, bc, dface, first, x)
    _relax_colour(b, bc, dface, 1 - first, x)


@njit(cache=True, parallel=True)
def _relax_colour(b, bc, dface, colour, x):
    """x_ijk = (b_ijk + sum of the neighbours) / a_ii on the cells of one colour."""
    nx, ny, nz = b.shape
    px, py, pz = bc[0] == PERIODIC, bc[2] == PERIODIC, bc[4] == PERIODIC
    for i in prange(nx):
        for j in range(ny):
            for k in range((i + j + colour) % 2, nz, 2):
                s = b[i, j, k]
                if i > 0:
                    s += x[i - 1, j, k]
                elif px:
                    s += x[nx - 1, j, k]
                if i < nx - 1:
                    s += x[i + 1, j, k]
                elif px:
                    s += x[0, j, k]
                if j > 0:
                    s += x[i, j - 1, k]
                elif py:
                    s += x[i, ny - 1, k]
                if j < ny - 1:
                    s += x[i, j + 1, k]
                elif py:
                    s += x[i, 0, k]
                if k > 0:
                    s += x[i, j, k - 1]
                elif pz:
                    s += x[i, j, nz - 1]
                if k < nz - 1:
                    s += x[i, j, k + 1]
                elif pz:
                    s += x[i, j, 0]
                x[i, j, k] = s / _diagonal(i, j, k, nx, ny, nz, dface)
