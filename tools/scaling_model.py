"""A model of the grid solver's wall time per step on P MPI ranks (docs/scaling.md).

Usage: python tools/scaling_model.py [--t-cell S] [--t-rep S] [--alpha S] [--beta S]

Per step and rank, for a hierarchy of levels with n_l cells each:

- compute: t_cell * sum_l n_l / P (t_cell: measured wall seconds per cell update on one
  rank, the whole step with gravity);
- DMDA halos: 17 field exchanges per level (ghost fills of grid/simulation.py and
  grid/distributed.py), each 26 messages (box stencil) of the ghost shell of a cubic
  block of n_l / P cells, 3 layers deep;
- Poisson: its iterations (4 measured) times 2 halo exchanges per multigrid level
  (one layer) and 2 allreduces per CG iteration (log2 P latency each), plus the
  redundant coarse LU (<= 1000 cells, gathered);
- level coupling: 5 box gathers per child level (PETSc scatters: messages only between
  ranks whose boxes meet, at most COUPLING_PEERS = 27 for the busiest rank, see below)
  carrying the parent block under the rank's child block (n_l / P / r^3 cells, 4
  fields), and 6 reflux-plane allreduces per child level;
- whole-level gathers of the gravity (as implemented): every rank receives every level's
  density and potential (2 * 8 n_l bytes), and computes the right-hand side and the
  multipole faces on whole levels (t_rep * n_l, measured), independent of P.

"distributed gravity" drops the last item (right-hand side and faces on each rank's block,
the multipole moments by one allreduce): what the code must do to scale beyond a few
dozen ranks.  alpha, beta are a network's latency [s] and inverse bandwidth [s/byte]
(assumed, not measured here: the ranks of this machine share memory).
"""

from __future__ import annotations

import argparse
import math

HALO_EXCHANGES = 17
NEIGHBOURS = 26
NG = 3
COUPLING_GATHERS = 5
#: Peers of the busiest rank in one box gather of the modelled hierarchies (each child
#: has its parent's cell count and covers half of it per axis at ratio 2): a child
#: rank's footprint on the parent is a block half as wide as a parent rank's box, so a
#: parent box meets up to 3 footprint blocks per axis (27 child ranks) and a footprint
#: block (+ the stencil) up to 2 parent boxes per axis (8 parent ranks).
COUPLING_PEERS = 27
PLANE_SUMS = 6


def step_time(levels, P, *, t_cell, t_rep, alpha, beta, ratio=2, poisson_its=4,
              distributed_gravity=False):
    """Modelled wall seconds of one global step on P ranks, and its parts."""
    comp = t_cell * sum(levels) / P
    halo = 0.0
    couple = 0.0
    grav = 0.0
    for k, n in enumerate(levels):
        side = (n / P) ** (1.0 / 3.0)
        shell = (side + 2 * NG) ** 3 - side**3
        halo += HALO_EXCHANGES * (NEIGHBOURS * alpha + 8 * shell * beta) if P > 1 else 0.0
        mg_levels = max(1, int(math.log2(max(n / 1000.0, 1.0)) / 3) + 1)
        shell1 = (side + 2) ** 3 - side**3
        if P > 1:
            grav += poisson_its * (2 * mg_levels * (NEIGHBOURS * alpha + 8 * shell1 * beta)
                                   + 2 * math.log2(P) * alpha)
        if k > 0 and P > 1:
            block = n / P / ratio**3
            peers = min(P - 1, COUPLING_PEERS)
            couple += COUPLING_GATHERS * (peers * alpha + 4 * 8 * block * beta)
            plane = (n ** (2.0 / 3.0)) / ratio**2
            couple += PLANE_SUMS * (2 * math.log2(P) * alpha + 2 * 8 * plane * beta)
        if not distributed_gravity:
            grav += t_rep * n + (2 * 8 * n * beta if P > 1 else 0.0)
    total = comp + halo + couple + grav
    return total, {"compute": comp, "halo": halo, "coupling": couple, "gravity": grav}


def hierarchy(base: int, sub: int, levels: int, mirror: bool = True) -> list[int]:
    """Cells per level: base^3 and ``levels`` subgrids of sub^3 (halved with mirror)."""
    f = 0.5 if mirror else 1.0
    return [int(base**3 * f)] + [int(sub**3 * f)] * levels


def steps_to_collapse(base: int, levels: int, first: int = 4, ref_steps: float = 534.0,
                      ref_finest: int = 512) -> float:
    """Global steps to 1.29 t_ff, scaled from the measured 534 of the two-subgrid demo
    (finest 64 * 4 * 2 = 512 cells across the box) in proportion to the finest cells."""
    finest = base * first * 2 ** max(levels - 1, 0)
    return ref_steps * finest / ref_finest


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-cell", type=float, default=2.0e-6,
                    help="wall s per cell update, one rank (measured)")
    ap.add_argument("--t-rep", type=float, default=1.0e-8,
                    help="wall s per cell of the replicated gravity set-up (measured)")
    ap.add_argument("--alpha", type=float, default=2.0e-6, help="latency [s]")
    ap.add_argument("--beta", type=float, default=1.0e-10, help="s per byte (10 GB/s)")
    a = ap.parse_args()
    kw = dict(t_cell=a.t_cell, t_rep=a.t_rep, alpha=a.alpha, beta=a.beta)
    ranks = (1, 64, 128, 256, 512, 1024)
    cases = [("1e8 cells: base 368, 4 subgrids 368^2x184 (mirror)", hierarchy(368, 368, 4), 368, 4),
             ("1e8 cells: base 256, 5 subgrids 320^2x160 (mirror)", hierarchy(256, 320, 5), 256, 5)]
    for title, levels, base, nlev in cases:
        steps = steps_to_collapse(base, nlev)
        print(f"\n{title}: {sum(levels):.3g} cells, ~{steps:.0f} steps to 1.29 t_ff")
        print("ranks | s/step as built | s/step distributed gravity | hours to 1.29 t_ff "
              "(as built / distributed) | efficiency (distributed)")
        t1 = step_time(levels, 1, distributed_gravity=True, **kw)[0]
        for P in ranks:
            t_a, _ = step_time(levels, P, **kw)
            t_b, parts = step_time(levels, P, distributed_gravity=True, **kw)
            print(f"{P:5d} | {t_a:9.3f} | {t_b:9.3f} | {t_a * steps / 3600:8.1f} / "
                  f"{t_b * steps / 3600:8.1f} | {t1 / (P * t_b):.2f}")
    print("\nweak scaling, 2e5 cells per rank per level-set (4 subgrids + base), "
          "distributed gravity:")
    print("ranks | s/step | parts (compute / halo / coupling / gravity)")
    for P in ranks:
        per = 2e5 * P / 5
        levels = [int(per)] * 5
        t, parts = step_time(levels, P, distributed_gravity=True, **kw)
        print(f"{P:5d} | {t:.3f} | " + " / ".join(f"{v:.3f}" for v in parts.values()))


if __name__ == "__main__":
    main()
