"""HDF5 snapshots of the grid hierarchy and their reader.

Layout: root attributes (case, solver, resolution, t [s], units, ...), one group per
level ``level_00``, ``level_01``, ... with attributes origin [cm] (3,), dx [cm], shape (3,)
and datasets rho [g/cm^3], vx, vy, vz [cm/s] (face values, staggered: vx (nx+1, ny, nz)
etc.) and phi [erg/g], all cgs; in runs with sinks a group ``Sinks`` with Coordinates
(S, 3) cm, Velocities (S, 3) cm/s, Masses (S,) g, Spin (S, 3) g cm^2/s, FormationTime
(S,) s and ParticleIDs (S,) (the sink ids of series.nc), as in the SPH snapshots.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np

from cases.solver import SnapshotFormat
from cases.window import Window

from .levels import Level


def _face_array(lev: Level, name: str, axis: int) -> np.ndarray:
    g = lev.ng
    n = list(lev.n)
    sl = [slice(g, g + m) for m in n]
    sl[axis] = slice(g, g + n[axis] + 1)
    return np.ascontiguousarray(getattr(lev, name)[tuple(sl)])


#: Datasets of the ``Sinks`` group (runs with sinks; the names and units of sph/snapshot.py).
SINK_UNITS = {"Coordinates": "cm", "Velocities": "cm/s", "Masses": "g",
              "Spin": "g cm^2/s", "FormationTime": "s", "ParticleIDs": "1"}


def write_snapshot(path: str | Path, levels: list[Level], attrs: dict[str, Any],
                   sinks=None) -> None:
    """Write every level's fields to ``path`` (written to a temporary name, then renamed);
    ``sinks`` (a cases.sinks.SinkState, runs with sinks) as the group ``Sinks``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with h5py.File(tmp, "w") as f:
        for k, v in attrs.items():
            f.attrs[k] = v
        f.attrs["levels"] = len(levels)
        for k, lev in enumerate(levels):
            grp = f.create_group(f"level_{k:02d}")
            grp.attrs["origin"] = np.array(lev.geometry.origin)
            grp.attrs["dx"] = lev.dx
            grp.attrs["shape"] = np.array(lev.n)
            grp.attrs["refinement"] = lev.geometry.refinement
            grp.create_dataset("rho", data=np.ascontiguousarray(lev.active("rho")))
            for ax, name in enumerate(("vx", "vy", "vz")):
                grp.create_dataset(name, data=_face_array(lev, name, ax))
            grp.create_dataset("phi", data=np.ascontiguousarray(lev.active("phi")))
        if sinks is not None:
            grp = f.create_group("Sinks")
            data = {"Coordinates": sinks.pos, "Velocities": sinks.vel, "Masses": sinks.mass,
                    "Spin": sinks.spin, "FormationTime": sinks.t_form,
                    "ParticleIDs": sinks.ids}
            for name, arr in data.items():
                grp.create_dataset(name, data=arr).attrs["units"] = SINK_UNITS[name]
    tmp.replace(path)


def read_sinks(path: str | Path) -> dict[str, np.ndarray]:
    """The sinks of a snapshot: ids, pos [cm], vel [cm/s], mass [g] (empty without)."""
    with h5py.File(path, "r") as f:
        if "Sinks" not in f:
            return {"ids": np.zeros(0, np.int64), "pos": np.zeros((0, 3)),
                    "vel": np.zeros((0, 3)), "mass": np.zeros(0)}
        g = f["Sinks"]
        return {"ids": g["ParticleIDs"][...], "pos": g["Coordinates"][...],
                "vel": g["Velocities"][...], "mass": g["Masses"][...]}


def load_level(path: str | Path, index: int):
    """One level of a snapshot as an xarray.Dataset on cell centres x, y, z [cm].

    rho and phi as stored; vx, vy, vz averaged from the faces to the cell centres;
    the face values are kept as ``vx_face`` etc. with dimensions x_face, y_face, z_face.
    """
    import xarray as xr

    with h5py.File(path, "r") as f:
        grp = f[f"level_{index:02d}"]
        origin = np.asarray(grp.attrs["origin"], dtype=float)
        dx = float(grp.attrs["dx"])
        shape = tuple(int(s) for s in grp.attrs["shape"])
        data = {name: grp[name][...] for name in ("rho", "vx", "vy", "vz", "phi")}
        root = dict(f.attrs)
    coords = {ax: origin[a] + (np.arange(shape[a]) + 0.5) * dx for a, ax in enumerate("xyz")}
    faces = {f"{ax}_face": origin[a] + np.arange(shape[a] + 1) * dx for a, ax in enumerate("xyz")}
    dims = ("x", "y", "z")
    ds = xr.Dataset(
        {"rho": (dims, data["rho"], {"units": "g/cm^3"}),
         "phi": (dims, data["phi"], {"units": "erg/g"}),
         "vx": (dims, 0.5 * (data["vx"][:-1] + data["vx"][1:]), {"units": "cm/s"}),
         "vy": (dims, 0.5 * (data["vy"][:, :-1] + data["vy"][:, 1:]), {"units": "cm/s"}),
         "vz": (dims, 0.5 * (data["vz"][:, :, :-1] + data["vz"][:, :, 1:]), {"units": "cm/s"}),
         "vx_face": (("x_face", "y", "z"), data["vx"], {"units": "cm/s"}),
         "vy_face": (("x", "y_face", "z"), data["vy"], {"units": "cm/s"}),
         "vz_face": (("x", "y", "z_face"), data["vz"], {"units": "cm/s"})},
        coords={**coords, **faces})
    for c in list(coords) + list(faces):
        ds[c].attrs["units"] = "cm"
    ds.attrs.update({k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in root.items()})
    ds.attrs.update({"level": index, "dx": dx, "origin": origin.tolist()})
    return ds


def read_levels(path: str | Path) -> list[dict]:
    """Every level of a snapshot, coarsest first: origin (3,) [cm], dx [cm], rho
    (nx, ny, nz) [g/cm^3] and the velocities vx, vy, vz averaged from the faces to the
    cell centres [cm/s]."""
    out = []
    with h5py.File(path, "r") as f:
        names = sorted(k for k in f if k.startswith("level_"))
        for name in names:
            g = f[name]
            rho = g["rho"][...]
            lev = {"origin": np.asarray(g.attrs["origin"], dtype=float),
                   "dx": float(g.attrs["dx"]), "rho": rho}
            for ax, key in enumerate(("vx", "vy", "vz")):
                v = g[key][...] if key in g else np.zeros_like(rho)
                if v.shape[ax] == rho.shape[ax] + 1:  # face-staggered: average to centres
                    sl0 = [slice(None)] * 3
                    sl1 = [slice(None)] * 3
                    sl0[ax] = slice(0, -1)
                    sl1[ax] = slice(1, None)
                    v = 0.5 * (v[tuple(sl0)] + v[tuple(sl1)])
                lev[key] = v
            out.append(lev)
    return out


def sample_levels(levels: list[dict], points: np.ndarray, key: str = "rho") -> np.ndarray:
    """Values of ``key`` at points (M, 3) [cm] from the finest level covering each point
    (NaN outside every level)."""
    out = np.full(points.shape[0], np.nan)
    done = np.zeros(points.shape[0], dtype=bool)
    for lev in reversed(levels):  # finest first
        arr = lev[key]
        idx = np.floor((points - lev["origin"]) / lev["dx"]).astype(np.int64)
        ok = ~done & np.all(idx >= 0, axis=1) & np.all(idx < np.array(arr.shape), axis=1)
        if np.any(ok):
            i = idx[ok]
            out[ok] = arr[i[:, 0], i[:, 1], i[:, 2]]
            done |= ok
    return out


def _covered(parent: dict, child: dict) -> np.ndarray:
    """Cells of ``parent`` (bool, its shape) that lie under ``child``."""
    shape = parent["rho"].shape
    mask = np.zeros(shape, dtype=bool)
    lo = np.rint((child["origin"] - parent["origin"]) / parent["dx"]).astype(int)
    n = np.rint(np.array(child["rho"].shape) * child["dx"] / parent["dx"]).astype(int)
    sl = tuple(slice(max(lo[a], 0), min(lo[a] + n[a], shape[a])) for a in range(3))
    mask[sl] = True
    return mask


def _uncovered(levels: list[dict]) -> list[np.ndarray]:
    """Per level, the cells (bool, the level's shape) that no finer level covers."""
    out = []
    for k, lev in enumerate(levels):
        keep = np.ones(lev["rho"].shape, dtype=bool)
        if k + 1 < len(levels):
            keep &= ~_covered(lev, levels[k + 1])
        out.append(keep)
    return out


class GridSnapshots(SnapshotFormat):
    """The reader of nested-grid snapshots (this module's layout) for compare and the
    studies."""

    name = "grid-levels-hdf5"

    def can_open(self, path) -> bool:
        """An HDF5 file with groups level_00, level_01, ..."""
        try:
            with h5py.File(path, "r") as f:
                return any(k.startswith("level_") for k in f)
        except OSError:
            return False

    def time(self, path) -> float:
        """The root attribute t [s]."""
        with h5py.File(path, "r") as f:
            return float(f.attrs["t"])

    def sample(self, path, window: Window, fields=("rho",), smoothing=None):
        """Fields at the window's cell centres from the finest level covering each."""
        levels = read_levels(path)
        pts = window.points()
        return {k: sample_levels(levels, pts, k).reshape(window.cells) for k in fields}

    def guard(self, path, window: Window, attrs, spec, smoothing=None) -> np.ndarray:
        """J / eta_p with J = dx / lambda_J(rho) without heating (``grid.heating_eta``)."""
        from cases.derived import jeans_number

        levels = read_levels(path)
        for lev in levels:
            lev["J"] = jeans_number(lev["dx"], lev["rho"], spec.eos.cs)
        j = sample_levels(levels, window.points(), "J").reshape(window.cells)
        return j / spec.grid.heating_eta

    def elements(self, path) -> dict[str, np.ndarray]:
        """Every cell no finer level covers: centre, mass rho dx^3, density; with the
        equatorial mirror each cell also stands for its mirror image below z = 0."""
        with h5py.File(path, "r") as f:
            mirror = bool(f.attrs.get("mirror_z", 0))
        levels = read_levels(path)
        pos, mass, rho = [], [], []
        for lev, keep in zip(levels, _uncovered(levels)):
            idx = np.argwhere(keep)
            pos.append(lev["origin"] + (idx + 0.5) * lev["dx"])
            rho.append(lev["rho"][keep])
            mass.append(lev["rho"][keep] * lev["dx"] ** 3)
        out = {"pos": np.concatenate(pos), "mass": np.concatenate(mass),
               "rho": np.concatenate(rho)}
        if mirror:
            below = out["pos"] * np.array([1.0, 1.0, -1.0])
            out = {"pos": np.concatenate([out["pos"], below]),
                   "mass": np.tile(out["mass"], 2), "rho": np.tile(out["rho"], 2)}
        return out

    def total_mass(self, path) -> float:
        """Sum of rho dx^3 over the cells no finer level covers (times 2 with the
        equatorial mirror) plus the sink masses [g]."""
        with h5py.File(path, "r") as f:
            mirror = bool(f.attrs.get("mirror_z", 0))
            sinks = float(f["Sinks"]["Masses"][...].sum()) if "Sinks" in f else 0.0
        levels = read_levels(path)
        total = 0.0
        for lev, keep in zip(levels, _uncovered(levels)):
            total += float(lev["rho"][keep].sum()) * lev["dx"] ** 3
        return total * (2.0 if mirror else 1.0) + sinks
