"""Poisson tolerance tied to the truncation error (grid.poisson_tolerance = "truncation")."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("petsc4py")

from test_grid_poisson import MASS, SIGMA, single  # noqa: E402

from bench.poisson import gaussian_density, gaussian_potential  # noqa: E402
from cases.geometry import LevelGeometry  # noqa: E402
from cases.units import G  # noqa: E402
from grid.poisson import NestedPoisson  # noqa: E402
from grid.poisson_kernels import truncation_norm  # noqa: E402


def test_truncation_norm_of_polynomials():
    """The 7-point operator is exact on quadratics (tau = 0 to round-off); on
    phi = i^4 (index units) the fourth difference is 24, so tau = 24 / 12 = 2 in every
    interior cell."""
    i, j, k = np.meshgrid(np.arange(10.0), np.arange(9.0), np.arange(8.0), indexing="ij")
    quad = 3.0 * i * i - 2.0 * j * k + k * k + 5.0
    assert truncation_norm(quad) < 1e-9
    n_interior = 6 * 5 * 4
    assert truncation_norm(i**4) == pytest.approx(2.0 * np.sqrt(n_interior), rel=1e-12)


def test_truncation_tolerance_keeps_the_discretisation_error():
    """A Gaussian moved by 1% of a cell (a warm start as in a run): solved to a tenth of
    the truncation error, the potential differs from the rtol = 1e-12 solution by at
    most a tenth of the discretisation error (its distance from the analytic potential),
    and it takes fewer iterations than rtol = 1e-8."""
    g = single(32)
    moved = LevelGeometry(0, g.dx, (g.origin[0] - 0.01 * g.dx,) + g.origin[1:], g.shape, 1)
    out = {}
    for name, kwargs in (("exact", {"rtol": 1e-12}), ("fixed", {}),
                         ("truncation", {"tolerance": "truncation"})):
        solver = NestedPoisson([g], G=G, **kwargs)
        solver.solve([gaussian_density(g, SIGMA, MASS)])
        phi = solver.solve([gaussian_density(moved, SIGMA, MASS)])[0]
        out[name] = (phi, solver.last_stats[0]["iterations"], solver.last_stats[0]["rtol"])
        solver.close()
    exact = gaussian_potential(moved, SIGMA, MASS)
    disc = np.max(np.abs(out["exact"][0] - exact))
    alg = np.max(np.abs(out["truncation"][0] - out["exact"][0]))
    print("discretisation", disc, "algebraic", alg, {k: v[1:] for k, v in out.items()})
    assert alg <= 0.1 * disc
    assert out["truncation"][1] < out["fixed"][1]
    assert out["truncation"][2] > 1e-8
