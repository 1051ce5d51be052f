"""A third method plugs in without an edit to sphgrid: the toy solver, installed as a
distribution with an entry point in the ``sphgrid.solvers`` group, runs through
``sphgrid run``, ``compare``, ``converge`` and the claims machinery, and its resolution
guard reaches series.nc, run.log and the plots."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

TESTS = Path(__file__).parent


def install_toy(site: Path) -> None:
    """A minimal installed distribution: metadata and entry_points.txt on a path entry,
    exactly what pip leaves in site-packages."""
    info = site / "sphgrid_toy-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: sphgrid-toy\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text('[sphgrid.solvers]\ntoy = toy_solver:ENTRY\n')


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    path = tmp_path_factory.mktemp("site")
    install_toy(path)
    return path


def sphgrid(site, *args, cwd):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(TESTS)]))
    return subprocess.run([sys.executable, "-m", "compare.cli", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=600)


def test_the_registry_finds_the_entry_point(site, monkeypatch):
    from cases import registry

    monkeypatch.syspath_prepend(str(site))
    monkeypatch.syspath_prepend(str(TESTS))
    registry.reload()
    try:
        assert registry.names() == ["sph", "grid", "toy"]
        assert registry.get("toy").snapshots.name == "toy-hdf5"
    finally:
        monkeypatch.undo()
        registry.reload()
    assert "toy" not in registry.names()


@pytest.fixture(scope="module")
def toy_run(site, tmp_path_factory):
    """``sphgrid run bb93 --solver toy`` to 1.3 t_ff: the folder and the command's output."""
    tmp = tmp_path_factory.mktemp("toy")
    r = sphgrid(site, "run", "bb93", "--solver", "toy", "--until", "1.3", "--set",
                "output.every=0.05", "--set", "output.snapshot_every=0.25", "--out",
                str(tmp / "toy"), cwd=tmp)
    assert r.returncode == 0, r.stderr
    return tmp / "toy", r


def test_toy_runs_compares_and_converges_from_the_command_line(site, toy_run, tmp_path):
    folder, r = toy_run
    # the guard: rho_max = 1e-18 exp(t/t_ff) passes 1e-15 at t = ln(1000) t_ff = 6.9: never
    # here; to 1.3 t_ff the ratio is exp(t / t_ff) / 1000, exact up to round-off
    with xr.open_dataset(folder / "series.nc", engine="h5netcdf") as ds:
        np.testing.assert_allclose(ds["guard_ratio"].values,
                                   np.exp(ds["t_tff"].values * 1.0) / 1000.0, rtol=1e-12)
        assert ds.attrs["guard"] == "rho_max / toy_limit"
    assert "resolution guard rho_max / toy_limit <= 1" in r.stdout

    # a toy whose limit is passed: the guard is reported and stops the run on request
    r = sphgrid(site, "run", "bb93", "--solver", "toy", "--until", "8.0", "--set",
                "output.every=0.5", "--set", "output.snapshot_every=2.0", "--set",
                "time.t_end=8.0", "--stop-at-guard", "--out",
                str(tmp_path / "toy-long"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    log = (tmp_path / "toy-long" / "run.log").read_text()
    assert "toy: resolution guard broken at t/t_ff = 6.9" in log
    st = json.loads((tmp_path / "toy-long" / "status.json").read_text())
    assert "stopped at the resolution guard" in st["message"]

    r = sphgrid(site, "compare", str(folder), str(tmp_path / "toy-long"), "--out",
                str(tmp_path / "cmp"), "--json", "--fragment-times", "0.5,1.0",
                "--slice-times", "0.5,1.0", "--threshold", "5e-19", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    long = [s for s in out["runs"] if s["t_reached"] > 5][0]
    # log-linear interpolation of an exponential is exact: round-off
    assert long["t_guard"] == pytest.approx(np.log(1000.0), abs=1e-9)
    # the toy sphere (2.7e-18 g/cm^3 at 1.0 t_ff, radius 0.72 R) fills the central window
    # 5.4 times above a 5e-19 threshold (the contrast asks for 3): one fragment
    short = [s for s in out["runs"] if s["t_reached"] < 2][0]
    assert short["fragments"]["1"] == 1
    for f in ("fig5.png", "slices.png", "comparison.nc"):
        assert (tmp_path / "cmp" / f).stat().st_size > 1000

    r = sphgrid(site, "converge", "bb93", "--toy-n", "100,200", "--until", "0.2", "--set",
                "output.every=0.05", "--out", str(tmp_path / "study"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr + r.stdout
    assert (tmp_path / "study" / "toy-n100" / "series.nc").exists()
    assert "toy n=200" in (tmp_path / "study" / "convergence.txt").read_text()


def test_claims_machinery_reads_a_third_method(site, toy_run, monkeypatch):
    """The claims register evaluates a toy run standing in for the paper's grid run: its
    series (no expansion, no rho_max peak: rho grows as exp(t / t_ff)) and its snapshots
    (no fragment above the register's threshold) are read through the registry."""
    from cases import registry
    from cases.runfolder import read_run
    from compare.claims import all_claims, claim_def, fragments_near
    from compare.guard import guard_broken_at

    monkeypatch.syspath_prepend(str(site))
    monkeypatch.syspath_prepend(str(TESTS))
    registry.reload()
    try:
        run = read_run(toy_run[0])
        assert guard_broken_at(run) is None
        wanted = ("grid-expansion", "grid-peak")
        claims = {c.id: c for c in all_claims({"grid": run}, None,
                                               only=lambda d: d.id in wanted)}
        assert set(claims) == set(wanted)
        for c in claims.values():
            assert c.verdict == "disagree" and c.robustness == "robust disagree", c
        # 2.7e-18 g/cm^3 at 1.0 t_ff: below every threshold of the register's range
        nominal = claim_def("grid-binary-count").nominal()
        assert fragments_near(run, 1.0, nominal).count == 0
    finally:
        monkeypatch.undo()
        registry.reload()
