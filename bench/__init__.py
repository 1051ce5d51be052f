"""Benchmarks: each measures one part of a method against a peer or reference solver in
the same run and returns its numbers as a dict (``sphgrid bench``).

:data:`BENCHMARKS` maps a benchmark's name to ``(module, function, size option, help)``;
the command line offers every entry.
"""

from __future__ import annotations

import importlib

#: name -> (module, function, the size option it takes: 'n' | 'cells' | None, help)
BENCHMARKS: dict[str, tuple[str, str, str | None, str]] = {
    "gravity": ("bench.gravity", "bench_gravity", "n",
                "tree gravity against brute force and pytreegrav (--n particles)"),
    "sph": ("bench.sph_step", "bench_step", "n", "a full SPH step (--n particles)"),
    "grid": ("bench.grid_step", "bench_grid", "cells",
             "grid hydro and a full grid step (--cells per side)"),
    "poisson": ("bench.poisson", "bench_poisson", "cells",
                "the nested Poisson solve against reference solvers (--cells per side)"),
}


def run_benchmark(name: str, size: int | None) -> dict:
    """Run the benchmark ``name`` with its size option (None: its default)."""
    module, func, _, _ = BENCHMARKS[name]
    return getattr(importlib.import_module(module), func)(size)
