"""Convergence studies: every resolution of both methods, the convergence table and the
speed-against-accuracy chart.

A study folder holds one run folder per resolution (``sph-N10000``,
``grid-L2``, ...), ``convergence.nc`` (the table), ``convergence.txt`` and
``speed_accuracy.png``.  Runs that are complete are skipped and interrupted
ones resume from their checkpoints, so an interrupted study continues where it
stopped.
"""

from __future__ import annotations

import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from cases.runfolder import Run, read_run
from cases.spec import CaseSpec, load_case

from .align import QUASI_STATIC_WINDOW, crossing_time, rms_log_difference, time_lag

#: prctl(2) option: the signal a process gets when its parent dies.
PR_SET_PDEATHSIG = 1
#: The event whose timing the Jeans check refers to: rho_max first reaching this [g/cm^3].
EVENT_DENSITY = 1e-14


@dataclass(frozen=True)
class Job:
    """One run of a study: solver, override list and folder; ``case`` when the job's
    case is not the study's."""

    solver: str
    label: str
    overrides: tuple[str, ...]
    folder: Path
    case: str | None = None


def plan_jobs(spec_overrides: list[str], sph_n: list[int], grid_levels: list[int],
              out: Path) -> list[Job]:
    """The jobs of a study (SPH by particle number, grid by number of subgrids)."""
    jobs = []
    for n in sph_n:
        jobs.append(Job("sph", f"N={n}", (*spec_overrides, f"sph.n_particles={n}"),
                        out / f"sph-N{n}"))
    for lev in grid_levels:
        jobs.append(Job("grid", f"levels={lev}", (*spec_overrides, f"grid.levels={lev}"),
                        out / f"grid-L{lev}"))
    return jobs


def job_done(job: Job, until: float | None) -> bool:
    """True when the job's folder holds a complete run that reached ``until`` [t_ff]
    (``None``: the end time of its spec) or ended at a stopping condition."""
    status = job.folder / "status.json"
    if not status.exists():
        return False
    st = json.loads(status.read_text())
    if st.get("state") != "complete":
        return False
    if str(st.get("message", "")).startswith("stopped"):
        return True
    if until is None:
        until = load_case(job.case, list(job.overrides)).time.t_end if job.case else math.inf
    return st.get("t_tff", 0.0) >= until - 1e-9


def _die_with_parent() -> None:
    """Ask Linux to send this worker SIGTERM when the study process dies, so that an
    orphaned run checkpoints and stops instead of running on unseen (no-op elsewhere)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        pass


def _run_job(case: str, job: Job, until: float | None, threads: int) -> tuple[str, int]:
    """Worker: run (or resume) one job quietly, its output going to the run's log."""
    parent = os.getppid()
    _die_with_parent()
    import numba

    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    from .cli import _solver_module
    from .runner import run_case

    spec = load_case(job.case or case, list(job.overrides))
    job.folder.mkdir(parents=True, exist_ok=True)
    with open(job.folder / "stdout.log", "a") as fh:
        code = run_case(_solver_module(job.solver), spec, job.solver, job.folder, until=until,
                        resume=True, stream=fh)
    if os.getppid() != parent:  # orphaned: nobody will collect the result or send more work
        os._exit(code)
    return job.label, code


def run_study(case: str, jobs: list[Job], until: float | None, workers: int,
              stream=sys.stdout, tag: str = "converge") -> dict[str, int]:
    """Run every job that is not complete, ``workers`` at a time; exit status per job.

    ``until`` [t_ff] applies to every job; ``None`` runs each to its spec's end."""
    todo = [j for j in jobs if not job_done(j, until)]
    for j in jobs:
        if j not in todo:
            print(f"{tag}: {j.solver} {j.label}: complete, skipped", file=stream)
    threads = max(1, (os.cpu_count() or 1) // max(workers, 1))
    results = {}
    if not todo:
        return results
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(_run_job, case, j, until, threads): j for j in todo}
        for j in todo:
            print(f"{tag}: {j.solver} {j.label}: queued -> {j.folder}", file=stream)
        for fut in as_completed(futures):
            j = futures[fut]
            try:
                label, code = fut.result()
            except Exception as exc:  # a worker that died is reported, the study goes on
                label, code = j.label, 1
                print(f"{tag}: {j.solver} {j.label}: failed ({exc})", file=stream)
            results[f"{j.solver} {label}"] = code
            print(f"{tag}: {j.solver} {label}: finished with status {code}", file=stream,
                  flush=True)
    return results


def _resolution_value(run: Run) -> float:
    return float(run.spec.sph.n_particles if run.solver == "sph" else run.spec.grid.levels)


def jeans_broken_at(run: Run) -> float | None:
    """First time [t_ff] the run breaks the Jeans criterion, None if it never does.

    SPH: rho_max passes rho_crit (eq. 7).  Grid: the largest Jeans number without
    heating (series variables ``jeans_max*``) exceeds ``grid.heating_eta``.
    """
    ds = run.series
    if run.solver == "sph":
        return crossing_time(ds, "rho_max", float(ds.attrs["rho_crit"]))
    names = [v for v in ds.data_vars if v.startswith("jeans_max")]
    if not names:
        return None
    j = np.max(np.vstack([ds[v].values for v in names]), axis=0)
    above = np.nonzero(j > run.spec.grid.heating_eta)[0]
    return float(ds["t_tff"].values[above[0]]) if above.size else None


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


def study_table(runs: list[Run]) -> list[StudyRow]:
    """Errors of every run against the finest run of its method and the other's finest."""
    finest: dict[str, Run] = {}
    for r in runs:
        if r.solver not in finest or _resolution_value(r) > _resolution_value(finest[r.solver]):
            finest[r.solver] = r
    rows = []
    for r in runs:
        own = finest[r.solver]
        other = finest.get("grid" if r.solver == "sph" else "sph")
        st = r.status
        ds = r.series
        rows.append(StudyRow(
            solver=r.solver, label=r.meta["resolution"], resolution=_resolution_value(r),
            wall_s=float(ds["wall_s"].values[-1]), cpu_s=st.get("cpu_s"),
            peak_rss_mb=st.get("peak_rss_mb"), t_reached=float(ds["t_tff"].values[-1]),
            lag_own=time_lag(ds, own.series) if own is not r else 0.0,
            rms_own=rms_log_difference(ds, own.series, "rho_cen", QUASI_STATIC_WINDOW)
            if own is not r else 0.0,
            lag_other=time_lag(ds, other.series) if other is not None else None,
            rms_other=rms_log_difference(ds, other.series, "rho_cen", QUASI_STATIC_WINDOW)
            if other is not None else None,
            t_event=crossing_time(ds, "rho_max", EVENT_DENSITY),
            t_jeans_broken=jeans_broken_at(r)))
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
    style = {"sph": dict(color="C0", marker="o"), "grid": dict(color="k", marker="s")}
    for ax, (key, label) in zip(axes.ravel(), measures):
        for solver in ("sph", "grid"):
            pts = [r for r in rows if r.solver == solver and getattr(r, key) is not None
                   and (r.cpu_s or r.wall_s)]
            if not pts:
                continue
            x = np.array([r.cpu_s or r.wall_s for r in pts])
            y = np.array([abs(getattr(r, key)) for r in pts])
            st = style[solver]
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


def converge(case: str, overrides: list[str], sph_n: list[int], grid_levels: list[int],
             until: float, workers: int, out: Path, stream=sys.stdout) -> int:
    """The whole study: run, tabulate, chart.  Returns 0 if every run completed."""
    spec: CaseSpec = load_case(case, overrides)  # validates before anything starts
    for n in sph_n:
        spec.replace(**{"sph.n_particles": n})
    for lev in grid_levels:
        spec.replace(**{"grid.levels": lev})
    out.mkdir(parents=True, exist_ok=True)
    jobs = plan_jobs(overrides, sph_n, grid_levels, out)
    results = run_study(case, jobs, until, workers, stream)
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
