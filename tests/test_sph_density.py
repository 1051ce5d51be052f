"""h-rho iteration: uniform lattice, r^-2 sphere, h_min.

Bounds: the Newton iteration stops at |dh| < 1e-6 h (sph.density.H_TOLERANCE), so the
h-rho relation holds to ~1e-6 in h, bound 1e-4; two converged solutions (octree and k-d
tree) differ by ~2e-6 in h and 3x that in rho, bound 1e-5; kernel sums and the Omega
identity are round-off and a central difference with step 1e-5 h (1e-6 / 1e-10).  The
lattice bounds (rho within 1%, Omega - 1 within 1-2%) are the kernel sum of a perfect
lattice at h_fact = 1.1435, a property of the lattice and the kernel, not of the code
(measured |rho - 1| <= 0.69% / 0.35% / 0.58% on bcc / cubic / hcp).
"""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from cases.ic_particles import lattice
from sph.density import compute_density, h_factor


def _csr_from_lists(lists, idx, n):
    """CSR (start, count, nbr) over N rows from per-row index lists of rows ``idx``."""
    start = np.zeros(n, dtype=np.int64)
    count = np.zeros(n, dtype=np.int64)
    sizes = np.fromiter((len(x) for x in lists), dtype=np.int64, count=len(lists))
    count[idx] = sizes
    offs = np.concatenate([[0], np.cumsum(sizes)[:-1]]) if sizes.size else sizes
    start[idx] = offs
    nbr = (np.concatenate([np.asarray(x, dtype=np.int64) for x in lists])
           if sizes.sum() else np.zeros(0, dtype=np.int64))
    return start, count, nbr


def kdtree_gather(pos, radius, active):
    """CSR of every j with r_ij < radius[i] for i in ``active`` (scipy k-d tree): the
    independent reference for the octree search that the solver uses."""
    lists = cKDTree(pos).query_ball_point(pos[active], radius[active])
    return _csr_from_lists(list(lists), active, pos.shape[0])


def _solve(pos, mass, h0, h_fact, h_min=0.0, active=None):
    n = mass.size
    h = np.full(n, h0) if np.isscalar(h0) else h0.copy()
    rho, omega, zeta = np.zeros(n), np.zeros(n), np.zeros(n)
    act = np.arange(n, dtype=np.int64) if active is None else active
    compute_density(pos, mass, h, act, h_fact, h_min,
                    lambda r, idx: kdtree_gather(pos, r, idx), rho, omega, zeta)
    return h, rho, omega, zeta


@pytest.mark.parametrize("kind, omega_bound", [("bcc", 0.01), ("cubic", 0.02), ("hcp", 0.02)])
def test_uniform_lattice_density_and_omega(kind, omega_bound):
    # rho within 1% of the continuum value.  On a perfect lattice Omega - 1 is
    # (1/3) dln(rho)/dln(h) of the discrete kernel sum, which oscillates with h/spacing:
    # at N_neigh = 50 it is +0.33% on bcc, -1.46% on cubic and +1.32% on hcp
    # (Omega itself is checked against the finite-difference derivative below).
    pos = lattice(kind, 1.0, 8.0)
    mass = np.ones(pos.shape[0])
    h, rho, omega, _ = _solve(pos, mass, 1.1, h_factor(50))
    inner = np.max(np.abs(pos), axis=1) <= 3.0  # far from the lattice edge
    assert np.all(np.abs(rho[inner] - 1.0) < 0.01)
    assert np.all(np.abs(omega[inner] - 1.0) < omega_bound)


def test_omega_is_the_h_derivative_of_the_kernel_sum():
    # Omega = 1 + (h / 3 rho) drho/dh at the solution; check against finite differences
    pos = _r2_sphere(2000, seed=3)
    mass = np.full(pos.shape[0], 1.0 / pos.shape[0])
    h, rho, omega, _ = _solve(pos, mass, 0.05, h_factor(50))
    from sph.kernel import w_cubic
    for i in (0, 10, 100, 1000):
        r = np.linalg.norm(pos - pos[i], axis=1)

        def rho_at(hh, r=r):
            return np.sum(mass * np.array([w_cubic(q) for q in r / hh])) / (math.pi * hh**3)

        d = 1e-5 * h[i]
        drho = (rho_at(h[i] + d) - rho_at(h[i] - d)) / (2 * d)
        assert omega[i] == pytest.approx(1.0 + h[i] / (3.0 * rho[i]) * drho, rel=1e-6)


def _r2_sphere(n, seed=1):
    rng = np.random.default_rng(seed)
    r = rng.random(n)  # rho ~ r^-2: uniform in radius
    mu = rng.uniform(-1, 1, n)
    ph = rng.uniform(0, 2 * math.pi, n)
    s = np.sqrt(1 - mu * mu)
    return np.column_stack([r * s * np.cos(ph), r * s * np.sin(ph), r * mu])


def test_r2_sphere_converges_to_h_rho_relation():
    pos = _r2_sphere(6000)
    mass = np.full(pos.shape[0], 1.0 / pos.shape[0])
    hf = h_factor(50)
    h, rho, omega, _ = _solve(pos, mass, 0.05, hf)
    rel = np.abs(h / (hf * (mass / rho) ** (1 / 3)) - 1.0)
    assert rel.max() < 1e-4
    assert np.all(omega > 0)


def test_h_min_respected_and_rho_is_kernel_sum():
    pos = _r2_sphere(3000, seed=2)
    mass = np.full(pos.shape[0], 1.0 / pos.shape[0])
    hf = h_factor(50)
    h_free, _, _, _ = _solve(pos, mass, 0.05, hf)
    h_min = float(np.quantile(h_free, 0.3))
    h, rho, omega, zeta = _solve(pos, mass, 0.05, hf, h_min=h_min)
    assert h.min() >= h_min
    clamped = h == h_min
    assert clamped.sum() >= 0.25 * h.size
    assert np.all(omega[clamped] == 1.0) and np.all(zeta[clamped] == 0.0)
    # brute-force kernel sum at the clamped h for a few particles
    from sph.kernel import w_cubic
    for i in np.flatnonzero(clamped)[:20]:
        q = np.linalg.norm(pos - pos[i], axis=1) / h[i]
        ref = np.sum(mass * np.array([w_cubic(v) for v in q])) / (math.pi * h[i] ** 3)
        assert rho[i] == pytest.approx(ref, rel=1e-10)


def test_solver_density_matches_kdtree_reference():
    # the solver's octree path (one symmetric search reused for the density) against
    # an independent k-d tree gather
    from cases.spec import load_case
    from sph import build_solver

    solver = build_solver(load_case("bb93", ["sph.n_particles=2000"]))
    pos, mass = solver.state.pos, solver.mass
    h, rho, _, _ = _solve(pos, mass, solver.h * 1.02, solver.h_fact, h_min=solver.h_min)
    assert np.allclose(rho, solver.rho, rtol=1e-5)
    assert np.allclose(h, solver.h, rtol=1e-5)
