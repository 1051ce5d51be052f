"""Running one solver on one case into one run folder (used by ``sphgrid run``)."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from cases.derived import derive, grid_cell_count, grid_memory_bytes, sph_memory_bytes
from cases.driver import run_simulation
from cases.runfolder import RunWriter
from cases.spec import CaseSpec, SpecError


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


def run_case(module, spec: CaseSpec, solver: str, out: Path, *, until: float | None = None,
             force: bool = False, quiet: bool = False, petsc_options: str | None = None,
             stream=None) -> int:
    """Build ``module``'s solver for ``spec`` and run it into ``out``; exit status."""
    stream = stream if stream is not None else (None if quiet else sys.stdout)
    check_fits(spec, solver)
    options = {"petsc_options": petsc_options} if solver == "grid" and petsc_options else {}
    t0 = time.perf_counter()
    sim = module.build_solver(spec, **options)
    setup_s = time.perf_counter() - t0
    attrs = dict(sim.series_attrs())
    writer = RunWriter(out, spec, solver, sim.resolution(), attrs=attrs, force=force)
    writer.log(f"set-up (initial conditions, compilation) {setup_s:.1f} s")
    if stream is not None:
        d = derive(spec)
        print(f"{solver}: case {spec.name}, {sim.resolution()}, to t/t_ff = "
              f"{until if until is not None else spec.time.t_end} -> {out}", file=stream)
        if solver == "sph":
            print(f"{solver}: rho_crit = {d.rho_crit:.3e} g/cm^3 (eq. 7)", file=stream)
    try:
        summary = run_simulation(sim, writer, spec, until_tff=until, stream=stream)
    except Exception as exc:  # a failed run is recorded, then reported
        writer.close("failed", f"{type(exc).__name__}: {exc}")
        print(f"sphgrid: {solver} run failed at t/t_ff = {sim.t / spec.time.t_ff_quoted:.4f}: "
              f"{type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    writer.close("complete", f"wall {summary['wall_s']:.1f} s, {summary['steps']} steps")
    if stream is not None:
        print(f"{solver}: done, t/t_ff = {summary['t_tff']:.4f}, {summary['steps']} steps, "
              f"wall {summary['wall_s']:.1f} s (+ set-up {setup_s:.1f} s) -> {out}", file=stream)
    return 0
