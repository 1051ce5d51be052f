"""The cluster settings of a study run through Slurm: what one run's job asks for.

They come from a small TOML file (a ``[slurm]`` table, see ``docs/cluster.md``)
and/or from command-line options, the options winning.  Every value is checked
here, before anything is submitted; a bad one raises :class:`ExecutorConfigError`
(a user error: exit status 2 on the command line).
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from cases.errors import UserError


class ExecutorConfigError(UserError, ValueError):
    """A bad executor setting (unknown key, wrong type, out-of-range value)."""


#: Slurm's memory units (powers of 1024), in MiB.
_MEM_UNITS = {"K": 1 / 1024, "M": 1, "G": 1024, "T": 1024 ** 2}
_NAME = re.compile(r"^[A-Za-z0-9_.+-]+$")


@dataclass(frozen=True)
class SlurmConfig:
    """What each run's job asks Slurm for, and how the study watches its jobs.

    Attributes
    ----------
    partition : str or None
        ``--partition``; None: the cluster's default partition.
    time_limit_min : int
        ``--time`` of one job [min].  A run longer than this is checkpointed before the
        limit and requeued, as many times as ``max_timeouts``.
    cpus_per_run : int
        ``--cpus-per-task``; the run's numba threads follow the cores the job gets.
    mem_per_run_mb : int or None
        ``--mem`` [MiB]; None: the partition's default.
    max_resubmissions : int
        How often the study resubmits a run whose job ended without finishing it
        (cancelled, failed, node failure).
    max_timeouts : int
        How often a job that reaches its time limit is requeued from its checkpoint.
    poll_interval_s : float
        Seconds between two looks at the queue.
    signal_delay_s : int
        Seconds before the time limit at which the job is told to checkpoint.
    account, qos : str or None
        ``--account`` and ``--qos`` where the cluster wants them.
    setup : tuple of str
        Shell lines run in the job before the run (e.g. ``module load python``).
    """

    partition: str | None = None
    time_limit_min: int = 60
    cpus_per_run: int = 1
    mem_per_run_mb: int | None = None
    max_resubmissions: int = 3
    max_timeouts: int = 20
    poll_interval_s: float = 10.0
    signal_delay_s: int = 120
    account: str | None = None
    qos: str | None = None
    setup: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self):
        for name in ("partition", "account", "qos"):
            v = getattr(self, name)
            if v is not None and (not isinstance(v, str) or not _NAME.match(v)):
                raise ExecutorConfigError(f"slurm.{name}: {v!r} is not a Slurm name")
        _check_int("time_limit", self.time_limit_min, 1)
        _check_int("cpus_per_run", self.cpus_per_run, 1)
        if self.mem_per_run_mb is not None:
            _check_int("mem_per_run", self.mem_per_run_mb, 1)
        _check_int("max_resubmissions", self.max_resubmissions, 0)
        _check_int("max_timeouts", self.max_timeouts, 0)
        _check_int("signal_delay_s", self.signal_delay_s, 1)
        if self.signal_delay_s >= self.time_limit_min * 60:
            raise ExecutorConfigError(
                f"slurm.signal_delay_s = {self.signal_delay_s} s must be shorter than the "
                f"time limit ({self.time_limit_min} min)")
        p = self.poll_interval_s
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not math.isfinite(p) \
                or p <= 0:
            raise ExecutorConfigError(f"slurm.poll_interval: {p!r} must be a positive number "
                                      "of seconds")
        if not all(isinstance(s, str) for s in self.setup):
            raise ExecutorConfigError("slurm.setup must be a list of shell lines (strings)")

    def sbatch_parameters(self) -> dict[str, Any]:
        """The parameters of :class:`submitit.SlurmExecutor` for one run's job."""
        p: dict[str, Any] = {"time": self.time_limit_min, "cpus_per_task": self.cpus_per_run,
                             "nodes": 1, "ntasks_per_node": 1,
                             "signal_delay_s": self.signal_delay_s}
        if self.mem_per_run_mb is not None:
            p["mem"] = f"{self.mem_per_run_mb}M"
        for name in ("partition", "account", "qos"):
            if getattr(self, name) is not None:
                p[name] = getattr(self, name)
        if self.setup:
            p["setup"] = list(self.setup)
        return p


def _check_int(name: str, v, low: int) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise ExecutorConfigError(f"slurm.{name}: {v!r} must be an integer >= {low}")


def parse_time_limit(value) -> int:
    """Minutes from a Slurm time limit: an integer of minutes or a string
    ``M``, ``M:S``, ``H:M:S``, ``D-H``, ``D-H:M`` or ``D-H:M:S`` (seconds round up)."""
    if isinstance(value, bool):
        raise ExecutorConfigError(f"slurm.time_limit: {value!r} is not a time")
    if isinstance(value, int):
        return value
    if not isinstance(value, str):
        raise ExecutorConfigError(f"slurm.time_limit: {value!r} is not a time")
    m = re.fullmatch(r"(?:(\d+)-)?(\d+)(?::(\d+))?(?::(\d+))?", value.strip())
    if not m:
        raise ExecutorConfigError(f"slurm.time_limit: {value!r} is not a Slurm time limit "
                                  "(minutes, H:MM:SS or D-HH:MM:SS)")
    days, a, b, c = (int(x) if x is not None else None for x in m.groups())
    if days is not None:  # D-H[:M[:S]]
        seconds = ((days * 24 + a) * 60 + (b or 0)) * 60 + (c or 0)
    elif c is not None:  # H:M:S
        seconds = (a * 60 + b) * 60 + c
    elif b is not None:  # M:S
        seconds = a * 60 + b
    else:  # M
        seconds = a * 60
    return math.ceil(seconds / 60)


def parse_memory(value) -> int:
    """MiB from a Slurm memory size: an integer of MiB or a string such as ``4G``,
    ``500M`` or ``2000`` (units K, M, G, T, powers of 1024; default M)."""
    if isinstance(value, bool):
        raise ExecutorConfigError(f"slurm.mem_per_run: {value!r} is not a memory size")
    if isinstance(value, int):
        return value
    if not isinstance(value, str):
        raise ExecutorConfigError(f"slurm.mem_per_run: {value!r} is not a memory size")
    m = re.fullmatch(r"(\d+(?:\.\d+)?)\s*([KMGT]?)B?", value.strip().upper())
    if not m:
        raise ExecutorConfigError(f"slurm.mem_per_run: {value!r} is not a memory size "
                                  "(e.g. 4G or 500M)")
    return max(1, math.ceil(float(m.group(1)) * _MEM_UNITS[m.group(2) or "M"]))


#: TOML key -> (SlurmConfig field, converter).
_KEYS = {
    "partition": ("partition", None),
    "time_limit": ("time_limit_min", parse_time_limit),
    "cpus_per_run": ("cpus_per_run", None),
    "mem_per_run": ("mem_per_run_mb", parse_memory),
    "max_resubmissions": ("max_resubmissions", None),
    "max_timeouts": ("max_timeouts", None),
    "poll_interval": ("poll_interval_s", None),
    "signal_delay_s": ("signal_delay_s", None),
    "account": ("account", None),
    "qos": ("qos", None),
    "setup": ("setup", tuple),
}


def config_from_mapping(values: dict[str, Any], base: SlurmConfig | None = None) -> SlurmConfig:
    """A :class:`SlurmConfig` from the keys of a ``[slurm]`` table (see ``_KEYS``);
    keys that are absent keep ``base``'s value."""
    unknown = sorted(set(values) - set(_KEYS))
    if unknown:
        raise ExecutorConfigError(f"slurm: unknown key(s) {', '.join(unknown)} (known: "
                                  f"{', '.join(_KEYS)})")
    changes = {}
    for key, v in values.items():
        name, conv = _KEYS[key]
        if key == "setup" and not isinstance(v, (list, tuple)):
            raise ExecutorConfigError("slurm.setup must be a list of shell lines (strings)")
        changes[name] = conv(v) if conv is not None else v
    return replace(base or SlurmConfig(), **changes)


def load_config(path: Path) -> SlurmConfig:
    """The ``[slurm]`` table of the TOML file ``path``."""
    try:
        data = tomllib.loads(Path(path).read_text())
    except OSError as exc:
        raise ExecutorConfigError(f"cannot read {path}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ExecutorConfigError(f"{path}: not valid TOML ({exc})") from None
    other = sorted(set(data) - {"slurm"})
    if other or not isinstance(data.get("slurm", {}), dict):
        raise ExecutorConfigError(f"{path}: expected one [slurm] table, found "
                                  f"{', '.join(other) or 'a non-table slurm'}")
    return config_from_mapping(data.get("slurm", {}))


def config_keys() -> list[str]:
    """The keys of a ``[slurm]`` table."""
    return list(_KEYS)

