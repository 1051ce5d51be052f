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


def test_eps_h_ratio_near_unity_inside_h(ds):
    """eps = h: gravity/pressure within a factor 2.5 of 1 and varying < 2x for r < h."""
    x, ratio = _ratio(ds, "kernel", 1.0)
    inner = ratio[x < 1.0]
    assert 0.4 < inner.min() and inner.max() < 2.5
    assert inner.max() / inner.min() < 2.0


@pytest.mark.parametrize("softening", ["kernel", "plummer"])
def test_eps_2h_pressure_dominates_below_1p5h(ds, softening):
    x, ratio = _ratio(ds, softening, 2.0)
    assert np.all(ratio[x < 1.5] < 1.0)
    # and more so as the particles approach each other
    assert np.interp(0.1, x, ratio) < np.interp(1.0, x, ratio)


def test_eps_half_h_gravity_dominates(ds):
    x, ratio = _ratio(ds, "kernel", 0.5)
    assert np.all(ratio[x < 1.5] > 1.0)
    assert np.interp(0.1, x, ratio) > np.interp(1.0, x, ratio)
    x, ratio = _ratio(ds, "plummer", 0.5)
    # Plummer at eps = h/2 dips to 0.88 near r = h (its force is not Newtonian there)
    assert np.all(ratio[x < 0.7] > 1.0) and np.all(ratio[x < 1.5] > 0.8)


@pytest.mark.parametrize("softening", ["kernel", "plummer"])
def test_smaller_eps_means_stronger_gravity(ds, softening):
    x = ds.r_over_h.values
    r = [_ratio(ds, softening, e)[1][x < 1.5] for e in (0.5, 1.0, 2.0)]
    assert np.all(r[0] > r[1]) and np.all(r[1] > r[2])
