"""Softened two-body gravity: the M4 cubic-spline kernel and the Plummer law.

Sign convention for every function here: the potential of a point (or smoothed)
mass ``m`` at distance ``r`` is ``-G m phi(r, eps)`` and the acceleration it
causes at separation vector ``r_vec = x_i - x_j`` is ``-G m F(r, eps) r_vec``.
Both ``phi`` and ``F`` are positive; for a Newtonian point mass ``phi = 1/r`` and
``F = 1/r^3``.

Kernel softening (Bate & Burkert 1997, Section 3) treats each mass as smeared
with the M4 cubic spline of eq. (3), ``W(r, eps) = w(q) / (pi eps^3)``,
``q = r / eps``, support ``2 eps``.  ``phi`` and ``F`` are the exact potential and
force of that density (Price & Monaghan 2007, MNRAS 374, 1347, Appendix A);
outside ``2 eps`` both are exactly Newtonian.  The Plummer law is eq. (2) of the
paper, ``F = 1/(r^2 + eps^2)^{3/2}``, which is never exactly Newtonian.

The form codes select how a pair is softened in ``sph.gravity``:

``FORM_KERNEL_H``
    kernel softening with ``eps = h``; a pair uses the average of the kernel
    force (and potential) evaluated with ``h_i`` and with ``h_j``, so that the
    pair force is antisymmetric (momentum conserving).
``FORM_KERNEL_FIXED``
    kernel softening with one fixed ``eps`` for every particle.
``FORM_PLUMMER``
    Plummer softening with one fixed ``eps``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

FORM_KERNEL_H = 0
FORM_KERNEL_FIXED = 1
FORM_PLUMMER = 2

#: Names accepted by :func:`form_code` (as in the case files: ``sph.softening``).
FORM_NAMES = {"kernel_h": FORM_KERNEL_H, "kernel_fixed": FORM_KERNEL_FIXED,
              "plummer": FORM_PLUMMER}

#: Radius (in units of eps) beyond which kernel softening is exactly Newtonian.
KERNEL_SUPPORT = 2.0


def form_code(softening: str, epsilon: object) -> int:
    """Form code from the case parameters ``sph.softening`` and ``sph.epsilon``.

    Parameters
    ----------
    softening : {"kernel", "plummer"}
    epsilon : "h" or float
        ``"h"`` (only with ``"kernel"``) selects ``eps = h``; a number is a fixed
        softening length [cm].
    """
    if softening == "kernel":
        return FORM_KERNEL_H if epsilon == "h" else FORM_KERNEL_FIXED
    if softening == "plummer":
        if epsilon == "h":
            raise ValueError("plummer softening needs a fixed epsilon, not 'h'")
        return FORM_PLUMMER
    raise ValueError(f"unknown softening {softening!r}; use 'kernel' or 'plummer'")


@njit(cache=True, inline="always")
def kernel_force(r, eps):
    """Force function F of the M4-smoothed mass: acceleration ``-G m F r_vec``.

    ``F = g(q) / eps^3`` with ``q = r/eps``; ``g = 4/3 - 6/5 q^2 + 1/2 q^3`` for
    ``q < 1``, ``8/3 - 3 q + 6/5 q^2 - 1/6 q^3 - 1/(15 q^3)`` for ``1 <= q < 2``,
    ``1/q^3`` beyond (Price & Monaghan 2007, eq. A2 divided by r).

    Parameters
    ----------
    r : float
        Separation [length], ``r >= 0``.
    eps : float
        Softening length [length], ``eps > 0``.

    Returns
    -------
    float
        F [length^-3]; finite at ``r = 0`` (``4 / (3 eps^3)``).
    """
    q = r / eps
    if q >= 2.0:
        return 1.0 / (r * r * r)
    e3 = eps * eps * eps
    q2 = q * q
    if q < 1.0:
        return (4.0 / 3.0 - 1.2 * q2 + 0.5 * q2 * q) / e3
    q3 = q2 * q
    return (8.0 / 3.0 - 3.0 * q + 1.2 * q2 - q3 / 6.0 - 1.0 / (15.0 * q3)) / e3


@njit(cache=True, inline="always")
def kernel_potential(r, eps):
    """Potential function phi of the M4-smoothed mass: potential ``-G m phi``.

    ``phi = f(q) / eps``; ``f = 7/5 - 2/3 q^2 + 3/10 q^4 - 1/10 q^5`` for ``q < 1``,
    ``8/5 - 4/3 q^2 + q^3 - 3/10 q^4 + 1/30 q^5 - 1/(15 q)`` for ``1 <= q < 2``,
    ``1/q`` beyond (Price & Monaghan 2007, eq. A1 with the opposite sign).

    Parameters
    ----------
    r : float
        Separation [length].
    eps : float
        Softening length [length], ``eps > 0``.

    Returns
    -------
    float
        phi [length^-1]; ``7 / (5 eps)`` at ``r = 0``.
    """
    q = r / eps
    if q >= 2.0:
        return 1.0 / r
    q2 = q * q
    if q < 1.0:
        return (1.4 - q2 * (2.0 / 3.0) + 0.3 * q2 * q2 - 0.1 * q2 * q2 * q) / eps
    q4 = q2 * q2
    return (1.6 - q2 * (4.0 / 3.0) + q2 * q - 0.3 * q4 + q4 * q / 30.0
            - 1.0 / (15.0 * q)) / eps


@njit(cache=True, inline="always")
def kernel_dphi_dh(r, h):
    """Derivative d phi / d h of :func:`kernel_potential` at fixed r (grad-h softening).

    ``d phi/dh = -(f(q) - q g(q)) / h^2``, i.e.
    ``-(7/5 - 2 q^2 + 3/2 q^4 - 3/5 q^5) / h^2`` for ``q < 1`` and
    ``-(8/5 - 4 q^2 + 4 q^3 - 3/2 q^4 + 1/5 q^5) / h^2`` for ``1 <= q < 2``,
    zero beyond.  This is minus Price & Monaghan's (2007) d phi/dh (their phi
    is negative); the potential's h-derivative is ``-G m kernel_dphi_dh``, and
    ``zeta_i = (dh_i/drho_i) sum_j m_j (-kernel_dphi_dh(r_ij, h_i))`` in their
    grad-h gravity term.

    Parameters
    ----------
    r : float
        Separation [length].
    h : float
        Smoothing (= softening) length [length].

    Returns
    -------
    float
        d phi / d h [length^-2], <= 0.
    """
    q = r / h
    if q >= 2.0:
        return 0.0
    q2 = q * q
    if q < 1.0:
        return -(1.4 - 2.0 * q2 + 1.5 * q2 * q2 - 0.6 * q2 * q2 * q) / (h * h)
    q4 = q2 * q2
    return -(1.6 - 4.0 * q2 + 4.0 * q2 * q - 1.5 * q4 + 0.2 * q4 * q) / (h * h)


@njit(cache=True, inline="always")
def plummer_force(r, eps):
    """Plummer force function ``F = (r^2 + eps^2)^{-3/2}`` (Bate & Burkert 1997, eq. 2)."""
    s2 = r * r + eps * eps
    return 1.0 / (s2 * s2 ** 0.5)


@njit(cache=True, inline="always")
def plummer_potential(r, eps):
    """Plummer potential function ``phi = (r^2 + eps^2)^{-1/2}``."""
    return 1.0 / (r * r + eps * eps) ** 0.5


@njit(cache=True, inline="always")
def pair_force(r, h_i, h_j, form, eps_fixed):
    """Force function F of a pair for the softening ``form`` (module codes).

    For ``FORM_KERNEL_H`` the average of the kernel force with ``eps = h_i`` and
    ``eps = h_j``; the other forms use ``eps_fixed``.
    """
    if form == FORM_KERNEL_H:
        return 0.5 * (kernel_force(r, h_i) + kernel_force(r, h_j))
    if form == FORM_KERNEL_FIXED:
        return kernel_force(r, eps_fixed)
    return plummer_force(r, eps_fixed)


@njit(cache=True, inline="always")
def pair_potential(r, h_i, h_j, form, eps_fixed):
    """Potential function phi of a pair for the softening ``form`` (see :func:`pair_force`)."""
    if form == FORM_KERNEL_H:
        return 0.5 * (kernel_potential(r, h_i) + kernel_potential(r, h_j))
    if form == FORM_KERNEL_FIXED:
        return kernel_potential(r, eps_fixed)
    return plummer_potential(r, eps_fixed)


@njit(cache=True, inline="always")
def kernel_force_potential(r, eps):
    """``(kernel_force(r, eps), kernel_potential(r, eps))`` sharing the powers of q."""
    q = r / eps
    if q >= 2.0:
        inv_r = 1.0 / r
        return inv_r * inv_r * inv_r, inv_r
    q2 = q * q
    q3 = q2 * q
    inv_e = 1.0 / eps
    inv_e3 = inv_e * inv_e * inv_e
    if q < 1.0:
        f = (4.0 / 3.0 - 1.2 * q2 + 0.5 * q3) * inv_e3
        p = (1.4 - q2 * (2.0 / 3.0) + q2 * q2 * (0.3 - 0.1 * q)) * inv_e
        return f, p
    f = (8.0 / 3.0 - 3.0 * q + 1.2 * q2 - q3 / 6.0 - 1.0 / (15.0 * q3)) * inv_e3
    p = (1.6 - q2 * (4.0 / 3.0) + q3 - 0.3 * q2 * q2 + q2 * q3 / 30.0 - 1.0 / (15.0 * q)) * inv_e
    return f, p


@njit(cache=True, inline="always")
def pair_force_potential(r, h_i, h_j, form, eps_fixed):
    """``(pair_force, pair_potential)`` of a pair in one evaluation."""
    if form == FORM_KERNEL_H:
        if r >= 2.0 * max(h_i, h_j):  # both halves Newtonian
            inv_r = 1.0 / r
            return inv_r * inv_r * inv_r, inv_r
        fi, pi = kernel_force_potential(r, h_i)
        fj, pj = kernel_force_potential(r, h_j)
        return 0.5 * (fi + fj), 0.5 * (pi + pj)
    if form == FORM_KERNEL_FIXED:
        return kernel_force_potential(r, eps_fixed)
    s2 = r * r + eps_fixed * eps_fixed
    inv_s = 1.0 / s2 ** 0.5
    return inv_s * inv_s * inv_s, inv_s


#: Constants of :func:`kernel_force_potential_select`: the polynomial coefficients of the
#: force piece g(q) = a0 + a1 q + a2 q^2 + a3 q^3 + am / q^3 and the potential piece
#: f(q) = b0 + b2 q^2 + b3 q^3 + b4 q^4 + b5 q^5 + am / q, inner (q < 1) then outer
#: (1 <= q < 2), followed by 1 and 2 (the support in units of eps).
SELECT_COEFFS = (4.0 / 3.0, 0.0, -1.2, 0.5, 0.0, 1.4, -2.0 / 3.0, 0.0, 0.3, -0.1,
                 8.0 / 3.0, -3.0, 1.2, -1.0 / 6.0, -1.0 / 15.0, 1.6, -4.0 / 3.0, 1.0, -0.3,
                 1.0 / 30.0, 1.0, KERNEL_SUPPORT)
#: The same in single precision, for sums in float32 (:func:`kernel_force_potential_select32`).
SELECT_COEFFS_F32 = tuple(np.float32(c) for c in SELECT_COEFFS)


@njit(cache=True, inline="always")
def _select(r, inv_r, eps, inv_eps, k):
    """Branch-free kernel force and potential with the constants ``k`` (SELECT_COEFFS
    order); the arithmetic keeps the precision of ``k`` and the arguments."""
    one = k[20]
    q = min(r * inv_eps, k[21])
    inner = q < one
    inv_q = min(eps * inv_r, one)  # only used by the outer piece, where q >= 1
    a0, a1, a2, a3, am = (k[0], k[1], k[2], k[3], k[4]) if inner else (k[10], k[11], k[12],
                                                                       k[13], k[14])
    b0, b2, b3, b4, b5 = (k[5], k[6], k[7], k[8], k[9]) if inner else (k[15], k[16], k[17],
                                                                       k[18], k[19])
    g = a0 + q * (a1 + q * (a2 + q * a3)) + am * inv_q * inv_q * inv_q
    f = b0 + q * q * (b2 + q * (b3 + q * (b4 + q * b5))) + am * inv_q
    newtonian = r * inv_eps >= k[21]
    force = inv_r * inv_r * inv_r if newtonian else g * inv_eps * inv_eps * inv_eps
    pot = inv_r if newtonian else f * inv_eps
    return force, pot


@njit(cache=True, inline="always")
def kernel_force_potential_select(r, inv_r, eps, inv_eps):
    """Branch-free ``(kernel_force, kernel_potential)`` for vectorised loops.

    The polynomial coefficients of the piece (q < 1 or 1 <= q < 2) are selected
    per lane and one Horner evaluation follows; beyond ``2 eps`` the Newtonian
    value is selected.  Without branches LLVM can turn the pair loop into SIMD
    code.  Needs ``r > 0``, ``inv_r = 1/r``, ``inv_eps = 1/eps``.
    """
    return _select(r, inv_r, eps, inv_eps, SELECT_COEFFS)


@njit(cache=True, inline="always")
def kernel_force_potential_select32(r, inv_r, eps, inv_eps):
    """:func:`kernel_force_potential_select` in single precision: the arguments must be
    float32 (in units where they are of order one), and so are the results."""
    return _select(r, inv_r, eps, inv_eps, SELECT_COEFFS_F32)
