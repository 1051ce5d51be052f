"""Block time steps against one global step on the pressure-free collapse (test 4).

The same rho_cen(t) within 1% at every comparison time up to rho_cen ~ 100 rho0.
Both runs are second order in time and differ only in their steps; at 100 rho0 a 1%
difference is a lag of 2.4e-4 t_ff (d ln rho / d(t / t_ff) = 42).  The 1% is an accuracy
requirement, not derived (measured at N = 2000: at most 0.34%, at 0.9 t_ff; each run is
1.2-1.3% below free fall at the end).  The exact-equality tests below are
determinism checks.
"""

import numpy as np
import pytest
from test_sph_collapse import run_collapse_solver

from sph import timestep as ts

N = 2000
TOLERANCE = 0.01


def test_block_steps_match_global_step():
    block, up_block = run_collapse_solver(N)
    shared, up_shared = run_collapse_solver(N, max_bins=1)
    for (f, _, rb), (_, _, rs) in zip(block, shared):
        assert abs(rb / rs - 1.0) < TOLERANCE, f"t = {f} t_ff: {rb:.4g} vs {rs:.4g}"
    assert up_block > 0 and up_shared > 0


def _chain_csr(n):
    """Neighbour lists of a 1-D chain: i's neighbours are i-1, i, i+1."""
    start = np.zeros(n, dtype=np.int64)
    count = np.zeros(n, dtype=np.int64)
    nbr = []
    for i in range(n):
        start[i] = len(nbr)
        row = [j for j in (i - 1, i, i + 1) if 0 <= j < n]
        nbr += row
        count[i] = len(row)
    return start, count, np.array(nbr, dtype=np.int64)


def test_bins_for_is_the_smallest_power_of_two_not_above_the_request():
    dt_top = 1.0
    req = np.array([1.0, 0.6, 0.5, 0.26, 1e-9, 2.0])
    b = ts.bins_for(req, dt_top, 10)
    assert list(b) == [0, 1, 1, 2, 9, 0]
    assert np.all(dt_top / 2.0 ** b[:4] <= req[:4])


def test_limiter_and_wake_up_keep_neighbour_ratio_at_most_four():
    n, nb = 9, 12
    start, count, nbr = _chain_csr(n)
    bins = np.zeros(n, dtype=np.int64)
    t_start = np.zeros(n, dtype=np.int64)
    t_end = np.full(n, 1 << (nb - 1), dtype=np.int64)
    # particle 4 finishes a short step at tick 'now' and asks for bin 8
    now = 1 << (nb - 1 - 8)
    active = np.array([4], dtype=np.int64)
    bins[4] = 8
    t_end[4] = now
    b_new = bins.copy()
    ts.limit_active_bins(active, b_new, bins, bins.copy(), now, nb, start, count, nbr)
    assert b_new[4] >= 8
    bins[4] = b_new[4]
    t_end[4] = now + (1 << (nb - 1 - bins[4]))
    wake = np.full(n, -1, dtype=np.int64)
    woken = ts.wake_neighbours(active, bins, now, nb, start, count, nbr, t_start, t_end, wake)
    assert sorted(woken) == [3, 5]
    for j in (3, 5):
        assert bins[j] >= bins[4] - ts.LIMITER_BINS
        assert t_end[j] > now and t_end[j] % (1 << (nb - 1 - bins[j])) == 0


def test_outputs_between_substeps_leave_the_run_unchanged():
    """Stopping at output times (predicted states) does not alter the block steps."""
    from cases.spec import load_case
    from sph import build_solver

    spec = load_case("bb93", ["sph.n_particles=1000"])
    tff = spec.time.t_ff_quoted
    a, b = build_solver(spec), build_solver(spec)
    drifted = 0
    for k in range(1, 7):
        while a.t < k * 0.01 * tff * (1 - 1e-12):
            a.step(k * 0.01 * tff)
        assert a.t == pytest.approx(k * 0.01 * tff, rel=1e-12)
        drifted += a.stepper.in_flight and a.state.t < a.t_code
        a.diagnostics()
    while b.t < 0.06 * tff * (1 - 1e-12):
        b.step(0.06 * tff)
    assert drifted > 0  # some outputs fell inside a top-level step
    assert a.stepper.substeps == b.stepper.substeps
    for name in ("pos", "vel", "vel_half", "acc", "bins", "t_end"):
        np.testing.assert_array_equal(getattr(a.state, name), getattr(b.state, name))
    np.testing.assert_array_equal(a.rho, b.rho)


def test_predicted_state_is_the_drift_of_the_last_substep():
    from cases.spec import load_case
    from sph import build_solver

    spec = load_case("bb93", ["sph.n_particles=1000"])
    s = build_solver(spec)
    t_out = 0.013 * spec.time.t_ff_quoted
    while s.t < t_out * (1 - 1e-12):
        s.step(t_out)
    assert s.stepper.in_flight and s.state.t < s.t_code
    st, stp = s.state, s.stepper
    pos, vel = stp.predicted(s.t_code)
    dt = s.t_code - st.t
    np.testing.assert_allclose(pos, st.pos + st.vel_half * dt, rtol=0, atol=1e-15)
    # a particle's predicted velocity is its synchronised one advanced by a (t - t_end_last)
    just = np.flatnonzero(st.t_start == stp.now)
    assert just.size > 0
    np.testing.assert_allclose(vel[just], st.vel[just] + st.acc[just] * dt, rtol=1e-12,
                               atol=1e-12 * np.abs(st.vel).max())
    d = s.diagnostics()
    m = s.mass
    scale = s.units.mass * s.units.velocity
    p_x = float(np.sum(m * vel[:, 0])) * scale
    p_abs = float(np.sum(m * np.abs(vel[:, 0]))) * scale
    assert d["p_x"] == pytest.approx(p_x, rel=0, abs=1e-12 * p_abs)
    p_sync = float(np.sum(m * st.vel[:, 0])) * scale
    assert abs(p_sync - p_x) > 1e-9 * p_abs  # the check can tell the two states apart
    assert st.pos is not pos  # the state itself is not drifted


def test_step_calls_cut_short_change_nothing(monkeypatch):
    """A step() call that returns mid-block (SUBSTEPS_PER_CALL) resumes bit for bit."""
    from sph import simulation

    calls = []
    step = simulation.SphSolver.step

    def counted(self, t_stop):
        calls.append(t_stop)
        return step(self, t_stop)

    monkeypatch.setattr(simulation.SphSolver, "step", counted)
    whole, up_whole = run_collapse_solver(800)
    n_whole = len(calls)
    monkeypatch.setattr(simulation, "SUBSTEPS_PER_CALL", 1)
    cut, up_cut = run_collapse_solver(800)
    assert len(calls) - n_whole > n_whole  # the cut run did return mid-block
    assert cut == whole and up_cut == up_whole
