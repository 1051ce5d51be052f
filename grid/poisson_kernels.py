"""Numba kernels for the grid Poisson solver: matrices, multipoles, interpolation.

All kernels work on cell-centred arrays in C order, shape (nx, ny, nz), with the
natural index ``(i * ny + j) * nz + k``.  Boundary conditions are given per face
as a length-6 int array ``bc`` for the faces (x-, x+, y-, y+, z-, z+) with the
codes :data:`DIRICHLET`, :data:`NEUMANN` and :data:`PERIODIC`.

Kernels trust their inputs (shapes, codes); :mod:`grid.poisson` validates them.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

#: Boundary value given on the face (potential known there).
DIRICHLET = 0
#: Zero normal derivative on the face (mirror plane).
NEUMANN = 1
#: Periodic wrap-around.
PERIODIC = 2


@njit(cache=True)
def _row_entries(i, j, k, shape, bc, cols, vals):
    """Entries of one row of A = -dx^2 del^2 (7-point), returns their count.

    A Dirichlet face uses the ghost value 2 phi_b - phi_in (second order, the
    boundary value phi_b sits on the face), which adds 1 to the diagonal and
    moves 2 phi_b to the right-hand side; a Neumann face uses phi_in (the
    diagonal loses 1).  Columns come out ascending except across periodic wraps.
    """
    ny, nz = shape[1], shape[2]
    centre = (i * ny + j) * nz + k
    idx = (i, j, k)
    strides = (ny * nz, nz, 1)
    diag = 6.0
    for a in range(3):
        for side in range(2):
            at_edge = idx[a] == 0 if side == 0 else idx[a] == shape[a] - 1
            if at_edge:
                code = bc[2 * a + side]
                if code == DIRICHLET:
                    diag += 1.0
                elif code == NEUMANN:
                    diag -= 1.0
    n = 0
    # Lower neighbours (x, y, z), the diagonal, upper neighbours (z, y, x).
    for a in range(3):
        if idx[a] > 0:
            cols[n] = centre - strides[a]
            vals[n] = -1.0
            n += 1
        elif bc[2 * a] == PERIODIC:
            cols[n] = centre + (shape[a] - 1) * strides[a]
            vals[n] = -1.0
            n += 1
    cols[n] = centre
    vals[n] = diag
    n += 1
    for b in range(3):
        a = 2 - b
        if idx[a] < shape[a] - 1:
            cols[n] = centre + strides[a]
            vals[n] = -1.0
            n += 1
        elif bc[2 * a + 1] == PERIODIC:
            cols[n] = centre - (shape[a] - 1) * strides[a]
            vals[n] = -1.0
            n += 1
    return n


@njit(cache=True, parallel=True)
def laplacian_csr(shape, lo, hi, bc):
    """CSR rows of A = -dx^2 del^2 for the local box ``lo <= (i, j, k) < hi``.

    Parameters
    ----------
    shape : int64 array (3,)
        Global cells (nx, ny, nz) of the level.
    lo, hi : int64 arrays (3,)
        Owned box (hi exclusive).
    bc : int64 array (6,)
        Face boundary codes.

    Returns
    -------
    indptr : int32 array (n_rows + 1,)
    indices : int32 array (nnz,)
        Natural (C-order) global column indices.
    data : float64 array (nnz,)
        Dimensionless entries: 6 + (Dirichlet faces) - (Neumann faces) on the
        diagonal, -1 for each neighbour.

    Notes
    -----
    Scaling by dx^2 keeps the entries O(1), so that the factorisations on the
    coarse levels do not mistake cgs-sized pivots (~1e-31) for zeros.
    """
    mx, my, mz = hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]
    n_rows = mx * my * mz
    counts = np.empty(n_rows, np.int64)
    for p in prange(mx):
        cols = np.empty(7, np.int64)
        vals = np.empty(7, np.float64)
        for q in range(my):
            for r in range(mz):
                row = (p * my + q) * mz + r
                counts[row] = _row_entries(p + lo[0], q + lo[1], r + lo[2], shape, bc,
                                           cols, vals)
    indptr = np.zeros(n_rows + 1, np.int32)
    total = 0
    for row in range(n_rows):
        total += counts[row]
        indptr[row + 1] = total
    indices = np.empty(total, np.int32)
    data = np.empty(total, np.float64)
    for p in prange(mx):
        cols = np.empty(7, np.int64)
        vals = np.empty(7, np.float64)
        for q in range(my):
            for r in range(mz):
                row = (p * my + q) * mz + r
                n = _row_entries(p + lo[0], q + lo[1], r + lo[2], shape, bc, cols, vals)
                start = indptr[row]
                for s in range(n):
                    indices[start + s] = cols[s]
                    data[start + s] = vals[s]
    return indptr, indices, data


@njit(cache=True)
def _prolong_weights_1d(m, n_fine, n_coarse, lower_bc, upper_bc, idx, wts):
    """Coarse cells and weights that interpolate fine cell ``m`` along one axis.

    Cell-centred linear interpolation: fine cell 2I (2I+1) sits a quarter of a
    coarse cell below (above) coarse centre I, weights 3/4 and 1/4.  Beyond the
    edge the ghost is -c_0 for Dirichlet (a correction vanishes on the face),
    +c_0 for Neumann, the wrapped cell for periodic.  An axis that is not
    coarsened (n_fine == n_coarse) injects.  Returns the number of entries (1-2).
    """
    if n_fine == n_coarse:
        idx[0] = m
        wts[0] = 1.0
        return 1
    c = m // 2
    other = c - 1 if m % 2 == 0 else c + 1
    idx[0] = c
    wts[0] = 0.75
    if 0 <= other < n_coarse:
        idx[1] = other
        wts[1] = 0.25
        return 2
    code = lower_bc if other < 0 else upper_bc
    if code == PERIODIC:
        idx[1] = other % n_coarse
        wts[1] = 0.25
        return 2
    if code == DIRICHLET:
        wts[0] = 0.5
    else:
        wts[0] = 1.0
    return 1


@njit(cache=True, parallel=True)
def prolongation_csr(fine_shape, coarse_shape, lo, hi, bc):
    """CSR rows of the trilinear cell-centred prolongation, coarse -> fine.

    Parameters
    ----------
    fine_shape, coarse_shape : int64 arrays (3,)
        Each coarse extent is the fine one halved or equal (axis not coarsened).
    lo, hi : int64 arrays (3,)
        Owned box of the fine level.
    bc : int64 array (6,)
        Face boundary codes (the same on every level).

    Returns
    -------
    indptr, indices, data
        Rows over the owned fine box, natural coarse column indices, weights
        (each row sums to 1 in the interior).
    """
    mx, my, mz = hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]
    n_rows = mx * my * mz
    cny, cnz = coarse_shape[1], coarse_shape[2]
    indptr = np.zeros(n_rows + 1, np.int32)
    counts = np.empty(n_rows, np.int64)
    for p in prange(mx):
        ix = np.empty(2, np.int64)
        iy = np.empty(2, np.int64)
        iz = np.empty(2, np.int64)
        w = np.empty(2, np.float64)
        nxw = _prolong_weights_1d(p + lo[0], fine_shape[0], coarse_shape[0], bc[0], bc[1],
                                  ix, w)
        for q in range(my):
            nyw = _prolong_weights_1d(q + lo[1], fine_shape[1], coarse_shape[1], bc[2],
                                      bc[3], iy, w)
            for r in range(mz):
                nzw = _prolong_weights_1d(r + lo[2], fine_shape[2], coarse_shape[2], bc[4],
                                          bc[5], iz, w)
                counts[(p * my + q) * mz + r] = nxw * nyw * nzw
    total = 0
    for row in range(n_rows):
        total += counts[row]
        indptr[row + 1] = total
    indices = np.empty(total, np.int32)
    data = np.empty(total, np.float64)
    for p in prange(mx):
        ix = np.empty(2, np.int64)
        iy = np.empty(2, np.int64)
        iz = np.empty(2, np.int64)
        wx = np.empty(2, np.float64)
        wy = np.empty(2, np.float64)
        wz = np.empty(2, np.float64)
        nxw = _prolong_weights_1d(p + lo[0], fine_shape[0], coarse_shape[0], bc[0], bc[1],
                                  ix, wx)
        for q in range(my):
            nyw = _prolong_weights_1d(q + lo[1], fine_shape[1], coarse_shape[1], bc[2],
                                      bc[3], iy, wy)
            for r in range(mz):
                nzw = _prolong_weights_1d(r + lo[2], fine_shape[2], coarse_shape[2], bc[4],
                                          bc[5], iz, wz)
                s = indptr[(p * my + q) * mz + r]
                for a in range(nxw):
                    for b in range(nyw):
                        for c in range(nzw):
                            indices[s] = (ix[a] * cny + iy[b]) * cnz + iz[c]
                            data[s] = wx[a] * wy[b] * wz[c]
                            s += 1
    return indptr, indices, data


@njit(cache=True, parallel=True)
def mass_moments(rho, origin, dx, mirror_z):
    """Mass, first and second moments of a cell-centred density about the origin.

    Parameters
    ----------
    rho : float64 array (nx, ny, nz)
        Density [g cm^-3].
    origin : float64 array (3,)
        Lower corner [cm].
    dx : float
        Cell size [cm].
    mirror_z : bool
        Add the image of every cell at -z (only z >= 0 stored).

    Returns
    -------
    float64 array (10,)
        [M, S_x, S_y, S_z, S_xx, S_yy, S_zz, S_xy, S_xz, S_yz] with
        S_a = sum m x_a [g cm], S_ab = sum m x_a x_b [g cm^2], each cell a point
        mass m = rho dx^3 at its centre.
    """
    nx, ny, nz = rho.shape
    dv = dx * dx * dx
    planes = np.zeros((nx, 10))
    for i in prange(nx):
        x = origin[0] + (i + 0.5) * dx
        acc = np.zeros(10)
        for j in range(ny):
            y = origin[1] + (j + 0.5) * dx
            for k in range(nz):
                z = origin[2] + (k + 0.5) * dx
                m = rho[i, j, k] * dv
                acc[0] += m
                acc[1] += m * x
                acc[2] += m * y
                acc[3] += m * z
                acc[4] += m * x * x
                acc[5] += m * y * y
                acc[6] += m * z * z
                acc[7] += m * x * y
                acc[8] += m * x * z
                acc[9] += m * y * z
        planes[i, :] = acc
    out = np.zeros(10)
    for i in range(nx):
        out += planes[i]
    if mirror_z:
        # The image at -z doubles every even moment and cancels the odd ones in z.
        out *= 2.0
        out[3] = 0.0
        out[8] = 0.0
        out[9] = 0.0
    return out


@njit(cache=True, parallel=True)
def multipole_potential(points, centre, mass, dipole, quad, grav):
    """Exterior multipole potential to quadrupole order at given points.

    phi(r) = -G [ M / d + p.d / d^3 + (1/2) Q_ab d_a d_b / d^5 ],  d = r - centre,
    with the traceless quadrupole Q_ab = sum m (3 x_a x_b - x^2 delta_ab)
    (Jackson 1999, eq. 4.10, with the sign for gravity).

    Parameters
    ----------
    points : float64 array (n, 3)
        Field points [cm].
    centre : float64 array (3,)
        Expansion centre [cm].
    mass : float
        Total mass [g].
    dipole : float64 array (3,)
        Dipole moment about ``centre`` [g cm].
    quad : float64 array (3, 3)
        Traceless quadrupole about ``centre`` [g cm^2].
    grav : float
        Gravitational constant [cm^3 g^-1 s^-2].

    Returns
    -------
    float64 array (n,)
        Potential [erg g^-1].
    """
    n = points.shape[0]
    out = np.empty(n)
    for p in prange(n):
        d0 = points[p, 0] - centre[0]
        d1 = points[p, 1] - centre[1]
        d2 = points[p, 2] - centre[2]
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        r = np.sqrt(r2)
        inv_r = 1.0 / r
        inv_r3 = inv_r / r2
        inv_r5 = inv_r3 / r2
        pd = dipole[0] * d0 + dipole[1] * d1 + dipole[2] * d2
        qdd = (quad[0, 0] * d0 * d0 + quad[1, 1] * d1 * d1 + quad[2, 2] * d2 * d2
               + 2.0 * (quad[0, 1] * d0 * d1 + quad[0, 2] * d0 * d2 + quad[1, 2] * d1 * d2))
        out[p] = -grav * (mass * inv_r + pd * inv_r3 + 0.5 * qdd * inv_r5)
    return out


@njit(cache=True)
def _cubic_weights(t):
    """Lagrange weights on nodes 0, 1, 2, 3 at position ``t`` (in node units), a tuple."""
    return (-(t - 1.0) * (t - 2.0) * (t - 3.0) / 6.0,
            t * (t - 2.0) * (t - 3.0) / 2.0,
            -t * (t - 1.0) * (t - 3.0) / 2.0,
            t * (t - 1.0) * (t - 2.0) / 6.0)


@njit(cache=True)
def _stencil_start(s, n, mirror):
    """First of four nodes around fractional index ``s``; kept inside [0, n-4]
    unless ``mirror`` lets it reach below 0 through the reflection."""
    i0 = int(np.floor(s)) - 1
    if i0 > n - 4:
        i0 = n - 4
    if i0 < 0 and not mirror:
        i0 = 0
    return i0


@njit(cache=True)
def _mirror_index(m):
    """Cell index across the z = 0 mirror plane (cell -1 is cell 0's image)."""
    return m if m >= 0 else -m - 1


@njit(cache=True, parallel=True)
def interpolate_cubic(phi, origin, dx, points, mirror_z):
    """Tricubic Lagrange interpolation of a cell-centred field at given points.

    Fourth-order accurate (error O(dx^4 phi'''')); near the array edge the
    four-point stencil shifts inward (one-sided, same order).  With
    ``mirror_z`` the field is continued evenly across z = 0.

    Parameters
    ----------
    phi : float64 array (nx, ny, nz)
        Cell-centred values.
    origin : float64 array (3,)
        Lower corner of the array's grid [cm].
    dx : float
        Cell size [cm].
    points : float64 array (n, 3)
        Positions [cm], inside the grid.
    mirror_z : bool
        Even continuation of ``phi`` across z = 0 (the lower z edge).

    Returns
    -------
    float64 array (n,)
    """
    nx, ny, nz = phi.shape
    n = points.shape[0]
    out = np.empty(n)
    for p in prange(n):
        sx = (points[p, 0] - origin[0]) / dx - 0.5
        sy = (points[p, 1] - origin[1]) / dx - 0.5
        sz = (points[p, 2] - origin[2]) / dx - 0.5
        i0 = _stencil_start(sx, nx, False)
        j0 = _stencil_start(sy, ny, False)
        k0 = _stencil_start(sz, nz, mirror_z)
        wx = _cubic_weights(sx - i0)
        wy = _cubic_weights(sy - j0)
        wz = _cubic_weights(sz - k0)
        acc = 0.0
        for a in range(4):
            for b in range(4):
                row = 0.0
                for c in range(4):
                    row += wz[c] * phi[i0 + a, j0 + b, _mirror_index(k0 + c)]
                acc += wx[a] * wy[b] * row
        out[p] = acc
    return out


@njit(cache=True)
def _cube_potential_kernel(x, y, z):
    """Antiderivative F with phi_box = -G rho sum_corners (+-) F (MacMillan 1930).

    F(x,y,z) = xy ln(z + r) + yz ln(x + r) + zx ln(y + r)
               - x^2/2 atan(yz / (x r)) - y^2/2 atan(zx / (y r)) - z^2/2 atan(xy / (z r)).
    Terms whose prefactor vanishes are skipped (their limits are 0).
    """
    r = np.sqrt(x * x + y * y + z * z)
    f = 0.0
    if x != 0.0 and y != 0.0:
        f += x * y * np.log(z + r)
    if y != 0.0 and z != 0.0:
        f += y * z * np.log(x + r)
    if z != 0.0 and x != 0.0:
        f += z * x * np.log(y + r)
    if x != 0.0:
        f -= 0.5 * x * x * np.arctan(y * z / (x * r))
    if y != 0.0:
        f -= 0.5 * y * y * np.arctan(z * x / (y * r))
    if z != 0.0:
        f -= 0.5 * z * z * np.arctan(x * y / (z * r))
    return f


@njit(cache=True)
def cell_green(di, dj, dk, dx, near):
    """Potential at offset (di, dj, dk) cells of a unit-density cube cell, / (-G).

    Exact integral of 1/|r - r'| over the cube (edge dx) for offsets with
    max(|di|, |dj|, |dk|) <= ``near``; beyond, the point-mass value dx^3 / r,
    whose relative error is 0.0056 (dx / r)^4 (a cube has no quadrupole; this is
    its hexadecapole).  The exact formula loses ~eps (r / dx)^3 to cancellation.

    Returns
    -------
    float
        Integral of 1/|r - r'| over the cell [cm^2].
    """
    if max(abs(di), abs(dj), abs(dk)) > near:
        r = dx * np.sqrt(float(di * di + dj * dj + dk * dk))
        return dx * dx * dx / r
    h = 0.5 * dx
    x0, y0, z0 = di * dx, dj * dx, dk * dx
    total = 0.0
    for a in range(2):
        xa = x0 - h if a == 0 else x0 + h
        for b in range(2):
            yb = y0 - h if b == 0 else y0 + h
            for c in range(2):
                zc = z0 - h if c == 0 else z0 + h
                sign = 1.0 if (a + b + c) % 2 == 1 else -1.0
                total += sign * _cube_potential_kernel(xa, yb, zc)
    return total


@njit(cache=True, parallel=True)
def free_space_green(nx, ny, nz, dx, near):
    """Green's array for Hockney zero padding, shape (2nx, 2ny, 2nz), / (-G).

    Element (i, j, k) holds :func:`cell_green` at the signed offset
    (i or i - 2nx, ...), the wrapped layout that a cyclic convolution needs.
    """
    gx, gy, gz = 2 * nx, 2 * ny, 2 * nz
    out = np.zeros((gx, gy, gz))
    for i in prange(gx):
        di = i if i <= nx else i - gx
        for j in range(gy):
            dj = j if j <= ny else j - gy
            for k in range(gz):
                dk = k if k <= nz else k - gz
                out[i, j, k] = cell_green(di, dj, dk, dx, near)
    return out


@njit(cache=True, parallel=True)
def poisson_rhs(rho, source_scale, faces, bc):
    """Right-hand side b of A phi = b with A = -dx^2 del^2 and face boundary values.

    b = -4 pi G dx^2 rho + 2 phi_b on every Dirichlet face of a boundary cell
    (the ghost value 2 phi_b - phi_in of :func:`laplacian_csr`).

    Parameters
    ----------
    rho : float64 array (nx, ny, nz)
        Density [g cm^-3].
    source_scale : float
        4 pi G dx^2 [erg g^-1 per g cm^-3].
    faces : tuple of six float64 arrays
        Potential on the faces (x-, x+, y-, y+, z-, z+) [erg g^-1], shapes
        (ny, nz), (ny, nz), (nx, nz), (nx, nz), (nx, ny), (nx, ny); ignored (may
        be empty) where ``bc`` is not Dirichlet.
    bc : int64 array (6,)
        Face boundary codes.

    Returns
    -------
    float64 array (nx, ny, nz)
        b [erg g^-1].
    """
    nx, ny, nz = rho.shape
    b = np.empty_like(rho)
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                b[i, j, k] = -source_scale * rho[i, j, k]
    if bc[0] == DIRICHLET:
        b[0, :, :] += 2.0 * faces[0]
    if bc[1] == DIRICHLET:
        b[nx - 1, :, :] += 2.0 * faces[1]
    if bc[2] == DIRICHLET:
        b[:, 0, :] += 2.0 * faces[2]
    if bc[3] == DIRICHLET:
        b[:, ny - 1, :] += 2.0 * faces[3]
    if bc[4] == DIRICHLET:
        b[:, :, 0] += 2.0 * faces[4]
    if bc[5] == DIRICHLET:
        b[:, :, nz - 1] += 2.0 * faces[5]
    return b


@njit(cache=True, parallel=True)
def truncation_norm(phi):
    """2-norm of the leading truncation error of A = -dx^2 del^2_h (7-point) on phi.

    A_h phi - A phi = -(dx^2 / 12) sum_a dx^2 d^4 phi / dx_a^4 + O(dx^6), estimated with
    the fourth differences of ``phi`` itself, tau = (1 / 12) sum_a delta_a^4 phi, on the
    cells whose 5-point stencils fit in the array (same units as the right-hand side
    b = -4 pi G dx^2 rho of :func:`poisson_rhs`).

    Parameters
    ----------
    phi : ndarray (nx, ny, nz)
        A potential of the level [erg/g] (the last solution).

    Returns
    -------
    float
        ||tau||_2 [erg/g], over the interior cells.
    """
    nx, ny, nz = phi.shape
    part = np.zeros(nx)
    for i in prange(2, nx - 2):
        s = 0.0
        for j in range(2, ny - 2):
            for k in range(2, nz - 2):
                c = 6.0 * phi[i, j, k]
                t = (phi[i - 2, j, k] - 4.0 * phi[i - 1, j, k] + c - 4.0 * phi[i + 1, j, k]
                     + phi[i + 2, j, k])
                t += (phi[i, j - 2, k] - 4.0 * phi[i, j - 1, k] + c - 4.0 * phi[i, j + 1, k]
                      + phi[i, j + 2, k])
                t += (phi[i, j, k - 2] - 4.0 * phi[i, j, k - 1] + c - 4.0 * phi[i, j, k + 1]
                      + phi[i, j, k + 2])
                t /= 12.0
                s += t * t
        part[i] = s
    return np.sqrt(part.sum())
