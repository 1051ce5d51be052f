"""Analytic reference solutions the tests verify the solvers against."""

from __future__ import annotations

import math

from scipy.optimize import brentq


def free_fall_density_ratio(t_over_tff: float) -> float:
    """rho(t)/rho0 of the pressure-free collapse of a uniform sphere.

    Every shell follows r = r0 cos^2(beta) with t/t_ff = (2/pi)(beta + sin beta cos beta),
    t_ff = sqrt(3 pi/(32 G rho0)) the sphere's own free-fall time, so the sphere stays
    uniform with rho = rho0 / cos^6(beta).  Valid for 0 <= t/t_ff < 1.
    """
    if t_over_tff <= 0.0:
        return 1.0
    if t_over_tff >= 1.0:
        raise ValueError("the uniform sphere has collapsed to a point at t = t_ff")
    beta = brentq(lambda b: 2.0 / math.pi * (b + math.sin(b) * math.cos(b)) - t_over_tff,
                  0.0, 0.5 * math.pi)
    return math.cos(beta) ** -6


#: Eigenvalue of the isothermal Bondi (1952) flow: Mdot = 4 pi lambda G^2 M^2 rho_inf / c^3.
BONDI_LAMBDA = math.exp(1.5) / 4.0


def bondi_mach(x: float) -> float:
    """Mach number u = |v|/c of the critical isothermal Bondi flow at x = r c^2 / (G M).

    Continuity gives rho/rho_inf = lambda / (x^2 u) and Bernoulli
    u^2/2 + ln(rho/rho_inf) - 1/x = 0; the critical solution passes the sonic point
    x = 1/2 and is subsonic outside it, supersonic inside.
    """
    def f(u):
        return 0.5 * u * u + math.log(BONDI_LAMBDA / (x * x * u)) - 1.0 / x

    if abs(x - 0.5) < 1e-12:
        return 1.0
    if x > 0.5:
        return brentq(f, 1e-12, 1.0)
    return brentq(f, 1.0, 1e6)


def bondi_density(x: float) -> float:
    """rho / rho_inf of the critical isothermal Bondi flow at x = r c^2 / (G M)."""
    return BONDI_LAMBDA / (x * x * bondi_mach(x))
