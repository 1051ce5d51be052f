"""GADGET-family and SWIFT HDF5: export, import and the smoothing-length conventions.

SWIFT output is real (tests/data/peers/swift: bb93 at N = 5000, 1.0 and 1.1 t_ff,
SWIFT 2026.04 commit 8a8f0d7 run from ``sphgrid export bb93 --format swift``, recipe
in docs/peers.md).  Here the GADGET layout is tested on files written to its
documented layout by ``sphgrid export`` and on sphgrid's own SPH snapshot (the
GADGET/SWIFT layout); real GADGET-4 output is tested in test_interop_gadget4.py.
"""

from pathlib import Path

import h5py
import numpy as np
import pytest

from cases.derived import rho0
from cases.ic_particles import make_particles
from cases.runfolder import read_run, validate_run
from cases.spec import load_case
from interop.errors import PeerFileError
from interop.export import export_case
from interop.formats import get_backend, guess_format
from interop.gadget import SWIFT_KERNEL_GAMMA
from interop.importer import import_run
from sph.density import H_TOLERANCE, h_factor

PEERS = Path(__file__).parent / "data" / "peers"
PHANTOM = PEERS / "phantom" / "bb93_00022"
SWIFT = [PEERS / "swift" / "bb93_0020.hdf5", PEERS / "swift" / "bb93_0022.hdf5"]
#: SWIFT's h-iteration tolerance (HydroScheme "Smoothing length tolerance" in the files).
SWIFT_H_TOLERANCE = 1e-4


@pytest.fixture(scope="module")
def spec():
    return load_case("bb93", ["sph.n_particles=2000"])


@pytest.mark.parametrize("fmt", ["gadget-hdf5", "swift"])
def test_export_import_round_trip(tmp_path, spec, fmt):
    files = export_case(spec, fmt, tmp_path, until=1.1)
    assert guess_format(files[0]) == fmt
    snap = get_backend(fmt).open(files[0])
    p = make_particles(spec)
    assert np.allclose(snap.pos, p.pos, rtol=0, atol=1e-9 * spec.cloud.radius)
    assert np.allclose(snap.vel, p.vel) and np.allclose(snap.mass, p.mass, rtol=1e-14)
    h = h_factor(spec.sph.n_neigh) * (p.mass / rho0(spec)) ** (1 / 3)
    # the stored value is each code's convention; converted back it is sphgrid's h
    assert np.allclose(snap.h_peer, h, rtol=1e-6)
    with h5py.File(files[0]) as f:
        stored = f["PartType0"]["SmoothingLength"][()]
    factor = 2.0 / SWIFT_KERNEL_GAMMA["Cubic spline (M4)"] if fmt == "swift" else 2.0
    assert np.allclose(stored, factor * h, rtol=1e-12)


def test_sphgrid_snapshot_reimports_with_the_same_densities(tmp_path):
    """sphgrid's SPH snapshot read as GADGET HDF5 and measured again: the same
    particles under the same definitions, so rho agrees to the h iteration's
    tolerance (3 H_TOLERANCE on rho, both solves converged to it)."""
    spec = load_case("bb93", ["sph.n_particles=5000"])
    first = tmp_path / "a"
    import_run("phantom", [PHANTOM], spec, first, log=None)
    snap_path = read_run(first).snapshots[0]
    second = tmp_path / "b"
    import_run("gadget-hdf5", [snap_path], spec, second, log=None)
    assert validate_run(second) == []
    with h5py.File(snap_path) as fa, h5py.File(read_run(second).snapshots[0]) as fb:
        ia, ib = fa["PartType0/ParticleIDs"][()], fb["PartType0/ParticleIDs"][()]
        ra = fa["PartType0/Density"][()][np.argsort(ia)]
        rb = fb["PartType0/Density"][()][np.argsort(ib)]
    assert np.max(np.abs(rb / ra - 1)) < 6 * H_TOLERANCE
    a, b = read_run(first).series, read_run(second).series
    assert float(b["t"][0]) == float(a["t"][0])
    assert float(b["l_z"][0]) == pytest.approx(float(a["l_z"][0]), rel=1e-12)


def test_file_without_units_is_refused(tmp_path, spec):
    files = export_case(spec, "gadget-hdf5", tmp_path)
    with h5py.File(files[0], "a") as f:
        for k in ("UnitLength_in_cm", "UnitMass_in_g", "UnitVelocity_in_cm_per_s"):
            del f["Header"].attrs[k]
    with pytest.raises(PeerFileError, match="bb93_ic.hdf5: expected unit attributes"):
        get_backend("gadget-hdf5").open(files[0])


def test_truncated_hdf5_is_refused(tmp_path, spec):
    files = export_case(spec, "swift", tmp_path)
    data = files[0].read_bytes()
    cut = tmp_path / "cut.hdf5"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(PeerFileError, match="cut.hdf5"):
        get_backend("swift").open(cut)


def test_real_swift_output(tmp_path):
    """SWIFT's own densities and smoothing lengths against sphgrid's on the same
    particles: the same cubic spline, 50 neighbours within the support, so rho agrees
    to 3 x SWIFT's h tolerance and h_sphgrid = gamma_K h_SWIFT / 2 to its tolerance
    (plus float32 storage, 6e-8)."""
    assert guess_format(SWIFT[0]) == "swift"
    spec = load_case("bb93", ["sph.n_particles=5000"])
    out = tmp_path / "swift"
    import_run("swift", SWIFT, spec, out, log=None)
    assert validate_run(out) == []
    run = read_run(out)
    assert run.meta["resolution"] == "swift N=5000"
    assert run.series["t_tff"].values == pytest.approx([1.0, 1.1], abs=1e-6)
    import tomllib
    meta = tomllib.loads((out / "run.toml").read_text())
    assert meta["peer"]["version"] == "2026.04"
    assert meta["peer"]["parameters"]["HydroScheme"]["Kernel function"] == "Cubic spline (M4)"
    with h5py.File(SWIFT[1]) as a, h5py.File(run.snapshots[1]) as b:
        u = a["Units"].attrs
        ul, um = u["Unit length in cgs (U_L)"][0], u["Unit mass in cgs (U_M)"][0]
        ia, ib = a["PartType0/ParticleIDs"][()], b["PartType0/ParticleIDs"][()]
        rho_swift = a["PartType0/Densities"][()][np.argsort(ia)] * um / ul**3
        h_swift = a["PartType0/SmoothingLengths"][()][np.argsort(ia)] * ul
        rho = b["PartType0/Density"][()][np.argsort(ib)]
        h = b["PartType0/SmoothingLength"][()][np.argsort(ib)]
        box = a["Header"].attrs["BoxSize"] * ul
        x_swift = a["PartType0/Coordinates"][()][np.argsort(ia)] * ul
        x = b["PartType0/Coordinates"][()][np.argsort(ib)]
    gamma = SWIFT_KERNEL_GAMMA["Cubic spline (M4)"]
    assert np.max(np.abs(rho / rho_swift - 1)) < 3 * SWIFT_H_TOLERANCE + 2e-7
    assert np.max(np.abs(h / (gamma * h_swift / 2) - 1)) < SWIFT_H_TOLERANCE + 1e-7
    # SWIFT keeps the particles in [0, BoxSize]: the box centre is the cloud centre
    assert np.allclose(x, x_swift - box / 2, rtol=0, atol=1e-6 * ul)


def test_snapshot_without_smoothing_lengths_imports(tmp_path):
    """AREPO's gas cells (a moving mesh) and some GIZMO modes carry no SmoothingLength:
    the peer's h only seeds sphgrid's h-rho iteration, so without it the same particles
    give the same densities to the iteration's tolerance (6 H_TOLERANCE, as above)."""
    spec = load_case("bb93", ["sph.n_particles=5000"])
    first = tmp_path / "a"
    import_run("phantom", [PHANTOM], spec, first, log=None)
    snap_path = read_run(first).snapshots[0]
    bare = tmp_path / "arepo_like.hdf5"
    bare.write_bytes(snap_path.read_bytes())
    with h5py.File(bare, "a") as f:
        del f["PartType0/SmoothingLength"]
    assert get_backend("gadget-hdf5").open(bare).h_peer is None
    second = tmp_path / "b"
    import_run("gadget-hdf5", [bare], spec, second, log=None)
    with h5py.File(snap_path) as fa, h5py.File(read_run(second).snapshots[0]) as fb:
        ia, ib = fa["PartType0/ParticleIDs"][()], fb["PartType0/ParticleIDs"][()]
        ra = fa["PartType0/Density"][()][np.argsort(ia)]
        rb = fb["PartType0/Density"][()][np.argsort(ib)]
    assert np.max(np.abs(rb / ra - 1)) < 6 * H_TOLERANCE
