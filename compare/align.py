"""Lining up time series of different runs: values at given times, threshold
crossings, time lags and log-density differences.

All functions take an xarray Dataset in the run-folder schema (dimension
``time``, variables ``t_tff`` and densities in g/cm^3).  Densities are
interpolated linearly in log10 rho against t/t_ff, which is how the curves are
plotted and compared.
"""

from __future__ import annotations

import math

import numpy as np

#: Times [t_ff] at which densities are reported (the paper's figure times).
REPORT_TIMES = (1.0, 1.1, 1.15, 1.2, 1.25, 1.3)
#: Thresholds [g/cm^3] whose first crossing by rho_max is timed.
THRESHOLDS = (1e-16, 1e-15, 1e-14, 1e-13)
#: The quasi-static rho_cen window of the paper [t_ff].
QUASI_STATIC_WINDOW = (1.15, 1.20)


def time_reached(ds) -> float:
    """Last output time [t_ff] of a series."""
    return float(ds["t_tff"].values[-1]) if ds.sizes.get("time", 0) else 0.0


def value_at(ds, var: str, t_tff: float) -> float | None:
    """``var`` at ``t_tff`` (log-linear interpolation); None outside the series."""
    t = ds["t_tff"].values
    if t.size == 0 or t_tff < t[0] - 1e-9 or t_tff > t[-1] + 1e-9:
        return None
    y = ds[var].values.astype(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ly = np.log10(y)
    if not np.all(np.isfinite(ly)):
        return float(np.interp(t_tff, t, y))
    return float(10 ** np.interp(t_tff, t, ly))


def first_crossing(t, y, threshold: float) -> float | None:
    """First time ``y`` reaches ``threshold``, interpolated in log10 y between the two
    samples around it; the sample time itself when the one before is not a positive
    finite number (or there is none).  None when ``y`` never reaches it."""
    y = np.asarray(y, dtype=float)
    above = np.nonzero(y >= threshold)[0]
    if above.size == 0:
        return None
    k = int(above[0])
    if k == 0 or not (y[k - 1] > 0 and math.isfinite(y[k - 1])):
        return float(t[k])
    y0, y1 = math.log10(y[k - 1]), math.log10(y[k])
    f = (math.log10(threshold) - y0) / (y1 - y0) if y1 > y0 else 1.0
    return float(t[k - 1] + f * (t[k] - t[k - 1]))


def crossing_time(ds, var: str, threshold: float) -> float | None:
    """First time [t_ff] ``var`` reaches ``threshold`` (log-linear between outputs)."""
    return first_crossing(ds["t_tff"].values, ds[var].values, threshold)


def time_lag(ds, ref, var: str = "rho_max",
             thresholds: tuple[float, ...] = THRESHOLDS) -> float | None:
    """Mean lag [t_ff] of ``ds`` behind ``ref`` over the thresholds both cross."""
    lags = []
    for th in thresholds:
        a, b = crossing_time(ds, var, th), crossing_time(ref, var, th)
        if a is not None and b is not None:
            lags.append(a - b)
    return float(np.mean(lags)) if lags else None


def rms_log_difference(ds, ref, var: str = "rho_cen",
                       window: tuple[float, float] = QUASI_STATIC_WINDOW,
                       samples: int = 51) -> float | None:
    """RMS of log10(var) - log10(var_ref) [dex] over a window [t_ff] both cover."""
    t0, t1 = window
    if time_reached(ds) < t1 - 1e-9 or time_reached(ref) < t1 - 1e-9:
        return None
    ts = np.linspace(t0, t1, samples)
    d = [math.log10(value_at(ds, var, t)) - math.log10(value_at(ref, var, t)) for t in ts]
    return float(np.sqrt(np.mean(np.square(d))))


def max_log_difference(ds, ref, var: str, window: tuple[float, float],
                       samples: int = 101) -> tuple[float, float] | None:
    """Largest |log10 var - log10 var_ref| [dex] over a window and the time [t_ff] of it."""
    t0, t1 = window
    t_end = min(time_reached(ds), time_reached(ref))
    if t_end < t1 - 1e-9 or ds["t_tff"].values[0] > t0 + 1e-9:
        return None
    ts = np.linspace(t0, t1, samples)
    d = np.array([abs(math.log10(value_at(ds, var, t)) - math.log10(value_at(ref, var, t)))
                  for t in ts])
    k = int(np.argmax(d))
    return float(d[k]), float(ts[k])
