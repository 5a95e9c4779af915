"""Write parameter values back into a config file, keeping its layout and comments (tomlkit).

Where a value goes and in which unit it is written come from the parameter spec.
"""
from __future__ import annotations

import tomlkit

from .errors import InputError
from .spec import KINDS, Parameter
from .topology import Topology

__all__ = ["format_value", "apply_values"]


def format_value(value: float, par) -> str:
    """``value`` (SI) as a config string in the display unit of ``par``.

    Parameters
    ----------
    value : float
        SI value.
    par : Parameter or str
        A spec entry, or an SI unit of one of the spec's kinds (``"m"`` -> millimetres).
    """
    if not isinstance(par, Parameter):
        kind = next((k for k in KINDS.values() if k.unit == par), None)
        if kind is None:
            raise InputError(f"no parameter kind has the SI unit {par!r}")
        shown, scale = kind.display
    else:
        shown, scale = par.display_unit, par.display_scale
    return f"{value / scale:.6g} {shown}"


def apply_values(text: str, topology: Topology, values: dict, comments: dict, source: str = "") -> str:
    """The config ``text`` with ``values`` (kernel names, SI) written in.

    Each written value gets the comment ``source: detail``, ``comments`` giving the detail
    per parameter; the components of one array share a comment ("x: ...; y: ...").
    """
    doc = tomlkit.parse(text)
    params = {p.name: p for p in topology.parameters}
    unknown = [n for n in values if n not in params]
    if unknown:
        raise InputError(f"not parameters of {topology.name}: {', '.join(unknown)}")
    array_notes = {}
    for name, value in values.items():
        par = params[name]
        *path, last = par.path
        node = doc
        for part in path:
            node = node.get(part) if hasattr(node, "get") else node[part]
        if isinstance(last, int):          # a component of a vector: rewrite the whole array
            if node is None:               # left out of the config: its components' defaults
                size = 1 + max(p.path[-1] for p in params.values() if p.path[:-1] == par.path[:-1])
                node = [format_value(0.0, par)] * size
            entries = [str(v) for v in node]
            entries[last] = format_value(value, par)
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
            item = tomlkit.string(format_value(value, par))
            item.comment(source + (": " + comments[name] if comments.get(name) else ""))
            node[last] = item
    return tomlkit.dumps(doc)
