"""The Fig. 1 scene (compare.scene_fig1) against the paper's claims (Section 3)."""

import numpy as np
import pytest
import xarray as xr

from cases.units import G
from compare.scene_fig1 import clump, fig1


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    return fig1(tmp_path_factory.mktemp("fig1"))


@pytest.fixture(scope="module")
def ds(result):
    with xr.open_dataset(result["netcdf"], engine="h5netcdf") as d:
        return d.load()


def _ratio(ds, softening, eps):
    return ds.r_over_h.values, ds.ratio.sel(softening=softening, eps_over_h=eps).values


def test_writes_both_files(result):
    for key in ("netcdf", "png"):
        with open(result[key], "rb") as f:
            assert len(f.read()) > 1000


def test_clump_is_one_jeans_mass():
    cs, h = 1.66e4, 1e14
    c = clump(cs, h, 1.1435)
    m_jeans = (5 * cs**2 / (2 * G)) ** 1.5 * (4 * np.pi * c["rho"] / 3) ** -0.5  # eq. 5
    assert c["clump_mass"] == pytest.approx(m_jeans, rel=1e-12)
    assert c["clump_mass"] / c["particle_mass"] == pytest.approx(4 * np.pi / 3 * 1.1435**3)


def _enclosed_fraction(q):
    """Mass fraction of an M4 (eq. 3) particle within q = r / eps (closed form)."""
    q = np.asarray(q, dtype=float)
    inner = 4 / 3 * q**3 - 6 / 5 * q**5 + 0.5 * q**6
    outer = 8 / 3 * q**3 - 3 * q**4 + 6 / 5 * q**5 - q**6 / 6 - 1 / 15
    return np.where(q < 1, inner, np.where(q < 2, outer, 1.0))


def _analytic_ratio(x, softening, eps):
    """gravity / pressure from the scene's definitions in closed form (x = r/h, h = 1):
    rho = 15 c^2 / (8 pi G h^2) makes the ratio (15 / (16 pi)) (F r) / |W'|."""
    if softening == "kernel":
        fr = _enclosed_fraction(x / eps) / x**2
    else:
        fr = x / (x**2 + eps**2) ** 1.5
    dw = np.where(x < 1, 3 * x - 2.25 * x**2, 0.75 * (2 - x) ** 2) / np.pi
    return 15 / (16 * np.pi) * fr / dw


@pytest.mark.parametrize("softening", ["kernel", "plummer"])
@pytest.mark.parametrize("eps", [0.5, 1.0, 2.0])
def test_ratio_is_the_closed_form(ds, softening, eps):
    """The scene against its definitions evaluated in closed form (independent of
    sph.softening): equal to round-off (bound 1e-9 relative, the float64 evaluation of
    polynomials of degree 6 loses < 1e-13)."""
    x, ratio = _ratio(ds, softening, eps)
    assert np.max(np.abs(ratio / _analytic_ratio(x, softening, eps) - 1)) < 1e-9


def test_eps_h_ratio_range_inside_h():
    """eps = h: the closed form is (15/16)(4/3 - 6/5 q^2 + q^3/2)/(3 - 9q/4) for q < 1,
    5/12 = 0.417 at q -> 0 and 0.792 at q = 1.  The paper's "approximately unity" is a
    claim of the register (compare/data/bb97_claims.toml), not a bound of this test."""
    q = np.linspace(1e-6, 1 - 1e-6, 1001)
    closed = 15 / 16 * (4 / 3 - 1.2 * q**2 + 0.5 * q**3) / (3 - 2.25 * q)
    assert closed[0] == pytest.approx(5 / 12, rel=1e-6)
    assert np.allclose(closed, _analytic_ratio(q, "kernel", 1.0), rtol=1e-12)


@pytest.mark.parametrize("softening", ["kernel", "plummer"])
def test_eps_2h_pressure_dominates_below_1p5h(ds, softening):
    x, ratio = _ratio(ds, softening, 2.0)
    assert np.all(ratio[x < 1.5] < 1.0)
    # and more so as the particles approach each other
    assert np.interp(0.1, x, ratio) < np.interp(1.0, x, ratio)


def test_eps_half_h_gravity_dominates(ds):
    """The paper's caption: with eps < h gravity dominates for r <~ 1.5 h.  True for the
    kernel form (min 1.25); the Plummer form dips below 1 near r = h (the closed form's
    minimum over r < 1.5 h is 0.88, test_ratio_is_the_closed_form): a disagreement the
    claims table reports, asserted here as what the definitions give."""
    x, ratio = _ratio(ds, "kernel", 0.5)
    assert np.all(ratio[x < 1.5] > 1.0)
    assert np.interp(0.1, x, ratio) > np.interp(1.0, x, ratio)
    x, ratio = _ratio(ds, "plummer", 0.5)
    closed = _analytic_ratio(x[x < 1.5], "plummer", 0.5)
    assert ratio[x < 1.5].min() == pytest.approx(closed.min(), rel=1e-9)
    assert closed.min() < 1.0


@pytest.mark.parametrize("softening", ["kernel", "plummer"])
def test_smaller_eps_means_stronger_gravity(ds, softening):
    x = ds.r_over_h.values
    r = [_ratio(ds, softening, e)[1][x < 1.5] for e in (0.5, 1.0, 2.0)]
    assert np.all(r[0] > r[1]) and np.all(r[1] > r[2])
