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
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from cases.eos import pressure, sound_speed2

from .kernel import SUPPORT

#: Softening of mu_ij's denominator, in units of h_ij^2 (physics brief).
MU_EPSILON2 = 0.01
#: Weight of the viscous terms in the Courant signal speed (Monaghan 1989).
VISCOUS_SIGNAL_WEIGHT = 1.2


class Viscosity(NamedTuple):
    """Artificial viscosity and Courant parameters (``sph.av_alpha``, ``sph.av_beta``,
    ``sph.courant``)."""

    alpha: float
    beta: float
    courant: float


class Neighbours(NamedTuple):
    """Compressed neighbour rows indexed by particle: row i is
    ``nbr[start[i]:start[i] + count[i]]``."""

    start: np.ndarray
    count: np.ndarray
    nbr: np.ndarray


#: Columns of the per-particle table read by the pair loop (:func:`hydro_table`): one
#: 64-byte row per neighbour instead of seven separate arrays.
COL_H, COL_INV_H, COL_F, COL_RHO, COL_CS, COL_MASS = 0, 1, 2, 3, 4, 5
TABLE_COLUMNS = 8


@njit(cache=True, parallel=True)
def hydro_table(rows, mass, h, rho, omega, zeta, press, cs, G, table):
    """Fill ``table[rows]`` (N, TABLE_COLUMNS) with what the pair loop needs of a particle.

    ``F = P / (Omega rho^2) + G zeta / (2 Omega)``, the factor of both kernel
    gradients of the particle in the equation of motion (module docstring),
    plus h, 1/h, rho, c_s and m.
    """
    for a in prange(rows.size):
        i = rows[a]
        table[i, COL_H] = h[i]
        table[i, COL_INV_H] = 1.0 / h[i]
        table[i, COL_F] = press[i] / (omega[i] * rho[i] * rho[i]) + 0.5 * G * zeta[i] / omega[i]
        table[i, COL_RHO] = rho[i]
        table[i, COL_CS] = cs[i]
        table[i, COL_MASS] = mass[i]
        for c in range(COL_MASS + 1, TABLE_COLUMNS):
            table[i, c] = 0.0


#: fastmath flags of the pair loop (no nnan/ninf: excluded pairs are selected away).
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


@njit(cache=True, inline="always")
def _dw_select(q):
    """dw/dq of the M4 kernel (``sph.kernel.dw_cubic``), branch-free; 0 for q >= 2."""
    t = max(SUPPORT - q, 0.0)
    return q * (-3.0 + 2.25 * q) if q < 1.0 else -0.75 * t * t


@njit(cache=True, parallel=True, fastmath=_FAST)
def hydro_accelerations(pos, vel, table, active, nbrs, visc, acc, dt_courant):
    """Pressure + viscosity + grad-h gravity correction for the ``active`` particles.

    Parameters
    ----------
    pos, vel : (N, 3) float64
        Positions and (predicted) velocities of all particles.
    table : (N, TABLE_COLUMNS) float64
        Per-particle h, 1/h, F, rho, c_s, m (:func:`hydro_table`; G enters through F,
        and zeta = 0 switches the softening term off).
    active : (A,) int64
        Particles whose accelerations are computed.
    nbrs : Neighbours
        For every active i, all j with r_ij < 2 max(h_i, h_j) (i itself may appear;
        pairs outside both supports and pairs at r = 0 add nothing, to the
        accelerations and to the Courant step alike).
    visc : Viscosity
    acc : (N, 3) float64
        Out: accelerations of the active rows (other rows untouched).
    dt_courant : (N,) float64
        Out: Courant time step of the active rows.
    """
    alpha = visc.alpha
    beta = visc.beta
    start = nbrs.start
    count = nbrs.count
    nbr = nbrs.nbr
    inv_pi = 1.0 / math.pi
    for a in prange(active.size):
        i = active[a]
        hi = table[i, COL_H]
        inv_hi = table[i, COL_INV_H]
        gi_norm = inv_pi * inv_hi * inv_hi * inv_hi * inv_hi
        fi = table[i, COL_F]
        rho_i = table[i, COL_RHO]
        cs_i = table[i, COL_CS]
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2]
        vxi = vel[i, 0]
        vyi = vel[i, 1]
        vzi = vel[i, 2]
        ax = 0.0
        ay = 0.0
        az = 0.0
        mu_max = 0.0
        for k in range(start[i], start[i] + count[i]):
            j = nbr[k]
            dx = xi - pos[j, 0]
            dy = yi - pos[j, 1]
            dz = zi - pos[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            r = math.sqrt(r2)
            inv_r = 1.0 / r if r > 0.0 else 0.0  # i itself and coincident pairs add nothing
            hj = table[j, COL_H]
            inv_hj = table[j, COL_INV_H]
            # |grad W| / r for each smoothing length: grad_i W = g * (x_i - x_j)
            gi = _dw_select(r * inv_hi) * gi_norm * inv_r
            gj = _dw_select(r * inv_hj) * (inv_pi * inv_hj * inv_hj * inv_hj * inv_hj) * inv_r
            s = fi * gi + table[j, COL_F] * gj
            vr = (vxi - vel[j, 0]) * dx + (vyi - vel[j, 1]) * dy + (vzi - vel[j, 2]) * dz
            hij = 0.5 * (hi + hj)
            mu = hij * min(vr, 0.0) / (r2 + MU_EPSILON2 * hij * hij)  # approaching pairs only
            cij = 0.5 * (cs_i + table[j, COL_CS])
            rhoij = 0.5 * (rho_i + table[j, COL_RHO])
            s += 0.5 * (-alpha * cij * mu + beta * mu * mu) / rhoij * (gi + gj)
            if r < SUPPORT * max(hi, hj):  # the step sees neighbours only, not the padding
                mu_max = max(mu_max, -mu)
            ms = table[j, COL_MASS] * s
            ax -= ms * dx
            ay -= ms * dy
            az -= ms * dz
        acc[i, 0] = ax
        acc[i, 1] = ay
        acc[i, 2] = az
        dt_courant[i] = visc.courant * hi / (cs_i + VISCOUS_SIGNAL_WEIGHT
                                             * (alpha * cs_i + beta * mu_max))


@njit(cache=True, parallel=True)
def eos_arrays(rho, eos, active, press, cs):
    """Pressure and sound speed of the ``active`` particles from the barotropic EOS."""
    for a in prange(active.size):
        i = active[a]
        press[i] = pressure(rho[i], eos)
        cs[i] = math.sqrt(sound_speed2(rho[i], eos))

