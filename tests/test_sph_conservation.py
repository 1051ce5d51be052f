"""Conservation on bb93 for 0.3 t_ff (N = 2000): momentum, L_z, mass.

Pairwise SPH forces (pressure, viscosity, grad-h terms) are antisymmetric, so
momentum and angular momentum change only through the tree's approximation
of gravity (and the small asymmetry of block steps).  The tree's RMS relative
force error is ~3e-4 at theta = 0.6 and scales as theta^3 (``sph.gravity``).
Bound used: the momentum change must stay below
``err_rms x t x sum_i m_i |a_i|``, i.e. a drift no larger than if every
particle's force error pushed the same way at the RMS error; the same form
bounds L_z with the lever arm R.  Mass is exact.  TREE_RMS_ERROR_AT_06 is the
RMS error measured against direct summation (sph/gravity.py: 8.9e-4 on a uniform
sphere, 2.2e-4 on an r^-2 sphere at theta = 0.6; bb93 lies between).  The L_z bound
is 1.2e-4 L_z here; the second assertion, 1e-4 L_z, is that value rounded down.
Measured (N = 2000, theta = 0.5): |dp| = 0.046 of the bound, |dL_z| / L_z = 5.1e-6
(0.043 of its bound).
"""

import numpy as np
import pytest

from cases.spec import load_case
from sph import build_solver

N = 2000
T_END = 0.3  # t_ff
TREE_RMS_ERROR_AT_06 = 3e-4
TREE_ERROR_FACTOR = 1.0


def run_bb93(n=N, t_end=T_END):
    """(spec, solver, diagnostics at 0, at t_end, sum m|a| at 0 [cgs], tree RMS error)."""
    spec = load_case("bb93", [f"sph.n_particles={n}"])
    s = build_solver(spec)
    u = s.units
    d0 = s.diagnostics()
    acc_sum = float(np.sum(s.mass * np.linalg.norm(s.state.acc, axis=1))) * u.mass * u.acceleration
    tff = spec.time.t_ff_quoted
    for k in range(1, int(round(t_end / 0.01)) + 1):
        while s.t < k * 0.01 * tff * (1 - 1e-12):
            s.step(k * 0.01 * tff)
    d1 = s.diagnostics()
    err = TREE_RMS_ERROR_AT_06 * (spec.sph.theta / 0.6) ** 3
    return spec, s, d0, d1, acc_sum, err


@pytest.fixture(scope="module")
def run():
    return run_bb93()


def test_mass_exact(run):
    _, _, d0, d1, _, _ = run
    assert d1["mass"] == d0["mass"]


def test_momentum_drift_within_tree_error(run):
    spec, s, d0, d1, acc_sum, err = run
    dp = np.linalg.norm([d1[k] - d0[k] for k in ("p_x", "p_y", "p_z")])
    bound = TREE_ERROR_FACTOR * err * s.t * acc_sum
    assert dp < bound, f"|dp| = {dp:.3e} > {bound:.3e}"


def test_angular_momentum_drift_within_tree_error(run):
    spec, s, d0, d1, acc_sum, err = run
    dl = abs(d1["l_z"] - d0["l_z"])
    bound = TREE_ERROR_FACTOR * err * s.t * acc_sum * spec.cloud.radius
    assert dl < bound, f"|dL_z| = {dl:.3e} > {bound:.3e}"
    assert dl < 1e-4 * abs(d0["l_z"])
