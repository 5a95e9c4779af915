"""A config's nonlinear elements and named load cases: ``[snubbers]``, ``[bump_stops]``,
``[contacts]`` and ``[load_cases]``.

Validated here from the TOML document (the config parser passes the tables through); every
problem is one :class:`~isoride.core.errors.ConfigError` naming the file and the key. The
integration that uses them is :mod:`isoride.analysis.events`. Every clearance is measured
from the static equilibrium under gravity (the ride position), as the model's coordinates are.

    [snubbers]                       # per isolator, by its name in [[isolators]]
    front = { clearance = ["-4 mm", "4 mm"], stiffness = "2000 N/mm", damping = "500 N*s/m" }
    rear = { clearance = { y = ["-3 mm", "5 mm"] }, force = [["0 mm", "0 N"], ["1 mm", "900 N"],
             ["3 mm", "6000 N"]] }   # one axis only; a force-deflection table (progressive rate)

    [bump_stops]                     # travel left from the ride position, per wheel
    front = { compression = "80 mm", extension = "20 mm", stiffness = "200 N/mm" }
    rear = { compression = "60 mm", stiffness = { compression = "300 N/mm" } }

    [contacts]
    tyre_lift_off = true             # a tyre pushes and never pulls (default)

    [load_cases]                     # named, for `isoride event --case NAME` and studies
    kerb = { kind = "bump", height = "50 mm", length = "0.4 m", speed = "10 m/s" }
    pull = { kind = "launch", torque = "400 N*m", ramp = "0.2 s" }
    kerb_pull = { combine = ["kerb", "pull"] }

A clearance is a pair [negative, positive] of the deflection along the element's axis (an
isolator's own x or y, suspension travel positive in compression): contact begins beyond it.
The contact law is a ``stiffness``, or a ``force`` table of [penetration, force] pairs from
[0, 0] (linear between points, its last slope beyond), with an optional ``damping`` that acts
on the penetration rate while in contact; the force only pushes.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from .errors import ConfigError
from .units import UnitSyntaxError, parse_quantity

__all__ = ["CONTACT_TABLES", "ContactLaw", "Snubber", "BumpStop", "ContactSpec", "LoadCaseSpec",
           "CASE_KINDS", "CASE_FIELDS", "parse_contacts", "contacts_of", "parse_load_cases", "load_cases_of",
           "read_case_fields", "read_case_field", "SPEED_RANGE", "MAX_TABLE_POINTS"]

CONTACT_TABLES = ("snubbers", "bump_stops", "contacts", "load_cases")
AXES = ("x", "y")
SIDES = ("compression", "extension")
WHEELS = ("front", "rear")
MAX_TABLE_POINTS = 64          # points of a force-deflection table
MAX_CASES = 64                 # named load cases of a config
SPEED_RANGE = (0.1, 200.0)     # m/s: isoride.kernels.system's MIN_SPEED and MAX_SPEED
_MAX_LENGTH = 10.0             # m: the spec's plausible length
_MAX_CLEARANCE = 1.0           # m: a gap or travel, well beyond any mount or suspension
_MAX_STIFFNESS = 1e11          # N/m: the spec's plausible stiffness
_MAX_DAMPING = 1e7             # N*s/m
_MAX_FORCE = 1e7               # N: in a force-deflection table
_MAX_TIME = 600.0              # s: of a load case's own times
_MAX_TORQUE = 1e5              # N*m at the powertrain
_RPM_RANGE = (1.0, 1e5)        # rev/min: isoride.core.limits.RPM_RANGE
_NAME = re.compile(r"[a-z][a-z0-9_]{0,31}")


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


@dataclass(frozen=True)
class ContactLaw:
    """How hard a contact pushes back: ``stiffness`` (N/m) or a ``force`` table of
    (penetration m, force N) pairs from (0, 0); ``damping`` (N*s/m) on the penetration rate."""

    stiffness: float | None = None
    force: tuple = ()
    damping: float = 0.0

    def points(self) -> tuple:
        """(penetrations, forces) of the law: two points for a stiffness (its slope beyond)."""
        if self.force:
            return tuple(p for p, _ in self.force), tuple(f for _, f in self.force)
        return (0.0, 1.0), (0.0, float(self.stiffness))


@dataclass(frozen=True)
class Snubber:
    """The stop of isolator ``index`` (1-based; ``isolator`` its config name) along its own
    ``axis``: free travel within [lower, upper] of the deflection (m, lower <= 0 <= upper)."""

    isolator: str
    index: int
    axis: str
    lower: float
    upper: float
    law: ContactLaw


@dataclass(frozen=True)
class BumpStop:
    """The bump stop (``side`` "compression") or top-out ("extension") of a ``wheel``'s
    suspension, ``travel`` (m) from the ride position."""

    wheel: str
    side: str
    travel: float
    law: ContactLaw


@dataclass(frozen=True)
class ContactSpec:
    """The nonlinear elements of a config."""

    snubbers: tuple = ()
    bump_stops: tuple = ()
    tyre_lift_off: bool = True
    source: str = "<config>"


@dataclass(frozen=True)
class LoadCaseSpec:
    """A named load case as read: its ``kind`` and SI ``values``, or the ``parts`` it combines."""

    name: str
    kind: str
    values: dict = field(default_factory=dict)
    parts: tuple = ()
    source: str = "<config>"


class _Reader:
    def __init__(self, source, prefix):
        self.source, self.prefix = str(source), prefix

    def key(self, *parts) -> str:
        text = self.prefix
        for p in parts:
            text += f"[{p}]" if isinstance(p, int) else f".{p}"
        return text

    def fail(self, parts, problem):
        raise ConfigError(self.source, self.key(*parts), problem)

    def table(self, parts, node, allowed, what="a table"):
        if not isinstance(node, dict):
            self.fail(parts, f"expected {what}, got {_show(node)}")
        for k in node:
            if k not in allowed:
                self.fail((*parts, k), f"unknown key; allowed: {', '.join(allowed)}")
        return node

    def quantity(self, parts, value, unit, what, lo, hi, example):
        """A value with units (or a bare number in ``unit``) within [lo, hi]."""
        if isinstance(value, bool) or not isinstance(value, (int, float, str)):
            self.fail(parts, f"expected {what} such as '{example}', got {_show(value)}")
        if isinstance(value, str):
            try:
                number = parse_quantity(value, unit)
            except UnitSyntaxError as exc:
                self.fail(parts, f"cannot read {_show(value)} as {what} such as '{example}': {exc}")
        else:
            number = float(value)
        if not math.isfinite(number):
            self.fail(parts, f"must be finite, got {_show(value)}")
        if not lo <= number <= hi:
            self.fail(parts, f"must lie between {lo:g} and {hi:g} {unit}, got {_show(value)}")
        return number


def _law(r: _Reader, parts, node, pick):
    """The contact law of an element; ``pick(value)`` takes a per-axis or per-side entry."""
    has_k, has_f = "stiffness" in node, "force" in node
    if has_k == has_f:
        r.fail(parts, "give one of stiffness (a rate) or force (a force-deflection table)")
    damping = 0.0
    if "damping" in node:
        where, value = pick(node["damping"], "damping")
        damping = r.quantity(where, value, "N*s/m", "a damping constant", 0.0, _MAX_DAMPING, "500 N*s/m")
    if has_k:
        where, value = pick(node["stiffness"], "stiffness")
        k = r.quantity(where, value, "N/m", "a contact stiffness", 0.0, _MAX_STIFFNESS, "2000 N/mm")
        if k <= 0:
            r.fail(where, f"must be positive, got {_show(value)}")
        return ContactLaw(stiffness=k, damping=damping)
    where, table = pick(node["force"], "force")
    if not isinstance(table, list) or not 2 <= len(table) <= MAX_TABLE_POINTS:
        r.fail(where, f"expected 2 to {MAX_TABLE_POINTS} [penetration, force] pairs such as "
                      f"[['0 mm', '0 N'], ['2 mm', '1500 N']], got {_show(table)}")
    pairs = []
    for i, pair in enumerate(table):
        if not isinstance(pair, list) or len(pair) != 2:
            r.fail((*where, i), f"expected [penetration, force], got {_show(pair)}")
        pen = r.quantity((*where, i, 0), pair[0], "m", "a penetration", 0.0, _MAX_CLEARANCE, "2 mm")
        force = r.quantity((*where, i, 1), pair[1], "N", "a force", 0.0, _MAX_FORCE, "1500 N")
        pairs.append((pen, force))
    if pairs[0] != (0.0, 0.0):
        r.fail((*where, 0), "the table starts at [0 mm, 0 N]: contact begins at the clearance")
    for i in range(1, len(pairs)):
        if not pairs[i][0] > pairs[i - 1][0]:
            r.fail((*where, i, 0), "penetrations must increase")
        if pairs[i][1] < pairs[i - 1][1]:
            r.fail((*where, i, 1), "forces must not fall as the penetration grows")
    if pairs[-1][1] <= pairs[-2][1]:
        r.fail((*where, len(pairs) - 1, 1), "the last segment must rise: it sets the rate beyond the table")
    return ContactLaw(force=tuple(pairs), damping=damping)


def _per(r: _Reader, parts, names):
    """``pick`` for a law whose entries may be one value or a table of ``names``."""
    def pick_for(name):
        def pick(value, key):
            if isinstance(value, dict):
                r.table((*parts, key), value, names, f"a value or a table of {', '.join(names)}")
                if name not in value:
                    r.fail((*parts, key, name), "missing")
                return (*parts, key, name), value[name]
            return (*parts, key), value
        return pick
    return pick_for


NONE = "none"     # a snubber's or a wheel's bump stops written as this: there are none (a base's dropped)


def _snubbers(r: _Reader, node, isolators) -> list:
    if not isinstance(node, dict):
        r.fail((), f"expected a table of snubbers by isolator name, got {_show(node)}")
    if not isolators and any(entry != NONE for entry in node.values()):
        r.fail((), "a rigid powertrain has no isolators to snub (a base config's snubbers are dropped by "
                   "writing each as \"none\")")
    out = []
    for name, entry in node.items():
        if entry == NONE:                              # none there: drops a base config's snubber
            continue
        if name not in isolators:
            r.fail((name,), f"no isolator named {name!r} (the config's isolators: {', '.join(isolators)})")
        r.table((name,), entry, ("clearance", "stiffness", "force", "damping"))
        if "clearance" not in entry:
            r.fail((name, "clearance"), "missing")
        clearance = entry["clearance"]
        if isinstance(clearance, dict):
            r.table((name, "clearance"), clearance, AXES, "[negative, positive] or a table of x, y")
            if not clearance:
                r.fail((name, "clearance"), "name at least one axis, x or y")
            gaps = {a: ((name, "clearance", a), clearance[a]) for a in AXES if a in clearance}
        else:
            gaps = {a: ((name, "clearance"), clearance) for a in AXES}
        pick_for = _per(r, (name,), AXES)
        for axis, (where, pair) in gaps.items():
            if not isinstance(pair, list) or len(pair) != 2:
                r.fail(where, f"expected [negative, positive] deflections such as ['-4 mm', '4 mm'], got {_show(pair)}")
            lo, hi = (r.quantity((*where, i), v, "m", "a clearance", -_MAX_CLEARANCE, _MAX_CLEARANCE, "4 mm")
                      for i, v in enumerate(pair))
            if lo > 0:
                r.fail((*where, 0), f"the negative clearance must be 0 or below, got {_show(pair[0])}")
            if hi < 0:
                r.fail((*where, 1), f"the positive clearance must be 0 or above, got {_show(pair[1])}")
            law = _law(r, (name,), entry, pick_for(axis))
            out.append(Snubber(name, isolators.index(name) + 1, axis, lo, hi, law))
    return out


def _bump_stops(r: _Reader, node) -> list:
    r.table((), node, WHEELS, "a table of bump stops by wheel (front, rear)")
    out = []
    for wheel, entry in node.items():
        if entry == NONE:                              # none there: drops a base config's stops
            continue
        r.table((wheel,), entry, (*SIDES, "stiffness", "force", "damping"))
        sides = [s for s in SIDES if s in entry]
        if not sides:
            r.fail((wheel,), "give the travel to the stop: compression, extension or both")
        pick_for = _per(r, (wheel,), sides)
        for side in sides:
            travel = r.quantity((wheel, side), entry[side], "m", "a travel", 0.0, _MAX_CLEARANCE, "80 mm")
            out.append(BumpStop(wheel, side, travel, _law(r, (wheel,), entry, pick_for(side))))
    return out


def parse_contacts(data: dict, source="<config>") -> ContactSpec:
    """The nonlinear elements of a config document (a dict read from TOML, its ``extends``
    merged), validated; isolators are named as in its ``[[isolators]]``."""
    isolators = [iso.get("name") for iso in data.get("isolators", []) if isinstance(iso, dict)]
    snubbers = _snubbers(_Reader(source, "snubbers"), data["snubbers"], isolators) if "snubbers" in data else []
    stops = _bump_stops(_Reader(source, "bump_stops"), data["bump_stops"]) if "bump_stops" in data else []
    lift_off = True
    if "contacts" in data:
        r = _Reader(source, "contacts")
        node = r.table((), data["contacts"], ("tyre_lift_off",))
        if "tyre_lift_off" in node:
            lift_off = node["tyre_lift_off"]
            if not isinstance(lift_off, bool):
                r.fail(("tyre_lift_off",), f"expected true or false, got {_show(lift_off)}")
    if "load_cases" in data:
        parse_load_cases(data["load_cases"], source)
    return ContactSpec(tuple(snubbers), tuple(stops), lift_off, str(source))


def contacts_of(config) -> ContactSpec:
    """The validated nonlinear elements of a :class:`~isoride.core.config.ModelConfig` (none
    but tyre lift-off where the config names none)."""
    return parse_contacts(getattr(config, "raw", None) or {}, config.source)


# --- load cases -----------------------------------------------------------------------------
# Each field: (unit, what, lower bound, upper bound, example, default); default None: required.
# A bound is inclusive except a lower bound of 0 for "positive" fields (marked by lo = 0.0 and
# the name in _POSITIVE).
DEFAULT_START = 0.1         # s of rest before a load case begins, by default
_START = ("s", "a start time", 0.0, _MAX_TIME, "0.1 s", DEFAULT_START)
CASE_FIELDS = {
    "height": ("m", "a bump height", 0.0, _MAX_LENGTH, "50 mm", None),
    "depth": ("m", "a pothole depth", 0.0, _MAX_LENGTH, "50 mm", None),
    "length": ("m", "a length along the road", 0.0, 1000.0, "0.4 m", None),
    "speed": ("m/s", "a road speed", *SPEED_RANGE, "10 m/s", None),
    "torque": ("N*m", "a torque at the powertrain", -_MAX_TORQUE, _MAX_TORQUE, "400 N*m", None),
    "drive": ("N*m", "a drive torque at the powertrain", -_MAX_TORQUE, _MAX_TORQUE, "400 N*m", None),
    "overrun": ("N*m", "an overrun torque at the powertrain", -_MAX_TORQUE, _MAX_TORQUE, "-150 N*m", None),
    "ramp": ("s", "a ramp time", 0.0, _MAX_TIME, "0.2 s", None),
    "time": ("s", "a duration", 0.0, _MAX_TIME, "0.1 s", None),
    "rpm": ("rpm", "an engine speed", *_RPM_RANGE, "1300 rpm", "idle"),
    "start": _START,
    "file": (None, "a CSV file of distance and height", None, None, "road.csv", None),
}
_POSITIVE = ("height", "depth", "length", "ramp", "time")
CASE_KINDS = {
    "bump": ("height", "length", "speed", "start"),
    "pothole": ("depth", "length", "speed", "start"),
    "profile": ("file", "speed", "start"),
    "launch": ("torque", "ramp", "start"),
    "reversal": ("drive", "overrun", "time", "start"),
    "rundown": ("time", "rpm", "start"),
    "runup": ("time", "rpm", "start"),
}


def read_case_field(name: str, value, fail):
    """One load-case field in SI from its value as written (a string with units, or a bare
    number in SI; a path for ``file``); ``fail(field, problem)`` raises."""
    unit, what, lo, hi, example, _ = CASE_FIELDS[name]
    if unit is None:
        if not isinstance(value, str) or not value.strip() or len(value) > 4096 or "\x00" in value:
            fail(name, f"expected the path of {what}, got {_show(value)}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        fail(name, f"expected {what} such as '{example}', got {_show(value)}")
    if isinstance(value, str) and value.strip() == CASE_FIELDS[name][5] == "idle":    # the default, given
        return "idle"
    if isinstance(value, str):
        try:
            number = float(value)          # a bare number is SI
        except ValueError:
            try:
                number = parse_quantity(value, unit)
            except UnitSyntaxError as exc:
                fail(name, f"cannot read {_show(value)} as {what} such as '{example}': {exc}")
    else:
        number = float(value)
    if not math.isfinite(number) or not lo <= number <= hi or (name in _POSITIVE and number <= 0):
        span = f"above 0 and at most {hi:g} {unit}" if name in _POSITIVE else f"between {lo:g} and {hi:g} {unit}"
        fail(name, f"must lie {span}, got {_show(value)}")
    if name in ("torque", "drive") and number == 0:
        fail(name, f"must not be 0 {unit}: nothing would load the powertrain")
    return number


def read_case_fields(kind: str, given: dict, fail) -> dict:
    """The SI values of a load case of ``kind`` from ``given`` ({field: value as written: a
    string with units or a bare number in SI}); ``fail(field, problem)`` raises. Fields left
    out take their defaults ("idle": the engine's idle speed, filled in where the case runs)."""
    allowed = CASE_KINDS[kind]
    for name in given:
        if name not in allowed:
            fail(name, f"not a field of a {kind}; a {kind} has {', '.join(allowed)}")
    values = {}
    for name in allowed:
        default, what, example = CASE_FIELDS[name][5], CASE_FIELDS[name][1], CASE_FIELDS[name][4]
        if name not in given:
            if default is None:
                fail(name, f"missing ({what} such as '{example}')")
            values[name] = default
        else:
            values[name] = read_case_field(name, given[name], fail)
    if kind == "reversal" and values["drive"] == values["overrun"]:
        fail("overrun", "must differ from drive: nothing would change")
    return values


def _check_profile(file, source, fail) -> None:
    """A profile case's CSV, read relative to the config's folder (a base config's files are
    already paths from its own): ``fail`` with what is wrong with it."""
    from pathlib import Path

    from .errors import InputError
    from .profiles import profile_path, read_profile_csv

    path = profile_path(file, None if str(source) == "<config>" else Path(str(source)).parent)
    if path.exists() and not path.is_file():           # a pipe: read once, where the case is integrated
        return
    try:
        read_profile_csv(path)
    except InputError as exc:
        fail(str(exc))


def parse_load_cases(table, source="<config>") -> dict:
    """``{name: LoadCaseSpec}`` from a ``[load_cases]`` table, validated."""
    r = _Reader(source, "load_cases")
    if not isinstance(table, dict):
        r.fail((), f"expected a table of named load cases, got {_show(table)}")
    if len(table) > MAX_CASES:
        r.fail((), f"at most {MAX_CASES} load cases, got {len(table)}")
    out = {}
    for name, entry in table.items():
        if not _NAME.fullmatch(name) or name in CASE_KINDS:
            r.fail((name,), "a load case's name is lower case letters, digits and _, and not a kind "
                            f"({', '.join(CASE_KINDS)})")
        if not isinstance(entry, dict):
            r.fail((name,), "expected a table such as { kind = \"bump\", height = \"50 mm\", ... }, "
                            f"got {_show(entry)}")
        if "combine" in entry:
            r.table((name,), entry, ("combine",))
            continue
        if "kind" not in entry:
            r.fail((name, "kind"), f"missing (one of {', '.join(CASE_KINDS)}), or combine = [names]")
        kind = entry["kind"]
        if not isinstance(kind, str) or kind not in CASE_KINDS:
            r.fail((name, "kind"), f"must be one of {', '.join(CASE_KINDS)}, got {_show(kind)}")
        given = {k: v for k, v in entry.items() if k != "kind"}
        for key, value in given.items():               # as every config value: a string has a unit
            if key in CASE_FIELDS and CASE_FIELDS[key][0] is not None and isinstance(value, str):
                try:
                    float(value)
                except ValueError:
                    continue
                r.fail((name, key), f"{value!r} has no unit: write it with one, such as "
                                    f"'{CASE_FIELDS[key][4]}', or as a bare number in {CASE_FIELDS[key][0]}")
        values = read_case_fields(kind, given, lambda f, problem: r.fail((name, f), problem))
        if kind == "profile":                            # its file is read now, as the other tables are
            _check_profile(values["file"], source, lambda problem: r.fail((name, "file"), problem))
        out[name] = LoadCaseSpec(name, kind, values, source=str(source))
    combines = {name: entry["combine"] for name, entry in table.items() if "combine" in entry}
    for name, parts in combines.items():
        if not isinstance(parts, list) or len(parts) < 2 or not all(isinstance(p, str) for p in parts):
            r.fail((name, "combine"), f"expected a list of two or more load case names, got {_show(parts)}")
        for i, part in enumerate(parts):
            if part not in table:
                r.fail((name, "combine", i), f"no load case {part!r} to combine (named: {', '.join(table)})")

    done = {}                                   # each combination's cases of one kind, in order

    def flattened(name, path):
        if name not in combines:
            return (name,)
        if name in path:
            r.fail((path[0], "combine"), "the combinations name one another in a cycle: "
                                         + " -> ".join(path[path.index(name):] + (name,)))
        if name not in done:
            parts = []
            for part in combines[name]:
                for p in flattened(part, path + (name,)):
                    if p in parts:              # at once: a case taken twice is never expanded further
                        r.fail((name, "combine"), f"adds load case {p!r} twice (through the cases it combines); "
                                                  "a combination takes each case once")
                    parts.append(p)
            done[name] = tuple(parts)
        return done[name]

    for name in combines:
        parts = flattened(name, ())
        turning = [(out[p].kind, out[p].values["start"], out[p].values["time"])             # (defaults filled in)
                   for p in parts if out[p].kind in ("rundown", "runup")]
        overlap = speeds_overlap(turning)
        if overlap:
            r.fail((name, "combine"), overlap)
        out[name] = LoadCaseSpec(name, "combine", parts=parts, source=str(source))
    return {name: out[name] for name in table}          # in the config's order


def speeds_overlap(turning) -> str | None:
    """Why engine-speed cases (kind, start s, time s) cannot be combined, or None: the engine
    turns at one speed, so at most one case may turn it at a time; a run-down that has ended
    before a run-up starts may precede it (key-off, then a restart)."""
    if len(turning) < 2:
        return None
    kinds = sorted(k for k, _, _ in turning)
    if kinds == ["rundown", "runup"]:
        down = next(c for c in turning if c[0] == "rundown")
        up = next(c for c in turning if c[0] == "runup")
        if up[1] >= down[1] + down[2]:
            return None
        return (f"a run-down that ends at {down[1] + down[2]:g} s and a run-up that starts at {up[1]:g} s turn the "
                "engine at once: it turns at one speed, so the run-up may start only when the run-down has ended")
    return (f"holds {len(turning)} engine-speed cases ({', '.join(k for k, _, _ in turning)}) that turn the engine at "
            "once: it turns at one speed (a run-down may precede a run-up that starts once it has ended)")


def load_cases_of(config) -> dict:
    """The named load cases of a :class:`~isoride.core.config.ModelConfig` (``{}`` for none)."""
    raw = getattr(config, "raw", None) or {}
    return parse_load_cases(raw["load_cases"], config.source) if "load_cases" in raw else {}
