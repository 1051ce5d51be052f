"""Kernels of the distributed hierarchy (grid.distributed): the child's part of the
restriction of face momenta, computed where the child's cells live."""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, parallel=True, error_model="numpy")
def coarse_face_momentum(child_v, child_rho, axis, ratio, ng, skip):
    """Mean face momentum <rho_f v> over the ratio^2 child faces tiling each parent face.

    The numerator of :func:`grid.boundary_kernels.restrict_velocity` (same order of
    summation), for the lower faces of the parent cells over the owned child block;
    ``skip`` = 1 leaves out the first parent face along ``axis`` (the child's own lower
    boundary), whose entries stay NaN.  Returns an array of shape (active / ratio).
    """
    nc = np.array([(child_v.shape[0] - 2 * ng) // ratio, (child_v.shape[1] - 2 * ng) // ratio,
                   (child_v.shape[2] - 2 * ng) // ratio])
    out = np.full((nc[0], nc[1], nc[2]), np.nan)
    e = np.zeros(3, dtype=np.int64)
    e[axis] = 1
    lo = e * skip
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
                out[a, b, c] = s * norm
    return out
