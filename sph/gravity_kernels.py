"""Numba kernels for softened self-gravity: tree walk and direct summation.

Conventions as in ``sph.softening``: a source of mass m adds ``-G m F r_vec``
to the acceleration and ``-G m phi`` to the potential of a target, with
``r_vec = x_target - x_source``.

Every sum of the tree walk (multipoles, unsoftened and softened pairs) is in
single precision: a group's sources are shifted to its centre and scaled by
its cube side (lengths, softening lengths) and the root mass, so every value is
of order one and far from the float32 range limits; LLVM then evaluates
``1/sqrt`` with the packed reciprocal square root estimate and one Newton step
and eight lanes per vector, twice the double-precision rate.  The relative
error per term is ~1e-7 (~3e-7 for the kernel polynomials near q = 1, where
their terms cancel), far below the multipole truncation error (~1e-4); the sums
per target are converted to double before they are scaled back and added.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit, prange

from .softening import (
    FORM_KERNEL_FIXED,
    FORM_KERNEL_H,
    FORM_PLUMMER,
    KERNEL_SUPPORT,
    kernel_force_potential_select32,
    pair_force,
    pair_potential,
)


class GravityLaw(NamedTuple):
    """The pair law of a walk: softening form code (``sph.softening``), fixed softening
    length (units of the positions; unused for eps = h) and G."""

    form: int
    eps_fixed: float
    G: float


@njit(cache=True, inline="always")
def _multipole(dx, dy, dz, soft2, m, qxx, qyy, qzz, qxy, qxz, qyz):
    """Monopole + quadrupole field of a node at offset ``d = x - com`` (float32).

    The expansion of ``phi(|x - y|)`` about the centre of mass to second order
    is ``m phi0 + 1/2 [f1 tr(I) + f2 d.I.d]`` with ``I`` the second moments (``q..``)
    and ``f1 = phi'/s``, ``f2 = f1'/s``, ``f3 = f2'/s``.  For ``phi = 1/s`` with
    ``s^2 = d^2 + soft2`` (Newtonian for ``soft2 = 0``, Plummer otherwise) these
    are ``-1/s^3, 3/s^5, -15/s^7``, so one code path serves both.  Every
    argument is float32 in the group's scaled units (module docstring).

    Returns
    -------
    gx, gy, gz, phi
        ``grad phi`` and ``phi`` (multiply by G for acceleration, by -G for the
        potential).
    """
    s2 = dx * dx + dy * dy + dz * dz + soft2
    inv_s = s2 ** np.float32(-0.5)  # the power form vectorises (packed rsqrt estimate)
    inv_s2 = inv_s * inv_s
    f1 = -inv_s * inv_s2
    f2 = np.float32(-3.0) * f1 * inv_s2
    f3 = np.float32(-5.0) * f2 * inv_s2
    tr = qxx + qyy + qzz
    ix = qxx * dx + qxy * dy + qxz * dz
    iy = qxy * dx + qyy * dy + qyz * dz
    iz = qxz * dx + qyz * dy + qzz * dz
    dqd = dx * ix + dy * iy + dz * iz
    half = np.float32(0.5)
    radial = m * f1 + half * f2 * tr + half * f3 * dqd
    gx = radial * dx + f2 * ix
    gy = radial * dy + f2 * iy
    gz = radial * dz + f2 * iz
    phi = m * inv_s + half * (f1 * tr + f2 * dqd)
    return gx, gy, gz, phi


@njit(cache=True)
def group_nodes(slots, start, count, next_node, is_leaf, group_size):
    """Target groups: the topmost nodes holding at most ``group_size`` of the targets.

    ``slots`` are the targets' positions in the tree's sorted order, ascending.  A
    node's targets are counted by bisection of ``slots`` over its slot range, so
    groups follow the active particles: where few are active they share a larger
    node (one walk for more targets), where all are active the groups are the
    topmost nodes with at most ``group_size`` particles.  Nodes without targets
    are skipped; leaves with more targets (coincident particles) are groups too.

    Returns
    -------
    nodes : (G,) int64
        Group nodes in increasing slot order (they do not overlap).
    group_ptr : (G + 1,) int64
        Group ``g`` holds ``slots[group_ptr[g]:group_ptr[g + 1]]``.
    """
    out = np.empty(count.shape[0], dtype=np.int64)
    ptr = np.empty(count.shape[0] + 1, dtype=np.int64)
    n = 0
    k = 0
    while k >= 0:
        a = np.searchsorted(slots, start[k])
        b = np.searchsorted(slots, start[k] + count[k])
        if b == a:
            k = next_node[k]
        elif b - a <= group_size or is_leaf[k]:
            out[n] = k
            ptr[n] = a
            n += 1
            k = next_node[k]
        else:
            k += 1
    ptr[n] = slots.shape[0]
    return out[:n].copy(), ptr[:n + 1].copy()


@njit(cache=True, inline="always")
def _box_distance2(x, y, z, lo, hi):
    """Squared distance from a point to an axis-aligned box (0 inside)."""
    d2 = 0.0
    for a, v in ((0, x), (1, y), (2, z)):
        if v < lo[a]:
            d2 += (lo[a] - v) ** 2
        elif v > hi[a]:
            d2 += (v - hi[a]) ** 2
    return d2


@njit(cache=True, inline="always")
def _box_box_distance2(alo, ahi, blo, bhi, k):
    """Squared distance between box ``[alo, ahi]`` and the box of node ``k`` in ``blo, bhi``."""
    d2 = 0.0
    for a in range(3):
        gap = max(blo[k, a] - ahi[a], alo[a] - bhi[k, a], 0.0)
        d2 += gap * gap
    return d2


@njit(cache=True)
def _interaction_lists(glo, ghi, g_hmax, next_node, is_leaf, com, bmax, r_open, hmax, lo, hi,
                       form, eps_fixed, mlist, slist, nlist):
    """Walk the tree once for a target group with bounding box ``[glo, ghi]``.

    A node is accepted as a multipole for the whole group when, with ``d`` the
    distance from its centre of mass to the group box, ``d >= r_open`` (the
    opening radius of the node, ``sph.gravity.opening_radius``) and,
    for the kernel forms, ``d >= bmax + 2 eps`` (``eps = eps_fixed`` or
    ``max(g_hmax, hmax_node)`` for ``eps = h``).  A rejected leaf goes to the
    Newtonian list ``nlist`` when its particles' box lies at least ``2 eps``
    from the group box (kernel forms only; every pair is then unsoftened),
    otherwise to the softened list ``slist``.

    Returns
    -------
    nm, ns, nn : int
        Entries written to ``mlist``, ``slist``, ``nlist``.
    """
    nm = 0
    ns = 0
    nn = 0
    k = 0
    kernel = form != FORM_PLUMMER
    while k >= 0:
        d2 = _box_distance2(com[k, 0], com[k, 1], com[k, 2], glo, ghi)
        b = bmax[k]
        accept = d2 >= r_open[k] * r_open[k]
        reach2 = 0.0
        if kernel:
            eps = eps_fixed if form == FORM_KERNEL_FIXED else max(g_hmax, hmax[k])
            reach2 = (KERNEL_SUPPORT * eps) ** 2
            if accept:
                accept = d2 >= (b + KERNEL_SUPPORT * eps) ** 2
        if accept:
            mlist[nm] = k
            nm += 1
            k = next_node[k]
        elif is_leaf[k]:
            if kernel and _box_box_distance2(glo, ghi, lo, hi, k) >= reach2:
                nlist[nn] = k
                nn += 1
            else:
                slist[ns] = k
                ns += 1
            k = next_node[k]
        else:
            k += 1
    return nm, ns, nn


@njit(cache=True, inline="always")
def _sum_multipoles(xi, yi, zi, soft2, cx, cy, cz, m, qxx, qyy, qzz, qxy, qxz, qyz):
    """Sum of :func:`_multipole` over nodes held in contiguous float32 1-D arrays."""
    ax = np.float32(0.0)
    ay = np.float32(0.0)
    az = np.float32(0.0)
    phi = np.float32(0.0)
    for c in range(cx.shape[0]):
        gx, gy, gz, p = _multipole(xi - cx[c], yi - cy[c], zi - cz[c], soft2, m[c], qxx[c],
                                   qyy[c], qzz[c], qxy[c], qxz[c], qyz[c])
        ax += gx
        ay += gy
        az += gz
        phi += p
    return ax, ay, az, phi


@njit(cache=True, inline="always")
def _sum_softened(xi, yi, zi, hi_, form, eps, x, y, z, m, hj, inv_hj):
    """Softened pair sums (grad phi, phi) over sources in contiguous float32 rows.

    Every argument is float32 in the group's scaled units (module docstring):
    ``hi_``, ``hj`` and the fixed softening length ``eps`` in units of the group's
    cube side, ``inv_hj = 1 / hj``.  One branch-free loop per form so that the loops
    vectorise.  ``r^2`` is floored at ``(1e-8 eps)^2``: the target's own entry
    (``r = 0``) then adds no force and the potential ``phi(0)`` to within 1e-7,
    which the caller subtracts.
    """
    zero = np.float32(0.0)
    half = np.float32(0.5)
    tiny = np.float32(1e-8)
    ax = zero
    ay = zero
    az = zero
    phi = zero
    n = x.shape[0]
    if form == FORM_KERNEL_H:
        inv_hi = np.float32(1.0) / hi_
        floor2 = (tiny * hi_) * (tiny * hi_)
        for c in range(n):
            rx = xi - x[c]
            ry = yi - y[c]
            rz = zi - z[c]
            r2 = max(rx * rx + ry * ry + rz * rz, floor2)
            inv_r = r2 ** np.float32(-0.5)
            r = r2 * inv_r
            fi, pi = kernel_force_potential_select32(r, inv_r, hi_, inv_hi)
            fj, pj = kernel_force_potential_select32(r, inv_r, hj[c], inv_hj[c])
            f = half * m[c] * (fi + fj)
            ax -= f * rx
            ay -= f * ry
            az -= f * rz
            phi += half * m[c] * (pi + pj)
    elif form == FORM_KERNEL_FIXED:
        inv_e = np.float32(1.0) / eps
        floor2 = (tiny * eps) * (tiny * eps)
        for c in range(n):
            rx = xi - x[c]
            ry = yi - y[c]
            rz = zi - z[c]
            r2 = max(rx * rx + ry * ry + rz * rz, floor2)
            inv_r = r2 ** np.float32(-0.5)
            f, p = kernel_force_potential_select32(r2 * inv_r, inv_r, eps, inv_e)
            f *= m[c]
            ax -= f * rx
            ay -= f * ry
            az -= f * rz
            phi += m[c] * p
    else:
        e2 = eps * eps
        for c in range(n):
            rx = xi - x[c]
            ry = yi - y[c]
            rz = zi - z[c]
            inv_s = (rx * rx + ry * ry + rz * rz + e2) ** np.float32(-0.5)
            p = m[c] * inv_s
            f = p * inv_s * inv_s
            ax -= f * rx
            ay -= f * ry
            az -= f * rz
            phi += p
    return ax, ay, az, phi


@njit(cache=True)
def _gather_scaled(leaves, n_leaves, start, count, src_pos, src_mass, src_h, cx, cy, cz, inv_l,
                   inv_m, n_rows):
    """Rows of the particles of ``leaves[:n_leaves]`` shifted and scaled to float32.

    Rows x, y, z, m (``n_rows = 4``) and h, 1/h (``n_rows = 6``): positions relative to
    ``c`` and lengths times ``inv_l``, masses times ``inv_m`` (the group's units of the
    module docstring), shape (n_rows, n).  One pass from the tree's float64 arrays.
    """
    n = 0
    for c in range(n_leaves):
        n += count[leaves[c]]
    out = np.empty((n_rows, n), dtype=np.float32)
    w = 0
    for c in range(n_leaves):
        k = leaves[c]
        for jj in range(start[k], start[k] + count[k]):
            out[0, w] = (src_pos[jj, 0] - cx) * inv_l
            out[1, w] = (src_pos[jj, 1] - cy) * inv_l
            out[2, w] = (src_pos[jj, 2] - cz) * inv_l
            out[3, w] = src_mass[jj] * inv_m
            if n_rows == 6:
                hj = src_h[jj] * inv_l
                out[4, w] = hj
                out[5, w] = 1.0 / hj if hj > 0.0 else 0.0
            w += 1
    return out


@njit(cache=True, inline="always")
def _sum_newtonian(xi, yi, zi, x, y, z, m):
    """Unsoftened pair sums (grad phi, phi), float32; every source must be at r > 0."""
    ax = np.float32(0.0)
    ay = np.float32(0.0)
    az = np.float32(0.0)
    phi = np.float32(0.0)
    for c in range(x.shape[0]):
        rx = xi - x[c]
        ry = yi - y[c]
        rz = zi - z[c]
        inv_r = (rx * rx + ry * ry + rz * rz) ** np.float32(-0.5)
        p = m[c] * inv_r
        f = p * inv_r * inv_r
        ax -= f * rx
        ay -= f * ry
        az -= f * rz
        phi += p
    return ax, ay, az, phi


#: Targets per chunk for the second softened/Newtonian split inside a group.
CHUNK = 8


@njit(cache=True)
def _split_for_chunk(ts, c0, c1, ss, form, eps_s):
    """Split the group's softened candidates ``ss`` (6, n) for the chunk of targets
    ``ts[:, c0:c1]``.

    ``ts`` holds the group's targets' rows x, y, z, h and ``ss`` the candidates' rows
    x, y, z, m, h, 1/h, both in the group's float32 units (:func:`_gather_scaled`),
    ``eps_s`` the fixed softening length in them.  A
    candidate j goes to the Newtonian rows when its distance to the chunk's bounding
    box is at least ``2 max(h_max,chunk, h_j)`` (eps = h) or ``2 eps_fixed``: then
    every pair with a chunk member is unsoftened.  The test is made in the same
    float32 coordinates as the sums, so a pair is misfiled only within float32
    rounding of the kernel's edge, where the kernel force equals the Newtonian one to
    far below that rounding.  For Plummer softening nothing is Newtonian.

    Returns
    -------
    soft : (6, n_s), newtonian : (4, n_n) float32
        Rows x, y, z, m, h, 1/h and x, y, z, m.
    """
    n = ss.shape[1]
    if form == FORM_PLUMMER:
        return ss, np.empty((4, 0), dtype=np.float32)
    lx = np.float32(np.inf)
    ly = lx
    lz = lx
    ux = np.float32(-np.inf)
    uy = ux
    uz = ux
    hc = np.float32(0.0)
    for t in range(c0, c1):
        lx, ly, lz = min(lx, ts[0, t]), min(ly, ts[1, t]), min(lz, ts[2, t])
        ux, uy, uz = max(ux, ts[0, t]), max(uy, ts[1, t]), max(uz, ts[2, t])
        hc = max(hc, ts[3, t])
    zero = np.float32(0.0)
    support = np.float32(KERNEL_SUPPORT)
    newt = np.empty(n, dtype=np.bool_)
    n_newt = 0
    for c in range(n):
        gx = max(lx - ss[0, c], ss[0, c] - ux, zero)
        gy = max(ly - ss[1, c], ss[1, c] - uy, zero)
        gz = max(lz - ss[2, c], ss[2, c] - uz, zero)
        reach = support * (eps_s if form == FORM_KERNEL_FIXED else max(hc, ss[4, c]))
        newt[c] = gx * gx + gy * gy + gz * gz >= reach * reach
        n_newt += newt[c]
    soft = np.empty((6, n - n_newt), dtype=np.float32)
    newtonian = np.empty((4, n_newt), dtype=np.float32)
    ws = 0
    wn = 0
    for c in range(n):
        if newt[c]:
            for r in range(4):
                newtonian[r, wn] = ss[r, c]
            wn += 1
        else:
            for r in range(6):
                soft[r, ws] = ss[r, c]
            ws += 1
    return soft, newtonian


#: fastmath flags without nnan/ninf: the branch-free loops may evaluate 1/r^3 at r = 0
#: in a discarded lane, which must stay a harmless inf.
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


@njit(cache=True, parallel=True, fastmath=_FAST)
def grouped_tree_walk(groups, group_ptr, targets, pos, mass, h, tree, r_open, law, acc, pot):
    """Fill ``acc[i]``, ``pot[i]`` for the targets, one tree walk per target group.

    Parameters
    ----------
    groups : (n_groups,) int64
        Group node of each group (its cube side scales the far-field sums).
    group_ptr : (n_groups + 1,) int64
        Group ``g`` holds ``targets[group_ptr[g]:group_ptr[g + 1]]``.
    targets : (M,) int64
        Target indices into ``pos``, ``mass``, ``h``.
    pos, mass, h : (N, 3), (N,), (N,)
        Target positions, masses (for the self term) and smoothing lengths;
        each target must also be a source (the tree was built from them).
    tree : sph.tree.Tree
        The octree (its sorted particles are the sources; ``cell`` scales the
        far-field sums).
    r_open : (n_nodes,)
        Opening radius of each node (``sph.gravity.opening_radius``).
    law : GravityLaw
        Softening form, fixed softening length and G (``sph.gravity.tree_gravity``).
    acc, pot : (N, 3), (N,)
        Output, written at the target rows only.

    Notes
    -----
    Every source particle of an opened leaf is summed, including the target
    itself: its force term vanishes (``r_vec = 0``, F finite) and its
    potential term ``m_i phi(0)`` is subtracted afterwards, which keeps the
    inner loops branch-free.  ``fastmath`` lets LLVM vectorise them; inputs
    are finite (checked at the front end).
    """
    form = law.form
    eps_fixed = law.eps_fixed
    G = law.G
    src_pos, src_mass, src_h = tree.pos, tree.mass, tree.h
    start, count, next_node, is_leaf = tree.start, tree.count, tree.next_node, tree.is_leaf
    com, node_mass, quad, bmax = tree.com, tree.node_mass, tree.quad, tree.bmax
    hmax, lo, hi, cell = tree.hmax, tree.lo, tree.hi, tree.cell
    n_nodes = start.shape[0]
    soft2 = eps_fixed * eps_fixed if form == FORM_PLUMMER else 0.0
    m_unit = node_mass[0] if node_mass[0] > 0.0 else 1.0
    inv_m = 1.0 / m_unit
    for g in prange(groups.shape[0]):
        a0 = group_ptr[g]
        a1 = group_ptr[g + 1]
        glo = np.empty(3)
        ghi = np.empty(3)
        g_hmax = 0.0
        for a in range(3):
            glo[a] = pos[targets[a0], a]
            ghi[a] = glo[a]
        for t in range(a0, a1):
            i = targets[t]
            g_hmax = max(g_hmax, h[i])
            for a in range(3):
                glo[a] = min(glo[a], pos[i, a])
                ghi[a] = max(ghi[a], pos[i, a])
        mlist = np.empty(n_nodes, dtype=np.int64)
        slist = np.empty(n_nodes, dtype=np.int64)
        nlist = np.empty(n_nodes, dtype=np.int64)
        nm, ns, nn = _interaction_lists(glo, ghi, g_hmax, next_node, is_leaf, com, bmax, r_open,
                                        hmax, lo, hi, form, eps_fixed, mlist, slist, nlist)
        # far field in float32 about the group centre, lengths in units of its cube side
        gcx = 0.5 * (glo[0] + ghi[0])
        gcy = 0.5 * (glo[1] + ghi[1])
        gcz = 0.5 * (glo[2] + ghi[2])
        scale = max(cell[groups[g]], ghi[0] - glo[0], ghi[1] - glo[1], ghi[2] - glo[2])
        inv_l = 1.0 / scale if scale > 0.0 else 1.0
        far_unit = m_unit * inv_l * inv_l  # of grad phi; of phi: m_unit inv_l
        soft2_s = np.float32(soft2 * inv_l * inv_l)
        eps_s = np.float32(eps_fixed * inv_l)
        # copy the sources into contiguous rows so the target loops vectorise
        mb = np.empty((10, nm), dtype=np.float32)
        for c in range(nm):
            k = mlist[c]
            mb[0, c] = (com[k, 0] - gcx) * inv_l
            mb[1, c] = (com[k, 1] - gcy) * inv_l
            mb[2, c] = (com[k, 2] - gcz) * inv_l
            mb[3, c] = node_mass[k] * inv_m
            for q in range(6):
                mb[4 + q, c] = quad[k, q] * (inv_m * inv_l * inv_l)
        ss = _gather_scaled(slist, ns, start, count, src_pos, src_mass, src_h, gcx, gcy, gcz,
                            inv_l, inv_m, 6)
        nb = _gather_scaled(nlist, nn, start, count, src_pos, src_mass, src_h, gcx, gcy, gcz,
                            inv_l, inv_m, 4)
        # the targets in the same units: x, y, z, h
        ts = np.empty((4, a1 - a0), dtype=np.float32)
        for t in range(a0, a1):
            i = targets[t]
            ts[0, t - a0] = (pos[i, 0] - gcx) * inv_l
            ts[1, t - a0] = (pos[i, 1] - gcy) * inv_l
            ts[2, t - a0] = (pos[i, 2] - gcz) * inv_l
            ts[3, t - a0] = h[i] * inv_l
        # the group's softened candidates are split again for chunks of targets:
        # particles outside every chunk member's softening region go Newtonian
        for c0 in range(0, a1 - a0, CHUNK):
            c1 = min(c0 + CHUNK, a1 - a0)
            cs, cn = _split_for_chunk(ts, c0, c1, ss, form, eps_s)
            for t in range(c0, c1):
                i = targets[a0 + t]
                hi_ = h[i]
                xs = ts[0, t]
                ys = ts[1, t]
                zs = ts[2, t]
                fx, fy, fz, fphi = _sum_multipoles(xs, ys, zs, soft2_s, mb[0], mb[1], mb[2],
                                                   mb[3], mb[4], mb[5], mb[6], mb[7], mb[8],
                                                   mb[9])
                bx, by, bz, bphi = _sum_newtonian(xs, ys, zs, nb[0], nb[1], nb[2], nb[3])
                fx += bx
                fy += by
                fz += bz
                fphi += bphi
                bx, by, bz, bphi = _sum_newtonian(xs, ys, zs, cn[0], cn[1], cn[2], cn[3])
                fx += bx
                fy += by
                fz += bz
                fphi += bphi
                bx, by, bz, bphi = _sum_softened(xs, ys, zs, ts[3, t], form,
                                                 eps_s, cs[0], cs[1], cs[2], cs[3], cs[4],
                                                 cs[5])
                ax = far_unit * (np.float64(fx) + np.float64(bx))
                ay = far_unit * (np.float64(fy) + np.float64(by))
                az = far_unit * (np.float64(fz) + np.float64(bz))
                phi = m_unit * inv_l * (np.float64(fphi) + np.float64(bphi))
                phi -= mass[i] * pair_potential(0.0, hi_, hi_, form, eps_fixed)
                acc[i, 0] = G * ax
                acc[i, 1] = G * ay
                acc[i, 2] = G * az
                pot[i] = -G * phi


@njit(cache=True, parallel=True)
def direct_sum(targets, pos, mass, h, form, eps_fixed, G, acc, pot):
    """Brute-force softened acceleration and potential on ``targets`` (O(M N)).

    Same pair forms as :func:`tree_walk`; the target itself is skipped.
    """
    n = pos.shape[0]
    for t in prange(targets.shape[0]):
        i = targets[t]
        xi, yi, zi, hi_ = pos[i, 0], pos[i, 1], pos[i, 2], h[i]
        ax = 0.0
        ay = 0.0
        az = 0.0
        phi = 0.0
        for j in range(n):
            if j == i:
                continue
            rx = xi - pos[j, 0]
            ry = yi - pos[j, 1]
            rz = zi - pos[j, 2]
            r = np.sqrt(rx * rx + ry * ry + rz * rz)
            f = mass[j] * pair_force(r, hi_, h[j], form, eps_fixed)
            ax -= f * rx
            ay -= f * ry
            az -= f * rz
            phi += mass[j] * pair_potential(r, hi_, h[j], form, eps_fixed)
        acc[i, 0] = G * ax
        acc[i, 1] = G * ay
        acc[i, 2] = G * az
        pot[i] = -G * phi

