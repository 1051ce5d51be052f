"""Running one method on one case into one run folder: the memory check, building the
solver, opening (or resuming) its run folder, the run loop and the run's status."""

from __future__ import annotations

import resource
import sys
import time
from pathlib import Path

from cases.checkpoint import CheckpointError, newest_valid_checkpoint, read_checkpoint_series
from cases.errors import NumericalFailure, UserError
from cases.runfolder import RunFolderError, RunWriter, folder_holds_run
from cases.solver import SolverEntry
from cases.spec import CaseSpec

from .loop import RunInterrupted, run_simulation
from .ranks import NullWriter, abort_on_error, barrier, rank_and_size

EXIT_FAILED = 1


def check_fits(spec: CaseSpec, entry: SolverEntry) -> None:
    """Refuse a resolution whose memory estimate exceeds the machine's memory."""
    import psutil

    need = entry.memory_bytes(spec)
    have = psutil.virtual_memory().total
    if need > have:
        raise UserError(f"{entry.resolution_text(spec)}: needs ~{need / 2**30:.1f} GiB, more "
                        f"than this machine's {have / 2**30:.1f} GiB")


def check_options(entry: SolverEntry, options: dict) -> dict:
    """The build options ``entry`` accepts, without the unset ones; a user error for a
    set option the method does not take."""
    known = {o.name for o in entry.options}
    out = {}
    for k, v in options.items():
        if v is None:
            continue
        if k not in known:
            raise UserError(f"the {entry.name} solver takes no option {k}")
        out[k] = v
    return out


def _series_attrs(sim, entry: SolverEntry) -> dict:
    """series.nc attributes: the solver's own and what its resolution guard measures."""
    attrs = dict(sim.series_attrs())
    if entry.guard is not None:
        attrs["guard"] = entry.guard.ratio
        attrs["guard_reference"] = entry.guard.reference
    return attrs


def _open_run(entry, spec, out, force, resume, options):
    """Build the solver and its writer, from scratch or from the newest checkpoint.

    On several MPI ranks every rank builds the solver (and restores its checkpoint);
    rank 0 alone writes the folder (:mod:`runner.ranks`)."""
    sim = entry.build(spec, **options)
    rank, size = rank_and_size()
    if size > 1 and not getattr(sim, "supports_ranks", False):
        raise UserError(f"the {entry.name} solver runs on one MPI rank (it uses the "
                        f"node's cores as threads); start it without mpiexec")
    if resume and folder_holds_run(out):
        found = newest_valid_checkpoint(out)
        if found is None:
            raise RunFolderError(f"{out} holds no valid checkpoint to resume from; use "
                                 "--force to start it again")
        path, driver, state = found
        if not sim.supports_checkpoints:
            raise RunFolderError(f"the {entry.name} solver cannot resume from checkpoints")
        barrier()  # every rank has read the checkpoint before rank 0 opens the folder
        writer = (RunWriter.resume(out, spec, driver["t"], int(driver["snap_index"]),
                                   record=read_checkpoint_series(path))
                  if rank == 0 else NullWriter(out))
        sim.restore_state(state)
        writer.log(f"resumed from {path.name} at t/t_ff = "
                   f"{driver['t'] / spec.time.t_ff_quoted:.4f}")
        return sim, writer, driver
    if rank != 0:
        return sim, NullWriter(out, _series_attrs(sim, entry)), None
    writer = RunWriter(out, spec, entry.name, sim.resolution(), attrs=_series_attrs(sim, entry),
                       force=force)
    return sim, writer, None


def run_case(entry: SolverEntry, spec: CaseSpec, out: Path, *, until: float | None = None,
             force: bool = False, quiet: bool = False, options: dict | None = None,
             resume: bool = False, stop_at_guard: bool = False, stream=None) -> int:
    """Build ``entry``'s solver for ``spec`` and run it into ``out``; exit status.

    ``options`` are keywords of ``entry.build`` (``entry.options``; None values are
    dropped).  0: complete; 1: failed (numerical failure, storage fault); 130/143:
    interrupted by SIGINT/SIGTERM after writing a checkpoint.
    """
    name = entry.name
    stream = stream if stream is not None else (None if quiet else sys.stdout)
    if rank_and_size()[0] != 0:
        stream = None  # rank 0 prints the progress
    check_fits(spec, entry)
    options = check_options(entry, options or {})
    if not resume and not force and folder_holds_run(Path(out)):
        raise RunFolderError(f"{out} already holds a run; use --force to overwrite it or "
                             "--resume to continue it")
    barrier()  # every rank has looked at the folder before rank 0 creates it
    t0 = time.perf_counter()
    try:
        sim, writer, driver = _open_run(entry, spec, Path(out), force, resume, options)
    except NumericalFailure as exc:  # the initial state cannot be set up (e.g. gravity)
        print(f"sphgrid: {name} run failed before its first step: {exc}", file=sys.stderr)
        return EXIT_FAILED
    setup_s = time.perf_counter() - t0
    writer.log(f"set-up (initial conditions, compilation) {setup_s:.1f} s")
    sim.attach_log(writer.log)
    if stream is not None:
        print(f"{name}: case {spec.name}, {sim.resolution()}, "
              f"{'resuming at t/t_ff = %.4f, ' % (sim.t / spec.time.t_ff_quoted) if driver else ''}"
              f"to t/t_ff = {until if until is not None else spec.time.t_end} -> {out}",
              file=stream)
        if entry.guard is not None:
            print(f"{name}: resolution guard {entry.guard.ratio} <= 1, "
                  f"{entry.guard.limit_text(writer.attrs, spec)}", file=stream)
    t_tff = spec.time.t_ff_quoted
    usage0 = resource.getrusage(resource.RUSAGE_SELF)
    timing0 = dict(sim.timing)  # the set-up's share is not the run's

    def cost() -> dict:
        u = resource.getrusage(resource.RUSAGE_SELF)
        cpu = (u.ru_utime - usage0.ru_utime) + (u.ru_stime - usage0.ru_stime)
        prev = writer.previous_status
        out = {"cpu_s": cpu + float(prev.get("cpu_s", 0.0)),
               "peak_rss_mb": max(u.ru_maxrss / 1024.0, float(prev.get("peak_rss_mb", 0.0))),
               "setup_s": setup_s}
        # the solver's own split of its step time, summed over resumed parts
        for k, v in sim.timing.items():
            out[k] = float(v) - float(timing0.get(k, 0.0)) + float(prev.get(k, 0.0))
        return out

    try:
        with abort_on_error((RunInterrupted, NumericalFailure, CheckpointError, OSError)):
            summary = run_simulation(sim, writer, spec, until_tff=until, stream=stream,
                                     resume=driver, stop_at_guard=stop_at_guard, entry=entry)
    except RunInterrupted as exc:
        where = f"checkpoint {Path(exc.checkpoint).name}" if exc.checkpoint else "no checkpoint"
        writer.close("interrupted", f"{exc} at t/t_ff = {sim.t / t_tff:.4f}, {where}", cost())
        print(f"sphgrid: {name} run interrupted by {exc} at t/t_ff = {sim.t / t_tff:.4f}; "
              f"{where} written; continue with the same command and --resume", file=sys.stderr)
        return exc.exit_status
    except NumericalFailure as exc:
        writer.close("failed", str(exc), cost())
        print(f"sphgrid: {name} run failed: {exc} (t/t_ff = {exc.t / t_tff:.4f}); state "
              f"written to {writer.path / 'failure.hdf5'}; the last good checkpoint is kept",
              file=sys.stderr)
        return EXIT_FAILED
    except (CheckpointError, OSError) as exc:
        msg = str(exc) if isinstance(exc, CheckpointError) else (
            f"cannot write to {out}: {exc.strerror or exc}")
        try:
            writer.close("failed", msg)
        except OSError:
            pass
        print(f"sphgrid: {name} run stopped: {msg}; the last checkpoint is kept",
              file=sys.stderr)
        return EXIT_FAILED
    note = summary["stopped"] or f"wall {summary['wall_s']:.1f} s, {summary['steps']} steps"
    final = cost()
    split = {k: v for k, v in final.items() if k.endswith("_seconds")}
    if split:
        writer.log("time split: " + ", ".join(f"{k[:-8]} {v:.1f} s" for k, v in split.items()))
    writer.close("complete", note, {**final, "steps": summary["steps"],
                                    "updates": summary["updates"]})
    if stream is not None:
        print(f"{name}: done, t/t_ff = {summary['t_tff']:.4f}, {summary['steps']} steps, "
              f"wall {summary['wall_s']:.1f} s (+ set-up {setup_s:.1f} s)"
              f"{', ' + summary['stopped'] if summary['stopped'] else ''} -> {out}", file=stream)
    return 0
