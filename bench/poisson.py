"""Benchmark and analytic test problems of the grid Poisson solver.

:func:`bench_poisson` times the PETSc multigrid (:class:`grid.poisson.NestedPoisson`)
on one level of 64^3 and 128^3 cells and on the nested bb93 hierarchy
(64^3 + 4 x 128x128x64) for a uniform sphere, measures its error against the
analytic potential, and times the peers a user would pick instead on the same
matrix and right-hand side, at the same tolerance (||b - A phi||_2 <= 1e-8 ||b||_2),
in the same run: scipy's unpreconditioned conjugate gradients (the baseline),
pyamg's smoothed-aggregation algebraic multigrid as a CG preconditioner, and PETSc's
CG with its algebraic multigrid GAMG.  On a single level a user could also drop the
iteration altogether: the free-space FFT convolution (Hockney & Eastwood zero padding,
:func:`grid.poisson_fft.solve_isolated_fft` on scipy's FFT) is run on the same density and
both potentials are measured against the analytic one, since the FFT solves the
continuum problem rather than the 7-point matrix.  Each peer's set-up (hierarchy or
Green's function build) and solve are timed apart; the JSON names every peer and the
settings tried.

The density/potential pairs (uniform sphere, Gaussian) are used by the tests too.
"""

from __future__ import annotations

import time

import numpy as np
import scipy
from scipy.special import erf

from cases.geometry import LevelGeometry, level_geometries
from cases.spec import load_case
from cases.units import M_SUN, G
from grid.poisson_fft import (
    isolated_green_hat,
    laplacian_matrix,
    solve_isolated_fft,
    solve_scipy_cg,
)
from grid.poisson_kernels import poisson_rhs

#: Relative residual every solver stops at, ||b - A phi||_2 <= PEER_RTOL ||b||_2 (the
#: multigrid's own tolerance, grid.poisson.RTOL).
PEER_RTOL = 1e-8


def cell_centres(geometry: LevelGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Broadcastable cell-centre coordinates (x, y, z) [cm] of a level."""
    x, y, z = (geometry.centres(a) for a in range(3))
    return x[:, None, None], y[None, :, None], z[None, None, :]


def uniform_sphere_density(geometry: LevelGeometry, radius: float, mass: float, *,
                           subsamples: int = 32) -> np.ndarray:
    """Cell-averaged density of a uniform sphere at the origin [g cm^-3].

    A cell cut by the surface gets its volume fraction inside the sphere: the
    x-chord through the sphere is exact, the (y, z) integral a midpoint rule
    on ``subsamples``^2 points (fraction error ~1e-3 per cut cell, mass error
    below 1e-5 of the total at 8 cells per radius).

    Parameters
    ----------
    geometry : LevelGeometry
    radius : float
        Sphere radius [cm].
    mass : float
        Sphere mass [g].
    subsamples : int
        Points per axis of the (y, z) midpoint rule.
    """
    x, y, z = cell_centres(geometry)
    r = np.sqrt(x * x + y * y + z * z)
    rho0 = mass / (4.0 / 3.0 * np.pi * radius**3)
    frac = (r < radius).astype(np.float64)
    dx = geometry.dx
    cut = np.nonzero(np.abs(r - radius) < 0.5 * np.sqrt(3.0) * dx)
    offsets = ((np.arange(subsamples) + 0.5) / subsamples - 0.5) * dx
    x0 = geometry.centres(0)[cut[0]] - 0.5 * dx
    yc = geometry.centres(1)[cut[1]]
    zc = geometry.centres(2)[cut[2]]
    length = np.zeros(x0.shape)
    for oy in offsets:
        for oz in offsets:
            half = np.sqrt(np.maximum(radius**2 - (yc + oy) ** 2 - (zc + oz) ** 2, 0.0))
            length += np.clip(np.minimum(x0 + dx, half) - np.maximum(x0, -half), 0.0, None)
    frac[cut] = length / (dx * subsamples**2)
    return rho0 * frac


def uniform_sphere_potential(geometry: LevelGeometry, radius: float, mass: float,
                             grav: float = G) -> np.ndarray:
    """Potential of a uniform sphere at the cell centres [erg g^-1].

    phi = -G M (3 R^2 - r^2) / (2 R^3) inside, -G M / r outside.
    """
    x, y, z = cell_centres(geometry)
    r = np.sqrt(x * x + y * y + z * z)
    inside = -grav * mass * (3.0 * radius**2 - r**2) / (2.0 * radius**3)
    with np.errstate(divide="ignore"):
        outside = -grav * mass / r
    return np.where(r < radius, inside, outside)


def gaussian_density(geometry: LevelGeometry, sigma: float, mass: float) -> np.ndarray:
    """rho = M (2 pi sigma^2)^{-3/2} exp(-r^2 / (2 sigma^2)) at the cell centres [g cm^-3]."""
    x, y, z = cell_centres(geometry)
    r2 = x * x + y * y + z * z
    return mass * (2.0 * np.pi * sigma**2) ** -1.5 * np.exp(-0.5 * r2 / sigma**2)


def gaussian_potential(geometry: LevelGeometry, sigma: float, mass: float,
                       grav: float = G) -> np.ndarray:
    """phi = -G M erf(r / (sqrt(2) sigma)) / r at the cell centres [erg g^-1]."""
    x, y, z = cell_centres(geometry)
    r = np.sqrt(x * x + y * y + z * z)
    r = np.maximum(r, 1e-12 * sigma)
    small = r < 1e-6 * sigma
    out = -grav * mass * erf(r / (np.sqrt(2.0) * sigma)) / r
    # Centre limit: -G M sqrt(2 / pi) / sigma.
    return np.where(small, -grav * mass * np.sqrt(2.0 / np.pi) / sigma, out)


def restrict_to_parent(rho_parent: np.ndarray, parent: LevelGeometry, rho_child: np.ndarray,
                       child: LevelGeometry) -> np.ndarray:
    """Parent density with the cells under ``child`` replaced by the child's block mean.

    The child's faces lie on parent faces and its cells are ``child.refinement``
    times smaller, so each covered parent cell is the mean of r^3 child cells
    (mass conserving).
    """
    ratio = child.refinement
    start = [int(round((child.origin[a] - parent.origin[a]) / parent.dx)) for a in range(3)]
    counts = [n // ratio for n in child.shape]
    blocks = rho_child.reshape(counts[0], ratio, counts[1], ratio, counts[2], ratio)
    out = np.array(rho_parent, dtype=np.float64, copy=True)
    out[start[0]:start[0] + counts[0], start[1]:start[1] + counts[1],
        start[2]:start[2] + counts[2]] = blocks.mean(axis=(1, 3, 5))
    return out


def nested_density(geometries: list[LevelGeometry], density) -> list[np.ndarray]:
    """Density on every level, parents under children replaced by child averages.

    Parameters
    ----------
    geometries : list of LevelGeometry
        Base first.
    density : callable
        ``density(geometry) -> array`` of shape ``geometry.shape``.
    """
    rho = [density(g) for g in geometries]
    for lv in range(len(geometries) - 1, 0, -1):
        rho[lv - 1] = restrict_to_parent(rho[lv - 1], geometries[lv - 1], rho[lv],
                                         geometries[lv])
    return rho


def _single_geometry(cells: int, box: float) -> LevelGeometry:
    dx = box / cells
    return LevelGeometry(0, dx, (-0.5 * box,) * 3, (cells,) * 3, 1)


def _rel_error(phi: np.ndarray, exact: np.ndarray) -> float:
    return float(np.max(np.abs(phi - exact)) / np.max(np.abs(exact)))


#: Multigrid settings timed against each other (``variants``): (smoother, operator) of
#: ``grid.poisson_smoother`` and ``grid.poisson_operator``, the first the reference.
VARIANTS = (("ssor", "assembled"), ("gauss-seidel", "assembled"),
            ("gauss-seidel", "stencil"), ("red-black", "stencil"))
#: Timed cold solves per variant (the fastest is reported).
VARIANT_REPEATS = 3


def _bench_variants(geometries, rho, radius, mass) -> dict:
    """Cold solves (zero guess, rtol 1e-8) of each of VARIANTS in this process: the
    fastest of VARIANT_REPEATS, its iterations, the error against the analytic
    potential and the time relative to the first variant."""
    from grid.poisson import NestedPoisson

    out = {}
    for smoother, operator in VARIANTS:
        solver = NestedPoisson(geometries, G=G, smoother=smoother, operator=operator)
        solver.solve(rho)  # set-up and compilation
        times = []
        for _ in range(VARIANT_REPEATS):
            solver.reset()
            start = time.perf_counter()
            phi = solver.solve(rho)
            times.append(time.perf_counter() - start)
        stats = solver.last_stats
        out[f"{smoother}/{operator}"] = {
            "smoother": stats[0]["smoother"], "operator": stats[0]["operator"],
            "iterations": [s["iterations"] for s in stats],
            "seconds": min(times),
            "rel_error": _rel_error(phi[-1], uniform_sphere_potential(geometries[-1],
                                                                      radius, mass)),
        }
        solver.close()
    first = out[f"{VARIANTS[0][0]}/{VARIANTS[0][1]}"]["seconds"]
    for v in out.values():
        v["seconds_vs_first"] = v["seconds"] / first
    return out


def _bench_case(geometries, radius, mass, *, reference: bool) -> dict:
    """Time one cold multigrid solve of a uniform sphere and the scipy CG reference."""
    from grid.poisson import NestedPoisson

    rho = nested_density(geometries, lambda g: uniform_sphere_density(g, radius, mass))
    start = time.perf_counter()
    solver = NestedPoisson(geometries, G=G)
    build = time.perf_counter() - start
    start = time.perf_counter()
    phi = solver.solve(rho)
    first = time.perf_counter() - start
    # The timed solve: set-up done, zero initial guess, the same work as a
    # time step whose potential changed completely.
    solver.reset()
    start = time.perf_counter()
    phi = solver.solve(rho)
    seconds = time.perf_counter() - start
    stats = [dict(s) for s in solver.last_stats]
    errors = [_rel_error(p, uniform_sphere_potential(g, radius, mass))
              for p, g in zip(phi, geometries)]
    out = {
        "cells": int(sum(g.cells for g in geometries)),
        "levels": len(geometries),
        "shapes": [list(g.shape) for g in geometries],
        "iterations": max(s["iterations"] for s in stats),
        "iterations_per_level": [s["iterations"] for s in stats],
        "seconds": seconds,
        "seconds_per_level": [s["seconds"] for s in stats],
        "build_seconds": build,
        "first_solve_seconds": first,
        "rel_residual": max(s["rel_residual"] for s in stats),
        "rel_error": errors[-1],
        "rel_error_per_level": errors,
        "ksp_type": stats[0]["ksp_type"],
        "pc_type": stats[0]["pc_type"],
    }
    if reference:
        ref_seconds, ref_iters, ref_diff = 0.0, [], 0.0
        matrices, rhss = [], []
        for lv, g in enumerate(geometries):
            rhs = poisson_rhs(rho[lv], 4.0 * np.pi * G * g.dx**2,
                              solver.boundary_faces[lv], solver.codes)
            matrix = laplacian_matrix(g.shape, solver.codes)
            matrices.append(matrix)
            rhss.append(np.ascontiguousarray(rhs, dtype=np.float64).ravel())
            ref_phi, ref = solve_scipy_cg(matrix, rhs, rtol=PEER_RTOL)
            ref_seconds += ref["seconds"]
            ref_iters.append(ref["iterations"])
            ref_diff = max(ref_diff, _rel_error(ref_phi, phi[lv]))
        peers = _peers(matrices, rhss, phi, PEER_RTOL)
        if len(geometries) == 1:
            peers["fft_isolated"] = peer_fft_isolated(geometries[0], rho[0], phi[0],
                                                      radius, mass)
        peers["scipy_cg"] = {"available": True, "settings": "scipy.sparse.linalg.cg, no "
                             f"preconditioner, rtol={PEER_RTOL:g}, zero guess",
                             "setup_seconds": 0.0, "seconds": ref_seconds,
                             "iterations": ref_iters, "rel_difference": ref_diff}
        # solve against solve (set-ups are reported apart: ours, build_seconds, holds the
        # first call's compilation)
        for p in peers.values():
            if p["available"]:
                p["speedup_vs_peer_solve"] = p["seconds"] / seconds
        out["peers"] = peers
        out["peers_tried"] = {k: p["settings"] for k, p in peers.items()}
        out.update({
            "reference": "scipy.sparse.linalg.cg, no preconditioner, same matrix and b",
            "reference_seconds": ref_seconds,
            "reference_iterations": ref_iters,
            "reference_rel_difference": ref_diff,
            "speedup_vs_reference": ref_seconds / seconds,
        })
    solver.close()
    return out


def _residual(matrix, b: np.ndarray, x: np.ndarray) -> float:
    return float(np.linalg.norm(b - matrix @ x) / np.linalg.norm(b))


def peer_pyamg(matrix, b: np.ndarray, rtol: float) -> dict:
    """pyamg smoothed aggregation (default settings) as the preconditioner of CG."""
    try:
        import pyamg
    except ImportError:
        return {"available": False, "settings": "pyamg not installed (the bench extra)"}
    start = time.perf_counter()
    ml = pyamg.smoothed_aggregation_solver(matrix, symmetry="symmetric")
    setup = time.perf_counter() - start
    residuals: list[float] = []
    start = time.perf_counter()
    x = ml.solve(b, tol=rtol, accel="cg", maxiter=500, residuals=residuals)
    seconds = time.perf_counter() - start
    return {"available": True, "version": pyamg.__version__,
            "settings": "smoothed_aggregation_solver(symmetry='symmetric'), "
                        f"solve(accel='cg', tol={rtol:g}) from a zero guess",
            "setup_seconds": setup, "seconds": seconds, "iterations": len(residuals) - 1,
            "levels": len(ml.levels), "rel_residual": _residual(matrix, b, x), "x": x}


def peer_petsc_gamg(matrix, b: np.ndarray, rtol: float) -> dict:
    """PETSc CG with GAMG (its algebraic multigrid, default settings), the same norm and
    tolerance as the geometric multigrid (unpreconditioned residual)."""
    from petsc4py import PETSc

    a = PETSc.Mat().createAIJ(size=matrix.shape, csr=(matrix.indptr.astype(PETSc.IntType),
                                                      matrix.indices.astype(PETSc.IntType),
                                                      matrix.data), comm=PETSc.COMM_SELF)
    a.assemble()
    a.setOption(PETSc.Mat.Option.SPD, True)
    ksp = PETSc.KSP().create(PETSc.COMM_SELF)
    ksp.setOperators(a)
    ksp.setType(PETSc.KSP.Type.CG)
    ksp.setNormType(PETSc.KSP.NormType.UNPRECONDITIONED)
    ksp.setTolerances(rtol=rtol, atol=0.0, max_it=500)
    ksp.getPC().setType(PETSc.PC.Type.GAMG)
    vb = PETSc.Vec().createWithArray(np.ascontiguousarray(b), comm=PETSc.COMM_SELF)
    vx = vb.duplicate()
    vx.set(0.0)
    start = time.perf_counter()
    ksp.setUp()
    setup = time.perf_counter() - start
    start = time.perf_counter()
    ksp.solve(vb, vx)
    seconds = time.perf_counter() - start
    x = vx.getArray().copy()
    out = {"available": True, "version": ".".join(map(str, PETSc.Sys.getVersion())),
           "settings": f"KSP cg + PC gamg (defaults), unpreconditioned norm, rtol={rtol:g}, "
                       "zero guess",
           "setup_seconds": setup, "seconds": seconds,
           "iterations": int(ksp.getIterationNumber()),
           "converged_reason": int(ksp.getConvergedReason()),
           "rel_residual": _residual(matrix, b, x), "x": x}
    for obj in (ksp, a, vb, vx):
        obj.destroy()
    return out


def peer_fft_isolated(geometry: LevelGeometry, rho: np.ndarray, phi: np.ndarray,
                      radius: float, mass: float) -> dict:
    """The free-space FFT convolution on one level: set-up (the Green's function and its
    transform) and solve timed apart; the error of its potential and of ours against the
    analytic uniform-sphere potential (max norm relative to max |phi|).  Its boundary is
    the exact free-space one where ours takes multipole boundary values, and it convolves
    the piecewise-constant density with the exact kernel where ours solves the 7-point
    operator, so the two errors differ by the multigrid's discretisation error."""
    start = time.perf_counter()
    green_hat = isolated_green_hat(geometry.shape, geometry.dx)
    setup = time.perf_counter() - start
    start = time.perf_counter()
    phi_fft = solve_isolated_fft(rho, geometry.dx, G, green_hat)
    seconds = time.perf_counter() - start
    exact = uniform_sphere_potential(geometry, radius, mass)
    return {"available": True, "version": f"scipy {scipy.__version__}",
            "settings": "zero-padded (2n)^3 real FFT convolution with the cube-integrated "
                        "1/r kernel, scipy.fft workers=2; no tolerance (direct method)",
            "setup_seconds": setup, "seconds": seconds, "iterations": 0,
            "rel_error": _rel_error(phi_fft, exact), "ours_rel_error": _rel_error(phi, exact),
            "rel_difference": _rel_error(phi_fft, phi)}


def _peers(matrices, rhss, phis, rtol: float) -> dict:
    """Every peer on every level's matrix: summed times, iterations per level and the
    largest relative difference from the multigrid's potential."""
    out = {}
    for name, fn in (("pyamg_sa_cg", peer_pyamg), ("petsc_gamg_cg", peer_petsc_gamg)):
        runs = [fn(m, b, rtol) for m, b in zip(matrices, rhss)]
        if not runs[0]["available"]:
            out[name] = {"available": False, "settings": runs[0]["settings"]}
            continue
        out[name] = {
            "available": True, "version": runs[0]["version"], "settings": runs[0]["settings"],
            "setup_seconds": sum(r["setup_seconds"] for r in runs),
            "seconds": sum(r["seconds"] for r in runs),
            "iterations": [r["iterations"] for r in runs],
            "rel_residual": max(r["rel_residual"] for r in runs),
            "rel_difference": max(_rel_error(r["x"].reshape(p.shape), p)
                                  for r, p in zip(runs, phis)),
        }
    return out


def bench_poisson(cells: int | None = None) -> dict:
    """Multigrid Poisson benchmark against scipy CG on the same matrix.

    Parameters
    ----------
    cells : int, optional
        Run only one level of ``cells``^3 (quick check).  By default: one level
        of 64^3 and of 128^3 and the nested bb93 hierarchy.

    Returns
    -------
    dict
        The keys of the 128^3 case (or the ``cells`` case) at the top level
        (cells, iterations, seconds, rel_error, reference_seconds,
        speedup_vs_reference, ...; ``variants``: the smoothers and operators of
        VARIANTS timed against each other on that level) and ``cases``: one such dict
        per case.
        Problem: uniform sphere of 1 M_sun, radius 5e16 cm, box 2e17 cm (bb93).
    """
    spec = load_case("bb93")
    radius = spec.cloud.radius
    mass = spec.cloud.mass * M_SUN
    box = spec.grid.box * radius
    sizes = [cells] if cells is not None else [64, 128]
    cases = {}
    for n in sizes:
        cases[f"single_{n}"] = _bench_case([_single_geometry(n, box)], radius, mass,
                                           reference=True)
    if cells is None:
        cases["nested_bb93"] = _bench_case(level_geometries(spec), radius, mass,
                                           reference=True)
    last = [_single_geometry(sizes[-1], box)]
    variants = _bench_variants(last, nested_density(
        last, lambda g: uniform_sphere_density(g, radius, mass)), radius, mass)
    cases[f"single_{sizes[-1]}"]["variants"] = variants
    top = dict(cases[f"single_{sizes[-1]}"])
    top["problem"] = "uniform sphere, M = 1 M_sun, R = 5e16 cm, box 4 R"
    top["cases"] = cases
    return top


if __name__ == "__main__":
    import json
    import sys

    arg = int(sys.argv[1]) if len(sys.argv) > 1 else None
    print(json.dumps(bench_poisson(arg), indent=2))
