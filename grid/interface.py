"""The pressure force on a parent's faces at its child's boundary (docs/grid.md,
"The pressure force across a level boundary").

The source step accelerates a parent face between an uncovered cell u and a covered cell
c with the centred difference (P_c - P_u) / dx, P_c from the restricted density (the mean
of the child's two cell layers next to the face, at ratio 2).  The mass that face carries
after refluxing goes into the child's first layer only.  The two operators are then not
adjoint (minus the transpose of each other in the volume-weighted inner product), and a
level boundary across the flow amplifies sound waves in gas at rest: 1.0017 per step in
``tools/subcycle_stability.py --case square``.  With ``grid.interface_pressure =
"fine_layer"`` the face reads the mean pressure of the child's layer next to it, at that
layer's distance from the uncovered cell's centre, (1 + 1/ratio) dx / 2:

    dv/dt = -(P_layer - P_u) / (d rho_f),   d = (1 + 1/ratio) dx / 2,

the adjoint of the refluxed divergence, which keeps the linear step neutral (max |lambda|
= 1 to round-off).  The viscous pressure and the gravity term keep the parent's own
difference.  With Truelove heating each level's effective pressure has its own dx
(grid.heating); the layer's pressure is the child's, the one its cells evolve with.

The global step (serial and distributed) applies it; the subcycled step (grid.subcycle)
keeps the restricted difference: its substeps couple the levels at different times, so
the fine-layer force is not its adjoint either, and there it makes the quiet-gas growth
faster (docs/grid.md).
"""

from __future__ import annotations

import numpy as np

from . import source_kernels as sk
from .ghosts import _touches
from .levels import VELOCITIES, Level

MODES = ("fine_layer", "restricted")


def layer_pressure(child: Level, axis: int, index: int, lo_t, hi_t, eos: np.ndarray,
                   heat: np.ndarray) -> np.ndarray:
    """Mean effective pressure [dyn/cm^2] of the child's cell layer ``index`` (ghosted)
    along ``axis``, over [lo_t, hi_t) on the two other axes (ghosted indices, whole parent
    faces), one value per parent face: shape ((hi - lo) / ratio, ...)."""
    r = child.ratio
    t = [a for a in range(3) if a != axis]
    sl = [slice(None)] * 3
    sl[axis] = index
    for a, lo, hi in zip(t, lo_t, hi_t):
        sl[a] = slice(lo, hi)
    rho = np.ascontiguousarray(child.rho[tuple(sl)])
    p = np.empty_like(rho)
    sk.plane_pressures(rho, eos, heat, p)
    m1, m2 = p.shape
    return p.reshape(m1 // r, r, m2 // r, r).mean(axis=(1, 3))


def kick_faces(parent: Level, axis: int, side: str, sl_face, sl_unc, sl_cov,
               p_layer: np.ndarray, dt: float, eos: np.ndarray, heat: np.ndarray,
               ratio: int) -> None:
    """Replace the pressure part of the source step of duration ``dt`` [s] on the parent
    faces ``sl_face`` (uncovered cells ``sl_unc``, covered ``sl_cov``) by the fine-layer
    difference; ``p_layer`` has the faces' shape."""
    rho_u = np.ascontiguousarray(parent.rho[sl_unc])
    rho_c = np.ascontiguousarray(parent.rho[sl_cov])
    p_u, p_c = np.empty_like(rho_u), np.empty_like(rho_c)
    sk.plane_pressures(rho_u, eos, heat, p_u)
    sk.plane_pressures(rho_c, eos, heat, p_c)
    d = 0.5 * (1.0 + 1.0 / ratio)
    sign = 1.0 if side == "lo" else -1.0  # the face's difference is sign * (c - u)
    rf = 0.5 * (rho_u + rho_c)
    v = getattr(parent, VELOCITIES[axis])
    v[sl_face] -= sign * dt / parent.dx * ((p_layer - p_u) / d - (p_c - p_u)) / rf


def interface_slices(parent: Level, child: Level, axis: int, side: str):
    """(face, uncovered cells, covered cells) slices of the parent on the child's ``side``
    along ``axis`` (serial levels, ghosted indices)."""
    lo, hi = child.covered()
    face = lo[axis] if side == "lo" else hi[axis]
    unc = face - 1 if side == "lo" else face
    cov = face if side == "lo" else face - 1
    out = []
    for index in (face, unc, cov):
        sl = [slice(a, b) for a, b in zip(lo, hi)]
        sl[axis] = index
        out.append(tuple(sl))
    return tuple(out)


def on_base_boundary(child: Level, base: Level, axis: int, side: str) -> bool:
    """True when the child's ``side`` lies on the base's boundary (the mirror plane, or a
    periodic axis the child spans): no parent face lies across it."""
    return _touches(child, base, axis, "lower" if side == "lo" else "upper")


def interface_kick(levels: list[Level], dt: float, eos: np.ndarray, heats) -> None:
    """The fine-layer pressure force on every parent's faces at its child's boundaries,
    after the source step of duration ``dt`` [s] of all levels (serial levels)."""
    for k in range(len(levels) - 1):
        level_interface_kick(levels, k, dt, eos, heats)


def level_interface_kick(levels: list[Level], k: int, dt: float, eos: np.ndarray,
                         heats) -> None:
    """:func:`interface_kick` for parent k alone (its child at the same time)."""
    parent, child = levels[k], levels[k + 1]
    for axis in range(3):
        for side in ("lo", "hi"):
            if on_base_boundary(child, levels[0], axis, side):
                continue
            sl_face, sl_unc, sl_cov = interface_slices(parent, child, axis, side)
            g = child.ng
            index = g if side == "lo" else g + child.n[axis] - 1
            t = [a for a in range(3) if a != axis]
            p_layer = layer_pressure(child, axis, index, [g, g],
                                     [g + child.n[a] for a in t], eos, heats[k + 1])
            kick_faces(parent, axis, side, sl_face, sl_unc, sl_cov, p_layer, dt, eos,
                       heats[k], child.ratio)
