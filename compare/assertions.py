"""A small public API for users' own comparison tests.

Example (in a user's pytest file)::

    from compare import assert_agree
    assert_agree("runs/bb93/sph", "runs/bb93/grid", quantity="rho_max",
                 window=(1.0, 1.1), tol_dex=0.1)
"""

from __future__ import annotations

from pathlib import Path

from cases.runfolder import Run, read_run

from .align import max_log_difference, time_reached


class DisagreementError(AssertionError):
    """Two runs disagree beyond the tolerance; the message says where and by how much."""


def _run(r) -> Run:
    return r if isinstance(r, Run) else read_run(Path(r))


def assert_agree(run_a, run_b, quantity: str = "rho_max", window: tuple[float, float] = (0.0, 1.0),
                 tol_dex: float = 0.1) -> float:
    """Assert that ``quantity`` of two runs agrees within ``tol_dex`` over ``window`` [t_ff].

    Parameters
    ----------
    run_a, run_b : path or Run
        Run folders (any solver or resolution).
    quantity : str
        A series variable, e.g. ``rho_max`` or ``rho_cen`` [g/cm^3].
    window : (float, float)
        Time window in units of the quoted free-fall time.
    tol_dex : float
        Largest allowed |log10 a - log10 b|.

    Returns the largest difference [dex].  Raises :class:`DisagreementError` with the
    time and size of the worst difference, or when a run does not cover the window.
    """
    a, b = _run(run_a), _run(run_b)
    for r in (a, b):
        if quantity not in r.series:
            raise DisagreementError(f"{r.path}: series has no variable '{quantity}'")
        if time_reached(r.series) < window[1] - 1e-9:
            raise DisagreementError(
                f"{r.path} ends at t/t_ff = {time_reached(r.series):.4f}, before the end of "
                f"the window {window}")
    worst = max_log_difference(a.series, b.series, quantity, window)
    if worst is None:
        raise DisagreementError(f"the runs do not both cover t/t_ff = {window}")
    d, t = worst
    if d > tol_dex:
        from .align import value_at

        va, vb = value_at(a.series, quantity, t), value_at(b.series, quantity, t)
        raise DisagreementError(
            f"{quantity} disagrees by {d:.3f} dex (> {tol_dex}) at t/t_ff = {t:.4f}: "
            f"{a.path} ({a.solver}, {a.meta['resolution']}) has {va:.4e}, "
            f"{b.path} ({b.solver}, {b.meta['resolution']}) has {vb:.4e}")
    return d
