"""Athena++ (Stone et al. 2020): import its athdf outputs, export a case for from_array.

athdf layout (Athena++ ``src/outputs/athena_hdf5.cpp``), read with h5py:

- root attributes ``Time``, ``NumCycles``, ``RootGridX1/X2/X3`` (min, max,
  ratio), ``RootGridSize``, ``NumMeshBlocks``, ``MeshBlockSize``, ``MaxLevel``,
  ``Coordinates``, ``DatasetNames``, ``NumVariables``, ``VariableNames``;
- datasets ``Levels`` (blocks,) (0: root), ``LogicalLocations`` (blocks, 3),
  ``x1f`` (blocks, nx1 + 1) ... face coordinates, ``x1v`` ... centres, and per
  dataset name (``prim``, ``cons``, ``uov``) an array (variables, blocks, nx3,
  nx2, nx1): z first.  Static and adaptive refinement give the same layout
  (one entry per meshblock, finer blocks listed in place of their parent);
  only leaf blocks are written, so each cell of the domain is covered once.

Units: Athena++ has none (athdf files carry neither units nor the input
parameters).  The export writes the case in sphgrid's code units (length R,
mass M, G = 1: ``four_pi_G = 4 pi``) and the importer converts with the units
the export of the case would use (:func:`athena_units`), or, for a run started
otherwise, with the length, mass and time units given to it
(:class:`interop.backends.PeerUnits`, ``sphgrid import --unit-length ...``).

Data: athdf files hold single-precision (the default build: fields, face
coordinates, even ``Time`` and ``RootGridX1``) or double-precision (``-h5double``)
values; all are read as float64 so that sums over the blocks are done in double
precision, and cell sizes and corners are computed from the root grid, level and
logical location rather than from differences of single-precision faces.

The export writes ``NAME_ic.athdf``: the initial conserved variables (density,
momenta) per meshblock in Athena++'s MeshBlock order (depth-first Z order of
the block tree, the ``gid`` from_array reads by), in the athdf layout so the
importer reads it too, and ``athinput.NAME``, the input file for a build with
``--prob=from_array --eos=isothermal --grav=mg -hdf5``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from cases.derived import cloud_mass
from cases.geometry import LevelGeometry
from cases.ic_grid import cell_averaged_density, face_velocities
from cases.spec import CaseSpec
from cases.units import CodeUnits

from .backends import Backend, MeshBlock, MeshSnapshot, PeerUnits, register
from .errors import PeerFileError, expected

#: Root cells per axis and cells per meshblock of the export.
ROOT_CELLS = 32
BLOCK_CELLS = 8
#: Attributes every athdf file has.
REQUIRED_ATTRS = ("Time", "RootGridX1", "RootGridX2", "RootGridX3", "RootGridSize",
                  "NumMeshBlocks", "MeshBlockSize", "DatasetNames", "VariableNames",
                  "NumVariables")


def athena_units(spec: CaseSpec) -> CodeUnits:
    """The code units of an exported case: length R, mass M, G = 1 (sphgrid's G)."""
    return CodeUnits(length=spec.cloud.radius, mass=cloud_mass(spec))


def _dec(v: Any) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


class AthenaBackend(Backend):
    """Athena++ athdf (HDF5) outputs with ``prim`` or ``cons`` variables."""

    name = "athena++"
    kind = "grid"
    code = "Athena++"

    def guess_can_open(self, path: Path) -> bool:
        if not h5py.is_hdf5(path):
            return False
        with h5py.File(path, "r") as f:
            return "LogicalLocations" in f and "RootGridSize" in f.attrs

    accepts_units = True

    def open(self, path: Path, spec: CaseSpec | None = None,
             units: CodeUnits | None = None) -> MeshSnapshot:
        """Read one athdf file in the code units ``units`` (cgs length, mass, time),
        by default those of the export of ``spec`` (:func:`athena_units`: R, M, G = 1)."""
        path = Path(path)
        source = "given" if units is not None else "case export"
        if units is None and spec is not None:
            units = athena_units(spec)
        try:
            ok = h5py.is_hdf5(path)
        except OSError:
            ok = False
        if not ok:
            raise expected(path, "an Athena++ athdf (HDF5) file", "no HDF5 signature "
                           "(truncated or foreign file)")
        try:
            with h5py.File(path, "r") as f:
                snap = self._read(path, f, units)
                snap.provenance["units"]["source"] = source
                return snap
        except (OSError, KeyError, ValueError, TypeError) as exc:
            if isinstance(exc, PeerFileError):
                raise
            raise expected(path, "a readable Athena++ athdf file",
                           f"{type(exc).__name__}: {exc}") from None

    def _read(self, path: Path, f: h5py.File, units: CodeUnits | None) -> MeshSnapshot:
        missing = [a for a in REQUIRED_ATTRS if a not in f.attrs]
        if missing or "LogicalLocations" not in f:
            raise expected(path, "the athdf attributes " + ", ".join(REQUIRED_ATTRS),
                           "no " + ", ".join(missing or ["LogicalLocations"]))
        if _dec(f.attrs.get("Coordinates", b"cartesian")) != "cartesian":
            raise expected(path, "Cartesian coordinates", _dec(f.attrs["Coordinates"]))
        names = [_dec(x) for x in f.attrs["VariableNames"]]
        datasets = [_dec(x) for x in f.attrs["DatasetNames"]]
        counts = [int(x) for x in f.attrs["NumVariables"]]
        var: dict[str, tuple[str, int]] = {}
        k = 0
        for ds, c in zip(datasets, counts):
            for j in range(c):
                var[names[k + j]] = (ds, j)
            k += c
        if "rho" in var and all(f"vel{i}" in var for i in (1, 2, 3)):
            kind = "prim"
        elif "dens" in var and all(f"mom{i}" in var for i in (1, 2, 3)):
            kind = "cons"
        else:
            raise expected(path, "variables rho, vel1-3 (prim) or dens, mom1-3 (cons)",
                           ", ".join(names) or "none")
        u = units
        if u is None:
            raise PeerFileError(f"{path}: the code units of this Athena++ run are unknown")
        nblocks = int(f.attrs["NumMeshBlocks"])
        levels = f["Levels"][()].astype(int)
        lloc = f["LogicalLocations"][()].astype(np.int64)
        faces = [f[k] for k in ("x1f", "x2f", "x3f")]
        if levels.shape[0] != nblocks or lloc.shape[0] != nblocks or faces[0].shape[0] != nblocks:
            raise expected(path, f"{nblocks} meshblocks in Levels, LogicalLocations and x1f",
                           f"{levels.shape[0]}, {lloc.shape[0]} and {faces[0].shape[0]}")
        xmin, dx0, mb = _root_geometry(path, f)
        # face tolerance: a few ulps of the file's precision at the domain's largest |x|
        xscale = max(abs(float(f.attrs[f"RootGridX{a}"][k])) for a in (1, 2, 3) for k in (0, 1))
        tol = 16.0 * float(np.finfo(faces[0].dtype).eps) * xscale
        xf = [np.asarray(a[()], dtype=np.float64) for a in faces]

        def field(name):
            ds, j = var[name]
            arr = np.asarray(f[ds][j], dtype=np.float64)
            if arr.shape[0] != nblocks:
                raise expected(path, f"{nblocks} meshblocks in dataset {ds}", str(arr.shape))
            return arr

        if kind == "prim":
            rho = field("rho")
            mom = [rho * field(f"vel{i}") for i in (1, 2, 3)]
        else:
            rho = field("dens")
            mom = [field(f"mom{i}") for i in (1, 2, 3)]
        phi = field("phi") if "phi" in var else None
        blocks = []
        for b in range(nblocks):
            # geometry from the root grid, the level and the logical location (exact
            # binary fractions of the root cell); the face arrays, single precision in
            # the default build, only confirm it
            dx = dx0 / 2.0 ** int(levels[b])
            lower = xmin + lloc[b] * mb * dx
            for a in range(3):
                want = lower[a] + np.arange(mb[a] + 1) * dx
                if xf[a].shape[1] != mb[a] + 1 or np.max(np.abs(xf[a][b] - want)) > tol:
                    raise expected(path, "meshblock faces at the place their level and "
                                   "logical location give", f"meshblock {b}, axis {a + 1}")
            # athdf arrays are (z, y, x): transpose to sphgrid's (x, y, z)
            r = np.ascontiguousarray(rho[b].T) * u.density
            m = np.stack([np.ascontiguousarray(c[b].T) for c in mom]) * (u.density * u.velocity)
            p = np.ascontiguousarray(phi[b].T) * u.velocity**2 if phi is not None else None
            blocks.append(MeshBlock(lower=lower * u.length, dx=dx * u.length,
                                    level=int(levels[b]), rho=r, mom=m, phi=p))
        rg = [int(x) for x in f.attrs["RootGridSize"]]
        mb = [int(x) for x in f.attrs["MeshBlockSize"]]
        prov = {"code": self.code, "format": self.name, "file": str(path),
                "mesh": f"{rg[0]}^3+{int(f.attrs.get('MaxLevel', 0))}lev",
                "cycle": int(f.attrs.get("NumCycles", -1)), "variables": kind,
                "root_grid": rg, "meshblock": mb, "n_blocks": nblocks,
                "max_level": int(f.attrs.get("MaxLevel", 0)),
                "units": {"length": u.length, "mass": u.mass, "time": u.time,
                          "g_code": PeerUnits(u.length, u.mass, u.time).g_code}}
        return MeshSnapshot(t=float(f.attrs["Time"]) * u.time, blocks=blocks, provenance=prov)


def _root_geometry(path: Path, f: h5py.File) -> tuple[np.ndarray, float, np.ndarray]:
    """Lower corner (3,), root cell size and meshblock size (3,) of an athdf file (code
    units), refusing anything but a uniform 3D root grid of cubic cells."""
    rg = np.array([int(x) for x in f.attrs["RootGridSize"]])
    mb = np.array([int(x) for x in f.attrs["MeshBlockSize"]])
    if np.any(rg < 2) or np.any(mb < 2):
        raise expected(path, "a 3D mesh", f"root grid {rg.tolist()}, meshblock {mb.tolist()}")
    lims = [np.asarray(f.attrs[f"RootGridX{a}"], dtype=np.float64) for a in (1, 2, 3)]
    if any(lim[2] != 1.0 for lim in lims):
        raise expected(path, "uniform root cells (x1rat = x2rat = x3rat = 1)",
                       ", ".join(f"{lim[2]:g}" for lim in lims))
    dxs = [(lim[1] - lim[0]) / n for lim, n in zip(lims, rg)]
    if not np.allclose(dxs, dxs[0], rtol=1e-12, atol=0.0):
        raise expected(path, "cubic cells", "cell sizes " + ", ".join(f"{d:.6g}" for d in dxs))
    return np.array([lim[0] for lim in lims]), float(dxs[0]), mb


register(AthenaBackend())


# ------------------------------------------------------------------ export
@dataclass(frozen=True)
class BlockLoc:
    """A meshblock: refinement level and logical location at that level."""

    level: int
    lx: tuple[int, int, int]


def static_blocks(nroot: int, levels: int) -> list[BlockLoc]:
    """Leaf meshblocks of a root grid of ``nroot`` blocks per axis with ``levels``
    concentric static refinement regions, region l covering the central half of
    region l - 1 (the same blocks Athena++ builds for ``<refinement1>`` ...).

    Region l (l >= 1) is ``nroot`` blocks of level l wide, centred: logical
    indices [nroot 2^(l-1) - nroot/2, nroot 2^(l-1) + nroot/2); it is aligned with
    whole sibling groups and one parent block surrounds it on every side, so the
    tree is 2:1 balanced without extra blocks.
    """
    if nroot % 4 or nroot < 4:
        raise ValueError("the export needs a root grid of a multiple of 4 blocks per axis")

    def region(level: int) -> range:
        if level == 0:
            return range(0, nroot)
        mid = nroot << (level - 1)
        return range(mid - nroot // 2, mid + nroot // 2)

    out = []
    for lev in range(levels + 1):
        r = region(lev)
        inner = region(lev + 1) if lev < levels else range(0)
        for k in r:
            for j in r:
                for i in r:
                    if lev < levels and all(2 * c in inner for c in (i, j, k)):
                        continue
                    out.append(BlockLoc(lev, (i, j, k)))
    return sorted(out, key=lambda b: _morton(b, levels))


def _morton(b: BlockLoc, max_level: int) -> int:
    """Z-order key of a block's lower corner at the finest level (x the fastest bit)."""
    sh = max_level - b.level
    x, y, z = (c << sh for c in b.lx)
    key = 0
    for bit in range(40):
        key |= ((x >> bit) & 1) << (3 * bit)
        key |= ((y >> bit) & 1) << (3 * bit + 1)
        key |= ((z >> bit) & 1) << (3 * bit + 2)
    return key


def _block_fields(spec: CaseSpec, lower, dx: float, n: int):
    """Cell-averaged density and cell-centre momentum density of one block (cgs)."""
    geo = LevelGeometry(index=0, dx=dx, origin=tuple(lower), shape=(n, n, n), refinement=1)
    rho = cell_averaged_density(geo, spec)
    vx, vy, vz = face_velocities(geo, spec)
    vel = (0.5 * (vx[1:] + vx[:-1]), 0.5 * (vy[:, 1:] + vy[:, :-1]),
           0.5 * (vz[:, :, 1:] + vz[:, :, :-1]))
    return rho, np.stack([rho * v for v in vel])


def export_athena(spec: CaseSpec, out: Path, t_end_tff: float, name: str,
                  levels: int | None = None) -> list[Path]:
    """Write ``NAME_ic.athdf`` and ``athinput.NAME`` into ``out``; returns the files.

    The mesh: a cube of side ``grid.box`` R with ``ROOT_CELLS``^3 root cells in
    ``BLOCK_CELLS``^3 meshblocks and ``levels`` (default ``min(grid.levels, 2)``)
    static refinement regions, each twice finer and half as wide as its parent,
    the first spanning the central half of the box.  Fields: sphgrid's own grid
    initial conditions (cell-averaged density with the ambient medium, rigid
    rotation inside the cloud) averaged to cell centres.
    """
    if spec.eos.kind != "isothermal":
        raise PeerFileError("export to athena++ supports eos.kind = 'isothermal' only: "
                            "its isothermal build has no barotropic law, and a general-EOS "
                            f"build needs a user EOS file (docs/athena.md); not "
                            f"{spec.eos.kind!r} (phantom takes this case: ieos = 8)")
    nlev = min(spec.grid.levels, 2) if levels is None else int(levels)
    u = athena_units(spec)
    half = 0.5 * spec.grid.box * spec.cloud.radius
    nroot = ROOT_CELLS // BLOCK_CELLS
    dx0 = 2.0 * half / ROOT_CELLS
    blocks = static_blocks(nroot, nlev)
    nb, n = len(blocks), BLOCK_CELLS
    cons = np.zeros((4, nb, n, n, n))
    locs = np.zeros((nb, 3), dtype=np.int64)
    levs = np.zeros(nb, dtype=np.int32)
    xf = np.zeros((3, nb, n + 1))
    for g, b in enumerate(blocks):
        dx = dx0 / 2**b.level
        lower = [-half + c * n * dx for c in b.lx]
        rho, mom = _block_fields(spec, lower, dx, n)
        cons[0, g] = (rho / u.density).T
        for a in range(3):
            cons[1 + a, g] = (mom[a] / (u.density * u.velocity)).T
            xf[a, g] = (lower[a] + np.arange(n + 1) * dx) / u.length
        locs[g] = b.lx
        levs[g] = b.level
    out.mkdir(parents=True, exist_ok=True)
    ic = out / f"{name}_ic.athdf"
    with h5py.File(ic, "w") as f:
        f.attrs["Time"] = 0.0
        f.attrs["NumCycles"] = 0
        f.attrs["Coordinates"] = np.bytes_("cartesian")
        for a in range(3):
            f.attrs[f"RootGridX{a + 1}"] = np.array([-half / u.length, half / u.length, 1.0])
        f.attrs["RootGridSize"] = np.array([ROOT_CELLS] * 3, dtype=np.int32)
        f.attrs["NumMeshBlocks"] = np.int32(nb)
        f.attrs["MeshBlockSize"] = np.array([n] * 3, dtype=np.int32)
        f.attrs["MaxLevel"] = np.int32(nlev)
        f.attrs["DatasetNames"] = np.array([b"cons"])
        f.attrs["NumVariables"] = np.array([4], dtype=np.int32)
        f.attrs["VariableNames"] = np.array([b"dens", b"mom1", b"mom2", b"mom3"])
        f.create_dataset("cons", data=cons)
        f.create_dataset("Levels", data=levs)
        f.create_dataset("LogicalLocations", data=locs)
        for a in range(3):
            f.create_dataset(f"x{a + 1}f", data=xf[a])
            f.create_dataset(f"x{a + 1}v", data=0.5 * (xf[a][:, 1:] + xf[a][:, :-1]))
    infile = out / f"athinput.{name}"
    infile.write_text(_athinput(spec, name, t_end_tff, u, half, nlev, ic.name))
    return [ic, infile]


def _athinput(spec: CaseSpec, name: str, t_end_tff: float, u: CodeUnits, half: float,
              nlev: int, ic_name: str) -> str:
    """The Athena++ input file of an exported case (code units: R, M, G = 1)."""
    t_unit = spec.time.t_ff_quoted / u.time
    h = half / u.length
    refinement = "static" if nlev else "none"
    lines = [
        f"<comment>\nproblem   = sphgrid case {spec.name}: {spec.description}",
        "configure = --prob=from_array --eos=isothermal --grav=mg -hdf5 -h5double -omp",
        "\n<sphgrid>",
        f"unit_length = {u.length!r}   # cm (the cloud radius)",
        f"unit_mass   = {u.mass!r}   # g (the cloud mass); G = 1, unit_time = {u.time!r} s",
        f"t_ff_quoted = {t_unit!r}   # code units",
        f"\n<job>\nproblem_id = {name}",
        "\n<output1>\nfile_type  = hst",
        f"dt         = {spec.output.every * t_unit!r}",
        "\n<output2>\nfile_type  = hdf5\nvariable   = prim",
        f"dt         = {spec.output.snapshot_every * t_unit!r}   # "
        f"{spec.output.snapshot_every} t_ff",
        "\n<time>\ncfl_number = 0.3\nnlim       = -1",
        f"tlim       = {t_end_tff * t_unit!r}   # {t_end_tff} t_ff",
        "integrator = vl2\nxorder     = 2\nncycle_out = 100",
        "\n<mesh>",
    ]
    for a in (1, 2, 3):
        lines += [f"nx{a}        = {ROOT_CELLS}", f"x{a}min      = {-h!r}", f"x{a}max      = {h!r}",
                  f"ix{a}_bc     = outflow", f"ox{a}_bc     = outflow"]
    lines += [f"refinement = {refinement}", f"numlevel   = {nlev + 1}"]
    lines += ["\n<meshblock>"] + [f"nx{a}        = {BLOCK_CELLS}" for a in (1, 2, 3)]
    for lev in range(1, nlev + 1):
        w = h / 2**lev
        lines.append(f"\n<refinement{lev}>")
        for a in (1, 2, 3):
            lines += [f"x{a}min      = {-w!r}", f"x{a}max      = {w!r}"]
        lines.append(f"level      = {lev}")
    lines += [
        "\n<hydro>",
        f"iso_sound_speed = {spec.eos.cs / u.velocity!r}   # c_s = {spec.eos.cs} cm/s",
        "\n<gravity>\nmgmode     = FMG\nthreshold  = 1e-8",
    ]
    for a in (1, 2, 3):
        lines += [f"ix{a}_bc     = multipole", f"ox{a}_bc     = multipole"]
    lines += [
        "mporder    = 4",
        "\n<problem>",
        f"four_pi_G      = {4.0 * math.pi!r}",
        f"input_filename = {ic_name}",
        "dataset_cons   = cons\nindex_dens     = 0\nindex_mom1     = 1",
        "index_mom2     = 2\nindex_mom3     = 3\nindex_etot     = 0",
        "dataset_b1     = none\ndataset_b2     = none\ndataset_b3     = none",
    ]
    return "\n".join(lines) + "\n"
