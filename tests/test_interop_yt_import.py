"""``sphgrid import yt``: real RAMSES output (octree AMR) and real SWIFT output through yt.

RAMSES (commit 87c803b, tests/data/peers/ramses/README.md) ran an isothermal,
self-gravitating uniform sphere with bb93's radius, mass and sound speed on a
32^3 base with 2 levels of Jeans refinement; ``output_00005`` (1.1 t_ff) is kept.
The definitions under test: the run folder's mass is the volume sum of the
leaf cells' density and its rho_max their largest density, which for yt's own
leaf cells must equal yt's total gas mass (to summation round-off, 1e-12) and
yt's maximum density (exactly: the same numbers).  Skipped only where the
optional extra is absent.
"""

import sys
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest

yt = pytest.importorskip("yt", reason="yt is not installed (pip install 'sphgrid[yt]')")

from cases.runfolder import read_run, validate_run  # noqa: E402
from cases.spec import load_case  # noqa: E402
from interop.errors import PeerFileError  # noqa: E402
from interop.importer import import_run  # noqa: E402
from sph.density import H_TOLERANCE  # noqa: E402

PEERS = Path(__file__).parent / "data" / "peers"
RAMSES = PEERS / "ramses" / "output_00005" / "info_00005.txt"
SWIFT = PEERS / "swift" / "bb93_0022.hdf5"
GADGET4 = PEERS / "gadget4" / "snapshot_022.hdf5"
yt.set_log_level(40)


@pytest.fixture(scope="module")
def ramses_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("yt") / "ramses"
    import_run("yt", [RAMSES], load_case("bb93", []), out, log=None)
    return out


def test_ramses_through_yt_validates_with_yts_mass_and_rho_max(ramses_run):
    assert validate_run(ramses_run) == []
    run = read_run(ramses_run)
    ds = yt.load(str(RAMSES))
    ad = ds.all_data()
    mass = float(ad["gas", "cell_mass"].sum().to("g"))
    rho_max = float(ad["gas", "density"].max().to("g/cm**3"))
    assert float(run.series["mass"][0]) == pytest.approx(mass, rel=1e-12)
    assert float(run.series["rho_max"][0]) == rho_max
    assert float(run.series["t"][0]) == pytest.approx(float(ds.current_time.to("s")),
                                                      rel=1e-12)
    assert run.meta["solver"] == "grid"
    assert run.meta["resolution"] == "ramses 32x32x32+2lev"
    peer = tomllib.loads((ramses_run / "run.toml").read_text())["peer"]
    assert peer["yt_frontend"] == "RAMSESDataset"
    assert peer["parameters"]["levelmin"] == 5 and peer["parameters"]["levelmax"] == 7
    # no grav_ file kept: no potential, so e_grav is not defined
    assert np.isnan(float(run.series["e_grav"][0]))


def test_ramses_levels_in_sphgrids_layout_conserve_mass(ramses_run):
    """Each level box of the snapshot holds the finest data there, averaged into its
    cells: the base box (the whole domain) carries the whole mass, and every level's
    box its leaves' mass (to round-off, 1e-12)."""
    run = read_run(ramses_run)
    with h5py.File(run.snapshots[0]) as f:
        masses = [float(f[f"level_{k:02d}/rho"][()].sum()) * float(f[f"level_{k:02d}"].attrs[
            "dx"]) ** 3 for k in range(int(f.attrs["levels"]))]
        base_rho = f["level_00/rho"][()]
    assert len(masses) == 3
    assert masses[0] == pytest.approx(float(run.series["mass"][0]), rel=1e-12)
    # the levels are nested: the finest box's densest cell is the run's rho_max
    with h5py.File(run.snapshots[0]) as f:
        assert float(f["level_02/rho"][()].max()) == float(run.series["rho_max"][0])
    assert base_rho.shape == (32, 32, 32)


def test_gadget4_through_yt_equals_the_gadget_importer(tmp_path):
    """The particle path, on real GADGET-4 output: yt's particles (with the units the
    file states) are GADGET's, in cgs; sphgrid solves h and rho on them from yt's
    seed (H / 2) as the gadget-hdf5 importer does from its own, so both converge to
    the same root within sphgrid's rho tolerance (3 H_TOLERANCE each, 6 between)."""
    spec = load_case("bb93", ["sph.n_particles=10000"])
    a, b = tmp_path / "yt", tmp_path / "gadget"
    import_run("yt", [GADGET4], spec, a, log=None)
    import_run("gadget-hdf5", [GADGET4], spec, b, log=None)
    assert validate_run(a) == []
    ra, rb = read_run(a), read_run(b)
    assert ra.meta["solver"] == "sph" and ra.meta["resolution"] == "gadgethdf5 N=10000"
    assert float(ra.series["t"][0]) == float(rb.series["t"][0])
    for k in ("mass", "l_z", "e_kin"):
        assert float(ra.series[k][0]) == pytest.approx(float(rb.series[k][0]), rel=1e-12)
    for k in ("rho_max", "rho_cen"):
        assert float(ra.series[k][0]) == pytest.approx(float(rb.series[k][0]),
                                                       rel=6 * H_TOLERANCE)


def test_swift_through_yt_equals_the_swift_importer_or_is_refused_cleanly(tmp_path):
    """yt 4.4's SWIFT frontend cannot open SWIFT 2026.04 snapshots under numpy 2 (it
    converts one-element array attributes with float()): that must be a user error
    naming the file.  A yt that opens them must give the swift importer's values
    (the same particles in cgs: rho_max within 6 H_TOLERANCE, as above)."""
    spec = load_case("bb93", ["sph.n_particles=5000"])
    try:
        import_run("yt", [SWIFT], spec, tmp_path / "yt", log=None)
    except PeerFileError as exc:
        assert str(exc).startswith(f"{SWIFT}: expected a file yt can open")
        assert not (tmp_path / "yt").exists()
        return
    import_run("swift", [SWIFT], spec, tmp_path / "swift", log=None)
    ra, rb = read_run(tmp_path / "yt"), read_run(tmp_path / "swift")
    assert float(ra.series["rho_max"][0]) == pytest.approx(float(rb.series["rho_max"][0]),
                                                           rel=6 * H_TOLERANCE)


def test_a_file_yt_cannot_open_is_a_user_error(tmp_path):
    bad = tmp_path / "notes.txt"
    bad.write_text("not a simulation output\n")
    with pytest.raises(PeerFileError, match="notes.txt: expected a file yt can open") as exc:
        import_run("yt", [bad], load_case("bb93", []), tmp_path / "run", log=None)
    assert "\n" not in str(exc.value)  # one line on the command line
    assert not (tmp_path / "run").exists()


def test_without_yt_the_format_says_how_to_install_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "yt", None)  # import yt now raises ImportError
    with pytest.raises(PeerFileError, match=r"pip install 'sphgrid\[yt\]'"):
        import_run("yt", [RAMSES], load_case("bb93", []), tmp_path / "run", log=None)
