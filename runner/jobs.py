"""One job of a study: what it is, whether it is done, and the function that runs it in
a worker process (local or inside a scheduler job)."""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import dataclass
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


def local_worker(case: str, job: Job, until: float | None, threads: int) -> tuple[str, int]:
    """A worker process's job: :func:`run_job`, stopping with the process that started it
    (the study, or a scheduler job's own process); returns (label, exit status)."""
    parent = os.getppid()
    _die_with_parent()
    code = run_job(case, job, until, threads)
    if os.getppid() != parent:  # orphaned: nobody will collect the result or send more work
        os._exit(code)
    return job.label, code
