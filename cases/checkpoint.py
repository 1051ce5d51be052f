"""Checkpoints: the whole state of a run in one HDF5 file, written atomically.

A checkpoint holds the driver's bookkeeping (time, step count, output and
snapshot counters, wall time so far) as attributes and the solver's state (the
dict of arrays and scalars that ``solver.checkpoint_state()`` returns) in the
group ``state``.  It is written to a temporary file, flushed, fsynced and
renamed, so that a crash during a write leaves the previous checkpoint intact.
The newest two are kept.  The series up to the checkpoint's time is kept in
it too (group ``series``), so that resuming restores every row written before.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .runfolder import StorageError, ensure_space

CHECKPOINT_DIR = "checkpoints"
KEEP = 2


class CheckpointError(RuntimeError):
    """A checkpoint could not be written or read; one-line message."""


def checkpoint_dir(run_dir: Path) -> Path:
    """The checkpoints folder of a run folder."""
    return Path(run_dir) / CHECKPOINT_DIR


def _put(group: h5py.Group, key: str, value: Any) -> None:
    if isinstance(value, dict):
        sub = group.create_group(key)
        for k, v in value.items():
            _put(sub, k, v)
    elif isinstance(value, np.ndarray):
        group.create_dataset(key, data=value)
    else:
        group.attrs[key] = value


def _get(group: h5py.Group) -> dict[str, Any]:
    out: dict[str, Any] = {k: (v.item() if isinstance(v, np.generic) else v)
                           for k, v in group.attrs.items()}
    for k, v in group.items():
        out[k] = _get(v) if isinstance(v, h5py.Group) else v[...]
    return out


def state_nbytes(state: dict[str, Any]) -> int:
    """Bytes of the arrays in a (nested) state dict, plus 64 bytes per scalar."""
    total = 0
    for v in state.values():
        if isinstance(v, dict):
            total += state_nbytes(v)
        elif isinstance(v, np.ndarray):
            total += v.nbytes
        else:
            total += 64
    return total


def write_checkpoint(run_dir: Path, index: int, driver: dict[str, Any],
                     state: dict[str, Any], series: dict[str, Any] | None = None) -> Path:
    """Write checkpoint ``index`` atomically; returns its path.

    ``series`` (``RunWriter.series_record()``) is the series up to the checkpoint's
    time, kept in the group ``series`` so that a resumed run does not depend on
    series.nc having been rewritten at the checkpoint.

    Raises :class:`CheckpointError` (the previous checkpoint stays intact) when the
    disk is full or the folder is not writable.
    """
    folder = checkpoint_dir(run_dir)
    path = folder / f"checkpoint_{index:04d}.h5"
    tmp = folder / f".checkpoint_{index:04d}.h5.tmp"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        ensure_space(folder, state_nbytes(state), path.name)
        with h5py.File(tmp, "w") as f:
            for k, v in driver.items():
                f.attrs[k] = v
            f.attrs["complete"] = True
            _put(f, "state", state)
            if series is not None:
                _put(f, "series", series)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except StorageError as exc:
        raise CheckpointError(str(exc)) from None
    except (OSError, RuntimeError) as exc:  # h5py reports a full disk as RuntimeError
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        text = "No space left on device" if "No space left" in str(exc) else (
            getattr(exc, "strerror", None) or str(exc))
        raise CheckpointError(f"cannot write checkpoint {path}: {text}") from None
    for old in sorted(folder.glob("checkpoint_*.h5"))[:-KEEP]:
        old.unlink(missing_ok=True)
    return path


def read_checkpoint(path: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """(driver bookkeeping, solver state) of one checkpoint."""
    try:
        with h5py.File(path, "r") as f:
            if not f.attrs.get("complete", False):
                raise CheckpointError(f"{path} is incomplete")
            driver = {k: (v.item() if isinstance(v, np.generic) else v)
                      for k, v in f.attrs.items()}
            state = _get(f["state"])
    except (OSError, KeyError) as exc:
        raise CheckpointError(f"{path} cannot be read ({exc})") from None
    return driver, state


def read_checkpoint_series(path: Path) -> dict[str, Any] | None:
    """The series record a checkpoint holds (``write_checkpoint``), None when it holds
    none (checkpoints written before the series was kept in them)."""
    try:
        with h5py.File(path, "r") as f:
            return _get(f["series"]) if "series" in f else None
    except OSError as exc:
        raise CheckpointError(f"{path} cannot be read ({exc})") from None


def newest_valid_checkpoint(run_dir: Path) -> tuple[Path, dict, dict] | None:
    """The newest checkpoint that reads back, with its contents; None if there is none."""
    for path in sorted(checkpoint_dir(run_dir).glob("checkpoint_*.h5"), reverse=True):
        try:
            driver, state = read_checkpoint(path)
        except CheckpointError:
            continue
        return path, driver, state
    return None
