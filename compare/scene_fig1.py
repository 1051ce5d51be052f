"""The Fig. 1 scene of Bate & Burkert (1997): pressure against softened gravity in a clump.

Two SPH particles i, j sit a distance r apart inside a uniform, isothermal
clump of radius R = h whose mass is one Jeans mass.  The scene is computed from
the kernels alone (no simulation):

* Clump density.  The Jeans mass of eq. (5), ``M_J = (5 c^2/(2G))^{3/2}
  (4 pi rho/3)^{-1/2}``, equals the clump mass ``(4 pi/3) rho R^3`` when
  ``G M / R = 5 c^2 / 2``, i.e. ``rho = 15 c^2 / (8 pi G R^2)`` with R = h.
* Particle mass.  Both particles carry the mass that gives them the smoothing
  length h at that density through the smoothing-length relation of the SPH
  solver, ``h = h_fact (m / rho)^{1/3}``, so ``m = rho (h / h_fact)^3``
  (h_fact = 1.1435 for N_neigh = 50: about 6 particles inside R = h, 50 inside 2h).
* Pressure force (per unit mass, repulsive) from the symmetric isothermal SPH
  momentum equation with the M4 kernel of eq. (3):
  ``a_P = m (P_i/rho_i^2 + P_j/rho_j^2) |dW/dr| = 2 m c^2 / rho |dW(r, h)/dr|``.
* Gravity (per unit mass, attractive): ``a_G = G m F(r, eps) r`` with the
  kernel force function (``sph.softening.kernel_force``) or the Plummer law
  (eq. 2), for eps = h/2, h, 2h.

The ratio ``a_G / a_P = G rho F(r, eps) r / (2 c^2 |W'(r, h)|)`` depends only on
r/h and eps/h once rho is fixed as above (c, G and h cancel).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr

from cases.spec import load_case
from cases.units import G
from sph.softening import kernel_force, plummer_force

#: Softening lengths of the scene in units of h (paper: eps = h/2, h, 2h).
EPS_OVER_H = (0.5, 1.0, 2.0)
#: Softening forms drawn.
SOFTENINGS = ("plummer", "kernel")


def m4_gradient(r, h):
    """dW/dr of the M4 kernel of eq. (3), normalisation 1/(pi h^3) [cm^-4]; <= 0."""
    q = np.asarray(r, dtype=float) / h
    dw = np.where(q < 1.0, -3.0 * q + 2.25 * q**2,
                  np.where(q < 2.0, -0.75 * (2.0 - q) ** 2, 0.0))
    return dw / (np.pi * h**4)


def clump(cs: float, h: float, h_fact: float) -> dict:
    """Density [g/cm^3], clump mass [g] and particle mass [g] of the Jeans-mass clump R = h."""
    rho = 15.0 * cs**2 / (8.0 * np.pi * G * h**2)
    return {"rho": rho, "clump_mass": 4.0 / 3.0 * np.pi * rho * h**3,
            "particle_mass": rho * (h / h_fact) ** 3}


def scene(cs: float, h: float, h_fact: float, r_over_h: np.ndarray) -> xr.Dataset:
    """Pressure and gravitational accelerations between the two particles.

    Parameters
    ----------
    cs : float
        Isothermal sound speed [cm/s].
    h : float
        Smoothing length = clump radius [cm].
    h_fact : float
        Smoothing-length factor of ``h = h_fact (m/rho)^{1/3}``.
    r_over_h : (n,) array
        Separations in units of h, in (0, 2).

    Returns
    -------
    xarray.Dataset
        ``pressure`` (r_over_h) and ``gravity``, ``ratio``
        (softening, eps_over_h, r_over_h); accelerations in cm/s^2.
    """
    c = clump(cs, h, h_fact)
    r = r_over_h * h
    m = c["particle_mass"]
    pressure = 2.0 * m * cs**2 / c["rho"] * np.abs(m4_gradient(r, h))
    force = {"kernel": kernel_force, "plummer": plummer_force}
    gravity = np.empty((len(SOFTENINGS), len(EPS_OVER_H), r.size))
    for a, name in enumerate(SOFTENINGS):
        for b, e in enumerate(EPS_OVER_H):
            gravity[a, b] = [G * m * force[name](rk, e * h) * rk for rk in r]
    dims = ("softening", "eps_over_h", "r_over_h")
    ds = xr.Dataset(
        {"pressure": (("r_over_h",), pressure, {"units": "cm s-2",
                                                 "long_name": "SPH pressure acceleration"}),
         "gravity": (dims, gravity, {"units": "cm s-2",
                                     "long_name": "softened gravitational acceleration"}),
         "ratio": (dims, gravity / pressure[None, None, :], {"long_name": "gravity / pressure"})},
        coords={"softening": list(SOFTENINGS), "eps_over_h": list(EPS_OVER_H),
                "r_over_h": r_over_h},
        attrs={"cs_cm_s": cs, "h_cm": h, "h_fact": h_fact, "rho_g_cm3": c["rho"],
               "clump_mass_g": c["clump_mass"], "particle_mass_g": m, "G": G,
               "definition": "Bate & Burkert (1997) Fig. 1: Jeans-mass clump of radius h, "
                             "rho = 15 c^2/(8 pi G h^2), m = rho (h/h_fact)^3"})
    return ds


def _plot(ds: xr.Dataset, path: Path) -> None:
    """Two panels as in the paper: (a) accelerations, (b) gravity / pressure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = ds.r_over_h.values
    widths = {0.5: 2.6, 1.0: 1.6, 2.0: 0.8}  # thick: h/2, medium: h, thin: 2h (as the paper)
    styles = {"plummer": ":", "kernel": "--"}
    fig, (ax_f, ax_r) = plt.subplots(2, 1, figsize=(6.0, 8.0), sharex=True)
    ax_f.plot(x, ds.pressure, "k-", lw=1.6, label="pressure")
    for s in SOFTENINGS:
        for e in EPS_OVER_H:
            lab = f"{s}, eps = {e:g} h"
            ax_f.plot(x, ds.gravity.sel(softening=s, eps_over_h=e), "k" + styles[s],
                      lw=widths[e], label=lab)
            ax_r.plot(x, ds.ratio.sel(softening=s, eps_over_h=e), "k" + styles[s],
                      lw=widths[e], label=lab)
    ax_f.set_ylabel("acceleration between the particles [cm s$^{-2}$]")
    ax_f.legend(fontsize=7)
    ax_f.set_title("(a) Jeans-mass clump of radius h")
    ax_r.axhline(1.0, color="0.6", lw=0.8)
    ax_r.set_yscale("log")
    ax_r.set_ylim(1e-2, 1e2)
    ax_r.set_xlim(0.0, 2.0)
    ax_r.set_xlabel("separation r / h")
    ax_r.set_ylabel("gravity / pressure")
    ax_r.set_title("(b)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def key_ratios(ds: xr.Dataset) -> dict:
    """Gravity/pressure summaries: range over r < h and value at r = h, 1.5 h, per curve."""
    x = ds.r_over_h.values
    out = {}
    for s in SOFTENINGS:
        for e in EPS_OVER_H:
            ratio = ds.ratio.sel(softening=s, eps_over_h=e).values
            inner = ratio[x < 1.0]
            out[f"{s}_eps{e:g}h"] = {
                "min_r_lt_h": float(inner.min()), "max_r_lt_h": float(inner.max()),
                "at_r_h": float(np.interp(1.0, x, ratio)),
                "at_r_1.5h": float(np.interp(1.5, x, ratio)),
                "max_r_lt_1.5h": float(ratio[x < 1.5].max()),
                "min_r_lt_1.5h": float(ratio[x < 1.5].min()),
            }
    return out


def fig1(out_dir, case: str = "bb93", n_points: int = 400) -> dict:
    """Compute the Fig. 1 scene and write ``fig1.nc`` and ``fig1.png`` to ``out_dir``.

    The sound speed comes from the case's EOS and h from its ``sph.h_min``
    (1e14 cm for bb93); the ratios do not depend on either.

    Returns
    -------
    dict
        ``netcdf`` and ``png`` paths, ``rho``, ``particle_mass`` and the
        :func:`key_ratios`.
    """
    spec = load_case(case)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    h = spec.sph.h_min if spec.sph.h_min > 0 else 0.05 * spec.cloud.radius
    n_neigh = spec.sph.n_neigh
    h_fact = 0.5 * (3.0 * n_neigh / (4.0 * np.pi)) ** (1.0 / 3.0)
    r_over_h = np.linspace(0.0, 2.0, n_points + 2)[1:-1]
    ds = scene(spec.eos.cs, h, h_fact, r_over_h)
    nc = out_dir / "fig1.nc"
    png = out_dir / "fig1.png"
    ds.to_netcdf(nc, engine="h5netcdf")
    _plot(ds, png)
    return {"netcdf": str(nc), "png": str(png), "rho": ds.attrs["rho_g_cm3"],
            "particle_mass": ds.attrs["particle_mass_g"], "ratios": key_ratios(ds)}
