"""Geometry of the fixed, concentric nested grids (physics brief, 'Grid').

Level 0 is the base grid: ``base_cells``^3 cells over a cube of side
``box * R`` centred on the origin.  Level k >= 1 has ``sub_nx x sub_ny x sub_nz``
cells of size dx_0 / (first_refinement * 2^(k-1)), also centred on the origin,
so each child's faces lie on its parent's faces.  With ``mirror_z`` only z >= 0
is stored (the z = 0 plane is a reflecting boundary).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .derived import level_cell_sizes
from .spec import CaseSpec


@dataclass(frozen=True)
class LevelGeometry:
    """One level: index, cell size [cm], lower corner [cm] (3,), cells (nx, ny, nz)."""

    index: int
    dx: float
    origin: tuple[float, float, float]
    shape: tuple[int, int, int]
    refinement: int  # cell-size ratio to the parent (1 for the base)

    def centres(self, axis: int) -> np.ndarray:
        """Cell-centre coordinates along ``axis`` [cm], shape (n,)."""
        return self.origin[axis] + (np.arange(self.shape[axis]) + 0.5) * self.dx

    def faces(self, axis: int) -> np.ndarray:
        """Face coordinates along ``axis`` [cm], shape (n+1,)."""
        return self.origin[axis] + np.arange(self.shape[axis] + 1) * self.dx

    @property
    def upper(self) -> tuple[float, float, float]:
        """Upper corner [cm]."""
        return tuple(o + n * self.dx for o, n in zip(self.origin, self.shape))

    @property
    def cells(self) -> int:
        """Number of cells."""
        return int(np.prod(self.shape))


def level_geometries(spec: CaseSpec) -> list[LevelGeometry]:
    """The base level and every subgrid, base first."""
    g = spec.grid
    dxs = level_cell_sizes(spec)
    out = []
    for k, dx in enumerate(dxs):
        if k == 0:
            shape = [g.base_cells] * 3
            ref = 1
        else:
            shape = [g.sub_nx, g.sub_ny, g.sub_nz]
            ref = g.first_refinement if k == 1 else 2
        origin = [-0.5 * n * dx for n in shape]
        if g.mirror_z:
            shape[2] //= 2
            origin[2] = 0.0
        out.append(LevelGeometry(k, dx, tuple(origin), tuple(shape), ref))
    return out
