"""Neighbour lists from the octree: gather (own radius) and symmetric (2 max(h_i, h_j)).

Both return compressed rows in the order of ``active``: the neighbours of
``active[t]`` are ``nbr[start[t]:start[t] + count[t]]``, in the particle
numbering given to ``build_tree``, in no particular order.  A particle is its
own neighbour (``r = 0`` is inside any positive radius), as the SPH density
sum needs.  Groups of up to 16 targets share one tree walk.  Cost for
N = 8e4 and about 50 neighbours per particle: see ``docs/sph_gravity.md``
(compared with ``scipy.spatial.cKDTree``).
"""

from __future__ import annotations

import numba
import numpy as np

from . import neighbour_kernels as nk
from .gravity import target_groups
from .tree import Tree

#: Targets sharing one tree walk (topmost nodes with at most this many particles).
NEIGHBOUR_GROUP_SIZE = 16


def _grouped(tree: Tree, pos, radius, active, symmetric: bool):
    """Grouped-walk CSR lists (rows in the order of ``active``)."""
    _, group_ptr, targets, by_slot = target_groups(tree, active, NEIGHBOUR_GROUP_SIZE,
                                                   return_order=True)
    return nk.grouped_neighbour_lists(group_ptr, targets, by_slot, pos, radius, symmetric,
                                      tree._replace(size=float(tree.size)),
                                      numba.get_num_threads())


def _prepare(tree: Tree, pos, active):
    """Validated positions and int64 targets (all particles when ``active`` is None)."""
    n = tree.order.shape[0]
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    if pos.shape != (n, 3):
        raise ValueError(f"pos has shape {pos.shape}, expected ({n}, 3) as in the tree")
    if active is None:
        act = np.arange(n, dtype=np.int64)
    else:
        act = np.ascontiguousarray(active, dtype=np.int64)
        if act.ndim != 1 or (act.size and (act.min() < 0 or act.max() >= n)):
            raise ValueError("active must be a 1-D array of valid particle indices")
    return pos, act


def gather_neighbours(tree: Tree, pos, radius, active=None):
    """Particles j with ``|x_i - x_j| < radius[i]`` for each i in ``active``.

    Parameters
    ----------
    tree : Tree
        Built from the same particles (sources are the tree's copies).
    pos : (N, 3) array
        Target positions.
    radius : (N,) array
        Search radius of every particle (e.g. ``2 h``), same units as ``pos``.
    active : (M,) int64 array, optional
        Targets; all particles when omitted.

    Returns
    -------
    start, count : (M,) int64
    nbr : (count.sum(),) int64
        Compressed rows; each row includes ``i`` itself.
    """
    pos, act = _prepare(tree, pos, active)
    radius = np.ascontiguousarray(radius, dtype=np.float64)
    if radius.shape != (pos.shape[0],):
        raise ValueError("radius must have shape (N,)")
    return _grouped(tree, pos, radius, act, symmetric=False)


def symmetric_neighbours(tree: Tree, pos, h, active=None):
    """Particles j with ``|x_i - x_j| < 2 max(h_i, h_j)`` for each i in ``active``.

    The pairs whose kernels overlap either particle (needed for symmetric
    pressure, viscosity and grad-h forces).  Nodes are pruned with their
    largest ``h``; the ``h_j`` used are the tree's (the ``h`` given to
    ``build_tree``), ``h_i`` comes from ``h``.

    Returns
    -------
    start, count, nbr : as :func:`gather_neighbours`
    """
    pos, act = _prepare(tree, pos, active)
    h = np.ascontiguousarray(h, dtype=np.float64)
    if h.shape != (pos.shape[0],):
        raise ValueError("h must have shape (N,)")
    return _grouped(tree, pos, 2.0 * h, act, symmetric=True)
