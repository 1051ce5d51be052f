"""Real GADGET-4 output (tests/data/peers/gadget4) through ``sphgrid import gadget-hdf5``.

GADGET-4 (upstream commit be64f7b, built with ISOTHERM_EQS and adaptive gas
softening) ran ``sphgrid export bb93 --set sph.n_particles=10000 --format
gadget-hdf5`` to 1.1 t_ff; snapshots 020 (0.9969 t_ff) and 022 (1.1 t_ff) are
kept (recipe: tests/data/peers/gadget4/README.md).  GADGET-4 writes snapshots
only at steps where every particle is active, after the density loop, so its
``Density`` is its kernel sum at the stored positions and ``SmoothingLength``.
"""

from pathlib import Path

import h5py
import numpy as np
import pytest
from scipy.spatial import cKDTree

from cases.runfolder import read_run, validate_run
from cases.spec import load_case
from interop.formats import guess_format
from interop.importer import import_run
from sph.density import H_TOLERANCE

GADGET4 = Path(__file__).parent / "data" / "peers" / "gadget4"
SNAPS = [GADGET4 / "snapshot_020.hdf5", GADGET4 / "snapshot_022.hdf5"]


def _w(q):
    """sphgrid's M4 kernel w(q), support q < 2 (sph/kernel.py; eq. 3 of the paper)."""
    return np.where(q < 1, 1 - 1.5 * q**2 + 0.75 * q**3, np.where(q < 2, 0.25 * (2 - q) ** 3, 0))


def _read(path):
    with h5py.File(path) as f:
        g = f["PartType0"]
        par = f["Parameters"].attrs
        out = {k: g[k][()] for k in ("Coordinates", "Masses", "SmoothingLength", "Density",
                                     "ParticleIDs")}
        out["DesNumNgb"] = float(par["DesNumNgb"])
        out["MaxNumNgbDeviation"] = float(par["MaxNumNgbDeviation"])
    return out


def _gather(x, m, support, k=120):
    """rho_i = sum_j m_j W(r_ij, h_i) with sphgrid's kernel and h_i = support_i / 2."""
    dist, idx = cKDTree(x).query(x, k=k)
    assert np.all(dist[:, -1] > support), "k too small for the kernel support"
    h = support / 2.0
    return (m[idx] * _w(dist / h[:, None])).sum(axis=1) / (np.pi * h**3)


@pytest.fixture(scope="module")
def snap():
    return _read(SNAPS[1])


def test_gadget4_density_is_the_kernel_sum_over_its_support_radius(snap):
    """GADGET-4's SmoothingLength is the kernel's support radius H = 2h: its Density is
    sphgrid's kernel sum with h = H/2, to round-off (double output; a sum of ~50 terms:
    ~1e-14, bound 1e-12).  With h = H the sums would differ by a factor of order 8."""
    rho = _gather(snap["Coordinates"], snap["Masses"], snap["SmoothingLength"])
    assert np.max(np.abs(rho / snap["Density"] - 1)) < 1e-12


def test_gadget4_neighbour_number_within_its_tolerance(snap):
    """GADGET-4's H solves (4 pi/3) H^3 rho = DesNumNgb m to MaxNumNgbDeviation (its
    parameters, stored in the file)."""
    n = 4 * np.pi / 3 * snap["SmoothingLength"] ** 3 * snap["Density"] / snap["Masses"]
    assert np.max(np.abs(n - snap["DesNumNgb"])) <= snap["MaxNumNgbDeviation"] * (1 + 1e-9)


@pytest.fixture(scope="module")
def imported(tmp_path_factory):
    spec = load_case("bb93", ["sph.n_particles=10000"])
    out = tmp_path_factory.mktemp("gadget4") / "run"
    import_run("gadget-hdf5", SNAPS, spec, out, log=None)
    return out


def test_import_gadget4_run_folder(imported):
    assert guess_format(SNAPS[0]) == "gadget-hdf5"
    assert validate_run(imported) == []
    run = read_run(imported)
    assert run.meta["resolution"] == "gadget N=10000"
    # GADGET-4's header times: its output on the system-step grid (TimeMax / 128) next
    # to the requested 1.0 t_ff, and TimeMax = 1.1 t_ff
    assert run.series["t_tff"].values == pytest.approx([0.9969, 1.1], abs=1e-4)
    import tomllib
    peer = tomllib.loads((imported / "run.toml").read_text())["peer"]
    assert peer["parameters"]["Parameters"]["DesNumNgb"] == 50
    assert "ISOTHERM_EQS" in peer["parameters"]["Config"]
    # GADGET keeps the exported particles in [0, BoxSize]: the box centre is the origin
    assert peer["origin_shift"] == pytest.approx([1e17] * 3)


def test_sphgrid_density_against_gadget4_within_its_neighbour_tolerance(imported, snap):
    """sphgrid's own h-rho solve on GADGET-4's particles against GADGET-4's Density.

    Both are the same kernel sum; they differ only in where each code stops its
    smoothing-length iteration.  sphgrid solves (4 pi/3)(2h)^3 rho = 50 m to
    H_TOLERANCE; GADGET-4 stops at N = (4 pi/3) H^3 rho / m within DesNumNgb +- dev.
    With Omega = 1 + (H / 3 rho) d rho/dH, d ln N = 3 Omega d ln H and d ln rho =
    3 (Omega - 1) d ln H, so to first order ln(rho_sphgrid / rho_GADGET) =
    (1 - 1/Omega) ln(DesNumNgb / N).  Omega is evaluated from GADGET's own sums at
    H (1 +- 1e-4).  Bounds: the first-order prediction to (dev/DesNumNgb)^2 (second
    order) + 3 H_TOLERANCE (sphgrid's rho tolerance); and, the plain bound,
    max |1 - 1/Omega| dev / DesNumNgb plus the same terms.
    """
    x, m, big_h, rho_g = (snap[k] for k in ("Coordinates", "Masses", "SmoothingLength",
                                             "Density"))
    e = 1e-4
    lp = np.log(_gather(x, m, big_h * (1 + e)))
    lm = np.log(_gather(x, m, big_h * (1 - e)))
    omega = 1 + (lp - lm) / (2 * e) / 3
    n = 4 * np.pi / 3 * big_h**3 * rho_g / m
    with h5py.File(read_run(imported).snapshots[1]) as f:
        ids = f["PartType0/ParticleIDs"][()]
        rho_s = f["PartType0/Density"][()][np.argsort(ids)]
    order = np.argsort(snap["ParticleIDs"])
    actual = np.log(rho_s / rho_g[order])
    predicted = ((1 - 1 / omega) * np.log(snap["DesNumNgb"] / n))[order]
    delta = snap["MaxNumNgbDeviation"] / snap["DesNumNgb"]
    second = delta**2 + 3 * H_TOLERANCE
    assert np.max(np.abs(actual - predicted)) < second
    assert np.max(np.abs(actual)) < np.max(np.abs(1 - 1 / omega)) * delta + second


def test_exported_parameter_file_is_the_one_gadget4_ran(tmp_path):
    """The export's bb93.param names exactly the tags GADGET-4 asks for with this
    build (GADGET-4 stops on a missing or unknown tag, and stores every value it used
    in the snapshots' Parameters group), with the values it ran with."""
    from interop.export import export_case

    spec = load_case("bb93", ["sph.n_particles=10000"])
    files = export_case(spec, "gadget-hdf5", tmp_path, until=1.1)
    param = next(f for f in files if f.suffix == ".param")
    tags = {}
    for line in param.read_text().splitlines():
        parts = line.split()
        if parts and not parts[0].startswith("%"):
            tags[parts[0]] = parts[1]
    with h5py.File(SNAPS[0]) as f:
        used = {k: v for k, v in f["Parameters"].attrs.items()}
    assert set(tags) == set(used)
    for k, v in used.items():
        if isinstance(v, bytes | np.bytes_):
            assert v.decode().rstrip("/") == tags[k]
        else:
            assert float(tags[k]) == pytest.approx(float(v), rel=1e-12), k
