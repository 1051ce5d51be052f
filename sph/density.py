"""Smoothing lengths and densities solved together (grad-h SPH).

For each particle the pair (h_i, rho_i) satisfies (Springel & Hernquist 2002;
Price & Monaghan 2007, eqs. 10-12; Price et al. 2018, Phantom, Section 2.1.4)::

    rho_i = sum_j m_j W(r_ij, h_i)                     (kernel sum, eq. 3)
    h_i   = h_fact (m_i / rho_i)^(1/3)                 h_fact = 0.5 (3 N_neigh / (4 pi))^(1/3)

solved by Newton-Raphson on f(h) = rho_sum(h) - m (h_fact / h)^3 with a
bisection safeguard.  At the solution the grad-h terms are::

    Omega_i = 1 - (dh_i/drho_i) sum_j m_j dW_ij/dh_i,     dh/drho = -h / (3 rho)
    zeta_i  = (dh_i/drho_i) sum_j m_j dphi_ij/dh_i        (gravity, phi = -psi < 0)

Omega's sum includes the self term j = i; zeta's does not, matching the
pair potential of ``sph.gravity`` (no self energy).  With a minimum smoothing length,
h_i = max(h_i, h_min) and rho_i is the kernel sum at that h; h then no longer
depends on rho, so dh/drho = 0: Omega_i = 1 and zeta_i = 0.

Units: any consistent set (the solver uses code units with G = 1).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .kernel import SUPPORT, w_cubic

#: Relative tolerance of the Newton iteration on h.
H_TOLERANCE = 1e-6
#: Newton iterations before giving up on a particle (it is then flagged).
MAX_ITERATIONS = 60
#: Candidate search radius in units of 2 h_guess.
SEARCH_FACTOR = 1.15

# status codes returned per particle
CONVERGED = 0
NEEDS_LARGER_SEARCH = 1
NOT_CONVERGED = 2


def h_factor(n_neigh: int) -> float:
    """h_fact = 0.5 (3 N_neigh / (4 pi))^(1/3): 2 h encloses N_neigh particles on average."""
    return 0.5 * (3.0 * n_neigh / (4.0 * math.pi)) ** (1.0 / 3.0)


#: fastmath flags of the candidate loops (no nnan/ninf; the loops see no NaN or inf).
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}
#: Active particles per block of :func:`solve_h_rho` (one candidate buffer per block).
BLOCK = 32


@njit(cache=True, inline="always")
def _gather_candidates(i, pos, mass, start, count, nbr, r, m, m_other):
    """Distances, masses and non-self masses of particle i's candidates into contiguous buffers.

    ``m_other`` is the mass for j != i and 0 for i itself (zeta has no self term).
    Returns the number of candidates.
    """
    n = count[i]
    s0 = start[i]
    xi = pos[i, 0]
    yi = pos[i, 1]
    zi = pos[i, 2]
    for k in range(n):
        j = nbr[s0 + k]
        dx = pos[j, 0] - xi
        dy = pos[j, 1] - yi
        dz = pos[j, 2] - zi
        r[k] = math.sqrt(dx * dx + dy * dy + dz * dz)
        m[k] = mass[j]
        m_other[k] = 0.0 if j == i else mass[j]
    return n


@njit(cache=True, inline="always", fastmath=_FAST)
def _kernel_sums(h, n, r, m, m_other):
    """rho(h), drho/dh and sum_j m_j dphi/dh (j != i) over ``n`` gathered candidates.

    One pass gives all three, so a particle whose h is already converged costs
    a single loop over its candidates.  phi = -psi, so the last sum is >= 0.
    Branch-free (the kernel pieces are selected per candidate) so the loop
    vectorises; the sums are those of ``w_cubic``, ``dw_dh_cubic`` and
    ``dpsi_dh_cubic`` (``sph.kernel``).
    """
    hinv = 1.0 / h
    rho = 0.0
    drho = 0.0
    dphi = 0.0
    for k in range(n):
        q = r[k] * hinv
        inner = q < 1.0
        inside = q < SUPPORT
        t = max(SUPPORT - q, 0.0)
        q2 = q * q
        w_in = 1.0 - 1.5 * q2 + 0.75 * q2 * q
        w_out = 0.25 * t * t * t
        dw_in = q * (-3.0 + 2.25 * q)
        dw_out = -0.75 * t * t
        w = w_in if inner else w_out
        dw = dw_in if inner else dw_out
        # f - q g of the softened potential (sph.kernel.dpsi_dh_cubic = -(f - q g))
        fqg_in = 1.4 - q2 * (2.0 - q2 * (1.5 - 0.6 * q))
        fqg_out = 1.6 - q2 * (4.0 - q * (4.0 - q * (1.5 - 0.2 * q)))
        fqg = fqg_in if inner else fqg_out
        fqg = fqg if inside else 0.0
        rho += m[k] * w
        drho -= m[k] * (3.0 * w + q * dw)
        dphi += m_other[k] * fqg
    h3 = h * h * h
    return rho / (math.pi * h3), drho / (math.pi * h3 * h), dphi * hinv * hinv


@njit(cache=True, inline="always")
def _solve_one(i, h0, h_max, mass, n, r, m, m_other, h_fact, h_min):
    """Newton-bisection for h_i in (0, h_max]; returns (h, rho, drho/dh, dphi/dh sum, status).

    The candidates of particle i are the ``n`` gathered ones (:func:`_gather_candidates`).
    f(h) = rho_sum(h) - m (h_fact/h)^3 is negative for small h (only the self
    term, m / (pi h^3) < m h_fact^3 / h^3) and positive for large h, so the
    root is bracketed by [lo, hi] with f(lo) < 0 < f(hi).  The returned sums
    are those evaluated at the returned h (the last Newton step, smaller than
    H_TOLERANCE h, is not taken, so h and rho are exactly consistent).
    """
    c = mass[i] * h_fact * h_fact * h_fact
    h = min(h0, h_max)
    if h < h_min:
        h = h_min
    lo = 0.0
    hi = h_max
    done = False
    rho = 0.0
    drho = 0.0
    dphi = 0.0
    for _ in range(MAX_ITERATIONS):
        rho, drho, dphi = _kernel_sums(h, n, r, m, m_other)
        rho_h = c / (h * h * h)
        f = rho - rho_h
        if f < 0.0:
            lo = h
        else:
            hi = h
        if f >= 0.0 and h <= h_min:
            break  # the solution lies below h_min: keep h = h_min
        fp = drho + 3.0 * rho_h / h  # = 3 rho_h Omega / h
        h_new = h - f / fp if fp > 0.0 else 0.5 * (lo + hi)
        if h_new <= lo or h_new >= hi:
            h_new = 0.5 * (lo + hi)
        if abs(h_new - h) < H_TOLERANCE * h:
            done = True
            break
        h = max(h_new, h_min) if h_min > 0.0 else h_new
    if h <= h_min:
        return h_min, rho, drho, dphi, CONVERGED
    if h >= h_max * (1.0 - 10.0 * H_TOLERANCE):
        return h, rho, drho, dphi, NEEDS_LARGER_SEARCH
    if not done:
        return h, rho, drho, dphi, NOT_CONVERGED
    return h, rho, drho, dphi, CONVERGED


@njit(cache=True, parallel=True)
def solve_h_rho(pos, mass, h, active, search_radius, start, count, nbr, h_fact, h_min,
                rho, omega, zeta, status):
    """Solve (h_i, rho_i) for the ``active`` particles, in place.

    Parameters
    ----------
    pos : (N, 3) float64
        Positions.
    mass : (N,) float64
        Masses.
    h : (N,) float64
        In: initial guesses; out: smoothing lengths of the active particles.
    active : (A,) int64
        Particles to update.
    search_radius : (N,) float64
        The radius the candidate lists were gathered with; h <= radius / 2.
    start, count : (N,) int64; nbr : (K,) int64
        CSR candidate lists of all j with r_ij < search_radius[i] (i itself included).
    h_fact : float
        h = h_fact (m / rho)^(1/3).
    h_min : float
        Minimum smoothing length (0 for none).
    rho, omega, zeta, status : (N,) arrays
        Out: density, grad-h term Omega, gravity grad-h term zeta, status code
        (CONVERGED, NEEDS_LARGER_SEARCH, NOT_CONVERGED).

    Notes
    -----
    Each particle's candidate distances and masses are gathered once into
    contiguous buffers (one set per block of BLOCK particles), so the Newton
    iterations loop over those instead of over the particle arrays.
    """
    n_act = active.size
    for b in prange((n_act + BLOCK - 1) // BLOCK):
        a0 = b * BLOCK
        a1 = min(a0 + BLOCK, n_act)
        longest = 0
        for a in range(a0, a1):
            longest = max(longest, count[active[a]])
        r = np.empty(longest)
        m = np.empty(longest)
        m_other = np.empty(longest)
        for a in range(a0, a1):
            i = active[a]
            n = _gather_candidates(i, pos, mass, start, count, nbr, r, m, m_other)
            hi, rr, drho, dphi, st = _solve_one(i, h[i], 0.5 * search_radius[i], mass, n, r, m,
                                                m_other, h_fact, h_min)
            h[i] = hi
            status[i] = st
            rho[i] = rr
            if hi <= h_min:
                omega[i] = 1.0
                zeta[i] = 0.0
                continue
            dh_drho = -hi / (3.0 * rr)
            omega[i] = 1.0 - dh_drho * drho
            zeta[i] = dh_drho * dphi


@njit(cache=True, parallel=True)
def density_at_points(points, pos, mass, h):
    """SPH density estimate sum_j m_j W(|x - r_j|, h_j) at arbitrary points (brute force).

    Used for rho_cen (physics brief: the estimate at the origin).  O(P N).
    """
    out = np.zeros(points.shape[0])
    for p in prange(points.shape[0]):
        s = 0.0
        for j in range(pos.shape[0]):
            dx = pos[j, 0] - points[p, 0]
            dy = pos[j, 1] - points[p, 1]
            dz = pos[j, 2] - points[p, 2]
            hj = h[j]
            q = math.sqrt(dx * dx + dy * dy + dz * dz) / hj
            if q < SUPPORT:
                s += mass[j] * w_cubic(q) / (math.pi * hj * hj * hj)
        out[p] = s
    return out


def compute_density(pos, mass, h, active, h_fact, h_min, gather, rho, omega, zeta,
                    max_rounds=12, candidates=None):
    """Solve h and rho for ``active`` particles, enlarging candidate searches as needed.

    Parameters
    ----------
    pos, mass, h, active, h_fact, h_min, rho, omega, zeta
        As in :func:`solve_h_rho`; ``h``, ``rho``, ``omega``, ``zeta`` are updated in place.
    gather : callable
        ``gather(radius (N,), active (A,)) -> (start, count, nbr)``: CSR lists of
        every j with r_ij < radius[i] for i in ``active``.
    candidates : (start, count, nbr), optional
        Lists already gathered for the active rows with radius >= 2 SEARCH_FACTOR h
        (a superset is fine); the first round then needs no search.

    Returns
    -------
    (start, count, nbr, radius)
        The candidate lists of the final round (radius 2 SEARCH_FACTOR h or more) of
        every active particle; they contain all neighbours j with r_ij < 2 h_i.
    """
    n = mass.size
    radius = np.zeros(n)
    status = np.zeros(n, dtype=np.int64)
    todo = np.asarray(active, dtype=np.int64)
    radius[todo] = 2.0 * SEARCH_FACTOR * np.maximum(h[todo], h_min)
    start = np.zeros(n, dtype=np.int64)
    count = np.zeros(n, dtype=np.int64)
    pieces = []
    for rnd in range(max_rounds):
        if rnd == 0 and candidates is not None:
            s, c, nb = candidates
        else:
            s, c, nb = gather(radius, todo)
        solve_h_rho(pos, mass, h, todo, radius, s, c, nb, h_fact, h_min, rho, omega, zeta,
                    status)
        pieces.append((todo, s, c, nb))
        bad = todo[status[todo] != CONVERGED]
        if bad.size == 0:
            break
        radius[bad] *= 1.5
        todo = bad
    else:
        raise RuntimeError(f"h-rho iteration did not converge for {bad.size} particles")
    return _merge_csr(n, pieces, start, count), radius


def _merge_csr(n, pieces, start, count):
    """Combine per-round CSR lists, keeping the last list of each particle."""
    if len(pieces) == 1:
        _, s, c, nb = pieces[0]
        return s, c, nb
    owner = np.full(n, -1, dtype=np.int64)
    for r, (idx, _, _, _) in enumerate(pieces):
        owner[idx] = r
    chunks = []
    total = 0
    for r, (idx, s, c, nb) in enumerate(pieces):
        keep = idx[owner[idx] == r]
        for i in keep:
            chunks.append(nb[s[i]:s[i] + c[i]])
            start[i] = total
            count[i] = c[i]
            total += c[i]
    nbr = np.concatenate(chunks) if chunks else np.zeros(0, dtype=np.int64)
    return start, count, nbr
