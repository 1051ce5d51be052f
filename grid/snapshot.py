"""HDF5 snapshots of the grid hierarchy and their reader.

Layout: root attributes (case, solver, resolution, t [s], units, ...), one group per
level ``level_00``, ``level_01``, ... with attributes origin [cm] (3,), dx [cm], shape (3,)
and datasets rho [g/cm^3], vx, vy, vz [cm/s] (face values, staggered: vx (nx+1, ny, nz)
etc.) and phi [erg/g], all cgs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .levels import Level


def _face_array(lev: Level, name: str, axis: int) -> np.ndarray:
    g = lev.ng
    n = list(lev.n)
    sl = [slice(g, g + m) for m in n]
    sl[axis] = slice(g, g + n[axis] + 1)
    return np.ascontiguousarray(getattr(lev, name)[tuple(sl)])


def write_snapshot(path: str | Path, levels: list[Level], attrs: dict[str, Any]) -> None:
    """Write every level's fields to ``path`` (written to a temporary name, then renamed)."""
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
    tmp.replace(path)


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
