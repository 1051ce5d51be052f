"""The Bate & Burkert (1997) reproduction: which runs each figure needs, at full and at
quick resolution, and the times its panels show.

A run is named once and shared by every figure that uses it (the N = 1e4 run is in
Figs. 5 and 6, the N = 8e4 run in Figs. 4 and 5).  Every run keeps snapshots only
from the first time a figure draws (``output.snapshot_from``), one per
``output.every``, so the panels fall on written states.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Snapshot cadence of the bb93 runs: every 0.01 t_ff from 1.0 t_ff on.
_BB93_OUT = ("output.snapshot_every=0.01", "output.snapshot_from=1.0")
#: The bar runs: every 0.005 t_ff from 1.25 t_ff on (the case's own cadence).
_BAR_OUT = ("output.snapshot_every=0.005", "output.snapshot_from=1.25")
#: Fig. 2 runs end once the runaway collapse is plain [g/cm^3].
BB79_RHO_STOP = 2e-11


@dataclass(frozen=True)
class RunDef:
    """One run of the reproduction: case, solver, overrides and a plot label."""

    name: str
    case: str
    solver: str
    overrides: tuple[str, ...]
    label: str


@dataclass(frozen=True)
class Figure:
    """One figure: its runs (by name), the times its slice panels show [t_ff] and the
    half-width of those panels in cloud radii."""

    key: str
    title: str
    runs: tuple[str, ...]
    times: tuple[float, ...] = ()
    half_width: float = 0.2


FIGURES: dict[str, Figure] = {f.key: f for f in (
    Figure("fig1", "Forces between two particles in a Jeans-mass clump (no simulation)", ()),
    Figure("fig2", "bb79, h_min = 0, 5% R, 10% R: rho_max", ("bb79-hmin0", "bb79-hmin5",
                                                             "bb79-hmin10")),
    Figure("fig3", "Grid: x-y slices", ("grid",), (1.0, 1.1, 1.15, 1.23, 1.26, 1.29)),
    Figure("fig4", "SPH high N: x-y slices", ("sph-high",), (1.0, 1.1, 1.15, 1.2, 1.26, 1.29)),
    Figure("fig5", "rho_max and rho_cen of the grid and SPH",
           ("grid", "sph-high", "sph-4e4", "sph-3e4", "sph-mid", "sph-low", "sph-low-eps1e14")),
    Figure("fig6", "SPH low N: x-y slices", ("sph-low",), (1.0, 1.1, 1.15, 1.2, 1.24, 1.29)),
    Figure("fig7", "SPH N = 2e4: x-y slices", ("sph-mid",), (1.0, 1.1, 1.15, 1.2, 1.26, 1.29)),
    Figure("fig8", "SPH low N, fixed epsilon: x-y slices", ("sph-low-eps2e14", "sph-low-eps1e14"),
           (1.1, 1.15, 1.2, 1.24, 1.27, 1.29)),
    Figure("fig9", "Barotropic bar, tau = 1, 0.3, 0.1: x-y slices",
           ("bar-tau1", "bar-tau0.3", "bar-tau0.1"), (1.27, 1.29, 1.3, 1.31, 1.315), 0.12),
)}


def _sph(name, case, n, extra=(), out=_BB93_OUT, label=""):
    return RunDef(name, case, "sph", (f"sph.n_particles={n}", *extra, *out),
                  label or f"SPH N={n:g}")


def _runs(n_low: int, n_mid: int, n_3: int, n_4: int, n_high: int, n_bb79: int,
          n_bar: int, grid: tuple[str, ...]) -> dict[str, RunDef]:
    bb93_end = ("time.t_end=1.3",)
    r = [
        RunDef("grid", "bb93", "grid", (*grid, *_BB93_OUT, "time.t_end=1.29"), "grid"),
        _sph("sph-low", "bb93", n_low, bb93_end),
        _sph("sph-low-eps1e14", "bb93", n_low, ("sph.epsilon=1e14", *bb93_end),
             label=f"SPH N={n_low:g}, eps=1e14 cm"),
        _sph("sph-low-eps2e14", "bb93", n_low, ("sph.epsilon=2e14", *bb93_end),
             label=f"SPH N={n_low:g}, eps=2e14 cm"),
        _sph("sph-mid", "bb93", n_mid, bb93_end),
        _sph("sph-3e4", "bb93", n_3, bb93_end),
        _sph("sph-4e4", "bb93", n_4, bb93_end),
        _sph("sph-high", "bb93", n_high, bb93_end),
    ]
    for tag, frac in (("0", 0.0), ("5", 0.05), ("10", 0.10)):
        r.append(RunDef(f"bb79-hmin{tag}", "bb79", "sph",
                        (f"sph.n_particles={n_bb79}", f"sph.h_min={frac * 3.2e16:g}",
                         f"time.rho_stop={BB79_RHO_STOP:g}", "output.snapshot_every=0.05"),
                        f"SPH N={n_bb79:g}, h_min={tag}% R" if frac else
                        f"SPH N={n_bb79:g}, no h_min"))
    for tau in ("1", "0.3", "0.1"):
        r.append(RunDef(f"bar-tau{tau}", "bb93_bar", "sph",
                        (f"sph.n_particles={n_bar}", f"eos.tau={tau}", *_BAR_OUT),
                        f"SPH N={n_bar:g}, tau={tau}"))
    # runs of the same resolution share one folder name but keep distinct definitions
    return {d.name: d for d in r}


#: The paper's resolutions.  The grid solves z >= 0 only (the initial state is
#: mirror-symmetric about the equator, and so is every later one up to round-off).
FULL = _runs(10_000, 20_000, 30_000, 40_000, 80_000, 8_000, 80_000,
             ("grid.mirror_z=true",))
#: Every figure at reduced resolution: 6.5 minutes on two idle cores.
QUICK = _runs(4_000, 8_000, 10_000, 12_000, 16_000, 2_000, 8_000,
              ("grid.base_cells=32", "grid.levels=2", "grid.sub_nx=64", "grid.sub_ny=64",
               "grid.sub_nz=32", "grid.mirror_z=true"))


def runs_for(figures: list[str], quick: bool) -> list[RunDef]:
    """The runs the given figures need (each once, in the order first needed)."""
    table = QUICK if quick else FULL
    names: list[str] = []
    for key in figures:
        for name in FIGURES[key].runs:
            if name not in names:
                names.append(name)
    return [table[n] for n in names]
