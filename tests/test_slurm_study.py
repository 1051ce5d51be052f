"""A study of four runs through a real single-node Slurm: one job killed with scancel
mid-run, the study left and picked up again, and the series identical to a local run
of the same study.

The cluster (munged, slurmctld, slurmd on this machine, see tests/slurm_cluster.py)
needs root and the Debian packages slurm-wlm and munge (tools/setup.sh installs them
when run as root); elsewhere the test is skipped with the reason.

"Identical" is bitwise: every series variable but ``wall_s`` compared with
``assert_array_equal``.  A resumed run continues from the exact state of its
checkpoint (tests/test_solver_restart.py), and each run has one numba thread in
both studies (the Slurm jobs ask for one core; the local study is run with
NUMBA_NUM_THREADS=1), so no tolerance is needed and none is allowed.
"""

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from slurm_cluster import ClusterUnavailable, check_machine, start_cluster

UNTIL = "0.5"
#: Small runs (5-15 s each on one core) with a checkpoint every 0.04 t_ff, so that the
#: killed run has one within its first seconds.
STUDY = ["bb93", "--set", "output.every=0.02", "--set", "output.checkpoint_every_tff=0.04",
         "--set", "grid.base_cells=16", "--set", "grid.sub_nx=16", "--set", "grid.sub_ny=16",
         "--set", "grid.sub_nz=8", "--sph-n", "2000,3000", "--grid-levels", "0,1",
         "--until", UNTIL]
RUNS = ["sph-N2000", "sph-N3000", "grid-L0", "grid-L1"]
#: The run whose job is cancelled (the longest one, so it is surely mid-run).
VICTIM = ("grid levels=1", "grid-L1")
#: The run whose job gets Slurm's time-limit warning (USR2, as ``--signal=USR2@...``
#: sends it before the limit; pre-emption through submitit works the same way).
WARNED = ("grid levels=0", "grid-L0")
#: Seconds any one phase may take before the test gives up (a loaded 2-core machine).
PHASE_TIMEOUT_S = 300


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    try:
        check_machine()
    except ClusterUnavailable as exc:
        pytest.skip(f"no test Slurm cluster: {exc}")
    try:
        import submitit  # noqa: F401
    except ImportError:
        pytest.skip("submitit is not installed (pip install -e '.[slurm]'; tools/setup.sh "
                    "does it)")
    c = start_cluster(tmp_path_factory.mktemp("slurm"))
    old = os.environ.get("SLURM_CONF")
    os.environ["SLURM_CONF"] = str(c.conf)
    try:
        yield c
    finally:
        c.stop()
        if old is None:
            os.environ.pop("SLURM_CONF", None)
        else:
            os.environ["SLURM_CONF"] = old


def _default_sigint() -> None:
    """In the child before exec: SIGINT back to its default disposition."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Study:
    """``sphgrid converge`` in a subprocess, its output collected line by line."""

    def __init__(self, args, env=None):
        self.lines: list[str] = []
        # Ctrl-C must reach the study as in a terminal, even where this test runs with
        # SIGINT ignored (a background job of a non-interactive shell): Python installs
        # its KeyboardInterrupt handler only when it starts with SIGINT at its default.
        self.proc = subprocess.Popen([sys.executable, "-m", "compare.cli", "converge", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, env=env, preexec_fn=_default_sigint)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def text(self) -> str:
        return "\n".join(self.lines)

    def wait_for(self, pattern: str, timeout: float = PHASE_TIMEOUT_S) -> re.Match:
        deadline = time.time() + timeout
        while time.time() < deadline:
            m = re.search(pattern, self.text)
            if m:
                return m
            if self.proc.poll() is not None:
                self._reader.join(5)
                m = re.search(pattern, self.text)
                if m:
                    return m
                raise AssertionError(f"the study ended ({self.proc.returncode}) without "
                                     f"{pattern!r}:\n{self.text}")
            time.sleep(0.1)
        raise AssertionError(f"no {pattern!r} within {timeout} s:\n{self.text}")

    def wait(self, timeout: float = PHASE_TIMEOUT_S) -> int:
        code = self.proc.wait(timeout)
        self._reader.join(5)
        return code

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def series(folder: Path) -> xr.Dataset:
    with xr.open_dataset(folder / "series.nc", engine="h5netcdf") as ds:
        return ds.load()


def job_state(cluster, job_id: str) -> str:
    return cluster.run("squeue", "-h", "--states=all", "-o", "%T", "-j", job_id,
                       check=False).strip()


def wait_mid_run(cluster, run: Path, job_id: str, study: Study) -> None:
    """Until the job runs and its run has a checkpoint (the run is not complete: the
    test checks in its log afterwards that it was stopped before ``UNTIL``)."""
    deadline = time.time() + PHASE_TIMEOUT_S
    while not list((run / "checkpoints").glob("*.h5")):
        assert time.time() < deadline, f"{run.name} wrote no checkpoint:\n{study.text}"
        time.sleep(0.1)
    assert job_state(cluster, job_id) == "RUNNING"


def stopped_and_resumed(run: Path) -> float:
    """t/t_ff at which the run was stopped by SIGTERM with a checkpoint, checking that
    it then resumed from a checkpoint."""
    log = (run / "run.log").read_text()
    stop = re.search(r"run interrupted: SIGTERM at t/t_ff = ([\d.]+), checkpoint "
                     r"checkpoint_\d+\.h5", log)
    assert stop, log
    assert re.search(r"resumed from checkpoint_\d+\.h5 at t/t_ff", log[stop.end():]), log
    return float(stop.group(1))


def test_study_through_slurm_with_a_cancelled_job(cluster, tmp_path):
    t_start = time.time()
    cfg = tmp_path / "cluster.toml"
    cfg.write_text(f'[slurm]\npartition = "{cluster.partition}"\ntime_limit = 10\n'
                   'cpus_per_run = 1\nmem_per_run = "1G"\nmax_resubmissions = 2\n'
                   'poll_interval = 0.5\n')
    out = tmp_path / "slurm-study"
    args = [*STUDY, "--out", str(out), "--executor", "slurm", "--cluster-config", str(cfg)]
    studies = []
    try:
        first = Study(args)
        studies.append(first)
        warned_id = first.wait_for(rf"{WARNED[0]}: submitted as Slurm job (\d+)").group(1)
        victim_id = first.wait_for(rf"{VICTIM[0]}: submitted as Slurm job (\d+)").group(1)
        wait_mid_run(cluster, out / WARNED[1], warned_id, first)
        cluster.run("scancel", "--signal=USR2", warned_id)
        wait_mid_run(cluster, out / VICTIM[1], victim_id, first)
        # jobs queued from now on stay queued (a DOWN partition takes jobs but starts none),
        # so the study below is left while it still has work, however fast the runs are
        cluster.run("scontrol", "update", f"PartitionName={cluster.partition}", "State=DOWN")
        cluster.run("scancel", victim_id)
        t_cancel = time.time()
        m = first.wait_for(rf"{VICTIM[0]}: Slurm job {victim_id} ended (\w+) before the run "
                           r"finished; resubmitted as job (\d+)")
        assert m.group(1) == "CANCELLED"
        # leave the study (Ctrl-C) while jobs are still queued or running ...
        first.proc.send_signal(signal.SIGINT)
        assert first.wait() == 130, first.text
        assert "left the study" in first.text
        book = json.loads((out / "slurm" / "jobs.json").read_text())
        live_before = {k: v["jobs"] for k, v in book.items()}
        assert len(live_before[VICTIM[0]]) == 2
        # ... and pick it up again: the same command watches the jobs it finds
        cluster.run("scontrol", "update", f"PartitionName={cluster.partition}", "State=UP")
        second = Study(args)
        studies.append(second)
        assert second.wait() == 0, second.text
        t_slurm = time.time() - t_start
    finally:
        for s in studies:
            s.kill()
    assert "picked up Slurm job" in second.text, second.text
    book = json.loads((out / "slurm" / "jobs.json").read_text())
    picked = re.findall(r"converge: (.+?): picked up Slurm job (\d+)", second.text)
    for key, jid in picked:  # a job that was still there was not submitted again
        assert book[key]["jobs"] == live_before[key] and book[key]["job_id"] == jid
    assert len(book[VICTIM[0]]["jobs"]) == 2
    # the cancelled run checkpointed on SIGTERM, mid-run, and resumed from a checkpoint
    t_killed = stopped_and_resumed(out / VICTIM[1])
    assert t_killed < float(UNTIL)
    # the warned job checkpointed, was requeued by submitit under the same job id (the
    # study submitted nothing) and resumed
    t_warned = stopped_and_resumed(out / WARNED[1])
    assert t_warned < float(UNTIL)
    assert book[WARNED[0]]["jobs"] == [warned_id]
    warned_log = (out / "slurm" / warned_id / f"{warned_id}_0_log.out").read_text()
    assert f"Requeued job {warned_id}" in warned_log, warned_log
    for name in RUNS:
        st = json.loads((out / name / "status.json").read_text())
        assert st["state"] == "complete" and st["t_tff"] >= float(UNTIL) - 1e-9, (name, st)
    # threads follow the job's cores (one), not the machine's CPUs
    logs = "".join(p.read_text() for p in (out / "slurm").glob("*/*_log.out"))
    assert set(re.findall(r"(\d+) thread\(s\)", logs)) == {"1"}, logs
    for name in RUNS:
        assert "threads = 1\n" in (out / name / "run.toml").read_text(), name

    # the same study on local processes, one thread per run
    t0 = time.time()
    local = Study([*STUDY, "--out", str(tmp_path / "local-study"), "--workers", "2"],
                  env={**os.environ, "NUMBA_NUM_THREADS": "1"})
    try:
        assert local.wait() == 0, local.text
    finally:
        local.kill()
    t_local = time.time() - t0
    for name in RUNS:
        a, b = series(tmp_path / "local-study" / name), series(out / name)
        assert a.sizes["time"] == b.sizes["time"] > 10, name
        for v in a.data_vars:
            if v != "wall_s":
                np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=f"{name} {v}")
    print(f"\nslurm study {t_slurm:.1f} s (scancel at {t_cancel - t_start:.1f} s, killed "
          f"at t/t_ff = {t_killed}, warned at t/t_ff = {t_warned}), local study "
          f"{t_local:.1f} s")


def test_refusals_and_failures_through_slurm(cluster, tmp_path):
    """sbatch's refusal is a user error (exit 2, Slurm's words); a run that fails by
    itself is reported, not resubmitted (a rerun would fail the same way)."""
    base = ["bb93", "--set", "grid.base_cells=16", "--set", "grid.sub_nx=16", "--set",
            "grid.sub_ny=16", "--set", "grid.sub_nz=8", "--grid-levels", "0", "--until", "0.1",
            "--executor", "slurm", "--poll-interval", "0.5", "--time-limit", "5"]
    bad = Study([*base, "--out", str(tmp_path / "a"), "--partition", "nosuch"])
    assert bad.wait() == 2
    assert "sbatch refused the job of grid levels=0" in bad.text
    assert "invalid partition" in bad.text.lower(), bad.text
    # time.dt_floor above the first step's dt: the grid run stops at step 1 with status 1
    failing = Study([*base, "--out", str(tmp_path / "b"), "--partition", cluster.partition,
                     "--set", "time.dt_floor=0.05"])
    assert failing.wait() == 1, failing.text
    assert re.search(r"grid levels=0: finished with status 1 \(Slurm job \d+\)", failing.text)
    assert "resubmitted" not in failing.text
    book = json.loads((tmp_path / "b" / "slurm" / "jobs.json").read_text())
    assert len(book["grid levels=0"]["jobs"]) == 1
    st = json.loads((tmp_path / "b" / "grid-L0" / "status.json").read_text())
    assert st["state"] == "failed" and "below the floor" in st["message"]
