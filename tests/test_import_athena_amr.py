"""Athena++ import of an adaptive mesh, on real Athena++ output (tests/data/peers/athena_amr).

The athdf files are Athena++'s ``collapse`` problem generator (a Bonnor-Ebert-like
sphere with multigrid self-gravity and a Jeans refinement condition), run with
``refinement = adaptive`` (commit, options and input file: the README.md there).
Its meshblocks sit at several levels that change between the files.

Every value the importer gives is checked against a reader that does not share
its code path: arithmetic on the file written here with h5py (volumes from the
root grid and the ``Levels`` dataset), and yt's own Athena++ frontend.  Values
pass through no arithmetic but a product with a unit and sums over cells, so
the bounds are rounding bounds: 1e-12 relative for a sum over ~1e5 cells in
double precision (error ~ N eps ~ 2e-11 at worst, ~1e-14 in practice for
positive terms), 1e-14 for a single value times a unit.
"""

import math
import tomllib
from pathlib import Path

import h5py
import numpy as np
import pytest

from cases.runfolder import read_run, validate_run
from cases.spec import load_case
from compare.cli import main
from grid.snapshot import GridSnapshots, read_levels, sample_levels
from interop.backends import peer_units
from interop.errors import PeerFileError
from interop.formats import get_backend, guess_format
from interop.importer import import_run

DATA = Path(__file__).parent / "data" / "peers" / "athena_amr"
FILES = sorted(DATA.glob("collapse.out2.*.athdf"))
CASE = DATA / "collapse.toml"

# collapse.cpp's normalisation, from its own constants: c_s(10 K) = 1, 4 pi G = 1 and
# the critical sphere's central density = 1, total mass = ``mass`` M_sun.
_MSUN, _CS, _G, _BEMASS, _F = 1.9891e33, 1.9e4, 6.67259e-8, 197.561, 1.2
M0 = _MSUN / (_BEMASS * _F)
RHO0 = _CS**6 / M0**2 / (64.0 * math.pi**3 * _G**3)
T0 = 1.0 / math.sqrt(4.0 * math.pi * _G * RHO0)
L0 = _CS * T0
UNITS = peer_units(L0, M0, T0)


def _direct(path):
    """The file read here with h5py alone: rho per block (blocks, z, y, x) [code units],
    levels, cell size per block, cell centres (blocks, 3, n) and the time."""
    with h5py.File(path, "r") as f:
        names = [n.decode() for n in f.attrs["VariableNames"]]
        assert list(f.attrs["DatasetNames"]) == [b"prim"]
        rho = f["prim"][names.index("rho")].astype(np.float64)
        lev = f["Levels"][()].astype(int)
        x1 = f.attrs["RootGridX1"].astype(np.float64)
        dx = (x1[1] - x1[0]) / int(f.attrs["RootGridSize"][0]) / 2.0**lev
        centres = np.stack([f[f"x{a}v"][()].astype(np.float64) for a in (1, 2, 3)], axis=1)
        return {"rho": rho, "levels": lev, "dx": dx, "centres": centres,
                "time": float(f.attrs["Time"]), "max_level": int(f.attrs["MaxLevel"]),
                "locs": f["LogicalLocations"][()]}


@pytest.fixture(scope="module")
def spec():
    return load_case(str(CASE))


@pytest.fixture(scope="module")
def imported(tmp_path_factory, spec):
    out = tmp_path_factory.mktemp("amr") / "collapse"
    import_run("athena++", FILES, spec, out, log=None, units=UNITS)
    return out


@pytest.fixture(scope="module")
def yt_datasets():
    yt = pytest.importorskip("yt")
    yt.set_log_level(40)
    over = {"length_unit": (L0, "cm"), "mass_unit": (M0, "g"), "time_unit": (T0, "s")}
    return [yt.load(str(p), units_override=over) for p in FILES]


def test_units_are_the_runs_printed_normalisation():
    """Athena++ printed its normalisation at the start of the run (README.md), to 6
    digits: the constants above reproduce it (bound: half a unit in the 6th digit)."""
    for value, printed in ((M0, 8.39024e30), (L0, 1.94882e16), (T0, 1.02569e12),
                           (RHO0, 1.13360e-18)):  # %g drops the trailing zero
        assert value == pytest.approx(printed, rel=0, abs=_printed_tol(printed))
    # 4 pi G = 1 in these units with Athena++'s G (sphgrid's G is 2.1e-4 larger)
    assert UNITS.g_code * 4.0 * math.pi == pytest.approx(6.674e-8 / _G, rel=1e-12)


def test_the_data_is_adaptive():
    """Guard: the files are what this test is about, several levels per file and block
    sets that differ from one file to the next (so a static mesh would fail here)."""
    assert len(FILES) >= 3 and sum(p.stat().st_size for p in FILES) < 8.5e6
    layouts = []
    for p in FILES:
        d = _direct(p)
        assert len(set(d["levels"].tolist())) >= 2
        layouts.append({(int(lv), *map(int, loc)) for lv, loc in zip(d["levels"], d["locs"])})
    assert all(a != b for a, b in zip(layouts, layouts[1:]))
    assert len({len(x) for x in layouts}) == len(layouts)


def test_blocks_and_levels_are_the_files(spec):
    """Each block's level is the file's Levels entry; its corner and size agree with the
    file's face coordinates (x1f ...) to their single-precision rounding."""
    backend = get_backend("athena++")
    for p in FILES:
        snap = backend.open(p, spec, units=UNITS)
        d = _direct(p)
        assert [b.level for b in snap.blocks] == d["levels"].tolist()
        with h5py.File(p) as f:
            x1f = f["x1f"][()].astype(np.float64)
        lower = np.array([b.lower[0] for b in snap.blocks]) / L0
        assert np.allclose(lower, x1f[:, 0], rtol=0, atol=1e-6)
        assert np.allclose([b.dx / L0 for b in snap.blocks], d["dx"], rtol=1e-14, atol=0)
        assert all(b.rho.dtype == np.float64 for b in snap.blocks)
        assert snap.provenance["units"]["source"] == "given"


def test_series_mass_rho_max_and_times_against_h5py(imported):
    run = read_run(imported)
    assert validate_run(imported) == []
    assert run.series.sizes["time"] == len(FILES)
    rho_u = M0 / L0**3
    for k, p in enumerate(FILES):
        d = _direct(p)
        vol = d["dx"] ** 3
        mass = float((d["rho"].sum(axis=(1, 2, 3)) * vol).sum()) * M0
        assert run.series["mass"].values[k] == pytest.approx(mass, rel=1e-12)
        assert run.series["rho_max"].values[k] == pytest.approx(d["rho"].max() * rho_u,
                                                                rel=1e-14)
        assert run.series["t"].values[k] == pytest.approx(d["time"] * T0, rel=1e-14)
        # every level of any file is a series variable, 0 where a file has no such block
        for lev in range(max(_direct(q)["max_level"] for q in FILES) + 1):
            sel = d["levels"] == lev
            want = float((d["rho"][sel].sum(axis=(1, 2, 3)) * vol[sel]).sum()) * M0
            got = run.series[f"mass_level_{lev}"].values[k]
            assert got == pytest.approx(want, rel=1e-12, abs=0.0)


def _printed_tol(v: float, digits: int = 6) -> float:
    """Half a unit in the last of ``digits`` significant digits of ``v`` (%e printing)."""
    return 0.5 * 10.0 ** (math.floor(math.log10(abs(v))) - digits + 1)


def test_series_against_athenas_own_history(imported):
    """Athena++'s history (collapse.hst, a row every cycle, 6 printed digits) sums the
    same cells: mass, kinetic energy sum 1/2 m^2/rho dV and grav-E = sum 1/2 rho phi dV
    in the row of the snapshot's cycle.  Bound: half a unit in the 6th printed digit
    plus the single-precision rounding of the written fields (a few 2^-24 relative)."""
    hst = np.loadtxt(DATA / "collapse.hst")
    run = read_run(imported)
    e_u = M0 * (L0 / T0) ** 2
    for k, p in enumerate(FILES):
        t = _direct(p)["time"]
        rows = np.flatnonzero(np.abs(hst[:, 0] - t) <= _printed_tol(t))
        assert rows.size == 1
        h = hst[rows[0]]
        mass, ekin, egrav = h[2], h[6:9].sum(), h[10]
        assert run.series["mass"].values[k] / M0 == pytest.approx(
            mass, abs=_printed_tol(mass) + 4 * 2.0**-24 * mass)
        assert run.series["e_kin"].values[k] / e_u == pytest.approx(
            ekin, abs=sum(_printed_tol(x) for x in h[6:9]) + 8 * 2.0**-24 * ekin)
        assert run.series["e_grav"].values[k] / e_u == pytest.approx(
            egrav, abs=_printed_tol(egrav) + 8 * 2.0**-24 * abs(egrav))


def test_level_masses_are_finite_and_add_up(imported):
    """Single-precision fields are summed in double: each level's mass is finite (float32
    sums times dx^3 ~ 1e49 cm^3 overflowed) and the levels add up to the total."""
    run = read_run(imported)
    keys = sorted(k for k in run.series.data_vars if k.startswith("mass_level_"))
    assert keys == [f"mass_level_{k}" for k in range(5)]
    total = sum(run.series[k].values for k in keys)
    assert np.all(np.isfinite(total))
    assert np.allclose(total, run.series["mass"].values, rtol=1e-12, atol=0)


def test_run_toml_names_the_mesh_per_file(imported):
    meta = tomllib.loads((imported / "run.toml").read_text())
    peer = meta["peer"]
    nblocks, maxlev = [], []
    for p in FILES:
        with h5py.File(p) as f:
            nblocks.append(int(f.attrs["NumMeshBlocks"]))
            maxlev.append(int(f.attrs["MaxLevel"]))
    assert peer["n_blocks_per_file"] == nblocks and peer["max_level_per_file"] == maxlev
    assert peer["max_level"] == max(maxlev)
    assert read_run(imported).meta["resolution"] == f"athena++ 16^3+{max(maxlev)}lev"
    assert peer["units"]["length"] == L0 and peer["units"]["time"] == T0


def test_snapshot_values_at_points_against_h5py(imported):
    """The imported snapshot (sphgrid's level boxes) sampled at cell centres of the file:
    the densest cell and one random cell of every block gives the file's value there."""
    run = read_run(imported)
    rng = np.random.default_rng(7)
    rho_u = M0 / L0**3
    for k, p in enumerate(FILES):
        d = _direct(p)
        nb, n = d["rho"].shape[0], d["rho"].shape[1]
        b_max, kz, jy, ix = np.unravel_index(np.argmax(d["rho"]), d["rho"].shape)
        blocks = np.arange(nb)
        idx = rng.integers(0, n, size=(nb, 3))  # (i, j, k) per block
        blocks = np.append(blocks, b_max)
        idx = np.vstack([idx, [ix, jy, kz]])
        pts = np.stack([d["centres"][blocks, a, idx[:, a]] for a in range(3)], axis=1) * L0
        want = d["rho"][blocks, idx[:, 2], idx[:, 1], idx[:, 0]] * rho_u
        got = sample_levels(read_levels(run.snapshots[k]), pts)
        assert np.allclose(got, want, rtol=1e-14, atol=0)
        assert got[-1] == pytest.approx(run.series["rho_max"].values[k], rel=1e-14)
        # compare's reader of the level boxes (cells no finer box covers, where the
        # boxes repeat coarser data) holds the file's mass: repeating conserves it
        cells = GridSnapshots().elements(run.snapshots[k])
        assert cells["mass"].sum() == pytest.approx(run.series["mass"].values[k], rel=1e-12)


def test_against_yt(imported, yt_datasets):
    """yt's Athena++ frontend with the same units: time, total mass, maximum density
    and its place, and the density at the file's densest cell and at the origin's
    eight neighbours."""
    run = read_run(imported)
    for k, ds in enumerate(yt_datasets):
        ad = ds.all_data()
        # yt keeps the file's single-precision Time as float32 through the unit
        # conversion: one float32 rounding of the product (2^-24 = 6e-8)
        assert float(ds.current_time.to("s")) == pytest.approx(run.series["t"].values[k],
                                                               rel=2.0**-24)
        mass = float(ad.quantities.total_quantity(("gas", "mass")).to("g"))
        assert mass == pytest.approx(run.series["mass"].values[k], rel=1e-12)
        rho_max, *where = ad.quantities.max_location(("gas", "density"))
        assert float(rho_max.to("g/cm**3")) == pytest.approx(run.series["rho_max"].values[k],
                                                             rel=1e-14)
        pts = np.array([[float(c.to("cm")) for c in where]])
        levels = read_levels(run.snapshots[k])
        assert sample_levels(levels, pts)[0] == pytest.approx(float(rho_max.to("g/cm**3")),
                                                              rel=1e-14)
        dx_fine = levels[-1]["dx"]
        corner = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        pts = 0.25 * dx_fine * corner
        yt_vals = [float(ds.point(ds.arr(x, "cm"))[("gas", "density")].to("g/cm**3")[0])
                   for x in pts]
        assert np.allclose(sample_levels(levels, pts), yt_vals, rtol=1e-14, atol=0)


def test_units_option_scales_and_defaults(tmp_path, spec):
    """Without units the case's export units (R, M, G = 1) are used: the masses scale by
    the ratio of the mass units exactly; --unit-time defaults to the G = 1 time."""
    out = tmp_path / "default"
    import_run("athena++", FILES[:1], spec, out, log=None)
    given = tmp_path / "given"
    import_run("athena++", FILES[:1], spec, given, log=None, units=UNITS)
    m_def = read_run(out).series["mass"].values[0]
    m_giv = read_run(given).series["mass"].values[0]
    from interop.athena import athena_units

    assert m_def / m_giv == pytest.approx(athena_units(spec).mass / M0, rel=1e-12)
    g1 = peer_units(L0, M0)
    assert g1.g_code == pytest.approx(1.0, rel=1e-12)
    with pytest.raises(ValueError, match="length unit"):
        peer_units(-1.0, M0)


def test_units_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "cli"
    code = main(["import", "athena++", *map(str, FILES), "--case", str(CASE),
                 "--unit-length", repr(L0), "--unit-mass", repr(M0), "--unit-time", repr(T0),
                 "--out", str(out)])
    assert code == 0
    meta = tomllib.loads((out / "run.toml").read_text())
    assert meta["peer"]["units"]["mass"] == M0 and meta["peer"]["units"]["time"] == T0
    assert meta["peer"]["units"]["g_code"] == pytest.approx(UNITS.g_code, rel=1e-15)
    capsys.readouterr()
    code = main(["import", "athena++", str(FILES[0]), "--case", str(CASE),
                 "--unit-length", repr(L0), "--out", str(tmp_path / "half")])
    assert code == 2 and "--unit-mass" in capsys.readouterr().err
    phantom = Path(__file__).parent / "data" / "peers" / "phantom" / "bb93_00020"
    with pytest.raises(PeerFileError, match="state their own units"):
        import_run("phantom", [phantom], load_case("bb93"), tmp_path / "ph", log=None,
                   units=UNITS)
    assert not (tmp_path / "half").exists() and not (tmp_path / "ph").exists()


def test_guess_format():
    assert all(guess_format(p) == "athena++" for p in FILES)


def test_faces_that_contradict_the_logical_location_are_refused(tmp_path, spec):
    """A block whose x1f does not sit where its level and logical location put it (here
    shifted by one cell) is a user error naming the file, not a silently moved block."""
    bad = tmp_path / "moved.athdf"
    bad.write_bytes(FILES[0].read_bytes())
    with h5py.File(bad, "r+") as f:
        x1f = f["x1f"][()]
        x1f[3] += x1f[3, 1] - x1f[3, 0]
        f["x1f"][...] = x1f
    with pytest.raises(PeerFileError, match=r"moved.athdf: .*meshblock 3, axis 1"):
        get_backend("athena++").open(bad, spec, units=UNITS)
