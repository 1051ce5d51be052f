"""The SPH method's registry entry (entry point ``sphgrid.solvers: sph``)."""

from __future__ import annotations

from cases.derived import sph_memory_bytes
from cases.solver import Guard, ResolutionAxis, SolverEntry

from .snapshot import SphSnapshots


def build(spec, **options):
    """The SPH solver of a case (:class:`sph.simulation.SphSolver`)."""
    from .simulation import SphSolver

    return SphSolver(spec, **options)


def _memory(spec) -> int:
    return sph_memory_bytes(spec.sph.n_particles, spec.sph.n_neigh)


def _resolution_length(spec) -> float:
    """R N^(-1/3) [cm]: the mean particle spacing, which h follows."""
    return spec.cloud.radius * spec.sph.n_particles ** (-1.0 / 3.0)


def _guard_from_series(series, spec):
    """rho_max / rho_crit per row of an older series without ``guard_ratio``."""
    rc = series.attrs.get("rho_crit")
    return None if rc is None else series["rho_max"].values / float(rc)


GUARD = Guard(
    ratio="rho_max / rho_crit",
    meaning="the Jeans mass at rho_max is below the minimum resolvable mass "
            "(2 N_neigh particles): the Jeans mass is no longer resolved",
    reference="Bate & Burkert (1997), eq. 7",
    limit_text=lambda attrs, spec: f"rho_crit = {float(attrs['rho_crit']):.3e} g/cm^3 (eq. 7)",
    from_series=_guard_from_series,
)

ENTRY = SolverEntry(
    name="sph", title="SPH", build=build,
    axis=ResolutionAxis(key="sph.n_particles", flag="n", symbol="N", folder="N",
                        help="SPH particle numbers, e.g. 1e4,2e4,4e4"),
    memory_bytes=_memory, snapshots=SphSnapshots(), guard=GUARD,
    style={"lw": 1.3}, marker="o", reference_rank=1, order=0,
    resolution_length=_resolution_length,
)
