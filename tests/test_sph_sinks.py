"""SPH sink particles (sph.sinks): creation tests, conservation, the Bondi rate, restart.

Every bound says where it comes from; the measured values quoted were measured on
this code with the stated N (2 cores, shared).
"""

import functools
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from analytic import BONDI_LAMBDA, bondi_density, bondi_mach

from cases import registry
from cases.ic_particles import Particles, make_particles
from cases.sinks import SinkState
from cases.spec import load_case
from cases.units import M_SUN, G
from runner.session import run_case
from sph import build_solver
from sph.sink_kernels import within
from sph.sinks import creation_check

DATA = Path(__file__).parent / "data"
CLUMP = DATA / "sink_clump.toml"
BONDI = DATA / "sink_bondi.toml"


# ------------------------------------------------------------------ creation tests
def _clump(alpha, n=500):
    """A uniform sphere (code units G = M = R = 1) whose thermal energy ratio is alpha:
    alpha = (3/2 M c^2) / (3/5 G M^2 / R) gives c^2 = 2 alpha / 5."""
    spec = load_case(CLUMP, [f"sph.n_particles={n}", "cloud.omega=0.0", "cloud.amplitude=0.0"])
    u = load_case(CLUMP)  # the same units
    cs = math.sqrt(0.4 * alpha * G * u.cloud.mass * M_SUN / u.cloud.radius)
    return build_solver(spec.replace(**{"eos.cs": cs}))


def _check(s, vel):
    i = int(np.argmin(np.linalg.norm(s.state.pos, axis=1)))  # the centre particle
    rows = within(s.state.pos, s.state.pos[i], 1.5)  # the whole sphere is the clump
    return creation_check(i, rows, s.state.pos, vel, s.state.acc, s.mass, s.h, s.rho, s.omega,
                          s.eos, 1.5)


def test_a_cold_collapsing_clump_passes():
    s = _clump(0.3)
    vel = -0.1 * s.state.pos  # homologous infall
    chk = _check(s, vel)
    # alpha of a uniform sphere is 5 c^2 R/(2 G M) = 0.3 up to the softened E_grav
    assert chk.ok, chk
    assert 0.25 < chk.alpha < 0.4 and chk.div_v < 0 and chk.div_a < 0


def test_a_hot_clump_forms_no_sink():
    chk = _check(_clump(0.9), np.zeros((500, 3)))
    assert not chk.ok and chk.reason == "alpha"


def test_an_expanding_clump_forms_no_sink():
    s = _clump(0.3)
    chk = _check(s, +0.1 * s.state.pos)  # bound (E < 0) but expanding
    assert not chk.ok and chk.reason == "div_v" and chk.e_total < 0


def test_a_fast_rotating_clump_forms_no_sink():
    s = _clump(0.3)
    # beta = R^3 Omega^2 / (3 G M) = 0.8 gives alpha + beta = 1.1 > 1
    omega = math.sqrt(3 * 0.8)
    vel = np.cross(np.array([0.0, 0.0, omega]), s.state.pos)
    chk = _check(s, vel)
    assert not chk.ok and chk.reason == "alpha_beta"


def test_no_sink_inside_another_sinks_radius():
    s = _clump(0.3)
    i = int(np.argmin(np.linalg.norm(s.state.pos, axis=1)))
    rows = within(s.state.pos, s.state.pos[i], 1.5)
    chk = creation_check(i, rows, s.state.pos, -0.1 * s.state.pos, s.state.acc, s.mass, s.h,
                         s.rho, s.omega, s.eos, 1.5, sink_pos=np.array([[0.5, 0.0, 0.0]]))
    assert not chk.ok and chk.reason == "inside_sink"


# ------------------------------------------------------------------ conservation
#: The tree's RMS relative force error at theta = 0.6 (sph.gravity; test_sph_conservation).
TREE_RMS_ERROR_AT_06 = 3e-4


@functools.cache
def clump_run(max_bins):
    """The sink clump (N = 1000) from rest to 1.5 t_ff: a sink forms at ~1.09 t_ff and
    accretes about half the gas.  ``max_bins`` 20: block steps; 1: one global step."""
    spec = load_case(CLUMP)
    s = build_solver(spec, max_bins=max_bins)
    u = s.units
    acc_sum = float(np.sum(s.mass * np.linalg.norm(s.state.acc, axis=1))) * u.mass * u.acceleration
    d0 = s.diagnostics()
    tff = spec.time.t_ff_quoted
    while s.t < 1.5 * tff * (1 - 1e-12):
        s.step(1.5 * tff)
    return spec, s, d0, s.diagnostics(), acc_sum


@pytest.mark.parametrize("max_bins", [20, 1], ids=["block-steps", "global-step"])
def test_clump_forms_a_sink_and_keeps_its_mass(max_bins):
    """Gas + sinks: exact up to the order of summation (round-off, 1e-14 relative)."""
    _, s, d0, d1, _ = clump_run(max_bins)
    assert s.sinks().n >= 1 and s.sinks().total_mass > 0.3 * d1["mass"]
    assert abs(d1["mass"] / d0["mass"] - 1.0) < 1e-14


def test_momentum_and_angular_momentum_within_the_tree_error():
    """Creation and accretion conserve momentum and angular momentum exactly
    (sph.sink_kernels.merge_into); sink-gas forces are pair-antisymmetric, and the
    absorbed forces and their couple move with the sink for the next half kick.  With
    one global step for gas and sinks, what remains is the tree's force error, bounded
    as in test_sph_conservation: |dp| < err t sum m|a| and |dL_z| < err t R sum m|a|
    (err the tree's RMS error at theta, ~theta^3; sum m|a| at t = 0).  Measured:
    |dp| = 0.041 of the bound, |dL_z| = 2e-4 of it (dL_z / L_z = 1.9e-7).

    With block steps a gas particle feels the sinks only at the ends of its own step
    while the sinks feel it at every substep, the asymmetry that gas pairs on different
    bins have as well; it is not bounded by the tree error (measured with 20 bins:
    |dp| = 0.84 and |dL_z| = 0.71 of the bounds above, dL_z / L_z = -6.9e-4), so it is
    reported here, not asserted."""
    spec, s, d0, d1, acc_sum = clump_run(1)
    err = TREE_RMS_ERROR_AT_06 * (spec.sph.theta / 0.6) ** 3
    dp = math.dist([d1[k] for k in ("p_x", "p_y", "p_z")], [d0[k] for k in ("p_x", "p_y", "p_z")])
    bound = err * s.t * acc_sum
    assert dp < bound, f"|dp| = {dp:.3e} > {bound:.3e}"
    dl = abs(d1["l_z"] - d0["l_z"])
    bound_l = err * s.t * spec.cloud.radius * acc_sum
    assert dl < bound_l, f"|dL_z| = {dl:.3e} > {bound_l:.3e}"


# ------------------------------------------------------------------ Bondi
def bondi_particles(spec, m_sink):
    """The gas of ``spec`` (a uniform lattice, equal masses) moved radially onto the
    critical isothermal Bondi flow of a point mass m_sink [g] out to the cloud radius:
    the enclosed mass fraction of each particle kept, velocities the Bondi infall.
    Returns (Particles, rho_inf [g/cm^3])."""
    p = make_particles(spec)
    cs = spec.eos.cs
    r_b = G * m_sink / cs**2
    r0 = np.linalg.norm(p.pos, axis=1)
    xg = np.geomspace(1e-4, spec.cloud.radius / r_b, 4000)
    q = np.array([bondi_density(x) for x in xg]) * xg**2
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (q[1:] + q[:-1]) * np.diff(xg))])
    x = np.interp((r0 / r0.max()) ** 3 * cum[-1], cum, xg)
    rho_inf = p.mass.sum() / (4.0 * math.pi * r_b**3 * cum[-1])
    pos = p.pos * (x * r_b / np.maximum(r0, 1e-300))[:, None]
    speed = np.array([bondi_mach(xx) for xx in x]) * cs
    vel = -speed[:, None] * pos / np.maximum(np.linalg.norm(pos, axis=1), 1e-300)[:, None]
    return Particles(pos=pos, vel=vel, mass=p.mass), rho_inf


def test_bondi_accretion_rate():
    """A 1 M_sun sink in isothermal gas without self-gravity accretes at
    Mdot = 4 pi lambda G^2 M^2 rho_inf / c^3, lambda = e^{3/2}/4.

    Set-up: the sonic radius r_s = G M / (2 c^2) is a tenth of the gas sphere and the
    accretion radius equals r_s, so everything the sink removes is supersonic and cannot
    act upstream.  The gas starts on the Bondi flow: from uniform gas at rest the flow
    needs many Bondi times r_B / c to settle, far longer than the sphere (10 r_s, its
    edge expanding into vacuum) stays a reservoir (measured: Mdot / Mdot_B = 0.6 at
    2.5 r_B / c, N = 10000, still rising).  The rate is the sink's mass gain over
    [1, 3] r_s / c (after the first sound crossing of the sonic region, before the
    rarefaction from the edge reaches it: it starts at 10 r_s and needs > 5 r_s / c).

    Tolerance: 2 / sqrt(N_acc) (two Poisson sigma of N_acc accreted particles) plus
    (h_s / r_s)^2, the relative error of the kernel-smoothed pressure gradient across
    the sonic region with h_s the smoothing length there (M4 kernel, second order).
    Measured (N = 10000): ratio 0.90, N_acc = 186, h_s / r_s = 0.77, tolerance 0.74
    (loose: the sonic region is resolved by about one smoothing length; halving
    h_s takes 8x the particles).  With the artificial viscosity lowered to
    alpha = 0.1, beta = 0.2 the ratio is 0.96: part of the deficit is the viscous
    pressure of the converging inflow."""
    spec = load_case(BONDI)
    m_sink = M_SUN
    parts, rho_inf = bondi_particles(spec, m_sink)
    init = SinkState.empty()
    init.append(m_sink, [0, 0, 0], [0, 0, 0], [0, 0, 0], 0.0)
    s = build_solver(spec, self_gravity=False, sinks=init, particles=parts)
    cs = spec.eos.cs
    r_s = 0.5 * G * m_sink / cs**2
    assert abs(s.sink.r_acc * s.units.length / r_s - 1.0) < 0.01
    t_s = r_s / cs
    k = 4.0 * math.pi * BONDI_LAMBDA * G**2 * rho_inf / cs**3
    masses, h_s = [], []
    for t in (1.0, 3.0):
        while s.t < t * t_s * (1 - 1e-12):
            s.step(t * t_s)
        masses.append(s.sinks().mass[0])
        r = np.linalg.norm(s.state.pos - s.sink.pos[0], axis=1) * s.units.length
        h_s.append(np.median(s.h[(r > 0.8 * r_s) & (r < 1.2 * r_s)]) * s.units.length)
    m1, m2 = masses
    mdot = (m2 - m1) / (2.0 * t_s)
    ratio = mdot / (k * (0.5 * (m1 + m2)) ** 2)
    n_acc = (m2 - m1) / parts.mass[0]
    tol = 2.0 / math.sqrt(n_acc) + (max(h_s) / r_s) ** 2
    assert abs(ratio - 1.0) < tol, f"Mdot / Mdot_Bondi = {ratio:.3f}, tolerance {tol:.3f}"


# ------------------------------------------------------------------ restart
def test_checkpoint_and_resume_with_sinks_is_bit_identical(tmp_path):
    """A run stopped after its sink formed (1.09 t_ff) and resumed from its checkpoint
    at 1.2 t_ff writes the same series, sink record included, bit for bit."""
    spec = load_case(CLUMP, ["output.every=0.05", "output.snapshot_every=0.5",
                             "output.checkpoint_every_tff=0.6"])
    entry = registry.get("sph")
    assert run_case(entry, spec, tmp_path / "full", until=1.3, quiet=True) == 0
    assert run_case(entry, spec, tmp_path / "part", until=1.25, quiet=True) == 0
    assert run_case(entry, spec, tmp_path / "part", until=1.3, quiet=True, resume=True) == 0
    assert "resumed from checkpoint_0001.h5 at t/t_ff = 1.2000" in (
        tmp_path / "part" / "run.log").read_text()
    with xr.open_dataset(tmp_path / "full" / "series.nc", engine="h5netcdf") as a, \
            xr.open_dataset(tmp_path / "part" / "series.nc", engine="h5netcdf") as b:
        assert a["n_sinks"].values[-1] >= 1 and "sink_m" in a
        assert set(a.data_vars) == set(b.data_vars)
        for v in a.data_vars:
            if v != "wall_s":
                np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=v)


# ------------------------------------------------------------------ bb93_sinks
def test_bb93_sinks_runs_past_the_guard(tmp_path):
    """bb93_sinks at N = 3000 to 1.4 t_ff (33 s with another run on the machine): sinks
    form once the gas passes rho_crit (~1.2 t_ff at this N) and the run goes on, mass
    (gas + sinks) exact to round-off."""
    spec = load_case("bb93_sinks", ["sph.n_particles=3000"])
    assert run_case(registry.get("sph"), spec, tmp_path / "r", until=1.4, quiet=True) == 0
    with xr.open_dataset(tmp_path / "r" / "series.nc", engine="h5netcdf") as ds:
        assert ds["t_tff"].values[-1] == pytest.approx(1.4)
        assert ds["n_sinks"].values[-1] >= 1 and ds["sink_mass"].values[-1] > 0
        m = ds["mass"].values
        assert np.all(np.abs(m / m[0] - 1) < 1e-13)
        assert ds["sink_m"].dims == ("time", "sink")


def test_sinks_off_runs_no_sink_code():
    s = build_solver(load_case("bb93", ["sph.n_particles=200", "sph.n_neigh=50"]))
    assert s.sink is None and s.sinks().n == 0


def test_neighbour_lists_restricted_to_the_kept_particles():
    """Accreted particles leave the stepper's stored neighbour lists (sph.sinks.remap_csr)
    exactly as a list-by-list filter and renumbering would."""
    from sph.sinks import remap_csr

    rng = np.random.default_rng(1)
    n = 60
    lists = [rng.choice(n, rng.integers(0, 8), replace=False) for _ in range(n)]
    count = np.array([len(x) for x in lists])
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    keep = rng.random(n) > 0.3
    s, c, nbr = remap_csr((start, count, np.concatenate(lists).astype(np.int64)), keep)
    new = np.cumsum(keep) - 1
    want = [new[x[keep[x]]] for i, x in enumerate(lists) if keep[i]]
    assert len(c) == keep.sum()
    assert all(np.array_equal(nbr[s[k]:s[k] + c[k]], want[k]) for k in range(len(want)))


def test_h_at_the_floor_passes_the_smoothing_length_test():
    """With h at sph.h_min the default accretion radius is exactly 2 h_min: the test
    h <= r_acc / 2 must let such a particle through (it is decided by the others)."""
    s = _clump(0.3)
    i = int(np.argmin(np.linalg.norm(s.state.pos, axis=1)))
    r_acc = 2.0 * s.h[i]
    rows = within(s.state.pos, s.state.pos[i], r_acc)
    chk = creation_check(i, rows, s.state.pos, -0.1 * s.state.pos, s.state.acc, s.mass, s.h,
                         s.rho, s.omega, s.eos, r_acc)
    assert chk.reason != "h"
