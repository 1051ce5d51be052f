"""The grid solver through the driver: a short bb93 run gives a valid run folder, and
snapshots round-trip through load_level."""

from __future__ import annotations

import io

import h5py
import numpy as np
import pytest

from cases.runfolder import SERIES_VARIABLES, RunWriter, read_run, validate_run
from cases.spec import load_case
from grid import build_solver
from grid.snapshot import load_level
from runner.loop import run_simulation

SMALL = ["grid.base_cells=16", "grid.levels=1", "grid.sub_nx=16", "grid.sub_ny=16",
         "grid.sub_nz=16", "output.every=0.01", "output.snapshot_every=0.01"]


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    spec = load_case("bb93", SMALL)
    solver = build_solver(spec)
    path = tmp_path_factory.mktemp("run") / "bb93_grid"
    writer = RunWriter(path, spec, solver.name, solver.resolution(), solver.series_attrs())
    solver.attach_log(writer.log)
    summary = run_simulation(solver, writer, spec, until_tff=0.02, stream=io.StringIO())
    writer.close()
    return path, solver, summary


def test_run_folder_is_valid(small_run):
    path, solver, summary = small_run
    assert validate_run(path) == []
    run = read_run(path)
    assert run.solver == "grid"
    assert run.series.sizes["time"] == 3
    for key in SERIES_VARIABLES:
        assert np.all(np.isfinite(run.series[key].values))
    for key in ("mass_level_0", "mass_level_1", "mass_outflow", "jeans_max_level_1",
                "n_heated", "cfl_dt"):
        assert key in run.series
    assert run.series.attrs["levels"] == 1
    assert summary["t_tff"] == pytest.approx(0.02)
    if solver.gravity is not None:  # the gravity statistics reach run.log
        assert "gravity step 1: L0:" in (path / "run.log").read_text()


def test_series_mass_matches_cloud(small_run):
    """Initial mass = cloud + ambient medium in the box (cell-averaged IC, 0.5% on 16^3).

    Bound from the lattice-point count of the 4^3 sub-samples per cell (see
    tests/test_initial_conditions.py): 2.5 / n^2 with n = 4 R / dx = 16, i.e. 1%
    (measured 0.498%).  The drift is round-off: refluxing conserves mass exactly."""
    path, solver, _ = small_run
    spec = load_case("bb93", SMALL)
    run = read_run(path)
    r = spec.cloud.radius
    box = spec.grid.box * r
    rho0 = 3.0 * spec.cloud.mass * 1.989e33 / (4.0 * np.pi * r**3)
    v_cloud = 4.0 / 3.0 * np.pi * r**3
    expected = rho0 * v_cloud + spec.grid.ambient_density * rho0 * (box**3 - v_cloud)
    assert run.series["mass"].values[0] == pytest.approx(expected, rel=2.5 / 16**2)
    m = run.series["mass"].values + run.series["mass_outflow"].values
    print("relative mass drift", m[-1] / m[0] - 1.0)
    assert abs(m[-1] / m[0] - 1.0) < 1e-12  # refluxed levels, outflow counted


def test_snapshot_round_trip(small_run, tmp_path):
    path, solver, _ = small_run
    snap = tmp_path / "snap.hdf5"
    solver.write_snapshot(snap, {"index": 0, "t": solver.t})
    with h5py.File(snap) as f:
        assert f.attrs["case"] == "bb93"
        assert f.attrs["levels"] == 2
        assert tuple(f["level_01"].attrs["shape"]) == (16, 16, 16)
        assert f["level_00/vx"].shape == (17, 16, 16)
    for k, lev in enumerate(solver.levels):
        ds = load_level(snap, k)
        assert np.array_equal(ds["rho"].values, lev.active("rho"))
        assert np.array_equal(ds["phi"].values, lev.active("phi"))
        assert np.allclose(ds["x"].values, lev.geometry.centres(0))
        assert ds["vx_face"].shape == (lev.n[0] + 1, lev.n[1], lev.n[2])
        assert ds.attrs["dx"] == lev.dx
    snaps = read_run(path).snapshots
    assert len(snaps) == 3
