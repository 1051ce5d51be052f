"""Time refinement per level (grid.time_refinement = "subcycle", grid/subcycle.py).

Same small hierarchy as tests/test_grid_nested.py (base 16^3, a 4x and a 2x subgrid of
16^3, no gravity); the bounds are the ones of the global-step tests there, for the same
reasons (round-off of sums over ~1e4 cells, limiter switches amplifying round-off).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_grid_nested import _pulse, _swirl, hierarchy, small_spec
from tool_modules import load_tool

from cases.eos import eos_params
from grid.simulation import GridSimulation


def make_sim(spec, levels, mode="subcycle", courant=0.5, **kwargs):
    bz = "reflect" if spec.grid.mirror_z else "outflow"
    return GridSimulation(levels, eos_params(spec), courant=courant, viscosity=0.1,
                          boundaries=(("outflow", "outflow"), ("outflow", "outflow"),
                                      (bz, "outflow")), g_const=0.0, time_refinement=mode,
                          **kwargs)


SCHEMES = pytest.mark.parametrize("scheme", ["zeus", "second_order"])


@SCHEMES
def test_uniform_medium_stays_at_rest(scheme):
    """Interpolation in time of a state that does not change is exact: rest stays rest
    (the same 1e-13 / 1e-12 c_s bounds as the global step), with either time scheme."""
    spec = small_spec()
    rho0 = 3.8e-18
    sim = make_sim(spec, hierarchy(spec, lambda x, y, z: np.full(x.shape, rho0)),
                   time_scheme=scheme)
    for _ in range(10):
        sim.step(np.inf)
    assert sim.subcycler.last_counts[1] > 1  # the levels did subcycle
    for lev in sim.levels:
        assert np.max(np.abs(lev.active("rho") / rho0 - 1.0)) < 1e-13
        for name in ("vx", "vy", "vz"):
            assert np.max(np.abs(lev.active(name))) < 1e-12 * spec.eos.cs


def test_levels_take_their_own_steps():
    """Every level ends the base step at the same time, none takes a step longer than the
    base's, and the 4x subgrid (limited by its sound crossing) takes more steps than the
    base."""
    spec = small_spec()
    sim = make_sim(spec, hierarchy(spec, _pulse, _swirl))
    for _ in range(3):
        sim.step(np.inf)
        sc = sim.subcycler
        assert all(t == sim.t for t in sc.t)
        counts = sc.last_counts
        assert counts[0] == 1 and counts[1] >= 2 and counts[2] >= counts[1]
        assert all(0 < dt <= sim.dt for dt in sc.dt)
    assert sim.dt_min == min(sim.subcycler.dt)
    assert "level 2" in sim.dt_min_where()


@SCHEMES
def test_mass_conserved_with_reflux(scheme):
    """A rotating pressure pulse crossing two level boundaries, levels subcycled: mass
    (counted once, plus what left the box) is conserved to round-off (bound 1e-12 as for
    the global step: ~1e4-term sums), with either time scheme."""
    spec = small_spec()
    sim = make_sim(spec, hierarchy(spec, _pulse, _swirl), time_scheme=scheme)
    m0 = sim.diagnostics()["mass"]
    for _ in range(30):
        sim.step(np.inf)
    d = sim.diagnostics()
    drift = (d["mass"] + d["mass_outflow"]) / m0 - 1.0
    assert d["mass_outflow"] > 0  # the test crosses the outer boundary too
    assert abs(drift) < 1e-12


def test_mass_only_reflux_keeps_mass_and_leaves_the_velocities():
    """grid.reflux = "mass": the mass is still conserved to round-off (same bound as
    above), the synchronisation changes no parent velocity outside the child (the
    faces strictly inside it are restricted, as always), and the default, which
    refluxes the transverse momenta, does change some there."""
    from grid.subcycle import Subcycler

    spec = small_spec()
    changed = {}
    for reflux in ("mass", "mass_momentum"):
        sim = make_sim(spec, hierarchy(spec, _pulse, _swirl))
        sim.reflux = reflux
        m0 = sim.diagnostics()["mass"]
        for _ in range(6):
            sim.step(np.inf)
        d = sim.diagnostics()
        assert abs((d["mass"] + d["mass_outflow"]) / m0 - 1.0) < 1e-12
        # one more base step, the parent's velocities looked at around the
        # synchronisation of level 0 with its child
        sub = sim.subcycler
        assert isinstance(sub, Subcycler)
        seen = {}
        original = sub._synchronise

        def spy(k, original=original, sim=sim, seen=seen):
            if k == 0:
                seen["before"] = [getattr(sim.levels[0], n).copy() for n in ("vx", "vy", "vz")]
            original(k)
            if k == 0:
                seen["after"] = [getattr(sim.levels[0], n).copy() for n in ("vx", "vy", "vz")]
        sub._synchronise = spy
        sim.step(np.inf)
        child = sim.levels[1]
        lo = [int(s) for s in child.start]
        hi = [a + m // child.ratio for a, m in zip(lo, child.n)]
        diff = 0
        for ax, (b, a) in enumerate(zip(seen["before"], seen["after"])):
            outside = np.ones(b.shape, bool)
            inner = [slice(l, h) for l, h in zip(lo, hi)]
            inner[ax] = slice(lo[ax] + 1, hi[ax])  # faces strictly inside the child
            outside[tuple(inner)] = False
            diff += int(np.count_nonzero(a[outside] != b[outside]))
        changed[reflux] = diff
    assert changed["mass"] == 0
    assert changed["mass_momentum"] > 0


@SCHEMES
def test_mirror_matches_full_domain(scheme):
    """mirror_z half = the z >= 0 half of the full domain, with subcycling and either time
    scheme (bound 1e-8 as for the global step; measured 1.3e-15 after 4 steps)."""
    full_spec = small_spec()
    half_spec = small_spec("grid.mirror_z=true")
    full = make_sim(full_spec, hierarchy(full_spec, _pulse, _swirl), time_scheme=scheme)
    half = make_sim(half_spec, hierarchy(half_spec, _pulse, _swirl), time_scheme=scheme)
    for _ in range(8):
        t = full.t + 3.0 * full.time_step()
        full.step(t)
        half.step(t)
    for lf, lh in zip(full.levels, half.levels):
        nz = lh.n[2]
        for name in ("rho", "vx", "vy", "vz"):
            a = lf.active(name)[:, :, nz:]
            assert np.max(np.abs(a - lh.active(name))) <= 1e-8 * np.max(np.abs(getattr(lf, name)))


def pulse_errors(**kwargs):
    """Mean density error per level of the subcycled pulse at Courant 0.5 and 0.125
    against a global-step run at Courant 0.05 (the reference), all with ``kwargs``.  The
    reference takes the subcycled step's pressure force at the level boundaries
    (grid.interface_pressure = restricted), so that the two differ in time only."""
    kwargs.setdefault("interface_pressure", "restricted")
    spec = small_spec()
    t_end = 1.0e12

    def run(mode, courant):
        sim = make_sim(spec, hierarchy(spec, _pulse, _swirl), mode, courant, **kwargs)
        while sim.t < t_end:
            sim.step(t_end)
        return [np.array(lev.active("rho")) for lev in sim.levels]

    ref = run("global", 0.05)
    coarse, fine = run("subcycle", 0.5), run("subcycle", 0.125)
    return [((np.abs(c - r) / r.max()).mean(), (np.abs(f - r) / r.max()).mean())
            for c, f, r in zip(coarse, fine, ref)]


def test_subcycled_pulse_converges_to_the_global_step():
    """The subcycled and the global-step evolutions differ by time-discretisation error
    only: the subcycled run's mean density error on every level (pulse_errors) falls at
    least by half when the Courant number goes from 0.5 to 0.125 (a consistent
    first-order-in-time coupling gives a factor 4; measured with even steps 0.23 / 0.33 /
    0.15 on levels 0 / 1 / 2: mean errors 5.9e-3 / 1.3e-2 / 1.4e-2 at 0.5 and 1.4e-3 /
    4.2e-3 / 2.1e-3 at 0.125; with clipped steps 0.23 / 0.32 / 0.16)."""
    for k, (e_coarse, e_fine) in enumerate(pulse_errors()):
        print(k, e_coarse, e_fine)
        assert e_fine < 0.5 * e_coarse


def test_second_order_subcycled_pulse_converges_to_the_global_step():
    """The same with grid.time_scheme = second_order on every level, against the global
    second-order step, with the bound of the ZEUS test above.  Both reflux the mass
    only, so that the spatial scheme at the level boundaries is the same and what is
    left is the time coupling (measured with even steps 0.22 / 0.25 / 0.24 on levels 0 / 1
    / 2: 2.9e-3 / 3.0e-3 / 1.6e-3 at 0.5, 6.5e-4 / 7.5e-4 / 3.9e-4 at 0.125; with clipped
    steps 0.22 / 0.24 / 0.24)."""
    for k, (e_coarse, e_fine) in enumerate(pulse_errors(time_scheme="second_order",
                                                        reflux="mass")):
        print(k, e_coarse, e_fine)
        assert e_fine < 0.5 * e_coarse


def test_subcycled_zeus_reports_its_first_order_base_step():
    """The guards of the subcycled steps' failure modes (docs/grid.md, "The base step
    and the time scheme", "Sound waves in quiet gas across subcycled levels"): at the
    start of a subcycled run the quiet-gas note, and for the ZEUS step the first-order
    note before it; none with the global step; nothing more after a step."""
    from grid.simulation import SUBCYCLED_QUIET_GAS_NOTE, SUBCYCLED_ZEUS_NOTE

    spec = small_spec()
    for mode, scheme, expected in (
            ("subcycle", "zeus", [SUBCYCLED_ZEUS_NOTE, SUBCYCLED_QUIET_GAS_NOTE]),
            ("subcycle", "second_order", [SUBCYCLED_QUIET_GAS_NOTE]), ("global", "zeus", [])):
        sim = make_sim(spec, hierarchy(spec, _pulse, _swirl), mode, time_scheme=scheme)
        assert sim.events() == expected
        sim.step(np.inf)
        assert sim.events() == []


@pytest.mark.parametrize("variant", ["equal-steps", "start-faces", "end-ghosts",
                                     "restricted-interior", "mid-velocities"])
def test_subcycle_variants_tool_runs(tmp_path, variant):
    """tools/subcycle_variants.py (the diagnostics of docs/grid.md) still fits the
    subcycled step's methods: each variant runs a small subcycled case to its end."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    out = tmp_path / "run"
    cmd = [sys.executable, str(root / "tools" / "subcycle_variants.py"), variant, "run",
           "bb93", "--solver", "grid", "--set", "grid.levels=1", "--set",
           "grid.base_cells=16", "--set", "grid.sub_nx=16", "--set", "grid.sub_ny=16",
           "--set", "grid.sub_nz=16", "--set", "grid.mirror_z=true", "--set",
           "grid.time_refinement=subcycle", "--until", "0.02", "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (out / "series.nc").exists()


def test_amplification_matrix_of_the_base_step(monkeypatch):
    """tools/subcycle_stability.py, planar case, 16 base cells, Courant 0.5 (docs/grid.md,
    "Sound waves in quiet gas across subcycled levels"): the global step is neutral (the
    kick-drift update keeps every mode on the unit circle, max |lambda| = 1 to round-off;
    bound 1e-6, measured 1 to 10 digits, the eigenvalue 1 being the mass); the subcycled
    ZEUS step has a growing mode (measured 1.028; bound > 1.01); with the parent's
    end-of-step velocity as the child's transport ghosts it is neutral again (measured
    1 to 6 digits)."""
    import grid.subcycle as subcycle

    tool = load_tool("subcycle_stability")
    for scheme in ("zeus", "second_order"):
        lam = tool.largest_eigenvalue(tool.amplification(16, "global", scheme, 0.5))
        assert lam < 1.0 + 1e-6, (scheme, lam)
    lam = tool.largest_eigenvalue(tool.amplification(16, "subcycle", "zeus", 0.5))
    print(f"subcycled ZEUS: max |lambda| = {lam:.6f}")
    assert lam > 1.01
    monkeypatch.setattr(subcycle.Subcycler, "fill", subcycle.Subcycler.fill)
    tool.end_velocity_ghosts()
    lam = tool.largest_eigenvalue(tool.amplification(16, "subcycle", "zeus", 0.5))
    print(f"subcycled ZEUS, end-of-step velocity ghosts: max |lambda| = {lam:.6f}")
    assert lam < 1.0 + 1e-6
