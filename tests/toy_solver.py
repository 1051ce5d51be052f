"""A third method with a closed-form state, for testing the run layer and compare.

The toy is a complete :class:`cases.solver.Solver` with its own snapshot format and
registry entry (:data:`ENTRY`, also declared as the entry point ``toy`` of the test
distribution in tests/plugin/): a uniform sphere of the case's cloud mass whose
density grows as rho = 1e-18 exp(t / t_ff) inside radius R(t) = R0 exp(-t / (3 t_ff)).
Its resolution guard is rho_max / TOY_RHO_LIMIT.
"""

import math
import time
from dataclasses import replace

import h5py
import numpy as np

from cases.derived import cloud_mass
from cases.solver import (
    Guard,
    NumericalFailure,
    ResolutionAxis,
    SnapshotFormat,
    Solver,
    SolverEntry,
)

#: The toy's resolution limit [g/cm^3]: its guard breaks at rho_max = TOY_RHO_LIMIT.
TOY_RHO_LIMIT = 1e-15
#: Central density at t = 0 [g/cm^3].
TOY_RHO0 = 1e-18


class ToySolver(Solver):
    """rho_max = 1e-18 exp(t / t_ff); optional NaN at ``nan_at`` [s]; ``sleep`` s per step."""

    name = "toy"
    unit = "elements"
    supports_checkpoints = True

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
        self.timing = {"toy_seconds": 0.0}

    @property
    def rho_max(self):
        if self.nan_at is not None and self.t >= self.nan_at:
            return float("nan")
        return TOY_RHO0 * np.exp(self.t / self.tau)

    def radius(self):
        """Radius of the toy sphere [cm]."""
        return self.spec.cloud.radius * math.exp(-self.t / (3 * self.tau))

    def resolution(self):
        return f"n={self.spec.sph.n_particles}"

    def series_attrs(self):
        return {"toy_limit": TOY_RHO_LIMIT}

    def step(self, t_stop):
        t0 = time.perf_counter()
        if self.sleep:
            time.sleep(self.sleep)
        if self.dt_floor is not None and self.dt < self.dt_floor:
            raise NumericalFailure("time step", "element 3", self.t, self.steps,
                                   f"dt = {self.dt:.3e} s below the floor {self.dt_floor:.3e} s")
        self.t = min(self.t + self.dt, t_stop)
        self.steps += 1
        self.state = self.state * 1.0001 + self.t / self.tau
        self.timing["toy_seconds"] += time.perf_counter() - t0
        return 100

    def diagnostics(self):
        return {"rho_max": self.rho_max, "rho_cen": 0.5 * self.rho_max,
                "mass": cloud_mass(self.spec), "e_kin": float(self.state.sum()),
                "e_grav": -2.0, "e_therm": 0.5, "l_z": 3.0, "n_bins": 1.0}

    def guard_ratio(self):
        return self.rho_max / TOY_RHO_LIMIT

    def guard_where(self):
        return "at the centre"

    def write_snapshot(self, path, attrs):
        with h5py.File(path, "w") as f:
            f.attrs.update(attrs)
            f.attrs["toy_radius"] = self.radius()
            f.attrs["toy_rho"] = self.rho_max
            f.attrs["t"] = self.t
            f["state"] = self.state

    def checkpoint_state(self):
        return {"t": self.t, "steps": self.steps, "state": self.state.copy()}

    def restore_state(self, state):
        self.t = float(state["t"])
        self.steps = int(state["steps"])
        self.state = np.array(state["state"])


class ToySnapshots(SnapshotFormat):
    """The toy's snapshots: a uniform sphere (attributes toy_radius [cm], toy_rho)."""

    name = "toy-hdf5"

    def can_open(self, path):
        try:
            with h5py.File(path, "r") as f:
                return "toy_radius" in f.attrs
        except OSError:
            return False

    def time(self, path):
        with h5py.File(path, "r") as f:
            return float(f.attrs["t"])

    def _sphere(self, path, window):
        with h5py.File(path, "r") as f:
            r, rho = float(f.attrs["toy_radius"]), float(f.attrs["toy_rho"])
        d = np.linalg.norm(window.points(), axis=1).reshape(window.cells)
        return np.where(d < r, rho, 1e-3 * TOY_RHO0)

    def sample(self, path, window, fields=("rho",), smoothing=None):
        out = {"rho": self._sphere(path, window)}
        for k in ("vx", "vy", "vz"):
            out[k] = np.zeros(window.cells)
        return {k: out[k] for k in fields}

    def guard(self, path, window, attrs, spec, smoothing=None):
        return self._sphere(path, window) / float(attrs["toy_limit"])

    def total_mass(self, path):
        with h5py.File(path, "r") as f:
            return 4 / 3 * math.pi * float(f.attrs["toy_radius"]) ** 3 * float(f.attrs["toy_rho"])


#: Options of the toy's build for tests (time step [t_ff units], faults).
TOY_DEFAULTS = {"dt_tff": 0.013}


def build(spec, dt_tff=None, **kwargs):
    """The toy solver; ``dt_tff`` its step in quoted free-fall times."""
    dt = (TOY_DEFAULTS["dt_tff"] if dt_tff is None else dt_tff) * spec.time.t_ff_quoted
    if "dt" in kwargs:
        dt = kwargs.pop("dt")
    return ToySolver(spec, dt, **kwargs)


ENTRY = SolverEntry(
    name="toy", title="toy", build=build,
    axis=ResolutionAxis(key="sph.n_particles", flag="n", symbol="n", folder="n",
                        help="toy sizes (only a label)"),
    memory_bytes=lambda spec: 1 << 20, snapshots=ToySnapshots(),
    guard=Guard(ratio="rho_max / toy_limit", meaning="the toy's density limit is passed",
                reference="the toy's definition",
                limit_text=lambda attrs, spec: f"toy_limit = {attrs['toy_limit']:.1e} g/cm^3"),
    style={"color": "C3", "lw": 1.0, "ls": "--"}, marker="^", reference_rank=5, order=5,
)


def toy_entry(**kwargs):
    """The toy's entry with fixed build options (dt, nan_at, sleep, dt_floor)."""
    return replace(ENTRY, build=lambda spec, **_: build(spec, **kwargs))
