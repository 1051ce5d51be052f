"""Sink particles of the grid solver after Federrath et al. (2010, ApJ 713, 269).

:class:`GridSinks` holds the sinks (cgs arrays) and runs their part of a global step on
the finest level of the hierarchy (docs/grid.md, 'Sinks'):

* gravity: each sink's mass is spread over an M4-spline cloud of the softening radius on
  every level's density before the Poisson solve (:meth:`GridSinks.deposit`), so the gas
  feels the sinks through the potential (softened inside that radius, Newtonian outside);
  a sink is accelerated by the centred potential gradient of the finest level averaged
  with the same weights (:func:`grid.sink_kernels.spline_acceleration`), which holds the
  gas, the other sinks and (cancelling exactly on a uniform mesh) no self-force;
* motion: kick then drift with the gas's step, the step limited to ``CELL_FRACTION`` of
  a finest cell (:meth:`GridSinks.inverse_time_step`); a sink whose accretion region
  would leave the finest level stops the run (:class:`cases.solver.NumericalFailure`);
* accretion of the gas above the threshold within the accretion radius, bound to the sink
  and the gas around it and falling towards it; mass, momentum and (orbital + spin)
  angular momentum are moved from the gas to the sink exactly (the sink goes to the
  centre of mass);
* creation in finest-level cells above the threshold with converging flow, a potential
  minimum within the accretion radius, a bound, Jeans-unstable control volume and no
  sink within the accretion radius.

Mirror symmetry (``mirror_z``): sinks live on the mirror plane z = 0 and stand for the
whole domain (a sink and its image are one object); they are created only in the layer
of cells next to the plane, accrete from both halves (twice the stored half's mass, the
z components of momentum and of position cancel) and move in the plane.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cases.sinks import SinkParams, SinkState
from cases.solver import NumericalFailure

from .heating import effective_pressure
from .levels import Level
from .sink_kernels import (
    accrete,
    creation_candidates,
    deposit_spline,
    enclosed_mass,
    pair_potential_energy,
    spline_acceleration,
)

#: Largest distance a sink moves in one step, in finest-level cells.
CELL_FRACTION = 0.25

#: The arrays of a sink set, name -> trailing shape (cases.sinks.SinkState's layout).
ARRAYS = {"ids": (), "mass": (), "pos": (3,), "vel": (3,), "spin": (3,), "t_form": ()}

#: Smallest spline-cloud radius on a level, in its cells (a cloud narrower than two cells
#: is no longer round on the mesh).
MIN_CLOUD_CELLS = 2.0


def jeans_density(cs2: float, dx: float, eta: float, g_const: float) -> float:
    """Density at which a cell of size dx has Jeans number eta [g/cm^3].

    J = dx sqrt(G rho / (pi c^2)) = eta  <=>  rho = pi eta^2 c^2 / (G dx^2); above it
    Truelove heating takes over (docs/grid.md, 'Truelove heating').
    """
    return math.pi * eta * eta * cs2 / (g_const * dx * dx)


class GridSinks:
    """The sinks of a grid run and their creation, accretion and motion.

    Parameters
    ----------
    finest : int
        Index of the finest level (sinks live on it).
    rho_thr : float
        Creation and accretion threshold density [g/cm^3].
    accretion_cells : float
        Accretion radius in finest-level cells.
    softening : float
        Radius [cm] of the spline cloud the sink mass is spread over (at least
        ``MIN_CLOUD_CELLS`` cells of each level).
    g_const : float
        Gravitational constant (cgs).
    mirror : bool
        z = 0 is a mirror plane (sinks on the plane).
    """

    def __init__(self, finest: int, rho_thr: float, accretion_cells: float, softening: float,
                 g_const: float, mirror: bool):
        if not rho_thr > 0.0:
            raise ValueError(f"sink threshold density must be positive, got {rho_thr}")
        if not accretion_cells >= 1.0:
            raise ValueError(f"accretion radius must be at least one cell, got {accretion_cells}")
        self.finest = finest
        self.rho_thr = float(rho_thr)
        self.accretion_cells = float(accretion_cells)
        self.softening = float(softening)
        self.g_const = g_const
        self.mirror = mirror
        self.next_id = 0
        self.ids = np.zeros(0, dtype=np.int64)
        self.mass = np.zeros(0)
        self.pos = np.zeros((0, 3))
        self.vel = np.zeros((0, 3))
        self.spin = np.zeros((0, 3))
        self.t_form = np.zeros(0)
        self.accreted = 0.0  # gas mass moved into sinks so far [g]
        self._skipped_off_plane = False

    @classmethod
    def from_params(cls, params: SinkParams, levels: list[Level], cs2: float, eta: float,
                    g_const: float, mirror: bool) -> GridSinks:
        """The sinks of a case: threshold ``params.creation_density`` of the Truelove
        density of the finest level (:func:`jeans_density` with eta = grid.heating_eta),
        accretion radius ``params.accretion_cells`` finest cells, softening
        ``params.softening_radius`` of that radius."""
        dx = levels[-1].dx
        rho_thr = params.creation_density(jeans_density(cs2, dx, eta, g_const))
        r_acc = params.accretion_cells * dx
        return cls(len(levels) - 1, rho_thr, params.accretion_cells,
                   params.softening_radius(r_acc), g_const, mirror)

    def cloud_radius(self, lev: Level) -> float:
        """Radius [cm] of the spline cloud of a sink on level ``lev``."""
        return max(self.softening, MIN_CLOUD_CELLS * lev.dx)

    # --- bookkeeping ----------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of sinks."""
        return int(self.mass.shape[0])

    def add(self, mass: float, pos, vel, t: float, spin=(0.0, 0.0, 0.0)) -> int:
        """Append a sink (cgs) and return its id."""
        sid = self.next_id
        self.next_id += 1
        self.ids = np.append(self.ids, np.int64(sid))
        self.mass = np.append(self.mass, float(mass))
        self.pos = np.vstack([self.pos, np.asarray(pos, dtype=np.float64)[None, :]])
        self.vel = np.vstack([self.vel, np.asarray(vel, dtype=np.float64)[None, :]])
        self.spin = np.vstack([self.spin, np.asarray(spin, dtype=np.float64)[None, :]])
        self.t_form = np.append(self.t_form, float(t))
        return sid

    def arrays(self) -> dict[str, np.ndarray]:
        """Copies of the sink arrays (ids, mass, pos, vel, spin, t_form), cgs."""
        return {name: np.array(getattr(self, name)) for name in ARRAYS}

    def set_arrays(self, arrays: dict[str, np.ndarray], next_id: int | None = None) -> None:
        """Replace the sinks by ``arrays`` (the layout of :meth:`arrays`)."""
        for name, tail in ARRAYS.items():
            a = np.asarray(arrays[name], dtype=np.int64 if name == "ids" else np.float64)
            setattr(self, name, np.array(a.reshape((-1, *tail))))
        self.next_id = (int(self.ids.max()) + 1 if self.n else 0) if next_id is None else next_id

    def state(self) -> SinkState:
        """The sinks as a :class:`cases.sinks.SinkState` (copies, cgs)."""
        return SinkState(**self.arrays(), next_id=self.next_id)

    def checkpoint_state(self) -> dict[str, Any]:
        """Everything a resumed run needs (SinkState.to_arrays, the accreted mass)."""
        out = self.state().to_arrays()
        out["sinks_accreted"] = self.accreted
        return out

    def restore_state(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`checkpoint_state`."""
        st = SinkState.from_arrays(state)
        self.set_arrays({k: getattr(st, k) for k in ARRAYS}, st.next_id)
        self.accreted = float(state.get("sinks_accreted", 0.0))

    def totals(self) -> dict[str, float]:
        """Mass [g], momentum [g cm/s] and angular momentum about the origin (orbital +
        spin) [g cm^2/s] of all sinks."""
        p = (self.mass[:, None] * self.vel).sum(axis=0)
        orbital = (self.mass[:, None] * np.cross(self.pos, self.vel)).sum(axis=0)
        ang = orbital + self.spin.sum(axis=0)
        return {"mass": float(self.mass.sum()), "px": float(p[0]), "py": float(p[1]),
                "pz": float(p[2]), "lx": float(ang[0]), "ly": float(ang[1]),
                "l_z": float(ang[2])}

    # --- gravity and motion ---------------------------------------------------------------
    def deposit(self, levels: list[Level], rho_levels: list[np.ndarray]) -> list[np.ndarray]:
        """Copies of the active densities with the sink masses spread over their spline
        clouds (radius :meth:`cloud_radius`) on every level."""
        if not self.n:
            return rho_levels
        out = []
        for k, (lev, rho) in enumerate(zip(levels, rho_levels)):
            rho = np.array(rho)
            lost = deposit_spline(rho, self.mass, self.pos, np.array(lev.geometry.origin),
                                  lev.dx, self.cloud_radius(lev), self.mirror)
            if lost > 0.0 and k == self.finest:
                raise RuntimeError("a sink's mass fell outside the finest level")
            out.append(rho)
        return out

    def inverse_time_step(self, levels: list[Level]) -> float:
        """1 / the largest step [1/s] that keeps every sink within CELL_FRACTION of a
        finest cell: |v| dt and |a| dt^2 / 2 below that distance."""
        if not self.n:
            return 0.0
        lev = levels[self.finest]
        d = CELL_FRACTION * lev.dx
        v = float(np.sqrt((self.vel**2).sum(axis=1)).max())
        a = float(np.sqrt((self._acceleration(lev) ** 2).sum(axis=1)).max())
        return max(v / d, math.sqrt(0.5 * a / d))

    def _acceleration(self, lev: Level) -> np.ndarray:
        acc = spline_acceleration(lev.phi, self.pos, np.array(lev.geometry.origin), lev.dx,
                                  lev.ng, self.cloud_radius(lev), self.mirror)
        if self.mirror:
            acc[:, 2] = 0.0
        return acc

    def kick_drift(self, levels: list[Level], dt: float, t: float, steps: int) -> None:
        """v += a dt with the potential the gas was kicked with, then x += v dt."""
        if not self.n:
            return
        lev = levels[self.finest]
        self.vel += self._acceleration(lev) * dt
        self.pos += self.vel * dt
        self.check_inside(levels, t, steps)

    def check_inside(self, levels: list[Level], t: float, steps: int) -> None:
        """Raise NumericalFailure for a sink whose accretion region or spline cloud (plus
        the cells the potential gradient reads) is no longer inside the finest level."""
        lev = levels[self.finest]
        geo = lev.geometry
        margin = self.margin(lev)
        for s in range(self.n):
            x = self.pos[s]
            for a in range(3):
                low_ok = (self.mirror and a == 2) or x[a] - margin >= geo.origin[a]
                if not (low_ok and x[a] + margin <= geo.upper[a]):
                    raise NumericalFailure(
                        "sink", f"sink {int(self.ids[s])} at x = ({x[0]:.3e}, {x[1]:.3e}, "
                        f"{x[2]:.3e}) cm", t, steps,
                        f"its accretion region or cloud ({margin:.3e} cm) leaves level "
                        f"{self.finest}, the finest level, whose cells span "
                        f"{geo.origin} .. {geo.upper} cm; sinks must stay on the finest "
                        "level (a larger subgrid or fewer levels keep it there)")

    def margin(self, lev: Level) -> float:
        """Distance [cm] a sink keeps from the edges of the finest level: its accretion
        radius or cloud radius, whichever is larger, plus two cells."""
        return max(self.accretion_cells * lev.dx, self.cloud_radius(lev)) + 2.0 * lev.dx

    # --- accretion and creation -----------------------------------------------------------
    def _apply(self, s: int, sums: np.ndarray) -> None:
        """Move the accreted mass, momentum and angular momentum into sink s."""
        f = 2.0 if self.mirror else 1.0
        dm = f * sums[0]
        if not dm > 0.0:
            return
        p, mx, ang = f * sums[1:4], f * sums[4:7], f * sums[7:10]
        if self.mirror:
            p[2] = mx[2] = ang[0] = ang[1] = 0.0
        m0, x0, v0 = self.mass[s], self.pos[s].copy(), self.vel[s].copy()
        m1 = m0 + dm
        x1 = (m0 * x0 + mx) / m1
        v1 = (m0 * v0 + p) / m1
        self.spin[s] += m0 * np.cross(x0, v0) + ang - m1 * np.cross(x1, v1)
        self.mass[s], self.pos[s], self.vel[s] = m1, x1, v1
        self.accreted += dm

    def _accrete_one(self, lev: Level, s: int, check_bound: bool) -> float:
        origin = np.array(lev.geometry.origin)
        x_s = self.pos[s].copy()
        r_acc = self.accretion_cells * lev.dx
        # bound to the sink and the gas around it: a new sink holds only the small excess
        # above the threshold, and a test against its mass alone accretes nothing more
        # (docs/grid.md, 'Sinks')
        m_gas = enclosed_mass(lev.rho, origin, lev.dx, lev.ng, x_s, r_acc)
        m_bind = float(self.mass[s]) + (2.0 if self.mirror else 1.0) * m_gas
        sums = accrete(lev.rho, lev.vx, lev.vy, lev.vz, origin, lev.dx, lev.ng, x_s,
                       self.vel[s].copy(), m_bind, r_acc, self.rho_thr, self.g_const,
                       check_bound)
        self._apply(s, sums)
        return float(sums[0])

    def accrete_all(self, levels: list[Level]) -> bool:
        """Accretion onto every sink (in id order); True when any gas was removed."""
        lev = levels[self.finest]
        return any([self._accrete_one(lev, s, True) > 0.0 for s in range(self.n)])

    def create(self, levels: list[Level], eos, heat: np.ndarray, t: float) -> list[str]:
        """New sinks from the cells of the finest level that pass every creation test;
        each takes the gas above the threshold in its accretion region at once.  Returns
        one message per new sink (and one, once, for candidates off the mirror plane)."""
        lev = levels[self.finest]
        r_cells = self.accretion_cells
        margin = int(math.ceil(self.margin(lev) / lev.dx))
        lo, hi = lev.bounds()
        lo = lo + margin
        hi = hi - margin
        if self.mirror:
            lo[2], hi[2] = lev.ng, lev.ng + 1
        cand = creation_candidates(lev.rho, lev.vx, lev.vy, lev.vz, lev.phi, self.rho_thr,
                                   r_cells, lo, hi)
        if self.mirror and not self._skipped_off_plane:
            off = creation_candidates(lev.rho, lev.vx, lev.vy, lev.vz, lev.phi, self.rho_thr,
                                      r_cells, np.array([lo[0], lo[1], lev.ng + 1]),
                                      np.array([hi[0], hi[1], lev.ng + lev.n[2] - margin]))
            messages = []
            if len(off):
                self._skipped_off_plane = True
                messages.append(f"sinks: {len(off)} candidate cell(s) off the mirror plane at "
                                f"t = {t:.4e} s not turned into sinks (with mirror_z sinks "
                                "live on z = 0)")
        else:
            messages = []
        if not len(cand):
            return messages
        order = np.argsort([-lev.rho[tuple(c)] for c in cand], kind="stable")
        geo = lev.geometry
        r_acc = r_cells * lev.dx
        for c in cand[order]:
            x = np.array([geo.origin[a] + (c[a] - lev.ng + 0.5) * lev.dx for a in range(3)])
            if self.mirror:
                x[2] = 0.0
            if not lev.rho[tuple(c)] > self.rho_thr:  # taken by a sink made this step
                continue
            if self.n and float(np.sqrt(((self.pos - x) ** 2).sum(axis=1)).min()) < r_acc:
                continue
            energies = self.control_volume_energies(lev, c, eos, heat)
            e_grav, e_th, e_kin = energies
            if not (e_grav + e_th + e_kin < 0.0 and 2.0 * e_th < -e_grav):
                continue
            sid = self.add(0.0, x, np.zeros(3), t)
            self._accrete_one(lev, self.n - 1, False)
            messages.append(f"sink {sid} formed at t = {t:.4e} s, x = ({x[0]:.3e}, {x[1]:.3e}, "
                            f"{x[2]:.3e}) cm, mass {self.mass[-1]:.3e} g (E_grav {e_grav:.2e}, "
                            f"E_th {e_th:.2e}, E_kin {e_kin:.2e} erg)")
        return messages

    def control_volume_energies(self, lev: Level, c, eos, heat: np.ndarray):
        """(E_grav, E_th, E_kin) [erg] of the gas within r_acc of cell ``c`` (ghosted
        indices): pairwise self-gravity of the cell masses, (3/2) P_eff/rho per unit mass,
        and the kinetic energy relative to the control volume's centre of mass.  With
        mirror symmetry the mirror images of the cells take part."""
        ng = lev.ng
        r = int(math.ceil(self.accretion_cells))
        rc2 = self.accretion_cells**2
        off = np.arange(-r, r + 1)
        a, b, d = np.meshgrid(off, off, off, indexing="ij")
        keep = (a * a + b * b + d * d) <= rc2
        idx = np.stack([a[keep] + c[0], b[keep] + c[1], d[keep] + c[2]], axis=1)
        if self.mirror:  # the stored half: cells at or above the plane
            idx = idx[idx[:, 2] >= ng]
        i, j, k = idx.T
        vol = lev.dx**3
        rho = lev.rho[i, j, k]
        m = rho * vol
        u = np.stack([0.5 * (lev.vx[i, j, k] + lev.vx[i + 1, j, k]),
                      0.5 * (lev.vy[i, j, k] + lev.vy[i, j + 1, k]),
                      0.5 * (lev.vz[i, j, k] + lev.vz[i, j, k + 1])], axis=1)
        x = (idx - ng + 0.5) * lev.dx + np.array(lev.geometry.origin)
        if self.mirror:
            x = np.vstack([x, x * np.array([1.0, 1.0, -1.0])])
            u = np.vstack([u, u * np.array([1.0, 1.0, -1.0])])
            m = np.concatenate([m, m])
            rho = np.concatenate([rho, rho])
        e_grav = pair_potential_energy(x, m, self.g_const)
        p_eff = np.array([effective_pressure(float(r_), eos, heat) for r_ in rho])
        e_th = float((1.5 * m * p_eff / rho).sum())
        u_cm = (m[:, None] * u).sum(axis=0) / m.sum()
        e_kin = float(0.5 * (m * ((u - u_cm) ** 2).sum(axis=1)).sum())
        return float(e_grav), e_th, e_kin
