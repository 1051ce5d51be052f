"""The compare layer on synthetic run folders with known curves."""

import json

import h5py
import numpy as np
import pytest
import xarray as xr

from cases.runfolder import SERIES_VARIABLES, RunWriter
from cases.spec import load_case
from compare import DisagreementError, assert_agree
from compare.align import crossing_time, rms_log_difference, time_lag, value_at
from compare.cli import main

SPEC = load_case("bb93")
TFF = SPEC.time.t_ff_quoted


def rho_curve(t, shift=0.0):
    """log10 rho_max rises linearly from -17 at 1.0 to -13 at 1.2 (shifted by ``shift``)."""
    return 10 ** (-17 + 20 * np.clip(t - 1.0 - shift, 0, None))


def write_run(path, solver, shift=0.0, resolution="x", t_end=1.3, snapshots=()):
    attrs = {"rho_crit": 1e-15} if solver == "sph" else {}
    w = RunWriter(path, SPEC, solver, resolution, attrs=attrs)
    for t in np.arange(0.9, t_end + 1e-9, 0.01):
        row = {k: 1.0 for k in SERIES_VARIABLES}
        row.update(t=t * TFF, t_tff=t, rho_max=rho_curve(t, shift),
                   rho_cen=0.5 * rho_curve(t, shift), mass=2e33, wall_s=t)
        if solver == "sph":
            row["mass_above_rho_crit"] = 2e33 * (0.01 if rho_curve(t, shift) >= 1e-15 else 0.0)
        w.append(row)
    for i, t in enumerate(snapshots):
        write_snapshot(w.snapshot_path(i), solver, t)
    w.close()
    return path


def write_snapshot(path, solver, t_tff, n_clumps=2):
    r = SPEC.cloud.radius
    sigma = 0.012 * r
    centres = np.array([[-4 * sigma, 0, 0], [4 * sigma, 0, 0]])[:n_clumps]
    with h5py.File(path, "w") as f:
        if solver == "sph":
            rng = np.random.default_rng(0)
            pos = np.concatenate([c + sigma * rng.standard_normal((3000, 3)) for c in centres])
            h = np.full(pos.shape[0], 0.3 * sigma)
            g = f.create_group("PartType0")
            g["Coordinates"] = pos
            g["Velocities"] = np.zeros_like(pos)
            g["Masses"] = np.full(pos.shape[0], 0.02 * 2e33 / 3000)
            g["SmoothingLength"] = h
            g["Density"] = np.ones(pos.shape[0])
            f.create_group("Header").attrs["Time"] = t_tff * TFF
        else:
            n, half = 64, 0.25 * r
            dx = 2 * half / n
            ax = -half + (np.arange(n) + 0.5) * dx
            x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
            rho = np.zeros_like(x)
            for c in centres:
                rho += 0.02 * 2e33 / ((2 * np.pi) ** 1.5 * sigma**3) * np.exp(
                    -((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2) / (2 * sigma**2))
            g = f.create_group("level_00")
            g.attrs["origin"] = [-half] * 3
            g.attrs["dx"] = dx
            g["rho"] = rho
            for v in ("vx", "vy", "vz"):
                g[v] = np.zeros_like(rho)
            f.attrs["t"] = t_tff * TFF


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
