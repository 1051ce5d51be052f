"""GADGET-family and SWIFT HDF5 snapshots: import and export of gas particles (h5py).

Layouts (GADGET-2 user guide, Section 6.1 and its ``read_snapshot``/HDF5 I/O;
GADGET-4 and GIZMO keep the same groups; AREPO's snapshots too, without
smoothing lengths; SWIFT's snapshot documentation):

- ``Header`` attributes ``NumPart_ThisFile``, ``NumPart_Total``, ``MassTable``,
  ``Time``, ``BoxSize``, ``NumFilesPerSnapshot`` ...; gas in ``PartType0`` with
  ``Coordinates``, ``Velocities``, ``Masses`` (or the ``MassTable`` entry),
  ``ParticleIDs``, ``Density``, ``SmoothingLength``, ``InternalEnergy`` (GADGET);
  ``Coordinates``, ``Velocities``, ``Masses``, ``ParticleIDs``, ``Densities``,
  ``SmoothingLengths``, ``InternalEnergies`` (SWIFT);
- units: GADGET's ``UnitLength_in_cm``, ``UnitMass_in_g``,
  ``UnitVelocity_in_cm_per_s`` (in ``Header``, or GADGET-4's ``Parameters``);
  SWIFT's ``Units`` group (``Unit length in cgs (U_L)``, ``Unit mass in cgs
  (U_M)``, ``Unit time in cgs (U_t)``); a file without either is refused
  (GADGET's built-in defaults are cosmological, not this case's);
- smoothing length: GADGET-2/3/4 and GIZMO store the kernel's support radius
  H (the kernel vanishes at r = H), i.e. sphgrid's 2h; SWIFT stores
  h = H / gamma_K with gamma_K = 1.825742 for its cubic spline (Dehnen & Aly
  2012, SWIFT's ``kernel_hydro.h``), so sphgrid's h = gamma_K h_SWIFT / 2;
- origin: SWIFT and periodic GADGET runs keep particles in [0, BoxSize]; when
  every coordinate lies in that range the box centre is taken as the cloud
  centre (the export writes the cloud there), otherwise the file's origin.
"""

from __future__ import annotations

import math
from pathlib import Path

import h5py
import numpy as np

from cases.derived import rho0
from cases.ic_particles import make_particles
from cases.spec import CaseSpec
from cases.units import CodeUnits

from .backends import Backend, ParticleSnapshot, PeerUnits, register
from .errors import PeerFileError, expected

#: SWIFT's H/h for its kernels (3-D), by the name in ``HydroScheme/Kernel function``.
SWIFT_KERNEL_GAMMA = {"Cubic spline (M4)": 1.825742, "Quartic spline (M5)": 2.018932,
                      "Quintic spline (M6)": 2.195775, "Wendland C2": 1.936492,
                      "Wendland C4": 2.207940, "Wendland C6": 2.449490}
GADGET_UNITS = ("UnitLength_in_cm", "UnitMass_in_g", "UnitVelocity_in_cm_per_s")
SWIFT_UNITS = ("Unit length in cgs (U_L)", "Unit mass in cgs (U_M)", "Unit time in cgs (U_t)")


def _scalar(v) -> float:
    a = np.atleast_1d(np.asarray(v, dtype=float))
    return float(a[0])


def _text(v) -> str | float:
    """An attribute as a number (one-element arrays too) or a string."""
    if isinstance(v, bytes):
        return v.decode(errors="replace")
    a = np.asarray(v)
    if a.dtype.kind in "iuf" and a.size == 1:
        return float(a.ravel()[0])
    if a.dtype.kind == "S" and a.size == 1:
        return a.ravel()[0].decode(errors="replace")
    return str(v.tolist() if hasattr(v, "tolist") else v)


def _open(path: Path) -> h5py.File:
    try:
        if not h5py.is_hdf5(path):
            raise expected(path, "an HDF5 snapshot", "no HDF5 signature (truncated or foreign)")
        return h5py.File(path, "r")
    except OSError as exc:
        raise expected(path, "a readable HDF5 snapshot", str(exc)) from None


class _ParticleHDF5(Backend):
    kind = "sph"
    #: dataset names: coordinates, velocities, masses, ids, smoothing length
    names: tuple[str, ...] = ()

    def _is_swift(self, f: h5py.File) -> bool:
        if "Units" not in f or not all(k in f["Units"].attrs for k in SWIFT_UNITS):
            return False
        code = f["Header"].attrs.get("Code", b"")
        code = code.decode() if isinstance(code, bytes) else str(code)
        return "SmoothingLengths" in f.get("PartType0", {}) or code == "SWIFT" or (
            f["Header"].attrs.get("Dimension") is not None
            and "UnitLength_in_cm" not in f["Header"].attrs)

    def guess_can_open(self, path: Path) -> bool:
        if not h5py.is_hdf5(path):
            return False
        with h5py.File(path, "r") as f:
            if "Header" not in f or "PartType0" not in f:
                return False
            return self._is_swift(f) == (self.name == "swift")

    def units(self, path: Path, f: h5py.File) -> CodeUnits:
        raise NotImplementedError

    def support_over_h(self, f: h5py.File) -> float:
        """Kernel support radius over the stored smoothing length."""
        raise NotImplementedError

    def open(self, path: Path, spec=None) -> ParticleSnapshot:
        path = Path(path)
        with _open(path) as f:
            try:
                return self._read(path, f)
            except (KeyError, ValueError, TypeError) as exc:
                raise expected(path, f"a {self.code} snapshot", f"{type(exc).__name__}: "
                               f"{exc}") from None

    def _read(self, path: Path, f: h5py.File) -> ParticleSnapshot:
        if "Header" not in f or "PartType0" not in f:
            raise expected(path, f"a {self.code} snapshot (groups Header and PartType0)",
                           "groups " + ", ".join(f.keys()))
        hd = f["Header"].attrs
        nfiles = int(_scalar(hd.get("NumFilesPerSnapshot", 1)))
        if nfiles != 1:
            raise expected(path, "a snapshot in one file", f"NumFilesPerSnapshot = {nfiles}")
        g = f["PartType0"]
        c_name, v_name, m_name, id_name, h_name = self.names
        for k in (c_name, v_name):
            if k not in g:
                raise expected(path, f"PartType0/{k}", "no such dataset")
        u = self.units(path, f)
        pos = g[c_name][()].astype(float)
        n = pos.shape[0]
        if m_name in g:
            mass = g[m_name][()].astype(float)
        else:
            mass = np.full(n, float(np.asarray(hd["MassTable"])[0]))
        vel = g[v_name][()].astype(float)
        if vel.shape != pos.shape or mass.shape != (n,):
            raise expected(path, f"{n} velocities and masses", f"{vel.shape}, {mass.shape}")
        box = np.atleast_1d(np.asarray(hd.get("BoxSize", 0.0), dtype=float))
        box = np.broadcast_to(box, (3,)) if box.size in (1, 3) else np.zeros(3)
        shift = np.zeros(3)
        if np.all(box > 0) and np.all(pos >= 0) and np.all(pos <= box):
            shift = 0.5 * box
        ids = (g[id_name][()].astype(np.int64) - 1) if id_name in g else np.arange(n)
        h_peer = None
        if h_name not in g and h_name.endswith("s"):  # SWIFT's initial-conditions name
            h_name = h_name[:-1]
        if h_name in g:
            h_peer = g[h_name][()].astype(float) * self.support_over_h(f) / 2.0 * u.length
        t = _scalar(hd.get("Time", 0.0)) * u.time
        prov = {"code": self.code, "format": self.name, "file": str(path), "n_particles": n,
                "units": {"length": u.length, "mass": u.mass, "time": u.time},
                "origin_shift": (shift * u.length).tolist(),
                "support_over_stored_h": self.support_over_h(f)}
        for k in ("Code", "Git Revision", "Version"):
            if k in hd:
                prov[k.lower().replace(" ", "_")] = _text(hd[k])
        if "Code" in f and "Code Version" in f["Code"].attrs:  # SWIFT
            prov["version"] = _text(f["Code"].attrs["Code Version"])
        params = {}
        for grp in ("Code", "HydroScheme", "GravityScheme", "Parameters", "Config"):
            if grp in f:
                params[grp] = {k: _text(v) for k, v in f[grp].attrs.items()}
        if params:
            prov["parameters"] = params
        return ParticleSnapshot(t=t, pos=(pos - shift) * u.length, vel=vel * u.velocity,
                                mass=mass * u.mass, ids=ids, h_peer=h_peer, provenance=prov)


class GadgetBackend(_ParticleHDF5):
    """GADGET-2/3/4, GIZMO and AREPO HDF5 snapshots (gas: PartType0)."""

    name = "gadget-hdf5"
    code = "GADGET"
    names = ("Coordinates", "Velocities", "Masses", "ParticleIDs", "SmoothingLength")

    def units(self, path: Path, f: h5py.File) -> CodeUnits:
        for grp in ("Header", "Parameters"):
            if grp in f and all(k in f[grp].attrs for k in GADGET_UNITS):
                a = f[grp].attrs
                length, mass, vel = (_scalar(a[k]) for k in GADGET_UNITS)
                return _units(length, mass, length / vel)
        raise expected(path, "unit attributes " + ", ".join(GADGET_UNITS) +
                       " in Header or Parameters", "none")

    def support_over_h(self, f: h5py.File) -> float:
        return 1.0


class SwiftBackend(_ParticleHDF5):
    """SWIFT HDF5 snapshots (gas: PartType0, units in the Units group)."""

    name = "swift"
    code = "SWIFT"
    names = ("Coordinates", "Velocities", "Masses", "ParticleIDs", "SmoothingLengths")

    def units(self, path: Path, f: h5py.File) -> CodeUnits:
        if "Units" not in f or not all(k in f["Units"].attrs for k in SWIFT_UNITS):
            raise expected(path, "a SWIFT Units group with " + ", ".join(SWIFT_UNITS), "none")
        a = f["Units"].attrs
        return _units(*(_scalar(a[k]) for k in SWIFT_UNITS))

    def support_over_h(self, f: h5py.File) -> float:
        name = "Cubic spline (M4)"
        if "HydroScheme" in f and "Kernel function" in f["HydroScheme"].attrs:
            v = f["HydroScheme"].attrs["Kernel function"]
            name = v.decode() if isinstance(v, bytes) else str(v)
        if name not in SWIFT_KERNEL_GAMMA:
            raise PeerFileError(f"unknown SWIFT kernel {name!r}")
        return SWIFT_KERNEL_GAMMA[name]


def _units(length: float, mass: float, time: float) -> CodeUnits:
    """The file's units: CodeUnits derives time from G, so carry the file's own."""
    return PeerUnits(length, mass, time)


register(GadgetBackend())
register(SwiftBackend())


def export_particles_hdf5(spec: CaseSpec, out: Path, t_end_tff: float, name: str,
                          fmt: str) -> list[Path]:
    """Initial conditions for GADGET-2/3/4 / GIZMO (``fmt = 'gadget-hdf5'``) or SWIFT.

    Units: cgs (``UnitLength_in_cm = 1`` ...); the cloud at the centre of a box of
    side ``grid.box`` R, coordinates in [0, BoxSize] (SWIFT requires it).  The
    smoothing length in each code's convention (above) from sphgrid's uniform-
    density h; the internal energy as each code's isothermal build reads it:
    u = 3/2 c_s^2 for SWIFT (``isothermal-gas``, gamma = 5/3), u = c_s^2 for
    GADGET-4 (``ISOTHERM_EQS``: gamma = 1, P = u rho).  The parameter file is
    SWIFT's YAML, or a complete GADGET-4 parameter file
    (:mod:`interop.gadget4_param`) with the empty output list it names.
    """
    from sph.density import h_factor

    if spec.eos.kind != "isothermal":
        raise PeerFileError(
            f"export to {fmt} supports eos.kind = 'isothermal' only, not {spec.eos.kind!r}: "
            "GADGET-4 has no barotropic law, and SWIFT's barotropic-gas EOS is one smooth "
            "law, P = c0^2 rho sqrt(1 + (rho/rho_c)^gamma), not the paper's two breaks "
            "(docs/peers.md); phantom takes this case (ieos = 8)")
    p = make_particles(spec)
    n = p.n
    hfact = h_factor(spec.sph.n_neigh)
    h = hfact * (p.mass / rho0(spec)) ** (1.0 / 3.0)
    box = spec.grid.box * spec.cloud.radius
    pos = p.pos + 0.5 * box
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}_ic.hdf5"
    swift = fmt == "swift"
    with h5py.File(path, "w") as f:
        hd = f.create_group("Header")
        counts = np.array([n, 0, 0, 0, 0, 0], dtype=np.uint32)
        hd.attrs["NumPart_ThisFile"] = counts
        hd.attrs["NumPart_Total"] = counts
        hd.attrs["NumPart_Total_HighWord"] = np.zeros(6, dtype=np.uint32)
        hd.attrs["MassTable"] = np.zeros(6)
        hd.attrs["Time"] = 0.0
        hd.attrs["Redshift"] = 0.0
        hd.attrs["BoxSize"] = np.array([box] * 3) if swift else box
        hd.attrs["NumFilesPerSnapshot"] = 1
        hd.attrs["Flag_Entropy_ICs"] = 0
        hd.attrs["Dimension"] = 3
        if swift:
            un = f.create_group("Units")
            for k in SWIFT_UNITS:
                un.attrs[k] = 1.0
            un.attrs["Unit current in cgs (U_I)"] = 1.0
            un.attrs["Unit temperature in cgs (U_T)"] = 1.0
        else:
            for k in GADGET_UNITS:
                hd.attrs[k] = 1.0
        g = f.create_group("PartType0")
        g.create_dataset("Coordinates", data=pos)
        g.create_dataset("Velocities", data=p.vel)
        g.create_dataset("Masses", data=p.mass)
        g.create_dataset("ParticleIDs", data=np.arange(1, n + 1, dtype=np.uint64))
        support = 2.0 * h
        # initial conditions use the singular names in both codes (SWIFT's snapshots
        # write SmoothingLengths / InternalEnergies)
        g.create_dataset("SmoothingLength", data=support / SWIFT_KERNEL_GAMMA[
            "Cubic spline (M4)"] if swift else support)
        # SWIFT's isothermal EoS takes u = c_s^2 / (gamma (gamma - 1)) = 3/2 c_s^2;
        # GADGET-4's ISOTHERM_EQS has P = u rho (gamma = 1), so u = c_s^2
        u = 1.5 * spec.eos.cs**2 if swift else spec.eos.cs**2
        g.create_dataset("InternalEnergy", data=np.full(n, u))
    frag = out / (f"{name}.yml" if swift else f"{name}.param")
    if swift:
        frag.write_text(_swift_parameters(spec, t_end_tff, name, h.mean()))
    else:
        from .gadget4_param import gadget4_parameters

        frag.write_text(gadget4_parameters(spec, t_end_tff, name, box, float(h.mean())))
        (out / "empty.txt").write_text("")
    return [path, frag]


def _swift_parameters(spec: CaseSpec, t_end_tff: float, name: str, h_mean: float) -> str:
    """SWIFT's parameter file matching the case."""
    t_end = t_end_tff * spec.time.t_ff_quoted
    dt_snap = spec.output.snapshot_every * spec.time.t_ff_quoted
    from cases.derived import cloud_mass

    # internal units: the cloud mass and radius, and c_s (values of order one in
    # SWIFT's single-precision particle fields); the ICs are cgs and SWIFT converts
    ul, um, uv = spec.cloud.radius, cloud_mass(spec), spec.eos.cs
    ut = ul / uv
    eta = 2.0 * 0.5 * (3 * spec.sph.n_neigh / (4 * math.pi)) ** (1 / 3) / SWIFT_KERNEL_GAMMA[
        "Cubic spline (M4)"]
    soft = spec.sph.h_min if spec.sph.h_min > 0 else h_mean
    return "\n".join([
        f"# SWIFT parameter file for sphgrid case {spec.name}; run with",
        f"#   swift --hydro --self-gravity --threads=2 {name}.yml",
        "# (a build configured --with-hydro=minimal --with-equation-of-state=isothermal-gas",
        "#  --with-kernel=cubic-spline)",
        "InternalUnitSystem:", f"  UnitMass_in_cgs:     {um!r}",
        f"  UnitLength_in_cgs:   {ul!r}", f"  UnitVelocity_in_cgs: {uv!r}",
        "  UnitCurrent_in_cgs:  1", "  UnitTemp_in_cgs:     1",
        "TimeIntegration:", "  time_begin:  0.",
        f"  time_end:    {t_end / ut!r}   # {t_end_tff} t_ff",
        "  dt_min:      1e-12", f"  dt_max:      {dt_snap / ut!r}",
        "Snapshots:", f"  basename:    {name}", "  time_first:  0.",
        f"  delta_time:  {dt_snap / ut!r}   # {spec.output.snapshot_every} t_ff",
        "Statistics:", f"  delta_time:  {dt_snap / ut!r}",
        "Scheduler:", "  max_top_level_cells: 8",
        "SPH:", f"  resolution_eta:  {eta!r}   # SWIFT's h = eta (m/rho)^(1/3) = 2 h / gamma_K:"
        f" {spec.sph.n_neigh} neighbours within the support",
        f"  CFL_condition:   {spec.sph.courant!r}", "  h_max:           1.0",
        "EoS:", "  isothermal_internal_energy: 1.5   # 3/2 c_s^2 in internal units",
        "Gravity:", "  eta:          0.025", "  MAC:          geometric",
        f"  theta_cr:     {spec.sph.theta!r}",
        f"  max_physical_DM_softening:     {soft / ul!r}",
        f"  max_physical_baryon_softening: {soft / ul!r}   # fixed: {soft:.3g} cm "
        "(SWIFT has no adaptive gas softening)",
        "InitialConditions:", f"  file_name:  {name}_ic.hdf5", "  periodic:   0", ""])
