"""Ghost zones of a level hierarchy: physical boundaries on the base, prolongation from
the parent on every finer level (the mirror plane stays reflecting on every level)."""

from __future__ import annotations

from . import boundary_kernels as bk
from .levels import STAGGER, Level


def fill_ghosts(levels: list[Level], boundaries, names=("rho", "vx", "vy", "vz")) -> None:
    """Fill the ghosts of ``names`` on every level, coarse to fine.

    ``boundaries`` is ((x_lower, x_upper), (y_lower, y_upper), (z_lower, z_upper)) of the
    base; children take everything from their parent except a reflecting side, which
    stays a reflecting side on every level (the mirror plane).
    """
    for lev_index, lev in enumerate(levels):
        for name in names:
            lev.exchange(name)
            arr = getattr(lev, name)
            stag = STAGGER[name]
            if lev_index == 0:
                for ax in range(3):
                    for side, kind in zip(("lower", "upper"), boundaries[ax]):
                        bk.fill_physical(arr, ax, lev.ng, side, kind, stag == ax)
            else:
                parent = getattr(levels[lev_index - 1], name)
                bk.prolong_ghosts(parent, arr, stag, lev.ratio, lev.corner, lev.ng)
                for ax in range(3):
                    for side, kind in zip(("lower", "upper"), boundaries[ax]):
                        if kind == "reflect" and _touches(lev, levels[0], ax, side):
                            bk.fill_physical(arr, ax, lev.ng, side, kind, stag == ax)


def _touches(lev: Level, base: Level, ax: int, side: str) -> bool:
    """True when ``lev``'s ``side`` along ``ax`` lies on the base's boundary."""
    if side == "lower":
        return abs(lev.geometry.origin[ax] - base.geometry.origin[ax]) < 1e-9 * base.dx
    return abs(lev.geometry.upper[ax] - base.geometry.upper[ax]) < 1e-9 * base.dx
