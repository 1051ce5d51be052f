"""The fragment finder: the same answer from particles and from grid fields."""

import h5py
import numpy as np
import pytest
from scipy.spatial import cKDTree

from cases.units import M_SUN
from cases.window import Window
from compare.fragments import find_fragments
from grid.snapshot import GridSnapshots
from sph.snapshot import SphSnapshots

R = 5e16
WINDOW = Window((0.25 * R, 0.25 * R, 0.125 * R), (64, 64, 32))
SIGMA = 0.012 * R  # clump width ~ 1.5 window cells
CLUMP_MASS = 0.02 * M_SUN


def clump_centres(n, separation):
    """n clumps on a ring of the given nearest-neighbour separation [cm] in the x-y plane."""
    if n == 1:
        return np.zeros((1, 3))
    radius = separation / (2 * np.sin(np.pi / n))
    ang = 2 * np.pi * np.arange(n) / n
    return np.column_stack([radius * np.cos(ang), radius * np.sin(ang), np.zeros(n)])


def analytic_density(points, centres):
    rho = np.zeros(points.shape[0])
    norm = CLUMP_MASS / ((2 * np.pi) ** 1.5 * SIGMA**3)
    for c in centres:
        rho += norm * np.exp(-np.sum((points - c) ** 2, axis=1) / (2 * SIGMA**2))
    return rho


def particles(centres, n_per=4000, seed=1):
    rng = np.random.default_rng(seed)
    pos = np.concatenate([c + SIGMA * rng.standard_normal((n_per, 3)) for c in centres])
    mass = np.full(pos.shape[0], CLUMP_MASS / n_per)
    d, _ = cKDTree(pos).query(pos, k=50)
    return {"pos": pos, "mass": mass, "h": 0.5 * d[:, -1]}


def sph_to_window(tmp_path, p, window):
    """The particles written as an SPH snapshot and read back onto the window."""
    path = tmp_path / "sph.hdf5"
    with h5py.File(path, "w") as f:
        f.create_group("Header").attrs["Time"] = 0.0
        g = f.create_group("PartType0")
        g["Coordinates"], g["Masses"], g["SmoothingLength"] = p["pos"], p["mass"], p["h"]
        g["Velocities"] = np.zeros_like(p["pos"])
        g["Density"] = np.ones_like(p["mass"])
    return SphSnapshots().sample(path, window)["rho"]


def grid_to_window(path, window):
    """A grid snapshot read onto the window."""
    return GridSnapshots().sample(path, window)["rho"]


def grid_snapshot(tmp_path, centres):
    """A two-level nested grid snapshot of the analytic field."""
    path = tmp_path / "grid.hdf5"
    with h5py.File(path, "w") as f:
        for k, (half, n) in enumerate([(0.5 * R, 32), (0.25 * R, 64)]):
            dx = 2 * half / n
            origin = np.array([-half, -half, -half])
            ax = origin[0] + (np.arange(n) + 0.5) * dx
            x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
            pts = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
            g = f.create_group(f"level_{k:02d}")
            g.attrs["origin"] = origin
            g.attrs["dx"] = dx
            g["rho"] = analytic_density(pts, centres).reshape(n, n, n)
            for v in ("vx", "vy", "vz"):
                g[v] = np.zeros((n, n, n))
    return path


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_same_count_from_particles_and_grid(tmp_path, n):
    centres = clump_centres(n, separation=8 * SIGMA)
    from_grid = find_fragments(grid_to_window(grid_snapshot(tmp_path, centres), WINDOW), WINDOW)
    from_sph = find_fragments(sph_to_window(tmp_path, particles(centres), WINDOW), WINDOW)
    assert from_grid.count == n
    assert from_sph.count == n
    # each found peak lies near a true centre: within the clump's own 2 sigma, a quarter
    # of the 8 sigma separation, so no peak can be matched to the wrong clump
    for found in (from_grid, from_sph):
        d = np.min(np.linalg.norm(found.positions[:, None, :] - centres[None], axis=2), axis=1)
        assert np.all(d < 2 * SIGMA)


def test_clumps_closer_than_resolution_are_one(tmp_path):
    centres = clump_centres(2, separation=0.8 * SIGMA)
    from_grid = find_fragments(grid_to_window(grid_snapshot(tmp_path, centres), WINDOW), WINDOW)
    from_sph = find_fragments(sph_to_window(tmp_path, particles(centres), WINDOW), WINDOW)
    assert from_grid.count == 1 and from_sph.count == 1


def test_sph_deposit_conserves_mass(tmp_path):
    p = particles(clump_centres(1, 0.0))
    rho = sph_to_window(tmp_path, p, WINDOW)
    # The deposited mass is a mass-weighted mean of each kernel's cell-centre sum, and a
    # cubic-lattice sum of W with h >= dx (h is floored at dx) is within 0.2% of 1 for any
    # offset: bound 3e-3 (measured 1.9e-5).
    assert abs(rho.sum() * WINDOW.dx**3 / p["mass"].sum() - 1) < 3e-3


def test_threshold_and_min_mass_remove_clumps(tmp_path):
    centres = clump_centres(3, separation=8 * SIGMA)
    rho = grid_to_window(grid_snapshot(tmp_path, centres), WINDOW)
    assert find_fragments(rho, WINDOW, threshold=10 * rho.max()).count == 0
    assert find_fragments(rho, WINDOW, min_mass=10 * CLUMP_MASS).count == 0
