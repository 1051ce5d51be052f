"""The artificial viscosity of a case: its form, its switch and the per-particle alpha.

``sph.viscosity`` picks the form (``standard``: Monaghan & Gingold 1983, the physics
brief's; ``signal_velocity``: Monaghan 1997 as Phantom uses it), ``sph.av_switch``
the time dependence of alpha (``none``: ``sph.av_alpha`` for every particle;
``morris_monaghan``, ``cullen_dehnen``: ``sph.av_alpha_min`` ... ``sph.av_alpha_max``
with decay constant ``sph.av_decay``).  The formulas are in
``sph.viscosity_kernels`` and ``sph.av_switch_kernels``; this module holds the
parameters and calls them for the solver's active particles.

The default (standard form, no switch) runs ``sph.forces.hydro_accelerations``,
the constant-alpha loop, so its results are those of the solver without this
module.  A switch starts every particle at ``alpha_min`` (Phantom's start from a
file without alpha), raised to alpha_loc at t = 0 for Cullen & Dehnen.
"""

from __future__ import annotations

import numpy as np

from cases.spec import CaseSpec

from .av_switch_kernels import SWITCH_NONE, SWITCHES, shock_indicators, update_alpha
from .forces import Neighbours, Viscosity, hydro_accelerations
from .viscosity_kernels import (
    FORM_STANDARD,
    FORMS,
    AvParams,
    hydro_accelerations_av,
    viscosity_columns,
)


class ArtificialViscosity:
    """The viscosity options of a case and the step they take for the active particles.

    Parameters
    ----------
    spec : CaseSpec
        ``spec.sph`` gives the form, switch and alphas.
    """

    def __init__(self, spec: CaseSpec):
        s = spec.sph
        self.form = FORMS[s.viscosity]
        self.switch = SWITCHES[s.av_switch]
        self.constant = Viscosity(alpha=float(s.av_alpha), beta=float(s.av_beta),
                                  courant=float(s.courant))
        self.alpha_min = float(s.av_alpha_min)
        self.alpha_max = float(s.av_alpha_max)
        self.sigma = float(s.av_decay)
        alpha_ref = self.alpha_min if self.switch != SWITCH_NONE else float(s.av_alpha)
        self.params = AvParams(form=self.form, beta=float(s.av_beta), courant=float(s.courant),
                               alpha_ref=alpha_ref)

    @property
    def is_default(self) -> bool:
        """Standard form and a constant alpha: the loop of ``sph.forces``."""
        return self.form == FORM_STANDARD and self.switch == SWITCH_NONE

    def initial_alpha(self, n: int) -> np.ndarray:
        """alpha of every particle at the start, (N,)."""
        a = self.constant.alpha if self.switch == SWITCH_NONE else self.alpha_min
        return np.full(n, a)

    def fill_table(self, rows, rho, omega, alpha, table) -> None:
        """The alpha and 1/(Omega rho) columns of the pair loop's table (not read by default)."""
        if not self.is_default:
            viscosity_columns(rows, rho, omega, alpha, table)

    def accelerations(self, solver, pos, vel, active, nbrs) -> None:
        """Update alpha of the active particles (switch), then pressure + viscosity forces.

        Fills ``solver.acc_hydro`` and ``solver.dt_courant`` for the active rows;
        ``solver.alpha`` and ``solver.alpha_t`` are advanced to ``solver.state.t``.
        """
        nb = Neighbours(*nbrs)
        if self.is_default:
            hydro_accelerations(pos, vel, solver.table, active, nb, self.constant,
                                solver.acc_hydro, solver.dt_courant)
            return
        if self.switch != SWITCH_NONE:
            n = solver.n
            div_v, ddivv_dt, xi = np.zeros(n), np.zeros(n), np.ones(n)
            shock_indicators(pos, vel, solver.state.acc, solver.mass, solver.h, solver.rho,
                             solver.omega, active, nb, div_v, ddivv_dt, xi)
            update_alpha(self.switch, solver.alpha, solver.alpha_t, active,
                         float(solver.state.t), div_v, ddivv_dt, xi, solver.h, solver.cs,
                         self.alpha_min, self.alpha_max, self.sigma)
            viscosity_columns(active, solver.rho, solver.omega, solver.alpha, solver.table)
        hydro_accelerations_av(pos, vel, solver.table, active, nb, self.params,
                               solver.acc_hydro, solver.dt_courant)
