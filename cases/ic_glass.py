"""A relaxed particle glass in the periodic unit cube, made once per particle number and cached.

Method: random positions settle under their own isothermal SPH pressure forces in a
periodic box with damped velocities (the glass-making of GADGET-2's
``MAKEGLASS``, White 1996, with pressure instead of reversed gravity): a damped
leapfrog of ``GLASS_STEPS`` steps of ``GLASS_COURANT h / c_s`` (c_s = 1, rho0 = 1,
h = h_fact (m/rho0)^(1/3) for the case's ``sph.n_neigh``), velocities multiplied by
``GLASS_DAMPING`` each step.  Pressure forces push particles from over-dense to
under-dense places until the SPH density is uniform up to the glass's residual
noise; the damping removes the sound waves.  The result depends only on
(N, N_neigh, the constants below), so it is cached as ``.npy`` in ``GLASS_CACHE``
(default: the repository's ignored ``.cache/glass``; ``SPHGRID_GLASS_CACHE``
overrides it).
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

import numpy as np

from .glass_kernels import cell_list, periodic_density, periodic_pressure_acc

#: Relaxation steps (a few hundred sound-crossing times of h/0.3: the density noise
#: stops falling well before, see docs/sph.md).
GLASS_STEPS = 300
#: Step in units of h / c_s.
GLASS_COURANT = 0.3
#: Velocity factor per step (e-folding in about 10 steps, 3 h / c_s).
GLASS_DAMPING = 0.9
#: Seed of the random start.
GLASS_SEED = 12345
#: Format version of the cached files (part of the cache key).
GLASS_VERSION = 1
GLASS_CACHE = Path(os.environ.get("SPHGRID_GLASS_CACHE",
                                  Path(__file__).resolve().parents[1] / ".cache" / "glass"))


def smoothing_factor(n_neigh: int) -> float:
    """h_fact = 0.5 (3 N_neigh / (4 pi))^(1/3) (physics brief, 'SPH')."""
    return 0.5 * (3.0 * n_neigh / (4.0 * math.pi)) ** (1.0 / 3.0)


def relax_glass(n: int, n_neigh: int, steps: int = GLASS_STEPS, seed: int = GLASS_SEED,
                history: list | None = None) -> np.ndarray:
    """Positions (n, 3) in [0, 1)^3 of a periodic glass (module docstring).

    ``history``, when given, receives the relative rms of the SPH density after each step.
    """
    rng = np.random.default_rng(seed)
    pos = rng.random((n, 3))
    vel = np.zeros_like(pos)
    mass = np.full(n, 1.0 / n)
    h = smoothing_factor(n_neigh) * (1.0 / n) ** (1.0 / 3.0)
    ncell = int(1.0 / (2.0 * h))
    if ncell < 3:
        raise ValueError(f"a periodic glass of {n} particles is too small for {n_neigh} "
                         "neighbours (needs 2h <= 1/3 of the box)")
    dt = GLASS_COURANT * h
    rho = np.empty(n)
    acc = np.empty((n, 3))
    for _ in range(steps):
        order, start = cell_list(pos, ncell)
        periodic_density(pos, mass, h, ncell, order, start, rho)
        if history is not None:
            history.append(float(rho.std() / rho.mean()))
        periodic_pressure_acc(pos, mass, rho, h, 1.0, ncell, order, start, acc)
        vel = GLASS_DAMPING * (vel + acc * dt)
        pos = np.mod(pos + vel * dt, 1.0)
    return pos


def glass_cube(n: int, n_neigh: int) -> np.ndarray:
    """The cached glass of ``n`` particles (made and stored on first use), (n, 3) in [0, 1)^3."""
    key = (f"{n}-{n_neigh}-{GLASS_STEPS}-{GLASS_COURANT}-{GLASS_DAMPING}-{GLASS_SEED}"
           f"-v{GLASS_VERSION}")
    digest = hashlib.sha1(key.encode()).hexdigest()[:12]
    path = GLASS_CACHE / f"glass_n{n}_k{n_neigh}_{digest}.npy"
    if path.is_file():
        return np.load(path)
    pos = relax_glass(n, n_neigh)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp.npy")
    np.save(tmp, pos)
    os.replace(tmp, path)
    return pos
