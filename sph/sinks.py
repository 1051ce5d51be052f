"""SPH sink particles after Bate, Bonnell & Price (1995, MNRAS 277, 362): orchestration.

Everything here is in the solver's code units (G = 1); the numba kernels are in
:mod:`sph.sink_kernels`.  The solver (:mod:`sph.simulation`) calls three hooks:

- :meth:`SphSinks.advance` inside each substep's force evaluation, after the gas has
  drifted: the sinks are integrated from their last time to the substep's time with a
  kick-drift-kick leapfrog on their own steps (:meth:`SphSinks.dt_request`: the force
  criterion ``force_factor sqrt(eps / |a|)`` and a sixty-fourth of the two-body period
  of every sink pair), sub-cycling the substep interval when it is longer; the gas
  they feel is the drifted gas, moved back linearly along its drift velocities to each
  sub-cycle time (exactly where the block integrator put it);
- :meth:`SphSinks.on_gas`: the sinks' acceleration on the active gas particles (added
  to their gravity, so the gas's time-step criterion sees it);
- :meth:`SphSinks.after_substep`: accretion, then creation, looking at the particles
  that were active in the substep (their velocities are synchronised).

Creation (BBP95, Section 2.2): a gas particle denser than the creation density, with
``h <= r_acc / 2``, outside every sink's accretion radius, is a candidate; the
particles within ``r_acc`` of it form the clump that must pass every test: the ratio
of thermal to gravitational energy ``alpha <= 1/2``, ``alpha + beta <= 1`` with beta
the ratio of rotational to gravitational energy, total energy (kinetic in the
centre-of-mass frame + thermal + gravitational) negative, and at the candidate
``div v < 0`` and ``div a < 0`` (converging and still collapsing).  The clump becomes
one sink with its mass, centre of mass, momentum and its angular momentum about the
centre of mass as spin.  Inactive clump members enter with their predicted velocities.

Accretion (BBP95, Section 2.3): an active particle within ``r_acc`` of a sink that is
bound to it, cannot orbit outside ``r_acc`` and is more bound to it than to any other
sink is absorbed (:func:`sph.sink_kernels.merge_into`: mass, momentum and angular
momentum conserved exactly).  Accreted particles are removed from the gas.

The accretion boundary: BBP95 show that the particles just outside ``r_acc`` lose the
pressure and viscous forces of the neighbours that have been accreted, and correct
the forces by a boundary term.  We do not: the deficit acts within ~2h of the
boundary, i.e. inside the region that is supersonic when ``r_acc`` is within the sonic
radius of the flow onto the sink, where it cannot change the accretion rate; the
Bondi test (tests/test_sph_sinks.py) measures its effect on the rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from cases.sinks import SinkParams, SinkState

from . import sink_kernels as sk

#: Sink steps per two-body period of every pair of sinks (orbit-resolving criterion).
STEPS_PER_ORBIT = 64
#: Candidates (densest first) tried for creation per substep.
MAX_CANDIDATES = 8
#: The creation tests, in the order they are tried (reason keys of refusals).
TESTS = ("h", "inside_sink", "alpha", "alpha_beta", "energy", "div_v", "div_a")


@dataclass
class CreationCheck:
    """The outcome of the creation tests for one candidate (code units)."""

    ok: bool
    reason: str
    n: int = 0
    alpha: float = math.nan
    beta: float = math.nan
    e_total: float = math.nan
    div_v: float = math.nan
    div_a: float = math.nan


def creation_check(i, rows, pos, vel, acc, mass, h, rho, omega, eos, r_acc,
                   sink_pos=None) -> CreationCheck:
    """Run the BBP95 creation tests on candidate ``i`` with the clump ``rows``.

    Parameters
    ----------
    i : int
        The candidate particle.
    rows : (k,) int64
        The particles within the accretion radius of i (i included).
    pos, vel, acc : (N, 3) float
        Positions, velocities and accelerations at one time.
    mass, h, rho, omega : (N,) float
    eos : cases.eos.EosParams
        In code units.
    r_acc : float
        Accretion radius.
    sink_pos : (S, 3) float, optional
        Existing sinks (the candidate must lie outside their accretion radii).
    """
    if not h[i] <= 0.5 * r_acc:  # equality: h at sph.h_min with the default r_acc = 2 h_min
        return CreationCheck(False, "h", rows.size)
    if sink_pos is not None and sink_pos.shape[0]:
        d = np.sqrt(((sink_pos - pos[i]) ** 2).sum(axis=1))
        if (d < r_acc).any():
            return CreationCheck(False, "inside_sink", rows.size)
    u_all = sk.specific_energies(rho, rows, eos)
    e_th, e_kin, e_rot, e_grav = sk.clump_energies(pos, vel, mass, h, u_all, rows)
    alpha = e_th / abs(e_grav)
    beta = e_rot / abs(e_grav)
    e_tot = e_kin + e_th + e_grav
    div_v, div_a = sk.divergences(i, pos, vel, acc, mass, h, rho, omega)
    out = CreationCheck(False, "", rows.size, alpha, beta, e_tot, div_v, div_a)
    if not alpha <= 0.5:
        out.reason = "alpha"
    elif not alpha + beta <= 1.0:
        out.reason = "alpha_beta"
    elif not e_tot < 0.0:
        out.reason = "energy"
    elif not div_v < 0.0:
        out.reason = "div_v"
    elif not div_a < 0.0:
        out.reason = "div_a"
    else:
        out.ok = True
    return out


@dataclass
class SphSinks:
    """The sinks of an SPH run and their parameters (code units).

    Attributes
    ----------
    rho_create : float
        Creation density.
    r_acc : float
        Accretion radius.
    eps : float
        Softening length of every sink pair (softening radius ``2 eps``).
    force_factor : float
        Factor of the force criterion of the sink steps (``sph.force_factor``).
    t : float
        Time of the sink state.
    """

    rho_create: float
    r_acc: float
    eps: float
    force_factor: float
    t: float = 0.0
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    mass: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    vel: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    acc: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    spin: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    torque: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    t_form: np.ndarray = field(default_factory=lambda: np.zeros(0))
    next_id: int = 0
    refused: dict = field(default_factory=lambda: {k: 0 for k in TESTS})
    messages: list = field(default_factory=list)

    @property
    def n(self) -> int:
        """Number of sinks."""
        return int(self.ids.size)

    # ------------------------------------------------------------------ gravity
    def accelerations(self, gas_pos, gas_mass) -> np.ndarray:
        """Acceleration (S, 3) of every sink from the gas at ``gas_pos`` and the sinks."""
        acc = np.zeros((self.n, 3))
        for s in range(self.n):
            acc[s] = sk.gas_on_sink(gas_pos, gas_mass, self.pos[s], self.eps)
        sk.sinks_on_sinks(self.pos, self.mass, self.eps, acc)
        return acc

    def dt_request(self) -> float:
        """The shortest step the sinks need now (inf without sinks)."""
        if self.n == 0:
            return math.inf
        a = np.sqrt((self.acc ** 2).sum(axis=1))
        dt = math.inf
        if (a > 0).any():
            dt = float(self.force_factor * np.sqrt(2.0 * self.eps / a[a > 0]).min())
        for p in range(self.n):
            for q in range(p + 1, self.n):
                r = max(float(np.linalg.norm(self.pos[p] - self.pos[q])), 2.0 * self.eps)
                period = 2.0 * math.pi * math.sqrt(r ** 3 / (self.mass[p] + self.mass[q]))
                dt = min(dt, period / STEPS_PER_ORBIT)
        return dt

    def advance(self, t_new, gas_pos, gas_vel_half, gas_mass) -> None:
        """Integrate the sinks from :attr:`t` to ``t_new`` (KDK, sub-cycled).

        ``gas_pos`` are the gas positions at ``t_new``; the gas drifted with
        ``gas_vel_half`` over the interval, so at an earlier time tau it was at
        ``gas_pos - gas_vel_half (t_new - tau)``.
        """
        dt_all = t_new - self.t
        if self.n == 0 or dt_all <= 0.0:
            self.t = max(self.t, t_new)
            return
        t = self.t
        while t < t_new * (1.0 - 1e-15):
            dt = min(self.dt_request(), t_new - t)
            if t + dt > t_new * (1.0 - 1e-15):
                dt = t_new - t
            self.vel += 0.5 * dt * self.acc
            self.spin += 0.5 * dt * self.torque  # the pending couple of absorbed forces
            self.torque[:] = 0.0
            self.pos += dt * self.vel
            t_next = t + dt if t + dt < t_new else t_new
            lag = t_new - t_next
            at = gas_pos if lag == 0.0 else gas_pos - gas_vel_half * lag
            self.acc = self.accelerations(at, gas_mass)
            self.vel += 0.5 * dt * self.acc
            t = t_next
        self.t = t_new

    def on_gas(self, gas_pos, active) -> tuple[np.ndarray, np.ndarray]:
        """Acceleration (A, 3) and potential (A,) of the sinks at the active gas."""
        acc = np.zeros((active.size, 3))
        pot = np.zeros(active.size)
        if self.n:
            sk.sinks_on_gas(gas_pos, active, self.pos, self.mass, self.eps, acc, pot)
        return acc, pot

    def potential_energy(self, gas_pos, gas_mass, sink_pos) -> float:
        """Energy of the gas-sink and sink-sink pairs."""
        if self.n == 0:
            return 0.0
        return float(sk.sink_potential_energy(gas_pos, gas_mass, sink_pos, self.mass, self.eps))

    # ------------------------------------------------------------ the state
    def add(self, m, x, v, spin, t) -> int:
        """A new sink; returns its id."""
        sid = self.next_id
        self.ids = np.append(self.ids, np.int64(sid))
        self.mass = np.append(self.mass, m)
        self.pos = np.vstack([self.pos, x[None, :]])
        self.vel = np.vstack([self.vel, v[None, :]])
        self.acc = np.vstack([self.acc, np.zeros((1, 3))])
        self.torque = np.vstack([self.torque, np.zeros((1, 3))])
        self.spin = np.vstack([self.spin, spin[None, :]])
        self.t_form = np.append(self.t_form, t)
        self.next_id = sid + 1
        return sid

    def absorb(self, s, m, x, v, a) -> None:
        """Sink row s takes the particles (masses m, positions x, velocities v,
        accelerations a).

        The sink's acceleration becomes the mass-weighted mean of its own and the
        particles' (the total force on the pieces): the next half kick then gives the
        merged body the momentum that the pieces would have received, which is what
        the rest of the gas, kicked with its forces of the same time, balances.  The
        torque of those forces about the new centre of mass is kept as a couple on the
        spin for the next half kick, so that the angular momentum balances as well.
        """
        m_old, x_old, a_old = float(self.mass[s]), self.pos[s].copy(), self.acc[s].copy()
        mt, xc, vc, spin = sk.merge_into(m_old, x_old, self.vel[s].copy(),
                                         self.spin[s].copy(), np.ascontiguousarray(m),
                                         np.ascontiguousarray(x), np.ascontiguousarray(v))
        self.acc[s] = (m_old * a_old + (m[:, None] * a).sum(axis=0)) / mt
        self.torque[s] += m_old * np.cross(x_old - xc, a_old) + np.cross(
            x - xc, m[:, None] * a).sum(axis=0)
        self.mass[s], self.pos[s], self.vel[s], self.spin[s] = mt, xc, vc, spin

    ARRAYS = ("ids", "mass", "pos", "vel", "acc", "spin", "torque", "t_form")

    def to_arrays(self) -> dict:
        """Checkpoint entries (code units), bit for bit."""
        out = {f"sinks_{k}": getattr(self, k).copy() for k in self.ARRAYS}
        out["sinks_next_id"] = int(self.next_id)
        out["sinks_t"] = float(self.t)
        for k, v in self.refused.items():
            out[f"sinks_refused_{k}"] = int(v)
        return out

    def restore(self, state: dict) -> None:
        """The inverse of :meth:`to_arrays` (no sinks in a checkpoint without them)."""
        if "sinks_ids" not in state:
            return
        for k in self.ARRAYS:
            arr = np.ascontiguousarray(state[f"sinks_{k}"])
            setattr(self, k, arr.reshape(-1, 3) if k in ("pos", "vel", "acc", "spin", "torque")
                    else arr)
        self.next_id = int(state["sinks_next_id"])
        self.t = float(state["sinks_t"])
        self.refused = {k: int(state.get(f"sinks_refused_{k}", 0)) for k in TESTS}

    def state_cgs(self, units, t_code: float) -> SinkState:
        """The sinks predicted to ``t_code`` as a cgs :class:`SinkState`."""
        dt = t_code - self.t
        pos = self.pos + self.vel * dt + 0.5 * self.acc * dt * dt
        vel = self.vel + self.acc * dt
        return SinkState(self.ids, self.mass * units.mass, pos * units.length,
                         vel * units.velocity, self.spin * units.angular_momentum,
                         self.t_form * units.time, self.next_id)


def sink_setup(params: SinkParams, units, particle_mass: float, h_fact: float, h_min: float,
               rho_crit: float, force_factor: float) -> SphSinks:
    """The :class:`SphSinks` of a run: resolved creation density, accretion radius and
    softening (docs/cases.md, 'Sinks'); arguments in code units except ``rho_crit``
    (g/cm^3)."""
    rho_c = params.creation_density(rho_crit) / units.density
    r_acc = params.accretion_radius / units.length
    if r_acc <= 0.0:
        r_acc = 2.0 * max(h_fact * (particle_mass / rho_c) ** (1.0 / 3.0), h_min)
    r_soft = params.softening_radius(r_acc * units.length) / units.length
    return SphSinks(rho_create=rho_c, r_acc=r_acc, eps=0.5 * r_soft, force_factor=force_factor)


def remap_csr(csr, keep):
    """A CSR (start, count, nbr) of N rows restricted to the rows and entries ``keep``."""
    start, count, nbr = (np.ascontiguousarray(a, dtype=np.int64) for a in csr)
    return sk.restrict_csr(start, count, nbr, np.ascontiguousarray(keep, dtype=np.bool_))


def settle_neighbour_lists(solver) -> None:
    """Restrict the stepper's stored neighbour lists to the particles that are left
    (after :func:`drop_particles`); a no-op when nothing was dropped."""
    if solver.nbrs_keep is not None and solver.stepper.nbrs is not None:
        solver.stepper.nbrs = remap_csr(solver.stepper.nbrs, solver.nbrs_keep)
    solver.nbrs_keep = None


def drop_particles(solver, rows) -> None:
    """Remove the gas particles ``rows`` from every per-particle array of the solver.

    Valid at any substep boundary: the block bins of the others are untouched; the
    tree layout of the open top-level step is rebuilt on the kept particles.  The
    stepper's stored neighbour lists (read only when a top-level step opens) are
    restricted to them later, once, by :func:`settle_neighbour_lists`.
    """
    from .tree import build_tree

    keep = np.ones(solver.n, dtype=bool)
    keep[np.asarray(rows, dtype=np.int64)] = False
    for name in solver.SOLVER_FIELDS:
        setattr(solver, name, np.ascontiguousarray(getattr(solver, name)[keep]))
    st = solver.state
    for name in solver.STATE_FIELDS:
        setattr(st, name, np.ascontiguousarray(getattr(st, name)[keep]))
    stp = solver.stepper
    stp.dt_req = np.ascontiguousarray(stp.dt_req[keep])
    if stp.nbrs is not None:
        pending = solver.nbrs_keep
        if pending is None:
            pending = np.ones(stp.nbrs[1].size, dtype=bool)
        rows = np.flatnonzero(pending)
        pending[rows[~keep]] = False
        solver.nbrs_keep = pending
    solver.table = np.ascontiguousarray(solver.table[keep])
    solver.n = int(keep.sum())
    if solver.layout is not None:
        solver.layout = build_tree(st.pos, solver.mass, solver.h)


def after_substep(solver, active) -> None:
    """Accretion, then creation, on the particles ``active`` in the substep just done."""
    ks: SphSinks = solver.sink
    st = solver.state
    taken = np.zeros(solver.n, dtype=bool)
    t = st.t
    if ks.n and active.size:
        tgt = sk.accretion_targets(st.pos, st.vel, active, ks.pos, ks.vel, ks.mass, ks.r_acc)
        hit = tgt >= 0
        if hit.any():
            rows, which = active[hit], tgt[hit]
            for s in np.unique(which):
                sel = rows[which == s]
                ks.absorb(int(s), solver.mass[sel], st.pos[sel], st.vel[sel], st.acc[sel])
            taken[rows] = True
    cand = active[solver.rho[active] > ks.rho_create]
    if cand.size:
        cand = cand[np.argsort(-solver.rho[cand], kind="stable")][:MAX_CANDIDATES]
        vel_now = st.vel_pred.copy()
        vel_now[active] = st.vel[active]
        for i in cand:
            if taken[i]:
                continue
            rows = sk.within(st.pos, st.pos[i], ks.r_acc)
            rows = rows[~taken[rows]]
            chk = creation_check(i, rows, st.pos, vel_now, st.acc, solver.mass, solver.h,
                                 solver.rho, solver.omega, solver.eos, ks.r_acc, ks.pos)
            if not chk.ok:
                ks.refused[chk.reason] += 1
                continue
            m, x, v = solver.mass[rows], st.pos[rows], vel_now[rows]
            mt, xc, vc, spin = sk.merge_into(0.0, np.zeros(3), np.zeros(3), np.zeros(3),
                                             np.ascontiguousarray(m), np.ascontiguousarray(x),
                                             np.ascontiguousarray(v))
            sid = ks.add(mt, xc, vc, spin, t)
            ks.acc[-1] = (m[:, None] * st.acc[rows]).sum(axis=0) / mt  # as in absorb
            ks.torque[-1] = np.cross(x - xc, m[:, None] * st.acc[rows]).sum(axis=0)
            taken[rows] = True
            u = solver.units
            ks.messages.append(
                f"sink {sid} formed at t/t_ff = {t * u.time / solver.spec.time.t_ff_quoted:.4f} "
                f"from {rows.size} particles, M = {mt * u.mass:.4g} g, at "
                f"({xc[0] * u.length:.3e}, {xc[1] * u.length:.3e}, {xc[2] * u.length:.3e}) cm "
                f"(alpha = {chk.alpha:.3f}, beta = {chk.beta:.3f})")
    if taken.any():
        drop_particles(solver, np.flatnonzero(taken))
