"""The M4 cubic-spline kernel and its softened-gravity companions (numba, inline).

The smoothing kernel is eq. 3 of Bate & Burkert (1997) (Monaghan & Lattanzio
1985): ``W(r, h) = w(q) / (pi h^3)`` with ``q = r / h`` and support ``q < 2``::

    w(q) = 1 - 3/2 q^2 + 3/4 q^3     0 <= q < 1
         = 1/4 (2 - q)^3             1 <= q < 2
         = 0                         q >= 2

The gravitational softening kernels are the ones consistent with this density
kernel (Price & Monaghan 2007, appendix A; Gingold & Monaghan 1977): a particle
of mass m is a density distribution m W(r, h), so its potential is
``Phi = -G m psi(r, h)`` and the acceleration it causes at distance r is
``a = -G m g(q) / h^2 * r_hat`` with ``psi = f(q)/h`` and ``g = -f'(q)``;
both become Newtonian (1/r, 1/r^2) for q >= 2.

All functions take the dimensionless ``q`` and return dimensionless values, so
they work in any unit system.
"""

from __future__ import annotations

from numba import njit

from cases.kernel import SUPPORT, dw_cubic, w_cubic

__all__ = ["SUPPORT", "w_cubic", "dw_cubic", "dw_dh_cubic", "psi_cubic", "g_cubic",
           "dpsi_dh_cubic"]


@njit(cache=True, inline="always")
def dw_dh_cubic(q):
    """h^4 dW/dh * pi = -(3 w + q dw/dq): the h-derivative of W at fixed r."""
    return -(3.0 * w_cubic(q) + q * dw_cubic(q))


@njit(cache=True, inline="always")
def psi_cubic(q):
    """Dimensionless softened potential f(q): psi(r, h) = f(q) / h, f -> 1/q for q >= 2."""
    if q < 1.0:
        q2 = q * q
        return 1.4 - q2 * (2.0 / 3.0 - q2 * (0.3 - 0.1 * q))
    if q < 2.0:
        q2 = q * q
        return (1.6 - 1.0 / (15.0 * q)
                + q2 * (-4.0 / 3.0 + q * (1.0 - q * (0.3 - q / 30.0))))
    return 1.0 / q


@njit(cache=True, inline="always")
def g_cubic(q):
    """Dimensionless softened force g(q) = -f'(q): |a| = G m g(q) / h^2, g -> 1/q^2."""
    if q < 1.0:
        return q * (4.0 / 3.0 + q * q * (-1.2 + 0.5 * q))
    if q < 2.0:
        q2 = q * q
        return (-1.0 / (15.0 * q2)
                + q * (8.0 / 3.0 + q * (-3.0 + q * (1.2 - q / 6.0))))
    return 1.0 / (q * q)


@njit(cache=True, inline="always")
def dpsi_dh_cubic(q):
    """h^2 dpsi/dh at fixed r: -(f(q) - q g(q)); zero for q >= 2."""
    if q >= 2.0:
        return 0.0
    return -(psi_cubic(q) - q * g_cubic(q))
