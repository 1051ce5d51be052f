"""The SPH solver through the driver: a snapshot read back, a run folder that validates."""

import h5py
import numpy as np
import pytest

from cases.derived import cloud_mass, critical_density, rho0
from cases.runfolder import RunWriter, read_run, validate_run
from cases.spec import load_case
from runner.loop import run_simulation
from sph import build_solver
from sph.snapshot import DATASET_UNITS, read_snapshot

N = 600


@pytest.fixture(scope="module")
def spec():
    return load_case("bb93", [f"sph.n_particles={N}", "output.every=0.01",
                              "output.snapshot_every=0.02"])


def test_snapshot_round_trip(spec, tmp_path):
    solver = build_solver(spec)
    path = tmp_path / "snap.hdf5"
    solver.write_snapshot(path, {"index": 0, "t": solver.t, "t_tff": 0.0})
    with h5py.File(path, "r") as f:
        for group in ("Header", "Units", "PartType0"):
            assert group in f
        hd = f["Header"].attrs
        assert list(hd["NumPart_ThisFile"])[:1] == [N]
        assert list(hd["NumPart_Total"])[:1] == [N]
        assert hd["Time"] == 0.0 and hd["Case"] == "bb93"
        assert f["Units"].attrs["Unit length in cgs (U_L)"] == 1.0
        assert hd["UnitLength_in_cm"] == 1.0 and hd["UnitMass_in_g"] == 1.0
        for name, unit in DATASET_UNITS.items():
            assert f["PartType0"][name].attrs["units"] == unit
    snap = read_snapshot(path)
    assert snap["Coordinates"].shape == (N, 3) and snap["Velocities"].shape == (N, 3)
    for name in ("Masses", "SmoothingLength", "Density", "ParticleIDs", "TimeBin",
                 "AboveRhoCrit"):
        assert snap[name].shape == (N,)
    # cgs: the masses add up to the cloud mass, the radii to the cloud radius
    assert snap["Masses"].sum() == pytest.approx(cloud_mass(spec), rel=1e-12)
    r = np.linalg.norm(snap["Coordinates"], axis=1)
    # lattice-point discrepancy of the sphere, ~sqrt(4 pi) n / (3 N) = 1% in radius at
    # N = 600 (tests/test_initial_conditions.py): bound 5% (measured 2e-4)
    assert r.max() == pytest.approx(spec.cloud.radius, rel=0.05)
    # Upper bound: the m = 2 peak (1 + A) rho0 times the 2% kernel-sum error of a lattice
    # (tests/test_sph_density.py); measured 1.081 rho0.  The lower one is loose: a particle
    # on a free surface sees about half a kernel of gas (measured 0.38 rho0).
    peak = (1.0 + spec.cloud.amplitude) * rho0(spec)
    assert np.all(snap["Density"] > 0.1 * rho0(spec)) and np.all(snap["Density"] < 1.02 * peak)
    assert sorted(snap["ParticleIDs"]) == list(range(1, N + 1))
    rc = critical_density(cloud_mass(spec), N, spec.sph.n_neigh, spec.eos.cs)
    assert np.array_equal(snap["AboveRhoCrit"], snap["Density"] > rc)


def test_run_folder_validates(spec, tmp_path):
    solver = build_solver(spec)
    writer = RunWriter(tmp_path / "run", spec, "sph", solver.resolution(),
                       attrs=solver.series_attrs())
    summary = run_simulation(solver, writer, spec, until_tff=0.04, stream=None)
    writer.close("complete")
    assert summary["t_tff"] == pytest.approx(0.04, rel=1e-9)
    assert validate_run(tmp_path / "run") == []
    run = read_run(tmp_path / "run")
    assert run is not None
    assert len(list((tmp_path / "run" / "snapshots").glob("*.hdf5"))) >= 2


def test_checkpoint_restore_reproduces_the_state(spec):
    a = build_solver(spec)
    tff = spec.time.t_ff_quoted
    for k in (1, 2):
        while a.t < k * 0.01 * tff * (1 - 1e-12):
            a.step(k * 0.01 * tff)
    b = build_solver(spec)
    b.restore_state(a.checkpoint_state())
    assert b.t == a.t and b.steps == a.steps
    da, db = a.diagnostics(), b.diagnostics()
    # the restored state holds the same numbers and the code is deterministic: exact
    for key in ("rho_max", "rho_cen", "mass", "e_kin", "l_z", "e_grav"):
        assert db[key] == da[key], key
    # both continue identically for a step
    a.step(0.03 * tff)
    b.step(0.03 * tff)
    assert b.diagnostics()["rho_max"] == a.diagnostics()["rho_max"]
