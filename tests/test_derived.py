"""Derived quantities against the paper's numbers (physics brief).

Bounds are the rounding of the quoted numbers (half a unit in their last digit: 0.005
for alpha = 0.26, rho_crit = 6.6e-24 N^2 within 0.05 / 6.6), except t_ff, whose quoted
five digits depend on the paper's G and M_sun (6.67-6.674e-8, 1.989-1.99e33 move it by
up to 5.5e-4: bound 1e-3, measured 4.0e-4), and rho0, whose quoted 3.82e-18 is 0.56%
above 3 M / (4 pi R^3) with M_sun = 1.989e33 (it is the value for 2e33): bound 1%.
"""

import math

import pytest

from cases.derived import critical_density, derive, jeans_mass, particles_for_density, plan, rho0
from cases.spec import load_case
from cases.units import M_SUN, G


@pytest.fixture(scope="module")
def bb93():
    return load_case("bb93")


def test_bb93_free_fall_time_matches_quoted(bb93):
    d = derive(bb93)
    assert abs(d.t_ff / 1.0774e12 - 1) < 1e-3
    assert d.t_ff_quoted == 1.0774e12


def test_bb93_alpha_beta(bb93):
    d = derive(bb93)
    assert abs(d.alpha - 0.26) <= 0.005
    assert abs(d.beta - 0.16) <= 0.005


def test_bb93_density(bb93):
    assert abs(rho0(bb93) / 3.82e-18 - 1) < 0.01


@pytest.mark.parametrize("n", [1e4, 2e4, 3e4, 8e4])
def test_rho_crit_scaling(bb93, n):
    rc = critical_density(M_SUN, n, 50, 1.66e4)
    assert abs(rc / n**2 / 6.6e-24 - 1) < 0.05 / 6.6


def test_rho_crit_is_where_jeans_mass_equals_resolvable_mass(bb93):
    n = 20000
    rc = critical_density(M_SUN, n, 50, 1.66e4)
    assert jeans_mass(rc, 1.66e4) == pytest.approx(M_SUN * 100 / n, rel=1e-12)


def test_bb79_alpha_beta():
    d = derive(load_case("bb79"))
    assert abs(d.alpha - 0.25) <= 0.005 and abs(d.beta - 0.21) <= 0.005
    assert abs(d.t_ff / 5.52e11 - 1) < 1e-3


def test_jeans_mass_formula():
    rho, c = 1e-18, 2e4
    expect = (5 * c**2 / (2 * G)) ** 1.5 * (4 * math.pi * rho / 3) ** -0.5
    assert jeans_mass(rho, c) == pytest.approx(expect, rel=1e-14)


def test_grid_levels_and_jeans_number(bb93):
    d = derive(bb93)
    assert d.level_dx[0] == pytest.approx(2e17 / 64)
    assert d.level_dx[1] == pytest.approx(d.level_dx[0] / 4)
    assert d.level_dx[-1] == pytest.approx(d.level_dx[0] / 32)
    lam = math.sqrt(math.pi * 1.66e4**2 / (G * d.rho0))
    assert d.jeans_number_initial[0] == pytest.approx(d.level_dx[0] / lam)
    assert d.grid_cells == 64**3 + 4 * 128 * 128 * 64


def test_plan_inverts_eq7_and_finds_the_paper_hierarchy(bb93):
    p = plan(bb93, 1e-13)
    assert critical_density(M_SUN, p.n_particles, 50, 1.66e4) >= 1e-13
    assert critical_density(M_SUN, p.n_particles - 1, 50, 1.66e4) < 1e-13
    # eq. 7 with the paper's ~7e-24 N^2 and the brief's 6.6e-24 N^2: 1.195e5 and 1.231e5
    assert 1.19e5 < p.n_particles < 1.24e5
    assert p.grid_levels == 4  # the paper's four subgrids
    assert p.grid_rho_at_eta >= 1e-13
    assert plan(bb93, 1e-15).grid_levels < 4


def test_particles_for_density_roundtrip():
    for rho in (1e-16, 1e-14, 1e-12):
        n = particles_for_density(rho, M_SUN, 50, 1.66e4)
        assert critical_density(M_SUN, n, 50, 1.66e4) >= rho
