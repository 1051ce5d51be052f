"""Initial guesses of the Poisson solves (grid.poisson_guess).

A Gaussian moving at a constant speed (a collapse between two steps, in miniature):
with the previous potential as the guess the initial residual is first order in the
step, with the last two extrapolated linearly in time it is second order, so at a
displacement of 1% of a cell per solve it is smaller by about that factor and the
multigrid V-cycles (which reduce a residual ~10x each here: 5 iterations to 1e-8 from a
1% guess error) need at least one fewer.  Both stop at the same rtol, so they agree with
the rtol = 1e-12 solution to within kappa(A) * rtol: kappa of the 7-point operator on
32^3 cells with Dirichlet faces is (2 * 33 / pi)^2 = 441, a bound of 4.4e-6 relative.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("petsc4py")

from test_grid_poisson import MASS, SIGMA, single  # noqa: E402

from bench.poisson import gaussian_density  # noqa: E402
from cases.geometry import LevelGeometry  # noqa: E402
from cases.units import G  # noqa: E402
from grid.poisson import MAX_EXTRAPOLATION, MAX_GUESS_SUM, NestedPoisson  # noqa: E402

CELLS = 32
STEP = 0.01  # displacement per solve [cells]
KAPPA = (2.0 * (CELLS + 1) / np.pi) ** 2


def _moved(g, cells):
    return LevelGeometry(0, g.dx, (g.origin[0] - cells * g.dx,) + g.origin[1:], g.shape, 1)


def _sequence(guess, rtol=1e-8, times=None, n=5, stat="guess_weight"):
    """Iterations, the statistic ``stat`` and the potentials of n solves of a Gaussian
    moving STEP cells per solve (at ``times``)."""
    g = single(CELLS)
    solver = NestedPoisson([g], G=G, rtol=rtol, guess=guess)
    its, values, phis = [], [], []
    for i in range(n):
        t = None if times is None else times[i]
        phis.append(solver.solve([gaussian_density(_moved(g, STEP * i), SIGMA, MASS)], t=t)[0])
        its.append(solver.last_stats[0]["iterations"])
        values.append(solver.last_stats[0][stat])
    solver.close()
    return its, values, phis


def test_extrapolated_guess_saves_iterations_and_keeps_the_answer():
    times = [0.0, 1.0, 2.0, 3.0, 4.0]
    prev, w_prev, phi_prev = _sequence("previous", times=times)
    extr, w_extr, phi_extr = _sequence("extrapolated", times=times)
    _, _, phi_exact = _sequence("previous", rtol=1e-12, times=times)
    print("iterations previous", prev, "extrapolated", extr)
    assert w_prev == [0.0] * 5
    assert w_extr == [0.0, 0.0, 1.0, 1.0, 1.0]  # two timed solves are needed first
    assert prev[:2] == extr[:2]
    for a, b in zip(prev[2:], extr[2:]):
        assert b <= a - 1
    for phi in (phi_prev[-1], phi_extr[-1]):
        rel = np.linalg.norm(phi - phi_exact[-1]) / np.linalg.norm(phi_exact[-1])
        assert rel <= KAPPA * 1e-8


def test_weight_follows_unequal_steps_and_is_clipped():
    """The weight is (t - t_n) / (t_n - t_{n-1}): 0.5 after a step half as long, capped at
    MAX_EXTRAPOLATION after a long one."""
    _, w, _ = _sequence("extrapolated", times=[0.0, 2.0, 4.0, 5.0, 50.0])
    assert w == [0.0, 0.0, 1.0, 0.5, MAX_EXTRAPOLATION]


def test_a_solve_without_its_time_restarts_the_chain():
    """After an untimed solve two timed ones are needed again before extrapolating."""
    _, w, _ = _sequence("extrapolated", times=[0.0, 1.0, None, 3.0, 4.0])
    assert w == [0.0, 0.0, 0.0, 0.0, 0.0]


def _checkpointed_pair(guess, solves):
    """A solver after ``solves`` timed solves of the moving Gaussian, and a fresh one given
    its warm-start state; both then solve the next density.  Returns the two solvers, the
    state, the densities and the two next potentials."""
    g = single(16)
    rho = [gaussian_density(_moved(g, STEP * i), SIGMA, MASS) for i in range(solves + 1)]
    a = NestedPoisson([g], G=G, guess=guess)
    for i in range(solves):
        a.solve([rho[i]], t=float(i))
    state = a.warm_start_state()
    b = NestedPoisson([g], G=G, guess=guess)
    b.restore_warm_start(state)
    pa = a.solve([rho[solves]], t=float(solves))[0]
    pb = b.solve([rho[solves]], t=float(solves))[0]
    return a, b, state, rho, pa, pb


def test_warm_start_state_round_trips():
    """A checkpointed solver continues with the same guesses: restoring the state into a
    fresh solver gives the same next solution bit for bit."""
    a, b, state, _, pa, pb = _checkpointed_pair("extrapolated", 3)
    assert set(state) == {"x_0", "xprev_0", "times_0"}
    assert a.last_stats[0]["guess_weight"] == b.last_stats[0]["guess_weight"] == 1.0
    np.testing.assert_array_equal(pa, pb)
    a.close()
    b.close()


def _guess_orders(times):
    """The guess order of each quadratic-guess solve at ``times``."""
    return _sequence("quadratic", times=times, n=len(times), stat="guess_order")[1]


def test_quadratic_guess_is_exact_for_a_density_quadratic_in_time():
    """rho(t) = g0 + t g1 + t^2 g2 with fixed face potentials makes b, and so phi,
    quadratic in t (the faces are held fixed because the multipole expansion about the
    centre of mass is not linear in rho).  After three solves to rtol 1e-12 at unequal
    times, the quadratic guess for a fourth time has a residual sum_i |c_i| ||r_i|| <=
    MAX_GUESS_SUM * 1e-12 max ||b_i|| (||b_i|| <= ||b||: the density grows with t), far below
    rtol 1e-9: no iteration is needed.
    The linear guess misses the t^2 term (a residual of order 1e-3 here) and iterates."""
    g = single(CELLS)
    parts = [gaussian_density(_moved(g, shift), SIGMA, MASS) for shift in (0.0, 0.5, -0.3)]
    times = [0.0, 1.0, 3.0, 3.5]

    def rho(t):
        return parts[0] + 0.01 * t * parts[1] + 0.01 * t * t * parts[2]

    results = {}
    for guess in ("extrapolated", "quadratic"):
        solver = NestedPoisson([g], G=G, rtol=1e-12, guess=guess)
        faces = solver.boundary_values(0, parts[0])
        for t in times[:3]:
            solver.solve_level(0, rho(t), faces=faces, t=t)
        solver.levels[0].set_rtol(1e-9)
        solver.solve_level(0, rho(times[3]), faces=faces, t=times[3])
        results[guess] = (solver.last_stats[0]["iterations"], solver.last_stats[0]["guess_order"])
        solver.close()
    print("iterations, guess order", results)
    assert MAX_GUESS_SUM * 1e-12 < 1e-9
    assert results["quadratic"] == (0, 2)
    assert results["extrapolated"][1] == 1 and results["extrapolated"][0] >= 1


def test_quadratic_guess_falls_back_to_linear():
    """Linear while only two timed solves are known, and when two earlier solves are so
    close in time that the quadratic's coefficients would sum to more than MAX_GUESS_SUM
    (times 0, 1, 1.0001 extrapolated to 2: c_0 ~ 2e4; 1, 1.0001, 2 to 3: c_2 ~ 2e4); a
    step 20 times the one before keeps the quadratic (sum 83)."""
    orders = _guess_orders([0.0, 1.0, 2.0, 3.0, 4.0])
    assert orders == [0, 0, 1, 2, 2]
    orders = _guess_orders([0.0, 1.0, 1.0001, 2.0, 3.0])
    assert orders == [0, 0, 1, 1, 1]
    orders = _guess_orders([0.0, 1.0, 2.0, 2.05, 3.05])
    assert orders == [0, 0, 1, 2, 2]
    orders = _guess_orders([0.0, 1.0, None, 3.0, 4.0, 5.0, 6.0])
    assert orders == [0, 0, 0, 0, 0, 1, 2]


def test_quadratic_guess_saves_iterations_and_keeps_the_answer():
    """On the moving Gaussian (whose potential is not polynomial in t) the quadratic
    guess's error is third order in the step: at least one iteration fewer than the
    linear one once three solves are known, and the same answer to kappa(A) rtol."""
    times = [0.0, 1.0, 2.0, 3.0, 4.0]
    extr, _, _ = _sequence("extrapolated", times=times)
    quad, _, phi_quad = _sequence("quadratic", times=times)
    _, _, phi_exact = _sequence("previous", rtol=1e-12, times=times)
    print("iterations extrapolated", extr, "quadratic", quad)
    assert quad[:3] == extr[:3]
    for a, b in zip(extr[3:], quad[3:]):
        assert b <= a - 1
    rel = np.linalg.norm(phi_quad[-1] - phi_exact[-1]) / np.linalg.norm(phi_exact[-1])
    assert rel <= KAPPA * 1e-8


def test_quadratic_warm_start_state_round_trips():
    """The quadratic guess's two earlier solutions go into the state; a fresh solver
    continues bit for bit.  A state without ``xprev2`` (an extrapolated run's) gives a
    linear guess next, not a quadratic one through an unknown solution."""
    a, b, state, rho, pa, pb = _checkpointed_pair("quadratic", 4)
    assert set(state) == {"x_0", "xprev_0", "xprev2_0", "times_0"}
    assert a.last_stats[0]["guess_order"] == b.last_stats[0]["guess_order"] == 2
    np.testing.assert_array_equal(pa, pb)
    c = NestedPoisson([single(16)], G=G, guess="quadratic")
    c.restore_warm_start({k: v for k, v in state.items() if k != "xprev2_0"})
    c.solve([rho[4]], t=4.0)
    assert c.last_stats[0]["guess_order"] == 1
    for solver in (a, b, c):
        solver.close()


def test_unknown_guess_is_refused():
    with pytest.raises(ValueError, match="previous | extrapolated | quadratic"):
        NestedPoisson([single(8)], G=G, guess="cubic")
