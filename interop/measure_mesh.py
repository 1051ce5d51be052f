"""A peer's mesh measured with sphgrid's grid definitions, and written in its layout.

The definitions are those of :func:`grid.diagnostics.hierarchy_diagnostics`,
applied to leaf meshblocks (which cover every cell of the domain once, so each
cell has weight 1): rho_max the largest cell density, mass / e_kin / e_therm /
l_z the volume sums of rho, rho v^2 / 2, rho u(rho) (``cases.eos``) and
rho (x v_y - y v_x) with cell-centred velocities, e_grav = 1/2 sum rho phi dV
with the peer's own potential (when the file has one; NaN otherwise), and
rho_cen the mean density of the eight finest cells that touch the origin.

The snapshot is sphgrid's grid layout (:mod:`grid.snapshot`): one box per
refinement level, ``level_NN`` with origin, dx, shape, ``rho``, face velocities
``vx`` (nx+1, ny, nz) ... and ``phi``.  A level's box is the bounding box of the
blocks at that level or finer; its cells take the finest data available: the
block average (mass-weighted velocities) of finer blocks, the level's own
blocks, and, where neither covers the box (adaptive meshes), the coarser value
repeated.  Face velocities are the means of the two adjacent cell-centred
values (the edge cell's value on the box faces).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from cases.eos import eos_params, internal_energy
from cases.spec import CaseSpec

from .backends import MeshBlock, MeshSnapshot


@dataclass
class MeshState:
    """A measured mesh snapshot: the snapshot, the case, and the potential per block."""

    spec: CaseSpec
    snap: MeshSnapshot


def measure(spec: CaseSpec, snap: MeshSnapshot) -> MeshState:
    """Nothing to solve: the mesh values are the peer's; kept with the case."""
    return MeshState(spec, snap)


def _e_therm(rho: np.ndarray, eos: np.ndarray) -> float:
    u = np.vectorize(lambda r: internal_energy(float(r), eos))(rho.ravel())
    return float((rho.ravel() * u).sum())


def centre_density(blocks: list[MeshBlock]) -> float:
    """Mean density of the 8 cells touching the origin, each from the finest block there."""
    vals = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            for sz in (-1, 1):
                best = None
                for b in blocks:
                    n = np.array(b.rho.shape)
                    pt = np.array([sx, sy, sz]) * 0.25 * b.dx
                    idx = np.floor((pt - b.lower) / b.dx).astype(int)
                    if np.all(idx >= 0) and np.all(idx < n) and (
                            best is None or b.level > best[0]):
                        best = (b.level, float(b.rho[tuple(idx)]))
                if best is not None:
                    vals.append(best[1])
    return float(np.mean(vals)) if vals else float("nan")


def series_row(state: MeshState) -> dict[str, float]:
    """rho_max, rho_cen, mass, e_kin, e_grav, e_therm, l_z (cgs) of the leaf blocks."""
    eos = eos_params(state.spec)
    out = {"rho_max": 0.0, "mass": 0.0, "e_kin": 0.0, "e_grav": 0.0, "e_therm": 0.0,
           "l_z": 0.0}
    has_phi = all(b.phi is not None for b in state.snap.blocks)
    for b in state.snap.blocks:
        dv = b.dx**3
        n = b.rho.shape
        x = b.lower[0] + (np.arange(n[0]) + 0.5)[:, None, None] * b.dx
        y = b.lower[1] + (np.arange(n[1]) + 0.5)[None, :, None] * b.dx
        rho = b.rho
        v = b.mom / rho
        out["rho_max"] = max(out["rho_max"], float(rho.max()))
        out["mass"] += float(rho.sum()) * dv
        out["e_kin"] += 0.5 * float((rho * (v * v).sum(axis=0)).sum()) * dv
        if has_phi:
            out["e_grav"] += 0.5 * float((rho * b.phi).sum()) * dv
        out["e_therm"] += _e_therm(rho, eos) * dv
        out["l_z"] += float((rho * (x * v[1] - y * v[0])).sum()) * dv
    if not has_phi:
        out["e_grav"] = float("nan")
    out["rho_cen"] = centre_density(state.snap.blocks)
    levels = sorted({b.level for b in state.snap.blocks})
    for k in levels:
        out[f"mass_level_{k}"] = float(sum(b.rho.sum() * b.dx**3 for b in state.snap.blocks
                                           if b.level == k))
    return out


def series_attrs(state: MeshState) -> dict[str, Any]:
    """Mesh description of the imported run."""
    p = state.snap.provenance
    return {k: p[k] for k in ("n_blocks", "max_level") if k in p}


def _level_box(blocks: list[MeshBlock], level: int, dx: float):
    """Lower corner and shape of the bounding box of blocks at ``level`` or finer."""
    fine = [b for b in blocks if b.level >= level]
    lo = np.min([b.lower for b in fine], axis=0)
    hi = np.max([b.lower + np.array(b.rho.shape) * b.dx for b in fine], axis=0)
    shape = np.rint((hi - lo) / dx).astype(int)
    return lo, shape


def _resample(arr: np.ndarray, factor: int) -> np.ndarray:
    """Block mean (factor > 0) or repetition (factor < 0) along all three axes."""
    if factor > 1:
        n = np.array(arr.shape) // factor
        return arr.reshape(n[0], factor, n[1], factor, n[2], factor).mean(axis=(1, 3, 5))
    if factor < -1:
        f = -factor
        return arr.repeat(f, 0).repeat(f, 1).repeat(f, 2)
    return arr


def level_boxes(blocks: list[MeshBlock]) -> list[dict[str, np.ndarray]]:
    """One box per level: origin, dx, rho, cell-centred momentum density and phi."""
    out = []
    levels = sorted({b.level for b in blocks})
    root = min(levels)
    dx0 = next(b.dx for b in blocks if b.level == root) * 2.0**root
    for lev in range(root, max(levels) + 1):
        dx = dx0 / 2.0**lev
        lo, shape = _level_box(blocks, lev, dx)
        rho = np.zeros(shape)
        mom = np.zeros((3, *shape))
        phi = np.zeros(shape)
        for b in sorted(blocks, key=lambda b: b.level):  # coarse first: finer data wins
            f = 2 ** (b.level - lev) if b.level >= lev else -(2 ** (lev - b.level))
            bl = np.rint((b.lower - lo) / dx).astype(int)
            size = np.array(b.rho.shape)
            ext = size // f if f > 0 else size * (-f)
            s0, s1 = np.maximum(bl, 0), np.minimum(bl + ext, shape)
            if np.any(s1 <= s0):
                continue
            r = _resample(b.rho, f)
            m = np.stack([_resample(c, f) for c in b.mom])
            p = _resample(b.phi, f) if b.phi is not None else np.zeros_like(r)
            src = tuple(slice(a - c, bb - c) for a, bb, c in zip(s0, s1, bl))
            dst = tuple(slice(a, bb) for a, bb in zip(s0, s1))
            rho[dst] = r[src]
            mom[(slice(None), *dst)] = m[(slice(None), *src)]
            phi[dst] = p[src]
        out.append({"origin": lo, "dx": dx, "rho": rho, "mom": mom, "phi": phi,
                    "refinement": 1 if lev == root else 2})
    return out


def _faces(v: np.ndarray, axis: int) -> np.ndarray:
    """Face values along ``axis`` from cell-centred ``v``: means inside, edge values outside."""
    inner = 0.5 * (np.take(v, range(v.shape[axis] - 1), axis)
                   + np.take(v, range(1, v.shape[axis]), axis))
    first = np.take(v, [0], axis)
    last = np.take(v, [v.shape[axis] - 1], axis)
    return np.concatenate([first, inner, last], axis=axis)


def write(state: MeshState, path: str | Path, attrs: dict[str, Any]) -> None:
    """sphgrid's grid snapshot (one box per level) of the measured mesh (atomic rename)."""
    write_boxes(level_boxes(state.snap.blocks), state.snap.t, path, attrs)


def write_boxes(boxes: list[dict[str, Any]], t: float, path: str | Path,
                attrs: dict[str, Any]) -> None:
    """sphgrid's grid snapshot of level boxes (as :func:`level_boxes` gives them) at time
    ``t`` [s], written to a temporary name and renamed."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with h5py.File(tmp, "w") as f:
        for k, v in attrs.items():
            f.attrs[k] = v
        f.attrs["t"] = t
        f.attrs["levels"] = len(boxes)
        for k, box in enumerate(boxes):
            g = f.create_group(f"level_{k:02d}")
            g.attrs["origin"] = box["origin"]
            g.attrs["dx"] = box["dx"]
            g.attrs["shape"] = np.array(box["rho"].shape)
            g.attrs["refinement"] = box["refinement"]
            g.create_dataset("rho", data=box["rho"])
            with np.errstate(invalid="ignore", divide="ignore"):
                vel = np.where(box["rho"] > 0, box["mom"] / box["rho"], 0.0)
            for ax, name in enumerate(("vx", "vy", "vz")):
                g.create_dataset(name, data=_faces(vel[ax], ax))
            g.create_dataset("phi", data=box["phi"])
    tmp.replace(path)
