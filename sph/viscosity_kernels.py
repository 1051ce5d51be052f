"""Pressure + artificial viscosity pair loop with a per-particle alpha and two AV forms.

The default case (``sph.viscosity = "standard"``, ``sph.av_switch = "none"``) runs
``sph.forces.hydro_accelerations`` (one constant alpha); this loop serves every
other combination.  Both forms act on approaching pairs only (``w_ij = v_ij . r_ij /
r_ij < 0``) and share the grad-h pressure and softening terms of ``sph.forces``.

``standard`` (Monaghan & Gingold 1983; physics brief), with the pair mean
``alpha_ij = (alpha_i + alpha_j) / 2`` of the per-particle alphas (Morris &
Monaghan 1997)::

    Pi_ij = (-alpha_ij c_ij mu_ij + beta mu_ij^2) / rho_ij
            (applied with the mean kernel gradient (grad W(h_i) + grad W(h_j)) / 2)
    dt_i  = C h_i / (c_i + 1.2 (alpha_i c_i + beta max_j |mu_ij|))

``signal_velocity`` (Monaghan 1997; Price et al. 2018, Phantom, eqs. 40-41 and 73),
each particle's own term with its own kernel gradient and grad-h factor::

    q_i^ij = -1/2 rho_i v_sig,i w_ij,   v_sig,i = alpha_i c_i + beta |w_ij|
    a_i   -= sum_j m_j [ q_i^ij / (Omega_i rho_i^2) grad W(h_i)
                       + q_j^ij / (Omega_j rho_j^2) grad W(h_j) ]
    dt_i   = C h_i / (max(c_i, max_j (max(c_i, c_j) + beta |w_ij|)) max(alpha_ref, 1))

with ``alpha_ref`` the constant alpha (or alpha_min with a switch), as Phantom's
Courant condition.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from numba import njit, prange

from .forces import (
    _FAST,
    COL_CS,
    COL_F,
    COL_H,
    COL_INV_H,
    COL_MASS,
    COL_RHO,
    MU_EPSILON2,
    TABLE_COLUMNS,
    VISCOUS_SIGNAL_WEIGHT,
    _dw_select,
)
from .kernel import SUPPORT

#: Form codes (``sph.viscosity``).
FORM_STANDARD, FORM_SIGNAL_VELOCITY = 0, 1
FORMS = {"standard": FORM_STANDARD, "signal_velocity": FORM_SIGNAL_VELOCITY}

#: The two spare columns of the pair loop's table (``sph.forces.hydro_table``):
#: the particle's alpha and 1/(Omega rho).
COL_ALPHA, COL_INV_OMEGA_RHO = 6, 7
assert TABLE_COLUMNS > COL_INV_OMEGA_RHO


class AvParams(NamedTuple):
    """Constant parameters of the pair loop (code units where dimensional).

    form : FORM_STANDARD or FORM_SIGNAL_VELOCITY
    beta : ``sph.av_beta``
    courant : ``sph.courant``
    alpha_ref : the alpha of the signal-velocity Courant factor ``max(alpha_ref, 1)``
    """

    form: int
    beta: float
    courant: float
    alpha_ref: float


@njit(cache=True, parallel=True)
def viscosity_columns(rows, rho, omega, alpha, table):
    """Fill the alpha and 1/(Omega rho) columns of ``table[rows]``."""
    for a in prange(rows.size):
        i = rows[a]
        table[i, COL_ALPHA] = alpha[i]
        table[i, COL_INV_OMEGA_RHO] = 1.0 / (omega[i] * rho[i])


@njit(cache=True, parallel=True, fastmath=_FAST)
def hydro_accelerations_av(pos, vel, table, active, nbrs, par, acc, dt_courant):
    """Pressure + viscosity (per-particle alpha) + grad-h gravity correction.

    Parameters
    ----------
    pos, vel : (N, 3) float64
        Positions and (predicted) velocities.
    table : (N, TABLE_COLUMNS) float64
        ``sph.forces.hydro_table`` plus :func:`viscosity_columns`.
    active : (A,) int64
        Particles whose accelerations are computed.
    nbrs : sph.forces.Neighbours
        For every active i, all j with r_ij < 2 max(h_i, h_j).
    par : AvParams
    acc : (N, 3) float64
        Out: accelerations of the active rows.
    dt_courant : (N,) float64
        Out: Courant time step of the active rows.
    """
    beta = par.beta
    signal = par.form == FORM_SIGNAL_VELOCITY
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
        alpha_i = table[i, COL_ALPHA]
        qi_fac = table[i, COL_INV_OMEGA_RHO]
        xi = pos[i, 0]
        yi = pos[i, 1]
        zi = pos[i, 2]
        vxi = vel[i, 0]
        vyi = vel[i, 1]
        vzi = vel[i, 2]
        ax = 0.0
        ay = 0.0
        az = 0.0
        sig_max = 0.0
        for k in range(start[i], start[i] + count[i]):
            j = nbr[k]
            dx = xi - pos[j, 0]
            dy = yi - pos[j, 1]
            dz = zi - pos[j, 2]
            r2 = dx * dx + dy * dy + dz * dz
            r = math.sqrt(r2)
            inv_r = 1.0 / r if r > 0.0 else 0.0
            hj = table[j, COL_H]
            inv_hj = table[j, COL_INV_H]
            gi = _dw_select(r * inv_hi) * gi_norm * inv_r
            gj = _dw_select(r * inv_hj) * (inv_pi * inv_hj * inv_hj * inv_hj * inv_hj) * inv_r
            s = fi * gi + table[j, COL_F] * gj
            vr = (vxi - vel[j, 0]) * dx + (vyi - vel[j, 1]) * dy + (vzi - vel[j, 2]) * dz
            cs_j = table[j, COL_CS]
            inside = r < SUPPORT * max(hi, hj)  # the step sees neighbours, not the padding
            if signal:
                w = min(vr, 0.0) * inv_r  # approaching pairs only
                # -q/(Omega rho^2) of each side: 1/2 v_sig w / (Omega rho), v_sig = alpha c - beta w
                vi = alpha_i * cs_i - beta * w
                vj = table[j, COL_ALPHA] * cs_j - beta * w
                s += 0.5 * w * (-vi * qi_fac * gi - vj * table[j, COL_INV_OMEGA_RHO] * gj)
                if inside:
                    sig_max = max(sig_max, max(cs_i, cs_j) - beta * w)
            else:
                hij = 0.5 * (hi + hj)
                mu = hij * min(vr, 0.0) / (r2 + MU_EPSILON2 * hij * hij)
                cij = 0.5 * (cs_i + cs_j)
                rhoij = 0.5 * (rho_i + table[j, COL_RHO])
                alpha_ij = 0.5 * (alpha_i + table[j, COL_ALPHA])
                s += 0.5 * (-alpha_ij * cij * mu + beta * mu * mu) / rhoij * (gi + gj)
                if inside:
                    sig_max = max(sig_max, -mu)
            ms = table[j, COL_MASS] * s
            ax -= ms * dx
            ay -= ms * dy
            az -= ms * dz
        acc[i, 0] = ax
        acc[i, 1] = ay
        acc[i, 2] = az
        if signal:
            dt_courant[i] = par.courant * hi / (max(sig_max, cs_i) * max(par.alpha_ref, 1.0))
        else:
            dt_courant[i] = par.courant * hi / (cs_i + VISCOUS_SIGNAL_WEIGHT
                                                * (alpha_i * cs_i + beta * sig_max))
