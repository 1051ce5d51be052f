"""Nested-grid isothermal finite-difference hydrodynamics (ZEUS-like) with PETSc gravity."""

import os

# OpenMP threads that spin while waiting starve the other thread team (numba kernels and
# PETSc alternate every few milliseconds) on a machine with more threads than free cores:
# measured 30-60x slower gravity solves.  Passive waiting unless the user chose otherwise;
# this must be set before the OpenMP runtime loads (the first parallel kernel).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from .simulation import GridSimulation, build_solver  # noqa: E402

__all__ = ["GridSimulation", "build_solver"]
