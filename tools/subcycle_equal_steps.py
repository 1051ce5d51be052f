"""`sphgrid` with the subcycled step held to one step size for every level.

    python tools/subcycle_equal_steps.py run bb93 --solver grid \
        --set grid.time_refinement=subcycle ... --out RUN

Every argument goes to the `sphgrid` command line.  The subcycled step
(`grid.time_refinement = "subcycle"`, `grid/subcycle.py`) then takes, at each base step,
the smallest of all levels' own limits for every level, so each child takes one step
per parent step (`substeps=1/1/1`).  What the scheme still does differently from the
global step (the order of the levels within a step, the time-interpolated ghosts and
face potentials, the reflux after the child's step, the per-level sweep order) is then
separated from time refinement itself: docs/grid.md, "The collapse with subcycling
against the global step".  A check, not a mode for production runs.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import grid.subcycle as subcycle  # noqa: E402


def equal_step(self) -> float:
    """The base step [s]: the smallest own limit over the levels (ghosts current)."""
    return min(self.level_dt(k) for k in range(len(self.sim.levels)))


if __name__ == "__main__":
    subcycle.Subcycler.nested_dt = equal_step
    from compare.cli import main

    sys.exit(main(sys.argv[1:]))
