"""Side by side: sphgrid's SPH solver and Phantom on the exported bb93 case, same session.

For each particle number N (with its end time) the script

1. exports bb93 for Phantom (``sphgrid export bb93 --format phantom``; a dump at t = 0 and
   a ``.in`` file with the case's N, hfact for ``sph.n_neigh``, alpha, beta, Courant and
   force factors, tree opening angle and one full dump every ``output.snapshot_every``);
2. runs Phantom on it (``OMP_NUM_THREADS`` threads) and sphgrid on the same case
   (``sphgrid run bb93 --solver sph``, ``NUMBA_NUM_THREADS`` threads), one after the other;
3. reports for both the wall and CPU time of the whole process (children's rusage),
   the steps, the particle updates (sphgrid: its count; Phantom: the sum of the
   particles each step moved, which it logs for every step at ``iverbose = 1``, set
   here), the wall time per update, the ratio sphgrid / Phantom and rho_max at 1.0,
   1.1 and 1.2 t_ff
   (Phantom: ``m (hfact / h_min)^3`` from its dumps; sphgrid: ``series.nc``), with the
   load average before and after each run.

Both codes run with h_min = 0 (Phantom has none). sphgrid's steps are its ``step()``
calls (top-level steps and output stops) and its substeps; Phantom's are its
``timesteps`` ("Since code start"), which count its smallest steps.

Usage (from the repository, with Phantom built as in its BUILD.md)::

    python tools/bench_phantom.py --phantom /work/peers/phantom/src/bin/phantom \\
        --n 10000:1.30 --n 30000:1.28 --n 100000:1.26 --out runs/bench_phantom

``--sphgrid-set LABEL:KEY=VALUE`` (repeatable) gives the labelled run one more case
setting, e.g. ``--sphgrid-cmd "phantom-courant=sphgrid" --sphgrid-set
"phantom-courant:sph.courant=0.66"`` for sphgrid at Phantom's Courant step in
subsonic flow (sphgrid's signal speed is ``c + 1.2 (alpha c + beta mu)``, 2.2 c at
rest; Phantom's is ``c`` there, docs/performance.md).

``--sphgrid-cmd LABEL=CMD`` (repeatable) replaces the ``sphgrid`` command, e.g. to time two
checkouts after the same Phantom run: ``--sphgrid-cmd "after=sphgrid" --sphgrid-cmd
"before=env PYTHONPATH=/other python -m compare.cli"``; ``--export-cmd`` likewise for the
export.  The table gives each sphgrid run's wall and CPU ratio to Phantom.
The result is printed as JSON and as a Markdown table (``--out``/summary.json, summary.md).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

#: Times [t_ff] at which rho_max is compared.
CHECK_TIMES = (1.0, 1.1, 1.2)
#: sphgrid options so that the runaway collapse at h_min = 0 can be followed to the end
#: (Phantom has neither a bin limit nor a time-step floor).
SPHGRID_SETTINGS = ("sph.h_min=0", "sph.max_bins=30", "time.dt_floor=1e-13")


def _load() -> str:
    """The 1, 5 and 15 minute load averages."""
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def _timed(cmd: list[str], cwd: Path, env: dict, log: Path) -> dict:
    """Run ``cmd``; wall [s], CPU [s] (user + sys of the process and its children)."""
    before = _load()
    t0 = time.perf_counter()
    with open(log, "w") as fh:
        proc = subprocess.Popen(cmd, cwd=cwd, env=env, stdout=fh, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime,
            "exit": os.waitstatus_to_exitcode(status), "load_before": before,
            "load_after": _load()}


def _phantom_rho_max(run: Path, name: str, every: float) -> dict:
    """rho_max [g/cm^3] at CHECK_TIMES from Phantom's full dumps (one every ``every`` t_ff)."""
    from interop.phantom_format import read_dump

    out = {}
    for t in CHECK_TIMES:
        path = run / f"{name}_{round(t / every):05d}"
        if not path.exists():
            out[f"{t:.1f}"] = None
            continue
        d = read_dump(path)
        h = np.asarray(d.particles["h"], dtype=float)
        h = h[h > 0.0]
        m = float(np.atleast_1d(d.header["massoftype"])[0])
        rho = m * (float(d.header["hfact"]) / h.min()) ** 3
        out[f"{t:.1f}"] = rho * float(d.header["umass"]) / float(d.header["udist"]) ** 3
    return out


def _phantom_steps(log: Path) -> int | None:
    """Phantom's timesteps since the code start (last report in its output)."""
    hits = re.findall(r"Since code start:\s+(\d+)\s+timesteps", log.read_text(errors="replace"))
    return int(hits[-1]) if hits else None


def _phantom_updates(log: Path) -> int | None:
    """Particle updates of a Phantom run: the sum of 'moved N' over its step lines."""
    hits = re.findall(r"moved\s+(\d+)\s+in", log.read_text(errors="replace"))
    return sum(int(x) for x in hits) if hits else None


def _verbose_steps(infile: Path) -> None:
    """Set ``iverbose = 1`` in a Phantom .in file, so that every step is logged."""
    text = re.sub(r"(?m)^(\s*iverbose\s*=\s*)-?\d+", r"\g<1>1", infile.read_text())
    infile.write_text(text)


def _sphgrid_results(run: Path, tff: float) -> dict:
    """rho_max at CHECK_TIMES, the run's own wall time, steps and substeps (run folder)."""
    import xarray as xr

    status = json.loads((run / "status.json").read_text())
    with xr.open_dataset(run / "series.nc", engine="h5netcdf") as ds:
        t = ds["t"].values / tff
        rho = ds["rho_max"].values
        wall = float(ds["wall_s"].values[-1])
    out = {}
    for tc in CHECK_TIMES:
        k = int(np.argmin(np.abs(t - tc)))
        out[f"{tc:.1f}"] = float(rho[k]) if abs(t[k] - tc) < 1e-6 else None
    parts = {k: status[k] for k in status if k.endswith("_seconds")}
    return {"rho_max": out, "run_wall_s": wall, "steps": status.get("steps"),
            "updates": status.get("updates"), "t_tff": status.get("t_tff"), **parts}


def bench_pair(n: int, until: float, args, out: Path) -> dict:
    """Phantom, then sphgrid, on bb93 at N = ``n`` to ``until`` t_ff."""
    from cases.spec import load_case

    case = [f"sph.n_particles={n}", "sph.h_min=0"]
    spec = load_case("bb93", case)
    tff = spec.time.t_ff_quoted
    every = spec.output.snapshot_every
    base = (out / f"n{n}").resolve()
    ph_dir, sg_dir = base / "phantom", base / "sphgrid"
    ph_dir.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ)
    sets = [a for kv in case for a in ("--set", kv)]
    subprocess.run(shlex.split(args.export_cmd) + ["export", "bb93", *sets, "--until",
                                                   str(until), "--format", "phantom", "--out",
                                                   str(ph_dir)], check=True, env=env,
                   cwd=base)
    env_ph = dict(env, OMP_NUM_THREADS=str(args.threads),
                  **dict(kv.split("=", 1) for kv in args.phantom_env))
    _verbose_steps(ph_dir / "bb93.in")
    ph = _timed([args.phantom, "bb93.in"], ph_dir, env_ph, ph_dir / "phantom.out")
    ph["steps"] = _phantom_steps(ph_dir / "phantom.out")
    ph["updates"] = _phantom_updates(ph_dir / "phantom.out")
    ph["rho_max"] = _phantom_rho_max(ph_dir, "bb93", every)
    env_sg = dict(env, NUMBA_NUM_THREADS=str(args.threads))
    sg_sets = [a for kv in SPHGRID_SETTINGS for a in ("--set", kv)]
    row = {"n": n, "until": until, "threads": args.threads, "phantom": ph, "sphgrid": {}}
    for label, command in args.sphgrid:
        run = sg_dir / label
        extra = [a for kv in args.sphgrid_set.get(label, []) for a in ("--set", kv)]
        cmd = shlex.split(command) + ["run", "bb93", "--solver", "sph", "--set",
                                      f"sph.n_particles={n}", *sg_sets, *extra, "--until",
                                      str(until), "--out", str(run), "--force", "--quiet"]
        # commands run in the output folder, so that no source tree in the current
        # directory shadows the one the command names
        sg = _timed(cmd, base, env_sg, base / f"sphgrid-{label}.out")
        sg.update(_sphgrid_results(run, tff))
        sg["wall_ratio"] = sg["wall_s"] / ph["wall_s"]
        sg["cpu_ratio"] = sg["cpu_s"] / ph["cpu_s"]
        row["sphgrid"][label] = sg
    return row


def _fmt(x, spec=".3g"):
    return "-" if x is None else format(x, spec)


def markdown(rows: list[dict]) -> str:
    """The side-by-side table."""
    lines = ["| N, end | code | wall [s] | CPU [s] | steps | updates | wall per update [us] "
             "| rho_max 1.0 / 1.1 / 1.2 t_ff [g/cm^3] | load before / after |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        runs = [("Phantom", r["phantom"])] + [(f"sphgrid {k}", v)
                                               for k, v in r["sphgrid"].items()]
        for code, c in runs:
            rho = " / ".join(_fmt(c["rho_max"].get(f"{t:.1f}")) for t in CHECK_TIMES)
            steps = str(c.get("steps"))
            updates = c.get("updates")
            per = 1e6 * c["wall_s"] / updates if updates else None
            ratio = (f" ({c['wall_ratio']:.2f}x / {c['cpu_ratio']:.2f}x)"
                     if "wall_ratio" in c else "")
            lines.append(f"| {r['n']:g}, {r['until']} | {code}{ratio} | {c['wall_s']:.1f} | "
                         f"{c['cpu_s']:.1f} | {steps} | {_fmt(updates)} | {_fmt(per)} | "
                         f"{rho} | {c['load_before']} / {c['load_after']} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--phantom", required=True, help="the Phantom binary")
    p.add_argument("--n", action="append", required=True, metavar="N:T",
                   help="particles and end time [t_ff], e.g. 10000:1.30 (repeatable)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--phantom-env", action="append", default=[], metavar="KEY=VALUE",
                   help="extra environment of the Phantom run, e.g. OMP_WAIT_POLICY=PASSIVE "
                   "(sphgrid sets that itself, sph/__init__.py)")
    p.add_argument("--out", type=Path, default=Path("runs/bench_phantom"))
    p.add_argument("--sphgrid-cmd", dest="sphgrid", action="append", default=[],
                   metavar="LABEL=CMD", help="a labelled sphgrid command (repeatable; "
                   "default: one run of `sphgrid`, label 'sphgrid')")
    p.add_argument("--sphgrid-set", action="append", default=[], metavar="LABEL:KEY=VALUE",
                   help="one more case setting for the run labelled LABEL (repeatable)")
    p.add_argument("--export-cmd", default="sphgrid")
    args = p.parse_args(argv)
    sets: dict[str, list[str]] = {}
    for item in args.sphgrid_set:
        label, _, kv = item.partition(":")
        if "=" not in kv:
            p.error(f"--sphgrid-set {item!r}: expected LABEL:KEY=VALUE")
        sets.setdefault(label, []).append(kv)
    args.sphgrid_set = sets
    args.sphgrid = [tuple(c.split("=", 1)) if "=" in c.split()[0] else ("sphgrid", c)
                    for c in args.sphgrid] or [("sphgrid", "sphgrid")]
    args.out.mkdir(parents=True, exist_ok=True)
    rows = []
    for item in args.n:
        n, until = item.split(":")
        rows.append(bench_pair(int(float(n)), float(until), args, args.out))
        (args.out / "summary.json").write_text(json.dumps(rows, indent=1))
    table = markdown(rows)
    (args.out / "summary.md").write_text(table + "\n")
    print(json.dumps(rows, indent=1))
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
