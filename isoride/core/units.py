"""Read a config value with units ("358.5 N/mm") into SI, without evaluating anything.

A value is a decimal number followed by a unit expression: unit names joined by ``*``, ``/``
or spaces, with small integer powers (``^2``, ``**-1``) and parentheses. The text is checked
against that grammar and bounded in length before pint sees it, and pint is given only the
unit expression: a power of numbers (``"9**9**9 kg"``) is never evaluated.
"""
from __future__ import annotations

import json
import math
import re
from functools import lru_cache

__all__ = ["UnitSyntaxError", "DimensionError", "parse_quantity", "si_factor", "MAX_LENGTH", "MAX_POWER",
           "column", "ratio_unit", "psd_unit", "matrix_units", "written_unit"]

MAX_LENGTH = 64        # characters in one value
MAX_POWER = 6          # largest |exponent| in a unit expression

_NUMBER = re.compile(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)(.*)\Z", re.S)
_TOKEN = re.compile(r"\s*(?:(?P<name>[^\W\d]\w*)|(?P<op>\*\*|[*/^·])|(?P<open>\()|(?P<close>\))"
                    r"|(?P<int>[+-]?\d+))")


class UnitSyntaxError(ValueError):
    """A value is not a number followed by a unit expression (the message says why)."""


class DimensionError(UnitSyntaxError):
    """A value's unit is of another dimension; ``got`` names the dimension it has."""

    def __init__(self, message, got):
        super().__init__(message)
        self.got = got


def _normalise(expr: str) -> str:
    """The unit expression in pint's syntax, after checking it against the grammar."""
    out, pos, depth = [], 0, 0
    state = "operand"           # what comes next: "operand", "after" (an operand), "power"
    while pos < len(expr):
        if expr[pos:].isspace():
            break
        m = _TOKEN.match(expr, pos)
        if m is None:
            raise UnitSyntaxError(f"unexpected {expr[pos:].strip()[:10]!r} in the unit")
        pos = m.end()
        kind = m.lastgroup
        text = m.group(kind)
        if state == "power":
            if kind != "int" or abs(int(text)) > MAX_POWER:
                raise UnitSyntaxError(f"a unit's power must be a whole number from -{MAX_POWER} to {MAX_POWER}")
            out.append(f"({int(text)})")
            state = "powered"
            continue
        if kind in ("name", "open"):
            if state in ("after", "powered"):
                out.append("*")          # "N s" means N*s
            if kind == "name":
                out.append(text)
                state = "after"
            else:
                depth += 1
                out.append("(")
                state = "operand"
            continue
        if state == "operand":
            raise UnitSyntaxError(f"expected a unit name before {text!r}")
        if kind == "op":
            if text in ("^", "**"):
                if state == "powered":
                    raise UnitSyntaxError("a unit may have one power")
                out.append("**")
                state = "power"
            else:
                out.append("/" if text == "/" else "*")
                state = "operand"
        elif kind == "close":
            depth -= 1
            if depth < 0:
                raise UnitSyntaxError("unbalanced ')'")
            out.append(")")
            state = "after"
        else:
            raise UnitSyntaxError(f"unexpected number {text!r} in the unit")
    if state in ("operand", "power"):
        raise UnitSyntaxError("the unit ends early")
    if depth:
        raise UnitSyntaxError("unbalanced '('")
    return "".join(out)


@lru_cache(maxsize=1)
def _registry():
    import pint  # imported on first use: keeps `import isoride` fast

    return pint.UnitRegistry()


_MEMO_LIMIT = 4096            # conversions remembered on disk


def _memo_path():
    """The file of remembered conversions for the installed pint, or None (no usable cache)."""
    import importlib.metadata

    from .cachedir import CacheError, cache_subdir

    try:
        version = importlib.metadata.version("pint")
        return cache_subdir("units") / f"pint-{re.sub(r'[^A-Za-z0-9.+-]', '_', version)}.json"
    except (CacheError, importlib.metadata.PackageNotFoundError, OSError):
        return None


@lru_cache(maxsize=1)
def _memo() -> dict:
    """{"<expr>|<si unit>": factor}: conversions pint made before, so that loading a config
    whose units were all seen needs no pint (its import and registry take about a second)."""
    path = _memo_path()
    try:
        doc = json.loads(path.read_text(encoding="utf-8")) if path is not None else {}
    except (OSError, ValueError):
        return {}
    if not isinstance(doc, dict):
        return {}
    return {k: float(v) for k, v in doc.items() if isinstance(k, str) and isinstance(v, (int, float))
            and not isinstance(v, bool) and math.isfinite(v) and v > 0}


def _remember(key: str, factor: float) -> None:
    memo = _memo()
    memo[key] = factor
    path = _memo_path()
    if path is None or len(memo) > _MEMO_LIMIT:
        return
    from .output import write_text_atomic

    try:
        write_text_atomic(path, json.dumps(memo, sort_keys=True), private=True)
    except OSError:
        pass                      # a cache that cannot be written only costs time


@lru_cache(maxsize=512)
def si_factor(expr: str, si_unit: str) -> float:
    """The size of one ``expr`` in ``si_unit`` (e.g. ``si_factor("N/mm", "N/m") == 1000``).

    Raises
    ------
    UnitSyntaxError
        If ``expr`` breaks the grammar, names an unknown unit, or is not of the dimension of
        ``si_unit``. Angles must be angle units (``deg``, ``rad``): pint takes any pure number
        as an angle, this does not.
    """
    text = _normalise(expr)
    key = f"{text}|{si_unit}"
    if key in _memo():
        return _memo()[key]
    factor = _si_factor_pint(text, expr, si_unit)
    _remember(key, factor)
    return factor


# What a unit of another dimension than the one wanted measures, for the message that refuses it.
_KINDS = (("m", "a length"), ("s", "a time"), ("kg", "a mass"), ("N", "a force"), ("N*m", "a moment or an energy"),
          ("N/m", "a stiffness"), ("N*s/m", "a damping rate"), ("N*m/rad", "a rotational stiffness"),
          ("Hz", "a frequency"), ("m/s", "a speed"), ("m/s**2", "an acceleration"), ("kg*m**2", "an inertia"),
          ("Pa", "a pressure"), ("W", "a power"), ("m**2", "an area"), ("m**3", "a volume"))


def _what(ureg, dimensionality) -> str:
    """'a unit of a force (N)' for a dimensionality, or its dimensions where none of _KINDS has it."""
    for unit, kind in _KINDS:
        if ureg.parse_units(unit).dimensionality == dimensionality:
            return f"a unit of {kind} ({unit.replace('**', '^')})"
    return f"a unit of {dimensionality}"


def _si_factor_pint(text: str, expr: str, si_unit: str) -> float:
    ureg = _registry()
    try:
        factor, root = ureg.get_root_units(text)
        target_factor, target_root = ureg.get_root_units(_normalise(si_unit))
    except Exception as exc:      # pint raises several unrelated types; the input is bounded
        name = getattr(exc, "unit_names", None)
        if name:
            raise UnitSyntaxError(f"unknown unit {name[0] if isinstance(name, (list, tuple)) else name!r}") from None
        raise UnitSyntaxError(f"cannot read the unit {expr.strip()!r}") from None
    if si_unit == "rpm" and root == ureg.get_root_units("Hz")[1]:   # a rotation's frequency: revolutions per
        return float(factor) * 60.0                                   # second, as rps
    rotation = root == ureg.get_root_units("rad/s")[1]               # pint keeps the radian as a unit
    if si_unit == "Hz" and rotation:                                  # a rotation rate (rpm, rad/s): its
        return float(factor) / (2 * math.pi)                          # frequency, one cycle per 2 pi rad
    if root != target_root:
        if rotation:                                      # pint's radian is no dimension: name it here
            got = "a unit of a rotation rate (rad/s, rpm)"
        else:
            got = "a pure number" if root.dimensionless else _what(ureg, ureg.parse_units(text).dimensionality)
        raise DimensionError(f"{expr.strip()!r} is not a unit of {si_unit}: it is {got}", got)
    return float(factor) / float(target_factor)


def parse_quantity(text: str, si_unit: str) -> float:
    """``"358.5 N/mm"`` -> 358500.0 in ``si_unit`` (``"N/m"``); possibly inf (checked by the caller).

    Raises
    ------
    UnitSyntaxError
        If the text is too long, has no number or no unit, or its unit is unknown or of
        another dimension.
    """
    if len(text) > MAX_LENGTH:
        raise UnitSyntaxError(f"longer than {MAX_LENGTH} characters")
    m = _NUMBER.match(text)
    if m is None:
        raise UnitSyntaxError("expected a number followed by a unit")
    number, unit = m.groups()
    if not unit.strip():
        raise UnitSyntaxError("has no unit")
    return float(number) * si_factor(unit, si_unit)


# --- units of outputs -------------------------------------------------------------------
# Every CSV column of every output is headed "name (unit)", and every JSON object holding
# quantities carries "units" beside them: {key: unit}, the unit a string for every number under
# the key, or a list (per entry of the value's last axis; nested lists of the shape of its last
# axes where units differ along several, as a matrix's entries do) or a dict (per key of the
# value, or per field of each record of a list) where they differ. Counts and indices (grid
# points, mode and design numbers) are plain numbers; "1" is the unit of a dimensionless quantity.


def column(name: str, unit: str) -> str:
    """A CSV column header: ``column("theta", "rad") == "theta (rad)"``."""
    return f"{name} ({unit})"


def ratio_unit(numerator: str, denominator: str) -> str:
    """The unit of a ratio, compound units parenthesised: ``(N*m)/(N*m)``, ``m/m``."""
    wrap = lambda u: f"({u})" if "*" in u or "/" in u else u  # noqa: E731
    return f"{wrap(numerator)}/{wrap(denominator)}"


def psd_unit(unit: str) -> str:
    """The unit of a one-sided power spectral density of a signal in ``unit``: ``(m/s²)²/Hz``."""
    return f"({unit})²/Hz"


_LOAD = {"m": "N", "rad": "N*m"}          # generalised force on a DOF in m or rad
_MASS = {("m", "m"): "kg", ("m", "rad"): "kg*m", ("rad", "m"): "kg*m", ("rad", "rad"): "kg*m^2"}


def matrix_units(dof_units) -> dict:
    """Per-entry units of M, C, K (n×n) and Khat, Chat (n×2, per m and m/s of road) for DOFs
    in ``dof_units`` ("m" or "rad"): row i is the force (N) or moment (N*m) on DOF i, column j
    per unit of DOF j's acceleration (M), velocity (C) or displacement (K).

    M is in kg, kg*m and kg*m^2 (a radian of angular acceleration counts as 1, as for a moment
    of inertia); C and K keep it: ``K[theta, theta]`` is N*m/rad, ``K[y, y]`` N/m, ``K[theta,
    y]`` N*m/m = N.
    """
    def per(row, col, s=""):
        """Force or moment of a DOF in ``row`` (times ``s``) per one ``col``, N*m/m written N."""
        return f"N{s}" if (row, col) == ("rad", "m") else f"{_LOAD[row]}{s}/{col}"

    square = lambda unit: [[unit(r, c) for c in dof_units] for r in dof_units]  # noqa: E731
    road = lambda s: [[per(r, "m", s)] * 2 for r in dof_units]                # noqa: E731
    return {"M": square(lambda r, c: _MASS[r, c]), "C": square(lambda r, c: per(r, c, "*s")),
            "K": square(per), "Khat": road(""), "Chat": road("*s")}


def written_unit(value, si_unit: str):
    """(unit, size of one unit in ``si_unit``) of a config or study value as written.

    ``"358.5 N/mm"`` gives ``("N/mm", 1000.0)``; a bare number is SI: ``(si_unit, 1.0)``;
    anything else (a multiple such as ``"2x"``, an unreadable unit) gives ``None``.
    """
    if isinstance(value, bool):
        return None
    if isinstance(value, (int, float)):
        return si_unit, 1.0
    if not isinstance(value, str) or len(value) > MAX_LENGTH:
        return None
    m = _NUMBER.match(value)
    if m is None or not m.group(2).strip():
        return None
    unit = m.group(2).strip()
    try:
        return unit, si_factor(unit, si_unit)
    except UnitSyntaxError:
        return None
