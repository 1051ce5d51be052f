"""Derived quantities of a case (physics brief, 'Derived quantities'), all cgs.

Equation numbers refer to Bate & Burkert (1997).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from .spec import CaseSpec
from .units import M_SUN, G

#: Estimated memory per SPH particle [bytes]: state, tree node share and the
#: neighbour list (N_neigh int32 + slack).  Calibrated in docs/performance.md.
SPH_BYTES_PER_PARTICLE_BASE = 600
SPH_BYTES_PER_NEIGHBOUR = 8
#: Estimated memory per grid cell [bytes]: ~20 float64 fields incl. PETSc vectors.
GRID_BYTES_PER_CELL = 400


def cloud_mass(spec: CaseSpec) -> float:
    """Cloud mass M [g]."""
    return spec.cloud.mass * M_SUN


def rho0(spec: CaseSpec) -> float:
    """Mean initial cloud density 3M/(4 pi R^3) [g/cm^3]."""
    return cloud_mass(spec) / (4.0 / 3.0 * math.pi * spec.cloud.radius**3)


def free_fall_time(rho: float) -> float:
    """t_ff = sqrt(3 pi / (32 G rho)) [s] for a density rho [g/cm^3]."""
    return math.sqrt(3.0 * math.pi / (32.0 * G * rho))


def jeans_mass(rho: float, cs: float) -> float:
    """Jeans mass (eq. 5): (5 c^2/(2G))^{3/2} (4 pi rho/3)^{-1/2} [g]."""
    return (5.0 * cs**2 / (2.0 * G)) ** 1.5 * (4.0 * math.pi * rho / 3.0) ** -0.5


def minimum_resolvable_mass(m_tot: float, n_tot: int, n_neigh: int) -> float:
    """SPH minimum resolvable mass (eq. 6): M_tot * 2 N_neigh / N_tot [g]."""
    return m_tot * 2.0 * n_neigh / n_tot


def critical_density(m_tot: float, n_tot: float, n_neigh: int, cs: float) -> float:
    """SPH critical density (eq. 7) [g/cm^3]: where M_J(rho) = M_res.

    rho_crit = (3/(4 pi)) (5 c^2/(2G))^3 (N_tot / (2 N_neigh M_tot))^2.
    """
    return 3.0 / (4.0 * math.pi) * (5.0 * cs**2 / (2.0 * G)) ** 3 * (
        n_tot / (2.0 * n_neigh * m_tot)) ** 2


def particles_for_density(rho: float, m_tot: float, n_neigh: int, cs: float) -> int:
    """Smallest N whose rho_crit (eq. 7) reaches ``rho`` [g/cm^3]."""
    k = 3.0 / (4.0 * math.pi) * (5.0 * cs**2 / (2.0 * G)) ** 3
    return math.ceil(2.0 * n_neigh * m_tot * math.sqrt(rho / k))


def jeans_length(rho, cs):
    """lambda_J = sqrt(pi c^2 / (G rho)) [cm]; works on scalars and arrays."""
    return (math.pi * cs**2 / (G * rho)) ** 0.5


def jeans_number(dx, rho, cs):
    """Grid Jeans number J = dx / lambda_J (dimensionless)."""
    return dx / jeans_length(rho, cs)


def density_at_jeans_number(dx: float, eta: float, cs: float) -> float:
    """The density [g/cm^3] at which a cell of size dx has J = eta."""
    return eta**2 * math.pi * cs**2 / (G * dx**2)


def level_cell_sizes(spec: CaseSpec, levels: int | None = None) -> list[float]:
    """Cell size [cm] of the base grid and each nested subgrid (base first)."""
    g = spec.grid
    n = g.levels if levels is None else levels
    dx0 = g.box * spec.cloud.radius / g.base_cells
    return [dx0] + [dx0 / (g.first_refinement * 2**k) for k in range(n)]


def grid_cell_count(spec: CaseSpec, levels: int | None = None) -> int:
    """Total number of cells of the hierarchy (base + subgrids)."""
    g = spec.grid
    n = g.levels if levels is None else levels
    nz = g.sub_nz // 2 if g.mirror_z else g.sub_nz
    base_nz = g.base_cells // 2 if g.mirror_z else g.base_cells
    return g.base_cells**2 * base_nz + n * g.sub_nx * g.sub_ny * nz


def sph_memory_bytes(n: int, n_neigh: int) -> int:
    """Estimated SPH memory [bytes] for n particles."""
    return int(n * (SPH_BYTES_PER_PARTICLE_BASE + SPH_BYTES_PER_NEIGHBOUR * 2 * n_neigh))


def grid_memory_bytes(cells: int) -> int:
    """Estimated grid-solver memory [bytes] for a hierarchy of ``cells`` cells."""
    return int(cells * GRID_BYTES_PER_CELL)


@dataclass(frozen=True)
class Derived:
    """Every derived quantity a case reports (cgs)."""

    rho0: float
    t_ff: float
    t_ff_quoted: float
    alpha: float
    beta: float
    jeans_mass_initial: float
    jeans_mass_initial_msun: float
    m_res: float
    m_res_over_jeans: float
    rho_crit: float
    rho_crit_over_n2: float
    level_dx: tuple[float, ...]
    level_rho_at_eta: tuple[float, ...]
    jeans_number_initial: tuple[float, ...]
    grid_cells: int

    def as_dict(self) -> dict:
        """Plain dict for JSON output."""
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        return d


def derive(spec: CaseSpec) -> Derived:
    """All derived quantities of a spec."""
    m = cloud_mass(spec)
    r = spec.cloud.radius
    cs = spec.eos.cs
    rho = rho0(spec)
    e_grav = 3.0 / 5.0 * G * m**2 / r
    alpha = 1.5 * m * cs**2 / e_grav
    beta = 0.2 * m * r**2 * spec.cloud.omega**2 / e_grav
    mj = jeans_mass(rho, cs)
    n = spec.sph.n_particles
    mres = minimum_resolvable_mass(m, n, spec.sph.n_neigh)
    rc = critical_density(m, n, spec.sph.n_neigh, cs)
    dxs = level_cell_sizes(spec)
    eta = spec.grid.heating_eta
    return Derived(
        rho0=rho,
        t_ff=free_fall_time(rho),
        t_ff_quoted=spec.time.t_ff_quoted,
        alpha=alpha,
        beta=beta,
        jeans_mass_initial=mj,
        jeans_mass_initial_msun=mj / M_SUN,
        m_res=mres,
        m_res_over_jeans=mres / mj,
        rho_crit=rc,
        rho_crit_over_n2=rc / n**2,
        level_dx=tuple(dxs),
        level_rho_at_eta=tuple(density_at_jeans_number(dx, eta, cs) for dx in dxs),
        jeans_number_initial=tuple(jeans_number(dx, rho, cs) for dx in dxs),
        grid_cells=grid_cell_count(spec),
    )


@dataclass(frozen=True)
class Plan:
    """The resolution a target density needs ('sphgrid plan')."""

    rho_target: float
    n_particles: int
    sph_memory_bytes: int
    rho_crit_at_n: float
    grid_levels: int
    grid_finest_dx: float
    grid_rho_at_eta: float
    grid_cells: int
    grid_memory_bytes: int

    def as_dict(self) -> dict:
        """Plain dict for JSON output."""
        return asdict(self)


MAX_PLAN_LEVELS = 40


def plan(spec: CaseSpec, rho_target: float) -> Plan:
    """SPH N (eq. 7 inverted) and grid levels (J <= heating_eta, no heating) for a density."""
    m = cloud_mass(spec)
    cs = spec.eos.cs
    n = particles_for_density(rho_target, m, spec.sph.n_neigh, cs)
    n = max(n, 2 * spec.sph.n_neigh)
    eta = spec.grid.heating_eta
    levels = 0
    while levels < MAX_PLAN_LEVELS:
        dx = level_cell_sizes(spec, levels)[-1]
        if density_at_jeans_number(dx, eta, cs) >= rho_target:
            break
        levels += 1
    dx = level_cell_sizes(spec, levels)[-1]
    cells = grid_cell_count(spec, levels)
    return Plan(
        rho_target=rho_target,
        n_particles=n,
        sph_memory_bytes=sph_memory_bytes(n, spec.sph.n_neigh),
        rho_crit_at_n=critical_density(m, n, spec.sph.n_neigh, cs),
        grid_levels=levels,
        grid_finest_dx=dx,
        grid_rho_at_eta=density_at_jeans_number(dx, eta, cs),
        grid_cells=cells,
        grid_memory_bytes=grid_memory_bytes(cells),
    )
