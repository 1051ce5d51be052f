"""One importer per peer format behind one interface, and their registry.

A backend (in the manner of xarray's backends) says whether it can open a file
(:meth:`Backend.guess_can_open`, from the file's first bytes or layout, never
from its name alone) and opens one snapshot into a :class:`ParticleSnapshot`
or a :class:`MeshSnapshot` (cgs, origin at the cloud centre).  The importer
(:mod:`interop.importer`) measures either kind with sphgrid's own definitions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np


@dataclass
class ParticleSnapshot:
    """Gas particles of one peer snapshot (cgs, origin at the cloud centre).

    Attributes
    ----------
    t : float
        Time [s].
    pos, vel : (N, 3) float64
        Positions [cm] and velocities [cm/s].
    mass : (N,) float64
        Masses [g].
    ids : (N,) int64
        Particle identifiers (0-based, as the peer numbers them minus its offset).
    h_peer : (N,) float64 or None
        The peer's smoothing length converted to sphgrid's h (kernel support 2h),
        used as the starting guess of sphgrid's own h-rho solve.
    provenance : dict
        What the file says: code, version, parameters as read.
    """

    t: float
    pos: np.ndarray
    vel: np.ndarray
    mass: np.ndarray
    ids: np.ndarray
    h_peer: np.ndarray | None = None
    provenance: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of particles."""
        return int(self.mass.size)


@dataclass
class MeshBlock:
    """One block of cells: lower corner [cm], cell size [cm], cell-centred fields.

    ``rho`` has shape (nx, ny, nz) (x first); ``mom`` (3, nx, ny, nz) holds the
    momentum density [g/(cm^2 s)]; ``phi`` the gravitational potential [erg/g]
    when the file has it; ``level`` is the refinement level (0: root).
    """

    lower: np.ndarray
    dx: float
    level: int
    rho: np.ndarray
    mom: np.ndarray
    phi: np.ndarray | None = None


@dataclass
class MeshSnapshot:
    """Cell-centred gas on (possibly refined) blocks of one peer snapshot (cgs)."""

    t: float
    blocks: list[MeshBlock]
    provenance: dict[str, Any] = field(default_factory=dict)


class Backend:
    """A peer format: its name, kind and how to recognise and open its files."""

    #: The format name used on the command line.
    name: ClassVar[str] = ""
    #: 'sph' (particles) or 'grid' (a mesh): the run folder's solver kind.
    kind: ClassVar[str] = ""
    #: The peer code(s) this format belongs to (for provenance and messages).
    code: ClassVar[str] = ""

    def guess_can_open(self, path: Path) -> bool:
        """True when ``path`` looks like a file of this format (cheap; reads the start)."""
        raise NotImplementedError

    def open(self, path: Path, spec=None) -> ParticleSnapshot | MeshSnapshot:
        """Read one snapshot; raise :class:`PeerFileError` naming the file on failure.

        ``spec`` (the case the peer ran) supplies units a format does not store."""
        raise NotImplementedError


_REGISTRY: dict[str, Backend] = {}


def register(backend: Backend) -> Backend:
    """Add a backend to the registry (by its name)."""
    _REGISTRY[backend.name] = backend
    return backend
