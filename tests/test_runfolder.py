"""The run-folder contract: writer, reader, validator and the driver loop.

Bounds: output times are exact up to round-off; the toy solver's stop at rho_stop falls
on its first step past the crossing (0.336 t_ff), so within one step (0.01 t_ff).
"""

import json
import tomllib

import h5py
import numpy as np
import pytest
import xarray as xr
from toy_solver import ToySolver

from cases.runfolder import (
    SERIES_VARIABLES,
    RunFolderError,
    RunWriter,
    read_run,
    toml_dumps,
    validate_run,
)
from cases.spec import load_case
from runner.loop import output_times, run_simulation


@pytest.fixture
def spec():
    return load_case("bb93", ["output.every=0.1", "output.snapshot_every=0.2"])


def test_driver_writes_a_valid_run(tmp_path, spec):
    w = RunWriter(tmp_path / "run", spec, "sph", "N=100", attrs={"rho_crit": 1e-15})
    sim = ToySolver(spec, dt=0.03 * spec.time.t_ff_quoted)
    summary = run_simulation(sim, w, spec, until_tff=0.5, stream=None)
    w.close()
    assert validate_run(tmp_path / "run") == []
    run = read_run(tmp_path / "run")
    assert run.complete and run.solver == "sph"
    ds = run.series
    assert np.allclose(ds.t_tff.values, [0, 0.1, 0.2, 0.3, 0.4, 0.5])
    assert np.allclose(ds.rho_max.values, 1e-18 * np.exp(ds.t.values / spec.time.t_ff_quoted))
    assert ds.attrs["case"] == "bb93" and ds.attrs["rho_crit"] == 1e-15
    assert ds.rho_max.attrs["units"] == "g/cm^3"
    assert "n_bins" in ds
    assert len(run.snapshots) == 4  # 0, 0.2, 0.4 and the final 0.5
    assert summary["t_tff"] == pytest.approx(0.5)
    assert run.spec == spec
    meta = tomllib.loads((tmp_path / "run" / "run.toml").read_text())["run"]
    assert {"command", "git_commit", "threads", "versions"} <= set(meta)


def test_final_snapshot_always_written(tmp_path, spec):
    w = RunWriter(tmp_path / "r", spec, "sph", "N=100", attrs={"rho_crit": 1.0})
    run_simulation(ToySolver(spec, 0.05 * spec.time.t_ff_quoted), w, spec, 0.3, stream=None)
    snaps = sorted((tmp_path / "r" / "snapshots").glob("*.hdf5"))
    with h5py.File(snaps[-1]) as f:
        assert f.attrs["t_tff"] == pytest.approx(0.3)


def test_snapshots_start_at_snapshot_from(tmp_path):
    spec = load_case("bb93", ["output.every=0.1", "output.snapshot_every=0.1",
                              "output.snapshot_from=0.3"])
    w = RunWriter(tmp_path / "r", spec, "sph", "N=100", attrs={"rho_crit": 1.0})
    run_simulation(ToySolver(spec, 0.03 * spec.time.t_ff_quoted), w, spec, 0.55, stream=None)
    w.close()
    times = []
    for snap in sorted((tmp_path / "r" / "snapshots").glob("*.hdf5")):
        with h5py.File(snap) as f:
            times.append(f.attrs["t_tff"])
    assert times == pytest.approx([0.3, 0.4, 0.5, 0.55])


def test_rho_stop_ends_the_run(tmp_path):
    spec = load_case("bb93", ["output.every=0.1", "output.snapshot_every=0.1",
                              "time.rho_stop=1.4e-18"])
    w = RunWriter(tmp_path / "r", spec, "sph", "N=100", attrs={"rho_crit": 1.0})
    summary = run_simulation(ToySolver(spec, 0.01 * spec.time.t_ff_quoted), w, spec, 1.0,
                             stream=None)
    w.close()
    # the toy's rho_max = 1e-18 exp(t / t_ff) passes 1.4e-18 at t = 0.336 t_ff
    assert summary["stopped"].startswith("stopped at rho_max")
    assert summary["t_tff"] == pytest.approx(0.34, abs=0.011)
    run = read_run(tmp_path / "r")
    assert run.series.rho_max.values[-1] > 1.4e-18 > run.series.rho_max.values[-2]
    assert len(run.snapshots) >= 2  # the stopped state is kept as the last snapshot


def test_output_times():
    assert output_times(0.25, 0.1) == pytest.approx([0, 0.1, 0.2, 0.25])
    assert output_times(0.3, 0.1) == pytest.approx([0, 0.1, 0.2, 0.3])


def test_writer_refuses_existing_run_without_force(tmp_path, spec):
    RunWriter(tmp_path / "r", spec, "grid", "levels=0").close()
    with pytest.raises(RunFolderError, match="--force"):
        RunWriter(tmp_path / "r", spec, "grid", "levels=0")
    RunWriter(tmp_path / "r", spec, "grid", "levels=0", force=True).close()


def test_rows_must_be_complete_and_increasing(tmp_path, spec):
    w = RunWriter(tmp_path / "r", spec, "grid", "levels=0")
    row = {k: 1.0 for k in SERIES_VARIABLES}
    w.append(row)
    with pytest.raises(ValueError, match="increase"):
        w.append(row)
    with pytest.raises(ValueError, match="lacks"):
        w.append({"t": 2.0})


def test_validator_reports_each_problem(tmp_path, spec):
    assert validate_run(tmp_path / "nothing") == ["not a folder"]
    w = RunWriter(tmp_path / "r", spec, "sph", "N=1")
    w.append({k: 1.0 for k in SERIES_VARIABLES})
    w.close()
    assert validate_run(tmp_path / "r") == []
    with xr.open_dataset(tmp_path / "r" / "series.nc", engine="h5netcdf") as f:
        ds = f.load()
    ds.drop_vars("l_z").to_netcdf(tmp_path / "r" / "series.nc", engine="h5netcdf")
    assert any("'l_z'" in p for p in validate_run(tmp_path / "r"))
    (tmp_path / "r" / "run.toml").write_text("[run\n")
    assert any("run.toml" in p for p in validate_run(tmp_path / "r"))
    with pytest.raises(RunFolderError):
        read_run(tmp_path / "r")


def test_status_file(tmp_path, spec):
    w = RunWriter(tmp_path / "r", spec, "grid", "levels=0")
    assert json.loads((tmp_path / "r" / "status.json").read_text())["state"] == "running"
    w.append({**{k: 1.0 for k in SERIES_VARIABLES}, "t": 3.0e11}, flush=True)
    st = json.loads((tmp_path / "r" / "status.json").read_text())
    assert st["state"] == "running" and st["t"] == 3.0e11  # follows the run's series
    w.append({**{k: 1.0 for k in SERIES_VARIABLES}, "t": 4.0e11}, flush=False)
    assert json.loads((tmp_path / "r" / "status.json").read_text())["t"] == 3.0e11
    w.close("failed", "boom")
    st = json.loads((tmp_path / "r" / "status.json").read_text())
    assert st["state"] == "failed" and st["message"] == "boom"


def test_toml_dumps_roundtrip():
    data = {"a": 1, "b": {"c": 2.5, "d": "x y", "e": [1.0, 2.0], "f": True,
                          "g": {"h": 1e-300}}}
    assert tomllib.loads(toml_dumps(data)) == data


def test_a_folder_is_written_by_one_process_at_a_time(tmp_path, spec):
    """A second writer (new or resuming) is refused while the first holds the folder;
    once it closes, the folder can be resumed."""
    import os
    import subprocess
    import sys

    w = RunWriter(tmp_path / "r", spec, "sph", "N=100", attrs={"rho_crit": 1.0})
    w.append({k: 1.0 for k in SERIES_VARIABLES} | {"t": 0.0, "t_tff": 0.0, "wall_s": 0.0})
    code = ("import sys; from pathlib import Path; from cases.runfolder import RunWriter, "
            "RunFolderError; from cases.spec import load_case\n"
            "spec = load_case('bb93', ['output.every=0.1', 'output.snapshot_every=0.2'])\n"
            "try:\n    RunWriter.resume(Path(sys.argv[1]), spec, 0.0, 0)\n"
            "except RunFolderError as e:\n    print(e); sys.exit(3)\n")
    other = subprocess.run([sys.executable, "-c", code, str(tmp_path / "r")],
                           capture_output=True, text=True)
    assert other.returncode == 3 and "being written by another process" in other.stdout
    assert str(os.getpid()) in other.stdout
    with pytest.raises(RunFolderError, match="another process"):
        RunWriter(tmp_path / "r", spec, "sph", "N=100", force=True)
    w.close()
    again = subprocess.run([sys.executable, "-c", code, str(tmp_path / "r")],
                           capture_output=True, text=True)
    assert again.returncode == 0, again.stdout + again.stderr


def test_a_variable_that_appears_mid_run_is_kept(tmp_path, spec):
    """A row may add a variable the first rows lack (a refinement level created later):
    the series holds it, NaN before it appears; a variable a later row drops is NaN there."""
    w = RunWriter(tmp_path / "r", spec, "grid", "levels=0")
    first = {k: 1.0 for k in SERIES_VARIABLES}
    w.append(first)
    w.append(first | {"t": 2.0, "mass_level_3": 0.25})
    w.append(first | {"t": 3.0})
    w.close()
    with xr.open_dataset(tmp_path / "r" / "series.nc", engine="h5netcdf") as ds:
        got = ds["mass_level_3"].values
    assert np.isnan(got[0]) and got[1] == 0.25 and np.isnan(got[2])


def test_series_file_reads_back_as_written(tmp_path, spec):
    """series.nc holds every row's values, the units, the global attributes (str, int,
    float) and the per-sink record (a sink that appears at the second row: NaN before),
    exactly as xarray reads them back."""
    from cases.sinks import SinkState

    w = RunWriter(tmp_path / "r", spec, "sph", "N=10",
                  attrs={"softening": "kernel", "n_particles": 10, "rho_crit": 2.5e-17,
                         "units_extra": "cm", "guard": 0.5})
    rows = [{k: float(i + 1) * (j + 1) for j, k in enumerate(SERIES_VARIABLES)}
            for i in range(3)]
    sink = SinkState([7], [2.0e30], [[1.0, 2.0, 3.0]], [[4.0, 5.0, 6.0]], [[0.0] * 3],
                     [1.0])
    w.append(rows[0] | {"extra": 9.0})
    w.append(rows[1], sinks=sink)
    w.append(rows[2], sinks=sink)
    w.close()
    run = read_run(tmp_path / "r")
    ds = run.series
    for k in SERIES_VARIABLES:
        assert ds[k].dims == ("time",)
        assert ds[k].attrs["units"] == SERIES_VARIABLES[k]
        np.testing.assert_array_equal(ds[k].values, [r[k] for r in rows])
    assert ds["extra"].attrs["units"] == "cm"
    assert ds["extra"].values[0] == 9.0 and np.isnan(ds["extra"].values[1:]).all()
    assert ds.attrs["softening"] == "kernel" and ds.attrs["n_particles"] == 10
    assert ds.attrs["rho_crit"] == 2.5e-17 and ds.attrs["case"] == "bb93"
    assert ds.attrs["solver"] == "sph" and ds.attrs["resolution"] == "N=10"
    assert "units_extra" not in ds.attrs
    assert list(ds["sink"].values) == [7] and list(ds["xyz"].values) == ["x", "y", "z"]
    assert np.isnan(ds["sink_m"].values[0, 0]) and ds["sink_m"].values[2, 0] == 2.0e30
    np.testing.assert_array_equal(ds["sink_v"].values[1, 0], [4.0, 5.0, 6.0])
    assert ds["sink_x"].dims == ("time", "sink", "xyz")
    assert ds["sink_x"].attrs["units"] == "cm"
