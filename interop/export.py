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
    t_end = spec.time.t_end if until is None else float(until)
    name = name or spec.name
    if fmt == "phantom":
        from .phantom import export_phantom
        return export_phantom(spec, out, t_end, name)
    if fmt == "athena++":
        from .athena import export_athena
        return export_athena(spec, out, t_end, name)
    if fmt in ("gadget-hdf5", "swift"):
        from .gadget import export_particles_hdf5
        return export_particles_hdf5(spec, out, t_end, name, fmt)
    raise PeerFileError(f"unknown export format {fmt!r}; formats: {', '.join(EXPORT_FORMATS)}")
