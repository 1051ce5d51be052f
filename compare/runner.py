"""Running one solver on one case into one run folder (used by ``sphgrid run``)."""

from __future__ import annotations

import resource
import sys
import time
from pathlib import Path

from cases.checkpoint import CheckpointError, newest_valid_checkpoint
from cases.derived import derive, grid_cell_count, grid_memory_bytes, sph_memory_bytes
from cases.driver import NumericalFailure, RunInterrupted, run_simulation
from cases.runfolder import RunFolderError, RunWriter, folder_holds_run
from cases.spec import CaseSpec, SpecError

EXIT_FAILED = 1


def memory_estimate(spec: CaseSpec, solver: str) -> int:
    """Estimated peak memory [bytes] of a run of ``solver`` on ``spec``."""
    if solver == "sph":
        return sph_memory_bytes(spec.sph.n_particles, spec.sph.n_neigh)
    return grid_memory_bytes(grid_cell_count(spec))


def check_fits(spec: CaseSpec, solver: str) -> None:
    """Refuse a resolution whose memory estimate exceeds the machine's memory."""
    import psutil

    need = memory_estimate(spec, solver)
    have = psutil.virtual_memory().total
    if need > have:
        what = (f"sph.n_particles = {spec.sph.n_particles}" if solver == "sph"
                else f"grid.levels = {spec.grid.levels}, grid.base_cells = {spec.grid.base_cells}")
        raise SpecError(f"{what}: needs ~{need / 2**30:.1f} GiB, more than this machine's "
                        f"{have / 2**30:.1f} GiB")


def _open_run(module, spec, solver, out, force, resume, options):
    """Build the solver and its writer, from scratch or from the newest checkpoint."""
    sim = module.build_solver(spec, **options)
    if resume and folder_holds_run(out):
        found = newest_valid_checkpoint(out)
        if found is None:
            raise RunFolderError(f"{out} holds no valid checkpoint to resume from; use "
                                 "--force to start it again")
        path, driver, state = found
        if not hasattr(sim, "restore_state"):
            raise RunFolderError(f"the {solver} solver cannot resume from checkpoints")
        writer = RunWriter.resume(out, spec, driver["t"], int(driver["snap_index"]))
        sim.restore_state(state)
        writer.log(f"resumed from {path.name} at t/t_ff = "
                   f"{driver['t'] / spec.time.t_ff_quoted:.4f}")
        return sim, writer, driver
    writer = RunWriter(out, spec, solver, sim.resolution(), attrs=dict(sim.series_attrs()),
                       force=force)
    return sim, writer, None


def run_case(module, spec: CaseSpec, solver: str, out: Path, *, until: float | None = None,
             force: bool = False, quiet: bool = False, petsc_options: str | None = None,
             resume: bool = False, stop_at_rho_crit: bool = False, stream=None) -> int:
    """Build ``module``'s solver for ``spec`` and run it into ``out``; exit status.

    0: complete; 1: failed (numerical failure, storage fault); 130/143: interrupted
    by SIGINT/SIGTERM after writing a checkpoint.
    """
    stream = stream if stream is not None else (None if quiet else sys.stdout)
    check_fits(spec, solver)
    if not resume and not force and folder_holds_run(Path(out)):
        raise RunFolderError(f"{out} already holds a run; use --force to overwrite it or "
                             "--resume to continue it")
    options = {"petsc_options": petsc_options} if solver == "grid" and petsc_options else {}
    t0 = time.perf_counter()
    try:
        sim, writer, driver = _open_run(module, spec, solver, Path(out), force, resume, options)
    except NumericalFailure as exc:  # the initial state cannot be set up (e.g. gravity)
        print(f"sphgrid: {solver} run failed before its first step: {exc}", file=sys.stderr)
        return EXIT_FAILED
    setup_s = time.perf_counter() - t0
    writer.log(f"set-up (initial conditions, compilation) {setup_s:.1f} s")
    if hasattr(sim, "attach_log"):
        sim.attach_log(writer.log)
    if stream is not None:
        print(f"{solver}: case {spec.name}, {sim.resolution()}, "
              f"{'resuming at t/t_ff = %.4f, ' % (sim.t / spec.time.t_ff_quoted) if driver else ''}"
              f"to t/t_ff = {until if until is not None else spec.time.t_end} -> {out}",
              file=stream)
        if solver == "sph":
            print(f"{solver}: rho_crit = {derive(spec).rho_crit:.3e} g/cm^3 (eq. 7)",
                  file=stream)
    t_tff = spec.time.t_ff_quoted
    usage0 = resource.getrusage(resource.RUSAGE_SELF)
    timing0 = dict(getattr(sim, "timing", {}))  # the set-up's share is not the run's

    def cost() -> dict:
        u = resource.getrusage(resource.RUSAGE_SELF)
        cpu = (u.ru_utime - usage0.ru_utime) + (u.ru_stime - usage0.ru_stime)
        prev = writer.previous_status
        out = {"cpu_s": cpu + float(prev.get("cpu_s", 0.0)),
               "peak_rss_mb": max(u.ru_maxrss / 1024.0, float(prev.get("peak_rss_mb", 0.0))),
               "setup_s": setup_s}
        # the solver's own split of its step time, summed over resumed parts
        for k, v in getattr(sim, "timing", {}).items():
            out[k] = float(v) - float(timing0.get(k, 0.0)) + float(prev.get(k, 0.0))
        return out

    try:
        summary = run_simulation(sim, writer, spec, until_tff=until, stream=stream,
                                 resume=driver, stop_at_rho_crit=stop_at_rho_crit)
    except RunInterrupted as exc:
        where = f"checkpoint {Path(exc.checkpoint).name}" if exc.checkpoint else "no checkpoint"
        writer.close("interrupted", f"{exc} at t/t_ff = {sim.t / t_tff:.4f}, {where}", cost())
        print(f"sphgrid: {solver} run interrupted by {exc} at t/t_ff = {sim.t / t_tff:.4f}; "
              f"{where} written; continue with the same command and --resume", file=sys.stderr)
        return exc.exit_status
    except NumericalFailure as exc:
        writer.close("failed", str(exc), cost())
        print(f"sphgrid: {solver} run failed: {exc} (t/t_ff = {exc.t / t_tff:.4f}); state "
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
        print(f"sphgrid: {solver} run stopped: {msg}; the last checkpoint is kept",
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
        print(f"{solver}: done, t/t_ff = {summary['t_tff']:.4f}, {summary['steps']} steps, "
              f"wall {summary['wall_s']:.1f} s (+ set-up {setup_s:.1f} s)"
              f"{', ' + summary['stopped'] if summary['stopped'] else ''} -> {out}", file=stream)
    return 0
