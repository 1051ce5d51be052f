"""Time-dependent artificial viscosity: the shock indicators and the alpha update.

Two switches (``sph.av_switch``), each keeping ``alpha_min <= alpha_i <= alpha_max``
and relaxing over the decay time ``tau_i = h_i / (sigma c_i)`` (``sph.av_decay`` =
sigma; Phantom's value 0.1):

* ``morris_monaghan`` (Morris & Monaghan 1997)::

      d alpha_i / dt = max(-div v_i, 0) - (alpha_i - alpha_min) / tau_i

  with the SPH divergence ``div v_i = -sum_j m_j v_ij . grad W_ij(h_i) / (Omega_i rho_i)``;

* ``cullen_dehnen`` (Cullen & Dehnen 2010, as Phantom implements it, Price et al.
  2018 eqs. 42-44)::

      A_i         = xi_i max(-d(div v_i)/dt, 0)
      alpha_loc,i = min(max(10 h_i^2 A_i / c_i^2, alpha_min), alpha_max)
      alpha_i     = alpha_loc,i if alpha_i < alpha_loc,i, else it relaxes to alpha_loc,i over tau_i

  with ``d(div v)/dt = div a - tr(grad v . grad v)`` and the limiter
  ``xi = (div v)_-^2 / ((div v)_-^2 + |curl v|^2)`` ((div v)_- = max(-div v, 0)),
  all from the linearly exact (matrix-corrected) gradients of v and a, a being each
  particle's acceleration of its last evaluation.

Both use the implicit (unconditionally stable) form of the decay over the time
``dt_i`` since the particle's last update, as Phantom does.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .forces import _dw_select

#: Switch codes (``sph.av_switch``).
SWITCH_NONE, SWITCH_MORRIS_MONAGHAN, SWITCH_CULLEN_DEHNEN = 0, 1, 2
SWITCHES = {"none": SWITCH_NONE, "morris_monaghan": SWITCH_MORRIS_MONAGHAN,
            "cullen_dehnen": SWITCH_CULLEN_DEHNEN}
#: Cullen & Dehnen's alpha_loc = CD_SOURCE_FACTOR h^2 A / c^2 (Phantom's factor, with h
#: its smoothing length, support 2h, as sphgrid's).
CD_SOURCE_FACTOR = 10.0


@njit(cache=True, inline="always")
def _solve3(m, b):
    """x with x . m = b for a 3x3 matrix m (row vector b); zeros for a singular m."""
    c00 = m[1, 1] * m[2, 2] - m[1, 2] * m[2, 1]
    c01 = m[1, 2] * m[2, 0] - m[1, 0] * m[2, 2]
    c02 = m[1, 0] * m[2, 1] - m[1, 1] * m[2, 0]
    det = m[0, 0] * c00 + m[0, 1] * c01 + m[0, 2] * c02
    out = np.zeros(3)
    if abs(det) == 0.0:
        return out
    inv = np.empty((3, 3))
    inv[0, 0] = c00
    inv[1, 0] = c01
    inv[2, 0] = c02
    inv[0, 1] = m[0, 2] * m[2, 1] - m[0, 1] * m[2, 2]
    inv[1, 1] = m[0, 0] * m[2, 2] - m[0, 2] * m[2, 0]
    inv[2, 1] = m[0, 1] * m[2, 0] - m[0, 0] * m[2, 1]
    inv[0, 2] = m[0, 1] * m[1, 2] - m[0, 2] * m[1, 1]
    inv[1, 2] = m[0, 2] * m[1, 0] - m[0, 0] * m[1, 2]
    inv[2, 2] = m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]
    for c in range(3):
        out[c] = (b[0] * inv[0, c] + b[1] * inv[1, c] + b[2] * inv[2, c]) / det
    return out


@njit(cache=True, parallel=True)
def shock_indicators(pos, vel, acc, mass, h, rho, omega, active, nbrs, div_v, ddivv_dt, xi):
    """div v, d(div v)/dt and the Cullen-Dehnen limiter xi of the active particles.

    Parameters
    ----------
    pos, vel, acc : (N, 3) float64
        Positions, (predicted) velocities and accelerations of the last evaluation.
    mass, h, rho, omega : (N,) float64
    active : (A,) int64
    nbrs : sph.forces.Neighbours
        Superset of every j with r_ij < 2 h_i (pairs beyond add nothing).
    div_v, ddivv_dt, xi : (N,) float64
        Out, active rows: the SPH divergence ``-sum m_j v_ij . grad W(h_i) / (Omega rho)``
        [1/time], ``div a - tr(grad v grad v)`` from the matrix-corrected gradients
        [1/time^2] and ``(div v)_-^2 / ((div v)_-^2 + |curl v|^2)`` (1 where both vanish).
    """
    start = nbrs.start
    count = nbrs.count
    nbr = nbrs.nbr
    inv_pi = 1.0 / math.pi
    for a in prange(active.size):
        i = active[a]
        inv_h = 1.0 / h[i]
        norm = inv_pi * inv_h ** 4
        rm = np.zeros((3, 3))  # sum m_j (x_j - x_i)_a dW_b
        gv = np.zeros((3, 3))  # sum m_j (v_j - v_i)_a dW_b
        ga = np.zeros((3, 3))  # sum m_j (a_j - a_i)_a dW_b
        dsum = 0.0
        for k in range(start[i], start[i] + count[i]):
            j = nbr[k]
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            dz = pos[i, 2] - pos[j, 2]
            r = math.sqrt(dx * dx + dy * dy + dz * dz)
            if r <= 0.0:
                continue
            g = _dw_select(r * inv_h) * norm / r * mass[j]  # m_j grad_i W = g (x_i - x_j)
            if g == 0.0:
                continue
            gx = g * dx
            gy = g * dy
            gz = g * dz
            for p in range(3):
                dvp = vel[j, p] - vel[i, p]
                dap = acc[j, p] - acc[i, p]
                dp = pos[i, p] - pos[j, p]
                dsum -= dvp * dp * g
                rm[p, 0] -= dp * gx
                rm[p, 1] -= dp * gy
                rm[p, 2] -= dp * gz
                gv[p, 0] += dvp * gx
                gv[p, 1] += dvp * gy
                gv[p, 2] += dvp * gz
                ga[p, 0] += dap * gx
                ga[p, 1] += dap * gy
                ga[p, 2] += dap * gz
        div_v[i] = -dsum / (omega[i] * rho[i])
        # each row p of the gradient tensor: grad f_p . rm = (gv row p)
        dv = np.zeros((3, 3))
        da = np.zeros((3, 3))
        for p in range(3):
            dv[p, :] = _solve3(rm, gv[p, :])
            da[p, :] = _solve3(rm, ga[p, :])
        div_a = da[0, 0] + da[1, 1] + da[2, 2]
        tr = 0.0
        for p in range(3):
            for q in range(3):
                tr += dv[p, q] * dv[q, p]
        ddivv_dt[i] = div_a - tr
        divc = dv[0, 0] + dv[1, 1] + dv[2, 2]
        cx = dv[2, 1] - dv[1, 2]
        cy = dv[0, 2] - dv[2, 0]
        cz = dv[1, 0] - dv[0, 1]
        comp = max(-divc, 0.0) ** 2
        curl2 = cx * cx + cy * cy + cz * cz
        xi[i] = comp / (comp + curl2) if comp + curl2 > 0.0 else 1.0


@njit(cache=True)
def cullen_dehnen_local(ddivv_dt, xi, h, cs, alpha_min, alpha_max):
    """Cullen & Dehnen's alpha_loc of one particle (module docstring)."""
    source = CD_SOURCE_FACTOR * h * h * xi * max(-ddivv_dt, 0.0)
    return min(max(source / (cs * cs), alpha_min), alpha_max)


@njit(cache=True, parallel=True)
def update_alpha(switch, alpha, alpha_t, active, t, div_v, ddivv_dt, xi, h, cs,
                 alpha_min, alpha_max, sigma):
    """Advance ``alpha`` of the active particles from ``alpha_t`` to ``t`` (module docstring).

    ``alpha_t`` (N,) is the time of each particle's last update (set to ``t``);
    ``div_v``, ``ddivv_dt``, ``xi`` are :func:`shock_indicators`' outputs.
    """
    for a in prange(active.size):
        i = active[a]
        dt = t - alpha_t[i]
        inv_tau = sigma * cs[i] / h[i]
        damp = 1.0 / (1.0 + dt * inv_tau)
        if switch == SWITCH_MORRIS_MONAGHAN:
            source = max(-div_v[i], 0.0)
            new = (alpha[i] + dt * (source + alpha_min * inv_tau)) * damp
            alpha[i] = min(max(new, alpha_min), alpha_max)
        else:
            loc = cullen_dehnen_local(ddivv_dt[i], xi[i], h[i], cs[i], alpha_min, alpha_max)
            if alpha[i] < loc:
                alpha[i] = loc
            else:
                alpha[i] = (alpha[i] + dt * loc * inv_tau) * damp
        alpha_t[i] = t
