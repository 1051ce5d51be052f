"""The M4 cubic-spline smoothing kernel (eq. 3 of Bate & Burkert 1997; Monaghan &
Lattanzio 1985), shared by the SPH solver (:mod:`sph.kernel`) and the glass initial
conditions (:mod:`cases.glass_kernels`): ``W(r, h) = w(q) / (pi h^3)``, ``q = r / h``,
support ``q < 2``.  Numba functions of the dimensionless q, inlined into kernels.
"""

from __future__ import annotations

from numba import njit

#: Kernel support in units of h.
SUPPORT = 2.0


@njit(cache=True, inline="always")
def w_cubic(q):
    """Dimensionless M4 kernel w(q); W(r, h) = w(r/h) / (pi h^3) (eq. 3)."""
    if q < 1.0:
        return 1.0 - 1.5 * q * q + 0.75 * q * q * q
    if q < 2.0:
        t = 2.0 - q
        return 0.25 * t * t * t
    return 0.0


@njit(cache=True, inline="always")
def dw_cubic(q):
    """dw/dq of the M4 kernel; grad W = dw/dq / (pi h^4) r_hat."""
    if q < 1.0:
        return q * (-3.0 + 2.25 * q)
    if q < 2.0:
        t = 2.0 - q
        return -0.75 * t * t
    return 0.0
