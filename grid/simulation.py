"""The grid solver object: nested-grid isothermal hydrodynamics with self-gravity.

:class:`GridSimulation` answers the solver interface of :mod:`cases.solver`; the
functions above it orchestrate the kernels of :mod:`grid.source_kernels`,
:mod:`grid.transport_kernels` and :mod:`grid.boundary_kernels`.  :func:`build_solver`
builds one from a case spec (levels from :mod:`cases.geometry`, fields from
:mod:`cases.ic_grid`, gravity from :mod:`grid.poisson` when it is importable).

A global step of size dt on every level (the finest level's dx sets dt):

1. ghosts of all levels (base from the physical boundaries, children from the parent);
2. source step on every level (pressure, viscosity, gravity from phi), over dt
   (``grid.time_scheme = "zeus"``) or dt / 2 (``"second_order"``); a parent's faces on
   its child's boundary then take the pressure force of the child's adjacent cell layer
   (``grid.interface_pressure = "fine_layer"``, :mod:`grid.interface`);
3. three transport sweeps, x-y-z on even steps and z-y-x on odd steps, with the ghosts of
   all levels refreshed before each sweep and the parents' mass refluxed at the child
   boundaries after it;
4. restriction of every child onto its parent, finest first;
5. the Poisson solve for the new density, and with Strang splitting the second half
   source step with that potential (the state at the end of a step is synchronous:
   density and velocities at the same time).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numba
import numpy as np

from cases.derived import rho0
from cases.eos import EosParams, eos_params
from cases.errors import UserError
from cases.geometry import level_geometries
from cases.ic_grid import make_grid_levels
from cases.sinks import SinkState, sink_params
from cases.solver import NumericalFailure, Solver
from cases.spec import CaseSpec
from cases.units import G

from .diagnostics import coverage_weights, hierarchy_diagnostics
from .ghosts import _touches, fill_ghosts
from .heating import heating_params, jeans_statistics
from .interface import MODES as INTERFACE_MODES
from .interface import interface_kick
from .levels import (
    VELOCITIES,
    Level,
    ScratchPool,
    default_storage,
    levels_from_fields,
)
from .operators import boundary_fluxes, reflux, restrict, source_step, sweep_order, transport_sweep
from .sinks import GridSinks
from .timestep import inverse_time_step, step_to_stop

log = logging.getLogger("sphgrid.grid")

try:  # the multigrid solver needs petsc4py; without it the grid runs without gravity
    from .poisson import PoissonError
except ImportError:  # pragma: no cover - depends on the installation
    PoissonError = ()  # nothing to catch: no Poisson solve can fail

#: Below this many cells per level the kernels run on one thread: launching the thread
#: team costs more than the loop (milliseconds on a loaded machine).
PARALLEL_MIN_CELLS = 100_000

#: Steps between Jeans-number checks (each check is one pass over the cells).
JEANS_CHECK_EVERY = 10

Gravity = Callable[[list[np.ndarray]], list[np.ndarray]]

#: reported once by a subcycled run with the ZEUS step (docs/grid.md, "The base step and
#: the time scheme")
SUBCYCLED_ZEUS_NOTE = (
    "time refinement with the first-order ZEUS step: every level makes the scheme's "
    "first-order time error at its own step, the base level's up to output.every (bb93 "
    "at output.every = 0.01 runs 0.002-0.005 t_ff ahead of the global step); "
    "grid.time_scheme = 'second_order' removes it")

#: reported once by every subcycled run with more than one level (docs/grid.md,
#: "Sound waves in quiet gas across subcycled levels")
SUBCYCLED_QUIET_GAS_NOTE = (
    "time refinement: the coupling of levels with their own steps amplifies sound waves "
    "in gas at rest (1e-10 noise across a child grows 3e9x in 300 base steps with the "
    "ZEUS step, 65x in 600 with the second-order step, at Courant 0.5); where the "
    "flow is quiet, check against grid.time_refinement = 'global'")

#: reported once by a run whose steps are cut at the stops (grid.steps_to_stop = clip;
#: docs/grid.md, "Steps to a stop")
CLIPPED_STEPS_NOTE = (
    "steps cut short at each output (grid.steps_to_stop = 'clip'): the periodic step "
    "pattern drives grid-scale sound waves in quiet gas (a uniform medium with 1e-10 "
    "noise reaches O(0.1) in 300 steps at Courant 0.5); 'even' keeps them at their "
    "amplitude")

#: reported once by a run with a level that spans a periodic axis of the base (docs/grid.md,
#: "The pressure force across a level boundary")
PERIODIC_SPAN_NOTE = (
    "a refined level spans a periodic axis of the base: it is coupled across that axis "
    "through the parent's own faces (restricted densities on both sides), which amplifies "
    "sound waves in quiet gas (1e-10 noise grows 49x in 4000 steps at Courant 0.5 when "
    "the flow varies along that axis); a level inside the base is not affected")


class GridSimulation(Solver):
    """Nested-grid hydro state and its time stepping (the solver interface of cases.solver).

    Parameters
    ----------
    levels : list of Level
        Base first; each level is the parent of the next.
    eos : cases.eos.EosParams (or 4 numbers: kind, cs^2, rho_1, rho_2)
        :func:`cases.eos.eos_params`.
    courant, viscosity : float
        Courant number and the von Neumann-Richtmyer coefficient C_visc.
    heating : bool
        Truelove heating on/off; ``heating_eta`` its Jeans number eta_p.
    boundaries : ((str, str), (str, str), (str, str))
        Base boundary kinds per axis (lower, upper): outflow | reflect | periodic.
    gravity : callable or None
        ``phi_levels = gravity(rho_levels)`` on active arrays (cgs); None: no gravity.
    """

    name = "grid"
    unit = "cells"
    supports_checkpoints = True
    #: runs on several MPI ranks (mpiexec), its levels spread over them (grid.distributed)
    supports_ranks = True

    def __init__(self, levels: list[Level], eos: np.ndarray, *, courant: float = 0.5,
                 viscosity: float = 0.1, heating: bool = False, heating_eta: float = 0.5,
                 boundaries=(("outflow", "outflow"),) * 3, gravity: Gravity | None = None,
                 g_const: float = G, t_unit: float = 1.0, case: str = "",
                 gravity_stats: Callable[[], dict] | None = None,
                 time_refinement: str = "global", sinks: GridSinks | None = None,
                 time_scheme: str = "zeus", reflux: str = "mass_momentum",
                 steps_to_stop: str = "even", interface_pressure: str = "fine_layer"):
        self.levels = levels
        self.eos = EosParams(*(float(x) for x in eos))
        self.courant = courant
        self.viscosity = viscosity
        self.heating = heating
        self.heating_eta = heating_eta
        self.boundaries = tuple(tuple(b) for b in boundaries)
        self.mirror = self.boundaries[2][0] == "reflect"
        self.gravity = gravity
        self.gravity_stats = gravity_stats
        self.g_const = g_const
        self.t_unit = t_unit
        self.case = case
        if time_refinement not in ("global", "subcycle"):
            raise ValueError(f"time_refinement = {time_refinement!r}: global | subcycle")
        self.time_refinement = time_refinement
        if steps_to_stop not in ("even", "clip"):
            raise ValueError(f"steps_to_stop = {steps_to_stop!r}: even | clip")
        #: how the steps approach the next stop (grid.timestep.step_to_stop)
        self.steps_to_stop = steps_to_stop
        if interface_pressure not in INTERFACE_MODES:
            raise ValueError(f"interface_pressure = {interface_pressure!r}: "
                             + " | ".join(INTERFACE_MODES))
        #: the pressure force on a parent's faces at its child's boundary (grid.interface)
        self.interface_pressure = interface_pressure
        if reflux not in ("mass_momentum", "mass"):
            raise ValueError(f"reflux = {reflux!r}: mass_momentum | mass")
        #: what the subcycled step refluxes (the global step refluxes the mass only)
        self.reflux = reflux
        if time_scheme not in ("zeus", "second_order"):
            raise ValueError(f"time_scheme = {time_scheme!r}: zeus | second_order")
        self.time_scheme = time_scheme
        #: fraction of the step the source step at its start applies (Strang: the other
        #: half closes the step, with the potential of the new density)
        self.opening_kick = 0.5 if time_scheme == "second_order" else 1.0
        #: 1: face densities and velocities of the mass flux advanced by half a step
        self.compression = 1.0 if time_scheme == "second_order" else 0.0
        if sinks is not None and time_refinement == "subcycle" and len(levels) > 1:
            raise UserError("sinks are not supported with grid.time_refinement = 'subcycle' "
                            "(the sinks move with the global step): use 'global'")
        self.sink_system = sinks  # grid.sinks.GridSinks or None (no sink code runs)
        self.subcycler = None  # grid.subcycle.Subcycler, built at the first step
        self.t = 0.0
        self.steps = 0
        self.dt = 0.0
        self.mass_outflow = 0.0
        self._rho_max = 0.0
        self.heat = [heating_params(heating, lev.dx, heating_eta, g_const) for lev in levels]
        self.dist = None  # grid.distributed.Distributed when the levels span several ranks
        if levels[0].layout is not None:
            from .distributed import Distributed, coverage_weights_local

            if time_refinement == "subcycle" and len(levels) > 1:
                raise UserError("grid.time_refinement = 'subcycle' runs on one MPI rank "
                                "only; use 'global' with several ranks")
            if sinks is not None:
                raise UserError("grid sinks run on one MPI rank only (the sinks' regions "
                                "are not exchanged between ranks): run without mpiexec "
                                "or with sinks.enabled = false")
            self.dist = Distributed(levels, self.boundaries)
            self.weights = coverage_weights_local(levels, self.mirror)
        else:
            self.weights = coverage_weights(levels, self.mirror)
        self.jeans_alarm: dict[str, Any] | None = None
        self.log_sink: Callable[[str], None] | None = None
        #: the Poisson settings in effect have been written to the log
        self._poisson_setup_logged = False
        self._jeans: dict[str, float] = {}
        self._events: list[str] = []
        if time_refinement == "subcycle" and len(levels) > 1:
            if time_scheme == "zeus":
                self._report(SUBCYCLED_ZEUS_NOTE)
            self._report(SUBCYCLED_QUIET_GAS_NOTE)
        if steps_to_stop == "clip":
            self._report(CLIPPED_STEPS_NOTE)
        if any(b == ("periodic", "periodic") and _touches(lev, levels[0], ax, "lower")
               and _touches(lev, levels[0], ax, "upper")
               for lev in levels[1:] for ax, b in enumerate(self.boundaries)):
            self._report(PERIODIC_SPAN_NOTE)
        self.poisson = None  # the NestedPoisson behind ``gravity`` (warm start in checkpoints)
        #: wall seconds spent in each part of the steps so far (whole-run profile)
        self.timing = {"time_step_seconds": 0.0, "source_seconds": 0.0,
                       "transport_seconds": 0.0, "gravity_seconds": 0.0}
        if self.dist is None:
            restrict(self.levels)
            fill_ghosts(self.levels, self.boundaries)
        else:
            self.dist.restrict()
            self.dist.fill_ghosts()
        self._solve_gravity()

    # --- stepping -----------------------------------------------------------------------
    def _solve_gravity(self) -> None:
        if self.gravity is None:
            return
        try:
            if self.dist is not None:
                from . import distributed

                distributed.solve_gravity(self)
                self._log_gravity_stats()
                return
            rhos = [np.ascontiguousarray(lev.active("rho")) for lev in self.levels]
            if self.sink_system is not None:
                rhos = self.sink_system.deposit(self.levels, rhos)
            if self.poisson is not None:
                self.poisson.solve(rhos, t=self.t,
                                   out=[lev.active("phi") for lev in self.levels])
            else:
                for lev, phi in zip(self.levels, self.gravity(rhos)):
                    lev.active("phi")[...] = phi
        except PoissonError as exc:
            where, _, detail = str(exc).partition(": ")
            raise NumericalFailure("Poisson solve", where, self.t, self.steps, detail) from None
        self._log_gravity_stats()
        fill_ghosts(self.levels, self.boundaries, names=("phi",))

    def time_step(self) -> float:
        """Courant, viscous and acceleration limits over all levels [s]."""
        if self.dist is not None:
            from . import distributed

            return distributed.time_step(self)
        inv = 0.0
        for lev, heat in zip(self.levels, self.heat):
            lo, hi = lev.bounds()
            inv = max(inv, inverse_time_step(lev.rho, lev.vx, lev.vy, lev.vz, lev.phi, self.eos,
                                             heat, self.viscosity, lev.dx, lo, hi))
        dt = self.courant / inv if inv > 0 else math.inf
        if self.sink_system is not None:
            inv_sinks = self.sink_system.inverse_time_step(self.levels)
            dt = min(dt, 1.0 / inv_sinks) if inv_sinks > 0 else dt
        return dt

    def step(self, t_stop: float) -> int:
        """Advance all levels by one global step, never beyond ``t_stop`` [s].

        Returns the number of cell updates (active cells of all levels).
        """
        big = max(lev.cells for lev in self.levels) >= PARALLEL_MIN_CELLS
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS if big else 1)
        if self.time_refinement == "subcycle" and len(self.levels) > 1:
            return self._subcycled_step(t_stop)
        if self.dist is not None:
            return self._distributed_step(t_stop)
        t0 = time.perf_counter()
        dt = step_to_stop(self.time_step(), t_stop - self.t, self.steps_to_stop)
        if not dt > 0:
            raise ValueError(f"no time left to step: t = {self.t}, t_stop = {t_stop}")
        t1 = time.perf_counter()
        self._source_steps(self.opening_kick * dt)
        if self.sink_system is not None:
            self.sink_system.kick_drift(self.levels, dt, self.t + dt, self.steps + 1)
        t2 = time.perf_counter()
        for m, axis in enumerate(sweep_order(self.steps)):
            # the source step changed only velocities: the density ghosts are still valid
            fill_ghosts(self.levels, self.boundaries, names=VELOCITIES if m == 0 else
                        ("rho", *VELOCITIES))
            fluxes = []
            for k, lev in enumerate(self.levels):
                out = transport_sweep(lev, axis, dt, self.compression)
                fluxes.append(boundary_fluxes(self.levels, k, axis))
                if k == 0:
                    self.mass_outflow += out * (2.0 if self.mirror else 1.0)
            reflux(self.levels, fluxes, axis, dt, self.boundaries)
        restrict(self.levels)
        fill_ghosts(self.levels, self.boundaries)
        self.t += dt
        self.dt = dt
        self.steps += 1
        t3 = time.perf_counter()
        if self.sink_system is not None:
            self._sink_accretion_and_creation()
        self._solve_gravity()
        t4 = time.perf_counter()
        self._closing_kick(dt)
        tm = self.timing
        tm["time_step_seconds"] += t1 - t0
        tm["source_seconds"] += t2 - t1 + time.perf_counter() - t4
        tm["transport_seconds"] += t3 - t2
        tm["gravity_seconds"] += t4 - t3
        self._rho_max = max(float(lev.active("rho").max()) for lev in self.levels)
        if self.steps % JEANS_CHECK_EVERY == 0:
            self._check_jeans()
        return sum(lev.cells for lev in self.levels)

    def _sink_accretion_and_creation(self) -> None:
        """Accretion onto the sinks, then new sinks (grid.sinks); the parents are
        re-restricted when gas was removed from the finest level."""
        changed = self.sink_system.accrete_all(self.levels)
        for message in self.sink_system.create(self.levels, self.eos,
                                               self.heat[self.sink_system.finest], self.t):
            self._report(message)
            changed = True
        if changed:
            restrict(self.levels)
            fill_ghosts(self.levels, self.boundaries)

    def _source_steps(self, dt: float) -> None:
        """The source step of duration ``dt`` [s] on every level, then the fine-layer
        pressure force on the parents' faces at the level boundaries (grid.interface)."""
        for lev, heat in zip(self.levels, self.heat):
            source_step(lev, dt, self.eos, heat, self.viscosity)
        if self.interface_pressure != "fine_layer" or len(self.levels) == 1:
            return
        if self.dist is None:
            interface_kick(self.levels, dt, self.eos, self.heat)
        else:
            self.dist.interface_kick(dt, self.eos, self.heat)

    def _closing_kick(self, dt: float) -> None:
        """The second half source step of the second-order scheme (Strang splitting), with
        the potential just solved for the new density; the velocity ghosts are refilled
        for the next step's opening half (its viscous pressures read them).  Nothing with
        the ZEUS scheme."""
        if self.opening_kick == 1.0:
            return
        self._source_steps((1.0 - self.opening_kick) * dt)
        if self.dist is None:
            fill_ghosts(self.levels, self.boundaries, names=VELOCITIES)
        else:
            self.dist.fill_ghosts(VELOCITIES)

    def _distributed_step(self, t_stop: float) -> int:
        """The global step on levels spread over several ranks (grid.distributed)."""
        from . import distributed

        comm0 = distributed.COUNTERS["seconds"]
        dt, (t0, t1, t2, t3) = distributed.step(self, t_stop)
        self._solve_gravity()
        t4 = time.perf_counter()
        self._closing_kick(dt)
        tm = self.timing
        # a part of the transport and gravity times, not a separate one
        tm["exchange_seconds"] = (tm.get("exchange_seconds", 0.0)
                                  + distributed.COUNTERS["seconds"] - comm0)
        tm["time_step_seconds"] += t1 - t0
        tm["source_seconds"] += t2 - t1 + time.perf_counter() - t4
        tm["transport_seconds"] += t3 - t2
        tm["gravity_seconds"] += t4 - t3
        self._rho_max = distributed.rho_max(self)
        if self.steps % JEANS_CHECK_EVERY == 0:
            self._check_jeans()
        return sum(lev.cells for lev in self.levels)

    def agree(self, value):
        """Rank 0's ``value`` on every rank (the run loop's wall-clock and signal
        decisions must be the same on all); ``value`` itself on one rank."""
        return value if self.dist is None else self.dist.agree(value)

    def _subcycled_step(self, t_stop: float) -> int:
        """One base-level step with every finer level subcycled (grid.subcycle)."""
        from .subcycle import Subcycler

        if self.subcycler is None:
            self.subcycler = Subcycler(self)
        t_end, cells = self.subcycler.step(t_stop)
        self.dt = t_end - self.t
        self.t = t_end
        self.steps += 1
        self._rho_max = max(float(lev.active("rho").max()) for lev in self.levels)
        if self.gravity is not None:
            self._log_gravity_stats()
        if self.steps % JEANS_CHECK_EVERY == 0:
            self._check_jeans()
        return cells

    @property
    def rho_max(self) -> float:
        """Largest density of all levels after the last step [g/cm^3]."""
        return self._rho_max

    @property
    def dt_min(self) -> float:
        """The last (global) time step [s]; the run loop compares it with time.dt_floor.
        Subcycled: the smallest step any level took in the last base step."""
        if not self.steps:
            return math.inf
        if self.subcycler is not None:
            return min(self.subcycler.dt)
        return self.dt

    def dt_min_where(self) -> str:
        """Where the time step is set (one global step over all levels, or the level
        with the smallest subcycled step)."""
        if self.subcycler is not None:
            k = int(np.argmin(self.subcycler.dt))
            return f"level {k} (subcycled, {self.subcycler.steps[k]} steps)"
        return f"the global step of all {len(self.levels)} levels"

    def check_state(self) -> None:
        """Raise NumericalFailure at the first NaN, infinite or non-positive density."""
        if self.dist is not None:
            from . import distributed

            distributed.check_state(self)
            return
        for k, lev in enumerate(self.levels):
            rho = lev.active("rho")
            bad = ~(rho > 0) | ~np.isfinite(rho)
            if bad.any():
                idx = np.unravel_index(int(np.argmax(bad)), rho.shape)
                pos = [float(lev.geometry.centres(a)[idx[a]]) for a in range(3)]
                raise NumericalFailure(
                    "density", f"level {k} cell {tuple(int(i) for i in idx)} at x = "
                    f"({pos[0]:.3e}, {pos[1]:.3e}, {pos[2]:.3e}) cm", self.t, self.steps,
                    f"rho = {rho[idx]}")

    # --- Jeans guard --------------------------------------------------------------------
    def _check_jeans(self) -> dict[str, float]:
        """Jeans numbers of every level (cells not covered by a finer level); records the
        first time J > eta_p without heating."""
        if self.dist is not None:
            from . import distributed

            return distributed.jeans_check(self)
        out: dict[str, float] = {}
        n_heated = 0
        j_eff = 0.0
        for k, lev in enumerate(self.levels):
            lo, hi = lev.bounds()
            j0, j1, nh = jeans_statistics(lev.rho, self.weights[k], self.eos, self.heat[k],
                                          self.g_const, lev.dx, lo, hi)
            out[f"jeans_max_level_{k}"] = float(j0)
            j_eff = max(j_eff, float(j1))
            n_heated += int(nh)
            if j0 > self.heating_eta and self.jeans_alarm is None:
                rho = np.where(self.weights[k] > 0, lev.active("rho"), 0.0)
                idx = np.unravel_index(int(np.argmax(rho)), rho.shape)
                pos = [float(lev.geometry.centres(a)[idx[a]]) for a in range(3)]
                self.jeans_alarm = {"t": self.t, "t_tff": self.t / self.t_unit, "level": k,
                                    "J": float(j0), "position_cm": pos}
        out["jeans_eff_max"] = j_eff
        out["n_heated"] = float(n_heated)
        self._jeans = out
        return out

    def guard_ratio(self) -> float:
        """The resolution guard: the largest Jeans number without heating over eta_p, as
        of the last Jeans check (every ``JEANS_CHECK_EVERY`` steps and every series row);
        NaN before the first."""
        js = [v for k, v in self._jeans.items() if k.startswith("jeans_max")]
        return max(js) / self.heating_eta if js else math.nan

    def guard_where(self) -> str:
        """Level, Jeans number and position of the cell that first broke the guard."""
        a = self.jeans_alarm
        if a is None:
            return ""
        x, y, z = a["position_cm"]
        return (f"J = {a['J']:.3f} > eta_p = {self.heating_eta:.2f} without heating on level "
                f"{a['level']} at x = ({x:.3e}, {y:.3e}, {z:.3e}) cm"
                + ("" if self.heating else " (heating is off: unresolved)"))

    def attach_log(self, sink: Callable[[str], None]) -> None:
        """Send the gravity solver's statistics (KSP/PC, iterations, residual per level) to
        ``sink`` after every solve, e.g. ``RunWriter.log``.  The Jeans guard's reports come
        through :meth:`events`."""
        self.log_sink = sink

    def _report(self, message: str) -> None:
        log.info(message)
        self._events.append(message)

    def events(self) -> list[str]:
        """Messages since the last call; the run loop prints and logs them (the Jeans guard is
        reported through :meth:`guard_ratio`)."""
        out, self._events = self._events, []
        return out

    FIELDS = ("rho", "vx", "vy", "vz", "phi")

    def checkpoint_state(self) -> dict[str, Any]:
        """Every field of every level (ghosts included), the counters and the Poisson
        solver's warm start, so that a restored run continues bit for bit."""
        out: dict[str, Any] = {"t": self.t, "steps": self.steps, "dt": self.dt,
                               "mass_outflow": self.mass_outflow, "rho_max": self.rho_max,
                               "jeans_alarm": json.dumps(self.jeans_alarm),
                               "jeans": json.dumps(self._jeans)}
        if self.subcycler is not None:
            out["subcycle"] = json.dumps(self.subcycler.state())
            out.update({f"subcycle_{k}": v for k, v in self.subcycler.face_arrays().items()})
        if self.dist is not None:  # whole levels, as on one rank (gathered on rank 0)
            for k in range(len(self.levels)):
                for name, arr in self.dist.whole_ghosted(k, self.FIELDS).items():
                    out[f"level_{k}_{name}"] = arr
        else:
            for k, lev in enumerate(self.levels):
                for name in self.FIELDS:
                    out[f"level_{k}_{name}"] = np.array(getattr(lev, name))
        if self.poisson is not None:
            out.update({f"poisson_{k}": x for k, x in self.poisson.warm_start_state().items()})
        if self.sink_system is not None:
            out.update(self.sink_system.checkpoint_state())
        return out

    def restore_state(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`checkpoint_state`."""
        self.t = float(state["t"])
        self.steps = int(state["steps"])
        self.dt = float(state["dt"])
        self.mass_outflow = float(state["mass_outflow"])
        self._rho_max = float(state["rho_max"])
        self.jeans_alarm = json.loads(state["jeans_alarm"])
        self._jeans = json.loads(state["jeans"])
        for k, lev in enumerate(self.levels):
            for name in self.FIELDS:
                if self.dist is not None:
                    self.dist.set_ghosted(k, name, np.asarray(state[f"level_{k}_{name}"]))
                else:
                    getattr(lev, name)[...] = state[f"level_{k}_{name}"]
        if "subcycle" in state and self.time_refinement == "subcycle":
            from .subcycle import Subcycler

            self.subcycler = Subcycler(self)
            self.subcycler.restore(json.loads(str(state["subcycle"])),
                                   {k[len("subcycle_"):]: v for k, v in state.items()
                                    if k.startswith("subcycle_faces_")})
        if self.poisson is not None:
            self.poisson.restore_warm_start({k[len("poisson_"):]: v for k, v in state.items()
                                             if k.startswith("poisson_")})
        if self.sink_system is not None:
            self.sink_system.restore_state(state)

    def _log_gravity_stats(self) -> None:
        if self.gravity_stats is None or self.log_sink is None:
            return
        stats = self.gravity_stats() or []
        if isinstance(stats, dict):
            stats = [stats]
        parts = [f"L{k}: {st.get('ksp_type')}/{st.get('pc_type')} its={st.get('iterations')} "
                 f"rel_res={st.get('rel_residual', float('nan')):.1e}"
                 for k, st in enumerate(stats) if st]
        if parts and not self._poisson_setup_logged:
            # the settings in effect (red-black and stencil fall back on several ranks)
            first = next(st for st in stats if st)
            self.log_sink(f"gravity: multigrid smoother {first.get('smoother')}, "
                          f"operators {first.get('operator')}")
            self._poisson_setup_logged = True
        if parts:
            self.log_sink(f"gravity step {self.steps}: " + "; ".join(parts))

    # --- protocol -----------------------------------------------------------------------
    def resolution(self) -> str:
        """e.g. 'base=64,levels=2'."""
        return f"base={self.levels[0].geometry.shape[0]},levels={len(self.levels) - 1}"

    def series_attrs(self) -> dict[str, Any]:
        """Grid layout and method parameters for series.nc."""
        return {"levels": len(self.levels) - 1, "base_cells": self.levels[0].geometry.shape[0],
                "finest_dx": self.levels[-1].dx, "heating": int(self.heating),
                "heating_eta": self.heating_eta, "viscosity": self.viscosity,
                "time_refinement": self.time_refinement,
                **({} if self.sink_system is None else
                   {"sink_threshold": self.sink_system.rho_thr,
                    "sink_accretion_radius": self.sink_system.accretion_cells
                    * self.levels[-1].dx, "sink_softening": self.sink_system.softening})}

    def diagnostics(self) -> dict[str, float]:
        """Every series variable (cgs) plus per-level masses, Jeans numbers and outflow."""
        if self.dist is not None:
            from . import distributed

            d = distributed.diagnostics(self)
        else:
            d = hierarchy_diagnostics(self.levels, self.weights, self.eos, self.mirror)
        d.update(self._check_jeans())
        d["mass_outflow"] = self.mass_outflow
        d["cfl_dt"] = self.dt
        self._rho_max = d["rho_max"]
        if self.sink_system is not None:  # mass and l_z: gas and sinks
            tot = self.sink_system.totals()
            d["mass"] += tot["mass"]
            d["l_z"] += tot["l_z"]
        return d

    def progress(self) -> dict[str, Any]:
        """Extra progress fields: dt, Jeans alarm."""
        out: dict[str, Any] = {"dt": f"{self.dt:.3e}"}
        if self.subcycler is not None:
            out["substeps"] = "/".join(str(n) for n in self.subcycler.last_counts)
        if self._jeans:
            j0 = max(v for k, v in self._jeans.items() if k.startswith("jeans_max"))
            out["J0max"] = f"{j0:.3f}"
        if self.jeans_alarm is not None:
            out["J>eta"] = f"t/t_ff={self.jeans_alarm['t_tff']:.4f}@L{self.jeans_alarm['level']}"
        if self.gravity_stats is not None:
            stats = self.gravity_stats() or []
            if isinstance(stats, dict):
                stats = [stats]
            its = [str(st.get("iterations", "?")) for st in stats if st]
            if its:
                out["ksp_its"] = "/".join(its)
        return out

    def sinks(self) -> SinkState:
        """The sink particles now (grid.sinks; empty when sinks are off)."""
        if self.sink_system is None:
            return SinkState.empty()
        return self.sink_system.state()

    def snapshot_nbytes(self) -> int:
        """Bytes of a snapshot (the checkpoint's size; on several ranks counted from the
        level shapes, since gathering the state for it would be a collective call)."""
        if self.dist is None:
            return super().snapshot_nbytes()
        cells = sum(int(np.prod([n + 2 * lev.ng for n in lev.geometry.shape]))
                    for lev in self.levels)
        return 8 * cells * (len(self.FIELDS) + 1)

    def write_snapshot(self, path, attrs: dict[str, Any]) -> None:
        """HDF5 snapshot (grid.snapshot)."""
        from .snapshot import write_snapshot

        root = {"case": self.case, "solver": self.name, "resolution": self.resolution(),
                "t": self.t, "units": "cgs", "mirror_z": int(self.mirror), **attrs}
        sinks = None if self.sink_system is None else self.sinks()
        if self.dist is not None:  # rank 0 gathers the levels and writes the one file
            from . import distributed

            whole = distributed.gathered_levels(self)
            if whole is not None:
                write_snapshot(path, whole, root, sinks=sinks)
            return
        write_snapshot(path, self.levels, root, sinks=sinks)


def _make_gravity(spec: CaseSpec, petsc_options: str | None):
    """NestedPoisson.solve and its stats getter, or (None, None) when it is not available."""
    try:
        from .poisson import NestedPoisson
    except ImportError as exc:  # petsc4py or the module missing
        log.warning("grid gravity is off: %s", exc)
        return None, None
    solver = NestedPoisson(level_geometries(spec), G=G, options=petsc_options,
                           tolerance=spec.grid.poisson_tolerance,
                           rtol=spec.grid.poisson_rtol, guess=spec.grid.poisson_guess,
                           smoother=spec.grid.poisson_smoother,
                           operator=spec.grid.poisson_operator)
    return solver, lambda: getattr(solver, "last_stats", {})


def build_solver(spec: CaseSpec, petsc_options: str | None = None, *,
                 gravity: bool = True, storage: str | None = None) -> GridSimulation:
    """The grid solver for a case spec (cgs), gravity from grid.poisson unless disabled.

    ``storage``: "dmda" (fields in PETSc DMDA vectors; default when petsc4py is there)
    or "numpy".
    """
    g = spec.grid
    storage = default_storage() if storage is None else storage
    levels = levels_from_fields(make_grid_levels(spec), ScratchPool(), storage=storage)
    z_lower = "reflect" if g.mirror_z else "outflow"
    poisson, stats = _make_gravity(spec, petsc_options) if gravity else (None, None)
    solve = poisson.solve if poisson is not None else None
    sinks = None
    params = sink_params(spec)
    if params.enabled:
        sinks = GridSinks.from_params(params, levels, eos_params(spec).cs2, g.heating_eta, G,
                                      g.mirror_z)
    sim = GridSimulation(
        levels, eos_params(spec), courant=g.courant, viscosity=g.viscosity,
        heating=g.heating, heating_eta=g.heating_eta,
        boundaries=(("outflow", "outflow"), ("outflow", "outflow"), (z_lower, "outflow")),
        gravity=solve, gravity_stats=stats, t_unit=spec.time.t_ff_quoted, case=spec.name,
        time_refinement=g.time_refinement, sinks=sinks, time_scheme=g.time_scheme,
        reflux=g.reflux, steps_to_stop=g.steps_to_stop,
        interface_pressure=g.interface_pressure)
    sim.rho0 = rho0(spec)
    sim.poisson = poisson
    return sim
