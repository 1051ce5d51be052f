"""Steps that approach an output: a uniform gas at rest with round-off noise stays quiet.

Setup: 16^3 cells, periodic, rho = 1 + 1e-10 noise (Gaussian, rms 1e-10), c_s = 1, no
gravity, Courant 0.5, an output every 3.5 Courant-limited steps (so each output interval
ends with a short step when steps are clipped), 300 steps.

Bound for the default (grid.steps_to_stop = even).  Linearised about rest, the step is
the kick-drift (symplectic Euler) update of the sound waves.  At a fixed step it is stable
below omega dt = 2, and omega_max dt = C sqrt(12) = 1.73 at C = 0.5 for the grid-scale
mode of the 7-point staggered operator.  Each mode then stays on the ellipse of the
update's modified energy, where a mode that starts as density alone reaches at most
1 / sqrt(1 - (omega dt / 2)^2) = 2 times its start.  So the density rms stays within 2x
(measured: 0.82x for ZEUS, 0.73x for the second-order step).

Subcycled levels (grid.time_refinement = subcycle) are not stable in the same test:
16^3 base and a 16^3 child at ratio 2 over the middle, no outputs.  The nested global
step keeps the bound above (measured 1.09x in 300 steps, 1.16x in 1000, 1.20x in 2000;
its linear step is neutral, tests/test_grid_interface.py; with the restricted pressure
force at the level boundary, grid.interface_pressure = restricted, it grew 1.0005 per
step: 1.17x in 300 steps, 2.5x in 2000).  The subcycled ZEUS step amplifies the noise
3e9x in 300 base steps (to saturation) and the subcycled second-order step 65x in 600.
The test asserts growth beyond the bound, and the start-up note.

With the steps cut short at the outputs (grid.steps_to_stop = clip) the steps follow
the pattern of the outputs, and the grid-scale waves grow parametrically.  Measured:
2e9x (ZEUS) and 5e7x (second order) in 300 steps.  The test asserts more than 100x, to
show the wrong answer that the default avoids, and that such a run says so once.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cases.eos import isothermal
from cases.geometry import LevelGeometry
from cases.ic_grid import LevelFields
from grid.levels import ScratchPool, level_from_arrays, levels_from_fields
from grid.simulation import CLIPPED_STEPS_NOTE, SUBCYCLED_QUIET_GAS_NOTE, GridSimulation
from grid.timestep import step_to_stop

N = 16
NOISE = 1e-10
COURANT = 0.5
EVERY = 3.5  # output interval in Courant-limited steps
STEPS = 300
#: the largest density rms of a stable linear kick-drift step (module docstring)
STABLE_FACTOR = 1.0 / math.sqrt(1.0 - (COURANT * math.sqrt(12.0) / 2.0) ** 2)


def quiet_gas(steps_to_stop: str, scheme: str):
    """Density rms / initial rms after STEPS steps, and the run's events."""
    geo = LevelGeometry(0, 1.0 / N, (0.0, 0.0, 0.0), (N, N, N), 1)
    noise = np.random.default_rng(1).standard_normal(geo.shape)
    rho = 1.0 + NOISE * noise
    zero = np.zeros(geo.shape)
    lev = level_from_arrays(geo, rho, zero, zero, zero, ScratchPool())
    sim = GridSimulation([lev], isothermal(1.0), courant=COURANT, viscosity=0.1,
                         boundaries=[("periodic", "periodic")] * 3, g_const=0.0,
                         time_scheme=scheme, steps_to_stop=steps_to_stop)
    events = sim.events()
    start = float(np.std(lev.active("rho")))
    every = EVERY * COURANT * geo.dx  # c_s = 1
    for _ in range(STEPS):
        sim.step((math.floor(sim.t / every * (1 + 1e-12)) + 1) * every)
    return float(np.std(lev.active("rho"))) / start, events


@pytest.mark.parametrize("scheme", ["zeus", "second_order"])
def test_even_steps_keep_quiet_gas_quiet(scheme):
    growth, events = quiet_gas("even", scheme)
    print(f"{scheme}, even steps: rms x {growth:.3g}")
    assert growth < STABLE_FACTOR
    assert CLIPPED_STEPS_NOTE not in events


@pytest.mark.parametrize("scheme", ["zeus", "second_order"])
def test_clipped_steps_drive_grid_scale_waves(scheme):
    growth, events = quiet_gas("clip", scheme)
    print(f"{scheme}, clipped steps: rms x {growth:.3g}")
    assert growth > 100.0
    assert events.count(CLIPPED_STEPS_NOTE) == 1


def test_step_to_stop():
    """Equal steps within the limit that land on the stop; clip = min; no stop = limit."""
    t, stop, limit = 0.0, 1.0, 0.3
    steps = []
    while t < stop:
        dt = step_to_stop(limit, stop - t)
        steps.append(dt)
        t = stop if dt >= stop - t else t + dt
    assert len(steps) == 4 and max(steps) <= limit
    assert np.allclose(steps, 0.25, rtol=1e-14, atol=0.0)
    assert step_to_stop(limit, 1.0, "clip") == limit
    assert step_to_stop(limit, 0.1, "clip") == 0.1 == step_to_stop(limit, 0.1)
    assert step_to_stop(limit, math.inf) == limit
    # rounding just above a whole number of steps does not add a step
    assert step_to_stop(limit, 3 * limit * (1 + 1e-13)) == pytest.approx(limit, rel=1e-12)
    with pytest.raises(ValueError, match="even | clip"):
        step_to_stop(limit, 1.0, "round")


def nested_quiet_gas(time_refinement: str, scheme: str, steps: int,
                     interface_pressure: str = "fine_layer"):
    """Largest level density rms / NOISE after ``steps`` (base) steps of a 16^3 periodic
    base with a 16^3 child at ratio 2 over its middle, both with independent noise; and
    the run's start-up events."""
    geos = [LevelGeometry(0, 1.0 / N, (0.0, 0.0, 0.0), (N, N, N), 1),
            LevelGeometry(1, 0.5 / N, (0.25, 0.25, 0.25), (N, N, N), 2)]
    rng = np.random.default_rng(1)
    levels = levels_from_fields([LevelFields(geo, 1.0 + NOISE * rng.standard_normal(geo.shape),
                                             *[np.zeros(geo.shape)] * 3) for geo in geos])
    sim = GridSimulation(levels, isothermal(1.0), courant=COURANT, viscosity=0.1,
                         boundaries=[("periodic", "periodic")] * 3, g_const=0.0,
                         time_refinement=time_refinement, time_scheme=scheme,
                         interface_pressure=interface_pressure)
    events = sim.events()
    for _ in range(steps):
        sim.step(np.inf)
    return max(float(np.std(lev.active("rho"))) for lev in levels) / NOISE, events


def test_global_step_keeps_nested_quiet_gas_quiet():
    growth, events = nested_quiet_gas("global", "zeus", STEPS)
    print(f"global step, nested: rms x {growth:.3g}")
    assert growth < STABLE_FACTOR
    assert SUBCYCLED_QUIET_GAS_NOTE not in events


@pytest.mark.parametrize("scheme, steps", [("zeus", 300), ("second_order", 600)])
def test_subcycled_levels_amplify_quiet_gas(scheme, steps):
    """The failure of time refinement in quiet gas (module docstring), reproduced."""
    growth, events = nested_quiet_gas("subcycle", scheme, steps)
    print(f"subcycled {scheme}, nested: rms x {growth:.3g} in {steps} base steps")
    assert growth > STABLE_FACTOR
    assert SUBCYCLED_QUIET_GAS_NOTE in events
