"""sphgrid snapshots as yt datasets (interop.yt_data): units, box, mass, a density.

Skipped only where the optional extra is absent (``pip install 'sphgrid[yt]'``;
``make setup`` installs it).

Bounds: masses, sampled densities and yt's kernel interpolation are the same sums or
values, so round-off (1e-9 to 1e-12).  The Phantom dump was written at 1.1 t_ff; its time
goes through Phantom's units, whose G and M_sun (6.672041e-8, 1.9891e33) differ from
ours by up to 1.2e-4 in the time unit: bound 1e-4 (measured 2.8e-6).
"""

from pathlib import Path

import numpy as np
import pytest

yt = pytest.importorskip("yt", reason="yt is not installed (pip install 'sphgrid[yt]')")

from cases.spec import load_case  # noqa: E402
from grid.snapshot import read_levels, sample_levels  # noqa: E402
from interop.importer import import_run  # noqa: E402
from interop.yt_data import yt_dataset  # noqa: E402
from sph.density import density_at_points  # noqa: E402
from sph.snapshot import read_particles  # noqa: E402

PEERS = Path(__file__).parent / "data" / "peers"
yt.set_log_level(40)


@pytest.fixture(scope="module")
def sph_snapshot(tmp_path_factory):
    out = tmp_path_factory.mktemp("yt") / "phantom"
    spec = load_case("bb93", ["sph.n_particles=5000"])
    import_run("phantom", [PEERS / "phantom" / "bb93_00022"], spec, out, log=None)
    return next((out / "snapshots").glob("*.hdf5"))


@pytest.fixture(scope="module")
def grid_snapshot(tmp_path_factory):
    """sphgrid's own grid snapshot at t = 0 with the first subgrid 4x finer than the base."""
    import grid

    spec = load_case("bb93", ["grid.base_cells=16", "grid.levels=2", "grid.sub_nx=16",
                              "grid.sub_ny=16", "grid.sub_nz=16"])
    solver = grid.build_solver(spec)
    path = tmp_path_factory.mktemp("yt") / "grid.hdf5"
    solver.write_snapshot(path, {})
    return path, solver.diagnostics()


def test_sph_units_box_mass_and_density(sph_snapshot):
    ds = yt_dataset(sph_snapshot)
    p = read_particles(sph_snapshot)
    assert not any(ds.periodicity)
    assert float(ds.domain_left_edge.in_units("cm")[0]) < 0 < float(
        ds.domain_right_edge.in_units("cm")[0])
    assert float(ds.current_time.in_units("s")) == pytest.approx(1.1 * 1.0774e12, rel=1e-4)
    mass = float(ds.all_data()["gas", "mass"].sum().in_units("g"))
    assert mass == pytest.approx(p["mass"].sum(), rel=1e-12)
    # yt's SPH interpolation at the origin = sphgrid's kernel sum there (rho_cen):
    # the same cubic spline with yt's smoothing length = 2 h
    e = 1e12
    ag = ds.arbitrary_grid([-e] * 3, [e] * 3, [1, 1, 1])
    rho_yt = float(ag["gas", "density"].in_units("g/cm**3")[0, 0, 0])
    rho_cen = density_at_points(np.zeros((1, 3)), p["pos"], p["mass"], p["h"])[0]
    assert rho_yt == pytest.approx(rho_cen, rel=1e-9)


def test_grid_amr_with_filler_level(grid_snapshot):
    path, diag = grid_snapshot
    ds = yt_dataset(path)
    levels = read_levels(path)
    assert ds.index.max_level == 3  # base, filler (2x), the 4x subgrid, its 2x child
    assert not any(ds.periodicity)
    mass = float(ds.all_data()["gas", "mass"].sum().in_units("g"))
    # each cell counted once, finest level wins: sphgrid's hierarchy mass
    assert mass == pytest.approx(diag["mass"], rel=1e-12)
    pts = np.array([[1e15, 2e15, -3e15], [4e16, -1e16, 2e16], [-8e16, 0.0, 5e16]])
    ref = sample_levels(levels, pts)
    got = [float(ds.find_field_values_at_point([("gas", "density")],
                                               ds.arr(pt, "cm"))[0].in_units("g/cm**3"))
           for pt in pts]
    assert np.allclose(got, ref, rtol=1e-12)


def test_imported_athena_snapshot_opens(tmp_path):
    files = [PEERS / "athena" / "bb93.out2.00022.athdf"]
    out = tmp_path / "ath"
    import_run("athena++", files, load_case("bb93"), out, log=None)
    snap = next((out / "snapshots").glob("*.hdf5"))
    ds = yt_dataset(snap)
    levels = read_levels(snap)
    assert ds.index.max_level == 2
    pt = np.array([[1e15, -2e15, 5e14]])
    got = float(ds.find_field_values_at_point([("gas", "density")], ds.arr(pt[0], "cm"))[0])
    assert got == pytest.approx(sample_levels(levels, pt)[0], rel=1e-12)
