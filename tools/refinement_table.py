"""Two grid run folders against the criteria of the grid's scheme checks (docs/grid.md:
'Time refinement', the extrapolated Poisson guess).

    python tools/refinement_table.py RUN_A RUN_B [--labels A,B]

(default labels: global, subcycle)
(a RUN may also be a series file, e.g. docs/reproduction/series/grid.nc)

Prints the rho_max crossing times of 1e-15, 1e-14, 1e-13 g/cm^3 and rho_cen at 1.0, 1.1,
1.15, 1.2 t_ff of both runs with their differences against the criteria of the grid's
time-refinement check (0.003 t_ff, 3%), mass + outflow and L_z drift to 1.2 t_ff, and
each run's cost as `sphgrid bench run --json` reports it (wall_s from the series, the
time split from status.json).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import xarray as xr

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from compare.align import crossing_time, value_at  # noqa: E402

THRESHOLDS = (1e-15, 1e-14, 1e-13)
TIMES = (1.0, 1.1, 1.15, 1.2)
MAX_SHIFT = 0.003  # t_ff
MAX_REL = 0.03


def load(run: Path):
    """The series of a run folder (or a series file itself, e.g. docs/reproduction/series)."""
    path = run if run.suffix == ".nc" else run / "series.nc"
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        return ds.load()


def drifts(ds, t_end: float = 1.2) -> dict[str, float]:
    """Relative mass (+ outflow) and L_z changes from t = 0 to the last output <= t_end."""
    t = ds["t_tff"].values
    k = int((t <= t_end + 1e-9).nonzero()[0][-1])
    m = ds["mass"].values + (ds["mass_outflow"].values if "mass_outflow" in ds else 0.0)
    lz = ds["l_z"].values
    return {"t_tff": float(t[k]), "mass": float(m[k] / m[0] - 1.0),
            "l_z": float(lz[k] / lz[0] - 1.0)}


def cost(run: Path, ds) -> dict:
    status_path = run / "status.json"
    status = json.loads(status_path.read_text()) if status_path.exists() else {}
    wall = float(ds["wall_s"].values[-1])
    split = {k: v for k, v in status.items() if k.endswith("_seconds")}
    out = {"t_tff": status.get("t_tff"), "wall_s": wall, "setup_s": status.get("setup_s"),
           "cpu_s": status.get("cpu_s"), "steps": status.get("steps"),
           "peak_rss_mb": status.get("peak_rss_mb"), **split}
    if split.get("gravity_seconds") and wall > 0:
        out["gravity_share"] = split["gravity_seconds"] / wall
    return out


def main(argv: list[str]) -> int:
    labels = ("global", "subcycle")
    if "--labels" in argv:
        k = argv.index("--labels")
        labels = tuple(argv[k + 1].split(",")) if k + 1 < len(argv) else ()
        argv = argv[:k] + argv[k + 2:]
    if len(argv) != 2 or len(labels) != 2:
        print(__doc__)
        return 2
    runs = [Path(a) for a in argv]
    a, b = (load(r) for r in runs)
    ok = True
    print(f"{'quantity':28s} {labels[0]:>12s} {labels[1]:>12s} {'difference':>12s}  within")
    for th in THRESHOLDS:
        ta, tb = crossing_time(a, "rho_max", th), crossing_time(b, "rho_max", th)
        if ta is None or tb is None:
            print(f"t(rho_max = {th:.0e}) [t_ff]     {ta!s:>12} {tb!s:>12}")
            continue
        d = tb - ta
        ok &= abs(d) <= MAX_SHIFT
        print(f"t(rho_max = {th:.0e}) [t_ff]   {ta:12.4f} {tb:12.4f} {d:+12.4f}  "
              f"{abs(d) <= MAX_SHIFT}")
    for t in TIMES:
        va, vb = value_at(a, "rho_cen", t), value_at(b, "rho_cen", t)
        if va is None or vb is None:
            continue
        d = vb / va - 1.0
        ok &= abs(d) <= MAX_REL
        print(f"rho_cen({t:.2f}) [g/cm^3]       {va:12.4e} {vb:12.4e} {d:+12.2%}  "
              f"{abs(d) <= MAX_REL}")
    for name, ds in zip(labels, (a, b)):
        print(name, "drift to 1.2 t_ff:", json.dumps(drifts(ds)))
    for name, run, ds in zip(labels, runs, (a, b)):
        print(name, "cost:", json.dumps(cost(run, ds)))
    print("all within the criteria:", bool(ok))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
