"""Leaf cells of any mesh (octree or patches) measured with sphgrid's grid definitions.

The same definitions as :mod:`interop.measure_mesh`, vectorised over single
leaf cells instead of meshblocks (an octree such as RAMSES's has no blocks
whose cells are all leaves): every cell of the domain appears once, so rho_max
is the largest cell density, mass / e_kin / e_therm / l_z the volume sums of
rho, rho v^2 / 2, rho u(rho) and rho (x v_y - y v_x) with cell-centred
velocities, e_grav = 1/2 sum rho phi dV with the peer's potential (NaN
without one), and rho_cen the mean density of the eight finest cells that
touch the origin (in each octant, of the cells containing the point a quarter
of their own width from the origin, the finest).

The snapshot is sphgrid's grid layout (:func:`interop.measure_mesh.write_boxes`):
one box per level, the bounding box of the cells at that level or finer, each
box cell holding the finest data there: the mass-weighted average of finer
leaves, the level's own leaf, or the coarser leaf that covers it, repeated.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cases.eos import eos_params, internal_energy
from cases.spec import CaseSpec

from .measure_mesh import write_boxes


@dataclass
class CellSnapshot:
    """Leaf cells of one snapshot (cgs, origin at the cloud centre).

    Attributes
    ----------
    t : float
        Time [s].
    centre : (N, 3) float64
        Cell centres [cm].
    level : (N,) int64
        Refinement level, 0 for the coarsest cells; cell width ``dx0 / 2**level``.
    dx0 : float
        Width of a level-0 cell [cm].
    rho : (N,) float64
        Density [g/cm^3].
    mom : (N, 3) float64
        Momentum density [g/(cm^2 s)].
    phi : (N,) float64 or None
        Gravitational potential [erg/g] when the file has it.
    provenance : dict
        What the file says.
    """

    t: float
    centre: np.ndarray
    level: np.ndarray
    dx0: float
    rho: np.ndarray
    mom: np.ndarray
    phi: np.ndarray | None = None
    provenance: dict[str, Any] = field(default_factory=dict)

    @property
    def dx(self) -> np.ndarray:
        """Cell widths [cm], shape (N,)."""
        return self.dx0 / 2.0 ** self.level


@dataclass
class CellState:
    """A measured cell snapshot and its case."""

    spec: CaseSpec
    snap: CellSnapshot


def measure(spec: CaseSpec, snap: CellSnapshot) -> CellState:
    """Nothing to solve: the cell values are the peer's."""
    return CellState(spec, snap)


def centre_density(snap: CellSnapshot) -> float:
    """Mean density of the 8 finest cells touching the origin (NaN if none)."""
    half = 0.5 * snap.dx
    vals = []
    for s in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T:
        pt = s[None, :] * 0.25 * snap.dx[:, None]
        inside = np.all(np.abs(pt - snap.centre) < half[:, None], axis=1)
        if inside.any():
            idx = np.flatnonzero(inside)
            vals.append(float(snap.rho[idx[np.argmax(snap.level[idx])]]))
    return float(np.mean(vals)) if vals else float("nan")


def series_row(state: CellState) -> dict[str, float]:
    """rho_max, rho_cen, mass, e_kin, e_grav, e_therm, l_z (cgs) of the leaf cells."""
    s = state.snap
    eos = eos_params(state.spec)
    dv = s.dx**3
    v = s.mom / s.rho[:, None]
    u = np.vectorize(lambda r: internal_energy(float(r), eos))(s.rho)
    row = {"rho_max": float(s.rho.max()), "mass": float((s.rho * dv).sum()),
           "e_kin": 0.5 * float((s.rho * (v * v).sum(axis=1) * dv).sum()),
           "e_grav": (0.5 * float((s.rho * s.phi * dv).sum()) if s.phi is not None
                      else float("nan")),
           "e_therm": float((s.rho * u * dv).sum()),
           "l_z": float((s.rho * (s.centre[:, 0] * v[:, 1] - s.centre[:, 1] * v[:, 0])
                         * dv).sum()),
           "rho_cen": centre_density(s)}
    for k in np.unique(s.level):
        sel = s.level == k
        row[f"mass_level_{int(k)}"] = float((s.rho[sel] * dv[sel]).sum())
    return row


def series_attrs(state: CellState) -> dict[str, Any]:
    """Mesh description of the imported run."""
    p = state.snap.provenance
    return {k: p[k] for k in ("n_cells", "max_level") if k in p}


def level_boxes(snap: CellSnapshot) -> list[dict[str, Any]]:
    """One box per level: origin, dx, rho, cell-centred momentum density and phi."""
    dx_all = snap.dx
    lo_all = snap.centre - 0.5 * dx_all[:, None]
    hi_all = snap.centre + 0.5 * dx_all[:, None]
    phi = snap.phi if snap.phi is not None else np.zeros_like(snap.rho)
    out = []
    for lev in range(int(snap.level.max()) + 1):
        dx = snap.dx0 / 2.0**lev
        fine = snap.level >= lev
        lo = lo_all[fine].min(axis=0)
        shape = np.rint((hi_all[fine].max(axis=0) - lo) / dx).astype(int)
        ncell = int(np.prod(shape))
        mass = np.zeros(ncell)
        mom = np.zeros((3, ncell))
        pot = np.zeros(ncell)
        # leaves at this level or finer: their mass, momentum and mass-weighted
        # potential go into the box cell that contains their centre
        idx = np.floor((snap.centre[fine] - lo) / dx).astype(int)
        flat = np.ravel_multi_index(idx.T, shape)
        m = snap.rho[fine] * dx_all[fine] ** 3
        np.add.at(mass, flat, m)
        for a in range(3):
            np.add.at(mom[a], flat, snap.mom[fine, a] * dx_all[fine] ** 3)
        np.add.at(pot, flat, phi[fine] * m)
        rho = mass / dx**3
        mom /= dx**3
        with np.errstate(invalid="ignore", divide="ignore"):
            pot = np.where(mass > 0, pot / np.where(mass > 0, mass, 1.0), 0.0)
        # coarser leaves: their value repeated over the box cells they cover
        for k in range(lev):
            sel = np.flatnonzero(snap.level == k)
            f = 2 ** (lev - k)
            first = np.rint((lo_all[sel] - lo) / dx).astype(int)
            offs = np.array(np.meshgrid(*[np.arange(f)] * 3, indexing="ij")).reshape(3, -1).T
            cells = first[:, None, :] + offs[None, :, :]
            ok = np.all((cells >= 0) & (cells < shape), axis=2)
            ci, oi = np.nonzero(ok)
            if ci.size == 0:
                continue
            flat = np.ravel_multi_index(cells[ci, oi].T, shape)
            rho[flat] = snap.rho[sel][ci]
            mom[:, flat] = snap.mom[sel][ci].T
            pot[flat] = phi[sel][ci]
        out.append({"origin": lo, "dx": dx, "rho": rho.reshape(shape),
                    "mom": mom.reshape(3, *shape), "phi": pot.reshape(shape),
                    "refinement": 1 if lev == 0 else 2})
    return out


def write(state: CellState, path, attrs: dict[str, Any]) -> None:
    """sphgrid's grid snapshot (one box per level) of the measured cells."""
    write_boxes(level_boxes(state.snap), state.snap.t, path, attrs)
