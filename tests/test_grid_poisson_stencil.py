"""The matrix-free Poisson operators (grid.poisson_operator = stencil) and red-black
smoothing (grid.poisson_smoother = red-black) against the assembled matrices.

Round-off bounds: a sum of n products of magnitude at most m has an error of at most
n eps m (eps = 2.2e-16), so each kernel is compared with its matrix to
n_terms x (sum of |weights|) x eps x max|x|.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest
import scipy.sparse
from test_grid_poisson import BOX, _asymmetry, gaussian, rel_max_error, single  # noqa: E402

from cases.geometry import LevelGeometry
from cases.units import G
from grid.multipole import boundary_codes
from grid.poisson import LevelPoisson, NestedPoisson
from grid.poisson_fft import laplacian_matrix, solve_scipy_cg
from grid.poisson_kernels import poisson_rhs, prolongation_csr
from grid.stencil_kernels import (
    apply_laplacian,
    prolong_add,
    prolongation_table,
    red_black_sweep,
    restrict,
    restriction_table,
)

EPS = np.finfo(np.float64).eps
CODES = {"dirichlet": boundary_codes(), "mirror": boundary_codes(mirror_z=True),
         "periodic": boundary_codes(periodic=True)}


def _prolongation(fine, coarse, codes):
    fine, coarse = np.asarray(fine, np.int64), np.asarray(coarse, np.int64)
    indptr, indices, data = prolongation_csr(fine, coarse, np.zeros(3, np.int64), fine, codes)
    return scipy.sparse.csr_matrix((data, indices, indptr),
                                   shape=(int(fine.prod()), int(coarse.prod())))


def _tables(table, fine, coarse, codes):
    out = []
    for a in range(3):
        out.extend(table(fine[a], coarse[a], int(codes[2 * a]), int(codes[2 * a + 1])))
    return out


@pytest.mark.parametrize("name", list(CODES))
def test_stencil_laplacian_is_the_assembled_matrix(name):
    """apply_laplacian = laplacian_csr's matrix times x: 7 terms, |row| <= 15 (diagonal
    at most 9, six -1), so within 7 x 15 eps max|x|."""
    codes = CODES[name]
    shape = (6, 5, 4)
    x = np.random.default_rng(1).standard_normal(shape)
    y = np.empty(shape)
    apply_laplacian(x, codes, y)
    expected = laplacian_matrix(shape, codes) @ x.ravel()
    assert np.abs(y.ravel() - expected).max() <= 7 * 15 * EPS * np.abs(x).max()


@pytest.mark.parametrize("name", list(CODES))
@pytest.mark.parametrize("fine, coarse", [((8, 6, 4), (4, 3, 2)), ((8, 6, 4), (4, 6, 2))])
def test_stencil_transfers_are_the_assembled_prolongation_and_its_transpose(
        name, fine, coarse):
    """prolong_add = v + P xc (8 terms, weights summing to 1, plus v) and restrict =
    s P^T xf (64 terms, weights summing to s 2^3 = 4 for s = 1/2), each within n_terms x
    weight sum x eps x max|x|; an axis that is not coarsened injects."""
    codes = CODES[name]
    rng = np.random.default_rng(2)
    prolong = _prolongation(fine, coarse, codes)
    xc = rng.standard_normal(coarse)
    v = rng.standard_normal(fine)
    y = np.empty(fine)
    work = (np.empty((coarse[0], coarse[1], fine[2])), np.empty((coarse[0], fine[1], fine[2])))
    prolong_add(xc, *_tables(prolongation_table, fine, coarse, codes), *work, v, y)
    expected = v.ravel() + prolong @ xc.ravel()
    assert np.abs(y.ravel() - expected).max() <= 9 * 2 * EPS * max(np.abs(xc).max(),
                                                                    np.abs(v).max())
    xf = rng.standard_normal(fine)
    yc = np.empty(coarse)
    work = (np.empty((coarse[0], fine[1], fine[2])), np.empty((coarse[0], coarse[1], fine[2])))
    restrict(xf, *_tables(restriction_table, fine, coarse, codes), 0.5, *work, yc)
    expected = 0.5 * (prolong.T @ xf.ravel())
    assert np.abs(yc.ravel() - expected).max() <= 64 * 4 * EPS * np.abs(xf).max()


@pytest.mark.parametrize("name", list(CODES))
def test_red_black_sweep_relaxes_one_colour_then_the_other(name):
    """From a zero guess the first colour gets D^-1 b, the other D^-1 (b - A x); from an
    iterate both colours use their neighbours' latest values (A split by colour with
    scipy).  Each cell is one relaxation of <= 7 terms: within 7 x 15 eps of the
    reference, relative to the largest value."""
    codes = CODES[name]
    shape = (6, 4, 4)
    a = laplacian_matrix(shape, codes).tocsr()
    diag = a.diagonal()
    rng = np.random.default_rng(3)
    b = rng.standard_normal(shape)
    i, j, k = np.indices(shape)
    colour = ((i + j + k) % 2).ravel()
    for first in (0, 1):
        for zero_guess in (True, False):
            x0 = np.zeros(shape) if zero_guess else rng.standard_normal(shape)
            ref = x0.ravel().copy()
            for c in (first, 1 - first):
                sel = colour == c
                ref[sel] = (b.ravel()[sel] - (a @ ref)[sel] + diag[sel] * ref[sel]) / diag[sel]
            x = np.full(shape, np.nan) if zero_guess else x0.copy()
            red_black_sweep(b, codes, first, zero_guess, x)
            scale = max(np.abs(ref).max(), np.abs(b).max())
            assert np.abs(x.ravel() - ref).max() <= 7 * 15 * EPS * scale, (first, zero_guess)


def test_stencil_operators_replace_the_multiplications_only():
    """With "stencil", CG, the multigrid residuals and the transfers multiply by shells,
    every level but the coarsest; the SOR sweeps (Gauss-Seidel) still run on the
    assembled matrices, so the solve is the assembled one to round-off: the same
    iteration count and a potential within kappa(A) rtol (kappa < 1e3 for 32^3, rtol
    1e-10) of it."""
    g = single(32, mirror_z=True)
    rho = gaussian(g)
    phis, its = {}, {}
    for operator in ("assembled", "stencil"):
        solver = NestedPoisson([g], G=G, rtol=1e-10, smoother="gauss-seidel",
                               operator=operator)
        level = solver.levels[0]
        assert level.operator == operator
        phis[operator] = solver.solve([rho])[0]
        its[operator] = solver.last_stats[0]["iterations"]
        assert solver.last_stats[0]["operator"] == operator
        pc = level.ksp.getPC()
        amat, pmat = level.ksp.getOperators()
        assert pmat.getType() == "seqaij"
        n = len(level.level_shapes)
        mats = [amat.getType(), pc.getMGInterpolation(n - 1).getType(),
                pc.getMGRestriction(n - 1).getType(),
                pc.getMGSmoother(1).getOperators()[0].getType()]
        assert set(mats) == ({"python"} if operator == "stencil" else {"seqaij"})
        assert pc.getMGCoarseSolve().getOperators()[0].getType() == "seqaij"
        solver.close()
    assert its["stencil"] == its["assembled"]
    assert rel_max_error(phis["stencil"], phis["assembled"]) < 1e3 * 1e-10


def test_stencil_falls_back_to_assembled_where_it_cannot_run(caplog):
    """Galerkin coarse operators (an axis that cannot be halved) need assembled factors:
    "stencil" gives "assembled" there; red-black smoothing without the stencil
    operators gives Gauss-Seidel, with a warning.  (Rediscretised levels halve every
    axis, so every smoothed extent is even: the colours alternate across a periodic
    wrap.)"""
    g = LevelGeometry(0, BOX / 48, (-0.5 * BOX, -0.5 * BOX, -BOX / 32), (48, 48, 3), 1)
    with caplog.at_level(logging.WARNING, logger="sphgrid.grid"):
        solver = NestedPoisson([g], G=G, operator="stencil", smoother="red-black")
    level = solver.levels[0]
    assert level.coarse_operator == "galerkin" and level.operator == "assembled"
    assert level.smoother == "gauss-seidel"
    assert "gauss-seidel with assembled operators used" in caplog.text
    solver.close()
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="sphgrid.grid"):
        solver = NestedPoisson([single(16)], G=G, operator="stencil", smoother="red-black")
    assert (solver.levels[0].operator, solver.levels[0].smoother) == ("stencil", "red-black")
    assert caplog.text == ""
    solver.close()
    with pytest.raises(ValueError, match="operator"):
        LevelPoisson((16, 16, 16), boundary_codes(), operator="csr")


def _colours(solver) -> list[tuple[int, int]]:
    """(first colour of the pre-sweep, of the post-sweep) on every smoothed level."""
    pc = solver.levels[0].ksp.getPC()
    n = len(solver.levels[0].level_shapes)
    return [(pc.getMGSmoother(lv).getPythonContext().first,
             pc.getMGSmootherUp(lv).getPythonContext().first) for lv in range(1, n)]


@pytest.mark.parametrize("name", ["mirror", "periodic"])
def test_red_black_v_cycle_is_symmetric_and_solves_the_same_system(name):
    """red-black: red first before the coarse correction, black first after it, so the
    V-cycle is a symmetric preconditioner as CG needs (y.Mx = x.My to 1e-12, the
    round-off bound of the Gauss-Seidel test in test_grid_poisson.py; measured 2e-17 and
    8e-18).  The same colour first both times breaks it (measured 1e-3 and 4e-5,
    asserted > 1e-6: a million times the symmetric case's bound, so it cannot be
    round-off).  The potential agrees with scipy's CG
    on the assembled matrix within kappa(A) x 2 rtol (kappa < 1e3 for 32^3, rtol 1e-10)."""
    periodic = name == "periodic"
    g = single(32, mirror_z=not periodic)
    solver = NestedPoisson([g], G=G, rtol=1e-10, smoother="red-black", operator="stencil",
                           periodic=periodic)
    level = solver.levels[0]
    assert level.smoother == "red-black"
    # nothing sweeps an assembled matrix: only the coarsest LU has one
    assert [m is None for m in level._operators] == [True] * (len(level.level_shapes) - 1) \
        + [False]
    assert level._prolongations == [] and level._restrictions == []
    rho = gaussian(g)
    phi = solver.solve([rho])[0]
    assert set(_colours(solver)) == {(0, 1)}
    assert _asymmetry(solver) < 1e-12
    pc = solver.levels[0].ksp.getPC()
    for lv in range(1, len(solver.levels[0].level_shapes)):
        pc.getMGSmootherUp(lv).getPythonContext().first = 0
    assert _asymmetry(solver) > 1e-6
    rhs = poisson_rhs(rho - rho.mean() if periodic else rho, 4 * np.pi * G * g.dx**2,
                      solver.boundary_faces[0], solver.codes)
    solver.close()
    ref, stats = solve_scipy_cg(laplacian_matrix(g.shape, CODES[name]),
                                rhs - rhs.mean() if periodic else rhs, rtol=1e-12)
    assert stats["converged"]
    if periodic:
        ref = ref - ref.mean()
    assert rel_max_error(phi, ref) < 1e3 * 2e-10


def test_red_black_iterations_do_not_grow():
    """CG + red-black multigrid to rtol 1e-8 (zero guess): 32^3 and 64^3 take the same
    number of iterations to within one (the reduction per V-cycle does not depend on
    dx), at most 10 each: the multigrid's iteration target (docs/poisson.md, the bound
    of test_grid_poisson.py::test_iterations_do_not_grow). Measured 10 and 10
    (Gauss-Seidel 9 and 9)."""
    its = []
    for cells in (32, 64):
        solver = NestedPoisson([single(cells)], G=G, smoother="red-black",
                               operator="stencil")
        solver.solve([gaussian(single(cells))])
        stats = solver.last_stats[0]
        solver.close()
        assert stats["smoother"] == "red-black" and stats["rel_residual"] <= 1e-8
        its.append(stats["iterations"])
    assert max(its) <= 10 and abs(its[1] - its[0]) <= 1, its
