"""The shared sink contract: keys, SinkState, the series record and old run folders."""

import numpy as np
import pytest

from cases.runfolder import RunWriter, read_run, read_sink_records, validate_run
from cases.sinks import SinkState, sink_params
from cases.spec import SpecError, load_case


def test_sinks_are_off_by_default():
    p = sink_params(load_case("bb93"))
    assert not p.enabled and p.rho_create == 0.0


@pytest.mark.parametrize("override, words", [
    ("sinks.rho_create=1e-20", "initial mean density"),
    ("sinks.accretion_radius=1e17", "cloud radius"),
    ("sinks.accretion_cells=0.5", ">= 1"),
    ("sinks.enabled=1", "true or false"),
    ("sinks.softening=-1.0", ">= 0"),
])
def test_bad_sink_keys_are_refused(override, words):
    with pytest.raises(SpecError, match=words):
        load_case("bb93", [override])


def test_sink_state_round_trip_and_totals():
    s = SinkState.empty()
    assert s.n == 0 and s.total_mass == 0.0
    a = s.append(2.0, [1.0, 0, 0], [0, 1.0, 0], [0, 0, 0.5], 3.0)
    b = s.append(1.0, [-2.0, 0, 0], [0, -2.0, 0], [0, 0, 0], 4.0)
    assert (a, b) == (0, 1)
    np.testing.assert_allclose(s.momentum(), [0.0, 0.0, 0.0])
    # L_z = 2*1*1 + 1*(-2)(-2) + 0.5 = 6.5
    np.testing.assert_allclose(s.angular_momentum(), [0.0, 0.0, 6.5])
    s.remove([0])
    assert s.ids.tolist() == [1] and s.append(1.0, [0, 0, 0], [0, 0, 0], [0, 0, 0], 5.0) == 2
    back = SinkState.from_arrays(s.to_arrays())
    assert back.ids.tolist() == [1, 2] and back.next_id == 3
    assert SinkState.from_arrays({}).n == 0


def _row(t):
    return {"t": t, "t_tff": t, "rho_max": 1.0, "rho_cen": 1.0, "mass": 1.0, "e_kin": 0.0,
            "e_grav": 0.0, "e_therm": 0.0, "l_z": 0.0, "wall_s": 0.0}


def test_series_keeps_a_per_sink_record(tmp_path):
    spec = load_case("bb93")
    w = RunWriter(tmp_path / "run", spec, "sph", "N=1")
    w.append(_row(1.0), sinks=None)
    s = SinkState.empty()
    s.append(1.0, [1, 2, 3], [4, 5, 6], [0, 0, 0], 1.5)
    w.append(_row(2.0), sinks=s)
    s.append(2.0, [7, 8, 9], [0, 0, 0], [0, 0, 0], 2.5)
    s.remove([0])
    w.append(_row(3.0), sinks=s)
    w.close()
    assert validate_run(tmp_path / "run") == []
    ds = read_run(tmp_path / "run").series
    assert ds["sink"].values.tolist() == [0, 1]
    m = ds["sink_m"].values
    assert np.isnan(m[0]).all() and m[1, 0] == 1.0 and np.isnan(m[1, 1])
    assert np.isnan(m[2, 0]) and m[2, 1] == 2.0
    assert ds["sink_x"].dims == ("time", "sink", "xyz")
    np.testing.assert_array_equal(ds["sink_x"].values[1, 0], [1, 2, 3])
    rec = read_sink_records(ds)
    assert [r[0].tolist() for r in rec] == [[], [0], [1]]


def test_series_without_sinks_has_no_record(tmp_path):
    w = RunWriter(tmp_path / "run", load_case("bb93"), "sph", "N=1")
    w.append(_row(1.0))
    w.close()
    ds = read_run(tmp_path / "run").series
    assert "sink_m" not in ds
    assert [r[0].size for r in read_sink_records(ds)] == [0]


def test_resumed_writer_keeps_the_record_up_to_the_checkpoint(tmp_path):
    spec = load_case("bb93")
    w = RunWriter(tmp_path / "run", spec, "sph", "N=1")
    s = SinkState.empty()
    s.append(1.0, [1, 2, 3], [4, 5, 6], [0, 0, 0], 0.5)
    w.append(_row(1.0), sinks=s)
    w.append(_row(2.0), sinks=s)
    w.close(state="interrupted")
    r = RunWriter.resume(tmp_path / "run", spec, t_resume=1.0, snapshots_kept=0)
    assert len(r.rows) == 1 and r.sink_rows[0][0].tolist() == [0]
    r.append(_row(1.5), sinks=None)
    r.close()
    m = read_run(tmp_path / "run").series["sink_m"].values
    assert m[0, 0] == 1.0 and np.isnan(m[1, 0])


def test_a_checkpoint_record_restores_the_rows_and_sinks_series_nc_lacks(tmp_path):
    """A resume from a checkpoint's series record restores the rows (and the per-sink
    record) written after series.nc was last rewritten."""
    spec = load_case("bb93")
    w = RunWriter(tmp_path / "run", spec, "sph", "N=1")
    s = SinkState.empty()
    w.append(_row(1.0), sinks=None, flush=True)  # series.nc holds this row only
    s.append(1.0, [1, 2, 3], [4, 5, 6], [0, 0, 0], 0.5)
    w.append(_row(2.0), sinks=s, flush=False)
    w.append(_row(3.0), sinks=s, flush=False)
    record = w.series_record()
    w._log.close()
    w._lock.close()  # the process dies: series.nc was not rewritten after t = 1
    r = RunWriter.resume(tmp_path / "run", spec, t_resume=2.0, snapshots_kept=0,
                         record=record)
    assert [row["t"] for row in r.rows] == [1.0, 2.0]
    assert [rec[0].tolist() for rec in r.sink_rows] == [[], [0]]
    r.close()
    ds = read_run(tmp_path / "run").series
    assert ds["t"].values.tolist() == [1.0, 2.0]
    assert np.isnan(ds["sink_m"].values[0, 0]) and ds["sink_m"].values[1, 0] == 1.0
