"""The solver protocol and the run loop every solver uses.

A solver is built from a spec and then driven by :func:`run_simulation`, which
owns output cadence, the series, snapshots, progress lines and the run status.
Solvers never write series rows themselves; they only answer the protocol.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Protocol, TextIO

from .runfolder import RunWriter
from .spec import CaseSpec

#: Seconds of wall time between progress lines.
PROGRESS_INTERVAL_S = 10.0


class Solver(Protocol):
    """What :func:`run_simulation` needs from a solver.

    Attributes: ``name`` ('sph' | 'grid'), ``t`` (current time [s]),
    ``steps`` (steps taken), ``unit`` (what an update counts: 'particles' or 'cells').
    """

    name: str
    t: float
    steps: int
    unit: str

    def resolution(self) -> str:
        """A short label of the resolution, e.g. 'N=10000' or 'levels=2'."""

    def series_attrs(self) -> dict[str, Any]:
        """Extra attributes of series.nc (SPH: rho_crit)."""

    def step(self, t_stop: float) -> int:
        """Advance by one step, never beyond ``t_stop`` [s]; return element updates."""

    def diagnostics(self) -> dict[str, float]:
        """Current values of every series variable except t, t_tff and wall_s (cgs)."""

    def write_snapshot(self, path, attrs: dict[str, Any]) -> None:
        """Write an HDF5 snapshot of the current state to ``path``."""

    def progress(self) -> dict[str, Any]:
        """Extra fields for the progress line (may be empty)."""


def _fmt_duration(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    if s < 90:
        return f"{s:.0f}s"
    if s < 5400:
        return f"{s / 60:.1f}m"
    return f"{s / 3600:.1f}h"


class Progress:
    """Progress lines: t/t_ff, rho_max, steps, updates per second, ETA."""

    def __init__(self, stream: TextIO | None, t0: float, t_end: float, t_unit: float,
                 unit: str, interval: float = PROGRESS_INTERVAL_S):
        self.stream = stream
        self.t0, self.t_end, self.t_unit = t0, t_end, t_unit
        self.unit = unit
        self.interval = interval
        self.start = time.perf_counter()
        self.last = -math.inf
        self.updates = 0
        self.window: list[tuple[float, float]] = []

    def add(self, updates: int) -> None:
        """Count element updates."""
        self.updates += updates

    def maybe_print(self, t: float, steps: int, rho_max: float | None,
                    extra: dict[str, Any], force: bool = False) -> None:
        """Print a line when the interval has passed (or ``force``)."""
        now = time.perf_counter()
        if self.stream is None or (not force and now - self.last < self.interval):
            return
        self.last = now
        wall = now - self.start
        self.window.append((wall, t))
        self.window = self.window[-6:]
        w0, s0 = self.window[0]
        rate = (t - s0) / (wall - w0) if wall > w0 and t > s0 else (
            (t - self.t0) / wall if wall > 0 and t > self.t0 else 0.0)
        eta = (self.t_end - t) / rate if rate > 0 else math.inf
        ups = self.updates / wall if wall > 0 else 0.0
        parts = [f"t/t_ff={t / self.t_unit:.4f}",
                 f"rho_max={rho_max:.3e}" if rho_max is not None else "",
                 f"steps={steps}", f"{ups:.3g} {self.unit}/s",
                 f"wall={_fmt_duration(wall)}", f"ETA={_fmt_duration(eta)}"]
        parts += [f"{k}={v}" for k, v in extra.items()]
        print("  ".join(p for p in parts if p), file=self.stream, flush=True)


def output_times(spec: CaseSpec, t_end_tff: float, every_tff: float) -> list[float]:
    """Output times in t_ff units from 0 to t_end inclusive."""
    n = int(math.floor(t_end_tff / every_tff + 1e-9))
    times = [k * every_tff for k in range(n + 1)]
    if t_end_tff - times[-1] > 1e-9 * every_tff:
        times.append(t_end_tff)
    return times


def run_simulation(solver: Solver, writer: RunWriter, spec: CaseSpec,
                   until_tff: float | None = None, stream: TextIO | None = sys.stdout,
                   progress_interval: float = PROGRESS_INTERVAL_S) -> dict[str, Any]:
    """Drive ``solver`` to ``until_tff`` (default ``time.t_end``) writing into ``writer``.

    Series rows at every ``output.every``, snapshots at every ``output.snapshot_every``
    (in t_ff units, quoted), progress lines every ``progress_interval`` seconds.
    Returns a summary dict (wall_s, steps, updates, t_tff).
    """
    t_unit = spec.time.t_ff_quoted
    t_end_tff = spec.time.t_end if until_tff is None else until_tff
    outs = output_times(spec, t_end_tff, spec.output.every)
    snap_every = spec.output.snapshot_every
    prog = Progress(stream, solver.t, t_end_tff * t_unit, t_unit, solver.unit,
                    progress_interval)
    start = time.perf_counter()
    snap_index = 0
    next_snap = 0.0
    writer.log(f"start {solver.name} {solver.resolution()} to t/t_ff = {t_end_tff}")
    for t_out in outs:
        t_target = t_out * t_unit
        while solver.t < t_target * (1 - 1e-12):
            prog.add(solver.step(t_target))
            diag_rho = getattr(solver, "rho_max", None)
            prog.maybe_print(solver.t, solver.steps, diag_rho, solver.progress())
        diag = solver.diagnostics()
        row = {"t": solver.t, "t_tff": solver.t / t_unit, "wall_s": time.perf_counter() - start}
        row.update(diag)
        writer.append(row)
        if t_out >= next_snap - 1e-9 or t_out == outs[-1]:
            attrs = {"index": snap_index, "t": solver.t, "t_tff": solver.t / t_unit}
            solver.write_snapshot(writer.snapshot_path(snap_index), attrs)
            snap_index += 1
            next_snap += snap_every
            while next_snap <= t_out + 1e-9:
                next_snap += snap_every
        writer.log(f"t/t_ff={solver.t / t_unit:.4f} rho_max={diag['rho_max']:.4e} "
                   f"rho_cen={diag['rho_cen']:.4e} steps={solver.steps}")
    prog.maybe_print(solver.t, solver.steps, writer.rows[-1]["rho_max"], solver.progress(),
                     force=True)
    wall = time.perf_counter() - start
    return {"wall_s": wall, "steps": solver.steps, "updates": prog.updates,
            "t_tff": solver.t / t_unit}
