"""Numba kernel of the fragment finder: the merge tree (union-find over cells in
descending density)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _find(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


@njit(cache=True)
def merge_tree(rho, threshold, contrast, min_mass, cell_volume):
    """Count fragments of a density field (3-D, uniform cells).

    Cells above ``threshold`` are added in descending density; a cell touching
    several components merges them at the saddle density s = rho(cell).  A
    component is significant when its peak >= contrast * s and its mass above
    s (sum of its cells' rho * cell_volume) >= min_mass; when two or more
    significant components meet, each becomes (or stays) a fragment.  Returns
    (n_fragments, peak flat indices (n_fragments,), fragment masses at merge, saddle
    densities (n_fragments,)).  A fragment's region is the face-connected set of cells
    denser than its saddle that holds its peak (``threshold`` for an isolated one).
    """
    nx, ny, nz = rho.shape
    flat = rho.ravel()
    cand = np.nonzero(flat > threshold)[0]
    order = cand[np.argsort(-flat[cand])]
    n = flat.size
    parent = -np.ones(n, dtype=np.int64)
    peak = np.zeros(n, dtype=np.int64)
    cmass = np.zeros(n)
    leaves = np.zeros(n, dtype=np.int64)
    out_peaks = []
    out_mass = []
    out_saddle = []
    nb = np.empty(6, dtype=np.int64)
    for idx in order:
        i = idx // (ny * nz)
        j = (idx // nz) % ny
        k = idx % nz
        parent[idx] = idx
        peak[idx] = idx
        cmass[idx] = flat[idx] * cell_volume
        m = 0
        for d in range(6):
            a, b, c = i, j, k
            if d == 0:
                a = i - 1
            elif d == 1:
                a = i + 1
            elif d == 2:
                b = j - 1
            elif d == 3:
                b = j + 1
            elif d == 4:
                c = k - 1
            else:
                c = k + 1
            if a < 0 or a >= nx or b < 0 or b >= ny or c < 0 or c >= nz:
                continue
            q = (a * ny + b) * nz + c
            if parent[q] < 0:
                continue
            r = _find(parent, q)
            dup = False
            for e in range(m):
                if nb[e] == r:
                    dup = True
            if not dup:
                nb[m] = r
                m += 1
        if m == 0:
            continue
        s = flat[idx]
        nsig = 0
        for e in range(m):
            r = nb[e]
            if leaves[r] > 0 or (flat[peak[r]] >= contrast * s and cmass[r] >= min_mass):
                nsig += 1
        root = nb[0]
        for e in range(m):
            if flat[peak[nb[e]]] > flat[peak[root]]:
                root = nb[e]
        total_leaves = 0
        total_mass = cmass[idx]
        for e in range(m):
            r = nb[e]
            if nsig >= 2 and leaves[r] == 0 and flat[peak[r]] >= contrast * s and \
                    cmass[r] >= min_mass:
                leaves[r] = 1
                out_peaks.append(peak[r])
                out_mass.append(cmass[r])
                out_saddle.append(s)
            total_leaves += leaves[r]
            total_mass += cmass[r]
        for e in range(m):
            parent[nb[e]] = root
        parent[idx] = root
        leaves[root] = total_leaves
        cmass[root] = total_mass
    # roots that never met another significant component are one fragment each
    for idx in order:
        if parent[idx] == idx and leaves[idx] == 0 and cmass[idx] >= min_mass and \
                flat[peak[idx]] >= contrast * threshold:
            out_peaks.append(peak[idx])
            out_mass.append(cmass[idx])
            out_saddle.append(threshold)
    peaks = np.empty(len(out_peaks), dtype=np.int64)
    masses = np.empty(len(out_mass))
    saddles = np.empty(len(out_saddle))
    for e in range(len(out_peaks)):
        peaks[e] = out_peaks[e]
        masses[e] = out_mass[e]
        saddles[e] = out_saddle[e]
    return len(out_peaks), peaks, masses, saddles
