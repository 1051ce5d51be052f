"""One run on several MPI ranks (``mpiexec -n N sphgrid run ...``): every rank steps the
solver, rank 0 alone writes the run folder, its series, snapshots, checkpoints and
progress lines; the other ranks write through a :class:`NullWriter`.

The rank and the number of ranks come from the launcher's environment (MPICH and Intel
MPI: PMI_RANK / PMI_SIZE; Open MPI: OMPI_COMM_WORLD_*; Slurm's srun: SLURM_PROCID /
SLURM_NTASKS), so a run without mpiexec never starts MPI here.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

_ENV = (("PMI_RANK", "PMI_SIZE"), ("OMPI_COMM_WORLD_RANK", "OMPI_COMM_WORLD_SIZE"),
        ("SLURM_PROCID", "SLURM_NTASKS"))


def rank_and_size() -> tuple[int, int]:
    """(rank, number of ranks) of this process; (0, 1) outside an MPI launch."""
    for r, s in _ENV:
        if r in os.environ and s in os.environ:
            return int(os.environ[r]), int(os.environ[s])
    return 0, 1


def barrier() -> None:
    """Wait for every rank (nothing to do on one)."""
    if rank_and_size()[1] > 1:
        from mpi4py import MPI

        MPI.COMM_WORLD.Barrier()


class abort_on_error:
    """Context manager: an unexpected exception that escapes on one of several ranks aborts
    them all (MPI_Abort) after printing its traceback, instead of leaving the other ranks
    waiting in a collective call for ever.  ``expected`` exceptions (which every rank
    raises together and the caller handles) pass; nothing happens on one rank."""

    def __init__(self, expected: tuple[type[BaseException], ...] = ()):
        self.expected = expected

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if (exc_type is None or rank_and_size()[1] == 1
                or issubclass(exc_type, (SystemExit, *self.expected))):
            return False
        import sys
        import traceback

        rank = rank_and_size()[0]
        # the message goes first, in one line: mpiexec may drop what is still in a rank's
        # pipe when the abort kills it, and the traceback is long
        print(f"sphgrid: rank {rank}: unhandled {exc_type.__name__}: {exc}; aborting every rank",
              file=sys.stderr, flush=True)
        traceback.print_exception(exc_type, exc, tb, file=sys.stderr)
        sys.stderr.flush()
        from mpi4py import MPI

        MPI.COMM_WORLD.Abort(1)
        return False


class NullWriter:
    """Stands in for :class:`cases.runfolder.RunWriter` on ranks other than 0: keeps the
    rows (the run loop reads the last one) and writes nothing."""

    writes = False

    def __init__(self, path: str | Path, attrs: dict[str, Any] | None = None):
        self.path = Path(path)
        self.attrs = dict(attrs or {})
        self.rows: list[dict[str, float]] = []
        self.previous_status: dict[str, Any] = {}

    def snapshot_path(self, index: int) -> Path:
        return self.path / "snapshots" / f"snapshot_{index:04d}.hdf5"

    def log(self, message: str) -> None:
        pass

    def append(self, row: dict[str, float], flush: bool | None = None, sinks=None) -> None:
        self.rows.append(row)

    def flush(self, status: bool = True) -> None:
        pass

    def set_status(self, *args, **kwargs) -> None:
        pass

    def close(self, state: str = "complete", message: str = "", extra=None) -> None:
        pass
