"""References for a convergence study: the quantities of interest of every run, each
method's extrapolation (:mod:`compare.reference`), the combined reference, the table,
the netCDF variables and the speed-against-accuracy chart against the reference.

Quantities of interest (the ones the paper's claims rest on):

- ``t(1e-15)``, ``t(1e-14)``, ``t(1e-13)``: time [t_ff] rho_max first reaches that
  density [g/cm^3];
- ``log rho_cen(T)`` for T = 1.0, 1.1, 1.15, 1.2 t_ff [dex];
- ``fragments(T)`` for T = 1.26, 1.29 t_ff: the fragment count of the claims' nominal
  finder (a run without a snapshot there has none).  Counts are integers: a count
  sequence is converged when its two finest members agree (uncertainty half a fragment)
  and has no estimate otherwise; no power law is fitted to integers.

Accuracy of a run is measured against a reference that does not contain it: each
method's runs against the OTHER method's extrapolation (independent of every run of the
method measured), with that extrapolation's uncertainty as the error bar.  The combined
reference (both methods) is reported in the table but not used for the chart, since it
is built from the runs the chart would measure.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cases import registry
from cases.runfolder import Run

from .align import crossing_time, value_at
from .reference import Estimate, Reference, combine, richardson
from .styles import method_styles

#: rho_max thresholds [g/cm^3] whose crossing times are quantities of interest.
TIME_DENSITIES = (1e-15, 1e-14, 1e-13)
#: Times [t_ff] of the rho_cen quantities.
RHO_CEN_TIMES = (1.0, 1.1, 1.15, 1.2)
#: Times [t_ff] of the fragment counts.
COUNT_TIMES = (1.26, 1.29)
#: Tolerance under which the two finest members count as converged, per kind (counts:
#: equal integers; continuous quantities: exact equality only).
ATOL = {"time": 0.0, "rho_cen": 0.0, "count": 0.5}


def quantity_names() -> list[str]:
    """Every quantity of interest, in table order."""
    return ([f"t({d:.0e})" for d in TIME_DENSITIES]
            + [f"log rho_cen({t:g})" for t in RHO_CEN_TIMES]
            + [f"fragments({t:g})" for t in COUNT_TIMES])


def _kind(name: str) -> str:
    return "time" if name.startswith("t(") else ("count" if name.startswith("frag")
                                                 else "rho_cen")


def unit(name: str) -> str:
    """Unit of a quantity."""
    return {"time": "t_ff", "rho_cen": "dex", "count": "fragments"}[_kind(name)]


def resolution_length(run: Run) -> float | None:
    """The method's resolution length h [cm] (registry entry: SPH R N^(-1/3), the grid's
    finest cell); None for a method that declares none."""
    entry = registry.find(run.solver)
    if entry is None or entry.resolution_length is None:
        return None
    return float(entry.resolution_length(run.spec))


def methods_of(runs: list[Run]) -> list[str]:
    """The methods of ``runs`` in registry order (unknown ones last, by name)."""
    known = [e.name for e in registry.solvers()]
    present = {r.solver for r in runs}
    return [m for m in known if m in present] + sorted(present - set(known))


def run_quantities(run: Run) -> dict[str, float | None]:
    """The quantities of interest of one run (None where the run does not reach them)."""
    ds = run.series
    out: dict[str, float | None] = {}
    for d in TIME_DENSITIES:
        out[f"t({d:.0e})"] = crossing_time(ds, "rho_max", d)
    for t in RHO_CEN_TIMES:
        v = value_at(ds, "rho_cen", t)
        out[f"log rho_cen({t:g})"] = None if v is None or v <= 0 else math.log10(v)
    for t in COUNT_TIMES:
        out[f"fragments({t:g})"] = _count(run, t)
    return out


def _count(run: Run, t: float) -> float | None:
    if not run.snapshots:
        return None
    from .claims import claim_def, fragments_near

    p = claim_def("grid-binary-count").nominal()
    f = fragments_near(run, t, p)
    return None if f is None else float(f.count)


def estimates(runs: list[Run]) -> dict[str, dict[str, Estimate]]:
    """Each method's estimate of every quantity: {quantity: {solver: Estimate}}."""
    out: dict[str, dict[str, Estimate]] = {q: {} for q in quantity_names()}
    for solver in methods_of(runs):
        mine = [r for r in runs if r.solver == solver and resolution_length(r) is not None]
        if not mine:
            continue
        h = [resolution_length(r) for r in mine]
        vals = [run_quantities(r) for r in mine]
        for q in quantity_names():
            f = [v[q] for v in vals]
            keep = [(a, b) for a, b in zip(h, f) if b is not None]
            if _kind(q) == "count":
                out[q][solver] = _count_estimate(q, solver, keep)
                continue
            out[q][solver] = richardson([a for a, _ in keep], [b for _, b in keep], q,
                                        solver, atol=ATOL[_kind(q)])
    return out


def _count_estimate(q: str, solver: str, keep: list[tuple[float, float]]) -> Estimate:
    keep = sorted(keep)
    hs, fs = tuple(a for a, _ in keep), tuple(b for _, b in keep)
    if len(keep) >= 2 and fs[0] == fs[1]:
        return Estimate(q, solver, hs, fs, fs[0], ATOL["count"], None,
                        "converged: the two finest counts are equal")
    why = ("fewer than two runs have a snapshot there" if len(keep) < 2
           else "the two finest counts differ: no estimate for an integer sequence")
    return Estimate(q, solver, hs, fs, None, None, None, why)


def references(est: dict[str, dict[str, Estimate]]) -> dict[str, Reference]:
    """The combined reference of every quantity."""
    return {q: combine(*e.values()) for q, e in est.items()}


def _f(v, spec) -> str:
    return "-" if v is None or (isinstance(v, float) and not np.isfinite(v)) else spec.format(v)


def format_references(est, refs) -> str:
    """The estimates and references as a text table."""
    lines = [f"{'quantity':20s} {'method':5s} {'finest':>9s} {'extrap.':>9s} {'+-':>8s} "
             f"{'order':>6s}  note"]
    methods = list(dict.fromkeys(m for q in quantity_names() for m in est[q]))
    for q in quantity_names():
        for solver in methods:
            e = est[q].get(solver)
            if e is None:
                continue
            lines.append(f"{q:20s} {solver:5s} {_f(e.f[0] if e.f else None, '{:.4f}'):>9s} "
                         f"{_f(e.value, '{:.4f}'):>9s} {_f(e.uncertainty, '{:.4f}'):>8s} "
                         f"{_f(e.order, '{:.2f}'):>6s}  {e.reason}")
        r = refs[q]
        flag = "METHOD DIFFERENCE: " if r.method_difference else ""
        lines.append(f"{q:20s} {'ref':5s} {'':>9s} {_f(r.value, '{:.4f}'):>9s} "
                     f"{_f(r.uncertainty, '{:.4f}'):>8s} {'':>6s}  {flag}{r.note}")
    return "\n".join(lines)


def reference_dataset(est, refs):
    """The estimates as xarray variables on dimensions (quantity, method)."""
    import xarray as xr

    qs = quantity_names()
    methods = list(dict.fromkeys(m for q in qs for m in est[q])) or [""]

    def grid_of(attr):
        return np.array([[np.nan if est[q].get(m) is None or getattr(est[q][m], attr) is None
                          else getattr(est[q][m], attr) for m in methods] for q in qs])

    def ref_of(attr):
        return np.array([np.nan if getattr(refs[q], attr) is None else getattr(refs[q], attr)
                         for q in qs], dtype=float)

    ds = xr.Dataset(
        {"estimate": (("quantity", "method"), grid_of("value")),
         "estimate_uncertainty": (("quantity", "method"), grid_of("uncertainty")),
         "observed_order": (("quantity", "method"), grid_of("order")),
         "reference": ("quantity", ref_of("value")),
         "reference_uncertainty": ("quantity", ref_of("uncertainty")),
         "method_difference": ("quantity", np.array([refs[q].method_difference for q in qs],
                                                    dtype=np.int8))},
        coords={"quantity": qs, "method": methods,
                "quantity_unit": ("quantity", [unit(q) for q in qs])})
    ds["estimate_note"] = (("quantity", "method"),
                           np.array([[est[q][m].reason if m in est[q] else "" for m in methods]
                                     for q in qs], dtype=object).astype(str))
    ds.attrs["reference_method"] = ("Richardson extrapolation with the observed order, "
                                    "uncertainty = GCI with safety factor 1.25 "
                                    "(compare/reference.py)")
    return ds


def plot_against_reference(runs: list[Run], cpu_s: dict[str, float | None],
                           est, out: Path, quantities: list[str] | None = None) -> Path:
    """|error against the other method's extrapolation| over CPU seconds, one panel per
    quantity that has an estimate; error bars are that estimate's uncertainty."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    qs = [q for q in (quantities or quantity_names())
          if any(e.value is not None for e in est[q].values())]
    ncol = 3
    nrow = max(1, math.ceil(len(qs) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(11, 3.2 * nrow), squeeze=False)
    methods = methods_of(runs)
    style = method_styles(methods)
    for ax, q in zip(axes.ravel(), qs):
        for side, solver in enumerate(methods):
            # the reference of a method's runs is the next method's extrapolation (registry
            # order), so that it holds none of the runs it measures
            others = [m for m in methods if m != solver and m in est[q]]
            other = est[q][others[0]] if others else None
            if other is None or other.value is None:
                continue
            pts = []
            for r in runs:
                v = run_quantities(r)[q] if r.solver == solver else None
                c = cpu_s.get(str(r.path))
                if v is not None and c:
                    pts.append((c, abs(v - other.value), r.meta.get("resolution", "")))
            if not pts:
                continue
            pts.sort()
            x = np.array([p[0] for p in pts])
            y = np.array([p[1] for p in pts])
            st = style[solver]
            ax.errorbar(x, y, yerr=other.uncertainty, color=st["color"], marker=st["marker"],
                        lw=1, capsize=3, label=f"{solver} vs {other.method} extrapolation")
            # labels above the points of the first method and below those of the next,
            # alternating in height: the methods' points often share a value (counts)
            for i, (xi, yi, lab) in enumerate(pts):
                dy = (3 + 7 * (i % 2)) * (1 if side % 2 == 0 else -1)
                ax.annotate(lab, (xi, yi), fontsize=6, xytext=(3, dy), textcoords="offset points",
                            va="bottom" if dy > 0 else "top")
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_title(f"|{q} - ref| [{unit(q)}]", fontsize=8)
        ax.set_xlabel("CPU seconds", fontsize=8)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
    for ax in axes.ravel()[len(qs):]:
        ax.axis("off")
    fig.suptitle("error against the other method's Richardson extrapolation (independent of "
                 "the runs measured); bars: its GCI uncertainty", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out




def write_study_references(runs: list[Run], chart: Path) -> tuple[str, object]:
    """Estimates and references of a study: their table (text) and dataset; the chart
    of the errors against the reference is written to ``chart``."""
    est = estimates(runs)
    refs = references(est)
    plot_against_reference(runs, {str(r.path): r.cpu_seconds for r in runs}, est, chart)
    return format_references(est, refs), reference_dataset(est, refs)
