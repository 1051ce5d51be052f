"""Whole-run costs from run folders: python tools/run_costs.py RUN_DIR... --out DIR [--at T]

For each run: particles or cells, wall seconds to ``--at`` t_ff (from the series'
``wall_s``; default: the run's end) and to its end, CPU seconds, the CPU share
(CPU / wall: 2.0 is two busy cores), the solver's own time split (status.json
``*_seconds``), peak RSS, and CPU seconds per t_ff.  Fits cost ~ size^p per solver
and writes ``run_costs.txt`` and ``run_costs.png`` to ``--out``.

CPU seconds are the load-robust number on a shared machine: a run that got half
the cores takes twice the wall time but about the same CPU time.
"""

import argparse
from pathlib import Path

import numpy as np
from cost_chart import plot_cost

from cases.derived import grid_cell_count
from cases.runfolder import read_run


def row(path: Path, at: float | None) -> dict:
    """The cost numbers of one run folder."""
    run = read_run(path)
    ds = run.series
    t = ds["t_tff"].values
    wall = ds["wall_s"].values
    st = run.status
    size = run.spec.sph.n_particles if run.solver == "sph" else grid_cell_count(run.spec)
    end_wall = float(wall[-1])
    t_at = min(at, float(t[-1])) if at is not None else float(t[-1])
    wall_at = float(np.interp(t_at, t, wall))
    cpu = st.get("cpu_s")
    split = {k[:-8]: float(v) for k, v in st.items() if k.endswith("_seconds")}
    return {"name": path.name, "solver": run.solver, "size": size, "t_end": float(t[-1]),
            "t_at": t_at, "wall_at": wall_at, "wall_end": end_wall, "cpu": cpu,
            "share": cpu / end_wall if cpu else None, "rss": st.get("peak_rss_mb"),
            "cpu_per_tff": cpu / float(t[-1]) if cpu else None, "split": split,
            "state": st.get("state")}


def table(rows: list[dict]) -> str:
    """The rows as text."""
    def f(v, fmt):
        return "-" if v is None else fmt.format(v)
    lines = [f"{'run':18s} {'size':>9s} {'t':>6s} {'wall@t':>8s} {'t_end':>6s} {'wall':>8s} "
             f"{'cpu s':>8s} {'share':>5s} {'cpu/t_ff':>9s} {'RSS MiB':>8s}  split"]
    for r in rows:
        tot = sum(r["split"].values())
        split = ", ".join(f"{k} {v / tot:.0%}" for k, v in r["split"].items()) if tot else ""
        lines.append(f"{r['name']:18s} {r['size']:9d} {r['t_at']:6.3f} {r['wall_at']:8.1f} "
                     f"{r['t_end']:6.3f} {r['wall_end']:8.1f} {f(r['cpu'], '{:.1f}'):>8s} "
                     f"{f(r['share'], '{:.2f}'):>5s} {f(r['cpu_per_tff'], '{:.1f}'):>9s} "
                     f"{f(r['rss'], '{:.0f}'):>8s}  {split}")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("runs", type=Path, nargs="+")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--at", type=float, default=None, help="time [t_ff] of the wall column")
    args = p.parse_args()
    rows = [row(r, args.at) for r in args.runs]
    args.out.mkdir(parents=True, exist_ok=True)
    points = {solver: [(r["size"], r["cpu_per_tff"]) for r in rows
                       if r["solver"] == solver and r["cpu_per_tff"]] for solver in ("sph", "grid")}
    slopes = plot_cost(points, "CPU seconds per t_ff (whole run)", args.out / "run_costs.png")
    lines = [table(rows)] + [f"{s}: CPU s per t_ff ~ size^{p:.2f}" for s, p in slopes.items()]
    (args.out / "run_costs.txt").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
