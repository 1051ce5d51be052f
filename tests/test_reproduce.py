"""``sphgrid reproduce bb97``: the run sets, the claims and the pipeline (on synthetic
run folders, so no simulation runs here; the quick reproduction itself is the
``reproduction``-marked test at the end).

Bounds: the synthetic series are sampled every 0.01 t_ff, so a peak is located to half a
sample (abs 0.006); snapshot times are multiples of the cadence to round-off (1e-6).
"""

import json
from pathlib import Path

import numpy as np
import pytest
from synthetic_runs import rho_curve, write_run

from cases.runfolder import read_run
from cases.spec import load_case
from compare import claims as cl
from compare.bb97 import FIGURES, FULL, QUICK, runs_for
from compare.cli import main
from compare.reproduce import reproduce, select_figures


@pytest.mark.parametrize("table", [FULL, QUICK], ids=["full", "quick"])
def test_every_run_is_a_valid_case(table):
    for d in table.values():
        spec = load_case(d.case, list(d.overrides))
        assert spec.name == d.case
    for fig in FIGURES.values():
        assert set(fig.runs) <= set(table)


def test_full_runs_are_the_papers():
    spec = {n: load_case(d.case, list(d.overrides)) for n, d in FULL.items()}
    assert [spec[n].sph.n_particles for n in ("sph-low", "sph-mid", "sph-3e4", "sph-4e4",
                                              "sph-high")] == [10000, 20000, 30000, 40000,
                                                               80000]
    assert spec["sph-low-eps1e14"].sph.epsilon == 1e14
    assert spec["sph-low-eps2e14"].sph.epsilon == 2e14
    assert spec["sph-high"].sph.epsilon == "h" and spec["sph-high"].sph.h_min == 1e14
    g = spec["grid"].grid
    assert (g.base_cells, g.levels, g.sub_nx, g.sub_ny, g.sub_nz) == (64, 4, 128, 128, 64)
    assert [spec[f"bb79-hmin{k}"].sph.h_min for k in ("0", "5", "10")] == pytest.approx(
        [0.0, 0.05 * 3.2e16, 0.10 * 3.2e16])
    assert all(spec[f"bb79-hmin{k}"].sph.n_particles == 8000 for k in ("0", "5", "10"))
    for tau in ("1", "0.3", "0.1"):
        s = spec[f"bar-tau{tau}"]
        assert s.eos.kind == "barotropic" and s.eos.tau == float(tau)
        assert s.sph.n_particles == 80000 and s.sph.h_min == 0 and s.time.t_end == 1.315
    # every slice panel falls on a snapshot time of its runs
    for fig in FIGURES.values():
        for name in fig.runs:
            out = spec[name].output
            for t in fig.times:
                k = (t - out.snapshot_from) / out.snapshot_every
                assert t >= out.snapshot_from and abs(k - round(k)) < 1e-6, (fig.key, name, t)


def test_runs_are_shared_between_figures():
    names = [d.name for d in runs_for(["fig4", "fig5", "fig6"], quick=False)]
    assert len(names) == len(set(names)) and names[0] == "sph-high"
    assert runs_for(["fig1"], quick=True) == []


def test_select_figures():
    assert select_figures(None) == list(FIGURES)
    assert select_figures("5, fig3") == ["fig5", "fig3"]
    with pytest.raises(ValueError, match="unknown figure"):
        select_figures("fig10")


def test_cli_refuses_an_unknown_figure(capsys):
    assert main(["reproduce", "bb97", "--only", "fig12"]) == 2
    assert "unknown figure 'fig12'" in capsys.readouterr().err


def _series(path, solver, shift=0.0, peak=False, t_end=1.3):
    """A synthetic run; with ``peak`` rho_max has a 1.12 t_ff maximum and dip."""
    def extra(t):
        if not peak:
            return {}
        bump = 3.0 * np.exp(-(((t - 1.12) / 0.01) ** 2))
        return {"rho_max": rho_curve(t, shift) * (1 + bump)}
    return write_run(path, solver, shift=shift, t_end=t_end, extra=extra)


def test_local_peak(tmp_path):
    assert cl.local_peak(read_run(_series(tmp_path / "a", "grid", peak=True))) == \
        pytest.approx(1.12, abs=0.006)
    assert cl.local_peak(read_run(_series(tmp_path / "b", "grid"))) is None


def _row(rows, claim_id):
    return next(r for r in rows if r.id == claim_id)


def test_lag_claim_agrees_and_disagrees(tmp_path):
    grid = read_run(_series(tmp_path / "g", "grid", peak=True))
    near = read_run(_series(tmp_path / "s1", "sph", shift=0.02))
    far = read_run(_series(tmp_path / "s2", "sph", shift=0.06))
    ok = cl.claims_with("sph-", {"grid": grid, "sph-high": near})
    bad = cl.claims_with("sph-", {"grid": grid, "sph-high": far})
    lag = _row(ok, "sph-lag")
    assert lag.verdict == "agree" and "+0.020" in lag.measured
    # the synthetic grid's 1.12 t_ff bump (x4) crosses 1e-14 early: that setting flips it
    assert lag.robustness == "fragile (3 of 4)" and lag.flips == ["rho_fragment=1e-14"]
    assert _row(bad, "sph-lag").verdict == "disagree"
    assert _row(ok, "sph-no-peak").verdict == "agree"  # the synthetic SPH run has no peak
    peaked = cl.claims_with("sph-", {"grid": grid, "sph-high": grid})
    assert _row(peaked, "sph-no-peak").verdict == "disagree"


def test_grid_phase_claims(tmp_path):
    rows = cl.claims_with("grid-", {"grid": read_run(_series(tmp_path / "g", "grid",
                                                              peak=True))})
    peak = _row(rows, "grid-peak")
    assert peak.verdict == "agree" and "1.12" in peak.measured
    # synthetic rho_cen rises 1 dex per 0.05 t_ff: not quasi-static at any setting
    qs = _row(rows, "grid-quasi-static")
    assert qs.verdict == "disagree" and qs.robustness == "robust disagree"


def test_missing_runs_are_not_run_rows():
    rows = cl.all_claims({}, None)
    assert rows and all(r.verdict == "not run" for r in rows)
    assert all(r.robustness == "not run" for r in rows)
    assert "| not run |" in cl.claims_markdown(rows)


def test_pipeline_on_synthetic_runs(tmp_path, capsys):
    """Finished runs are skipped, figures drawn, claims and the manifest written."""
    out = tmp_path / "bb97"
    for name in FIGURES["fig5"].runs:
        solver = FULL[name].solver
        _series(out / name, solver, shift=0.02 if solver == "sph" else 0.0,
                peak=solver == "grid")
    code = reproduce(["fig5"], quick=False, workers=1, out=out, command="test")
    text = capsys.readouterr().out
    assert code == 0
    assert "complete, skipped" in text
    assert (out / "figures" / "fig5.png").stat().st_size > 10_000
    assert sorted(p.name for p in (out / "series").glob("*.nc")) == sorted(
        f"{n}.nc" for n in FIGURES["fig5"].runs)
    claims = json.loads((out / "claims.json").read_text())
    assert claims and all("5" in c["figure"] for c in claims)
    lag = next(c for c in claims if "0.02 t_ff later" in c["claim"])
    assert lag["verdict"] == "agree"
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["command"] == "test" and manifest["runs"]["grid"]["complete"]


def test_fig1_needs_no_simulation(tmp_path):
    assert reproduce(["fig1"], quick=True, workers=1, out=tmp_path) == 0
    assert (tmp_path / "figures" / "fig1.png").exists()
    assert not any(p.is_dir() and p.name not in ("figures", "series")
                   for p in tmp_path.iterdir())
    rows = json.loads((tmp_path / "claims.json").read_text())
    assert [r["figure"] for r in rows] == ["1"] * 4


#: Claims that hold at quick resolution (the rest need the paper's resolution).
QUICK_CLAIMS = (
    "epsilon = 2h: pressure dominates",
    "epsilon = h/2, kernel softening",
    "bb79, h_min = 5% and 10% R",
    "the 1.12 t_ff rho_max peak is missing in SPH",
)


@pytest.mark.reproduction
def test_quick_reproduction(tmp_path):
    """``sphgrid reproduce bb97 --quick``: every figure drawn, the quick claims hold."""
    out = tmp_path / "quick"
    assert main(["reproduce", "bb97", "--quick", "--out", str(out)]) == 0
    for key in FIGURES:
        assert (out / "figures" / f"{key}.png").exists(), key
    rows = {r["claim"]: r for r in json.loads((out / "claims.json").read_text())}
    for start in QUICK_CLAIMS:
        row = next(r for c, r in rows.items() if c.startswith(start))
        assert row["verdict"] == "agree", row
    assert all(r["verdict"] != "not run" for r in rows.values())
    assert Path(out / "manifest.json").exists()


def test_a_claim_whose_event_never_happens_disagrees(tmp_path):
    """Runs that exist but never reach the event are a disagreement, not 'not run'."""
    grid = read_run(write_run(tmp_path / "g", "grid", t_end=1.1))  # stops below 1e-13
    sph = read_run(_series(tmp_path / "s", "sph", shift=0.02))
    row = _row(cl.claims_with("sph-", {"grid": grid, "sph-high": sph}), "sph-lag")
    assert row.verdict == "disagree" and "grid never reached" in row.measured
