"""The grid solver on two MPI ranks (``mpiexec -n 2 sphgrid run``) against one rank.

A small bb93 hierarchy (16^3 base with mirror, two 16x16x8 subgrids) runs to 0.03 t_ff
on one rank and on two; every series row of the two runs must agree to round-off, and a
run checkpointed on two ranks must resume on one.  The box exchange between ranks must
move the held values exactly (tests/mpi_box_exchange.py).

Bound (RTOL = 1e-6 on rho_max, rho_cen, mass and the energies; the last time step is not
compared, being clipped to the output time, a difference of nearly equal times): the
hydrodynamics of the two runs is the same arithmetic on the same cell values (checked
bit for bit in tests/test_grid_distributed.py); the mass and energy sums add their
per-rank parts in another order (1e-16). The Poisson solve differs: one rank runs the
case default (red-black sweeps over the stencil operators), two ranks the assembled
matrices with rank-local Gauss-Seidel sweeps (the stencil operators need one rank) and
a redundant coarsest solve, so CG takes other iterates to the same stopping test, a
relative residual of rtol = 1e-8 (set for these runs; the case default is looser). The
relative error of the potential is at most kappa * rtol, kappa the condition number of
the 7-point operator, about (2 n / pi)^2 = 100 on these 16-cell levels: 1e-6. Over these few steps a
potential error changes the velocities by dt times its gradient and the densities by
less (the acceleration limit of grid.timestep keeps dt^2 |grad phi| / dx below 1), so
1e-6 bounds the series too.

The test starts ``mpiexec`` itself; it is skipped only when there is no ``mpiexec`` or
MPI cannot start two processes here (it fails when petsc4py was built without MPI,
which is a set-up fault: ``make setup``).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

RTOL = 1e-6
SETTINGS = ["grid.base_cells=16", "grid.levels=2", "grid.sub_nx=16", "grid.sub_ny=16",
            "grid.sub_nz=8", "grid.mirror_z=true", "output.every=0.01",
            "output.snapshot_every=0.01", "output.checkpoint_every_tff=0.01",
            "grid.poisson_rtol=1e-8"]  # the tolerance the bound below is derived from
COMPARED = ("rho_max", "rho_cen", "mass", "e_kin", "e_grav", "e_therm")
#: Face velocities of the snapshots: a potential error of 1e-6 |phi| that varies from
#: cell to cell has a gradient up to 2e-6 |phi| / dx, while |v| ~ t |grad phi| ~
#: t |phi| / (8 dx) here (the cloud spans 8 cells of each level): 2 * 8 * RTOL.
V_RTOL = 16 * RTOL
BIN = Path(sys.executable).parent


def _mpiexec() -> str:
    exe = shutil.which("mpiexec", path=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}")
    if exe is None:
        pytest.skip("no mpiexec on PATH (make setup installs MPICH)")
    try:
        out = subprocess.run([exe, "-n", "2", sys.executable, "-c",
                              "from mpi4py import MPI; c = MPI.COMM_WORLD; n = c.allreduce(1); "
                              "c.Get_rank() == 0 and print(n)"],
                             capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        pytest.skip(f"MPI cannot start two processes here: {exc}")
    if out.returncode != 0 or out.stdout.split() != ["2"]:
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


def test_each_run_logs_the_poisson_settings_it_used(runs):
    """One rank runs the case default; two fall back to assembled Gauss-Seidel, and
    their run.log says so."""
    one = (runs / "one" / "run.log").read_text()
    two = (runs / "two" / "run.log").read_text()
    assert "gravity: multigrid smoother red-black, operators stencil" in one
    assert "gravity: multigrid smoother gauss-seidel, operators assembled" in two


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
                bound = V_RTOL if name.startswith("v") else RTOL
                assert np.max(np.abs(x - y)) <= bound * scale, (k, name)


def test_checkpoint_of_two_ranks_resumes_on_one(runs, tmp_path):
    """A checkpoint written on two ranks holds the whole levels: one rank resumes it and
    reaches the one-rank run's state to RTOL."""
    run = tmp_path / "resumed"
    _run(run, 0.02, ranks=2)
    _run(run, 0.03, extra=["--resume"])
    diff = _largest_difference(_series(runs / "one"), _series(run))
    assert all(d <= RTOL for d in diff.values()), diff


def test_box_exchange_moves_the_held_values_exactly():
    """grid.distributed.BoxExchange (a PETSc scatter) on two ranks against a known whole
    array (tests/mpi_box_exchange.py): every wanted cell is the held value bit for bit,
    NaN where no rank holds it; reused and rebuilt scatters alike."""
    script = Path(__file__).with_name("mpi_box_exchange.py")
    res = subprocess.run([_mpiexec(), "-n", "2", sys.executable, str(script)],
                         capture_output=True, text=True, timeout=300, env=_env())
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-3000:]
    # each rank reports; mpiexec may interleave the two ranks' lines ("ok 0ok 1")
    assert sorted(re.findall(r"ok (\d+)", res.stdout)) == ["0", "1"], res.stdout


def test_extrapolated_guesses_on_two_ranks_checkpoint_and_resume(tmp_path):
    """grid.poisson_guess = extrapolated keeps two potentials per level: spread over two
    ranks, checkpointed there and resumed on one, the run reaches the one-rank run's
    state to RTOL (the guesses change iterations, not the tolerance)."""
    guess = ["--set", "grid.poisson_guess=extrapolated"]
    _run(tmp_path / "one", 0.03, extra=guess)
    _run(tmp_path / "two", 0.02, ranks=2, extra=guess)
    _run(tmp_path / "two", 0.03, extra=[*guess, "--resume"])
    diff = _largest_difference(_series(tmp_path / "one"), _series(tmp_path / "two"))
    assert all(d <= RTOL for d in diff.values()), diff
