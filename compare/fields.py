"""Snapshots of either solver put onto one common uniform grid of the central region.

SPH snapshots (GADGET/SWIFT layout: ``Header``, ``PartType0/Coordinates``,
``Masses``, ``SmoothingLength``, ``Density``, ``Velocities``) are interpolated with
the M4 kernel; grid snapshots (one group ``level_NN`` per level with attributes
``origin``, ``dx`` and datasets ``rho``, ``vx``, ``vy``, ``vz``) are sampled from
the finest level covering each point.  All cgs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from .fragment_kernels import deposit_sph


@dataclass(frozen=True)
class Window:
    """A uniform grid of cells centred on the origin: half-widths [cm] and cells per axis."""

    half_width: tuple[float, float, float]
    cells: tuple[int, int, int]

    @property
    def dx(self) -> float:
        """Cell size [cm] (cells are cubes: set by the x axis)."""
        return 2.0 * self.half_width[0] / self.cells[0]

    @property
    def lower(self) -> np.ndarray:
        """Lower corner [cm], shape (3,)."""
        return -np.array(self.half_width, dtype=float)

    def centres(self, axis: int) -> np.ndarray:
        """Cell centres along ``axis`` [cm]."""
        return self.lower[axis] + (np.arange(self.cells[axis]) + 0.5) * self.dx


def default_window(radius: float, cells: int = 128, fraction: float = 0.25) -> Window:
    """The central region: |x|, |y| < fraction R, |z| half that (default R/4 and R/8: the
    binary and the bar live there), ``cells`` across in x and y, cubic cells."""
    hw = fraction * radius
    return Window((hw, hw, 0.5 * hw), (cells, cells, cells // 2))


def snapshot_kind(path: str | Path) -> str:
    """'sph' or 'grid' from a snapshot's layout."""
    with h5py.File(path, "r") as f:
        if "PartType0" in f:
            return "sph"
        if any(k.startswith("level_") for k in f):
            return "grid"
    raise ValueError(f"{path}: neither an SPH nor a grid snapshot")


def snapshot_time(path: str | Path) -> float:
    """Time of a snapshot [s]."""
    with h5py.File(path, "r") as f:
        if "Header" in f and "Time" in f["Header"].attrs:
            return float(f["Header"].attrs["Time"])
        return float(f.attrs["t"])


def read_particles(path: str | Path) -> dict[str, np.ndarray]:
    """Positions, velocities, masses, h and rho of an SPH snapshot (cgs)."""
    with h5py.File(path, "r") as f:
        g = f["PartType0"]
        return {"pos": g["Coordinates"][...], "vel": g["Velocities"][...],
                "mass": g["Masses"][...], "h": g["SmoothingLength"][...],
                "rho": g["Density"][...]}


def read_levels(path: str | Path) -> list[dict]:
    """Every level of a grid snapshot: origin (3,), dx, rho and cell-centred velocities."""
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


def sph_to_window(parts: dict[str, np.ndarray], window: Window) -> np.ndarray:
    """Kernel-interpolated density on the window's cells [g/cm^3]."""
    return deposit_sph(parts["pos"], parts["mass"], parts["h"], window.lower, window.dx,
                       np.array(window.cells, dtype=np.int64), window.dx)


def sample_levels(levels: list[dict], points: np.ndarray, key: str = "rho") -> np.ndarray:
    """Values of ``key`` at points (M, 3) [cm] from the finest level covering each point."""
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


def grid_to_window(levels: list[dict], window: Window, key: str = "rho") -> np.ndarray:
    """A grid snapshot sampled onto the window's cell centres."""
    x, y, z = np.meshgrid(window.centres(0), window.centres(1), window.centres(2), indexing="ij")
    pts = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    return sample_levels(levels, pts, key).reshape(window.cells)


def snapshot_to_window(path: str | Path, window: Window) -> np.ndarray:
    """Density of any snapshot on the window [g/cm^3]."""
    if snapshot_kind(path) == "sph":
        return sph_to_window(read_particles(path), window)
    return grid_to_window(read_levels(path), window)
