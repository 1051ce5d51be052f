"""Numba kernels for neighbour search on the octree of ``sph.tree``.

Targets are grouped (topmost tree nodes with few particles); each group walks
the tree once, collecting the leaves whose particle bounding box comes closer
to the group's box than the largest search radius, and each member then tests
the particles of those leaves.  Two passes (count, then fill) give
compressed-row (CSR) lists without locks.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def _box_box_distance2(alo, ahi, lo, hi, k):
    """Squared distance between box ``[alo, ahi]`` and the bounding box of node ``k``."""
    d2 = 0.0
    for a in range(3):
        gap = max(lo[k, a] - ahi[a], alo[a] - hi[k, a], 0.0)
        d2 += gap * gap
    return d2


@njit(cache=True, inline="always")
def _group_candidates(a0, a1, targets, pos, radius, symmetric, next_node, is_leaf, lo, hi, hmax,
                      leaves):
    """Leaves that may hold a neighbour of any target in ``targets[a0:a1]``.

    One walk for the group: a node is skipped when its box is at least
    ``max(r_group, 2 hmax_node)`` (symmetric) or ``r_group`` (gather) from the
    group's box, ``r_group`` the largest search radius of the members.
    Returns the number of leaves written to ``leaves``.
    """
    glo = np.empty(3)
    ghi = np.empty(3)
    rg = 0.0
    for a in range(3):
        glo[a] = pos[targets[a0], a]
        ghi[a] = glo[a]
    for t in range(a0, a1):
        i = targets[t]
        rg = max(rg, radius[i])
        for a in range(3):
            glo[a] = min(glo[a], pos[i, a])
            ghi[a] = max(ghi[a], pos[i, a])
    n = 0
    k = 0
    while k >= 0:
        reach = max(rg, 2.0 * hmax[k]) if symmetric else rg
        if _box_box_distance2(glo, ghi, lo, hi, k) >= reach * reach:
            k = next_node[k]
        elif is_leaf[k]:
            leaves[n] = k
            n += 1
            k = next_node[k]
        else:
            k += 1
    return n


@njit(cache=True)
def _gather_candidates(leaves, n_leaves, start, count, src_pos, src_h, order, symmetric):
    """Particles of the candidate leaves in contiguous rows.

    Returns
    -------
    rows : (4, n) float64
        x, y, z and the source reach ``2 h_j`` (0 in gather mode).
    idx : (n,) int64
        Particle index (numbering of ``build_tree``) of each column.
    """
    n = 0
    for c in range(n_leaves):
        n += count[leaves[c]]
    rows = np.empty((4, n))
    idx = np.empty(n, dtype=np.int64)
    w = 0
    for c in range(n_leaves):
        k = leaves[c]
        for jj in range(start[k], start[k] + count[k]):
            rows[0, w] = src_pos[jj, 0]
            rows[1, w] = src_pos[jj, 1]
            rows[2, w] = src_pos[jj, 2]
            rows[3, w] = 2.0 * src_h[jj] if symmetric else 0.0
            idx[w] = order[jj]
            w += 1
    return rows, idx


@njit(cache=True, inline="always")
def _count_within(xi, yi, zi, ri, x, y, z, reach):
    """Number of columns with ``|x_i - x_j| < max(r_i, reach_j)`` (branch-free, vectorises)."""
    n = 0
    for c in range(x.shape[0]):
        rx = xi - x[c]
        ry = yi - y[c]
        rz = zi - z[c]
        lim = max(ri, reach[c])
        n += rx * rx + ry * ry + rz * rz < lim * lim
    return n


@njit(cache=True, inline="always")
def _fill_within(xi, yi, zi, ri, x, y, z, reach, idx, out, offset, n_row, buf):
    """Write the ``n_row`` columns counted by :func:`_count_within` to ``out[offset:]``.

    Branch-free: every candidate is stored at the next free slot of ``buf``
    (length >= candidates; the slot never passes the candidate's own index) and the
    slot advances only for a neighbour, so
    the ~80% of candidates that fail cost no mispredicted branch; the row is
    then copied out.
    """
    n = 0
    for c in range(x.shape[0]):
        rx = xi - x[c]
        ry = yi - y[c]
        rz = zi - z[c]
        lim = max(ri, reach[c])
        buf[n] = idx[c]
        n += rx * rx + ry * ry + rz * rz < lim * lim
    n = min(n, n_row)  # the same test as the count; never write past the row
    out[offset:offset + n] = buf[:n]
    return n


#: Candidate leaves per group kept from the count pass for the fill pass (a group with
#: more walks the tree again).
LEAF_CAPACITY = 192


@njit(cache=True, parallel=True)
def grouped_neighbour_lists(group_ptr, targets, row_of, pos, radius, symmetric, tree):
    """CSR neighbour lists with one tree walk per target group.

    Parameters
    ----------
    group_ptr : (G + 1,) int64
        Group ``g`` holds ``targets[group_ptr[g]:group_ptr[g + 1]]``.
    targets : (M,) int64
        Target particle indices, grouped.
    row_of : (M,) int64
        Output row of each entry of ``targets`` (its position in ``active``).
    radius : (N,)
        Search radius: the gather radius, or ``2 h`` in symmetric mode.
    symmetric : bool
        Accept ``|r_ij| < max(radius_i, 2 h_j)`` instead of ``< radius_i``.
    tree : sph.tree.Tree
        The octree (sources: its sorted positions and h).

    Returns
    -------
    row_start, row_count : (M,) int64
        Row ``r`` is ``nbr[row_start[r]:row_start[r] + row_count[r]]``.
    nbr : (sum(row_count),) int64
        Neighbour indices in the particle numbering of ``build_tree``.
    """
    src_pos, src_h, order = tree.pos, tree.h, tree.order
    start, count, next_node, is_leaf = tree.start, tree.count, tree.next_node, tree.is_leaf
    lo, hi, hmax = tree.lo, tree.hi, tree.hmax
    m = targets.shape[0]
    n_nodes = start.shape[0]
    row_count = np.zeros(m, dtype=np.int64)
    n_groups = group_ptr.shape[0] - 1
    # the candidate leaves of each group found by the count pass, reused by the fill pass
    kept = np.empty((n_groups, LEAF_CAPACITY), dtype=np.int64)
    n_kept = np.empty(n_groups, dtype=np.int64)
    # two passes (count, then fill at the prefix-sum offsets); each group gathers
    # its candidate particles into contiguous rows shared by its members
    for g in prange(n_groups):
        leaves = np.empty(n_nodes, dtype=np.int64)
        nl = _group_candidates(group_ptr[g], group_ptr[g + 1], targets, pos, radius, symmetric,
                               next_node, is_leaf, lo, hi, hmax, leaves)
        n_kept[g] = nl
        if nl <= LEAF_CAPACITY:
            kept[g, :nl] = leaves[:nl]
        rows, _ = _gather_candidates(leaves, nl, start, count, src_pos, src_h, order, symmetric)
        for t in range(group_ptr[g], group_ptr[g + 1]):
            i = targets[t]
            row_count[row_of[t]] = _count_within(pos[i, 0], pos[i, 1], pos[i, 2], radius[i],
                                                 rows[0], rows[1], rows[2], rows[3])
    row_start = np.zeros(m, dtype=np.int64)
    total = 0
    for t in range(m):
        row_start[t] = total
        total += row_count[t]
    nbr = np.empty(total, dtype=np.int64)
    for g in prange(n_groups):
        nl = n_kept[g]
        if nl <= LEAF_CAPACITY:
            leaves = kept[g]
        else:
            leaves = np.empty(n_nodes, dtype=np.int64)
            nl = _group_candidates(group_ptr[g], group_ptr[g + 1], targets, pos, radius,
                                   symmetric, next_node, is_leaf, lo, hi, hmax, leaves)
        rows, idx = _gather_candidates(leaves, nl, start, count, src_pos, src_h, order,
                                       symmetric)
        buf = np.empty(idx.shape[0], dtype=np.int64)
        for t in range(group_ptr[g], group_ptr[g + 1]):
            i = targets[t]
            r = row_of[t]
            _fill_within(pos[i, 0], pos[i, 1], pos[i, 2], radius[i], rows[0], rows[1], rows[2],
                         rows[3], idx, nbr, row_start[r], row_count[r], buf)
    return row_start, row_count, nbr
