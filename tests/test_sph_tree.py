"""Octree layout and node moments (sph.tree) against brute force.

Bounds: node moments are sums of a few thousand terms, so round-off (1e-10 to 1e-12; the
second moments 1e-8, being differences of large sums).  Refitted internal nodes: bmax
never below the exact radius (it is a bound by construction); the factor 2 above it and
the refit tree's force error within 2x a fresh tree's (+1e-4) are empirical (measured
1.73x and 0.69x: the larger bmax opens more nodes).
"""

import numpy as np
import pytest

from sph.gravity import direct_gravity, tree_gravity
from sph.neighbours import symmetric_neighbours
from sph.tree import build_tree, refit_tree


def _clustered(n, seed):
    rng = np.random.default_rng(seed)
    pos = np.concatenate([rng.normal(size=(n // 2, 3)), 0.01 * rng.normal(size=(n - n // 2, 3))])
    return pos, rng.uniform(0.5, 2.0, n), rng.uniform(0.01, 0.1, n)


@pytest.mark.parametrize("leaf_size", [1, 5, 16])
def test_layout_partitions_particles(leaf_size):
    pos, mass, h = _clustered(3000, 1)
    t = build_tree(pos, mass, h, leaf_size=leaf_size)
    assert np.array_equal(np.sort(t.order), np.arange(pos.shape[0]))
    np.testing.assert_array_equal(t.pos, pos[t.order])
    # leaves, reached by a full walk, cover every sorted slot exactly once
    seen = np.zeros(pos.shape[0], dtype=int)
    k = 0
    while k >= 0:
        if t.is_leaf[k]:
            seen[t.start[k]:t.start[k] + t.count[k]] += 1
            k = t.next_node[k]
        else:
            k += 1
    assert np.all(seen == 1)
    # children of each internal node partition its range
    for k in np.nonzero(~t.is_leaf)[0][:200]:
        c, total = k + 1, 0
        end = t.next_node[k] if t.next_node[k] >= 0 else t.n_nodes
        while c < end and c >= 0:
            assert t.level[c] == t.level[k] + 1
            assert t.start[c] == t.start[k] + total
            total += t.count[c]
            c = t.next_node[c]
        assert total == t.count[k]
    assert np.all(t.count[t.is_leaf & (t.level < 21)] <= leaf_size)


def test_node_moments_match_brute_force():
    pos, mass, h = _clustered(2000, 2)
    t = build_tree(pos, mass, h, leaf_size=8)
    for k in range(0, t.n_nodes, max(1, t.n_nodes // 100)):
        idx = t.order[t.start[k]:t.start[k] + t.count[k]]
        m = mass[idx]
        com = (m[:, None] * pos[idx]).sum(0) / m.sum()
        d = pos[idx] - com
        want_q = [np.sum(m * d[:, a] * d[:, b]) for a, b in ((0, 0), (1, 1), (2, 2), (0, 1),
                                                             (0, 2), (1, 2))]
        assert t.node_mass[k] == pytest.approx(m.sum(), rel=1e-12)
        np.testing.assert_allclose(t.com[k], com, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(t.quad[k], want_q, rtol=1e-8, atol=1e-12 * m.sum())
        assert t.bmax[k] == pytest.approx(np.sqrt((d**2).sum(1)).max(), rel=1e-10, abs=1e-14)
        np.testing.assert_array_equal(t.lo[k], pos[idx].min(0))
        np.testing.assert_array_equal(t.hi[k], pos[idx].max(0))
        assert t.hmax[k] == h[idx].max()


def test_coincident_particles_and_rejects_nan():
    pos = np.zeros((40, 3))
    t = build_tree(pos, np.ones(40), leaf_size=4)
    assert t.count[0] == 40 and t.node_mass[0] == 40.0
    bad = np.ones((3, 3))
    bad[1, 2] = np.nan
    with pytest.raises(ValueError):
        build_tree(bad, np.ones(3))


def _moved(pos, seed, scale=0.3):
    """Positions displaced by a random fraction of their spread (particles leave their cubes)."""
    rng = np.random.default_rng(seed)
    return pos + scale * pos.std() * rng.normal(size=pos.shape)


def test_refit_node_data_match_brute_force_after_large_moves():
    pos, mass, h = _clustered(2000, 3)
    t = refit_tree(build_tree(pos, mass, h, leaf_size=8), _moved(pos, 4), mass, 2.0 * h)
    new = _moved(pos, 4)
    for k in range(0, t.n_nodes, max(1, t.n_nodes // 100)):
        idx = t.order[t.start[k]:t.start[k] + t.count[k]]
        m = mass[idx]
        com = (m[:, None] * new[idx]).sum(0) / m.sum()
        d = new[idx] - com
        assert t.node_mass[k] == pytest.approx(m.sum(), rel=1e-12)
        np.testing.assert_allclose(t.com[k], com, rtol=1e-10, atol=1e-12)
        want_q = [np.sum(m * d[:, a] * d[:, b]) for a, b in ((0, 0), (1, 1), (2, 2), (0, 1),
                                                             (0, 2), (1, 2))]
        np.testing.assert_allclose(t.quad[k], want_q, rtol=1e-8, atol=1e-10 * t.quad[k, :3].max())
        b_exact = np.sqrt((d**2).sum(1)).max()
        if t.is_leaf[k]:
            assert t.bmax[k] == pytest.approx(b_exact, rel=1e-10, abs=1e-14)
        else:  # a bound from the children, never below the exact value
            assert b_exact * (1 - 1e-12) <= t.bmax[k] <= 2.0 * b_exact + 1e-14
        np.testing.assert_array_equal(t.lo[k], new[idx].min(0))
        np.testing.assert_array_equal(t.hi[k], new[idx].max(0))
        assert t.hmax[k] == 2.0 * h[idx].max()
        assert t.cell[k] >= (new[idx].max(0) - new[idx].min(0)).max()


def test_refit_tree_searches_and_gravity_stay_correct():
    pos, mass, h = _clustered(3000, 5)
    new = _moved(pos, 6, scale=0.05)
    t = refit_tree(build_tree(pos, mass, h), new, mass, h)
    # neighbour search: exactly the brute-force pairs r < 2 max(h_i, h_j)
    act = np.arange(0, 3000, 7, dtype=np.int64)
    s, c, nbr = symmetric_neighbours(t, new, h, act)
    for row, i in enumerate(act[:60]):
        r = np.linalg.norm(new - new[i], axis=1)
        want = np.flatnonzero(r < 2.0 * np.maximum(h[i], h))
        np.testing.assert_array_equal(np.sort(nbr[s[row]:s[row] + c[row]]), want)
    # gravity: the same accuracy as a freshly built tree (theta = 0.5)
    ref, _ = direct_gravity(new, mass, h, act, G=1.0)
    errs = []
    for tree in (t, build_tree(new, mass, h)):
        acc, _ = tree_gravity(tree, new, mass, h, act, G=1.0, theta=0.5)
        e = np.linalg.norm(acc[act] - ref[act], axis=1) / np.linalg.norm(ref[act], axis=1)
        errs.append(np.sqrt(np.mean(e**2)))
    assert errs[0] < 2.0 * errs[1] + 1e-4, errs
