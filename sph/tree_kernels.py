"""Numba kernels that build the octree: Morton keys, node layout, node moments.

The tree is stored in depth-first (pre-order) layout: the first child of an
internal node ``k`` is node ``k + 1`` and ``next_node[k]`` is the node that
follows ``k``'s whole subtree (``-1`` after the last).  A walk therefore needs
no stack: open a node by going to ``k + 1``, skip it by going to
``next_node[k]``.  Every node owns the contiguous range
``[start[k], start[k] + count[k])`` of the Morton-sorted particles.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

#: Bits of the Morton key per axis (3 x 21 = 63 bits fit an int64).
KEY_BITS = 21


@njit(cache=True, inline="always")
def _spread_bits(v):
    """Insert two zero bits between each of the low 21 bits of ``v`` (int64)."""
    v &= 0x1FFFFF
    v = (v | (v << 32)) & 0x1F00000000FFFF
    v = (v | (v << 16)) & 0x1F0000FF0000FF
    v = (v | (v << 8)) & 0x100F00F00F00F00F
    v = (v | (v << 4)) & 0x10C30C30C30C30C3
    v = (v | (v << 2)) & 0x1249249249249249
    return v


@njit(cache=True, parallel=True)
def morton_keys(pos, origin, size):
    """Morton (Z-order) keys of positions in the cube ``origin + [0, size)^3``.

    Parameters
    ----------
    pos : (N, 3) float64
    origin : (3,) float64
        Lower corner of the root cube.
    size : float
        Side of the root cube (same units as ``pos``).

    Returns
    -------
    (N,) int64
        Keys with bit ``3 l + 2`` from x, ``3 l + 1`` from y, ``3 l`` from z of
        level-``(20 - l)`` cell coordinates.
    """
    n = pos.shape[0]
    keys = np.empty(n, dtype=np.int64)
    scale = (1 << KEY_BITS) / size
    top = (1 << KEY_BITS) - 1
    for i in prange(n):
        c = np.empty(3, dtype=np.int64)
        for a in range(3):
            v = int((pos[i, a] - origin[a]) * scale)
            c[a] = min(max(v, 0), top)
        keys[i] = (_spread_bits(c[0]) << 2) | (_spread_bits(c[1]) << 1) | _spread_bits(c[2])
    return keys


@njit(cache=True)
def _lower_bound(keys, lo, hi, value):
    """First index in ``keys[lo:hi]`` (sorted) whose key is >= ``value``."""
    while lo < hi:
        mid = (lo + hi) >> 1
        if keys[mid] < value:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def build_layout(keys, leaf_size):
    """Depth-first node layout from sorted Morton keys.

    Parameters
    ----------
    keys : (N,) int64, sorted ascending
    leaf_size : int
        A node with at most this many particles (or at the deepest level) is a leaf.

    Returns
    -------
    start, count, level, next_node, is_leaf : arrays of length n_nodes
    """
    n = keys.shape[0]
    cap = max(16, 4 * (n // max(leaf_size, 1)) + 16)
    start = np.empty(cap, dtype=np.int64)
    count = np.empty(cap, dtype=np.int64)
    level = np.empty(cap, dtype=np.int64)
    parent = np.empty(cap, dtype=np.int64)
    is_leaf = np.empty(cap, dtype=np.bool_)
    # stack of pending ranges; children are pushed in reverse so they pop in order
    stack_s = np.empty(8 * (KEY_BITS + 2), dtype=np.int64)
    stack_e = np.empty(8 * (KEY_BITS + 2), dtype=np.int64)
    stack_l = np.empty(8 * (KEY_BITS + 2), dtype=np.int64)
    stack_p = np.empty(8 * (KEY_BITS + 2), dtype=np.int64)
    top = 0
    stack_s[0] = 0
    stack_e[0] = n
    stack_l[0] = 0
    stack_p[0] = -1
    top = 1
    n_nodes = 0
    bounds = np.empty(9, dtype=np.int64)
    while top > 0:
        top -= 1
        s = stack_s[top]
        e = stack_e[top]
        lev = stack_l[top]
        if n_nodes == cap:
            cap *= 2
            start = _grow(start, cap)
            count = _grow(count, cap)
            level = _grow(level, cap)
            parent = _grow(parent, cap)
            is_leaf = _grow(is_leaf, cap)
        k = n_nodes
        n_nodes += 1
        start[k] = s
        count[k] = e - s
        level[k] = lev
        parent[k] = stack_p[top]
        leaf = (e - s) <= leaf_size or lev >= KEY_BITS
        is_leaf[k] = leaf
        if leaf:
            continue
        shift = 3 * (KEY_BITS - 1 - lev)
        prefix = (keys[s] >> (shift + 3)) << (shift + 3)
        bounds[0] = s
        for c in range(1, 8):
            bounds[c] = _lower_bound(keys, bounds[c - 1], e, prefix + (c << shift))
        bounds[8] = e
        for c in range(7, -1, -1):
            if bounds[c + 1] > bounds[c]:
                stack_s[top] = bounds[c]
                stack_e[top] = bounds[c + 1]
                stack_l[top] = lev + 1
                stack_p[top] = k
                top += 1
    # skip pointers from subtree sizes (children follow parents in pre-order)
    size = np.ones(n_nodes, dtype=np.int64)
    for k in range(n_nodes - 1, 0, -1):
        size[parent[k]] += size[k]
    next_node = np.empty(n_nodes, dtype=np.int64)
    for k in range(n_nodes):
        nxt = k + size[k]
        next_node[k] = nxt if nxt < n_nodes else -1
    return (start[:n_nodes].copy(), count[:n_nodes].copy(), level[:n_nodes].copy(),
            next_node, is_leaf[:n_nodes].copy())


@njit(cache=True)
def _grow(a, cap):
    """Copy of ``a`` enlarged to ``cap`` entries."""
    b = np.empty(cap, dtype=a.dtype)
    b[: a.shape[0]] = a
    return b


@njit(cache=True, inline="always")
def _particle_sums(pos, mass, h, s, e):
    """Mass, centre of mass, largest h and bounding box of particles s..e-1.

    Returns (m, cx, cy, cz, hmax, lx, ly, lz, ux, uy, uz); a massless set gets the
    centre of its bounding box.
    """
    mk = 0.0
    cx = 0.0
    cy = 0.0
    cz = 0.0
    hk = 0.0
    lx, ly, lz = pos[s, 0], pos[s, 1], pos[s, 2]
    ux, uy, uz = lx, ly, lz
    for j in range(s, e):
        mj = mass[j]
        x, y, z = pos[j, 0], pos[j, 1], pos[j, 2]
        mk += mj
        cx += mj * x
        cy += mj * y
        cz += mj * z
        hk = max(hk, h[j])
        lx = min(lx, x)
        ly = min(ly, y)
        lz = min(lz, z)
        ux = max(ux, x)
        uy = max(uy, y)
        uz = max(uz, z)
    if mk > 0.0:
        cx /= mk
        cy /= mk
        cz /= mk
    else:  # massless particles only: use the geometric centre
        cx = 0.5 * (lx + ux)
        cy = 0.5 * (ly + uy)
        cz = 0.5 * (lz + uz)
    return mk, cx, cy, cz, hk, lx, ly, lz, ux, uy, uz


@njit(cache=True, inline="always")
def _particle_quadrupole(pos, mass, s, e, cx, cy, cz, q):
    """Second moments of particles s..e-1 about (cx, cy, cz) into q (6,) (xx, yy, zz,
    xy, xz, yz); returns the largest squared distance from that centre."""
    qxx = qyy = qzz = qxy = qxz = qyz = 0.0
    b2 = 0.0
    for j in range(s, e):
        mj = mass[j]
        dx = pos[j, 0] - cx
        dy = pos[j, 1] - cy
        dz = pos[j, 2] - cz
        qxx += mj * dx * dx
        qyy += mj * dy * dy
        qzz += mj * dz * dz
        qxy += mj * dx * dy
        qxz += mj * dx * dz
        qyz += mj * dy * dz
        b2 = max(b2, dx * dx + dy * dy + dz * dz)
    q[0] = qxx
    q[1] = qyy
    q[2] = qzz
    q[3] = qxy
    q[4] = qxz
    q[5] = qyz
    return b2


@njit(cache=True, parallel=True)
def node_moments(pos, mass, h, start, count, level, origin, size):
    """Mass, centre of mass, second moments, extent and max h of every node.

    Parameters
    ----------
    pos : (N, 3) float64, Morton-sorted
    mass, h : (N,) float64, Morton-sorted
    start, count : (n_nodes,) int64

    Returns
    -------
    m : (n_nodes,)
        Node mass.
    com : (n_nodes, 3)
        Centre of mass.
    quad : (n_nodes, 6)
        Second moments about the centre of mass ``sum m y_a y_b`` in the order
        xx, yy, zz, xy, xz, yz (not trace-free: the softened Plummer expansion
        needs the trace).
    bmax : (n_nodes,)
        Largest distance from the centre of mass to a member particle.
    lo, hi : (n_nodes, 3)
        Bounding box of the member particles.
    hmax : (n_nodes,)
        Largest smoothing length of a member.
    cell : (n_nodes,)
        Side of the node's octree cube, ``size / 2^level``.
    delta : (n_nodes,)
        Distance from the centre of mass to the centre of the node's cube.
    """
    nn = start.shape[0]
    m = np.zeros(nn)
    com = np.zeros((nn, 3))
    quad = np.zeros((nn, 6))
    bmax = np.zeros(nn)
    lo = np.zeros((nn, 3))
    hi = np.zeros((nn, 3))
    hmax = np.zeros(nn)
    cell = np.zeros(nn)
    delta = np.zeros(nn)
    scale = (1 << KEY_BITS) / size
    top = (1 << KEY_BITS) - 1
    for k in prange(nn):
        s = start[k]
        e = s + count[k]
        mk, cx, cy, cz, hk, lx, ly, lz, ux, uy, uz = _particle_sums(pos, mass, h, s, e)
        b2 = _particle_quadrupole(pos, mass, s, e, cx, cy, cz, quad[k])
        m[k] = mk
        com[k, 0] = cx
        com[k, 1] = cy
        com[k, 2] = cz
        bmax[k] = np.sqrt(b2)
        lo[k, 0] = lx
        lo[k, 1] = ly
        lo[k, 2] = lz
        hi[k, 0] = ux
        hi[k, 1] = uy
        hi[k, 2] = uz
        hmax[k] = hk
        # the cube of a node from the integer coordinates of any member (as in the keys)
        shift = KEY_BITS - level[k]
        side = size / (1 << level[k])
        d2 = 0.0
        for a in range(3):
            ic = min(max(int((pos[s, a] - origin[a]) * scale), 0), top) >> shift
            centre = origin[a] + (ic + 0.5) * side
            d2 += (com[k, a] - centre) ** 2
        cell[k] = side
        delta[k] = np.sqrt(d2)
    return m, com, quad, bmax, lo, hi, hmax, cell, delta


@njit(cache=True, parallel=True)
def gather_rows(src, order):
    """``src[order]`` for a 2-D float array, in parallel."""
    n = order.shape[0]
    out = np.empty((n, src.shape[1]))
    for i in prange(n):
        for a in range(src.shape[1]):
            out[i, a] = src[order[i], a]
    return out


@njit(cache=True)
def refit_moments(pos, mass, h, start, count, next_node, is_leaf, level, origin, size):
    """Node data of an existing layout for moved particles, bottom-up in O(N).

    Leaves are summed over their particles as in :func:`node_moments`; an
    internal node combines its children (mass, centre of mass, bounding box,
    hmax exactly; second moments by the parallel-axis theorem).  ``bmax`` of an
    internal node is the bound ``max_c (|com_c - com| + bmax_c)`` over its
    children (at least the exact value, so acceptance stays safe).  Nodes are
    visited in reverse depth-first order, children before parents.

    Returns
    -------
    m, com, quad, bmax, lo, hi, hmax, cell, delta : as :func:`node_moments`
    """
    nn = start.shape[0]
    m = np.zeros(nn)
    com = np.zeros((nn, 3))
    quad = np.zeros((nn, 6))
    bmax = np.zeros(nn)
    lo = np.zeros((nn, 3))
    hi = np.zeros((nn, 3))
    hmax = np.zeros(nn)
    cell = np.zeros(nn)
    delta = np.zeros(nn)
    scale = (1 << KEY_BITS) / size
    top = (1 << KEY_BITS) - 1
    for k in range(nn - 1, -1, -1):
        s = start[k]
        if is_leaf[k]:
            mk, c0, c1, c2, hk, lx, ly, lz, ux, uy, uz = _particle_sums(pos, mass, h, s,
                                                                        s + count[k])
            lo[k, 0], lo[k, 1], lo[k, 2] = lx, ly, lz
            hi[k, 0], hi[k, 1], hi[k, 2] = ux, uy, uz
        else:
            end = next_node[k]
            mk = 0.0
            c0 = 0.0
            c1 = 0.0
            c2 = 0.0
            hk = 0.0
            c = k + 1
            for a in range(3):
                lo[k, a] = lo[c, a]
                hi[k, a] = hi[c, a]
            while c >= 0 and c != end:
                mc = m[c]
                mk += mc
                c0 += mc * com[c, 0]
                c1 += mc * com[c, 1]
                c2 += mc * com[c, 2]
                hk = max(hk, hmax[c])
                for a in range(3):
                    lo[k, a] = min(lo[k, a], lo[c, a])
                    hi[k, a] = max(hi[k, a], hi[c, a])
                c = next_node[c]
            if mk > 0.0:
                c0 /= mk
                c1 /= mk
                c2 /= mk
            else:  # massless children only: use the geometric centre
                c0 = 0.5 * (lo[k, 0] + hi[k, 0])
                c1 = 0.5 * (lo[k, 1] + hi[k, 1])
                c2 = 0.5 * (lo[k, 2] + hi[k, 2])
        com[k, 0] = c0
        com[k, 1] = c1
        com[k, 2] = c2
        m[k] = mk
        hmax[k] = hk
        b = 0.0
        if is_leaf[k]:
            b = np.sqrt(_particle_quadrupole(pos, mass, s, s + count[k], c0, c1, c2, quad[k]))
        else:
            end = next_node[k]
            c = k + 1
            while c >= 0 and c != end:
                mc = m[c]
                dx = com[c, 0] - c0
                dy = com[c, 1] - c1
                dz = com[c, 2] - c2
                quad[k, 0] += quad[c, 0] + mc * dx * dx
                quad[k, 1] += quad[c, 1] + mc * dy * dy
                quad[k, 2] += quad[c, 2] + mc * dz * dz
                quad[k, 3] += quad[c, 3] + mc * dx * dy
                quad[k, 4] += quad[c, 4] + mc * dx * dz
                quad[k, 5] += quad[c, 5] + mc * dy * dz
                b = max(b, np.sqrt(dx * dx + dy * dy + dz * dz) + bmax[c])
                c = next_node[c]
        bmax[k] = b
        # the cube of the node from its first member's integer coordinates; a node whose
        # members left that cube is given the side of its bounding box
        shift = KEY_BITS - level[k]
        side = size / (1 << level[k])
        d2 = 0.0
        ext = 0.0
        for a in range(3):
            ic = min(max(int((pos[s, a] - origin[a]) * scale), 0), top) >> shift
            centre = origin[a] + (ic + 0.5) * side
            d2 += (com[k, a] - centre) ** 2
            ext = max(ext, hi[k, a] - lo[k, a])
        cell[k] = max(side, ext)
        delta[k] = np.sqrt(d2)
    return m, com, quad, bmax, lo, hi, hmax, cell, delta
