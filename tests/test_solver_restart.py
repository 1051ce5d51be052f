"""Restart equivalence and real interruption of the real solvers."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from cases.checkpoint import newest_valid_checkpoint
from cases.spec import load_case
from compare.runner import run_case

OUTPUT = ["output.every=0.02", "output.snapshot_every=0.04", "output.checkpoint_every_tff=0.04"]
CASES = {
    "sph": ("bb93", ["sph.n_particles=2000", *OUTPUT], 0.12),
    "grid": ("bb93", ["grid.levels=1", "grid.base_cells=16", "grid.sub_nx=16", "grid.sub_ny=16",
                      "grid.sub_nz=8", *OUTPUT], 0.12),
}


def series(path):
    with xr.open_dataset(path / "series.nc", engine="h5netcdf") as ds:
        return ds.load()


def module(solver):
    if solver == "sph":
        import sph
        return sph
    import grid
    return grid


@pytest.mark.parametrize("solver", ["sph", "grid"])
def test_stop_and_resume_is_bitwise_identical(tmp_path, solver):
    case, overrides, until = CASES[solver]
    spec = load_case(case, overrides)
    mod = module(solver)
    assert run_case(mod, spec, solver, tmp_path / "full", until=until, quiet=True) == 0
    assert run_case(mod, spec, solver, tmp_path / "part", until=until / 2, quiet=True) == 0
    assert run_case(mod, spec, solver, tmp_path / "part", until=until, quiet=True,
                    resume=True) == 0
    a, b = series(tmp_path / "full"), series(tmp_path / "part")
    assert a.sizes["time"] == b.sizes["time"]
    for v in a.data_vars:
        if v != "wall_s":
            np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=v)


SCRIPT = """
import sys
from cases.spec import load_case
from compare.runner import run_case
import {solver} as mod
spec = load_case({case!r}, {overrides!r})
sys.exit(run_case(mod, spec, {solver!r}, {out!r}, until=50.0, resume={resume}))
"""


@pytest.mark.parametrize("solver", ["sph", "grid"])
def test_sigterm_to_a_real_run(tmp_path, solver):
    case, overrides, _ = CASES[solver]
    out = tmp_path / "r"
    env = dict(os.environ)

    def start(resume):
        code = SCRIPT.format(solver=solver, case=case, overrides=overrides, out=str(out),
                             resume=resume)
        return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=env)

    def wait_rows(n, proc):
        deadline = time.time() + 240
        while time.time() < deadline and proc.poll() is None:
            try:
                if series(out).sizes["time"] >= n:
                    return
            except (OSError, ValueError, KeyError):
                pass
            time.sleep(0.3)
        raise AssertionError(f"the run did not write {n} rows: {proc.poll()}")

    p = start(False)
    wait_rows(3, p)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 143, err
    assert "--resume" in err
    found = newest_valid_checkpoint(out)
    assert found is not None
    n_rows = series(out).sizes["time"]
    p = start(True)
    wait_rows(n_rows + 2, p)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    t = series(out)["t_tff"].values
    np.testing.assert_allclose(np.diff(t), 0.02, rtol=1e-9, atol=1e-12)
