"""sphgrid snapshots as ready yt datasets (optional extra: ``pip install sphgrid[yt]``).

``yt.load`` on an SPH snapshot would pick yt's GADGET frontend, which assumes
GADGET's default units (kpc, 1e10 M_sun, km/s), a periodic box [0, BoxSize]
and that ``SmoothingLength`` is the kernel's support radius; sphgrid's files
are cgs, centred on the origin, non-periodic, and store h (support 2h).  And
yt has no reader for the grid snapshots.  :func:`yt_dataset` builds the yt
dataset in memory from sphgrid's own readers instead:

- SPH: ``yt.load_particles`` with particle type ``io`` (yt's SPH type), cgs
  units, positions, velocities, masses, density and ``smoothing_length = 2 h``
  (yt's cubic-spline kernel vanishes at its smoothing length, as GADGET's), a
  non-periodic box centred on the origin that holds every particle's kernel,
  and ``use_sph_normalization = False`` so that yt's interpolated density is
  sphgrid's kernel sum (``rho_cen`` is exactly yt's value at the origin);
- grid: ``yt.load_amr_grids`` with one grid per level and ``refine_by = 2``;
  a first subgrid 4x finer than its parent (sphgrid's ``grid.first_refinement``
  = 4) gets a filler level between them, 2x finer than the parent over the
  child's region, holding the child's 2^3-cell averages (mass-conserving), so
  every level is 2x finer than the one below.  With ``grid.mirror_z`` the stored
  half (z >= 0) is mirrored to the full box.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from grid.snapshot import GridSnapshots, read_levels
from sph.snapshot import SphSnapshots, read_particles

from .errors import PeerFileError


def _yt():
    try:
        import yt
    except ImportError as exc:  # the optional extra is not installed
        raise ImportError("yt is not installed: pip install 'sphgrid[yt]'") from exc
    return yt


def _time(path) -> float:
    """The snapshot's time [s] from whichever of the two formats it is."""
    fmt = SphSnapshots() if SphSnapshots().can_open(path) else GridSnapshots()
    return fmt.time(path)


def yt_dataset(path: str | Path):
    """A yt dataset (cgs, origin-centred, non-periodic) of any sphgrid snapshot."""
    if SphSnapshots().can_open(path):
        return sph_dataset(path)
    if GridSnapshots().can_open(path):
        return grid_dataset(path)
    raise PeerFileError(f"{path}: neither an SPH nor a grid snapshot of sphgrid")


def sph_dataset(path: str | Path):
    """yt particle (SPH) dataset of an SPH snapshot; ``("gas", "density")`` etc. work."""
    yt = _yt()
    p = read_particles(path)
    pos, h = p["pos"], p["h"]
    half = float(np.max(np.abs(pos) + 2.0 * h[:, None])) * 1.001
    data = {("io", f"particle_position_{a}"): pos[:, k] for k, a in enumerate("xyz")}
    data.update({("io", f"particle_velocity_{a}"): p["vel"][:, k] for k, a in enumerate("xyz")})
    data[("io", "particle_mass")] = p["mass"]
    data[("io", "density")] = p["rho"]
    data[("io", "smoothing_length")] = 2.0 * h
    ds = yt.load_particles(data, length_unit=1.0, mass_unit=1.0, time_unit=1.0,
                             velocity_unit=1.0, bbox=np.array([[-half, half]] * 3),
                           sim_time=_time(path), periodicity=(False,) * 3,
                           dataset_name=Path(path).stem)
    # sphgrid's density is the plain kernel sum sum_j m_j W(r, h_j), not yt's default
    # normalised interpolation sum_j m_j W / sum_j (m_j / rho_j) W
    ds.use_sph_normalization = False
    return ds


def _mirrored(levels: list[dict]) -> list[dict]:
    """Levels of a z >= 0 (mirror_z) snapshot extended to the full box."""
    out = []
    for lev in levels:
        new = dict(lev)
        for k in ("rho", "vx", "vy", "vz"):
            a = lev[k]
            b = -a[:, :, ::-1] if k == "vz" else a[:, :, ::-1]
            new[k] = np.concatenate([b, a], axis=2)
        new["origin"] = lev["origin"] - np.array([0.0, 0.0, lev["rho"].shape[2] * lev["dx"]])
        out.append(new)
    return out


def _ratio2_levels(levels: list[dict]) -> list[dict]:
    """Insert filler levels so that each level is 2x finer than the one below."""
    out = [levels[0]]
    for lev in levels[1:]:
        ratio = int(round(out[-1]["dx"] / lev["dx"]))
        while ratio > 2:
            f = ratio // 2
            n = np.array(lev["rho"].shape) // f
            if np.any(n * f != lev["rho"].shape):
                raise ValueError("a level's cells do not divide into its filler level's")
            rho = lev["rho"].reshape(n[0], f, n[1], f, n[2], f)
            mass = rho.sum(axis=(1, 3, 5))
            filler = {"origin": lev["origin"], "dx": lev["dx"] * f, "rho": mass / f**3}
            for k in ("vx", "vy", "vz"):
                mom = (rho * lev[k].reshape(rho.shape)).sum(axis=(1, 3, 5))
                filler[k] = np.where(mass > 0, mom / np.where(mass > 0, mass, 1.0), 0.0)
            out.append(filler)
            ratio = f
        out.append(lev)
    return out


def grid_dataset(path: str | Path):
    """yt AMR dataset of a grid snapshot (``("gas", "density")``, velocities, cgs)."""
    yt = _yt()
    levels = read_levels(path)
    with h5py.File(path, "r") as f:
        mirror = bool(f.attrs.get("mirror_z", False))
    if mirror:
        levels = _mirrored(levels)
    levels = _ratio2_levels(levels)
    base = levels[0]
    lo = base["origin"]
    hi = lo + np.array(base["rho"].shape) * base["dx"]
    grids = []
    for k, lev in enumerate(levels):
        n = np.array(lev["rho"].shape)
        g = {"left_edge": lev["origin"], "right_edge": lev["origin"] + n * lev["dx"],
             "level": k, "dimensions": n,
             ("gas", "density"): (lev["rho"], "g/cm**3")}
        for a, key in zip("xyz", ("vx", "vy", "vz")):
            g[("gas", f"velocity_{a}")] = (lev[key], "cm/s")
        grids.append(g)
    return yt.load_amr_grids(grids, base["rho"].shape, bbox=np.column_stack([lo, hi]),
                             sim_time=_time(path), length_unit=1.0, mass_unit=1.0,
                             time_unit=1.0, velocity_unit=1.0, periodicity=(False,) * 3,
                             refine_by=2, dataset_name=Path(path).stem)
