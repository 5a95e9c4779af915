"""Write parameter values back into a config file, keeping its layout and comments (tomlkit)."""
from __future__ import annotations

import math

import tomlkit

from .topology import Topology

__all__ = ["format_value", "apply_values"]

DISPLAY = {"N/m": (1.0, "N/m"), "N*s/m": (1.0, "N*s/m"), "kg": (1.0, "kg"), "kg*m^2": (1.0, "kg*m^2"),
           "m": (1e3, "mm"), "rad": (180.0 / math.pi, "deg")}


def format_value(value: float, unit: str) -> str:
    scale, shown = DISPLAY[unit]
    return f"{value * scale:.6g} {shown}"


def apply_values(text: str, topology: Topology, values: dict, comments: dict, source: str = "") -> str:
    """The config ``text`` with ``values`` (kernel names, SI) written in.

    Each written value gets the comment ``source: detail``, ``comments`` giving the detail
    per parameter; the components of one array share a comment ("x: ...; y: ...").
    """
    doc = tomlkit.parse(text)
    params = {p.name: p for p in topology.parameters}
    array_notes = {}
    for name, value in values.items():
        par = params[name]
        *path, last = par.key
        node = doc
        for part in path:
            node = node[part]
        if isinstance(last, int):          # a component of a vector: rewrite the whole array
            entries = [str(v) for v in node]
            entries[last] = format_value(value, par.unit)
            item = tomlkit.array()
            for e in entries:
                item.append(tomlkit.string(e))
            parent = doc
            for part in path[:-1]:
                parent = parent[part]
            notes = array_notes.setdefault(tuple(path), {})
            notes[last] = comments.get(name, "")
            kept = {i: n for i, n in notes.items()}
            item.comment(source + ": " + "; ".join(f"{'xy'[i]} {n}" for i, n in sorted(kept.items())))
            parent[path[-1]] = item
        else:
            item = tomlkit.string(format_value(value, par.unit))
            item.comment(source + (": " + comments[name] if comments.get(name) else ""))
            node[last] = item
    return tomlkit.dumps(doc)
