"""Octree layout and node moments (sph.tree) against brute force."""

import numpy as np
import pytest

from sph.tree import build_tree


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
