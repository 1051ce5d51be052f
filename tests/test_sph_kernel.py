"""M4 kernel: normalisation, gradient, continuity; softened gravity kernels vs Gauss.

Bounds: central differences with step d = 1e-6 err by d^2 / 6 times the third derivative
(~1e-12) plus round-off eps / d ~ 1e-10, so 1e-7 (1e-6 relative for dW/dh); across a
break a continuous function changes by at most 2d times its slope (~1e-10) over
2d = 2e-10, bound 1e-8; the Gauss integrals are of piecewise polynomials (degree <= 5)
that quad integrates exactly, so their bound is round-off (1e-10).
"""

import math

import numpy as np
import pytest
from scipy.integrate import quad

from sph.kernel import dpsi_dh_cubic, dw_cubic, dw_dh_cubic, g_cubic, psi_cubic, w_cubic


def test_normalisation_3d():
    # int W dV = int_0^2 4 pi q^2 w(q) / pi dq = 1 (eq. 3)
    val, err = quad(lambda q: 4.0 * q * q * w_cubic(q), 0.0, 2.0, points=[1.0],
                    epsabs=1e-13, epsrel=1e-13)
    # exact: the integral is 1; quad's own error estimate is 1e-14
    assert abs(val - 1.0) < 1e-12


@pytest.mark.parametrize("q", np.linspace(0.01, 2.3, 47))
def test_gradient_against_finite_difference(q):
    d = 1e-6
    fd = (w_cubic(q + d) - w_cubic(q - d)) / (2 * d)
    assert abs(dw_cubic(q) - fd) < 1e-7


@pytest.mark.parametrize("qb", [1.0, 2.0])
def test_continuity_at_breaks(qb):
    d = 1e-10
    assert abs(w_cubic(qb - d) - w_cubic(qb + d)) < 1e-8
    assert abs(dw_cubic(qb - d) - dw_cubic(qb + d)) < 1e-8
    assert abs(psi_cubic(qb - d) - psi_cubic(qb + d)) < 1e-8
    assert abs(g_cubic(qb - d) - g_cubic(qb + d)) < 1e-8


def test_dw_dh_matches_finite_difference():
    # h^4 pi dW/dh at fixed r; W = w(r/h)/(pi h^3)
    r = 0.7
    for h in (0.4, 0.6, 1.0):
        d = 1e-6
        fd = (w_cubic(r / (h + d)) / (h + d) ** 3 - w_cubic(r / (h - d)) / (h - d) ** 3) / (2 * d)
        assert abs(dw_dh_cubic(r / h) / h**4 - fd) < 1e-6 * max(1.0, abs(fd))


@pytest.mark.parametrize("q", [0.2, 0.8, 1.0, 1.3, 1.9, 2.0, 3.0])
def test_softened_force_is_enclosed_mass(q):
    # Gauss: g(q) q^2 = fraction of the kernel mass inside q
    enc, _ = quad(lambda s: 4.0 * s * s * w_cubic(s), 0.0, min(q, 2.0), points=[1.0])
    assert abs(g_cubic(q) * q * q - enc) < 1e-10


@pytest.mark.parametrize("q", [0.3, 0.9, 1.2, 1.8, 2.5])
def test_potential_and_dh_consistent(q):
    d = 1e-6
    assert abs(-(psi_cubic(q + d) - psi_cubic(q - d)) / (2 * d) - g_cubic(q)) < 1e-7
    # d/dh [f(r/h)/h] at r = q, h = 1
    fd = (psi_cubic(q / (1 + d)) / (1 + d) - psi_cubic(q / (1 - d)) / (1 - d)) / (2 * d)
    assert abs(dpsi_dh_cubic(q) - fd) < 1e-7
    assert psi_cubic(2.5) == pytest.approx(1 / 2.5)
    assert math.isclose(psi_cubic(0.0), 1.4)
