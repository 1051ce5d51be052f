"""A peer's particles measured with sphgrid's own SPH definitions.

The particles are loaded into an :class:`sph.simulation.SphSolver` of the case
(never stepped): its construction solves h and rho with sphgrid's grad-h
iteration (``h = h_fact (m/rho)^(1/3)``, ``h_fact`` from ``sph.n_neigh``,
``h_min`` from the case) and evaluates the tree potential, so rho_max, rho_cen
(the kernel estimate at the origin), the energies and l_z come from
:func:`sph.diagnostics.solver_diagnostics` and the snapshot from
:func:`sph.snapshot.write_snapshot`, exactly as for a sphgrid run.  The peer's
own smoothing length only seeds the h iteration.
"""

from __future__ import annotations

import numpy as np

from cases.ic_particles import Particles
from cases.spec import CaseSpec
from sph.diagnostics import solver_diagnostics
from sph.simulation import SphSolver
from sph.snapshot import write_snapshot

from .backends import ParticleSnapshot

#: Extra series values of the SPH diagnostics that describe a stepping run, not a state.
STEPPING_ONLY = ("n_bins", "dt_min")


class _MeasuredSolver(SphSolver):
    """An SphSolver whose first h-rho solve starts from given smoothing lengths."""

    def __init__(self, spec: CaseSpec, particles: Particles, h_guess: np.ndarray | None,
                 sinks=None):
        self._h_guess = h_guess
        super().__init__(spec, max_bins=1, particles=particles, sinks=sinks)

    def _accelerations(self, active, vel_pred=None):
        if self._h_guess is not None:
            self.h[:] = np.maximum(self._h_guess / self.units.length, 1e-12 * self.h)
            self._h_guess = None
        return super()._accelerations(active, vel_pred)


def measure(spec: CaseSpec, snap: ParticleSnapshot) -> SphSolver:
    """The solver holding ``snap`` at its time, densities and potential solved."""
    parts = Particles(pos=np.ascontiguousarray(snap.pos, dtype=float),
                      vel=np.ascontiguousarray(snap.vel, dtype=float),
                      mass=np.ascontiguousarray(snap.mass, dtype=float))
    solver = _MeasuredSolver(spec, parts, snap.h_peer, sinks=snap.sinks)
    solver.ids = np.asarray(snap.ids, dtype=np.int64)
    solver.state.t = snap.t / solver.units.time
    solver.t_drift = solver.state.t
    return solver


def series_row(solver: SphSolver) -> dict[str, float]:
    """The series values of the measured state (cgs), stepping-only extras left out."""
    row = solver_diagnostics(solver)
    for k in STEPPING_ONLY:
        row.pop(k, None)
    return row


def sinks(solver: SphSolver):
    """The sinks of the measured state (cgs; None when there are none)."""
    state = solver.sinks()
    return state if state.n else None


def write(solver: SphSolver, path, attrs) -> None:
    """sphgrid's SPH snapshot of the measured state."""
    write_snapshot(solver, path, attrs)


def series_attrs(solver: SphSolver) -> dict:
    """The run attributes of sphgrid's SPH runs (rho_crit of eq. 7 at the peer's N, ...)."""
    return solver.series_attrs()
