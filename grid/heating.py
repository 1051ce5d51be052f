"""Truelove heating (Truelove et al. 1997; physics brief, 'Grid').

The effective isothermal sound speed of a zone of size dx is

    c_eff^2 = max(c_EOS^2, G rho dx^2 / (pi eta_p^2)),

which keeps the Jeans number J = dx / lambda_J = dx sqrt(G rho / (pi c^2)) <= eta_p.
c_EOS^2 is P(rho)/rho of :mod:`cases.eos` (= c_s^2 for the isothermal EOS).
The heating parameters travel to kernels as ``heat = [on (0|1), G dx^2 / (pi eta_p^2)]``
built by :func:`heating_params`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from cases.eos import pressure


def heating_params(on: bool, dx: float, eta: float, g_const: float) -> np.ndarray:
    """``[on, G dx^2 / (pi eta^2)]`` [cm^3/g/s^2 * cm^2] for one level."""
    return np.array([1.0 if on else 0.0, g_const * dx * dx / (math.pi * eta * eta)])


@njit(cache=True, inline="always", error_model="numpy")
def effective_pressure(rho, eos, heat):
    """P_eff = rho c_eff^2 = max(P(rho), rho^2 G dx^2 / (pi eta^2)) [dyn/cm^2]."""
    p = pressure(rho, eos)
    if heat[0] != 0.0:
        ph = heat[1] * rho * rho
        if ph > p:
            return ph
    return p


@njit(cache=True, parallel=True, error_model="numpy")
def jeans_statistics(rho, weights, eos, heat, g_const, dx, lo, hi):
    """Jeans numbers on the cells in [lo, hi) whose weight is not zero.

    ``weights`` has the shape hi - lo (0 marks cells covered by a finer level, whose
    values are the finer level's averages and are judged there).
    Returns ``(J_max without heating, J_max with heating, cells where heating is active)``,
    J = dx sqrt(G rho / (pi c^2)), c^2 = P/rho resp. P_eff/rho.
    """
    n0 = hi[0] - lo[0]
    jmax = np.zeros(n0)
    jeff = np.zeros(n0)
    nheat = np.zeros(n0, dtype=np.int64)
    for ii in prange(n0):
        i = lo[0] + ii
        for j in range(lo[1], hi[1]):
            for k in range(lo[2], hi[2]):
                if weights[ii, j - lo[1], k - lo[2]] == 0.0:
                    continue
                r = rho[i, j, k]
                p = pressure(r, eos)
                pe = effective_pressure(r, eos, heat)
                j0 = dx * math.sqrt(g_const * r * r / (math.pi * p))
                j1 = dx * math.sqrt(g_const * r * r / (math.pi * pe))
                if j0 > jmax[ii]:
                    jmax[ii] = j0
                if j1 > jeff[ii]:
                    jeff[ii] = j1
                if pe > p:
                    nheat[ii] += 1
    return jmax.max(), jeff.max(), nheat.sum()
