"""SPH initial conditions: equal-mass particles on a lattice cut to a sphere.

``sph.particles`` picks the unperturbed positions: ``lattice`` (the default:
``sph.lattice`` cut to the sphere), ``glass`` (a relaxed periodic glass,
``cases.ic_glass``, cut to the sphere the same way) or ``random`` (uniform in the
sphere, seed ``RANDOM_SEED``).  The m=2 perturbation rho = rho0 [1 + A cos(2 phi)]
is applied to any of them by moving each particle in azimuth so that the
cumulative mass in phi follows the perturbed profile (masses stay equal), and the
cloud rotates rigidly about z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .derived import cloud_mass
from .ic_glass import glass_cube
from .spec import CaseSpec

#: Seed of ``sph.particles = "random"``.
RANDOM_SEED = 1997
#: Side of the glass cube cut to the sphere, in cloud diameters.
GLASS_BOX = 1.05


@dataclass(frozen=True)
class Particles:
    """Particle state in cgs: pos, vel (N, 3) [cm, cm/s], mass (N,) [g]."""

    pos: np.ndarray
    vel: np.ndarray
    mass: np.ndarray

    @property
    def n(self) -> int:
        """Number of particles."""
        return self.mass.size


def lattice(kind: str, spacing: float, half_width: float) -> np.ndarray:
    """Points of a cubic, body-centred cubic or hcp lattice filling a cube, (M, 3) [cm].

    ``spacing`` is chosen so that each point occupies a volume ``spacing^3``.
    """
    if kind == "cubic":
        n = int(math.ceil(half_width / spacing)) + 1
        ax = (np.arange(-n, n) + 0.5) * spacing
        x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
        return np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    if kind == "bcc":
        a = spacing * 2.0 ** (1.0 / 3.0)  # two points per cube of side a
        n = int(math.ceil(half_width / a)) + 1
        ax = (np.arange(-n, n) + 0.5) * a
        x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
        corners = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
        return np.vstack([corners, corners + 0.5 * a]) - 0.25 * a
    if kind == "hcp":
        # nearest-neighbour distance a with volume per point a^3 / sqrt(2) = spacing^3
        a = spacing * 2.0 ** (1.0 / 6.0)
        dy = a * math.sqrt(3.0) / 2.0
        dz = a * math.sqrt(2.0 / 3.0)
        nx = int(math.ceil(half_width / a)) + 2
        ny = int(math.ceil(half_width / dy)) + 2
        nz = int(math.ceil(half_width / dz)) + 2
        i, j, k = np.meshgrid(np.arange(-nx, nx), np.arange(-ny, ny), np.arange(-nz, nz),
                              indexing="ij")
        x = a * (i + 0.5 * (j % 2) + 0.5 * (k % 2))
        y = dy * (j + (k % 2) / 3.0)
        z = dz * k
        pts = np.column_stack([x.ravel(), y.ravel(), z.ravel()]).astype(np.float64)
        return pts - pts.mean(axis=0) + 0.25 * a  # break the origin symmetry a little
    raise ValueError(f"unknown lattice {kind!r}")


def perturbed_azimuth(phi0: np.ndarray, amplitude: float) -> np.ndarray:
    """Solve phi + (A/2) sin(2 phi) = phi0 for phi (Newton), the m=2 azimuthal remap.

    The cumulative mass of rho0 [1 + A cos 2phi] in azimuth is proportional to
    phi + (A/2) sin 2phi; uniformly spaced phi0 map to the perturbed phi.
    """
    phi = phi0.copy()
    for _ in range(50):
        f = phi + 0.5 * amplitude * np.sin(2.0 * phi) - phi0
        phi -= f / (1.0 + amplitude * np.cos(2.0 * phi))
        if np.max(np.abs(f)) < 1e-14:
            break
    return phi


def random_sphere(n: int, radius: float, seed: int = RANDOM_SEED) -> np.ndarray:
    """``n`` points uniformly distributed in a sphere of ``radius`` [cm], (n, 3)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    return d * (radius * rng.random(n) ** (1.0 / 3.0))[:, None]


def glass_points(n: int, n_neigh: int, radius: float) -> np.ndarray:
    """A glass cube of side ``GLASS_BOX * 2 radius`` centred on the origin holding ``n``
    particles per sphere volume, (M, 3) [cm] (``cases.ic_glass``)."""
    side = GLASS_BOX * 2.0 * radius
    m = int(math.ceil(n * side**3 / (4.0 / 3.0 * math.pi * radius**3)))
    return (glass_cube(m, n_neigh) - 0.5) * side


def make_particles(spec: CaseSpec) -> Particles:
    """Equal-mass particles for the spec's cloud: exactly ``sph.n_particles`` of them."""
    n = spec.sph.n_particles
    r_cloud = spec.cloud.radius
    if spec.sph.particles == "random":
        pos = random_sphere(n, r_cloud)
    else:
        if spec.sph.particles == "glass":
            pts = glass_points(n, spec.sph.n_neigh, r_cloud)
        else:
            spacing = (4.0 / 3.0 * math.pi * r_cloud**3 / n) ** (1.0 / 3.0)
            pts = lattice(spec.sph.lattice, spacing, 1.2 * r_cloud)
        r = np.sqrt(np.sum(pts**2, axis=1))
        order = np.argsort(r, kind="stable")
        pos = pts[order[:n]].copy()
    if spec.cloud.amplitude > 0:
        rc = np.hypot(pos[:, 0], pos[:, 1])
        phi0 = np.arctan2(pos[:, 1], pos[:, 0])
        phi = perturbed_azimuth(phi0, spec.cloud.amplitude)
        pos[:, 0] = rc * np.cos(phi)
        pos[:, 1] = rc * np.sin(phi)
    om = spec.cloud.omega
    vel = np.zeros_like(pos)
    vel[:, 0] = -om * pos[:, 1]
    vel[:, 1] = om * pos[:, 0]
    mass = np.full(n, cloud_mass(spec) / n)
    return Particles(pos=pos, vel=vel, mass=mass)


def m2_amplitude(pos: np.ndarray, mass: np.ndarray) -> float:
    """Measured m=2 amplitude 2 |sum m e^{2 i phi}| / sum m of a mass distribution."""
    phi = np.arctan2(pos[:, 1], pos[:, 0])
    return float(2.0 * abs(np.sum(mass * np.exp(2j * phi))) / np.sum(mass))
