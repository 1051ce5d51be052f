"""Softened self-gravity of the particles: Barnes-Hut tree and direct summation.

``tree_gravity`` walks the octree of ``sph.tree`` once per group of targets
(the topmost nodes holding at most ``group_size`` particles; their active
members share the walk).  With ``d`` the distance from a node's centre of mass
to the group's bounding box, the node acts as a monopole + quadrupole when

* ``d >= l / theta + delta`` (``l`` the node's cube side, ``delta`` the offset
  of its centre of mass from the cube centre) and ``d > bmax`` (the largest
  member distance from the centre of mass), and
* for kernel softening, no member lies inside any target's softening region:
  ``d >= bmax + 2 eps`` with ``eps = eps_fixed``, or ``eps = max(h_i, hmax_node)``
  for ``eps = h``; every pair force the node stands for is then Newtonian.

Otherwise the node is opened; members of opened leaves interact through the
softened pair force of the chosen form (``sph.softening``), or the plain
Newtonian one when the leaf (or, for chunks of 8 targets, the particle) lies
outside the softening region of every target concerned.  For
Plummer softening the multipole is the expansion of the softened potential
``1/sqrt(d^2 + eps^2)``.

Accuracy (RMS relative force error against direct summation, N = 2e4,
eps = h, ``tests/test_sph_gravity.py``): at the default ``theta = 0.5``,
4.5e-4 on a uniform sphere and 1.4e-4 on an r^-2 sphere (99th percentile
1.2e-3 and 3.7e-4); the error scales about as ``theta^3`` (uniform sphere:
2.1e-4 at 0.4, 8.9e-4 at 0.6).  bb93 initial state, N = 8e4: 4.1e-4
(``bench.gravity``).
"""

from __future__ import annotations

import numpy as np

from . import gravity_kernels as gk
from .softening import FORM_KERNEL_FIXED, FORM_KERNEL_H, FORM_PLUMMER
from .tree import Tree

#: Default opening angle (cube side / distance); see the module docstring for its accuracy.
DEFAULT_THETA = 0.5

#: Targets per shared tree walk (topmost nodes holding at most this many particles).
DEFAULT_GROUP_SIZE = 64

_FORMS = (FORM_KERNEL_H, FORM_KERNEL_FIXED, FORM_PLUMMER)


def _check_form(form: int, eps_fixed: float) -> None:
    """Reject unknown form codes and a missing fixed softening length."""
    if form not in _FORMS:
        raise ValueError(f"unknown softening form {form!r}; use the sph.softening FORM_* codes")
    if form != FORM_KERNEL_H and not eps_fixed > 0.0:
        raise ValueError("fixed-softening forms need eps_fixed > 0")


def _targets(active, n: int) -> np.ndarray:
    """Validated int64 target indices (``None`` means all particles)."""
    if active is None:
        return np.arange(n, dtype=np.int64)
    act = np.ascontiguousarray(active, dtype=np.int64)
    if act.ndim != 1:
        raise ValueError("active must be a 1-D array of particle indices")
    if act.size and (act.min() < 0 or act.max() >= n):
        raise ValueError("active indices out of range")
    return act


def opening_radius(tree: Tree, theta: float, criterion: str = "cell") -> np.ndarray:
    """Distance from a node's centre of mass inside which the node must be opened.

    ``"cell"``: ``l / theta + delta`` (l the node's cube side, delta the offset of
    its centre of mass from the cube centre; Barnes & Hut 1986 with the offset
    term of Salmon & Warren 1994), and never less than ``bmax`` so that a target
    inside the node never meets its multipole.  ``"bmax"``: ``bmax / theta``.
    """
    if criterion == "cell":
        return np.maximum(tree.cell / theta + tree.delta, tree.bmax * (1.0 + 1e-12))
    if criterion == "bmax":
        return tree.bmax / theta
    raise ValueError(f"unknown opening criterion {criterion!r}; use 'cell' or 'bmax'")


def target_groups(tree: Tree, active: np.ndarray, group_size: int, return_order: bool = False):
    """Split the targets into groups that share one tree walk.

    The groups are the topmost tree nodes holding at most ``group_size`` of
    the active particles (``gravity_kernels.group_nodes``); each group's
    members are walked together, and a node is accepted as a multipole only if
    the criterion holds for the group's whole bounding box.

    Returns
    -------
    groups : (G,) int64
        Group node of each non-empty group.
    group_ptr : (G + 1,) int64
        CSR offsets into ``targets``.
    targets : (M,) int64
        ``active`` reordered by group (tree order).
    by_slot : (M,) int64, only with ``return_order``
        ``targets == active[by_slot]``.
    """
    n = tree.order.shape[0]
    rank = np.empty(n, dtype=np.int64)
    rank[tree.order] = np.arange(n, dtype=np.int64)
    slots = rank[active]
    by_slot = np.argsort(slots, kind="stable")
    targets = active[by_slot]
    slots = slots[by_slot]
    nodes, group_ptr = gk.group_nodes(slots, tree.start, tree.count, tree.next_node,
                                      tree.is_leaf, int(group_size))
    if return_order:
        return nodes, group_ptr, targets, by_slot
    return nodes, group_ptr, targets


def tree_gravity(tree: Tree, pos, mass, h, active=None, *, G: float, theta: float = DEFAULT_THETA,
                 form: int = FORM_KERNEL_H, eps_fixed: float = 0.0,
                 group_size: int = DEFAULT_GROUP_SIZE, criterion: str = "cell",
                 out: tuple[np.ndarray, np.ndarray] | None = None):
    """Softened gravitational acceleration and potential from the tree.

    Parameters
    ----------
    tree : Tree
        Octree built by ``build_tree(pos, mass, h)`` from these same particles;
        the sources (positions, masses, h) are the ones stored in the tree.
    pos : (N, 3) array
        Target positions (the unsorted particle array of ``build_tree``).
    mass : (N,) array
        Particle masses (checked for shape; the tree's copy is used).
    h : (N,) array
        Smoothing lengths of the targets (``eps = h`` form).
    active : (M,) int64 array, optional
        Indices of the targets; all particles when omitted.
    G : float
        Gravitational constant in the units of ``pos`` and ``mass``.
    theta : float
        Opening angle, ``l / (d - delta)`` limit (see the module docstring for
        its accuracy); the case parameter ``sph.theta``.
    form : int
        ``FORM_KERNEL_H``, ``FORM_KERNEL_FIXED`` or ``FORM_PLUMMER``.
    eps_fixed : float
        Softening length of the fixed forms (units of ``pos``).
    group_size : int
        Largest tree node whose active particles share one walk (see
        :func:`target_groups`).
    criterion : {"cell", "bmax"}
        Opening criterion (:func:`opening_radius`).
    out : (acc, pot), optional
        Arrays of shape (N, 3) and (N,) to write into; rows not in ``active``
        are left untouched.  New zero arrays when omitted.

    Returns
    -------
    acc : (N, 3) float64
        Acceleration [length time^-2]; zero (or untouched) outside ``active``.
    pot : (N,) float64
        Softened potential, negative, G included, the particle's own mass
        excluded: ``pot_i = -G sum_{j != i} m_j phi_ij``.  The potential energy
        of the system is ``0.5 sum_i m_i pot_i``.
    """
    _check_form(form, eps_fixed)
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    n = tree.order.shape[0]
    if pos.shape != (n, 3) or np.shape(mass) != (n,) or np.shape(h) != (n,):
        raise ValueError("pos, mass, h must match the particles the tree was built from")
    if not theta > 0.0:
        raise ValueError("theta must be > 0")
    h = np.ascontiguousarray(h, dtype=np.float64)
    if form == FORM_KERNEL_H and not np.all(h > 0.0):
        raise ValueError("eps = h softening needs h > 0 for every particle")
    act = _targets(active, n)
    if out is None:
        acc = np.zeros((n, 3))
        pot = np.zeros(n)
    else:
        acc, pot = out
    groups, group_ptr, act = target_groups(tree, act, group_size)
    r_open = opening_radius(tree, theta, criterion)
    gk.grouped_tree_walk(groups, group_ptr, act, pos, np.ascontiguousarray(mass, dtype=np.float64),
                         h, tree._replace(size=float(tree.size)), r_open,
                         gk.GravityLaw(int(form), float(eps_fixed), float(G)), acc, pot)
    return acc, pot


def direct_gravity(pos, mass, h, targets=None, *, G: float, form: int = FORM_KERNEL_H,
                   eps_fixed: float = 0.0):
    """Brute-force softened acceleration and potential (reference for the tree).

    Parameters and returns as :func:`tree_gravity`; cost O(M N), parallel
    over the targets.
    """
    _check_form(form, eps_fixed)
    pos = np.ascontiguousarray(pos, dtype=np.float64)
    n = pos.shape[0]
    mass = np.ascontiguousarray(mass, dtype=np.float64)
    h = np.zeros(n) if h is None else np.ascontiguousarray(h, dtype=np.float64)
    if pos.shape != (n, 3) or mass.shape != (n,) or h.shape != (n,):
        raise ValueError("pos (N, 3), mass (N,), h (N,) expected")
    act = _targets(targets, n)
    acc = np.zeros((n, 3))
    pot = np.zeros(n)
    gk.direct_sum(act, pos, mass, h, int(form), float(eps_fixed), float(G), acc, pot)
    return acc, pot
