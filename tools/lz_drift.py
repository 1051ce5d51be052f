"""L_z drift of a single-level bb93 run, from the cell-centred diagnostic and from the
face momenta at the faces' positions (docs/grid.md, the L_z paragraph of the
subcycling checks).

    python tools/lz_drift.py [--cells N] [--max-step DT] [--until T] [--set KEY=VALUE ...]

N: base cells (default 64); DT: the largest step [t_ff] (default: no limit but the
outputs every 0.01 t_ff); T: the end [t_ff] (default 0.04).  Prints the relative drift
of both at every 0.01 t_ff.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from cases.derived import free_fall_time, rho0  # noqa: E402
from cases.spec import load_case  # noqa: E402
from grid import build_solver  # noqa: E402


def face_lz(lev, mirror: bool) -> float:
    """sum over active faces of x rho_f v_y - y rho_f v_x [g cm^2 / s]: each face's
    momentum (mean density of its two cells) at its own position (v_y on y-faces at the
    cells' x; v_x on x-faces at the cells' y)."""
    g = lev.ng
    nx, ny, nz = lev.n
    geo = lev.geometry
    x = geo.centres(0)[:, None, None]
    y = geo.centres(1)[None, :, None]
    a = (slice(g, g + nx), slice(g, g + ny), slice(g, g + nz))
    below_y = (slice(g, g + nx), slice(g - 1, g + ny - 1), slice(g, g + nz))
    below_x = (slice(g - 1, g + nx - 1), slice(g, g + ny), slice(g, g + nz))
    sy = 0.5 * (lev.rho[a] + lev.rho[below_y]) * lev.vy[a]
    sx = 0.5 * (lev.rho[a] + lev.rho[below_x]) * lev.vx[a]
    return (2.0 if mirror else 1.0) * float((x * sy - y * sx).sum()) * lev.dx**3


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=64)
    ap.add_argument("--max-step", type=float, default=1.0)
    ap.add_argument("--until", type=float, default=0.04)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    spec = load_case("bb93", ["grid.levels=0", "grid.mirror_z=true",
                              f"grid.base_cells={args.cells}", *args.set])
    sim = build_solver(spec)
    t_ff = free_fall_time(rho0(spec))
    lev = sim.levels[0]
    cell0, face0 = sim.diagnostics()["l_z"], face_lz(lev, True)
    n_out = round(args.until / 0.01)
    for m in range(1, n_out + 1):
        t_out = m * 0.01 * t_ff
        while sim.t < t_out * (1 - 1e-12):
            sim.step(min(t_out, sim.t + args.max_step * t_ff))
        print(f"t/t_ff = {m * 0.01:.2f}  steps {sim.steps:4d}  L_z drift: cell "
              f"{sim.diagnostics()['l_z'] / cell0 - 1:+.3e}  face "
              f"{face_lz(lev, True) / face0 - 1:+.3e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
