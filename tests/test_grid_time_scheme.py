"""The grid's time integration (grid.time_scheme): the ZEUS scheme against the second-order one.

"zeus" (Stone & Norman 1992 as published): the source step over dt, then the transport,
whose mass fluxes carry the van Leer face density with the face velocity of the step's
start.  Two first-order errors in dt follow: gravity acts as a kick followed by a drift
(a gas element falling from rest moves g dt^2 in its first step instead of g dt^2 / 2;
after n equal steps a cold collapse has risen (1 + 1/n) times as far in density), and a
compressing flow is transported with its density and velocity at the step's start (a
homologous compression lags).  The two have opposite signs and partly cancel in a
collapse.

"second_order": half a source step, the transport, the Poisson solve, the other half
source step (Strang splitting: kick-drift-kick for gravity), and mass fluxes with the
face density and the face velocity advanced by half a step (the divergence term of a
Hancock predictor for the density, the advection term for the velocity).

Each test reproduces the first-order error of "zeus" and checks that "second_order"
removes it, with the bound derived in its docstring.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("petsc4py")

from analytic import free_fall_density_ratio  # noqa: E402
from test_grid_collapse import collapse_errors  # noqa: E402
from test_grid_jeans import AMP, RHO0, N, jeans_length, run_mode  # noqa: E402

from cases.derived import free_fall_time, rho0  # noqa: E402
from cases.eos import isothermal  # noqa: E402
from cases.geometry import LevelGeometry  # noqa: E402
from cases.spec import load_case  # noqa: E402
from cases.units import G  # noqa: E402
from grid import build_solver  # noqa: E402
from grid.levels import ScratchPool, level_from_arrays  # noqa: E402
from grid.simulation import GridSimulation  # noqa: E402

REDUCED = ["grid.base_cells=32", "grid.levels=1", "grid.sub_nx=32", "grid.sub_ny=32",
           "grid.sub_nz=32", "grid.mirror_z=true"]
TAU = 0.05  # t / t_ff of the start-up test
#: observed order separating a first-order (1) from a second-order (2) scheme: the error
#: ratio for a halved step is 2 or 4; the threshold is their geometric mean, 2^1.5
ORDER_THRESHOLD = 1.5


def startup_rise(scheme: str, n: int) -> tuple[float, float]:
    """(grid density rise / exact rise at TAU, omega t) of uniform_collapse after n equal
    steps from rest; omega^2 = 4 pi G rho0 / 3."""
    spec = load_case("uniform_collapse", [*REDUCED, f"grid.time_scheme={scheme}"])
    sim = build_solver(spec)
    r0 = rho0(spec)
    t_ff = free_fall_time(r0)
    dt = TAU * t_ff / n
    assert dt <= sim.time_step(), "the step limit must allow n equal steps"
    for m in range(1, n + 1):
        sim.step(m * dt)
    assert sim.steps == n
    rise = sim.diagnostics()["rho_cen"] / r0 - 1.0
    exact = free_fall_density_ratio(sim.t / t_ff) - 1.0
    omega = math.sqrt(4 * math.pi * G * r0 / 3)
    return rise / exact, omega * sim.t


@pytest.mark.parametrize("n", [4, 8])
def test_zeus_startup_rise_is_one_plus_one_over_n(n):
    """ZEUS: positions after n kick-drift steps of a constant acceleration g are
    g t^2 (1 + 1/n) / 2, so the rise is (1 + 1/n) times the exact one to leading order.
    Next order, relative: the compounding of n compressions (at most 2 delta', delta' the
    relative displacement, here <= (omega t)^2) and the growth of the acceleration as the
    sphere contracts ((omega t)^2 / 6).  Bound: |ratio / (1 + 1/n) - 1| <= 13/6 (omega t)^2."""
    ratio, wt = startup_rise("zeus", n)
    print(f"zeus n={n}: rise ratio {ratio:.5f}, (omega t)^2 = {wt**2:.3e}")
    assert abs(ratio / (1 + 1 / n) - 1) <= 13 / 6 * wt**2


@pytest.mark.parametrize("n", [4, 8])
def test_second_order_startup_rise_is_exact_to_second_order(n):
    """Second order: kick-drift-kick moves a body under constant g by exactly g t^2 / 2
    (the velocity of drift k is g (k - 1/2) dt), so the (1 + 1/n) error is gone.  What
    remains: the compounding of the compressions, at most 2 delta = (omega t)^2 with
    delta = (omega t)^2 / 2, and the growth of the acceleration during the fall,
    (omega t)^2 / 6 (r(t) has the term -omega^2 a_0 t^4 / 12 that a constant-g step
    misses).  Bound: |ratio - 1| <= 7/6 (omega t)^2 (3.6e-3 here, against 1/n = 0.125 and
    0.25 for ZEUS)."""
    ratio, wt = startup_rise("second_order", n)
    print(f"second_order n={n}: rise ratio {ratio:.5f}, (omega t)^2 = {wt**2:.3e}")
    assert abs(ratio - 1) <= 7 / 6 * wt**2


def homologous_error(scheme: str, courant: float) -> float:
    """Relative error of the central density of a pressure-free homologous compression
    v = -alpha x (no gravity) at alpha t = 1/2: exact rho = rho0 / (1 - alpha t)^3 = 8 rho0."""
    n, size = 32, 1.0
    dx = size / n
    geo = LevelGeometry(0, dx, (-size / 2,) * 3, (n, n, n), 1)
    xf = geo.centres(0) - dx / 2  # lower faces, where the ZEUS velocities sit
    ones = np.ones(geo.shape)
    v = [(-xf)[:, None, None] * ones, (-xf)[None, :, None] * ones, (-xf)[None, None, :] * ones]
    lev = level_from_arrays(geo, ones.copy(), *v, ScratchPool())
    sim = GridSimulation([lev], isothermal(1e-12), viscosity=0.0, courant=courant,
                         boundaries=[("outflow", "outflow")] * 3, gravity=None,
                         time_scheme=scheme)
    t_end = 0.5
    while sim.t < t_end * (1 - 1e-12):
        sim.step(t_end)
    centre = lev.active("rho")[n // 2 - 1:n // 2 + 1, n // 2 - 1:n // 2 + 1,
                               n // 2 - 1:n // 2 + 1].mean()
    return float(centre * (1 - sim.t) ** 3 - 1)


@pytest.mark.parametrize("scheme, second_order", [("zeus", False), ("second_order", True)])
def test_homologous_compression_order_in_dt(scheme, second_order):
    """The transport alone on a uniform, homologously compressing flow: the interior stays
    uniform and linear in x, so the van Leer slopes are exact and the error is the time
    integration's.  Observed order from Courant 0.5 to 0.25 (the steps halve): above
    ORDER_THRESHOLD for the second-order scheme, below it for ZEUS."""
    e1, e2 = homologous_error(scheme, 0.5), homologous_error(scheme, 0.25)
    order = math.log2(abs(e1 / e2))
    print(f"{scheme}: errors {e1:.3e} {e2:.3e}, order {order:.2f}")
    assert (order > ORDER_THRESHOLD) == second_order


def test_second_order_uniform_collapse_converges_at_second_order():
    """The free-fall test of test_grid_collapse (reduced hierarchy, to rho_cen = 30 rho0)
    at Courant 0.5 and 0.25: the worst relative error of rho_cen against the analytic
    solution falls with the observed order above ORDER_THRESHOLD."""
    e = [collapse_errors([*REDUCED, "grid.time_scheme=second_order",
                          f"grid.courant={c}"])[0] for c in (0.5, 0.25)]
    order = math.log2(e[0] / e[1])
    print(f"worst errors {e}, order {order:.2f}")
    assert order > ORDER_THRESHOLD


def test_second_order_jeans_growth_rate():
    """Linear Jeans growth, lambda = 2 lambda_J, 64 cells per wavelength, FFT gravity, the
    60 outputs of test_grid_jeans setting gamma dt = 0.05.  With the second-order scheme
    the linear update is kick-drift-kick leapfrog, whose growth factor per step solves
    cosh(gamma_num dt) = 1 + (gamma dt)^2 / 2: gamma_num / gamma - 1 = (gamma dt)^2 / 24
    (1.0e-4).  Space: the pressure term's c^2 k^2 (1 - (k dx)^2 / 12) raises gamma^2 by
    pi G rho0 (k dx)^2 / 12, i.e. gamma by (k dx)^2 / 72 (1.3e-4).  Non-linearity: the
    amplitude reaches AMP cosh(3) = 1e-3, a relative correction of that order.  Bound: the
    sum, 1.24e-3; the ZEUS scheme's error exceeds it (test_grid_jeans bounds it by
    gamma dt / 2 + (k dx)^2 / 12 = 2.6%)."""
    gamma = math.sqrt(3 * math.pi * G * RHO0)
    gamma_dt = 3.0 / 60
    kdx = 2 * math.pi / N
    bound = gamma_dt**2 / 24 + kdx**2 / 72 + AMP * math.cosh(3.0)
    rates = {}
    for scheme in ("zeus", "second_order"):
        t, a = run_mode(2 * jeans_length(), 3.0 / gamma, "fft", time_scheme=scheme)
        rates[scheme] = np.arccosh(a[-1] / AMP) / t[-1] / gamma - 1
    print("growth-rate errors", rates, "bound", bound)
    assert abs(rates["second_order"]) <= bound
    assert abs(rates["zeus"]) > bound


@pytest.mark.parametrize("scheme, second_order", [("zeus", False), ("second_order", True)])
def test_subcycled_uniform_collapse_order(scheme, second_order):
    """The free-fall test above with time refinement (grid.time_refinement = subcycle):
    the base level takes its own, larger steps.  The second-order step per level keeps
    the observed order above ORDER_THRESHOLD; the subcycled ZEUS step stays first order
    (below it), so the test separates the two."""
    e = [collapse_errors([*REDUCED, f"grid.time_scheme={scheme}",
                          "grid.time_refinement=subcycle", f"grid.courant={c}"])[0]
         for c in (0.5, 0.25)]
    order = math.log2(e[0] / e[1])
    print(f"{scheme}, subcycled: worst errors {e}, order {order:.2f}")
    assert (order > ORDER_THRESHOLD) == second_order
