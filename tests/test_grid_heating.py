"""Truelove heating: J_eff <= eta_p everywhere, the heated cells are the ones above the
Jeans density of their level, and the Jeans guard reports where and when J > eta_p.

Bounds: the heating formula and the time step are closed forms, checked to round-off
(1e-12); the guard's position is within one cell of the blob's centre cell (the blob is
3 cells wide).  The slow run's 0.5 < t < 1.3 t_ff only says the alarm comes during the
collapse, not at the start.
"""

from __future__ import annotations

import numpy as np
import pytest

from cases.derived import density_at_jeans_number, jeans_number
from cases.eos import eos_params
from cases.geometry import LevelGeometry
from cases.spec import load_case
from cases.units import G
from grid.heating import heating_params, jeans_statistics
from grid.levels import ScratchPool, level_from_arrays
from grid.simulation import JEANS_CHECK_EVERY, GridSimulation
from grid.timestep import inverse_time_step

ETA = 0.5
DX = 1e15  # cm


def random_level(seed=1, n=12):
    rng = np.random.default_rng(seed)
    rho = 10 ** rng.uniform(-20, -13, size=(n, n, n))
    geo = LevelGeometry(0, DX, (0.0, 0.0, 0.0), (n, n, n), 1)
    z = np.zeros((n, n, n))
    return level_from_arrays(geo, rho, z, z, z, ScratchPool())


@pytest.mark.parametrize("kind", ["isothermal", "barotropic"])
def test_heating_keeps_jeans_number_below_eta(kind):
    spec = load_case("bb93", [f"eos.kind={kind}", "eos.tau=0.0001"])
    eos = eos_params(spec)
    lev = random_level()
    lo, hi = lev.bounds()
    heat = heating_params(True, DX, ETA, G)
    j0, j_eff, n_heated = jeans_statistics(lev.rho, np.ones(lev.n), eos, heat, G, DX, lo, hi)
    assert j_eff <= ETA * (1 + 1e-12)
    rho = lev.active("rho")
    if kind == "isothermal":
        cs = spec.eos.cs
        assert j0 == pytest.approx(jeans_number(DX, rho.max(), cs), rel=1e-12)
        assert n_heated == int(np.sum(rho > density_at_jeans_number(DX, ETA, cs)))
        assert n_heated > 0 and j0 > ETA  # the sample reaches the heated regime
    off = heating_params(False, DX, ETA, G)
    j0_off, j_off, n_off = jeans_statistics(lev.rho, np.ones(lev.n), eos, off, G, DX, lo, hi)
    assert n_off == 0 and j_off == pytest.approx(j0_off) == pytest.approx(j0)


def test_heating_shortens_the_time_step():
    """c_eff > c_s in heated cells: the Courant limit with heating is the stricter one."""
    spec = load_case("bb93")
    eos = eos_params(spec)
    lev = random_level()
    lo, hi = lev.bounds()
    on = inverse_time_step(lev.rho, lev.vx, lev.vy, lev.vz, lev.phi, eos,
                           heating_params(True, DX, ETA, G), 0.1, DX, lo, hi)
    off = inverse_time_step(lev.rho, lev.vx, lev.vy, lev.vz, lev.phi, eos,
                            heating_params(False, DX, ETA, G), 0.1, DX, lo, hi)
    cs = spec.eos.cs
    assert off == pytest.approx(cs / DX, rel=1e-12)
    rho_max = lev.active("rho").max()
    c_eff = np.sqrt(G * rho_max * DX**2 / (np.pi * ETA**2))
    assert on == pytest.approx(c_eff / DX, rel=1e-12)


def test_jeans_guard_reports_level_time_and_place():
    """A dense blob on an unheated level: the guard fires on the first check, at the blob."""
    spec = load_case("bb93")
    n = 12
    geo = LevelGeometry(0, DX, (-6 * DX, -6 * DX, -6 * DX), (n, n, n), 1)
    rho_hi = 16.0 * density_at_jeans_number(DX, ETA, spec.eos.cs)  # J = 4 eta
    x = geo.centres(0)
    rho = np.full((n, n, n), 0.05 * rho_hi)  # J = 0.9 eta
    rho[7:10, 2:5, 4:7] = rho_hi
    z = np.zeros((n, n, n))
    lev = level_from_arrays(geo, rho, z, z, z, ScratchPool())
    sim = GridSimulation([lev], eos_params(spec), heating=False, heating_eta=ETA, t_unit=1.0)
    for _ in range(JEANS_CHECK_EVERY):
        sim.step(np.inf)
    alarm = sim.jeans_alarm
    assert alarm is not None and alarm["level"] == 0
    assert alarm["J"] > ETA
    assert abs(alarm["position_cm"][0] - x[8]) <= 1.01 * DX
    assert alarm["t"] == pytest.approx(sim.t)
    assert "J>eta" in sim.progress()
    d = sim.diagnostics()
    assert d["jeans_max_level_0"] > ETA and d["n_heated"] == 0


def _bb93_base_only(heating: bool, until_tff: float):
    pytest.importorskip("petsc4py")
    from grid import build_solver

    spec = load_case("bb93", ["grid.levels=0", f"grid.heating={str(heating).lower()}",
                              "grid.heating_eta=0.25"])
    sim = build_solver(spec)
    t_unit = spec.time.t_ff_quoted
    rows = []
    t_out = 0.0
    while t_out < until_tff - 1e-9:
        t_out = min(t_out + 0.02, until_tff)
        while sim.t < t_out * t_unit * (1 - 1e-12):
            sim.step(t_out * t_unit)
        rows.append(sim.diagnostics())
        if not heating and sim.jeans_alarm is not None:
            break
    return sim, rows


@pytest.mark.slow
def test_bb93_base_only_unheated_passes_jeans_limit():
    """Heating off, base 64^3 only: the collapse passes J = 0.25 and the guard says when/where."""
    sim, rows = _bb93_base_only(False, 1.3)
    alarm = sim.jeans_alarm
    print("Jeans alarm", alarm)
    assert alarm is not None and alarm["level"] == 0 and alarm["J"] > 0.25
    assert 0.5 < alarm["t_tff"] < 1.3
    assert np.linalg.norm(alarm["position_cm"]) < 5e16  # inside the cloud


@pytest.mark.slow
def test_bb93_base_only_heated_keeps_jeans_number():
    sim, rows = _bb93_base_only(True, 1.2)
    assert all(r["jeans_eff_max"] <= 0.25 * (1 + 1e-9) for r in rows)
    assert max(r["n_heated"] for r in rows) > 0
