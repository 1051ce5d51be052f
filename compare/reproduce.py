"""``sphgrid reproduce bb97``: run what each figure of Bate & Burkert (1997) needs,
draw the figures and measure the paper's claims.

The output folder holds one run folder per run (:mod:`compare.bb97`), and
``figures/`` (PNG), ``series/`` (each run's series.nc), ``claims.md`` and
``claims.json`` (:mod:`compare.claims`) and ``manifest.json`` (the command,
the commit, which runs each figure used and their wall times).  Complete runs are
skipped and interrupted ones resume, so the command can be repeated until done.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

from cases.runfolder import Run, read_run
from runner.study import Job, run_study

from .bb97 import FIGURES, RunDef, runs_for
from .claims import all_claims, claims_markdown
from .plots import plot_fig5, plot_rho_max, plot_slices

#: Panels per row of the single-run slice figures (the paper's 2 x 3).
SLICE_COLUMNS = 3


def _git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def select_figures(only: str | None) -> list[str]:
    """Figure keys from ``--only`` ("fig5,fig3" or "5,3"); all of them when None."""
    if not only:
        return list(FIGURES)
    keys = []
    for item in only.split(","):
        key = item.strip().lower()
        key = key if key.startswith("fig") else f"fig{key}"
        if key not in FIGURES:
            raise ValueError(f"--only: unknown figure '{item.strip()}' (known: "
                             f"{', '.join(FIGURES)})")
        keys.append(key)
    return keys


def jobs_for(defs: list[RunDef], out: Path) -> list[Job]:
    """One study job per run definition, in ``out/<name>``."""
    return [Job(d.solver, d.name, d.overrides, out / d.name, case=d.case) for d in defs]


def load_runs(defs: list[RunDef], out: Path) -> dict[str, Run]:
    """The runs that have a series, by name."""
    runs = {}
    for d in defs:
        if (out / d.name / "series.nc").exists():
            runs[d.name] = read_run(out / d.name)
    return runs


def draw(figures: list[str], defs: dict[str, RunDef], runs: dict[str, Run], out: Path,
         stream=None) -> tuple[dict[str, str], dict | None]:
    """Draw every figure whose runs exist; returns {figure: png} and the Fig. 1 ratios."""
    figdir = out / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    made: dict[str, str] = {}
    ratios = None
    for key in figures:
        fig = FIGURES[key]
        if key == "fig1":
            from .scene_fig1 import fig1

            res = fig1(figdir)
            ratios = res["ratios"]
            made[key] = res["png"]
            continue
        have = [n for n in fig.runs if n in runs]
        missing = [n for n in fig.runs if n not in runs]
        if missing:
            print(f"reproduce: {key}: no series yet for {', '.join(missing)}", file=stream)
        if not have:
            continue
        rr = [runs[n] for n in have]
        labels = [defs[n].label for n in have]
        png = figdir / f"{key}.png"
        title = f"Fig. {key[3:]}: {fig.title}"
        if key == "fig2":
            plot_rho_max(rr, png, labels=labels, title=title)
        elif key == "fig5":
            plot_fig5(rr, png, title=title, labels=labels)
        else:
            plot_slices(rr, list(fig.times), png, labels=labels, title=title,
                        half_width=fig.half_width * rr[0].spec.cloud.radius,
                        wrap=SLICE_COLUMNS if len(rr) == 1 else None)
        made[key] = str(png)
        print(f"reproduce: {key}: {png}", file=stream)
    return made, ratios


def reproduce(figures: list[str], quick: bool, workers: int, out: Path,
              stream=None, command: str = "", executor=None) -> int:
    """Run, draw and measure; 0 when every needed run completed."""
    stream = stream if stream is not None else sys.stdout
    t0 = time.perf_counter()
    defs = runs_for(figures, quick)
    out.mkdir(parents=True, exist_ok=True)
    jobs = jobs_for(defs, out)
    for d in defs:
        print(f"reproduce: {d.name:18s} {d.case} {d.solver} {' '.join(d.overrides)}",
              file=stream)
    results = run_study(defs[0].case if defs else "bb93", jobs, None, workers, stream,
                        tag="reproduce", executor=executor) if jobs else {}
    runs = load_runs(defs, out)
    series = out / "series"
    series.mkdir(exist_ok=True)
    for name in runs:
        shutil.copyfile(out / name / "series.nc", series / f"{name}.nc")
    by_name = {d.name: d for d in defs}
    made, ratios = draw(figures, by_name, runs, out, stream)
    wanted = {k[3:] for k in figures}
    claims = [c for c in all_claims(runs, ratios)
              if wanted & {f.strip() for f in c.figure.split(",")}]
    (out / "claims.md").write_text(claims_markdown(claims) + "\n")
    (out / "claims.json").write_text(json.dumps([c.to_dict() for c in claims], indent=1))
    manifest = {
        "command": command, "commit": _git_commit(), "quick": quick,
        "figures": {k: {"png": made.get(k), "runs": list(FIGURES[k].runs)} for k in figures},
        "runs": {n: {"case": d.case, "solver": d.solver, "overrides": list(d.overrides),
                     "complete": n in runs and runs[n].complete,
                     "commit": runs[n].meta.get("git_commit") if n in runs else None,
                     "wall_s": runs[n].wall_seconds if n in runs else None}
                 for n, d in by_name.items()},
        "wall_s": time.perf_counter() - t0,
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    n_agree = sum(c.verdict == "agree" for c in claims)
    print(f"\n{claims_markdown(claims)}\n\nreproduce: {n_agree} of {len(claims)} claims agree; "
          f"figures in {out / 'figures'}, claims in {out / 'claims.md'}", file=stream)
    failed = [k for k, code in results.items() if code != 0]
    if failed:
        print(f"reproduce: runs that did not complete: {', '.join(failed)}", file=stream)
    return 0 if not failed else 1
