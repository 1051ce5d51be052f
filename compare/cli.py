"""The ``sphgrid`` command line.

Every command takes CASE as a built-in case name or the path of a TOML case
file, and ``--set section.key=value`` overrides.  Exit status: 0 on success,
2 for a user error (one line on stderr), 1 for a failed run.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from cases import registry
from cases.derived import derive, plan
from cases.errors import UserError
from cases.spec import all_keys, builtin_cases, key_doc, load_case
from runner.executors import add_executor_options, executor_from_args

EXIT_USER = 2
#: ``--solver`` value that runs every registered method ('both' is its older name).
ALL_SOLVERS = ("all", "both")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2
        raise UserError(f"{self.prog}: {message}")


def _add_case(p: argparse.ArgumentParser) -> None:
    p.add_argument("case", metavar="CASE", help="built-in case name or path of a TOML case file")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a case key, e.g. sph.n_particles=10000")


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v) or v <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number")
    return v


def _positive_int(text: str) -> int:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v) or v < 1 or not float(v).is_integer():
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive integer")
    return int(v)


def _float_list(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of numbers") \
            from None
    if not vals or any(not math.isfinite(v) or v < 0 for v in vals):
        raise argparse.ArgumentTypeError(f"{text!r} must list non-negative numbers")
    return vals


def _solver_list(text: str) -> tuple[str, ...]:
    if text in ALL_SOLVERS:
        return tuple(registry.names())
    names = tuple(x.strip() for x in text.split(",") if x.strip())
    if not names:
        raise argparse.ArgumentTypeError("name at least one solver")
    for n in names:
        if registry.find(n) is None:
            raise argparse.ArgumentTypeError(
                f"no solver called {n!r} is installed (available: "
                f"{', '.join(registry.names())}, or 'all')")
    return names


def _int_list(text: str) -> tuple[int, ...]:
    vals = []
    for x in text.split(","):
        if not x.strip():
            continue
        try:
            v = float(x)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{x!r} is not a number") from None
        if not math.isfinite(v) or v < 0 or not v.is_integer():
            raise argparse.ArgumentTypeError(f"{x!r} must be a non-negative integer")
        vals.append(int(v))
    return tuple(vals)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every sphgrid command."""
    p = _Parser(prog="sphgrid", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sub.add_parser("cases", help="list the built-in cases")
    sub.add_parser("keys", help="list every case key with its unit and meaning")

    s = sub.add_parser("show", help="the resolved spec and its derived quantities")
    _add_case(s)
    s.add_argument("--json", action="store_true", help="print one JSON object")

    s = sub.add_parser("plan", help="the resolution a target density needs")
    _add_case(s)
    s.add_argument("--rho", type=_positive_float, required=True, metavar="RHO",
                   help="target density [g/cm^3]")
    s.add_argument("--json", action="store_true", help="print one JSON object")

    entries = registry.solvers()
    s = sub.add_parser("run", help="run a case with one or more methods")
    _add_case(s)
    s.add_argument("--solver", type=_solver_list, required=True, metavar="NAME[,NAME...]",
                   help=f"the method(s): {', '.join(e.name for e in entries)}, or 'all' "
                        "(also 'both') for every installed one")
    s.add_argument("--out", type=Path, default=None,
                   help="run folder (default runs/CASE-SOLVER); with several methods, "
                        "the runs go to OUT/NAME")
    s.add_argument("--until", type=_positive_float, default=None, metavar="T",
                   help="end time in t_ff (default: the case's time.t_end)")
    s.add_argument("--force", action="store_true", help="overwrite a folder that holds a run")
    for opt in {o.flag: o for e in entries for o in e.options}.values():
        s.add_argument(opt.flag, dest=opt.name, default=None, metavar=opt.metavar, help=opt.help)
    s.add_argument("--resume", action="store_true",
                   help="continue the run in the folder from its newest valid checkpoint")
    s.add_argument("--stop-at-guard", "--stop-at-rho-crit", dest="stop_at_guard",
                   action="store_true",
                   help="end the run when its resolution guard first breaks (SPH: rho_max "
                        "passes rho_crit, eq. 7; grid: J > eta_p without heating)")
    s.add_argument("--quiet", action="store_true", help="no progress lines")

    from bench import BENCHMARKS

    s = sub.add_parser("bench", help="benchmarks (numbers, JSON with --json)")
    s.add_argument("what", choices=(*BENCHMARKS, "run"))
    s.add_argument("case", nargs="?", metavar="CASE", help="bench run: the case")
    s.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="bench run: override a case key")
    s.add_argument("--solver", choices=[e.name for e in entries], default=None,
                   help="bench run: the method")
    s.add_argument("--until", type=_positive_float, default=None, metavar="T",
                   help="bench run: end time in t_ff")
    s.add_argument("--n", type=_positive_int, default=None, help="particles (gravity, sph)")
    s.add_argument("--cells", type=_positive_int, default=None,
                   help="cells per side (grid, poisson)")
    s.add_argument("--json", action="store_true", help="print one JSON object")

    s = sub.add_parser("compare", help="line up any number of run folders")
    s.add_argument("runs", nargs="+", type=Path, metavar="RUN_DIR")
    s.add_argument("--reference", type=Path, default=None, metavar="RUN_DIR",
                   help="the run the others are measured against (default: the first run of "
                        "the method preferred as reference, the grid)")
    s.add_argument("--out", type=Path, default=Path("comparison"),
                   help="folder for comparison.nc and the figures (default ./comparison)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--fragment-times", type=_float_list, default=None, metavar="T,T,...",
                   help="times [t_ff] at which fragments are counted (default 1.2,1.25,1.3)")
    s.add_argument("--slice-times", type=_float_list, default=None, metavar="T,T,...",
                   help="times [t_ff] of the slice panels (default 1.0,1.1,1.2,1.25,1.3)")
    s.add_argument("--threshold", type=_positive_float, default=None,
                   help="fragment density threshold [g/cm^3] (default 1e-15)")
    s.add_argument("--contrast", type=_positive_float, default=None,
                   help="fragment peak-to-saddle factor (default 3)")
    s.add_argument("--min-mass", type=_positive_float, default=None,
                   help="minimum fragment mass [M_sun] (default 0.002)")

    s = sub.add_parser("converge", help="a convergence study of both methods")
    _add_case(s)
    for e in entries:
        s.add_argument(f"--{e.name}-{e.axis.flag}", dest=f"axis_{e.name}", type=_int_list,
                       default=(), metavar="V,V,...", help=f"{e.axis.help} ({e.axis.key})")
    s.add_argument("--until", type=_positive_float, default=None, metavar="T",
                   help="end time in t_ff (default: the case's time.t_end)")
    s.add_argument("--workers", type=_positive_int, default=1, metavar="K",
                   help="runs at a time, each in its own process (default 1)")
    s.add_argument("--out", type=Path, default=None,
                   help="study folder (default runs/converge-CASE)")
    add_executor_options(s)

    s = sub.add_parser("reproduce", help="a published comparison: its runs, figures and "
                       "claims")
    s.add_argument("paper", choices=("bb97",), help="bb97: Bate & Burkert (1997)")
    s.add_argument("--quick", action="store_true",
                   help="every figure at reduced resolution (about 7 minutes on 2 idle cores)")
    s.add_argument("--only", default=None, metavar="FIGS",
                   help="only these figures, e.g. fig5,fig3 (default: all)")
    s.add_argument("--workers", type=_positive_int, default=1, metavar="K",
                   help="runs at a time, each in its own process (default 1)")
    s.add_argument("--out", type=Path, default=None,
                   help="results folder (default runs/bb97, or runs/bb97-quick)")
    add_executor_options(s)

    s = sub.add_parser("scene", help="scenes that need no simulation")
    s.add_argument("what", choices=("fig1",))
    s.add_argument("--out", type=Path, default=Path("results/fig1"))

    s = sub.add_parser("export", help="a case's initial conditions in a peer code's format")
    _add_case(s)
    s.add_argument("--format", required=True,
                   choices=("phantom", "athena++", "gadget-hdf5", "swift"))
    s.add_argument("--out", type=Path, required=True, help="folder for the peer's start files")
    s.add_argument("--until", type=_positive_float, default=None,
                   help="end time in t_ff (default time.t_end)")

    s = sub.add_parser("import", help="a peer code's snapshots as a run folder")
    s.add_argument("format", metavar="FORMAT",
                   help="phantom | athena++ | gadget-hdf5 | swift | yt (anything yt opens)")
    s.add_argument("paths", metavar="PATH", nargs="+", type=Path, help="the peer's snapshots")
    s.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a case key of the case the peer ran")
    s.add_argument("--case", dest="case", required=True, metavar="CASE",
                   help="the case the peer ran (built-in name or TOML file)")
    s.add_argument("--out", type=Path, required=True, help="the run folder to write")
    s.add_argument("--force", action="store_true", help="replace an existing run folder")
    s.add_argument("--unit-length", type=_positive_float, default=None, metavar="CM",
                   help="length unit of the peer run [cm] (formats without units: athena++)")
    s.add_argument("--unit-mass", type=_positive_float, default=None, metavar="G",
                   help="mass unit of the peer run [g] (with --unit-length)")
    s.add_argument("--unit-time", type=_positive_float, default=None, metavar="S",
                   help="time unit of the peer run [s] (default: the one with G = 1)")
    s.add_argument("--peer-wall-s", type=_positive_float, default=None, metavar="S",
                   help="the peer run's wall time [s], as measured when it ran (its files "
                        "do not say); without it the imported run has no cost")
    s.add_argument("--peer-cpu-s", type=_positive_float, default=None, metavar="S",
                   help="the peer run's CPU time [s], as measured when it ran")
    return p


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def cmd_cases(args) -> int:
    for name in builtin_cases():
        spec = load_case(name)
        tag = " [sinks on]" if spec.sinks.enabled else ""
        print(f"{name:18s} {spec.description}{tag}")
    return 0


def cmd_keys(args) -> int:
    for key in all_keys():
        m = key_doc(key)
        unit = f"[{m['unit']}]" if m["unit"] else ""
        print(f"{key:24s} {unit:10s} default {m['default']!r:12s} {m['doc']}")
    return 0


def show_dict(spec) -> dict:
    """The JSON object of ``sphgrid show``: key derived numbers, the spec, cgs."""
    d = derive(spec)
    out = {
        "name": spec.name,
        "t_ff": d.t_ff,
        "t_ff_quoted": d.t_ff_quoted,
        "alpha": d.alpha,
        "beta": d.beta,
        "rho0": d.rho0,
        "n_particles": spec.sph.n_particles,
        "n_neigh": spec.sph.n_neigh,
        "rho_crit": d.rho_crit,
        "jeans_mass_initial": d.jeans_mass_initial,
        "m_res": d.m_res,
    }
    out["derived"] = d.as_dict()
    out["spec"] = spec.to_dict()
    return out


def cmd_show(args) -> int:
    spec = load_case(args.case, args.overrides)
    data = show_dict(spec)
    if args.json:
        print(json.dumps(data, indent=1))
        return 0
    print(f"case {spec.name}: {spec.description}")
    for k, v in spec.flat().items():
        m = key_doc(k)
        print(f"  {k:24s} = {_fmt(v):14s} {m['unit']}")
    d = derive(spec)
    print("derived (cgs):")
    rows = [
        ("rho0 [g/cm^3]", d.rho0), ("t_ff computed [s]", d.t_ff),
        ("t_ff quoted [s]", d.t_ff_quoted), ("alpha", d.alpha), ("beta", d.beta),
        ("M_J(rho0) [g]", d.jeans_mass_initial), ("M_J(rho0) [M_sun]", d.jeans_mass_initial_msun),
        ("M_res [g]", d.m_res), ("M_res / M_J(rho0)", d.m_res_over_jeans),
        ("rho_crit [g/cm^3]", d.rho_crit), ("rho_crit / N^2", d.rho_crit_over_n2),
        ("grid cells", d.grid_cells),
    ]
    for label, v in rows:
        print(f"  {label:24s} {_fmt(v)}")
    print("  grid levels: dx [cm], J(rho0), rho at J = heating_eta [g/cm^3]")
    for k, (dx, j, r) in enumerate(zip(d.level_dx, d.jeans_number_initial, d.level_rho_at_eta)):
        print(f"    level {k}: dx = {dx:.4g}  J = {j:.4g}  rho(J=eta) = {r:.4g}")
    return 0


def cmd_plan(args) -> int:
    spec = load_case(args.case, args.overrides)
    p = plan(spec, args.rho)
    if args.json:
        print(json.dumps(p.as_dict(), indent=1))
        return 0
    print(f"to resolve rho = {p.rho_target:.4g} g/cm^3 in case {spec.name}:")
    print(f"  SPH : N >= {p.n_particles} particles (rho_crit = {p.rho_crit_at_n:.4g}), "
          f"memory ~ {p.sph_memory_bytes / 2**20:.0f} MiB")
    print(f"  grid: {p.grid_levels} nested levels (finest dx = {p.grid_finest_dx:.4g} cm keeps "
          f"J <= {spec.grid.heating_eta} up to {p.grid_rho_at_eta:.4g} without heating), "
          f"{p.grid_cells} cells, memory ~ {p.grid_memory_bytes / 2**20:.0f} MiB")
    return 0


def cmd_run(args) -> int:
    from runner.session import check_fits, run_case

    spec = load_case(args.case, args.overrides)
    entries = [registry.get(n) for n in args.solver]
    for e in entries:
        check_fits(spec, e)
    several = len(entries) > 1
    tag = "both" if several and set(args.solver) == set(registry.names()) \
        else "-".join(args.solver)
    base = args.out if args.out is not None else Path("runs") / f"{spec.name}-{tag}"
    if args.resume and args.force:
        raise UserError("--resume and --force exclude each other")
    status = 0
    for e in entries:
        out = base / e.name if several else base
        options = {o.name: getattr(args, o.name, None) for o in e.options}
        code = run_case(e, spec, out, until=args.until, force=args.force, quiet=args.quiet,
                        options=options, resume=args.resume, stop_at_guard=args.stop_at_guard)
        if code >= 128:  # interrupted: do not start the next method
            return code
        status = max(status, code)
    return status


def cmd_bench(args) -> int:
    from bench import BENCHMARKS, run_benchmark

    if args.what == "run":
        from bench.run import bench_run

        if args.case is None or args.solver is None:
            raise UserError("bench run needs CASE and --solver")
        spec = load_case(args.case, args.overrides)
        result = bench_run(registry.get(args.solver), spec, args.until)
    else:
        size_opt = BENCHMARKS[args.what][2]
        result = run_benchmark(args.what, getattr(args, size_opt) if size_opt else None)
    if args.json:
        print(json.dumps(result, indent=1, default=float))
    else:
        for k, v in result.items():
            print(f"{k:28s} {_fmt(v)}")
    return 0


def cmd_compare(args) -> int:
    from cases.units import M_SUN

    from .plots import plot_fig5, plot_slices
    from .report import FRAGMENT_TIMES, compare_runs, format_table, run_label, to_dataset

    for p in [*args.runs, *([args.reference] if args.reference else [])]:
        if not Path(p).is_dir():
            raise UserError(f"run folder '{p}' does not exist")
    params = {}
    if args.threshold is not None:
        params["threshold"] = args.threshold
    if args.contrast is not None:
        params["contrast"] = args.contrast
    if args.min_mass is not None:
        params["min_mass"] = args.min_mass * M_SUN
    ftimes = args.fragment_times if args.fragment_times is not None else FRAGMENT_TIMES
    runs, ref, summaries = compare_runs(args.runs, args.reference, ftimes, params)
    ref_label = f"{run_label(ref)} ({ref.path})"
    args.out.mkdir(parents=True, exist_ok=True)
    ds = to_dataset(summaries, ref_label)
    ds.to_netcdf(args.out / "comparison.nc", engine="h5netcdf")
    figs = [plot_fig5(runs, args.out / "fig5.png", title=runs[0].spec.name)]
    stimes = list(args.slice_times) if args.slice_times else [1.0, 1.1, 1.2, 1.25, 1.3]
    if any(r.snapshots for r in runs):
        figs.append(plot_slices(runs, stimes, args.out / "slices.png"))
    sink_text, sink_json = _compare_sinks(runs, [run_label(r) for r in runs], args.out, figs)
    if args.json:
        print(json.dumps({"reference": ref_label, "runs": [s.as_dict() for s in summaries],
                          "sinks": sink_json,
                          "files": [str(args.out / "comparison.nc"), *map(str, figs)]},
                         indent=1))
    else:
        print(format_table(summaries, ref_label))
        if sink_text:
            print("\n" + sink_text)
        print(f"\nwrote {args.out / 'comparison.nc'}, " + ", ".join(str(f) for f in figs))
    return 0


def _compare_sinks(runs, labels, out: Path, figs: list) -> tuple[str, list]:
    """The sink table and figure (sinks.png) when any run had sinks (else '', [])."""
    from .sinks import has_sinks, plot_sinks, sink_series, sink_table

    if not any(has_sinks(r) for r in runs):
        return "", []
    figs.append(plot_sinks(runs, labels, out / "sinks.png"))
    rows = []
    for run, label in zip(runs, labels):
        s = sink_series(run.series)
        last = -1
        rows.append({"run": label, "t_form_tff": {str(k): v for k, v in s.t_form.items()},
                     "t_tff": float(s.t_tff[last]), "n_sinks": float(s.n_sinks[last]),
                     "sink_mass": float(s.sink_mass[last]),
                     "separation": float(s.separation[last]),
                     "mass_ratio": float(s.mass_ratio[last])})
    return sink_table(runs, labels), rows


def cmd_converge(args) -> int:
    from .converge import converge

    resolutions = {e.name: list(getattr(args, f"axis_{e.name}"))
                   for e in registry.solvers() if getattr(args, f"axis_{e.name}")}
    if not resolutions:
        flags = " and/or ".join(f"--{e.name}-{e.axis.flag}" for e in registry.solvers())
        raise UserError(f"converge: give {flags}")
    spec = load_case(args.case, args.overrides)
    for name, values in resolutions.items():
        for v in values:
            spec.replace(**{registry.get(name).axis.key: v})
    until = args.until if args.until is not None else spec.time.t_end
    out = args.out if args.out is not None else Path("runs") / f"converge-{spec.name}"
    return converge(args.case, args.overrides, resolutions, until, args.workers, out,
                    executor=executor_from_args(args))


def cmd_reproduce(args) -> int:
    from .reproduce import reproduce, select_figures

    try:
        figures = select_figures(args.only)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    out = args.out if args.out is not None else Path("runs") / (
        f"{args.paper}-quick" if args.quick else args.paper)
    command = "sphgrid " + " ".join(sys.argv[1:]) if sys.argv else "sphgrid reproduce"
    return reproduce(figures, args.quick, args.workers, out, command=command,
                     executor=executor_from_args(args))


def cmd_scene(args) -> int:
    from .scene_fig1 import fig1

    result = fig1(args.out)
    for k, v in result.items():
        print(f"{k:28s} {_fmt(v)}")
    return 0


def cmd_export(args) -> int:
    from interop.export import export_case

    spec = load_case(args.case, args.overrides)
    for path in export_case(spec, args.format, args.out, until=args.until):
        print(path)
    return 0


def cmd_import(args) -> int:
    from interop.importer import import_run

    spec = load_case(args.case, args.overrides)
    seconds = {k: v for k, v in (("wall_s", args.peer_wall_s), ("cpu_s", args.peer_cpu_s))
               if v is not None}
    out = import_run(args.format, args.paths, spec, args.out, force=args.force,
                     command=sys.argv, units=_peer_units(args), peer_seconds=seconds)
    print(out)
    return 0


def _peer_units(args):
    """The peer units of ``--unit-length/--unit-mass/--unit-time``, or None if none given."""
    from interop.backends import peer_units

    given = (args.unit_length, args.unit_mass, args.unit_time)
    if given == (None, None, None):
        return None
    if args.unit_length is None or args.unit_mass is None:
        raise UserError("--unit-length and --unit-mass go together (--unit-time is optional)")
    return peer_units(args.unit_length, args.unit_mass, args.unit_time)


COMMANDS = {"cases": cmd_cases, "keys": cmd_keys, "show": cmd_show, "plan": cmd_plan,
            "run": cmd_run, "bench": cmd_bench, "compare": cmd_compare,
            "converge": cmd_converge, "reproduce": cmd_reproduce, "scene": cmd_scene,
            "export": cmd_export, "import": cmd_import}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``sphgrid`` console script."""
    try:
        args = build_parser().parse_args(argv)
        return COMMANDS[args.command](args)
    except UserError as exc:
        print(f"sphgrid: error: {exc}", file=sys.stderr)
        return EXIT_USER
    except KeyboardInterrupt:
        print("sphgrid: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into head and closed early
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
