"""Named points of the sprung body (seat, handlebar, footpegs …) whose accelerations are outputs.

The seat comes from the config's ``[seat]`` table; further points from a ``[points]`` table of
``name = [x, y]`` (from the sprung CoM, forward and up), read here from ``ModelConfig.raw``:

    [points]
    handlebar = ["550 mm", "450 mm"]
    footpegs = ["-150 mm", "-200 mm"]
"""
from __future__ import annotations

import math
import re

from .errors import ConfigError
from .units import UnitSyntaxError, parse_quantity

__all__ = ["parse_points", "sprung_points"]

_NAME = re.compile(r"[a-z][a-z0-9_]{0,31}")


def parse_points(table, source="<config>") -> dict:
    """``{name: (x, y)}`` in m from a ``[points]`` table (raises ConfigError)."""
    if not isinstance(table, dict):
        raise ConfigError(source, "points", f"expected a table of name = [x, y], got {table!r}")
    out = {}
    for name, value in table.items():
        key = f"points.{name}"
        if not _NAME.fullmatch(name) or name == "seat":
            raise ConfigError(source, key, "a point name is lower case letters, digits and _ "
                              "(not 'seat': that is the [seat] table)")
        if not isinstance(value, list) or len(value) != 2:
            raise ConfigError(source, key, f"expected [x, y] from the sprung CoM, got {value!r}")
        xy = []
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, (int, float, str)):
                raise ConfigError(source, f"{key}[{i}]", f"expected a length such as '450 mm', got {v!r}")
            try:
                x = parse_quantity(v, "m") if isinstance(v, str) else float(v)
            except UnitSyntaxError as exc:
                raise ConfigError(source, f"{key}[{i}]", f"cannot read {v!r} as a length: {exc}") from None
            if not math.isfinite(x):
                raise ConfigError(source, f"{key}[{i}]", f"must be finite, got {v!r}")
            xy.append(x)
        out[name] = tuple(xy)
    return out


def sprung_points(config) -> dict:
    """The seat and any ``[points]`` of a config: ``{name: (x, y)}``, seat first."""
    raw = getattr(config, "raw", None) or {}
    points = {"seat": tuple(config.seat)}
    if "points" in raw:
        points.update(parse_points(raw["points"], config.source))
    return points
