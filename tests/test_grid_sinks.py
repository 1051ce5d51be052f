"""Sink particles of the grid solver (grid/sinks.py, docs/grid.md 'Sinks').

Conservation of the gas-sink exchange, the creation tests (each one shown to decide),
the isothermal Bondi rate, checkpoint/resume and the refusals.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from cases.errors import UserError
from cases.solver import NumericalFailure
from cases.spec import load_case
from cases.units import M_SUN, G
from grid import build_solver
from grid.diagnostics import cell_velocities
from grid.ghosts import fill_ghosts
from grid.operators import restrict
from grid.snapshot import GridSnapshots, read_sinks

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")

BONDI_CASE = "tests/data/cases/grid_bondi.toml"

#: uniform_collapse on a 16^3 base with one 16^3 subgrid; rho0 = 3.82e-18 g/cm^3, so the
#: creation density 1.2e-17 (3.1 rho0) is passed at ~0.65 t_ff (free fall: rho = 3.1 rho0
#: at t = 0.66 t_ff, tests/analytic.py) and a sink forms within the 0.9 t_ff run.
SMALL = ["grid.base_cells=16", "grid.levels=1", "grid.sub_nx=16", "grid.sub_ny=16",
         "grid.sub_nz=16", "sinks.enabled=true", "sinks.rho_create=1.2e-17",
         "sinks.accretion_cells=2"]

#: Relative round-off bound of a sum over the ~1e4 cells of a level: n eps = 1e4 * 1.1e-16.
ROUND_OFF = 1e-12


def _small(mirror: bool, extra=()):
    flag = f"grid.mirror_z={str(mirror).lower()}"
    return build_solver(load_case("uniform_collapse", [*SMALL, flag, *extra]))


def _run(sim, t_end_tff: float, t_unit: float) -> None:
    while sim.t < t_end_tff * t_unit * (1 - 1e-12):
        sim.step(t_end_tff * t_unit)
        sim.events()


def _gas_totals(sim):
    """Mass, momentum (3), angular momentum about the origin (3) and mass-weighted position
    (3) of the gas, each cell counted once (finest level wins; with mirror_z the images
    below the plane are included, so z momentum, x and y angular momentum and z position
    vanish and are returned as 0), with the cell-centred velocity of the diagnostics; and
    the same sums of absolute values (the scale of their round-off) [cgs]."""
    out, scale = np.zeros(10), np.zeros(10)
    for lev, w in zip(sim.levels, sim.weights):
        m = w * lev.active("rho") * lev.dx**3
        u = cell_velocities(lev)
        geo = lev.geometry
        x = np.meshgrid(*(geo.centres(a) for a in range(3)), indexing="ij")
        terms = [m, *(m * ua for ua in u), m * (x[1] * u[2] - x[2] * u[1]),
                 m * (x[2] * u[0] - x[0] * u[2]), m * (x[0] * u[1] - x[1] * u[0]),
                 *(m * xa for xa in x)]
        if sim.mirror:
            for i in (3, 4, 5, 9):
                terms[i] = np.zeros_like(m)
        out += [t.sum() for t in terms]
        scale += [np.abs(t).sum() for t in terms]
    return out, scale


def _sink_totals(sim):
    s = sim.sinks()
    return np.concatenate([[s.total_mass], s.momentum(), s.angular_momentum(),
                           (s.mass[:, None] * s.pos).sum(axis=0)])


# --- conservation ---------------------------------------------------------------------------

@pytest.mark.parametrize("mirror", [False, True], ids=["full", "mirror_z"])
def test_sink_forming_run_conserves_mass(mirror, tmp_path):
    """Gas + sinks + outflow stays the initial mass to round-off (ROUND_OFF per sum over a
    level's cells) on a collapse that forms a sink which takes a sizeable mass: the
    accretion moves mass, it never makes or loses any.  The snapshot carries the sinks
    and its total mass is the same total."""
    spec = load_case("uniform_collapse", SMALL)
    sim = _small(mirror)
    d0 = sim.diagnostics()
    _run(sim, 0.9, spec.time.t_ff_quoted)
    d = sim.diagnostics()
    sinks = sim.sinks()
    assert sinks.n >= 1
    # a real exchange: 1e-3 of the mass, so the bound below resolves 1e-9 of what moved
    assert sinks.total_mass > 1e-3 * d0["mass"]
    assert sinks.t_form.min() > 0.6 * spec.time.t_ff_quoted  # not before rho_create is passed
    gas = sum((w * lev.active("rho")).sum() * lev.dx**3 for lev, w in zip(sim.levels, sim.weights))
    assert d["mass"] == pytest.approx(gas + sinks.total_mass, rel=ROUND_OFF)
    assert abs(d["mass"] + sim.mass_outflow - d0["mass"]) < ROUND_OFF * d0["mass"]
    sim.write_snapshot(tmp_path / "s.h5", {"index": 0})
    stored = read_sinks(tmp_path / "s.h5")
    assert np.array_equal(stored["ids"], sinks.ids) and np.array_equal(stored["pos"], sinks.pos)
    assert GridSnapshots().total_mass(tmp_path / "s.h5") == pytest.approx(d["mass"],
                                                                         rel=ROUND_OFF)
    if mirror:  # sinks on the mirror plane, moving in it
        assert np.all(sinks.pos[:, 2] == 0.0) and np.all(sinks.vel[:, 2] == 0.0)


def _infall_fields(sim, centre, rng):
    """Finest-level gas above the threshold near ``centre``, falling in (bound to a
    1e32 g sink there) with rotation and noise."""
    lev = sim.levels[-1]
    g = lev.ng
    nx, ny, nz = lev.n
    geo = lev.geometry
    thr = sim.sink_system.rho_thr
    xc = np.meshgrid(*(geo.centres(a) for a in range(3)), indexing="ij")
    r = np.sqrt(sum((x - c) ** 2 for x, c in zip(xc, centre)))
    lev.active("rho")[...] = thr * (1.0 + 4.0 * np.exp(-(r / (3 * lev.dx)) ** 2)
                                    * rng.uniform(0.5, 1.5, r.shape))
    v0 = 0.3 * math.sqrt(G * 1e32 / (4 * lev.dx))
    for a, name in enumerate(("vx", "vy", "vz")):
        coords = [geo.centres(b) if b != a else geo.faces(a)[:-1] for b in range(3)]
        x = np.meshgrid(*coords, indexing="ij")
        rr = np.sqrt(sum((xb - c) ** 2 for xb, c in zip(x, centre))) + 1e-30
        v = -v0 * (x[a] - centre[a]) / rr
        if a == 0:
            v = v - 0.2 * v0 * (x[1] - centre[1]) / (4 * lev.dx)
        if a == 1:
            v = v + 0.2 * v0 * (x[0] - centre[0]) / (4 * lev.dx)
        v = v + 0.05 * v0 * rng.standard_normal(v.shape)
        if sim.mirror and a == 2:
            v[:, :, 0] = 0.0  # the mirror plane
        getattr(lev, name)[g:g + nx, g:g + ny, g:g + nz] = v
    restrict(sim.levels)
    fill_ghosts(sim.levels, sim.boundaries)


@pytest.mark.parametrize("mirror", [False, True], ids=["full", "mirror_z"])
def test_accretion_exchange_conserves_mass_momentum_angular_momentum(mirror):
    """What the gas loses the sink gains: mass, momentum, angular momentum (orbital + spin
    about the origin) and mass-weighted position (the sink goes to the centre of mass of
    itself and the accreted gas) of gas + sinks agree before and after one accretion pass
    to ROUND_OFF of the sums of absolute values.  With mirror_z the z momentum, the x, y
    angular momentum and the z moment of the two halves are zero by symmetry."""
    rng = np.random.default_rng(3)
    sim = _small(mirror)
    lev = sim.levels[-1]
    centre = np.array([0.3 * lev.dx, -0.4 * lev.dx, 0.0 if mirror else 0.2 * lev.dx])
    _infall_fields(sim, centre, rng)
    sim.sink_system.add(1e32, centre, [1e3, -2e3, 0.0 if mirror else 5e2], 0.0,
                        spin=[0.0, 0.0, 1e45])
    (gas0, scale), sink0 = _gas_totals(sim), _sink_totals(sim)
    assert sim.sink_system.accrete_all(sim.levels)
    restrict(sim.levels)
    gas1, _ = _gas_totals(sim)
    sink1 = _sink_totals(sim)
    assert sink1[0] - sink0[0] > 0.1 * sink0[0]  # a real exchange
    scale = scale + np.abs(sink0) + np.abs(sink1)
    err = np.abs((gas1 + sink1) - (gas0 + sink0))
    assert np.all(err <= ROUND_OFF * scale), err / scale


# --- creation -----------------------------------------------------------------------------

def _creation_scene(sim, h_sign: float, ramp: float = 0.0):
    """A Gaussian clump of 10x the threshold at the centre of the finest level, with the
    velocity field v = h_sign * H r (H = 0.1 / t_ff of the clump: bound), and phi from
    the Poisson solve plus ``ramp`` * g0 * x (g0 the clump's surface gravity)."""
    lev = sim.levels[-1]
    g = lev.ng
    nx, ny, nz = lev.n
    geo = lev.geometry
    thr = sim.sink_system.rho_thr
    xc = np.meshgrid(*(geo.centres(a) for a in range(3)), indexing="ij")
    centre = np.array([0.5 * lev.dx, 0.5 * lev.dx, 0.5 * lev.dx])  # a cell centre
    r2 = sum((x - c) ** 2 for x, c in zip(xc, centre))
    lev.active("rho")[...] = np.maximum(10.0 * thr * np.exp(-r2 / (2 * lev.dx) ** 2),
                                        lev.active("rho"))
    hub = 0.1 * math.sqrt(G * 10 * thr)
    for a, name in enumerate(("vx", "vy", "vz")):
        coords = [geo.centres(b) if b != a else geo.faces(a)[:-1] for b in range(3)]
        x = np.meshgrid(*coords, indexing="ij")
        getattr(lev, name)[g:g + nx, g:g + ny, g:g + nz] = h_sign * hub * (x[a] - centre[a])
    restrict(sim.levels)
    fill_ghosts(sim.levels, sim.boundaries)
    sim._solve_gravity()
    if ramp:
        g0 = G * 10 * thr * (2 * lev.dx)  # ~ G M / R^2 of the clump
        xs = geo.origin[0] + (np.arange(lev.phi.shape[0]) - g + 0.5) * lev.dx
        lev.phi += ramp * g0 * xs[:, None, None]
    return centre


@pytest.mark.parametrize("h_sign, ramp, forms", [(-1.0, 0.0, True), (1.0, 0.0, False),
                                                 (-1.0, 20.0, False)],
                         ids=["converging-minimum", "diverging", "no-potential-minimum"])
def test_creation_needs_converging_flow_and_potential_minimum(h_sign, ramp, forms):
    """The same dense, bound clump forms a sink only when its flow converges and its
    centre is a potential minimum: a diverging flow (v = +H r) or a potential tilted by
    20 times the clump's own surface gravity (no minimum within r_acc) forms none."""
    sim = _small(False)
    centre = _creation_scene(sim, h_sign, ramp)
    messages = sim.sink_system.create(sim.levels, sim.eos, sim.heat[-1], 0.0)
    n = sim.sink_system.n
    if forms:
        assert n == 1 and "sink 0 formed" in messages[0]
        assert np.allclose(sim.sink_system.pos[0], centre, atol=0.5 * sim.levels[-1].dx)
    else:
        assert n == 0 and not messages


# --- Bondi accretion ------------------------------------------------------------------------

LAMBDA = math.exp(1.5) / 4.0


def bondi_mach(x: float) -> float:
    """Mach number of the transonic isothermal Bondi flow at x = r / r_B, r_B = G M / c^2:
    the root of m^2/2 - ln m = 1/x + 2 ln x - ln lambda on the branch through the sonic
    point (m = 1 at x = 1/2), lambda = e^{3/2} / 4 (Bondi 1952)."""
    rhs = 1.0 / x + 2.0 * math.log(x) - math.log(LAMBDA)
    if abs(x - 0.5) < 1e-12:
        return 1.0
    f = lambda m: 0.5 * m * m - math.log(m) - rhs  # noqa: E731
    return brentq(f, 1e-12, 1.0) if x > 0.5 else brentq(f, 1.0, 1e3)


def set_bondi_flow(sim, rho_inf: float, cs: float, r_b: float) -> None:
    """The steady transonic Bondi flow on every level: rho = rho_inf lambda / (x^2 m),
    v = -m c_s r_hat (radii floored at one finest cell)."""
    mach = np.vectorize(bondi_mach)
    r_min = sim.levels[-1].dx
    for lev in sim.levels:
        geo, g = lev.geometry, lev.ng
        nx, ny, nz = lev.n
        x = np.meshgrid(*(geo.centres(a) for a in range(3)), indexing="ij")
        r = np.maximum(np.sqrt(sum(xa**2 for xa in x)), r_min)
        lev.active("rho")[...] = rho_inf * LAMBDA / ((r / r_b) ** 2 * mach(r / r_b))
        for a, name in enumerate(("vx", "vy", "vz")):
            coords = [geo.centres(b) if b != a else geo.faces(a)[:-1] for b in range(3)]
            xf = np.meshgrid(*coords, indexing="ij")
            rf = np.maximum(np.sqrt(sum(xa**2 for xa in xf)), r_min)
            getattr(lev, name)[g:g + nx, g:g + ny, g:g + nz] = -mach(rf / r_b) * cs * xf[a] / rf
    restrict(sim.levels)
    fill_ghosts(sim.levels, sim.boundaries)


def test_bondi_rate():
    """A 1 M_sun sink in the steady isothermal Bondi flow of tests/data/cases/grid_bondi.toml
    accretes at Mdot = 4 pi lambda G^2 M^2 rho_inf / c_s^3.

    Set-up: rho_inf = 1e-25 g/cm^3, c_s = 2e4 cm/s, r_B = G M / c_s^2 = 3.32e17 cm.  The
    gas's own gravity is negligible: the gas within r_B weighs 8e-6 M_sun, and the box's
    free-fall time, 2.1e15 s, is 60 times the 3.3e13 s run (its homologous contraction
    raises rho_inf by ~3e-4).  Two nested levels, finest dx = r_B / 8.5, so the sonic
    radius r_s = r_B / 2 spans 4.25
    cells; mirror_z.  The accretion radius is 2 cells (r_s / 2: inside the supersonic
    region, from where no signal reaches the sonic point, so the removal does not set
    the rate).  The flow starts on the analytic solution; the rate is measured as the
    sink's mass gain between 0.5 and 2 r_B / c_s (after the excess inside r_acc that the
    analytic profile puts there has been taken in the first steps).

    Tolerance: (dx / r_s)^2 = 0.055, the relative truncation error of the second-order
    scheme at the sonic point, which fixes the rate (with unit coefficient; the profile is
    monotone, so the van Leer limiter stays second order).  Cost of the coarse resolution:
    a first-order error would be dx / r_s = 0.24.
    """
    spec = load_case(BONDI_CASE)
    sim = build_solver(spec)
    cs = spec.eos.cs
    mass = M_SUN
    r_b = G * mass / cs**2
    t_b = r_b / cs
    assert spec.time.t_ff_quoted == pytest.approx(t_b, rel=0.01)
    set_bondi_flow(sim, sim.rho0, cs, r_b)
    sim.sink_system.add(mass, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.0)
    sim._solve_gravity()
    mdot_bondi = 4.0 * math.pi * LAMBDA * G**2 * mass**2 * sim.rho0 / cs**3
    _run(sim, 0.5, t_b)
    m1, t1 = sim.sink_system.mass[0], sim.t
    _run(sim, 2.0, t_b)
    mdot = (sim.sink_system.mass[0] - m1) / (sim.t - t1)
    r_s_cells = 0.5 * r_b / sim.levels[-1].dx
    assert mdot / mdot_bondi == pytest.approx(1.0, abs=r_s_cells**-2)
    assert sim.sinks().n == 1  # no sink formed from the gas above rho_create inside r_acc


# --- checkpoints and refusals ---------------------------------------------------------------

def test_checkpoint_resume_bit_identical_with_sinks():
    """A run with a sink continued from its checkpoint state equals the uninterrupted run
    bit for bit (every field of every level, the sinks' arrays, the time)."""
    spec = load_case("uniform_collapse", SMALL)
    t_unit = spec.time.t_ff_quoted
    a = _small(False)
    _run(a, 0.75, t_unit)
    assert a.sinks().n >= 1
    state = {k: (np.array(v) if isinstance(v, np.ndarray) else v)
             for k, v in a.checkpoint_state().items()}
    b = _small(False)
    b.restore_state(state)
    _run(a, 0.85, t_unit)
    _run(b, 0.85, t_unit)
    assert a.t == b.t and a.steps == b.steps
    for la, lb in zip(a.levels, b.levels):
        for name in a.FIELDS:
            assert np.array_equal(getattr(la, name), getattr(lb, name)), name
    sa, sb = a.sinks(), b.sinks()
    for name in ("ids", "mass", "pos", "vel", "spin", "t_form"):
        assert np.array_equal(getattr(sa, name), getattr(sb, name)), name
    assert sa.next_id == sb.next_id


def test_sinks_refuse_subcycling():
    """Sinks move with the global step: the subcycled hierarchy is refused at build time."""
    with pytest.raises(UserError, match="subcycle"):
        _small(False, ["grid.time_refinement=subcycle"])


def test_sink_leaving_the_finest_level_stops_the_run():
    """A sink driven towards the edge of the finest level stops the run, naming the sink
    and the level, before its accretion region leaves the level."""
    sim = _small(False)
    lev = sim.levels[-1]
    x_edge = lev.geometry.upper[0]
    margin = sim.sink_system.margin(lev)
    sim.sink_system.add(1e30, [x_edge - margin - 0.1 * lev.dx, 0.0, 0.0], [3e5, 0.0, 0.0], 0.0)
    sim._solve_gravity()
    with pytest.raises(NumericalFailure, match=r"sink 0 .* leaves level 1"):
        for _ in range(200):
            sim.step(math.inf)


def test_no_sink_code_without_sinks():
    """A case without [sinks] builds no sink system and reports no sinks."""
    sim = build_solver(load_case("uniform_collapse", SMALL[:5]))
    assert sim.sink_system is None and sim.sinks().n == 0


def test_run_loop_stop_and_resume_with_sinks_is_bitwise_identical(tmp_path):
    """Through the run loop (run_case): a run stopped at 0.72 t_ff, after its sink formed,
    and resumed from its checkpoint to 0.80 t_ff writes the same series.nc, sink
    variables included, as the uninterrupted run."""
    import xarray as xr

    from cases import registry
    from runner.session import run_case

    out = ["output.every=0.02", "output.snapshot_every=0.2", "output.checkpoint_every_tff=0.04"]
    spec = load_case("uniform_collapse", [*SMALL, *out])
    grid = registry.get("grid")
    assert run_case(grid, spec, tmp_path / "full", until=0.80, quiet=True) == 0
    assert run_case(grid, spec, tmp_path / "part", until=0.72, quiet=True) == 0
    assert run_case(grid, spec, tmp_path / "part", until=0.80, quiet=True, resume=True) == 0
    with xr.open_dataset(tmp_path / "full" / "series.nc", engine="h5netcdf") as a, \
            xr.open_dataset(tmp_path / "part" / "series.nc", engine="h5netcdf") as b:
        assert int(a["n_sinks"].values[-1]) >= 1
        assert a.sizes == b.sizes
        for v in a.data_vars:
            if v != "wall_s":
                np.testing.assert_array_equal(a[v].values, b[v].values, err_msg=v)
