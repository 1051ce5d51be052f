"""Numba kernels for neighbour search on the octree of ``sph.tree``.

Targets are grouped (topmost tree nodes with few targets); each group walks
the tree once, collecting the leaves whose particle bounding box comes closer
to the group's box than the largest search radius, and each member then tests
the particles of those leaves.  Consecutive groups form chunks, one per task of
the parallel loop; a chunk writes its rows in one pass into a buffer of its own,
and the rows are then copied into compressed-row (CSR) lists.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange
from numba.typed import List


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
def _append_within(xi, yi, zi, ri, x, y, z, reach, idx, buf, w):
    """Append the candidates with ``|x_i - x_j| < max(r_i, reach_j)`` to ``buf[w:]``.

    Branch-free: every candidate is written at the next free slot and the slot
    advances only for a neighbour, so the ~80% of candidates that fail cost no
    mispredicted branch.  ``buf`` needs ``w + len(idx)`` slots.  Returns the count.
    """
    n = 0
    for c in range(x.shape[0]):
        rx = xi - x[c]
        ry = yi - y[c]
        rz = zi - z[c]
        lim = max(ri, reach[c])
        buf[w + n] = idx[c]
        n += rx * rx + ry * ry + rz * rz < lim * lim
    return n


#: Initial slots per target of a chunk's neighbour buffer (it doubles when full); twice
#: the ~100 columns of a padded symmetric row at 50 neighbours.
SLOTS_PER_TARGET = 200

#: Chunks of groups per thread: each chunk fills its own buffer in one pass.
CHUNKS_PER_THREAD = 8


@njit(cache=True)
def _chunk_lists(g0, g1, group_ptr, targets, row_of, pos, radius, symmetric, tree,
                 row_count, local_start, first_slots):
    """Neighbour rows of the targets of groups ``g0:g1`` in one buffer (one pass).

    Fills ``row_count[row_of[t]]`` and ``local_start[t]`` (offset of target ``t``'s
    row in the returned buffer) for the chunk's targets; returns the buffer.
    """
    src_pos, src_h, order = tree.pos, tree.h, tree.order
    start, count, next_node, is_leaf = tree.start, tree.count, tree.next_node, tree.is_leaf
    lo, hi, hmax = tree.lo, tree.hi, tree.hmax
    leaves = np.empty(start.shape[0], dtype=np.int64)
    buf = np.empty(max(first_slots, 1), dtype=np.int64)
    w = 0
    for g in range(g0, g1):
        nl = _group_candidates(group_ptr[g], group_ptr[g + 1], targets, pos, radius, symmetric,
                               next_node, is_leaf, lo, hi, hmax, leaves)
        rows, idx = _gather_candidates(leaves, nl, start, count, src_pos, src_h, order, symmetric)
        for t in range(group_ptr[g], group_ptr[g + 1]):
            if w + idx.shape[0] > buf.shape[0]:
                grown = np.empty(max(2 * buf.shape[0], w + idx.shape[0]), dtype=np.int64)
                grown[:w] = buf[:w]
                buf = grown
            i = targets[t]
            n = _append_within(pos[i, 0], pos[i, 1], pos[i, 2], radius[i], rows[0], rows[1],
                               rows[2], rows[3], idx, buf, w)
            row_count[row_of[t]] = n
            local_start[t] = w
            w += n
    return buf


@njit(cache=True, parallel=True)
def grouped_neighbour_lists(group_ptr, targets, row_of, pos, radius, symmetric, tree, n_threads,
                            slots_per_target=SLOTS_PER_TARGET):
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
    n_threads : int
        Threads of the call (``numba.get_num_threads()``); sets the number of chunks.
    slots_per_target : int
        First size of a chunk's buffer per target (it grows by doubling).

    Returns
    -------
    row_start, row_count : (M,) int64
        Row ``r`` is ``nbr[row_start[r]:row_start[r] + row_count[r]]``; rows follow
        each other in order.
    nbr : (sum(row_count),) int64
        Neighbour indices in the particle numbering of ``build_tree``.
    """
    m = targets.shape[0]
    n_groups = group_ptr.shape[0] - 1
    row_count = np.zeros(m, dtype=np.int64)
    local_start = np.zeros(m, dtype=np.int64)
    # chunks of consecutive groups with about equal numbers of targets; each is
    # filled in one pass into its own growing buffer, then copied to its rows
    n_chunks = min(n_groups, CHUNKS_PER_THREAD * n_threads)
    chunk_g = np.empty(n_chunks + 1, dtype=np.int64)
    for c in range(n_chunks + 1):
        chunk_g[c] = np.searchsorted(group_ptr, (c * m) // max(n_chunks, 1))
    chunk_g[n_chunks] = n_groups
    bufs = List()
    for _ in range(n_chunks):
        bufs.append(np.empty(0, dtype=np.int64))
    for c in prange(n_chunks):
        g0, g1 = chunk_g[c], chunk_g[c + 1]
        slots = slots_per_target * (group_ptr[g1] - group_ptr[g0])
        bufs[np.int64(c)] = _chunk_lists(g0, g1, group_ptr, targets, row_of, pos, radius, symmetric,
                               tree, row_count, local_start, slots)
    row_start = np.zeros(m, dtype=np.int64)
    total = 0
    for r in range(m):
        row_start[r] = total
        total += row_count[r]
    nbr = np.empty(total, dtype=np.int64)
    for c in prange(n_chunks):
        buf = bufs[np.int64(c)]
        for t in range(group_ptr[chunk_g[c]], group_ptr[chunk_g[c + 1]]):
            r = row_of[t]
            a = local_start[t]
            nbr[row_start[r]:row_start[r] + row_count[r]] = buf[a:a + row_count[r]]
    return row_start, row_count, nbr
