"""A uniform sampling grid of cubic cells around the origin, on which any snapshot
format puts its fields (fragments, slices, comparisons)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Window:
    """Cells of a uniform grid centred on ``centre``.

    Attributes
    ----------
    half_width : (3,) float
        Half-widths along x, y, z [cm].
    cells : (3,) int
        Cells per axis.
    centre : (3,) float
        Centre of the window [cm] (default the origin).
    """

    half_width: tuple[float, float, float]
    cells: tuple[int, int, int]
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def dx(self) -> float:
        """Cell size [cm] (cells are cubes: set by the x axis)."""
        return 2.0 * self.half_width[0] / self.cells[0]

    @property
    def lower(self) -> np.ndarray:
        """Lower corner [cm], shape (3,)."""
        return np.array(self.centre, dtype=float) - np.array(self.half_width, dtype=float)

    def centres(self, axis: int) -> np.ndarray:
        """Cell centres along ``axis`` [cm], shape (cells[axis],)."""
        return self.lower[axis] + (np.arange(self.cells[axis]) + 0.5) * self.dx

    def points(self) -> np.ndarray:
        """Every cell centre [cm], shape (prod(cells), 3), x slowest."""
        x, y, z = np.meshgrid(self.centres(0), self.centres(1), self.centres(2), indexing="ij")
        return np.column_stack([x.ravel(), y.ravel(), z.ravel()])
