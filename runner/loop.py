"""The run loop every solver uses.

A solver (:class:`cases.solver.Solver`) is driven by :func:`run_simulation`, which
owns output cadence, the series, snapshots, checkpoints, progress lines, the
resolution guard's report and the run status.  Solvers never write series rows
themselves; they only answer the interface.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
from typing import Any, TextIO

from cases.checkpoint import write_checkpoint
from cases.errors import NumericalFailure
from cases.runfolder import RunWriter, ensure_space, storage_error
from cases.solver import Solver, SolverEntry
from cases.spec import CaseSpec

#: Seconds of wall time between progress lines.
PROGRESS_INTERVAL_S = 10.0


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


def output_times(t_end_tff: float, every_tff: float) -> list[float]:
    """Output times in t_ff units from 0 to t_end inclusive."""
    n = int(math.floor(t_end_tff / every_tff + 1e-9))
    times = [k * every_tff for k in range(n + 1)]
    if t_end_tff - times[-1] > 1e-9 * every_tff:
        times.append(t_end_tff)
    return times


class RunInterrupted(Exception):
    """SIGINT or SIGTERM arrived; the driver has written a checkpoint."""

    def __init__(self, signum: int, checkpoint: str | None):
        self.signum = signum
        self.checkpoint = checkpoint
        super().__init__(signal.Signals(signum).name)

    @property
    def exit_status(self) -> int:
        """130 for SIGINT, 143 for SIGTERM (128 + signal number)."""
        return 128 + self.signum


class _SignalFlag:
    """Records SIGINT/SIGTERM instead of dying, so the loop can stop at a step boundary."""

    def __init__(self):
        self.signum: int | None = None
        self._old = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        return self

    def _handle(self, signum, frame):
        self.signum = signum

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            signal.signal(sig, old)
        return False


def check_diagnostics(diag: dict[str, float], t: float, step: int) -> None:
    """Refuse a series row with a NaN, an infinity or a non-positive density or mass."""
    for key in ("rho_max", "rho_cen", "mass"):
        v = diag.get(key)
        if v is None:
            continue
        if not math.isfinite(v):
            raise NumericalFailure(key, "diagnostics", t, step, f"value {v}")
        if v <= 0:
            raise NumericalFailure(key, "diagnostics", t, step, f"non-positive value {v}")


def check_step(solver: Solver, dt_floor: float) -> None:
    """After a step: the solver's own state check and the time-step floor [s]."""
    solver.check_state()
    dt_min = solver.dt_min
    if dt_min < dt_floor:
        raise NumericalFailure("time step", solver.dt_min_where(), solver.t, solver.steps,
                               f"dt = {dt_min:.3e} s is below the floor time.dt_floor = "
                               f"{dt_floor:.3e} s")


def run_simulation(solver: Solver, writer: RunWriter, spec: CaseSpec,
                   until_tff: float | None = None, stream: TextIO | None = sys.stdout,
                   progress_interval: float = PROGRESS_INTERVAL_S,
                   resume: dict[str, Any] | None = None,
                   stop_at_guard: bool = False, entry: SolverEntry | None = None,
                   ) -> dict[str, Any]:
    """Drive ``solver`` to ``until_tff`` (default ``time.t_end``) writing into ``writer``.

    Series rows at every ``output.every`` (the solver's diagnostics plus t, t_tff,
    wall_s and ``guard_ratio``), snapshots at every ``output.snapshot_every`` from
    ``output.snapshot_from`` on and at the end (in t_ff units, quoted), progress
    lines every ``progress_interval`` seconds, and checkpoints every
    ``output.checkpoint_every`` wall-clock minutes and every
    ``output.checkpoint_every_tff``.  ``resume`` is the run-loop part of a checkpoint
    whose solver state has already been restored.  The first step after which the
    solver's resolution guard exceeds 1 is reported (run.log and the stream, with
    ``entry.guard``'s description); with ``stop_at_guard`` the run ends there.  Any
    run ends when rho_max passes ``time.rho_stop`` (when set).  SIGINT/SIGTERM write
    a checkpoint and raise :class:`RunInterrupted`; a :class:`NumericalFailure`
    writes ``failure.hdf5`` (the bad state) and propagates.
    Returns a summary dict (wall_s, steps, updates, t_tff, stopped).
    """
    t_unit = spec.time.t_ff_quoted
    t_end_tff = spec.time.t_end if until_tff is None else until_tff
    outs = output_times(t_end_tff, spec.output.every)
    snap_every = spec.output.snapshot_every
    ck_wall = spec.output.checkpoint_every * 60.0
    ck_tff = spec.output.checkpoint_every_tff
    prog = Progress(stream, solver.t, t_end_tff * t_unit, t_unit, solver.unit,
                    progress_interval)
    wall_before = 0.0
    snap_index, next_snap, ck_index = 0, spec.output.snapshot_from, 0
    first_out = 0
    if resume is not None:
        wall_before = float(resume["wall_s"])
        snap_index = int(resume["snap_index"])
        next_snap = float(resume["next_snap"])
        ck_index = int(resume["checkpoint_index"]) + 1
        first_out = int(resume["next_output"])
    start = time.perf_counter()
    last_ck_wall = start
    next_ck_tff = (math.floor(solver.t / t_unit / ck_tff + 1e-9) + 1) * ck_tff
    # checkpoints written before the guard had its name carry 'rho_crit_passed'
    guard_broken = bool(resume.get("guard_broken", resume.get("rho_crit_passed", False))) \
        if resume else False
    guard = entry.guard if entry is not None else None
    can_ck = solver.supports_checkpoints
    # on several MPI ranks (runner.ranks) the wall-clock and signal decisions are rank 0's,
    # and rank 0 alone writes
    agree = getattr(solver, "agree", None) or (lambda value: value)
    writes = getattr(writer, "writes", True)
    dt_floor = spec.time.dt_floor * t_unit
    rho_stop = spec.time.rho_stop
    if not can_ck:
        writer.log("this solver does not write checkpoints")

    def elapsed() -> float:
        return wall_before + time.perf_counter() - start

    def checkpoint(next_output: int) -> str | None:
        nonlocal ck_index, last_ck_wall
        if not can_ck:
            return None
        driver = {"t": solver.t, "steps": solver.steps, "wall_s": elapsed(),
                  "snap_index": snap_index, "next_snap": next_snap, "next_output": next_output,
                  "checkpoint_index": ck_index, "guard_broken": guard_broken,
                  "case": spec.name}
        state = solver.checkpoint_state()
        if not writes:
            ck_index += 1
            last_ck_wall = time.perf_counter()
            return None
        # the checkpoint holds the series itself: series.nc is rewritten on its own
        # schedule, not at every checkpoint
        path = write_checkpoint(writer.path, ck_index, driver, state,
                                series=writer.series_record())
        writer.log(f"checkpoint {path.name} at t/t_ff = {solver.t / t_unit:.4f}")
        ck_index += 1
        last_ck_wall = time.perf_counter()
        return str(path)

    def say(msg: str) -> None:
        writer.log(msg)
        if stream is not None:
            print(msg, file=stream, flush=True)

    def drain_events() -> None:
        for event in solver.events():
            say(f"{solver.name}: {event}")

    def check_guard() -> bool:
        """Report the first crossing of the resolution guard; True when the run stops."""
        nonlocal guard_broken
        ratio = solver.guard_ratio()
        if guard_broken or not ratio > 1.0:
            return False
        guard_broken = True
        where = solver.guard_where()
        what = (f"{guard.ratio} = {ratio:.3f} > 1" if guard is not None
                else f"resolution guard = {ratio:.3f} > 1")
        say(f"{solver.name}: resolution guard broken at t/t_ff = {solver.t / t_unit:.4f} "
            f"(step {solver.steps}): {what}{'; ' + where if where else ''}"
            + (f": {guard.meaning} ({guard.reference})" if guard is not None else ""))
        return stop_at_guard

    writer.log(f"{'resume' if resume else 'start'} {solver.name} {solver.resolution()} "
               f"at t/t_ff = {solver.t / t_unit:.4f} to t/t_ff = {t_end_tff}")
    stopped = ""
    with _SignalFlag() as flag:
        try:
            for k in range(first_out, len(outs)):
                t_target = outs[k] * t_unit
                while solver.t < t_target * (1 - 1e-12):
                    signum = agree(flag.signum)
                    if signum is not None:
                        path = checkpoint(k)
                        raise RunInterrupted(signum, path)
                    prog.add(solver.step(t_target))
                    check_step(solver, dt_floor)
                    rho_now = solver.rho_max
                    prog.maybe_print(solver.t, solver.steps, rho_now, solver.progress())
                    drain_events()
                    if check_guard():
                        stopped = "stopped at the resolution guard (--stop-at-guard)"
                        break
                    if rho_stop > 0 and rho_now > rho_stop:
                        stopped = f"stopped at rho_max > time.rho_stop = {rho_stop:.3g} g/cm^3"
                        say(f"{solver.name}: rho_max = {rho_now:.3e} passed time.rho_stop at "
                            f"t/t_ff = {solver.t / t_unit:.4f}: the run ends here")
                        break
                diag = solver.diagnostics()
                drain_events()
                check_diagnostics(diag, solver.t, solver.steps)
                row = {"t": solver.t, "t_tff": solver.t / t_unit, "wall_s": elapsed()}
                row.update(diag)
                row["guard_ratio"] = solver.guard_ratio()
                sinks = solver.sinks()
                row["n_sinks"] = sinks.n
                row["sink_mass"] = sinks.total_mass
                if check_guard() and not stopped:
                    stopped = "stopped at the resolution guard (--stop-at-guard)"
                writer.append(row, sinks=sinks)
                t_out = solver.t / t_unit
                if stopped or t_out >= next_snap - 1e-9 or k == len(outs) - 1:
                    attrs = {"index": snap_index, "t": solver.t, "t_tff": t_out}
                    snap = writer.snapshot_path(snap_index)
                    if writes:
                        ensure_space(snap.parent, solver.snapshot_nbytes(), snap.name)
                    try:
                        solver.write_snapshot(snap, attrs)
                    except (OSError, RuntimeError) as exc:
                        snap.unlink(missing_ok=True)
                        raise storage_error(snap, exc) from None
                    snap_index += 1
                    next_snap += snap_every
                    while next_snap <= t_out + 1e-9:
                        next_snap += snap_every
                writer.log(f"t/t_ff={t_out:.4f} rho_max={diag['rho_max']:.4e} "
                           f"rho_cen={diag['rho_cen']:.4e} steps={solver.steps}")
                if stopped:
                    break
                now = time.perf_counter()
                if k < len(outs) - 1 and agree(now - last_ck_wall >= ck_wall
                                                or t_out >= next_ck_tff - 1e-9):
                    checkpoint(k + 1)
                    while next_ck_tff <= t_out + 1e-9:
                        next_ck_tff += ck_tff
        except NumericalFailure as exc:
            bad = writer.path / "failure.hdf5"
            try:
                solver.write_snapshot(bad, {"t": solver.t, "t_tff": solver.t / t_unit,
                                            "failure": str(exc)})
                writer.log(f"diagnostic snapshot of the failed state: {bad}")
            except Exception as snap_exc:  # the state may be too broken to write
                writer.log(f"could not write the diagnostic snapshot: {snap_exc}")
            raise
    prog.maybe_print(solver.t, solver.steps, writer.rows[-1]["rho_max"], solver.progress(),
                     force=True)
    return {"wall_s": elapsed(), "steps": solver.steps, "updates": prog.updates,
            "t_tff": solver.t / t_unit, "stopped": stopped}
