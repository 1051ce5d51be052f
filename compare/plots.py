"""Figures for papers: the Fig. 5 layout (rho_max, rho_cen against t/t_ff) and
Fig. 3/4-style density slices with velocity arrows."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from cases import registry  # noqa: E402
from cases.runfolder import Run  # noqa: E402
from cases.window import Window  # noqa: E402

from .fields import snapshot_format  # noqa: E402
from .guard import guard_broken_at, guard_label  # noqa: E402
from .report import run_label, snapshot_near  # noqa: E402

#: Spacing of the density contours of the slice panels [dex].
CONTOUR_STEP_DEX = 0.25



def run_style(run: Run) -> dict:
    """The line style of a run's method (registry entry; a plain line otherwise)."""
    entry = registry.find(run.solver)
    return dict(entry.style) if entry is not None else {"lw": 1.3}


def plot_fig5(runs: list[Run], out: Path, title: str | None = None,
              labels: list[str] | None = None) -> Path:
    """log rho_max and log rho_cen against t/t_ff for every run (paper Fig. 5 layout).

    A run with a critical density (SPH's rho_crit) draws it as a dotted line in its
    colour; every run with a resolution guard has a filled dot on its rho_max curve
    where the guard first breaks.  ``labels`` replace the runs' own labels.
    Writes ``out`` (PNG) and returns it.
    """
    fig, axes = plt.subplots(2, 1, figsize=(6.5, 8), sharex=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    ci = 0
    for i, run in enumerate(runs):
        ds = run.series
        style = run_style(run)
        if "color" not in style:  # methods without a colour: one colour per run
            style["color"] = colours[ci % len(colours)]
            ci += 1
        label = labels[i] if labels else run_label(run)
        t = ds["t_tff"].values
        axes[0].plot(t, np.log10(ds["rho_max"].values), label=label, **style)
        axes[1].plot(t, np.log10(ds["rho_cen"].values), label=label, **style)
        if "rho_crit" in ds.attrs:
            axes[0].axhline(np.log10(float(ds.attrs["rho_crit"])), color=style["color"],
                            ls=":", lw=1)
        tg = guard_broken_at(run)
        if tg is not None:  # the resolution guard breaks: a dot on the rho_max curve
            axes[0].plot([tg], [np.interp(tg, t, np.log10(ds["rho_max"].values))], "o",
                         color=style["color"], ms=6, mec="w" if style["color"] == "k" else None)
    axes[0].set_ylabel(r"log $\rho_{\max}$ [g cm$^{-3}$]")
    axes[1].set_ylabel(r"log $\rho_{\rm cen}$ [g cm$^{-3}$]")
    axes[1].set_xlabel(r"$t / t_{\rm ff}$")
    axes[0].legend(fontsize=8, loc="upper left")
    if title:
        axes[0].set_title(title)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=150)
    plt.close(fig)
    return out


def slice_fields(path: Path, run: Run, half_width: float, cells: int = 128):
    """Density, velocity and the 'heavy' mask on the z = 0 plane of a snapshot.

    Returns (x [cm], y [cm], rho (n, n), vx, vy, heavy (n, n) bool): heavy is where the
    method's resolution guard is broken (SPH: rho > rho_crit; grid: J > heating_eta
    without heating).  The plane sits a millionth of a cell above z = 0, so that a mesh
    whose cell faces lie on z = 0 is sampled on one side.
    """
    dx = 2 * half_width / cells
    w = Window((half_width, half_width, 0.5 * dx), (cells, cells, 1), (0.0, 0.0, 1e-6 * dx))
    fmt = snapshot_format(path, run.solver)
    f = fmt.sample(path, w, ("rho", "vx", "vy"), smoothing=0.5 * w.dx)
    heavy = fmt.guard(path, w, run.series.attrs, run.spec, smoothing=0.5 * w.dx) > 1.0
    return (w.centres(0), w.centres(1), f["rho"][:, :, 0], f["vx"][:, :, 0], f["vy"][:, :, 0],
            heavy[:, :, 0])


def plot_slices(runs: list[Run], times: list[float], out: Path, half_width: float | None = None,
                cells: int = 128, labels: list[str] | None = None,
                wrap: int | None = None, title: str | None = None) -> Path:
    """Fig. 3/4-style panels: rows = runs, columns = times; log rho contours
    (``CONTOUR_STEP_DEX``), velocity arrows and the heavy contour (rho_crit for SPH,
    J = heating_eta without heating for the grid).  With one run and ``wrap``, the
    times fill rows of ``wrap`` panels (the paper's 2 x 3 layout)."""
    panels = [(i, t) for i in range(len(runs)) for t in times]
    if wrap and len(runs) == 1:
        nc = min(wrap, len(times))
        nr = -(-len(times) // nc)
    else:
        nr, nc = len(runs), len(times)
    fig, axes = plt.subplots(nr, nc, figsize=(2.6 * nc, 2.6 * nr), squeeze=False)
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)
    for k, (i, t) in enumerate(panels):
        run = runs[i]
        r, c = divmod(k, nc)
        hw = half_width if half_width is not None else 0.2 * run.spec.cloud.radius
        ax = axes[r, c]
        ax.set_aspect("equal")
        ax.tick_params(labelsize=6, labelbottom=r == nr - 1, labelleft=c == 0)
        snap = snapshot_near(run, t)
        if c == 0 and not (wrap and len(runs) == 1 and r > 0):
            ax.set_ylabel(labels[i] if labels else run_label(run), fontsize=8)
        if r == 0 or (wrap and len(runs) == 1):
            ax.set_title(f"t = {t:g} t$_{{ff}}$", fontsize=9)
        if snap is None:
            ax.text(0.5, 0.5, "no snapshot", ha="center", va="center",
                    transform=ax.transAxes, fontsize=8)
            continue
        x, y, rho, vx, vy, heavy = slice_fields(snap, run, hw, cells)
        au = 1.496e13
        lr = np.log10(np.maximum(rho, 1e-30))
        lo = np.floor(np.nanmin(lr[np.isfinite(lr) & (rho > 0)]) * 2) / 2 if np.any(
            rho > 0) else -20
        levels = np.arange(max(lo, np.nanmax(lr) - 4.0), np.nanmax(lr) + 0.01,
                           CONTOUR_STEP_DEX)
        ax.imshow(lr.T, origin="lower", cmap="Greys", alpha=0.35,
                  extent=(x[0] / au, x[-1] / au, y[0] / au, y[-1] / au),
                  vmin=levels[0] if levels.size else None)
        if levels.size >= 2:
            ax.contour(x / au, y / au, lr.T, levels=levels, colors="k", linewidths=0.5,
                       negative_linestyles="solid")
        if np.any(heavy):
            ax.contour(x / au, y / au, heavy.T.astype(float), levels=[0.5], colors="r",
                       linewidths=2.0)
        s = max(cells // 16, 1)
        speed = np.hypot(vx[::s, ::s], vy[::s, ::s])
        if np.any(np.nan_to_num(speed) > 0):
            ax.quiver(x[::s] / au, y[::s] / au, vx[::s, ::s].T, vy[::s, ::s].T, scale=None,
                      width=0.004, color="0.4")
    guards = ", ".join(dict.fromkeys(f"{g} > 1" for g in map(guard_label, runs) if g))
    fig.text(0.5, 0.005, f"x, y [AU]; contours every {CONTOUR_STEP_DEX} dex in density; red: "
             f"the resolution guard is broken ({guards or 'none'})", ha="center", fontsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out


def plot_rho_max(runs: list[Run], out: Path, labels: list[str] | None = None,
                 title: str | None = None) -> Path:
    """log rho_max against t/t_ff, one line per run (the paper's Fig. 2)."""
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    styles = ("-", ":", "--", "-.")
    for i, run in enumerate(runs):
        ds = run.series
        ax.plot(ds["t_tff"].values, np.log10(ds["rho_max"].values), styles[i % len(styles)],
                color="k", lw=1.3, label=labels[i] if labels else run_label(run))
    ax.set_xlabel(r"$t / t_{\rm ff}$")
    ax.set_ylabel(r"log $\rho_{\max}$ [g cm$^{-3}$]")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=10)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=150)
    plt.close(fig)
    return out
