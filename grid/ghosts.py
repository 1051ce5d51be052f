"""Ghost zones of a level hierarchy: physical boundaries on the base, prolongation from
the parent on every finer level (the mirror plane stays reflecting on every level)."""

from __future__ import annotations

import numpy as np

from . import boundary_kernels as bk
from .levels import STAGGER, Level


def fill_level(lev: Level, base: Level, name: str, boundaries, parent=None,
               corner=None) -> None:
    """Ghosts of field ``name`` of one level.

    The base (``parent`` None) takes its physical boundaries; a finer level is prolonged
    from ``parent`` (the parent's array of the field, ``corner`` the parent cell under the
    child's first cell), and a reflecting side of the base stays reflecting where the
    level touches it (the mirror plane).
    """
    lev.exchange(name)
    arr = getattr(lev, name)
    stag = STAGGER[name]
    reflected = reflected_sides(lev, base, boundaries)
    if parent is not None:
        # the reflecting sides are filled below, over every column: not prolonged
        bk.prolong_ghosts(parent, arr, stag, lev.ratio, corner, lev.ng, reflected)
    fill_sides(lev, name, boundaries, np.ones((3, 2), np.bool_) if parent is None
               else reflected)


def fill_sides(lev: Level, name: str, boundaries, sides: np.ndarray,
               arr: np.ndarray | None = None) -> None:
    """The physical boundary condition of field ``name`` on the ``sides`` (3, 2) of
    ``lev`` (all six on the base; the mirror plane on a finer level): their ghosts
    follow the level's active values.  ``arr``: an array of the field's shape to fill
    instead of the level's own."""
    arr = getattr(lev, name) if arr is None else arr
    stag = STAGGER[name]
    for ax in range(3):
        for s, (side, kind) in enumerate(zip(("lower", "upper"), boundaries[ax])):
            if sides[ax, s]:
                bk.fill_physical(arr, ax, lev.ng, side, kind, stag == ax)


def reflected_sides(lev: Level, base: Level, boundaries) -> np.ndarray:
    """(3, 2) bool: the sides (axis, lower / upper) of a finer level that lie on a
    reflecting side of the base (the mirror plane); their ghosts are the base's boundary
    condition, not the parent's."""
    return np.array([[kind == "reflect" and _touches(lev, base, ax, side)
                      for side, kind in zip(("lower", "upper"), boundaries[ax])]
                     for ax in range(3)], dtype=np.bool_)


def fill_ghosts(levels: list[Level], boundaries, names=("rho", "vx", "vy", "vz")) -> None:
    """Fill the ghosts of ``names`` on every level, coarse to fine (:func:`fill_level`).

    ``boundaries`` is ((x_lower, x_upper), (y_lower, y_upper), (z_lower, z_upper)) of the
    base.
    """
    for k, lev in enumerate(levels):
        for name in names:
            if k == 0:
                fill_level(lev, levels[0], name, boundaries)
            else:
                fill_level(lev, levels[0], name, boundaries, getattr(levels[k - 1], name),
                           lev.corner)


def _touches(lev: Level, base: Level, ax: int, side: str) -> bool:
    """True when ``lev``'s ``side`` along ``ax`` lies on the base's boundary."""
    if side == "lower":
        return abs(lev.geometry.origin[ax] - base.geometry.origin[ax]) < 1e-9 * base.dx
    return abs(lev.geometry.upper[ax] - base.geometry.upper[ax]) < 1e-9 * base.dx
