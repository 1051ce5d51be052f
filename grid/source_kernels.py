"""Source-step kernels: pressure gradient, gravity and von Neumann-Richtmyer viscosity.

Finite differences on the staggered mesh (Stone & Norman 1992, Section 3.2): the face
velocity v_d[n] (lower d-face of cell n) is accelerated by

    dv_d/dt = -(P[n] - P[n - od]) / (dx rho_f) - (phi[n] - phi[n - od]) / dx
              - (q_d[n] - q_d[n - od]) / (dx rho_f),     rho_f = (rho[n] + rho[n - od]) / 2,

with the artificial viscous pressure of a zone along d (docs/grid.md, 'Viscosity')

    q_d = C_visc rho (dv)^2  if dv = v_d[n + od] - v_d[n] < 0, else 0,

which is ZEUS's quadratic term q = (l dv/dx)^2 rho with l = sqrt(C_visc) dx
(ZEUS's qcon = sqrt(C_visc)).  The viscous stress and the pressure are computed from the
same (old) velocities and density, then the three components are updated.
The loops index with unsigned integers, as those of :mod:`grid.transport_kernels`.
"""

from __future__ import annotations

from numba import njit, prange, uint64

from .heating import effective_pressure
from .transport_kernels import unsigned3


@njit(cache=True, inline="always", error_model="numpy")
def viscous_pressure(rho, dv, c_visc):
    """q = C_visc rho dv^2 for a compressive jump dv < 0 [dyn/cm^2]."""
    if dv < 0.0:
        return c_visc * rho * dv * dv
    return 0.0


@njit(cache=True, parallel=True, error_model="numpy")
def zone_pressures(rho, vx, vy, vz, eos, heat, c_visc, lo, hi, p, qx, qy, qz):
    """Effective pressure and the viscous pressures q_x, q_y, q_z on cells in [lo, hi)."""
    l0, l1, l2 = unsigned3(lo)
    u0, u1, u2 = unsigned3(hi)
    one = uint64(1)
    for ii in prange(u0 - l0):
        i = l0 + uint64(ii)
        for j in range(l1, u1):
            for k in range(l2, u2):
                r = rho[i, j, k]
                p[i, j, k] = effective_pressure(r, eos, heat)
                qx[i, j, k] = viscous_pressure(r, vx[i + one, j, k] - vx[i, j, k], c_visc)
                qy[i, j, k] = viscous_pressure(r, vy[i, j + one, k] - vy[i, j, k], c_visc)
                qz[i, j, k] = viscous_pressure(r, vz[i, j, k + one] - vz[i, j, k], c_visc)


@njit(cache=True, parallel=True, error_model="numpy")
def accelerate(vx, vy, vz, rho, p, qx, qy, qz, phi, dt, dx, lo, hi):
    """Apply pressure, viscous and gravitational accelerations to faces in [lo, hi)."""
    f = dt / dx
    l0, l1, l2 = unsigned3(lo)
    u0, u1, u2 = unsigned3(hi)
    one = uint64(1)
    for ii in prange(u0 - l0):
        i = l0 + uint64(ii)
        for j in range(l1, u1):
            for k in range(l2, u2):
                r = rho[i, j, k]
                ph = phi[i, j, k]
                pq = p[i, j, k]
                m = i - one
                rf = 0.5 * (r + rho[m, j, k])
                vx[i, j, k] -= f * ((pq - p[m, j, k] + qx[i, j, k] - qx[m, j, k]) / rf
                                    + ph - phi[m, j, k])
                m = j - one
                rf = 0.5 * (r + rho[i, m, k])
                vy[i, j, k] -= f * ((pq - p[i, m, k] + qy[i, j, k] - qy[i, m, k]) / rf
                                    + ph - phi[i, m, k])
                m = k - one
                rf = 0.5 * (r + rho[i, j, m])
                vz[i, j, k] -= f * ((pq - p[i, j, m] + qz[i, j, k] - qz[i, j, m]) / rf
                                    + ph - phi[i, j, m])


@njit(cache=True, error_model="numpy")
def plane_pressures(rho, eos, heat, out):
    """Effective pressure of every cell of a 2-D plane of densities (rho, out: (m1, m2))."""
    for a in range(rho.shape[0]):
        for b in range(rho.shape[1]):
            out[a, b] = effective_pressure(rho[a, b], eos, heat)
