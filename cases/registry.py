"""The registry of methods: every :class:`~cases.solver.SolverEntry` that is installed.

Entries are found through the Python entry-point group ``sphgrid.solvers``: a
package (sphgrid's own solvers or one outside sphgrid) declares in its
``pyproject.toml``::

    [project.entry-points."sphgrid.solvers"]
    mymethod = "mypackage.entry:ENTRY"

where ``ENTRY`` is a :class:`~cases.solver.SolverEntry`.  :func:`register` adds an
entry in-process (tests, notebooks).  Nothing outside a solver's own package
branches on a solver's name: it asks the registry.
"""

from __future__ import annotations

from importlib.metadata import entry_points

from .errors import UserError
from .solver import SolverEntry

#: The entry-point group of sphgrid's methods.
GROUP = "sphgrid.solvers"

_loaded: dict[str, SolverEntry] | None = None
_extra: dict[str, SolverEntry] = {}


class UnknownSolver(UserError):
    """A solver name that no installed entry provides."""


def _load() -> dict[str, SolverEntry]:
    global _loaded
    if _loaded is None:
        found: dict[str, SolverEntry] = {}
        for ep in entry_points(group=GROUP):
            entry = ep.load()
            if not isinstance(entry, SolverEntry):
                raise TypeError(f"entry point {ep.name} = {ep.value} is not a SolverEntry")
            if entry.name != ep.name:
                raise TypeError(f"entry point {ep.name} names its entry {entry.name!r}")
            found[entry.name] = entry
        _loaded = found
    return _loaded


def solvers() -> list[SolverEntry]:
    """Every registered entry in display order (``order``, then name)."""
    merged = {**_load(), **_extra}
    return sorted(merged.values(), key=lambda e: (e.order, e.name))


def names() -> list[str]:
    """The registered names in display order."""
    return [e.name for e in solvers()]


def get(name: str) -> SolverEntry:
    """The entry called ``name``; :class:`UnknownSolver` (a user error) otherwise."""
    for e in solvers():
        if e.name == name:
            return e
    raise UnknownSolver(f"no solver called {name!r} is installed (available: "
                        f"{', '.join(names()) or 'none'})")


def find(name: str) -> SolverEntry | None:
    """The entry called ``name``, or None (e.g. a run folder imported from a peer code)."""
    return next((e for e in solvers() if e.name == name), None)


def reload() -> None:
    """Forget the entry points found so far (after installing a package in-process)."""
    global _loaded
    _loaded = None


def register(entry: SolverEntry) -> None:
    """Add (or replace) an entry in this process."""
    _extra[entry.name] = entry


def unregister(name: str) -> None:
    """Remove an entry added with :func:`register`."""
    _extra.pop(name, None)
