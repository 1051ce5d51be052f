"""The reference estimates of a committed convergence study, from its series alone.

    python tools/convergence_reference.py docs/convergence [--set KEY=VALUE ...]

reads ``series/sph-N*.nc`` and ``series/grid-L*.nc`` and ``convergence.nc`` (for the CPU
seconds) of a study folder written by ``sphgrid converge`` (case bb93 unless --case),
and writes what ``sphgrid converge`` writes today from them: the reference table appended
to ``convergence.txt`` (as ``reference.txt``), the estimates merged into
``convergence.nc`` and the chart ``speed_accuracy.png`` (errors against the reference;
the previous chart becomes ``speed_accuracy_self.png`` when it is not there yet).
Fragment counts need snapshots, which the committed studies do not keep: they are
reported as having no estimate.
"""

from __future__ import annotations

import argparse
import re
import shutil
from pathlib import Path

import xarray as xr

from cases.runfolder import Run
from cases.spec import load_case
from compare.reference_study import write_study_references


def series_runs(folder: Path, case: str, overrides: list[str]) -> list[Run]:
    """The study's runs rebuilt from series (no snapshots) with their CPU seconds."""
    with xr.open_dataset(folder / "convergence.nc", engine="h5netcdf") as f:
        table = f.load()
    cpu = dict(zip(table["run"].values.tolist(), table["cpu_s"].values.tolist()))
    runs = []
    for path in sorted((folder / "series").glob("*.nc")):
        m = re.fullmatch(r"(sph)-N(\d+)|(grid)-L(\d+)", path.stem)
        if not m:
            continue
        solver = m.group(1) or m.group(3)
        key = (f"sph.n_particles={m.group(2)}" if solver == "sph"
               else f"grid.levels={m.group(4)}")
        spec = load_case(case, [*overrides, key])
        with xr.open_dataset(path, engine="h5netcdf") as ds:
            series = ds.load()
        res = series.attrs.get("resolution", "")
        label = f"{solver} {res}"
        runs.append(Run(path, spec, {"solver": solver, "resolution": res}, series,
                        {"state": "complete", "cpu_s": cpu.get(label)}, []))
    return runs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("folder", type=Path)
    ap.add_argument("--case", default="bb93")
    ap.add_argument("--set", action="append", default=["grid.mirror_z=true"],
                    help="case overrides of the study (default: grid.mirror_z=true)")
    a = ap.parse_args(argv)
    runs = series_runs(a.folder, a.case, a.set)
    old = a.folder / "speed_accuracy.png"
    if old.exists() and not (a.folder / "speed_accuracy_self.png").exists():
        shutil.move(old, a.folder / "speed_accuracy_self.png")
    text, ds = write_study_references(runs, old)
    (a.folder / "reference.txt").write_text(text + "\n")
    with xr.open_dataset(a.folder / "convergence.nc", engine="h5netcdf") as f:
        table = f.load()
    merged = table[[v for v in table.data_vars if v not in ds]].merge(ds)
    merged.to_netcdf(a.folder / "convergence.nc", engine="h5netcdf")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
