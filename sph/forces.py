"""Hydrodynamic accelerations: grad-h pressure force, artificial viscosity and
the grad-h correction of the kernel-softened gravity.

For particle i (Price & Monaghan 2007, eqs. 3.3-3.5 and 28; Price et al. 2018,
Phantom, eqs. 34 and 39; Monaghan & Gingold 1983)::

    a_i = - sum_j m_j [ (P_i / (Omega_i rho_i^2) + G zeta_i / (2 Omega_i)) grad_i W_ij(h_i)
                      + (P_j / (Omega_j rho_j^2) + G zeta_j / (2 Omega_j)) grad_i W_ij(h_j)
                      + Pi_ij (grad_i W_ij(h_i) + grad_i W_ij(h_j)) / 2 ]

    Pi_ij = (-alpha c_ij mu_ij + beta mu_ij^2) / rho_ij     if v_ij . r_ij < 0, else 0
    mu_ij = h_ij v_ij . r_ij / (r_ij^2 + 0.01 h_ij^2)

with pair means c_ij, rho_ij, h_ij (arithmetic).  The zeta terms are the
grad-h softening correction that keeps momentum and energy conserved when the
gravitational softening length is h (physics brief, 'SPH'); pass zeta = 0 for a
fixed softening.  The pairwise softened gravity itself is computed by the tree
(``sph.gravity``).

The same loop returns the signal-speed time step of each particle (Monaghan
1989; Bate 1995): ``dt_i = C h_i / (c_i + 1.2 (alpha c_i + beta max_j |mu_ij|))``.
"""

from __future__ import annotations

import math

from numba import njit, prange

from cases.eos import pressure, sound_speed2

from .kernel import SUPPORT, dw_cubic

#: Softening of mu_ij's denominator, in units of h_ij^2 (physics brief).
MU_EPSILON2 = 0.01
#: Weight of the viscous terms in the Courant signal speed (Monaghan 1989).
VISCOUS_SIGNAL_WEIGHT = 1.2


@njit(cache=True, parallel=True)
def hydro_accelerations(pos, vel, mass, h, rho, omega, zeta, press, cs, active,
                        start, count, nbr, av, G, acc, dt_courant):
    """Pressure + viscosity + grad-h gravity correction for the ``active`` particles.

    Parameters
    ----------
    pos, vel : (N, 3) float64
        Positions and (predicted) velocities of all particles.
    mass, h, rho, omega, zeta, press, cs : (N,) float64
        Masses, smoothing lengths, densities, grad-h terms Omega and zeta,
        pressures and sound speeds of all particles.
    active : (A,) int64
        Particles whose accelerations are computed.
    start, count, nbr : CSR int64
        For every active i, all j with r_ij < 2 max(h_i, h_j) (i itself may appear).
    av : (3,) float64
        ``[alpha, beta, courant]``.
    G : float
        Gravitational constant in the units used (0 switches the zeta term off).
    acc : (N, 3) float64
        Out: accelerations of the active rows (other rows untouched).
    dt_courant : (N,) float64
        Out: Courant time step of the active rows.
    """
    alpha = av[0]
    beta = av[1]
    courant = av[2]
    for a in prange(active.size):
        i = active[a]
        hi = h[i]
        hi4 = math.pi * hi * hi * hi * hi
        fi = press[i] / (omega[i] * rho[i] * rho[i]) + 0.5 * G * zeta[i] / omega[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        mu_max = 0.0
        for k in range(start[i], start[i] + count[i]):
            j = nbr[k]
            if j == i:
                continue
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            r = math.sqrt(r2)
            if r == 0.0:
                continue
            hj = h[j]
            qi = r / hi
            qj = r / hj
            if qi >= SUPPORT and qj >= SUPPORT:
                continue
            # |grad W| / r for each smoothing length: grad_i W = g * (x_i - x_j)
            gi = dw_cubic(qi) / (hi4 * r)
            gj = dw_cubic(qj) / (math.pi * hj * hj * hj * hj * r)
            fj = press[j] / (omega[j] * rho[j] * rho[j]) + 0.5 * G * zeta[j] / omega[j]
            s = fi * gi + fj * gj
            vr = ((vel[i, 0] - vel[j, 0]) * dx + (vel[i, 1] - vel[j, 1]) * dy
                  + (vel[i, 2] - vel[j, 2]) * dz)
            if vr < 0.0:
                hij = 0.5 * (hi + hj)
                mu = hij * vr / (r2 + MU_EPSILON2 * hij * hij)
                cij = 0.5 * (cs[i] + cs[j])
                rhoij = 0.5 * (rho[i] + rho[j])
                visc = (-alpha * cij * mu + beta * mu * mu) / rhoij
                s += 0.5 * visc * (gi + gj)
                if -mu > mu_max:
                    mu_max = -mu
            mj = mass[j]
            ax -= mj * s * dx
            ay -= mj * s * dy
            az -= mj * s * dz
        acc[i, 0] = ax
        acc[i, 1] = ay
        acc[i, 2] = az
        c = cs[i]
        dt_courant[i] = courant * hi / (c + VISCOUS_SIGNAL_WEIGHT * (alpha * c + beta * mu_max))


@njit(cache=True, parallel=True)
def eos_arrays(rho, eos, active, press, cs):
    """Pressure and sound speed of the ``active`` particles from the barotropic EOS."""
    for a in prange(active.size):
        i = active[a]
        press[i] = pressure(rho[i], eos)
        cs[i] = math.sqrt(sound_speed2(rho[i], eos))

