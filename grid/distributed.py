"""The grid hierarchy over several MPI ranks: layout, halo and level-coupling exchanges,
reductions, and the global step on distributed levels.

Each level's fields are PETSc DMDA local vectors (:class:`grid.levels.DMDAFields`): a rank
owns a box of cells ``lo <= i < hi`` (global active indices, per axis) and holds it with
``ng`` ghost layers.  Index spaces used here:

- *active* indices 0 .. n-1 of a level (``lo``, ``hi`` of the owned box);
- *ghosted-global* indices 0 .. n + 2 ng - 1, the index of the single-rank array
  (active index + ng); a rank's local array index i is ghosted-global ``lo + i``.

Ghosts between ranks of one level come from the DMDA (``globalToLocal``, box stencil,
:meth:`grid.levels.Level.exchange`); the kernels of :mod:`grid.operators` then run
unchanged on each rank's local arrays.  What crosses levels goes through
:class:`BoxExchange`, a PETSc scatter (``VecScatter``) of rectangular sub-blocks: each
rank asks for one box of another level's (or another index space's) data and receives,
from every rank whose held box meets it, the intersection; the index sets come from the
box geometry, the scatter is built once and run forward at every exchange, and it sends
messages only between ranks whose boxes meet.  Used for

- child ghosts: the parent's ghosted block under the rank's child block (+ 2 cells);
- restriction: the child's coarse averages under the rank's owned parent cells (+ 1);
- gravity: the whole density of each level (the right-hand sides, multipole and face
  interpolation of :mod:`grid.poisson` work on replicated level arrays, the KSP solve
  is distributed);
- snapshots and checkpoints: whole ghosted levels, to rank 0 (that scatter is built at
  each use and freed after it: it runs once per output, and kept it would hold a
  whole-level buffer of every field on rank 0 for the run).

The reflux planes (the child's boundary fluxes averaged over parent faces, one plane per
side) are summed over ranks with ``MPI_Allreduce`` (each entry comes from one rank, so
the sum is exact).  Reductions (CFL time step, rho_max, the diagnostics, the Jeans
statistics) are ``MPI_Allreduce``.  On one rank none of this is used: the single-rank
step of :mod:`grid.simulation` runs unchanged.
"""

from __future__ import annotations

import math
import time

import numpy as np

from cases.solver import NumericalFailure

from . import boundary_kernels as bk
from .distributed_kernels import coarse_face_momentum
from .interface import kick_faces, layer_pressure, on_base_boundary
from .layout import LevelLayout, balanced_ranges, layout_of, mpi_comm  # noqa: F401
from .levels import STAGGER, VELOCITIES, Level
from .operators import sweep_order, transport_sweep
from .timestep import inverse_time_step, step_to_stop

#: Wall seconds spent in exchanges between ranks (DMDA halos, box gathers, plane sums,
#: the density gathers before the Poisson solve) and the bytes this rank sent in the box
#: gathers, since the start of the process (GridSimulation.timing reports the seconds).
COUNTERS = {"seconds": 0.0, "box_bytes": 0}


def world_size() -> int:
    """Number of MPI ranks of this run (1 without mpi4py)."""
    try:
        return mpi_comm().Get_size()
    except ImportError:  # pragma: no cover - depends on the installation
        return 1


def _intersect(a, b):
    lo = tuple(max(x, y) for x, y in zip(a[0], b[0]))
    hi = tuple(min(x, y) for x, y in zip(a[1], b[1]))
    return (lo, hi) if all(h > l for l, h in zip(lo, hi)) else None


def _slices(box, origin):
    return tuple(slice(l - o, h - o) for l, h, o in zip(box[0], box[1], origin))


class BoxExchange:
    """Gather of one rectangular box per rank from data held in boxes over the ranks, by
    a PETSc scatter.

    The scatter goes from an MPI Vec in which each rank's part is its held box to a
    sequential Vec per rank holding its wanted box (C order of the box, the fields
    interleaved: block size = number of fields).  Its index sets come from the box
    geometry alone: for every cell of the wanted box, the global index of that cell in
    the held box of the (last) rank that holds it.  The scatter and its two vectors are
    built at the first :meth:`run` with a given number of fields and reused (a
    scatter moves only between the ranks whose boxes meet); with ``keep=False`` they
    are freed after each run (the rare whole-level gathers to one rank, which would
    otherwise keep a whole-level buffer for the run).

    Parameters
    ----------
    comm : mpi4py communicator
        The communicator PETSc.COMM_WORLD wraps (grid.layout.mpi_comm).
    held : ((lo, hi) per rank)
        The box (in one index space) whose values each rank holds.
    want : (lo, hi) or None
        The box this rank receives (None: nothing).  Collective: every rank builds the
        exchange with its own ``want``.
    keep : bool
        Keep the scatter between runs.
    """

    def __init__(self, comm, held, want, keep: bool = True):
        self.comm = comm
        rank = comm.Get_rank()
        wants = comm.allgather(want)
        self.held = held[rank]
        self.want = want
        self.keep = keep
        sizes = [_size(b) for b in held]
        self._offset = int(sum(sizes[:rank]))  # this rank's first cell in the held Vec
        self._n_held = sizes[rank]
        self._sources = self._source_cells(held, sizes)
        # cells of this rank's held box that other ranks want (for COUNTERS)
        self._sent_cells = 0
        for q, w in enumerate(wants):
            box = None if w is None or q == rank else _intersect(self.held, w)
            self._sent_cells += 0 if box is None else _size(box)
        self._scatters = {}

    def _source_cells(self, held, sizes):
        """(cells of the wanted box that some rank holds (flat indices of the box), their
        global cell index in the held Vec)."""
        if self.want is None:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        shape = _shape(self.want)
        src = np.full(shape, -1, np.int64)
        offset = 0
        for box, size in zip(held, sizes):
            cut = _intersect(box, self.want)
            if cut is not None:
                src[_slices(cut, self.want[0])] = offset + _flat_index(cut, box)
            offset += size
        to = np.flatnonzero(src.ravel() >= 0)
        return to, src.ravel()[to]

    def _scatter(self, nf: int):
        """(scatter, held Vec, wanted Vec) for ``nf`` fields, built collectively."""
        if nf in self._scatters:
            return self._scatters[nf]
        from petsc4py import PETSc

        comm = PETSc.Comm(self.comm)
        n_want = 0 if self.want is None else _size(self.want)
        vec_from = PETSc.Vec().createMPI((nf * self._n_held, PETSc.DECIDE), bsize=nf,
                                         comm=comm)
        if vec_from.getOwnershipRange()[0] != nf * self._offset:
            raise RuntimeError("the held Vec is not laid out in rank order")
        vec_to = PETSc.Vec().createSeq(nf * n_want, bsize=nf, comm=PETSc.COMM_SELF)
        vec_to.set(np.nan)  # cells no rank holds are never written
        to, src = self._sources
        is_from = PETSc.IS().createBlock(nf, src.astype(PETSc.IntType), comm=PETSc.COMM_SELF)
        is_to = PETSc.IS().createBlock(nf, to.astype(PETSc.IntType), comm=PETSc.COMM_SELF)
        scatter = PETSc.Scatter().create(vec_from, is_from, vec_to, is_to)
        is_from.destroy()
        is_to.destroy()
        out = (scatter, vec_from, vec_to)
        if self.keep:
            self._scatters[nf] = out
        return out

    def run(self, arrays: dict[str, np.ndarray], origin) -> dict[str, np.ndarray]:
        """Exchange ``arrays`` (this rank's, index ``origin`` at their [0, 0, 0]); returns
        the wanted box of each (NaN where no rank held a value).  Collective."""
        start = time.perf_counter()
        try:
            return self._run(arrays, origin)
        finally:
            COUNTERS["seconds"] += time.perf_counter() - start

    def _run(self, arrays, origin):
        from petsc4py import PETSc

        names = list(arrays)
        nf = len(names)
        scatter, vec_from, vec_to = self._scatter(nf)
        try:
            held = vec_from.getArray().reshape(*_shape(self.held), nf)
            sl = _slices(self.held, origin)
            for f, name in enumerate(names):
                held[..., f] = arrays[name][sl]
            scatter.scatter(vec_from, vec_to, addv=PETSc.InsertMode.INSERT_VALUES,
                            mode=PETSc.ScatterMode.FORWARD)
            COUNTERS["box_bytes"] += 8 * nf * self._sent_cells
            if self.want is None:
                return {}
            got = vec_to.getArray(readonly=True).reshape(*_shape(self.want), nf)
            return {name: got[..., f].copy() for f, name in enumerate(names)}
        finally:
            if not self.keep:
                for obj in (scatter, vec_from, vec_to):
                    obj.destroy()

    def destroy(self) -> None:
        """Free the kept scatters and vectors."""
        for objs in self._scatters.values():
            for obj in objs:
                obj.destroy()
        self._scatters = {}


def _shape(box) -> tuple[int, ...]:
    return tuple(int(h - l) for l, h in zip(*box))


def _size(box) -> int:
    return int(np.prod(_shape(box), dtype=np.int64))


def _flat_index(cut, box) -> np.ndarray:
    """C-order flat indices within ``box`` of the cells of ``cut`` (a sub-box), shaped
    as ``cut``."""
    n = _shape(box)
    i, j, k = (np.arange(l - o, h - o, dtype=np.int64)
               for l, h, o in zip(cut[0], cut[1], box[0]))
    return (i[:, None, None] * n[1] + j[None, :, None]) * n[2] + k[None, None, :]


def _timed_exchange(lev: Level, name: str) -> None:
    start = time.perf_counter()
    lev.exchange(name)
    COUNTERS["seconds"] += time.perf_counter() - start


class Distributed:
    """The exchanges of one distributed hierarchy, built once from its levels."""

    def __init__(self, levels: list[Level], boundaries):
        from mpi4py import MPI

        self.MPI = MPI
        self.comm = mpi_comm()
        self.rank = self.comm.Get_rank()
        self.size = self.comm.Get_size()
        self.levels = levels
        self.boundaries = boundaries
        self.layouts = [lev.layout for lev in levels]
        self._prolong = [None] + [self._prolong_exchange(k) for k in range(1, len(levels))]
        self._restrict = [None] + [self._restrict_exchange(k) for k in range(1, len(levels))]
        self._whole = [self._whole_exchange(lay, everyone=True) for lay in self.layouts]
        self._to_root = [self._held_exchange(lay) for lay in self.layouts]
        self._outside = {}

    # --- set-up of the exchanges ----------------------------------------------------
    def _prolong_exchange(self, k: int) -> BoxExchange:
        """Parent ghosted-global block under this rank's child block (+ the stencils)."""
        child, parent = self.levels[k], self.levels[k - 1]
        lay, play = child.layout, parent.layout
        r, g = child.ratio, child.ng
        lo, hi = [], []
        for a in range(3):
            u0 = child.corner[a] + (lay.lo[a] - g) / r
            u1 = child.corner[a] + (lay.hi[a] + g) / r
            lo.append(max(0, math.floor(u0) - 2))
            hi.append(min(play.n[a] + 2 * g, math.floor(u1) + 3))
        held = [play.held_box(q) for q in range(self.size)]
        return BoxExchange(self.comm, held, (tuple(lo), tuple(hi)))

    def _restrict_exchange(self, k: int) -> BoxExchange:
        """Coarse averages of child k (index space: parent cells under the child, 0 at
        the child's first) under this rank's owned parent cells, one more below."""
        child, parent = self.levels[k], self.levels[k - 1]
        lay, play = child.layout, parent.layout
        r = child.ratio
        foot = [m // r for m in lay.n]
        first = [int(s) - parent.ng for s in child.start]  # active parent index
        held = [(tuple(a // r for a in b[0]), tuple(a // r for a in b[1])) for b in lay.boxes]
        lo = [max(0, play.lo[a] - first[a] - 1) for a in range(3)]
        hi = [min(foot[a], play.hi[a] - first[a]) for a in range(3)]
        want = (tuple(lo), tuple(hi)) if all(h > l for l, h in zip(lo, hi)) else None
        return BoxExchange(self.comm, held, want)

    def _whole_exchange(self, lay: LevelLayout, everyone: bool) -> BoxExchange:
        """Whole active level (active indices) to every rank (or rank 0)."""
        held = [b for b in lay.boxes]
        want = ((0, 0, 0), lay.n) if everyone or self.rank == 0 else None
        return BoxExchange(self.comm, held, want)

    def _held_exchange(self, lay: LevelLayout) -> BoxExchange:
        """Whole ghosted level (ghosted-global indices) to rank 0."""
        held = [lay.held_box(q) for q in range(self.size)]
        g = lay.ng
        want = ((0, 0, 0), tuple(m + 2 * g for m in lay.n)) if self.rank == 0 else None
        return BoxExchange(self.comm, held, want, keep=False)  # once per output

    def _outside_mask(self, k: int, stagger: int) -> np.ndarray:
        """Local cells of level k that the parent fills: outside the level's active
        cells, or its lower boundary face along the stagger axis (prolong_ghosts)."""
        key = (k, stagger)
        if key not in self._outside:
            lev = self.levels[k]
            lay, g = lev.layout, lev.ng
            inside = []
            for a in range(3):
                idx = lay.lo[a] - g + np.arange(lay.shape[a] + 2 * g)  # active index
                ok = (idx >= 0) & (idx < lay.n[a])
                if stagger == a:
                    ok &= idx != 0
                inside.append(ok)
            ins = inside[0][:, None, None] & inside[1][None, :, None] & inside[2][None, None, :]
            self._outside[key] = ~ins
        return self._outside[key]

    # --- reductions -----------------------------------------------------------------
    def max(self, x: float) -> float:
        return float(self.comm.allreduce(float(x), op=self.MPI.MAX))

    def sum(self, x: float) -> float:
        return float(self.comm.allreduce(float(x), op=self.MPI.SUM))

    def agree(self, value):
        """Rank 0's ``value`` on every rank (decisions from wall clocks and signals)."""
        return self.comm.bcast(value, root=0)

    # --- ghosts -----------------------------------------------------------------------
    def fill_ghosts(self, names=("rho", "vx", "vy", "vz")) -> None:
        """grid.ghosts.fill_ghosts on distributed levels, coarse to fine."""
        from .ghosts import _touches

        levels, boundaries = self.levels, self.boundaries
        for k, lev in enumerate(levels):
            lay, g = lev.layout, lev.ng
            if k > 0:
                parent = levels[k - 1]
                ex = self._prolong[k]
                blocks = ex.run({n: getattr(parent, n) for n in names}, parent.layout.lo)
            for name in names:
                _timed_exchange(lev, name)
                arr = getattr(lev, name)
                stag = STAGGER[name]
                if k > 0:
                    corner = np.array([lev.corner[a] + lay.lo[a] / lev.ratio - ex.want[0][a]
                                       for a in range(3)])
                    tmp = np.zeros_like(arr)
                    bk.prolong_ghosts(blocks[name], tmp, stag, lev.ratio, corner, g,
                                      bk.NO_SKIP)
                    mask = self._outside_mask(k, stag)
                    arr[mask] = tmp[mask]
                for ax in range(3):
                    for side, kind in zip(("lower", "upper"), boundaries[ax]):
                        if kind == "periodic" or not lay.touches(ax, side):
                            continue  # the DMDA wraps periodic axes
                        if k == 0 or (kind == "reflect" and _touches(lev, levels[0], ax, side)):
                            bk.fill_physical(arr, ax, g, side, kind, stag == ax)

    # --- level coupling -------------------------------------------------------------
    def child_planes(self, k: int, axis: int) -> dict[str, np.ndarray]:
        """Level k's (>= 1) last-sweep mass fluxes on its two boundary planes along
        ``axis``, averaged over each parent face, whole planes on every rank."""
        lev = self.levels[k]
        lay, g, r = lev.layout, lev.ng, lev.ratio
        flux = lev.scratch["flux"]

        def piece(side):
            sl = [slice(g, g + m) for m in lay.shape]
            sl[axis] = g if side == "lower" else g + lay.shape[axis]
            plane = flux[tuple(sl)].copy()
            m1, m2 = plane.shape
            return plane.reshape(m1 // r, r, m2 // r, r).mean(axis=(1, 3))

        return self._whole_planes(k, axis, ("child_lo", "child_hi"), piece)

    def layer_planes(self, k: int, axis: int, eos, heat) -> dict[str, np.ndarray]:
        """grid.interface.layer_pressure of level k (>= 1) on both sides along ``axis``,
        whole planes on every rank ('lo', 'hi')."""
        lev = self.levels[k]
        lay, g = lev.layout, lev.ng
        t = [a for a in range(3) if a != axis]

        def piece(side):
            index = g if side == "lower" else g + lay.shape[axis] - 1
            return layer_pressure(lev, axis, index, [g, g], [g + lay.shape[a] for a in t],
                                  eos, heat)

        return self._whole_planes(k, axis, ("lo", "hi"), piece)

    def _whole_planes(self, k: int, axis: int, names, piece) -> dict[str, np.ndarray]:
        """Level k's planes (one value per parent face) on its lower and upper boundary
        along ``axis``, summed over the ranks: ``piece(side)`` gives this rank's part on a
        side it touches ('lower' | 'upper'); stored under ``names`` (lower, upper)."""
        lev = self.levels[k]
        lay, r = lev.layout, lev.ratio
        t = [a for a in range(3) if a != axis]
        shape = tuple(lay.n[a] // r for a in t)
        out = {}
        for name, side in zip(names, ("lower", "upper")):
            full = np.zeros(shape)
            if lay.touches(axis, side):
                avg = piece(side)
                c = [lay.lo[a] // r for a in t]
                full[c[0]:c[0] + avg.shape[0], c[1]:c[1] + avg.shape[1]] = avg
            start = time.perf_counter()
            self.comm.Allreduce(self.MPI.IN_PLACE, full, op=self.MPI.SUM)
            COUNTERS["seconds"] += time.perf_counter() - start
            out[name] = full
        return out

    def interface_kick(self, dt: float, eos, heats) -> None:
        """grid.interface.interface_kick on distributed levels: each rank corrects the
        parent faces it owns at its child's boundaries."""
        levels = self.levels
        for k in range(len(levels) - 1):
            parent, child = levels[k], levels[k + 1]
            for axis in range(3):
                planes = self.layer_planes(k + 1, axis, eos, heats[k + 1])
                for side in ("lo", "hi"):
                    if on_base_boundary(child, levels[0], axis, side):
                        continue
                    where = self._reflux_slices(k, axis, side)
                    if where is None:
                        continue
                    sl_unc, sl_face, sl_plane = where
                    sl_cov = list(sl_face)
                    sl_cov[axis] = sl_face[axis] if side == "lo" else sl_face[axis] - 1
                    kick_faces(parent, axis, side, sl_face, sl_unc, tuple(sl_cov),
                               planes[side][sl_plane], dt, eos, heats[k], child.ratio)

    def _reflux_slices(self, k: int, axis: int, side: str):
        """Where this rank refluxes level k (the parent of k + 1) on ``side`` ('lo' | 'hi')
        of its child along ``axis``: (parent cells, parent faces) as local slices and the
        matching part of the child's plane; None when it owns none of those cells."""
        key = (k, axis, side)
        if key in self._outside:
            return self._outside[key]
        parent, child = self.levels[k], self.levels[k + 1]
        play, g = parent.layout, parent.ng
        lo = [int(s) for s in child.start]  # ghosted-global parent indices
        hi = [s + m // child.ratio for s, m in zip(lo, child.geometry.shape)]
        cell = lo[axis] - 1 if side == "lo" else hi[axis]
        face = lo[axis] if side == "lo" else hi[axis]
        own = [(play.lo[a] + g, play.hi[a] + g) for a in range(3)]
        out = None
        if own[axis][0] <= cell < own[axis][1]:
            sl_cell, sl_face, sl_plane = [None] * 3, [None] * 3, []
            for a in range(3):
                if a == axis:
                    sl_cell[a] = cell - play.lo[a]
                    sl_face[a] = face - play.lo[a]
                    continue
                a0, a1 = max(lo[a], own[a][0]), min(hi[a], own[a][1])
                if a1 <= a0:
                    sl_plane = None
                    break
                sl_cell[a] = sl_face[a] = slice(a0 - play.lo[a], a1 - play.lo[a])
                sl_plane.append(slice(a0 - lo[a], a1 - lo[a]))
            if sl_plane is not None:
                out = (tuple(sl_cell), tuple(sl_face), tuple(sl_plane))
        self._outside[key] = out
        return out

    def boundary_fluxes(self, k: int, axis: int) -> dict[str, np.ndarray]:
        """grid.operators.boundary_fluxes of level k's last sweep (taken at once: levels
        of equal shape share the flux scratch): the child planes of level k >= 1, whole
        on every rank, and the parent-side fluxes this rank refluxes with."""
        out = self.child_planes(k, axis) if k > 0 else {}
        if k + 1 < len(self.levels):
            flux = self.levels[k].scratch["flux"]
            for side in ("lo", "hi"):
                where = self._reflux_slices(k, axis, side)
                if where is not None:
                    out[f"parent_{side}"] = flux[where[1]].copy()
        return out

    def reflux(self, fluxes: list[dict[str, np.ndarray]], axis: int, dt: float) -> None:
        """grid.operators.reflux on distributed levels: each rank corrects the parent
        cells it owns just outside its child, with its own parent-side fluxes."""
        from .ghosts import _touches

        levels, boundaries = self.levels, self.boundaries
        for k in range(len(levels) - 1):
            parent, child = levels[k], levels[k + 1]
            f = dt / parent.dx
            for side in ("lo", "hi"):
                if boundaries[axis][0 if side == "lo" else 1] == "reflect" and _touches(
                        child, levels[0], axis, "lower" if side == "lo" else "upper"):
                    continue
                where = self._reflux_slices(k, axis, side)
                if where is None:
                    continue
                sl_cell, _, sl_plane = where
                d = fluxes[k + 1][f"child_{side}"][sl_plane] - fluxes[k][f"parent_{side}"]
                parent.rho[sl_cell] += (-f if side == "lo" else f) * d

    def restrict(self) -> None:
        """grid.operators.restrict on distributed levels, finest first: each child rank
        averages its own cells, the parent's owners receive the averages they cover."""
        levels = self.levels
        for lev in levels[1:]:
            _timed_exchange(lev, "rho")  # the face densities below read the neighbours' cells
        for k in range(len(levels) - 1, 0, -1):
            child, parent = levels[k], levels[k - 1]
            lay, r, g = child.layout, child.ratio, child.ng
            nc = tuple(m // r for m in lay.shape)
            coarse = {"rho": np.zeros(nc)}
            bk.restrict_density(child.rho, coarse["rho"], r, np.zeros(3, np.int64), g)
            for ax, name in enumerate(VELOCITIES):
                skip = 1 if lay.lo[ax] == 0 else 0  # the child's own lower boundary face
                coarse[name] = coarse_face_momentum(getattr(child, name), child.rho, ax, r,
                                                    g, skip)
            ex = self._restrict[k]
            origin = tuple(a // r for a in lay.lo)
            got = ex.run(coarse, origin)
            if ex.want is not None:
                self._apply_restriction(parent, child, ex.want, got)
            if k - 1 > 0:
                _timed_exchange(parent, "rho")

    def _apply_restriction(self, parent: Level, child: Level, want, got) -> None:
        play, g = parent.layout, parent.ng
        first = [int(s) - g for s in child.start]
        foot = [m // child.ratio for m in child.geometry.shape]
        # owned parent cells under the child, in footprint coordinates
        own_lo = [max(0, play.lo[a] - first[a]) for a in range(3)]
        own_hi = [min(foot[a], play.hi[a] - first[a]) for a in range(3)]
        w0 = want[0]
        rho_c = got["rho"]
        src = tuple(slice(own_lo[a] - w0[a], own_hi[a] - w0[a]) for a in range(3))
        dst = tuple(slice(own_lo[a] + first[a] - play.lo[a] + g,
                          own_hi[a] + first[a] - play.lo[a] + g) for a in range(3))
        parent.rho[dst] = rho_c[src]
        for ax, name in enumerate(VELOCITIES):
            lo_f = list(own_lo)
            lo_f[ax] = max(own_lo[ax], 1)  # faces strictly inside the child
            if lo_f[ax] >= own_hi[ax]:
                continue
            src = tuple(slice(lo_f[a] - w0[a], own_hi[a] - w0[a]) for a in range(3))
            below = list(src)
            below[ax] = slice(src[ax].start - 1, src[ax].stop - 1)
            rf = 0.5 * (rho_c[src] + rho_c[tuple(below)])
            dst = tuple(slice(lo_f[a] + first[a] - play.lo[a] + g,
                              own_hi[a] + first[a] - play.lo[a] + g) for a in range(3))
            getattr(parent, name)[dst] = got[name][src] / rf

    def boundary_outflow(self, axis: int, dt: float) -> float:
        """Mass through the base level's outer faces along ``axis`` in the last sweep,
        (out - in) [g], summed over ranks."""
        lev = self.levels[0]
        lay, g = lev.layout, lev.ng
        f = np.moveaxis(lev.scratch["flux"], axis, 0)
        t = [m for a, m in enumerate(lay.shape) if a != axis]
        part = 0.0
        if lay.touches(axis, "upper"):
            part += float(f[g + lay.shape[axis], g:g + t[0], g:g + t[1]].sum())
        if lay.touches(axis, "lower"):
            part -= float(f[g, g:g + t[0], g:g + t[1]].sum())
        return self.sum(part) * dt * lev.dx**2

    # --- whole levels -----------------------------------------------------------------
    def whole_active(self, k: int, name: str) -> np.ndarray:
        """Level k's active field ``name`` assembled on every rank."""
        lev = self.levels[k]
        return self._whole[k].run({name: lev.active(name)}, lev.layout.lo)[name]

    def whole_ghosted(self, k: int, names) -> dict[str, np.ndarray]:
        """Level k's ghosted fields on rank 0 (single-rank layout); {} elsewhere."""
        lev = self.levels[k]
        return self._to_root[k].run({n: getattr(lev, n) for n in names}, lev.layout.lo)

    def set_ghosted(self, k: int, name: str, whole: np.ndarray) -> None:
        """Level k's field ``name`` from a whole ghosted array (a checkpoint)."""
        lev = self.levels[k]
        lay = lev.layout
        sl = tuple(slice(a, b + 2 * lev.ng) for a, b in zip(lay.lo, lay.hi))
        getattr(lev, name)[...] = whole[sl]


def coverage_weights_local(levels: list[Level], mirror: bool) -> list[np.ndarray]:
    """grid.diagnostics.coverage_weights of the owned cells of each level."""
    out = []
    for k, lev in enumerate(levels):
        w = np.full(lev.geometry.shape, 2.0 if mirror else 1.0)
        if k + 1 < len(levels):
            child = levels[k + 1]
            s = child.start - lev.ng
            m = [c // child.ratio for c in child.geometry.shape]
            w[s[0]:s[0] + m[0], s[1]:s[1] + m[1], s[2]:s[2] + m[2]] = 0.0
        out.append(np.ascontiguousarray(w[lev.layout.active_slice()]))
    return out


# --- the global step and the solver-interface parts on distributed levels ------------
def time_step(sim) -> float:
    """GridSimulation.time_step over all ranks [s]."""
    inv = 0.0
    for lev, heat in zip(sim.levels, sim.heat):
        lo, hi = lev.bounds()
        inv = max(inv, inverse_time_step(lev.rho, lev.vx, lev.vy, lev.vz, lev.phi, sim.eos,
                                         heat, sim.viscosity, lev.dx, lo, hi))
    inv = sim.dist.max(inv)
    return sim.courant / inv if inv > 0 else math.inf


def step(sim, t_stop: float):
    """One global step of every level (GridSimulation.step on distributed levels).

    Returns the wall times (t0, t1, t2, t3) of its parts for the solver's profile."""
    dist = sim.dist
    t0 = time.perf_counter()
    dt = step_to_stop(time_step(sim), t_stop - sim.t, sim.steps_to_stop)
    if not dt > 0:
        raise ValueError(f"no time left to step: t = {sim.t}, t_stop = {t_stop}")
    t1 = time.perf_counter()
    sim._source_steps(sim.opening_kick * dt)
    t2 = time.perf_counter()
    for m, axis in enumerate(sweep_order(sim.steps)):
        dist.fill_ghosts(VELOCITIES if m == 0 else ("rho", *VELOCITIES))
        fluxes = []
        for k, lev in enumerate(sim.levels):
            transport_sweep(lev, axis, dt, sim.compression)
            fluxes.append(dist.boundary_fluxes(k, axis))
            if k == 0:
                sim.mass_outflow += (dist.boundary_outflow(axis, dt)
                                     * (2.0 if sim.mirror else 1.0))
        dist.reflux(fluxes, axis, dt)
    dist.restrict()
    dist.fill_ghosts()
    sim.t += dt
    sim.dt = dt
    sim.steps += 1
    t3 = time.perf_counter()
    return dt, (t0, t1, t2, t3)


def solve_gravity(sim) -> list[np.ndarray]:
    """The potentials of all levels (whole arrays on every rank) from the distributed
    densities; the owned parts go into the levels' phi and their ghosts are filled."""
    dist = sim.dist
    rhos = [dist.whole_active(k, "rho") for k in range(len(sim.levels))]
    phis = sim.poisson.solve(rhos, t=sim.t) if sim.poisson is not None else sim.gravity(rhos)
    for lev, phi in zip(sim.levels, phis):
        lev.active("phi")[...] = phi[lev.layout.active_slice()]
    dist.fill_ghosts(names=("phi",))
    return phis


def rho_max(sim) -> float:
    return sim.dist.max(max(float(lev.active("rho").max()) for lev in sim.levels))


def check_state(sim) -> None:
    """GridSimulation.check_state over all ranks: the first bad cell of the lowest rank
    that has one is reported on every rank."""
    found = None
    for k, lev in enumerate(sim.levels):
        rho = lev.active("rho")
        bad = ~(rho > 0) | ~np.isfinite(rho)
        if bad.any():
            idx = np.unravel_index(int(np.argmax(bad)), rho.shape)
            gidx = tuple(int(i) + int(o) for i, o in zip(idx, lev.layout.lo))
            pos = [float(lev.geometry.centres(a)[gidx[a]]) for a in range(3)]
            found = (k, gidx, pos, float(rho[idx]))
            break
    allf = sim.dist.comm.allgather(found)
    hits = [f for f in allf if f is not None]
    if hits:
        k, gidx, pos, val = hits[0]
        raise NumericalFailure(
            "density", f"level {k} cell {gidx} at x = "
            f"({pos[0]:.3e}, {pos[1]:.3e}, {pos[2]:.3e}) cm", sim.t, sim.steps, f"rho = {val}")


def jeans_check(sim) -> dict[str, float]:
    """GridSimulation._check_jeans over all ranks."""
    from .heating import jeans_statistics

    dist = sim.dist
    out: dict[str, float] = {}
    n_heated = 0.0
    j_eff = 0.0
    for k, lev in enumerate(sim.levels):
        lo, hi = lev.bounds()
        j0, j1, nh = jeans_statistics(lev.rho, sim.weights[k], sim.eos, sim.heat[k],
                                      sim.g_const, lev.dx, lo, hi)
        j0 = dist.max(j0)
        out[f"jeans_max_level_{k}"] = j0
        j_eff = max(j_eff, dist.max(j1))
        n_heated += dist.sum(nh)
        if j0 > sim.heating_eta and sim.jeans_alarm is None:
            rho = np.where(sim.weights[k] > 0, lev.active("rho"), 0.0)
            idx = np.unravel_index(int(np.argmax(rho)), rho.shape)
            gidx = [int(i) + int(o) for i, o in zip(idx, lev.layout.lo)]
            pos = [float(lev.geometry.centres(a)[gidx[a]]) for a in range(3)]
            best = max(dist.comm.allgather((float(rho[idx]), -dist.rank, pos)))
            sim.jeans_alarm = {"t": sim.t, "t_tff": sim.t / sim.t_unit, "level": k,
                               "J": float(j0), "position_cm": best[2]}
    out["jeans_eff_max"] = j_eff
    out["n_heated"] = float(n_heated)
    sim._jeans = out
    return out


def diagnostics(sim) -> dict[str, float]:
    """grid.diagnostics.hierarchy_diagnostics over all ranks (sums and maxima reduced)."""
    from .diagnostics import cell_velocities, thermal_energy_sum

    dist = sim.dist
    keys = ("mass", "e_kin", "e_grav", "e_therm", "l_z")
    parts = []
    rmax = 0.0
    for lev, w in zip(sim.levels, sim.weights):
        lay = lev.layout
        dv = lev.dx**3
        rho = lev.active("rho")
        ux, uy, uz = cell_velocities(lev)  # lev.n is the owned block
        geo = lev.geometry
        x = geo.centres(0)[lay.lo[0]:lay.hi[0], None, None]
        y = geo.centres(1)[None, lay.lo[1]:lay.hi[1], None]
        wr = w * rho
        rmax = max(rmax, float(rho.max()))
        parts.append([float(wr.sum()) * dv,
                      0.5 * float((wr * (ux * ux + uy * uy + uz * uz)).sum()) * dv,
                      0.5 * float((wr * lev.active("phi")).sum()) * dv,
                      thermal_energy_sum(np.ascontiguousarray(rho), w, sim.eos) * dv,
                      float((wr * (x * uy - y * ux)).sum()) * dv,
                      float(rho.sum()) * dv * (2.0 if sim.mirror else 1.0)])
    local = np.array(parts)
    total = np.zeros_like(local)
    dist.comm.Allreduce(local, total, op=dist.MPI.SUM)
    out = {"rho_max": dist.max(rmax)}
    for i, key in enumerate(keys):
        out[key] = float(sum(total[k, i] for k in range(len(sim.levels))))
    for k in range(len(sim.levels)):
        out[f"mass_level_{k}"] = float(total[k, 5])
    out["rho_cen"] = centre_density(sim)
    return out


def centre_density(sim) -> float:
    """grid.diagnostics.centre_density of the finest level over all ranks."""
    lev = sim.levels[-1]
    lay = lev.layout
    s, c = 0.0, 0
    sl = []
    for ax in range(3):
        i0 = int(round(-lev.geometry.origin[ax] / lev.dx))
        a, b = (0, 1) if (sim.mirror and ax == 2) else (i0 - 1, i0 + 1)
        a, b = max(a, lay.lo[ax]), min(b, lay.hi[ax])
        sl.append(slice(a - lay.lo[ax], b - lay.lo[ax]) if b > a else None)
    if all(x is not None for x in sl):
        block = lev.active("rho")[tuple(sl)]
        s, c = float(block.sum()), int(block.size)
    both = np.array([s, float(c)])
    sim.dist.comm.Allreduce(sim.dist.MPI.IN_PLACE, both, op=sim.dist.MPI.SUM)
    return float(both[0] / both[1])


def gathered_levels(sim) -> list[Level] | None:
    """The whole levels on rank 0 (plain arrays, single-rank layout); None elsewhere."""
    out = []
    for k, lev in enumerate(sim.levels):
        arrays = sim.dist.whole_ghosted(k, sim.FIELDS)
        if sim.dist.rank != 0:
            continue
        out.append(Level(lev.geometry, **arrays, ng=lev.ng, ratio=lev.ratio,
                         corner=lev.corner, start=lev.start))
    return out if sim.dist.rank == 0 else None
