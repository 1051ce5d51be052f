"""The hydro kernels against a frozen pure-numpy reference of the same operations.

One transport sweep along each axis (grid.operators.transport_sweep: mass flux, density,
momentum fluxes, velocities) and one source step (grid.operators.source_step: zone and
viscous pressures, accelerations), each on a random ghosted state, and the ghost fills of
every boundary kind.  The reference below writes the update of docs/grid.md (Stone &
Norman 1992, eqs. 48-58) as whole-array numpy expressions, each element computed with
the same IEEE-754 operations in the same order as the numba loops (no fastmath, no
reassociation, no fused multiply-add in either), so the bound is exact equality of every
bit: a kernel rewrite that reorders arithmetic fails here and has to argue its round-off
instead.  The shape is not cubic and differs along every axis, so that an offset
applied along the wrong axis shows; ghosts are random too, and a block of constant
density and velocity puts the limiter's zero-slope select (0/0 discarded) in play.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from cases.eos import isothermal
from cases.geometry import LevelGeometry
from grid import boundary_kernels as bk
from grid.heating import heating_params
from grid.levels import NG, ScratchPool, level_from_arrays
from grid.operators import source_step, transport_sweep

SHAPE = (13, 11, 9)
AXES = ((1, 0, 0), (0, 1, 0), (0, 0, 1))
DX = 0.7
DT = 0.21  # |v| dt / dx <= 0.3 dt / dx * 4 sigma < 1 for the random speeds below


# --- the frozen reference ----------------------------------------------------------------
def _at(arr, off, lo, hi):
    """arr over the box [lo, hi) shifted by the offset triple ``off``."""
    return arr[tuple(slice(a + o, b + o) for a, b, o in zip(lo, hi, off))]


def _mul(off, m):
    return tuple(m * o for o in off)


def _slope(qm, q0, qp):
    dl = q0 - qm
    dr = qp - q0
    prod = dl * dr
    s = 2.0 * prod / (dl + dr)
    return np.where(prod > 0.0, s, 0.0)


def _upwind(qm2, qm1, q0, qp1, courant):
    up = qm1 + 0.5 * (1.0 - courant) * _slope(qm2, qm1, q0)
    down = q0 - 0.5 * (1.0 + courant) * _slope(qm1, q0, qp1)
    return np.where(courant >= 0.0, up, down)


def reference_sweep(f: dict, axis: int, dt: float, dx: float) -> dict:
    """New rho, vx, vy, vz, the mass flux and the transverse-momentum fluxes of one sweep
    along ``axis`` (ranges as in grid.operators.transport_sweep)."""
    names = ("vx", "vy", "vz")
    t1, t2 = [t for t in range(3) if t != axis]
    od, o1, o2 = AXES[axis], AXES[t1], AXES[t2]
    rho, vd, vt1, vt2 = f["rho"], f[names[axis]], f[names[t1]], f[names[t2]]
    g = NG
    n = SHAPE
    dtdx = dt / dx
    m1, p1, m2, p2 = _mul(od, -1), od, _mul(od, -2), _mul(od, 2)
    z = (0, 0, 0)
    lo = [g - 1] * 3
    hi = [g + m for m in n]
    hi[axis] += 1
    flux = np.zeros_like(rho)
    v = _at(vd, z, lo, hi)
    r = _upwind(_at(rho, m2, lo, hi), _at(rho, m1, lo, hi), _at(rho, z, lo, hi),
                _at(rho, p1, lo, hi), v * dtdx)
    _at(flux, z, lo, hi)[...] = r * v
    hi_r = list(hi)
    hi_r[axis] -= 1
    rho_new = rho.copy()
    _at(rho_new, z, lo, hi_r)[...] = _at(rho, z, lo, hi_r) - dtdx * (
        _at(flux, p1, lo, hi_r) - _at(flux, z, lo, hi_r))
    la = [g] * 3
    ha = [g + m for m in n]
    lm, hm = list(la), list(ha)
    lm[axis] -= 1
    hm[axis] += 1
    gf, h1, h2 = (np.zeros_like(rho) for _ in range(3))

    def a(arr, off):
        return _at(arr, off, lm, hm)

    f0, v0, vp = a(flux, z), a(vd, z), a(vd, p1)
    vv = _upwind(a(vd, m1), v0, vp, a(vd, p2), 0.5 * (v0 + vp) * dtdx)
    a(gf, z)[...] = 0.5 * (f0 + a(flux, p1)) * vv
    for vt, ot, h in ((vt1, o1, h1), (vt2, o2, h2)):
        mt = _mul(ot, -1)
        vbar = 0.5 * (a(vd, mt) + v0)
        vv = _upwind(a(vt, m2), a(vt, m1), a(vt, z), a(vt, p1), vbar * dtdx)
        a(h, z)[...] = 0.5 * (a(flux, mt) + f0) * vv
    out = {"rho": rho_new, "flux": flux, "h1": h1, "h2": h2}

    def new_velocity(vel, ot, dflux):
        mt = _mul(ot, -1)
        s = _at(vel, z, la, ha) * 0.5 * (_at(rho, z, la, ha) + _at(rho, mt, la, ha)) \
            - dtdx * dflux
        new = vel.copy()
        _at(new, z, la, ha)[...] = s / (0.5 * (_at(rho_new, z, la, ha)
                                               + _at(rho_new, mt, la, ha)))
        return new

    out[names[axis]] = new_velocity(vd, od, _at(gf, z, la, ha) - _at(gf, m1, la, ha))
    out[names[t1]] = new_velocity(vt1, o1, _at(h1, p1, la, ha) - _at(h1, z, la, ha))
    out[names[t2]] = new_velocity(vt2, o2, _at(h2, p1, la, ha) - _at(h2, z, la, ha))
    return out


def reference_source(f: dict, dt: float, dx: float, cs2: float, heat, c_visc: float):
    """Face velocities after one source step (grid.operators.source_step), isothermal
    EOS with Truelove heating ``heat`` = [on, G dx^2 / (pi eta^2)]."""
    rho = f["rho"]
    g = NG
    lo = [g - 1] * 3
    hi = [g + m for m in SHAPE]
    z = (0, 0, 0)
    p = np.zeros_like(rho)
    q = [np.zeros_like(rho) for _ in range(3)]
    r = _at(rho, z, lo, hi)
    pe = cs2 * r
    if heat[0] != 0.0:
        ph = heat[1] * r * r
        pe = np.where(ph > pe, ph, pe)
    _at(p, z, lo, hi)[...] = pe
    for ax, name in enumerate(("vx", "vy", "vz")):
        dv = _at(f[name], AXES[ax], lo, hi) - _at(f[name], z, lo, hi)
        _at(q[ax], z, lo, hi)[...] = np.where(dv < 0.0, c_visc * r * dv * dv, 0.0)
    la = [g] * 3
    ha = [g + m for m in SHAPE]
    fdt = dt / dx
    out = {}
    for ax, name in enumerate(("vx", "vy", "vz")):
        m = _mul(AXES[ax], -1)

        def b(arr, off=z):
            return _at(arr, off, la, ha)

        rf = 0.5 * (b(rho) + b(rho, m))
        new = f[name].copy()
        b(new)[...] = b(f[name]) - fdt * ((b(p) - b(p, m) + b(q[ax]) - b(q[ax], m)) / rf
                                          + b(f["phi"]) - b(f["phi"], m))
        out[name] = new
    return out


def reference_fill(a: np.ndarray, ng: int, lower: bool, kind: str, staggered: bool):
    """Ghosts along the first axis of ``a`` (docs/grid.md, boundary kinds); the clamps
    are Python's min(x, 0) and max(x, 0), which keep a -0.0 (numpy's minimum does not)."""
    a = a.copy()
    n = a.shape[0] - 2 * ng
    top = ng + n
    if kind == "periodic":
        if lower:
            a[:ng] = a[n:n + ng]
        else:
            a[top:] = a[ng:2 * ng]
    elif kind == "outflow":
        if lower:
            if staggered:
                a[ng] = np.where(0.0 < a[ng + 1], 0.0, a[ng + 1])  # min(x, 0)
            a[:ng] = a[ng]
        else:
            if staggered:
                a[top] = np.where(0.0 > a[top - 1], 0.0, a[top - 1])  # max
                a[top + 1:] = a[top]
            else:
                a[top:] = a[top - 1]
    else:
        if lower:
            if staggered:
                a[ng] = 0.0
                for m in range(1, ng + 1):
                    a[ng - m] = -a[ng + m]
            else:
                for m in range(ng):
                    a[ng - 1 - m] = a[ng + m]
        else:
            if staggered:
                a[top] = 0.0
                for m in range(1, ng):
                    a[top + m] = -a[top - m]
            else:
                for m in range(ng):
                    a[top + m] = a[top - 1 - m]
    return a


# --- the state -------------------------------------------------------------------------
def random_level(seed: int):
    """A level of SHAPE with random density, velocities and potential, ghosts included."""
    rng = np.random.default_rng(seed)
    geo = LevelGeometry(0, DX, (0.0, 0.0, 0.0), SHAPE, 1)
    lev = level_from_arrays(geo, np.ones(SHAPE), *(np.zeros(SHAPE) for _ in range(3)),
                            ScratchPool())
    full = lev.rho.shape
    lev.rho[...] = 0.5 + rng.random(full)
    for name in ("vx", "vy", "vz"):
        getattr(lev, name)[...] = 0.3 * rng.standard_normal(full)
    lev.phi[...] = rng.standard_normal(full)
    # a flat block: zero slopes, the limiter's discarded 0/0
    block = (slice(4, 9), slice(2, 7), slice(5, 10))
    lev.rho[block] = 1.25
    lev.vx[block] = 0.1
    lev.vy[block] = -0.2
    return lev


def _fields(lev) -> dict:
    return {name: np.array(getattr(lev, name)) for name in ("rho", "vx", "vy", "vz", "phi")}


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_transport_sweep_is_bit_identical_to_the_reference(axis):
    lev = random_level(10 + axis)
    before = _fields(lev)
    with np.errstate(divide="ignore", invalid="ignore"):
        want = reference_sweep(before, axis, DT, DX)
    transport_sweep(lev, axis, DT)
    for name in ("vx", "vy", "vz"):
        assert _same(getattr(lev, name), want[name]), name
    # the new density is defined on the cells the next sweep reads before its ghost fill
    inner = tuple(slice(NG - 1, NG + m) for m in SHAPE)
    assert _same(lev.rho[inner], want["rho"][inner])
    # the fluxes the level coupling reads after the sweep: mass on the d-faces
    # [ng, ng + n] over the active cells across, transverse momenta on the same faces
    s = lev.scratch
    g = NG
    sl = [slice(g, g + m) for m in SHAPE]
    sl[axis] = slice(g, g + SHAPE[axis] + 1)
    sl = tuple(sl)
    assert _same(s["flux"][sl], want["flux"][sl])
    assert _same(s["p"][sl], want["h1"][sl])
    assert _same(s["qx"][sl], want["h2"][sl])


@pytest.mark.parametrize("heating", [False, True])
def test_source_step_is_bit_identical_to_the_reference(heating):
    lev = random_level(20 + heating)
    before = _fields(lev)
    cs2, c_visc = 0.8, 0.35
    heat = heating_params(heating, DX, 0.5, 1.3)
    want = reference_source(before, DT, DX, cs2, heat, c_visc)
    if heating:  # both branches of the heated pressure occur
        r = before["rho"]
        assert np.any(heat[1] * r * r > cs2 * r) and np.any(heat[1] * r * r < cs2 * r)
    source_step(lev, DT, isothermal(cs2), heat, c_visc)
    for name in ("vx", "vy", "vz"):
        assert _same(getattr(lev, name), want[name]), name
    assert _same(lev.rho, before["rho"])


def test_ghost_fills_are_bit_identical_to_the_reference():
    rng = np.random.default_rng(30)
    base = rng.standard_normal(tuple(m + 2 * NG for m in SHAPE))
    base[base < -1.2] = -0.0  # signed zeros survive a copy, not a multiplication
    for axis, lower, kind, stag in itertools.product(range(3), (True, False),
                                                     bk.BOUNDARY_KINDS, (False, True)):
        arr = base.copy()
        bk.fill_physical(arr, axis, NG, "lower" if lower else "upper", kind, stag)
        want = np.moveaxis(reference_fill(np.moveaxis(base, axis, 0), NG, lower, kind,
                                          stag), 0, axis)
        assert _same(arr, want), (axis, lower, kind, stag)
