"""Richardson extrapolation, the GCI and the two-method reference (compare.reference)
against analytic sequences f(h) = f0 + C h^p with known order and limit."""

import math

import numpy as np
import pytest

from compare.reference import (
    P_MAX,
    SAFETY,
    Estimate,
    combine,
    observed_order,
    richardson,
)


def seq(h, f0=2.0, c=0.7, p=2.0):
    return [f0 + c * x**p for x in h]


@pytest.mark.parametrize("p", [0.8, 1.0, 1.5, 2.0, 3.0])
@pytest.mark.parametrize("h", [(1.0, 2.0, 4.0), (1.0, 1.26, 1.587), (1.0, 2.0, 8.0)],
                         ids=["r=2", "sph-like r=2^(1/3)", "grid-like r=2,4"])
def test_exact_power_law_gives_order_and_limit(h, p):
    """For an exact power law, the observed order and the limit are exact (the root
    finder's tolerance, 1e-12 in p, bounds the error: |df/dp| ~ C h^p ln h)."""
    f = seq(h, p=p)
    order, why = observed_order(h, f)
    assert why == "" and order == pytest.approx(p, abs=1e-8)
    est = richardson(h, f)
    assert est.value == pytest.approx(2.0, abs=1e-8)
    # the GCI is the safety factor times the fine-grid error estimate, which is exact here
    assert est.uncertainty == pytest.approx(SAFETY * abs(f[0] - 2.0), rel=1e-6)


def test_order_of_a_sequence_with_a_higher_order_term_and_its_gci_covers_the_limit():
    """f = f0 + h^2 + 0.1 h^3: the observed order tends to 2 as h -> 0; the GCI band
    (safety 1.25) contains the true limit once the h^3 term is small against h^2."""
    h = (0.05, 0.1, 0.2)
    f = [1.0 + x**2 + 0.1 * x**3 for x in h]
    est = richardson(h, f)
    assert est.order == pytest.approx(2.0, abs=0.05)
    assert abs(est.value - 1.0) <= est.uncertainty


def test_oscillating_sequence_has_no_estimate():
    est = richardson((1, 2, 4), (1.0, 1.2, 1.1))
    assert est.value is None and "oscillating" in est.reason


def test_diverging_sequence_has_no_estimate():
    # the differences grow towards fine resolution: order <= 0
    est = richardson((1, 2, 4), (1.0, 1.5, 1.75))
    assert est.value is None and "order <= 0" in est.reason


def test_order_outside_the_asymptotic_range_is_refused():
    h = (1.0, 2.0, 4.0)
    est = richardson(h, seq(h, p=6.0))
    assert est.value is None and f"outside [0.5, {P_MAX}]" in est.reason


def test_four_members_whose_triplet_orders_disagree_are_not_asymptotic():
    """Fine triplet with p = 2, the coarse member from p = 0.6 behaviour: refused."""
    h = (1.0, 2.0, 4.0, 8.0)
    f = seq(h[:3], p=2.0) + [seq(h[2:3], p=2.0)[0] + 0.3]
    est = richardson(h, f)
    assert est.value is None and "successive triplets" in est.reason


def test_four_members_of_one_power_law_are_accepted():
    h = (1.0, 2.0, 4.0, 8.0)
    est = richardson(h, seq(h, p=1.5))
    assert est.order == pytest.approx(1.5, abs=1e-8) and est.value == pytest.approx(2.0)


def test_too_few_members_and_converged_sequences():
    assert "three are needed" in richardson((1, 2), (1.0, 1.1)).reason
    est = richardson((1, 2, 4), (3.0, 3.0, 2.0), atol=0.5)
    assert est.value == 3.0 and est.uncertainty == 0.5 and "converged" in est.reason


def test_members_in_any_order_and_missing_values():
    h = (4.0, 1.0, 2.0, 8.0)
    f = seq(h, p=1.0)
    f[3] = math.nan
    assert richardson(h, f).value == pytest.approx(2.0)


def _e(method, value, unc):
    return Estimate("q", method, (), (), value, unc, 2.0 if value is not None else None)


def test_combine_agreeing_methods():
    r = combine(_e("sph", 1.00, 0.04), _e("grid", 1.02, 0.03))
    assert not r.method_difference
    # weighted mean of the two, uncertainty no smaller than half their spread
    w = np.array([1 / 0.04**2, 1 / 0.03**2])
    assert r.value == pytest.approx((w[0] * 1.00 + w[1] * 1.02) / w.sum())
    assert r.uncertainty == pytest.approx(max(w.sum() ** -0.5, 0.01))


def test_combine_flags_a_difference_of_method():
    r = combine(_e("sph", 1.00, 0.01), _e("grid", 1.10, 0.02))
    assert r.method_difference and "differ beyond" in r.note
    # the reference band spans both intervals
    assert r.value - r.uncertainty == pytest.approx(0.99)
    assert r.value + r.uncertainty == pytest.approx(1.12)


def test_combine_with_one_or_no_estimate():
    r = combine(_e("sph", None, None), _e("grid", 1.1, 0.02))
    assert r.value == 1.1 and r.sources == ("grid",) and not r.method_difference
    assert combine(_e("sph", None, None), _e("grid", None, None)).value is None


def _study(tmp_path, grid_offset):
    """SPH at N = 1e4, 2e4, 4e4 whose t(1e-15) = 1.1 + 0.05 (h/h_1e4)^2 and grids with
    0, 1, 2 subgrids whose t(1e-15) = 1.1 + grid_offset + 0.03 (dx/dx_L0): exact power
    laws in each method's resolution length (synthetic_runs: log rho_max rises 20 dex per
    t_ff, so a time shift moves every crossing by the same amount)."""
    from synthetic_runs import SPEC, write_run

    from cases.runfolder import read_run
    from compare.reference_study import resolution_length

    runs = []
    for n in (10000, 20000, 40000):
        spec = SPEC.replace(**{"sph.n_particles": n})
        shift = 0.05 * (10000 / n) ** (2 / 3)
        runs.append(read_run(write_run(tmp_path / f"s{n}", "sph", shift=shift, spec=spec)))
    for lev in (0, 1, 2):
        spec = SPEC.replace(**{"grid.levels": lev})
        r0 = read_run(write_run(tmp_path / f"probe{lev}", "grid", spec=spec))
        dx = resolution_length(r0) / (SPEC.grid.box * SPEC.cloud.radius / SPEC.grid.base_cells)
        runs.append(read_run(write_run(tmp_path / f"g{lev}", "grid",
                                       shift=grid_offset + 0.03 * dx, spec=spec)))
    return runs


def test_study_references_recover_the_limits_and_flag_a_method_difference(tmp_path):
    """End to end on synthetic runs: each method's limit of t(1e-15) is recovered with its
    order (SPH 2 in h = R N^-1/3, grid 1 in dx; the crossing is interpolated exactly, so
    the bound is the root finder's), the references agree when the limits do, and a
    0.1 t_ff offset of the grid's limit is a difference of method: the GCIs (bands on
    the finest runs' errors) are 1.25 x 0.0118 / (2^(2/3) - 1) = 0.025 for SPH and
    1.25 x 0.00375 / (2 - 1) = 0.0047 for the grid, 0.03 together."""
    from compare.reference_study import estimates, references, write_study_references

    est = estimates(_study(tmp_path / "a", 0.0))
    e = est["t(1e-15)"]
    assert e["sph"].value == pytest.approx(1.1, abs=1e-7) and e["sph"].order == pytest.approx(2)
    assert e["grid"].value == pytest.approx(1.1, abs=1e-7) and e["grid"].order == pytest.approx(1)
    ref = references(est)["t(1e-15)"]
    assert not ref.method_difference and ref.value == pytest.approx(1.1, abs=1e-7)
    assert est["t(1e-15)"]["grid"].uncertainty == pytest.approx(1.25 * 0.00375, rel=1e-6)
    runs = _study(tmp_path / "b", 0.1)
    ref = references(estimates(runs))["t(1e-15)"]
    assert ref.method_difference
    text, ds = write_study_references(runs, tmp_path / "chart.png")
    assert "METHOD DIFFERENCE" in text and (tmp_path / "chart.png").stat().st_size > 10_000
    assert int(ds["method_difference"].sel(quantity="t(1e-15)")) == 1
    ds.to_netcdf(tmp_path / "ref.nc", engine="h5netcdf")
