"""Neighbour lists (sph.neighbours) against brute force: exactly the same sets."""

import numpy as np

from sph.neighbours import gather_neighbours, symmetric_neighbours
from sph.tree import build_tree


def _particles(n=4000, seed=3):
    rng = np.random.default_rng(seed)
    pos = np.concatenate([rng.normal(size=(n // 2, 3)), 0.05 * rng.normal(size=(n - n // 2, 3))])
    # h varying by orders of magnitude, roughly following the local spacing
    r = np.linalg.norm(pos, axis=1)
    h = 0.15 * (0.05 + r) * rng.uniform(0.7, 1.3, n)
    return pos, h


def _rows(start, count, nbr):
    return [set(nbr[s:s + c].tolist()) for s, c in zip(start, count, strict=True)]


def test_gather_matches_brute_force():
    pos, h = _particles()
    tree = build_tree(pos, np.ones(len(h)), h, leaf_size=6)
    radius = 2.0 * h
    active = np.arange(0, len(h), 3)
    rows = _rows(*gather_neighbours(tree, pos, radius, active))
    for i, got in zip(active, rows, strict=True):
        r = np.linalg.norm(pos - pos[i], axis=1)
        assert got == set(np.nonzero(r < radius[i])[0].tolist())
        assert i in got


def test_symmetric_matches_brute_force():
    pos, h = _particles(seed=4)
    tree = build_tree(pos, np.ones(len(h)), h, leaf_size=10)
    active = np.arange(1, len(h), 2)
    rows = _rows(*symmetric_neighbours(tree, pos, h, active))
    n_extra = 0
    for i, got in zip(active, rows, strict=True):
        r = np.linalg.norm(pos - pos[i], axis=1)
        want = set(np.nonzero(r < 2.0 * np.maximum(h, h[i]))[0].tolist())
        assert got == want
        n_extra += len(want - set(np.nonzero(r < 2.0 * h[i])[0].tolist()))
    assert n_extra > 0  # the test exercises pairs found only through h_j


def test_all_particles_by_default():
    pos, h = _particles(n=500)
    tree = build_tree(pos, np.ones(len(h)), h)
    start, count, nbr = gather_neighbours(tree, pos, 2.0 * h)
    assert start.shape == (500,) and count.sum() == nbr.size
    assert np.all(start[1:] == np.cumsum(count)[:-1])


def test_lists_are_exact_when_every_chunk_buffer_grows():
    """Chunks that start with one slot per target grow their buffers (by doubling)
    many times, and one row holds every particle; the lists are still exact and
    in the order of ``active``."""
    from sph import neighbour_kernels as nk
    from sph.gravity import target_groups

    pos, h = _particles(n=6000, seed=5)
    h[17] = 50.0  # its search radius holds every particle
    tree = build_tree(pos, np.ones(len(h)), h, leaf_size=6)
    active = np.union1d(np.arange(0, len(h), 7), [17])
    _, group_ptr, targets, by_slot = target_groups(tree, active, 16, return_order=True)
    for symmetric, want_of in ((False, lambda r, i: r < 2.0 * h[i]),
                               (True, lambda r, i: r < 2.0 * np.maximum(h, h[i]))):
        start, count, nbr = nk.grouped_neighbour_lists(
            group_ptr, targets, by_slot, pos, 2.0 * h, symmetric,
            tree._replace(size=float(tree.size)), 2, 1)
        assert np.all(start[1:] == np.cumsum(count)[:-1])
        rows = _rows(start, count, nbr)
        for i, got in zip(active, rows, strict=True):
            r = np.linalg.norm(pos - pos[i], axis=1)
            assert got == set(np.nonzero(want_of(r, i))[0].tolist())
        assert len(rows[int(np.searchsorted(active, 17))]) == len(h)
