"""Run under ``mpiexec -n 2`` by tests/test_grid_mpi.py: grid.distributed.BoxExchange
against a known whole array.

A whole array W (shape SHAPE, every value distinct) is split along x into two held
boxes; each rank passes its box of W inside a larger local array (one layer of -1
around it, so ``origin`` is not the box's corner).  Every wanted box must come back as
W's values exactly (the scatter copies numbers) and NaN where no rank holds a cell (a
box reaching past W); a rank with ``want = None`` gets {}.  Each exchange runs twice (the
kept scatter is reused) with two fields and once with one, and a ``keep=False`` one is
rebuilt at each run.  Prints "ok <rank>".
"""

from __future__ import annotations

import numpy as np

from grid.distributed import BoxExchange
from grid.layout import mpi_comm

SHAPE = (10, 7, 5)
HELD = (((0, 0, 0), (4, 7, 5)), ((4, 0, 0), (10, 7, 5)))
WANTS = (  # per rank: boxes to ask for, in turn
    (((2, 1, 0), (8, 6, 5)), ((0, 0, 0), (10, 7, 5)), None),
    (((3, 0, 2), (12, 7, 5)), None, ((5, 2, 1), (6, 3, 2))),
)


def whole(field: int) -> np.ndarray:
    return np.arange(np.prod(SHAPE), dtype=np.float64).reshape(SHAPE) + 0.1 * field + 1e3


def local(field: int, rank: int) -> tuple[np.ndarray, tuple[int, int, int]]:
    lo, hi = HELD[rank]
    out = np.full(tuple(h - l + 2 for l, h in zip(lo, hi)), -1.0)
    out[1:-1, 1:-1, 1:-1] = whole(field)[tuple(slice(l, h) for l, h in zip(lo, hi))]
    return out, tuple(l - 1 for l in lo)


def expected(field: int, want) -> np.ndarray:
    lo, hi = want
    out = np.full(tuple(h - l for l, h in zip(lo, hi)), np.nan)
    top = [min(h, n) for h, n in zip(hi, SHAPE)]
    out[tuple(slice(0, t - l) for l, t in zip(lo, top))] = \
        whole(field)[tuple(slice(l, t) for l, t in zip(lo, top))]
    return out


def check(ex: BoxExchange, rank: int, fields) -> None:
    arrays, origin = {}, None
    for f in fields:
        arrays[f"f{f}"], origin = local(f, rank)
    got = ex.run(arrays, origin)
    if ex.want is None:
        assert got == {}, got
        return
    assert set(got) == set(arrays)
    for f in fields:
        ref = expected(f, ex.want)
        assert got[f"f{f}"].shape == ref.shape
        assert np.array_equal(got[f"f{f}"], ref, equal_nan=True), (rank, f, ex.want)


def main() -> None:
    comm = mpi_comm()
    rank = comm.Get_rank()
    assert comm.Get_size() == 2
    for want in WANTS[rank]:
        ex = BoxExchange(comm, HELD, want)
        for fields in ((0, 1), (0, 1), (2,)):
            check(ex, rank, fields)
        ex.destroy()
        once = BoxExchange(comm, HELD, want, keep=False)
        for fields in ((0, 1, 2), (1,)):
            check(once, rank, fields)
    print(f"ok {rank}", flush=True)


if __name__ == "__main__":
    main()
