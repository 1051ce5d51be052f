"""Softened pair force and potential (sph.softening) against their defining properties.

Bounds: closed forms to round-off (1e-12 to 1e-14); central differences with step
1e-6 eps (truncation ~1e-12, round-off eps / d ~ 1e-10, bound 1e-6); continuity over a
relative step 2e-10 (slope x step ~ 1e-9, bound 1e-8); the enclosed mass by the
trapezoid rule on 20001 points (relative error (dr / r)^2 / 2 = 2e-6 at the first check
point r = 0.05 eps, bound 1e-5; the total 1e-6).
"""

import numpy as np
import pytest

from sph.softening import (
    FORM_KERNEL_FIXED,
    FORM_KERNEL_H,
    FORM_PLUMMER,
    form_code,
    kernel_dphi_dh,
    kernel_force,
    kernel_force_potential,
    kernel_force_potential_select,
    kernel_potential,
    pair_force,
    pair_force_potential,
    pair_potential,
    plummer_force,
    plummer_potential,
)

EPS = 0.7


def _m4_density(r, eps):
    """M4 kernel of Bate & Burkert (1997) eq. 3, normalised 1/(pi eps^3)."""
    q = r / eps
    w = np.where(q < 1, 1 - 1.5 * q**2 + 0.75 * q**3, np.where(q < 2, 0.25 * (2 - q) ** 3, 0.0))
    return w / (np.pi * eps**3)


@pytest.mark.parametrize("r", [1.4, 1.41, 2.0, 3.7, 50.0])
def test_kernel_newtonian_beyond_two_eps(r):
    assert kernel_force(r, EPS) == pytest.approx(1.0 / r**3, rel=1e-13)
    assert kernel_potential(r, EPS) == pytest.approx(1.0 / r, rel=1e-13)
    assert kernel_dphi_dh(r, EPS) == 0.0


@pytest.mark.parametrize("q", [1.0, 2.0])
def test_kernel_continuous_at_breaks(q):
    lo, hi = q * EPS * (1 - 1e-10), q * EPS * (1 + 1e-10)
    for fun in (kernel_force, kernel_potential, kernel_dphi_dh):
        assert fun(lo, EPS) == pytest.approx(fun(hi, EPS), rel=1e-8, abs=1e-12)


def test_force_is_minus_gradient_of_potential():
    r = np.linspace(0.01, 3.0, 300) * EPS
    d = 1e-6 * EPS
    for i in range(r.size):
        dphi = (kernel_potential(r[i] + d, EPS) - kernel_potential(r[i] - d, EPS)) / (2 * d)
        assert kernel_force(r[i], EPS) * r[i] == pytest.approx(-dphi, rel=1e-6, abs=1e-9)
        dphi = (plummer_potential(r[i] + d, EPS) - plummer_potential(r[i] - d, EPS)) / (2 * d)
        assert plummer_force(r[i], EPS) * r[i] == pytest.approx(-dphi, rel=1e-6)


def test_force_is_enclosed_mass_of_m4_density():
    """F r^3 = M(<r) of the eq. 3 density (Gauss: F r = M(<r) / r^2), by quadrature."""
    rr = np.linspace(0.0, 2.0 * EPS, 20001)
    shell = 4 * np.pi * rr**2 * _m4_density(rr, EPS)
    enclosed = np.concatenate([[0.0], np.cumsum(0.5 * (shell[1:] + shell[:-1]) * np.diff(rr))])
    assert enclosed[-1] == pytest.approx(1.0, rel=1e-6)
    for k in range(500, rr.size, 1500):
        assert kernel_force(rr[k], EPS) * rr[k] ** 3 == pytest.approx(enclosed[k], rel=1e-5)


def test_dphi_dh_matches_finite_difference():
    d = 1e-6
    for r in np.linspace(0.0, 2.5, 101) * EPS:
        fd = (kernel_potential(r, EPS + d) - kernel_potential(r, EPS - d)) / (2 * d)
        assert kernel_dphi_dh(r, EPS) == pytest.approx(fd, rel=1e-6, abs=1e-8)


def test_plummer_formula():
    for r in (0.0, 0.3, 1.0, 10.0):
        assert plummer_force(r, EPS) == pytest.approx((r * r + EPS * EPS) ** -1.5, rel=1e-14)
        assert plummer_potential(r, EPS) == pytest.approx((r * r + EPS * EPS) ** -0.5, rel=1e-14)


def test_combined_and_pair_forms_agree_with_scalar_functions():
    h_i, h_j, eps = 0.5, 0.9, 0.3
    for r in np.linspace(0.0, 3.0, 61):
        f, p = kernel_force_potential(r, eps)
        if r > 0:
            assert f == pytest.approx(kernel_force(r, eps), rel=1e-13)
        assert p == pytest.approx(kernel_potential(r, eps), rel=1e-13)
        want = {
            FORM_KERNEL_H: (0.5 * (kernel_force(r, h_i) + kernel_force(r, h_j)),
                            0.5 * (kernel_potential(r, h_i) + kernel_potential(r, h_j))),
            FORM_KERNEL_FIXED: (kernel_force(r, eps), kernel_potential(r, eps)),
            FORM_PLUMMER: (plummer_force(r, eps), plummer_potential(r, eps)),
        }
        for form, (wf, wp) in want.items():
            f, p = pair_force_potential(r, h_i, h_j, form, eps)
            assert f == pytest.approx(wf, rel=1e-12)
            assert p == pytest.approx(wp, rel=1e-12)
            assert pair_force(r, h_i, h_j, form, eps) == pytest.approx(wf, rel=1e-12)
            assert pair_potential(r, h_i, h_j, form, eps) == pytest.approx(wp, rel=1e-12)


def test_form_code_from_case_parameters():
    assert form_code("kernel", "h") == FORM_KERNEL_H
    assert form_code("kernel", 1e14) == FORM_KERNEL_FIXED
    assert form_code("plummer", 2e14) == FORM_PLUMMER
    with pytest.raises(ValueError):
        form_code("plummer", "h")
    with pytest.raises(ValueError):
        form_code("gauss", "h")


def test_branch_free_kernel_matches_scalar_functions():
    for r in np.concatenate([np.linspace(1e-9, 3.0, 301), [1.0, 2.0]]) * EPS:
        f, p = kernel_force_potential_select(r, 1.0 / r, EPS, 1.0 / EPS)
        assert f == pytest.approx(kernel_force(r, EPS), rel=1e-12)
        assert p == pytest.approx(kernel_potential(r, EPS), rel=1e-12)
