"""The pressure force on a parent's faces at a child's boundary (grid/interface.py,
docs/grid.md "The pressure force across a level boundary").

1. Linear stability.  The amplification matrix of one global step about gas at rest,
   with level boundaries along x and y (tools/subcycle_stability.py --case square, 8 base
   cells, Courant 0.5).  With the fine-layer force (the default) the face's gradient is the
   adjoint of the refluxed divergence, the linear step is a symplectic kick-drift update
   of a skew-adjoint system and every mode stays on the unit circle: max |lambda| = 1 to
   the finite-difference Jacobian's error (bound 1e-6 at its step 1e-7; measured 1 to 6
   digits).  With the restricted density (``restricted``) the coupling is not adjoint and
   a mode grows: measured 1.001724; the test asserts > 1 + 1e-4, a hundred times the
   Jacobian's error, to reproduce the wrong answer.
2. The same over a long run: 16^3 periodic base with a 16^3 child at ratio 2 in the
   middle, 1e-10 noise, 2000 steps.  The fine-layer step keeps the rms within the stable
   kick-drift excursion 1 / sqrt(1 - (C sqrt(12) / 2)^2) = 2 (tests/test_grid_step_stability.py;
   measured 1.20x); the restricted one leaves it (measured 2.52x).
3. A child that spans a periodic axis of the base (here z) is coupled across that axis
   through the parent's own face, which reads the restricted densities on both sides,
   so the 3-D noise grows as with the restricted force (measured 49x in 4000 steps, 1.95x
   in 2000; a child inside the base: 1.34x in 4000).  The test reproduces the growth
   (beyond the stable bound 2) and checks the start-up note that warns of it; a child
   inside the base gets no note.
4. Consistency.  A pressure linear in x is differenced exactly by both forms (the layer's
   mean sits at the layer's centre, (1 + 1/ratio) dx / 2 from the uncovered cell's
   centre), so one source step of a linear isothermal density ramp gives every parent face
   at the level boundary the same kick as its neighbours, to round-off (bound 1e-12
   relative).
"""

from __future__ import annotations

import numpy as np
import pytest
from test_grid_step_stability import NOISE, STABLE_FACTOR, nested_quiet_gas
from tool_modules import load_tool

from cases.eos import isothermal
from cases.geometry import LevelGeometry
from cases.ic_grid import LevelFields
from grid.levels import levels_from_fields
from grid.simulation import PERIODIC_SPAN_NOTE, GridSimulation


def test_fine_layer_force_keeps_the_nested_global_step_neutral():
    tool = load_tool("subcycle_stability")
    for scheme in ("zeus", "second_order"):
        lam = tool.largest_eigenvalue(tool.amplification(8, "global", scheme, 0.5, "square"))
        print(f"global {scheme}, fine layer: max |lambda| = {lam:.7f}")
        assert lam < 1.0 + 1e-6, (scheme, lam)


def test_restricted_density_amplifies_sound_at_level_boundaries():
    """The wrong answer of the old coupling, reproduced (module docstring, item 1)."""
    tool = load_tool("subcycle_stability")
    m = tool.amplification(8, "global", "zeus", 0.5, "square", "restricted")
    lam = tool.largest_eigenvalue(m)
    print(f"global ZEUS, restricted: max |lambda| = {lam:.6f}")
    assert lam > 1.0 + 1e-4


@pytest.mark.parametrize("mode, stable", [("fine_layer", True), ("restricted", False)])
def test_nested_quiet_gas_over_a_long_run(mode, stable):
    growth, _ = nested_quiet_gas("global", "zeus", 2000, interface_pressure=mode)
    print(f"global step, {mode}: rms x {growth:.3g} in 2000 steps")
    assert (growth < STABLE_FACTOR) == stable


def test_linear_pressure_gets_the_same_kick_at_the_level_boundary():
    n, slope, dt = 8, 0.1, 1e-3
    geos = [LevelGeometry(0, 1.0 / n, (0.0, 0.0, 0.0), (n, n, n), 1),
            LevelGeometry(1, 0.5 / n, (0.25, 0.25, 0.25), (n, n, n), 2)]

    def ramp(geo):
        x = geo.origin[0] + (np.arange(geo.shape[0]) + 0.5) * geo.dx
        return np.broadcast_to(1.0 + slope * x[:, None, None], geo.shape).copy()

    for mode in ("fine_layer", "restricted"):
        levels = levels_from_fields([LevelFields(geo, ramp(geo), *[np.zeros(geo.shape)] * 3)
                                     for geo in geos])
        sim = GridSimulation(levels, isothermal(1.0), courant=0.5, viscosity=0.1,
                             boundaries=[("outflow", "outflow")] * 3, g_const=0.0,
                             interface_pressure=mode)
        sim._source_steps(dt)
        base = levels[0]
        g = base.ng
        # the x-faces of the parent from the uncovered cells across the child's boundary
        # faces at x = 0.25, 0.75 (indices 2, 6) into the covered ones, rows y, z inside
        faces = base.vx[g + 1:g + 8, g + 2:g + 6, g + 2:g + 6]
        x_face = np.arange(1, 8) / n
        rho_f = 1.0 + slope * x_face
        expected = -dt * slope / rho_f
        err = np.abs(faces / expected[:, None, None] - 1.0).max()
        print(f"{mode}: largest relative deviation of the kick {err:.2e}")
        assert err < 1e-12, mode


def test_child_spanning_a_periodic_axis_amplifies_quiet_gas():
    """The wrong answer of a child across the periodic z axis, and its note (item 3)."""
    n = 16
    geos = [LevelGeometry(0, 1.0 / n, (0.0, 0.0, 0.0), (n, n, n), 1),
            LevelGeometry(1, 0.5 / n, (0.25, 0.25, 0.0), (n, n, 2 * n), 2)]
    rng = np.random.default_rng(1)
    levels = levels_from_fields([LevelFields(geo, 1.0 + NOISE * rng.standard_normal(geo.shape),
                                             *[np.zeros(geo.shape)] * 3) for geo in geos])
    sim = GridSimulation(levels, isothermal(1.0), courant=0.5, viscosity=0.1,
                         boundaries=[("periodic", "periodic")] * 3, g_const=0.0)
    assert sim.events() == [PERIODIC_SPAN_NOTE]
    for _ in range(4000):
        sim.step(np.inf)
    growth = max(float(np.std(lev.active("rho"))) for lev in levels) / NOISE
    print(f"child across the periodic z axis: rms x {growth:.3g} in 4000 steps")
    assert growth > STABLE_FACTOR
    _, events = nested_quiet_gas("global", "zeus", 0)
    assert PERIODIC_SPAN_NOTE not in events
