"""Run folders with closed-form curves and clump snapshots, for testing the compare layer."""

import h5py
import numpy as np

from cases.runfolder import SERIES_VARIABLES, RunWriter
from cases.spec import load_case

SPEC = load_case("bb93")
TFF = SPEC.time.t_ff_quoted


def rho_curve(t, shift=0.0):
    """log10 rho_max rises linearly from -17 at 1.0 to -13 at 1.2 (shifted by ``shift``)."""
    return 10 ** (-17 + 20 * np.clip(t - 1.0 - shift, 0, None))


def write_run(path, solver, shift=0.0, resolution="x", t_end=1.3, snapshots=(), spec=None,
              extra=None):
    """A run whose rho_max follows :func:`rho_curve`; ``extra(t)`` adds series variables."""
    spec = spec or SPEC
    attrs = {"rho_crit": 1e-15} if solver == "sph" else {}
    w = RunWriter(path, spec, solver, resolution, attrs=attrs)
    for t in np.arange(0.9, t_end + 1e-9, 0.01):
        row = {k: 1.0 for k in SERIES_VARIABLES}
        row.update(t=t * TFF, t_tff=t, rho_max=rho_curve(t, shift),
                   rho_cen=0.5 * rho_curve(t, shift), mass=2e33, wall_s=t)
        if extra is not None:
            row.update(extra(t))
        if solver == "sph":
            row["mass_above_rho_crit"] = 2e33 * (0.01 if rho_curve(t, shift) >= 1e-15 else 0.0)
        w.append(row, flush=False)
    for i, t in enumerate(snapshots):
        write_snapshot(w.snapshot_path(i), solver, t)
    w.close(extra={"cpu_s": 10.0 * t_end, "peak_rss_mb": 100.0})
    return path


def write_snapshot(path, solver, t_tff, n_clumps=2):
    r = SPEC.cloud.radius
    sigma = 0.012 * r
    centres = np.array([[-4 * sigma, 0, 0], [4 * sigma, 0, 0]])[:n_clumps]
    with h5py.File(path, "w") as f:
        if solver == "sph":
            rng = np.random.default_rng(0)
            pos = np.concatenate([c + sigma * rng.standard_normal((3000, 3)) for c in centres])
            h = np.full(pos.shape[0], 0.3 * sigma)
            g = f.create_group("PartType0")
            g["Coordinates"] = pos
            g["Velocities"] = np.zeros_like(pos)
            g["Masses"] = np.full(pos.shape[0], 0.02 * 2e33 / 3000)
            g["SmoothingLength"] = h
            g["Density"] = np.ones(pos.shape[0])
            f.create_group("Header").attrs["Time"] = t_tff * TFF
        else:
            n, half = 64, 0.25 * r
            dx = 2 * half / n
            ax = -half + (np.arange(n) + 0.5) * dx
            x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
            rho = np.zeros_like(x)
            for c in centres:
                rho += 0.02 * 2e33 / ((2 * np.pi) ** 1.5 * sigma**3) * np.exp(
                    -((x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2) / (2 * sigma**2))
            g = f.create_group("level_00")
            g.attrs["origin"] = [-half] * 3
            g.attrs["dx"] = dx
            g["rho"] = rho
            for v in ("vx", "vy", "vz"):
                g[v] = np.zeros_like(rho)
            f.attrs["t"] = t_tff * TFF


