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
- ``restricted-interior``: the parent's density that a child's ghosts are interpolated
  from has, under the child, the child's current averages (as in the global step,
  where the parent under a child is always restricted), instead of the parent's own
  evolution over its step.
- ``mid-velocities``: a child's face-velocity ghosts during its sweeps are its parent's
  at the middle of the child's step instead of at its end.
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

import numpy as np  # noqa: E402

import grid.boundary_kernels as bk  # noqa: E402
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


def restricted_interior(self, k: int, name: str, t: float, kick: float = 0.0):
    """The parent's density around child k at time t as in the default, but with the
    parent cells under the child replaced by the child's current averages (as the
    global step always has them); other fields as in the default."""
    src, shift = _default_source(self, k, name, t, kick)
    if name != "rho":
        return src, shift
    child = self.sim.levels[k]
    src = np.array(src)
    bk.restrict_density(child.rho, src, child.ratio,
                        np.asarray(child.start - shift, dtype=np.int64), child.ng)
    return src, shift


_default_source = subcycle.Subcycler._parent_source
_default_fill = subcycle.Subcycler.fill


def mid_velocities(self, k: int, t: float, names=subcycle.FIELDS, kick: float = 0.0) -> None:
    """A child's face-velocity ghosts for its sweeps at the middle of its step instead of
    at its end; every other fill as in the default (ZEUS step)."""
    if k > 0 and tuple(names) == tuple(subcycle.VELOCITIES):
        t = 0.5 * (self.t[k] + t)
    _default_fill(self, k, t, names, kick)


VARIANTS = {
    "equal-steps": ("nested_dt", equal_step),
    "start-faces": ("_extrapolated_faces", start_faces),
    "end-ghosts": ("_weight", end_weight),
    "restricted-interior": ("_parent_source", restricted_interior),
    "mid-velocities": ("fill", mid_velocities),
}


if __name__ == "__main__":
    if len(sys.argv) < 2 or sys.argv[1] not in VARIANTS:
        sys.exit(f"usage: python tools/subcycle_variants.py {{{'|'.join(VARIANTS)}}} "
                 "SPHGRID_ARGS...")
    name, method = VARIANTS[sys.argv[1]]
    setattr(subcycle.Subcycler, name, method)
    from compare.cli import main

    sys.exit(main(sys.argv[2:]))
