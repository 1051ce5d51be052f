"""Nested-grid coupling: rest stays rest, linear fields prolong exactly, mirror = full domain.

Bounds: round-off (1e-12 to 1e-13: uniform rest, linear prolongation, mass with
refluxing, measured 2e-16 in 60 steps).  The mirror run equals the full one to
round-off at first; limiter switches amplify that to ~1e-10 in 30 steps (measured), and
the bound 1e-8 leaves 100x for that growth.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cases.eos import eos_params
from cases.geometry import level_geometries
from cases.spec import load_case
from grid import boundary_kernels as bk
from grid.levels import STAGGER, ScratchPool, level_from_arrays
from grid.simulation import GridSimulation
from grid.transport_kernels import van_leer_slope

SMALL = ["grid.base_cells=16", "grid.levels=2", "grid.sub_nx=16", "grid.sub_ny=16",
         "grid.sub_nz=16", "grid.heating=false"]


def small_spec(*extra):
    return load_case("bb93", SMALL + list(extra))


def hierarchy(spec, rho_fn, v_fn=None):
    """Levels of ``spec`` with rho = rho_fn(x, y, z) and face velocities v_fn(axis, x, y, z)."""
    pool = ScratchPool()
    levels = []
    for geo in level_geometries(spec):
        c = [geo.centres(a) for a in range(3)]
        x, y, z = np.meshgrid(*c, indexing="ij")
        rho = rho_fn(x, y, z)
        vs = []
        for ax in range(3):
            pos = [x, y, z]
            pos[ax] = pos[ax] - 0.5 * geo.dx  # lower faces
            vs.append(np.zeros(geo.shape) if v_fn is None else v_fn(ax, *pos))
        levels.append(level_from_arrays(geo, rho, *vs, pool, parent=levels[-1] if levels else None))
    return levels


def make_sim(spec, levels):
    bz = "reflect" if spec.grid.mirror_z else "outflow"
    return GridSimulation(levels, eos_params(spec), courant=0.5, viscosity=0.1,
                          boundaries=(("outflow", "outflow"), ("outflow", "outflow"),
                                      (bz, "outflow")), g_const=0.0)


def test_uniform_medium_stays_at_rest():
    spec = small_spec()
    rho0 = 3.8e-18
    levels = hierarchy(spec, lambda x, y, z: np.full(x.shape, rho0))
    sim = make_sim(spec, levels)
    for _ in range(20):
        sim.step(np.inf)
    cs = spec.eos.cs
    for lev in levels:
        assert np.max(np.abs(lev.active("rho") / rho0 - 1.0)) < 1e-13
        for name in ("vx", "vy", "vz"):
            assert np.max(np.abs(lev.active(name))) < 1e-12 * cs


def test_linear_field_prolongs_exactly():
    """Limited linear interpolation reproduces a linear field in every child ghost."""
    spec = small_spec()
    a, b, c = 2.0, -1.0, 0.5
    geos = level_geometries(spec)
    scale = geos[0].dx

    def field(x, y, z):
        return 100.0 + (a * x + b * y + c * z) / scale

    levels = hierarchy(spec, field, lambda ax, x, y, z: field(x, y, z))
    for lev in levels[1:]:
        for name, stag in (("rho", -1), ("vx", 0), ("vy", 1), ("vz", 2)):
            arr = getattr(lev, name)
            g = lev.ng
            ghost = np.ones(arr.shape, bool)
            ghost[g:-g, g:-g, g:-g] = False
            arr[ghost] = 0.0
            parent = getattr(levels[lev.geometry.index - 1], name)
            bk.prolong_ghosts(parent, arr, stag, lev.ratio, lev.corner, lev.ng, bk.NO_SKIP)
            geo = lev.geometry
            pos = [geo.origin[ax] + (np.arange(geo.shape[ax] + 2 * lev.ng) - lev.ng + 0.5)
                   * geo.dx for ax in range(3)]
            if stag >= 0:
                pos[stag] = pos[stag] - 0.5 * geo.dx
            x, y, z = np.meshgrid(*pos, indexing="ij")
            assert np.allclose(arr[ghost], field(x, y, z)[ghost], rtol=1e-12, atol=1e-9)


def _prolonged_value(parent, u, stagger):
    """One ghost from its definition: the parent value plus van Leer slope times offset
    along each cell-centred axis; along the stagger axis the linear mix of the two
    parent faces around the child face (weight of the upper one: the fractional part of
    the face coordinate, skipped when 0)."""
    idx = [math.floor(x) for x in u]
    off = [0.0 if a == stagger else u[a] - idx[a] - 0.5 for a in range(3)]

    def value(p):
        q = parent[tuple(p)]
        v = q
        for a in range(3):
            if off[a] != 0.0:
                lo, hi = list(p), list(p)
                lo[a] -= 1
                hi[a] += 1
                v += off[a] * van_leer_slope(parent[tuple(lo)], q, parent[tuple(hi)])
        return v

    v = value(idx)
    if stagger >= 0:
        w = u[stagger] - idx[stagger]
        if w > 0.0:
            nxt = list(idx)
            nxt[stagger] += 1
            v = (1.0 - w) * v + w * value(nxt)
    return v


@pytest.mark.parametrize("ratio, corner", [(2, (5.0, 4.5, 3.0)), (4, (3.25, 3.0, 3.5))])
@pytest.mark.parametrize("stagger", [-1, 0, 1, 2])
def test_prolonged_ghosts_are_the_per_ghost_formula_bit_for_bit(ratio, corner, stagger):
    """Every ghost (and the lower boundary face of a staggered field) equals the formula
    evaluated ghost by ghost, exactly: the kernel shares each parent cell's slopes between
    the ghosts it feeds, which must not change a bit.  Random parent values exercise the
    limiter's extrema and both signs of every slope; the active cells are left alone."""
    rng = np.random.default_rng(7 + ratio + stagger)
    ng = 3
    child = rng.random((2 * ng + 8, 2 * ng + 12, 2 * ng + 4))
    before = child.copy()
    span = [int(np.ceil(n / ratio)) + 2 * ng + 4 for n in child.shape]
    parent = rng.random(span)
    bk.prolong_ghosts(parent, child, stagger, ratio, np.asarray(corner), ng, bk.NO_SKIP)
    for i, j, k in np.ndindex(child.shape):
        ghost = not all(ng <= c < n - ng for c, n in zip((i, j, k), child.shape))
        ghost = ghost or (stagger >= 0 and (i, j, k)[stagger] == ng)
        if not ghost:
            assert child[i, j, k] == before[i, j, k]
            continue
        u = [corner[a] + ((c - ng) + (0.0 if a == stagger else 0.5)) / ratio
             for a, c in enumerate((i, j, k))]
        assert child[i, j, k] == _prolonged_value(parent, u, stagger), (i, j, k)


@pytest.mark.parametrize("stagger", [-1, 0, 1, 2])
def test_skipped_sides_are_left_alone_and_the_rest_prolonged_as_before(stagger):
    """``skip``: the flagged sides (their ghost layers over every column, and the
    boundary face of a field staggered along that axis) keep their values; every other
    ghost is what the kernel gives without skipping, bit for bit."""
    rng = np.random.default_rng(11 + stagger)
    ng, ratio, corner = 3, 2, np.array([5.0, 4.5, 3.0])
    child = rng.random((2 * ng + 8, 2 * ng + 12, 2 * ng + 4))
    parent = rng.random([int(np.ceil(n / ratio)) + 2 * ng + 4 for n in child.shape])
    full = child.copy()
    bk.prolong_ghosts(parent, full, stagger, ratio, corner, ng, bk.NO_SKIP)
    skip = np.zeros((3, 2), np.bool_)
    skip[2, 0] = skip[0, 1] = True  # z lower (the mirror plane) and x upper
    part = child.copy()
    bk.prolong_ghosts(parent, part, stagger, ratio, corner, ng, skip)
    left = np.zeros(child.shape, bool)
    left[:, :, :ng + (1 if stagger == 2 else 0)] = True
    left[child.shape[0] - ng:, :, :] = True
    assert np.array_equal(part[left], child[left])
    assert np.array_equal(part[~left], full[~left])


def test_mirror_fill_equals_prolonging_every_side_first():
    """On a mirror_z hierarchy, fill_ghosts (the z = 0 side not prolonged) gives the
    arrays of prolonging every side and then reflecting, bit for bit."""
    from grid.ghosts import _touches, fill_ghosts, fill_level

    spec = small_spec("grid.mirror_z=true")
    runs = []
    for _ in range(2):
        levels = hierarchy(spec, _pulse, _swirl)
        sim = make_sim(spec, levels)
        rng = np.random.default_rng(5)
        for lev in levels:  # values without symmetry: every ghost source matters
            for name in ("rho", "vx", "vy", "vz"):
                getattr(lev, name)[...] *= 1.0 + 0.1 * rng.random(getattr(lev, name).shape)
        runs.append((levels, sim.boundaries))
    (new, boundaries), (old, _) = runs
    assert boundaries[2][0] == "reflect"
    fill_ghosts(new, boundaries)
    for k, lev in enumerate(old):
        for name in ("rho", "vx", "vy", "vz"):
            if k == 0:
                fill_level(lev, old[0], name, boundaries)
                continue
            arr, stag = getattr(lev, name), STAGGER[name]
            bk.prolong_ghosts(getattr(old[k - 1], name), arr, stag, lev.ratio, lev.corner,
                              lev.ng, bk.NO_SKIP)
            for ax in range(3):
                for side, kind in zip(("lower", "upper"), boundaries[ax]):
                    if kind == "reflect" and _touches(lev, old[0], ax, side):
                        bk.fill_physical(arr, ax, lev.ng, side, kind, stag == ax)
    for k in range(len(new)):
        for name in ("rho", "vx", "vy", "vz"):
            assert np.array_equal(getattr(new[k], name), getattr(old[k], name)), (k, name)


def _pulse(x, y, z, r0=5e16):
    return 3.8e-18 * (1.0 + 2.0 * np.exp(-(x * x + y * y + z * z) / (0.3 * r0) ** 2))


def _swirl(ax, x, y, z):
    om = 7.2e-13
    return [-om * y, om * x, np.zeros_like(z)][ax]


@pytest.mark.parametrize("steps", [30])
def test_mirror_matches_full_domain(steps):
    """A z-symmetric rotating pulse: the mirror_z half equals the z >= 0 half of the full run.

    Equal to round-off at first (1e-16); limiter switches amplify it to ~1e-10 in 30 steps.
    """
    full_spec = small_spec()
    half_spec = small_spec("grid.mirror_z=true")
    full = make_sim(full_spec, hierarchy(full_spec, _pulse, _swirl))
    half = make_sim(half_spec, hierarchy(half_spec, _pulse, _swirl))
    for _ in range(steps):
        dt = full.time_step()
        full.step(full.t + dt)
        half.step(half.t + dt)
    for lf, lh in zip(full.levels, half.levels):
        nz = lh.n[2]
        for name in ("rho", "vx", "vy"):
            a = lf.active(name)[:, :, nz:]
            b = lh.active(name)
            assert np.max(np.abs(a - b)) <= 1e-8 * np.max(np.abs(a))
        a = lf.active("vz")[:, :, nz:]
        assert np.max(np.abs(a - lh.active("vz"))) <= 1e-8 * np.max(np.abs(lf.vz))
    df, dh = full.diagnostics(), half.diagnostics()
    for key in ("mass", "e_kin", "l_z", "rho_cen", "rho_max"):
        assert dh[key] == pytest.approx(df[key], rel=1e-8)


def test_pulse_mass_drift_is_small():
    """A rotating pressure pulse crossing two level boundaries: with refluxing the total mass
    (counted once, plus what left the box) is conserved to round-off (measured 2e-16 in 60
    steps; 3.8e-6 without refluxing)."""
    spec = small_spec()
    sim = make_sim(spec, hierarchy(spec, _pulse, _swirl))
    m0 = sim.diagnostics()["mass"]
    for _ in range(60):
        sim.step(np.inf)
    d = sim.diagnostics()
    drift = (d["mass"] + d["mass_outflow"]) / m0 - 1.0
    print("relative mass drift", drift)
    assert abs(drift) < 1e-12


def test_dmda_storage_matches_numpy():
    """Fields held in PETSc DMDA local vectors give the same evolution as plain arrays."""
    pytest.importorskip("petsc4py")
    from grid import build_solver

    spec = small_spec()
    sims = [build_solver(spec, gravity=False, storage=s) for s in ("numpy", "dmda")]
    assert sims[1].levels[0].store is not None
    for _ in range(6):
        dt = sims[0].time_step()
        for sim in sims:
            sim.step(sim.t + dt)
    for a, b in zip(sims[0].levels, sims[1].levels):
        for name in ("rho", "vx", "vy", "vz"):
            assert np.array_equal(a.active(name), b.active(name))


def test_jeans_numbers_skip_covered_cells():
    """A level's Jeans number is judged on the cells no finer level covers."""
    from cases.derived import jeans_number

    spec = small_spec()
    sim = make_sim(spec, hierarchy(spec, _pulse))
    sim.g_const = 6.674e-8
    d = sim._check_jeans()
    cs = spec.eos.cs
    for k, (lev, w) in enumerate(zip(sim.levels, sim.weights)):
        rho_uncovered = lev.active("rho")[w > 0].max()
        assert d[f"jeans_max_level_{k}"] == pytest.approx(
            jeans_number(lev.dx, rho_uncovered, cs), rel=1e-12)
    assert sim.levels[0].active("rho").max() > sim.levels[0].active("rho")[sim.weights[0] > 0].max()
