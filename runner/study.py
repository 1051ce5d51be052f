"""Studies: many runs of one case (a convergence study, a reproduction), each in a
run folder of its own, run by an executor.

A :class:`Job` is one run; complete jobs are skipped and interrupted ones resume from
their newest checkpoint, so a study that was stopped continues where it stopped.
"""

from __future__ import annotations

import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

from cases import registry
from cases.spec import load_case

from .session import run_case

#: prctl(2) option: the signal a process gets when its parent dies.
PR_SET_PDEATHSIG = 1


@dataclass(frozen=True)
class Job:
    """One run of a study: solver, override list and folder; ``case`` when the job's
    case is not the study's."""

    solver: str
    label: str
    overrides: tuple[str, ...]
    folder: Path
    case: str | None = None


def plan_jobs(spec_overrides: list[str], resolutions: dict[str, list[int]],
              out: Path) -> list[Job]:
    """The jobs of a convergence study: for each method (registry order) the values of
    its resolution axis, e.g. ``{"sph": [10000, 20000], "grid": [1, 2]}``."""
    jobs = []
    for entry in registry.solvers():
        ax = entry.axis
        for v in resolutions.get(entry.name, ()):
            jobs.append(Job(entry.name, f"{ax.symbol}={v}", (*spec_overrides, f"{ax.key}={v}"),
                            out / f"{entry.name}-{ax.folder}{v}"))
    return jobs


def job_done(job: Job, until: float | None) -> bool:
    """True when the job's folder holds a complete run that reached ``until`` [t_ff]
    (``None``: the end time of its spec) or ended at a stopping condition."""
    status = job.folder / "status.json"
    if not status.exists():
        return False
    st = json.loads(status.read_text())
    if st.get("state") != "complete":
        return False
    if str(st.get("message", "")).startswith("stopped"):
        return True
    if until is None:
        until = load_case(job.case, list(job.overrides)).time.t_end if job.case else math.inf
    return st.get("t_tff", 0.0) >= until - 1e-9


def _die_with_parent() -> None:
    """Ask Linux to send this worker SIGTERM when the study process dies, so that an
    orphaned run checkpoints and stops instead of running on unseen (no-op elsewhere)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        pass


def run_job(case: str, job: Job, until: float | None, threads: int) -> int:
    """Run (or resume) one job quietly in this process, its output going to the run
    folder's stdout.log; the exit status of the run."""
    import numba

    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    spec = load_case(job.case or case, list(job.overrides))
    job.folder.mkdir(parents=True, exist_ok=True)
    with open(job.folder / "stdout.log", "a") as fh:
        return run_case(registry.get(job.solver), spec, job.folder, until=until, resume=True,
                        stream=fh)


def _local_worker(case: str, job: Job, until: float | None, threads: int) -> tuple[str, int]:
    """Process-pool worker: :func:`run_job`, stopping with the study process."""
    parent = os.getppid()
    _die_with_parent()
    code = run_job(case, job, until, threads)
    if os.getppid() != parent:  # orphaned: nobody will collect the result or send more work
        os._exit(code)
    return job.label, code


def run_study(case: str, jobs: list[Job], until: float | None, workers: int,
              stream=sys.stdout, tag: str = "converge") -> dict[str, int]:
    """Run every job that is not complete, ``workers`` at a time in local processes;
    exit status per job ('solver label').

    ``until`` [t_ff] applies to every job; ``None`` runs each to its spec's end."""
    todo = [j for j in jobs if not job_done(j, until)]
    for j in jobs:
        if j not in todo:
            print(f"{tag}: {j.solver} {j.label}: complete, skipped", file=stream)
    threads = max(1, (os.cpu_count() or 1) // max(workers, 1))
    results = {}
    if not todo:
        return results
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(_local_worker, case, j, until, threads): j for j in todo}
        for j in todo:
            print(f"{tag}: {j.solver} {j.label}: queued -> {j.folder}", file=stream)
        for fut in as_completed(futures):
            j = futures[fut]
            try:
                label, code = fut.result()
            except Exception as exc:  # a worker that died is reported, the study goes on
                label, code = j.label, 1
                print(f"{tag}: {j.solver} {j.label}: failed ({exc})", file=stream)
            results[f"{j.solver} {label}"] = code
            print(f"{tag}: {j.solver} {label}: finished with status {code}", file=stream,
                  flush=True)
    return results
