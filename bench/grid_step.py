"""Benchmark of the grid hydro: cell updates per second, and a full step with gravity.

``bench_grid(cells)``: the bb93 cloud on one level of ``cells``^3 (128 by default) without
gravity, steps timed after a warm-up step (numba compilation); then, when grid.poisson is
importable, full steps (hydro + Poisson) on the bb93 nested hierarchy with the fraction of
the time spent in the Poisson solve.
"""

from __future__ import annotations

import time

import numba
import numpy as np
from numba import njit, prange

from cases.spec import load_case
from grid.simulation import build_solver

#: Timed steps per measurement.
STEPS = 5


@njit(cache=True, parallel=True)
def _seven_point(a, out):
    """Reference pass: the 7-point mean of every interior cell (one read, one write)."""
    n0, n1, n2 = a.shape
    for i in prange(1, n0 - 1):
        for j in range(1, n1 - 1):
            for k in range(1, n2 - 1):
                out[i, j, k] = (a[i, j, k] + a[i - 1, j, k] + a[i + 1, j, k] + a[i, j - 1, k]
                                + a[i, j + 1, k] + a[i, j, k - 1] + a[i, j, k + 1]) / 7.0


def reference_stencil_rate(n: int, repeats: int = 5) -> float:
    """Cell updates per second of one 7-point stencil pass on an (n+6)^3 array (same
    machine, same moment: the yardstick the hydro rate is compared with)."""
    a = np.random.default_rng(0).random((n + 6,) * 3)
    out = np.zeros_like(a)
    _seven_point(a, out)
    start = time.perf_counter()
    for _ in range(repeats):
        _seven_point(a, out)
    return repeats * n**3 / (time.perf_counter() - start)


def _time_steps(sim, steps: int) -> tuple[float, int]:
    sim.step(float("inf"))  # warm-up: compilation and first-touch
    start = time.perf_counter()
    updates = 0
    for _ in range(steps):
        updates += sim.step(float("inf"))
    return time.perf_counter() - start, updates


def bench_grid(cells: int | None = None, steps: int = STEPS, nested_levels: int = 4) -> dict:
    """Hydro cell updates per second (no gravity) and the full nested step with gravity.

    Returns a JSON-able dict with ``cells``, ``updates_per_second`` (hydro only),
    ``threads``, ``seconds_per_step``, the rate of a plain 7-point stencil pass measured in
    the same run (``reference_stencil_updates_per_second``) and their ratio
    (``stencil_passes_per_step``: what one hydro step costs in stencil passes) and, when
    gravity is available, ``full_step`` (cells, updates_per_second, seconds_per_step) and
    ``poisson_fraction``; else
    ``poisson_fraction`` is None.
    """
    n = 128 if cells is None else int(cells)
    spec = load_case("bb93", [f"grid.base_cells={n}", "grid.levels=0"])
    sim = build_solver(spec, gravity=False)
    seconds, updates = _time_steps(sim, steps)
    ref = reference_stencil_rate(n)
    out = {"cells": n**3, "threads": numba.get_num_threads(), "steps": steps,
           "seconds_per_step": seconds / steps, "updates_per_second": updates / seconds,
           "reference_stencil_updates_per_second": ref,
           "stencil_passes_per_step": ref / (updates / seconds),
           "poisson_fraction": None, "full_step": None}
    try:
        from grid import poisson  # noqa: F401
    except ImportError as exc:
        out["full_step_skipped"] = f"no gravity solver: {exc}"
        return out
    spec = load_case("bb93", [f"grid.levels={nested_levels}"])
    try:
        sim = build_solver(spec)
    except Exception as exc:  # the gravity solver could not be built
        out["full_step_skipped"] = f"gravity solver failed: {type(exc).__name__}: {exc}"
        return out
    timer = _PoissonTimer(sim)
    seconds, updates = _time_steps(sim, steps)
    poisson_s = timer.seconds - timer.warmup
    out["full_step"] = {"cells": sim.levels and sum(lev.cells for lev in sim.levels),
                        "levels": nested_levels, "seconds_per_step": seconds / steps,
                        "updates_per_second": updates / seconds}
    out["poisson_fraction"] = poisson_s / seconds
    return out


class _PoissonTimer:
    """Wraps the solver's gravity callable to accumulate its wall time."""

    def __init__(self, sim):
        self.seconds = 0.0
        self.warmup = 0.0
        self.calls = 0
        inner = sim.gravity

        def timed(rho_levels):
            t0 = time.perf_counter()
            phi = inner(rho_levels)
            dt = time.perf_counter() - t0
            self.calls += 1
            self.seconds += dt
            if self.calls <= 1:  # the solve inside the warm-up step
                self.warmup = self.seconds
            return phi

        sim.gravity = timed


if __name__ == "__main__":
    import json

    print(json.dumps(bench_grid(), indent=1))
