"""The claims of a reproduction recomputed from its committed series (no snapshots).

``python -m compare.recompute docs/reproduction [--quick] [--out FILE]`` reads
``series/NAME.nc`` and ``fig1.nc`` of a results folder written by
``sphgrid reproduce bb97``, rebuilds each run's spec from its definition in
:mod:`compare.bb97`, and writes the claims table (Markdown) to ``--out`` (default
stdout).  Claims that need snapshots (fragment counts, the rho_crit regions) are
"not run": only a run folder with its snapshots can measure them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cases.runfolder import Run
from cases.spec import load_case

from .bb97 import FULL, QUICK
from .claims import Claim, all_claims, claims_markdown


def series_runs(series_dir: Path, quick: bool = False) -> dict[str, Run]:
    """Runs (without snapshots) from ``series_dir/NAME.nc``, by name."""
    import xarray as xr

    table = QUICK if quick else FULL
    runs = {}
    for name, d in table.items():
        path = series_dir / f"{name}.nc"
        if not path.exists():
            continue
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            series = ds.load()
        spec = load_case(d.case, list(d.overrides))
        meta = {"solver": d.solver, "case": d.case,
                "resolution": series.attrs.get("resolution", "")}
        runs[name] = Run(path.parent, spec, meta, series, {"state": "complete"}, [])
    return runs


def fig1_ratios(path: Path) -> dict | None:
    """The Fig. 1 ratios of a committed ``fig1.nc``, None without one."""
    if not path.exists():
        return None
    import xarray as xr

    from .scene_fig1 import key_ratios

    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return key_ratios(ds.load())


def recompute(folder: Path, quick: bool = False) -> list[Claim]:
    """Every claim of the register measured on a results folder's series."""
    return all_claims(series_runs(folder / "series", quick), fig1_ratios(folder / "fig1.nc"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m compare.recompute", description=__doc__)
    ap.add_argument("folder", type=Path)
    ap.add_argument("--quick", action="store_true", help="the runs are the quick set")
    ap.add_argument("--out", type=Path)
    a = ap.parse_args(argv)
    text = claims_markdown(recompute(a.folder, a.quick)) + "\n"
    if a.out:
        a.out.write_text(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
