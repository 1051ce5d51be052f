"""Restart equivalence and real interruption of the real solvers.

Bounds: output cadences and the guard ratio rho_max / rho_crit are exact up to round-off
(1e-9, 1e-12).  The grid guard at t = 0: J at the m = 2 peak (1 + A) rho0 on the 32^3 base
is 0.1122 (ratio 1.122 with eta_p = 0.1); the cell averages lower the peak by well under
0.5%: atol 0.006.
"""

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest
import xarray as xr

from cases import registry
from cases.checkpoint import newest_valid_checkpoint
from cases.spec import load_case
from runner.session import run_case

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
    """The registry entry of a method."""
    return registry.get(solver)


@pytest.mark.parametrize("solver, extra", [("sph", []), ("grid", []),
                                           ("grid", ["grid.time_refinement=subcycle"]),
                                           ("grid", ["grid.time_scheme=second_order"]),
                                           ("grid", ["grid.time_scheme=second_order",
                                                     "grid.time_refinement=subcycle"]),
                                           ("grid", ["grid.poisson_guess=extrapolated"])],
                         ids=["sph", "grid", "grid-subcycle", "grid-second-order",
                              "grid-second-order-subcycle", "grid-extrapolated-guess"])
def test_stop_and_resume_is_bitwise_identical(tmp_path, solver, extra):
    case, overrides, until = CASES[solver]
    spec = load_case(case, overrides + extra)
    mod = module(solver)
    assert run_case(mod, spec, tmp_path / "full", until=until, quiet=True) == 0
    assert run_case(mod, spec, tmp_path / "part", until=until / 2, quiet=True) == 0
    assert run_case(mod, spec, tmp_path / "part", until=until, quiet=True, resume=True) == 0
    a, b = series(tmp_path / "full"), series(tmp_path / "part")
    assert a.sizes["time"] == b.sizes["time"]
    for v in a.data_vars:
        if v != "wall_s":
            np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=v)
    # the whole-run time split is in status.json, summed over the resumed parts
    full = json.loads((tmp_path / "full" / "status.json").read_text())
    part = json.loads((tmp_path / "part" / "status.json").read_text())
    split = {k: v for k, v in full.items() if k.endswith("_seconds")}
    assert split.get("gravity_seconds", 0) > 0 and len(split) >= 4
    assert sum(split.values()) <= float(a["wall_s"].values[-1]) + 1e-6
    assert part["gravity_seconds"] > 0 and set(split) <= set(part)
    assert "time split: " in (tmp_path / "full" / "run.log").read_text()


SCRIPT = """
import sys
from cases.spec import load_case
from cases import registry
from runner.session import run_case
spec = load_case({case!r}, {overrides!r})
sys.exit(run_case(registry.get({solver!r}), spec, {out!r}, until=50.0, resume={resume}))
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


def FaultyModule(solver, fault, after_steps):
    """A method's registry entry whose solver is real but gets a fault forced into it
    after ``after_steps`` steps."""
    entry = module(solver)

    def build(spec, **options):
        sim = entry.build(spec, **options)
        real_step = sim.step

        def step(t_stop):
            n = real_step(t_stop)
            if sim.steps == after_steps:
                fault(sim)
            return n

        sim.step = step
        return sim

    return replace(entry, build=build)


def nan_density(sim):
    if sim.name == "grid":
        sim.levels[-1].active("rho")[3, 4, 2] = np.nan
    else:
        sim.rho[17] = np.nan


def negative_density(sim):
    sim.levels[0].active("rho")[5, 5, 5] = -1e-20


@pytest.mark.parametrize("solver, fault, words", [
    ("grid", nan_density, ["density at level 1 cell (3, 4, 2)", "rho = nan"]),
    ("grid", negative_density, ["density at level 0 cell (5, 5, 5)", "rho = -1e-20"]),
    ("sph", nan_density, ["particle", "nan"]),
])
def test_forced_blow_up_stops_real_run(tmp_path, capsys, solver, fault, words):
    case, overrides, until = CASES[solver]
    spec = load_case(case, overrides)
    out = tmp_path / "r"
    code = run_case(FaultyModule(solver, fault, 3), spec, out, until=until, quiet=True)
    err = capsys.readouterr().err
    assert code == 1
    for w in words:
        assert w in err, err
    assert "step 3" in err and "t/t_ff" in err
    assert (out / "failure.hdf5").exists()
    import json
    status = json.loads((out / "status.json").read_text())
    assert status["state"] == "failed" and "step 3" in status["message"]
    # no row of the bad state reached the series
    assert np.all(np.isfinite(series(out)["rho_max"].values))
    assert np.all(series(out)["rho_max"].values > 0)


def test_poisson_failure_stops_grid_run(tmp_path, capsys):
    case, overrides, until = CASES["grid"]
    spec = load_case(case, overrides)
    code = run_case(module("grid"), spec, tmp_path / "r", until=until, quiet=True,
                    options={"petsc_options": "-ksp_max_it 1 -ksp_rtol 1e-14"})
    err = capsys.readouterr().err
    assert code == 1 and "Poisson solve" in err and "diverged" in err.lower(), err


def test_time_step_floor_stops_grid_run(tmp_path, capsys):
    case, overrides, until = CASES["grid"]
    spec = load_case(case, [*overrides, "time.dt_floor=0.05"])
    code = run_case(module("grid"), spec, tmp_path / "r", until=until, quiet=True)
    err = capsys.readouterr().err
    assert code == 1 and "time step" in err and "below the floor" in err, err


def test_stop_at_guard_sph(tmp_path):
    """N = 2000: rho_crit = 2.7e-17 is passed long before 1.3 t_ff; the run ends there."""
    spec = load_case("bb93", ["sph.n_particles=2000", "output.every=0.05",
                              "output.snapshot_every=0.5"])
    stream = __import__("io").StringIO()
    out = tmp_path / "r"
    assert run_case(module("sph"), spec, out, until=1.3, stop_at_guard=True,
                    stream=stream) == 0
    text = stream.getvalue()
    assert "resolution guard broken" in text and "rho_max / rho_crit = " in text
    assert "mass fraction above rho_crit" in text
    ds = series(out)
    rc = ds.attrs["rho_crit"]
    assert ds["t_tff"].values[-1] < 1.3
    assert ds["rho_max"].values[-1] > rc >= ds["rho_max"].values[-2]
    import json
    st = json.loads((out / "status.json").read_text())
    assert st["state"] == "complete" and "stopped at the resolution guard" in st["message"]
    # the guard in the series: above 1 in the last row only
    g = ds["guard_ratio"].values
    assert g[-1] > 1 >= g[-2]
    np.testing.assert_allclose(g, ds["rho_max"].values / rc, rtol=1e-12)


def test_time_step_floor_stops_sph_run(tmp_path, capsys):
    case, overrides, until = CASES["sph"]
    spec = load_case(case, [*overrides, "time.dt_floor=0.05"])
    code = run_case(module("sph"), spec, tmp_path / "r", until=until, quiet=True)
    err = capsys.readouterr().err
    assert code == 1 and "time step at particle" in err and "below the floor" in err, err


def test_too_few_bins_stops_sph_run(tmp_path, capsys):
    """A particle needing a step shorter than the shortest bin is an error, not a clip."""
    case, overrides, until = CASES["sph"]
    spec = load_case(case, [*overrides, "sph.max_bins=1"])
    code = run_case(module("sph"), spec, tmp_path / "r", until=until, quiet=True)
    err = capsys.readouterr().err
    assert code == 1 and "shortest block step" in err, err


def infinite_density(sim):
    sim.levels[0].active("rho")[6, 7, 3] = np.inf


def test_infinite_density_stops_grid_run(tmp_path, capsys):
    case, overrides, until = CASES["grid"]
    code = run_case(FaultyModule("grid", infinite_density, 2), load_case(case, overrides),
                    tmp_path / "r", until=until, quiet=True)
    err = capsys.readouterr().err
    assert code == 1 and "density at level 0 cell (6, 7, 3)" in err and "inf" in err, err


def test_grid_jeans_guard_reports_to_the_user(tmp_path):
    """Base-only 32^3 bb93 has J = 0.112 at 1.1 rho0: with eta_p = 0.1 and no heating the
    guard fires at once, on stdout and in run.log; each Poisson solve is logged."""
    spec = load_case("bb93", ["grid.levels=0", "grid.base_cells=32", "grid.heating=false",
                              "grid.heating_eta=0.1", "output.every=0.02"])
    stream = __import__("io").StringIO()
    assert run_case(module("grid"), spec, tmp_path / "r", until=0.04, stream=stream) == 0
    log = (tmp_path / "r" / "run.log").read_text()
    for text in (stream.getvalue(), log):
        assert "resolution guard broken" in text and "J / eta_p = 1.1" in text
        assert "J = 0.112 > eta_p = 0.10 without heating on level 0" in text
    g = series(tmp_path / "r")["guard_ratio"].values
    np.testing.assert_allclose(g[0], 1.12, atol=0.006)
    assert "gravity step 1: L0: cg/mg its=" in log
