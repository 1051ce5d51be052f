"""Reference Poisson solvers on the same cell-centred grid as :mod:`grid.poisson`.

- :func:`solve_periodic_fft`: the discrete 7-point operator on a periodic box,
  diagonalised by the FFT; agrees with the periodic multigrid to round-off.
- :func:`solve_isolated_fft`: free-space potential of the cell-wise constant
  density (Hockney & Eastwood 1988, section 6-5: zero padding to twice the
  size).  The Green's function is the analytic one, integrated exactly over a
  cube cell for near offsets (:func:`grid.poisson_kernels.cell_green`), so the
  result is the exact potential of the piecewise-constant density at the cell
  centres (to ~1e-12 relative), not of the discrete operator.
- :func:`solve_scipy_cg`: unpreconditioned conjugate gradients (scipy) on the
  same matrix and right-hand side as the multigrid solve, for the benchmark.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.fft
import scipy.sparse
import scipy.sparse.linalg

from .poisson_kernels import free_space_green, laplacian_csr

#: Offsets (in cells, max norm) up to which the Green's function is the exact cube
#: integral (round-off ~1e-11 relative at 32 cells) rather than the point-mass value
#: (relative error 0.0056 / d^4 at d cells: < 2e-8 beyond 32).
NEAR_CELLS = 32

_WORKERS = 2


def solve_periodic_fft(rho: np.ndarray, dx: float, grav: float) -> np.ndarray:
    """Periodic solution of the 7-point discrete del^2 phi = 4 pi G (rho - <rho>).

    The operator -dx^2 del^2 has the eigenvalues
    lambda(k) = sum_a 4 sin^2(pi k_a / n_a) on the DFT modes.

    Parameters
    ----------
    rho : numpy.ndarray (nx, ny, nz)
        Density [g cm^-3].
    dx : float
        Cell size [cm].
    grav : float
        Gravitational constant [cm^3 g^-1 s^-2].

    Returns
    -------
    numpy.ndarray (nx, ny, nz)
        Potential [erg g^-1] with zero mean.
    """
    rho = np.asarray(rho, dtype=np.float64)
    nx, ny, nz = rho.shape
    rhs_hat = scipy.fft.rfftn(-4.0 * np.pi * grav * dx * dx * (rho - rho.mean()),
                              workers=_WORKERS)
    sx = 4.0 * np.sin(np.pi * np.arange(nx) / nx) ** 2
    sy = 4.0 * np.sin(np.pi * np.arange(ny) / ny) ** 2
    sz = 4.0 * np.sin(np.pi * np.arange(nz // 2 + 1) / nz) ** 2
    lam = sx[:, None, None] + sy[None, :, None] + sz[None, None, :]
    lam[0, 0, 0] = 1.0
    phi_hat = rhs_hat / lam
    phi_hat[0, 0, 0] = 0.0
    return scipy.fft.irfftn(phi_hat, s=rho.shape, workers=_WORKERS)


def isolated_green_hat(shape: tuple[int, int, int], dx: float) -> np.ndarray:
    """The transformed free-space Green's function of :func:`solve_isolated_fft`.

    Depends only on the grid, so a caller solving many densities on one grid builds
    it once (the set-up of the FFT method).

    Parameters
    ----------
    shape : tuple (nx, ny, nz)
        Grid shape [cells].
    dx : float
        Cell size [cm].

    Returns
    -------
    numpy.ndarray (2nx, 2ny, nz + 1), complex
        rfftn of the cube-integrated 1/|r| on the zero-padded grid [cm^2].
    """
    nx, ny, nz = shape
    green = free_space_green(nx, ny, nz, float(dx), NEAR_CELLS)
    return scipy.fft.rfftn(green, workers=_WORKERS)


def solve_isolated_fft(rho: np.ndarray, dx: float, grav: float,
                       green_hat: np.ndarray | None = None) -> np.ndarray:
    """Free-space potential of a cell-wise constant density (Hockney zero padding).

    phi_ijk = -G sum_lmn rho_lmn g(i-l, j-m, k-n), g the integral of 1/|r| over
    a cube cell (exact for offsets within :data:`NEAR_CELLS`, point mass beyond),
    computed as a cyclic convolution on the (2nx, 2ny, 2nz) zero-padded grid.

    Parameters
    ----------
    rho : numpy.ndarray (nx, ny, nz)
        Density [g cm^-3] (zero outside the box).
    dx : float
        Cell size [cm].
    grav : float
        Gravitational constant [cm^3 g^-1 s^-2].
    green_hat : numpy.ndarray, optional
        :func:`isolated_green_hat` of this grid (built here when not given).

    Returns
    -------
    numpy.ndarray (nx, ny, nz)
        Potential at the cell centres [erg g^-1].
    """
    rho = np.asarray(rho, dtype=np.float64)
    nx, ny, nz = rho.shape
    if green_hat is None:
        green_hat = isolated_green_hat(rho.shape, dx)
    padded = (2 * nx, 2 * ny, 2 * nz)
    conv = scipy.fft.irfftn(scipy.fft.rfftn(rho, s=padded, workers=_WORKERS) * green_hat,
                            s=padded, workers=_WORKERS)
    return -grav * conv[:nx, :ny, :nz]


def laplacian_matrix(shape: tuple[int, int, int], codes: np.ndarray) -> scipy.sparse.csr_matrix:
    """The multigrid's matrix A = -dx^2 del^2 as scipy CSR (natural C order).

    Parameters
    ----------
    shape : tuple (nx, ny, nz)
    codes : numpy.ndarray (6,)
        Face boundary codes (:func:`grid.multipole.boundary_codes`).
    """
    shape_arr = np.asarray(shape, np.int64)
    indptr, indices, data = laplacian_csr(shape_arr, np.zeros(3, np.int64), shape_arr,
                                          np.asarray(codes, np.int64))
    n = int(np.prod(shape))
    return scipy.sparse.csr_matrix((data, indices, indptr), shape=(n, n))


def solve_scipy_cg(matrix: scipy.sparse.csr_matrix, rhs: np.ndarray, *, rtol: float = 1e-8,
                   maxiter: int = 20000) -> tuple[np.ndarray, dict]:
    """Unpreconditioned CG on A phi = b from a zero initial guess.

    The diagonal of A is 6 except on boundary cells, so Jacobi scaling would
    change little; plain CG is the reference the multigrid is measured against.

    Parameters
    ----------
    matrix : scipy.sparse.csr_matrix (n, n)
        From :func:`laplacian_matrix`.
    rhs : numpy.ndarray
        b, any shape with n elements (C order) [erg g^-1].
    rtol : float
        Stop when ||b - A phi||_2 <= rtol ||b||_2.
    maxiter : int
        Iteration cap.

    Returns
    -------
    phi : numpy.ndarray
        Solution, shape of ``rhs``.
    stats : dict
        iterations, seconds, residual (relative 2-norm), converged.
    """
    b = np.ascontiguousarray(rhs, dtype=np.float64).ravel()
    count = [0]

    def _tick(_xk):
        count[0] += 1

    start = time.perf_counter()
    phi, info = scipy.sparse.linalg.cg(matrix, b, rtol=rtol, maxiter=maxiter, callback=_tick)
    seconds = time.perf_counter() - start
    residual = float(np.linalg.norm(b - matrix @ phi) / np.linalg.norm(b))
    stats = {"iterations": count[0], "seconds": seconds, "residual": residual,
             "converged": info == 0}
    return phi.reshape(np.shape(rhs)), stats
