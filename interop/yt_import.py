"""``sphgrid import yt``: any snapshot yt opens (Enzo, RAMSES, FLASH, GADGET, ...).

Optional extra: ``pip install 'sphgrid[yt]'``.  ``yt.load(path)`` opens the file
with whichever frontend claims it, and the importer trusts that frontend's
units and fields (all values converted to cgs):

- mesh codes (patch-based AMR such as Enzo and FLASH, octrees such as RAMSES):
  the leaf cells of ``ds.all_data()`` (each point of the domain once, in yt's
  sense), with their centres (``("index", "x")`` ...), widths (``("index",
  "dx")``), ``("gas", "density")`` and ``("gas", "velocity_x")`` ...; the
  potential when the frontend has one (``("gravity", "Potential")`` or
  ``("gas", "gravitational_potential")``); measured by
  :mod:`interop.measure_cells`;
- particle codes: the first SPH particle type of the dataset (``ds._sph_ptypes``,
  else ``"gas"`` or ``"PartType0"``), positions, velocities, masses, ids, and
  yt's ``smoothing_length`` (the kernel's support radius in yt, so sphgrid's
  h = H / 2 seeds its own h-rho solve), measured by
  :mod:`interop.measure_particles`.

The origin is put at the centre of yt's domain (where sphgrid's exports and a
box-centred set-up put the cloud).  The level of a cell is counted from the
coarsest cell width present (RAMSES's ``levelmin`` is level 0).  yt's units are
only as good as the frontend's knowledge: a GADGET file is read by yt with its
default cosmological units unless told otherwise, so GADGET-family files are
imported with ``gadget-hdf5`` instead (it reads the units the files state).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .backends import Backend, ParticleSnapshot, register
from .errors import PeerFileError
from .measure_cells import CellSnapshot

#: Fields tried, in order, for the gravitational potential of a mesh dataset.
POTENTIAL_FIELDS = (("gravity", "Potential"), ("gas", "gravitational_potential"))


def _yt():
    try:
        import yt
    except ImportError:
        raise PeerFileError("format yt needs yt, which is not installed: "
                            "pip install 'sphgrid[yt]'") from None
    return yt


def _gadget_unit_base(path: Path) -> dict | None:
    """The units a GADGET-HDF5 file states (Header or Parameters), as yt's ``unit_base``."""
    import h5py

    from .gadget import GADGET_UNITS

    with h5py.File(path, "r") as f:
        for grp in ("Header", "Parameters"):
            if grp in f and all(k in f[grp].attrs for k in GADGET_UNITS):
                return {k: float(np.ravel(f[grp].attrs[k])[0]) for k in GADGET_UNITS}
    return None


def load(path: Path):
    """``yt.load(path)``; :class:`PeerFileError` naming the file when yt cannot open it.

    yt's GADGET-HDF5 frontend ignores the units a file states and assumes GADGET's
    cosmological defaults; when it claims the file, the file's own
    ``UnitLength_in_cm``, ``UnitMass_in_g``, ``UnitVelocity_in_cm_per_s`` are passed
    to it as ``unit_base`` (and a file without them is refused, as by
    ``gadget-hdf5``)."""
    yt = _yt()
    yt.set_log_level(40)
    try:
        ds = yt.load(str(path))
        if type(ds).__name__ == "GadgetHDF5Dataset":
            unit_base = _gadget_unit_base(path)
            if unit_base is None:
                raise PeerFileError(f"{path}: expected GADGET unit attributes (yt would "
                                    "assume kpc, 1e10 M_sun, km/s), found none")
            ds = yt.load(str(path), unit_base=unit_base)
        return ds
    except PeerFileError:
        raise
    except Exception as exc:  # yt raises its own types (YTUnidentifiedDataType, ...)
        first = (str(exc).strip().splitlines() or [""])[0]  # yt's messages run on
        raise PeerFileError(f"{path}: expected a file yt can open, found "
                            f"{type(exc).__name__}: {first}") from None


def _sph_type(ds) -> str | None:
    """The dataset's first SPH particle type, None for a mesh dataset."""
    _ = ds.index  # the particle types are known once yt has built the index
    types = list(getattr(ds, "_sph_ptypes", ()) or ())
    types += [t for t in ("gas", "PartType0") if t in ds.particle_types]
    for t in types:
        if t in ds.particle_types_raw or t in ds.particle_types:
            return t
    return None


def _provenance(path: Path, ds) -> dict:
    params = {}
    for k, v in dict(getattr(ds, "parameters", {}) or {}).items():
        if isinstance(v, (bool, int, float, str, np.integer, np.floating)):
            params[str(k)] = v.item() if hasattr(v, "item") else v
    code = type(ds).__name__.removesuffix("Dataset") or "yt"
    return {"code": code, "format": "yt", "file": str(path),
            "yt_frontend": type(ds).__name__, "yt_version": _yt().__version__,
            "domain_left_edge_cm": ds.domain_left_edge.to("cm").d.tolist(),
            "domain_right_edge_cm": ds.domain_right_edge.to("cm").d.tolist(),
            "origin_shift": ds.domain_center.to("cm").d.tolist(),
            "parameters": params}


def _cells(path: Path, ds) -> CellSnapshot:
    ad = ds.all_data()
    centre_ = ds.domain_center.to("cm").d
    pos = np.column_stack([ad["index", a].to("cm").d for a in "xyz"]) - centre_
    dx = ad["index", "dx"].to("cm").d
    rho = ad["gas", "density"].to("g/cm**3").d
    vel = np.column_stack([ad["gas", f"velocity_{a}"].to("cm/s").d for a in "xyz"])
    dx0 = float((ds.domain_width[0] / ds.domain_dimensions[0]).to("cm"))
    level = np.rint(np.log2(dx0 / dx)).astype(np.int64)
    if level.min() < 0 or not np.allclose(dx, dx0 / 2.0**level, rtol=1e-9, atol=0):
        raise PeerFileError(f"{path}: expected cells refined by factors of 2, found "
                            "cell widths that are not dx0 / 2^level")
    phi = None
    for fld in POTENTIAL_FIELDS:
        if fld in ds.field_list or fld in ds.derived_field_list:
            phi = ad[fld].to("erg/g").d
            break
    prov = _provenance(path, ds)
    dims = "x".join(str(int(n)) for n in ds.domain_dimensions)
    max_level = int(getattr(ds, "max_level", level.max()))  # allowed, not reached
    prov.update(n_cells=int(rho.size), max_level=max_level, mesh=f"{dims}+{max_level}lev")
    return CellSnapshot(t=float(ds.current_time.to("s")), centre=pos, level=level, dx0=dx0,
                        rho=rho, mom=rho[:, None] * vel, phi=phi, provenance=prov)


def _particles(path: Path, ds, ptype: str) -> ParticleSnapshot:
    ad = ds.all_data()
    centre_ = ds.domain_center.to("cm").d

    def get(name, unit):
        return ad[ptype, name].to(unit).d

    pos = np.column_stack([get(f"particle_position_{a}", "cm") for a in "xyz"]) - centre_
    vel = np.column_stack([get(f"particle_velocity_{a}", "cm/s") for a in "xyz"])
    mass = get("particle_mass", "g")
    fields = {f for _, f in ds.field_list if _ == ptype} | {
        f for t, f in ds.derived_field_list if t == ptype}
    ids = (get("particle_index", "dimensionless").astype(np.int64)
           if "particle_index" in fields else np.arange(mass.size))
    ids = ids - ids.min()
    h = get("smoothing_length", "cm") / 2.0 if "smoothing_length" in fields else None
    prov = _provenance(path, ds)
    prov.update(n_particles=int(mass.size), particle_type=ptype)
    return ParticleSnapshot(t=float(ds.current_time.to("s")), pos=pos, vel=vel, mass=mass,
                            ids=ids, h_peer=h, provenance=prov)


class YtBackend(Backend):
    """Anything yt opens: mesh datasets as leaf cells, SPH datasets as particles."""

    name = "yt"
    kind = ""  # mesh or particles: decided per dataset (interop.importer)
    code = ""  # the frontend's code, from the dataset

    def guess_can_open(self, path: Path) -> bool:
        """Never guessed: ``yt`` is asked for by name (its frontends claim many files)."""
        return False

    def open(self, path: Path, spec=None) -> CellSnapshot | ParticleSnapshot:
        path = Path(path)
        ds = load(path)
        try:
            ptype = _sph_type(ds)
            return _particles(path, ds, ptype) if ptype else _cells(path, ds)
        except PeerFileError:
            raise
        except Exception as exc:  # a field the frontend lacks, units it cannot convert
            first = (str(exc).strip().splitlines() or [""])[0]
            raise PeerFileError(f"{path}: yt opened it as {type(ds).__name__} but "
                                f"{type(exc).__name__}: {first}") from None


register(YtBackend())
