"""Run under ``mpiexec -n 2`` by tests/test_mpi_abort.py: a small two-rank grid run in
which rank 1 alone raises an unexpected exception in its third step.

Usage: ``mpi_raise_on_rank1.py OUT MARKS``.  Each rank writes its process id to
MARKS/rank<r>.pid before the run; rank 1 writes the wall time (time.time) of the raise to
MARKS/raised just before it raises.  Rank 0 meanwhile waits in the step's first
collective call, so only the runner's guard (runner.ranks.abort_on_error) ends it.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

SETTINGS = ["grid.base_cells=16", "grid.levels=2", "grid.sub_nx=16", "grid.sub_ny=16",
            "grid.sub_nz=8", "grid.mirror_z=true"]
RAISE_AT_STEP = 2


def main() -> int:
    out, marks = sys.argv[1], Path(sys.argv[2])
    from runner.ranks import rank_and_size

    rank = rank_and_size()[0]
    (marks / f"rank{rank}.pid").write_text(str(os.getpid()))
    if rank == 1:
        import grid.distributed as dist

        step = dist.step

        def failing_step(sim, t_stop):
            if sim.steps == RAISE_AT_STEP:
                (marks / "raised").write_text(repr(time.time()))
                raise RuntimeError("injected on rank 1 only")
            return step(sim, t_stop)

        dist.step = failing_step
    from compare.cli import main as cli

    args = ["run", "bb93", "--solver", "grid", "--until", "0.03", "--out", out, "--force"]
    for s in SETTINGS:
        args += ["--set", s]
    return cli(args)


if __name__ == "__main__":
    sys.exit(main())
