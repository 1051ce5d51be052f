"""The exception types every layer shares.

:class:`UserError` is the one type for mistakes a user can make (an unknown case, a
bad key or value, a bad option, a run folder that does not fit the request); the
command line prints its message on one line and exits with status 2.
:class:`NumericalFailure` is a solver state that cannot be continued; the run loop
writes a diagnostic snapshot and the run ends with status 1.
"""

from __future__ import annotations


class UserError(Exception):
    """A mistake the user can correct; one-line message, exit status 2."""


class NumericalFailure(RuntimeError):
    """A solver state that cannot be continued (NaN, negative density, a time step
    below its floor, a Poisson solve that did not converge).

    Solvers raise it with what failed, where (index or position), the time [s]
    and the step; the run loop writes a diagnostic snapshot and stops the run.
    """

    def __init__(self, quantity: str, where: str, t: float, step: int, detail: str = ""):
        self.quantity, self.where, self.t, self.step = quantity, where, t, step
        self.detail = detail
        super().__init__(f"{quantity} at {where}, t = {t:.6e} s, step {step}"
                         + (f": {detail}" if detail else ""))
