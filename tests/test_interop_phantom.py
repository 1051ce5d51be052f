"""Phantom import and export on real Phantom output (tests/data/peers/phantom).

The two dumps are bb93 at N = 5000, t = 1.0 and 1.1 t_ff, written by Phantom
(commit f68ddd7, build and run recipe in docs/phantom.md) started from
``sphgrid export bb93 --set sph.n_particles=5000 --format phantom``.
"""

import math
from pathlib import Path

import h5py
import numpy as np
import pytest

from cases.runfolder import read_run, validate_run
from cases.spec import load_case
from compare.cli import main
from interop.errors import PeerFileError
from interop.export import export_case
from interop.formats import get_backend, guess_format
from interop.importer import import_run
from interop.phantom import G_PHANTOM, phantom_units
from interop.phantom_format import read_dump, write_dump

DATA = Path(__file__).parent / "data" / "peers" / "phantom"
DUMPS = [DATA / "bb93_00020", DATA / "bb93_00022"]
#: Phantom's h-rho iteration tolerance in these runs (tolh in the dump header):
#: |dh/h| < tolh, so its density m (hfact/h)^3 is within 3 tolh of the converged one.
TOLH = 1e-4


@pytest.fixture(scope="module")
def spec():
    return load_case("bb93", ["sph.n_particles=5000"])


@pytest.fixture(scope="module")
def imported(tmp_path_factory, spec):
    out = tmp_path_factory.mktemp("imp") / "phantom"
    import_run("phantom", DUMPS, spec, out, log=None)
    return out


def test_reader_header_and_arrays():
    d = read_dump(DUMPS[1])
    assert d.full and d.real_bytes == 8 and d.endian == "<"
    assert d.fileid.startswith("FT:Phantom:2026.0.1")
    hd = d.header
    assert hd["nparttot"] == 5000 and hd["ieos"] == 1 and hd["nptmass"] == 0
    assert hd["hfact"] == pytest.approx(1.1427)
    p = d.particles
    assert {"x", "y", "z", "h", "vx", "vy", "vz", "iorig"} <= set(p)
    assert p["h"].dtype == np.float32 and p["x"].dtype == np.float64
    assert sorted(p["iorig"]) == list(range(1, 5001))
    # 1 M_sun in 5000 equal particles (code mass unit 1.989e33 g)
    assert hd["massoftype"][0] * 5000 == pytest.approx(1.0, rel=1e-12)


def test_guess_format_recognises_phantom_only(tmp_path):
    assert guess_format(DUMPS[0]) == "phantom"
    other = tmp_path / "x.txt"
    other.write_text("not a dump\n")
    assert not get_backend("phantom").guess_can_open(other)


def test_import_is_a_valid_run_folder(imported):
    assert validate_run(imported) == []
    run = read_run(imported)
    assert run.solver == "sph" and run.meta["resolution"] == "phantom N=5000"
    assert run.series.sizes["time"] == 2 and len(run.snapshots) == 2
    assert run.series["t_tff"].values == pytest.approx([1.0, 1.1], abs=1e-5)
    import tomllib
    meta = tomllib.loads((imported / "run.toml").read_text())
    assert meta["peer"]["code"] == "Phantom" and meta["peer"]["version"] == "2026.0.1"
    assert meta["peer"]["parameters"]["hfact"] == pytest.approx(1.1427)
    assert meta["spec"]["sph"]["n_particles"] == 5000


def test_an_imported_run_has_no_cost_unless_told(imported, tmp_path, spec):
    """Peer files do not record the peer's run time: the series' wall_s is NaN and the
    run's cost unknown (the import's own time is status import_s), unless the user
    gives it; then it is the run's cost wherever sphgrid reads one."""
    run = read_run(imported)
    assert np.isnan(run.series["wall_s"].values).all()
    assert run.wall_seconds is None and run.cpu_seconds is None
    assert run.status["import_s"] > 0
    out = tmp_path / "timed"
    code = main(["import", "phantom", *map(str, DUMPS), "--case", "bb93", "--set",
                 "sph.n_particles=5000", "--out", str(out), "--peer-wall-s", "12.5",
                 "--peer-cpu-s", "23"])
    timed = read_run(out)
    assert code == 0 and timed.wall_seconds == 12.5 and timed.cpu_seconds == 23.0


def test_densities_match_phantoms_own_within_its_tolerance(imported):
    """sphgrid's grad-h density on Phantom's particles equals Phantom's m (hfact/h)^3:
    same kernel, same h definition, same hfact; the bound is Phantom's h tolerance
    (3 tolh on rho) plus the real*4 storage of h (3 x 6e-8)."""
    d = read_dump(DUMPS[1])
    udist, umass = d.header["udist"], d.header["umass"]
    m = d.header["massoftype"][0]
    rho_phantom = m * (d.header["hfact"] / d.particles["h"].astype(float)) ** 3
    rho_phantom *= umass / udist**3
    with h5py.File(read_run(imported).snapshots[1]) as f:
        ids = f["PartType0/ParticleIDs"][()]
        rho = f["PartType0/Density"][()]
        h = f["PartType0/SmoothingLength"][()]
    order = np.argsort(d.particles["iorig"])
    ref = rho_phantom[order][ids.astype(np.int64) - 1]
    # h_min = 1e14 cm of the case is not reached (h > 1e15 cm at 1.1 t_ff)
    assert h.min() > 1e14
    assert np.max(np.abs(rho / ref - 1.0)) < 3 * TOLH + 2e-7


def test_series_values_are_sphgrids_definitions(imported, spec):
    run = read_run(imported)
    ds = run.series
    assert ds["mass"].values == pytest.approx(1.989e33, rel=1e-12)
    with h5py.File(run.snapshots[1]) as f:
        rho = f["PartType0/Density"][()]
        pos = f["PartType0/Coordinates"][()]
        vel = f["PartType0/Velocities"][()]
        mass = f["PartType0/Masses"][()]
    assert ds["rho_max"].values[1] == rho.max()
    lz = np.sum(mass * (pos[:, 0] * vel[:, 1] - pos[:, 1] * vel[:, 0]))
    assert ds["l_z"].values[1] == pytest.approx(lz, rel=1e-10)
    # isothermal: e_therm = 3/2 M c_s^2 exactly
    assert ds["e_therm"].values[1] == pytest.approx(1.5 * 1.989e33 * spec.eos.cs**2, rel=1e-12)


def test_truncated_dump_is_refused_and_leaves_nothing(tmp_path, spec, capsys):
    bad = tmp_path / "bb93_cut"
    data = DUMPS[1].read_bytes()
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(PeerFileError, match="bb93_cut.*truncated"):
        read_dump(bad)
    out = tmp_path / "run"
    code = main(["import", "phantom", str(DUMPS[0]), str(bad), "--case", "bb93",
                 "--set", "sph.n_particles=5000", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "bb93_cut" in err and len(err.strip().splitlines()) == 1
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]


def test_foreign_file_is_refused(tmp_path):
    foreign = tmp_path / "snap.hdf5"
    with h5py.File(foreign, "w") as f:
        f.create_dataset("x", data=np.zeros(3))
    with pytest.raises(PeerFileError, match="snap.hdf5: expected a Phantom binary dump"):
        get_backend("phantom").open(foreign)


def test_export_writes_the_case_particles(tmp_path, spec):
    from cases.ic_particles import make_particles

    files = export_case(spec, "phantom", tmp_path, until=1.1)
    assert [f.name for f in files] == ["bb93_00000.tmp", "bb93.in", "README.txt"]
    d = read_dump(files[0])
    udist, umass, utime = phantom_units(spec)
    p = make_particles(spec)
    pos = np.column_stack([d.particles[k] for k in "xyz"]) * udist
    assert np.allclose(pos, p.pos, rtol=1e-14, atol=0.0)
    # G = 1 in Phantom's code units with Phantom's G (Phantom refuses anything else)
    assert G_PHANTOM * umass * utime**2 / udist**3 == pytest.approx(1.0, rel=1e-14)
    text = files[1].read_text()
    assert "hfact =" in text and "1.1427" in text and "ieos =" in text
    # the exported dump imports back (t = 0)
    snap = get_backend("phantom").open(files[0])
    assert snap.n == 5000 and snap.t == 0.0
    assert np.allclose(snap.vel, p.vel, rtol=1e-12, atol=1e-12 * np.abs(p.vel).max())


def _phantom_barotropic(rho, opts, polyk):
    """P/rho of Phantom's ieos = 8 (src/main/eos_barotropic.f90, no warm medium) from
    the .in options ``opts`` [cgs]: polyk below rhocrit1, then pressure-continuous
    polytropes of index gamma1, gamma2, gamma3, gamma4 between rhocrit1..4."""
    breaks = [opts[f"rhocrit{k}"] for k in (1, 2, 3, 4)]
    gammas = [opts[f"gamma{k}"] for k in (1, 2, 3, 4)]
    ponrho, lo = polyk, breaks[0]
    if rho < lo:
        return ponrho
    for k, g in enumerate(gammas):
        hi = breaks[k + 1] if k + 1 < len(breaks) else math.inf
        if rho < hi:
            return ponrho * (rho / lo) ** (g - 1.0)
        ponrho *= (hi / lo) ** (g - 1.0)
        lo = hi
    raise AssertionError("unreachable")


@pytest.mark.parametrize("tau", [1.0, 0.1])
def test_barotropic_export_is_phantoms_law_with_the_papers_breaks(tmp_path, tau):
    """bb93_bar exports as Phantom's ieos = 8 with options whose P(rho) is sphgrid's
    eqs. 8-9 law at densities across both breaks, to 1e-12 relative: the breaks are
    written exactly (tau * 1e-13 in 7 digits), the indices to 15 decimals (5/3 off by
    < 5e-16, times ln(rho/rho_2) <= 23), and a handful of pow() roundings (~1e-15)."""
    from cases.eos import eos_params, pressure

    spec = load_case("bb93_bar", ["sph.n_particles=5000", f"eos.tau={tau}"])
    files = export_case(spec, "phantom", tmp_path, until=1.3)
    assert read_dump(files[0]).header["ieos"] == 8
    opts = _in_options(files[1])
    assert opts["ieos"] == "8" and float(opts["rhocrit0"]) == 0.0
    num = {k: float(v) for k, v in opts.items() if k.startswith(("rhocrit", "gamma"))}
    eos = eos_params(spec)
    assert num["rhocrit1"] == pytest.approx(tau * 1e-13, rel=1e-6)
    for rho in np.geomspace(1e-3 * eos.rho1, 1e10 * eos.rho2, 81):  # past rhocrit4
        ours = pressure(rho, eos) / rho
        theirs = _phantom_barotropic(rho, num, eos.cs2)
        assert theirs == pytest.approx(ours, rel=1e-12), rho


@pytest.mark.parametrize("fmt", ["athena++", "gadget-hdf5", "swift"])
def test_barotropic_export_to_a_code_without_that_law_is_refused(tmp_path, fmt):
    spec = load_case("bb93_bar", ["sph.n_particles=2000"])
    with pytest.raises(PeerFileError, match="isothermal' only.*phantom"):
        export_case(spec, fmt, tmp_path / fmt, until=1.3)
    assert not (tmp_path / fmt).exists() or not any((tmp_path / fmt).iterdir())


BAROTROPIC = DATA.parent / "phantom_barotropic"


def _in_options(path):
    """name -> value string of a Phantom .in file (ours or Phantom's rewritten one)."""
    out = {}
    for line in path.read_text().splitlines():
        body = line.split("!")[0]
        if "=" in body and not body.lstrip().startswith("#"):
            key, val = body.split("=", 1)
            out[key.strip()] = val.strip()
    return out


def test_phantom_read_and_used_the_exported_barotropic_law(tmp_path):
    """On real Phantom output: the options file Phantom rewrote after running the
    exported bb93_bar (tau = 0.01) holds the EOS options sphgrid wrote, to the digits
    Phantom prints (4 significant digits in E format: 5e-4; gamma to 8 decimals), and
    the law Phantom reported setting up has rho_1 = tau 1e-13 and c_s of the case."""
    spec = load_case("bb93_bar", ["sph.n_particles=5000", "eos.tau=0.01"])
    files = export_case(spec, "phantom", tmp_path, until=1.3)
    ours, theirs = _in_options(files[1]), _in_options(BAROTROPIC / "bb93_bar.in")
    assert theirs["ieos"] == ours["ieos"] == "8"
    for key in ("rhocrit0", "rhocrit1", "rhocrit2", "rhocrit3", "rhocrit4", "drhocrit"):
        assert float(theirs[key]) == pytest.approx(float(ours[key]), rel=5e-4), key
    for key in ("gamma1", "gamma2", "gamma3", "gamma4"):
        assert float(theirs[key]) == pytest.approx(float(ours[key]), abs=5e-9), key
    info = (BAROTROPIC / "eos_info.txt").read_text()
    rho1 = [ln for ln in info.splitlines() if "rhocrit1 == rho1" in ln][0]
    assert float(rho1.split("=")[-1].split()[0]) == pytest.approx(0.01 * 1e-13, rel=5e-4)
    cs = [ln for ln in info.splitlines() if " cs " in ln][0]
    assert float(cs.split("=")[-1].split()[0]) == pytest.approx(spec.eos.cs, rel=5e-4)
    assert "rho1 <= rho < rho2: P = cs^2*rho1*(rho /rho1)^1.400" in info


def test_sink_case_exports_sphgrids_sink_parameters(tmp_path):
    """bb93_sinks to Phantom: creation on, at the creation density, accretion radius and
    softening sphgrid's SPH resolves for the same N (sph.sinks.sink_setup), in Phantom's
    code units (udist = R); other formats refuse a case with sinks."""
    from cases.derived import cloud_mass, critical_density
    from sph.density import h_factor

    spec = load_case("bb93_sinks", ["sph.n_particles=5000"])
    opts = _in_options(export_case(spec, "phantom", tmp_path / "p", until=1.3)[1])
    rho_c = critical_density(cloud_mass(spec), 5000, spec.sph.n_neigh, spec.eos.cs)
    m = cloud_mass(spec) / 5000
    r_acc = 2 * max(h_factor(spec.sph.n_neigh) * (m / rho_c) ** (1 / 3), spec.sph.h_min)
    R = spec.cloud.radius
    assert opts["icreate_sinks"] == "1"
    assert float(opts["rho_crit_cgs"]) == pytest.approx(rho_c, rel=1e-6)
    assert float(opts["h_acc"]) == pytest.approx(r_acc / R, rel=1e-6)
    assert float(opts["r_crit"]) == float(opts["h_acc"])
    # sphgrid softens within 2 eps = r_soft = r_acc; Phantom within 2 h_soft
    assert float(opts["h_soft_sinkgas"]) == pytest.approx(0.5 * r_acc / R, rel=1e-6)
    assert float(opts["h_soft_sinksink"]) == float(opts["h_soft_sinkgas"])
    plain = _in_options(export_case(load_case("bb93", ["sph.n_particles=5000"]), "phantom",
                                    tmp_path / "q", until=1.3)[1])
    assert plain["icreate_sinks"] == "0"
    for fmt in ("athena++", "gadget-hdf5", "swift"):
        with pytest.raises(PeerFileError, match="sinks.enabled"):
            export_case(spec, fmt, tmp_path / fmt)


def _type_of(arr):
    """Phantom's type name of a numpy array (the writer's TYPES)."""
    return {np.dtype("float64"): "real", np.dtype("float32"): "real4",
            np.dtype("int64"): "int8", np.dtype("int32"): "int4",
            np.dtype("int8"): "int1", np.dtype("int16"): "int2"}[arr.dtype.newbyteorder("=")]


def _dump_with_sinks(path, sink_mass, sink_pos, sink_vel):
    """A real Phantom dump (DUMPS[0]) with sink particles added in Phantom's layout: array
    block 2 holding ``xyzmh_ptmass`` (x y z m h hsoft maccreted spinx spiny spinz tlast
    ... tbirth, code units) and ``vxyz_ptmass`` (vx vy vz), ``nptmass`` in the header."""
    d = read_dump(DUMPS[0])
    n = len(sink_mass)
    header = [(d.header_types[k], k, n if k == "nptmass" else v) for k, v in d.header.items()]
    zeros = np.zeros(n)
    cols = {"x": sink_pos[:, 0], "y": sink_pos[:, 1], "z": sink_pos[:, 2], "m": sink_mass,
            "h": np.full(n, 0.05), "hsoft": np.full(n, 0.025), "maccreted": zeros,
            "spinx": zeros, "spiny": zeros, "spinz": np.full(n, 1e-6), "tlast": zeros,
            "tbirth": np.full(n, 1.2), "vx": sink_vel[:, 0], "vy": sink_vel[:, 1],
            "vz": sink_vel[:, 2]}
    blocks = [[(_type_of(a), k, a) for k, a in d.blocks[0].items()],
              [("real", k, np.asarray(v, dtype=np.float64)) for k, v in cols.items()]]
    write_dump(path, d.fileid, header, blocks)
    return d


def test_dump_with_sink_particles_imports_gas_and_sinks(tmp_path, spec):
    """Phantom's sinks (array block 2 of the documented dump layout; written here into a
    real dump, since the Phantom runs of this project formed none): the series counts
    them, the mass is gas + sinks to round-off (1e-12) and the per-sink record holds
    their masses and positions in cgs."""
    udist, umass, utime = (float(read_dump(DUMPS[0]).header[k])
                           for k in ("udist", "umass", "utime"))
    m = np.array([0.01, 0.02])
    x = np.array([[0.1, 0.0, 0.0], [-0.1, 0.05, 0.0]])
    v = np.array([[0.0, 0.3, 0.0], [0.0, -0.15, 0.0]])
    path = tmp_path / "bb93_00020"
    _dump_with_sinks(path, m, x, v)
    snap = get_backend("phantom").open(path)
    assert snap.sinks.n == 2
    np.testing.assert_allclose(snap.sinks.mass, m * umass, rtol=1e-15)
    np.testing.assert_allclose(snap.sinks.pos, x * udist, rtol=1e-15)
    np.testing.assert_allclose(snap.sinks.t_form, 1.2 * utime, rtol=1e-15)
    out = tmp_path / "run"
    import_run("phantom", [path], spec, out, log=None)
    run = read_run(out)
    gas = snap.mass.sum()
    assert float(run.series["n_sinks"].values[0]) == 2
    assert float(run.series["mass"].values[0]) == pytest.approx(gas + m.sum() * umass,
                                                                rel=1e-12)
    np.testing.assert_allclose(np.sort(run.series["sink_m"].values[0]), m * umass, rtol=1e-12)


def test_dump_with_a_short_sink_block_is_refused(tmp_path):
    """nptmass larger than the sink block: a clear error naming the file."""
    path = tmp_path / "bb93_00020"
    _dump_with_sinks(path, np.array([0.01]), np.zeros((1, 3)), np.zeros((1, 3)))
    d = read_dump(path)
    header = [(d.header_types[k], k, 3 if k == "nptmass" else v) for k, v in d.header.items()]
    blocks = [[(_type_of(a), k, a) for k, a in b.items()] for b in d.blocks]
    write_dump(path, d.fileid, header, blocks)
    with pytest.raises(PeerFileError, match="3 sink particles"):
        get_backend("phantom").open(path)


def test_phantom_read_the_exported_sink_parameters(tmp_path):
    """On real Phantom output: the options file Phantom rewrote holds the sink options
    sphgrid exported, to the digits it prints (4 significant digits in E format: 5e-4;
    lengths to 8 decimals of code units)."""
    spec = load_case("bb93_sinks", ["sph.n_particles=5000"])
    ours = _in_options(export_case(spec, "phantom", tmp_path, until=1.3)[1])
    theirs = _in_options(DATA.parent / "phantom_sinks" / "bb93_sinks.in")
    assert theirs["icreate_sinks"] == ours["icreate_sinks"] == "1"
    assert float(theirs["rho_crit_cgs"]) == pytest.approx(float(ours["rho_crit_cgs"]), rel=5e-4)
    for key in ("r_crit", "h_acc", "h_soft_sinkgas", "h_soft_sinksink"):
        assert float(theirs[key]) == pytest.approx(float(ours[key]), abs=5e-9), key
