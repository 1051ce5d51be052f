"""The level container: one nested level's fields with ghost zones and its place in the tree.

All fields are cell-shaped float64 arrays of shape ``geometry.shape + 2 * ng`` (ZEUS
convention: ``vx[i, j, k]`` is on the lower x-face of cell ``i``); the active cells are
``ng .. ng + n - 1`` along each axis.  Scratch arrays of the transport and source steps
are shared between levels of equal shape (:class:`ScratchPool`).

Storage: plain numpy arrays, or (``storage="dmda"``) views of PETSc DMDA local vectors
(:class:`DMDAFields`: one 3-D DMDA per level, stencil width ``ng``, box stencil, boundary
type ghosted or periodic), whose ghosts are exchanged with ``globalToLocal`` before the
boundary kernels fill the physical and coarse-fine ghosts.  The kernels see the same
arrays either way.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from cases.geometry import LevelGeometry

from .transport_kernels import copy_field

#: Ghost layers: the van Leer flux of the outermost updated ghost cell reaches 3 cells out.
NG = 3

#: Environment variable: "1" runs the distributed code path (grid.distributed) on one
#: rank too, so that it can be checked against the single-rank step.
FORCE_DISTRIBUTED = "SPHGRID_GRID_DISTRIBUTED"

#: Field name -> axis along which it is face-centred (-1: cell-centred).
STAGGER = {"rho": -1, "vx": 0, "vy": 1, "vz": 2, "phi": -1}
VELOCITIES = ("vx", "vy", "vz")


class ScratchPool:
    """Scratch arrays keyed by shape, so equal-shaped levels share them."""

    NAMES = ("rho_new", "flux", "mflux", "p", "qx", "qy", "qz")

    def __init__(self):
        self._sets: dict[tuple[int, ...], dict[str, np.ndarray]] = {}

    def get(self, shape: tuple[int, ...]) -> dict[str, np.ndarray]:
        """The scratch set for arrays of ``shape`` (allocated on first use)."""
        if shape not in self._sets:
            self._sets[shape] = {n: np.zeros(shape) for n in self.NAMES}
        return self._sets[shape]


@dataclass
class Level:
    """One level: geometry, ghosted fields and the link to its parent.

    ``corner`` is the parent cell coordinate (parent index units, ghosts included) of this
    level's lower corner and ``start`` the parent index of the first parent cell it covers;
    both are None for the base.
    """

    geometry: LevelGeometry
    rho: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    vz: np.ndarray
    phi: np.ndarray
    ng: int = NG
    ratio: int = 1
    corner: np.ndarray | None = None
    start: np.ndarray | None = None
    scratch: dict[str, np.ndarray] = field(default_factory=dict)
    store: DMDAFields | None = None
    #: the owned box of this rank when the level is spread over several (grid.distributed)
    layout: object | None = None

    def commit_density(self, rho_new: np.ndarray) -> np.ndarray:
        """Make ``rho_new`` the density; returns the array now free for scratch use.

        Plain arrays are swapped; a DMDA-held density is copied into its vector.
        """
        if self.store is None:
            old, self.rho = self.rho, rho_new
            return old
        copy_field(self.rho, rho_new)
        return rho_new

    def exchange(self, name: str) -> None:
        """DMDA ghost exchange of ``name`` (no-op for plain arrays)."""
        if self.store is not None:
            self.store.exchange(name)

    @property
    def n(self) -> tuple[int, int, int]:
        """Active cells per axis (of this rank's block when the level is distributed)."""
        return self.geometry.shape if self.layout is None else self.layout.shape

    @property
    def dx(self) -> float:
        """Cell size [cm]."""
        return self.geometry.dx

    @property
    def cells(self) -> int:
        """Number of active cells."""
        return self.geometry.cells

    def active(self, name: str) -> np.ndarray:
        """A view of the active cells of field ``name``, shape geometry.shape."""
        g = self.ng
        nx, ny, nz = self.n
        return getattr(self, name)[g:g + nx, g:g + ny, g:g + nz]

    def covered(self) -> tuple[list[int], list[int]]:
        """Half-open range (lo, hi) of the parent cells under this finer level, in the
        parent's ghosted indices (a level on one rank)."""
        lo = [int(s) for s in self.start]
        return lo, [s + m // self.ratio for s, m in zip(lo, self.n)]

    def bounds(self, grow: int = 0, extra_upper: tuple[int, int, int] = (0, 0, 0)):
        """Half-open index range ``(lo, hi)`` of the active cells grown by ``grow`` cells."""
        g = self.ng
        lo = np.full(3, g - grow, dtype=np.int64)
        hi = np.array([g + n + grow + e for n, e in zip(self.n, extra_upper)], dtype=np.int64)
        return lo, hi


class DMDAFields:
    """The fields of one level held in DMDA local vectors (petsc4py).

    The DMDA is created with sizes (nz, ny, nx) so that its natural ordering (first index
    fastest) is the C order of the (nx, ny, nz) arrays; on one rank the local vector is
    the whole ghosted block and :meth:`array` is a reshaped view of it.
    """

    def __init__(self, shape: tuple[int, int, int], ng: int, periodic=(False, False, False),
                 names=tuple(STAGGER), unit: int = 1):
        from petsc4py import PETSc

        bt = PETSc.DM.BoundaryType
        kinds = tuple(bt.PERIODIC if periodic[a] else bt.GHOSTED for a in (2, 1, 0))
        comm = PETSc.COMM_WORLD
        ownership = None
        if comm.getSize() > 1:
            ownership = _ownership(shape, kinds, ng, unit, comm)
        self.da = PETSc.DMDA().create(dim=3, dof=1, sizes=tuple(reversed(shape)),
                                      boundary_type=kinds, stencil_width=ng,
                                      stencil_type=PETSc.DMDA.StencilType.BOX,
                                      ownership_ranges=ownership, comm=comm)
        self.layout = None
        local = tuple(shape)
        if comm.getSize() > 1 or os.environ.get(FORCE_DISTRIBUTED) == "1":
            from .layout import layout_of

            self.layout = layout_of(self.da, shape, ng)
            local = self.layout.shape
        self.shape = tuple(n + 2 * ng for n in local)
        self.local = {name: self.da.createLocalVec() for name in names}
        self.glob = self.da.createGlobalVec()
        self.arrays = {name: vec.getArray().reshape(self.shape) for name, vec in self.local.items()}
        # one rank and no periodic axis: the DMDA has no ghost to deliver, skip the copies
        self.needs_exchange = self.da.getComm().getSize() > 1 or any(periodic)
        if any(a.size != np.prod(self.shape) for a in self.arrays.values()):
            raise RuntimeError("the DMDA local block is not the owned block with its ghosts")

    def exchange(self, name: str) -> None:
        """Refresh the DMDA ghosts of ``name`` (neighbour ranks, periodic wrap)."""
        if not self.needs_exchange:
            return
        vec = self.local[name]
        self.da.localToGlobal(vec, self.glob)
        self.da.globalToLocal(self.glob, vec)


def _ownership(shape, kinds, ng: int, unit: int, comm):
    """DMDA ownership ranges (DMDA axis order) with PETSc's split of the ranks over the
    axes and every range a multiple of ``unit`` (grid.distributed.balanced_ranges)."""
    from petsc4py import PETSc

    from .layout import balanced_ranges

    probe = PETSc.DMDA().create(dim=3, dof=1, sizes=tuple(reversed(shape)),
                                boundary_type=kinds, stencil_width=ng,
                                stencil_type=PETSc.DMDA.StencilType.BOX, comm=comm)
    procs = probe.getProcSizes()  # (z, y, x) in our naming
    probe.destroy()
    return tuple(balanced_ranges(int(shape[2 - d]), int(procs[d]), unit) for d in range(3))


def _ghosted(active: np.ndarray, ng: int) -> np.ndarray:
    out = np.zeros(tuple(s + 2 * ng for s in active.shape))
    out[ng:-ng, ng:-ng, ng:-ng] = active
    return out


def level_from_arrays(geo: LevelGeometry, rho: np.ndarray, vx: np.ndarray, vy: np.ndarray,
                      vz: np.ndarray, pool: ScratchPool, parent: Level | None = None,
                      storage: str = "numpy", periodic=(False, False, False)) -> Level:
    """A :class:`Level` from active arrays: rho (nx,ny,nz), vx (nx+1,ny,nz), ... (cgs).

    The face velocities may also be given cell-shaped (lower faces only); the upper
    boundary faces are then set by the boundary conditions.  ``storage`` is "numpy" or
    "dmda" (:class:`DMDAFields`; ``periodic`` per axis sets its boundary type).
    """
    ng = NG
    shape = geo.shape
    if rho.shape != shape:
        raise ValueError(f"rho has shape {rho.shape}, expected {shape}")
    if not np.all(np.isfinite(rho)) or np.any(rho <= 0):
        raise ValueError("rho must be finite and positive")
    fields_ = {"rho": _ghosted(np.asarray(rho, dtype=np.float64), ng)}
    for ax, (name, v) in enumerate(zip(VELOCITIES, (vx, vy, vz))):
        v = np.asarray(v, dtype=np.float64)
        want = list(shape)
        want[ax] += 1
        if v.shape == tuple(want):
            sl = [slice(None)] * 3
            sl[ax] = slice(0, shape[ax])
            v = v[tuple(sl)]
        elif v.shape != shape:
            raise ValueError(f"{name} has shape {v.shape}, expected {tuple(want)} or {shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite")
        fields_[name] = _ghosted(v, ng)
    fields_["phi"] = np.zeros_like(fields_["rho"])
    store = None
    if storage == "dmda":
        unit = 1 if parent is None else int(round(parent.geometry.dx / geo.dx))
        store = DMDAFields(shape, ng, periodic, unit=unit)
        lay = store.layout
        for name, arr in fields_.items():
            if lay is not None:  # this rank's block of the whole ghosted array
                arr = arr[tuple(slice(a, b + 2 * ng) for a, b in zip(lay.lo, lay.hi))]
            store.arrays[name][...] = arr
        fields_ = dict(store.arrays)
    elif storage != "numpy":
        raise ValueError(f"storage = {storage!r}: numpy | dmda")
    level = Level(geo, **fields_, scratch=pool.get(fields_["rho"].shape), store=store,
                  layout=None if store is None else store.layout)
    if parent is not None:
        pg = parent.geometry
        ratio = int(round(pg.dx / geo.dx))
        corner = np.array([(geo.origin[a] - pg.origin[a]) / pg.dx + parent.ng for a in range(3)])
        start = np.array([int(round(c)) for c in corner], dtype=np.int64)
        if np.any(np.abs(corner - start) > 1e-9) or any(s % ratio for s in shape):
            raise ValueError(f"level {geo.index} does not lie on its parent's cell faces")
        level.ratio, level.corner, level.start = ratio, corner, start
    return level


def levels_from_fields(level_fields, pool: ScratchPool | None = None,
                       storage: str = "numpy") -> list[Level]:
    """Levels (base first, each the parent of the next) from cases.ic_grid LevelFields."""
    pool = pool or ScratchPool()
    out: list[Level] = []
    for lf in level_fields:
        out.append(level_from_arrays(lf.geometry, lf.rho, lf.vx, lf.vy, lf.vz, pool,
                                     parent=out[-1] if out else None, storage=storage))
    return out


def default_storage() -> str:
    """"dmda" when petsc4py is importable, else "numpy"."""
    try:
        import petsc4py  # noqa: F401
    except ImportError:
        return "numpy"
    return "dmda"
