"""Phantom (Price et al. 2018): import its binary dumps, export a case to its start files.

Conventions (Phantom's source: ``part.F90``, ``kernel_cubic.f90``, ``units.f90``):

- code units ``udist``, ``umass``, ``utime`` (cgs, in every dump header) with
  G = 1 in code units, Phantom's G being ``gg = 6.672041e-8`` (``physcon.f90``;
  sphgrid's is 6.674e-8, 3e-4 larger: the exported time unit follows Phantom's
  G so that Phantom accepts the file, and the free-fall time differs by 1.5e-4);
- ``h = hfact (m / rho)^(1/3)`` with the cubic spline's support ``2h``: the
  same definition as sphgrid's, only the default ``hfact`` differs (Phantom
  1.2, i.e. 57.9 neighbours; sphgrid 1.1435 for 50).  The export sets
  ``hfact`` from ``sph.n_neigh`` so both count the same neighbours;
- isothermal sound speed: ``polyk = c_s^2`` (code units), stored in the header
  as ``RK2 = 3/2 polyk``; no ``u`` array in an isothermal build;
- particle masses in the header (``massoftype``), type per particle in
  ``itype`` when more than one type is present; accreted particles have h < 0;
- the origin is where the set-up put it (the export: the cloud centre), the
  boundaries are open (no ``xmin`` ... unless the build is periodic).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from cases.derived import rho0
from cases.eos import GAMMA_1, GAMMA_2, eos_params
from cases.ic_particles import make_particles
from cases.spec import CaseSpec
from cases.units import M_SUN

from .backends import Backend, ParticleSnapshot, register
from .errors import PeerFileError, expected
from .phantom_format import INT1, read_dump, write_dump

#: Phantom's gravitational constant (``physcon.f90``) [cm^3 g^-1 s^-2].
G_PHANTOM = 6.672041e-8
#: Phantom's particle type of gas (``igas`` in part.F90).
IGAS = 1
#: Header values recorded as the peer's parameters when present.
PARAMETERS = ("hfact", "tolh", "C_cour", "C_force", "alpha", "alphau", "ieos", "gamma",
              "RK2", "iexternalforce", "nptmass", "majorv", "minorv", "microv", "udist",
              "umass", "utime", "massoftype", "dtmax", "nblocks")


class PhantomBackend(Backend):
    """Phantom's standard (tagged, Fortran unformatted) binary full dumps."""

    name = "phantom"
    kind = "sph"
    code = "Phantom"

    def guess_can_open(self, path: Path) -> bool:
        with open(path, "rb") as fh:
            head = fh.read(8)
        if len(head) < 8:
            return False
        for endian in "<>":
            n = int.from_bytes(head[:4], "little" if endian == "<" else "big", signed=True)
            i1 = int.from_bytes(head[4:8], "little" if endian == "<" else "big", signed=True)
            if n in (20, 24) and i1 == INT1:
                return True
        return False

    def open(self, path: Path, spec=None) -> ParticleSnapshot:
        d = read_dump(path)
        if not d.full:
            raise expected(path, "a Phantom full dump (velocities)", "a small dump")
        p = d.particles
        missing = [k for k in ("x", "y", "z", "h", "vx", "vy", "vz") if k not in p]
        if missing:
            raise expected(path, "particle arrays x y z h vx vy vz", f"no {', '.join(missing)}")
        hd = d.header
        try:
            udist, umass, utime = (float(hd[k]) for k in ("udist", "umass", "utime"))
            masses = np.atleast_1d(np.asarray(hd["massoftype"], dtype=float))
            t = float(hd["time"]) * utime
        except KeyError as exc:
            raise expected(path, "header values udist, umass, utime, massoftype and time",
                           f"no {exc.args[0]}") from None
        sinks = _sinks(path, d, udist, umass, utime) if int(hd.get("nptmass", 0)) else None
        h = p["h"].astype(float)
        itype = p["itype"].astype(int) if "itype" in p else np.full(h.size, IGAS)
        gas = (itype == IGAS) & (h > 0.0)  # h < 0: accreted / dead particle
        pos = np.column_stack([p["x"], p["y"], p["z"]])[gas] * udist
        vel = np.column_stack([p["vx"], p["vy"], p["vz"]])[gas] * (udist / utime)
        mass = np.full(int(gas.sum()), masses[IGAS - 1] * umass)
        ids = (p["iorig"][gas].astype(np.int64) - 1 if "iorig" in p
               else np.flatnonzero(gas).astype(np.int64))
        params = {k: hd[k] for k in PARAMETERS if k in hd}
        if "RK2" in hd:
            params["cs"] = math.sqrt(2.0 / 3.0 * float(hd["RK2"])) * udist / utime
        prov = {"code": self.code, "format": self.name, "version": d.version,
                "fileid": d.fileid.strip(), "file": str(path), "n_particles": int(gas.sum()),
                "n_dead_or_other": int((~gas).sum()),
                "n_sinks": int(hd.get("nptmass", 0)), "parameters": params}
        return ParticleSnapshot(t=t, pos=pos, vel=vel, mass=mass, ids=ids,
                                h_peer=h[gas] * udist, provenance=prov, sinks=sinks)


def _sinks(path: Path, d, udist: float, umass: float, utime: float):
    """The sink particles of a dump (array block 2: ``x y z m spinx spiny spinz tbirth``
    ... and ``vx vy vz``, Phantom's ``xyzmh_ptmass`` and ``vxyz_ptmass``) as a SinkState
    (cgs); ids in file order, formation times NaN where the dump has no ``tbirth``."""
    from cases.sinks import SinkState

    n = int(d.header["nptmass"])
    b = d.blocks[1] if len(d.blocks) > 1 else {}
    missing = [k for k in ("x", "y", "z", "m", "vx", "vy", "vz") if k not in b]
    if missing:
        raise expected(path, f"{n} sink particles with x y z m vx vy vz (array block 2)",
                       f"no {', '.join(missing)}")
    if any(b[k].size != n for k in ("x", "m", "vx")):
        raise expected(path, f"{n} sink particles (nptmass)", f"{b['m'].size} in block 2")
    pos = np.column_stack([b["x"], b["y"], b["z"]]) * udist
    vel = np.column_stack([b["vx"], b["vy"], b["vz"]]) * (udist / utime)
    spin = (np.column_stack([b["spinx"], b["spiny"], b["spinz"]]) * umass * udist**2 / utime
            if all(k in b for k in ("spinx", "spiny", "spinz")) else np.zeros((n, 3)))
    t_form = b["tbirth"] * utime if "tbirth" in b else np.full(n, np.nan)
    return SinkState(np.arange(n), b["m"] * umass, pos, vel, spin, t_form)


register(PhantomBackend())


def alpha_range(spec: CaseSpec) -> tuple[float, float]:
    """Phantom's (alpha, alphamax) for the case: its Cullen & Dehnen switch between
    ``sph.av_alpha_min`` and ``sph.av_alpha_max`` when a switch is on, else pinned at
    ``sph.av_alpha`` (Phantom has the signal-velocity form only: docs/phantom.md)."""
    s = spec.sph
    if s.av_switch != "none":
        return s.av_alpha_min, s.av_alpha_max
    return s.av_alpha, s.av_alpha


def phantom_units(spec: CaseSpec) -> tuple[float, float, float]:
    """(udist, umass, utime) [cgs] for a case: the cloud radius, M_sun and G = 1
    with Phantom's G."""
    udist, umass = spec.cloud.radius, M_SUN
    return udist, umass, math.sqrt(udist**3 / (G_PHANTOM * umass))


def _ieos(spec: CaseSpec) -> int:
    """Phantom's ieos for the case: 1 (isothermal) or 8 (its piecewise barotropic law,
    the paper's eqs. 8-9 with the breaks below)."""
    return {"isothermal": 1, "barotropic": 8}[spec.eos.kind]


def _eos_rows(spec: CaseSpec) -> list[tuple[str, str, str]]:
    """The .in file's EOS options.  Phantom's ieos = 8 is P = polyk rho below rhocrit1
    and a pressure-continuous polytrope of index gamma1 up to rhocrit2, gamma2 up to
    rhocrit3, ... (src/main/eos_barotropic.f90): the paper's law with rhocrit1 = rho_1,
    rhocrit2 = rho_2, gamma1 = 7/5 and 5/3 for every index above rho_2, and no warm
    medium (rhocrit0 = 0, polyk2 = 0 in the dump)."""
    if spec.eos.kind == "isothermal":
        return [("ieos", "1", "isothermal; c_s^2 = polyk from the dump header"),
                ("mu", "2.381", "mean molecular weight (unused by ieos = 1)")]
    e = eos_params(spec)
    # Phantom needs rhocrit2 < rhocrit3 < rhocrit4; above rho_2 every index is 5/3
    rho3 = max(1e-3, 10.0 * e.rho2)
    g1, g2 = f"{GAMMA_1:.15f}", f"{GAMMA_2:.15f}"
    return [
        ("ieos", "8", "piecewise barotropic, pressure continuous (sphgrid eos.kind)"),
        ("mu", "2.381", "mean molecular weight (unused by ieos = 8)"),
        ("drhocrit", "0.000", "no warm-medium transition"),
        ("rhocrit0", "0.000", "no warm medium (polyk2 = 0)"),
        ("rhocrit1", f"{e.rho1:.6E}", "rho_1 = eos.tau * eos.rho_1_unit [g/cm^3]"),
        ("rhocrit2", f"{e.rho2:.6E}", "rho_2 = eos.rho_2 [g/cm^3]"),
        ("rhocrit3", f"{rho3:.6E}", "index unchanged here (5/3 on both sides)"),
        ("rhocrit4", f"{10.0 * rho3:.6E}", "index unchanged here (5/3 on both sides)"),
        ("gamma1", g1, "7/5 between rho_1 and rho_2"),
        ("gamma2", g2, "5/3 above rho_2"),
        ("gamma3", g2, "5/3"),
        ("gamma4", g2, "5/3"),
    ]


def sink_values(spec: CaseSpec, hfact: float) -> dict[str, float]:
    """The case's SPH sink parameters as sphgrid's SPH resolves them (cgs): creation
    density ``rho_create``, accretion radius ``r_acc`` and softening length ``eps``
    (Newtonian beyond 2 eps), from :func:`sph.sinks.sink_setup`."""
    from types import SimpleNamespace

    from cases.derived import cloud_mass, critical_density
    from cases.sinks import sink_params
    from sph.sinks import sink_setup

    n = spec.sph.n_particles
    m_tot = cloud_mass(spec)
    rho_crit = critical_density(m_tot, n, spec.sph.n_neigh, spec.eos.cs)
    cgs = SimpleNamespace(density=1.0, length=1.0)
    ks = sink_setup(sink_params(spec), cgs, m_tot / n, hfact, spec.sph.h_min, rho_crit,
                    spec.sph.force_factor)
    return {"rho_create": ks.rho_create, "r_acc": ks.r_acc, "eps": ks.eps}


def _sink_rows(spec: CaseSpec, hfact: float) -> list[tuple[str, str, str]]:
    """The .in file's sink options: none created unless ``sinks.enabled``; then Phantom's
    creation (Bate, Bonnell & Price 1995 tests, as sphgrid's) at sphgrid's creation
    density, accretion radius h_acc = r_acc, no new sink within r_crit = r_acc of another,
    and spline softening of length eps for sink-gas and sink-sink gravity (Phantom
    softens within 2 h_soft, as sphgrid within 2 eps; Phantom raises a sink-gas softening
    to the gas particle's h, sphgrid does not: docs/phantom.md)."""
    if not spec.sinks.enabled:
        return [("isink_potential", "0", "sink potential"),
                ("icreate_sinks", "0", "no sink creation (sinks.enabled = false)"),
                ("h_soft_sinksink", "0.000", "softening length between sink particles"),
                ("f_acc", "0.800", "particles < f_acc*h_acc accreted without checks")]
    v = sink_values(spec, hfact)
    udist = spec.cloud.radius
    return [
        ("isink_potential", "0", "sink potential 1/r, spline-softened"),
        ("icreate_sinks", "1", "sink creation on (sinks.enabled)"),
        ("rho_crit_cgs", f"{v['rho_create']:.6E}", "creation density [g/cm^3] (sinks.rho_create, "
         "0: rho_crit of eq. 7 at this N)"),
        ("r_crit", f"{v['r_acc'] / udist:.6E}", "no new sink within this of another (= h_acc)"),
        ("h_acc", f"{v['r_acc'] / udist:.6E}", f"accretion radius ({v['r_acc']:.4e} cm)"),
        ("h_soft_sinkgas", f"{v['eps'] / udist:.6E}", "softening length sink-gas (eps)"),
        ("h_soft_sinksink", f"{v['eps'] / udist:.6E}", "softening length sink-sink (eps)"),
        ("f_acc", "0.800", "particles < f_acc*h_acc accreted without checks (Phantom's "
         "default; sphgrid checks every particle)"),
    ]


def _in_file(name: str, spec: CaseSpec, t_end_tff: float, utime: float,
             hfact: float) -> str:
    """The Phantom .in parameter file of an exported case."""
    t_unit = spec.time.t_ff_quoted / utime
    rows = [
        ("logfile", f"{name}01.log", "file to which output is directed"),
        ("dumpfile", f"{name}_00000.tmp", "dump file to start from"),
        ("tmax", f"{t_end_tff * t_unit:.6f}", f"end time ({t_end_tff} t_ff quoted)"),
        ("dtmax", f"{spec.output.snapshot_every * t_unit:.6f}",
         f"time between dumps ({spec.output.snapshot_every} t_ff)"),
        ("nmax", "-1", "maximum number of timesteps"),
        ("nout", "-1", "write dumpfile every n dtmax"),
        ("twallmax", "000:00", "maximum wall time"),
        ("nfulldump", "1", "full dump every n dumps (all full: sphgrid imports velocities)"),
        ("iverbose", "0", "verboseness of log"),
        ("dtwallmax", "024:00", "maximum wall time between dumps"),
        ("C_cour", "0.300", "Courant factor (sphgrid: sph.courant)"),
        ("C_force", "0.250", "dt_force factor (sphgrid: sph.force_factor)"),
        ("tolv", "1.000E-02", "tolerance on v iterations in timestepping"),
        ("tree_accuracy", f"{spec.sph.theta:.3f}", "tree opening criterion (sphgrid: sph.theta)"),
        ("hfact", f"{hfact:.4f}", f"h = hfact (m/rho)^(1/3): {spec.sph.n_neigh} neighbours"),
        ("tolh", "1.000E-04", "tolerance on h-rho iterations"),
        ("alpha", f"{alpha_range(spec)[0]:.3f}", "MINIMUM shock viscosity parameter"),
        ("alphamax", f"{alpha_range(spec)[1]:.3f}", "MAXIMUM shock viscosity parameter"),
        ("beta", f"{spec.sph.av_beta:.3f}", "non-linear shock viscosity parameter"),
        *_eos_rows(spec),
        *_sink_rows(spec, hfact),
        ("iexternalforce", "0", "no external force"),
        ("irealvisc", "0", "no physical viscosity"),
        ("shearparam", "0.100", "unused"),
        ("bulkvisc", "0.000", "unused"),
        ("rkill", "-1.000", "no particle removal"),
        ("curlv", "F", "output curl v in dump files"),
        ("track_lum", "F", "write du/dt to dump files"),
        ("gw", "F", "calculate gravitational wave strain"),
    ]
    head = (f"# Phantom runtime options for sphgrid case '{spec.name}' (written by "
            f"sphgrid export, {time.strftime('%Y-%m-%d')})\n"
            "# Build: SETUP=empty GRAVITY=yes ISOTHERMAL=yes IND_TIMESTEPS=yes KERNEL=cubic\n"
            "# Options not present assume their default values\n\n")
    return head + "".join(f"{k:>20} = {v:>14}    ! {doc}\n" for k, v, doc in rows)


def export_phantom(spec: CaseSpec, out: Path, t_end_tff: float, name: str) -> list[Path]:
    """Write ``NAME_00000.tmp`` (a Phantom full dump of the case's particles) and
    ``NAME.in`` into ``out``; returns the files written.

    The particles are sphgrid's own initial conditions (``make_particles``): the
    same lattice, m=2 azimuthal displacement and rotation.  h is the uniform-
    density estimate ``hfact (m / rho0)^(1/3)``; Phantom solves h and rho on start.
    """
    from sph.density import h_factor

    udist, umass, utime = phantom_units(spec)
    p = make_particles(spec)
    n = p.n
    hfact = h_factor(spec.sph.n_neigh)
    m = float(p.mass[0])
    if not np.allclose(p.mass, m, rtol=1e-12):
        raise PeerFileError("export to phantom needs equal-mass particles")
    h = hfact * (m / rho0(spec)) ** (1.0 / 3.0)
    uvel = udist / utime
    cs2 = (spec.eos.cs / uvel) ** 2
    ids = np.arange(1, n + 1, dtype=np.int64)
    header = [
        ("int", "nparttot", n), ("int", "ntypes", 1), ("int", "npartoftype", [n]),
        ("int", "nblocks", 1), ("int", "nptmass", 0), ("int", "ndustlarge", 0),
        ("int", "ndustsmall", 0), ("int", "idtmax_n", 1), ("int", "idtmax_frac", 0),
        ("int", "idumpfile", 0), ("int", "isink", 0),
        ("int8", "nparttot", n), ("int8", "ntypes", 1), ("int8", "npartoftype", [n]),
        ("int4", "iexternalforce", 0), ("int4", "ieos", _ieos(spec)),
        ("real", "time", 0.0),
        ("real", "dtmax", spec.output.snapshot_every * spec.time.t_ff_quoted / utime),
        ("real", "rhozero", rho0(spec) / (umass / udist**3)), ("real", "hfact", hfact),
        ("real", "tolh", 1e-4), ("real", "C_cour", spec.sph.courant),
        ("real", "C_force", spec.sph.force_factor), ("real", "alpha", alpha_range(spec)[0]),
        ("real", "alphau", 0.0), ("real", "alphaB", 0.0), ("real", "massoftype", [m / umass]),
        ("real", "Bextx", 0.0), ("real", "Bexty", 0.0), ("real", "Bextz", 0.0),
        ("real", "dum", 0.0), ("real", "get_conserv", 1.0), ("real", "mtot_in", 0.0),
        ("real", "etot_in", 0.0), ("real", "angtot_in", 0.0), ("real", "totmom_in", 0.0),
        ("real", "gamma", 1.0), ("real", "RK2", 1.5 * cs2), ("real", "polyk2", 0.0),
        ("real", "qfacdisc", 0.75), ("real", "qfacdisc2", 0.75), ("real", "cs_min", 0.0),
        ("real8", "udist", udist), ("real8", "umass", umass), ("real8", "utime", utime),
        ("real8", "umagfd", 1.0),
    ]
    block1 = [("real", "x", p.pos[:, 0] / udist), ("real", "y", p.pos[:, 1] / udist),
              ("real", "z", p.pos[:, 2] / udist), ("real", "vx", p.vel[:, 0] / uvel),
              ("real", "vy", p.vel[:, 1] / uvel), ("real", "vz", p.vel[:, 2] / uvel),
              ("real4", "h", np.full(n, h / udist)), ("int8", "iorig", ids)]
    fileid = (f"FT:Phantom:sphgrid-export:case {spec.name} (hydro+grav): "
              f"{time.strftime('%d/%m/%Y %H:%M:%S')}")
    out.mkdir(parents=True, exist_ok=True)
    dump = out / f"{name}_00000.tmp"
    write_dump(dump, fileid, header, [block1, []])
    infile = out / f"{name}.in"
    infile.write_text(_in_file(name, spec, t_end_tff, utime, hfact))
    return [dump, infile]


def describe_export(spec: CaseSpec, name: str) -> dict[str, Any]:
    """Numbers the export's README states (units and the time of 1 t_ff in code units)."""
    udist, umass, utime = phantom_units(spec)
    return {"udist": udist, "umass": umass, "utime": utime,
            "t_ff_code": spec.time.t_ff_quoted / utime, "run": f"phantom {name}.in"}
