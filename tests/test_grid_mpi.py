"""The grid solver on two MPI ranks (``mpiexec -n 2 sphgrid run``) against one rank.

A small bb93 hierarchy (16^3 base with mirror, two 16x16x8 subgrids) runs to 0.03 t_ff
on one rank and on two; every series row of the two runs must agree to round-off, and a
run checkpointed on two ranks must resume on one.

Bound (RTOL = 1e-8 on rho_max, rho_cen, mass and the energies): the two runs do the same
arithmetic on the same cell values except (i) the order in which the reductions add
their per-rank parts (mass, energies, outflow: differences of order 1e-16 per sum) and
(ii) the inner products of PETSc's conjugate gradients, summed over two ranks, which
can move the iterate by round-off and at most change where CG stops; the stopping test
is rtol = 1e-8 (grid.poisson.RTOL), so the two potentials agree to that level, and a
potential error eps changes the density within a few steps by a fraction of order
eps (dt^2 |grad phi| / dx < 1 per step by the acceleration limit of grid.timestep).
Measured differences are far smaller (docs/scaling.md).

The test starts ``mpiexec`` itself; it is skipped only when there is no ``mpiexec`` or
MPI cannot start two processes here (it fails when petsc4py was built without MPI,
which is a set-up fault: ``make setup``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

RTOL = 1e-8
SETTINGS = ["grid.base_cells=16", "grid.levels=2", "grid.sub_nx=16", "grid.sub_ny=16",
            "grid.sub_nz=8", "grid.mirror_z=true", "output.every=0.01",
            "output.snapshot_every=0.01", "output.checkpoint_every_tff=0.01"]
COMPARED = ("rho_max", "rho_cen", "mass", "e_kin", "e_grav", "e_therm", "cfl_dt")
BIN = Path(sys.executable).parent


def _mpiexec() -> str:
    exe = shutil.which("mpiexec", path=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}")
    if exe is None:
        pytest.skip("no mpiexec on PATH (make setup installs MPICH)")
    try:
        out = subprocess.run([exe, "-n", "2", sys.executable, "-c",
                              "from mpi4py import MPI; print(MPI.COMM_WORLD.Get_size())"],
                             capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"MPI cannot start two processes here: {exc}")
    if out.returncode != 0 or out.stdout.split() != ["2", "2"]:
        pytest.skip(f"MPI cannot start two processes here: {out.stderr.strip()[-300:]}")
    return exe


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.setdefault("NUMBA_CACHE_DIR", str(Path.cwd() / ".cache" / "numba"))
    env["NUMBA_NUM_THREADS"] = "1"  # two ranks on a small machine
    return env


def _run(out: Path, until: float, ranks: int = 1, extra=()) -> None:
    cmd = [str(BIN / "sphgrid"), "run", "bb93", "--solver", "grid", "--until", str(until),
           "--out", str(out), *extra]
    for s in SETTINGS:
        cmd += ["--set", s]
    if ranks > 1:
        cmd = [_mpiexec(), "-n", str(ranks), *cmd]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=_env())
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]


def _series(path: Path) -> xr.Dataset:
    with xr.open_dataset(path / "series.nc", engine="h5netcdf") as ds:
        return ds.load()


def _largest_difference(a: xr.Dataset, b: xr.Dataset) -> dict[str, float]:
    assert a.sizes["time"] == b.sizes["time"]
    np.testing.assert_allclose(a["t_tff"].values, b["t_tff"].values, rtol=1e-12)
    return {v: float(np.max(np.abs(a[v].values - b[v].values) / np.abs(a[v].values)))
            for v in COMPARED}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    _mpiexec()
    root = tmp_path_factory.mktemp("mpi")
    _run(root / "one", 0.03)
    _run(root / "two", 0.03, ranks=2)
    return root


def test_two_ranks_give_the_one_rank_series(runs):
    """Same rows, same times; rho_max, rho_cen, mass, energies within RTOL."""
    a, b = _series(runs / "one"), _series(runs / "two")
    diff = _largest_difference(a, b)
    assert all(d <= RTOL for d in diff.values()), diff
    assert (runs / "two" / "status.json").exists()
    assert len(list((runs / "two" / "snapshots").glob("*.hdf5"))) == \
        len(list((runs / "one" / "snapshots").glob("*.hdf5")))


def test_snapshot_of_two_ranks_is_the_whole_hierarchy(runs):
    """Rank 0 writes one file per output holding every level whole, equal to the
    one-rank snapshot to RTOL."""
    import h5py

    last = sorted((runs / "one" / "snapshots").glob("*.hdf5"))[-1]
    with h5py.File(last) as f1, h5py.File(runs / "two" / "snapshots" / last.name) as f2:
        assert f1.attrs["levels"] == f2.attrs["levels"] == 3
        for k in range(3):
            for name in ("rho", "vx", "vy", "vz", "phi"):
                x, y = f1[f"level_{k:02d}/{name}"][...], f2[f"level_{k:02d}/{name}"][...]
                assert x.shape == y.shape
                scale = np.max(np.abs(x))
                assert np.max(np.abs(x - y)) <= RTOL * scale, (k, name)


def test_checkpoint_of_two_ranks_resumes_on_one(runs, tmp_path):
    """A checkpoint written on two ranks holds the whole levels: one rank resumes it and
    reaches the one-rank run's state to RTOL."""
    run = tmp_path / "resumed"
    _run(run, 0.02, ranks=2)
    _run(run, 0.03, extra=["--resume"])
    diff = _largest_difference(_series(runs / "one"), _series(run))
    assert all(d <= RTOL for d in diff.values()), diff
