"""Sinks in compare: the binary's separation and mass ratio, the table and figure, and
sinks counted as fragments."""

import json

import numpy as np
import pytest
from synthetic_runs import SPEC, TFF, write_snapshot

from cases.runfolder import SERIES_VARIABLES, RunWriter, read_run
from cases.sinks import SinkState
from cases.units import AU, M_SUN
from compare.cli import main
from compare.fields import default_window
from compare.fragments import Fragments, add_sinks, fragments_in_snapshot
from compare.sinks import sink_series, sink_table

A = 100 * AU  # half the separation


def write_sink_run(path, solver, snapshots=()):
    """A run whose two sinks form at 1.20 and 1.22 t_ff at x = -A and +A, masses 0.1 and
    0.05 M_sun growing by 0.01 M_sun per 0.01 t_ff."""
    w = RunWriter(path, SPEC, solver, "x", attrs={"rho_crit": 1e-15} if solver == "sph" else {})
    for t in np.arange(1.0, 1.3 + 1e-9, 0.01):
        s = SinkState.empty()
        if t >= 1.2 - 1e-9:
            s.append((0.1 + (t - 1.2)) * M_SUN, [-A, 0, 0], [0, -1e4, 0], [0, 0, 0], 1.2 * TFF)
        if t >= 1.22 - 1e-9:
            s.append((0.05 + (t - 1.22)) * M_SUN, [A, 0, 0], [0, 1e4, 0], [0, 0, 0], 1.22 * TFF)
        row = {k: 1.0 for k in SERIES_VARIABLES}
        row.update(t=t * TFF, t_tff=t, rho_max=1e-14, rho_cen=1e-15, mass=2e33, wall_s=t,
                   n_sinks=s.n, sink_mass=s.total_mass)
        w.append(row, flush=False, sinks=s)
    for i, t in enumerate(snapshots):
        write_snapshot(w.snapshot_path(i), solver, t)
    w.close()
    return path


def test_binary_separation_and_mass_ratio(tmp_path):
    s = sink_series(read_run(write_sink_run(tmp_path / "r", "sph")).series)
    assert s.t_form == {0: pytest.approx(1.2), 1: pytest.approx(1.22)}
    i = int(np.argmin(np.abs(s.t_tff - 1.3)))
    assert s.n_sinks[i] == 2 and s.separation[i] == pytest.approx(2 * A)
    assert s.mass_ratio[i] == pytest.approx(0.13 / 0.2)
    j = int(np.argmin(np.abs(s.t_tff - 1.21)))
    assert s.n_sinks[j] == 1 and np.isnan(s.separation[j])


def test_compare_shows_sinks_for_any_number_of_runs(tmp_path, capsys):
    runs = [write_sink_run(tmp_path / n, solver) for n, solver in
            (("a", "sph"), ("b", "grid"), ("c", "sph"))]
    out = tmp_path / "cmp"
    assert main(["compare", *map(str, runs), "--out", str(out), "--fragment-times", "1.25"]) == 0
    text = capsys.readouterr().out
    assert "sinks (the two most massive" in text and (out / "sinks.png").exists()
    assert main(["compare", *map(str, runs), "--out", str(out), "--json",
                 "--fragment-times", "1.25"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert len(data["sinks"]) == 3 and data["sinks"][0]["n_sinks"] == 2
    assert data["sinks"][1]["separation"] == pytest.approx(2 * A)
    assert "1.2000" in sink_table([read_run(runs[0])], ["a"])


def test_a_sink_is_a_fragment():
    w = default_window(SPEC.cloud.radius)
    gas = Fragments(1, np.array([[0.0, 0.0, 0.0]]), np.array([1e-13]), np.array([1e31]),
                    np.array([1e-15]))
    inside = add_sinks(gas, w, np.array([[w.dx, 0.0, 0.0]]), np.array([1e32]))
    assert inside.count == 1 and inside.n_sinks == 1 and inside.mass[0] == pytest.approx(1.1e32)
    apart = add_sinks(gas, w, np.array([[0.2 * SPEC.cloud.radius, 0.0, 0.0]]), np.array([1e30]))
    assert apart.count == 2 and apart.n_sinks == 1
    outside = add_sinks(gas, w, np.array([[SPEC.cloud.radius, 0.0, 0.0]]), np.array([1e32]))
    assert outside.count == 1 and outside.n_sinks == 0


def test_fragment_finder_counts_the_runs_sinks(tmp_path):
    """The synthetic snapshot holds two gas clumps at +-4 sigma = +-0.048 R; the sinks at
    +-100 AU (0.03 R) lie within the clumps' radii and are the same objects."""
    run = write_sink_run(tmp_path / "r", "sph", snapshots=(1.25,))
    f = fragments_in_snapshot(run / "snapshots" / "snapshot_0000.hdf5",
                              default_window(SPEC.cloud.radius))
    assert f.count == 2 and f.n_sinks == 2
