"""SPH solver: grad-h SPH with octree self-gravity and block time steps."""

from .simulation import SphSolver, build_solver

__all__ = ["SphSolver", "build_solver"]
