"""A protocol-complete solver with a closed-form state, for testing the driver."""

import time

import h5py
import numpy as np

from cases.driver import NumericalFailure


class ToySolver:
    """rho_max = 1e-18 exp(t / t_ff); optional NaN at ``nan_at`` [s]; ``sleep`` s per step."""

    name = "sph"
    unit = "particles"

    def __init__(self, spec, dt, nan_at=None, sleep=0.0, dt_floor=None):
        self.spec = spec
        self.t = 0.0
        self.steps = 0
        self.dt = dt
        self.tau = spec.time.t_ff_quoted
        self.nan_at = nan_at
        self.sleep = sleep
        self.dt_floor = dt_floor
        self.state = np.arange(10.0)

    @property
    def rho_max(self):
        if self.nan_at is not None and self.t >= self.nan_at:
            return float("nan")
        return 1e-18 * np.exp(self.t / self.tau)

    def resolution(self):
        return "N=100"

    def series_attrs(self):
        return {"rho_crit": 1e-15}

    def step(self, t_stop):
        if self.sleep:
            time.sleep(self.sleep)
        if self.dt_floor is not None and self.dt < self.dt_floor:
            raise NumericalFailure("time step", "particle 3", self.t, self.steps,
                                   f"dt = {self.dt:.3e} s below the floor {self.dt_floor:.3e} s")
        self.t = min(self.t + self.dt, t_stop)
        self.steps += 1
        self.state = self.state * 1.0001 + self.t / self.tau
        return 100

    def diagnostics(self):
        return {"rho_max": self.rho_max, "rho_cen": 0.5 * self.rho_max, "mass": 2e33,
                "e_kin": float(self.state.sum()), "e_grav": -2.0, "e_therm": 0.5, "l_z": 3.0,
                "n_bins": 1.0}

    def write_snapshot(self, path, attrs):
        with h5py.File(path, "w") as f:
            f.attrs.update(attrs)
            f["state"] = self.state

    def progress(self):
        return {}

    def checkpoint_state(self):
        return {"t": self.t, "steps": self.steps, "state": self.state.copy()}

    def restore_state(self, state):
        self.t = float(state["t"])
        self.steps = int(state["steps"])
        self.state = np.array(state["state"])


class ToyModule:
    """Stands in for a solver package: ``build_solver(spec)``."""

    def __init__(self, **kwargs):
        self.kwargs = kwargs

    def build_solver(self, spec, **options):
        return ToySolver(spec, **self.kwargs)
