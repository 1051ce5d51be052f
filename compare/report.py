"""The comparison of any number of runs: per-run numbers, comparison.nc and the table."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cases import registry
from cases.runfolder import Run, read_run

from .align import (
    QUASI_STATIC_WINDOW,
    REPORT_TIMES,
    THRESHOLDS,
    crossing_time,
    rms_log_difference,
    time_lag,
    time_reached,
    value_at,
)
from .fields import default_window, snapshot_time
from .fragments import fragments_in_snapshot
from .guard import guard_broken_at, guard_label

#: Default times [t_ff] at which fragments are counted (where a snapshot is at hand).
FRAGMENT_TIMES = (1.2, 1.25, 1.3)
#: Largest distance [t_ff] between a requested time and the snapshot used for it.
SNAPSHOT_TOLERANCE = 0.006


@dataclass
class RunSummary:
    """The comparison numbers of one run (times in t_ff, densities in g/cm^3)."""

    label: str
    solver: str
    resolution: str
    t_reached: float
    rho_max_at: dict[float, float | None]
    rho_cen_at: dict[float, float | None]
    crossings: dict[float, float | None]
    rho_crit: float | None = None
    t_rho_crit: float | None = None
    mass_fraction_above_rho_crit: float | None = None
    lag: float | None = None
    rms_log_rho_cen: float | None = None
    fragments: dict[float, int | None] = field(default_factory=dict)
    wall_s: float | None = None
    guard: str = ""
    t_guard: float | None = None

    def as_dict(self) -> dict:
        """JSON-able dict (float keys as strings)."""
        def keyed(d):
            return {f"{k:g}": v for k, v in d.items()}
        return {"label": self.label, "solver": self.solver, "resolution": self.resolution,
                "t_reached": self.t_reached, "rho_max_at": keyed(self.rho_max_at),
                "rho_cen_at": keyed(self.rho_cen_at), "crossings": keyed(self.crossings),
                "rho_crit": self.rho_crit, "t_rho_crit": self.t_rho_crit,
                "mass_fraction_above_rho_crit": self.mass_fraction_above_rho_crit,
                "lag": self.lag, "rms_log_rho_cen": self.rms_log_rho_cen,
                "fragments": keyed(self.fragments), "wall_s": self.wall_s,
                "guard": self.guard, "t_guard": self.t_guard}


def default_reference(runs: list[Run]) -> Run:
    """The first run of the method preferred as a reference (registry ``reference_rank``;
    methods the registry does not know rank last)."""
    def rank(r: Run) -> int:
        e = registry.find(r.solver)
        return e.reference_rank if e is not None else 1 << 30
    return min(runs, key=rank)


def run_label(run: Run) -> str:
    """A short label: solver and resolution."""
    return f"{run.solver} {run.meta['resolution']}"


def snapshot_near(run: Run, t_tff: float, tol: float = SNAPSHOT_TOLERANCE) -> Path | None:
    """The run's snapshot closest to ``t_tff`` if within ``tol``."""
    best, best_d = None, tol
    t_unit = run.spec.time.t_ff_quoted
    for p in run.snapshots:
        d = abs(snapshot_time(p) / t_unit - t_tff)
        if d <= best_d:
            best, best_d = p, d
    return best


def rho_crit_crossing(run: Run) -> tuple[float | None, float | None]:
    """Time [t_ff] rho_max first passes rho_crit and the mass fraction above it then."""
    rc = run.series.attrs.get("rho_crit")
    if rc is None:
        return None, None
    t = crossing_time(run.series, "rho_max", float(rc))
    if t is None:
        return None, None
    frac = None
    if "mass_above_rho_crit" in run.series:
        tt = run.series["t_tff"].values
        k = int(np.searchsorted(tt, t - 1e-12))
        k = min(k, tt.size - 1)
        frac = float(run.series["mass_above_rho_crit"].values[k] / run.series["mass"].values[k])
    return t, frac


def summarise(run: Run, reference: Run | None = None,
              fragment_times: tuple[float, ...] = FRAGMENT_TIMES,
              fragment_params: dict | None = None) -> RunSummary:
    """Every comparison number of one run (against ``reference`` where given)."""
    ds = run.series
    t_end = time_reached(ds)
    s = RunSummary(
        label=run_label(run), solver=run.solver, resolution=run.meta["resolution"],
        t_reached=t_end,
        rho_max_at={t: value_at(ds, "rho_max", t) for t in REPORT_TIMES},
        rho_cen_at={t: value_at(ds, "rho_cen", t) for t in REPORT_TIMES},
        crossings={th: crossing_time(ds, "rho_max", th) for th in THRESHOLDS},
        wall_s=run.wall_seconds,
    )
    if "rho_crit" in ds.attrs:
        s.rho_crit = float(ds.attrs["rho_crit"])
        s.t_rho_crit, s.mass_fraction_above_rho_crit = rho_crit_crossing(run)
    s.guard = guard_label(run)
    s.t_guard = guard_broken_at(run)
    if reference is not None and reference.path != run.path:
        s.lag = time_lag(ds, reference.series)
        s.rms_log_rho_cen = rms_log_difference(ds, reference.series, "rho_cen",
                                               QUASI_STATIC_WINDOW)
    window = default_window(run.spec.cloud.radius)
    for t in fragment_times:
        snap = snapshot_near(run, t)
        s.fragments[t] = (fragments_in_snapshot(snap, window, **(fragment_params or {})).count
                          if snap is not None else None)
    return s


def compare_runs(paths: list[Path], reference: Path | None = None,
                 fragment_times: tuple[float, ...] = FRAGMENT_TIMES,
                 fragment_params: dict | None = None,
                 ) -> tuple[list[Run], Run, list[RunSummary]]:
    """Read the runs and summarise each against the reference (default: the first run of
    the method with the lowest ``reference_rank``, the grid); returns the runs, the
    reference and the summaries."""
    runs = [read_run(p) for p in paths]
    ref = read_run(reference) if reference is not None else default_reference(runs)
    return runs, ref, [summarise(r, ref, fragment_times, fragment_params) for r in runs]


def to_dataset(summaries: list[RunSummary], reference_label: str | None = None):
    """comparison.nc: dimensions run, report_time, threshold, fragment_time."""
    import xarray as xr

    def arr(values):
        return np.array([np.nan if v is None else v for v in values], dtype=float)

    labels = [s.label for s in summaries]
    rt = list(REPORT_TIMES)
    ths = list(THRESHOLDS)
    ft = sorted({t for s in summaries for t in s.fragments})
    ds = xr.Dataset(
        {
            "t_reached": ("run", arr([s.t_reached for s in summaries])),
            "rho_max_at": (("run", "report_time"),
                           np.array([arr([s.rho_max_at[t] for t in rt]) for s in summaries])),
            "rho_cen_at": (("run", "report_time"),
                           np.array([arr([s.rho_cen_at[t] for t in rt]) for s in summaries])),
            "crossing_time": (("run", "threshold"),
                              np.array([arr([s.crossings[t] for t in ths]) for s in summaries])),
            "rho_crit": ("run", arr([s.rho_crit for s in summaries])),
            "t_rho_crit": ("run", arr([s.t_rho_crit for s in summaries])),
            "t_guard": ("run", arr([s.t_guard for s in summaries])),
            "mass_fraction_above_rho_crit": (
                "run", arr([s.mass_fraction_above_rho_crit for s in summaries])),
            "lag": ("run", arr([s.lag for s in summaries])),
            "rms_log_rho_cen": ("run", arr([s.rms_log_rho_cen for s in summaries])),
            "fragments": (("run", "fragment_time"),
                          np.array([arr([s.fragments.get(t) for t in ft]) for s in summaries])
                          .reshape(len(summaries), len(ft))),
            "wall_s": ("run", arr([s.wall_s for s in summaries])),
        },
        coords={"run": labels, "report_time": rt, "threshold": ths, "fragment_time": ft,
                "solver": ("run", [s.solver for s in summaries]),
                "guard": ("run", [s.guard for s in summaries]),
                "resolution": ("run", [s.resolution for s in summaries])},
    )
    units = {"t_reached": "t_ff", "rho_max_at": "g/cm^3", "rho_cen_at": "g/cm^3",
             "crossing_time": "t_ff", "rho_crit": "g/cm^3", "t_rho_crit": "t_ff",
             "t_guard": "t_ff",
             "lag": "t_ff", "rms_log_rho_cen": "dex", "wall_s": "s"}
    for k, u in units.items():
        ds[k].attrs["units"] = u
    ds["threshold"].attrs["units"] = "g/cm^3"
    ds.attrs["reference"] = reference_label or ""
    ds.attrs["quasi_static_window"] = list(QUASI_STATIC_WINDOW)
    return ds


def _f(v, fmt="{:.3e}") -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)


def format_table(summaries: list[RunSummary], reference_label: str) -> str:
    """A plain-text table of the comparison."""
    lines = [f"reference: {reference_label}"]
    head = f"{'run':28s} {'t_end':>6s} " + " ".join(f"{'rho_max@' + f'{t:g}':>11s}"
                                                     for t in REPORT_TIMES)
    lines.append(head)
    for s in summaries:
        lines.append(f"{s.label:28s} {s.t_reached:6.3f} " + " ".join(
            f"{_f(s.rho_max_at[t]):>11s}" for t in REPORT_TIMES))
    lines.append("")
    lines.append(f"{'run':28s} " + " ".join(f"{'rho_cen@' + f'{t:g}':>11s}" for t in REPORT_TIMES))
    for s in summaries:
        lines.append(f"{s.label:28s} " + " ".join(f"{_f(s.rho_cen_at[t]):>11s}"
                                                  for t in REPORT_TIMES))
    lines.append("")
    lines.append(f"{'run':28s} " + " ".join(f"{'t(' + f'{th:.0e}' + ')':>10s}" for th in THRESHOLDS)
                 + f" {'lag':>7s} {'rms dex':>8s} {'t(rho_crit)':>11s} {'M>rc':>6s}"
                 + f" {'t(guard)':>9s}")
    for s in summaries:
        lines.append(
            f"{s.label:28s} " + " ".join(f"{_f(s.crossings[th], '{:.4f}'):>10s}"
                                         for th in THRESHOLDS)
            + f" {_f(s.lag, '{:+.4f}'):>7s} {_f(s.rms_log_rho_cen, '{:.3f}'):>8s}"
            + f" {_f(s.t_rho_crit, '{:.4f}'):>11s}"
            + f" {_f(s.mass_fraction_above_rho_crit, '{:.3f}'):>6s}"
            + f" {_f(s.t_guard, '{:.4f}'):>9s}")
    ft = sorted({t for s in summaries for t in s.fragments})
    if ft:
        lines.append("")
        lines.append(f"{'run':28s} " + " ".join(f"{'frag@' + f'{t:g}':>9s}" for t in ft))
        for s in summaries:
            lines.append(f"{s.label:28s} " + " ".join(
                f"{_f(s.fragments.get(t), '{:d}'):>9s}" for t in ft))
    return "\n".join(lines)
