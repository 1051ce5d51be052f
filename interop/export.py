"""``sphgrid export``: a case's initial conditions in a peer code's input format.

Each format writes its start file(s) and the parameter-file fragment matching
the case (units, EOS, sound speed, softening, box, end time) into one folder,
plus ``README.txt`` saying how to run the peer on it (see docs/peers.md).
"""

from __future__ import annotations

from pathlib import Path

from cases.spec import CaseSpec

from .errors import PeerFileError

#: Formats ``sphgrid export`` writes.
EXPORT_FORMATS = ("phantom", "athena++", "gadget-hdf5", "swift")


def export_case(spec: CaseSpec, fmt: str, out: str | Path, until: float | None = None,
                name: str | None = None) -> list[Path]:
    """Write the case's start files for ``fmt`` into ``out``; returns the files written.

    ``until`` is the end time in t_ff (default ``time.t_end``); ``name`` the peer's
    run name (default the case name).
    """
    out = Path(out)
    if spec.sinks.enabled and fmt != "phantom":
        raise PeerFileError(
            f"export to {fmt} of a case with sinks.enabled: sphgrid maps sink particles to "
            "Phantom only (Athena++ and GADGET-4 have no sink creation in the builds used; "
            "SWIFT's sinks are its GEAR model with other creation criteria); set "
            "sinks.enabled=false to export the gas alone")
    t_end = spec.time.t_end if until is None else float(until)
    name = name or spec.name
    if fmt == "phantom":
        from .phantom import export_phantom
        files = export_phantom(spec, out, t_end, name)
    elif fmt == "athena++":
        from .athena import export_athena
        files = export_athena(spec, out, t_end, name)
    elif fmt in ("gadget-hdf5", "swift"):
        from .gadget import export_particles_hdf5
        files = export_particles_hdf5(spec, out, t_end, name, fmt)
    else:
        raise PeerFileError(
            f"unknown export format {fmt!r}; formats: {', '.join(EXPORT_FORMATS)}")
    readme = out / "README.txt"
    readme.write_text(_readme(spec, fmt, name, t_end, files))
    return files + [readme]


#: How to run each peer on the exported folder, and how to import its output.
RUN = {
    "phantom": ("OMP_NUM_THREADS=2 phantom {name}.in   (build: docs/phantom.md)",
                "sphgrid import phantom {name}_0???? --case {case} --out RUN_DIR"),
    "athena++": ("OMP_NUM_THREADS=2 athena -i athinput.{name}   (build: docs/athena.md)",
                 "sphgrid import athena++ {name}.out2.*.athdf --case {case} --out RUN_DIR"),
    "swift": ("swift --hydro --self-gravity --threads=2 {name}.yml   (build: docs/peers.md)",
              "sphgrid import swift {name}_????.hdf5 --case {case} --out RUN_DIR"),
    "gadget-hdf5": ("mpirun -np 2 Gadget4 {name}.param   (GADGET-4 build: docs/peers.md)",
                    "sphgrid import gadget-hdf5 output/snapshot_*.hdf5 --case {case} "
                    "--out RUN_DIR"),
}


def _readme(spec: CaseSpec, fmt: str, name: str, t_end: float, files: list[Path]) -> str:
    run, imp = (x.format(name=name, case=spec.name) for x in RUN[fmt])
    return (f"sphgrid case {spec.name} exported for {fmt}, to {t_end} t_ff "
            f"(t_ff = {spec.time.t_ff_quoted:g} s)\n"
            f"files: {', '.join(f.name for f in files)}\n"
            f"run:    {run}\n"
            f"import: {imp}   (add the --set options used for the export)\n")
