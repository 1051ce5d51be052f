"""The nested-grid method's registry entry (entry point ``sphgrid.solvers: grid``)."""

from __future__ import annotations

import numpy as np

from cases.derived import grid_cell_count, grid_memory_bytes, level_cell_sizes
from cases.solver import BuildOption, Guard, ResolutionAxis, SolverEntry

from .snapshot import GridSnapshots


def build(spec, **options):
    """The grid solver of a case (:func:`grid.simulation.build_solver`)."""
    from .simulation import build_solver

    return build_solver(spec, **options)


def _memory(spec) -> int:
    return grid_memory_bytes(grid_cell_count(spec))


def _resolution_length(spec) -> float:
    """The finest level's cell size [cm]."""
    return float(level_cell_sizes(spec)[-1])


def _guard_from_series(series, spec):
    """max over levels of J (no heating) / eta_p per row of an older series."""
    names = [v for v in series.data_vars if v.startswith("jeans_max")]
    if not names:
        return None
    return np.max(np.vstack([series[v].values for v in names]), axis=0) / spec.grid.heating_eta


GUARD = Guard(
    ratio="J / eta_p",
    meaning="a cell's Jeans number without heating exceeds eta_p: the Jeans length is "
            "no longer resolved by the grid (Truelove heating holds it artificially)",
    reference="Truelove et al. (1997); Bate & Burkert (1997), Section 2",
    limit_text=lambda attrs, spec: f"J <= eta_p = {spec.grid.heating_eta:g} without heating",
    from_series=_guard_from_series,
)

ENTRY = SolverEntry(
    name="grid", title="grid", build=build,
    axis=ResolutionAxis(key="grid.levels", flag="levels", symbol="levels", folder="L",
                        help="numbers of nested grid levels, e.g. 0,1,2"),
    memory_bytes=_memory, snapshots=GridSnapshots(), guard=GUARD,
    style={"color": "k", "lw": 2.0}, marker="s", reference_rank=0, order=1,
    options=(BuildOption(name="petsc_options", flag="--petsc-options", metavar="OPTS",
                         help='PETSc options for the grid Poisson solver, e.g. '
                              '"-grav_ksp_monitor" (PETSC_OPTIONS works too)'),),
    resolution_length=_resolution_length,
)
