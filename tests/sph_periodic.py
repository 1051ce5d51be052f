"""A small periodic-box SPH driver for the viscosity tests (no gravity, isothermal).

It runs sphgrid's own SPH pieces: the grad-h density (``sph.density``), the
force table (``sph.forces.hydro_table``) and the artificial viscosity with its
switch (``sph.viscosity.ArtificialViscosity``, the object the solver calls), on
a box that is periodic in x, y and z through ghost copies of the particles near
each face.  One global time step (the shortest requested: Courant of the
viscosity form, force criterion), KDK leapfrog as the solver's.
"""

from __future__ import annotations

import numpy as np

from cases.spec import load_case
from sph.density import SEARCH_FACTOR, compute_density, h_factor
from sph.forces import TABLE_COLUMNS, hydro_table
from sph.neighbours import gather_neighbours, symmetric_neighbours
from sph.simulation import refresh_tree_h, rows_by_particle
from sph.timestep import requested_dt
from sph.tree import build_tree
from sph.viscosity import ArtificialViscosity

#: Ghosts cover the search radius of an h that grows by up to this factor in one step.
GHOST_GROWTH = 1.3


class _Aug:
    """The arrays ``ArtificialViscosity.accelerations`` reads, over particles and ghosts."""

    class _State:
        pass

    def __init__(self, n):
        self.n = n
        self.state = self._State()
        self.table = np.zeros((n, TABLE_COLUMNS))
        self.acc_hydro = np.zeros((n, 3))
        self.dt_courant = np.zeros(n)


class PeriodicSph:
    """Isothermal SPH in the periodic box ``[lo, hi)`` (3,) with sound speed ``cs``.

    ``options`` are ``sph.*`` case overrides (e.g. ``["sph.viscosity=signal_velocity"]``).
    """

    def __init__(self, pos, vel, mass, lo, hi, cs, options=(), n_neigh=50):
        spec = load_case("bb93", [f"sph.n_neigh={n_neigh}", *options])
        self.av = ArtificialViscosity(spec)
        self.force_factor = spec.sph.force_factor
        self.lo = np.asarray(lo, dtype=float)
        self.box = np.asarray(hi, dtype=float) - self.lo
        self.pos = pos.copy()
        self.vel = vel.copy()
        self.mass = mass.copy()
        self.cs = float(cs)
        self.h_fact = h_factor(n_neigh)
        n = mass.size
        self.n = n
        vol = np.prod(self.box)
        self.h = self.h_fact * (mass * vol / mass.sum()) ** (1.0 / 3.0)
        self.rho = np.zeros(n)
        self.alpha = self.av.initial_alpha(n)
        self.alpha_t = np.zeros(n)
        self.t = 0.0
        self.acc = np.zeros((n, 3))
        self.acc, self.dt = self._derivs(self.vel)

    def _ghosts(self, margin):
        """Indices and shifts of the periodic images within ``margin`` of the box."""
        idx = np.arange(self.n)
        shift = np.zeros((self.n, 3))
        for ax in range(3):
            x = self.pos[idx, ax] + shift[:, ax]
            lo_side = x < self.lo[ax] + margin
            hi_side = x >= self.lo[ax] + self.box[ax] - margin
            add_idx = np.concatenate([idx[lo_side], idx[hi_side]])
            add_shift = np.concatenate([shift[lo_side], shift[hi_side]])
            add_shift[: lo_side.sum(), ax] += self.box[ax]
            add_shift[lo_side.sum():, ax] -= self.box[ax]
            idx = np.concatenate([idx, add_idx])
            shift = np.concatenate([shift, add_shift])
        return idx, shift

    def _derivs(self, vel):
        """Accelerations (n, 3) of the particles and the global step (alpha advanced)."""
        n = self.n
        margin = 2.0 * SEARCH_FACTOR * GHOST_GROWTH * self.h.max()
        src, shift = self._ghosts(margin)
        pos = np.ascontiguousarray(self.pos[src] + shift)
        m = len(src)
        mass = self.mass[src]
        h = self.h[src].copy()
        rho, omega, zeta = np.zeros(m), np.ones(m), np.zeros(m)
        real = np.arange(n, dtype=np.int64)
        # the solver's searches (sph.simulation): candidates within 2 SEARCH_FACTOR max(h_i, h_j)
        h_search = SEARCH_FACTOR * h
        tree = build_tree(pos, mass, h_search)
        cand = rows_by_particle(symmetric_neighbours(tree, pos, h_search, real), real, m)
        compute_density(pos, mass, h, real, self.h_fact, 0.0,
                        lambda r, i: rows_by_particle(gather_neighbours(tree, pos, r, i), i, m),
                        rho, omega, zeta, candidates=cand)
        for arr in (h, rho, omega):
            arr[n:] = arr[src[n:]]
        self.h, self.rho = h[:n].copy(), rho[:n].copy()
        aug = _Aug(m)
        aug.mass, aug.h, aug.rho, aug.omega = mass, h, rho, omega
        aug.cs = np.full(m, self.cs)
        aug.alpha = self.alpha[src].copy()
        aug.alpha_t = self.alpha_t[src].copy()
        aug.state.acc = np.ascontiguousarray(self.acc[src])
        aug.state.t = self.t
        press = self.cs**2 * rho
        rows = np.arange(m, dtype=np.int64)
        hydro_table(rows, mass, h, rho, omega, zeta, press, aug.cs, 1.0, aug.table)
        self.av.fill_table(rows, rho, omega, aug.alpha, aug.table)
        tree = refresh_tree_h(tree, h)
        nbrs = rows_by_particle(symmetric_neighbours(tree, pos, h, real), real, m)
        self.av.accelerations(aug, pos, np.ascontiguousarray(vel[src]), real, nbrs)
        self.alpha, self.alpha_t = aug.alpha[:n].copy(), aug.alpha_t[:n].copy()
        acc = aug.acc_hydro[:n].copy()
        dt = requested_dt(self.h, acc, aug.dt_courant[:n], self.force_factor)
        return acc, float(dt.min())

    def step(self, dt_max=np.inf):
        """One KDK leapfrog step of the global step (at most ``dt_max``); returns it."""
        dt = min(self.dt, dt_max)
        v_half = self.vel + 0.5 * dt * self.acc
        self.pos = self.lo + np.mod(self.pos + dt * v_half - self.lo, self.box)
        self.t += dt
        acc, self.dt = self._derivs(v_half + 0.5 * dt * self.acc)
        self.vel = v_half + 0.5 * dt * acc
        self.acc = acc
        return dt

    def run(self, t_end, callback=None):
        """Step to ``t_end``; ``callback(self)`` after each step."""
        while self.t < t_end * (1.0 - 1e-12):
            self.step(t_end - self.t)
            if callback is not None:
                callback(self)
