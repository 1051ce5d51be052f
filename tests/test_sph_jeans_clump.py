"""Paper Section 3: a marginally Jeans-unstable clump resolved by ~2 N_neigh particles.

The clump: 100 particles (2 N_neigh) in a uniform sphere without rotation,
isothermal, with 2 E_therm / |E_grav| = 0.9 (just unstable in the virial
sense; a uniform sphere with a free surface needs 2 E_therm < |E_grav| to
collapse).  The smoothing length is held at the clump's largest initial h
(h_min = h0), so that the softening ratio eps/h stays what it is set to and
only the softening form differs between the runs:

* eps = h (kernel softening, variable form): collapses, slowly;
* eps = 2 h0 (fixed kernel softening): pressure wins, the clump is held up;
* eps = h0 / 2 (fixed kernel softening): gravity wins, faster collapse than eps = h.

With the softened self-gravity of the initial particles, 2 E_therm / |E_grav| is 1.007
(eps = h), 1.22 (eps = 2 h0) and 0.96 (eps = h0 / 2): the ordering of the three runs is
the physics the tests check (rising / held up / faster).  The effect sizes are
empirical, no analytic bound: rho_cen / rho_cen(0) at 0.5, 1, 1.5 t_ff measured 1.15,
1.51, 1.87 (eps = h; bound > 1.5 at the end), 0.99, 1.006, 0.97 (eps = 2 h0; bound
< 1.1) and 1.21, 1.80, 2.75 (eps = h0 / 2; bound 1.2x eps = h at the end, measured 1.47x).
"""

import math

import numpy as np
import pytest

from cases.derived import free_fall_time, rho0
from cases.spec import load_case
from cases.units import M_SUN, G
from sph import build_solver

N_CLUMP = 100
VIRIAL_RATIO = 0.9  # 2 E_therm / |E_grav|
TIMES = (0.5, 1.0, 1.5)  # clump free-fall times


def clump_spec():
    """The clump case: R = 1e16 cm, 1 M_sun, c_s from the virial ratio, h_min = h0."""
    r, m = 1e16, M_SUN
    # E_therm = 3/2 M c^2, |E_grav| = 3/5 G M^2 / R
    cs = math.sqrt(VIRIAL_RATIO * 0.5 * 0.4 * G * m / r)
    spec = load_case("uniform_collapse", [f"sph.n_particles={N_CLUMP}", f"cloud.radius={r}",
                                          f"eos.cs={cs}", "sph.h_min=0.0"])
    h0 = float(np.max(build_solver(spec).h) * r)
    return spec.replace(**{"sph.h_min": h0}), h0


@pytest.fixture(scope="module")
def histories():
    spec, h0 = clump_spec()
    r0 = rho0(spec)
    tff = free_fall_time(r0)
    out = {}
    for label, eps in (("h", "h"), ("2h", 2.0 * h0), ("h/2", 0.5 * h0)):
        solver = build_solver(spec.replace(**{"sph.epsilon": eps}))
        start = solver.diagnostics()["rho_cen"]
        rows = []
        for f in TIMES:
            while solver.t < f * tff * (1 - 1e-12):
                solver.step(f * tff)
            rows.append(solver.diagnostics()["rho_cen"] / start)
        out[label] = rows
    return out


def test_eps_h_collapses(histories):
    assert histories["h"][-1] > 1.5
    assert np.all(np.diff(histories["h"]) > 0)


def test_eps_2h_is_held_up(histories):
    assert max(histories["2h"]) < 1.1


def test_eps_half_h_collapses_faster(histories):
    for fast, slow in zip(histories["h/2"], histories["h"]):
        assert fast > slow
    assert histories["h/2"][-1] > 1.2 * histories["h"][-1]
