"""Both solvers on the same case, lined up by the compare layer (small resolutions, CI)."""

import io

import numpy as np
import pytest
from analytic import free_fall_density_ratio

from cases.derived import free_fall_time, rho0
from cases.spec import load_case
from compare import DisagreementError, assert_agree
from compare.report import compare_runs
from runner.session import run_case

pytest.importorskip("petsc4py")
from cases import registry  # noqa: E402

SMALL_GRID = ["grid.base_cells=32", "grid.levels=1", "grid.sub_nx=32", "grid.sub_ny=32",
              "grid.sub_nz=16", "grid.mirror_z=true"]


@pytest.fixture(scope="module")
def collapse(tmp_path_factory):
    """uniform_collapse to 0.91 t_ff (rho_cen ~ 30 rho0) with both solvers."""
    out = tmp_path_factory.mktemp("collapse")
    spec = load_case("uniform_collapse", ["sph.n_particles=3000", "output.every=0.05",
                                          "output.snapshot_every=0.5", *SMALL_GRID])
    for name in ("sph", "grid"):
        assert run_case(registry.get(name), spec, out / name, until=0.91, quiet=True) == 0
    return spec, out


def test_pressure_free_collapse_agrees_with_analytic_and_between_methods(collapse):
    spec, out = collapse
    runs, _, _ = compare_runs([out / "sph", out / "grid"])
    tff_ratio = spec.time.t_ff_quoted / free_fall_time(rho0(spec))
    for run in runs:
        ds = run.series
        t = ds["t_tff"].values * tff_ratio
        exact = np.array([free_fall_density_ratio(x) for x in t]) * rho0(spec)
        err = ds["rho_cen"].values / exact - 1
        assert ds["rho_cen"].values[-1] > 25 * rho0(spec)
        assert np.max(np.abs(err)) < 0.10, (run.solver, err)
    # the two methods agree with each other within 0.05 dex (12%) up to 0.9 t_ff
    assert assert_agree(out / "sph", out / "grid", "rho_cen", window=(0.0, 0.9),
                        tol_dex=0.05) < 0.05
    with pytest.raises(DisagreementError):
        assert_agree(out / "sph", out / "grid", "rho_cen", window=(0.0, 0.9), tol_dex=1e-4)


@pytest.fixture(scope="module")
def bb93_low(tmp_path_factory):
    """bb93 with SPH N = 4000 and a 32^3 + 32x32x16 grid (mirror), to 1.12 t_ff."""
    out = tmp_path_factory.mktemp("bb93")
    spec = load_case("bb93", ["sph.n_particles=4000", "output.every=0.02",
                              "output.snapshot_every=0.5", *SMALL_GRID])
    logs = {}
    for name in ("sph", "grid"):
        stream = io.StringIO()
        assert run_case(registry.get(name), spec, out / name, until=1.12, stream=stream) == 0
        logs[name] = stream.getvalue()
    return spec, out, logs


def test_bb93_methods_agree_through_expansion_and_recollapse(bb93_low):
    """Empirical bounds (no analytic estimate exists for two methods at these low
    resolutions): as measured at this resolution when the test was written, rho_max differs
    by <= 0.05 dex to 1.0 t_ff and 0.12 dex at 1.0-1.1 t_ff, rho_cen by <= 0.08 dex to
    1.1 t_ff; the bounds 0.08 / 0.2 / 0.12 dex leave the code inside them by a factor
    1.6 / 1.7 / 1.5.  They guard against regressions, they are not a claim of accuracy:
    the accuracy against an independent reference is the convergence study's
    (docs/convergence, compare/reference.py)."""
    _, out, _ = bb93_low
    assert assert_agree(out / "sph", out / "grid", "rho_max", window=(0.0, 1.0),
                        tol_dex=0.08) < 0.08
    assert assert_agree(out / "sph", out / "grid", "rho_max", window=(1.0, 1.1),
                        tol_dex=0.2) < 0.2
    assert assert_agree(out / "sph", out / "grid", "rho_cen", window=(0.0, 1.1),
                        tol_dex=0.12) < 0.12


def test_low_n_failure_mode_is_flagged_before_fragmentation(bb93_low):
    """At N = 4000, rho_crit (1.1e-16) is passed near 1.08 t_ff, before the binary forms
    (~1.20 t_ff in the paper): the run says so and compare reports the crossing."""
    spec, out, logs = bb93_low
    assert "resolution guard broken" in logs["sph"]
    assert "Jeans mass is no longer resolved" in logs["sph"]
    assert "resolution guard broken" in (out / "sph" / "run.log").read_text()
    _, _, summaries = compare_runs([out / "sph", out / "grid"])
    s = next(s for s in summaries if s.solver == "sph")
    assert s.t_rho_crit is not None and s.t_rho_crit < 1.2
    assert 0 < s.mass_fraction_above_rho_crit < 1
