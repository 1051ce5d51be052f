"""Ghost zones: physical boundaries, prolongation from a parent, restriction to a parent.

Arrays are cell-shaped with ``ng`` ghost layers on every side; along an axis the active
cells are ``ng .. ng + n - 1``.  A field is *staggered* along an axis when it lives on
the lower faces of the cells (v_x along x); face ``ng`` is then the lower boundary face
and ``ng + n`` the upper one, and both belong to the boundary condition.

Physical boundary kinds (per axis side):

- ``outflow``: zero gradient; a face-normal velocity is clamped so nothing flows in;
- ``reflect``: mirror symmetry (the equatorial plane of ``mirror_z``), normal velocity odd;
- ``periodic``: wrap around; face ``ng + n`` equals face ``ng``.

Prolongation (child ghosts from the parent) is monotone: limited linear (van Leer slope)
in the directions where the field is cell-centred, linear between the two parent faces
in the staggered direction (child faces on parent faces take the parent value exactly).
Restriction replaces parent cells under a child by the child's volume average (mass) and
parent faces inside the child by the average face momentum (momentum).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange, uint64

from .transport_kernels import van_leer_slope

BOUNDARY_KINDS = ("outflow", "reflect", "periodic")


KIND_CODES = {kind: code for code, kind in enumerate(BOUNDARY_KINDS)}

#: ``skip`` of :func:`prolong_ghosts` that prolongs every side
NO_SKIP = np.zeros((3, 2), np.bool_)


def fill_physical(arr: np.ndarray, axis: int, ng: int, side: str, kind: str,
                  staggered: bool) -> None:
    """Fill the ghosts of one side ('lower' | 'upper') of ``axis`` in place."""
    if kind not in KIND_CODES:
        raise ValueError(f"unknown boundary kind {kind!r}; one of {BOUNDARY_KINDS}")
    a = np.moveaxis(arr, axis, 0)  # a view: the kernel writes into arr
    _fill_side(a, ng, side == "lower", KIND_CODES[kind], staggered)


#: _fill_layers modes
_COPY, _NEGATE, _ZERO = 0, 1, 2


@njit(cache=True, error_model="numpy")
def _fill_side(a, ng, lower, kind, staggered):
    """Ghosts along the first axis of ``a`` (codes: 0 outflow, 1 reflect, 2 periodic).

    Every column a[:, j, k] is filled on its own, layer by layer in the same order; the
    loops run over the layers outside and the last axis inside (:func:`_fill_layers`)."""
    n = a.shape[0] - 2 * ng
    top = ng + n
    if kind == 2:
        if lower:
            _fill_layers(a, 0, 1, n, 1, ng, _COPY)
        else:
            _fill_layers(a, top, 1, ng, 1, ng, _COPY)
    elif kind == 0:
        if lower:
            if staggered:
                _clamp_face(a, ng, ng + 1, True)
            _fill_layers(a, 0, 1, ng, 0, ng, _COPY)
        elif staggered:
            _clamp_face(a, top, top - 1, False)
            _fill_layers(a, top + 1, 1, top, 0, ng - 1, _COPY)
        else:
            _fill_layers(a, top, 1, top - 1, 0, ng, _COPY)
    else:
        if lower:
            if staggered:
                _fill_layers(a, ng, 1, ng, 0, 1, _ZERO)  # the face on the mirror plane
                _fill_layers(a, ng - 1, -1, ng + 1, 1, ng, _NEGATE)
            else:
                _fill_layers(a, ng - 1, -1, ng, 1, ng, _COPY)
        elif staggered:
            _fill_layers(a, top, 1, top, 0, 1, _ZERO)
            _fill_layers(a, top + 1, 1, top - 1, -1, ng - 1, _NEGATE)
        else:
            _fill_layers(a, top, 1, top - 1, -1, ng, _COPY)


@njit(cache=True, inline="always", error_model="numpy")
def _clamp_face(a, face, inner, lower):
    """a[face] = min(a[inner], 0) (lower) or max(a[inner], 0): no inflow through it."""
    f = uint64(face)
    m = uint64(inner)
    for j in range(uint64(a.shape[1])):
        for k in range(uint64(a.shape[2])):
            x = a[m, j, k]
            a[f, j, k] = min(x, 0.0) if lower else max(x, 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def _fill_layers(a, dst, ddir, src, sdir, count, mode):
    """For m = 0 .. count - 1 in turn: a[dst + ddir m] = a[src + sdir m] (mode _COPY),
    its negative (_NEGATE) or 0 (_ZERO), along the first axis (ddir, sdir in -1, 0, 1).

    Unsigned indices (every layer index is >= 0), as in :mod:`grid.transport_kernels`.
    """
    for mm in range(count):
        m = uint64(mm)
        d = uint64(dst) + m if ddir > 0 else uint64(dst) - m
        s = uint64(src) + m if sdir > 0 else (uint64(src) - m if sdir < 0 else uint64(src))
        for j in range(uint64(a.shape[1])):
            for k in range(uint64(a.shape[2])):
                if mode == _COPY:
                    a[d, j, k] = a[s, j, k]
                elif mode == _NEGATE:
                    a[d, j, k] = -a[s, j, k]
                else:
                    a[d, j, k] = 0.0


@njit(cache=True, error_model="numpy")
def _child_axis_map(n, ng, corner, ratio, staggered, skip_lower, skip_upper):
    """Per child index along one axis: the parent index it lies in, its offset (cell
    offset from the parent centre, or the weight w of the next parent face when
    ``staggered``) and whether it is a ghost to fill along this axis (outside the active
    cells, or the lower boundary face of a staggered field; not on a skipped side).
    Also the range [first, stop) of indices outside the skipped sides."""
    index = np.empty(n, np.int64)
    offset = np.empty(n)
    ghost = np.empty(n, np.bool_)
    inv = 1.0 / ratio
    na = n - 2 * ng
    first = (ng + 1 if staggered else ng) if skip_lower else 0
    stop = ng + na if skip_upper else n
    for c in range(n):
        u = corner + ((c - ng) + (0.0 if staggered else 0.5)) * inv
        i = math.floor(u)
        index[c] = i
        offset[c] = u - i if staggered else u - i - 0.5
        ghost[c] = (first <= c < stop
                    and (not (ng <= c < ng + na) or (staggered and c == ng)))
    return index, offset, ghost, first, stop


@njit(cache=True, error_model="numpy")
def _rows_read(index, ghost, lo, m, staggered):
    """(m,) flags of the parent rows along one axis that some ghost reads: its own, and
    along the stagger axis also the next face."""
    need = np.zeros(m, np.bool_)
    for c in range(index.size):
        if ghost[c]:
            need[index[c] - lo] = True
            if staggered:
                need[index[c] - lo + 1] = True
    return need


@njit(cache=True, parallel=True, error_model="numpy")
def prolong_ghosts(parent, child, stagger, ratio, corner, ng, skip):
    """Fill the child's ghosts (and its boundary faces) from the parent, except on the
    sides flagged in ``skip`` (a physical boundary fills them afterwards).

    Each value is the parent cell's value plus its van Leer slopes times the child's
    offsets along the cell-centred axes, and along the stagger axis the linear mix of the
    two parent faces around the child face (weight of the upper one: the fractional part
    of the face coordinate, skipped when 0).  The slopes of
    the parent cells under the ghosts are computed once per parent cell (a parent cell
    feeds ratio^2 to ratio^3 ghosts), so the values are those of the per-ghost
    formula, bit for bit.

    Parameters
    ----------
    parent, child : ndarray (with ghosts)
    stagger : int
        Axis along which the field is face-centred (-1 for cell-centred fields).
    ratio : int
        Parent dx / child dx.
    corner : ndarray (3,)
        Parent cell coordinate (index units, ghosts included) of the child's lower corner.
    ng : int
        Ghost layers of both arrays.
    skip : ndarray (3, 2) of bool
        Sides (axis, lower / upper) whose ghosts (and boundary face, when the field is
        staggered along that axis) are left alone: the mirror plane, which the
        reflecting boundary fills over every column afterwards.
    """
    n0, n1, n2 = child.shape
    i0, o0, g0, f0, s0 = _child_axis_map(n0, ng, corner[0], ratio, stagger == 0,
                                         skip[0, 0], skip[0, 1])
    i1, o1, g1, f1, s1 = _child_axis_map(n1, ng, corner[1], ratio, stagger == 1,
                                         skip[1, 0], skip[1, 1])
    i2, o2, g2, f2, s2 = _child_axis_map(n2, ng, corner[2], ratio, stagger == 2,
                                         skip[2, 0], skip[2, 1])
    # the parent box the ghosts read (one more face along the stagger axis)
    lo0, lo1, lo2 = i0[0], i1[0], i2[0]
    m0 = i0[n0 - 1] - lo0 + 1 + (1 if stagger == 0 else 0)
    m1 = i1[n1 - 1] - lo1 + 1 + (1 if stagger == 1 else 0)
    m2 = i2[n2 - 1] - lo2 + 1 + (1 if stagger == 2 else 0)
    need0 = _rows_read(i0, g0, lo0, m0, stagger == 0)
    need1 = _rows_read(i1, g1, lo1, m1, stagger == 1)
    need2 = _rows_read(i2, g2, lo2, m2, stagger == 2)
    # slopes along the cell-centred axes of the parent cells under the ghosts
    slope = np.empty((3, m0, m1, m2))
    for a in prange(m0):
        ii = lo0 + a
        for b in range(m1):
            jj = lo1 + b
            for c in range(m2):
                if not (need0[a] or need1[b] or need2[c]):
                    continue
                kk = lo2 + c
                q = parent[ii, jj, kk]
                if stagger != 0:
                    slope[0, a, b, c] = van_leer_slope(parent[ii - 1, jj, kk], q,
                                                       parent[ii + 1, jj, kk])
                if stagger != 1:
                    slope[1, a, b, c] = van_leer_slope(parent[ii, jj - 1, kk], q,
                                                       parent[ii, jj + 1, kk])
                if stagger != 2:
                    slope[2, a, b, c] = van_leer_slope(parent[ii, jj, kk - 1], q,
                                                       parent[ii, jj, kk + 1])
    e0 = 1 if stagger == 0 else 0
    e1 = 1 if stagger == 1 else 0
    e2 = 1 if stagger == 2 else 0
    every_k = np.arange(f2, s2)
    ghost_k = np.arange(n2)[g2]
    for i in prange(f0, s0):
        a = i0[i] - lo0
        for j in range(f1, s1):
            b = i1[j] - lo1
            # a column of active cells along x and y has only its z-ghosts to fill
            ks = ghost_k if not g0[i] and not g1[j] else every_k
            for k in ks:
                c = i2[k] - lo2
                v = _cached_value(parent, slope, lo0, lo1, lo2, a, b, c,
                                  o0[i], o1[j], o2[k], stagger)
                if stagger >= 0:
                    w = o0[i] if stagger == 0 else (o1[j] if stagger == 1 else o2[k])
                    if w > 0.0:
                        v2 = _cached_value(parent, slope, lo0, lo1, lo2, a + e0, b + e1,
                                           c + e2, o0[i], o1[j], o2[k], stagger)
                        v = (1.0 - w) * v + w * v2
                child[i, j, k] = v


@njit(cache=True, inline="always", error_model="numpy")
def _cached_value(parent, slope, lo0, lo1, lo2, a, b, c, ox, oy, oz, stagger):
    """Parent cell (lo0 + a, lo1 + b, lo2 + c) plus its precomputed van Leer slopes times
    the offsets (ox, oy, oz) [cells] (the stagger axis has none: its offset is a face
    weight)."""
    v = parent[lo0 + a, lo1 + b, lo2 + c]
    if stagger != 0 and ox != 0.0:
        v += ox * slope[0, a, b, c]
    if stagger != 1 and oy != 0.0:
        v += oy * slope[1, a, b, c]
    if stagger != 2 and oz != 0.0:
        v += oz * slope[2, a, b, c]
    return v


@njit(cache=True, parallel=True, error_model="numpy")
def restrict_density(child, parent, ratio, start, ng):
    """Parent cells under the child = mean of the ratio^3 child cells [g/cm^3].

    ``start`` (3,) is the parent index (ghosts included) of the first covered cell.
    """
    nc0 = (child.shape[0] - 2 * ng) // ratio
    nc1 = (child.shape[1] - 2 * ng) // ratio
    nc2 = (child.shape[2] - 2 * ng) // ratio
    norm = 1.0 / ratio**3
    for a in prange(nc0):
        for b in range(nc1):
            for c in range(nc2):
                s = 0.0
                for p in range(ratio):
                    for q in range(ratio):
                        for r in range(ratio):
                            s += child[ng + a * ratio + p, ng + b * ratio + q,
                                       ng + c * ratio + r]
                parent[start[0] + a, start[1] + b, start[2] + c] = s * norm


@njit(cache=True, parallel=True, error_model="numpy")
def restrict_velocity(child_v, child_rho, parent_v, parent_rho, axis, ratio, start, ng):
    """Parent faces strictly inside the child along ``axis`` get the child's mean momentum.

    v_parent = <rho_f v>_child / rho_f,parent over the ratio^2 child faces that tile the
    parent face, rho_f the mean of the two cells sharing a face.  ``parent_rho`` must
    already hold the restricted density.
    """
    nc = np.array([(child_v.shape[0] - 2 * ng) // ratio, (child_v.shape[1] - 2 * ng) // ratio,
                   (child_v.shape[2] - 2 * ng) // ratio])
    e = np.zeros(3, dtype=np.int64)
    e[axis] = 1
    lo = e.copy()  # skip the face on the child's lower boundary along axis
    norm = 1.0 / ratio**2
    for a in prange(lo[0], nc[0]):
        for b in range(lo[1], nc[1]):
            for c in range(lo[2], nc[2]):
                s = 0.0
                for p in range(ratio if e[0] == 0 else 1):
                    for q in range(ratio if e[1] == 0 else 1):
                        for r in range(ratio if e[2] == 0 else 1):
                            i = ng + a * ratio + p
                            j = ng + b * ratio + q
                            k = ng + c * ratio + r
                            rf = 0.5 * (child_rho[i, j, k]
                                        + child_rho[i - e[0], j - e[1], k - e[2]])
                            s += rf * child_v[i, j, k]
                I = start[0] + a
                J = start[1] + b
                K = start[2] + c
                rf = 0.5 * (parent_rho[I, J, K] + parent_rho[I - e[0], J - e[1], K - e[2]])
                parent_v[I, J, K] = s * norm / rf
