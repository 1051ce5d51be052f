"""Executors: where the runs of a study are carried out.

An executor has one method, ``run(case, jobs, until, stream, tag) -> {run: exit
status}``: it runs (or resumes) every job given, each into its own run folder, and
returns each run's exit status keyed ``"<solver> <label>"`` (0: complete).

- :class:`LocalExecutor`: worker processes on this machine (the default; needs
  no server).
- :class:`SlurmExecutor`: one Slurm job per run, submitted through submitit.  A
  job that the scheduler ends before its run is finished (scancel, a failed or
  lost node, pre-emption without requeue) is resubmitted, a bounded number of
  times, and resumes from the run's newest checkpoint; time limits are handled
  inside the job (checkpoint, requeue).  The jobs' ids are kept in
  ``<study>/slurm/jobs.json``, so a study that was left (Ctrl-C) is picked up by
  running the same command again: jobs still queued or running are watched,
  not submitted twice.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Protocol

from .jobs import job_done, local_worker
from .slurm_config import (
    ExecutorConfigError,
    SlurmConfig,
    config_from_mapping,
    load_config,
    parse_memory,
    parse_time_limit,
)

#: Slurm job states after which a job never runs again (``squeue``/``sacct``).
TERMINAL_STATES = frozenset({
    "BOOT_FAIL", "CANCELLED", "COMPLETED", "DEADLINE", "FAILED", "NODE_FAIL",
    "OUT_OF_MEMORY", "PREEMPTED", "REVOKED", "SPECIAL_EXIT", "TIMEOUT"})
#: What a job is when neither squeue nor sacct knows it any more.
GONE = "GONE"


class Executor(Protocol):
    """Runs a study's jobs; see the module docstring."""

    def run(self, case: str, jobs: list, until: float | None, stream=sys.stdout,
            tag: str = "converge") -> dict[str, int]:
        ...


class LocalExecutor:
    """``workers`` runs at a time, each in its own (spawned) process on this machine,
    each with ``cpu_count // workers`` numba threads."""

    def __init__(self, workers: int = 1):
        self.workers = max(1, int(workers))

    def run(self, case: str, jobs: list, until: float | None, stream=sys.stdout,
            tag: str = "converge") -> dict[str, int]:
        workers = self.workers
        threads = max(1, (os.cpu_count() or 1) // max(workers, 1))
        results = {}
        if not jobs:
            return results
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(local_worker, case, j, until, threads): j for j in jobs}
            for j in jobs:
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


def queue_states(job_ids: list[str]) -> dict[str, str] | None:
    """Slurm's state of each job id (``squeue``, then ``sacct`` for jobs that squeue
    no longer lists); ``GONE`` for a job that neither knows.  None when squeue
    itself could not be asked (the controller not answering): try again later."""
    if not job_ids:
        return {}
    proc = subprocess.run(["squeue", "-h", "--states=all", "-o", "%i|%T", "-j",
                           ",".join(job_ids)], capture_output=True, text=True)
    states: dict[str, str] = {}
    if proc.returncode == 0:
        for line in proc.stdout.splitlines():
            jid, _, st = line.strip().partition("|")
            if jid:
                states[jid] = st.strip().upper()
    elif "invalid job id" not in proc.stderr.lower():
        return None
    missing = [j for j in job_ids if j not in states]
    if missing:
        acct = subprocess.run(["sacct", "-n", "-P", "-X", "-o", "JobID,State", "-j",
                               ",".join(missing)], capture_output=True, text=True)
        if acct.returncode == 0:  # (fails where accounting is off)
            for line in acct.stdout.splitlines():
                jid, _, st = line.strip().partition("|")
                if jid in missing and st:
                    states[jid] = st.split()[0].upper()  # "CANCELLED by 0"
    return {j: states.get(j, GONE) for j in job_ids}


def _same_run(sj, case: str, job, until: float | None) -> bool:
    """Whether the queued submitit job ``sj`` runs ``job`` of ``case`` to ``until``."""
    try:
        run = sj.submission().function
    except Exception:  # no readable submission: not ours to pick up
        return False
    mine = getattr(run, "job", None)
    return (mine is not None and run.case == case and run.until == until
            and (mine.solver, tuple(mine.overrides), mine.case)
            == (job.solver, tuple(job.overrides), job.case)
            and Path(mine.folder).resolve() == Path(job.folder).resolve())


def _run_state(job) -> str | None:
    """The state in the run folder's status.json (running, complete, failed,
    interrupted), None without one."""
    try:
        return json.loads((Path(job.folder) / "status.json").read_text()).get("state")
    except (OSError, ValueError):
        return None


class _Book:
    """``<study>/slurm/jobs.json``: the Slurm job of every run, across sessions."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.data = json.loads(path.read_text())
        except (OSError, ValueError):
            self.data = {}

    def get(self, key: str) -> dict | None:
        return self.data.get(key)

    def record(self, key: str, job_id: str, folder: Path) -> int:
        rec = self.data.setdefault(key, {"jobs": [], "folder": str(folder)})
        rec["jobs"].append(job_id)
        rec["job_id"] = job_id
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.data, indent=1))
        tmp.replace(self.path)
        return len(rec["jobs"])


class SlurmExecutor:
    """One Slurm job per run, as :class:`~runner.slurm_config.SlurmConfig` asks.

    Parameters
    ----------
    config : SlurmConfig
        What each job asks for and how the queue is watched.
    folder : Path, optional
        Where submitit keeps the jobs' scripts, pickles and logs and where
        ``jobs.json`` lives; default ``<study>/slurm`` (the folder that holds the
        run folders), which must be on a file system the compute nodes share.
    """

    def __init__(self, config: SlurmConfig, folder: Path | None = None):
        self.config = config
        self.folder = folder

    def _submitit(self):
        try:
            import submitit
        except ImportError:
            raise ExecutorConfigError("the slurm executor needs submitit: pip install "
                                      "'sphgrid[slurm]'") from None
        for tool in ("sbatch", "squeue", "srun"):
            if shutil.which(tool) is None:
                raise ExecutorConfigError(f"the slurm executor needs Slurm's {tool} on PATH "
                                          "(run the study on a login node of the cluster)")
        return submitit

    def run(self, case: str, jobs: list, until: float | None, stream=sys.stdout,
            tag: str = "converge") -> dict[str, int]:
        if not jobs:
            return {}
        submitit = self._submitit()
        from .slurm_job import StudyRun

        cfg = self.config
        study = Path(os.path.commonpath([str(Path(j.folder).resolve().parent) for j in jobs]))
        folder = (self.folder or study / "slurm").resolve()
        folder.mkdir(parents=True, exist_ok=True)
        book = _Book(folder / "jobs.json")
        ex = submitit.SlurmExecutor(folder=folder / "%j", max_num_timeout=cfg.max_timeouts)
        params = cfg.sbatch_parameters()
        stop_wait = max(10.0, cfg.signal_delay_s - 30.0)

        def key_of(j) -> str:
            return f"{j.solver} {j.label}"

        def submit(j):
            ex.update_parameters(job_name=f"sphgrid-{Path(j.folder).name}", **params)
            try:
                sj = ex.submit(StudyRun(case, j, until, stop_wait))
            except Exception as exc:  # sbatch's refusal (bad partition, limits ...)
                raise ExecutorConfigError(f"sbatch refused the job of {key_of(j)}: "
                                          f"{str(exc).strip().splitlines()[-1]}") from None
            n = book.record(key_of(j), sj.job_id, j.folder)
            return sj, n

        live = {}  # key -> (Job, submitit job)
        recorded = [r["job_id"] for j in jobs if (r := book.get(key_of(j)))]
        known = queue_states(recorded) or {}
        for j in jobs:
            rec = book.get(key_of(j))
            st = known.get(rec["job_id"]) if rec else None
            sj = None
            if st is not None and st not in TERMINAL_STATES and st != GONE:
                sj = submitit.SlurmJob(folder=folder / "%j", job_id=rec["job_id"])
                if _same_run(sj, case, j, until):
                    print(f"{tag}: {key_of(j)}: picked up Slurm job {sj.job_id} ({st}) -> "
                          f"{j.folder}", file=stream, flush=True)
                else:  # queued by a study with other settings: replaced
                    subprocess.run(["scancel", sj.job_id], capture_output=True)
                    print(f"{tag}: {key_of(j)}: Slurm job {sj.job_id} was for other settings; "
                          "cancelled", file=stream, flush=True)
                    sj = None
            if sj is None:
                sj, _ = submit(j)
                print(f"{tag}: {key_of(j)}: submitted as Slurm job {sj.job_id} -> {j.folder}",
                      file=stream, flush=True)
            live[key_of(j)] = (j, sj)

        results: dict[str, int] = {}
        resubmitted = {k: 0 for k in live}

        def finish(key, code, why):
            results[key] = code
            del live[key]
            print(f"{tag}: {key}: finished with status {code} ({why})", file=stream, flush=True)

        silent_queue = False
        try:
            while live:
                time.sleep(cfg.poll_interval_s)
                states = queue_states([sj.job_id for _, sj in live.values()])
                if states is None and not silent_queue:
                    silent_queue = True
                    print(f"{tag}: squeue does not answer; still trying", file=stream,
                          flush=True)
                for key, (j, sj) in list(live.items()):
                    if sj.paths.result_pickle.exists():
                        try:
                            _, code = sj.result()
                            why = f"Slurm job {sj.job_id}"
                        except Exception as exc:  # the job raised: its trace is in its log
                            code, why = 1, f"Slurm job {sj.job_id} failed: " + \
                                str(exc).strip().splitlines()[0]
                        finish(key, int(code), why)
                        continue
                    st = None if states is None else states.get(sj.job_id)
                    if st is None or (st not in TERMINAL_STATES and st != GONE):
                        continue
                    if job_done(j, until):
                        finish(key, 0, f"Slurm job {sj.job_id} {st}, the run is complete")
                    elif _run_state(j) == "failed":  # its result is not visible yet
                        finish(key, 1, f"Slurm job {sj.job_id} {st}, the run failed")
                    elif resubmitted[key] < cfg.max_resubmissions:
                        resubmitted[key] += 1
                        subprocess.run(["scancel", sj.job_id], capture_output=True)
                        new, _ = submit(j)
                        live[key] = (j, new)
                        print(f"{tag}: {key}: Slurm job {sj.job_id} ended {st} before the run "
                              f"finished; resubmitted as job {new.job_id} (resubmission "
                              f"{resubmitted[key]} of {cfg.max_resubmissions}), resuming from "
                              "its checkpoint", file=stream, flush=True)
                    else:
                        finish(key, 1, f"Slurm job {sj.job_id} ended {st} and the run is not "
                                       f"finished after {cfg.max_resubmissions} "
                                       "resubmission(s); see its log in "
                                       f"{sj.paths.stderr}")
        except KeyboardInterrupt:
            ids = " ".join(sj.job_id for _, sj in live.values())
            print(f"{tag}: left the study; Slurm jobs {ids} go on; run the same command "
                  f"again to pick them up (scancel {ids} stops them)", file=stream, flush=True)
            raise
        return results


def add_executor_options(p: argparse.ArgumentParser) -> None:
    """The ``--executor`` option and the Slurm settings of a study command."""
    g = p.add_argument_group("executor (see docs/cluster.md)")
    g.add_argument("--executor", choices=("local", "slurm"), default="local",
                   help="local: worker processes on this machine (default); slurm: one "
                        "Slurm job per run, through submitit")
    g.add_argument("--cluster-config", type=Path, default=None, metavar="FILE",
                   help="TOML file with a [slurm] table (partition, time_limit, "
                        "cpus_per_run, mem_per_run, ...)")
    g.add_argument("--partition", default=None, help="Slurm partition of every run's job")
    g.add_argument("--time-limit", default=None, metavar="TIME",
                   help="time limit of one job: minutes or [D-]H:MM:SS; a longer run is "
                        "checkpointed and requeued")
    g.add_argument("--cpus-per-run", default=None, metavar="N",
                   help="cores of one run's job (its numba threads)")
    g.add_argument("--mem-per-run", default=None, metavar="SIZE",
                   help="memory of one run's job, e.g. 4G")
    g.add_argument("--max-resubmissions", default=None, metavar="K",
                   help="how often a run whose job was cancelled or failed is resubmitted "
                        "(default 3)")
    g.add_argument("--poll-interval", default=None, metavar="SECONDS",
                   help="seconds between two looks at the queue (default 10)")


_CLI_KEYS = {"partition": "partition", "time_limit": "time_limit",
             "cpus_per_run": "cpus_per_run", "mem_per_run": "mem_per_run",
             "max_resubmissions": "max_resubmissions", "poll_interval": "poll_interval"}


def _number(text: str, name: str, kind):
    try:
        v = float(text)
    except ValueError:
        raise ExecutorConfigError(f"--{name.replace('_', '-')}: {text!r} is not a number") \
            from None
    if kind is int:
        if not v.is_integer():
            raise ExecutorConfigError(f"--{name.replace('_', '-')}: {text!r} is not an "
                                      "integer")
        return int(v)
    return v


def executor_from_args(args: argparse.Namespace) -> Executor:
    """The executor the command line asks for (``--workers`` for the local one)."""
    given = {k: getattr(args, attr) for k, attr in _CLI_KEYS.items()
             if getattr(args, attr, None) is not None}
    if args.executor == "local":
        extra = [f"--{k.replace('_', '-')}" for k in given]
        if args.cluster_config is not None:
            extra.insert(0, "--cluster-config")
        if extra:
            raise ExecutorConfigError(f"{', '.join(extra)}: only for --executor slurm")
        return LocalExecutor(args.workers)
    cfg = load_config(args.cluster_config) if args.cluster_config is not None else SlurmConfig()
    values = {}
    for k, text in given.items():
        if k == "time_limit":
            values[k] = parse_time_limit(text)
        elif k == "mem_per_run":
            values[k] = parse_memory(text)
        elif k in ("partition",):
            values[k] = text
        else:
            values[k] = _number(text, k, float if k == "poll_interval" else int)
    return SlurmExecutor(config_from_mapping(values, base=cfg))
