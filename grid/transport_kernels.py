"""Transport-step kernels: van Leer upwind advection along one axis (ZEUS, Stone & Norman 1992).

One sweep along axis ``d`` (offset triple ``od``) updates the density and all three
velocity components with the *same* mass fluxes ("consistent transport",
Stone & Norman 1992, Section 4.1 and eqs. 50-58):

- mass flux at the lower d-face of cell n: F = rho* v_d, rho* the van Leer
  (harmonic-mean slope) upwind value at the face, second order in space and time;
- rho' = rho - dt/dx (F[n + od] - F[n]);
- the d-momentum s_d = v_d (rho[n] + rho[n - od]) / 2 lives on d-faces; its flux through
  the cell centre between faces n and n + od is (F[n] + F[n + od]) / 2 times the
  upwinded v_d there;
- a transverse momentum s_t on t-faces is carried through d-faces with the mass flux
  averaged over the two cells sharing the t-face, (F[n - ot] + F[n]) / 2, times the
  upwinded v_t;
- velocities follow from the new momenta and the new face densities.

All arrays are cell-shaped with ghosts (ZEUS convention: v_x[i, j, k] sits on the lower
x-face of cell i).  Index ranges ``lo``/``hi`` are half-open and chosen by the caller
(:mod:`grid.simulation`); the kernels trust them.

The loops index with unsigned integers (:func:`unsigned3`): numba then emits no
negative-index wraparound, whose per-access select turned the shifted loads of the
inner loops into gathers (about 10x slower, docs/grid.md, *Performance notes*).  Every
index the callers' ranges produce is >= 0, so the arithmetic is unchanged.
"""

from __future__ import annotations

from numba import njit, prange, uint64


@njit(cache=True, inline="always")
def unsigned3(t):
    """An index triple (offsets or a range bound, all >= 0) as unsigned integers."""
    return uint64(t[0]), uint64(t[1]), uint64(t[2])


@njit(cache=True, inline="always", error_model="numpy")
def van_leer_slope(qm, q0, qp):
    """Harmonic-mean (van Leer 1977) monotone slope of q0 per cell; 0 at extrema.

    Written as a select so that the loops stay branch-free (the division by a zero
    dl + dr only happens where the result is discarded; error_model="numpy").
    """
    dl = q0 - qm
    dr = qp - q0
    prod = dl * dr
    s = 2.0 * prod / (dl + dr)
    return s if prod > 0.0 else 0.0


@njit(cache=True, inline="always", error_model="numpy")
def upwind_value(qm2, qm1, q0, qp1, courant):
    """Time-centred van Leer value at the face between qm1 and q0.

    ``courant`` = v dt / dx of the face velocity; the upwind cell is qm1 for
    courant >= 0 and q0 otherwise (Stone & Norman 1992, eq. 48).
    """
    up = qm1 + 0.5 * (1.0 - courant) * van_leer_slope(qm2, qm1, q0)
    down = q0 - 0.5 * (1.0 + courant) * van_leer_slope(qm1, q0, qp1)
    return up if courant >= 0.0 else down


@njit(cache=True, inline="always", error_model="numpy")
def _flux_row(rho, vd, i, j, a, b, c, dtdx, h, k0, k1, flux):
    """F = rho* v_d on the lower d-faces of cells (i, j, k0 .. k1 - 1).

    ``h`` = 0: rho* is the van Leer value and v_d the face velocity at the step's start
    (Stone & Norman 1992).  ``h`` = dt / (2 dx): both are advanced by half the step, rho*
    by the upwind cell's own compression, rho* (1 - dt/2 dv_d/dx) (the divergence term
    of a Hancock predictor), and v_d by its advection, v_d (1 - dt/2 dv_d/dx) with the
    centred derivative over the face's two neighbours: the density update of a
    compressing flow is then second order in dt.  With h = 0 the extra factors are
    exactly 1.
    """
    two = uint64(2)
    for k in range(k0, k1):
        v = vd[i, j, k]
        r = upwind_value(rho[i - two * a, j - two * b, k - two * c],
                         rho[i - a, j - b, k - c], rho[i, j, k],
                         rho[i + a, j + b, k + c], v * dtdx)
        vm = vd[i - a, j - b, k - c]
        vp = vd[i + a, j + b, k + c]
        dv = v - vm if v >= 0.0 else vp - v
        flux[i, j, k] = r * (1.0 - h * dv) * (v * (1.0 - 0.5 * h * (vp - vm)))


@njit(cache=True, inline="always", error_model="numpy")
def _density_row(rho, flux, i, j, a, b, c, dtdx, k0, k1, rho_new):
    """rho_new = rho - dt/dx (F[n + od] - F[n]) on cells (i, j, k0 .. k1 - 1)."""
    for k in range(k0, k1):
        rho_new[i, j, k] = rho[i, j, k] - dtdx * (flux[i + a, j + b, k + c] - flux[i, j, k])


@njit(cache=True, parallel=True, error_model="numpy")
def mass_flux_density(rho, vd, axis, dtdx, lo, hi, compression, flux, rho_new):
    """The mass flux and the new density of one sweep along ``axis``, in one pass.

    ``compression``: 0 (the ZEUS mass flux) or 1 (face density and velocity at the half
    step, :func:`_flux_row`).

    F = rho* v_d [g cm^-2 s^-1] on the lower d-faces of the cells in [lo, hi), and
    rho_new = rho - dt/dx (F[n + od] - F[n]) [g/cm^3] on the cells of [lo, hi) but the
    last along d (whose upper face is outside).  Each thread takes whole lines along d
    (across: the prange axis), so a row of fluxes is differenced while it is still in
    cache: along x and y the new density of row n - od follows the fluxes of row n;
    along z (the contiguous axis) the density follows the fluxes within the row.
    """
    l0, l1, l2 = unsigned3(lo)
    u0, u1, u2 = unsigned3(hi)
    one = uint64(1)
    zero = uint64(0)
    h = 0.5 * compression * dtdx
    if axis == 0:
        for jj in prange(u1 - l1):
            j = l1 + uint64(jj)
            for i in range(l0, u0):
                _flux_row(rho, vd, i, j, one, zero, zero, dtdx, h, l2, u2, flux)
                if i > l0:
                    _density_row(rho, flux, i - one, j, one, zero, zero, dtdx, l2, u2, rho_new)
    elif axis == 1:
        for ii in prange(u0 - l0):
            i = l0 + uint64(ii)
            for j in range(l1, u1):
                _flux_row(rho, vd, i, j, zero, one, zero, dtdx, h, l2, u2, flux)
                if j > l1:
                    _density_row(rho, flux, i, j - one, zero, one, zero, dtdx, l2, u2, rho_new)
    else:
        for ii in prange(u0 - l0):
            i = l0 + uint64(ii)
            for j in range(l1, u1):
                _flux_row(rho, vd, i, j, zero, zero, one, dtdx, h, l2, u2, flux)
                _density_row(rho, flux, i, j, zero, zero, one, dtdx, l2, u2 - one, rho_new)


@njit(cache=True, parallel=True, error_model="numpy")
def momentum_fluxes(vd, vt1, vt2, flux, od, o1, o2, dtdx, lo, hi, g_flux, h1, h2):
    """The three momentum fluxes of one sweep on [lo, hi), in one pass.

    - G[n]: flux of s_d through the cell centre between d-faces n and n + od, the mean
      of the two mass fluxes times v_d upwinded with the mean of the two face speeds;
    - H1[n], H2[n]: fluxes of s_t1, s_t2 through the d-face n, the mass flux averaged
      over the two cells sharing the t-face times v_t upwinded along d.

    The caller's range (d: ng-1 .. ng+n, across: active) covers every G and H the
    update needs; the extra layer on each side is computed and not used, which keeps
    the loop free of position tests.
    """
    a, b, c = unsigned3(od)
    a1, b1, c1 = unsigned3(o1)
    a2, b2, c2 = unsigned3(o2)
    l0, l1, l2 = unsigned3(lo)
    u0, u1, u2 = unsigned3(hi)
    two = uint64(2)
    for ii in prange(u0 - l0):
        i = l0 + uint64(ii)
        for j in range(l1, u1):
            for k in range(l2, u2):
                f0 = flux[i, j, k]
                v0 = vd[i, j, k]
                vp = vd[i + a, j + b, k + c]
                v = upwind_value(vd[i - a, j - b, k - c], v0, vp,
                                 vd[i + two * a, j + two * b, k + two * c],
                                 0.5 * (v0 + vp) * dtdx)
                g_flux[i, j, k] = 0.5 * (f0 + flux[i + a, j + b, k + c]) * v
                vbar = 0.5 * (vd[i - a1, j - b1, k - c1] + v0)
                v = upwind_value(vt1[i - two * a, j - two * b, k - two * c],
                                 vt1[i - a, j - b, k - c], vt1[i, j, k],
                                 vt1[i + a, j + b, k + c], vbar * dtdx)
                h1[i, j, k] = 0.5 * (flux[i - a1, j - b1, k - c1] + f0) * v
                vbar = 0.5 * (vd[i - a2, j - b2, k - c2] + v0)
                v = upwind_value(vt2[i - two * a, j - two * b, k - two * c],
                                 vt2[i - a, j - b, k - c], vt2[i, j, k],
                                 vt2[i + a, j + b, k + c], vbar * dtdx)
                h2[i, j, k] = 0.5 * (flux[i - a2, j - b2, k - c2] + f0) * v


@njit(cache=True, inline="always", error_model="numpy")
def _new_velocity(v, rho, rho_new, i, j, k, p, q, r, dflux, dtdx):
    """(v rho_f - dt/dx dflux) / rho_f_new on the face between n and n - (p, q, r)."""
    s = v * 0.5 * (rho[i, j, k] + rho[i - p, j - q, k - r]) - dtdx * dflux
    return s / (0.5 * (rho_new[i, j, k] + rho_new[i - p, j - q, k - r]))


@njit(cache=True, parallel=True, error_model="numpy")
def sweep_update(vd, vt1, vt2, rho, rho_new, g_flux, h1, h2, od, o1, o2, dtdx, lo, hi):
    """New v_d, v_t1, v_t2 on the active faces [lo, hi) from the sweep's momentum fluxes."""
    a, b, c = unsigned3(od)
    a1, b1, c1 = unsigned3(o1)
    a2, b2, c2 = unsigned3(o2)
    l0, l1, l2 = unsigned3(lo)
    u0, u1, u2 = unsigned3(hi)
    for ii in prange(u0 - l0):
        i = l0 + uint64(ii)
        for j in range(l1, u1):
            for k in range(l2, u2):
                vd[i, j, k] = _new_velocity(vd[i, j, k], rho, rho_new, i, j, k, a, b, c,
                                            g_flux[i, j, k] - g_flux[i - a, j - b, k - c], dtdx)
                vt1[i, j, k] = _new_velocity(vt1[i, j, k], rho, rho_new, i, j, k, a1, b1, c1,
                                             h1[i + a, j + b, k + c] - h1[i, j, k], dtdx)
                vt2[i, j, k] = _new_velocity(vt2[i, j, k], rho, rho_new, i, j, k, a2, b2, c2,
                                             h2[i + a, j + b, k + c] - h2[i, j, k], dtdx)


@njit(cache=True, parallel=True)
def copy_field(dst, src):
    """dst[...] = src for two 3-D arrays of one shape, on the thread team (a DMDA-held
    density takes the sweep's new density this way, grid.levels.Level.commit_density)."""
    for i in prange(src.shape[0]):
        for j in range(src.shape[1]):
            for k in range(src.shape[2]):
                dst[i, j, k] = src[i, j, k]
