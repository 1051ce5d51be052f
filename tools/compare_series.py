"""Compare every run's series.nc of two study folders variable by variable.

Usage: python tools/compare_series.py OLD_STUDY NEW_STUDY

For each run folder of OLD_STUDY, the run of the same name in NEW_STUDY must have the
same number of rows and every variable of the old series bit for bit (wall_s, the
machine's time, excepted); variables only the new series has are listed.  Used to
check that a change of code leaves results unchanged, e.g. on two
`sphgrid reproduce bb97 --quick` folders made before and after it.  Exit status 0 when
every old variable is identical.
"""

import sys
from pathlib import Path

import numpy as np
import xarray as xr


def compare_run(old: Path, new: Path) -> tuple[str, bool]:
    """One line of report and whether every old variable is bit-identical."""
    with xr.open_dataset(old, engine="h5netcdf") as a, xr.open_dataset(new, engine="h5netcdf") as b:
        if a.sizes["time"] != b.sizes["time"]:
            return f"{a.sizes['time']} vs {b.sizes['time']} rows", False
        same, diff = [], []
        for v in a.data_vars:
            if v == "wall_s":
                continue
            if v not in b:
                diff.append(f"{v} missing")
                continue
            x, y = a[v].values, b[v].values
            if np.array_equal(x, y, equal_nan=True):
                same.append(v)
            else:
                rel = np.nanmax(np.abs(x - y) / np.maximum(np.abs(x), 1e-300))
                diff.append(f"{v} (max rel {rel:.2e})")
        extra = sorted(set(b.data_vars) - set(a.data_vars))
        text = (f"{a.sizes['time']} rows, {len(same)} variables bit-identical"
                + (f"; DIFFERENT: {', '.join(diff)}" if diff else "")
                + (f"; new: {', '.join(extra)}" if extra else ""))
        return text, not diff


def main(old_root: Path, new_root: Path) -> int:
    ok = True
    for old in sorted(old_root.glob("*/series.nc")):
        new = new_root / old.parent.name / "series.nc"
        if not new.exists():
            print(f"{old.parent.name}: missing in {new_root}")
            ok = False
            continue
        text, same = compare_run(old, new)
        print(f"{old.parent.name}: {text}")
        ok &= same
    print("ALL BIT-IDENTICAL" if ok else "DIFFERENCES FOUND")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1]), Path(sys.argv[2])))
