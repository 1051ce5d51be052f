"""Numba kernels of the SPH sink particles: pure functions on arrays (code units, G = 1).

Sink gravity (on gas, on sinks, from gas) is a direct sum: sinks are few, so the cost
is O(N n_sinks).  Every pair involving a sink is softened with the M4 spline kernel of
softening length ``eps`` (:func:`sph.softening.kernel_force_potential`, support
``2 eps``), one ``eps`` for all such pairs, so that the pair force is antisymmetric
and exactly Newtonian beyond ``2 eps`` (the sink softening radius).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from cases.eos import internal_energy

from .kernel import dw_cubic
from .softening import kernel_force_potential, pair_potential


@njit(cache=True, parallel=True)
def sinks_on_gas(pos, active, sink_pos, sink_mass, eps, acc, pot):
    """Acceleration and potential that the sinks cause at the active gas particles.

    Parameters
    ----------
    pos : (N, 3) float
        Gas positions.
    active : (A,) int64
        Rows to evaluate.
    sink_pos : (S, 3) float
    sink_mass : (S,) float
    eps : float
        Softening length (the softening radius is ``2 eps``).
    acc, pot : (A, 3), (A,) float
        Filled row by row of ``active``: ``acc = -sum_s m_s F r_vec``,
        ``pot = -sum_s m_s phi``.
    """
    ns = sink_mass.size
    for k in prange(active.size):
        i = active[k]
        ax = 0.0
        ay = 0.0
        az = 0.0
        p = 0.0
        for s in range(ns):
            dx = pos[i, 0] - sink_pos[s, 0]
            dy = pos[i, 1] - sink_pos[s, 1]
            dz = pos[i, 2] - sink_pos[s, 2]
            r = (dx * dx + dy * dy + dz * dz) ** 0.5
            f, ph = kernel_force_potential(r, eps)
            ax -= sink_mass[s] * f * dx
            ay -= sink_mass[s] * f * dy
            az -= sink_mass[s] * f * dz
            p -= sink_mass[s] * ph
        acc[k, 0] = ax
        acc[k, 1] = ay
        acc[k, 2] = az
        pot[k] = p


@njit(cache=True, parallel=True)
def gas_on_sink(pos, mass, centre, eps):
    """Acceleration (3,) at ``centre`` caused by every gas particle, softened with eps."""
    ax = 0.0
    ay = 0.0
    az = 0.0
    for j in prange(mass.size):
        dx = centre[0] - pos[j, 0]
        dy = centre[1] - pos[j, 1]
        dz = centre[2] - pos[j, 2]
        r = (dx * dx + dy * dy + dz * dz) ** 0.5
        f, _ = kernel_force_potential(r, eps)
        ax -= mass[j] * f * dx
        ay -= mass[j] * f * dy
        az -= mass[j] * f * dz
    out = np.empty(3)
    out[0] = ax
    out[1] = ay
    out[2] = az
    return out


@njit(cache=True)
def sinks_on_sinks(sink_pos, sink_mass, eps, acc):
    """Add the mutual accelerations of the sinks to ``acc`` (S, 3)."""
    ns = sink_mass.size
    for a in range(ns):
        for b in range(a + 1, ns):
            dx = sink_pos[a, 0] - sink_pos[b, 0]
            dy = sink_pos[a, 1] - sink_pos[b, 1]
            dz = sink_pos[a, 2] - sink_pos[b, 2]
            r = (dx * dx + dy * dy + dz * dz) ** 0.5
            f, _ = kernel_force_potential(r, eps)
            acc[a, 0] -= sink_mass[b] * f * dx
            acc[a, 1] -= sink_mass[b] * f * dy
            acc[a, 2] -= sink_mass[b] * f * dz
            acc[b, 0] += sink_mass[a] * f * dx
            acc[b, 1] += sink_mass[a] * f * dy
            acc[b, 2] += sink_mass[a] * f * dz


@njit(cache=True)
def sink_potential_energy(pos, mass, sink_pos, sink_mass, eps):
    """Potential energy of the gas-sink and sink-sink pairs (each pair once)."""
    e = 0.0
    ns = sink_mass.size
    for s in range(ns):
        for j in range(mass.size):
            dx = pos[j, 0] - sink_pos[s, 0]
            dy = pos[j, 1] - sink_pos[s, 1]
            dz = pos[j, 2] - sink_pos[s, 2]
            r = (dx * dx + dy * dy + dz * dz) ** 0.5
            e -= mass[j] * sink_mass[s] * kernel_force_potential(r, eps)[1]
        for b in range(s + 1, ns):
            dx = sink_pos[b, 0] - sink_pos[s, 0]
            dy = sink_pos[b, 1] - sink_pos[s, 1]
            dz = sink_pos[b, 2] - sink_pos[s, 2]
            r = (dx * dx + dy * dy + dz * dz) ** 0.5
            e -= sink_mass[b] * sink_mass[s] * kernel_force_potential(r, eps)[1]
    return e


@njit(cache=True)
def within(pos, centre, radius):
    """Rows of ``pos`` closer than ``radius`` to ``centre`` (ascending order)."""
    r2 = radius * radius
    out = np.empty(pos.shape[0], dtype=np.int64)
    n = 0
    for j in range(pos.shape[0]):
        dx = pos[j, 0] - centre[0]
        dy = pos[j, 1] - centre[1]
        dz = pos[j, 2] - centre[2]
        if dx * dx + dy * dy + dz * dz < r2:
            out[n] = j
            n += 1
    return out[:n]


@njit(cache=True)
def clump_energies(pos, vel, mass, h, u_therm, rows):
    """Energies of the particles ``rows`` in their centre-of-mass frame.

    Returns ``(e_therm, e_kin, e_rot, e_grav)``: thermal ``sum m u``, kinetic
    ``1/2 sum m |v - v_cm|^2``, rotational ``1/2 sum m |(r - r_cm) x (v - v_cm)|^2 /
    |r - r_cm|^2`` (the kinetic energy of the motion about the centre of mass) and
    the clump's own gravitational energy ``-sum_{i<j} m_i m_j phi_ij`` (kernel
    softened with h_i and h_j averaged, as the gas self-gravity).
    """
    n = rows.size
    mt = 0.0
    rc = np.zeros(3)
    vc = np.zeros(3)
    for k in range(n):
        i = rows[k]
        mt += mass[i]
        for d in range(3):
            rc[d] += mass[i] * pos[i, d]
            vc[d] += mass[i] * vel[i, d]
    rc /= mt
    vc /= mt
    e_th = 0.0
    e_kin = 0.0
    e_rot = 0.0
    e_grav = 0.0
    for k in range(n):
        i = rows[k]
        e_th += mass[i] * u_therm[i]
        dr = pos[i] - rc
        dv = vel[i] - vc
        e_kin += 0.5 * mass[i] * (dv[0] ** 2 + dv[1] ** 2 + dv[2] ** 2)
        r2 = dr[0] ** 2 + dr[1] ** 2 + dr[2] ** 2
        if r2 > 0.0:
            lx = dr[1] * dv[2] - dr[2] * dv[1]
            ly = dr[2] * dv[0] - dr[0] * dv[2]
            lz = dr[0] * dv[1] - dr[1] * dv[0]
            e_rot += 0.5 * mass[i] * (lx * lx + ly * ly + lz * lz) / r2
        for q in range(k + 1, n):
            j = rows[q]
            r = ((pos[i, 0] - pos[j, 0]) ** 2 + (pos[i, 1] - pos[j, 1]) ** 2
                 + (pos[i, 2] - pos[j, 2]) ** 2) ** 0.5
            e_grav -= mass[i] * mass[j] * pair_potential(r, h[i], h[j], 0, 0.0)
    return e_th, e_kin, e_rot, e_grav


@njit(cache=True)
def divergences(i, pos, vel, acc, mass, h, rho, omega):
    """SPH estimates of div v and div a at particle i (grad-h form, own h_i).

    ``div v_i = -1/(Omega_i rho_i) sum_j m_j (v_i - v_j) . grad_i W_ij(h_i)`` and the
    same with the accelerations; a brute-force loop over all particles.
    """
    hi = h[i]
    dv = 0.0
    da = 0.0
    norm = 1.0 / (np.pi * hi ** 4)
    for j in range(mass.size):
        if j == i:
            continue
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        dz = pos[i, 2] - pos[j, 2]
        r = (dx * dx + dy * dy + dz * dz) ** 0.5
        q = r / hi
        if q >= 2.0 or r == 0.0:
            continue
        g = dw_cubic(q) * norm / r  # grad_i W = g * r_vec
        dv += mass[j] * g * ((vel[i, 0] - vel[j, 0]) * dx + (vel[i, 1] - vel[j, 1]) * dy
                             + (vel[i, 2] - vel[j, 2]) * dz)
        da += mass[j] * g * ((acc[i, 0] - acc[j, 0]) * dx + (acc[i, 1] - acc[j, 1]) * dy
                             + (acc[i, 2] - acc[j, 2]) * dz)
    c = -1.0 / (omega[i] * rho[i])
    return c * dv, c * da


@njit(cache=True)
def accretion_targets(pos, vel, rows, sink_pos, sink_vel, sink_mass, r_acc):
    """For each particle of ``rows``: the sink that accretes it, or -1.

    A particle is accreted by sink s when it lies within ``r_acc`` of s, is bound to
    s as a point mass (``1/2 |v - v_s|^2 - m_s / r < 0``), its specific angular
    momentum about s is below that of a circular orbit at ``r_acc``
    (``|j| < sqrt(m_s r_acc)``, so that it cannot leave on an orbit outside the
    accretion radius), and it is more bound to s than to any other sink
    (Bate, Bonnell & Price 1995, Section 2.3).
    """
    out = np.full(rows.size, -1, dtype=np.int64)
    ns = sink_mass.size
    for k in range(rows.size):
        i = rows[k]
        best = 0.0
        for s in range(ns):
            dx = pos[i, 0] - sink_pos[s, 0]
            dy = pos[i, 1] - sink_pos[s, 1]
            dz = pos[i, 2] - sink_pos[s, 2]
            r = (dx * dx + dy * dy + dz * dz) ** 0.5
            if r >= r_acc or r == 0.0:
                continue
            ux = vel[i, 0] - sink_vel[s, 0]
            uy = vel[i, 1] - sink_vel[s, 1]
            uz = vel[i, 2] - sink_vel[s, 2]
            e = 0.5 * (ux * ux + uy * uy + uz * uz) - sink_mass[s] / r
            jx = dy * uz - dz * uy
            jy = dz * ux - dx * uz
            jz = dx * uy - dy * ux
            j2 = jx * jx + jy * jy + jz * jz
            if e < 0.0 and j2 < sink_mass[s] * r_acc and e < best:
                best = e
                out[k] = s
    return out


@njit(cache=True)
def merge_into(m_s, x_s, v_s, l_s, m, x, v):
    """A sink (mass, position, velocity, spin) after absorbing the masses m (n,) at x, v.

    Mass, linear momentum and total angular momentum are conserved exactly: the sink
    moves to the centre of mass, takes the momentum, and its spin gains the angular
    momentum of all the pieces about the new centre of mass.
    """
    mt = m_s + m.sum()
    xc = m_s * x_s
    vc = m_s * v_s
    for k in range(m.size):
        xc = xc + m[k] * x[k]
        vc = vc + m[k] * v[k]
    xc = xc / mt
    vc = vc / mt
    spin = l_s.copy()
    dr = x_s - xc
    dv = v_s - vc
    spin += m_s * np.cross(dr, dv)
    for k in range(m.size):
        dr = x[k] - xc
        dv = v[k] - vc
        spin += m[k] * np.cross(dr, dv)
    return mt, xc, vc, spin


@njit(cache=True)
def restrict_csr(start, count, nbr, keep):
    """A CSR (start, count, nbr) of N rows restricted to the rows and entries with
    ``keep`` true, renumbered to the kept rows; returns the new (start, count, nbr)."""
    n = keep.size
    new_index = np.empty(n, dtype=np.int64)
    k = 0
    for i in range(n):
        new_index[i] = k
        if keep[i]:
            k += 1
    c = np.zeros(k, dtype=np.int64)
    for i in range(n):
        if keep[i]:
            m = 0
            for q in range(start[i], start[i] + count[i]):
                if keep[nbr[q]]:
                    m += 1
            c[new_index[i]] = m
    s = np.zeros(k, dtype=np.int64)
    for r in range(1, k):
        s[r] = s[r - 1] + c[r - 1]
    total = s[k - 1] + c[k - 1] if k else 0
    out = np.empty(total, dtype=np.int64)
    for i in range(n):
        if keep[i]:
            w = s[new_index[i]]
            for q in range(start[i], start[i] + count[i]):
                j = nbr[q]
                if keep[j]:
                    out[w] = new_index[j]
                    w += 1
    return s, c, out


@njit(cache=True)
def specific_energies(rho, rows, eos):
    """u(rho) (cases.eos.internal_energy) of the particles ``rows``, into an (N,) array
    that is zero elsewhere."""
    out = np.zeros(rho.size)
    for k in range(rows.size):
        out[rows[k]] = internal_energy(rho[rows[k]], eos)
    return out
