"""Artificial viscosity forms and switches (``sph.viscosity``, ``sph.av_switch``) and the
initial particle arrangements (``sph.particles``).

Shock tube: isothermal (c_s = 1), rho = 1 for -0.6 <= x < 0 and 0.125 for 0 <= x < 0.6,
at rest, in a box periodic in x, y, z (0.2 x 0.2 cross-section; the second interface at
x = +-0.6 is another Riemann problem whose waves stay clear of |x| < 0.3 until t = 0.15).
Equal-mass particles on the periodic glass of ``cases.ic_glass`` (2744 particles per
0.2^3 tile on the left, 343 on the right: the same glass, 2x the spacing), 9261 in all,
run with ``tests/sph_periodic.py`` (sphgrid's density, force table and viscosity
objects; one global step) to t = 0.15.  Exact solution: ``exact_isothermal_riemann``
(rho* = 0.3458, shock at x_s = 0.2495).

On cubic lattices the same tube fails (measured: a spurious density step of 0.52 / 0.28
where the two materials meet, which does not shrink with resolution): under a 1-D
compression a lattice keeps its transverse spacing and the isotropic kernel sum then
depends on the lattice, a known limitation of lattice shock tubes in 3-D; a glass has
no such aliasing (its SPH density compressed 2.77x along x alone: +0.34% mean, 0.9% rms,
measured).

Measured (t = 0.15; h_post = 0.0234): plateau rho / rho* - 1 = -2.4% (standard), -2.6%
(signal_velocity), -1.7% (standard + Morris-Monaghan), -2.4% (signal_velocity +
Cullen-Dehnen); shock (where rho crosses (rho* + rho_R)/2) 0.06, 0.02, 0.12, -0.02 h_post
from x_s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from sph_periodic import PeriodicSph
from test_grid_shock import exact_isothermal_riemann

from cases.ic_glass import glass_cube
from cases.ic_particles import make_particles
from cases.spec import SpecError, load_case
from sph.simulation import SphSolver

WIDTH, HALF, T_END = 0.2, 0.6, 0.15
RHO_L, RHO_R = 1.0, 0.125
#: Decay constant of the switch tests: tau = h / (SIGMA c_s) = h / c_s ("a few h/c_s" in
#: 2-3 tau), so that the decay is seen within the short run (Phantom uses 0.1: 10 h/c_s).
SIGMA = 1.0
#: The switches' response to a glass's density noise delta: alpha <= NOISE_ALPHA rms(delta).
#: Cullen & Dehnen: alpha_loc = 10 h^2 |d(div v)/dt| / c^2 with d(div v)/dt ~ div a ~
#: c^2 delta / dx^2 at the particle spacing dx = h / h_fact (h_fact = 1.14): 10 h_fact^2 =
#: 13; Morris & Monaghan: the time integral of max(-div v, 0) <= |delta ln rho| ~ delta.
NOISE_ALPHA = 20.0
CASES = {
    "standard": ["sph.viscosity=standard"],
    "signal_velocity": ["sph.viscosity=signal_velocity"],
    "standard+morris_monaghan": ["sph.av_switch=morris_monaghan", f"sph.av_decay={SIGMA}"],
    "signal_velocity+cullen_dehnen": ["sph.viscosity=signal_velocity",
                                      "sph.av_switch=cullen_dehnen", f"sph.av_decay={SIGMA}"],
}
_RUNS: dict = {}


def _tube_particles():
    dense = glass_cube(2744, 50) * WIDTH
    light = glass_cube(343, 50) * WIDTH
    tiles = int(round(HALF / WIDTH))
    pos = np.vstack([dense + [-HALF + k * WIDTH, 0.0, 0.0] for k in range(tiles)]
                    + [light + [k * WIDTH, 0.0, 0.0] for k in range(tiles)])
    return pos, np.full(pos.shape[0], WIDTH**3 / 2744)


def tube(name):
    """The run of one case (cached): the final sim, the start positions, a history."""
    if name not in _RUNS:
        pos, mass = _tube_particles()
        sim = PeriodicSph(pos, np.zeros_like(pos), mass, [-HALF, 0, 0], [HALF, WIDTH, WIDTH],
                          1.0, options=CASES[name])
        hist = {"t": [], "dt": [], "alpha": [], "h": [], "x": [], "rho": []}

        def record(s):
            hist["t"].append(s.t)
            hist["dt"].append(s.dt)
            hist["alpha"].append(s.alpha.copy())
            hist["h"].append(s.h.copy())
            hist["x"].append(s.pos[:, 0].copy())
            hist["rho"].append(s.rho.copy())

        sim.run(T_END, record)
        _RUNS[name] = (sim, pos, {k: np.array(v) for k, v in hist.items()})
    return _RUNS[name]


def _profile(x, rho, edges):
    idx = np.digitize(x, edges) - 1
    return np.array([rho[idx == k].mean() for k in range(edges.size - 1)])


@pytest.mark.parametrize("name", list(CASES))
def test_shock_tube_plateau_and_shock_position(name):
    """Plateau density within 5% of rho*, shock position within 2 h_post of x_s.

    Bounds: the shock front is smeared over the kernel support (2h) but, momentum and mass
    being conserved pair by pair, centred on the exact position, so the half-height point
    lies within one support radius 2 h_post of x_s.  The plateau (4 h clear of the
    rarefaction tail and of the shock) is only 5 kernel radii wide at this resolution; 5%
    is the accuracy claimed for it (the estimator itself is good to 0.34% on the
    compressed glass, see the module docstring; the rest is post-shock ringing).
    """
    sim, _, _ = tube(name)
    x = sim.pos[:, 0]
    _, _, rs, xs = exact_isothermal_riemann(np.array([0.0]), T_END, RHO_L, 0.0, RHO_R, 0.0,
                                            1.0, x0=0.0)
    u_star = math.log(RHO_L / rs)
    x_tail = (u_star - 1.0) * T_END
    plateau = (x > x_tail + 4 * 0.0234) & (x < xs - 4 * 0.0234)
    h_post = sim.h[plateau].mean()
    lo, hi = x_tail + 4 * h_post, xs - 4 * h_post
    plateau = (x > lo) & (x < hi)
    assert plateau.sum() > 200
    assert abs(sim.rho[plateau].mean() / rs - 1.0) < 0.05
    edges = np.linspace(xs - 0.1, xs + 0.05, 31)
    prof = _profile(x, sim.rho, edges)
    mid = 0.5 * (edges[1:] + edges[:-1])
    half = 0.5 * (rs + RHO_R)
    k = np.flatnonzero((prof[:-1] >= half) & (prof[1:] < half))[-1]
    x_half = mid[k] + (half - prof[k]) * (mid[k + 1] - mid[k]) / (prof[k + 1] - prof[k])
    assert abs(x_half - xs) < 2.0 * h_post


@pytest.mark.parametrize("name", ["standard", "signal_velocity"])
def test_no_switch_keeps_alpha_constant(name):
    """Without a switch every particle keeps sph.av_alpha (1.0) at every step."""
    _, _, hist = tube(name)
    assert np.all(hist["alpha"] == 1.0)


@pytest.mark.parametrize("name, rise", [("standard+morris_monaghan", 0.2),
                                        ("signal_velocity+cullen_dehnen", 0.9)])
def test_switch_rises_at_shock_and_decays_behind(name, rise):
    """alpha rises where the shock passes and then decays towards alpha_min = 0.

    Rise: Morris & Monaghan integrate max(-div v, 0) = d ln(rho)/dt across the shock,
    ln(rho*/rho_R) = 1.02, minus the decay during the passage of the front (width 4h at
    speed s = 1.66: t_p = 0.06 = 2.6 tau with tau = h/c = 0.023), which leaves
    1.02 (tau/t_p)(1 - e^(-t_p/tau)) = 0.36; bound half of it, 0.2.  Cullen & Dehnen's
    alpha_loc = 10 h^2 |d(div v)/dt| / c^2 ~ 10 h^2 (u* s / (2h)^2) / c^2 = 4.4 at the
    shock, capped at alpha_max = 1: bound 0.9.
    Decay: once a right-state particle (started more than 2 h0 from the interface) is
    2 h behind the exact shock front, the source is off and alpha relaxes to alpha_min
    = 0 by the implicit decay, alpha(T) <= alpha(t_exit) prod_k (1 + dt_k / tau_k)^-1
    over the steps since (tau = h / c_s), plus the residual source of the post-shock
    ringing: the integral of max(-div v, 0) = max(d ln rho/dt, 0) over the decay is
    bounded by the variation of ln rho, which we take as 5 times the rms density ripple
    of the plateau at the end (a few oscillations of the measured amplitude).  Checked on
    the mean and for at least 80% of the particles one by one: Cullen & Dehnen's
    alpha_loc, computed from d(div v)/dt, is raised again behind the shock for a few
    particles by the glass's noise (measured: 4% of them for Cullen & Dehnen, none for
    Morris & Monaghan).
    Ahead of the front (at t = 0.05) the gas is undisturbed: alpha stays below the
    switch's response to the glass noise, NOISE_ALPHA rms(delta) on average and
    NOISE_ALPHA max|delta| for each particle (measured: mean 0.007, max 0.075).
    """
    sim, pos0, hist = tube(name)
    alpha, t, dt = hist["alpha"], hist["t"], hist["dt"]
    x0 = pos0[:, 0]
    s_shock = 1.663  # shock speed of the exact solution
    right = np.flatnonzero((x0 > 2 * 0.033) & (x0 < 0.2))
    crossed = right[x0[right] / s_shock < T_END - 0.06]
    assert alpha[:, crossed].max() >= rise
    x = sim.pos[:, 0]
    plateau = (x > 0.06) & (x < s_shock * T_END - 0.09)
    ripple = 5.0 * float(np.std(sim.rho[plateau]) / np.mean(sim.rho[plateau]))
    final, bound = [], []
    for i in right:
        behind = np.flatnonzero(hist["x"][:, i] < s_shock * t - 2.0 * hist["h"][:, i])
        if behind.size == 0 or behind[0] == t.size - 1:
            continue
        k0 = behind[0]
        decay = np.prod(1.0 / (1.0 + dt[k0 + 1:] / hist["h"][k0 + 1:, i]))
        final.append(alpha[-1, i])
        bound.append(alpha[k0, i] * decay + ripple)
    final, bound = np.array(final), np.array(bound)
    assert final.size > 20
    assert final.mean() <= bound.mean()
    assert np.mean(final <= bound) >= 0.8, np.mean(final <= bound)
    k = np.flatnonzero(t >= 0.05)[0]  # both shocks still 4 h_pre clear of the right state
    xk = hist["x"][k]
    ahead = (xk > s_shock * t[k] + 4 * 0.031) & (xk < HALF - s_shock * t[k] - 4 * 0.031)
    assert ahead.sum() > 100
    rho_k = hist["rho"][k, ahead]
    delta = rho_k / np.mean(rho_k) - 1.0
    assert alpha[k, ahead].mean() <= NOISE_ALPHA * float(np.std(delta))
    assert alpha[k, ahead].max() <= NOISE_ALPHA * float(np.abs(delta).max())


def _rest_box(options):
    pos = glass_cube(2744, 50)
    sim = PeriodicSph(pos, np.zeros_like(pos), np.full(pos.shape[0], 1.0 / pos.shape[0]),
                      [0, 0, 0], [1, 1, 1], 1.0, options=options)
    return sim


@pytest.mark.parametrize("options", [
    ["sph.av_switch=morris_monaghan", f"sph.av_decay={SIGMA}"],
    ["sph.viscosity=signal_velocity", "sph.av_switch=cullen_dehnen", f"sph.av_decay={SIGMA}"]])
def test_rest_state_stays_at_rest_and_alpha_decays(options):
    """A uniform glass at rest stays at rest; alpha decays from alpha_max to alpha_min.

    Velocity bound: energy.  Isothermal SPH conserves E = sum m (v^2/2 + c^2 ln rho) (the
    viscosity only removes energy), so starting at rest 1/2 <v^2> <= c^2 <ln rho_0 -
    ln rho_t> (mass-weighted means; 10% allowance for the leapfrog's energy error).  The
    glass was relaxed with a fixed h, so under the grad-h forces it is not exactly in
    equilibrium: the energy it can release is of the order of its density noise,
    <ln rho_0 - ln rho_t> <= rms(delta_0) to first order, hence rms v <= c sqrt(2 rms(delta_0)).
    alpha: started at alpha_max = 1 and run for 5 tau (tau = h/c_s): the implicit decay
    leaves at most (1 + dt/tau)^(-T/dt) < 0.02; the residual shock indicator of the
    glass noise adds at most NOISE_ALPHA rms(delta_0).
    """
    sim = _rest_box(options)
    rho0 = sim.rho.copy()
    delta0 = float(np.std(rho0) / np.mean(rho0))
    sim.alpha[:] = 1.0
    t_end = 5.0 * sim.h.mean()
    sim.run(t_end)
    v2 = float(np.mean(np.sum(sim.vel**2, axis=1)))
    released = float(np.mean(np.log(rho0) - np.log(sim.rho)))
    assert 0.5 * v2 <= 1.1 * max(released, 0.0)
    assert math.sqrt(v2) <= math.sqrt(2.0 * delta0)
    assert sim.alpha.max() <= 0.02 + NOISE_ALPHA * delta0


def _interior_rms(particles, n=4000):
    spec = load_case("bb93", [f"sph.n_particles={n}", f"sph.particles={particles}",
                              "cloud.amplitude=0", "cloud.omega=0"])
    solver = SphSolver(spec)
    r = np.linalg.norm(solver.state.pos, axis=1)
    inner = r < 0.6
    rho = solver.rho[inner]
    return float(rho.std() / rho.mean())


def test_initial_arrangements_density_noise():
    """Relative rms of the SPH density inside 0.6 R at N = 4000, no perturbation.

    random: the Poisson noise of a kernel sum over N_neigh = 50 neighbours at fixed h,
    sqrt(4 I / (pi n h^3)) / (1 + f') = 0.238 (I = int w^2 q^2 dq = 0.0974, n h^3 =
    h_fact^3 = 1.49, f' = 1 / (pi n h^3) = 0.213 the self term in the mean), raised by
    the adaptive h: only the self term (a fraction f = f'/(1 + f') = 0.176 of the sum)
    depends on h, so rho = F(h(rho)) amplifies the noise by 1/(1 - f) = 1.21: expected
    0.289; the measured value must lie within [2/3, 3/2] of it (second-order terms at
    30% noise).  glass and lattice: < 0.1 of the random value's expectation.
    Measured: random 0.356, lattice 0 (every interior particle alike), glass 0.0038.
    """
    poisson = 0.238 / (1.0 - 0.176)
    rms = {k: _interior_rms(k) for k in ("random", "lattice", "glass")}
    assert poisson / 1.5 < rms["random"] < 1.5 * poisson, rms
    assert rms["glass"] < 0.1 * poisson, rms
    assert rms["lattice"] < 0.1 * poisson, rms


def test_lattice_default_is_todays_lattice():
    """sph.particles = "lattice" (the default) gives exactly the sph.lattice positions."""
    a = make_particles(load_case("bb93", ["sph.n_particles=500"]))
    b = make_particles(load_case("bb93", ["sph.n_particles=500", "sph.particles=lattice"]))
    assert np.array_equal(a.pos, b.pos)
    c = make_particles(load_case("bb93", ["sph.n_particles=500", "sph.particles=random"]))
    assert c.n == 500 and np.all(np.linalg.norm(c.pos, axis=1) <= 5e16)


@pytest.mark.parametrize("override, message", [
    ("sph.viscosity=monaghan", "sph.viscosity = 'monaghan': must be one of standard"),
    ("sph.av_switch=balsara", "sph.av_switch = 'balsara': must be one of none"),
    ("sph.particles=grid", "sph.particles = 'grid': must be one of lattice"),
    ("sph.av_decay=0", "sph.av_decay = 0: must be > 0"),
    ("sph.av_alpha_max=-1", "sph.av_alpha_max = -1: must be >= 0"),
])
def test_bad_keys_are_user_errors(override, message):
    with pytest.raises(SpecError, match=message.replace("(", r"\(")):
        load_case("bb93", [override])


def test_alpha_min_above_alpha_max_refused_with_a_switch():
    with pytest.raises(SpecError, match="sph.av_alpha_min = 2.0: must be <= sph.av_alpha_max"):
        load_case("bb93", ["sph.av_switch=cullen_dehnen", "sph.av_alpha_min=2"])
    load_case("bb93", ["sph.av_alpha_min=2"])  # no switch: the alphas are not used


def test_switch_resume_is_bitwise_identical(tmp_path):
    """alpha is solver state: a run stopped and resumed from its checkpoint continues bit
    for bit (series and the last snapshot's Alpha), with Cullen & Dehnen's switch on."""
    import glob

    import xarray as xr

    from cases import registry
    from runner.session import run_case
    from sph.snapshot import read_snapshot

    spec = load_case("bb93", ["sph.n_particles=2000", "output.every=0.02",
                              "output.snapshot_every=0.04", "output.checkpoint_every_tff=0.04",
                              "sph.viscosity=signal_velocity", "sph.av_switch=cullen_dehnen"])
    mod = registry.get("sph")
    assert run_case(mod, spec, tmp_path / "full", until=0.12, quiet=True) == 0
    assert run_case(mod, spec, tmp_path / "part", until=0.06, quiet=True) == 0
    assert run_case(mod, spec, tmp_path / "part", until=0.12, quiet=True, resume=True) == 0
    with xr.open_dataset(tmp_path / "full" / "series.nc", engine="h5netcdf") as a, \
            xr.open_dataset(tmp_path / "part" / "series.nc", engine="h5netcdf") as b:
        for v in a.data_vars:
            if v != "wall_s":
                np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=v)
    snaps = [sorted(glob.glob(str(tmp_path / r / "snapshots" / "*.hdf5")))[-1]
             for r in ("full", "part")]
    alpha = [read_snapshot(f)["Alpha"] for f in snaps]
    assert np.array_equal(alpha[0], alpha[1]) and alpha[0].max() > 0.0


def test_phantom_export_carries_the_switch(tmp_path):
    """The Phantom export pins Phantom's switch without one, and maps a switch's range."""
    from interop.phantom import alpha_range

    assert alpha_range(load_case("bb93")) == (1.0, 1.0)
    spec = load_case("bb93", ["sph.av_switch=cullen_dehnen", "sph.av_alpha_max=1.5"])
    assert alpha_range(spec) == (0.0, 1.5)


@pytest.mark.parametrize("form", ["standard", "signal_velocity"])
def test_courant_step_counts_only_pairs_inside_a_kernel(form):
    """The Courant step's signal speed is a maximum over neighbours, the pairs with
    r < 2 max(h_i, h_j).  The forces may be handed a longer list (the density search's,
    with every h enlarged by ``SEARCH_FACTOR``, reused when no h grew); its extra pairs add
    nothing to the accelerations and must add nothing to the step either.  A converging
    flow v = -x (code units: approach speeds across 2h comparable to c_s = 0.32) makes the
    farther pairs approach faster, so a maximum that saw them would be smaller.
    """
    from sph.density import SEARCH_FACTOR
    from sph.tree import build_tree

    s = SphSolver(load_case("bb93", ["sph.n_particles=2000", f"sph.viscosity={form}"]))
    pos = s.state.pos
    vel = -pos
    active = np.arange(s.n, dtype=np.int64)
    results = []
    for factor in (1.0, 1.5 * SEARCH_FACTOR):
        h = factor * s.h
        nbrs = s._symmetric(build_tree(pos, s.mass, h), active, h)
        s.av.accelerations(s, pos, vel, active, nbrs)
        results.append((nbrs[1].sum(), s.acc_hydro.copy(), s.dt_courant.copy()))
    (n_exact, acc_exact, dt_exact), (n_padded, acc_padded, dt_padded) = results
    assert n_padded > 2 * n_exact  # the padded list does hold pairs beyond the supports
    np.testing.assert_allclose(acc_padded, acc_exact, rtol=1e-12,
                               atol=1e-12 * np.abs(acc_exact).max())
    np.testing.assert_array_equal(dt_padded, dt_exact)
