"""Nested-grid isothermal finite-difference hydrodynamics (ZEUS-like) with PETSc gravity.

The registry entry is :data:`grid.entry.ENTRY`; :class:`~grid.simulation.GridSimulation`
and :func:`~grid.simulation.build_solver` load (with numba and PETSc) on first use.
"""

import os

# OpenMP threads that spin while waiting starve the other thread team (numba kernels and
# PETSc alternate every few milliseconds) on a machine with more threads than free cores:
# measured 30-60x slower gravity solves.  Passive waiting unless the user chose otherwise;
# this must be set before the OpenMP runtime loads (the first parallel kernel).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__all__ = ["GridSimulation", "build_solver"]


def __getattr__(name):
    if name in __all__:
        from . import simulation

        return getattr(simulation, name)
    raise AttributeError(f"module 'grid' has no attribute {name!r}")
