"""The SPH solver object: state, the per-substep physics and the solver interface (cases.solver).

One substep of :class:`SphSolver` for the active particles (all particles
drifted to the current time):

1. octree of all particles with h enlarged by ``density.SEARCH_FACTOR``
   (``sph.tree``: built at the start of each top-level step, refitted to the
   drifted positions in its substeps) and one symmetric search for the active particles
   (``sph.neighbours``): j with r_ij < 2 SEARCH_FACTOR max(h_i, h_j);
2. h and rho of the active particles on those candidates (``sph.density``),
   then P and c_s (EOS); a particle whose h outgrows the search is searched
   again, and then the force lists are searched anew as well;
3. the tree's h and node hmax updated to the new h;
4. pressure, viscosity and grad-h softening forces (``sph.forces``) on the
   candidates (the kernels test the support themselves);
5. tree gravity (``sph.gravity``);
6. requested time steps (``sph.timestep``).

Internally code units with G = 1 (length R, mass M of the cloud,
``cases.units.CodeUnits``); every quantity the interface returns is cgs.
"""

from __future__ import annotations

import math
import time
from contextlib import contextmanager
from typing import Any

import numba
import numpy as np
from numba import njit, prange

from cases.derived import cloud_mass, critical_density
from cases.eos import eos_params
from cases.ic_particles import make_particles
from cases.sinks import SinkState, sink_params
from cases.solver import NumericalFailure, Solver
from cases.spec import CaseSpec
from cases.units import CodeUnits

from . import diagnostics as diag
from . import sinks as sph_sinks
from . import snapshot
from .density import SEARCH_FACTOR, compute_density, h_factor
from .forces import TABLE_COLUMNS, Viscosity, eos_arrays, hydro_table
from .gravity import tree_gravity
from .integrator import BlockState, BlockStepper
from .neighbours import gather_neighbours, symmetric_neighbours
from .softening import FORM_KERNEL_H, form_code
from .timestep import requested_dt
from .tree import Tree, build_tree, refit_tree
from .viscosity import ArtificialViscosity

#: Active particles below which a substep runs on one thread.
PARALLEL_MIN_ACTIVE = 500
#: Substeps one :meth:`SphSolver.step` call runs at most before returning, so that a
#: deep block hierarchy (a runaway collapse) still reports progress and can be stopped.
SUBSTEPS_PER_CALL = 256


@njit(cache=True, parallel=True)
def _node_hmax(h_sorted, start, count, out):
    """Largest smoothing length of each node's members (tree arrays)."""
    for k in prange(start.size):
        m = 0.0
        for s in range(start[k], start[k] + count[k]):
            if h_sorted[s] > m:
                m = h_sorted[s]
        out[k] = m


def refresh_tree_h(tree, h):
    """The tree with new smoothing lengths (positions unchanged): h and node hmax."""
    hs = h[tree.order]
    hmax = np.empty(tree.start.size)
    _node_hmax(hs, tree.start, tree.count, hmax)
    return tree._replace(h=hs, hmax=hmax)


def rows_by_particle(csr, active, n):
    """Re-index CSR rows given per active particle (``sph.neighbours``) by particle index."""
    s, c, nbr = csr
    start = np.zeros(n, dtype=np.int64)
    count = np.zeros(n, dtype=np.int64)
    start[active] = s
    count[active] = c
    return start, count, nbr


class SphSolver(Solver):
    """Grad-h SPH with tree gravity and block time steps, built from a case spec.

    Parameters
    ----------
    spec : CaseSpec
        The case (``spec.sph`` and ``spec.eos`` are used).
    max_bins : int, optional
        Override ``spec.sph.max_bins`` (1 = one global step).
    limiter : bool
        Saitoh & Makino (2009) neighbour limiter on/off.
    particles : cases.ic_particles.Particles, optional
        Initial particles (cgs); ``make_particles(spec)`` when omitted.
    dt_max_tff : float
        Longest top-level step in units of the quoted free-fall time.
    self_gravity : bool
        Gas self-gravity on (off: only the sinks attract the gas, e.g. a Bondi test).
    sinks : cases.sinks.SinkState, optional
        Sinks present from the start (cgs); they switch the sink code on
        (``sph.sinks``) even when ``sinks.enabled`` is false, but only an enabled case
        creates new ones.
    """

    name = "sph"
    unit = "particles"
    supports_checkpoints = True

    def __init__(self, spec: CaseSpec, max_bins: int | None = None, limiter: bool = True,
                 particles=None, dt_max_tff: float = 0.05, self_gravity: bool = True,
                 sinks: SinkState | None = None):
        self.spec = spec
        self.self_gravity = bool(self_gravity)
        s = spec.sph
        self.units = CodeUnits(length=spec.cloud.radius, mass=cloud_mass(spec))
        u = self.units
        p = make_particles(spec) if particles is None else particles
        n = p.mass.size
        self.n = n
        self.n0 = n  # particles at the start (accretion removes some)
        self.mass = np.ascontiguousarray(p.mass / u.mass)
        pos = np.ascontiguousarray(p.pos / u.length)
        vel = np.ascontiguousarray(p.vel / u.velocity)
        eos = eos_params(spec)
        self.eos = eos.in_units(u.velocity, u.density)
        self.h_fact = h_factor(s.n_neigh)
        self.h_min = s.h_min / u.length
        self.form = form_code(s.softening, s.epsilon)
        self.eps_fixed = 0.0 if self.form == FORM_KERNEL_H else float(s.epsilon) / u.length
        self.theta = s.theta
        self.viscosity = Viscosity(alpha=float(s.av_alpha), beta=float(s.av_beta),
                                   courant=float(s.courant))
        self.av = ArtificialViscosity(spec)
        self.force_factor = s.force_factor
        self.dt_max = dt_max_tff * spec.time.t_ff_quoted / u.time
        self.rho_crit = critical_density(cloud_mass(spec), n, s.n_neigh, spec.eos.cs)
        # per-particle fields (code units)
        rho_guess = 3.0 * self.mass.sum() / (4.0 * math.pi)
        self.h = self.h_fact * (self.mass / rho_guess) ** (1.0 / 3.0)
        self.rho = np.zeros(n)
        self.omega = np.ones(n)
        self.zeta = np.zeros(n)
        self.press = np.zeros(n)
        self.cs = np.zeros(n)
        self.pot = np.zeros(n)
        self.acc_grav = np.zeros((n, 3))
        self.acc_hydro = np.zeros((n, 3))
        self.dt_courant = np.zeros(n)
        self.dt_req = np.zeros(n)
        self.ids = np.arange(n, dtype=np.int64)
        # per-particle viscosity alpha and the time of its last update (sph.viscosity)
        self.alpha = self.av.initial_alpha(n)
        self.alpha_t = np.zeros(n)
        # what the force pair loop reads of each particle (derived; sph.forces.hydro_table)
        self.table = np.zeros((n, TABLE_COLUMNS))
        self.timing = {"tree_seconds": 0.0, "neighbours_seconds": 0.0, "density_seconds": 0.0,
                       "forces_seconds": 0.0, "gravity_seconds": 0.0}
        self.state = BlockState(pos=pos, vel=vel, acc=np.zeros((n, 3)))
        self.sink = self._sink_setup(sinks)
        self.nbrs_keep = None  # particles left of the stepper's stored lists (sph.sinks)
        self._last_active = np.zeros(0, dtype=np.int64)
        # octree node layout of the open top-level step (None: build a new tree)
        self.layout: Tree | None = None
        all_idx = np.arange(n, dtype=np.int64)
        dt_req, nbrs = self._accelerations(all_idx, vel_pred=vel)
        self.stepper = BlockStepper(self.state, self._accelerations, dt_req,
                                    s.max_bins if max_bins is None else max_bins,
                                    limiter=limiter, nbrs=nbrs)
        self.steps = 0
        self.top_steps = 0
        self.t_drift = 0.0

    def _sink_setup(self, initial: SinkState | None):
        """The run's :class:`sph.sinks.SphSinks` (None: sinks off, no sink code runs)."""
        params = sink_params(self.spec)
        self.sinks_create = params.enabled
        if not params.enabled and (initial is None or initial.n == 0):
            return None
        u = self.units
        ks = sph_sinks.sink_setup(params, u, float(self.mass.mean()), self.h_fact, self.h_min,
                                  self.rho_crit, self.force_factor)
        if initial is not None:
            for k in range(initial.n):
                ks.add(initial.mass[k] / u.mass, initial.pos[k] / u.length,
                       initial.vel[k] / u.velocity, initial.spin[k] / u.angular_momentum,
                       initial.t_form[k] / u.time)
            ks.acc = ks.accelerations(self.state.pos, self.mass)
        return ks

    # ---------------------------------------------------------------- physics
    def _gather(self, tree):
        """``gather(radius, idx)`` on the octree, rows indexed by particle."""
        pos = self.state.pos
        return lambda radius, idx: rows_by_particle(
            gather_neighbours(tree, pos, radius, idx), idx, self.n)

    def _symmetric(self, tree, active, h):
        """j with r_ij < 2 max(h_i, h_j (tree)) for the active i, rows indexed by particle."""
        return rows_by_particle(symmetric_neighbours(tree, self.state.pos, h, active),
                                active, self.n)

    def _accelerations(self, active, vel_pred=None):
        """Fill ``state.acc[active]``; return (requested dt (N,), neighbour CSR).

        Substeps with fewer than PARALLEL_MIN_ACTIVE active particles run on one
        thread: there the start-up of a parallel region (10-50 us with passive
        OpenMP workers, see ``sph/__init__.py``) is a large part of each loop.
        """
        threads = numba.get_num_threads()
        if active.size < PARALLEL_MIN_ACTIVE and threads > 1:
            numba.set_num_threads(1)
            try:
                return self._accelerations_on(active, vel_pred)
            finally:
                numba.set_num_threads(threads)
        return self._accelerations_on(active, vel_pred)

    def _accelerations_on(self, active, vel_pred=None):
        """:meth:`_accelerations` on the current numba thread count."""
        st = self.state
        pos = st.pos
        vp = st.vel_pred if vel_pred is None else vel_pred
        tm = self.timing
        t0 = time.perf_counter()
        # One symmetric search with every h enlarged by SEARCH_FACTOR serves both the
        # density (gather within 2 SEARCH_FACTOR h_i) and the forces (2 max(h_i, h_j))
        # as long as no active h grows by more than SEARCH_FACTOR in the update.
        h_search = SEARCH_FACTOR * np.maximum(self.h, self.h_min)
        if self.layout is None:
            tree = build_tree(pos, self.mass, h_search)
        else:  # within a top-level step: the tree of its start, refitted
            tree = refit_tree(self.layout, pos, self.mass, h_search)
        t1 = time.perf_counter()
        cand = self._symmetric(tree, active, h_search)
        t2 = time.perf_counter()
        compute_density(pos, self.mass, self.h, active, self.h_fact, self.h_min,
                        self._gather(tree), self.rho, self.omega, self.zeta, candidates=cand)
        if self.form != FORM_KERNEL_H:
            self.zeta[active] = 0.0
        eos_arrays(self.rho, self.eos, active, self.press, self.cs)
        t3 = time.perf_counter()
        grown = self.h[active] > h_search[active] * (1.0 - 1e-12)
        tree = refresh_tree_h(tree, self.h)
        nbrs = self._symmetric(tree, active, self.h) if grown.any() else cand
        t3b = time.perf_counter()
        self._refresh_table(active)
        self.av.accelerations(self, pos, vp, active, nbrs)
        t4 = time.perf_counter()
        if self.self_gravity:
            tree_gravity(tree, pos, self.mass, self.h, active, G=1.0, theta=self.theta,
                         form=self.form, eps_fixed=self.eps_fixed,
                         out=(self.acc_grav, self.pot))
        else:
            self.acc_grav[active] = 0.0
            self.pot[active] = 0.0
        t5 = time.perf_counter()
        st.acc[active] = self.acc_hydro[active] + self.acc_grav[active]
        if self.sink is not None:  # sinks to this substep's time, then their pull
            self.sink.advance(st.t, pos, st.vel_half, self.mass)
            st.acc[active] += self.sink.on_gas(pos, active)[0]
            self._last_active = active
            tm["sinks_seconds"] = tm.get("sinks_seconds", 0.0) + time.perf_counter() - t5
        self.dt_req[active] = requested_dt(self.h[active], st.acc[active],
                                           self.dt_courant[active], self.force_factor)
        tm["tree_seconds"] += t1 - t0
        tm["neighbours_seconds"] += (t2 - t1) + (t3b - t3)
        tm["density_seconds"] += t3 - t2
        tm["forces_seconds"] += t4 - t3b
        tm["gravity_seconds"] += t5 - t4
        return self.dt_req, nbrs

    def _refresh_table(self, rows) -> None:
        """Recompute the force loop's per-particle table (``sph.forces.hydro_table``)."""
        hydro_table(np.ascontiguousarray(rows, dtype=np.int64), self.mass, self.h, self.rho,
                    self.omega, self.zeta, self.press, self.cs, 1.0, self.table)
        self.av.fill_table(rows, self.rho, self.omega, self.alpha, self.table)

    # --------------------------------------------------------------- protocol
    @property
    def t(self) -> float:
        """Current time [s] (see :meth:`step`)."""
        return self.t_code * self.units.time

    @property
    def rho_max(self) -> float:
        """Largest particle density [g/cm^3]."""
        return float(self.rho.max() * self.units.density)

    def resolution(self) -> str:
        """'N=<particles at the start>'."""
        return f"N={self.n0}"

    def series_attrs(self) -> dict[str, Any]:
        """rho_crit (eq. 7), N, the softening choice and h_min (cgs)."""
        s = self.spec.sph
        return {"rho_crit": self.rho_crit, "n_particles": self.n0, "softening": s.softening,
                "epsilon": s.epsilon if s.epsilon == "h" else float(s.epsilon),
                "h_min": s.h_min}

    def reorder(self) -> None:
        """Permute every per-particle array into Morton (tree) order.

        Neighbours in space become neighbours in memory, which makes the
        neighbour loops several times faster; ``ids`` keeps the original index.
        Valid only at a synchronisation point (all particles at the same time).
        """
        order = build_tree(self.state.pos, self.mass, self.h).order
        inv = np.empty_like(order)
        inv[order] = np.arange(order.size, dtype=np.int64)
        for name in self.SOLVER_FIELDS:
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[order]))
        st = self.state
        for name in ("pos", "vel", "acc", "vel_half", "vel_pred", "bins", "t_start", "t_end"):
            setattr(st, name, np.ascontiguousarray(getattr(st, name)[order]))
        self._refresh_table(np.arange(self.n, dtype=np.int64))
        stp = self.stepper
        stp.dt_req = np.ascontiguousarray(stp.dt_req[order])
        if stp.nbrs is not None:
            start, count, nbr = stp.nbrs
            stp.nbrs = (start[order], count[order], inv[nbr])

    def step(self, t_stop: float) -> int:
        """Advance towards ``t_stop`` [s]; returns particle updates.

        ``steps`` counts the calls that advanced the solver, ``top_steps`` the
        completed top-level steps.

        Runs substeps of the open top-level step (opening a new one of length
        up to ``dt_max`` at a synchronised state) until the top-level step ends,
        its next substep lies beyond ``t_stop`` or ``SUBSTEPS_PER_CALL`` substeps
        have run (then the time is that of the last substep, short of ``t_stop``).
        When the next substep lies beyond ``t_stop``, the solver time becomes
        ``t_stop`` and :meth:`diagnostics` and :meth:`write_snapshot` see the
        particles predicted to it
        (:meth:`BlockStepper.predicted`); the block hierarchy is not touched.
        """
        stop = t_stop / self.units.time
        if stop <= self.t_code:
            return 0
        stp = self.stepper
        if not stp.in_flight:
            sph_sinks.settle_neighbour_lists(self)
            self.reorder()
            self.layout = build_tree(self.state.pos, self.mass, self.h)
            stp.begin_top(self.dt_max)
        updates = 0
        self.steps += 1
        done = 0
        while stp.next_time() <= stop * (1.0 + 1e-12):
            updates += stp.substep()
            if self.sink is not None:
                self._sink_substep()
            done += 1
            if not stp.in_flight:
                self.top_steps += 1
                if abs(self.state.t - stop) <= 1e-12 * abs(stop):
                    self.state.t = stop  # land exactly on t_stop
                break
            if done >= SUBSTEPS_PER_CALL:
                # hand control back mid-block (progress, signals, stopping rules)
                self.t_drift = self.state.t
                return updates
        self.t_drift = stop if stp.in_flight else self.state.t
        return updates

    def _sink_substep(self) -> None:
        """Accretion and creation after a substep (``sph.sinks.after_substep``)."""
        t0 = time.perf_counter()
        ks = self.sink
        if not self.stepper.in_flight:  # the step closed: its lists are fresh
            self.nbrs_keep = None
        if not self.sinks_create:
            rho_create, ks.rho_create = ks.rho_create, math.inf
        try:
            sph_sinks.after_substep(self, self._last_active)
        finally:
            if not self.sinks_create:
                ks.rho_create = rho_create
        self.timing["sinks_seconds"] = (self.timing.get("sinks_seconds", 0.0)
                                        + time.perf_counter() - t0)

    def sinks(self) -> SinkState:
        """The sinks predicted to :attr:`t` (cgs); empty when sinks are off."""
        if self.sink is None:
            return SinkState.empty()
        return self.sink.state_cgs(self.units, self.t_code)

    def events(self) -> list[str]:
        """Sink formation messages since the last call."""
        if self.sink is None or not self.sink.messages:
            return []
        out, self.sink.messages = self.sink.messages, []
        return out

    @property
    def t_code(self) -> float:
        """Current time in code units: the last substep or the time predicted to."""
        return max(self.state.t, self.t_drift)

    @contextmanager
    def _predicted_state(self):
        """Within the block, ``state.pos`` and ``state.vel`` are predicted to :attr:`t`."""
        st = self.state
        pos, vel = st.pos, st.vel
        st.pos, st.vel = self.stepper.predicted(self.t_code)
        try:
            yield
        finally:
            st.pos, st.vel = pos, vel

    def diagnostics(self) -> dict[str, float]:
        """Series values (cgs) plus momentum, h range, mass above rho_crit, bins.

        Positions and velocities are predicted to :attr:`t`; density, h and the
        potential of a particle are those of its last update.
        """
        with self._predicted_state():
            return diag.solver_diagnostics(self)

    def write_snapshot(self, path, attrs: dict[str, Any]) -> None:
        """GADGET/SWIFT-layout HDF5 snapshot (cgs) of the state predicted to :attr:`t`."""
        with self._predicted_state():
            snapshot.write_snapshot(self, path, attrs)

    SOLVER_FIELDS = ("mass", "h", "rho", "omega", "zeta", "press", "cs", "pot", "acc_grav",
                     "acc_hydro", "dt_courant", "dt_req", "ids", "alpha", "alpha_t")
    STATE_FIELDS = ("pos", "vel", "acc", "vel_half", "vel_pred", "bins", "t_start", "t_end")
    STEPPER_OPEN = ("t0", "now", "total", "tick", "dt_top")
    LAYOUT_FIELDS = ("order", "start", "count", "next_node", "is_leaf", "level", "origin")

    def checkpoint_state(self) -> dict[str, Any]:
        """Every array and counter of the solver, the block state and the stepper (code
        units), so that a restored run continues bit for bit as the uninterrupted one."""
        st, stp = self.state, self.stepper
        sph_sinks.settle_neighbour_lists(self)
        out: dict[str, Any] = {f"solver_{k}": getattr(self, k).copy() for k in self.SOLVER_FIELDS}
        out.update({f"state_{k}": getattr(st, k).copy() for k in self.STATE_FIELDS})
        out["state_t"] = float(st.t)
        out["stepper_dt_req"] = stp.dt_req.copy()
        if stp.nbrs is not None:
            for k, arr in zip(("start", "count", "nbr"), stp.nbrs):
                out[f"stepper_nbrs_{k}"] = np.asarray(arr).copy()
        out["stepper_substeps"] = int(stp.substeps)
        out["stepper_updates"] = int(stp.updates)
        out["stepper_last_dt_top"] = float(stp.last_dt_top)
        out["steps"] = int(self.steps)
        out["t_drift"] = float(self.t_drift)
        out["top_steps"] = int(self.top_steps)
        out["stepper_in_flight"] = int(stp.in_flight)
        if self.sink is not None:
            out.update(self.sink.to_arrays())
        for k in self.STEPPER_OPEN:
            out[f"stepper_{k}"] = getattr(stp, k)
        if self.layout is not None:
            for k in self.LAYOUT_FIELDS:
                out[f"layout_{k}"] = np.asarray(getattr(self.layout, k)).copy()
            out["layout_size"] = float(self.layout.size)
        return out

    def restore_state(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`checkpoint_state` (no force is recomputed)."""
        st, stp = self.state, self.stepper
        for k in self.SOLVER_FIELDS:
            if f"solver_{k}" in state or k not in ("alpha", "alpha_t"):  # older: no alpha
                setattr(self, k, np.ascontiguousarray(state[f"solver_{k}"]))
        for k in self.STATE_FIELDS:
            setattr(st, k, np.ascontiguousarray(state[f"state_{k}"]))
        st.t = float(state["state_t"])
        stp.dt_req = np.ascontiguousarray(state["stepper_dt_req"])
        if "stepper_nbrs_start" in state:
            stp.nbrs = tuple(np.ascontiguousarray(state[f"stepper_nbrs_{k}"])
                             for k in ("start", "count", "nbr"))
        stp.substeps = int(state["stepper_substeps"])
        stp.updates = int(state["stepper_updates"])
        stp.last_dt_top = float(state["stepper_last_dt_top"])
        self.steps = int(state["steps"])
        # checkpoints without an open top-level step (older ones) restore as synchronised
        self.t_drift = float(state.get("t_drift", st.t))
        self.top_steps = int(state.get("top_steps", self.steps))
        stp.in_flight = bool(state.get("stepper_in_flight", 0))
        if stp.in_flight:
            stp.t0, stp.now, stp.total, stp.tick, stp.dt_top = (
                float(state["stepper_t0"]), int(state["stepper_now"]),
                int(state["stepper_total"]), float(state["stepper_tick"]),
                float(state["stepper_dt_top"]))
        self.n = self.mass.size
        if self.sink is not None:
            self.sink.restore(state)
        self.layout = self._restore_layout(state)
        self.table = np.zeros((self.n, TABLE_COLUMNS))
        self._refresh_table(np.arange(self.n, dtype=np.int64))

    def _restore_layout(self, state: dict[str, Any]) -> Tree | None:
        """The tree layout saved by :meth:`checkpoint_state` (node data refitted)."""
        if "layout_order" not in state:
            return None
        parts = {k: np.ascontiguousarray(state[f"layout_{k}"]) for k in self.LAYOUT_FIELDS}
        parts["is_leaf"] = parts["is_leaf"].astype(np.bool_)
        n = parts["order"].size
        nn = parts["start"].size
        empty = {k: np.zeros(shape) for k, shape in (
            ("pos", (n, 3)), ("mass", n), ("h", n), ("node_mass", nn), ("com", (nn, 3)),
            ("quad", (nn, 6)), ("bmax", nn), ("lo", (nn, 3)), ("hi", (nn, 3)), ("hmax", nn),
            ("cell", nn), ("delta", nn))}
        skeleton = Tree(**parts, **empty, size=float(state["layout_size"]))
        return refit_tree(skeleton, self.state.pos, self.mass, self.h)

    def _outside_sinks(self) -> np.ndarray:
        """Mask of the gas particles outside every sink's accretion radius."""
        ok = np.ones(self.n, dtype=bool)
        if self.sink is not None:
            for x in self.sink.pos:
                ok[sph_sinks.sk.within(self.state.pos, x, self.sink.r_acc)] = False
        return ok

    def guard_ratio(self) -> float:
        """The resolution guard rho_max / rho_crit (Bate & Burkert 1997, eq. 7), over the
        gas outside the sinks' accretion radii (accreted gas is no longer gas)."""
        if self.sink is None or self.sink.n == 0:
            return self.rho_max / self.rho_crit
        ok = self._outside_sinks()
        rho = float(self.rho[ok].max()) if ok.any() else 0.0
        return rho * self.units.density / self.rho_crit

    def guard_where(self) -> str:
        """Where the densest particle is [cm] and the mass fraction above rho_crit."""
        return self.rho_crit_report()

    def rho_crit_report(self) -> str:
        """Where the densest particle is [cm] and the mass fraction above rho_crit."""
        u = self.units
        rho = np.where(self._outside_sinks(), self.rho, 0.0)
        i = int(np.argmax(rho))
        x, y, z = self.state.pos[i] * u.length
        rc = self.rho_crit / u.density
        frac = float(self.mass[rho > rc].sum() / self.mass.sum())
        return (f"densest particle at (x, y, z) = ({x:.3e}, {y:.3e}, {z:.3e}) cm, "
                f"mass fraction above rho_crit {frac:.3e}")

    def progress(self) -> dict[str, Any]:
        """Bins in use, the number of substeps and of completed top-level steps."""
        out = {"bins": int(np.unique(self.state.bins).size),
               "substeps": self.stepper.substeps, "top_steps": self.top_steps}
        if self.sink is not None:
            out["sinks"] = self.sink.n
            out["refused"] = sum(self.sink.refused.values())
        return out

    def check_state(self) -> None:
        """Raise ``NumericalFailure`` for a non-finite or non-positive density or a
        non-finite position, naming the first such particle (by its ``ids``)."""
        bad = ~(np.isfinite(self.rho) & (self.rho > 0.0))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise NumericalFailure("density", f"particle {int(self.ids[i])}", self.t, self.steps,
                                   f"rho = {self.rho[i] * self.units.density:.6g} g/cm^3")
        bad = ~np.isfinite(self.state.pos).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise NumericalFailure("position", f"particle {int(self.ids[i])}", self.t,
                                   self.steps, f"x = {self.state.pos[i] * self.units.length}")
        shortest = self.stepper.dt_top / 2.0 ** (self.stepper.max_bins - 1)
        i = int(np.argmin(self.dt_req))
        if self.stepper.dt_top > 0 and self.dt_req[i] < shortest * (1.0 - 1e-12):
            u = self.units.time
            raise NumericalFailure(
                "time step", f"particle {int(self.ids[i])}", self.t, self.steps,
                f"needs dt = {self.dt_req[i] * u:.3e} s, shorter than the shortest block step "
                f"{shortest * u:.3e} s (sph.max_bins = {self.stepper.max_bins})")

    @property
    def dt_min(self) -> float:
        """The shortest requested time step [s] (the run loop compares it with time.dt_floor)."""
        return float(self.dt_req.min() * self.units.time)

    def dt_min_where(self) -> str:
        """The particle that requests the shortest step and where it is [cm]."""
        i = int(np.argmin(self.dt_req))
        x, y, z = self.state.pos[i] * self.units.length
        return f"particle {int(self.ids[i])} at ({x:.3e}, {y:.3e}, {z:.3e}) cm"


def build_solver(spec: CaseSpec, **options: Any) -> SphSolver:
    """The SPH solver of a case (the solver interface); ``options`` go to :class:`SphSolver`."""
    return SphSolver(spec, **options)
