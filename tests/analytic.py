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
