"""Linear stability of one base step of a nested grid: the amplification matrix about a
uniform isothermal gas at rest (docs/grid.md, "Sound waves in quiet gas across subcycled
levels").

    python tools/subcycle_stability.py [--case planar|square] [--cells N] [--courant C]
        [--ghost-velocity end] [--interface-pressure restricted]
        [--subcycled-interface fine_layer]

``planar`` (default): a periodic base of N x 4 x 4 cells (c_s = 1, no gravity, no
viscosity) and a child at ratio 2 over x in [1/4, 3/4] and the whole cross-section; the
state is the density and the x-velocity along the tube on both levels (the same on
every row).  ``square``: a base of N x N x 4 cells and a child over x, y in [1/4, 3/4]
and the whole z extent, so the child has level boundaries along x and y; the state is
the density and the x- and y-velocities of every column.  The child's boundary faces
are ghosts, not state.  Each state value is perturbed by 1e-7 in turn and the grid
stepped once (one base step), which gives the columns of the matrix.  Prints
max |lambda| for the global and subcycled steps, ZEUS and second order; a neutral step
has max |lambda| = 1 (the single-level kick-drift update), a value above 1 is the
growth per base step of the most unstable mode.

``--ghost-velocity end``: the ZEUS child's transport ghosts take the parent's velocity
at the end of its step during all substeps (the velocity the parent's own transport
used), instead of the time interpolation between the start and the end.  A check of the
scheme, not a mode for production runs.

``--interface-pressure restricted``: the global step's parent faces at the child's
boundary read the restricted (two-layer) density, as before ``grid.interface_pressure``
existed (grid.interface); the default is the fine-layer pressure.  The subcycled step
reads the restricted density; ``--subcycled-interface fine_layer`` gives it the
fine-layer force too (a check, not a mode of the solver).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import grid.subcycle as subcycle  # noqa: E402
from cases.eos import isothermal  # noqa: E402
from cases.geometry import LevelGeometry  # noqa: E402
from cases.ic_grid import LevelFields  # noqa: E402
from grid.levels import levels_from_fields  # noqa: E402
from grid.simulation import GridSimulation  # noqa: E402

EPS = 1e-7


def geometries(cells: int, case: str = "planar") -> list[LevelGeometry]:
    """The base (over [0, 1] along x, and y for ``square``) and the child at ratio 2."""
    if case == "planar":
        return [LevelGeometry(0, 1.0 / cells, (0.0, 0.0, 0.0), (cells, 4, 4), 1),
                LevelGeometry(1, 0.5 / cells, (0.25, 0.0, 0.0), (cells, 8, 8), 2)]
    return [LevelGeometry(0, 1.0 / cells, (0.0, 0.0, 0.0), (cells, cells, 4), 1),
            LevelGeometry(1, 0.5 / cells, (0.25, 0.25, 0.0), (cells, cells, 8), 2)]


def state_layout(cells: int, case: str = "planar") -> list[tuple[int, str, int, int]]:
    """(level, field, x index, y index) of every state value: densities and faces of the
    base (periodic: faces 0 .. N-1) and densities and interior faces (1 .. N-1 along
    their own axis) of the child; y index 0 in the planar case."""
    fields = ("rho", "vx") if case == "planar" else ("rho", "vx", "vy")
    rows = range(1) if case == "planar" else range(cells)
    out = []
    for k in (0, 1):
        for f in fields:
            for i in range(cells):
                for j in rows:
                    if k == 1 and ((f == "vx" and i == 0) or (f == "vy" and j == 0)):
                        continue
                    out.append((k, f, i, j))
    return out


def one_step(x: np.ndarray, cells: int, time_refinement: str, scheme: str,
             courant: float, case: str = "planar",
             interface_pressure: str = "fine_layer") -> np.ndarray:
    """The state after one base step from rho = 1 + x (densities), v = x (faces)."""
    geos = geometries(cells, case)
    layout = state_layout(cells, case)
    values = {}
    for k, g in enumerate(geos):
        nx, ny = g.shape[0], g.shape[1]
        values[(k, "rho")] = np.zeros((nx, ny))
        values[(k, "vx")] = np.zeros((nx + 1, ny))
        values[(k, "vy")] = np.zeros((nx, ny + 1))
    for (k, f, i, j), v in zip(layout, x):
        if case == "planar":  # the same on every row
            values[(k, f)][i, :] = v
        else:
            values[(k, f)][i, j] = v
    columns = [[np.repeat(values[(k, f)][:, :, None], geo.shape[2], axis=2)
                for f in ("rho", "vx", "vy")] for k, geo in enumerate(geos)]
    levels = levels_from_fields([LevelFields(geo, 1.0 + rho, vx, vy, np.zeros(geo.shape))
                                 for geo, (rho, vx, vy) in zip(geos, columns)])
    sim = GridSimulation(levels, isothermal(1.0), courant=courant, viscosity=0.0,
                         boundaries=[("periodic", "periodic")] * 3, g_const=0.0,
                         time_refinement=time_refinement, time_scheme=scheme,
                         interface_pressure=interface_pressure)
    _LIVE["sim"] = sim
    sim.step(np.inf)
    out = []
    for k, f, i, j in layout:
        lev = levels[k]
        g = lev.ng
        out.append(getattr(lev, f)[g + i, g + j, g] - (f == "rho"))
    return np.array(out)


def amplification(cells: int, time_refinement: str, scheme: str, courant: float,
                  case: str = "planar", interface_pressure: str = "fine_layer") -> np.ndarray:
    """The matrix of one base step, shape (n, n) with n = len(state_layout(cells, case))."""
    n = len(state_layout(cells, case))
    rest = one_step(np.zeros(n), cells, time_refinement, scheme, courant, case,
                    interface_pressure)
    cols = []
    for j in range(n):
        e = np.zeros(n)
        e[j] = EPS
        cols.append((one_step(e, cells, time_refinement, scheme, courant, case,
                              interface_pressure) - rest) / EPS)
    return np.array(cols).T


def largest_eigenvalue(matrix: np.ndarray) -> float:
    return float(np.abs(np.linalg.eigvals(matrix)).max())


def end_velocity_ghosts() -> None:
    """The ZEUS children's transport ghosts from the parent's end-of-step velocity."""
    fill = subcycle.Subcycler.fill

    def patched(self, k, t, names=subcycle.FIELDS, kick=0.0):
        if k > 0 and tuple(names) == tuple(subcycle.VELOCITIES) and self.sim.opening_kick == 1.0:
            t = self.t[k - 1]
        return fill(self, k, t, names, kick)

    subcycle.Subcycler.fill = patched


def subcycled_fine_layer() -> None:
    """The subcycled step with the fine-layer force on the parent's faces at the child's
    boundary after each of the parent's source steps (grid.interface), which the subcycled
    step does not use."""
    from grid.interface import level_interface_kick

    source = subcycle.source_step

    def patched(lev, dt, eos, heat, viscosity):
        source(lev, dt, eos, heat, viscosity)
        sim = _LIVE["sim"]
        k = next(i for i, other in enumerate(sim.levels) if other is lev)
        if k + 1 < len(sim.levels):
            level_interface_kick(sim.levels, k, dt, eos, sim.heat)

    subcycle.source_step = patched


#: the simulation being stepped (for subcycled_fine_layer)
_LIVE: dict = {}


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=("planar", "square"), default="planar")
    ap.add_argument("--cells", type=int, default=None,
                    help="base cells per side (default 32 planar, 8 square)")
    ap.add_argument("--courant", type=float, default=0.5)
    ap.add_argument("--ghost-velocity", choices=("interpolated", "end"), default="interpolated")
    ap.add_argument("--interface-pressure", choices=("fine_layer", "restricted"),
                    default="fine_layer")
    ap.add_argument("--subcycled-interface", choices=("restricted", "fine_layer"),
                    default="restricted")
    args = ap.parse_args(argv)
    if args.ghost_velocity == "end":
        end_velocity_ghosts()
    if args.subcycled_interface == "fine_layer":
        subcycled_fine_layer()
    cells = args.cells or (32 if args.case == "planar" else 8)
    for refinement in ("global", "subcycle"):
        for scheme in ("zeus", "second_order"):
            m = amplification(cells, refinement, scheme, args.courant, args.case,
                              args.interface_pressure)
            print(f"{args.case} {refinement:8s} {scheme:12s} Courant {args.courant}: "
                  f"max |lambda| = {largest_eigenvalue(m):.6f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
