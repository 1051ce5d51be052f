"""Snapshots of any method put onto one common uniform grid of the central region.

Each method's snapshots are read by its registry entry's
:class:`~cases.solver.SnapshotFormat` (SPH: kernel interpolation; grid: the finest
level covering each point); this module finds the format of a file and defines the
default window.  All cgs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cases import registry
from cases.errors import UserError
from cases.solver import SnapshotFormat
from cases.window import Window

__all__ = ["Window", "default_window", "snapshot_format", "snapshot_time",
           "snapshot_to_window"]


def default_window(radius: float, cells: int = 128, fraction: float = 0.25) -> Window:
    """The central region: |x|, |y| < fraction R, |z| half that (default R/4 and R/8: the
    binary and the bar live there), ``cells`` across in x and y, cubic cells."""
    hw = fraction * radius
    return Window((hw, hw, 0.5 * hw), (cells, cells, cells // 2))


def snapshot_format(path: str | Path, solver: str | None = None) -> SnapshotFormat:
    """The reader of a snapshot: the named method's, else the first registered format
    that can open the file."""
    if solver is not None:
        entry = registry.find(solver)
        if entry is not None:
            return entry.snapshots
    for e in registry.solvers():
        if e.snapshots.can_open(path):
            return e.snapshots
    raise UserError(f"{path}: no installed method reads this snapshot (tried "
                    f"{', '.join(e.snapshots.name for e in registry.solvers())})")


def snapshot_time(path: str | Path, solver: str | None = None) -> float:
    """Time of a snapshot [s]."""
    return snapshot_format(path, solver).time(path)


def snapshot_to_window(path: str | Path, window: Window, solver: str | None = None
                       ) -> np.ndarray:
    """Density of any snapshot on the window [g/cm^3], shape ``window.cells``."""
    return snapshot_format(path, solver).sample(path, window, ("rho",))["rho"]
