"""The ``[engine]`` table of a config: the layout and masses the shaking forces come from.

Validated here from ``ModelConfig.raw`` (the config parser passes the table through); every
problem is one :class:`~isoride.core.errors.ConfigError` naming the file and the key. The
forces themselves are computed in :mod:`isoride.analysis.engine`.

    [engine]
    layout = "single"              # single, twin-180, twin-270, twin-360, v-twin-90, table
    reciprocating_mass = "0.45 kg" # per cylinder: piston, pin, rings, small end of the rod
    rotating_mass = "0 kg"         # per crank throw: unbalance left after the counterweight
    crank_radius = "33 mm"
    conrod_length = "120 mm"
    cylinder_angle = "30 deg"      # cylinder axis from vertical, leaning forward (V: bisector)
    crank_position = ["60 mm", "-40 mm"]   # crank axis from the powertrain CoM (forward, up)
    counterweight = 0.0            # overbalance per throw: a fraction of one cylinder's m_rec
    primary_balancer = 0.0         # fraction of the net first-order force cancelled by shafts
    secondary_balancer = 0.0       # fraction of the net second-order force cancelled
    rotation = "forward"           # crank turns like the wheels (forward) or against them
    idle_rpm = 1200
    redline_rpm = 10000

    [[engine.orders]]              # extra order amplitudes per (rad/s)^2 of crank speed
    order = 0.5
    fx = 0.0                       # N/(rad/s)^2, or [magnitude, phase] with the phase an angle
    fy = 0.0
    m = [0.02, "90 deg"]           # N*m/(rad/s)^2
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ConfigError
from .limits import MAX_ORDER, RPM_RANGE
from .spec import KINDS
from .units import UnitSyntaxError, parse_quantity

__all__ = ["LAYOUTS", "ROTATIONS", "EngineSpec", "OrderAmplitude", "parse_engine", "engine_of"]

LAYOUTS = ("single", "twin-180", "twin-270", "twin-360", "v-twin-90", "table")
ROTATIONS = ("forward", "backward")
_SLIDER_KEYS = ("reciprocating_mass", "crank_radius", "conrod_length")
_KEYS = ("layout", "reciprocating_mass", "rotating_mass", "crank_radius", "conrod_length",
         "cylinder_angle", "crank_position", "counterweight", "primary_balancer",
         "secondary_balancer", "rotation", "idle_rpm", "redline_rpm", "orders")
_ORDER_KEYS = ("order", "fx", "fy", "m")
# Plausible sizes, from the parameter spec's kinds: a mass, a length, and an order amplitude
# per (rad/s)^2 at most the largest mass on the largest radius (a force; a moment: on that arm).
_MAX_MASS = KINDS["mass"].limits[1]                     # kg
_MAX_LENGTH = KINDS["length"].limits[1]                 # m
_MAX_FORCE = _MAX_MASS * _MAX_LENGTH                    # N/(rad/s)^2


@dataclass(frozen=True)
class OrderAmplitude:
    """A user-supplied engine order: complex amplitudes per (rad/s)^2 of crank speed."""

    order: float
    fx: complex     # N/(rad/s)^2
    fy: complex     # N/(rad/s)^2
    m: complex      # N*m/(rad/s)^2


@dataclass(frozen=True)
class EngineSpec:
    """A validated ``[engine]`` table, SI units (kg, m, rad, rpm)."""

    layout: str
    reciprocating_mass: float = 0.0
    rotating_mass: float = 0.0
    crank_radius: float = 0.0
    conrod_length: float = 0.0
    cylinder_angle: float = 0.0
    crank_position: tuple = (0.0, 0.0)
    counterweight: float = 0.0
    primary_balancer: float = 0.0
    secondary_balancer: float = 0.0
    rotation: str = "forward"
    idle_rpm: float = 1000.0
    redline_rpm: float = 10000.0
    orders: tuple = ()          # OrderAmplitude
    source: str = "<config>"

    @property
    def crank_ratio(self) -> float:
        """lambda = r / l."""
        return self.crank_radius / self.conrod_length if self.conrod_length else 0.0


class _Table:
    def __init__(self, source, prefix):
        self.source, self.prefix = str(source), prefix

    def fail(self, key, problem):
        raise ConfigError(self.source, f"{self.prefix}.{key}" if key else self.prefix, problem)

    def quantity(self, key, value, unit, what):
        """A number (SI) or, where ``unit`` is given, a string with units."""
        allowed = (int, float, str) if unit else (int, float)
        if isinstance(value, bool) or not isinstance(value, allowed):
            self.fail(key, f"expected {what}, got {value!r}")
        if isinstance(value, str):
            try:
                number = parse_quantity(value, unit)
            except UnitSyntaxError as exc:
                self.fail(key, f"cannot read {value!r} as {what}: {exc}")
        else:
            number = float(value)
        if not math.isfinite(number):
            self.fail(key, f"must be finite, got {value!r}")
        return number

    def bounded(self, key, number, hi, unit):
        """``number`` if its size is at most ``hi`` (in ``unit``), else a ConfigError."""
        if abs(number) > hi:
            self.fail(key, f"is not plausible: expected at most {hi:g} {unit} either way, got {number:g} {unit}")
        return number

    def fraction(self, key, value):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"expected a fraction between 0 and 1, got {value!r}")
        if not 0.0 <= float(value) <= 1.0:
            self.fail(key, f"must lie between 0 and 1, got {value!r}")
        return float(value)

    def amplitude(self, key, value, unit):
        what = f"an amplitude in {unit} (a number) or [magnitude, phase]"
        hi = _MAX_FORCE * (_MAX_LENGTH if unit.startswith("N*m") else 1.0)
        if isinstance(value, list):
            if len(value) != 2:
                self.fail(key, f"expected [magnitude, phase], got {value!r}")
            mag = self.bounded(key, self.quantity(key, value[0], None, what), hi, unit)
            phase = self.bounded(key, self.quantity(key, value[1], "rad", "a phase angle such as '90 deg'"),
                                 4 * math.pi, "rad")
            return complex(mag * math.cos(phase), mag * math.sin(phase))
        return complex(self.bounded(key, self.quantity(key, value, None, what), hi, unit))


def parse_engine(table, source="<config>") -> EngineSpec:
    """Validate an ``[engine]`` table (a dict read from TOML) into an :class:`EngineSpec`."""
    t = _Table(source, "engine")
    if not isinstance(table, dict):
        t.fail(None, f"expected a table, got {table!r}")
    for key in table:
        if key not in _KEYS:
            t.fail(key, f"unknown key; allowed: {', '.join(_KEYS)}")
    layout = table.get("layout", "table" if "orders" in table else None)
    if layout is None:
        t.fail("layout", f"missing (one of {', '.join(LAYOUTS)})")
    if layout not in LAYOUTS:
        t.fail("layout", f"must be one of {', '.join(LAYOUTS)}, got {layout!r}")
    v = {"layout": layout}
    if layout != "table":
        for key in _SLIDER_KEYS:
            if key not in table:
                t.fail(key, f"missing (needed by layout {layout!r})")
    for key, unit, what in (("reciprocating_mass", "kg", "a mass such as '0.45 kg'"),
                            ("rotating_mass", "kg", "a mass such as '0.3 kg'"),
                            ("crank_radius", "m", "a length such as '33 mm'"),
                            ("conrod_length", "m", "a length such as '120 mm'")):
        if key in table:
            v[key] = t.quantity(key, table[key], unit, what)
            if v[key] < 0 or (key in ("crank_radius", "conrod_length") and v[key] == 0):
                t.fail(key, f"must be positive, got {table[key]!r}")
            t.bounded(key, v[key], _MAX_MASS if unit == "kg" else _MAX_LENGTH, unit)
    if layout != "table" and v["crank_radius"] >= v["conrod_length"]:
        t.fail("conrod_length", "must exceed the crank radius")
    if "cylinder_angle" in table:
        v["cylinder_angle"] = t.bounded("cylinder_angle", t.quantity("cylinder_angle", table["cylinder_angle"], "rad",
                                                                     "an angle such as '30 deg'"), math.pi, "rad")
    if "crank_position" in table:
        pos = table["crank_position"]
        if not isinstance(pos, list) or len(pos) != 2:
            t.fail("crank_position", f"expected [x, y] from the powertrain CoM, got {pos!r}")
        v["crank_position"] = tuple(t.bounded(f"crank_position[{i}]",
                                              t.quantity(f"crank_position[{i}]", p, "m", "a length such as '60 mm'"),
                                              _MAX_LENGTH, "m")
                                    for i, p in enumerate(pos))
    for key in ("counterweight", "primary_balancer", "secondary_balancer"):
        if key in table:
            v[key] = t.fraction(key, table[key])
    if "rotation" in table:
        if table["rotation"] not in ROTATIONS:
            t.fail("rotation", f"must be one of {', '.join(ROTATIONS)}, got {table['rotation']!r}")
        v["rotation"] = table["rotation"]
    for key in ("idle_rpm", "redline_rpm"):
        if key in table:
            val = table[key]
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not math.isfinite(val) or val <= 0:
                t.fail(key, f"expected a positive number of revolutions per minute, got {val!r}")
            if not RPM_RANGE[0] <= val <= RPM_RANGE[1]:
                t.fail(key, f"is not a plausible engine speed: expected {RPM_RANGE[0]:g} to {RPM_RANGE[1]:g} rpm, "
                            f"got {val!r}")
            v[key] = float(val)
    if v.get("idle_rpm", 1000.0) >= v.get("redline_rpm", 10000.0):
        t.fail("redline_rpm", "must exceed idle_rpm")
    orders = table.get("orders", [])
    if not isinstance(orders, list):
        t.fail("orders", "expected an array of tables [[engine.orders]]")
    parsed = []
    for i, o in enumerate(orders):
        ot = _Table(source, f"engine.orders[{i}]")
        if not isinstance(o, dict):
            ot.fail(None, f"expected a table, got {o!r}")
        for key in o:
            if key not in _ORDER_KEYS:
                ot.fail(key, f"unknown key; allowed: {', '.join(_ORDER_KEYS)}")
        if "order" not in o:
            ot.fail("order", "missing")
        k = ot.quantity("order", o["order"], None, "a positive engine order such as 0.5")
        if not 0 < k <= MAX_ORDER:
            ot.fail("order", f"must be positive and at most {MAX_ORDER:g}, got {o['order']!r}")
        parsed.append(OrderAmplitude(k, ot.amplitude("fx", o.get("fx", 0.0), "N/(rad/s)^2"),
                                     ot.amplitude("fy", o.get("fy", 0.0), "N/(rad/s)^2"),
                                     ot.amplitude("m", o.get("m", 0.0), "N*m/(rad/s)^2")))
    if layout == "table" and not parsed:
        t.fail("orders", "layout 'table' needs at least one [[engine.orders]] entry")
    return EngineSpec(**v, orders=tuple(parsed), source=str(source))


def engine_of(config) -> EngineSpec:
    """The validated ``[engine]`` table of a :class:`~isoride.core.config.ModelConfig`."""
    raw = getattr(config, "raw", None) or {}
    if "engine" not in raw:
        raise ConfigError(config.source, "engine", "the config has no [engine] table "
                          "(see docs/engine.md for its keys)")
    return parse_engine(raw["engine"], config.source)
