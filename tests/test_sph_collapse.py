"""Pressure-free collapse (case uniform_collapse): rho_cen(t) vs the analytic free fall.

For a uniform sphere every shell obeys r = r0 cos^2 xi with
t / t_ff = (2 / pi) (xi + sin xi cos xi), so the density stays uniform,
rho(t) = rho0 / cos^6 xi.  The SPH estimate at the origin must follow it
within 5% up to rho_cen = 100 rho0 (t = 0.954 t_ff).

Error budget: by Newton's theorem and because kernel softening of a uniform interior is
exact, the centre follows free fall; what remains is the lattice kernel-sum error at
the origin (<= 1%, tests/test_sph_density.py) and the integration error, amplified near
collapse by d ln rho / d(t / t_ff) = (3 pi / 2) sin(xi) / cos^3(xi) = 42 at 100 rho0.
The 5% is an accuracy requirement with no closed form; measured at N = 3000:
-0.18% at 0.3 t_ff growing to -1.74% at 0.955 t_ff (a lag of 4e-4 t_ff).
"""


import pytest
from analytic import free_fall_density_ratio

from cases.derived import free_fall_time, rho0
from cases.spec import load_case
from sph import build_solver

#: Output times (units of the computed t_ff) at which rho_cen is compared.
TIMES = (0.3, 0.5, 0.7, 0.8, 0.9, 0.93, 0.95, 0.955)
TOLERANCE = 0.05


def run_collapse(n, **options):
    """(t / t_ff, rho_cen / rho_exact - 1, rho_cen / rho0) at TIMES for N particles."""
    return run_collapse_solver(n, **options)[0]


def run_collapse_solver(n, **options):
    """As :func:`run_collapse`, plus the number of particle updates done."""
    spec = load_case("uniform_collapse", [f"sph.n_particles={n}"])
    r0 = rho0(spec)
    tff = free_fall_time(r0)
    solver = build_solver(spec, **options)
    rows = []
    for f in TIMES:
        while solver.t < f * tff * (1 - 1e-12):
            solver.step(f * tff)
        d = solver.diagnostics()
        exact = r0 * free_fall_density_ratio(solver.t / tff)
        rows.append((f, d["rho_cen"] / exact - 1.0, d["rho_cen"] / r0))
    return rows, solver.stepper.updates


def _check(rows):
    assert rows[-1][2] > 100.0  # the comparison reaches rho_cen = 100 rho0
    for f, err, _ in rows:
        assert abs(err) < TOLERANCE, f"t = {f} t_ff: rho_cen off by {err:+.3f}"


def test_free_fall_collapse_ci():
    _check(run_collapse(3000))


@pytest.mark.slow
def test_free_fall_collapse_large_n():
    _check(run_collapse(30000))
