"""What runs inside one Slurm job: one run of a study, in a child process.

The job's own process (submitit's) keeps the signals: Slurm's time-limit warning
(``--signal=USR2@...``) makes submitit call :meth:`StudyRun.checkpoint`, which stops
the run at a step boundary with a checkpoint before submitit requeues the job; a
SIGTERM (``scancel``, pre-emption, the node going down cleanly) is passed on to the
run, which writes a checkpoint and exits 143.  The run itself is the study's worker
(:func:`runner.jobs.local_worker`, resuming from the newest checkpoint), in a
process of its own so that a signal never lands in the middle of a step.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import sys
import time

from submitit.helpers import Checkpointable, DelayedSubmission

#: Seconds a stopping run gets to write its checkpoint after the time-limit warning
#: when the job's own signal delay is not known.
STOP_WAIT_S = 60.0


def job_threads(environ=None) -> int:
    """Threads for one run: the CPUs Slurm gave the job (``SLURM_CPUS_PER_TASK``),
    never more than the CPUs this process may run on (its affinity mask)."""
    environ = os.environ if environ is None else environ
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        usable = os.cpu_count() or 1
    try:
        given = int(environ.get("SLURM_CPUS_PER_TASK", ""))
    except ValueError:
        given = 0
    return max(1, min(given, usable) if given > 0 else usable)


def _run_in_child(case, job, until, threads) -> None:
    """The child process: the run, its exit status that of the run."""
    signal.signal(signal.SIGUSR2, signal.SIG_IGN)  # the time-limit warning is the parent's
    # numba's pool is sized from this when first imported, and run.toml records it
    os.environ["NUMBA_NUM_THREADS"] = str(threads)
    from .jobs import local_worker

    _, code = local_worker(case, job, until, threads)
    sys.exit(code)


def _exit_status(exitcode: int | None) -> int:
    """A process exit code as a shell would report it (128 + signal when killed)."""
    if exitcode is None:
        return 1
    return 128 - exitcode if exitcode < 0 else exitcode


class StudyRun(Checkpointable):
    """One study job as a submitit callable; returns ``(label, exit status)``.

    A run that was interrupted (status > 128: it got SIGTERM and wrote a checkpoint,
    or was killed) ends the job without a result, so that the study sees a job that
    did not finish and resubmits it, or Slurm's own requeue runs it again; either
    way the run resumes from its newest checkpoint.
    """

    def __init__(self, case: str, job, until: float | None, stop_wait_s: float = STOP_WAIT_S):
        self.case = case
        self.job = job
        self.until = until
        self.stop_wait_s = float(stop_wait_s)
        self._proc = None

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_proc"] = None
        return state

    def __call__(self):
        threads = job_threads()
        ctx = multiprocessing.get_context("spawn")
        self._proc = ctx.Process(target=_run_in_child,
                                 args=(self.case, self.job, self.until, threads))
        signal.signal(signal.SIGTERM, self._pass_on)
        print(f"sphgrid: {self.job.solver} {self.job.label} in {self.job.folder}, "
              f"{threads} thread(s)", flush=True)
        self._proc.start()
        self._proc.join()
        code = _exit_status(self._proc.exitcode)
        if code > 128:
            print(f"sphgrid: the run stopped with status {code} (interrupted); the job ends "
                  "without a result so that the run is resumed", flush=True)
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
        return self.job.label, code

    def _pass_on(self, signum, frame) -> None:
        proc = self._proc
        if proc is not None and proc.pid is not None and proc.exitcode is None:
            try:
                os.kill(proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass

    def checkpoint(self, *args, **kwargs) -> DelayedSubmission:
        """The time limit is near: stop the run with a checkpoint; the requeued job
        runs a fresh copy of this callable, which resumes from it."""
        proc = self._proc
        if proc is not None and proc.exitcode is None:
            self._pass_on(signal.SIGTERM, None)
            deadline = time.monotonic() + self.stop_wait_s
            while proc.exitcode is None and time.monotonic() < deadline:
                proc.join(0.5)
            if proc.exitcode is None:  # the older checkpoint is still there
                proc.kill()
                proc.join()
        return DelayedSubmission(StudyRun(self.case, self.job, self.until, self.stop_wait_s))
