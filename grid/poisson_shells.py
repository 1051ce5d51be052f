"""Matrix-free PETSc operators of one Poisson level (``grid.poisson_operator = stencil``).

PETSc shell matrices (``Mat.createPython``) whose products call the numba kernels of
:mod:`grid.stencil_kernels` on the level's arrays: the 7-point operator of each
multigrid level and the prolongation and restriction between them.  They stand in
for the assembled matrices wherever PETSc only multiplies (the CG iteration, the
multigrid residuals and transfers); PETSc's SOR sweeps and the coarsest
factorisation keep the assembled matrices.  A Python KSP does the red-black
Gauss-Seidel sweeps of ``grid.poisson_smoother = red-black``.  One rank only: the
arrays are the whole level.
"""

from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from .stencil_kernels import (
    apply_laplacian,
    prolong_add,
    prolongation_table,
    red_black_sweep,
    restrict,
    restriction_table,
)


def _axis_tables(table, fine_shape, coarse_shape, codes):
    """The per-axis tables of ``table`` flattened into one argument tuple."""
    args = []
    for a in range(3):
        args.extend(table(int(fine_shape[a]), int(coarse_shape[a]),
                          int(codes[2 * a]), int(codes[2 * a + 1])))
    return tuple(args)


class _Shell:
    """Common part: the array views of PETSc vectors."""

    @staticmethod
    def _view(vec, shape, readonly=True):
        return vec.getArray(readonly=readonly).reshape(shape)


class LaplacianShell(_Shell):
    """y = A x, A the level's 7-point operator (:func:`apply_laplacian`)."""

    def __init__(self, shape, codes):
        self.shape = tuple(int(n) for n in shape)
        self.codes = np.asarray(codes, np.int64)

    def mult(self, mat, x, y):
        apply_laplacian(self._view(x, self.shape), self.codes,
                        self._view(y, self.shape, readonly=False))


class ProlongationShell(_Shell):
    """Fine <- coarse trilinear prolongation (:func:`prolong_add`)."""

    def __init__(self, fine_shape, coarse_shape, codes):
        self.fine = tuple(int(n) for n in fine_shape)
        self.coarse = tuple(int(n) for n in coarse_shape)
        self.tables = _axis_tables(prolongation_table, self.fine, self.coarse, codes)
        mx, my, _ = self.coarse
        _, ny, nz = self.fine
        self._work = (np.empty((mx, my, nz)), np.empty((mx, ny, nz)))
        self._zero = np.zeros(self.fine)

    def mult(self, mat, x, y):
        prolong_add(self._view(x, self.coarse), *self.tables, *self._work, self._zero,
                    self._view(y, self.fine, readonly=False))

    def multAdd(self, mat, x, v, y):
        out = self._view(y, self.fine, readonly=False)
        added = out if v.handle == y.handle else self._view(v, self.fine)
        prolong_add(self._view(x, self.coarse), *self.tables, *self._work, added, out)


class RestrictionShell(_Shell):
    """Coarse <- fine: ``scale`` times the transpose of the prolongation (:func:`restrict`)."""

    def __init__(self, fine_shape, coarse_shape, codes, scale):
        self.fine = tuple(int(n) for n in fine_shape)
        self.coarse = tuple(int(n) for n in coarse_shape)
        self.tables = _axis_tables(restriction_table, self.fine, self.coarse, codes)
        self.scale = float(scale)
        mx, my, _ = self.coarse
        _, ny, nz = self.fine
        self._work = (np.empty((mx, ny, nz)), np.empty((mx, my, nz)))

    def mult(self, mat, x, y):
        restrict(self._view(x, self.fine), *self.tables, self.scale, *self._work,
                 self._view(y, self.coarse, readonly=False))


class RedBlackSmoother(_Shell):
    """A PETSc Python KSP that is one red-black Gauss-Seidel sweep of A x = b from the
    current iterate (zero when PETSc says so), the given colour first
    (:func:`red_black_sweep`)."""

    def __init__(self, shape, codes, first: int):
        self.shape = tuple(int(n) for n in shape)
        self.codes = np.asarray(codes, np.int64)
        self.first = int(first)

    def solve(self, ksp, b, x):
        red_black_sweep(self._view(b, self.shape), self.codes, self.first,
                        not ksp.getInitialGuessNonzero(),
                        self._view(x, self.shape, readonly=False))
        ksp.setIterationNumber(1)
        ksp.setConvergedReason(PETSc.KSP.ConvergedReason.CONVERGED_ITS)


def shell_matrix(context, rows: int, cols: int):
    """A sequential PETSc shell matrix of ``rows`` x ``cols`` around a context."""
    mat = PETSc.Mat().createPython([rows, cols], context, comm=PETSc.COMM_SELF)
    mat.setUp()
    return mat
