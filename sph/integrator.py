"""KDK leapfrog with individual power-of-two block time steps.

Scheme (Springel 2005, GADGET-2, Section 5; Price et al. 2018, Phantom,
Section 2.3.4): each particle carries its own step ``dt_i`` on the bins of
:mod:`sph.timestep`.  At the start of its step a particle is kicked by half a
step, ``v_half = v + a dt_i / 2``; all particles drift every substep with
their ``v_half``, ``x += v_half dt_sub``; at the end of its step the particle
is *active*: its acceleration is recomputed at the drifted positions and it
gets the second half kick ``v = v_half + a_new dt_i / 2``.  Only active
particles get new forces; inactive neighbours enter with their drifted
positions and predicted velocities ``v_pred = v_half + a (t - t_mid)``, with
``t_mid`` the middle of their step (their density, h and pressure are the
ones of their last update).

A step that the limiter shortens in flight gets the kick it already received
corrected, ``v_half += a (dt_new - dt_old) / 2``, so that its two half kicks
again add to ``a dt``.

The physics enters through one callable ``accelerations(active) -> dt_req``
that fills ``state.acc`` for the active particles (at ``state.pos``,
``state.vel_pred``) and returns the requested steps of every particle (only
the active rows are read) and their neighbour lists.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import timestep as ts


@dataclass
class BlockState:
    """Particle state of the block-step integrator (any consistent units).

    Arrays have N rows.  ``vel`` is the synchronised velocity (valid for a
    particle at the end of its step), ``vel_half`` the drift velocity.
    """

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    t: float = 0.0
    vel_half: np.ndarray = field(default=None)
    vel_pred: np.ndarray = field(default=None)
    bins: np.ndarray = field(default=None)
    t_start: np.ndarray = field(default=None)
    t_end: np.ndarray = field(default=None)

    def __post_init__(self):
        n = self.pos.shape[0]
        self.vel_half = self.vel.copy()
        self.vel_pred = self.vel.copy()
        self.bins = np.zeros(n, dtype=np.int64)
        self.t_start = np.zeros(n, dtype=np.int64)
        self.t_end = np.zeros(n, dtype=np.int64)


class BlockStepper:
    """Advance a :class:`BlockState` by top-level steps.

    Parameters
    ----------
    state : BlockState
        Synchronised state with valid ``acc`` for every particle.
    accelerations : callable
        ``accelerations(active) -> (dt_req (N,), (start, count, nbr))``: fills
        ``state.acc[active]`` at the current positions and predicted velocities
        and returns requested steps and the neighbour lists of the active rows.
    dt_req : (N,) array
        Requested steps at the synchronised start.
    max_bins : int
        Number of bins; ``1`` gives a global (shared) step equal to the shortest
        requested step.
    limiter : bool
        Apply the Saitoh & Makino neighbour limiter.
    """

    def __init__(self, state, accelerations, dt_req, max_bins, limiter=True, nbrs=None):
        self.state = state
        self.accelerations = accelerations
        self.dt_req = np.asarray(dt_req, dtype=np.float64).copy()
        self.max_bins = int(max_bins)
        self.limiter = limiter
        self.nbrs = nbrs
        self.substeps = 0
        self.updates = 0
        self.last_dt_top = 0.0
        # the open top-level step (begin_top): start time, tick reached, ticks, tick length
        self.in_flight = False
        self.t0 = 0.0
        self.now = 0
        self.total = 0
        self.tick = 0.0
        self.dt_top = 0.0

    def begin_top(self, dt_cap: float) -> None:
        """Open a top-level step of length ``min(max dt_req, dt_cap)`` at a synchronised state.

        Sets the bins and the first half kicks; :meth:`substep` then advances it.
        """
        s = self.state
        nb = self.max_bins
        # one bin = a shared (global) step: the shortest requested step
        longest = np.min(self.dt_req) if nb == 1 else np.max(self.dt_req)
        dt_top = float(min(longest, dt_cap))
        total = ts.ticks_per_top_step(nb)
        tick = dt_top / total
        b = ts.bins_for(self.dt_req, dt_top, nb)
        if self.limiter and self.nbrs is not None and nb > 1:
            b = self._limit_at_sync(b)
        s.bins = b
        s.t_start[:] = 0
        s.t_end[:] = np.left_shift(1, nb - 1 - b)
        s.vel_half[:] = s.vel + s.acc * (0.5 * tick * s.t_end)[:, None]
        self.t0 = s.t
        self.now = 0
        self.total = total
        self.tick = tick
        self.dt_top = dt_top
        self.last_dt_top = dt_top
        self.in_flight = True

    def next_time(self) -> float:
        """Time at which the next substep of the open top-level step ends."""
        nxt = int(self.state.t_end.min())
        return self.t0 + nxt * self.tick if nxt < self.total else self.t0 + self.dt_top

    def substep(self) -> int:
        """Drift to the next substep, update its active particles; returns their number.

        Closes the top-level step (``in_flight`` False) after its last substep.
        """
        s = self.state
        tick = self.tick
        nxt = int(s.t_end.min())
        s.pos += s.vel_half * ((nxt - self.now) * tick)
        now = self.now = nxt
        done = now >= self.total
        s.t = self.t0 + now * tick if not done else self.t0 + self.dt_top
        active = np.flatnonzero(s.t_end == now).astype(np.int64)
        length = s.t_end - s.t_start
        lag = ((now - s.t_start) - 0.5 * length) * tick
        s.vel_pred[:] = s.vel_half + s.acc * lag[:, None]
        dt_req, nbrs = self.accelerations(active)
        la = length[active]
        s.vel[active] = s.vel_half[active] + s.acc[active] * (0.5 * tick * la)[:, None]
        self.dt_req[active] = dt_req[active]
        self.updates += active.size
        self.substeps += 1
        if done:
            self.in_flight = False
            self.nbrs = nbrs
        else:
            self._new_bins(active, now, tick, self.dt_top, nbrs)
        return int(active.size)

    def predicted(self, t: float):
        """Positions and velocities of every particle predicted to time ``t``.

        ``t`` lies between the last substep (``state.t``) and the next one:
        ``x = x + v_half (t - state.t)`` and ``v = v_half + a (t - t_mid)``
        with ``t_mid`` the middle of each particle's step (the state itself
        is left unchanged).
        """
        s = self.state
        dt = t - s.t
        if not self.in_flight or dt == 0.0:
            return s.pos, s.vel
        length = s.t_end - s.t_start
        t_mid = self.t0 + (s.t_start + 0.5 * length) * self.tick
        pos = s.pos + s.vel_half * dt
        vel = s.vel_half + s.acc * (t - t_mid)[:, None]
        return pos, vel

    def _limit_at_sync(self, b):
        """Raise bins so that no particle's step exceeds 4x a neighbour's (at a sync point)."""
        start, count, nbr = self.nbrs
        act = np.arange(b.size, dtype=np.int64)
        for _ in range(self.max_bins):
            old = b.copy()
            ts.limit_active_bins(act, b, old, np.full_like(b, -(1 << 30)), 0, self.max_bins,
                                 start, count, nbr)
            if np.array_equal(old, b):
                break
        return b

    def _new_bins(self, active, now, tick, dt_top, nbrs):
        """Bins, half kicks and wake-ups for the particles that just finished a step."""
        s = self.state
        nb = self.max_bins
        b_req = ts.bins_for(self.dt_req, dt_top, nb)
        b_new = s.bins.copy()
        b_new[active] = b_req[active]
        b_old = s.bins.copy()
        start, count, nbr = nbrs
        if self.limiter and nb > 1:
            ts.limit_active_bins(active, b_new, s.bins, b_old, now, nb, start, count, nbr)
        else:
            # without the limiter only the one-bin growth and the alignment apply
            empty = np.zeros(s.bins.size, dtype=np.int64)
            ts.limit_active_bins(active, b_new, s.bins, b_old, now, nb, empty, empty,
                                 np.zeros(0, dtype=np.int64))
        s.bins[active] = b_new[active]
        length = np.left_shift(1, nb - 1 - s.bins[active])
        s.t_start[active] = now
        s.t_end[active] = now + length
        s.vel_half[active] = s.vel[active] + s.acc[active] * (0.5 * tick * length)[:, None]
        if self.limiter and nb > 1:
            wake_bin = np.full(s.bins.size, -1, dtype=np.int64)
            old_end = s.t_end.copy()
            woken = ts.wake_neighbours(active, s.bins, now, nb, start, count, nbr,
                                       s.t_start, s.t_end, wake_bin)
            if woken.size:
                d_len = (s.t_end[woken] - old_end[woken]).astype(np.float64)
                s.vel_half[woken] += s.acc[woken] * (0.5 * tick * d_len)[:, None]
