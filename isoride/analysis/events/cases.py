"""The load cases: a bump, a pothole, a road profile, a launch, a torque reversal, a run-down or
run-up, and their combinations, as inputs u(t), u'(t) with the times where they kink."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ...core.contacts import (CASE_KINDS, DEFAULT_START, load_cases_of, read_case_field, read_case_fields,
                             speeds_overlap)
from ...core.errors import ConfigError, InputError
from ...core.profiles import MAX_PROFILE_POINTS, profile_path, read_profile_csv


SETTLE = 1.0               # s after the last change of the inputs, by default


@dataclass(frozen=True)
class _Context:
    """What a load case needs of the model: the wheelbase (m), the input names, and the engine's
    shaking orders (orders (k,), phasors (k, 3) per (rad/s)^2) with its idle speed (rpm)."""

    wheelbase: float
    inputs: tuple
    engine_orders: tuple | None = None
    idle_rpm: float | None = None

    def column(self, name) -> int:
        return self.inputs.index(name)


class LoadCase:
    """A load case: inputs u(t), u'(t) (N, 5) for the named inputs, the times where they kink,
    a static preload at t = 0 and, for an engine already running, its periodic steady state."""

    kind = ""

    def signals(self, t, ctx):
        raise NotImplementedError

    def breakpoints(self, ctx) -> list:
        return []

    def end(self, ctx) -> float:
        """When the inputs stop changing, s."""
        return 0.0

    def time_scale(self, ctx) -> float:
        """The shortest time over which the inputs vary smoothly (the step resolves it), s."""
        return math.inf

    def preload(self, ctx) -> np.ndarray:
        return np.zeros(len(ctx.inputs))

    def running(self, ctx) -> list:
        """[(crank speed rad/s, orders (k,), phasors (k, 5))] already running at t = 0."""
        return []

    def engine_speed(self, t, ctx):
        """The engine's speed (rpm) at times ``t`` where the case turns it (a run-down, a run-up),
        else None."""
        return None

    def parts(self) -> tuple:
        return (self,)

    def notes(self) -> list:
        """What looks like a slip in the case's own numbers (run as given), each a sentence."""
        return [n for c in self.parts() if c is not self for n in c.notes()]

    def describe(self) -> str:
        return self.kind


def _checked(obj, kind):
    """Check a load case's fields by the config's rules (an InputError naming the field), and
    keep them in SI; a field left None takes its default (None for the engine's idle speed)."""
    def fail(name, problem):
        raise InputError(f"{kind} {name}: {problem}")
    given = {}
    for n in CASE_KINDS[kind]:
        v = getattr(obj, n)
        if v is not None:
            given[n] = float(v) if isinstance(v, (np.integer, np.floating)) else v
    for n, v in read_case_fields(kind, given, fail).items():
        object.__setattr__(obj, n, None if v == "idle" else v)


def _mm(x) -> str:
    return f"{x * 1e3:g} mm"


@dataclass(frozen=True)
class _RoadEvent(LoadCase):
    """A shape z(s) along the road met by the front tyre at ``start`` and by the rear a
    wheelbase later, at ``speed``."""

    def _shape(self, s):
        raise NotImplementedError

    def _length(self) -> float:
        raise NotImplementedError

    def signals(self, t, ctx):
        t = np.asarray(t, float)
        u, ud = np.zeros(t.shape + (len(ctx.inputs),)), np.zeros(t.shape + (len(ctx.inputs),))
        s = self.speed * (t - self.start)
        for name, shift in (("road_front", 0.0), ("road_rear", ctx.wheelbase)):
            z, dz = self._shape(s - shift)
            u[..., ctx.column(name)] = z
            ud[..., ctx.column(name)] = self.speed * dz
        return u, ud

    def breakpoints(self, ctx) -> list:
        edges = [self.start + x / self.speed for x in self._edges()]
        return sorted({t + shift for t in edges for shift in (0.0, ctx.wheelbase / self.speed)})

    def _edges(self):
        return (0.0, self._length())

    def end(self, ctx) -> float:
        return self.start + (self._length() + ctx.wheelbase) / self.speed


def _half_sine(peak, length, s):
    """A half sine ``peak`` (m) high over ``length`` (m) at the distances ``s`` along it, and its slope."""
    on = (s >= 0) & (s <= length)
    k = np.pi / length
    return np.where(on, peak * np.sin(k * s), 0.0), np.where(on, peak * k * np.cos(k * s), 0.0)


class _HalfSineRoad(_RoadEvent):
    """A bump or a pothole: a half sine ``length`` (m) long, passed at ``speed`` (m/s)."""

    def _length(self):
        return self.length

    def time_scale(self, ctx):
        return self.length / self.speed


@dataclass(frozen=True)
class Bump(_HalfSineRoad):
    """A half-sine bump ``height`` (m) high and ``length`` (m) long, at ``speed`` (m/s); the
    front tyre meets it at ``start`` (s)."""

    height: float
    length: float
    speed: float
    start: float = DEFAULT_START
    kind = "bump"

    def __post_init__(self):
        _checked(self, "bump")

    def _shape(self, s):
        return _half_sine(self.height, self.length, s)

    def describe(self):
        return (f"bump {_mm(self.height)} high, {self.length:g} m long at {self.speed:g} m/s "
                f"(front tyre at {self.start:g} s)")


@dataclass(frozen=True)
class Pothole(_HalfSineRoad):
    """A half-sine dip ``depth`` (m) deep and ``length`` (m) long, at ``speed`` (m/s); the front
    tyre meets it at ``start`` (s). (Its edges are rounded, as a tyre's footprint rounds them.)"""

    depth: float
    length: float
    speed: float
    start: float = DEFAULT_START
    kind = "pothole"

    def __post_init__(self):
        _checked(self, "pothole")

    def _shape(self, s):
        return _half_sine(-self.depth, self.length, s)

    def describe(self):
        return (f"pothole {_mm(self.depth)} deep, {self.length:g} m long at {self.speed:g} m/s "
                f"(front tyre at {self.start:g} s)")




@dataclass(frozen=True, eq=False)
class RoadProfile(_RoadEvent):
    """A road profile: heights (m) at distances (m, increasing), linear between them, taken from
    the first point's height; the front tyre is at the first point at ``start`` (s), the road
    level before it and at the last height after."""

    distance: np.ndarray
    height: np.ndarray
    speed: float
    start: float = DEFAULT_START
    label: str = "profile"
    source: str = ""              # the file it was read from
    kind = "profile"

    def __post_init__(self):
        x = np.asarray(self.distance, float).ravel()
        z = np.asarray(self.height, float).ravel()
        if x.size != z.size or not 2 <= x.size <= MAX_PROFILE_POINTS:
            raise InputError(f"a road profile needs 2 to {MAX_PROFILE_POINTS} (distance, height) points of "
                             f"equal count, got {x.size} and {z.size}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(z))):
            raise InputError("a road profile's distances and heights must be finite")
        if np.any(np.diff(x) <= 0):
            raise InputError("a road profile's distances must increase")
        if np.abs(z - z[0]).max() > 10.0:
            raise InputError("a road profile's heights vary by more than 10 m: not a road under a tyre (units?)")
        object.__setattr__(self, "distance", x - x[0])
        object.__setattr__(self, "height", z - z[0])
        object.__setattr__(self, "speed", _field("profile", "speed", self.speed))
        object.__setattr__(self, "start", _field("profile", "start", self.start))

    @classmethod
    def from_csv(cls, path, speed, start=DEFAULT_START):
        x, z = read_profile_csv(path)
        return cls(x, z, speed, start, label=Path(path).name, source=str(path))

    def _length(self):
        return float(self.distance[-1])

    def _edges(self):
        return tuple(self.distance)

    def _shape(self, s):
        s = np.asarray(s, float)
        x, z = self.distance, self.height
        slope = np.diff(z) / np.diff(x)
        k = np.clip(np.searchsorted(x, s, side="right") - 1, 0, x.size - 2)
        inside = (s >= 0) & (s < x[-1])
        zs = np.where(s < 0, 0.0, np.where(inside, z[k] + slope[k] * (s - x[k]), z[-1]))
        return zs, np.where(inside, slope[k], 0.0)

    def inputs(self, t, wheelbase):
        """(u, u') (N, 2) under the front and rear tyres: the road protocol of
        :func:`isoride.analysis.timeresp.time_response`."""
        ctx = _Context(wheelbase, ("road_front", "road_rear"))
        return self.signals(t, ctx)

    def describe(self):
        return (f"road profile {self.label} ({self.distance.size} points over {self._length():g} m, "
                f"{_mm(np.ptp(self.height))} from lowest to highest) at {self.speed:g} m/s "
                f"(front tyre at {self.start:g} s)")


def _field(kind, name, value):
    def fail(n, problem):
        raise InputError(f"{kind} {n}: {problem}")
    return read_case_field(name, float(value) if isinstance(value, (np.integer, np.floating)) else value, fail)


def _torque_ramp(t, ctx, before, after, start, duration):
    """(u, u') at the times ``t``: the moment on the powertrain (``engine_m``, N*m) from ``before`` to
    ``after`` linearly over ``duration`` (s) from ``start`` (s), held at each end."""
    t = np.asarray(t, float)
    u, ud = np.zeros(t.shape + (len(ctx.inputs),)), np.zeros(t.shape + (len(ctx.inputs),))
    s = (t - start) / duration
    u[..., ctx.column("engine_m")] = before + (after - before) * np.clip(s, 0.0, 1.0)
    ud[..., ctx.column("engine_m")] = np.where((s >= 0) & (s < 1), (after - before) / duration, 0.0)
    return u, ud


@dataclass(frozen=True)
class Launch(LoadCase):
    """A launch: the moment on the powertrain (``engine_m``, N*m, counter-clockwise) ramps from 0
    to ``torque`` over ``ramp`` (s) from ``start`` (s), then holds."""

    torque: float
    ramp: float
    start: float = DEFAULT_START
    kind = "launch"

    def __post_init__(self):
        _checked(self, "launch")

    def signals(self, t, ctx):
        return _torque_ramp(t, ctx, 0.0, self.torque, self.start, self.ramp)

    def breakpoints(self, ctx):
        return [self.start, self.start + self.ramp]

    def end(self, ctx):
        return self.start + self.ramp

    def describe(self):
        return f"launch: engine_m to {self.torque:g} N*m over {self.ramp:g} s from {self.start:g} s"


@dataclass(frozen=True)
class Reversal(LoadCase):
    """A torque reversal: the moment on the powertrain (``engine_m``, N*m) goes from ``drive``
    (held before, the bike at its static equilibrium under it) to ``overrun`` in ``time`` (s)
    from ``start`` (s)."""

    drive: float
    overrun: float
    time: float
    start: float = DEFAULT_START
    kind = "reversal"

    def __post_init__(self):
        _checked(self, "reversal")

    def signals(self, t, ctx):
        return _torque_ramp(t, ctx, self.drive, self.overrun, self.start, self.time)

    def breakpoints(self, ctx):
        return [self.start, self.start + self.time]

    def end(self, ctx):
        return self.start + self.time

    def preload(self, ctx):
        u = np.zeros(len(ctx.inputs))
        u[ctx.column("engine_m")] = self.drive
        return u

    def notes(self):
        if self.drive * self.overrun > 0 or self.drive == self.overrun:
            return [f"the torque reversal does not reverse: drive {self.drive:g} N*m and overrun {self.overrun:g} N*m "
                    "have one sign (an overrun is usually negative: a minus sign left out?)"]
        return []

    def describe(self):
        return (f"torque reversal: engine_m {self.drive:g} N*m to {self.overrun:g} N*m in {self.time:g} s "
                f"from {self.start:g} s")


@dataclass(frozen=True)
class _EngineSpeedEvent(LoadCase):
    """The engine's shaking orders (:func:`isoride.analysis.engine.shaking_orders`) while the
    crank speed changes linearly; quasi-steady: the forces of the crank's angular acceleration
    are left out (they are of relative size w'/w^2)."""

    def _rpm(self, ctx) -> float:
        if self.rpm is not None:
            return self.rpm
        if ctx.idle_rpm is None:
            raise InputError(f"a {self.kind} needs the config's [engine] table (or an rpm)")
        return ctx.idle_rpm

    def _speed_angle(self, t, w0):
        raise NotImplementedError

    def engine_speed(self, t, ctx):
        w, _ = self._speed_angle(np.asarray(t, float), 2 * np.pi * self._rpm(ctx) / 60)
        return w * 60 / (2 * np.pi)

    def signals(self, t, ctx):
        if ctx.engine_orders is None:
            raise InputError(f"a {self.kind} needs the config's [engine] table (see docs/engine.md)")
        t = np.asarray(t, float)
        u, ud = np.zeros(t.shape + (len(ctx.inputs),)), np.zeros(t.shape + (len(ctx.inputs),))
        orders, amp = ctx.engine_orders
        w, phi = self._speed_angle(t, 2 * np.pi * self._rpm(ctx) / 60)
        phase = np.exp(1j * np.multiply.outer(phi, orders))                    # (..., k)
        force = np.real((w**2)[..., None] * (phase @ amp))                     # (..., 3)
        for j, name in enumerate(("engine_fx", "engine_fy", "engine_m")):
            u[..., ctx.column(name)] = force[..., j]
        return u, ud

    def breakpoints(self, ctx):
        return [self.start, self.start + self.time]

    def end(self, ctx):
        return self.start + self.time

    def time_scale(self, ctx):
        if ctx.engine_orders is None:                 # (asked before any work: said first)
            raise InputError(f"a {self.kind} needs the config's [engine] table (see docs/engine.md)")
        orders = ctx.engine_orders[0]
        return 1.0 / (max(float(np.max(orders)), 1.0) * self._rpm(ctx) / 60)


@dataclass(frozen=True)
class RunDown(_EngineSpeedEvent):
    """A run-down: the engine at ``rpm`` (default: the config's idle) until ``start`` (s), in its
    periodic steady state, then its speed falls linearly to zero in ``time`` (s)."""

    time: float
    rpm: float | None = None
    start: float = DEFAULT_START
    kind = "rundown"

    def __post_init__(self):
        _checked(self, "rundown")

    def _speed_angle(self, t, w0):
        tau = np.clip(t - self.start, 0.0, self.time)
        w = np.where(t < self.start, w0, w0 * (1 - tau / self.time))
        phi = w0 * np.minimum(t, self.start) + w0 * (tau - tau**2 / (2 * self.time))
        return w, phi

    def running(self, ctx):
        if ctx.engine_orders is None:
            raise InputError("a rundown needs the config's [engine] table (see docs/engine.md)")
        orders, amp = ctx.engine_orders
        full = np.zeros((orders.size, len(ctx.inputs)), complex)
        for j, name in enumerate(("engine_fx", "engine_fy", "engine_m")):
            full[:, ctx.column(name)] = amp[:, j]
        return [(2 * np.pi * self._rpm(ctx) / 60, orders, full)]

    def describe(self):
        rpm = "idle" if self.rpm is None else f"{self.rpm:g} rpm"
        return f"run-down: engine orders from {rpm} to rest in {self.time:g} s from {self.start:g} s"


@dataclass(frozen=True)
class RunUp(_EngineSpeedEvent):
    """A run-up: the engine at rest until ``start`` (s), then its speed rises linearly to ``rpm``
    (default: the config's idle) in ``time`` (s), and holds."""

    time: float
    rpm: float | None = None
    start: float = DEFAULT_START
    kind = "runup"

    def __post_init__(self):
        _checked(self, "runup")

    def _speed_angle(self, t, w0):
        tau = np.clip(t - self.start, 0.0, None)
        ramp = np.minimum(tau, self.time)
        w = w0 * ramp / self.time
        phi = w0 * ramp**2 / (2 * self.time) + w0 * (tau - ramp)
        return w, phi

    def describe(self):
        rpm = "idle" if self.rpm is None else f"{self.rpm:g} rpm"
        return f"run-up: engine orders from rest to {rpm} in {self.time:g} s from {self.start:g} s"


@dataclass(frozen=True)
class Combined(LoadCase):
    """Several load cases at once (a bump during a launch): their inputs add."""

    cases: tuple
    kind = "combined"

    def __post_init__(self):
        flat = []
        for c in self.cases:
            if not isinstance(c, LoadCase):
                raise InputError(f"a combined load case takes load cases, got {c!r}")
            flat.extend(c.parts())
        if not flat:
            raise InputError("a combined load case needs at least one load case")
        overlap = speeds_overlap([(c.kind, c.start, c.time) for c in flat if isinstance(c, _EngineSpeedEvent)])
        if overlap:
            raise InputError(f"a combined load case: {overlap}")
        object.__setattr__(self, "cases", tuple(flat))

    def parts(self):
        return self.cases

    def signals(self, t, ctx):
        u, ud = self.cases[0].signals(t, ctx)
        for c in self.cases[1:]:
            du, dud = c.signals(t, ctx)
            u, ud = u + du, ud + dud
        return u, ud

    def breakpoints(self, ctx):
        return sorted({b for c in self.cases for b in c.breakpoints(ctx)})

    def end(self, ctx):
        return max(c.end(ctx) for c in self.cases)

    def time_scale(self, ctx):
        return min(c.time_scale(ctx) for c in self.cases)

    def preload(self, ctx):
        return sum(c.preload(ctx) for c in self.cases)

    def engine_speed(self, t, ctx):          # one case turns the engine at a time (speeds_overlap)
        speeds = [c.engine_speed(t, ctx) for c in self.cases if isinstance(c, _EngineSpeedEvent)]
        return None if not speeds else speeds[0] if len(speeds) == 1 else np.maximum.reduce(speeds)

    def running(self, ctx):
        return [r for c in self.cases for r in c.running(ctx)]

    def describe(self):
        return " + ".join(c.describe() for c in self.cases)


_CLASSES = {"bump": Bump, "pothole": Pothole, "launch": Launch, "reversal": Reversal, "rundown": RunDown,
            "runup": RunUp}


def case_from_fields(kind, values: dict, folder=None) -> LoadCase:
    """A load case from SI ``values`` as :func:`isoride.core.contacts.read_case_fields` gives
    them; a profile's file is read relative to ``folder``."""
    if kind == "profile":
        return RoadProfile.from_csv(profile_path(values["file"], folder), values["speed"], values["start"])
    values = {k: (None if v == "idle" else v) for k, v in values.items()}
    return _CLASSES[kind](**values)


def added_twice(named, names) -> list:
    """The cases of one kind that ``names`` (kinds, or names of the config's cases ``named``, as
    :func:`isoride.core.contacts.load_cases_of` gives them) add more than once, sorted."""
    adds = [p for n in names for p in (named[n].parts if n in named and named[n].kind == "combine" else (n,))]
    return sorted({p for p in adds if adds.count(p) > 1})


def load_case(model, case) -> LoadCase:
    """``case`` as a LoadCase: one, a name of the config's ``[load_cases]``, or a list of those
    (combined)."""
    if isinstance(case, LoadCase):
        return case
    if isinstance(case, (list, tuple)):
        if not case:
            raise InputError("no load case given")
        named = load_cases_of(model.config) if any(isinstance(c, str) for c in case) else {}
        twice = added_twice(named, [c for c in case if isinstance(c, str) and c in named])
        if twice:
            raise InputError(f"the load cases given add {', '.join(map(repr, twice))} twice; a combination takes "
                             "each case once")
        return Combined(tuple(load_case(model, c) for c in case))
    if isinstance(case, str):
        cases = load_cases_of(model.config)
        if case not in cases:
            known = ", ".join(cases) or "none"
            raise InputError(f"no load case {case!r} in the config's [load_cases] (named there: {known}); "
                             f"or give a load case such as isoride.analysis.events.Bump(...)")
        spec = cases[case]
        folder = Path(model.config.source).parent if model.config.source != "<config>" else None
        try:
            if spec.kind == "combine":
                return Combined(tuple(case_from_fields(cases[p].kind, cases[p].values, folder) for p in spec.parts))
            return case_from_fields(spec.kind, spec.values, folder)
        except InputError as exc:
            raise ConfigError(model.config.source, f"load_cases.{case}", str(exc)) from None
    raise InputError(f"case must be a load case (isoride.analysis.events.Bump, Launch, ...), the name of one "
                     f"in the config's [load_cases], or a list of those; got {case!r}")
