"""The paper's claims, read from the claims register (``compare/data/bb97_claims.toml``)
and measured on the runs of the reproduction.

Each register entry names an evaluator here and gives every definitional parameter with
its nominal value and the values spanning its defensible range.  A claim is evaluated at
the nominal definition and at every setting that varies one parameter over its range
with the others nominal; the row reports the nominal verdict and the robustness across
the settings: "robust agree" (agrees at every setting), "robust disagree" (at none) or
"fragile" (agrees at k of n, naming the settings that flip it).  A claim whose runs are
missing is "not run", never dropped.

Evaluators take (context, parameters) and return an :class:`Outcome`; the context holds
the runs (name -> :class:`Run`) and the Fig. 1 ratios.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from cases.runfolder import Run
from cases.units import M_SUN

from .align import QUASI_STATIC_WINDOW, crossing_time, rms_log_difference, value_at
from .containment import (
    AU,
    centre_fraction_above,
    containment,
    fragment_labels,
    segment_fraction_above,
)
from .fields import default_window, snapshot_format, snapshot_to_window
from .fragments import Fragments, find_fragments
from .report import rho_crit_crossing, snapshot_near

#: Folder of the claims registers (one TOML file per reproduction).
REGISTER_DIR = Path(__file__).parent / "data"
#: Window [t_ff] where the grid's 1.12 t_ff peak is looked for.
PEAK_WINDOW = (1.05, 1.18)
#: Evaluators that count fragments: the register's shared fragment parameters apply.
FRAGMENT_EVALUATORS = {"count", "count_below", "containment", "between"}


# ---------------------------------------------------------------------------------------
# the register


@dataclass(frozen=True)
class Param:
    """One definitional parameter: nominal value, the values of its range, why."""

    name: str
    nominal: Any
    values: tuple
    unit: str = ""
    why: str = ""

    @property
    def varied(self) -> bool:
        """True when the range holds more than the nominal value."""
        return len(self.values) > 1


@dataclass(frozen=True)
class ClaimDef:
    """One register entry."""

    id: str
    figure: str
    section: str
    quote: str
    claim: str
    quantity: str
    time: str
    rule: str
    evaluator: str
    params: dict[str, Param]

    def nominal(self) -> dict[str, Any]:
        """The nominal definition: parameter name -> value."""
        return {k: p.nominal for k, p in self.params.items()}


def _freeze(v):
    return tuple(_freeze(x) for x in v) if isinstance(v, list) else v


def _param(name: str, d: dict) -> Param:
    return Param(name, _freeze(d["nominal"]), tuple(_freeze(v) for v in d["values"]),
                 d.get("unit", ""), " ".join(d.get("why", "").split()))


def load_register(name: str = "bb97", path: Path | None = None) -> list[ClaimDef]:
    """The claims of one reproduction's register, in the register's order."""
    path = path or REGISTER_DIR / f"{name}_claims.toml"
    data = tomllib.loads(Path(path).read_text())
    shared = {k: _param(k, v) for k, v in data.get("defaults", {}).items()}
    out = []
    for c in data["claim"]:
        params = {k: _param(k, v) for k, v in c.get("params", {}).items()}
        if c["evaluator"] in FRAGMENT_EVALUATORS:
            params = {**shared, **params}
        out.append(ClaimDef(c["id"], c["figure"], c["section"], c["quote"], c["claim"],
                            c["quantity"], c["time"], c["rule"], c["evaluator"], params))
    return out


def claim_def(claim_id: str, name: str = "bb97") -> ClaimDef:
    """One register entry by id."""
    return next(c for c in load_register(name) if c.id == claim_id)


# ---------------------------------------------------------------------------------------
# measurements shared by the evaluators


@dataclass
class Outcome:
    """One evaluation: what was measured, whether it satisfies the rule (None: cannot
    be measured, e.g. a run or snapshot is missing) and a note."""

    measured: str
    ok: bool | None
    note: str = ""


@dataclass
class Context:
    """What the evaluators read: the runs by name and the Fig. 1 ratios
    (:func:`sph.scene_fig1.key_ratios`), None when Fig. 1 was not made."""

    runs: dict[str, Run]
    fig1: dict | None = None


def _fmt(v, spec="{:.3f}") -> str:
    return "-" if v is None else spec.format(v)


def _count(n: int | None) -> str:
    """'3 fragments', '1 fragment', or '- fragments' when there is no snapshot."""
    return "- fragments" if n is None else f"{n} fragment{'' if n == 1 else 's'}"


@lru_cache(maxsize=4)
def _field(path: str, mtime: float, radius: float, fraction: float, cells: int):
    """A snapshot's density on the window |x|, |y| < fraction R of ``cells`` cells."""
    window = default_window(radius, cells, fraction)
    return window, snapshot_to_window(path, window)


@lru_cache(maxsize=256)
def _snapshot_fragments(path: str, mtime: float, radius: float, fraction: float,
                        cells: int, threshold: float, contrast: float,
                        min_mass: float) -> Fragments:
    """The fragments of one snapshot (several claims and settings ask for the same one)."""
    window, rho = _field(path, mtime, radius, fraction, cells)
    return find_fragments(rho, window, threshold=threshold, contrast=contrast,
                          min_mass=min_mass)


def _finder_args(p: dict) -> tuple:
    fraction, cells = p["window"]
    return (float(fraction), int(cells), float(p["threshold"]), float(p["contrast"]),
            float(p["min_mass"]) * M_SUN)


def fragments_near(run: Run, t: float, p: dict) -> Fragments | None:
    """The fragments in the run's snapshot nearest ``t`` [t_ff] found with the finder
    parameters of ``p`` (window, threshold, contrast, min_mass); None without one."""
    snap = snapshot_near(run, t)
    if snap is None:
        return None
    return _snapshot_fragments(str(snap), snap.stat().st_mtime, run.spec.cloud.radius,
                               *_finder_args(p))


def peak_and_dip(run: Run, drop: float, window=PEAK_WINDOW) -> tuple[float, float] | None:
    """(time [t_ff], dip fraction) of the first rho_max maximum inside ``window`` after
    which rho_max falls below ``drop`` of it before rising past it again; the dip
    fraction is the lowest rho_max of that dip over the peak.  None if there is none."""
    t = run.series["t_tff"].values
    r = run.series["rho_max"].values
    sel = np.nonzero((t >= window[0]) & (t <= window[1]))[0]
    for k in sel:
        if 0 < k < t.size - 1 and r[k] >= r[k - 1] and r[k] > r[k + 1]:
            later = r[k + 1:]
            back = np.nonzero(later > r[k])[0]
            stop = back[0] if back.size else later.size
            if stop and later[:stop].min() < drop * r[k]:
                return float(t[k]), float(later[:stop].min() / r[k])
    return None


def local_peak(run: Run, drop: float | None = None, window=PEAK_WINDOW) -> float | None:
    """Time [t_ff] of the :func:`peak_and_dip` peak (default: the register's nominal
    drop), None if there is none."""
    drop = claim_def("grid-peak").params["drop"].nominal if drop is None else drop
    found = peak_and_dip(run, drop, window)
    return None if found is None else found[0]


def _window_change(run: Run, var: str, window=QUASI_STATIC_WINDOW) -> float | None:
    a, b = (value_at(run.series, var, w) for w in window)
    return None if a is None or b is None else float(np.log10(b / a))


# ---------------------------------------------------------------------------------------
# evaluators: (context, parameters) -> Outcome


def ev_fig1_unity(ctx: Context, p: dict) -> Outcome:
    """epsilon = h: the ratio within a factor ``band`` of 1 for r < h."""
    if ctx.fig1 is None:
        return Outcome("", None)
    k = ctx.fig1["kernel_eps1h"]
    lo, hi = k["min_r_lt_h"], k["max_r_lt_h"]
    between = (ctx.fig1["kernel_eps2h"]["max_r_lt_h"] < lo
               and hi < ctx.fig1["kernel_eps0.5h"]["min_r_lt_h"])
    ok = lo > 1 / p["band"] and hi < p["band"]
    note = "" if ok else (f"below 1 by up to a factor {1 / lo:.1f}"
                          + (", though always between the epsilon = 2h and h/2 curves"
                             if between else "")
                          + "; the value depends on how the clump's density is defined "
                          "(docs/sph_gravity.md)")
    return Outcome(f"{lo:.2f}-{hi:.2f}", ok, note)


def _fig1_extreme(ratios: dict, key: str, r_max: float, which: str) -> float:
    suffix = "h" if r_max == 1.0 else f"{r_max:g}h"
    return ratios[key][f"{which}_r_lt_{suffix}"]


def ev_fig1_dominates(ctx: Context, p: dict) -> Outcome:
    """eps = 2h: max ratio < 1 for both softenings; eps = h/2: min ratio > 1."""
    if ctx.fig1 is None:
        return Outcome("", None)
    if p["case"] == "eps2h":
        mx = max(_fig1_extreme(ctx.fig1, f"{s}_eps2h", p["r_max"], "max")
                 for s in ("plummer", "kernel"))
        return Outcome(f"max {mx:.2f} for r < {p['r_max']:g} h", mx < 1.0)
    mn = _fig1_extreme(ctx.fig1, p["case"], p["r_max"], "min")
    note = ("the dip is near r = h (fig1.nc); the kernel form stays above 1"
            if mn <= 1.0 and "plummer" in p["case"] else "")
    return Outcome(f"min {mn:.2f} for r < {p['r_max']:g} h", mn > 1.0, note)


def ev_fig2_runaway(ctx: Context, p: dict) -> Outcome:
    run = ctx.runs.get("bb79-hmin0")
    if run is None:
        return Outcome("", None)
    t = crossing_time(run.series, "rho_max", p["rho_runaway"])
    if t is None:
        return Outcome(f"rho_max never reaches {p['rho_runaway']:g}", False)
    return Outcome(f"t = {t:.3f}", abs(t - 1.26) <= p["tolerance"] + 1e-12,
                   f"{t - 1.26:+.3f} t_ff from the paper")


def ev_fig2_hmin(ctx: Context, p: dict) -> Outcome:
    keys = ("bb79-hmin5", "bb79-hmin10")
    if not all(k in ctx.runs for k in keys):
        return Outcome("", None)
    ends = [float(ctx.runs[k].series["rho_max"].values.max()) for k in keys]
    return Outcome(f"max rho_max {ends[0]:.2e} / {ends[1]:.2e} g/cm^3",
                   max(ends) < p["factor"] * 1e-11)


def ev_grid_expansion(ctx: Context, p: dict) -> Outcome:
    g = ctx.runs.get("grid")
    if g is None:
        return Outcome("", None)
    rc = g.series["rho_cen"].values
    t = g.series["t_tff"].values
    early = t <= 1.0
    ratio = float(rc[early].min() / rc[0])
    t_min = float(t[early][rc[early].argmin()])
    return Outcome(f"min rho_cen / rho_cen(0) = {ratio:.3f} at t = {t_min:.2f}",
                   ratio < p["fraction"])


def ev_peak(ctx: Context, p: dict) -> Outcome:
    run = ctx.runs.get(p["solver_run"])
    if run is None:
        return Outcome("", None)
    pk = peak_and_dip(run, p["drop"])
    text = (f"no peak in {PEAK_WINDOW[0]}-{PEAK_WINDOW[1]}" if pk is None
            else f"peak at {pk[0]:.3f}, then down to {pk[1]:.3f} of it")
    if p["expect"] == "none":
        return Outcome(text, pk is None)
    return Outcome(text, pk is not None and abs(pk[0] - 1.12) <= p["tolerance"] + 1e-12)


def ev_quasi_static(ctx: Context, p: dict) -> Outcome:
    g = ctx.runs.get("grid")
    if g is None:
        return Outcome("", None)
    d = _window_change(g, "rho_cen")
    return Outcome(f"{_fmt(d, '{:+.2f}')} dex", d is not None and abs(d) < p["limit"])


def ev_grid_binary_time(ctx: Context, p: dict) -> Outcome:
    g = ctx.runs.get("grid")
    if g is None:
        return Outcome("", None)
    tf = crossing_time(g.series, "rho_max", p["rho_fragment"])
    ok = tf is not None and 1.20 - p["slack"] - 1e-12 <= tf <= 1.26 + p["slack"] + 1e-12
    return Outcome(f"t = {_fmt(tf)} at rho_max = {p['rho_fragment']:g}", ok)


def ev_lag(ctx: Context, p: dict) -> Outcome:
    g, hi = ctx.runs.get("grid"), ctx.runs.get("sph-high")
    if g is None or hi is None:
        return Outcome("", None)
    ts = crossing_time(hi.series, "rho_max", p["rho_fragment"])
    tg = crossing_time(g.series, "rho_max", p["rho_fragment"])
    if ts is None or tg is None:
        missing = " and ".join(n for n, t in (("grid", tg), ("SPH", ts)) if t is None)
        return Outcome(f"{missing} never reached rho_max = {p['rho_fragment']:g}", False)
    d = ts - tg
    return Outcome(f"{d:+.3f} t_ff at rho_max = {p['rho_fragment']:g}",
                   abs(d - 0.02) <= p["tolerance"] + 1e-12)


def ev_rms_rho_cen(ctx: Context, p: dict) -> Outcome:
    g, hi = ctx.runs.get("grid"), ctx.runs.get("sph-high")
    if g is None or hi is None:
        return Outcome("", None)
    rms = rms_log_difference(hi.series, g.series, "rho_cen", QUASI_STATIC_WINDOW)
    dg, ds_ = _window_change(g, "rho_cen"), _window_change(hi, "rho_cen")
    return Outcome(f"RMS {_fmt(rms, '{:.3f}')} dex; change grid {_fmt(dg, '{:+.2f}')}, "
                   f"SPH {_fmt(ds_, '{:+.2f}')} dex", rms is not None and rms < p["limit"])


def ev_medium_lags(ctx: Context, p: dict) -> Outcome:
    hi = ctx.runs.get("sph-high")
    have = [k for k in ("sph-3e4", "sph-4e4") if k in ctx.runs]
    if hi is None or not have:
        return Outcome("", None)
    t0 = crossing_time(hi.series, "rho_max", p["rho_fragment"])
    lags = []
    for k in have:
        t1 = crossing_time(ctx.runs[k].series, "rho_max", p["rho_fragment"])
        lags.append(None if t1 is None or t0 is None else t1 - t0)
    return Outcome(", ".join(_fmt(x, "{:+.3f}") for x in lags) + " t_ff",
                   all(x is not None and abs(x) < p["limit"] for x in lags))


def _counted(ctx: Context, p: dict) -> tuple[Fragments | None, Outcome | None]:
    """The fragments of run ``p['run']`` at ``p['time']``, or the outcome that says why
    they cannot be counted."""
    run = ctx.runs.get(p["run"])
    if run is None:
        return None, Outcome("", None)
    f = fragments_near(run, p["time"], p)
    if f is None:
        return None, Outcome(f"no snapshot at {p['time']:g}", None)
    return f, None


def ev_count(ctx: Context, p: dict) -> Outcome:
    f, missing = _counted(ctx, p)
    if f is None:
        return missing
    n = f.count - (2 if p["besides_binary"] else 0)
    text = (f"{n:d} besides the binary at {p['time']:g}" if p["besides_binary"]
            else f"{_count(f.count)} at {p['time']:g}")
    return Outcome(text, abs(n - p["expect"]) <= p["tolerance"])


def ev_count_below(ctx: Context, p: dict) -> Outcome:
    f, missing = _counted(ctx, p)
    if f is None:
        return missing
    return Outcome(f"{_count(f.count)} at {p['time']:g}", f.count < 2)


def ev_rho_crit_time(ctx: Context, p: dict) -> Outcome:
    lo = ctx.runs.get("sph-low")
    if lo is None:
        return Outcome("", None)
    t, _ = rho_crit_crossing(lo)
    return Outcome(f"t = {_fmt(t)}", t is not None and abs(t - 1.15) <= p["tolerance"] + 1e-12,
                   "" if t is None else f"{t - 1.15:+.3f} t_ff from the paper")


def _snapshot_parts(run: Run, t: float):
    snap = snapshot_near(run, t)
    if snap is None:
        return None, None
    return snap, snapshot_format(snap, run.solver).elements(snap)


def _region(run: Run, p: dict):
    """(snapshot, particles, window, field, fragments, labels) at p['time'], or None."""
    snap, parts = _snapshot_parts(run, p["time"])
    if snap is None:
        return None
    fraction, cells = p["window"]
    window, rho = _field(str(snap), snap.stat().st_mtime, run.spec.cloud.radius,
                         float(fraction), int(cells))
    frag = fragments_near(run, p["time"], p)
    return parts, window, rho, frag, fragment_labels(rho, window, frag)


def ev_containment(ctx: Context, p: dict) -> Outcome:
    have = [k for k in p["runs"] if k in ctx.runs]
    if not have:
        return Outcome("", None)
    parts_text, oks = [], []
    for k in have:
        run = ctx.runs[k]
        reg = _region(run, p)
        if reg is None:
            return Outcome(f"{k}: no snapshot at {p['time']:g}", None)
        parts, window, rho, frag, labels = reg
        c = containment(parts, float(run.series.attrs["rho_crit"]), window, labels, frag)
        total = float(run.series["mass"].values[0])
        where = (f"rest {c.window_outside:.2f} in the window, {c.beyond_window:.2f} beyond"
                 + ("" if c.median_distance_au is None else
                    f", median {c.median_distance_au:.0f} AU from a fragment peak"))
        parts_text.append(f"{k}: {c.inside:.2f} of M(>rho_crit) = {c.mass_above / total:.3f} "
                          f"M inside {frag.count} fragments ({where})")
        oks.append(c.inside >= p["inside_min"])
    return Outcome("; ".join(parts_text), all(oks))


def ev_between(ctx: Context, p: dict) -> Outcome:
    run = ctx.runs.get(p["run"])
    if run is None:
        return Outcome("", None)
    reg = _region(run, p)
    if reg is None:
        return Outcome(f"no snapshot at {p['time']:g}", None)
    parts, window, rho, frag, labels = reg
    rc = float(run.series.attrs["rho_crit"])
    if frag.count < 2:
        return Outcome(f"{_count(frag.count)}: no pair to join", False)
    two = np.argsort(-frag.mass)[:2]
    a, b = frag.positions[two[0]], frag.positions[two[1]]
    frac = segment_fraction_above(rho, window, a, b, rc)
    peaks_above = bool(np.all(frag.peak_density[two] > rc))
    c = containment(parts, rc, window, labels, frag)
    return Outcome(f"{frac:.2f} of the {np.linalg.norm(a - b) / AU:.0f} AU between the two "
                   f"largest fragments above rho_crit; {c.inside:.2f} of M(>rho_crit) "
                   "inside fragments", peaks_above and frac >= p["between_min"])


def ev_centre_fraction(ctx: Context, p: dict) -> Outcome:
    run = ctx.runs.get(p["run"])
    if run is None:
        return Outcome("", None)
    snap, parts = _snapshot_parts(run, p["time"])
    if snap is None:
        return Outcome(f"no snapshot at {p['time']:g}", None)
    rc = float(run.series.attrs["rho_crit"])
    f = centre_fraction_above(parts, rc, p["r_centre"] * run.spec.cloud.radius)
    return Outcome(f"{f:.2f} of the mass within {p['r_centre']:g} R above rho_crit at "
                   f"{p['time']:g}", f > 0.5)


EVALUATORS: dict[str, Callable[[Context, dict], Outcome]] = {
    "fig1_unity": ev_fig1_unity, "fig1_dominates": ev_fig1_dominates,
    "fig2_runaway": ev_fig2_runaway, "fig2_hmin": ev_fig2_hmin,
    "grid_expansion": ev_grid_expansion, "peak": ev_peak, "quasi_static": ev_quasi_static,
    "grid_binary_time": ev_grid_binary_time, "lag": ev_lag, "rms_rho_cen": ev_rms_rho_cen,
    "medium_lags": ev_medium_lags, "count": ev_count, "count_below": ev_count_below,
    "rho_crit_time": ev_rho_crit_time, "containment": ev_containment,
    "between": ev_between, "centre_fraction": ev_centre_fraction,
}


# ---------------------------------------------------------------------------------------
# verdicts and robustness


def _show(v) -> str:
    if isinstance(v, tuple) and len(v) == 2 and isinstance(v[1], int):
        return f"{2 * v[0] * 5e16 / v[1] / AU:.1f} AU cells"  # a window, for R = 5e16 cm
    return f"{v:g}" if isinstance(v, float) else str(v)


def settings(defn: ClaimDef) -> list[tuple[str, dict]]:
    """(label, parameters) of the nominal definition and of every one-at-a-time change."""
    nom = defn.nominal()
    out = [("nominal", nom)]
    # the window last: every other setting reuses the nominal window's deposited field
    names = sorted(defn.params, key=lambda k: k == "window")
    for name in names:
        par = defn.params[name]
        for v in par.values:
            if v != par.nominal:
                out.append((f"{name}={_show(v)}", {**nom, name: v}))
    return out


@dataclass
class Claim:
    """One row of the claims table: the nominal verdict and its robustness."""

    figure: str
    claim: str
    paper: str
    measured: str = ""
    verdict: str = "not run"
    note: str = ""
    id: str = ""
    section: str = ""
    quote: str = ""
    robustness: str = "not run"
    agree: int = 0
    settings: int = 0
    flips: list[str] = field(default_factory=list)
    sweep: list[dict] = field(default_factory=list)

    def to_dict(self) -> dict:
        """Plain dict (JSON)."""
        return asdict(self)


def _verdict(ok: bool | None) -> str:
    return "not run" if ok is None else ("agree" if ok else "disagree")


def evaluate(defn: ClaimDef, ctx: Context) -> Claim:
    """A claim at its nominal definition and across its range."""
    fn = EVALUATORS[defn.evaluator]
    row = Claim(defn.figure, defn.claim, defn.rule, id=defn.id, section=defn.section,
                quote=defn.quote)
    results = []
    for label, p in settings(defn):
        out = fn(ctx, p)
        results.append((label, out))
        row.sweep.append({"setting": label, "measured": out.measured,
                          "verdict": _verdict(out.ok)})
    nominal = results[0][1]
    row.measured, row.verdict, row.note = nominal.measured, _verdict(nominal.ok), nominal.note
    done = [(lab, o) for lab, o in results if o.ok is not None]
    row.settings = len(done)
    row.agree = sum(bool(o.ok) for _, o in done)
    if not done:
        return row
    if row.agree == row.settings:
        row.robustness = "robust agree"
    elif row.agree == 0:
        row.robustness = "robust disagree"
    else:
        ref = nominal.ok if nominal.ok is not None else not bool(done[0][1].ok)
        row.flips = [lab for lab, o in done if o.ok != ref]
        row.robustness = f"fragile ({row.agree} of {row.settings})"
    return row


def all_claims(runs: dict[str, Run], fig1_ratios: dict | None, register: str = "bb97",
               only: Callable[[ClaimDef], bool] | None = None) -> list[Claim]:
    """Every claim of the register (or those ``only`` keeps), on whichever runs exist."""
    ctx = Context(runs, fig1_ratios)
    return [evaluate(d, ctx) for d in load_register(register) if only is None or only(d)]


def claims_with(prefix: str, runs: dict[str, Run], fig1_ratios: dict | None = None
                ) -> list[Claim]:
    """The claims whose id starts with ``prefix`` (e.g. 'grid-', 'sph-')."""
    return all_claims(runs, fig1_ratios, only=lambda d: d.id.startswith(prefix))


def claims_markdown(claims: list[Claim]) -> str:
    """The claims as a Markdown table: the nominal verdict and its robustness, then the
    register's sentence for each claim."""
    def cell(text: str) -> str:
        return text.replace("|", "\\|").replace("\n", " ")

    lines = ["| Fig. | claim | rule (nominal) | measured (nominal) | verdict | robustness | "
             "settings that flip it | note |",
             "|---|---|---|---|---|---|---|---|"]
    for c in claims:
        lines.append(f"| {c.figure} | {cell(c.claim)} | {cell(c.paper)} | "
                     f"{cell(c.measured or '-')} | {c.verdict} | {c.robustness} | "
                     f"{cell(', '.join(c.flips))} | {cell(c.note)} |")
    counts = {k: sum(c.robustness.startswith(k) for c in claims)
              for k in ("robust agree", "fragile", "robust disagree", "not run")}
    lines.append("")
    lines.append(f"{sum(c.verdict == 'agree' for c in claims)} of {len(claims)} claims agree "
                 "at the nominal definition; across the ranges: "
                 + ", ".join(f"{v} {k}" for k, v in counts.items()) + ".")
    lines.append("")
    lines.append("The paper's sentences (the claims register, compare/data/bb97_claims.toml):")
    lines.append("")
    for c in claims:
        lines.append(f"- {c.id} (Section {c.section}): \"{cell(c.quote)}\"")
    return "\n".join(lines)
