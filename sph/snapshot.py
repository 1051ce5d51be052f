"""HDF5 snapshots in the GADGET/SWIFT layout (all quantities cgs).

Layout (Springel 2005; SWIFT's snapshot format)::

    Header   attrs NumPart_ThisFile, NumPart_Total, NumPart_Total_HighWord,
             MassTable, Time, Redshift, BoxSize, NumFilesPerSnapshot,
             Flag_* (0), UnitLength_in_cm / UnitMass_in_g /
             UnitVelocity_in_cm_per_s (1: cgs), the solver's code units
             (code_unit_*), the run attributes, Case and Spec (JSON)
    Units    attrs Unit length/mass/time/current/temperature in cgs (all 1 except
             the cgs base), so that every dataset is in cgs
    PartType0/Coordinates (N, 3) cm, Velocities (N, 3) cm/s, Masses (N,) g,
             SmoothingLength (N,) cm, Density (N,) g/cm^3, ParticleIDs (N,) uint64,
             TimeBin (N,) int8, AboveRhoCrit (N,) bool, Alpha (N,) (the artificial
             viscosity alpha, sph.viscosity)
    Sinks    (runs with sinks) Coordinates (S, 3) cm, Velocities (S, 3) cm/s,
             Masses (S,) g, Spin (S, 3) g cm^2/s, FormationTime (S,) s,
             ParticleIDs (S,) int64 (the sink ids of series.nc)

Each dataset carries a ``units`` attribute with its cgs unit.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from cases.solver import SnapshotFormat
from cases.window import Window

DATASET_UNITS = {
    "Coordinates": "cm",
    "Velocities": "cm/s",
    "Masses": "g",
    "SmoothingLength": "cm",
    "Density": "g/cm^3",
    "ParticleIDs": "1",
    "TimeBin": "1",
    "AboveRhoCrit": "1",
    "Alpha": "1",
}
SINK_UNITS = {"Coordinates": "cm", "Velocities": "cm/s", "Masses": "g",
              "Spin": "g cm^2/s", "FormationTime": "s", "ParticleIDs": "1"}


def _attr_value(v: Any) -> Any:
    """An HDF5-storable version of a run attribute."""
    if isinstance(v, (str, int, float, bool, np.integer, np.floating)):
        return v
    return json.dumps(v, default=str)


def write_snapshot(solver, path, attrs: dict[str, Any]) -> None:
    """Write the state of ``solver`` (an SphSolver) to ``path`` (atomic rename)."""
    path = Path(path)
    u = solver.units
    st = solver.state
    n = solver.n
    rho = solver.rho * u.density
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        hd = f.create_group("Header")
        counts = np.array([n, 0, 0, 0, 0, 0], dtype=np.uint64)
        hd.attrs["NumPart_ThisFile"] = counts
        hd.attrs["NumPart_Total"] = counts
        hd.attrs["NumPart_Total_HighWord"] = np.zeros(6, dtype=np.uint64)
        hd.attrs["MassTable"] = np.zeros(6)
        hd.attrs["Time"] = float(solver.t)
        hd.attrs["Redshift"] = 0.0
        hd.attrs["BoxSize"] = float(2.0 * np.abs(st.pos).max() * u.length)
        hd.attrs["NumFilesPerSnapshot"] = 1
        for flag in ("Flag_Sfr", "Flag_Cooling", "Flag_Feedback", "Flag_StellarAge",
                     "Flag_Metals", "Flag_DoublePrecision"):
            hd.attrs[flag] = 1 if flag == "Flag_DoublePrecision" else 0
        hd.attrs["Case"] = solver.spec.name
        hd.attrs["Spec"] = json.dumps(solver.spec.to_dict(), default=str)
        hd.attrs["Solver"] = "sph"
        hd.attrs["RhoCrit"] = float(solver.rho_crit)
        # GADGET-style unit attributes: the datasets are cgs
        hd.attrs["UnitLength_in_cm"] = 1.0
        hd.attrs["UnitMass_in_g"] = 1.0
        hd.attrs["UnitVelocity_in_cm_per_s"] = 1.0
        for k, v in u.as_dict().items():
            hd.attrs["code_" + k] = v
        for k, v in attrs.items():
            hd.attrs[k] = _attr_value(v)
        un = f.create_group("Units")
        un.attrs["Unit length in cgs (U_L)"] = 1.0
        un.attrs["Unit mass in cgs (U_M)"] = 1.0
        un.attrs["Unit time in cgs (U_t)"] = 1.0
        un.attrs["Unit current in cgs (U_I)"] = 1.0
        un.attrs["Unit temperature in cgs (U_T)"] = 1.0
        g = f.create_group("PartType0")
        data = {
            "Coordinates": st.pos * u.length,
            "Velocities": st.vel * u.velocity,
            "Masses": solver.mass * u.mass,
            "SmoothingLength": solver.h * u.length,
            "Density": rho,
            "ParticleIDs": (solver.ids + 1).astype(np.uint64),
            "TimeBin": st.bins.astype(np.int8),
            "AboveRhoCrit": rho > solver.rho_crit,
            "Alpha": solver.alpha,
        }
        for name, arr in data.items():
            ds = g.create_dataset(name, data=arr)
            ds.attrs["units"] = DATASET_UNITS[name]
        if solver.sink is not None:
            _write_sinks(f, solver.sinks())
    os.replace(tmp, path)


def _write_sinks(f, sinks) -> None:
    """The ``Sinks`` group (cgs) of a :class:`cases.sinks.SinkState`."""
    g = f.create_group("Sinks")
    data = {"Coordinates": sinks.pos, "Velocities": sinks.vel, "Masses": sinks.mass,
            "Spin": sinks.spin, "FormationTime": sinks.t_form, "ParticleIDs": sinks.ids}
    for name, arr in data.items():
        g.create_dataset(name, data=arr).attrs["units"] = SINK_UNITS[name]


def read_sinks(path) -> dict[str, np.ndarray]:
    """The sinks of a snapshot: ids, pos [cm], vel [cm/s], mass [g] (empty without)."""
    with h5py.File(path, "r") as f:
        if "Sinks" not in f:
            return {"ids": np.zeros(0, np.int64), "pos": np.zeros((0, 3)),
                    "vel": np.zeros((0, 3)), "mass": np.zeros(0)}
        g = f["Sinks"]
        return {"ids": g["ParticleIDs"][...], "pos": g["Coordinates"][...],
                "vel": g["Velocities"][...], "mass": g["Masses"][...]}


def read_snapshot(path) -> dict[str, Any]:
    """Read a snapshot back: ``{"header": {...}, "<Dataset>": array, ...}``."""
    out: dict[str, Any] = {}
    with h5py.File(path, "r") as f:
        out["header"] = dict(f["Header"].attrs)
        out["units"] = dict(f["Units"].attrs)
        for name, ds in f["PartType0"].items():
            out[name] = ds[()]
    return out


def read_particles(path) -> dict[str, np.ndarray]:
    """Positions (N, 3) [cm], velocities (N, 3) [cm/s], masses (N,) [g], smoothing
    lengths h (N,) [cm, kernel support 2h] and densities (N,) [g/cm^3] of a snapshot."""
    names = {"pos": "Coordinates", "vel": "Velocities", "mass": "Masses",
             "h": "SmoothingLength", "rho": "Density"}
    with h5py.File(path, "r") as f:
        g = f["PartType0"]
        return {k: g[v][...] for k, v in names.items()}


class SphSnapshots(SnapshotFormat):
    """The reader of SPH snapshots (this module's layout) for compare and the studies."""

    name = "sph-hdf5"

    def can_open(self, path) -> bool:
        """A GADGET/SWIFT-layout file with gas particles."""
        try:
            with h5py.File(path, "r") as f:
                return "PartType0" in f and "Header" in f
        except OSError:
            return False

    def time(self, path) -> float:
        """Header/Time [s]."""
        with h5py.File(path, "r") as f:
            return float(f["Header"].attrs["Time"])

    def sample(self, path, window: Window, fields=("rho",), smoothing=None):
        """Kernel-interpolated density rho(x_c) = sum_j m_j W(|x_c - x_j|, max(h_j, s))
        and mass-weighted velocities on the window's cell centres, s = ``smoothing``
        (default the window's cell size) so that no particle falls between centres."""
        from .deposit_kernels import deposit_sph

        p = read_particles(path)
        floor = window.dx if smoothing is None else smoothing
        cells = np.array(window.cells, dtype=np.int64)
        rho = deposit_sph(p["pos"], p["mass"], p["h"], window.lower, window.dx, cells, floor)
        out = {"rho": rho}
        for a, key in enumerate(("vx", "vy", "vz")):
            if key in fields:
                with np.errstate(invalid="ignore", divide="ignore"):
                    out[key] = deposit_sph(p["pos"], p["mass"] * p["vel"][:, a], p["h"],
                                           window.lower, window.dx, cells, floor) / rho
        return {k: out[k] for k in fields}

    def guard(self, path, window: Window, attrs, spec, smoothing=None) -> np.ndarray:
        """rho / rho_crit on the window's cells (rho_crit from the run's series)."""
        rho = self.sample(path, window, ("rho",), smoothing)["rho"]
        return rho / float(attrs["rho_crit"])

    def elements(self, path) -> dict[str, np.ndarray]:
        """The particles: positions, masses and SPH densities."""
        p = read_particles(path)
        return {"pos": p["pos"], "mass": p["mass"], "rho": p["rho"]}

    def total_mass(self, path) -> float:
        """Sum of the particle and sink masses [g]."""
        with h5py.File(path, "r") as f:
            sinks = float(f["Sinks"]["Masses"][...].sum()) if "Sinks" in f else 0.0
            return float(f["PartType0"]["Masses"][...].sum()) + sinks
