"""Individual time steps on power-of-two block bins (Saitoh & Makino 2009 limiter).

A top-level step of length ``dt_top`` is divided into ``2^(max_bins-1)``
integer *ticks*; a particle in bin ``b`` (0 <= b < max_bins) takes steps of
``2^(max_bins-1-b)`` ticks, i.e. ``dt_top / 2^b``.  Integer ticks make the
synchronisation test exact (no floating-point comparison of times).

Rules (physics brief, 'SPH'; Springel 2005, Section 5 of GADGET-2):

* requested step ``dt_i = min(dt_courant_i, f sqrt(h_i / |a_i|))``;
* the bin is the smallest b with ``dt_top / 2^b <= dt_i``;
* a particle may move to a longer step only at a time that is a multiple of
  the new step, and by at most one bin per step;
* limiter (Saitoh & Makino 2009): no particle's step exceeds ``LIMITER_RATIO``
  (4) times the step of any neighbour: an active particle does not take a step
  longer than 4x its neighbours', and an inactive neighbour whose step is
  longer than 4x a newly assigned one is woken up: its step ends at the next
  tick of the shorter bin.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

#: Largest allowed ratio of neighbouring particles' steps (Saitoh & Makino 2009).
LIMITER_RATIO = 4
#: log2 of LIMITER_RATIO: the largest allowed bin difference.
LIMITER_BINS = 2


def requested_dt(h, acc, dt_courant, force_factor):
    """``min(dt_courant, force_factor sqrt(h / |a|))`` per particle (array in, array out)."""
    a = np.sqrt(np.einsum("ij,ij->i", acc, acc))
    with np.errstate(divide="ignore"):
        dt_force = np.where(a > 0, force_factor * np.sqrt(h / np.where(a > 0, a, 1.0)),
                            np.inf)
    return np.minimum(dt_courant, dt_force)


def bins_for(dt_req, dt_top, max_bins):
    """Smallest bin b with ``dt_top / 2^b <= dt_req``, clipped to [0, max_bins - 1]."""
    with np.errstate(divide="ignore"):
        b = np.ceil(np.log2(dt_top / dt_req) - 1e-12)
    return np.clip(np.nan_to_num(b, nan=0.0, posinf=max_bins - 1), 0, max_bins - 1).astype(
        np.int64)


def ticks_per_top_step(max_bins: int) -> int:
    """Number of integer ticks in one top-level step."""
    return 1 << (max_bins - 1)


@njit(cache=True)
def bin_ticks(b, max_bins):
    """Step length in ticks of bin ``b``."""
    return np.int64(1) << np.int64(max_bins - 1 - b)


@njit(cache=True, parallel=True)
def limit_active_bins(active, b_new, b_cur, b_old, now, max_bins, start, count, nbr):
    """Final bins of the active particles at tick ``now`` (in place in ``b_new``).

    ``b_new`` holds the requested bins; ``b_old`` the bins of the step just
    finished; ``b_cur`` the current bins of every particle (inactive ones keep
    theirs).  Applied: at most one bin longer than before; no more than
    LIMITER_BINS longer than any neighbour's current bin; aligned with ``now``.
    """
    for a in prange(active.size):
        i = active[a]
        b = max(b_new[i], b_old[i] - 1)
        for k in range(start[i], start[i] + count[i]):
            j = nbr[k]
            if b < b_cur[j] - LIMITER_BINS:
                b = b_cur[j] - LIMITER_BINS
        b = min(max(b, 0), max_bins - 1)
        while b < max_bins - 1 and now % bin_ticks(b, max_bins) != 0:
            b += 1
        b_new[i] = b


@njit(cache=True)
def wake_neighbours(active, b_cur, now, max_bins, start, count, nbr, t_start, t_end, wake_bin):
    """Shorten inactive neighbours' steps that exceed LIMITER_RATIO x an active step.

    For an inactive j next to an active i with ``b_j < b_i - LIMITER_BINS`` the
    step of j is cut to end at the first multiple of the bin ``b_i - LIMITER_BINS``
    (counted from its start) after ``now``.  Returns the woken particles; their
    new end ticks are in ``t_end`` and new bins in ``wake_bin`` (-1 if unchanged).
    Serial: several active particles may wake the same neighbour.
    """
    n_woken = 0
    buf = np.empty(64, dtype=np.int64)
    for a in range(active.size):
        i = active[a]
        target = b_cur[i] - LIMITER_BINS
        if target <= 0:
            continue
        for k in range(start[i], start[i] + count[i]):
            j = nbr[k]
            if t_end[j] == now or b_cur[j] >= target:
                continue
            length = bin_ticks(target, max_bins)
            n_steps = (now - t_start[j]) // length + 1
            new_end = t_start[j] + n_steps * length
            if new_end < t_end[j]:
                if wake_bin[j] < 0:
                    if n_woken == buf.size:
                        grown = np.empty(2 * buf.size, dtype=np.int64)
                        grown[:n_woken] = buf[:n_woken]
                        buf = grown
                    buf[n_woken] = j
                    n_woken += 1
                t_end[j] = new_end
                wake_bin[j] = target
            b_cur[j] = max(b_cur[j], target)
    return buf[:n_woken].copy()

