"""What plain ``yt.load`` makes of sphgrid's SPH snapshots, and why the helper exists.

sphgrid's SPH snapshots state their units twice: GADGET's ``UnitLength_in_cm``,
``UnitMass_in_g``, ``UnitVelocity_in_cm_per_s`` in ``Header`` and SWIFT's
``Units`` group.  yt 4's GADGET-HDF5 frontend, which claims them, reads
neither: its units come only from the ``unit_base`` argument (default 1 kpc,
1e10 M_sun, 1 km/s), its box is always periodic and [0, BoxSize] (unless a
``bounding_box`` is passed), and its smoothing length is the kernel's support
radius.  The frontends that do read units from a file need the file to claim
another code (SWIFT: ``Header/Code = "SWIFT"``, a box fixed at [0, BoxSize];
AREPO: a Voronoi mesh, smoothing lengths made from cell volumes).  So no
attribute makes ``yt.load(path)`` right, and :func:`interop.yt_data.yt_dataset`
builds the dataset instead (tests/test_yt_data.py).  These tests pin yt's
behaviour: if a yt release reads the units, the first one fails and the docs
(docs/peers.md, "yt") must change.
"""

from pathlib import Path

import h5py
import numpy as np
import pytest

yt = pytest.importorskip("yt", reason="yt is not installed (pip install 'sphgrid[yt]')")

from cases.spec import load_case  # noqa: E402
from interop.gadget import GADGET_UNITS, SWIFT_UNITS  # noqa: E402
from interop.importer import import_run  # noqa: E402
from interop.yt_data import yt_dataset  # noqa: E402
from sph.snapshot import read_particles  # noqa: E402

PEERS = Path(__file__).parent / "data" / "peers"
KPC_CM = 3.0856775809623245e21
KM_S = 1e5
yt.set_log_level(40)


@pytest.fixture(scope="module")
def snapshot(tmp_path_factory):
    out = tmp_path_factory.mktemp("plain") / "phantom"
    spec = load_case("bb93", ["sph.n_particles=5000"])
    import_run("phantom", [PEERS / "phantom" / "bb93_00022"], spec, out, log=None)
    return next((out / "snapshots").glob("*.hdf5"))


def test_the_snapshot_states_its_cgs_units(snapshot):
    with h5py.File(snapshot) as f:
        assert [float(f["Header"].attrs[k]) for k in GADGET_UNITS] == [1.0, 1.0, 1.0]
        assert [float(f["Units"].attrs[k]) for k in SWIFT_UNITS] == [1.0, 1.0, 1.0]


def test_plain_yt_load_ignores_them(snapshot):
    """yt.load alone: GADGET's default units and a periodic [0, BoxSize] box."""
    ds = yt.load(str(snapshot))
    with h5py.File(snapshot) as f:
        t_file = float(f["Header"].attrs["Time"])
    assert type(ds).__name__ == "GadgetHDF5Dataset"
    assert float(ds.length_unit.to("cm")) == pytest.approx(KPC_CM, rel=1e-12)
    # t read as Time x 1 kpc / (1 km/s): 1.185e12 s becomes 3.66e28 s
    assert float(ds.current_time.to("s")) == pytest.approx(t_file * KPC_CM / KM_S, rel=1e-9)
    assert all(ds.periodicity)
    assert float(ds.domain_left_edge[0]) == 0.0


def test_unit_base_fixes_units_but_not_the_box(snapshot):
    """With the file's own units as unit_base, t and mass are cgs, but the box stays
    periodic [0, BoxSize] while sphgrid's particles are centred on the origin."""
    with h5py.File(snapshot) as f:
        unit_base = {k: float(f["Header"].attrs[k]) for k in GADGET_UNITS}
        t_file = float(f["Header"].attrs["Time"])
    ds = yt.load(str(snapshot), unit_base=unit_base)
    p = read_particles(snapshot)
    assert float(ds.current_time.to("s")) == pytest.approx(t_file, rel=1e-12)
    ad = ds.all_data()
    assert float(ad["gas", "mass"].sum().to("g")) == pytest.approx(p["mass"].sum(), rel=1e-12)
    assert all(ds.periodicity)
    assert float(ad["PartType0", "Coordinates"].to("cm").min()) < float(ds.domain_left_edge[0])
    assert np.min(p["pos"]) < 0


def test_the_helper_is_right_without_arguments(snapshot):
    ds = yt_dataset(snapshot)
    with h5py.File(snapshot) as f:
        t_file = float(f["Header"].attrs["Time"])
    assert float(ds.current_time.to("s")) == pytest.approx(t_file, rel=1e-12)
    assert not any(ds.periodicity)
    assert float(ds.domain_left_edge.to("cm")[0]) < 0
