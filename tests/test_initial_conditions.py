"""Initial conditions: particles and grid levels from the spec.

Bounds: masses and nesting are round-off (1e-12, 1e-9).  The particle m = 2 amplitude
(2%) and L_z (2%) are set by the lattice's discreteness, for which there is no closed
form: measured at N = 1e4 m = 2 -1.1% / +0.6% / +1.0% (hcp / bcc / cubic), bb79 -0.2%,
L_z -0.12% / +0.005% / -0.017%; the unperturbed 5000-particle lattice has an m = 2
amplitude 0.0069 (bound 0.01).  The grid mass comes from sub-sampling each cell
4^3 times, i.e. counting the points of a lattice of spacing dx / 4 inside the sphere of
radius n = 4 R / dx spacings; the typical lattice-point discrepancy of a sphere is of
order n points (sqrt(4 pi) n), relative 0.85 / n^2: bound 3x that, 2.5 / n^2 (2.4e-3 on
the 32^3 base, n = 32; measured 7.4e-4 there and 1e-13 on the subgrids).  The grid
m = 2 amplitude (2%) is the same sub-sampling, no closed form (measured -0.02% on the
base, +0.95% on the first subgrid).
"""

import numpy as np
import pytest

from cases.derived import rho0
from cases.geometry import level_geometries
from cases.ic_grid import SUBSAMPLE, cell_averaged_density, make_grid_levels, sphere_box_volume
from cases.ic_particles import m2_amplitude, make_particles, perturbed_azimuth
from cases.spec import load_case
from cases.units import M_SUN


@pytest.mark.parametrize("lattice", ["hcp", "bcc", "cubic"])
def test_particles_mass_m2_and_spin(lattice):
    spec = load_case("bb93", ["sph.n_particles=10000", f"sph.lattice={lattice}"])
    p = make_particles(spec)
    assert p.n == 10000
    assert abs(p.mass.sum() / M_SUN - 1) < 1e-12
    assert np.all(p.mass == p.mass[0])
    assert abs(m2_amplitude(p.pos, p.mass) / 0.1 - 1) < 0.02
    lz = np.sum(p.mass * (p.pos[:, 0] * p.vel[:, 1] - p.pos[:, 1] * p.vel[:, 0]))
    i_omega = 0.4 * M_SUN * spec.cloud.radius**2 * spec.cloud.omega
    assert abs(lz / i_omega - 1) < 0.02
    # the n nearest lattice points fill radius R up to the lattice-point discrepancy of a
    # sphere, ~sqrt(4 pi) n / (3 N) = 1.6e-3 in radius (n = R / spacing = 13.4): bound 3x
    # that (measured 0.9994 / 1.0007 / 1.00035 R)
    assert np.sqrt((p.pos**2).sum(1)).max() <= spec.cloud.radius * 1.005


def test_bb79_large_amplitude():
    spec = load_case("bb79")
    p = make_particles(spec)
    assert abs(m2_amplitude(p.pos, p.mass) / 0.5 - 1) < 0.02


def test_azimuth_remap_solves_cumulative_mass():
    phi0 = np.linspace(-np.pi, np.pi, 1001)
    phi = perturbed_azimuth(phi0, 0.5)
    assert np.allclose(phi + 0.25 * np.sin(2 * phi), phi0, atol=1e-12)


def test_unperturbed_cloud_has_no_m2():
    spec = load_case("uniform_collapse", ["sph.n_particles=5000"])
    p = make_particles(spec)
    assert m2_amplitude(p.pos, p.mass) < 0.01
    assert np.all(p.vel == 0)


@pytest.fixture(scope="module")
def bb93_small_grid():
    spec = load_case("bb93", ["grid.base_cells=32", "grid.levels=2", "grid.sub_nx=32",
                              "grid.sub_ny=32", "grid.sub_nz=16"])
    return spec, make_grid_levels(spec)


def test_grid_mass_per_level(bb93_small_grid):
    spec, levels = bb93_small_grid
    r0 = rho0(spec)
    amb = spec.grid.ambient_density * r0
    for lev in levels:
        g = lev.geometry
        v_sphere = sphere_box_volume(spec.cloud.radius, g.origin, g.upper)
        v_box = np.prod([n * g.dx for n in g.shape])
        expect = r0 * v_sphere + amb * (v_box - v_sphere)
        n = spec.cloud.radius * SUBSAMPLE / g.dx
        assert abs(lev.rho.sum() * g.dx**3 / expect - 1) < 2.5 / n**2, g.index


@pytest.mark.parametrize("level", [0, 1])
def test_grid_m2_amplitude(level):
    """The levels whose x-y extent holds the whole cloud (axisymmetric regions)."""
    spec = load_case("bb93", [f"grid.levels={level}"])
    g = level_geometries(spec)[level]
    rho = cell_averaged_density(g, spec)
    x, y, z = np.meshgrid(g.centres(0), g.centres(1), g.centres(2), indexing="ij")
    cloud = rho - spec.grid.ambient_density * rho0(spec)
    pos = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    assert abs(m2_amplitude(pos, cloud.ravel()) / 0.1 - 1) < 0.02


def test_grid_rotation_on_faces(bb93_small_grid):
    spec, levels = bb93_small_grid
    base = levels[0]
    g = base.geometry
    # rigid rotation on the x-faces inside the cloud
    j = g.shape[1] // 2 + 3
    yc = g.centres(1)[j]
    i = g.shape[0] // 2
    assert base.vx[i, j, g.shape[2] // 2] == pytest.approx(-spec.cloud.omega * yc)
    assert base.vx[0, j, g.shape[2] // 2] == 0.0  # ambient at rest
    assert base.vx.shape == (g.shape[0] + 1, g.shape[1], g.shape[2])
    assert base.vy.shape == (g.shape[0], g.shape[1] + 1, g.shape[2])
    assert base.vz.shape == (g.shape[0], g.shape[1], g.shape[2] + 1)


def test_level_geometry_nesting():
    spec = load_case("bb93")
    geos = level_geometries(spec)
    assert len(geos) == 5
    assert geos[1].dx == geos[0].dx / 4 and geos[4].dx == geos[0].dx / 32
    for parent, child in zip(geos, geos[1:]):
        for ax in range(3):
            for edge in (child.origin[ax], child.upper[ax]):
                off = (edge - parent.origin[ax]) / parent.dx
                assert abs(off - round(off)) < 1e-9  # child faces on parent faces
                assert parent.origin[ax] <= edge <= parent.upper[ax]
    # the first subgrid just covers the cloud in x and y
    assert geos[1].upper[0] == pytest.approx(spec.cloud.radius)


def test_mirror_geometry_halves_z():
    spec = load_case("bb93", ["grid.mirror_z=true"])
    geos = level_geometries(spec)
    assert geos[0].shape[2] == 32 and geos[0].origin[2] == 0.0
    assert geos[1].shape[2] == 32


def test_cell_average_of_uniform_region_is_exact():
    spec = load_case("uniform_collapse", ["grid.base_cells=16", "grid.levels=0"])
    g = level_geometries(spec)[0]
    rho = cell_averaged_density(g, spec)
    assert rho[8, 8, 8] == pytest.approx(rho0(spec))
    assert rho[0, 0, 0] == pytest.approx(0.01 * rho0(spec))
