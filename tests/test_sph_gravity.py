"""Tree gravity (sph.gravity) against direct summation and the analytic uniform sphere.

Bounds.  Tree against direct sum (RMS 1e-3, p99 5e-3, potential 1e-3 at theta = 0.5) and
an active subset against the full walk (RMS 1e-3, potential 3e-4): the tree's accuracy,
measured (RMS 4.5e-4 uniform, 1.4e-4 r^-2, eps = h; subset 1.8e-4 and 9.4e-5; the error
goes as theta^3, docs/sph_gravity.md), not derived.  Uniform sphere: kernel softening
lifts the potential of a uniform medium by 4 pi G rho h^2 x 0.15 (the integral of
q^2 (psi(q) - 1 / q) over the kernel is -3 / 20), i.e. by 0.9 h^2 / (3 R^2 - r^2) <= 1.7e-3
relative here; with the tree's 1e-3 and the lattice's staircase surface, bound 1%
(measured 3.1e-3).  Unit scaling: the far field is summed in float32, eps 6e-8 times
the number of nodes, bound 1e-5 (1e-6 for the potential).  Direct sum: round-off.
"""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from sph.gravity import DEFAULT_THETA, direct_gravity, target_groups, tree_gravity
from sph.softening import FORM_KERNEL_FIXED, FORM_KERNEL_H, FORM_PLUMMER
from sph.tree import build_tree

N = 20000
N_CHECK = 2000  # direct-summation targets (subsample)


def _h_from_neighbours(pos, n_neigh=50):
    """h = half the distance to the n_neigh-th neighbour (about N_neigh inside 2h)."""
    d, _ = cKDTree(pos).query(pos, k=n_neigh)
    return 0.5 * d[:, -1]


def uniform_sphere(n, seed):
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-1.0, 1.0, (2 * n, 3))
    return pts[np.sum(pts**2, axis=1) < 1.0][:n]


def r2_sphere(n, seed):
    """rho ~ r^-2 inside r = 1: M(<r) ~ r, so r is uniform in [0, 1)."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1)[:, None] * rng.uniform(0.0, 1.0, n)[:, None]


def _rms_and_p99(a, ref, rows):
    err = np.linalg.norm(a[rows] - ref[rows], axis=1) / np.linalg.norm(ref[rows], axis=1)
    return np.sqrt(np.mean(err**2)), np.percentile(err, 99)


@pytest.fixture(scope="module", params=["uniform", "r^-2"])
def sphere(request):
    pos = uniform_sphere(N, 5) if request.param == "uniform" else r2_sphere(N, 6)
    mass = np.full(N, 1.0 / N)
    h = _h_from_neighbours(pos)
    return request.param, pos, mass, h


@pytest.mark.parametrize("form", [FORM_KERNEL_H, FORM_KERNEL_FIXED, FORM_PLUMMER])
def test_tree_matches_direct_summation(sphere, form):
    name, pos, mass, h = sphere
    # a fixed eps of the dense regions' h (as the paper's fixed-eps runs, eps < h);
    # with eps ~ median(h) the softened central forces of the r^-2 sphere nearly
    # cancel and relative errors there measure only that cancellation
    eps = float(np.percentile(h, 10))
    tree = build_tree(pos, mass, h)
    acc, pot = tree_gravity(tree, pos, mass, h, G=1.0, form=form, eps_fixed=eps)
    rows = np.arange(0, N, N // N_CHECK)
    acc_d, pot_d = direct_gravity(pos, mass, h, rows, G=1.0, form=form, eps_fixed=eps)
    rms, p99 = _rms_and_p99(acc, acc_d, rows)
    assert rms <= 1e-3, f"{name}: RMS force error {rms:.2e} at theta = {DEFAULT_THETA}"
    assert p99 <= 5e-3
    np.testing.assert_allclose(pot[rows], pot_d[rows], rtol=1e-3)


def test_uniform_sphere_potential_is_analytic():
    """-G M (3 R^2 - r^2) / (2 R^3) inside a uniform (lattice) sphere, 1 % where R - r > 2h."""
    n_side = 34
    ax = (np.arange(n_side) + 0.5) / n_side * 2.0 - 1.0
    grid = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), axis=-1).reshape(-1, 3)
    pos = grid[np.sum(grid**2, axis=1) < 1.0]
    n = pos.shape[0]
    assert n > 19000
    r_sphere = (n / (n_side**3 / 8.0) * 3.0 / (4.0 * np.pi)) ** (1.0 / 3.0)  # equal-volume radius
    mass = np.full(n, 1.0 / n)
    h = _h_from_neighbours(pos)
    tree = build_tree(pos, mass, h)
    _, pot = tree_gravity(tree, pos, mass, h, G=1.0)
    r = np.linalg.norm(pos, axis=1)
    inner = r_sphere - r > 2.0 * h
    analytic = -(3.0 * r_sphere**2 - r**2) / (2.0 * r_sphere**3)
    np.testing.assert_allclose(pot[inner], analytic[inner], rtol=1e-2)


def test_active_subset_equals_full_and_leaves_other_rows():
    pos = r2_sphere(6000, 7)
    mass = np.full(6000, 1.0 / 6000)
    h = _h_from_neighbours(pos)
    tree = build_tree(pos, mass, h)
    acc_full, pot_full = tree_gravity(tree, pos, mass, h, G=2.0)
    rng = np.random.default_rng(8)
    active = np.sort(rng.choice(6000, 700, replace=False))
    acc = np.full((6000, 3), 7.0)
    pot = np.full(6000, 7.0)
    tree_gravity(tree, pos, mass, h, active, G=2.0, out=(acc, pot))
    rest = np.setdiff1d(np.arange(6000), active)
    assert np.all(acc[rest] == 7.0) and np.all(pot[rest] == 7.0)
    rms, _ = _rms_and_p99(acc, acc_full, active)
    assert rms < 1e-3
    np.testing.assert_allclose(pot[active], pot_full[active], rtol=3e-4)


def test_groups_are_the_topmost_nodes_with_few_active_particles():
    """A sparse active set (a third of the inner fifth of an r^-2 sphere, like the
    short-step particles of a collapse among their neighbours) is split into the
    topmost nodes holding at most group_size of its members: a partition in tree
    order, no group over the limit unless it is a leaf, every enclosing node over
    it, and fewer groups (shared walks) than the nodes of at most group_size
    particles give; the forces stay within the tree's error bound."""
    n, size = 20000, 64
    pos = r2_sphere(n, 9)
    mass = np.full(n, 1.0 / n)
    h = _h_from_neighbours(pos)
    tree = build_tree(pos, mass, h)
    inner = np.sort(np.random.default_rng(10).choice(
        np.argsort(np.linalg.norm(pos, axis=1))[: n // 5], n // 15, replace=False))
    for active in (inner, np.arange(n)):
        nodes, ptr, targets = target_groups(tree, active, size)
        rank = np.empty(n, dtype=np.int64)
        rank[tree.order] = np.arange(n)
        slots = rank[targets]
        assert np.all(np.diff(slots) > 0) and np.array_equal(np.sort(targets), np.sort(active))
        lo, hi = tree.start[nodes], tree.start[nodes] + tree.count[nodes]
        members = np.diff(ptr)
        assert np.all(members > 0) and ptr[-1] == active.size
        assert np.all(members[~tree.is_leaf[nodes]] <= size)
        assert np.all(slots >= np.repeat(lo, members)) and np.all(slots < np.repeat(hi, members))
        ends = tree.start + tree.count
        for k in nodes[nodes != 0]:
            a, b = tree.start[k], ends[k]
            around = (tree.start <= a) & (ends >= b) & (tree.count > b - a)
            parent = np.flatnonzero(around)[np.argmin(tree.count[around])]
            a_parent = tree.start[parent]
            inside = np.searchsorted(slots, ends[parent]) - np.searchsorted(slots, a_parent)
            assert inside > size
    full_groups = target_groups(tree, np.arange(n), size)[0]
    by_count = np.unique(np.searchsorted(tree.start[full_groups], rank[inner], side="right"))
    assert len(target_groups(tree, inner, size)[0]) < by_count.size
    acc, _ = tree_gravity(tree, pos, mass, h, inner, G=1.0)
    ref, _ = direct_gravity(pos, mass, h, inner, G=1.0)
    rms, _ = _rms_and_p99(acc, ref, inner)
    assert rms < 1e-3


@pytest.mark.parametrize("form", [FORM_KERNEL_H, FORM_PLUMMER])
def test_tree_force_is_unit_free(form):
    """cgs-sized inputs give the code-unit answer scaled: the single-precision far
    field is summed in scaled units, so no float32 range limit is met."""
    n = 6000
    pos = r2_sphere(n, 11)
    mass = np.full(n, 1.0 / n)
    h = _h_from_neighbours(pos)
    eps = float(np.percentile(h, 10))
    acc, pot = tree_gravity(build_tree(pos, mass, h), pos, mass, h, G=1.0, form=form,
                            eps_fixed=eps)
    length, m_unit, g_cgs = 3.1e19, 2.0e38, 6.674e-8  # 10 pc, 1e5 solar masses
    acc_c, pot_c = tree_gravity(build_tree(pos * length, mass * m_unit, h * length),
                                pos * length, mass * m_unit, h * length, G=g_cgs, form=form,
                                eps_fixed=eps * length)
    assert np.all(np.isfinite(acc_c)) and np.all(np.isfinite(pot_c))
    scale = g_cgs * m_unit / length**2
    err = np.linalg.norm(acc_c / scale - acc, axis=1) / np.linalg.norm(acc, axis=1)
    assert err.max() < 1e-5
    np.testing.assert_allclose(pot_c / (scale * length), pot, rtol=1e-6)


@pytest.mark.parametrize("form", [FORM_KERNEL_H, FORM_KERNEL_FIXED, FORM_PLUMMER])
def test_opened_tree_is_the_pair_sum_in_single_precision(form):
    """With every node opened (theta = 1e-3) the walk is the pair sum itself, summed in
    float32 (softened and unsoftened pairs): it must equal the double-precision direct
    sum to float32 round-off.  Bound per target: 8 u per term (the kernel polynomials'
    cancellation near q = 1, measured 3e-7) plus a 10-sigma random-walk summation error
    10 sqrt(n) u, times sum_j |term_j| (u = 2^-24)."""
    n = 1500
    pos = r2_sphere(n, 21)
    mass = np.full(n, 1.0 / n)
    h = _h_from_neighbours(pos)
    eps = float(np.percentile(h, 10))
    acc, pot = tree_gravity(build_tree(pos, mass, h), pos, mass, h, G=1.0, theta=1e-3,
                            form=form, eps_fixed=eps)
    acc_d, pot_d = direct_gravity(pos, mass, h, G=1.0, form=form, eps_fixed=eps)
    r = np.linalg.norm(pos[:, None, :] - pos[None, :, :], axis=2)
    np.fill_diagonal(r, np.inf)
    if form == FORM_PLUMMER:
        with np.errstate(invalid="ignore"):
            f_abs = np.nan_to_num(r / (r**2 + eps**2) ** 1.5)  # 0 for the target itself
        p_abs = 1.0 / np.sqrt(r**2 + eps**2)
    else:  # each kernel half is bounded by its Newtonian value and by the central values
        # 4 / (3 eps^3) r and 7 / (5 eps); with eps = min(h_i, h_j) that holds for both
        # halves of the eps = h pair
        e = np.minimum(h[:, None], h[None, :]) if form == FORM_KERNEL_H else eps
        f_abs = np.minimum(1.0 / r**2, 4.0 / 3.0 * r / e**3)
        p_abs = np.minimum(1.0 / r, 1.4 / e)
    u = 2.0**-24
    k = 8.0 * u + 10.0 * np.sqrt(n) * u
    bound_f = k * (f_abs * mass[None, :]).sum(axis=1)
    bound_p = k * (p_abs * mass[None, :]).sum(axis=1) + k * 1.4 / np.min(h) * mass.max()
    assert np.all(np.linalg.norm(acc - acc_d, axis=1) <= bound_f)
    assert np.all(np.abs(pot - pot_d) <= bound_p)


def test_direct_sum_conserves_momentum_and_is_newtonian_far_away():
    rng = np.random.default_rng(9)
    pos = rng.normal(size=(300, 3))
    mass = rng.uniform(1.0, 2.0, 300)
    h = rng.uniform(0.05, 0.5, 300)
    acc, _ = direct_gravity(pos, mass, h, G=1.0, form=FORM_KERNEL_H)
    total = (mass[:, None] * acc).sum(0)
    assert np.linalg.norm(total) < 1e-12 * (mass[:, None] * np.abs(acc)).sum()
    # two particles beyond 2 max(h): exactly Newtonian
    p2 = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    a2, pot2 = direct_gravity(p2, np.array([1.0, 2.0]), np.array([1.0, 1.4]), G=1.0)
    assert a2[0, 0] == pytest.approx(2.0 / 9.0, rel=1e-14)
    assert pot2[1] == pytest.approx(-1.0 / 3.0, rel=1e-14)


def test_rejects_bad_options():
    pos = uniform_sphere(100, 1)
    mass = np.ones(100)
    tree = build_tree(pos, mass, np.full(100, 0.1))
    with pytest.raises(ValueError):
        tree_gravity(tree, pos, mass, np.full(100, 0.1), G=1.0, form=FORM_PLUMMER)
    with pytest.raises(ValueError):
        tree_gravity(tree, pos, mass, np.full(100, 0.1), G=1.0, theta=0.0)
    with pytest.raises(ValueError):
        tree_gravity(tree, pos, mass, np.full(100, 0.1), G=1.0, form=7, eps_fixed=1.0)
