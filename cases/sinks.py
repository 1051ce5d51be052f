"""Sink particles: the case's ``[sinks]`` keys and the state every method reports.

A sink stands for gas that has condensed below a method's resolution (Bate, Bonnell &
Price 1995): a point mass with a position, a velocity and a spin that accretes the
bound gas around it.  The keys are declared with the other case keys in
:mod:`cases.spec` (section ``[sinks]``) and read through :func:`sink_params`; the
defaults and their argument are in docs/cases.md ('Sinks').

:class:`SinkState` is what a solver's ``sinks()`` returns and what the run loop writes
to series.nc: plain numpy arrays in cgs.  Ids are handed out in creation order and
never reused, so that a sink keeps its name in the per-sink record of a run.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .spec import CaseSpec

__all__ = ["SinkParams", "sink_params", "SinkState"]


class SinkParams(NamedTuple):
    """The ``[sinks]`` keys of a case (cgs; see docs/cases.md, 'Sinks').

    Attributes
    ----------
    enabled : bool
        Sinks on; off means that no sink code runs at all.
    rho_create : float
        Creation density [g/cm^3]; 0 means the method's resolution limit
        (:meth:`creation_density`).
    accretion_radius : float
        SPH accretion radius [cm]; 0 means twice the smoothing length of a particle
        at the creation density.
    accretion_cells : float
        Grid accretion radius in cells of the finest level.
    softening : float
        Radius [cm] of the spline softening of sink gravity (Newtonian beyond it);
        0 means the method's accretion radius.
    """

    enabled: bool = False
    rho_create: float = 0.0
    accretion_radius: float = 0.0
    accretion_cells: float = 4.0
    softening: float = 0.0

    def creation_density(self, resolution_limit: float) -> float:
        """The creation density [g/cm^3]: the key, or ``resolution_limit`` when it is 0."""
        return self.rho_create if self.rho_create > 0.0 else float(resolution_limit)

    def softening_radius(self, accretion_radius: float) -> float:
        """The sink softening radius [cm]: the key, or ``accretion_radius`` when it is 0."""
        return self.softening if self.softening > 0.0 else float(accretion_radius)


def sink_params(spec: CaseSpec) -> SinkParams:
    """The validated ``[sinks]`` table of ``spec`` as a :class:`SinkParams`."""
    k = spec.sinks
    return SinkParams(enabled=bool(k.enabled), rho_create=float(k.rho_create),
                      accretion_radius=float(k.accretion_radius),
                      accretion_cells=float(k.accretion_cells), softening=float(k.softening))


#: The arrays of a :class:`SinkState`, their trailing shape and dtype.
_FIELDS: dict[str, tuple[tuple[int, ...], Any]] = {
    "ids": ((), np.int64), "mass": ((), np.float64), "pos": ((3,), np.float64),
    "vel": ((3,), np.float64), "spin": ((3,), np.float64), "t_form": ((), np.float64),
}


class SinkState:
    """The sinks of a run at one time (cgs).

    Attributes
    ----------
    ids : (n,) int64
        Stable ids (creation order, never reused).
    mass : (n,) float
        Mass [g].
    pos : (n, 3) float
        Position [cm].
    vel : (n, 3) float
        Velocity [cm/s].
    spin : (n, 3) float
        Spin: the angular momentum of the accreted gas about the sink [g cm^2/s].
    t_form : (n,) float
        Formation time [s].
    next_id : int
        The id the next sink will get (larger than every id ever used).
    """

    def __init__(self, ids, mass, pos, vel, spin, t_form, next_id: int | None = None):
        self.ids = np.ascontiguousarray(ids, dtype=np.int64).reshape(-1)
        self.mass = np.ascontiguousarray(mass, dtype=np.float64).reshape(-1)
        self.pos = np.ascontiguousarray(pos, dtype=np.float64).reshape(-1, 3)
        self.vel = np.ascontiguousarray(vel, dtype=np.float64).reshape(-1, 3)
        self.spin = np.ascontiguousarray(spin, dtype=np.float64).reshape(-1, 3)
        self.t_form = np.ascontiguousarray(t_form, dtype=np.float64).reshape(-1)
        n = self.ids.size
        for name in _FIELDS:
            if getattr(self, name).shape[0] != n:
                raise ValueError(f"SinkState.{name} has {getattr(self, name).shape[0]} rows, "
                                 f"ids has {n}")
        top = int(self.ids.max()) + 1 if n else 0
        self.next_id = top if next_id is None else max(int(next_id), top)

    @classmethod
    def empty(cls) -> SinkState:
        """No sinks."""
        return cls(np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)),
                   np.zeros((0, 3)), np.zeros(0))

    @property
    def n(self) -> int:
        """Number of sinks."""
        return int(self.ids.size)

    @property
    def total_mass(self) -> float:
        """Mass in sinks [g]."""
        return float(self.mass.sum())

    def momentum(self) -> np.ndarray:
        """Total linear momentum (3,) [g cm/s]."""
        return (self.mass[:, None] * self.vel).sum(axis=0)

    def angular_momentum(self, origin=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Total angular momentum (3,) about ``origin`` [g cm^2/s]: orbital plus spin."""
        r = self.pos - np.asarray(origin, dtype=np.float64)
        orbital = np.cross(r, self.mass[:, None] * self.vel).sum(axis=0)
        return orbital + self.spin.sum(axis=0)

    def copy(self) -> SinkState:
        """An independent copy."""
        return SinkState(self.ids.copy(), self.mass.copy(), self.pos.copy(), self.vel.copy(),
                         self.spin.copy(), self.t_form.copy(), self.next_id)

    def append(self, mass: float, pos, vel, spin, t_form: float) -> int:
        """Add one sink with a new id; returns the id."""
        sid = self.next_id
        self.ids = np.append(self.ids, np.int64(sid))
        self.mass = np.append(self.mass, float(mass))
        self.pos = np.vstack([self.pos, np.asarray(pos, dtype=np.float64).reshape(1, 3)])
        self.vel = np.vstack([self.vel, np.asarray(vel, dtype=np.float64).reshape(1, 3)])
        self.spin = np.vstack([self.spin, np.asarray(spin, dtype=np.float64).reshape(1, 3)])
        self.t_form = np.append(self.t_form, float(t_form))
        self.next_id = sid + 1
        return sid

    def remove(self, rows) -> None:
        """Drop the sinks at ``rows`` (e.g. after a merger); their ids are not reused."""
        keep = np.ones(self.n, dtype=bool)
        keep[np.asarray(rows, dtype=np.int64)] = False
        for name in _FIELDS:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[keep]))

    def to_arrays(self, prefix: str = "sinks_") -> dict[str, Any]:
        """The state as a flat dict of arrays and one scalar (for checkpoints)."""
        out: dict[str, Any] = {f"{prefix}{k}": getattr(self, k).copy() for k in _FIELDS}
        out[f"{prefix}next_id"] = int(self.next_id)
        return out

    @classmethod
    def from_arrays(cls, data: dict[str, Any], prefix: str = "sinks_") -> SinkState:
        """The inverse of :meth:`to_arrays`; an empty state when ``data`` holds no sinks
        (a checkpoint written before sinks existed)."""
        if f"{prefix}ids" not in data:
            return cls.empty()
        arrays = {k: np.asarray(data[f"{prefix}{k}"]) for k in _FIELDS}
        return cls(**arrays, next_id=int(data.get(f"{prefix}next_id", 0)))

    def __repr__(self) -> str:
        return f"SinkState(n={self.n}, mass={self.total_mass:.4g} g, ids={self.ids.tolist()})"
