"""An unexpected exception on one of several ranks aborts every rank (runner.ranks).

``mpiexec -n 2`` runs tests/mpi_raise_on_rank1.py: a small grid run in which rank 1
alone raises a RuntimeError in its third step while rank 0 goes on into the step's
collective calls.  Without the guard rank 0 waits there for ever; with it, rank 1
prints its traceback and calls MPI_Abort, and the launcher ends both processes.

Bounds (give-up times, not physics; a hang has no bound of its own):

- GIVE_UP_S = 600 s for the whole launch: the time tests/test_grid_mpi.py allows one
  complete two-rank run of this hierarchy (set-up, numba compilation, 0.03 t_ff).
- ABORT_S = 60 s from the raise (the time rank 1 writes just before it) to the
  launcher's exit: MPI_Abort has the launcher kill every process at once (measured here
  0.06 s); 60 s leaves room for a loaded shared machine without waiting as long as
  a hung run would.
- EXIT_GRACE_S = 10 s for the killed processes to terminate after the launcher's exit:
  the launcher may return while a rank it has sent SIGKILL is still being torn down
  (seen here: one rank still running, then a zombie, within 0.5 s); a rank that
  still runs after 10 s has escaped the abort.

The test fails if the launch is still running at GIVE_UP_S (then it kills the launcher's
process group), if the launcher exits with status 0, if the exit comes later than
ABORT_S after the raise, or if either rank's process is still alive EXIT_GRACE_S after
it (a zombie has terminated).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from test_grid_mpi import _env, _mpiexec

GIVE_UP_S = 600.0
ABORT_S = 60.0
EXIT_GRACE_S = 10.0
SCRIPT = Path(__file__).with_name("mpi_raise_on_rank1.py")


def _alive(pid: int) -> bool:
    """The process exists and has not terminated (a zombie, terminated but not yet
    reaped by its new parent, is not alive)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    except OSError:  # pragma: no cover - no /proc: ask the kernel
        try:
            os.kill(pid, 0)
        except (ProcessLookupError, PermissionError):
            return False
        return True
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


def _still_alive(pids: list[int], grace: float) -> list[int]:
    """The processes of ``pids`` still alive after waiting up to ``grace`` seconds."""
    end = time.monotonic() + grace
    while True:
        alive = [p for p in pids if _alive(p)]
        if not alive or time.monotonic() > end:
            return alive
        time.sleep(0.1)


def test_exception_on_rank_one_aborts_both_ranks(tmp_path):
    marks = tmp_path / "marks"
    marks.mkdir()
    cmd = [_mpiexec(), "-n", "2", sys.executable, str(SCRIPT), str(tmp_path / "run"),
           str(marks)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env(), start_new_session=True)
    try:
        out, err = proc.communicate(timeout=GIVE_UP_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        raise AssertionError(f"mpiexec still running after {GIVE_UP_S} s (a rank hangs): "
                             f"{err[-2000:]}") from None
    ended = time.time()
    assert (marks / "raised").exists(), out[-2000:] + err[-3000:]
    assert proc.returncode != 0, out[-2000:] + err[-3000:]
    # the one-line message (with the exception's text) comes before the traceback, which
    # mpiexec may cut when the abort kills the rank
    assert "rank 1: unhandled RuntimeError: injected on rank 1 only; aborting every rank" \
        in err, err[-3000:]
    delay = ended - float((marks / "raised").read_text())
    assert delay <= ABORT_S, delay
    pids = [int((marks / f"rank{r}.pid").read_text()) for r in (0, 1)]
    assert _still_alive(pids, EXIT_GRACE_S) == []
