"""Jeans instability in a periodic box: omega^2 = c^2 k^2 - 4 pi G rho0.

lambda = 2 lambda_J grows as cosh(gamma t), gamma^2 = 3 pi G rho0; lambda = lambda_J / 2
oscillates with omega^2 = 12 pi G rho0, with the gravity of the periodic PETSc multigrid
(grid.poisson) and of the FFT reference (grid.poisson_fft) on 64 cells per wavelength.

Bounds from the truncation errors.  Frequency: the 7-point operators give
c^2 k^2 (1 - (k dx)^2 / 12) for the pressure term and leave the gravity term exact, so
omega is low by (c k / omega)^2 (k dx)^2 / 24 = (k dx)^2 / 18 = 5.4e-4; bound twice that
(measured -4.7e-4 with FFT; -7.6e-3, -1.9e-3, -4.7e-4, -1.2e-4 for 16 ... 128 cells:
second order).  Growth rate: the error is first order in the time step and does not
fall with dx (measured +1.0%, 0.87%, 0.83%, 0.61% for 16 ... 128 cells, where the 60
outputs set the step; +1.35% with 6 outputs at 64 cells: about 0.16 gamma dt); bound
gamma dt / 2 (the rate error of an explicit first-order update) + (k dx)^2 / 12, with
gamma dt <= 3 / 60 = 0.05 here, i.e. 2.6%.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cases.eos import isothermal
from cases.geometry import LevelGeometry
from cases.units import G
from grid.levels import ScratchPool, level_from_arrays
from grid.poisson_fft import solve_periodic_fft
from grid.simulation import GridSimulation

RHO0 = 1e-18
CS = 1e4
AMP = 1e-4
N = 64


def jeans_length():
    return math.sqrt(math.pi * CS**2 / (G * RHO0))


def periodic_gravity(kind: str, geo: LevelGeometry):
    """phi_levels = gravity(rho_levels) on one periodic level."""
    if kind == "fft":
        return lambda rho_levels: [solve_periodic_fft(rho_levels[0], geo.dx, G)]
    pytest.importorskip("petsc4py")
    from grid.poisson import NestedPoisson

    return NestedPoisson([geo], G=G, periodic=True).solve


def run_mode(wavelength: float, t_end: float, kind: str, samples: int = 60,
             time_scheme: str = "zeus"):
    """Mode amplitude delta(t) of rho = rho0 (1 + A cos kx) in a periodic box of one wavelength."""
    dx = wavelength / N
    geo = LevelGeometry(0, dx, (0.0, 0.0, 0.0), (N, 8, 8), 1)
    x = geo.centres(0)
    k = 2 * math.pi / wavelength
    rho = RHO0 * (1 + AMP * np.cos(k * x))[:, None, None] * np.ones(geo.shape)
    z = np.zeros(geo.shape)
    lev = level_from_arrays(geo, rho, z, z, z, ScratchPool())
    sim = GridSimulation([lev], isothermal(CS**2), viscosity=0.1,
                         boundaries=[("periodic", "periodic")] * 3,
                         gravity=periodic_gravity(kind, geo), time_scheme=time_scheme)
    times, amps = [0.0], [AMP]
    for m in range(1, samples + 1):
        t_out = t_end * m / samples
        while sim.t < t_out * (1 - 1e-12):
            sim.step(t_out)
        r = lev.active("rho")[:, 0, 0] / RHO0 - 1.0
        times.append(sim.t)
        amps.append(2.0 / N * float(np.sum(r * np.cos(k * x))))
    return np.array(times), np.array(amps)


@pytest.mark.parametrize("kind", ["fft", "multigrid"])
def test_jeans_growth_rate(kind):
    gamma = math.sqrt(3 * math.pi * G * RHO0)
    t, a = run_mode(2 * jeans_length(), 3.0 / gamma, kind)
    g_num = np.arccosh(a[-1] / AMP) / t[-1]
    print("growth rate ratio", g_num / gamma)
    gamma_dt = 3.0 / 60  # the outputs limit the step to t_end / 60
    assert g_num == pytest.approx(gamma, rel=0.5 * gamma_dt + (2 * math.pi / N) ** 2 / 12)


@pytest.mark.parametrize("kind", ["fft", "multigrid"])
def test_jeans_oscillation_frequency(kind):
    omega = math.sqrt(12 * math.pi * G * RHO0)
    t, a = run_mode(0.5 * jeans_length(), 2 * (2 * math.pi / omega), kind, samples=80)
    s = np.nonzero(np.sign(a[:-1]) != np.sign(a[1:]))[0]
    crossings = t[s] - a[s] * (t[s + 1] - t[s]) / (a[s + 1] - a[s])
    assert len(crossings) >= 3
    w_num = math.pi / np.mean(np.diff(crossings))
    print("frequency ratio", w_num / omega)
    assert w_num == pytest.approx(omega, rel=2 * (2 * math.pi / N) ** 2 / 18)
