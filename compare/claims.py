"""The paper's claims (physics.md, "What the paper reports"), each measured on the runs
of the reproduction and marked agree / disagree with the size of the difference.

Every claim is a function of the runs it needs (a dict name -> :class:`Run`); a
claim whose runs are missing is reported as "not run", never dropped.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass
from functools import lru_cache

import numpy as np

from cases.runfolder import Run

from .align import QUASI_STATIC_WINDOW, crossing_time, rms_log_difference, value_at
from .fields import default_window
from .fragments import Fragments, fragments_in_snapshot
from .report import rho_crit_crossing, snapshot_near

#: rho_max [g/cm^3] taken as "a fragment has formed" when timing the binary.
FRAGMENT_DENSITY = 1e-13
#: Time [t_ff] at which the rho > rho_crit region is compared with the fragments
#: (the binary has formed at every N that forms one).
CRIT_REGION_TIME = 1.26
#: rho_max [g/cm^3] taken as the runaway of Fig. 2.
RUNAWAY_DENSITY = 1e-11
#: Window [t_ff] where the grid's 1.12 t_ff peak is looked for.
PEAK_WINDOW = (1.05, 1.18)
#: A peak counts when rho_max then falls below this fraction of it (a 5% dip is far
#: above the scatter of rho_max between outputs).
PEAK_DROP = 0.95
#: Window of the fragment counts: |x|, |y| < R/8, |z| < R/16 on 256 x 256 x 128 cells
#: (3.3 AU for R = 5e16 cm, finer than the grid's finest cell of 6.5 AU).  The
#: bars are ~20 AU thick: on the 13 AU cells of compare's default window (R/4, 128) their
#: knots fall below the contrast.  The tau = 1 bar at 1.305 t_ff gives 2 / 3 / 5 / 5
#: fragments with 13 / 6.5 / 3.3 / 2.2 AU cells (converged from 3.3 AU on), the grid at
#: 1.29 t_ff 3 / 8; every other count is the same on both (docs/reproduction.md).
FRAGMENT_WINDOW = (0.125, 256)


@dataclass
class Claim:
    """One row of the claims table."""

    figure: str
    claim: str
    paper: str
    measured: str = ""
    verdict: str = "not run"
    note: str = ""

    def to_dict(self) -> dict:
        """Plain dict (JSON)."""
        return asdict(self)


def _fmt(v, spec="{:.3f}") -> str:
    return "-" if v is None else spec.format(v)


def _count(n: int | None) -> str:
    """'3 fragments', '1 fragment', or '- fragments' when there is no snapshot."""
    return "- fragments" if n is None else f"{n} fragment{'' if n == 1 else 's'}"


@lru_cache(maxsize=64)
def _snapshot_fragments(path: str, mtime: float, radius: float, fraction: float,
                        cells: int) -> Fragments:
    """The fragments of one snapshot on the window |x|, |y| < fraction R of ``cells``
    cells (several claims ask for the same snapshot: it is deposited once)."""
    return fragments_in_snapshot(path, default_window(radius, cells, fraction))


def fragments_near(run: Run, t: float, window: tuple[float, int] = FRAGMENT_WINDOW
                   ) -> Fragments | None:
    """The fragments in the run's snapshot nearest ``t`` [t_ff], None without one.

    ``window`` is (half width / R, cells across; |z| is half as thick).
    """
    snap = snapshot_near(run, t)
    if snap is None:
        return None
    return _snapshot_fragments(str(snap), snap.stat().st_mtime, run.spec.cloud.radius,
                               *window)


def _fragments(run: Run, t: float, window: tuple[float, int] = FRAGMENT_WINDOW) -> int | None:
    found = fragments_near(run, t, window)
    return None if found is None else found.count


def peak_and_dip(run: Run, window=PEAK_WINDOW) -> tuple[float, float] | None:
    """(time [t_ff], dip fraction) of the first rho_max maximum inside ``window`` after
    which rho_max falls below ``PEAK_DROP`` of it before rising past it again; the dip
    fraction is the lowest rho_max of that dip over the peak.  None if there is none."""
    t = run.series["t_tff"].values
    r = run.series["rho_max"].values
    sel = np.nonzero((t >= window[0]) & (t <= window[1]))[0]
    for k in sel:
        if 0 < k < t.size - 1 and r[k] >= r[k - 1] and r[k] > r[k + 1]:
            later = r[k + 1:]
            back = np.nonzero(later > r[k])[0]
            stop = back[0] if back.size else later.size
            if stop and later[:stop].min() < PEAK_DROP * r[k]:
                return float(t[k]), float(later[:stop].min() / r[k])
    return None


def local_peak(run: Run, window=PEAK_WINDOW) -> float | None:
    """Time [t_ff] of the :func:`peak_and_dip` peak, None if there is none."""
    found = peak_and_dip(run, window)
    return None if found is None else found[0]


def _window_change(run: Run, var: str, window=QUASI_STATIC_WINDOW) -> float | None:
    a, b = (value_at(run.series, var, w) for w in window)
    return None if a is None or b is None else float(np.log10(b / a))


def _verdict(ok: bool) -> str:
    return "agree" if ok else "disagree"


# ---------------------------------------------------------------------------------------
# claims, one function each: (runs, fig1 ratios) -> Claim


def fig1_claims(ratios: dict | None) -> list[Claim]:
    """Fig. 1: the gravity/pressure ratio between two particles of a Jeans-mass clump."""
    rows = [Claim("1", "epsilon = h (kernel): gravity/pressure ~ 1 and roughly constant for "
                  "r < h", "~1"),
            Claim("1", "epsilon = 2h: pressure dominates for r < 1.5 h (both softenings)",
                  "ratio < 1"),
            Claim("1", "epsilon = h/2, kernel softening: gravity dominates for r < h",
                  "ratio > 1"),
            Claim("1", "epsilon = h/2, Plummer softening: gravity dominates for r < h",
                  "ratio > 1")]
    if ratios is None:
        return rows
    k = ratios["kernel_eps1h"]
    lo, hi = k["min_r_lt_h"], k["max_r_lt_h"]
    rows[0].measured = f"{lo:.2f}-{hi:.2f}"
    between = (ratios["kernel_eps2h"]["max_r_lt_h"] < lo
               and hi < ratios["kernel_eps0.5h"]["min_r_lt_h"])
    if lo > 0.8 and hi < 1.25:
        rows[0].verdict = "agree"
    else:
        rows[0].verdict = "partly" if between else "disagree"
        where = ", though always between the epsilon = 2h and h/2 curves" if between else ""
        rows[0].note = (f"below 1 by up to a factor {1 / lo:.1f}{where}; the value depends "
                        "on how the clump's density is defined (docs/sph_gravity.md)")
    mx = max(ratios[f"{s}_eps2h"]["max_r_lt_1.5h"] for s in ("plummer", "kernel"))
    rows[1].measured = f"max {mx:.2f}"
    rows[1].verdict = _verdict(mx < 1.0)
    for row, soft in ((rows[2], "kernel"), (rows[3], "plummer")):
        mn = ratios[f"{soft}_eps0.5h"]["min_r_lt_h"]
        row.measured = f"min {mn:.2f}"
        row.verdict = _verdict(mn > 1.0)
    if rows[3].verdict == "disagree":
        rows[3].note = ("the dip is near r = h (fig1.nc); the kernel form stays above 1")
    return rows


def fig2_claims(runs: dict[str, Run]) -> list[Claim]:
    """Fig. 2: bb79 with and without a minimum smoothing length."""
    a = Claim("2", "bb79, no h_min: rho_max runs away near 1.26 t_ff",
              f"t(rho_max = {RUNAWAY_DENSITY:g}) ~ 1.26")
    b = Claim("2", "bb79, h_min = 5% and 10% R: the fragments only contract slowly",
              f"rho_max stays << {RUNAWAY_DENSITY:g}")
    if "bb79-hmin0" in runs:
        t = crossing_time(runs["bb79-hmin0"].series, "rho_max", RUNAWAY_DENSITY)
        a.measured = f"t = {_fmt(t)}"
        a.verdict = _verdict(t is not None and abs(t - 1.26) <= 0.03)
        if t is not None:
            a.note = f"{t - 1.26:+.3f} t_ff from the paper"
    if "bb79-hmin5" in runs and "bb79-hmin10" in runs:
        ends = [float(runs[k].series["rho_max"].values.max()) for k in ("bb79-hmin5",
                                                                      "bb79-hmin10")]
        b.measured = f"max rho_max {ends[0]:.2e} / {ends[1]:.2e} g/cm^3"
        b.verdict = _verdict(max(ends) < 0.01 * RUNAWAY_DENSITY)
    return [a, b]


def grid_claims(runs: dict[str, Run]) -> list[Claim]:
    """Figs. 3 and 5, grid: the phases of the collapse."""
    c = [Claim("3, 5", "grid: the centre first expands", "rho_cen falls below rho_cen(0)"),
         Claim("3, 5", "grid: rho_max peak near 1.12 t_ff (overdense regions merge)", "1.12"),
         Claim("5", "grid: quasi-static rho_cen from 1.15 to 1.20 t_ff",
               "|change| small (< 0.15 dex)"),
         Claim("3", "grid: the ends of the bar collapse into a binary ~1.20-1.26 t_ff",
               f"t(rho_max = {FRAGMENT_DENSITY:g}) in 1.20-1.26; 2 fragments at 1.26"),
         Claim("3", "grid: the bar between the binary fragments (six bar + two disc "
               "fragments later)", "fragments at 1.29 > 2")]
    g = runs.get("grid")
    if g is None:
        return c
    ds = g.series
    rc = ds["rho_cen"].values
    t = ds["t_tff"].values
    early = t <= 1.0
    ratio = float(rc[early].min() / rc[0])
    t_min = float(t[early][rc[early].argmin()])
    c[0].measured = f"min rho_cen / rho_cen(0) = {ratio:.3f} at t = {t_min:.2f}"
    c[0].verdict = _verdict(ratio < 0.95)
    pk = peak_and_dip(g)
    tp = None if pk is None else pk[0]
    c[1].measured = (f"peak at {tp:.3f}, then down to {pk[1]:.2f} of it" if pk is not None
                     else "no peak in 1.05-1.18")
    c[1].verdict = _verdict(tp is not None and abs(tp - 1.12) <= 0.02)
    d = _window_change(g, "rho_cen")
    c[2].measured = f"{_fmt(d, '{:+.2f}')} dex"
    c[2].verdict = _verdict(d is not None and abs(d) < 0.15)
    tf = crossing_time(ds, "rho_max", FRAGMENT_DENSITY)
    n126 = _fragments(g, 1.26)
    c[3].measured = f"t = {_fmt(tf)}; {_count(n126)} at 1.26"
    c[3].verdict = _verdict(tf is not None and 1.19 <= tf <= 1.27 and n126 == 2)
    n129 = _fragments(g, 1.29)
    c[4].measured = f"{_count(n129)} at 1.29"
    c[4].verdict = _verdict(n129 is not None and n129 > 2)
    c[4].note = ("the paper counts six bar + two disc fragments in its grid run (8) "
                 "without a time")
    return c


def sph_claims(runs: dict[str, Run], n_high: str = "sph-high") -> list[Claim]:
    """Figs. 4-7: SPH at increasing N against the grid."""
    c = [Claim("4, 5", "SPH (highest N) fragments ~0.02 t_ff later than the grid",
               "lag +0.02"),
         Claim("5", "the 1.12 t_ff rho_max peak is missing in SPH", "no peak"),
         Claim("5", "quasi-static rho_cen 1.15-1.20: excellent grid-SPH agreement",
               "RMS small (< 0.1 dex)"),
         Claim("5", "N = 3e4 and 4e4 converge quickly to 8e4", "|lag| < 0.01 t_ff"),
         Claim("7", "N = 2e4 just resolves the binary", "2 fragments at 1.26"),
         Claim("6", "N = 1e4 fails: a bar/spindle instead of a binary", "1 fragment at 1.24"),
         Claim("5, 6", "N = 1e4 passes rho_crit ~1.10-1.15 t_ff", "1.10-1.15"),
         Claim("4", "N >= 3e4: rho > rho_crit only inside the fragments",
               f"at {CRIT_REGION_TIME} t_ff: mass above rho_crit < mass in fragments"),
         Claim("7", "N = 2e4: the rho > rho_crit region holds both fragments and the gas "
               "between them", "mass above rho_crit > mass in fragments"),
         Claim("6", "N = 1e4: rho > rho_crit over most of the centre after ~1.16 t_ff",
               "mass above rho_crit > mass in fragments")]
    g, hi = runs.get("grid"), runs.get(n_high)
    if g is not None and hi is not None:
        ts = crossing_time(hi.series, "rho_max", FRAGMENT_DENSITY)
        tg = crossing_time(g.series, "rho_max", FRAGMENT_DENSITY)
        if ts is not None and tg is not None:
            d = ts - tg
            c[0].measured = f"{d:+.3f} t_ff at rho_max = {FRAGMENT_DENSITY:g}"
            c[0].verdict = _verdict(0.0 <= d <= 0.04)
        else:
            missing = " and ".join(n for n, t in (("grid", tg), ("SPH", ts)) if t is None)
            c[0].measured = f"{missing} never reached rho_max = {FRAGMENT_DENSITY:g}"
            c[0].verdict = "disagree"
        rms = rms_log_difference(hi.series, g.series, "rho_cen", QUASI_STATIC_WINDOW)
        dg, ds_ = _window_change(g, "rho_cen"), _window_change(hi, "rho_cen")
        c[2].measured = (f"RMS {_fmt(rms, '{:.2f}')} dex; change grid {_fmt(dg, '{:+.2f}')}, "
                         f"SPH {_fmt(ds_, '{:+.2f}')} dex")
        c[2].verdict = _verdict(rms is not None and rms < 0.1)
    if hi is not None:
        pk = peak_and_dip(hi)
        c[1].measured = ("no peak" if pk is None else
                         f"peak at {pk[0]:.3f}, then down to {pk[1]:.2f} of it")
        c[1].verdict = _verdict(pk is None)
        lags = []
        for k in ("sph-3e4", "sph-4e4"):
            if k in runs:
                t1 = crossing_time(runs[k].series, "rho_max", FRAGMENT_DENSITY)
                t0 = crossing_time(hi.series, "rho_max", FRAGMENT_DENSITY)
                lags.append(None if t1 is None or t0 is None else t1 - t0)
        if lags:
            c[3].measured = ", ".join(_fmt(x, "{:+.3f}") for x in lags) + " t_ff"
            c[3].verdict = _verdict(all(x is not None and abs(x) < 0.01 for x in lags))
    if "sph-mid" in runs:
        n = _fragments(runs["sph-mid"], 1.26)
        c[4].measured = f"{_count(n)} at 1.26"
        c[4].verdict = _verdict(n == 2)
    if "sph-low" in runs:
        lo = runs["sph-low"]
        n = _fragments(lo, 1.24)
        c[5].measured = f"{_count(n)} at 1.24"
        c[5].verdict = _verdict(n is not None and n < 2)
        t, frac = rho_crit_crossing(lo)
        c[6].measured = f"t = {_fmt(t)}"
        c[6].verdict = _verdict(t is not None and 1.08 <= t <= 1.17)
    region = {k: crit_region(runs[k]) for k in ("sph-3e4", "sph-4e4", "sph-high", "sph-mid",
                                                "sph-low") if k in runs}
    high = [(k, v) for k, v in region.items() if k in ("sph-3e4", "sph-4e4", "sph-high")
            and v is not None]
    if high:
        c[7].measured = "; ".join(f"{k}: {a:.3f} vs {f:.3f} of M" for k, (a, f) in high)
        c[7].verdict = _verdict(all(a < f for _, (a, f) in high))
    for row, key in ((c[8], "sph-mid"), (c[9], "sph-low")):
        if region.get(key) is not None:
            a, f = region[key]
            row.measured = f"{a:.3f} vs {f:.3f} of M"
            row.verdict = _verdict(a > f)
    return c


def crit_region(run: Run, t: float | None = None) -> tuple[float, float] | None:
    """(mass above rho_crit, mass in fragments), each as a fraction of the cloud mass, at
    ``t`` [t_ff] (default ``CRIT_REGION_TIME``); None without a snapshot there."""
    t = CRIT_REGION_TIME if t is None else t
    frag = fragments_near(run, t)
    ds = run.series
    if frag is None or "mass_above_rho_crit" not in ds:
        return None
    k = int(np.argmin(np.abs(ds["t_tff"].values - t)))
    mass = float(ds["mass"].values[k])
    return float(ds["mass_above_rho_crit"].values[k]) / mass, float(frag.mass.sum()) / mass


def softening_claims(runs: dict[str, Run]) -> list[Claim]:
    """Fig. 8: a fixed epsilon < h at N = 1e4 fragments artificially."""
    c = []
    for key, eps in (("sph-low-eps2e14", "2e14"), ("sph-low-eps1e14", "1e14")):
        cl = Claim("8", f"N = 1e4, fixed epsilon = {eps} cm: each end of the bar splits, four "
                   "fragments at 1.29 t_ff", "4")
        if key in runs:
            n = _fragments(runs[key], 1.29)
            cl.measured = f"{_count(n)} at 1.29"
            cl.verdict = _verdict(n == 4)
        c.append(cl)
    return c


def bar_claims(runs: dict[str, Run]) -> list[Claim]:
    """Fig. 9: the barotropic bar; fragments besides the binary at 1.315 t_ff."""
    c = []
    for tau, want in (("1", 5), ("0.3", 1), ("0.1", 0)):
        noun = "fragment" if want == 1 else "fragments"
        cl = Claim("9", f"barotropic tau = {tau}: {want} {noun} besides the binary by "
                   "1.315 t_ff", f"{want} (+2)")
        key = f"bar-tau{tau}"
        if key in runs:
            n = _fragments(runs[key], 1.315)
            cl.measured = "-" if n is None else f"{n - 2:d} (+2)"
            cl.verdict = _verdict(n is not None and n - 2 == want)
        c.append(cl)
    return c


CLAIM_SETS: dict[str, Callable] = {
    "fig2": fig2_claims, "grid": grid_claims, "sph": sph_claims, "fig8": softening_claims,
    "fig9": bar_claims,
}


def all_claims(runs: dict[str, Run], fig1_ratios: dict | None) -> list[Claim]:
    """Every claim, measured on whichever runs exist."""
    out = fig1_claims(fig1_ratios)
    for fn in CLAIM_SETS.values():
        out.extend(fn(runs))
    return out


def claims_markdown(claims: list[Claim]) -> str:
    """The claims as a Markdown table."""
    lines = ["| Fig. | claim | paper | measured | verdict | note |",
             "|---|---|---|---|---|---|"]
    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    for c in claims:
        lines.append(f"| {c.figure} | {cell(c.claim)} | {cell(c.paper)} | "
                     f"{cell(c.measured or '-')} | {c.verdict} | {cell(c.note)} |")
    return "\n".join(lines)
