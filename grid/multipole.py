"""Boundary values of the potential on a level's outer faces.

The base level takes its Dirichlet values from a multipole expansion of its
mass about the centre of mass (monopole, dipole and quadrupole), evaluated at
the centre of every boundary face; see ``docs/poisson.md``.  This module also
holds the face geometry shared with the child levels, whose values come from
their parent's potential (:func:`interpolated_faces`).

Faces are numbered (x-, x+, y-, y+, z-, z+); face ``f`` of a level with cells
(nx, ny, nz) carries an array of shape (ny, nz), (nx, nz) or (nx, ny).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .poisson_kernels import (
    DIRICHLET,
    NEUMANN,
    PERIODIC,
    interpolate_cubic,
    mass_moments,
    multipole_potential,
)

#: Face names in storage order.
FACE_NAMES = ("x-", "x+", "y-", "y+", "z-", "z+")


def boundary_codes(*, periodic: bool = False, mirror_z: bool = False) -> np.ndarray:
    """Per-face boundary codes, int64 array (6,).

    Periodic on every face, or Dirichlet on every face except z- when the
    z = 0 plane is a mirror (Neumann).
    """
    if periodic:
        if mirror_z:
            raise ValueError("periodic and mirror_z cannot be combined")
        return np.full(6, PERIODIC, np.int64)
    codes = np.full(6, DIRICHLET, np.int64)
    if mirror_z:
        codes[4] = NEUMANN
    return codes


def face_shape(shape: tuple[int, int, int], face: int) -> tuple[int, int]:
    """Shape of the value array on ``face`` of a level with cells ``shape``."""
    axis = face // 2
    return tuple(n for a, n in enumerate(shape) if a != axis)


@functools.lru_cache(maxsize=256)
def face_points(geometry, face: int) -> np.ndarray:
    """Centres of the boundary faces on side ``face``, float64 array (n, 3) [cm].

    The normal coordinate is the level's lower or upper edge, the two tangential
    ones run over the cell centres (C order of :func:`face_shape`).  Made once per
    geometry and face (every Poisson solve asks again) and read-only.
    """
    axis = face // 2
    edge = geometry.origin[axis] if face % 2 == 0 else geometry.upper[axis]
    coords = [geometry.centres(a) for a in range(3)]
    coords[axis] = np.array([edge])
    grids = np.meshgrid(*coords, indexing="ij")
    points = np.stack([g.ravel() for g in grids], axis=1)
    points.setflags(write=False)
    return points


@dataclass(frozen=True)
class Multipole:
    """Mass moments about the centre of mass.

    Attributes
    ----------
    mass : float
        Total mass [g].
    centre : numpy.ndarray (3,)
        Centre of mass [cm].
    dipole : numpy.ndarray (3,)
        Dipole moment about ``centre`` [g cm] (zero up to round-off).
    quadrupole : numpy.ndarray (3, 3)
        Traceless quadrupole Q_ab = sum m (3 x_a x_b - x^2 delta_ab) about
        ``centre`` [g cm^2].
    """

    mass: float
    centre: np.ndarray
    dipole: np.ndarray
    quadrupole: np.ndarray


def multipole_moments(rho: np.ndarray, geometry, *, mirror_z: bool = False) -> Multipole:
    """Moments of a level's cell-centred density (cells as point masses).

    Parameters
    ----------
    rho : numpy.ndarray (nx, ny, nz)
        Density [g cm^-3].
    geometry : cases.geometry.LevelGeometry
        The level.
    mirror_z : bool
        Only z >= 0 stored; the image below z = 0 is included.
    """
    raw = mass_moments(np.ascontiguousarray(rho, dtype=np.float64),
                       np.asarray(geometry.origin, np.float64), float(geometry.dx),
                       bool(mirror_z))
    mass = raw[0]
    if not mass > 0.0:
        raise ValueError(f"the multipole expansion needs a positive mass, got {mass!r} g")
    centre = raw[1:4] / mass
    second = np.array([[raw[4], raw[7], raw[8]],
                       [raw[7], raw[5], raw[9]],
                       [raw[8], raw[9], raw[6]]])
    # Second moments about the centre of mass, then the traceless quadrupole.
    second = second - mass * np.outer(centre, centre)
    quad = 3.0 * second - np.trace(second) * np.eye(3)
    dipole = raw[1:4] - mass * centre
    return Multipole(float(mass), centre, dipole, quad)


def multipole_faces(rho: np.ndarray, geometry, grav: float, codes: np.ndarray, *,
                    mirror_z: bool = False) -> tuple[np.ndarray, ...]:
    """Potential on every Dirichlet face from the level's multipole expansion.

    Parameters
    ----------
    rho : numpy.ndarray (nx, ny, nz)
        Density [g cm^-3].
    geometry : cases.geometry.LevelGeometry
        The level (base).
    grav : float
        Gravitational constant [cm^3 g^-1 s^-2].
    codes : numpy.ndarray (6,)
        Face boundary codes (:func:`boundary_codes`).
    mirror_z : bool
        Only z >= 0 stored.

    Returns
    -------
    tuple of six numpy.ndarray
        Face potentials [erg g^-1] (empty arrays on non-Dirichlet faces).

    Notes
    -----
    The expansion is exact outside the mass up to the octupole and higher terms,
    relative size (a / r)^3 for mass within radius a of the centre; gas
    between the faces and the centre of mass beyond the face radius makes it
    an approximation there too.
    """
    moments = multipole_moments(rho, geometry, mirror_z=mirror_z)
    out = []
    for face in range(6):
        if codes[face] != DIRICHLET:
            out.append(np.empty((0, 0)))
            continue
        values = multipole_potential(face_points(geometry, face), moments.centre,
                                     moments.mass, moments.dipole, moments.quadrupole,
                                     float(grav))
        out.append(values.reshape(face_shape(geometry.shape, face)))
    return tuple(out)


def interpolated_faces(phi_parent: np.ndarray, parent, child, codes: np.ndarray, *,
                       mirror_z: bool = False) -> tuple[np.ndarray, ...]:
    """Potential on a child's Dirichlet faces, interpolated from its parent.

    The child's faces lie on parent faces (``cases/geometry.py``), so along the
    normal the value sits half-way between two parent centres and the cubic
    weights are (-1, 9, 9, -1)/16; along the face, tricubic Lagrange weights
    (error O(dx_parent^4)).

    Parameters
    ----------
    phi_parent : numpy.ndarray
        Parent potential [erg g^-1], shape ``parent.shape``.
    parent, child : cases.geometry.LevelGeometry
    codes : numpy.ndarray (6,)
        The child's face boundary codes.
    mirror_z : bool
        Both levels store z >= 0 only; the parent is continued evenly below 0.

    Returns
    -------
    tuple of six numpy.ndarray
        Face potentials [erg g^-1] (empty arrays on non-Dirichlet faces).
    """
    phi_parent = np.ascontiguousarray(phi_parent, dtype=np.float64)
    origin = np.asarray(parent.origin, np.float64)
    out = []
    for face in range(6):
        if codes[face] != DIRICHLET:
            out.append(np.empty((0, 0)))
            continue
        values = interpolate_cubic(phi_parent, origin, float(parent.dx),
                                   face_points(child, face), bool(mirror_z))
        out.append(values.reshape(face_shape(child.shape, face)))
    return tuple(out)
