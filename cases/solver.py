"""The solver interface: everything the run loop, compare and the studies ask of a method.

A method enters sphgrid as a :class:`SolverEntry` (found through the ``sphgrid.solvers``
entry-point group, see :mod:`cases.registry`) that builds a :class:`Solver` from a
case spec and reads the method's snapshots through a :class:`SnapshotFormat`.
Every member the rest of the code uses is declared here; the defaults are what a
method that has nothing to say on a point answers, so a new method writes only what
differs.  Quantities crossing this interface are cgs; times in seconds.

The resolution guard is one mechanism for every method: a dimensionless ratio
that exceeds 1 where the method no longer resolves the physics (SPH: rho_max over
the critical density of Bate & Burkert 1997, eq. 7; grid: the largest Jeans number
without heating over eta_p, Truelove et al. 1997).  The run loop writes it to
series.nc as ``guard_ratio``, reports its first crossing in run.log, and the plots
mark it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from .checkpoint import state_nbytes
from .errors import NumericalFailure
from .sinks import SinkState
from .spec import CaseSpec
from .window import Window

__all__ = ["Solver", "SolverEntry", "SnapshotFormat", "Guard", "ResolutionAxis",
           "BuildOption", "NumericalFailure"]


class Solver:
    """Base class of a solver: one method advancing one case.

    Class attributes
    ----------------
    name : str
        The registry name ('sph', 'grid', ...).
    unit : str
        What one element update counts ('particles', 'cells'), for progress lines.

    Instance attributes
    -------------------
    t : float
        Current time [s].
    steps : int
        Steps taken.
    timing : dict[str, float]
        Wall seconds spent in each part of the steps so far; keys end in
        ``_seconds`` (status.json and run.log show the split).
    """

    name: ClassVar[str] = "solver"
    unit: ClassVar[str] = "elements"
    #: True when :meth:`checkpoint_state` and :meth:`restore_state` are implemented.
    supports_checkpoints: ClassVar[bool] = False

    t: float = 0.0
    steps: int = 0
    timing: dict[str, float] = {}  # replaced per instance by solvers that time their parts

    # --- required --------------------------------------------------------------------
    def step(self, t_stop: float) -> int:
        """Advance by one step, never beyond ``t_stop`` [s]; return element updates."""
        raise NotImplementedError

    def diagnostics(self) -> dict[str, float]:
        """Current values of every series variable except t, t_tff, wall_s,
        guard_ratio, n_sinks and sink_mass (cgs): at least rho_max, rho_cen [g/cm^3],
        mass [g], e_kin, e_grav, e_therm [erg], l_z [g cm^2/s]; a method may add its own.
        With sinks, ``mass`` (and momentum and l_z where reported) is the total of gas
        and sinks (the sinks' orbital angular momentum plus their spin)."""
        raise NotImplementedError

    @property
    def rho_max(self) -> float:
        """Largest density now [g/cm^3] (progress lines, ``time.rho_stop``)."""
        raise NotImplementedError

    def write_snapshot(self, path: str | Path, attrs: dict[str, Any]) -> None:
        """Write the current state to ``path`` in the format of the entry's
        :class:`SnapshotFormat` (atomically: a temporary name, then a rename)."""
        raise NotImplementedError

    def resolution(self) -> str:
        """A short label of the resolution, e.g. 'N=10000' or 'base=64,levels=2'."""
        raise NotImplementedError

    # --- optional, with defaults -----------------------------------------------------
    def series_attrs(self) -> dict[str, Any]:
        """Extra attributes of series.nc (method parameters)."""
        return {}

    def progress(self) -> dict[str, Any]:
        """Extra fields for the progress line."""
        return {}

    def check_state(self) -> None:
        """Raise :class:`NumericalFailure` for a state that cannot be continued."""

    @property
    def dt_min(self) -> float:
        """The shortest time step the solver needs now [s] (compared with time.dt_floor)."""
        return math.inf

    def dt_min_where(self) -> str:
        """Where :attr:`dt_min` is set (element and position), for the failure message."""
        return "the solver"

    def guard_ratio(self) -> float:
        """The resolution guard now: > 1 where the method no longer resolves the physics
        (see the module docstring); NaN for a method without a guard."""
        return math.nan

    def guard_where(self) -> str:
        """Where and by how much the guard is broken (called once, when it first is)."""
        return ""

    def sinks(self) -> SinkState:
        """The sink particles now (cgs, :class:`cases.sinks.SinkState`); the run loop
        writes ``n_sinks``, ``sink_mass`` and the per-sink record from it. A method
        with sinks returns them also when they are off (then empty); the checkpoint
        state must carry them (``SinkState.to_arrays``) for a bit-identical resume."""
        return SinkState.empty()

    def events(self) -> list[str]:
        """Messages since the last call that the run loop prints and logs."""
        return []

    def attach_log(self, sink: Callable[[str], None]) -> None:
        """Receive a function that appends a line to run.log (for per-step statistics)."""

    def checkpoint_state(self) -> dict[str, Any]:
        """The whole state as a dict of arrays and scalars (bit-for-bit restart)."""
        raise NotImplementedError(f"the {self.name} solver does not write checkpoints")

    def restore_state(self, state: dict[str, Any]) -> None:
        """Continue from :meth:`checkpoint_state`."""
        raise NotImplementedError(f"the {self.name} solver cannot resume from checkpoints")

    def snapshot_nbytes(self) -> int:
        """Bytes a snapshot will take (for the free-space check before writing one)."""
        if self.supports_checkpoints:
            return state_nbytes(self.checkpoint_state())
        return 1 << 20


@dataclass(frozen=True)
class Guard:
    """What a method's resolution guard measures.

    ``ratio`` names the quantity (e.g. 'rho_max / rho_crit'); ``meaning`` says in
    words what a ratio above 1 means; ``reference`` cites where the limit comes from.
    ``limit_text(attrs, spec)`` describes the limit of one run (e.g. 'rho_crit =
    6.6e-16 g/cm^3'); ``from_series(series, spec)`` recomputes the ratio per series
    row for series written before ``guard_ratio`` existed (None: cannot).
    """

    ratio: str
    meaning: str
    reference: str
    limit_text: Callable[[Mapping[str, Any], CaseSpec], str]
    from_series: Callable[[Any, CaseSpec], np.ndarray | None] = lambda series, spec: None


@dataclass(frozen=True)
class ResolutionAxis:
    """The case key a convergence study varies for a method.

    ``key`` the case key ('sph.n_particles'); ``flag`` the study option suffix
    (``--sph-n``: 'n'); ``symbol`` the label ('N' gives 'N=10000'); ``folder`` the
    run folder prefix ('N' gives 'sph-N10000'); ``help`` the option's help text.
    """

    key: str
    flag: str
    symbol: str
    folder: str
    help: str


@dataclass(frozen=True)
class BuildOption:
    """A keyword of ``SolverEntry.build`` that the command line exposes (``flag``)."""

    name: str
    flag: str
    metavar: str
    help: str


class SnapshotFormat:
    """The one reader of a method's snapshot files (cgs).

    ``sample`` puts fields on a :class:`~cases.window.Window`: 'rho' [g/cm^3] and
    'vx', 'vy', 'vz' [cm/s] (mass-weighted for particles); ``guard`` the method's
    resolution-guard ratio on the window's cells.
    """

    name: ClassVar[str] = "snapshot"

    def can_open(self, path: str | Path) -> bool:
        """True when ``path`` is a snapshot of this format."""
        raise NotImplementedError

    def time(self, path: str | Path) -> float:
        """The snapshot's time [s]."""
        raise NotImplementedError

    def sample(self, path: str | Path, window: Window, fields: tuple[str, ...] = ("rho",),
               smoothing: float | None = None) -> dict[str, np.ndarray]:
        """Fields on the window's cells, each of shape ``window.cells``.

        ``smoothing`` [cm]: the smallest scale a particle is spread over (default the
        window's cell size); a mesh ignores it."""
        raise NotImplementedError

    def guard(self, path: str | Path, window: Window, attrs: Mapping[str, Any],
              spec: CaseSpec, smoothing: float | None = None) -> np.ndarray:
        """The resolution-guard ratio on the window's cells (> 1: not resolved); all
        NaN for a method without a guard. ``attrs`` are the run's series attributes."""
        return np.full(window.cells, np.nan)

    def total_mass(self, path: str | Path) -> float:
        """The mass in the snapshot [g]."""
        raise NotImplementedError

    def elements(self, path: str | Path) -> dict[str, np.ndarray]:
        """The snapshot's mass elements (particles, or the cells no finer level covers):
        ``pos`` (M, 3) [cm], ``mass`` (M,) [g], ``rho`` (M,) [g/cm^3]."""
        raise NotImplementedError


@dataclass(frozen=True)
class SolverEntry:
    """Everything sphgrid knows about a method: a registry entry.

    Attributes
    ----------
    name : str
        Registry name, also the run folder's ``solver`` ('sph').
    title : str
        Human name for legends and tables ('SPH').
    build : callable
        ``build(spec, **options) -> Solver``.
    axis : ResolutionAxis
        The convergence axis.
    memory_bytes : callable
        ``memory_bytes(spec) -> int``: estimated peak memory of a run [bytes].
    snapshots : SnapshotFormat
        The reader of the method's snapshots.
    guard : Guard or None
        The resolution guard (None: the method has none).
    style : dict
        Matplotlib line style of the method's curves; without 'color' each run of the
        method takes the next colour of the cycle.
    marker : str
        Matplotlib marker of the method's points.
    reference_rank : int
        Order of preference as the default reference of a comparison (lowest first).
    order : int
        Display order in tables and option lists (lowest first).
    options : tuple of BuildOption
        Keywords of ``build`` the command line offers.
    resolution_length : callable or None
        ``resolution_length(spec) -> float``: the method's resolution length [cm], the h
        of a Richardson extrapolation over its resolution sequence (None: none).
    """

    name: str
    title: str
    build: Callable[..., Solver]
    axis: ResolutionAxis
    memory_bytes: Callable[[CaseSpec], int]
    snapshots: SnapshotFormat
    guard: Guard | None = None
    style: dict[str, Any] = field(default_factory=dict)
    marker: str = "o"
    reference_rank: int = 10
    order: int = 10
    options: tuple[BuildOption, ...] = ()
    resolution_length: Callable[[CaseSpec], float] | None = None

    def resolution_value(self, spec: CaseSpec) -> float:
        """The numeric resolution of a run of this method on ``spec`` (its axis key)."""
        return float(spec.flat()[self.axis.key])

    def resolution_text(self, spec: CaseSpec) -> str:
        """'sph.n_particles = 10000': the axis key and its value in ``spec``."""
        return f"{self.axis.key} = {spec.flat()[self.axis.key]}"
