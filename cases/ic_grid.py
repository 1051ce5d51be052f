"""Grid initial conditions per nested level: cell-averaged density, face velocities.

Density: rho0 [1 + A cos(2 phi)] inside the cloud, ``ambient_density * rho0``
outside, averaged over ``SUBSAMPLE^3`` points per cell so that cells cut by the
cloud surface hold the right mass.  Velocities live on the faces of the
staggered mesh: v_x on x-faces, etc.; the cloud rotates rigidly about z and the
ambient medium is at rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .derived import rho0
from .geometry import LevelGeometry, level_geometries
from .spec import CaseSpec

#: Sub-samples per cell and axis for the cell average of the density.
SUBSAMPLE = 4


@dataclass
class LevelFields:
    """Fields of one level (cgs): rho (nx, ny, nz); vx (nx+1, ny, nz); vy (nx, ny+1, nz);
    vz (nx, ny, nz+1)."""

    geometry: LevelGeometry
    rho: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    vz: np.ndarray


def cloud_density(x, y, z, spec: CaseSpec):
    """Initial density [g/cm^3] at points (broadcasting arrays, cm)."""
    r2 = x * x + y * y + z * z
    rc2 = x * x + y * y
    with np.errstate(invalid="ignore", divide="ignore"):
        cos2phi = np.where(rc2 > 0, (x * x - y * y) / np.where(rc2 > 0, rc2, 1.0), 0.0)
    r0 = rho0(spec)
    inside = r2 < spec.cloud.radius**2
    return np.where(inside, r0 * (1.0 + spec.cloud.amplitude * cos2phi),
                    spec.grid.ambient_density * r0)


def cell_averaged_density(geo: LevelGeometry, spec: CaseSpec) -> np.ndarray:
    """Cell-averaged initial density on one level, shape geo.shape [g/cm^3]."""
    s = SUBSAMPLE
    offs = (np.arange(s) + 0.5) / s
    out = np.zeros(geo.shape)
    z = (geo.origin[2] + (np.arange(geo.shape[2])[:, None] + offs[None, :]) * geo.dx).ravel()
    for i in range(geo.shape[0]):
        x = geo.origin[0] + (i + offs) * geo.dx
        y = (geo.origin[1] + (np.arange(geo.shape[1])[:, None] + offs[None, :]) * geo.dx).ravel()
        rho = cloud_density(x[:, None, None], y[None, :, None], z[None, None, :], spec)
        rho = rho.reshape(s, geo.shape[1], s, geo.shape[2], s).mean(axis=(0, 2, 4))
        out[i] = rho
    return out


def face_velocities(geo: LevelGeometry, spec: CaseSpec):
    """Rigid rotation Omega x r on the faces inside the cloud, zero outside [cm/s]."""
    om = spec.cloud.omega
    r2max = spec.cloud.radius**2
    xc, yc, zc = (geo.centres(a) for a in range(3))
    xf, yf, zf = (geo.faces(a) for a in range(3))
    inside_x = xf[:, None, None] ** 2 + yc[None, :, None] ** 2 + zc[None, None, :] ** 2 < r2max
    vx = np.where(inside_x, -om * yc[None, :, None] * np.ones_like(xf)[:, None, None], 0.0)
    inside_y = xc[:, None, None] ** 2 + yf[None, :, None] ** 2 + zc[None, None, :] ** 2 < r2max
    vy = np.where(inside_y, om * xc[:, None, None] * np.ones_like(yf)[None, :, None], 0.0)
    vz = np.zeros((geo.shape[0], geo.shape[1], geo.shape[2] + 1))
    return vx, vy, vz


def make_grid_levels(spec: CaseSpec) -> list[LevelFields]:
    """Initial fields on every level of the spec's hierarchy, base first."""
    out = []
    for geo in level_geometries(spec):
        rho = cell_averaged_density(geo, spec)
        vx, vy, vz = face_velocities(geo, spec)
        out.append(LevelFields(geo, rho, vx, vy, vz))
    return out


def sphere_box_volume(radius: float, lower, upper, n: int = 4000) -> float:
    """Volume [cm^3] of a sphere at the origin inside an axis-aligned box (numerical).

    Integrates the area of the disc slice clipped to the box rectangle over z
    (midpoint rule with ``n`` slices, plus exact rectangle-disc areas).
    """
    z0, z1 = max(lower[2], -radius), min(upper[2], radius)
    if z1 <= z0:
        return 0.0
    zs = z0 + (np.arange(n) + 0.5) * (z1 - z0) / n
    total = 0.0
    for z in zs:
        a = np.sqrt(max(radius**2 - z * z, 0.0))
        total += _disc_rect_area(a, lower[0], upper[0], lower[1], upper[1])
    return total * (z1 - z0) / n


def _disc_rect_area(a: float, x0: float, x1: float, y0: float, y1: float, n: int = 2000) -> float:
    xa, xb = max(x0, -a), min(x1, a)
    if xb <= xa:
        return 0.0
    xs = xa + (np.arange(n) + 0.5) * (xb - xa) / n
    h = np.sqrt(np.maximum(a * a - xs * xs, 0.0))
    lo = np.maximum(-h, y0)
    hi = np.minimum(h, y1)
    return float(np.sum(np.maximum(hi - lo, 0.0)) * (xb - xa) / n)
