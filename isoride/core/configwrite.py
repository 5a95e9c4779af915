"""Write parameter values back into a config file, keeping its layout and comments (tomlkit).

Where a value goes comes from the parameter spec; it is written in the unit the config used
for that key (``"258.7 N/mm"`` is replaced by ``"541.464 N/mm"``; a bare SI number by the SI
unit), or in the spec's display unit where the config leaves the key out.
"""
from __future__ import annotations

import re

import tomlkit

from .errors import InputError
from .spec import KINDS, Parameter
from .topology import Topology
from .units import written_unit

__all__ = ["format_value", "apply_values", "config_unit"]


def format_value(value: float, par, unit=None) -> str:
    """``value`` (SI) as a config string, to six significant digits.

    Parameters
    ----------
    value : float
        SI value.
    par : Parameter or str
        A spec entry, or an SI unit of one of the spec's kinds (``"m"`` -> millimetres).
    unit : (str, float), optional
        The unit to write and its size in SI units (:func:`config_unit`); default the
        display unit of ``par``.
    """
    if unit is not None:
        shown, scale = unit
    elif not isinstance(par, Parameter):
        kind = next((k for k in KINDS.values() if k.unit == par), None)
        if kind is None:
            raise InputError(f"no parameter kind has the SI unit {par!r}")
        shown, scale = kind.display
    else:
        shown, scale = par.display_unit, par.display_scale
    return f"{value / scale:.6g} {shown}"


def config_unit(raw: dict, par: Parameter) -> tuple:
    """(unit, size in SI units) in which the config document ``raw`` writes ``par``'s key:
    the unit of its value (SI for a bare number), else the spec's display unit."""
    node = raw
    for part in par.path:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            node = None
            break
    return written_unit(node, par.unit) or (par.display_unit, par.display_scale)


def _merged(doc, text: str, config_path):
    """The config over the one it ``extends`` (a dict, as :func:`isoride.core.config.with_base`
    gives it), or None for a config that extends none."""
    model = doc.get("model")
    if not hasattr(model, "get") or "extends" not in model:
        return None
    import tomllib

    from .config import with_base

    return with_base(tomllib.loads(text), config_path or "<config>")


def _inherited(doc, merged: dict, path) -> None:
    """Where a config that extends another lacks the table or array of tables on ``path``,
    bring it in from ``merged`` (:func:`_merged`) so that a value can be written there: an
    empty table (a config overrides its base's tables key by key) or a copy of the base's whole
    array of tables (arrays replace the base's whole)."""
    node, base = doc, merged
    for part in path:
        base = base[part] if isinstance(base, list) or part in base else None
        if base is None:
            return
        missing = (part not in node) if hasattr(node, "get") else part >= len(node)
        if missing and isinstance(part, str):
            if isinstance(base, list):
                aot = tomlkit.aot()
                for entry in base:
                    table = tomlkit.table()
                    table.update(entry)
                    aot.append(table)
                node[part] = aot
            elif isinstance(base, dict):
                node[part] = tomlkit.table()
            else:
                return
        node = node[part]


def _paths_moved(doc, config_path, to_folder) -> None:
    """The config's relative paths (``[model] extends`` naming a file, each ``file = "..."``),
    read from ``config_path``'s folder, rewritten relative to ``to_folder``, where it is written."""
    import os
    from pathlib import Path

    from .config import is_relative_file

    here = Path(str(config_path)).resolve().parent
    there = Path(to_folder).resolve()
    if here == there:
        return

    def moved(value):
        return os.path.relpath(here / value, there)

    model = doc.get("model")
    if isinstance(model, dict) and isinstance(model.get("extends"), str) and (here / model["extends"]).is_file():
        model["extends"] = moved(str(model["extends"]))

    def walk(node):
        items = node.items() if hasattr(node, "items") else enumerate(node) if isinstance(node, list) else ()
        for key, value in list(items):
            if is_relative_file(key, value):
                node[key] = moved(str(value))
            elif hasattr(value, "items") or isinstance(value, list):
                walk(value)
    walk(doc)


def _earlier_notes(array, source: str) -> dict:
    """{component: note} of an array's comment before it is rewritten: each ``x ...``/``y ...``
    part where ``source`` wrote it, else the whole comment for every component ("as before: ...")."""
    comment = getattr(getattr(array, "trivia", None), "comment", "") or ""
    comment = comment.lstrip("#").strip()
    if not comment:
        return {}
    prefix = source + ": "
    if comment.startswith(prefix):
        parts = re.split(r"; (?=[xy] )", comment[len(prefix):])       # a note may hold "; " itself
        if all(len(p) > 2 and p[0] in "xy" and p[1] == " " for p in parts):
            return {"xy".index(p[0]): p[2:] for p in parts}
    return {i: f"as before: {comment}" for i in range(len(array))}


def apply_values(text: str, topology: Topology, values: dict, comments: dict, source: str = "",
                 config_path=None, to_folder=None) -> str:
    """The config ``text`` with ``values`` (kernel names, SI) written in.

    Each written value gets the comment ``source: detail``, ``comments`` giving the detail
    per parameter; the components of one array share a comment ("x: ...; y: ..."). A config
    that ``extends`` another (found from ``config_path``'s folder) gets the tables it
    inherits where a value must go: a table of its own, or the base's whole array of tables.
    ``to_folder``: where the config is written, if not beside ``config_path``: its relative
    paths are rewritten to hold from there.
    """
    doc = tomlkit.parse(text)
    merged = _merged(doc, text, config_path)
    params = {p.name: p for p in topology.parameters}
    unknown = [n for n in values if n not in params]
    if unknown:
        raise InputError(f"not parameters of {topology.name}: {', '.join(unknown)}")
    array_notes = {}
    for name, value in values.items():
        par = params[name]
        *path, last = par.path
        if merged is not None:
            _inherited(doc, merged, path[:-1] if isinstance(last, int) else path)
        node = doc
        for part in path:
            node = node.get(part) if hasattr(node, "get") else node[part]
        if isinstance(last, int):          # a component of a vector: rewrite the whole array
            if node is None:               # left out of the config: its components' defaults
                size = 1 + max(p.path[-1] for p in params.values() if p.path[:-1] == par.path[:-1])
                node = [format_value(0.0, par)] * size
            entries = [str(v) if isinstance(v, str) else v for v in node]     # bare SI numbers stay numbers
            entries[last] = format_value(value, par, written_unit(node[last], par.unit))
            item = tomlkit.array()
            for e in entries:
                item.append(tomlkit.string(e) if isinstance(e, str) else e)
            parent = doc
            for part in path[:-1]:
                parent = parent[part]
            if tuple(path) not in array_notes:       # the components not written now keep their notes
                array_notes[tuple(path)] = _earlier_notes(node, source)
            notes = array_notes[tuple(path)]
            notes[last] = comments.get(name, "")
            kept = {i: n for i, n in notes.items()}
            item.comment(source + ": " + "; ".join(f"{'xy'[i]} {n.replace('; ', ', ')}"     # "; " parts them
                                                   for i, n in sorted(kept.items())))
            parent[path[-1]] = item
        else:
            old = node.get(last) if hasattr(node, "get") else None
            if par.unit == "1":            # a pure number (a fractional mount's order) is written bare
                item = tomlkit.item(float(f"{value:.6g}"))
            else:
                item = tomlkit.string(format_value(value, par, written_unit(old, par.unit)))
            if not isinstance(node, tomlkit.items.InlineTable):     # an inline table (a mount's) holds no comments
                item.comment(source + (": " + comments[name] if comments.get(name) else ""))
            node[last] = item
    if config_path is not None and to_folder is not None:
        _paths_moved(doc, config_path, to_folder)
    return tomlkit.dumps(doc)
