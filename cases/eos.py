"""Equations of state (physics brief, 'Equations of state'; paper eqs. 1, 8-9).

The parameters travel to kernels as one float64 array ``eos = [kind, cs^2,
rho_1, rho_2]`` (``kind`` 0 = isothermal, 1 = barotropic), built by
:func:`eos_params`.  :func:`pressure` and :func:`sound_speed2` are numba
functions usable from kernels and from Python on scalars.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .spec import CaseSpec

ISOTHERMAL = 0
BAROTROPIC = 1
GAMMA_1 = 7.0 / 5.0
GAMMA_2 = 5.0 / 3.0


def eos_params(spec: CaseSpec) -> np.ndarray:
    """``[kind, cs^2 [cm^2/s^2], rho_1 [g/cm^3], rho_2 [g/cm^3]]`` for the kernels."""
    e = spec.eos
    kind = ISOTHERMAL if e.kind == "isothermal" else BAROTROPIC
    return np.array([kind, e.cs**2, e.tau * e.rho_1_unit, e.rho_2], dtype=np.float64)


@njit(cache=True, inline="always")
def pressure(rho, eos):
    """Pressure P(rho) [dyn/cm^2], continuous at both barotropic breaks."""
    cs2 = eos[1]
    if eos[0] == ISOTHERMAL or rho <= eos[2]:
        return cs2 * rho
    rho1 = eos[2]
    rho2 = eos[3]
    if rho <= rho2:
        return cs2 * rho1 * (rho / rho1) ** GAMMA_1
    return cs2 * rho1 * (rho2 / rho1) ** GAMMA_1 * (rho / rho2) ** GAMMA_2


@njit(cache=True, inline="always")
def sound_speed2(rho, eos):
    """Squared adiabatic sound speed dP/drho [cm^2/s^2]."""
    cs2 = eos[1]
    if eos[0] == ISOTHERMAL or rho <= eos[2]:
        return cs2
    if rho <= eos[3]:
        return GAMMA_1 * pressure(rho, eos) / rho
    return GAMMA_2 * pressure(rho, eos) / rho


@njit(cache=True, inline="always")
def internal_energy(rho, eos):
    """Specific internal energy u(rho) [erg/g] consistent with P(rho): du = P/rho^2 drho.

    Zero-point: u = cs^2 ln(rho/rho_ref) is not bounded, so for the isothermal
    branch the 'thermal energy' reported is (3/2) cs^2 per unit mass, as in the
    paper's alpha; the polytropic branches add P/((gamma-1) rho) - P_1/((gamma-1) rho_1).
    """
    cs2 = eos[1]
    u = 1.5 * cs2
    if eos[0] == ISOTHERMAL or rho <= eos[2]:
        return u
    rho1 = eos[2]
    rho2 = eos[3]
    p1 = cs2 * rho1
    if rho <= rho2:
        return u + pressure(rho, eos) / ((GAMMA_1 - 1.0) * rho) - p1 / ((GAMMA_1 - 1.0) * rho1)
    p2 = pressure(rho2, eos)
    u2 = u + p2 / ((GAMMA_1 - 1.0) * rho2) - p1 / ((GAMMA_1 - 1.0) * rho1)
    return u2 + pressure(rho, eos) / ((GAMMA_2 - 1.0) * rho) - p2 / ((GAMMA_2 - 1.0) * rho2)


@njit(cache=True)
def pressure_array(rho, eos):
    """Pressure for an array of densities (any shape)."""
    out = np.empty_like(rho)
    flat_in = rho.ravel()
    flat_out = out.ravel()
    for i in range(flat_in.size):
        flat_out[i] = pressure(flat_in[i], eos)
    return out
