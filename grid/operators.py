"""The operator-split parts of one step on a level hierarchy: the source step of a level,
the transport sweep of a level along one axis, the fluxes through level boundaries and
their correction (reflux), restriction of children onto parents, and the sweep order.
Used by the global step (grid.simulation) and the subcycled step (grid.subcycle)."""

from __future__ import annotations

import numpy as np

from . import boundary_kernels as bk
from . import source_kernels as sk
from . import transport_kernels as tk
from .ghosts import _touches
from .levels import VELOCITIES, Level

AXES = ((1, 0, 0), (0, 1, 0), (0, 0, 1))


def source_step(lev: Level, dt: float, eos: np.ndarray, heat: np.ndarray,
                c_visc: float) -> None:
    """Pressure, viscosity and gravity accelerations of the face velocities of one level."""
    s = lev.scratch
    lo, hi = lev.bounds(grow=1)
    hi_q = hi - 1  # zone pressures on [ng - 1, ng + n)
    sk.zone_pressures(lev.rho, lev.vx, lev.vy, lev.vz, eos, heat, c_visc, lo, hi_q,
                      s["p"], s["qx"], s["qy"], s["qz"])
    lo, hi = lev.bounds()
    sk.accelerate(lev.vx, lev.vy, lev.vz, lev.rho, s["p"], s["qx"], s["qy"], s["qz"],
                  lev.phi, dt, lev.dx, lo, hi)


def transport_sweep(lev: Level, axis: int, dt: float, compression: float = 0.0) -> float:
    """Advect density and momenta of one level along ``axis``; return the mass flux
    through the level's outer faces along that axis, (out - in) dt dA [g].

    ``compression``: 1 to advance the face densities by their half-step compression
    (second order in time, :func:`grid.transport_kernels._flux_row`), 0 not to."""
    s = lev.scratch
    g = lev.ng
    n = lev.n
    dtdx = dt / lev.dx
    t1, t2 = [t for t in range(3) if t != axis]
    vd, vt1, vt2 = (getattr(lev, VELOCITIES[a]) for a in (axis, t1, t2))
    od, o1, o2 = AXES[axis], AXES[t1], AXES[t2]
    # mass fluxes on d-faces [g-1, g+n] and across on [g-1, g+n)
    lo = np.full(3, g - 1, dtype=np.int64)
    hi = np.array([g + m for m in n], dtype=np.int64)
    hi[axis] += 1
    # and the new density on [g-1, g+n) (the last d-face row closes the last cell)
    tk.mass_flux_density(lev.rho, vd, axis, dtdx, lo, hi, compression, s["flux"],
                         s["rho_new"])
    lo_a, hi_a = lev.bounds()
    lo_m = lo_a.copy()
    lo_m[axis] -= 1
    hi_m = hi_a.copy()
    hi_m[axis] += 1
    tk.momentum_fluxes(vd, vt1, vt2, s["flux"], od, o1, o2, dtdx, lo_m, hi_m,
                       s["mflux"], s["p"], s["qx"])
    tk.sweep_update(vd, vt1, vt2, lev.rho, s["rho_new"], s["mflux"], s["p"], s["qx"],
                    od, o1, o2, dtdx, lo_a, hi_a)
    out = _boundary_flux(s["flux"], axis, g, n) * dt * lev.dx**2
    s["rho_new"] = lev.commit_density(s["rho_new"])
    return out


def _boundary_flux(flux: np.ndarray, axis: int, g: int, n) -> float:
    f = np.moveaxis(flux, axis, 0)
    t = [m for a, m in enumerate(n) if a != axis]
    lower = f[g, g:g + t[0], g:g + t[1]]
    upper = f[g + n[axis], g:g + t[0], g:g + t[1]]
    return float(upper.sum() - lower.sum())


def _plane(arr: np.ndarray, axis: int, index: int, lo, hi) -> np.ndarray:
    """A copy of arr at ``index`` along ``axis``, over [lo, hi) on the two other axes."""
    sl = [slice(a, b) for a, b in zip(lo, hi)]
    sl[axis] = index
    return arr[tuple(sl)].copy()


def boundary_fluxes(levels: list[Level], k: int, axis: int) -> dict[str, np.ndarray]:
    """Mass fluxes of level k's last sweep needed to reflux at its child's and its own
    boundary: the parent-side fluxes on the child's boundary faces ('parent_lo/hi') and
    the level's own boundary fluxes averaged over each parent face ('child_lo/hi')."""
    lev = levels[k]
    flux = lev.scratch["flux"]
    g = lev.ng
    out: dict[str, np.ndarray] = {}
    if k > 0:
        r = lev.ratio
        lo = [g] * 3
        hi = [g + m for m in lev.n]
        for name, index in (("child_lo", g), ("child_hi", g + lev.n[axis])):
            plane = _plane(flux, axis, index, lo, hi)
            m1, m2 = plane.shape
            out[name] = plane.reshape(m1 // r, r, m2 // r, r).mean(axis=(1, 3))
    if k + 1 < len(levels):
        child = levels[k + 1]
        lo, hi = child.covered()
        out["parent_lo"] = _plane(flux, axis, lo[axis], lo, hi)
        out["parent_hi"] = _plane(flux, axis, hi[axis], lo, hi)
    return out


def reflux(levels: list[Level], fluxes: list[dict[str, np.ndarray]], axis: int, dt: float,
           boundaries) -> None:
    """Make each parent's update conservative at its child's boundary along ``axis``.

    The parent cell just outside a child face was updated with the parent's own flux
    through that face; it gets the child's (area-averaged, same dt) flux instead, so that
    mass leaving the child enters the parent exactly (Berger & Colella 1989).  Momentum is
    not refluxed.
    """
    for k in range(len(levels) - 1):
        parent, child = levels[k], levels[k + 1]
        lo, hi = child.covered()
        f = dt / parent.dx
        for side in ("lo", "hi"):
            if boundaries[axis][0 if side == "lo" else 1] == "reflect" and _touches(
                    child, levels[0], axis, "lower" if side == "lo" else "upper"):
                continue
            d = fluxes[k + 1][f"child_{side}"] - fluxes[k][f"parent_{side}"]
            sl = [slice(a, b) for a, b in zip(lo, hi)]
            sl[axis] = lo[axis] - 1 if side == "lo" else hi[axis]
            parent.rho[tuple(sl)] += (-f if side == "lo" else f) * d


def restrict(levels: list[Level]) -> None:
    """Replace every parent's cells under its child by the child's averages, finest first."""
    for k in range(len(levels) - 1, 0, -1):
        child, parent = levels[k], levels[k - 1]
        bk.restrict_density(child.rho, parent.rho, child.ratio, child.start, child.ng)
        restrict_velocities(child, parent)


def restrict_velocities(child: Level, parent: Level) -> None:
    """Parent faces strictly inside the child get the child's mean face momentum divided
    by the parent's face density (the parent's density under the child restricted)."""
    for ax, name in enumerate(VELOCITIES):
        bk.restrict_velocity(getattr(child, name), child.rho, getattr(parent, name),
                             parent.rho, ax, child.ratio, child.start, child.ng)


def sweep_order(step_index: int) -> tuple[int, int, int]:
    """x-y-z on even steps, z-y-x on odd steps (Strang-like alternation)."""
    return (0, 1, 2) if step_index % 2 == 0 else (2, 1, 0)
