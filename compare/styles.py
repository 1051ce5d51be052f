"""Matplotlib styles of the methods, from their registry entries."""

from __future__ import annotations

from cases import registry


def method_styles(names) -> dict[str, dict]:
    """Colour and marker of each method in ``names`` (one entry per method, in order): the
    entry's own colour, or the next colour of the cycle for methods that have none (and
    for methods the registry does not know)."""
    out, cycle = {}, 0
    for name in dict.fromkeys(names):
        entry = registry.find(name)
        colour = entry.style.get("color") if entry is not None else None
        if colour is None:
            colour, cycle = f"C{cycle}", cycle + 1
        out[name] = dict(color=colour, marker=entry.marker if entry is not None else "o")
    return out
