"""The box of a level that one MPI rank owns (grid.distributed, grid.levels)."""

from __future__ import annotations

from dataclasses import dataclass


def mpi_comm():
    """The world communicator (mpi4py), the one PETSc.COMM_WORLD wraps."""
    from mpi4py import MPI

    return MPI.COMM_WORLD


def balanced_ranges(n: int, parts: int, unit: int) -> list[int]:
    """Sizes of ``parts`` consecutive ranges covering ``n`` cells, each a multiple of
    ``unit`` (a child's refinement ratio, so that no rank splits a parent cell)."""
    blocks = n // unit
    if blocks < parts:
        raise ValueError(f"{n} cells in units of {unit} cannot be split over {parts} ranks")
    base, extra = divmod(blocks, parts)
    return [unit * (base + (1 if i < extra else 0)) for i in range(parts)]


@dataclass(frozen=True)
class LevelLayout:
    """The box of a level that one rank owns, and everyone's boxes.

    ``lo``, ``hi`` (3,) active indices of the owned cells; ``n`` the level's cells.
    """

    lo: tuple[int, int, int]
    hi: tuple[int, int, int]
    n: tuple[int, int, int]
    ng: int
    boxes: tuple  # ((lo, hi), ...) of every rank

    @property
    def shape(self) -> tuple[int, int, int]:
        """Owned cells per axis."""
        return tuple(int(b - a) for a, b in zip(self.lo, self.hi))

    def touches(self, axis: int, side: str) -> bool:
        """True when the owned box reaches the level's lower/upper edge along ``axis``."""
        return self.lo[axis] == 0 if side == "lower" else self.hi[axis] == self.n[axis]

    def held_box(self, rank: int | None = None):
        """Ghosted-global box of the values a rank is the source of: its owned cells and
        the physical ghosts beyond the level edges it reaches (the boxes tile the whole
        ghosted array)."""
        lo, hi = (self.lo, self.hi) if rank is None else self.boxes[rank]
        g = self.ng
        blo = tuple(0 if a == 0 else a + g for a in lo)
        bhi = tuple(m + 2 * g if b == m else b + g for b, m in zip(hi, self.n))
        return blo, bhi

    def active_slice(self):
        """Slices of the owned cells in a whole-level active array."""
        return tuple(slice(a, b) for a, b in zip(self.lo, self.hi))


def layout_of(da, shape, ng: int) -> LevelLayout:
    """The :class:`LevelLayout` of a DMDA created with reversed sizes (grid.levels)."""
    ranges = da.getRanges()  # DMDA axes (z, y, x) in our naming
    lo = tuple(int(ranges[2 - a][0]) for a in range(3))
    hi = tuple(int(ranges[2 - a][1]) for a in range(3))
    boxes = tuple(mpi_comm().allgather((lo, hi)))
    return LevelLayout(lo, hi, tuple(int(m) for m in shape), ng, boxes)
