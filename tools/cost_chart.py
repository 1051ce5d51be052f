"""Cost against resolution from a convergence study: python tools/cost_chart.py STUDY.nc OUT_DIR

Reads convergence.nc (``sphgrid converge``), fits cost per t_ff ~ N^p (SPH) and
~ cells^p (grid), and writes cost.png and cost.txt to OUT_DIR.  Options of the study
(e.g. mirror symmetry) are given with --set as for the study itself.
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from cases.derived import grid_cell_count  # noqa: E402
from cases.spec import load_case  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("study", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--case", default="bb93")
    p.add_argument("--set", dest="overrides", action="append", default=[])
    args = p.parse_args()
    ds = xr.open_dataset(args.study, engine="h5netcdf").load()
    spec = load_case(args.case, args.overrides)
    rows = []
    for i, run in enumerate(ds["run"].values):
        solver = str(ds["solver"].values[i])
        res = int(ds["resolution"].values[i])
        size = res if solver == "sph" else grid_cell_count(spec.replace(**{"grid.levels": res}))
        per_tff = float(ds["cpu_s"].values[i]) / float(ds["t_reached"].values[i])
        rss = float(ds["peak_rss_mb"].values[i])
        rows.append((solver, str(run), size, per_tff, rss))
    args.out.mkdir(parents=True, exist_ok=True)
    points = {s: [(r[2], r[3]) for r in rows if r[0] == s] for s in ("sph", "grid")}
    slopes = plot_cost(points, "CPU seconds per t_ff (to 1.2 t_ff)", args.out / "cost.png")
    lines = [f"{'run':24s} {'size':>9s} {'cpu s / t_ff':>12s} {'peak RSS MiB':>12s} "
             f"{'bytes / element':>15s}"]
    for solver in ("sph", "grid"):
        if solver not in slopes:
            continue
        for r in (r for r in rows if r[0] == solver):
            lines.append(f"{r[1]:24s} {r[2]:9d} {r[3]:12.1f} {r[4]:12.0f} "
                         f"{r[4] * 2**20 / r[2]:15.0f}")
        lines.append(f"{'':24s} fitted exponent {slopes[solver]:.2f}")
    (args.out / "cost.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


def plot_cost(points: dict[str, list[tuple[float, float]]], ylabel: str, out: Path
              ) -> dict[str, float]:
    """Log-log cost against size, one line per solver ('sph', 'grid'), with the fitted
    exponent of cost ~ size^p in the legend (for two points or more); writes ``out``
    and returns {solver: p} for the solvers that have an exponent."""
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    slopes = {}
    for solver, marker, label in (("sph", "o", "SPH: particles"), ("grid", "s", "grid: cells")):
        pts = sorted(points.get(solver, []))
        if not pts:
            continue
        x = np.array([p[0] for p in pts], dtype=float)
        y = np.array([p[1] for p in pts], dtype=float)
        if len(pts) >= 2:
            slopes[solver] = float(np.polyfit(np.log(x), np.log(y), 1)[0])
            label += f" (slope {slopes[solver]:.2f})"
        ax.loglog(x, y, marker + "-", label=label)
    ax.set_xlabel("particles or cells")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=140)
    plt.close(fig)
    return slopes


if __name__ == "__main__":
    main()
