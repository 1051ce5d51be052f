"""Barnes-Hut octree over the particles, built by sorting Morton keys.

Build (``build_tree``): the particles' Morton keys (21 bits per axis) in a cube
enclosing them are sorted; each octree node is then a contiguous run of the
sorted keys, and its eight children are found by binary search on the next
three key bits.  Nodes with at most ``leaf_size`` particles are leaves.  The
nodes are stored in depth-first order with skip pointers (see
``sph.tree_kernels``), and every node carries its mass, centre of mass,
second-moment (quadrupole) tensor, the radius ``bmax`` of the smallest sphere
about its centre of mass that holds its particles, its cube side and the
offset of the centre of mass from the cube centre (for the opening criterion),
the bounding box of its particles and the largest smoothing length among them.  Cost: one sort plus
O(N log N) moment sums (measured 0.2 s for N = 8e4 on a loaded two-core machine,
a few per cent of one gravity evaluation).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import tree_kernels as tk

#: Default number of particles per leaf (balances walk length against leaf sums).
DEFAULT_LEAF_SIZE = 12


class Tree(NamedTuple):
    """Octree in depth-first layout; node arrays have length ``n_nodes``.

    Attributes
    ----------
    order : (N,) int64
        Particle index (into the arrays given to :func:`build_tree`) of each
        sorted slot: sorted slot ``k`` holds particle ``order[k]``.
    pos, mass, h : (N, 3), (N,), (N,) float64
        Positions, masses, smoothing lengths in sorted order (the sources).
    start, count : (n_nodes,) int64
        Range of sorted slots owned by each node.
    next_node : (n_nodes,) int64
        Node after the subtree of each node (``-1``: end of the walk).
    is_leaf : (n_nodes,) bool
    level : (n_nodes,) int64
        Depth (root 0).
    node_mass : (n_nodes,)
    com : (n_nodes, 3)
        Centre of mass.
    quad : (n_nodes, 6)
        ``sum m y_a y_b`` about the centre of mass: xx, yy, zz, xy, xz, yz.
    bmax : (n_nodes,)
        Largest distance from the centre of mass to a member.
    lo, hi : (n_nodes, 3)
        Bounding box of the members.
    hmax : (n_nodes,)
        Largest smoothing length of the members.
    cell : (n_nodes,)
        Side of the node's octree cube.
    delta : (n_nodes,)
        Distance from the centre of mass to the cube's centre.
    origin : (3,), size : float
        Root cube.
    """

    order: np.ndarray
    pos: np.ndarray
    mass: np.ndarray
    h: np.ndarray
    start: np.ndarray
    count: np.ndarray
    next_node: np.ndarray
    is_leaf: np.ndarray
    level: np.ndarray
    node_mass: np.ndarray
    com: np.ndarray
    quad: np.ndarray
    bmax: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    hmax: np.ndarray
    cell: np.ndarray
    delta: np.ndarray
    origin: np.ndarray
    size: float

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return int(self.start.shape[0])


def _as_float_array(name: str, a, shape) -> np.ndarray:
    """Contiguous float64 copy-free view of ``a`` checked against ``shape`` and for NaN."""
    arr = np.ascontiguousarray(a, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"{name} has shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def build_tree(pos, mass, h=None, leaf_size: int = DEFAULT_LEAF_SIZE) -> Tree:
    """Build the octree of a particle set.

    Parameters
    ----------
    pos : (N, 3) array_like
        Positions (any length unit, used consistently).
    mass : (N,) array_like
        Masses.
    h : (N,) array_like, optional
        Smoothing lengths (needed for ``eps = h`` gravity and symmetric
        neighbour search); zeros when omitted.
    leaf_size : int
        Maximum number of particles in a leaf (particles sharing a 21-bit
        Morton cell may exceed it).

    Returns
    -------
    Tree
    """
    pos = _as_float_array("pos", pos, (np.shape(pos)[0], 3))
    n = pos.shape[0]
    if n == 0:
        raise ValueError("build_tree needs at least one particle")
    mass = _as_float_array("mass", mass, (n,))
    h = np.zeros(n) if h is None else _as_float_array("h", h, (n,))
    if leaf_size < 1:
        raise ValueError("leaf_size must be >= 1")
    lo = pos.min(axis=0)
    hi = pos.max(axis=0)
    size = float(np.max(hi - lo))
    size = size * (1.0 + 1e-9) if size > 0 else 1.0
    origin = 0.5 * (lo + hi) - 0.5 * size
    keys = tk.morton_keys(pos, origin, size)
    order = np.argsort(keys, kind="stable").astype(np.int64)
    keys = keys[order]
    spos = tk.gather_rows(pos, order)
    smass = mass[order]
    sh = h[order]
    start, count, level, next_node, is_leaf = tk.build_layout(keys, int(leaf_size))
    m, com, quad, bmax, nlo, nhi, hmax, cell, delta = tk.node_moments(
        spos, smass, sh, start, count, level, origin, size)
    return Tree(order=order, pos=spos, mass=smass, h=sh, start=start, count=count,
                next_node=next_node, is_leaf=is_leaf, level=level, node_mass=m, com=com,
                quad=quad, bmax=bmax, lo=nlo, hi=nhi, hmax=hmax, cell=cell, delta=delta,
                origin=origin, size=size)


def refit_tree(tree: Tree, pos, mass, h) -> Tree:
    """The octree ``tree`` with its node data recomputed for moved particles.

    The node layout (which particles each node owns, the walk order) is kept;
    masses, centres of mass, second moments, bounding boxes and ``hmax`` are
    recomputed exactly from ``pos``, ``mass``, ``h`` (bottom-up,
    ``tree_kernels.refit_moments``), so every search and multipole stays
    correct however far the particles moved; ``bmax`` of internal nodes is an
    upper bound from the children.  A node whose particles have left its
    octree cube is treated as a cube with the side of its bounding box
    (``cell``) for the opening criterion.  Cost O(N), no sort (measured
    N = 1e5: 2-3 ms against 27 ms for :func:`build_tree`).

    Parameters
    ----------
    tree : Tree
        A tree of the same particles (same numbering), e.g. at an earlier time.
    pos, mass, h : (N, 3), (N,), (N,) array_like
        Current positions, masses and smoothing lengths.

    Returns
    -------
    Tree
    """
    n = tree.order.shape[0]
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    if pos.shape != (n, 3) or np.shape(mass) != (n,) or np.shape(h) != (n,):
        raise ValueError("pos, mass, h must match the particles of the tree")
    spos = tk.gather_rows(pos, tree.order)
    smass = np.ascontiguousarray(mass, dtype=np.float64)[tree.order]
    sh = np.ascontiguousarray(h, dtype=np.float64)[tree.order]
    m, com, quad, bmax, nlo, nhi, hmax, cell, delta = tk.refit_moments(
        spos, smass, sh, tree.start, tree.count, tree.next_node, tree.is_leaf, tree.level,
        tree.origin, tree.size)
    return tree._replace(pos=spos, mass=smass, h=sh, node_mass=m, com=com, quad=quad, bmax=bmax,
                         lo=nlo, hi=nhi, hmax=hmax, cell=cell, delta=delta)
