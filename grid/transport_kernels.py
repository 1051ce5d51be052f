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
"""

from __future__ import annotations

from numba import njit, prange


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


@njit(cache=True, parallel=True, error_model="numpy")
def mass_flux(rho, vd, od, dtdx, lo, hi, compression, flux):
    """Mass flux F = rho* v_d [g cm^-2 s^-1] on the lower d-faces of cells in [lo, hi).

    ``compression`` = 0: F = rho* v_d with rho* the van Leer value and v_d the face
    velocity at the step's start (Stone & Norman 1992).  = 1: both are advanced by half
    the step: rho* by the upwind cell's own compression, rho* (1 - dt/2 dv_d/dx) (the
    divergence term of a Hancock predictor), and v_d by its advection,
    v_d (1 - dt/2 dv_d/dx) with the centred derivative over the two neighbouring faces;
    with both the density update of a compressing flow is second order in dt.
    """
    a, b, c = od
    h = 0.5 * compression * dtdx
    for i in prange(lo[0], hi[0]):
        for j in range(lo[1], hi[1]):
            for k in range(lo[2], hi[2]):
                v = vd[i, j, k]
                r = upwind_value(rho[i - 2 * a, j - 2 * b, k - 2 * c],
                                 rho[i - a, j - b, k - c], rho[i, j, k],
                                 rho[i + a, j + b, k + c], v * dtdx)
                dv = (v - vd[i - a, j - b, k - c] if v >= 0.0
                      else vd[i + a, j + b, k + c] - v)
                vh = v * (1.0 - 0.5 * h * (vd[i + a, j + b, k + c] - vd[i - a, j - b, k - c]))
                flux[i, j, k] = r * (1.0 - h * dv) * vh


@njit(cache=True, parallel=True, error_model="numpy")
def update_density(rho, flux, od, dtdx, lo, hi, rho_new):
    """rho_new = rho - dt/dx (F[n + od] - F[n]) on cells in [lo, hi) [g/cm^3]."""
    a, b, c = od
    for i in prange(lo[0], hi[0]):
        for j in range(lo[1], hi[1]):
            for k in range(lo[2], hi[2]):
                rho_new[i, j, k] = rho[i, j, k] - dtdx * (
                    flux[i + a, j + b, k + c] - flux[i, j, k])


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
    a, b, c = od
    a1, b1, c1 = o1
    a2, b2, c2 = o2
    for i in prange(lo[0], hi[0]):
        for j in range(lo[1], hi[1]):
            for k in range(lo[2], hi[2]):
                f0 = flux[i, j, k]
                v0 = vd[i, j, k]
                vp = vd[i + a, j + b, k + c]
                v = upwind_value(vd[i - a, j - b, k - c], v0, vp,
                                 vd[i + 2 * a, j + 2 * b, k + 2 * c], 0.5 * (v0 + vp) * dtdx)
                g_flux[i, j, k] = 0.5 * (f0 + flux[i + a, j + b, k + c]) * v
                vbar = 0.5 * (vd[i - a1, j - b1, k - c1] + v0)
                v = upwind_value(vt1[i - 2 * a, j - 2 * b, k - 2 * c], vt1[i - a, j - b, k - c],
                                 vt1[i, j, k], vt1[i + a, j + b, k + c], vbar * dtdx)
                h1[i, j, k] = 0.5 * (flux[i - a1, j - b1, k - c1] + f0) * v
                vbar = 0.5 * (vd[i - a2, j - b2, k - c2] + v0)
                v = upwind_value(vt2[i - 2 * a, j - 2 * b, k - 2 * c], vt2[i - a, j - b, k - c],
                                 vt2[i, j, k], vt2[i + a, j + b, k + c], vbar * dtdx)
                h2[i, j, k] = 0.5 * (flux[i - a2, j - b2, k - c2] + f0) * v


@njit(cache=True, inline="always", error_model="numpy")
def _new_velocity(v, rho, rho_new, i, j, k, p, q, r, dflux, dtdx):
    """(v rho_f - dt/dx dflux) / rho_f_new on the face between n and n - (p, q, r)."""
    s = v * 0.5 * (rho[i, j, k] + rho[i - p, j - q, k - r]) - dtdx * dflux
    return s / (0.5 * (rho_new[i, j, k] + rho_new[i - p, j - q, k - r]))


@njit(cache=True, parallel=True, error_model="numpy")
def sweep_update(vd, vt1, vt2, rho, rho_new, g_flux, h1, h2, od, o1, o2, dtdx, lo, hi):
    """New v_d, v_t1, v_t2 on the active faces [lo, hi) from the sweep's momentum fluxes."""
    a, b, c = od
    a1, b1, c1 = o1
    a2, b2, c2 = o2
    for i in prange(lo[0], hi[0]):
        for j in range(lo[1], hi[1]):
            for k in range(lo[2], hi[2]):
                vd[i, j, k] = _new_velocity(vd[i, j, k], rho, rho_new, i, j, k, a, b, c,
                                            g_flux[i, j, k] - g_flux[i - a, j - b, k - c], dtdx)
                vt1[i, j, k] = _new_velocity(vt1[i, j, k], rho, rho_new, i, j, k, a1, b1, c1,
                                             h1[i + a, j + b, k + c] - h1[i, j, k], dtdx)
                vt2[i, j, k] = _new_velocity(vt2[i, j, k], rho, rho_new, i, j, k, a2, b2, c2,
                                             h2[i + a, j + b, k + c] - h2[i, j, k], dtdx)
