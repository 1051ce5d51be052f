"""Studies: many runs of one case (a convergence study, a reproduction), each in a
run folder of its own, run by an executor (:mod:`runner.executors`).

A :class:`~runner.jobs.Job` is one run; complete jobs are skipped and interrupted ones
resume from their newest checkpoint, so a study that was stopped continues where it
stopped.
"""

from __future__ import annotations

import sys
from pathlib import Path

from cases import registry

from .executors import Executor, LocalExecutor
from .jobs import Job, job_done

__all__ = ["Job", "job_done", "plan_jobs", "run_study"]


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


def run_study(case: str, jobs: list[Job], until: float | None, workers: int,
              stream=sys.stdout, tag: str = "converge",
              executor: Executor | None = None) -> dict[str, int]:
    """Run every job that is not complete; exit status per job ('solver label').

    ``until`` [t_ff] applies to every job; ``None`` runs each to its spec's end.
    ``executor`` says where the runs go (default: ``workers`` local processes)."""
    todo = [j for j in jobs if not job_done(j, until)]
    for j in jobs:
        if j not in todo:
            print(f"{tag}: {j.solver} {j.label}: complete, skipped", file=stream)
    if not todo:
        return {}
    executor = executor if executor is not None else LocalExecutor(workers)
    return executor.run(case, todo, until, stream, tag)
