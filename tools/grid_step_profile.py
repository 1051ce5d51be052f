"""Where the time of a grid hydro step goes: the kernels of `sphgrid bench grid`'s steps.

Usage: python tools/grid_step_profile.py [CELLS] [STEPS]

Builds the benchmark's solver (bb93 on one level of CELLS^3, 128 by default, no gravity;
bench.grid_step), takes one warm-up step, then times STEPS steps (5) under cProfile and
prints every function that took at least 1% of them, as milliseconds per step and as a
share, with the steps' cell updates per second.  The numba kernels are single calls, so
their rows are the kernels' own wall times (threads included).
"""

from __future__ import annotations

import cProfile
import pstats
import sys
import time

import numba


def profile(cells: int = 128, steps: int = 5) -> list[tuple[str, float]]:
    """[(function, seconds per step)] of the hydro steps, largest first; prints them."""
    from cases.spec import load_case
    from grid.simulation import build_solver

    spec = load_case("bb93", [f"grid.base_cells={cells}", "grid.levels=0"])
    sim = build_solver(spec, gravity=False)
    sim.step(float("inf"))  # compilation and first touch
    prof = cProfile.Profile()
    updates = 0
    start = time.perf_counter()
    prof.enable()
    for _ in range(steps):
        updates += sim.step(float("inf"))
    prof.disable()
    wall = time.perf_counter() - start
    rows = []
    for (file, _, name), (_, _, tottime, _, _) in pstats.Stats(prof).stats.items():
        where = "/".join(file.split("/")[-2:]) + ":" if "/" in file else ""
        rows.append((where + name, tottime / steps))
    rows.sort(key=lambda r: -r[1])
    per_step = wall / steps
    print(f"{cells}^3, {numba.get_num_threads()} threads: {per_step * 1e3:.1f} ms per step, "
          f"{updates / wall:.3g} cell updates/s")
    for name, sec in rows:
        if sec >= 0.01 * per_step:
            print(f"  {sec * 1e3:8.1f} ms  {100 * sec / per_step:5.1f}%  {name}")
    return rows


if __name__ == "__main__":
    args = [int(a) for a in sys.argv[1:3]]
    profile(*args)
