"""Checkpoints, resume, interruption, numerical failures and storage faults, on the
driver with a closed-form solver (the solvers' own restart tests live with them).

Bounds: output times are exact multiples of the cadence (rtol 1e-9, round-off)."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pytest
import xarray as xr
from toy_solver import toy_entry

from cases import checkpoint as ck
from cases.checkpoint import CheckpointError, newest_valid_checkpoint, write_checkpoint
from cases.runfolder import RunFolderError
from cases.spec import load_case
from runner.session import run_case

SPEC = load_case("bb93", ["output.every=0.05", "output.snapshot_every=0.1",
                          "output.checkpoint_every_tff=0.1"])
DT = 0.013 * SPEC.time.t_ff_quoted


def series(path):
    with xr.open_dataset(path / "series.nc", engine="h5netcdf") as ds:
        return ds.load()


def status(path):
    return json.loads((path / "status.json").read_text())


def test_resume_gives_the_same_series_as_an_uninterrupted_run(tmp_path):
    full = tmp_path / "full"
    assert run_case(toy_entry(dt=DT), SPEC, full, until=0.6, quiet=True) == 0
    part = tmp_path / "part"
    assert run_case(toy_entry(dt=DT), SPEC, part, until=0.35, quiet=True) == 0
    assert newest_valid_checkpoint(part) is not None
    assert run_case(toy_entry(dt=DT), SPEC, part, until=0.6, quiet=True,
                    resume=True) == 0
    a, b = series(full), series(part)
    assert a.sizes["time"] == b.sizes["time"] == 13
    for v in ("t", "rho_max", "e_kin"):
        np.testing.assert_array_equal(a[v].values, b[v].values)
    snaps_a = sorted(p.name for p in (full / "snapshots").iterdir())
    snaps_b = sorted(p.name for p in (part / "snapshots").iterdir())
    assert snaps_a == snaps_b
    for name in snaps_a:
        with h5py.File(full / "snapshots" / name) as fa, h5py.File(part / "snapshots" / name) as fb:
            np.testing.assert_array_equal(fa["state"][...], fb["state"][...])
    assert status(part)["state"] == "complete"


def test_resume_takes_the_series_from_the_checkpoint(tmp_path):
    """Checkpoints hold the series: a resume whose series.nc was last rewritten long
    before the checkpoint (here: cut back to its first two rows) still continues
    without a gap, and gives the uninterrupted run's series."""
    full = tmp_path / "full"
    assert run_case(toy_entry(dt=DT), SPEC, full, until=0.6, quiet=True) == 0
    part = tmp_path / "part"
    assert run_case(toy_entry(dt=DT), SPEC, part, until=0.35, quiet=True) == 0
    path, driver, _ = newest_valid_checkpoint(part)
    record = ck.read_checkpoint_series(path)
    t_rows = record["values"][:, [k.decode() for k in record["keys"]].index("t")]
    assert t_rows[-1] == pytest.approx(driver["t"], rel=1e-12)
    series(part).isel(time=slice(0, 2)).to_netcdf(part / "series.nc", engine="h5netcdf")
    assert run_case(toy_entry(dt=DT), SPEC, part, until=0.6, quiet=True,
                    resume=True) == 0
    a, b = series(full), series(part)
    for v in ("t", "rho_max", "e_kin"):
        np.testing.assert_array_equal(a[v].values, b[v].values)


def test_resume_refuses_a_different_spec(tmp_path):
    out = tmp_path / "r"
    run_case(toy_entry(dt=DT), SPEC, out, until=0.25, quiet=True)
    other = SPEC.replace(**{"sph.n_particles": 12345, "cloud.omega": 1e-13})
    with pytest.raises(RunFolderError, match=r"sph.n_particles \(30000 there, 12345 requested\)"):
        run_case(toy_entry(dt=DT), other, out, until=0.5, quiet=True, resume=True)


def test_run_refuses_to_overwrite_without_force(tmp_path):
    out = tmp_path / "r"
    run_case(toy_entry(dt=DT), SPEC, out, until=0.1, quiet=True)
    with pytest.raises(RunFolderError, match="--force"):
        run_case(toy_entry(dt=DT), SPEC, out, until=0.1, quiet=True)
    assert run_case(toy_entry(dt=DT), SPEC, out, until=0.1, quiet=True, force=True) == 0


def test_nan_stops_the_run_with_a_diagnostic_snapshot(tmp_path, capsys):
    out = tmp_path / "r"
    code = run_case(toy_entry(dt=DT, nan_at=0.32 * SPEC.time.t_ff_quoted), SPEC, out,
                    until=0.6, quiet=True)
    err = capsys.readouterr().err
    assert code == 1
    assert "rho_max" in err and "step" in err and "t/t_ff = 0.35" in err
    assert (out / "failure.hdf5").exists()
    assert status(out)["state"] == "failed"
    assert newest_valid_checkpoint(out) is not None  # the last good one is kept
    assert series(out)["t_tff"].values[-1] == pytest.approx(0.3)


def test_time_step_floor_stops_the_run(tmp_path, capsys):
    code = run_case(toy_entry(dt=DT, dt_floor=2 * DT), SPEC, tmp_path / "r",
                    until=0.2, quiet=True)
    err = capsys.readouterr().err
    assert code == 1 and "time step at element 3" in err and "below the floor" in err


def test_interrupted_checkpoint_write_keeps_the_previous_one(tmp_path, monkeypatch):
    write_checkpoint(tmp_path, 0, {"t": 1.0}, {"x": np.arange(3.0)})

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(ck.os, "replace", broken_replace)
    with pytest.raises(CheckpointError, match="No space left"):
        write_checkpoint(tmp_path, 1, {"t": 2.0}, {"x": np.arange(3.0)})
    path, driver, state = newest_valid_checkpoint(tmp_path)
    assert path.name == "checkpoint_0000.h5" and driver["t"] == 1.0
    assert not list((tmp_path / "checkpoints").glob(".*tmp"))


def test_truncated_checkpoint_is_skipped(tmp_path):
    write_checkpoint(tmp_path, 0, {"t": 1.0}, {"x": np.arange(3.0)})
    p = write_checkpoint(tmp_path, 1, {"t": 2.0}, {"x": np.arange(3.0)})
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 3])
    path, driver, _ = newest_valid_checkpoint(tmp_path)
    assert path.name == "checkpoint_0000.h5"


def test_full_disk_gives_a_clear_error(tmp_path, capsys):
    """A run on a tiny filesystem fails with a clear error and keeps its last checkpoint."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(mnt)],
                       capture_output=True)
    if r.returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        code = run_case(toy_entry(dt=0.002 * SPEC.time.t_ff_quoted), SPEC.replace(
            **{"output.every": 0.01, "output.snapshot_every": 0.01}), mnt / "r",
            until=3.0, quiet=True)
        err = capsys.readouterr().err
        assert code == 1
        assert "No space left on device" in err or "cannot write" in err
        assert "last checkpoint is kept" in err
        found = newest_valid_checkpoint(mnt / "r")
        if found is not None:  # whatever was written last must read back
            assert found[1]["t"] > 0
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


SCRIPT = textwrap.dedent("""
    import sys
    sys.path.insert(0, {tests!r})
    from cases.spec import load_case
    from runner.session import run_case
    from toy_solver import toy_entry
    spec = load_case("bb93", ["output.every=0.05"])
    entry = toy_entry(dt=0.01 * spec.time.t_ff_quoted, sleep=0.02)
    sys.exit(run_case(entry, spec, {out!r}, until=5.0, resume={resume}))
""")


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_writes_checkpoint_and_exits(tmp_path, sig, code):
    out = str(tmp_path / "r")
    tests = os.path.dirname(__file__)
    p = subprocess.Popen([sys.executable, "-c", SCRIPT.format(tests=tests, out=out,
                                                             resume=False)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while not (tmp_path / "r" / "series.nc").exists() and time.time() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == code, err
    assert "--resume" in err
    assert status(tmp_path / "r")["state"] == "interrupted"
    path, driver, _ = newest_valid_checkpoint(tmp_path / "r")
    t_int = driver["t"]
    # the resumed run continues from the checkpoint without gaps or duplicates
    p = subprocess.Popen([sys.executable, "-c", SCRIPT.format(tests=tests, out=out,
                                                             resume=True)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    n_before = series(tmp_path / "r").sizes["time"]
    deadline = time.time() + 60
    while time.time() < deadline:
        time.sleep(0.2)
        try:
            if series(tmp_path / "r").sizes["time"] > n_before + 1:
                break
        except OSError:  # the file is being replaced
            continue
    p.send_signal(signal.SIGTERM)
    p.communicate(timeout=60)
    t = series(tmp_path / "r")["t_tff"].values
    np.testing.assert_allclose(np.diff(t), 0.05, rtol=1e-9)
    assert t[-1] > t_int / SPEC.time.t_ff_quoted


def test_bench_run_reports_cost(tmp_path):
    from bench.run import bench_run

    r = bench_run(toy_entry(dt=DT), SPEC, 0.2)
    assert r["exit_status"] == 0 and r["steps"] == 16 and r["t_tff"] == pytest.approx(0.2)
    assert r["updates_per_second"] > 0 and r["peak_rss_mb"] > 0 and r["cpu_s"] >= 0
    for key in ("wall_s", "setup_s", "threads"):
        assert key in r
    # the solver's own split: the toy times its steps as toy_seconds, part of the run
    assert 0 < r["split"]["toy_seconds"] <= r["wall_s"]
