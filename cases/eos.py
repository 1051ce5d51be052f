"""Equations of state (physics brief, 'Equations of state'; paper eqs. 1, 8-9).

The parameters travel to kernels as one named tuple :class:`EosParams` (``kind``
0 = isothermal, 1 = barotropic; ``cs2``; the breaks ``rho1``, ``rho2``), built by
:func:`eos_params` or :func:`isothermal`.  :func:`pressure` and :func:`sound_speed2`
are numba functions usable from kernels and from Python on scalars.
"""

from __future__ import annotations

from typing import NamedTuple

from numba import njit

from .spec import CaseSpec

ISOTHERMAL = 0
BAROTROPIC = 1
GAMMA_1 = 7.0 / 5.0
GAMMA_2 = 5.0 / 3.0


class EosParams(NamedTuple):
    """The EOS as the kernels take it (numba types it as a tuple of four floats).

    kind : ISOTHERMAL (0) or BAROTROPIC (1); cs2 : isothermal c_s^2 [cm^2/s^2];
    rho1, rho2 : the barotropic breaks [g/cm^3] (eqs. 8-9; unused when isothermal).
    """

    kind: float
    cs2: float
    rho1: float
    rho2: float

    def in_units(self, velocity: float, density: float) -> EosParams:
        """The same EOS with velocities in units of ``velocity`` [cm/s] and densities in
        units of ``density`` [g/cm^3] (e.g. a solver's code units)."""
        return EosParams(self.kind, self.cs2 / velocity**2, self.rho1 / density,
                         self.rho2 / density)


def eos_params(spec: CaseSpec) -> EosParams:
    """The case's EOS for the kernels (cgs)."""
    e = spec.eos
    kind = ISOTHERMAL if e.kind == "isothermal" else BAROTROPIC
    return EosParams(float(kind), float(e.cs**2), float(e.tau * e.rho_1_unit), float(e.rho_2))


def isothermal(cs2: float) -> EosParams:
    """An isothermal EOS with c_s^2 = ``cs2`` (in the caller's units)."""
    return EosParams(float(ISOTHERMAL), float(cs2), 0.0, 0.0)


@njit(cache=True, inline="always")
def pressure(rho, eos):
    """Pressure P(rho) [dyn/cm^2], continuous at both barotropic breaks."""
    cs2 = eos.cs2
    if eos.kind == ISOTHERMAL or rho <= eos.rho1:
        return cs2 * rho
    rho1 = eos.rho1
    rho2 = eos.rho2
    if rho <= rho2:
        return cs2 * rho1 * (rho / rho1) ** GAMMA_1
    return cs2 * rho1 * (rho2 / rho1) ** GAMMA_1 * (rho / rho2) ** GAMMA_2


@njit(cache=True, inline="always")
def sound_speed2(rho, eos):
    """Squared adiabatic sound speed dP/drho [cm^2/s^2]."""
    cs2 = eos.cs2
    if eos.kind == ISOTHERMAL or rho <= eos.rho1:
        return cs2
    if rho <= eos.rho2:
        return GAMMA_1 * pressure(rho, eos) / rho
    return GAMMA_2 * pressure(rho, eos) / rho


@njit(cache=True, inline="always")
def internal_energy(rho, eos):
    """Specific internal energy u(rho) [erg/g] consistent with P(rho): du = P/rho^2 drho.

    Zero-point: u = cs^2 ln(rho/rho_ref) is not bounded, so for the isothermal
    branch the 'thermal energy' reported is (3/2) cs^2 per unit mass, as in the
    paper's alpha; the polytropic branches add P/((gamma-1) rho) - P_1/((gamma-1) rho_1).
    """
    cs2 = eos.cs2
    u = 1.5 * cs2
    if eos.kind == ISOTHERMAL or rho <= eos.rho1:
        return u
    rho1 = eos.rho1
    rho2 = eos.rho2
    p1 = cs2 * rho1
    if rho <= rho2:
        return u + pressure(rho, eos) / ((GAMMA_1 - 1.0) * rho) - p1 / ((GAMMA_1 - 1.0) * rho1)
    p2 = pressure(rho2, eos)
    u2 = u + p2 / ((GAMMA_1 - 1.0) * rho2) - p1 / ((GAMMA_1 - 1.0) * rho1)
    return u2 + pressure(rho, eos) / ((GAMMA_2 - 1.0) * rho) - p2 / ((GAMMA_2 - 1.0) * rho2)
