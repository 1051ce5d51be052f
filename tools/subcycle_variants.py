"""`sphgrid` with one part of the subcycled step replaced, to see what the collapse is
sensitive to.

    python tools/subcycle_variants.py VARIANT run bb93 --solver grid \
        --set grid.time_refinement=subcycle ... --out RUN

VARIANT is one of:

- ``equal-steps``: every level takes, at each base step, the smallest of all levels'
  own limits, so each child takes one step per parent step (``substeps=1/1/1``).  What
  the scheme still does differently from the global step (the order of the levels
  within a step, the reflux after the child's step, the per-level sweep order) is then
  separated from time refinement itself.
- ``start-faces``: a child's Dirichlet face potentials stay those of its parent's
  potential at the start of the parent's step during all its substeps (instead of
  being interpolated towards their extrapolation to the end of the parent's step).
- ``end-ghosts``: a child's ghosts and face potentials come from its parent's state at
  the end of the parent's step (weight 1) during all its substeps, instead of being
  interpolated in time.

The other arguments go to the `sphgrid` command line.  Checks of the scheme
(docs/grid.md, "The collapse with subcycling against the global step"), not modes for
production runs.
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


def start_faces(self, c: int, t0: float, t_end: float) -> tuple:
    """Child c's faces at t_end: those at the start of the parent's step."""
    return self.faces_old[c]


def end_weight(self, k: int, t: float) -> float:
    """Weight of level k's new state at any time within its step: 1."""
    return 1.0


VARIANTS = {
    "equal-steps": ("nested_dt", equal_step),
    "start-faces": ("_extrapolated_faces", start_faces),
    "end-ghosts": ("_weight", end_weight),
}


if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in VARIANTS:
        sys.exit(f"usage: python tools/subcycle_variants.py {{{'|'.join(VARIANTS)}}} "
                 "SPHGRID_ARGS...")
    name, method = VARIANTS[sys.argv[1]]
    setattr(subcycle.Subcycler, name, method)
    from compare.cli import main

    sys.exit(main(sys.argv[2:]))
