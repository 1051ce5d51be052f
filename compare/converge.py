"""Convergence studies: every resolution of every method asked for, the convergence table
and the speed-against-accuracy chart.

A study folder holds one run folder per resolution (``sph-N10000``, ``grid-L2``, ...:
the method's name and its resolution axis), ``convergence.nc`` (the table),
``convergence.txt`` and ``speed_accuracy.png``.  The runs themselves go through
:mod:`runner.study`: complete ones are skipped and interrupted ones resume from their
checkpoints, so an interrupted study continues where it stopped.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cases import registry
from cases.runfolder import Run, read_run
from cases.spec import CaseSpec, load_case
from runner.study import plan_jobs, run_study

from .align import QUASI_STATIC_WINDOW, crossing_time, rms_log_difference, time_lag
from .guard import guard_broken_at
from .styles import method_styles

#: The event whose timing the Jeans check refers to: rho_max first reaching this [g/cm^3].
EVENT_DENSITY = 1e-14


def _resolution_value(run: Run) -> float:
    """The run's value on its method's resolution axis (NaN for an unknown method)."""
    entry = registry.find(run.solver)
    return entry.resolution_value(run.spec) if entry is not None else math.nan


@dataclass
class StudyRow:
    """One line of the convergence table."""

    solver: str
    label: str
    resolution: float
    wall_s: float | None
    cpu_s: float | None
    peak_rss_mb: float | None
    t_reached: float
    lag_own: float | None
    rms_own: float | None
    lag_other: float | None
    rms_other: float | None
    t_event: float | None
    t_jeans_broken: float | None

    @property
    def jeans_broken(self) -> bool:
        """The Jeans criterion was broken before the event (or before the run's end)."""
        if self.t_jeans_broken is None:
            return False
        end = self.t_event if self.t_event is not None else self.t_reached
        return self.t_jeans_broken <= end + 1e-9


def _other_method(name: str, finest: dict[str, Run]) -> Run | None:
    """The finest run of the first other method (registry order) that the study ran."""
    for e in registry.solvers():
        if e.name != name and e.name in finest:
            return finest[e.name]
    others = [k for k in finest if k != name]
    return finest[others[0]] if others else None


def study_table(runs: list[Run]) -> list[StudyRow]:
    """Errors of every run against the finest run of its method and the other's finest."""
    finest: dict[str, Run] = {}
    for r in runs:
        if r.solver not in finest or _resolution_value(r) > _resolution_value(finest[r.solver]):
            finest[r.solver] = r
    rows = []
    for r in runs:
        own = finest[r.solver]
        other = _other_method(r.solver, finest)
        st = r.status
        ds = r.series
        rows.append(StudyRow(
            solver=r.solver, label=r.meta["resolution"], resolution=_resolution_value(r),
            wall_s=r.wall_seconds, cpu_s=st.get("cpu_s"),
            peak_rss_mb=st.get("peak_rss_mb"), t_reached=float(ds["t_tff"].values[-1]),
            lag_own=time_lag(ds, own.series) if own is not r else 0.0,
            rms_own=rms_log_difference(ds, own.series, "rho_cen", QUASI_STATIC_WINDOW)
            if own is not r else 0.0,
            lag_other=time_lag(ds, other.series) if other is not None else None,
            rms_other=rms_log_difference(ds, other.series, "rho_cen", QUASI_STATIC_WINDOW)
            if other is not None else None,
            t_event=crossing_time(ds, "rho_max", EVENT_DENSITY),
            t_jeans_broken=guard_broken_at(r)))
    return sorted(rows, key=lambda x: (x.solver, x.resolution))


def table_dataset(rows: list[StudyRow]):
    """convergence.nc: one entry per run."""
    import xarray as xr

    def arr(key):
        return np.array([np.nan if getattr(r, key) is None else getattr(r, key) for r in rows],
                        dtype=float)

    keys = ["resolution", "wall_s", "cpu_s", "peak_rss_mb", "t_reached", "lag_own", "rms_own",
            "lag_other", "rms_other", "t_event", "t_jeans_broken"]
    ds = xr.Dataset({k: ("run", arr(k)) for k in keys},
                    coords={"run": [f"{r.solver} {r.label}" for r in rows],
                            "solver": ("run", [r.solver for r in rows])})
    ds["jeans_broken"] = ("run", np.array([r.jeans_broken for r in rows], dtype=np.int8))
    units = {"wall_s": "s", "cpu_s": "s", "peak_rss_mb": "MiB", "t_reached": "t_ff",
             "lag_own": "t_ff", "lag_other": "t_ff", "rms_own": "dex", "rms_other": "dex",
             "t_event": "t_ff", "t_jeans_broken": "t_ff"}
    for k, u in units.items():
        ds[k].attrs["units"] = u
    ds.attrs["event_density"] = EVENT_DENSITY
    ds.attrs["quasi_static_window"] = list(QUASI_STATIC_WINDOW)
    return ds


def format_study(rows: list[StudyRow]) -> str:
    """The convergence table as text."""
    def f(v, fmt):
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else fmt.format(v)
    head = (f"{'run':22s} {'wall s':>8s} {'cpu s':>8s} {'RSS MiB':>8s} {'t_end':>6s} "
            f"{'lag own':>8s} {'rms own':>8s} {'lag oth':>8s} {'rms oth':>8s} "
            f"{'t(1e-14)':>8s} {'Jeans':>12s}")
    lines = [head]
    for r in rows:
        jeans = (f"broken {r.t_jeans_broken:.3f}" if r.jeans_broken else
                 ("ok" if r.t_jeans_broken is None else f"ok (>{r.t_jeans_broken:.3f})"))
        lines.append(
            f"{r.solver + ' ' + r.label:22s} {f(r.wall_s, '{:.1f}'):>8s} "
            f"{f(r.cpu_s, '{:.1f}'):>8s} {f(r.peak_rss_mb, '{:.0f}'):>8s} {r.t_reached:6.3f} "
            f"{f(r.lag_own, '{:+.4f}'):>8s} {f(r.rms_own, '{:.3f}'):>8s} "
            f"{f(r.lag_other, '{:+.4f}'):>8s} {f(r.rms_other, '{:.3f}'):>8s} "
            f"{f(r.t_event, '{:.4f}'):>8s} {jeans:>12s}")
    return "\n".join(lines)


def plot_speed_accuracy(rows: list[StudyRow], out: Path) -> Path:
    """CPU seconds (log x) against each error measure, one line per method; runs that
    broke the Jeans criterion before the event are hollow."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    measures = [("rms_own", "RMS log rho_cen vs own finest [dex]"),
                ("lag_own", "|lag| vs own finest [t_ff]"),
                ("rms_other", "RMS log rho_cen vs other method's finest [dex]"),
                ("lag_other", "|lag| vs other method's finest [t_ff]")]
    fig, axes = plt.subplots(2, 2, figsize=(9, 7))
    methods = method_styles(r.solver for r in rows)
    for ax, (key, label) in zip(axes.ravel(), measures):
        for solver, st in methods.items():
            pts = [r for r in rows if r.solver == solver and getattr(r, key) is not None
                   and (r.cpu_s or r.wall_s)]
            if not pts:
                continue
            x = np.array([r.cpu_s or r.wall_s for r in pts])
            y = np.array([abs(getattr(r, key)) for r in pts])
            ax.plot(x, y, "-", color=st["color"], lw=1, label=solver)
            for r, xi, yi in zip(pts, x, y):
                ax.plot([xi], [yi], st["marker"], color=st["color"], ms=7,
                        mfc="none" if r.jeans_broken else st["color"])
                ax.annotate(r.label, (xi, yi), fontsize=7, xytext=(3, 3),
                            textcoords="offset points")
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("CPU seconds")
        ax.set_ylabel(label, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("speed against accuracy (hollow: Jeans criterion broken before "
                 f"rho_max = {EVENT_DENSITY:g})", fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=140)
    plt.close(fig)
    return out


def converge(case: str, overrides: list[str], resolutions: dict[str, list[int]],
             until: float, workers: int, out: Path, stream=sys.stdout, executor=None) -> int:
    """The whole study: run, tabulate, chart.  ``resolutions`` maps a method's name to
    the values of its resolution axis; ``executor`` (:mod:`runner.executors`) says where
    the runs go (default ``workers`` local processes).  Returns 0 if every run
    completed."""
    spec: CaseSpec = load_case(case, overrides)  # validates before anything starts
    for name, values in resolutions.items():
        key = registry.get(name).axis.key
        for v in values:
            spec.replace(**{key: v})
    out.mkdir(parents=True, exist_ok=True)
    jobs = plan_jobs(overrides, resolutions, out)
    results = run_study(case, jobs, until, workers, stream, executor=executor)
    runs = [read_run(j.folder) for j in jobs if (j.folder / "series.nc").exists()]
    if not runs:
        print("converge: no run produced a series", file=stream)
        return 1
    rows = study_table(runs)
    from .reference_study import write_study_references

    ref_text, ref_ds = write_study_references(runs, out / "speed_accuracy.png")
    table_dataset(rows).merge(ref_ds).to_netcdf(out / "convergence.nc", engine="h5netcdf")
    text = format_study(rows) + "\n\n" + ref_text
    (out / "convergence.txt").write_text(text + "\n")
    plot_speed_accuracy(rows, out / "speed_accuracy_self.png")
    print(text, file=stream)
    print(f"\nwrote {out / 'convergence.nc'}, {out / 'convergence.txt'}, "
          f"{out / 'speed_accuracy.png'} (against the reference), "
          f"{out / 'speed_accuracy_self.png'} (against each method's finest run)", file=stream)
    return 0 if all(c == 0 for c in results.values()) else 1
