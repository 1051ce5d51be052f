"""The registry of peer formats: every built-in backend, found by name or by asking
each whether it can open a file."""

from __future__ import annotations

from pathlib import Path

from . import athena, gadget, phantom, yt_import  # noqa: F401  (each registers its backends)
from .backends import _REGISTRY, Backend
from .errors import PeerFileError


def formats() -> list[str]:
    """Names of every registered format."""
    return sorted(_REGISTRY)


def get_backend(name: str) -> Backend:
    """The backend of format ``name``; :class:`PeerFileError` for an unknown one."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise PeerFileError(f"unknown format {name!r}; formats: {', '.join(formats())}") from None


def guess_format(path: Path) -> str | None:
    """The first registered format whose backend says it can open ``path``."""
    for name, b in sorted(_REGISTRY.items()):
        try:
            if b.guess_can_open(path):
                return name
        except OSError:
            continue
    return None
