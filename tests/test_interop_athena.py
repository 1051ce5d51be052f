"""Athena++ import and export on real Athena++ output (tests/data/peers/athena).

The two athdf files are bb93 on a 32^3 root grid with two static refinement
levels (176 meshblocks of 8^3) and multigrid self-gravity at 1.0 and 1.1 t_ff,
written by Athena++ (commit ed4d1e3, build and run recipe in docs/athena.md)
started from ``sphgrid export bb93 --format athena++``.
"""

import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from cases.derived import cloud_mass, rho0
from cases.runfolder import read_run, validate_run
from cases.spec import load_case
from cases.window import Window
from compare.cli import main
from compare.fields import snapshot_to_window
from grid.snapshot import read_levels
from interop.athena import athena_units, static_blocks
from interop.errors import PeerFileError
from interop.export import export_case
from interop.formats import get_backend, guess_format
from interop.importer import import_run
from interop.measure_mesh import level_boxes, measure, series_row

DATA = Path(__file__).parent / "data" / "peers" / "athena"
FILES = [DATA / "bb93.out2.00020.athdf", DATA / "bb93.out2.00022.athdf"]
#: Athena++'s own total mass at t = 0 of this run (bb93.hst, column 3, 6 digits), code units.
ATHENA_HST_MASS_T0 = 1.14375


@pytest.fixture(scope="module")
def spec():
    return load_case("bb93")


@pytest.fixture(scope="module")
def imported(tmp_path_factory, spec):
    out = tmp_path_factory.mktemp("imp") / "athena"
    import_run("athena++", FILES, spec, out, log=None)
    return out


@pytest.fixture(scope="module")
def exported(tmp_path_factory, spec):
    out = tmp_path_factory.mktemp("exp")
    export_case(spec, "athena++", out, until=1.1)
    return out


def test_export_block_order_is_athenas(exported):
    """The meshblock order of the export (gid, which from_array reads by) is the one
    Athena++ itself wrote for the same input."""
    with h5py.File(FILES[0]) as a, h5py.File(exported / "bb93_ic.athdf") as b:
        assert np.array_equal(a["LogicalLocations"][()], b["LogicalLocations"][()])
        assert np.array_equal(a["Levels"][()], b["Levels"][()])
        assert np.allclose(a["x1f"][()], b["x1f"][()], rtol=0, atol=1e-14)
    assert len(static_blocks(4, 2)) == 176


def test_export_initial_state(exported, spec):
    """Mass against Athena++'s own history sum at t = 0 (6 printed digits: 5e-6),
    rho_cen = rho0 (the 8 cells at the origin average cos 2 phi to zero)."""
    snap = get_backend("athena++").open(exported / "bb93_ic.athdf", spec)
    row = series_row(measure(spec, snap))
    assert row["mass"] / cloud_mass(spec) == pytest.approx(ATHENA_HST_MASS_T0, abs=5e-6)
    assert row["rho_cen"] == pytest.approx(rho0(spec), rel=1e-12)
    # rigid rotation inside the cloud: l_z = 2/5 M R^2 Omega to the cell-average error
    lz = 0.4 * cloud_mass(spec) * spec.cloud.radius**2 * spec.cloud.omega
    assert row["l_z"] / lz == pytest.approx(1.0, abs=0.05)
    text = (exported / "athinput.bb93").read_text()
    assert "four_pi_G      = 12.566" in text and "refinement = static" in text


def test_import_is_a_valid_run_folder(imported):
    assert validate_run(imported) == []
    run = read_run(imported)
    assert run.solver == "grid" and run.meta["resolution"] == "athena++ 32^3+2lev"
    # Athena++ writes an output at the end of the first cycle past each output time
    # (dt = 0.0066 t_ff at 1 t_ff in this run), and the last one at tlim
    assert run.series["t_tff"].values == pytest.approx([1.0, 1.1], abs=7e-3)
    import tomllib
    meta = tomllib.loads((imported / "run.toml").read_text())
    assert meta["peer"]["code"] == "Athena++" and meta["peer"]["n_blocks"] == 176


def test_series_are_the_files_values(imported, spec):
    u = athena_units(spec)
    run = read_run(imported)
    for k, path in enumerate(FILES):
        with h5py.File(path) as f:
            rho = f["prim"][0]
            dx = np.diff(f["x1f"][()], axis=1)[:, 0]
            mass = float((rho.sum(axis=(1, 2, 3)) * dx**3).sum())
            phi = f["prim"][4]
            e_grav = 0.5 * float(((rho * phi).sum(axis=(1, 2, 3)) * dx**3).sum())
        assert run.series["rho_max"].values[k] == pytest.approx(rho.max() * u.density, rel=1e-14)
        assert run.series["mass"].values[k] == pytest.approx(mass * u.mass, rel=1e-12)
        assert run.series["e_grav"].values[k] == pytest.approx(e_grav * u.energy, rel=1e-12)


def test_snapshot_levels_and_compare_fields(imported, spec):
    run = read_run(imported)
    levels = read_levels(run.snapshots[1])
    assert [lev["rho"].shape for lev in levels] == [(32, 32, 32)] * 3
    assert [lev["dx"] for lev in levels] == pytest.approx(
        [spec.grid.box * spec.cloud.radius / 32 / 2**k for k in range(3)])
    # the finest box holds the finest blocks' densities, the densest cell included
    assert levels[2]["rho"].max() == pytest.approx(run.series["rho_max"].values[1], rel=1e-14)
    # a coarse cell under a child is the child's mass average
    snap = get_backend("athena++").open(FILES[1], spec)
    boxes = level_boxes(snap.blocks)
    fine, coarse = boxes[2]["rho"], boxes[1]["rho"]
    i0 = 8  # level-1 box index of the first cell under level 2
    avg = fine[:2, :2, :2].mean()
    assert coarse[i0, i0, i0] == pytest.approx(avg, rel=1e-12)
    w = Window((0.25 * spec.cloud.radius,) * 3, (16, 16, 16))
    field = snapshot_to_window(run.snapshots[1], w)
    assert np.all(np.isfinite(field)) and field.max() <= run.series["rho_max"].values[1]


def test_guess_and_foreign_and_truncated(tmp_path, spec, capsys):
    assert guess_format(FILES[0]) == "athena++"
    phantom = Path(__file__).parent / "data" / "peers" / "phantom" / "bb93_00020"
    with pytest.raises(PeerFileError, match="bb93_00020: expected an Athena"):
        get_backend("athena++").open(phantom, spec)
    cut = tmp_path / "cut.athdf"
    data = FILES[0].read_bytes()
    cut.write_bytes(data[: len(data) // 3])
    with pytest.raises(PeerFileError, match="cut.athdf"):
        get_backend("athena++").open(cut, spec)
    out = tmp_path / "run"
    code = main(["import", "athena++", str(FILES[0]), str(cut), "--case", "bb93",
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "cut.athdf" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.athdf"]


def test_force_replaces_and_refuses_without(tmp_path, spec):
    out = tmp_path / "run"
    import_run("athena++", FILES[:1], spec, out, log=None)
    with pytest.raises(PeerFileError, match="already holds a run"):
        import_run("athena++", FILES[:1], spec, out, log=None)
    import_run("athena++", FILES[1:], spec, out, force=True, log=None)
    assert read_run(out).series.sizes["time"] == 1
    shutil.rmtree(out)


def test_adaptive_layout_level_boxes_and_diagnostics(spec):
    """An adaptive-style layout (one root block refined, its neighbours not; blocks
    listed in any order): every cell counted once in the series, and the level-1 box
    (the refined block's bounding box) filled from its own blocks only."""
    from interop.backends import MeshBlock, MeshSnapshot

    n, dx0 = 4, 1.0e16
    rng = np.random.default_rng(1)
    blocks = []
    for k in range(2):
        for j in range(2):
            for i in range(2):
                lower = np.array([i, j, k]) * n * dx0 - n * dx0
                if (i, j, k) == (1, 1, 1):
                    for c in np.ndindex(2, 2, 2):
                        rho = rng.uniform(1e-18, 2e-18, (n, n, n))
                        blocks.append(MeshBlock(lower + np.array(c) * n * dx0 / 2, dx0 / 2, 1,
                                                rho, np.zeros((3, n, n, n))))
                else:
                    blocks.append(MeshBlock(lower, dx0, 0, np.full((n, n, n), 1e-18),
                                            np.zeros((3, n, n, n))))
    blocks = [blocks[i] for i in rng.permutation(len(blocks))]
    snap = MeshSnapshot(t=0.0, blocks=blocks)
    row = series_row(measure(spec, snap))
    mass = sum(b.rho.sum() * b.dx**3 for b in blocks)
    assert row["mass"] == pytest.approx(mass, rel=1e-14)
    boxes = level_boxes(blocks)
    assert [b["rho"].shape for b in boxes] == [(8, 8, 8), (8, 8, 8)]
    # root box: the refined octant holds the children's averages, so the mass is the same
    assert boxes[0]["rho"].sum() * dx0**3 == pytest.approx(mass, rel=1e-12)
    fine = [b for b in blocks if b.level == 1]
    assert boxes[1]["rho"].sum() * (dx0 / 2) ** 3 == pytest.approx(
        sum(b.rho.sum() for b in fine) * (dx0 / 2) ** 3, rel=1e-12)
    # rho_cen: the eight cells touching the origin are the root blocks' corner cells
    assert row["rho_cen"] == pytest.approx(1e-18 * 7 / 8 + float(np.mean(
        [b.rho[0, 0, 0] for b in fine if np.allclose(b.lower, 0.0)])) / 8, rel=1e-12)
