"""The distributed step of grid.distributed against the single-rank step, on one rank.

With SPHGRID_GRID_DISTRIBUTED=1 the levels get a layout and every exchange, gather and
reduction of the multi-rank code runs (with one rank as the only peer).  They move
values, they do not compute, and on one rank the reductions add a single part: so the
state after several steps (every field of every level, ghosts included, the Poisson
warm start) and every diagnostic must be bit-identical to the single-rank step.  The
two-rank run is tests/test_grid_mpi.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from cases.spec import load_case
from grid.levels import FORCE_DISTRIBUTED

pytest.importorskip("mpi4py")
pytest.importorskip("petsc4py")

SETTINGS = ["grid.base_cells=16", "grid.levels=2", "grid.sub_nx=16", "grid.sub_ny=16",
            "grid.sub_nz=8", "grid.mirror_z=true"]
STEPS = 6


def _run(monkeypatch, distributed: bool, extra=()):
    from grid import build_solver

    monkeypatch.setenv(FORCE_DISTRIBUTED, "1" if distributed else "0")
    sim = build_solver(load_case("bb93", [*SETTINGS, *extra]))
    assert (sim.dist is not None) == distributed
    for _ in range(STEPS):
        sim.step(1e30)
    return sim, sim.diagnostics(), sim.checkpoint_state()


@pytest.mark.parametrize("extra", [["grid.time_scheme=zeus"], ["grid.time_scheme=second_order"],
                                   ["grid.poisson_guess=extrapolated"]],
                         ids=["zeus", "second_order", "extrapolated-guess"])
def test_distributed_path_is_the_single_rank_step(monkeypatch, extra):
    one, d1, s1 = _run(monkeypatch, False, extra)
    dist, d2, s2 = _run(monkeypatch, True, extra)
    assert d1 == d2
    assert set(s1) == set(s2)
    for key in s1:
        assert np.array_equal(np.asarray(s1[key]), np.asarray(s2[key])), key
    assert one.mass_outflow == dist.mass_outflow
