"""Benchmark of the tree gravity and neighbour search against peers, same run.

Two particle sets of N particles: the bb93 initial state
(``cases.ic_particles.make_particles``) and a centrally condensed sphere with
rho ~ r^-2 (M(<r) ~ r) of the same mass and radius.  Smoothing lengths are
``h = 0.5 d_50`` (half the distance to the 50th nearest neighbour, so that
about N_neigh = 50 particles lie within 2h).  For each set:

* our ``build_tree`` + ``tree_gravity`` (eps = h, default theta) against
  ``direct_gravity`` on a subsample of targets: RMS and 99th-percentile
  relative force error, and seconds per call (tree build included);
* pytreegrav (``Accel``, M4 softening with support 2h) at its best settings: with
  quadrupole moments on and off, and parallel on and off when more than one thread
  is given, each swept over ``PEER_THETAS`` (RMS error against its own brute-force
  sum and seconds per call, tree build included).  For every setting the peer's time
  at OUR RMS error is interpolated along its theta sweep (log time against log
  error, between the two thetas that bracket our error); the fastest setting is the
  peer, and its two bracketing thetas are timed again alternately with ours.  The
  JSON lists every setting tried with its sweep.

Times are the best of ``repeats`` calls, made alternately for the two codes,
on the same numba thread count in the same process (the machine may be
shared: read the ratios).
The neighbour search (``gather_neighbours`` with radius 2h) is timed against
``scipy.spatial.cKDTree.query_ball_point`` (tree build included for both).
"""

from __future__ import annotations

import time

import numba
import numpy as np
from scipy.spatial import cKDTree

from cases.derived import cloud_mass
from cases.ic_particles import make_particles
from cases.spec import load_case
from cases.units import G
from sph.gravity import DEFAULT_THETA, direct_gravity, tree_gravity
from sph.neighbours import gather_neighbours
from sph.softening import FORM_KERNEL_H
from sph.tree import build_tree

#: Opening angles tried for pytreegrav, largest (fastest) first.
PEER_THETAS = (0.7, 0.65, 0.6, 0.55, 0.5, 0.475, 0.45, 0.425, 0.4, 0.35, 0.3, 0.25)
#: Targets of the direct-summation reference.
N_REFERENCE = 2000


def _best_times_interleaved(funs, repeats: int) -> list[float]:
    """Smallest wall time of each function, calling them in turn ``repeats`` times.

    Alternating the calls exposes all of them to the same (shared) machine load.
    """
    best = [np.inf] * len(funs)
    for _ in range(repeats):
        for k, fun in enumerate(funs):
            t0 = time.perf_counter()
            fun()
            best[k] = min(best[k], time.perf_counter() - t0)
    return best


def _errors(acc, ref, rows):
    """RMS and 99th-percentile relative force error over ``rows``."""
    err = np.linalg.norm(acc[rows] - ref[rows], axis=1) / np.linalg.norm(ref[rows], axis=1)
    return float(np.sqrt(np.mean(err**2))), float(np.percentile(err, 99))


def _smoothing_lengths(pos, n_neigh: int = 50):
    """h = half the distance to the ``n_neigh``-th nearest neighbour [cm]."""
    d, _ = cKDTree(pos).query(pos, k=n_neigh)
    return 0.5 * d[:, -1]


def particle_sets(n: int) -> dict:
    """The two benchmark distributions, each ``(pos [cm], mass [g])``."""
    spec = load_case("bb93", overrides=[f"sph.n_particles={n}"])
    p = make_particles(spec)
    rng = np.random.default_rng(1997)
    v = rng.normal(size=(n, 3))
    r = spec.cloud.radius * rng.uniform(0.0, 1.0, n)
    pos_r2 = v / np.linalg.norm(v, axis=1)[:, None] * r[:, None]
    return {"bb93": (p.pos, p.mass),
            "r^-2": (pos_r2, np.full(n, cloud_mass(spec) / n))}


def _bench_one(pos, mass, repeats: int, threads: int) -> dict:
    """Accuracy and timing of our tree and of pytreegrav on one particle set."""
    import pytreegrav  # the peer; only needed here

    n = pos.shape[0]
    h = _smoothing_lengths(pos)
    rows = np.linspace(0, n - 1, min(N_REFERENCE, n)).astype(np.int64)

    def ours():
        tree = build_tree(pos, mass, h)
        return tree_gravity(tree, pos, mass, h, G=G, theta=DEFAULT_THETA, form=FORM_KERNEL_H)[0]

    acc = ours()  # also compiles outside the timing
    ref, _ = direct_gravity(pos, mass, h, rows, G=G, form=FORM_KERNEL_H)
    rms, p99 = _errors(acc, ref, rows)

    soft = 2.0 * h  # pytreegrav's softening is the kernel's support radius
    peer_ref = np.zeros((n, 3))
    peer_ref[rows] = pytreegrav.AccelTarget(pos[rows], pos, mass, softening_target=soft[rows],
                                            softening_source=soft, G=G, method="bruteforce",
                                            parallel=threads > 1)
    configs = [(q, par) for q in (True, False) for par in ((True, False) if threads > 1
                                                           else (False,))]
    sweeps = {}
    for quad, par in configs:
        def peer(theta, quad=quad, par=par):
            return pytreegrav.Accel(pos, mass, soft, G=G, theta=theta, parallel=par,
                                    method="tree", quadrupole=quad)

        peer(0.7)  # compile
        pts = []
        for theta in PEER_THETAS:
            t0 = time.perf_counter()
            acc_p = peer(theta)
            dt = time.perf_counter() - t0
            p_rms, p_p99 = _errors(acc_p, peer_ref, rows)
            pts.append({"theta": theta, "rms_error": p_rms, "p99_error": p_p99, "seconds": dt})
        sweeps[(quad, par)] = (peer, pts, _at_accuracy(pts, rms))
    best = min(sweeps, key=lambda k: sweeps[k][2]["seconds"] if sweeps[k][2] else np.inf)
    peer, pts, match = sweeps[best]
    if match is None:  # no setting reaches our error within the sweep: its finest theta
        finest = min(pts, key=lambda p: p["rms_error"])
        times = _best_times_interleaved([ours, lambda: peer(finest["theta"])], repeats)
        seconds, peer_seconds = times
        peer_theta, peer_rms, met = finest["theta"], finest["rms_error"], False
    else:
        a, b = match["bracket"]
        seconds, ta, tb = _best_times_interleaved([ours, lambda: peer(a["theta"]),
                                                   lambda: peer(b["theta"])], repeats)
        peer_seconds = _interp_loglog(rms, a["rms_error"], b["rms_error"], ta, tb)
        peer_theta = _interp_loglog(rms, a["rms_error"], b["rms_error"], a["theta"],
                                    b["theta"])
        peer_rms, met = rms, True
    return {
        "n": n, "theta": DEFAULT_THETA, "rms_error": rms, "p99_error": p99, "seconds": seconds,
        "peer": f"pytreegrav.Accel(quadrupole={best[0]}, parallel={best[1]})",
        "peer_theta": peer_theta, "peer_rms_error": peer_rms, "peer_seconds": peer_seconds,
        "peer_meets_accuracy": met,
        "peer_time_at_our_accuracy": ("interpolated (log-log) between the thetas bracketing "
                                      "our RMS error" if met else "not reached: peer's finest "
                                      "theta timed"),
        "peer_settings_tried": [
            {"quadrupole": q, "parallel": par, "sweep": sweeps[(q, par)][1],
             "seconds_at_our_accuracy": (sweeps[(q, par)][2] or {}).get("seconds")}
            for q, par in configs],
        "speedup_vs_peer": peer_seconds / seconds,
    }


def _interp_loglog(x, x0, x1, y0, y1):
    """y at x on the straight line through (x0, y0), (x1, y1) in log-log."""
    if x0 == x1:
        return float(y0)
    f = (np.log(x) - np.log(x0)) / (np.log(x1) - np.log(x0))
    return float(np.exp(np.log(y0) + f * (np.log(y1) - np.log(y0))))


def _at_accuracy(pts: list[dict], target: float) -> dict | None:
    """The sweep's seconds at RMS error ``target`` (log-log between the two points whose
    errors bracket it, sweep ordered by theta) and that bracket; None if not bracketed."""
    for a, b in zip(pts[:-1], pts[1:]):
        lo, hi = sorted((a["rms_error"], b["rms_error"]))
        if lo <= target <= hi:
            return {"seconds": _interp_loglog(target, a["rms_error"], b["rms_error"],
                                              a["seconds"], b["seconds"]), "bracket": (a, b)}
    return None


def _bench_neighbours(pos, repeats: int, threads: int) -> dict:
    """Gather search with radius 2h: our tree against cKDTree (build included)."""
    h = _smoothing_lengths(pos)
    radius = 2.0 * h
    mass = np.ones(pos.shape[0])

    def ours():
        return gather_neighbours(build_tree(pos, mass, h), pos, radius)

    def scipy_kd():
        return cKDTree(pos).query_ball_point(pos, radius, workers=threads, return_sorted=False)

    _, count, _ = ours()
    t_ours, t_kd = _best_times_interleaved([ours, scipy_kd], repeats)
    return {"tree_seconds": t_ours, "ckdtree_seconds": t_kd, "mean_neighbours": float(count.mean()),
            "faster": "tree" if t_ours < t_kd else "cKDTree", "speedup_vs_ckdtree": t_kd / t_ours}


def bench_gravity(n: int | None = None, threads: int | None = None, repeats: int = 5) -> dict:
    """Tree gravity accuracy and speed against direct summation and pytreegrav.

    Parameters
    ----------
    n : int, optional
        Particles per set (default 80000).
    threads : int, optional
        Numba threads for both codes (default: numba's current setting).
    repeats : int
        Timed calls per code; the best is reported.

    Returns
    -------
    dict
        Top level: the bb93 results (``n``, ``rms_error``, ``p99_error``,
        ``seconds``, ``peer_seconds``, ``peer_rms_error``, ``speedup_vs_peer``,
        ...); ``distributions`` holds one such dict per set; ``neighbours`` the
        neighbour-search comparison on the bb93 set.
    """
    n = 80000 if n is None else int(n)
    previous = numba.get_num_threads()
    threads = previous if threads is None else int(threads)
    numba.set_num_threads(threads)
    try:
        sets = particle_sets(n)
        results = {name: _bench_one(pos, mass, repeats, threads)
                   for name, (pos, mass) in sets.items()}
        neighbours = _bench_neighbours(sets["bb93"][0], repeats, threads)
    finally:
        numba.set_num_threads(previous)
    out = dict(results["bb93"])
    out.update({"threads": threads, "distributions": results, "neighbours": neighbours})
    return out


if __name__ == "__main__":  # pragma: no cover
    import json
    import sys

    print(json.dumps(bench_gravity(int(sys.argv[1]) if len(sys.argv) > 1 else None), indent=1))
