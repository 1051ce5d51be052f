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

from cases.units import CodeUnits, G


@dataclass(frozen=True)
class PeerUnits(CodeUnits):
    """A peer's code units with their own time unit (cgs): its G need not be 1.

    ``length`` [cm], ``mass`` [g], ``time_unit`` [s]; velocity, density, energy ...
    follow from the three as in :class:`cases.units.CodeUnits`.
    """

    time_unit: float = 0.0

    @property
    def time(self) -> float:
        """Time unit [s]."""
        return self.time_unit

    @property
    def g_code(self) -> float:
        """The gravitational constant in these units, G mass time^2 / length^3
        (1 for sphgrid's code units; 1/(4 pi) for a run with 4 pi G = 1)."""
        return G * self.mass * self.time_unit**2 / self.length**3


def peer_units(length: float, mass: float, time: float | None = None) -> PeerUnits:
    """Units from a length [cm], a mass [g] and a time [s]; without ``time``, the one
    that makes G = 1 (``sqrt(length^3 / (G mass))``)."""
    for name, v in (("length", length), ("mass", mass), ("time", time)):
        if v is not None and not (v > 0 and np.isfinite(v)):
            raise ValueError(f"the {name} unit must be a positive number, not {v!r}")
    if time is None:
        time = CodeUnits(length, mass).time
    return PeerUnits(float(length), float(mass), float(time))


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
    sinks : cases.sinks.SinkState or None
        The peer's sink particles (cgs), None when the file holds none.
    """

    t: float
    pos: np.ndarray
    vel: np.ndarray
    mass: np.ndarray
    ids: np.ndarray
    h_peer: np.ndarray | None = None
    provenance: dict[str, Any] = field(default_factory=dict)
    sinks: Any = None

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
    #: True when the files carry no units, so the import may be given them
    #: (``open(path, spec, units=...)``, ``sphgrid import --unit-length ...``).
    accepts_units: ClassVar[bool] = False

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
