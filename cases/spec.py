"""Case specifications: frozen dataclasses loaded from TOML and validated on load.

A case file has a top-level ``name`` and ``description`` and one table per
section (``[cloud]``, ``[eos]``, ``[time]``, ``[sph]``, ``[grid]``,
``[output]``).  Every key has a type, a unit and an allowed range declared in
the field metadata below; :func:`load_case` refuses anything else with a
:class:`SpecError` that names the key, the value and what is allowed.
Units: cgs, except where the metadata says otherwise (t_ff, cloud radii, rho0).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from .errors import UserError
from .units import M_SUN

DATA_DIR = Path(__file__).parent / "data"


class SpecError(UserError, ValueError):
    """A user mistake in a case file or an override; the message is one line."""


def _f(default, unit="", doc="", *, kind=float, min=None, max=None,
       min_open=False, choices=None):
    """A spec field with its unit, documentation and allowed values."""
    meta = dict(unit=unit, doc=doc, kind=kind, min=min, max=max,
                min_open=min_open, choices=choices)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class Cloud:
    """The initial cloud: a uniform sphere with an m=2 perturbation, rotating about z."""

    radius: float = _f(5e16, "cm", "cloud radius R", min=0.0, min_open=True)
    mass: float = _f(1.0, "M_sun", "cloud mass M", min=0.0, min_open=True)
    omega: float = _f(7.2e-13, "rad/s", "solid-body angular velocity about z", min=0.0)
    amplitude: float = _f(0.1, "", "m=2 density amplitude A in rho0 [1 + A cos 2phi]",
                          min=0.0, max=0.999999)


@dataclass(frozen=True)
class Eos:
    """The equation of state (physics brief, 'Equations of state')."""

    kind: str = _f("isothermal", "", "isothermal | barotropic", kind=str,
                   choices=("isothermal", "barotropic"))
    cs: float = _f(1.66e4, "cm/s", "isothermal sound speed c_s", min=0.0, min_open=True)
    tau: float = _f(1.0, "", "barotropic break rho_1 = tau * rho_1_unit", min=0.0,
                    min_open=True)
    rho_1_unit: float = _f(1e-13, "g/cm^3", "density scale of the first break", min=0.0,
                           min_open=True)
    rho_2: float = _f(1e-11, "g/cm^3", "second break (gamma 7/5 -> 5/3)", min=0.0,
                      min_open=True)


@dataclass(frozen=True)
class Time:
    """Run length and the time normalisation."""

    t_end: float = _f(1.3, "t_ff", "end time in units of the quoted free-fall time",
                      min=0.0, min_open=True)
    t_ff_quoted: float = _f(1.0774e12, "s", "free-fall time quoted by the paper (time axis unit)",
                            min=0.0, min_open=True)
    dt_floor: float = _f(1e-9, "t_ff", "smallest allowed time step; a run needing less stops",
                         min=0.0, min_open=True)
    rho_stop: float = _f(0.0, "g/cm^3", "end the run when rho_max passes this (0: never)",
                         min=0.0)


@dataclass(frozen=True)
class Sph:
    """SPH resolution and method choices."""

    n_particles: int = _f(30000, "", "number of SPH particles N", kind=int, min=1)
    n_neigh: int = _f(50, "", "mean number of neighbours N_neigh", kind=int, min=8, max=1000)
    softening: str = _f("kernel", "", "kernel | plummer", kind=str,
                        choices=("kernel", "plummer"))
    epsilon: Any = _f("h", "cm", '"h" (epsilon = h) or a fixed softening length in cm',
                      kind="epsilon")
    h_min: float = _f(1e14, "cm", "minimum smoothing length (0 for none)", min=0.0)
    lattice: str = _f("hcp", "", "initial particle arrangement: hcp | bcc | cubic", kind=str,
                      choices=("cubic", "bcc", "hcp"))
    courant: float = _f(0.3, "", "Courant factor on the signal speed", min=0.0,
                        min_open=True, max=1.0)
    force_factor: float = _f(0.25, "", "force criterion factor in dt = f sqrt(h/|a|)",
                             min=0.0, min_open=True, max=1.0)
    theta: float = _f(0.5, "", "tree opening angle", min=0.0, min_open=True, max=1.5)
    av_alpha: float = _f(1.0, "", "artificial viscosity alpha", min=0.0)
    av_beta: float = _f(2.0, "", "artificial viscosity beta", min=0.0)
    viscosity: str = _f("standard", "", "artificial viscosity form: standard (Monaghan & Gingold "
                        "1983) | signal_velocity (Monaghan 1997, as Phantom; docs/sph.md)",
                        kind=str, choices=("standard", "signal_velocity"))
    av_switch: str = _f("none", "", "time-dependent alpha: none (sph.av_alpha) | morris_monaghan "
                        "| cullen_dehnen (docs/sph.md)", kind=str,
                        choices=("none", "morris_monaghan", "cullen_dehnen"))
    av_alpha_min: float = _f(0.0, "", "with a switch: the alpha it decays to", min=0.0, max=10.0)
    av_alpha_max: float = _f(1.0, "", "with a switch: the largest alpha", min=0.0, max=10.0)
    av_decay: float = _f(0.1, "", "with a switch: decay constant sigma, alpha relaxes over "
                         "tau = h / (sigma c_s)", min=0.0, min_open=True, max=10.0)
    particles: str = _f("lattice", "", "initial particle positions: lattice (sph.lattice) | glass "
                        "(relaxed, cached) | random (docs/sph.md)", kind=str,
                        choices=("lattice", "glass", "random"))
    max_bins: int = _f(20, "", "number of power-of-two time-step bins", kind=int, min=1,
                       max=40)


@dataclass(frozen=True)
class Grid:
    """Nested-grid resolution and method choices."""

    base_cells: int = _f(64, "", "cells per side of the base grid", kind=int, min=8,
                         max=1024)
    levels: int = _f(4, "", "number of nested subgrids", kind=int, min=0, max=12)
    sub_nx: int = _f(128, "", "subgrid cells in x", kind=int, min=8, max=2048)
    sub_ny: int = _f(128, "", "subgrid cells in y", kind=int, min=8, max=2048)
    sub_nz: int = _f(64, "", "subgrid cells in z", kind=int, min=8, max=2048)
    first_refinement: int = _f(4, "", "cell-size ratio base : first subgrid", kind=int,
                               min=2, max=16)
    box: float = _f(4.0, "R", "box side in cloud radii", min=0.0, min_open=True)
    heating: bool = _f(True, "", "Truelove heating on/off", kind=bool)
    heating_eta: float = _f(0.5, "", "Jeans number eta_p kept by the heating", min=0.0,
                            min_open=True, max=10.0)
    viscosity: float = _f(0.1, "", "von Neumann-Richtmyer coefficient (docs/grid.md)",
                          min=0.0, max=10.0)
    ambient_density: float = _f(0.01, "rho0", "ambient medium density", min=0.0,
                                min_open=True, max=1.0)
    courant: float = _f(0.5, "", "Courant number on c_eff + |v|", min=0.0, min_open=True,
                        max=1.0)
    mirror_z: bool = _f(False, "", "equatorial mirror symmetry (solve z >= 0 only)",
                        kind=bool)
    time_refinement: str = _f("global", "", "global (one step for all levels) | subcycle "
                              "(each level its own step; with time_scheme second_order to "
                              "keep the global step's collapse, docs/grid.md)", kind=str,
                              choices=("global", "subcycle"))
    reflux: str = _f("mass_momentum", "", "what the subcycled step refluxes at level "
                     "boundaries: mass_momentum (the mass and the transverse momenta) | "
                     "mass (the mass only, velocities kept, as the global step does; for "
                     "checking; docs/grid.md)", kind=str, choices=("mass_momentum", "mass"))
    time_scheme: str = _f("zeus", "", "zeus (source step, then transport with the old face "
                          "velocities: first order in dt) | second_order (half source steps "
                          "around the transport, half-step face densities and velocities in "
                          "the mass flux; docs/grid.md)", kind=str,
                          choices=("zeus", "second_order"))
    steps_to_stop: str = _f("even", "", "how a step approaches the next output or stop: "
                            "even (the time left split into equal steps within the limit, "
                            "as stable as a fixed step) | clip (full steps, the last one "
                            "cut short: the periodic step pattern excites grid-scale "
                            "sound waves, docs/grid.md)", kind=str,
                            choices=("even", "clip"))
    interface_pressure: str = _f("fine_layer", "", "the global step's pressure force on a "
                                 "parent's faces at a child's boundary: fine_layer (the mean "
                                 "pressure of the child's cell layer next to the face, at its "
                                 "distance: sound waves in gas at rest keep their amplitude) | "
                                 "restricted (the parent's covered cell, the two-layer mean: "
                                 "weakly amplifies them where a level boundary lies across "
                                 "the flow; for checking).  The subcycled step always uses "
                                 "restricted (docs/grid.md)", kind=str,
                                 choices=("fine_layer", "restricted"))
    poisson_tolerance: str = _f("fixed", "", "fixed (grid.poisson_rtol) | truncation (a tenth "
                                "of the level's truncation error, docs/poisson.md)", kind=str,
                                choices=("fixed", "truncation"))
    poisson_rtol: float = _f(1e-6, "", "relative residual ||b - A phi|| / ||b|| of each "
                             "Poisson solve with poisson_tolerance = fixed (the first solve "
                             "with truncation; docs/poisson.md)", min=1e-14, max=1e-2)
    poisson_guess: str = _f("quadratic", "", "initial guess of each Poisson solve: "
                            "previous (the last potential) | extrapolated (the last two, "
                            "linearly in time) | quadratic (the last three, quadratically "
                            "in time; docs/poisson.md)", kind=str,
                            choices=("previous", "extrapolated", "quadratic"))
    poisson_smoother: str = _f("red-black", "", "multigrid smoother of the Poisson "
                               "solves: ssor (a forward and a backward Gauss-Seidel sweep "
                               "before and after the coarse correction) | gauss-seidel (one "
                               "forward sweep before, one backward after) | red-black (one "
                               "red-black sweep before, one in the opposite colour order "
                               "after; needs poisson_operator = stencil, else gauss-seidel "
                               "is used; docs/poisson.md)",
                               kind=str, choices=("ssor", "gauss-seidel", "red-black"))
    poisson_operator: str = _f("stencil", "", "operators of the Poisson multigrid: "
                               "assembled (PETSc matrices) | stencil (the 7-point operator "
                               "and the transfers applied by numba kernels wherever PETSc "
                               "only multiplies; one rank, rediscretised levels, else "
                               "assembled; docs/poisson.md)", kind=str,
                               choices=("assembled", "stencil"))


@dataclass(frozen=True)
class Output:
    """Output cadence."""

    every: float = _f(0.01, "t_ff", "interval between series rows and snapshots",
                      min=0.0, min_open=True)
    snapshot_every: float = _f(0.05, "t_ff", "interval between snapshots", min=0.0,
                               min_open=True)
    snapshot_from: float = _f(0.0, "t_ff", "first snapshot time (none before it but the last)",
                              min=0.0)
    checkpoint_every: float = _f(10.0, "min", "wall-clock minutes between checkpoints",
                                 min=0.0, min_open=True)
    checkpoint_every_tff: float = _f(0.1, "t_ff", "simulated time between checkpoints",
                                     min=0.0, min_open=True)


@dataclass(frozen=True)
class Sinks:
    """Sink particles (docs/cases.md, 'Sinks'; read through ``cases.sinks.sink_params``)."""

    enabled: bool = _f(False, "", "sink particles on/off (off: no sink code runs)", kind=bool)
    rho_create: float = _f(0.0, "g/cm^3", "creation density (0: the method's resolution limit, "
                           "SPH rho_crit of eq. 7, grid the Truelove density of "
                           "grid.heating_eta on the finest level)", min=0.0)
    accretion_radius: float = _f(0.0, "cm", "SPH accretion radius (0: 2 h of a particle at "
                                 "the creation density)", min=0.0)
    accretion_cells: float = _f(4.0, "", "grid accretion radius in finest-level cells",
                                min=1.0, max=16.0)
    softening: float = _f(0.0, "cm", "spline softening radius of sink gravity (Newtonian "
                          "beyond it; 0: the accretion radius)", min=0.0)


SECTIONS: dict[str, type] = {
    "cloud": Cloud, "eos": Eos, "time": Time, "sph": Sph, "grid": Grid, "output": Output,
    "sinks": Sinks,
}


@dataclass(frozen=True)
class CaseSpec:
    """A fully resolved, validated case."""

    name: str
    description: str = ""
    cloud: Cloud = field(default_factory=Cloud)
    eos: Eos = field(default_factory=Eos)
    time: Time = field(default_factory=Time)
    sph: Sph = field(default_factory=Sph)
    grid: Grid = field(default_factory=Grid)
    output: Output = field(default_factory=Output)
    sinks: Sinks = field(default_factory=Sinks)

    def to_dict(self) -> dict[str, Any]:
        """Nested plain dict (TOML-writable)."""
        out: dict[str, Any] = {"name": self.name, "description": self.description}
        for sec in SECTIONS:
            out[sec] = dataclasses.asdict(getattr(self, sec))
        return out

    def flat(self) -> dict[str, Any]:
        """``{"section.key": value}`` for every key."""
        d = {}
        for sec in SECTIONS:
            for k, v in dataclasses.asdict(getattr(self, sec)).items():
                d[f"{sec}.{k}"] = v
        return d

    def replace(self, **overrides: Any) -> CaseSpec:
        """A validated copy with ``section.key`` overrides (dots as ``__``)."""
        data = self.to_dict()
        for dotted, value in overrides.items():
            sec, key = dotted.replace("__", ".").split(".", 1)
            data.setdefault(sec, {})[key] = value
        return spec_from_dict(data, source="override")

    @property
    def epsilon_is_h(self) -> bool:
        """True when the SPH softening length follows h."""
        return self.sph.epsilon == "h"


def all_keys() -> list[str]:
    """Every valid ``section.key``."""
    return [f"{s}.{f.name}" for s, cls in SECTIONS.items() for f in fields(cls)]


def key_doc(dotted: str) -> dict[str, Any]:
    """The metadata of one key (unit, doc, kind, range, choices, default)."""
    sec, key = dotted.split(".", 1)
    for f in fields(SECTIONS[sec]):
        if f.name == key:
            return dict(f.metadata, default=f.default)
    raise KeyError(dotted)


def _nearest(name: str, options: list[str]) -> str:
    m = difflib.get_close_matches(name, options, n=1, cutoff=0.5)
    if m:
        return f"; did you mean '{m[0]}'?"
    if len(options) > 12:
        return " ('sphgrid keys' lists the valid keys)"
    return f"; valid: {', '.join(options)}"


def _coerce(dotted: str, value: Any, meta: dict[str, Any]) -> Any:
    kind = meta["kind"]
    shown = repr(value)
    if kind == "epsilon":
        if value == "h":
            return "h"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SpecError(f"{dotted} = {shown}: must be \"h\" or a length in cm > 0")
        value = float(value)
        if not math.isfinite(value) or value <= 0:
            raise SpecError(
                f"{dotted} = {shown}: a fixed softening length must be finite and > 0 cm")
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise SpecError(f"{dotted} = {shown}: must be true or false")
        return value
    if kind is str:
        if not isinstance(value, str):
            raise SpecError(f"{dotted} = {shown}: must be a string")
        if meta["choices"] and value not in meta["choices"]:
            hint = difflib.get_close_matches(value, list(meta["choices"]), n=1, cutoff=0.5)
            raise SpecError(f"{dotted} = {shown}: must be one of {' | '.join(meta['choices'])}"
                            + (f"; did you mean '{hint[0]}'?" if hint else ""))
        return value
    if kind is int:
        if isinstance(value, float) and value.is_integer() and abs(value) < 2**62:
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise SpecError(f"{dotted} = {shown}: must be an integer")
    else:  # float
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SpecError(f"{dotted} = {shown}: must be a number")
        value = float(value)
        if not math.isfinite(value):
            raise SpecError(f"{dotted} = {shown}: must be finite")
    lo, hi = meta["min"], meta["max"]
    unit = f" {meta['unit']}" if meta["unit"] else ""
    if lo is not None and (value < lo or (meta["min_open"] and value == lo)):
        rel = ">" if meta["min_open"] else ">="
        raise SpecError(f"{dotted} = {shown}: must be {rel} {lo}{unit}")
    if hi is not None and value > hi:
        raise SpecError(f"{dotted} = {shown}: must be <= {hi}{unit}")
    return value


def _build_section(sec: str, raw: Any) -> Any:
    cls = SECTIONS[sec]
    if not isinstance(raw, dict):
        raise SpecError(f"[{sec}] must be a table of keys, got {raw!r}")
    names = [f.name for f in fields(cls)]
    kwargs = {}
    for key, value in raw.items():
        if key not in names:
            raise SpecError(f"unknown key '{sec}.{key}'" + _nearest(f"{sec}.{key}", all_keys()))
        meta = dict(next(f for f in fields(cls) if f.name == key).metadata)
        kwargs[key] = _coerce(f"{sec}.{key}", value, meta)
    return cls(**kwargs)


def _check_consistency(spec: CaseSpec) -> None:
    """Cross-key checks: physically meaningless combinations are refused."""
    s = spec.sph
    if s.n_particles < 2 * s.n_neigh:
        raise SpecError(
            f"sph.n_particles = {s.n_particles}: must be at least 2 * sph.n_neigh = "
            f"{2 * s.n_neigh} (the minimum resolvable mass would exceed the cloud)")
    if spec.grid.box <= 2.0:
        raise SpecError(
            f"grid.box = {spec.grid.box}: the box (in cloud radii) must exceed the cloud "
            "diameter, 2")
    if s.av_switch != "none" and s.av_alpha_min > s.av_alpha_max:
        raise SpecError(
            f"sph.av_alpha_min = {s.av_alpha_min}: must be <= sph.av_alpha_max = "
            f"{s.av_alpha_max} (the switch keeps alpha between them)")
    if s.softening == "plummer" and s.epsilon == "h":
        raise SpecError('sph.softening = "plummer" needs a fixed sph.epsilon in cm, not "h"')
    g = spec.grid
    if g.levels > 0:
        for ax in ("sub_nx", "sub_ny", "sub_nz"):
            n = getattr(g, ax)
            if n % 2:
                raise SpecError(
                    f"grid.{ax} = {n}: must be even (the grid is centred on the origin)")
        for ax in ("sub_nx", "sub_ny", "sub_nz"):
            n = getattr(g, ax)
            if (n // 2) % g.first_refinement:
                raise SpecError(
                    f"grid.{ax} = {n}: half of it must be a multiple of grid.first_refinement "
                    f"= {g.first_refinement} so that subgrid faces lie on parent faces")
    if g.base_cells % 2:
        raise SpecError(f"grid.base_cells = {g.base_cells}: must be even")
    if g.levels > 0:
        for ax in ("sub_nx", "sub_ny", "sub_nz"):
            n = getattr(g, ax)
            if n > g.base_cells * g.first_refinement:
                raise SpecError(
                    f"grid.{ax} = {n}: the first subgrid would be larger than the box (at most "
                    f"base_cells * first_refinement = {g.base_cells * g.first_refinement})")
    _check_sinks(spec)
    if spec.output.snapshot_every < spec.output.every:
        raise SpecError(
            f"output.snapshot_every = {spec.output.snapshot_every}: must be >= output.every "
            f"= {spec.output.every}")


def _check_sinks(spec: CaseSpec) -> None:
    """Sink keys that cannot describe a collapse: creation at or below the initial mean
    density (the whole cloud would qualify) or an accretion radius beyond the cloud."""
    k = spec.sinks
    r = spec.cloud.radius
    rho0 = spec.cloud.mass * M_SUN / (4.0 / 3.0 * math.pi * r) / r / r  # no overflow of r^3
    if 0.0 < k.rho_create <= rho0:
        raise SpecError(
            f"sinks.rho_create = {k.rho_create:g}: must exceed the initial mean density "
            f"{rho0:.3g} g/cm^3 (else the whole cloud qualifies for sinks)")
    if k.accretion_radius >= spec.cloud.radius:
        raise SpecError(
            f"sinks.accretion_radius = {k.accretion_radius:g}: must be smaller than the cloud "
            f"radius {spec.cloud.radius:g} cm")
    if k.softening >= spec.cloud.radius:
        raise SpecError(
            f"sinks.softening = {k.softening:g}: must be smaller than the cloud radius "
            f"{spec.cloud.radius:g} cm")


def spec_from_dict(data: dict[str, Any], source: str = "<dict>") -> CaseSpec:
    """Build and validate a :class:`CaseSpec` from a nested dict (as read from TOML)."""
    if not isinstance(data, dict):
        raise SpecError(f"{source}: a case is a table of sections")
    top = {"name", "description", *SECTIONS}
    for key in data:
        if key not in top:
            raise SpecError(f"unknown key '{key}' in {source}" + _nearest(key, sorted(top)))
    name = data.get("name")
    if not isinstance(name, str) or not name:
        raise SpecError(f"{source}: 'name' must be a non-empty string")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        raise SpecError(f"{source}: 'description' must be a string")
    kwargs = {sec: _build_section(sec, data.get(sec, {})) for sec in SECTIONS}
    spec = CaseSpec(name=name, description=desc, **kwargs)
    _check_consistency(spec)
    return spec


#: Keys whose default changed after run folders had been written without them: (section,
#: key) -> the value that describes a stored spec that does not name the key, i.e. what
#: the code did before the key existed.  A run.toml names every key of its time, so only
#: folders older than a key lack it.
STORED_DEFAULTS: dict[tuple[str, str], Any] = {("grid", "poisson_guess"): "previous",
                                               ("grid", "poisson_rtol"): 1e-8,
                                               ("grid", "poisson_smoother"): "ssor",
                                               ("grid", "poisson_operator"): "assembled",
                                               ("grid", "steps_to_stop"): "clip",
                                               ("grid", "interface_pressure"): "restricted"}


def stored_spec_from_dict(data: dict[str, Any], source: str = "<stored>") -> CaseSpec:
    """:func:`spec_from_dict` for a spec a run wrote (run.toml ``[spec]``): a key of
    :data:`STORED_DEFAULTS` that the stored spec lacks takes its stored default, not
    today's default, so that an older run folder still says what it ran."""
    if isinstance(data, dict):
        data = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
        for (sec, key), value in STORED_DEFAULTS.items():
            section = data.setdefault(sec, {})
            if isinstance(section, dict):
                section.setdefault(key, value)
    return spec_from_dict(data, source=source)


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``section.key=value``; the value is read as TOML, else as a bare string."""
    if "=" not in text:
        raise SpecError(f"--set {text!r}: expected section.key=value")
    key, raw = (t.strip() for t in text.split("=", 1))
    if "." not in key:
        raise SpecError(f"--set {text!r}: the key must be section.key" +
                        _nearest(key, all_keys()))
    sec, sub = key.split(".", 1)
    if sec not in SECTIONS:
        raise SpecError(f"unknown section '{sec}' in --set {text!r}" +
                        _nearest(sec, list(SECTIONS)))
    names = [f.name for f in fields(SECTIONS[sec])]
    if sub not in names:
        raise SpecError(f"unknown key '{key}'" + _nearest(key, all_keys()))
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def builtin_cases() -> dict[str, Path]:
    """Built-in case names and their files."""
    return {p.stem: p for p in sorted(DATA_DIR.glob("*.toml"))}


def load_case(case: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> CaseSpec:
    """Load a built-in case by name or a TOML file by path, apply ``--set`` overrides.

    Raises :class:`SpecError` (one line) for an unknown case, a malformed file,
    an unknown key or a value out of range.
    """
    builtins = builtin_cases()
    path = builtins.get(str(case))
    if path is None:
        p = Path(case)
        if p.suffix == ".toml" or p.exists():
            if not p.is_file():
                raise SpecError(f"case file '{case}' does not exist")
            path = p
        else:
            raise SpecError(f"unknown case '{case}'" + _nearest(str(case), list(builtins)))
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"{path}: cannot be read ({exc})") from None
    for text in overrides:
        key, value = parse_override(text)
        sec, sub = key.split(".", 1)
        section = data.setdefault(sec, {})
        if not isinstance(section, dict):
            raise SpecError(f"[{sec}] in {path} must be a table")
        section[sub] = value
    return spec_from_dict(data, source=str(path))
