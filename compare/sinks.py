"""Sinks in a comparison: one definition of 'the same object' for every method.

A run's sinks are read from its series.nc (``n_sinks``, ``sink_mass`` and the per-sink
record ``sink_m``, ``sink_x``, ``sink_v`` written by the run loop, docs/solvers.md),
never from a method's own files, so that every method is measured the same way.  The
binary is the pair of the two most massive sinks at each time: its separation
|x_1 - x_2| and its mass ratio q = M_2 / M_1 <= 1.  Series written before sinks
existed have no sinks (zero counts, NaN binary).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cases.runfolder import Run, read_sink_records
from cases.units import AU, M_SUN

__all__ = ["SinkSeries", "sink_series", "sinks_at", "sink_table", "plot_sinks", "has_sinks"]


@dataclass(frozen=True)
class SinkSeries:
    """Sink quantities of one run per series row (cgs; NaN where undefined).

    ``t_tff`` (T,), ``n_sinks`` (T,), ``sink_mass`` (T,) [g], ``separation`` (T,) [cm]
    and ``mass_ratio`` (T,) of the two most massive sinks, ``t_form`` {id: t/t_ff of
    the first row in which the sink exists}.
    """

    t_tff: np.ndarray
    n_sinks: np.ndarray
    sink_mass: np.ndarray
    separation: np.ndarray
    mass_ratio: np.ndarray
    t_form: dict

    @property
    def first_formation(self) -> float:
        """t/t_ff of the first sink (NaN: none formed)."""
        return min(self.t_form.values()) if self.t_form else float("nan")


def sink_series(series) -> SinkSeries:
    """The :class:`SinkSeries` of a series Dataset."""
    t = np.asarray(series["t_tff"].values, dtype=float)
    nt = t.size
    records = read_sink_records(series)
    n = np.array([r[0].size for r in records], dtype=float)
    mass = np.array([r[1].sum() for r in records], dtype=float)
    if "n_sinks" in series:
        n = np.asarray(series["n_sinks"].values, dtype=float)
        mass = np.asarray(series["sink_mass"].values, dtype=float)
    sep = np.full(nt, np.nan)
    q = np.full(nt, np.nan)
    t_form: dict[int, float] = {}
    for i, (ids, m, x, _) in enumerate(records):
        for sid in ids:
            t_form.setdefault(int(sid), float(t[i]))
        if ids.size >= 2:
            a, b = np.argsort(-m, kind="stable")[:2]
            sep[i] = float(np.linalg.norm(x[a] - x[b]))
            q[i] = float(m[b] / m[a])
    return SinkSeries(t, n, mass, sep, q, t_form)


def has_sinks(run: Run) -> bool:
    """True when the run ever had a sink."""
    s = run.series
    return "n_sinks" in s and bool(np.nanmax(s["n_sinks"].values, initial=0) > 0)


def sinks_at(series, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions (S, 3) [cm] and masses (S,) [g] of the sinks at the series row nearest
    to time ``t`` [s] (none: empty arrays)."""
    times = np.asarray(series["t"].values, dtype=float)
    if times.size == 0:
        return np.zeros((0, 3)), np.zeros(0)
    i = int(np.argmin(np.abs(times - t)))
    _, m, x, _ = read_sink_records(series)[i]
    return x, m


def _at(s: SinkSeries, values: np.ndarray, t: float) -> float:
    i = int(np.argmin(np.abs(s.t_tff - t)))
    return float(values[i]) if abs(s.t_tff[i] - t) < 1e-6 + 0.51 * _step(s.t_tff) else np.nan


def _step(t: np.ndarray) -> float:
    return float(np.median(np.diff(t))) if t.size > 1 else 0.0


def sink_table(runs: list[Run], labels: list[str], times: tuple[float, ...] = (1.3, 1.4, 1.5)
               ) -> str:
    """A text table: per run the first formation time, and at each of ``times`` [t_ff]
    the number of sinks, the sink mass [M_sun], the binary's separation [AU] and q."""
    head = f"{'run':28s} {'t_form':>7s}"
    for t in times:
        head += f" | t={t:<5g} {'n':>3s} {'M_sink':>7s} {'a[AU]':>7s} {'q':>5s}"
    lines = ["sinks (the two most massive form the binary; M_sink in M_sun)", head,
             "-" * len(head)]
    for run, label in zip(runs, labels):
        s = sink_series(run.series)
        row = f"{label[:28]:28s} {s.first_formation:7.4f}"
        for t in times:
            n = _at(s, s.n_sinks, t)
            row += (f" | {'':7s} {n:3.0f} {_at(s, s.sink_mass, t) / M_SUN:7.4f} "
                    f"{_at(s, s.separation, t) / AU:7.1f} {_at(s, s.mass_ratio, t):5.3f}"
                    if np.isfinite(n) else f" | {'':7s} {'-':>3s} {'-':>7s} {'-':>7s} {'-':>5s}")
        lines.append(row)
    return "\n".join(lines)


def plot_sinks(runs: list[Run], labels: list[str], path, styles: list[dict] | None = None):
    """Four panels against t/t_ff: number of sinks, total sink mass [M_sun], separation
    [AU] and mass ratio of the two most massive sinks; returns ``path``."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    first = min((sink_series(r.series).first_formation for r in runs), default=np.nan)
    panels = (("n_sinks", "number of sinks", 1.0), ("sink_mass", "sink mass [M_sun]", M_SUN),
              ("separation", "separation [AU]", AU), ("mass_ratio", "mass ratio q", 1.0))
    for k, run in enumerate(runs):
        s = sink_series(run.series)
        style = dict(styles[k]) if styles else {}
        for ax, (name, ylabel, unit) in zip(axes.ravel(), panels):
            ax.plot(s.t_tff, getattr(s, name) / unit, label=labels[k], **style)
            ax.set_ylabel(ylabel)
    for ax in axes[1]:
        ax.set_xlabel("t / t_ff")
    if np.isfinite(first):  # from a little before the first sink on
        axes[0, 0].set_xlim(left=first - 0.05)
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
