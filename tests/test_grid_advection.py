"""Advection of a smooth density blob across a periodic box: second-order convergence.

A Gaussian blob rho = 1 + exp(-r^2 / (2 sigma^2)), sigma = 0.08, moves with the uniform
velocity (1, 0.5, 0) through a periodic unit box (N x N x 4 cells) for t = 1; pressure is
negligible (c_s^2 = 1e-12).  Measured L1 errors for N = 24, 48, 96: 1.10e-2, 3.02e-3, 8.5e-4
(ratios 3.65 and 3.54 per doubling).

Bounds: a second-order scheme gains 4x per doubling; the van Leer limiter is first order
at the blob's extremum, on a region that shrinks with dx, which lowers the observed
order: ratio >= 3 (order 1.58).  The 96-cell bound 1.5e-3 is an accuracy requirement,
3.7% of the blob's own L1 norm 2 pi sigma^2 = 0.040 (measured 8.5e-4, 2.1%).  Mass:
round-off (1e-12).
"""

from __future__ import annotations

import numpy as np

from cases.eos import isothermal
from cases.geometry import LevelGeometry
from grid.levels import ScratchPool, level_from_arrays
from grid.simulation import GridSimulation

VEL = (1.0, 0.5, 0.0)
SIGMA = 0.08
T_END = 1.0


def blob(x, y, t):
    """Exact density at cell centres (periodic images included) after time t."""
    out = np.ones(np.broadcast(x, y).shape)
    for sx in (-1, 0, 1):
        for sy in (-1, 0, 1):
            dx = (x - VEL[0] * t) % 1.0 - 0.5 + sx
            dy = (y - VEL[1] * t) % 1.0 - 0.5 + sy
            out = out + np.exp(-(dx * dx + dy * dy) / (2 * SIGMA**2))
    return out


def advect(n: int) -> float:
    """L1 density error after advecting the blob on an n x n x 4 grid."""
    geo = LevelGeometry(0, 1.0 / n, (0.0, 0.0, 0.0), (n, n, 4), 1)
    x = geo.centres(0)[:, None, None]
    y = geo.centres(1)[None, :, None]
    rho = np.broadcast_to(blob(x, y, 0.0), geo.shape).copy()
    vs = [np.full(geo.shape, v) for v in VEL]
    lev = level_from_arrays(geo, rho, *vs, ScratchPool())
    sim = GridSimulation([lev], isothermal(1e-12), courant=0.5, viscosity=0.1,
                         g_const=0.0,
                         boundaries=[("periodic", "periodic")] * 3)
    mass0 = lev.active("rho").sum()
    while sim.t < T_END * (1 - 1e-12):
        sim.step(T_END)
    r = lev.active("rho")
    assert abs(r.sum() / mass0 - 1.0) < 1e-12  # periodic transport conserves mass exactly
    return float(np.mean(np.abs(r - blob(x, y, T_END))))


def test_blob_exact_solution_is_periodic():
    """The folded 3 x 3 images equal a direct sum over 7 x 7 unfolded images (the images
    the fold leaves out are >= 1.5 away: exp(-1.5^2 / (2 sigma^2)) ~ 1e-76), and t = 2 is
    one x and one y period."""
    x = np.linspace(0, 1, 9)[:, None]
    y = np.linspace(0, 1, 9)[None, :]
    for t in (0.0, 0.3, 2.0):
        direct = 1.0 + sum(np.exp(-((x - VEL[0] * t - 0.5 + sx) ** 2
                                    + (y - VEL[1] * t - 0.5 + sy) ** 2) / (2 * SIGMA**2))
                           for sx in range(-2, 5) for sy in range(-2, 5))
        np.testing.assert_allclose(blob(x, y, t), direct, rtol=1e-12)
    assert np.allclose(blob(x, y, 2.0), blob(x, y, 0.0))


def test_blob_advection_converges():
    errors = [advect(n) for n in (24, 48, 96)]
    ratios = [errors[i] / errors[i + 1] for i in range(2)]
    print("L1 errors", errors, "ratios", ratios)
    assert all(r >= 3.0 for r in ratios), (errors, ratios)
    assert errors[-1] < 1.5e-3
