"""Global diagnostics of the SPH state, in cgs (the series variables and extras).

``rho_cen`` is the SPH density estimate at the origin, ``sum_j m_j W(|r_j|, h_j)``
(physics brief).  ``e_grav = 1/2 sum_i m_i pot_i`` with the tree potential of
the last force evaluation, which is fresh for every particle at a top-level
step boundary (all particles are active there).  ``e_therm`` is
``sum_i m_i u(rho_i)`` with ``cases.eos.internal_energy``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from cases.eos import EosParams, internal_energy

from .density import density_at_points


@njit(cache=True, parallel=True)
def thermal_energy(mass, rho, eos):
    """sum_i m_i u(rho_i) (units of mass x eos cs^2)."""
    s = 0.0
    for i in prange(mass.size):
        s += mass[i] * internal_energy(rho[i], eos)
    return s


def solver_diagnostics(solver) -> dict[str, float]:
    """Series values of an :class:`sph.simulation.SphSolver` (cgs)."""
    u = solver.units
    st = solver.state
    m = solver.mass
    rho_cgs = solver.rho * u.density
    origin = np.zeros((1, 3))
    rho_cen = density_at_points(origin, st.pos, m, solver.h)[0] * u.density
    p = (m[:, None] * st.vel).sum(axis=0) * u.mass * u.velocity
    l_z = float(np.sum(m * (st.pos[:, 0] * st.vel[:, 1] - st.pos[:, 1] * st.vel[:, 0])))
    above = rho_cgs > solver.rho_crit
    e_kin = 0.5 * float(np.sum(m * np.einsum("ij,ij->i", st.vel, st.vel)))
    e_grav = 0.5 * float(np.sum(m * solver.pot))
    e = solver.eos
    eos_cgs = EosParams(e.kind, e.cs2 * u.velocity**2, e.rho1 * u.density, e.rho2 * u.density)
    e_therm = thermal_energy(m * u.mass, rho_cgs, eos_cgs)
    bins = st.bins
    dt_top = solver.stepper.last_dt_top
    mass = float(m.sum())
    ks = solver.sink
    if ks is not None and ks.n:  # totals of gas and sinks, sinks predicted to t
        sk = ks.state_cgs(u, solver.t_code)
        mass += sk.total_mass / u.mass
        p = p + sk.momentum()
        l_z += float(sk.angular_momentum()[2]) / u.angular_momentum
        e_kin += 0.5 * float(np.sum(sk.mass * (sk.vel ** 2).sum(axis=1))) / u.energy
        e_grav += ks.potential_energy(st.pos, m, sk.pos / u.length)
    return {
        "rho_max": float(rho_cgs.max()),
        "rho_cen": float(rho_cen),
        "mass": mass * u.mass,
        "e_kin": e_kin * u.energy,
        "e_grav": e_grav * u.energy,
        "e_therm": float(e_therm),
        "l_z": l_z * u.angular_momentum,
        "p_x": float(p[0]),
        "p_y": float(p[1]),
        "p_z": float(p[2]),
        "h_min": float(solver.h.min() * u.length),
        "h_max": float(solver.h.max() * u.length),
        "n_above_rho_crit": int(above.sum()),
        "mass_above_rho_crit": float(m[above].sum() * u.mass),
        "n_bins": int(np.unique(bins).size),
        "dt_min": float(dt_top / 2.0 ** int(bins.max()) * u.time),
    }
