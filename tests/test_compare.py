"""The compare layer on synthetic run folders with known curves.

Bounds: the synthetic curves are piecewise exponentials (the kink on a sample) sampled
every 0.01 t_ff, which log-linear interpolation reproduces exactly; crossing times,
lags and values are checked to round-off of the interpolation (1e-6 absolute, 1e-9
relative).
"""

import json

import pytest
import xarray as xr
from synthetic_runs import write_run

from compare import DisagreementError, assert_agree
from compare.align import crossing_time, rms_log_difference, time_lag, value_at
from compare.cli import main


@pytest.fixture
def runs(tmp_path):
    grid = write_run(tmp_path / "grid", "grid", 0.0, "levels=2", snapshots=(1.25,))
    sph = write_run(tmp_path / "sph", "sph", 0.02, "N=80000", snapshots=(1.25,))
    return grid, sph


def test_alignment_numbers(runs):
    from cases.runfolder import read_run
    g, s = (read_run(p).series for p in runs)
    assert crossing_time(g, "rho_max", 1e-15) == pytest.approx(1.10, abs=1e-6)
    assert crossing_time(s, "rho_max", 1e-15) == pytest.approx(1.12, abs=1e-6)
    assert time_lag(s, g) == pytest.approx(0.02, abs=1e-6)
    assert value_at(g, "rho_max", 1.05) == pytest.approx(1e-16, rel=1e-9)
    # shifted by 0.02 t_ff on a slope of 20 dex per t_ff: 0.4 dex where both are rising
    assert rms_log_difference(s, g, "rho_cen", (1.15, 1.20)) == pytest.approx(0.4, rel=1e-6)


def test_compare_command_writes_table_netcdf_and_figures(runs, tmp_path, capsys):
    out = tmp_path / "cmp"
    code = main(["compare", str(runs[0]), str(runs[1]), "--out", str(out),
                 "--fragment-times", "1.25"])
    text = capsys.readouterr().out
    assert code == 0
    assert "grid levels=2" in text and "sph N=80000" in text
    for f in ("comparison.nc", "fig5.png", "slices.png"):
        assert (out / f).stat().st_size > 0
    ds = xr.open_dataset(out / "comparison.nc", engine="h5netcdf")
    assert float(ds["lag"].sel(run="sph N=80000")) == pytest.approx(0.02, abs=1e-6)
    assert float(ds["t_rho_crit"].sel(run="sph N=80000")) == pytest.approx(1.12, abs=1e-6)
    assert float(ds["mass_fraction_above_rho_crit"].sel(run="sph N=80000")) == pytest.approx(0.01)
    assert ds["fragments"].values.tolist() == [[2.0], [2.0]]
    ds.close()


def test_compare_json(runs, tmp_path, capsys):
    code = main(["compare", *map(str, runs), "--out", str(tmp_path / "c"), "--json",
                 "--reference", str(runs[1]), "--fragment-times", "1.25"])
    d = json.loads(capsys.readouterr().out)
    assert code == 0 and len(d["runs"]) == 2
    grid = d["runs"][0]
    assert grid["lag"] == pytest.approx(-0.02, abs=1e-6)
    assert grid["crossings"]["1e-14"] == pytest.approx(1.15, abs=1e-6)
    assert grid["fragments"]["1.25"] == 2


def test_compare_refuses_missing_folder(tmp_path, capsys):
    assert main(["compare", str(tmp_path / "none")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_assert_agree(runs):
    grid, sph = runs
    assert assert_agree(grid, sph, "rho_max", window=(0.9, 1.0), tol_dex=0.01) < 1e-12
    with pytest.raises(DisagreementError, match=r"disagrees by 0\.400 dex .* at t/t_ff = 1\.0"):
        assert_agree(grid, sph, "rho_max", window=(1.0, 1.1), tol_dex=0.1)
    with pytest.raises(DisagreementError, match="before the end of the window"):
        assert_agree(grid, sph, "rho_max", window=(1.0, 1.5))
