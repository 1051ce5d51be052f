"""Benchmark of one full SPH step: particle updates per second and the split by part.

A full step is the work of one substep with every particle active: tree build,
neighbour search, h-rho solve (+ EOS), hydro forces and tree gravity.  It is
timed on bb93's initial state and on an r^-2 sphere (the same N and mass) and
reported with the split between the parts.  The target is >= 2e5 updates/s
(``TARGET_UPDATES_PER_SECOND``); the result carries the ratio to it.  Timings
on a shared machine are noisy: the best of ``repeats`` evaluations is kept.
"""

from __future__ import annotations

import math
import time

import numpy as np

from cases.ic_particles import Particles, make_particles
from cases.spec import load_case
from sph.simulation import SphSolver

#: Default number of particles.
DEFAULT_N = 80000
#: Updates per second the solver aims at.
TARGET_UPDATES_PER_SECOND = 2e5
PARTS = ("tree_seconds", "neighbours_seconds", "density_seconds", "forces_seconds",
         "gravity_seconds")


def r2_sphere(spec, seed: int = 7) -> Particles:
    """Equal-mass particles with rho ~ r^-2 inside the cloud radius, at rest (cgs)."""
    n = spec.sph.n_particles
    rng = np.random.default_rng(seed)
    r = spec.cloud.radius * rng.random(n)
    mu = rng.uniform(-1.0, 1.0, n)
    phi = rng.uniform(0.0, 2.0 * math.pi, n)
    s = np.sqrt(1.0 - mu * mu)
    pos = np.column_stack([r * s * np.cos(phi), r * s * np.sin(phi), r * mu])
    ref = make_particles(spec.replace(**{"sph.n_particles": 2 * spec.sph.n_neigh}))
    mass = np.full(n, ref.mass.sum() / n)
    return Particles(pos=pos, vel=np.zeros_like(pos), mass=mass)


def _time_full_step(solver: SphSolver, repeats: int) -> dict:
    """Best-of-``repeats`` wall time of a full step and its split."""
    solver.reorder()
    everyone = np.arange(solver.n, dtype=np.int64)
    best = None
    for _ in range(repeats):
        for k in solver.timing:
            solver.timing[k] = 0.0
        t0 = time.perf_counter()
        solver._accelerations(everyone)
        wall = time.perf_counter() - t0
        if best is None or wall < best[0]:
            best = (wall, dict(solver.timing))
    wall, parts = best
    return {"seconds": wall, "updates_per_second": solver.n / wall,
            **{k: parts[k] for k in PARTS}}


def bench_step(n: int | None = None, repeats: int = 3) -> dict:
    """Updates per second of a full step at N particles (default 8e4).

    Returns
    -------
    dict
        ``n``, ``updates_per_second`` (bb93), ``target_ratio``, one ``*_seconds``
        per part (bb93), ``seconds`` (a full step), and ``r2_sphere`` with the same
        keys for the r^-2 sphere.
    """
    import numba

    n = DEFAULT_N if n is None else int(n)
    spec = load_case("bb93", [f"sph.n_particles={n}"])
    bb93 = _time_full_step(SphSolver(spec), repeats)
    r2 = _time_full_step(SphSolver(spec.replace(**{"sph.h_min": 0.0}),
                                   particles=r2_sphere(spec)), repeats)
    return {"n": n, "threads": numba.get_num_threads(), **bb93,
            "target_ratio": bb93["updates_per_second"] / TARGET_UPDATES_PER_SECOND,
            "r2_sphere": r2}
