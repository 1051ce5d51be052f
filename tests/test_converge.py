"""The convergence study: table, Jeans flags, skipping complete runs, the chart.

Bounds: the synthetic series have known lags and CPU times, so those are checked to the
interpolation's round-off (1e-6); t < 1.3 says an interrupted run stopped early.
"""

import json

import pytest
from synthetic_runs import SPEC, write_run

from cases.runfolder import read_run
from compare.converge import plot_speed_accuracy, study_table
from runner.study import Job, job_done, plan_jobs


@pytest.fixture
def study(tmp_path):
    runs = []
    for n, shift in [(10000, 0.06), (20000, 0.02), (40000, 0.0)]:
        spec = SPEC.replace(**{"sph.n_particles": n})
        runs.append(write_run(tmp_path / f"sph-N{n}", "sph", shift, f"N={n}", spec=spec))
    for lev, shift in [(0, -0.04), (2, 0.0)]:
        spec = SPEC.replace(**{"grid.levels": lev})
        runs.append(write_run(tmp_path / f"grid-L{lev}", "grid", shift, f"levels={lev}",
                              spec=spec, extra=lambda t, lev=lev: {
                                  "jeans_max_level_0": 0.1 + (0.5 if lev == 0 and t > 1.05
                                                              else 0.0)}))
    return tmp_path, [read_run(p) for p in runs]


def test_table_errors_against_finest_runs(study):
    _, runs = study
    rows = {f"{r.solver} {r.label}": r for r in study_table(runs)}
    assert rows["sph N=40000"].lag_own == 0.0
    assert rows["sph N=10000"].lag_own == pytest.approx(0.06, abs=1e-6)
    assert rows["sph N=20000"].lag_other == pytest.approx(0.02, abs=1e-6)
    assert rows["grid levels=0"].lag_own == pytest.approx(-0.04, abs=1e-6)
    assert rows["sph N=10000"].cpu_s == pytest.approx(13.0)
    # rho_crit = 1e-15 is passed at 1.10 + shift, before the 1e-14 event at 1.15 + shift
    assert rows["sph N=10000"].jeans_broken
    assert rows["grid levels=0"].jeans_broken and not rows["grid levels=2"].jeans_broken


def test_chart_and_job_skipping(study, tmp_path):
    _, runs = study
    out = plot_speed_accuracy(study_table(runs), tmp_path / "chart.png")
    assert out.stat().st_size > 10000
    job = Job("sph", "N=10000", (), tmp_path / "sph-N10000")
    assert job_done(job, 1.3) and not job_done(job, 1.4)
    st = json.loads((job.folder / "status.json").read_text())
    st["state"] = "interrupted"
    (job.folder / "status.json").write_text(json.dumps(st))
    assert not job_done(job, 1.3)


def test_plan_jobs(tmp_path):
    jobs = plan_jobs(["eos.cs=2e4"], {"grid": [0, 1], "sph": [10000, 20000]}, tmp_path)
    assert [j.folder.name for j in jobs] == ["sph-N10000", "sph-N20000", "grid-L0", "grid-L1"]
    assert jobs[0].overrides == ("eos.cs=2e4", "sph.n_particles=10000")


ORPHAN_SCRIPT = """
from pathlib import Path
from runner.study import Job, run_study
job = Job("sph", "N=8000", ("sph.n_particles=8000", "output.checkpoint_every_tff=0.05"),
          Path({out!r}), case="bb93")
run_study("bb93", [job], 1.3, 1)
"""


def test_a_worker_whose_study_dies_checkpoints_and_stops(tmp_path):
    """Killing the study process (SIGKILL, no clean-up) must not leave its run going."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "run"
    parent = subprocess.Popen([sys.executable, "-c", ORPHAN_SCRIPT.format(out=str(out))],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    status = out / "status.json"
    deadline = time.time() + 120
    while time.time() < deadline:
        if list(out.glob("checkpoints/*.h5")):  # the run is under way
            break
        time.sleep(0.2)
    else:
        parent.kill()
        pytest.fail("the worker's run never started")
    children = _children(parent.pid)
    assert children, "the study started no worker process"
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    deadline = time.time() + 60
    while time.time() < deadline:
        st = json.loads(status.read_text())
        if st["state"] != "running":
            break
        time.sleep(0.2)
    assert st["state"] == "interrupted" and st["t_tff"] < 1.3
    assert list((out / "checkpoints").glob("*.h5"))
    # and the worker process itself is gone (it does not wait for work that never comes)
    deadline = time.time() + 30
    while time.time() < deadline and any(os.path.exists(f"/proc/{p}") for p in children):
        time.sleep(0.2)
    assert not [p for p in children if os.path.exists(f"/proc/{p}")]


def _children(pid: int) -> list[int]:
    """PIDs of the live children of ``pid`` (Linux /proc)."""
    import os

    out = []
    for task in os.listdir(f"/proc/{pid}/task"):
        with open(f"/proc/{pid}/task/{task}/children") as fh:
            out += [int(c) for c in fh.read().split()]
    return out
