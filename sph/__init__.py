"""SPH solver: grad-h SPH with octree self-gravity and block time steps.

The registry entry is :data:`sph.entry.ENTRY`; :class:`~sph.simulation.SphSolver`
and :func:`~sph.simulation.build_solver` load (with numba) on first use.
"""

import os

# Idle OpenMP workers sleep instead of spinning.  A substep with few active
# particles opens many short parallel regions; with spinning workers on a
# machine shared with other processes each region waits for a descheduled
# spinner (measured 7.7 ms per empty region on two loaded cores, 10 us passive).
# Read when numba's OpenMP layer starts, i.e. at the first parallel call.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__all__ = ["SphSolver", "build_solver"]


def __getattr__(name):
    if name in __all__:
        from . import simulation

        return getattr(simulation, name)
    raise AttributeError(f"module 'sph' has no attribute {name!r}")
