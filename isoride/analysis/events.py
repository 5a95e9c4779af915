"""Large loads in time: snubbers, bump stops and tyre lift-off on the linear model, under named
load cases (a bump, a pothole, a road profile, a launch, a torque reversal, a run-down or run-up).

Everything but the contacts stays linear: the generated M, C, K, the input maps [Khat, B] and
[Chat, 0] and the output rows Cq, Cv, Ca, Du, Dud. A contact acts on one deflection
d = a q + b u (an output row: an isolator's ``iso<i>_dx``/``_dy``, the suspension's
``susp_front``/``susp_rear``, a tyre's compression) beyond its clearance: with penetration
pen = sigma (d - offset) (sigma = +1 past the positive clearance, -1 past the negative one) its
force is F = spring(pen) + c pen_dot while in contact, and the contact holds only while pen > 0
and F > 0 (the force only pushes); its generalised force is -sigma F a^T. A tyre's force is in
the linear model already; lift-off removes it while its total load (the static load plus the
dynamic ``tyre_front``/``tyre_rear``) would be negative, and it lands again the same way.

Between two changes of contact state the equations are linear with constant matrices, so each
step is integrated exactly by the matrix exponential of an augmented system (as
:mod:`isoride.analysis.timeresp`), the inputs interpolated by a cubic through four interior
Chebyshev points of the step (exact for piecewise-linear inputs; the steps are split at every
kink of the input). Every change of state is located by bracketing the sign change of its event
function on the exact solution within the step (a root of min(pen, F), direction-aware), and the
integration restarts there with the new state; a contact grazed within one step is caught from
the penetration's cubic Hermite over the step. The energy balance of every result is computed by
Gauss-Legendre quadrature over each step of the same solution.
"""
from __future__ import annotations

import csv
import dataclasses
import functools
import math
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from ..core.contacts import CASE_KINDS, ContactSpec, contacts_of, load_cases_of, read_case_field, read_case_fields
from ..core.errors import ConfigError, InputError
from ..core.limits import check_allocation, check_number
from ..core.mechanism import FRAME

__all__ = ["LoadCase", "Bump", "Pothole", "RoadProfile", "Launch", "Reversal", "RunDown", "RunUp", "Combined",
           "load_case", "case_from_fields", "Contact", "Plant", "Trajectory", "integrate", "EventResult",
           "MountEnvelope", "ContactEvent", "event", "SETTLE", "DEFAULT_START", "MAX_EVENTS", "excursions",
           "snubber_forces", "case_peaks", "CasePeaks", "ENGINES", "batch_peaks"]

SETTLE = 1.0               # s after the last change of the inputs, by default
DEFAULT_START = 0.1        # s of rest before a load case begins, by default
MAX_EVENTS = 20000         # changes of contact state before the contacts count as chattering
MAX_SAMPLES = 2_000_000    # samples of one event
_CHUNK = 1024              # steps integrated before their events are looked for
_NODES = (1 - np.cos((2 * np.arange(4) + 1) * np.pi / 8)) / 2           # interior Chebyshev points of [0, 1]
_FIT = np.linalg.inv(_NODES[:, None] ** np.arange(4)[None, :])          # values at the nodes -> s^j coefficients
_FACT = np.array([1.0, 1.0, 2.0, 6.0])
_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(6)
_GAUSS_X, _GAUSS_W = (_GAUSS_X + 1) / 2, _GAUSS_W / 2                     # on [0, 1]


# --- load cases -------------------------------------------------------------------------------------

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

    def parts(self) -> tuple:
        return (self,)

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


@dataclass(frozen=True)
class Bump(_RoadEvent):
    """A half-sine bump ``height`` (m) high and ``length`` (m) long, at ``speed`` (m/s); the
    front tyre meets it at ``start`` (s)."""

    height: float
    length: float
    speed: float
    start: float = DEFAULT_START
    kind = "bump"

    def __post_init__(self):
        _checked(self, "bump")

    def _length(self):
        return self.length

    def _shape(self, s):
        on = (s >= 0) & (s <= self.length)
        k = np.pi / self.length
        return (np.where(on, self.height * np.sin(k * s), 0.0), np.where(on, self.height * k * np.cos(k * s), 0.0))

    def time_scale(self, ctx):
        return self.length / self.speed

    def describe(self):
        return (f"bump {_mm(self.height)} high, {self.length:g} m long at {self.speed:g} m/s "
                f"(front tyre at {self.start:g} s)")


@dataclass(frozen=True)
class Pothole(_RoadEvent):
    """A half-sine dip ``depth`` (m) deep and ``length`` (m) long, at ``speed`` (m/s); the front
    tyre meets it at ``start`` (s). (Its edges are rounded, as a tyre's footprint rounds them.)"""

    depth: float
    length: float
    speed: float
    start: float = DEFAULT_START
    kind = "pothole"

    def __post_init__(self):
        _checked(self, "pothole")

    def _length(self):
        return self.length

    def _shape(self, s):
        on = (s >= 0) & (s <= self.length)
        k = np.pi / self.length
        return (np.where(on, -self.depth * np.sin(k * s), 0.0), np.where(on, -self.depth * k * np.cos(k * s), 0.0))

    def time_scale(self, ctx):
        return self.length / self.speed

    def describe(self):
        return (f"pothole {_mm(self.depth)} deep, {self.length:g} m long at {self.speed:g} m/s "
                f"(front tyre at {self.start:g} s)")


MAX_PROFILE_POINTS = 1_000_000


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


def read_profile_csv(path):
    """(distance (m), height (m)) from a CSV file of two columns, an optional header naming each
    column's unit as isoride writes them (``x (m)``, ``z (mm)``; SI where none)."""
    from ..core.units import UnitSyntaxError, si_factor

    p = Path(path)
    try:
        with open(p, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: cannot read the road profile: {getattr(exc, 'strerror', None) or exc}") from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    scale = [1.0, 1.0]
    if rows:
        try:
            [float(c) for c in rows[0]]
        except ValueError:
            header, rows = rows[0], rows[1:]
            if len(header) != 2:
                raise InputError(f"{p}: the road profile has two columns (distance, height), got {len(header)}")
            for i, name in enumerate(header):
                if "(" in name and name.rstrip().endswith(")"):
                    unit = name[name.index("(") + 1:name.rstrip().rindex(")")]
                    try:
                        scale[i] = si_factor(unit, "m")
                    except UnitSyntaxError as exc:
                        raise InputError(f"{p}: column {name.strip()!r}: {exc}") from None
    if len(rows) > MAX_PROFILE_POINTS:
        raise InputError(f"{p}: at most {MAX_PROFILE_POINTS} points in a road profile, got {len(rows)}")
    try:
        data = np.array([[float(c) for c in r] for r in rows], float)
    except ValueError as exc:
        raise InputError(f"{p}: the road profile holds a value that is not a number ({exc})") from None
    if data.ndim != 2 or data.shape[0] < 2 or data.shape[1] != 2:
        raise InputError(f"{p}: a road profile is two columns (distance, height) of at least two rows")
    return data[:, 0] * scale[0], data[:, 1] * scale[1]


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
        t = np.asarray(t, float)
        u, ud = np.zeros(t.shape + (len(ctx.inputs),)), np.zeros(t.shape + (len(ctx.inputs),))
        s = (t - self.start) / self.ramp
        u[..., ctx.column("engine_m")] = self.torque * np.clip(s, 0.0, 1.0)
        ud[..., ctx.column("engine_m")] = np.where((s >= 0) & (s < 1), self.torque / self.ramp, 0.0)
        return u, ud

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
        t = np.asarray(t, float)
        u, ud = np.zeros(t.shape + (len(ctx.inputs),)), np.zeros(t.shape + (len(ctx.inputs),))
        s = (t - self.start) / self.time
        rate = (self.overrun - self.drive) / self.time
        u[..., ctx.column("engine_m")] = self.drive + (self.overrun - self.drive) * np.clip(s, 0.0, 1.0)
        ud[..., ctx.column("engine_m")] = np.where((s >= 0) & (s < 1), rate, 0.0)
        return u, ud

    def breakpoints(self, ctx):
        return [self.start, self.start + self.time]

    def end(self, ctx):
        return self.start + self.time

    def preload(self, ctx):
        u = np.zeros(len(ctx.inputs))
        u[ctx.column("engine_m")] = self.drive
        return u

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
        if ctx.engine_orders is None:
            return math.inf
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
        path = Path(values["file"])
        if folder is not None and not path.is_absolute():
            path = Path(folder) / path
        return RoadProfile.from_csv(path, values["speed"], values["start"])
    values = {k: (None if v == "idle" else v) for k, v in values.items()}
    return _CLASSES[kind](**values)


def load_case(model, case) -> LoadCase:
    """``case`` as a LoadCase: one, a name of the config's ``[load_cases]``, or a list of those
    (combined)."""
    if isinstance(case, LoadCase):
        return case
    if isinstance(case, (list, tuple)):
        if not case:
            raise InputError("no load case given")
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


# --- contacts and the plant -------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class Contact:
    """One contact on the deflection d = a q + b u: penetration pen = sign (d - offset); force
    spring(pen) + damping pen' (``pens``, ``forces``: the spring's points from (0, 0), linear
    between, the last slope beyond) while in contact. ``baseline``: its force is in the linear
    model already (a tyre), and leaving contact removes it."""

    name: str
    a: np.ndarray
    b: np.ndarray
    sign: float
    offset: float
    pens: np.ndarray
    forces: np.ndarray
    damping: float = 0.0
    baseline: bool = False

    def __post_init__(self):
        pens, forces = np.asarray(self.pens, float), np.asarray(self.forces, float)
        object.__setattr__(self, "pens", pens)
        object.__setattr__(self, "forces", forces)
        object.__setattr__(self, "a", np.asarray(self.a, float))
        object.__setattr__(self, "b", np.asarray(self.b, float))

    @functools.cached_property
    def slopes(self) -> np.ndarray:
        """Each segment's rate (formed on first use: a batch of sets reads its laws as arrays)."""
        return (self.forces[1:] - self.forces[:-1]) / (self.pens[1:] - self.pens[:-1])

    @property
    def segments(self) -> int:
        return self.pens.size - 1

    def segment(self, pen) -> np.ndarray:
        if self.segments == 1:                    # one rate: segment 0 wherever pen is
            return np.zeros(np.shape(pen), int) if np.ndim(pen) else 0
        return np.clip(np.searchsorted(self.pens, pen, side="right") - 1, 0, self.segments - 1)

    def spring(self, pen):
        """The spring force at ``pen`` (any sign; linear extension of the first segment below 0)."""
        j = self.segment(pen)
        return self.forces[j] + self.slopes[j] * (pen - self.pens[j])

    def potential(self, pen):
        """The spring's energy at ``pen`` >= 0 (the integral of :meth:`spring` from 0), J."""
        pen = np.asarray(pen, float)
        j = self.segment(pen)
        full = np.concatenate([[0.0], np.cumsum(0.5 * (self.forces[1:] + self.forces[:-1]) * np.diff(self.pens))])
        d = pen - self.pens[j]
        return full[j] + self.forces[j] * d + 0.5 * self.slopes[j] * d**2


@dataclass(frozen=True, eq=False)
class Plant:
    """M qdd + C qd + K q = Bk u + Bc u' + (contact forces): the linear model and its contacts."""

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Bk: np.ndarray
    Bc: np.ndarray
    contacts: tuple = ()
    mounts: tuple = ()          # frequency-dependent isolator axes with state forms (MountAxis)

    def __post_init__(self):
        for key in ("M", "C", "K", "Bk", "Bc"):
            object.__setattr__(self, key, np.asarray(getattr(self, key), float))
        object.__setattr__(self, "contacts", tuple(self.contacts))
        k, n, m = len(self.contacts), self.M.shape[0], self.Bk.shape[1]
        rows = (np.array([c.a for c in self.contacts]).reshape(k, n),
                np.array([c.b for c in self.contacts]).reshape(k, m),
                np.array([c.sign for c in self.contacts], float), np.array([c.offset for c in self.contacts], float))
        object.__setattr__(self, "rows", rows)
        object.__setattr__(self, "Minv", np.linalg.inv(self.M))

    @property
    def n(self) -> int:
        return self.M.shape[0]

    @functools.cached_property
    def laws(self) -> tuple:
        """The contacts' dampings (k,), segment counts (k,), and spring points pens, forces
        (k, s + 1), NaN past each spring's own."""
        size = max([c.pens.size for c in self.contacts] or [1])
        pens, forces = np.full((len(self.contacts), size), np.nan), np.full((len(self.contacts), size), np.nan)
        for c, con in enumerate(self.contacts):
            pens[c, :con.pens.size], forces[c, :con.forces.size] = con.pens, con.forces
        return (np.array([c.damping for c in self.contacts], float), np.array([c.segments for c in self.contacts]),
                pens, forces)

    @property
    def ns(self) -> int:
        """The state's size: q, qd and the mounts' states."""
        return 2 * self.n + sum(m.state_form.b.size for m in self.mounts)

    def mount_forces(self, x) -> np.ndarray:
        """(..., r) each mount's force beyond the k e + c e' its axis holds in K and C, from the
        states x (..., ns) (:func:`isoride.kernels.system.mount_force_map`)."""
        from ..kernels.system import mount_force_map

        return x @ mount_force_map(self.n, self.mounts).T


class _Mode:
    """The linear system while each contact is in a given state (segment index, -1 out of contact)."""

    def __init__(self, plant: Plant, state: tuple):
        n = plant.n
        K, C, Bk, Bc = plant.K.copy(), plant.C.copy(), plant.Bk.copy(), plant.Bc.copy()
        f0 = np.zeros(n)
        for c, s in zip(plant.contacts, state):
            factor = (0.0 if s >= 0 else -1.0) if c.baseline else (1.0 if s >= 0 else 0.0)
            if factor == 0.0:
                continue
            j = max(s, 0)
            k, cd = c.slopes[j], c.damping
            intercept = c.forces[j] - k * c.pens[j]
            K += factor * k * np.outer(c.a, c.a)
            C += factor * cd * np.outer(c.a, c.a)
            Bk -= factor * k * np.outer(c.a, c.b)
            Bc -= factor * cd * np.outer(c.a, c.b)
            f0 += factor * (k * c.offset - c.sign * intercept) * c.a
        self.state, self.K, self.C, self.Bk, self.Bc, self.f0 = state, K, C, Bk, Bc, f0
        self.Minv = plant.Minv
        if plant.mounts:
            from ..kernels.system import mount_state_matrix

            self.A = mount_state_matrix(self.Minv, K, C, plant.mounts)
            self.Bm = np.vstack([np.zeros((n, n)), self.Minv, np.zeros((plant.ns - 2 * n, n))])
        else:
            self.A = np.block([[np.zeros((n, n)), np.eye(n)], [-self.Minv @ K, -self.Minv @ C]])
            self.Bm = np.vstack([np.zeros((n, n)), self.Minv])
        self._steps = {}

    def forcing(self, U, UD):
        """Generalised-force coefficients (..., 4, n) of input coefficients U, UD (..., 4, m)."""
        F = U @ self.Bk.T + UD @ self.Bc.T
        F[..., 0, :] += self.f0
        return F

    def step(self, h):
        """(Phi, G (4, 2n, n)) with x(h) = Phi x(0) + sum_j G_j F_j for the forcing sum_j F_j t^j / j!."""
        key = float(h)
        if key not in self._steps:
            from scipy.linalg import expm

            n2, n = self.A.shape[0], self.Minv.shape[0]
            E = np.zeros((n2 + 4 * n, n2 + 4 * n))
            E[:n2, :n2], E[:n2, n2:n2 + n] = self.A, self.Bm
            for j in range(3):
                E[n2 + j * n:n2 + (j + 1) * n, n2 + (j + 1) * n:n2 + (j + 2) * n] = np.eye(n)
            X = expm(E * key)
            G = np.stack([X[:n2, n2 + j * n:n2 + (j + 1) * n] for j in range(4)])
            if len(self._steps) > 4096:
                self._steps.clear()
            self._steps[key] = (X[:n2, :n2], G)
        return self._steps[key]

    def dense(self, x0, F, tau):
        """x(tau) from x0 under the forcing coefficients F (4, n), by one small exponential."""
        from scipy.linalg import expm

        n2 = self.A.shape[0]
        E = np.zeros((n2 + 4, n2 + 4))
        E[:n2, :n2] = self.A
        E[:n2, n2:] = self.Bm @ F.T
        E[n2 + 1, n2], E[n2 + 2, n2 + 1], E[n2 + 3, n2 + 2] = 1.0, 1.0, 1.0
        z0 = np.concatenate([x0, [1.0, 0.0, 0.0, 0.0]])
        return (expm(E * tau) @ z0)[:n2]


@dataclass(frozen=True)
class Trajectory:
    """The integrated states: samples (t, x = (q, qd), inputs, contact states) and the changes of
    contact state, with the energy balance over the whole record."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    ud: np.ndarray
    states: np.ndarray          # (N, n_contacts): segment index, -1 out of contact (right limits)
    events: tuple               # (t, contact index, old state, new state, penetration)
    energy: dict


def _poly(coef, tau):
    """sum_j coef_j tau^j / j! for coef (..., 4, m) at tau (...,)."""
    tau = np.asarray(tau, float)[..., None]
    return coef[..., 0, :] + tau * coef[..., 1, :] + tau**2 / 2 * coef[..., 2, :] + tau**3 / 6 * coef[..., 3, :]


def _nominal_step(times) -> float:
    """The sample grid's uniform step (its steps' median), 0 for a single sample."""
    return float(np.median(np.diff(times))) if np.size(times) > 1 else 0.0


def _snapped(h, nominal):
    """Steps within 1e-9 of the nominal taken as exactly it: one exponential serves them all."""
    return np.where(np.abs(h - nominal) <= 1e-9 * nominal, nominal, h)


def _fit(signals, t0, h):
    """Cubic coefficients (S, 4, m) of u and u' over steps [t0, t0 + h] from four interior points."""
    times = t0[:, None] + h[:, None] * _NODES[None, :]
    u, ud = signals(times.ravel())
    S, m = t0.size, u.shape[-1]
    scale = (_FACT[None, :] / h[:, None] ** np.arange(4)[None, :])[..., None]          # (S, 4, 1)
    def coefficients(values):          # _FIT applied to each step's four values, term by term over all steps
        v = values.reshape(S, 4, m)
        out = np.empty((S, 4, m))
        for j in range(4):
            out[:, j, :] = _FIT[j, 0] * v[:, 0, :] + _FIT[j, 1] * v[:, 1, :] + _FIT[j, 2] * v[:, 2, :] \
                + _FIT[j, 3] * v[:, 3, :]
        return out * scale

    U, UD = coefficients(u), coefficients(ud)
    return U, UD


class _Watch:
    """The event functions of the contacts in their current states: each (contact, function,
    new state); an event happens where a function turns positive."""

    def __init__(self, plant, state):
        self.items = []
        for i, (c, s) in enumerate(zip(plant.contacts, state)):
            if s < 0:
                self.items.append((i, "on", None))
            else:
                self.items.append((i, "off", None))
                if s > 0:
                    self.items.append((i, "down", s - 1))
                if s < c.segments - 1:
                    self.items.append((i, "up", s + 1))

    @staticmethod
    def value(c, what, seg, pen, pend):
        if what in ("on", "off"):
            g = np.minimum(pen, c.spring(pen) + c.damping * pend)
            return g if what == "on" else -g
        if what == "up":
            return pen - c.pens[seg]
        return c.pens[seg + 1] - pen

    @staticmethod
    def new_state(c, what, seg, pen):
        if what == "on":
            return int(c.segment(max(pen, 0.0)))
        if what == "off":
            return -1
        return seg


def _gap(plant, q, qd, u, ud):
    """Penetrations and their rates (..., n_contacts)."""
    return _gap_rows(plant.rows, q, qd, u, ud)


def _gap_rows(rows, q, qd, u, ud):
    """Penetrations and their rates (..., k) of the contacts ``rows`` (a (k, n) or (B, k, n) on q,
    b on u, sign, offset (k,) or (B, k)) at q, qd (..., n) or (B, n), under u, u'."""
    A, B, sign, offset = rows
    if A.ndim == 3:                                     # a batch of sets, each its own rows
        A, B = A.transpose(0, 2, 1), B.transpose(0, 2, 1)
        return (sign * ((q[:, None] @ A + u[:, None] @ B)[:, 0] - offset),
                sign * (qd[:, None] @ A + ud[:, None] @ B)[:, 0])
    return sign * (q @ A.T + u @ B.T - offset), sign * (qd @ A.T + ud @ B.T)


def _rest_state(contacts) -> tuple:
    """Every contact out of contact, a tyre (a baseline contact) in: the linear model as it stands."""
    return tuple(0 if c.baseline else -1 for c in contacts)


def _static_key(plant, u0) -> tuple:
    """The memo key of ``plant``'s static state under the constant inputs ``u0``."""
    return ("static", id(plant), np.asarray(u0, float).tobytes())


NO_STATIC = ("no static equilibrium was found with the contacts at the start of the load case (the preload "
             "leans on a contact whose state does not settle)")


def _static_state(plant, u0, memo=None):
    """The static equilibrium (q, state) under the constant inputs u0, contacts included (their
    springs), by iterating the contact states; qd = 0. ``memo``: a dict where
    :func:`_static_states` may have put it."""
    if memo is not None:
        found = memo.get(_static_key(plant, u0))
        if found is not None:
            if isinstance(found[0], InputError):          # none there, and why
                raise InputError(str(found[0]))
            return found[0]
    n = plant.n
    state = _rest_state(plant.contacts)
    seen = set()
    for _ in range(64):
        mode = _Mode(plant, state)
        try:
            q = np.linalg.solve(mode.K, mode.Bk @ u0 + mode.f0)
        except np.linalg.LinAlgError:
            off = [c.name for c, s in zip(plant.contacts, state) if c.baseline and s < 0]
            raise InputError("no static equilibrium under the load case's inputs: the stiffness is singular with "
                             + (", ".join(off) + " off the ground" if off else "the contacts as they are")) from None
        if not plant.contacts:
            return q, state
        pen, _ = _gap(plant, q, np.zeros(n), u0, np.zeros_like(u0))
        new = tuple(int(c.segment(p)) if p > 0 else -1 for c, p in zip(plant.contacts, pen))
        if new == state:
            return q, state
        if new in seen:
            break
        seen.add(state)
        state = new
    raise InputError(NO_STATIC)


def _static_states(plants, U0, memo):
    """:func:`_static_state` of many plants of one structure (state size, contacts by kind) at
    once, each under its inputs U0[j], into ``memo`` (the InputError where there is none): the contact states
    iterated side by side (:func:`_static_batch`)."""
    first = plants[0]
    n, k = first.n, len(first.contacts)
    U0 = np.asarray(U0, float).reshape(len(plants), -1)
    keys = [_static_key(p, u) for p, u in zip(plants, U0)]
    todo = [j for j, key in enumerate(keys) if key not in memo]
    if not todo:
        return
    def one_by_one(js):
        for j in js:
            try:
                memo[keys[j]] = (_static_state(plants[j], U0[j]), plants[j])
            except InputError as exc:                      # none there
                memo[keys[j]] = (exc, plants[j])

    if k == 0 or any(len(plants[j].contacts) != k or plants[j].n != n for j in todo):
        one_by_one(todo)                                   # (not one structure)
        return
    P = [plants[j] for j in todo]
    laws = [p.laws for p in P]                             # dampings, segments, pens, forces (NaN padded)
    q, state, ok = _static_batch(np.array([p.K for p in P]), np.array([p.Bk for p in P]),
                                 *(np.array([p.rows[i] for p in P]) for i in range(4)),
                                 np.array([law[1] for law in laws]), np.array([law[2] for law in laws]),
                                 np.array([law[3] for law in laws]), np.array([c.baseline for c in first.contacts]),
                                 U0[todo])
    for i in np.flatnonzero(ok):
        memo[keys[todo[i]]] = ((q[i], tuple(state[i].tolist())), plants[todo[i]])
    one_by_one([todo[i] for i in np.flatnonzero(~ok)])      # each says why it has none


def _static_batch(K, Bk, A, Bu, sign, offset, segments, pens, forces, baseline, U0):
    """The static equilibria of B plants of one structure under their constant inputs U0 (B, m),
    their contacts' states iterated side by side from the rest state: stiffness K (B, n, n), input
    map Bk (B, n, m), the contacts as :class:`_ContactArrays` holds them (A, Bu the rows on q and
    u, sign, offset, segments (B, k), pens, forces (B, k, s + 1) NaN padded, baseline (k,)).
    Returns (q (B, n), state (B, k), found (B,)): found False where no state settles or the set's
    stiffness is singular on the way (:func:`_static_state` says which); a singular set leaves the
    others' iteration as it was."""
    B, n = K.shape[0], K.shape[1]
    k = A.shape[1]
    q_out, state_out, found = np.zeros((B, n)), np.zeros((B, k), int), np.zeros(B, bool)
    with np.errstate(invalid="ignore"):
        slopes = np.nan_to_num((forces[..., 1:] - forces[..., :-1]) / (pens[..., 1:] - pens[..., :-1]))
    pens = np.where(np.isnan(pens), np.inf, pens)          # past a spring's own points: never reached
    forces = np.nan_to_num(forces)
    smax = pens.shape[-1] - 1
    baseline = np.asarray(baseline, bool)
    state = np.tile(np.where(baseline, 0, -1), (B, 1))
    drive = np.einsum("bil,bl->bi", Bk, U0)
    road = np.einsum("bcl,bl->bc", Bu, U0)                 # b u of each contact
    seen = [set() for _ in range(B)]
    live = np.arange(B)
    cols = np.arange(k)[None, :]
    for _ in range(64):
        if live.size == 0:
            break
        st = state[live]
        inside = st >= 0
        factor = np.where(baseline, np.where(inside, 0.0, -1.0), np.where(inside, 1.0, 0.0))
        j = np.maximum(st, 0)
        slope = slopes[live[:, None], cols, j]
        intercept = forces[live[:, None], cols, j] - slope * pens[live[:, None], cols, j]
        w = factor * slope
        a = A[live]
        Km = K[live] + (a * w[..., None]).transpose(0, 2, 1) @ a          # K + sum_c w_c a_c a_c^T
        rhs = drive[live] + np.einsum("bci,bc->bi", a, factor * (slope * offset[live] - sign[live] * intercept)
                                      - w * road[live])
        try:
            q = np.linalg.solve(Km, rhs[..., None])[..., 0]
        except np.linalg.LinAlgError:                      # a set without support in this state: that set
            q, alive = np.zeros_like(rhs), np.ones(live.size, bool)     # not found, the others solved alone
            for i in range(live.size):
                try:
                    q[i] = np.linalg.solve(Km[i], rhs[i])
                except np.linalg.LinAlgError:
                    alive[i] = False
            live, st, a, q = live[alive], st[alive], a[alive], q[alive]
        pen = sign[live] * (np.einsum("bci,bi->bc", a, q) + road[live] - offset[live])
        count = (pens[live][:, :, :smax] <= pen[..., None]).sum(axis=-1) - 1
        seg = np.clip(count, 0, segments[live] - 1)
        new = np.where(pen > 0, seg, -1)
        settled = np.all(new == st, axis=1)
        done = live[settled]
        q_out[done], state_out[done], found[done] = q[settled], st[settled], True
        keep = []
        for i in np.flatnonzero(~settled):
            b = live[i]
            if tuple(new[i].tolist()) not in seen[b]:
                seen[b].add(tuple(st[i].tolist()))
                state[b] = new[i]
                keep.append(b)
        live = np.array(keep, int)
    return q_out, state_out, found


def _initial(plant, case, ctx, memo=None, start=None):
    """(x0, state0): the static equilibrium under the case's preload, plus the periodic steady
    state of an engine already running (linear: contacts left out of the periodic part); ``start``:
    the inputs (u, u') at t = 0, where known."""
    n = plant.n
    u0 = case.preload(ctx)
    q, state = _static_state(plant, u0, memo)
    qd = np.zeros(n)
    # the mounts' states at rest: z' = A z + b e = 0 (K and C hold each axis at K*(0) already)
    z = [-np.linalg.solve(m.state_form.A, m.state_form.b) * (m.a @ q) for m in plant.mounts]
    for w, orders, amp in case.running(ctx):
        for k, a in zip(orders, amp):
            wk = k * w
            Z = plant.K - wk**2 * plant.M + 1j * wk * plant.C
            for m in plant.mounts:
                Z = Z + np.outer(m.a, m.a) * (complex(m.stiffness(wk)) - m.k - 1j * wk * m.c)
            Q = np.linalg.solve(Z, plant.Bk @ (a * w**2))
            q, qd = q + Q.real, qd + np.real(1j * wk * Q)
            for j, m in enumerate(plant.mounts):
                form = m.state_form
                z[j] = z[j] + np.real(np.linalg.solve(1j * wk * np.eye(form.b.size) - form.A, form.b) * (m.a @ Q))
    u, ud = case.signals(np.array([0.0]), ctx) if start is None else start
    return np.concatenate([q, qd, *z]), _states_at(plant, q, qd, u[0], ud[0])


def _states_at(plant, q, qd, u, ud) -> tuple:
    """Each contact's state where min(pen, force) says: in contact (its segment) or not (-1)."""
    if not plant.contacts:
        return ()
    pen, pend = (x[0] for x in _gap(plant, q[None], qd[None], u[None], ud[None]))
    return tuple(_contact_states(pen, pend, *plant.laws).tolist())


def _contact_states(pen, pend, damping, segments, pens, forces) -> np.ndarray:
    """The contacts' states (..., k) at penetrations ``pen`` and rates ``pend`` (..., k), their
    laws as :attr:`Plant.laws` holds them (any leading axes): in contact (the spring's segment)
    where min(pen, force) > 0, else -1."""
    seg = np.clip((pens <= pen[..., None]).sum(axis=-1) - 1, 0, segments - 1)
    at = lambda x, j: np.take_along_axis(x, j[..., None], axis=-1)[..., 0]   # noqa: E731
    p0, f0 = at(pens, seg), at(forces, seg)
    force = f0 + (at(forces, seg + 1) - f0) / (at(pens, seg + 1) - p0) * (pen - p0) + damping * pend
    return np.where(np.minimum(pen, force) > 0, seg, -1)


def _locate(fun, lo, hi, f_lo, f_hi, tol):
    """(lo, hi) bracketing the first turn of ``fun`` positive, f(lo) <= 0 < f(hi), hi - lo about
    ``tol`` (Brent's method, then the bracket's positive end)."""
    from scipy.optimize import brentq

    if f_lo == 0:
        return lo, lo if f_hi <= 0 else hi
    r = brentq(fun, lo, hi, xtol=tol, rtol=4 * np.finfo(float).eps, maxiter=200)
    if fun(r) > 0:
        return max(lo, r - tol), r
    step = tol
    while True:
        b = min(hi, r + step)
        if b >= hi or fun(b) > 0:
            return r, b
        step *= 2


def integrate(plant: Plant, signals, times, x0=None, state0=None, max_events: int = MAX_EVENTS,
              energy: bool = True) -> Trajectory:
    """Integrate the plant with its contacts over the sample ``times`` (increasing, from the
    start; every kink of the inputs must be one of them).

    Parameters
    ----------
    plant : Plant
    signals : callable
        ``signals(t) -> (u, u')``, each (len(t), m): the inputs at the times t.
    times : array_like
        The sample times, s: each step ends on one, and every contact change adds a sample.
    x0 : array_like, shape (2 n,), optional
        The state (q, qd) at ``times[0]``; default rest.
    state0 : tuple, optional
        Each contact's state at the start (segment, -1 out of contact); default from x0.
    max_events : int
        More changes of contact state than this is an InputError (chattering contacts).
    energy : bool
        Whether to compute the energy balance (``Trajectory.energy``; ``{}`` without).
    """
    times = np.asarray(times, float)
    n = plant.n
    x = np.zeros(plant.ns) if x0 is None else np.asarray(x0, float).copy()
    contacts = plant.contacts
    if state0 is None:
        u, ud = signals(times[:1])
        state0 = _states_at(plant, x[:n], x[n:2 * n], u[0], ud[0])
    state = tuple(state0)
    modes = {}

    def mode_of(s):
        if s not in modes:
            modes[s] = _Mode(plant, s)
        return modes[s]

    out_t, out_x, out_s = [times[0]], [x.copy()], [state]
    steps = []            # (mode state, t0, h, x0, U, UD) for the energy quadrature
    events = []
    t = float(times[0])
    i = 1                 # the next sample time
    tol_t = 8 * np.finfo(float).eps * max(1.0, float(abs(times[-1])))
    chunk = 16
    nominal = _nominal_step(times)
    while i < times.size:
        mode = mode_of(state)
        stop = min(i + chunk, times.size)
        ends = times[i:stop]
        t0 = np.concatenate([[t], ends[:-1]])
        h = ends - t0
        h = _snapped(h, nominal)
        U, UD = _fit(signals, t0, h)
        F = mode.forcing(U, UD)
        S = h.size
        X = np.empty((S + 1, plant.ns))
        X[0] = x
        drive = np.empty((S, plant.ns))
        phis = [None] * S
        for hk in np.unique(h):
            ks = np.flatnonzero(h == hk)
            Phi, G = mode.step(hk)
            drive[ks] = np.einsum("jab,sjb->sa", G, F[ks])
            for k in ks:
                phis[k] = Phi
        for k in range(S):
            X[k + 1] = phis[k] @ X[k] + drive[k]
        first, hit = S, None
        if contacts:
            watch = _Watch(plant, state)
            flagged = []
            u_end, ud_end = _poly(U, h), _poly(UD, h)
            u_beg, ud_beg = U[:, 0, :], UD[:, 0, :]
            pen1, pend1 = _gap(plant, X[1:, :n], X[1:, n:2 * n], u_end, ud_end)
            pen0, pend0 = _gap(plant, X[:-1, :n], X[:-1, n:2 * n], u_beg, ud_beg)
            for item in watch.items:
                ci, what, seg = item
                c = contacts[ci]
                v1 = _Watch.value(c, what, seg, pen1[:, ci], pend1[:, ci])
                v0 = _Watch.value(c, what, seg, pen0[:, ci], pend0[:, ci])
                bad = np.flatnonzero((v1 > 0) | (v0 > 0))
                k = int(bad[0]) if bad.size else S
                if what == "on":                      # a contact grazed within a step
                    k = min(k, _grazed(pen0[:k, ci], pen1[:k, ci], pend0[:k, ci] * h[:k], pend1[:k, ci] * h[:k]))
                flagged.append((k, item))
                first = min(first, k)
            if first < S:
                items = [item for k, item in flagged if k == first]
                hit = _event_in_step(plant, mode, items, X[first], F[first], U[first], UD[first], h[first], tol_t)
        # Accept the steps before the event.
        for k in range(first):
            steps.append((state, t0[k], h[k], X[k], U[k], UD[k]))
        out_t.extend(ends[:first])
        out_x.extend(X[1:first + 1])
        out_s.extend([state] * first)
        if first == S:
            t, x, i = float(ends[-1]), X[-1].copy(), stop
            chunk = min(2 * chunk, _CHUNK)
            continue
        chunk = 16
        if hit is None:                               # a graze that does not reach contact
            steps.append((state, t0[first], h[first], X[first], U[first], UD[first]))
            out_t.append(ends[first])
            out_x.append(X[first + 1])
            out_s.append(state)
            t, x, i = float(ends[first]), X[first + 1].copy(), i + first + 1
            continue
        tau, x_hit, changes = hit
        if tau > 0:
            steps.append((state, t0[first], tau, X[first], U[first], UD[first]))
        new = list(state)
        for ci, s, pen in changes:
            events.append((t0[first] + tau, ci, state[ci], s, pen))
            new[ci] = s
        if len(events) > max_events:
            raise InputError(f"more than {max_events} changes of contact state, the last at t = {events[-1][0]:.6g} s "
                             f"on {contacts[events[-1][1]].name!r}: the contacts chatter "
                             "(a stiff contact with little damping on a light body?)")
        state, t, x = tuple(new), float(t0[first] + tau), x_hit
        i = i + first
        if times[i] - t <= tol_t:                     # the event is on a sample: that sample is it
            i += 1
        if out_t[-1] == t:                            # the sample there is the right limit
            out_x[-1], out_s[-1] = x.copy(), state
        else:
            out_t.append(t)
            out_x.append(x.copy())
            out_s.append(state)
    t_out = np.array(out_t)
    u, ud = signals(t_out)
    traj_energy = _energy(plant, mode_of, steps, events, np.array(out_x), tuple(out_s), u) if energy else {}
    return Trajectory(t_out, np.array(out_x), u, ud,
                      np.array(out_s, dtype=int).reshape(len(out_s), len(contacts)), tuple(events), traj_energy)


def _grazed(p0, p1, m0, m1) -> int:
    """The first step whose penetration's cubic Hermite (ends p0, p1 <= 0, end slopes m0, m1 per
    step) rises near 0 inside; the number of steps where none does."""
    cand = np.flatnonzero((m0 > 0) & (m1 < 0) & (p0 <= 0) & (p1 <= 0))
    for k in cand:
        a = 2 * p0[k] - 2 * p1[k] + m0[k] + m1[k]
        b = -3 * p0[k] + 3 * p1[k] - 2 * m0[k] - m1[k]
        roots = np.roots([3 * a, 2 * b, m0[k]]) if abs(a) > 0 or abs(b) > 0 else np.array([])
        s = roots[np.isreal(roots)].real
        s = s[(s > 0) & (s < 1)]
        peak = max([a * r**3 + b * r**2 + m0[k] * r + p0[k] for r in s], default=-np.inf)
        if peak > -0.05 * max(abs(p0[k]), abs(p1[k])):
            return int(k)
    return p0.size


def _event_in_step(plant, mode, items, x0, F, U, UD, h, tol):
    """The earliest change of contact state within a step: (tau, x(tau), [(contact, new state,
    penetration)]), or None where a graze stays clear of contact."""
    from scipy.optimize import minimize_scalar

    n = plant.n
    contacts = plant.contacts
    cache = {}

    def state_at(tau):
        if tau not in cache:
            cache[tau] = mode.dense(x0, F, tau) if tau > 0 else x0
        return cache[tau]

    def gap_at(tau):
        xs = state_at(tau)
        u, ud = _poly(U, tau), _poly(UD, tau)
        pen, pend = _gap(plant, xs[None, :n], xs[None, n:2 * n], u[None], ud[None])
        return pen[0], pend[0]

    best = None
    for ci, what, seg in items:
        c = contacts[ci]
        fun = lambda tau: float(_Watch.value(c, what, seg, *[g[ci] for g in gap_at(tau)]))  # noqa: E731
        f0, f1 = fun(0.0), fun(h)
        if f0 > 0:
            lo, hi = 0.0, 0.0
        elif f1 > 0:
            lo, hi = _locate(fun, 0.0, h, f0, f1, tol)
        elif what == "on":                            # both ends clear: a graze reaching in?
            r = minimize_scalar(lambda tau: -gap_at(tau)[0][ci], bounds=(0.0, h), method="bounded",
                                options={"xatol": tol})
            if not fun(r.x) > 0:
                continue
            lo, hi = _locate(fun, 0.0, r.x, f0, fun(r.x), tol)
        else:
            continue
        if best is None or hi < best[0] - tol:
            best = (hi, [(ci, what, seg)])
        elif abs(hi - best[0]) <= tol:
            best[1].append((ci, what, seg))
    if best is None:
        return None
    tau = best[0]
    pen, _ = gap_at(tau)
    changes = {}
    for ci, what, seg in best[1]:
        changes[ci] = (ci, _Watch.new_state(contacts[ci], what, seg, float(pen[ci])), float(pen[ci]))
    return tau, state_at(tau).copy(), [changes[ci] for ci in sorted(changes)]


def _energy(plant, mode_of, steps, events, X, states, u):
    """The energy balance (J): input work (through the input maps, and the inputs' share of
    contact forces), lift-off work (of the tyre forces removed in the air), and the changes of
    kinetic and potential energy, with the energy dissipated (linear dampers, contact dampers,
    and the spring energy a contact held when its force fell to zero)."""
    n = plant.n
    contacts = plant.contacts
    work = {"input": 0.0, "lift_off": 0.0, "dissipated": 0.0}
    groups = {}
    for k, (s, t0, h, x0, U, UD) in enumerate(steps):
        groups.setdefault((s, float(h)), []).append(k)
    for (s, h), ks in groups.items():
        mode = mode_of(s)
        x0 = np.array([steps[k][3] for k in ks])
        U = np.array([steps[k][4] for k in ks])
        UD = np.array([steps[k][5] for k in ks])
        F = mode.forcing(U, UD)
        for xi, wi in zip(_GAUSS_X, _GAUSS_W):
            tau = h * xi
            Phi, G = mode.step(tau)
            xs = x0 @ Phi.T + np.einsum("jab,sjb->sa", G, F)
            q, qd = xs[:, :n], xs[:, n:2 * n]
            un, udn = _poly(U, tau), _poly(UD, tau)
            power = np.einsum("si,si->s", qd, un @ plant.Bk.T + udn @ plant.Bc.T)
            work["input"] += wi * h * power.sum()
            work["dissipated"] += wi * h * np.einsum("si,ij,sj->s", qd, plant.C, qd).sum()
            for m, y, _ in _mount_coordinates(plant, xs):   # each mount's dampers in place of its axis' c
                ed = qd @ m.a
                work["dissipated"] += wi * h * np.sum((m.state_form.d1 - m.c) * ed**2
                                                      + np.einsum("si,ij,sj->s", y, m.state_form.dissipation, y))
            if contacts:
                pen, pend = _gap(plant, q, qd, un, udn)
                for ci, c in enumerate(contacts):
                    active = s[ci] >= 0
                    if c.baseline and not active:         # the removed force's work on the DOFs
                        force = c.spring(pen[:, ci]) + c.damping * pend[:, ci]
                        work["lift_off"] += wi * h * np.sum(c.sign * force * (qd @ c.a))
                    elif active and not c.baseline:
                        force = c.spring(pen[:, ci]) + c.damping * pend[:, ci]
                        work["dissipated"] += wi * h * np.sum(c.damping * pend[:, ci] ** 2)
                        work["input"] += wi * h * np.sum(c.sign * force * (udn @ c.b))
    # A contact released while its spring still held energy (its force fell to zero first), or
    # landing inside its clearance's spring: that energy leaves (or joins) the stored energy.
    for t, ci, old, new, pen in events:
        c = contacts[ci]
        if c.baseline or (old >= 0) == (new >= 0):
            continue
        held = float(c.potential(max(pen, 0.0)))
        work["dissipated"] += held if old >= 0 else -held

    def stored(x, s, uu):
        q, qd = x[:n], x[n:2 * n]
        e_kin = 0.5 * qd @ plant.M @ qd
        e_pot = 0.5 * q @ plant.K @ q
        for m, y, e in _mount_coordinates(plant, x[None]):     # each mount's springs in place of its axis' k
            e_pot += float(0.5 * y[0] @ m.state_form.storage @ y[0] - 0.5 * m.k * e[0] ** 2)
        if contacts:
            pen, _ = _gap(plant, q[None], qd[None], uu[None], np.zeros_like(uu)[None])
            e_pot += sum(float(c.potential(max(pen[0, ci], 0.0))) for ci, c in enumerate(contacts)
                         if s[ci] >= 0 and not c.baseline)
        return e_kin, e_pot
    k0, v0 = stored(X[0], states[0], u[0])
    k1, v1 = stored(X[-1], states[-1], u[-1])
    out = {"input": work["input"], "lift_off": work["lift_off"], "kinetic": k1 - k0, "potential": v1 - v0,
           "dissipated": work["dissipated"]}
    out["residual"] = out["input"] + out["lift_off"] - out["kinetic"] - out["potential"] - out["dissipated"]
    return out


def _mount_coordinates(plant, x):
    """(mount, y = [e, z] (..., 1 + m), e (...,)) of each mount at the states x (..., ns)."""
    n, at = plant.n, 2 * plant.n
    for m in plant.mounts:
        size = m.state_form.b.size
        e = x[..., :n] @ m.a
        yield m, np.concatenate([e[..., None], x[..., at:at + size]], axis=-1), e
        at += size


# --- the model's contacts -------------------------------------------------------------------------

@dataclass(frozen=True)
class _Setup:
    """A model's plant at one parameter set, with what the results need: the output matrices,
    the static tyre loads and isolator deflections, and each contact's element."""

    plant: Plant
    outputs: tuple          # Signal (name, unit, description)
    maps: tuple             # Cq, Cv, Ca, Du, Dud
    inputs: tuple           # input names
    static_tyres: np.ndarray
    static_isolators: np.ndarray
    elements: tuple         # per contact: (kind, name, axis or side, sign)
    isolators: tuple        # (index, name, angle)
    frame_rotation: int | None
    dofs: tuple
    dof_units: tuple
    mount_columns: np.ndarray = None   # (n_out, r): the outputs each mount's force moves (analysis.mounts.mount_axes)
    mount_approximations: tuple = ()   # (axis name, MaxwellApproximation) of each mount without a state form
    top_hz: float = 0.0                # the highest undamped frequency of the plant, Hz


@dataclass(frozen=True)
class _SetupPlan:
    """What :func:`_setup` forms alike at every parameter set of a model and its contacts: the
    outputs, the inputs, each contact's output row with its law and element, the frame's
    rotation, the isolators' names (:func:`_setup_plan`)."""

    signals: tuple
    inputs: tuple
    snubbers: tuple         # (name, row, sign, offset, pens, forces, damping, element)
    bump_stops: tuple       # the same
    tyres: tuple            # (wheel, row, input column)
    rotation: int | None
    isolators: tuple        # (index, name, index of its angle in the parameters or None)
    dofs: tuple
    dof_units: tuple


def _setup_plan(model, spec: ContactSpec) -> _SetupPlan:
    """The :class:`_SetupPlan` of ``model`` with the contacts ``spec`` (refusing a snubber on an
    isolator the model does not have)."""
    signals = tuple(model.outputs)
    names = [sig.name for sig in signals]
    inputs = tuple(sig.name for sig in model.inputs)
    n_iso = model.topology.n_isolators
    iso_names = tuple(model.config.isolator_names) or tuple(f"iso{i}" for i in range(1, n_iso + 1))
    snubbers = []
    for sn in spec.snubbers:
        if not 1 <= sn.index <= n_iso:
            raise InputError(f"a snubber on isolator {sn.index}: the model has {n_iso} isolators")
        pens, forces = (_frozen(x) for x in sn.law.points())
        for sign, offset, side in ((1.0, sn.upper, "+"), (-1.0, sn.lower, "-")):
            snubbers.append((f"snubber {sn.isolator} {sn.axis}{side}", names.index(f"iso{sn.index}_d{sn.axis}"),
                             sign, offset, pens, forces, sn.law.damping, ("snubber", sn.index, sn.axis, sign)))
    bump_stops = []
    for bs in spec.bump_stops:
        sign, offset = (1.0, bs.travel) if bs.side == "compression" else (-1.0, -bs.travel)
        pens, forces = (_frozen(x) for x in bs.law.points())
        bump_stops.append((f"bump stop {bs.wheel} {bs.side}", names.index(f"susp_{bs.wheel}"), sign, offset, pens,
                           forces, bs.law.damping, ("bump_stop", bs.wheel, bs.side, sign)))
    tyres = tuple((wheel, names.index(f"tyre_{wheel}"), inputs.index(f"road_{wheel}"))
                  for wheel in ("front", "rear")) if spec.tyre_lift_off else ()
    frame = model.topology.mechanism.body(FRAME)
    rotation = next((model.dofs.index(d.name) for d in frame.dofs if d.motion == "rotation"), None)
    par = {name: j for j, name in enumerate(model.parameter_names)}
    isolators = tuple((i, iso_names[i - 1], par.get(f"iso{i}_angle")) for i in range(1, n_iso + 1))
    return _SetupPlan(signals, inputs, tuple(snubbers), tuple(bump_stops), tyres, rotation, isolators,
                      tuple(model.dofs), tuple(model.dof_units))


def _frozen(x) -> np.ndarray:
    """``x`` as a read-only float array, for arrays that many sets share."""
    x = np.array(x, float)
    x.setflags(write=False)
    return x


def _maps_refused(plan: _SetupPlan, maps, batched=False):
    """Why the output maps (Cq, Cv, Ca, Du, Dud, with a set axis first where ``batched``) cannot
    carry the contacts of ``plan``, or None: a snubbed deflection must read the displacements
    alone, a tyre's load must be a spring and damper on its road input. Checks every set of a
    batch at once; the message names the first contact some set cannot carry (a set's own check
    says which set, as :func:`_setup` runs it)."""
    Cq, Cv, Ca, Du, Dud = (np.asarray(x)[None] if not batched else np.asarray(x) for x in maps)
    for _, row, *_, element in plan.snubbers:
        if Cv[:, row].any() or Ca[:, row].any() or Du[:, row].any() or Dud[:, row].any():
            return f"isolator {element[1]}'s deflection is not a map of the displacements alone"
    for wheel, row, j in plan.tyres:
        kt, ct = Du[:, row, j], Dud[:, row, j]
        a = Cq[:, row] / np.where(kt > 0, kt, 1.0)[:, None]
        ok = (kt > 0) & np.all(np.abs(Cv[:, row] - ct[:, None] * a)
                               <= 1e-12 * (np.abs(ct)[:, None] + np.abs(ct[:, None] * a)), axis=-1)
        if not ok.all():
            return f"the {wheel} tyre's load is not a spring and damper on the road input"
    return None


@dataclass(frozen=True)
class _ContactArrays:
    """The contacts of a :class:`_SetupPlan` at B parameter sets, side by side, as
    :attr:`Plant.rows` and :attr:`Plant.laws` hold them (the set first): a (B, k, n), b (B, k, m),
    sign, offset, damping (B, k), segments (k,), pens, forces (B, k, s + 1) padded with NaN."""

    names: tuple
    elements: tuple
    baseline: np.ndarray
    a: np.ndarray
    b: np.ndarray
    sign: np.ndarray
    offset: np.ndarray
    damping: np.ndarray
    segments: np.ndarray
    pens: np.ndarray
    forces: np.ndarray


def _contact_arrays(plan: _SetupPlan, Cq, Du, Dud, tyre_load) -> _ContactArrays:
    """The contacts of ``plan`` at B sets from their output maps Cq (B, n_out, n), Du, Dud
    (B, n_out, m) and static tyre loads (B, 2): the snubbers and bump stops on their output rows,
    then each tyre, a spring (its rate from the map) and damper on the road that pushes only,
    offset by its static load."""
    fixed = plan.snubbers + plan.bump_stops
    B, n, m = Cq.shape[0], Cq.shape[2], len(plan.inputs)
    k = len(fixed) + len(plan.tyres)
    width = max([len(c[4]) for c in fixed] + [2])          # a segment at least, contacts or none
    a, b = np.zeros((B, k, n)), np.zeros((B, k, m))
    sign, offset, damping = np.ones((B, k)), np.zeros((B, k)), np.zeros((B, k))
    pens, forces = np.full((B, k, width), np.nan), np.full((B, k, width), np.nan)
    for c, (_, row, sign_c, offset_c, pens_c, forces_c, damping_c, _) in enumerate(fixed):
        a[:, c], sign[:, c], offset[:, c], damping[:, c] = Cq[:, row], sign_c, offset_c, damping_c
        pens[:, c, :len(pens_c)], forces[:, c, :len(forces_c)] = pens_c, forces_c
    for t, (wheel, row, j) in enumerate(plan.tyres):
        c, kt = len(fixed) + t, Du[:, row, j]
        with np.errstate(all="ignore"):                  # (a set without its tyre's rate is refused before)
            a[:, c], offset[:, c] = Cq[:, row] / kt[:, None], -tyre_load[:, t] / kt
        b[:, c, j], damping[:, c] = 1.0, Dud[:, row, j]
        pens[:, c, :2], forces[:, c, 0], forces[:, c, 1] = (0.0, 1.0), 0.0, kt
    segments = np.array([len(c[4]) - 1 for c in fixed] + [1] * len(plan.tyres), int)
    names = tuple(c[0] for c in fixed) + tuple(f"tyre {wheel}" for wheel, _, _ in plan.tyres)
    elements = tuple(c[7] for c in fixed) + tuple(("tyre", wheel, None, 1.0) for wheel, _, _ in plan.tyres)
    baseline = np.array([False] * len(fixed) + [True] * len(plan.tyres))
    return _ContactArrays(names, elements, baseline, a, b, sign, offset, damping, segments, pens, forces)


def _setup(model, p, spec: ContactSpec, mats=None, batch=None, plan=None) -> _Setup:
    """The plant and what the results need at the checked parameter vector ``p`` (``mats``: its
    :func:`isoride.analysis.transfer.signal_matrices`, computed when not given; ``batch``: its
    static state and highest frequency from :func:`_batch_statics`, where made for many sets;
    ``plan``: the model's :func:`_setup_plan`, with its maps checked by :func:`_maps_refused` for
    the whole batch, where made for many sets)."""
    from .static import equilibrium
    from .transfer import signal_matrices

    mats = signal_matrices(model, p) if mats is None else mats
    M, C, K, Bk, Bc, Cq, Cv, Ca, Du, Dud = mats
    if plan is None:
        plan = _setup_plan(model, spec)
        why = _maps_refused(plan, (Cq, Cv, Ca, Du, Dud))
        if why:
            raise InputError(why)
    st = equilibrium(model, p, mats) if batch is None else batch[0]
    for k, (wheel, _, _) in enumerate(plan.tyres):
        if not st.tyre_load[k] > 0:
            raise InputError(f"the {wheel} tyre carries no static load ({st.tyre_load[k]:g} N): the bike "
                             "does not stand on it")
    ca = _contact_arrays(plan, Cq[None], Du[None], Dud[None], np.asarray(st.tyre_load, float)[None])
    contacts = [Contact(name, ca.a[0, c], ca.b[0, c], ca.sign[0, c], ca.offset[0, c],
                        ca.pens[0, c, :ca.segments[c] + 1], ca.forces[0, c, :ca.segments[c] + 1], ca.damping[0, c],
                        bool(ca.baseline[c])) for c, name in enumerate(ca.names)]
    elements = ca.elements
    isolators = tuple((i, name, 0.0 if at is None else float(p[at])) for i, name, at in plan.isolators)
    from .mounts import mount_axes

    axes, columns = mount_axes(model, p, Cq)
    plant = Plant(M, C, K, Bk, Bc, tuple(contacts), axes)
    return _Setup(plant, plan.signals, (Cq, Cv, Ca, Du, Dud), plan.inputs, st.tyre_load, st.isolator_deflection,
                  tuple(elements), isolators, plan.rotation, plan.dofs, plan.dof_units, columns,
                  top_hz=_highest_hz(plant) if batch is None else batch[1])


@dataclass(frozen=True)
class _Statics:
    tyre_load: np.ndarray
    isolator_deflection: np.ndarray


def _batch_statics(model, mats) -> list:
    """Per set of the batch ``mats`` (:func:`isoride.analysis.transfer.signal_matrices` of many
    sets): (its static tyre loads and isolator deflections under gravity, its highest undamped
    frequency, Hz), as :func:`_setup` forms them one by one; None for a set where that is not
    finite (its own set-up then says why)."""
    from .static import gravity_load, unit_lift

    M, C, K, Bk, Bc, Cq, Cv, Ca, Du, Dud = mats
    names = [s.name for s in model.outputs]
    tyres = [names.index("tyre_front"), names.index("tyre_rear")]
    iso = [names.index(f"iso{i}_d{a}") for i in range(1, model.topology.n_isolators + 1) for a in "xy"]
    try:
        with np.errstate(all="ignore"):
            q = np.linalg.solve(K, gravity_load(M, unit_lift(model))[..., None])[..., 0]
            values = np.einsum("bij,bj->bi", Cq, q)
            lam = np.linalg.eigvals(np.linalg.solve(M, K)).real
    except np.linalg.LinAlgError:
        return [None] * M.shape[0]
    top = np.sqrt(np.maximum(lam.max(axis=-1), 0.0)) / (2 * np.pi)
    ok = np.all(np.isfinite(q), axis=-1) & np.all(np.isfinite(values), axis=-1) & np.isfinite(top)
    return [(_Statics(values[b, tyres], values[b, iso].reshape(-1, 2)), float(top[b])) if ok[b] else None
            for b in range(M.shape[0])]


def _context(model, p, inputs) -> _Context:
    wheelbase = float(p[model.parameter_names.index("p")])
    raw = getattr(model.config, "raw", None) or {}
    if "engine" not in raw:
        return _Context(wheelbase, inputs)
    from .engine import shaking_orders

    spec = model.engine
    return _Context(wheelbase, inputs, shaking_orders(spec), spec.idle_rpm)


def _highest_hz(plant) -> float:
    lam = np.linalg.eigvals(np.linalg.solve(plant.M, plant.K)).real
    return float(np.sqrt(max(lam.max(), 0.0)) / (2 * np.pi))


@functools.lru_cache(maxsize=8)
def _times(duration, steps, breakpoints):
    """``steps`` uniform steps from 0 to ``duration``, and the inputs' kinks (a tuple): read only,
    shared by the sets that have them."""
    grid = np.linspace(0.0, duration, steps + 1)
    dt = duration / steps
    kinks = np.sort(np.array([b for b in breakpoints if 0 < b < duration], float))
    if kinks.size:
        kinks = kinks[np.concatenate([[True], np.diff(kinks) > 1e-9 * dt])]
        near = np.abs(grid[:, None] - kinks[None, :]).min(axis=1) <= 1e-9 * dt
        grid = np.union1d(grid[~near | (grid == 0)], kinks)
    grid.setflags(write=False)
    return grid


@dataclass(frozen=True)
class ContactEvent:
    """A change of contact state: ``what`` is "contact", "release", "lift-off", "landing",
    "stiffer" or "softer" (a force table's next or previous segment)."""

    t: float
    element: str
    what: str


@dataclass(frozen=True)
class MountEnvelope:
    """One mount's deflection along its own axes (from the ride position, m): the least and
    largest of each axis, the largest in any direction, the snubber clearance of each axis
    ((negative, positive), None without one) and the static deflection under gravity."""

    name: str
    index: int
    minimum: tuple
    maximum: tuple
    largest: float
    clearance: tuple
    static: tuple

    def to_dict(self) -> dict:
        return {"name": self.name, "isolator": f"iso{self.index}", "min": list(self.minimum), "max": list(self.maximum),
                "largest": self.largest, "clearance": [None if c is None else list(c) for c in self.clearance],
                "static": list(self.static)}


@dataclass(frozen=True, eq=False)
class EventResult:
    """Every named output against time under a load case, with the contacts' events.

    ``outputs`` maps each name to its history (N,): the model's linear outputs evaluated on the
    nonlinear motion (accelerations with the contact forces; ``tyre_front``/``tyre_rear`` the
    tyres' actual dynamic loads where lift-off is on), and the contacts' own:
    ``iso<i>_snubber_x``/``_y`` (the snubber's force on the frame along the isolator's axis),
    ``iso<i>_total_fx``/``_fy`` and ``frame_total_fx``/``_fy``/``_m`` (isolators and snubbers),
    ``bump_stop_front``/``_rear`` (positive in compression) and ``tyre_front_load``/``_rear_load``
    (the total load, ground on tyre).
    """

    model: str
    case: str
    t: np.ndarray
    names: tuple
    units: tuple
    values: np.ndarray           # (N, n_outputs)
    dofs: tuple
    dof_units: tuple
    displacement: np.ndarray     # (N, n_dof): from the static equilibrium under gravity
    velocity: np.ndarray
    acceleration: np.ndarray
    input_names: tuple
    inputs: np.ndarray           # (N, 5)
    envelope: tuple              # MountEnvelope per isolator
    peak_forces: dict
    events: tuple                # ContactEvent
    energy: dict
    dt: float
    contacts: tuple = ()         # the contacts' names
    mount_approximations: tuple = ()   # (axis name, MaxwellApproximation) of each fractional or table mount

    @property
    def outputs(self):
        return MappingProxyType({n: self.values[:, i] for i, n in enumerate(self.names)})

    def output(self, name) -> np.ndarray:
        if name not in self.names:
            raise InputError(f"unknown output {name!r}; the event's outputs: {', '.join(self.names)}")
        return self.values[:, self.names.index(name)]

    @property
    def largest_deflection(self) -> float:
        """The largest deflection of any mount in any direction, m."""
        return max((e.largest for e in self.envelope), default=0.0)

    def to_dict(self) -> dict:
        return {"model": self.model, "case": self.case, "t": self.t,
                "outputs": {n: self.values[:, i] for i, n in enumerate(self.names)},
                "inputs": {n: self.inputs[:, i] for i, n in enumerate(self.input_names)},
                "envelope": [e.to_dict() for e in self.envelope], "peak_forces": self.peak_forces,
                "events": [{"t": e.t, "element": e.element, "what": e.what} for e in self.events],
                "energy": self.energy, "dt": self.dt,
                "units": {"t": "s", "outputs": dict(zip(self.names, self.units)),
                          "inputs": dict(zip(self.input_names, ("m", "m", "N", "N", "N*m"))),
                          "envelope": {"min": "m", "max": "m", "largest": "m", "clearance": "m", "static": "m"},
                          "peak_forces": _peak_units(self.peak_forces), "events": {"t": "s"},
                          "energy": "J", "dt": "s"}}

    def csv_rows(self):
        from ..core.units import column

        units = ("m", "m", "N", "N", "N*m")
        header = [column("t", "s"), *(column(n, u) for n, u in zip(self.input_names, units)),
                  *(column(n, u) for n, u in zip(self.names, self.units))]
        return header, ([t, *u, *y] for t, u, y in zip(self.t, self.inputs, self.values))

    def table(self) -> str:
        lines = [f"{self.case} on {self.model}: 0 to {self.t[-1]:.4g} s ({self.t.size} samples, dt "
                 f"{self.dt * 1e3:.3g} ms), {len(self.events)} contact changes"]
        if self.envelope:
            lines.append("  mount deflection from the ride position (mm): min, max per own axis [clearance]; "
                         "largest in any direction; peak force through the mount")
        for e in self.envelope:
            axes = []
            for k, axis in enumerate("xy"):
                gap = e.clearance[k]
                clear = f" [{gap[0] * 1e3:g}, {gap[1] * 1e3:g}]" if gap is not None else ""
                axes.append(f"{axis} {e.minimum[k] * 1e3:8.3f} {e.maximum[k] * 1e3:8.3f}{clear}")
            lines.append(f"  {e.name:<10} {';  '.join(axes)};  largest {e.largest * 1e3:.3f} mm;  "
                         f"{self.peak_forces['mounts'][e.name]:.4g} N")
        lines += [f"  mount {name}: {fit.describe()}" for name, fit in self.mount_approximations]
        for what, label in (("snubbers", "snubber"), ("bump_stops", "bump stop")):
            for name, f in self.peak_forces.get(what, {}).items():
                lines.append(f"  {label} {name}: peak {f:.4g} N")
        frame = self.peak_forces.get("frame")
        if frame:
            lines.append(f"  frame: peak force {frame['force']:.4g} N, peak moment {frame['moment']:.4g} N*m")
        for wheel, tyre in self.peak_forces.get("tyres", {}).items():
            lines.append(f"  tyre {wheel}: load {tyre['min']:.4g} N to {tyre['max']:.4g} N, "
                         f"in the air {tyre['airborne'] * 1e3:.4g} ms")
        e = self.energy
        scale = max(abs(e["input"]) + abs(e["lift_off"]), 1e-300)
        lines.append(f"  energy: input {e['input']:.5g} J, lift-off {e['lift_off']:.5g} J = "
                     f"kinetic {e['kinetic']:.5g} J "
                     f"+ potential {e['potential']:.5g} J + dissipated {e['dissipated']:.5g} J "
                     f"(balance to {abs(e['residual']) / scale:.1e})")
        return "\n".join(lines)

    def plot(self, ax=None, outputs=None):
        """Each mount's deflection along its own axes (mm) against time with its clearances
        (dashed), one Axes per mount; or the ``outputs`` named, one Axes per output. One Axes
        given draws every curve on it, labelled with name and unit. Returns the figure."""
        from ..present.plots import _axes

        if outputs is None:
            groups = [(e.name, [(f"iso{e.index}_d{a}", e.clearance[k]) for k, a in enumerate("xy")])
                      for e in self.envelope]
            if not groups:
                raise InputError("this model has no isolators: name the outputs to plot")
        else:
            names = [outputs] if isinstance(outputs, str) else list(outputs)
            for n in names:
                self.output(n)
            groups = [(n, [(n, None)]) for n in names]
        fig, axes, one_row = _axes(ax, len(groups), 1, per="mount" if outputs is None else "output",
                                   sharex=True, figsize=(7.5, 2.4 * len(groups) + 0.8))
        rows = [axes[0]] * len(groups) if one_row else list(axes)
        for row, (title, curves) in zip(rows, groups):
            a = row[0]
            for name, gap in curves:
                unit = self.units[self.names.index(name)]
                k, shown = (1e3, "mm") if unit == "m" else (1.0, unit)
                line, = a.plot(self.t, k * self.output(name), lw=1.0, label=f"{name} [{shown}]")
                for g in gap or ():
                    a.axhline(k * g, ls="--", lw=0.8, color=line.get_color())
            if not one_row:
                a.set_title(f"mount {title}: deflection, clearances dashed" if outputs is None else title, fontsize=10)
                a.set_ylabel(f"deflection [{shown}]" if outputs is None else f"{title} [{shown}]")
            a.legend(fontsize=8, loc="best")
        rows[-1][0].set_xlabel("t [s]")
        return fig


def _peak_units(peaks) -> dict:
    return {"mounts": "N", "snubbers": "N", "bump_stops": "N", "frame": {"force": "N", "moment": "N*m"},
            "tyres": {wheel: {"min": "N", "max": "N", "airborne": "s"} for wheel in peaks.get("tyres", {})}}


def _event_words(element, old, new):
    kind = element[0]
    if (old >= 0) != (new >= 0):
        if kind == "tyre":
            return "landing" if new >= 0 else "lift-off"
        return "contact" if new >= 0 else "release"
    return "stiffer" if new > old else "softer"


def event(model, case, params=None, duration=None, dt=None, contacts=None) -> EventResult:
    """The response to a load case with the config's snubbers, bump stops and tyre lift-off.

    Parameters
    ----------
    model : Model
    case : LoadCase, str or list
        A load case (:class:`Bump`, :class:`Pothole`, :class:`RoadProfile`, :class:`Launch`,
        :class:`Reversal`, :class:`RunDown`, :class:`RunUp`, :class:`Combined`), the name of one
        in the config's ``[load_cases]``, or a list of those (combined: their inputs add).
    params : array_like, shape (P,), optional
        One parameter vector, SI; default: the config's.
    duration : float, optional
        Seconds from rest; default: until the inputs stop changing, and :data:`SETTLE` more.
    dt : float, optional
        Largest sample interval, s (the samples are uniform to ``duration``); default: a tenth
        of the highest mode's period or a fiftieth of the input's shortest time scale, whichever
        is less, and at most 1 ms. Each contact change and each kink of the inputs adds a sample.
    contacts : ContactSpec, optional
        The nonlinear elements (:func:`isoride.core.contacts.parse_contacts`); default: the config's.

    Returns
    -------
    EventResult
    """
    lc = load_case(model, case)
    p = model.check_params(params)
    if p.ndim != 1:
        raise InputError("event() takes one parameter vector (P,); loop over a batch (see excursions())")
    spec = contacts_of(model.config) if contacts is None else contacts
    if not isinstance(spec, ContactSpec):
        raise InputError(f"contacts must be a ContactSpec (isoride.core.contacts.parse_contacts) or None, got {spec!r}")
    return _event(model, lc, p, spec, duration, dt)


@dataclass(frozen=True)
class _Run:
    """One parameter set's load case, ready to integrate: its setup, the sample times (uniform
    steps of dt, and the inputs' kinks), the inputs and the start."""

    setup: _Setup
    times: np.ndarray
    dt: float
    signals: object          # t -> (u, u')
    x0: np.ndarray
    state0: tuple
    inputs_key: tuple = ()   # ((load case, inputs, engine) or None, wheelbase, duration, steps, kinks): equal
                             # for runs of one grid and inputs, which one fit serves


def _snubbed(model, spec):
    """The contacts ``spec`` as the model takes them: the rigid-mount twin has no mounts to snub."""
    return spec if model.topology.isolated else dataclasses.replace(spec, snubbers=())


def _prepared(model, lc, p, spec, duration=None, dt=None, mats=None, base=None, setup=None, memo=None) -> _Run:
    """One set's run; ``base``: a :func:`_context` of the model at another set (its wheelbase
    replaced); ``setup``: the set's :func:`_setup`, where already made; ``memo``: a dict that keeps
    the static start of each plant and preload for other load cases."""
    setup = _setup(model, p, _snubbed(model, spec), mats) if setup is None else setup
    ctx = _context(model, p, setup.inputs) if base is None else \
        dataclasses.replace(base, wheelbase=float(p[model.parameter_names.index("p")]))
    plant = setup.plant
    duration, scale, kinks = _timing(lc, ctx, duration)
    steps, dt = _grid_steps(duration, setup.top_hz, scale, dt)
    if not all(m.state_form is not None for m in plant.mounts):     # fractional, table: their Maxwell fits
        setup = _with_state_forms(setup, (1 / duration, 0.5 / dt))
        plant = setup.plant
    check_allocation(8.0 * steps * (len(setup.outputs) + 4 * plant.n + 12), f"the event ({steps} samples)")
    times = _times(float(duration), steps, kinks)
    case = _case_key(lc, ctx)
    if memo is None or lc.running(ctx):
        x0, state0 = _initial(plant, lc, ctx)
    else:                                   # at rest: the static state under the preload, per plant
        start = _signals_at(lc, ctx, case, 0.0, memo)     # the contacts' states at the start read them
        key = ("initial", id(plant), np.asarray(lc.preload(ctx), float).tobytes(), start[0].tobytes(),
               start[1].tobytes())
        if key not in memo:
            memo[key] = (_initial(plant, lc, ctx, memo, start), plant)
        x0, state0 = memo[key][0]
    return _Run(setup, times, dt, lambda t: lc.signals(t, ctx), x0, state0,
                (case, ctx.wheelbase, float(duration), steps, kinks))


def _timing(lc, ctx, duration=None) -> tuple:
    """(duration (the case's end and SETTLE, unless given), the inputs' shortest time scale, their
    kinks) of load case ``lc`` at ``ctx``: what a set's grid takes from the case."""
    duration = lc.end(ctx) + SETTLE if duration is None else check_number(duration, "duration", 1e-6, 3600.0, "s")
    return duration, lc.time_scale(ctx), tuple(float(b) for b in lc.breakpoints(ctx))


def _grid_steps(duration, top_hz, time_scale, dt=None) -> tuple:
    """(steps, dt) of a set's sample grid over ``duration``: ``dt`` given, or by default a tenth of
    the period of its highest mode ``top_hz`` or a fiftieth of the inputs' ``time_scale`` where less,
    at most 1 ms, the step count on the ladder (:func:`_on_ladder`)."""
    default_dt = dt is None
    if dt is None:
        dt = min(0.1 / top_hz if top_hz > 0 else 1e-3, time_scale / 50, 1e-3)
    else:
        dt = check_number(dt, "dt", 1e-7, 1.0, "s")
    wanted = duration / dt
    steps = max(int(math.ceil(wanted - 1e-9)), 1) if wanted <= MAX_SAMPLES else MAX_SAMPLES + 1
    if default_dt:                                                 # uniform, at most dt apart
        steps = _on_ladder(steps)
    if steps > MAX_SAMPLES:
        raise InputError(f"{max(wanted, steps):.3g} samples of {dt:g} s over {duration:g} s: more than "
                         f"{MAX_SAMPLES}; give a larger dt or a shorter duration")
    return steps, duration / steps


def _case_key(lc, ctx):
    """A load case of numbers on the model's inputs and engine, whose fits may serve later calls
    too, as a key: (case, inputs, engine, idle speed); None for a case with a road profile (a
    profile's arrays are not in its equality)."""
    if any(isinstance(part, RoadProfile) for part in lc.parts()):
        return None
    engine = None if ctx.engine_orders is None else tuple(np.asarray(a).tobytes() for a in ctx.engine_orders)
    return (lc, ctx.inputs, engine, ctx.idle_rpm)


def _signals_at(lc, ctx, case, t, memo):
    """The case's inputs (u, u') at the one instant ``t`` (each (1, m)), kept in ``memo`` for the sets
    of one wheelbase where the case is one of numbers (``case`` not None)."""
    if case is None:
        return lc.signals(np.array([t]), ctx)
    key = ("signals at", case, ctx.wheelbase, float(t))
    if key not in memo:
        memo[key] = lc.signals(np.array([t]), ctx)
    return memo[key]


LADDER = 32       # step counts per octave of the default grid


def _on_ladder(steps: int) -> int:
    """``steps`` rounded up to the next of LADDER counts per octave (at most 1/LADDER more), so that
    parameter sets whose highest modes lie close share one sample grid, and the fit of its inputs."""
    unit = 1 << max(steps.bit_length() - LADDER.bit_length(), 0)
    return -(-steps // unit) * unit


def _event(model, lc, p, spec, duration=None, dt=None, energy=True) -> EventResult:
    run = _prepared(model, lc, p, spec, duration, dt)
    traj = integrate(run.setup.plant, run.signals, run.times, run.x0, run.state0, energy=energy)
    return _result(model, run.setup, lc, traj, run.dt)


def _with_state_forms(setup, band_hz):
    """The setup with each mount without a state form replaced by its Maxwell approximation over
    ``band_hz`` (as :func:`isoride.analysis.timeresp.time_response` does)."""
    from .mounts import with_state_forms

    axes, notes = with_state_forms(setup.plant.mounts, band_hz)
    return dataclasses.replace(setup, plant=dataclasses.replace(setup.plant, mounts=axes),
                               mount_approximations=notes)


def _result(model, setup, lc, traj, dt) -> EventResult:
    plant = setup.plant
    n = plant.n
    q, qd = traj.x[:, :n], traj.x[:, n:2 * n]
    u, ud = traj.u, traj.ud
    qdd = np.empty_like(q)
    keys, which = np.unique(traj.states.reshape(q.shape[0], -1), axis=0, return_inverse=True)
    for j, key in enumerate(keys):
        rows = which.ravel() == j
        mode = _Mode(plant, tuple(int(s) for s in key))
        rhs = u[rows] @ mode.Bk.T + ud[rows] @ mode.Bc.T + mode.f0 - q[rows] @ mode.K.T - qd[rows] @ mode.C.T
        qdd[rows] = rhs @ mode.Minv.T
    Cq, Cv, Ca, Du, Dud = setup.maps
    Y = q @ Cq.T + qd @ Cv.T + u @ Du.T + ud @ Dud.T
    if plant.mounts:          # each mount's force beyond its axis' k e + c e': on the DOFs and the outputs
        extra_force = plant.mount_forces(traj.x)                                   # (N, r)
        axes_a = np.array([m.a for m in plant.mounts])                             # (r, n)
        qdd -= (extra_force @ axes_a) @ np.linalg.inv(plant.M).T
        Y += extra_force @ setup.mount_columns.T
    Y += qdd @ Ca.T
    names = [s.name for s in setup.outputs]
    units = [s.unit for s in setup.outputs]
    N = traj.t.size
    force = np.zeros((N, len(plant.contacts)))
    if plant.contacts:
        pen, pend = _gap(plant, q, qd, u, ud)
        for ci, c in enumerate(plant.contacts):
            s = c.spring(pen[:, ci]) + c.damping * pend[:, ci]
            force[:, ci] = np.where(traj.states[:, ci] >= 0, np.maximum(s, 0.0), 0.0)
    extra, extra_units = {}, {}
    iso_dirs = {}
    for i, name, angle in setup.isolators:
        iso_dirs[i] = {"x": np.array([math.cos(angle), math.sin(angle)]),       # own axes in the frame's
                       "y": np.array([-math.sin(angle), math.cos(angle)])}
        for axis in "xy":
            extra[f"iso{i}_snubber_{axis}"] = np.zeros(N)
    frame_m_extra = np.zeros(N)
    for ci, el in enumerate(setup.elements):
        if el[0] == "snubber":
            _, i, axis, sign = el
            extra[f"iso{i}_snubber_{axis}"] += sign * force[:, ci]
            if setup.frame_rotation is not None:
                frame_m_extra -= sign * force[:, ci] * plant.contacts[ci].a[setup.frame_rotation]
    frame = np.zeros((N, 2))
    for i, name, angle in setup.isolators:
        snub = (extra[f"iso{i}_snubber_x"][:, None] * iso_dirs[i]["x"]
                + extra[f"iso{i}_snubber_y"][:, None] * iso_dirs[i]["y"])
        total = np.stack([Y[:, names.index(f"iso{i}_fx")], Y[:, names.index(f"iso{i}_fy")]], -1) + snub
        extra[f"iso{i}_total_fx"], extra[f"iso{i}_total_fy"] = total[:, 0], total[:, 1]
        frame += snub
    if "frame_fx" in names:
        extra["frame_total_fx"] = Y[:, names.index("frame_fx")] + frame[:, 0]
        extra["frame_total_fy"] = Y[:, names.index("frame_fy")] + frame[:, 1]
        extra["frame_total_m"] = Y[:, names.index("frame_m")] + frame_m_extra
    for wheel in ("front", "rear"):
        extra[f"bump_stop_{wheel}"] = np.zeros(N)
    for ci, el in enumerate(setup.elements):
        if el[0] == "bump_stop":
            extra[f"bump_stop_{el[1]}"] += el[3] * force[:, ci]
    for k, wheel in enumerate(("front", "rear")):
        row = names.index(f"tyre_{wheel}")
        ci = next((ci for ci, el in enumerate(setup.elements) if el[:2] == ("tyre", wheel)), None)
        if ci is not None:
            Y[:, row] = force[:, ci] - setup.static_tyres[k]
        extra[f"tyre_{wheel}_load"] = setup.static_tyres[k] + Y[:, row]
    for key in extra:
        extra_units[key] = "N*m" if key == "frame_total_m" else "N"
    all_names = (*names, *extra)
    values = np.concatenate([Y, np.stack(list(extra.values()), -1)], axis=1) if extra else Y
    all_units = (*units, *extra_units.values())
    col = {nm: k for k, nm in enumerate(all_names)}

    spec_gaps = {}
    for ci, el in enumerate(setup.elements):
        if el[0] == "snubber":
            gap = spec_gaps.setdefault((el[1], el[2]), [None, None])
            gap[0 if el[3] < 0 else 1] = plant.contacts[ci].offset
    envelope = []
    peaks = {"mounts": {}, "snubbers": {}, "bump_stops": {}, "tyres": {}}
    for i, name, angle in setup.isolators:
        d = np.stack([values[:, col[f"iso{i}_dx"]], values[:, col[f"iso{i}_dy"]]], -1)
        clearance = tuple(tuple(spec_gaps[(i, a)]) if (i, a) in spec_gaps else None for a in "xy")
        envelope.append(MountEnvelope(name, i, tuple(map(float, d.min(0))), tuple(map(float, d.max(0))),
                                      float(np.hypot(d[:, 0], d[:, 1]).max()), clearance,
                                      tuple(map(float, setup.static_isolators[i - 1]))))
        total = np.hypot(values[:, col[f"iso{i}_total_fx"]], values[:, col[f"iso{i}_total_fy"]])
        peaks["mounts"][name] = float(total.max())
    for ci, el in enumerate(setup.elements):
        label = plant.contacts[ci].name.split(" ", 1 if el[0] == "snubber" else 2)[-1]
        if el[0] == "snubber":
            peaks["snubbers"][label] = float(force[:, ci].max())
        elif el[0] == "bump_stop":
            peaks["bump_stops"][f"{el[1]} {el[2]}"] = float(force[:, ci].max())
    for k, wheel in enumerate(("front", "rear")):
        load = values[:, col[f"tyre_{wheel}_load"]]
        ci = next((ci for ci, el in enumerate(setup.elements) if el[:2] == ("tyre", wheel)), None)
        air = 0.0
        if ci is not None:
            off = traj.states[:, ci] < 0
            air = float(np.sum(np.diff(traj.t) * off[:-1]))
        peaks["tyres"][wheel] = {"min": float(load.min()), "max": float(load.max()), "airborne": air}
    if "frame_total_fx" in col:
        frame_force = np.hypot(values[:, col["frame_total_fx"]], values[:, col["frame_total_fy"]])
        peaks["frame"] = {"force": float(frame_force.max()),
                          "moment": float(np.abs(values[:, col["frame_total_m"]]).max())}
    events = tuple(ContactEvent(float(t), plant.contacts[ci].name, _event_words(setup.elements[ci], old, new))
                   for t, ci, old, new, _ in traj.events)
    return EventResult(model.name, lc.describe(), traj.t, all_names, all_units, values, setup.dofs, setup.dof_units,
                       q, qd, qdd, setup.inputs, u, tuple(envelope), peaks, events,
                       {k: float(v) for k, v in traj.energy.items()}, float(dt),
                       tuple(c.name for c in plant.contacts), setup.mount_approximations)


# --- many parameter sets at once ------------------------------------------------------------------

@dataclass(frozen=True)
class CasePeaks:
    """One parameter set's peaks over a load case: each isolator's deflection (its own axes) at
    its least and largest (n_iso, 2) and largest in any direction (n_iso,), and each snubber's
    largest force by its label ("<isolator> <axis><side>")."""

    isolators: tuple         # (index, name)
    least: np.ndarray
    largest_xy: np.ndarray
    largest: np.ndarray
    snubbers: dict


def _peaks_python(model, lc, P, spec, dt=None) -> list:
    out = []
    for p in P:
        r = _event(model, lc, p, spec, dt=dt, energy=False)
        out.append(CasePeaks(tuple((e.index, e.name) for e in r.envelope),
                              np.array([e.minimum for e in r.envelope]).reshape(-1, 2),
                              np.array([e.maximum for e in r.envelope]).reshape(-1, 2),
                              np.array([e.largest for e in r.envelope]), dict(r.peak_forces.get("snubbers", {}))))
    return out


def _tracked_rows(setup):
    """The isolators' deflections (their own axes) as rows on the state and the inputs:
    (Tx (R, ns), Tu, Tud (R, m)) in the order iso1 x, iso1 y, iso2 x ..., or None where a row
    reads the accelerations."""
    from ..kernels.system import mount_force_map

    plant, n = setup.plant, setup.plant.n
    rows = _isolator_rows(setup.outputs, setup.isolators)
    tracked = _tracked_maps(setup.maps, rows, plant.ns)
    if tracked is None:
        return None
    Tx, Tu, Tud = tracked
    if plant.mounts:
        Tx += setup.mount_columns[rows] @ mount_force_map(n, plant.mounts)
    return Tx, Tu, Tud


def _isolator_rows(signals, isolators) -> list:
    """The output rows of the isolators' deflections, iso1 x, iso1 y, iso2 x ..."""
    names = [sig.name for sig in signals]
    return [names.index(f"iso{i}_d{axis}") for i, _, _ in isolators for axis in "xy"]


def _tracked_maps(maps, rows, ns):
    """(Tx (..., R, ns), Tu, Tud (..., R, m)): the output ``rows`` of the maps (Cq, Cv, Ca, Du, Dud,
    any leading axes) as rows on the state (q, qd, the mounts' states left zero) and the inputs; None
    where one reads the accelerations."""
    Cq, Cv, Ca, Du, Dud = maps
    if np.any(Ca[..., rows, :]):
        return None
    n = Cq.shape[-1]
    Tx = np.zeros(Cq.shape[:-2] + (len(rows), ns))
    Tx[..., :n], Tx[..., n:2 * n] = Cq[..., rows, :], Cv[..., rows, :]
    return Tx, Du[..., rows, :], Dud[..., rows, :]


_FITS = {}            # the last few grids' fitted inputs, by their runs' inputs_key
_FITS_KEPT = 8
_FITS_BYTES = 64e6   # a fit larger than this is not kept


def _fitted(key, signals, times):
    """:func:`_grid_inputs` and which inputs are not zero throughout it ((m,) bool), kept across
    calls where ``key`` is an inputs_key naming its load case (the same case on the same grid:
    every generation of a study asks for it again)."""
    def fitted():
        fit = _grid_inputs(signals, times)
        used = np.zeros(fit[1].shape[-1], bool)
        for x in fit[1:]:
            used |= np.any(x != 0, axis=tuple(range(x.ndim - 1)))
        return fit, used

    if not (isinstance(key, tuple) and key and key[0] is not None):
        return fitted()
    fit = _FITS.get(key)
    if fit is None:
        fit = fitted()
        if sum(np.asarray(x).nbytes for x in fit[0]) <= _FITS_BYTES:
            while len(_FITS) >= _FITS_KEPT:
                _FITS.pop(next(iter(_FITS)), None)
            _FITS[key] = fit
    return fit


def _grid_inputs(signals, times):
    """The sample grid's steps as :func:`integrate` takes them: (nominal step, U, UD (N, 4, m)
    the inputs' cubic coefficients per step, us, uds (N + 1, m) the inputs at the samples)."""
    nominal = _nominal_step(times)
    U, UD = _fit(signals, times[:-1], _snapped(np.diff(times), nominal))
    us, uds = signals(times)
    return nominal, U, UD, us, uds


STRIDE = 64          # the most steps the C integrator takes as one block (csrc/isoride_events.c)
MODAL_COND = 1e8     # the most ill-conditioned eigenvectors a set's blocks are bounded with


def _modal_data(A, Bm, Tx, rows, n):
    """The rest states' modal data for the C integrator's blocks, for B sets at once from their
    state matrices A (B, ns, ns), force maps Bm (B, ns, n), tracked rows Tx (B, R, ns) and contact
    rows (B, k, n): (usable (B,) bool, cond, |l|, V^-1, |Tx V|, a V on q, a V on qd, X (B, 4, ns, n)
    the forced motion's maps X_k = -A^-(k+1) Bm). A set is usable where every mode decays and V is
    well enough conditioned for the blocks' bound."""
    lam, V = np.linalg.eig(A)
    usable = np.all(np.isfinite(lam), axis=-1) & np.all(lam.real < 0, axis=-1)
    eye = np.eye(A.shape[-1])
    V = np.where(usable[:, None, None], V, eye)                       # the others' data are not read
    try:                                            # cond_F = |V|_F |V^-1|_F >= cond_2, without an SVD
        Vinv = np.linalg.inv(V)
        cond = np.linalg.norm(V, axis=(-2, -1)) * np.linalg.norm(Vinv, axis=(-2, -1))
    except np.linalg.LinAlgError:                   # an exactly singular V among them
        Vinv, cond = None, np.linalg.cond(V)
    usable &= np.isfinite(cond) & (cond < MODAL_COND)
    V = np.where(usable[:, None, None], V, eye)
    Vinv = np.linalg.inv(V) if Vinv is None else np.where(usable[:, None, None], Vinv, eye)
    A_safe = np.where(usable[:, None, None], A, -eye)
    X = [-np.linalg.solve(A_safe, Bm)]
    for _ in range(3):
        X.append(np.linalg.solve(A_safe, X[-1]))
    return (usable, np.where(usable, cond, 1.0), np.abs(lam), Vinv, np.abs(Tx @ V), rows @ V[:, :n],
            rows @ V[:, n:2 * n], np.stack(X, axis=1))


def batch_peaks(plants, signals, times, x0, state0, tracked, pairs, threads=1, inputs_keys=None, stride=None,
                memo=None, held=None):
    """Integrate many plants (one size of state, the same contacts by kind) at once in C:
    ``signals``, ``times``, ``x0``, ``state0`` as :func:`integrate` takes them, one per plant;
    ``tracked`` per plant (Tx (R, ns), Tu, Tud (R, m)): the outputs y = Tx x + Tu u + Tud u'
    whose least and largest values (and the largest magnitude of each of ``pairs`` (P, 2) of
    them) are wanted; ``inputs_keys`` per plant, optional: plants of one key have the same grid
    and inputs, fitted once and passed once (a key whose first item is not None, as a run's
    ``inputs_key`` names its load case, model inputs and engine, may serve later calls too);
    ``stride``: the most steps taken as one block where the inputs are
    polynomial (one cubic carried on: constant, a ramp), the contacts at rest (or as ``held`` says)
    and no change or peak can fall inside (1: none; default :data:`STRIDE`); ``memo``: a dict that
    keeps the blocks' modal data of these very plants for another call; ``held`` per plant, optional:
    another contact state (a tuple, or None) whose modal data the blocks get too, as a state the load
    case holds at its end. Returns :class:`isoride.kernels.eventkernel.EventPeaks`."""
    first = plants[0]
    ns, k = first.ns, len(first.contacts)
    if any(plant.ns != ns or len(plant.contacts) != k for plant in plants):
        raise InputError("batch_peaks takes plants of one state size and one number of contacts")
    memo_id = tuple(id(p) for p in plants)              # the memo keeps the plants, so their ids hold
    key = ("plants", memo_id)
    if memo is None or key not in memo:
        fields = _plant_fields(plants)
        if memo is not None:
            memo[key] = (fields, plants)
    else:
        fields = memo[key][0]
    n = first.n
    x0 = [np.zeros(ns) if x is None else np.asarray(x, float) for x in x0]
    starts = []
    for j, plant in enumerate(plants):
        if state0[j] is None:
            u, ud = signals[j](np.asarray(times[j], float)[:1])
            starts.append(_states_at(plant, x0[j][:n], x0[j][n:2 * n], u[0], ud[0]))
        else:
            starts.append(state0[j])
    Tx, Tu, Tud = (np.array([t[i] for t in tracked]) for i in range(3))
    return _batch_run(fields, signals, times, np.array(x0), np.array(starts, int).reshape(len(plants), k),
                      (Tx, Tu, Tud), pairs, threads, inputs_keys, stride, memo, (memo_id, plants), held,
                      tuple(c.name for c in first.contacts))


def _rest_matrices(Minv, K, C):
    """The rest state's state matrices A (B, 2n, 2n) and force maps Bm (B, 2n, n) of B plants
    without mount states from M^-1, K, C (B, n, n): [[0, I], [-M^-1 K, -M^-1 C]] and [0; M^-1]."""
    B, n = K.shape[0], K.shape[1]
    A = np.zeros((B, 2 * n, 2 * n))
    A[:, :n, n:] = np.eye(n)
    A[:, n:, :n] = -Minv @ K
    A[:, n:, n:] = -Minv @ C
    Bm = np.zeros((B, 2 * n, n))
    Bm[:, n:] = Minv
    return A, Bm


def _plant_fields(plants) -> dict:
    """The plants' rest-state matrices and contacts as :func:`_batch_run` takes them: A0, Minv,
    Bk, Bc, Bm, and the contacts' a, b, sign, offset, damping, segments, pens, forces (padded
    with NaN to the widest spring), baseline; the rest state's matrices in one batch where no
    mount has states, a :class:`_Mode` each where one has."""
    B, first = len(plants), plants[0]
    ns, n, m, k = first.ns, first.n, first.Bk.shape[1], len(first.contacts)
    smax = max([c.segments for c in first.contacts] or [1])
    f = dict(A0=np.empty((B, ns, ns)), Minv=np.empty((B, n, n)), Bk=np.array([p.Bk for p in plants]),
             Bc=np.array([p.Bc for p in plants]), Bm=np.zeros((B, ns, n)), a=np.zeros((B, k, n)),
             b=np.zeros((B, k, m)), sign=np.zeros((B, k)), offset=np.zeros((B, k)), damping=np.zeros((B, k)),
             segments=np.zeros((B, k), int), pens=np.full((B, k, smax + 1), np.nan),
             forces=np.full((B, k, smax + 1), np.nan), baseline=np.array([c.baseline for c in first.contacts], int))
    plain = [j for j, plant in enumerate(plants) if not plant.mounts]
    if plain:
        Minv = np.array([plants[j].Minv for j in plain])
        f["A0"][plain], f["Bm"][plain] = _rest_matrices(Minv, np.array([plants[j].K for j in plain]),
                                                        np.array([plants[j].C for j in plain]))
        f["Minv"][plain] = Minv
    for j, plant in enumerate(plants):
        if plant.mounts:
            rest = _Mode(plant, _rest_state(plant.contacts))     # no contact changes
            f["A0"][j], f["Minv"][j], f["Bk"][j], f["Bc"][j], f["Bm"][j] = rest.A, rest.Minv, rest.Bk, rest.Bc, rest.Bm
        if k:
            f["a"][j], f["b"][j], f["sign"][j], f["offset"][j] = plant.rows
            f["damping"][j], f["segments"][j], pens, forces = plant.laws
            f["pens"][j, :, :pens.shape[1]], f["forces"][j, :, :forces.shape[1]] = pens, forces
    return f


def _batch_run(fields, signals, times, x0, state0, tracked, pairs, threads, inputs_keys, stride, memo, memo_of,
               held, names):
    """:func:`batch_peaks` on arrays: ``fields`` as :func:`_plant_fields` forms them, ``x0`` (B, ns),
    ``state0`` (B, k), ``tracked`` (Tx (B, R, ns), Tu, Tud (B, R, m)); ``memo_of``: (a key naming
    these very sets, the object it names, which the memo keeps alive); ``names``: the contacts'.
    Returns :class:`isoride.kernels.eventkernel.EventPeaks`."""
    from ..kernels.eventkernel import EventArrays, c_events

    stride = STRIDE if stride is None else int(stride)
    A0 = fields["A0"]
    B, n, m = A0.shape[0], fields["Minv"].shape[1], fields["Bk"].shape[2]
    N = max(np.size(t) for t in times) - 1
    keys = list(range(B)) if inputs_keys is None else [j if key is None else key for j, key in enumerate(inputs_keys)]
    grid_of = {}
    for j, key in enumerate(keys):                        # one grid and one fit of the inputs per key
        grid_of.setdefault(key, (len(grid_of), j))
    G = len(grid_of)
    Tx, Tu, Tud = tracked
    arrays = EventArrays(
        **{name: fields[name] for name in ("A0", "Minv", "Bk", "Bc", "a", "b", "sign", "offset", "damping", "pens",
                                            "forces", "segments", "baseline")},
        steps=np.zeros(G, int), nominal=np.empty(G), times=np.zeros((G, N + 1)), U=np.zeros((G, N, 4, m)),
        UD=np.zeros((G, N, 4, m)), us=np.zeros((G, N + 1, m)), uds=np.zeros((G, N + 1, m)),
        grid=np.array([grid_of[key][0] for key in keys]), x0=x0, state0=state0, Tx=Tx, Tu=Tu, Tud=Tud,
        pairs=np.asarray(pairs, int).reshape(-1, 2), names=names, stride=int(stride))
    Bm = fields["Bm"]
    used = np.zeros(m, bool)                              # the inputs not zero throughout
    for g, j in grid_of.values():
        t = np.asarray(times[j], float)
        steps = t.size - 1                                # the rest of the rows is padding
        arrays.steps[g], arrays.times[g, :steps + 1] = steps, t
        fit, used_g = _fitted(keys[j], signals[j], t)
        arrays.nominal[g], arrays.U[g, :steps], arrays.UD[g, :steps], arrays.us[g, :steps + 1], \
            arrays.uds[g, :steps + 1] = fit
        used |= used_g
    memo_id, keep = memo_of
    if stride >= 2:
        key = ("modal", memo_id, arrays.Tx.tobytes())                  # the memo keeps what the id names
        if memo is None or key not in memo:
            data = _modal_data(arrays.A0, Bm, arrays.Tx, arrays.a, n)
            if memo is not None:
                memo[key] = (data, keep)
        else:
            data = memo[key][0]
        baseline = np.asarray(fields["baseline"], bool)
        rest = tuple(int(x) for x in np.where(baseline, 0, -1))
        extra = _other_states(baseline, fields["segments"], B, held)
        K = 1 + max(len(e) for e in extra)
        usable = np.zeros((B, K), bool)
        fields_k = [np.zeros((B, K) + x.shape[1:], x.dtype) for x in data[1:]]
        usable[:, 0] = data[0]
        for f, x in zip(fields_k, data[1:]):
            f[:, 0] = x
        states = np.tile(np.array(rest, int), (B, K, 1))
        slots = [(j, i + 1, st) for j in range(B) for i, st in enumerate(extra[j])]
        if slots:
            key = ("modal others", memo_id, tuple(slots), arrays.Tx.tobytes())
            if memo is None or key not in memo:
                sets = np.array([j for j, _, _ in slots])
                A = _state_matrices(arrays, sets, np.array([st for _, _, st in slots]))
                more = _modal_data(A, Bm[sets], arrays.Tx[sets], arrays.a[sets], n)
                if memo is not None:
                    memo[key] = (more, keep)
            else:
                more = memo[key][0]
            for r, (j, i, st) in enumerate(slots):
                usable[j, i] = more[0][r]
                for f, x in zip(fields_k, more[1:]):
                    f[j, i] = x[r]
                states[j, i] = st
        arrays.cond, arrays.lam_abs, arrays.Vinv, arrays.TVa, arrays.PV, arrays.DV, arrays.Xinf = fields_k
        arrays.modal, arrays.modal_states = usable.astype(int), states
    return c_events(_active_inputs(arrays, used), threads=threads, max_events=MAX_EVENTS)


MODAL_STATES = 4     # contact states per set with the blocks' modal data (csrc/isoride_events.c)


def _other_states(baseline, segments, B, held):
    """Per set, the contact states besides the rest state whose modal data the blocks get: the
    state ``held`` at the case's end, where given and not the rest state (``baseline`` (k,) the
    tyres, ``segments`` (B, k) or (k,) each spring's). (Each tyre lifted off alone, a wheel in the
    air after a bump, was measured not to pay: its eigenvectors cost the batch more than its blocks
    save.)"""
    baseline = np.asarray(baseline, bool)
    k = baseline.size
    rest = np.where(baseline, 0, -1)
    if held is not None and len(held) != B:
        raise InputError(f"held must give a contact state (or None) for each of the {B} plants, got {len(held)}")
    given = [] if held is None else [j for j in range(B) if held[j] is not None]
    out = [[] for _ in range(B)]
    if not given:
        return out
    segments = np.broadcast_to(np.asarray(segments, int), (B, k))[given]
    try:                                                    # one array where every state has k entries
        states = np.array([held[j] for j in given], float).reshape(len(given), k)
    except ValueError:
        states = None
    ok = np.zeros(len(given), bool) if states is None else \
        np.all((states == np.round(states)) & (states >= -1) & (states < segments), axis=1)
    if not ok.all():                                        # the first wrong one, named
        i = int(np.flatnonzero(~ok)[0])
        raise InputError(f"held[{given[i]}] must be a state of each of the {k} contacts (-1 out, or its segment "
                         f"0 .. {[int(c) - 1 for c in segments[i]]}), got {tuple(np.ravel(held[given[i]]).tolist())}")
    states = states.astype(int)
    for i in np.flatnonzero(np.any(states != rest, axis=1)):
        out[given[i]] = [tuple(states[i].tolist())][:MODAL_STATES - 1]
    return out


def _state_matrices(arrays, sets, states):
    """The state matrices of sets ``sets`` (r,) in contact states ``states`` (r, k), from each
    set's rest matrix A0 as the C integrator forms them: each contact whose state differs from rest
    adds (a contact in) or removes (a tyre out) its segment's spring and damper on the qdd rows."""
    A = arrays.A0[sets].copy()
    n = arrays.Minv.shape[1]
    baseline = np.asarray(arrays.baseline, bool)
    inside = states >= 0
    factor = np.where(baseline, np.where(inside, 0.0, -1.0), np.where(inside, 1.0, 0.0))
    j = np.maximum(states, 0)
    pens, forces = arrays.pens[sets], arrays.forces[sets]
    rows, cols = np.arange(len(sets))[:, None], np.arange(states.shape[1])[None, :]
    slope = (forces[rows, cols, j + 1] - forces[rows, cols, j]) / (pens[rows, cols, j + 1] - pens[rows, cols, j])
    slope = np.where(factor != 0, slope, 0.0)
    a = arrays.a[sets]                                          # (r, k, n)
    Ma = np.einsum("rij,rcj->rci", arrays.Minv[sets], a)        # Minv a of each contact
    A[:, n:2 * n, :n] -= np.einsum("rc,rci,rcl->ril", factor * slope, Ma, a)
    A[:, n:2 * n, n:2 * n] -= np.einsum("rc,rci,rcl->ril", factor * arrays.damping[sets], Ma, a)
    return A


def _active_inputs(arrays, used):
    """The arrays without the inputs that are zero at every sample and in every step's cubic of
    every grid (``used`` False: a kerb's engine torque, a launch's road): their terms are exact
    zeros, and every product of the integrator shrinks with them."""
    if used.all():
        return arrays
    keep = np.flatnonzero(used)
    return dataclasses.replace(arrays, Bk=arrays.Bk[:, :, keep], Bc=arrays.Bc[:, :, keep], b=arrays.b[:, :, keep],
                               U=arrays.U[..., keep], UD=arrays.UD[..., keep], us=arrays.us[..., keep],
                               uds=arrays.uds[..., keep], Tu=arrays.Tu[:, :, keep], Tud=arrays.Tud[:, :, keep])


BATCH_SETS = 128     # parameter sets per call of the C integrator: sets share a grid's inputs (about 2.6 MB for
                     # kaul2019's 8000 steps) where their wheelbase and highest mode agree; at worst 128 grids


def _peaks_c(model, lc, P, spec, threads, memo=None, dt=None) -> list:
    """Each set's :class:`CasePeaks` of one load case by the C integrator; ``memo``: a dict kept across
    the load cases of one call, holding what does not depend on the case (each set's setup, the
    blocks' modal data)."""
    if P.shape[0] > BATCH_SETS:
        return [peaks for start in range(0, P.shape[0], BATCH_SETS)
                for peaks in _peaks_c(model, lc, P[start:start + BATCH_SETS], spec, threads, memo, dt)]
    from .transfer import signal_matrices

    memo = {} if memo is None else memo
    key = ("batch", P.shape, P.tobytes())
    if key not in memo:
        mats = signal_matrices(model, P)                  # every set's matrices in one batch
        statics = _batch_statics(model, mats)
        memo[key] = (mats, statics, _batch_setup(model, P, _snubbed(model, spec), mats, statics))
    mats, statics, batch = memo[key]
    if batch is not None:
        out = _peaks_batch(model, lc, batch, threads, memo, dt)
        if out is not None:
            return out
    key = ("setups", P.shape, P.tobytes())               # each set's own set-up
    if key not in memo:
        plan = _setup_plan(model, _snubbed(model, spec))
        checked = _maps_refused(plan, mats[5:], batched=True) is None      # else each set's own says why
        memo[key] = (_context(model, P[0], plan.inputs),
                     [_setup(model, p, _snubbed(model, spec), tuple(x[b] for x in mats), statics[b],
                             plan if checked else None) for b, p in enumerate(P)])
    base, setups = memo[key]
    ctx = dataclasses.replace(base, wheelbase=float(P[0, model.parameter_names.index("p")]))
    if not lc.running(ctx):                                # the static starts, in one batch
        _static_states([st.plant for st in setups], [lc.preload(ctx)] * len(setups), memo)
    runs = [_prepared(model, lc, p, spec, dt=dt, base=base, setup=setups[b], memo=memo) for b, p in enumerate(P)]
    ends = [_signals_at(lc, dataclasses.replace(base, wheelbase=run.inputs_key[1]), run.inputs_key[0],
                        float(run.times[-1]), memo) for run in runs]
    # Each set's held state: the contacts of its static equilibrium under its inputs at the end, where they
    # are held there (no rate): a state the case may settle in (the powertrain on a snubber under a held
    # torque), whose modal data let the blocks go on in it too; None where there is none.
    held = [None] * len(runs)
    still = [b for b, (u, ud) in enumerate(ends) if not np.any(ud) and runs[b].setup.plant.contacts]
    if still:
        plants = [runs[b].setup.plant for b in still]
        _static_states(plants, [ends[b][0][0] for b in still], memo)          # in one batch
        for b, plant in zip(still, plants):
            found = memo[_static_key(plant, ends[b][0][0])][0]
            held[b] = None if isinstance(found, InputError) else found[1]
    tracked = []
    for run in runs:
        key = ("tracked", id(run.setup))
        if key not in memo:
            memo[key] = (_tracked_rows(run.setup), run.setup)
        tracked.append(memo[key][0])
    if any(t is None for t in tracked):
        return _peaks_python(model, lc, P, spec, dt)
    out = [None] * len(runs)
    groups = {}
    for b, run in enumerate(runs):       # sets of one size run together (a fitted mount's states may differ)
        plant = run.setup.plant
        groups.setdefault((plant.ns, len(plant.contacts)), []).append(b)
    for members in groups.values():
        pairs = np.arange(2 * len(runs[members[0]].setup.isolators)).reshape(-1, 2)     # (x, y) of each isolator
        plants = [runs[b].setup.plant for b in members]
        peaks = batch_peaks(plants, [runs[b].signals for b in members],
                            [runs[b].times for b in members], [runs[b].x0 for b in members],
                            [runs[b].state0 for b in members], [tracked[b] for b in members], pairs, threads,
                            [runs[b].inputs_key for b in members], memo=memo,
                            held=[held[b] for b in members])
        setup = runs[members[0]].setup
        found = _case_peaks_of(peaks, setup.isolators, [c.name for c in setup.plant.contacts], setup.elements)
        for j, bidx in enumerate(members):
            out[bidx] = found[j]
    return out


def _case_peaks_of(peaks, isolators, names, elements) -> list:
    """Each set's :class:`CasePeaks` from the kernel's :class:`EventPeaks` of sets with these
    ``isolators`` (index, name, angle) and contacts (``names``, ``elements``)."""
    labels = [(c, name.split(" ", 1)[-1]) for c, name in enumerate(names) if elements[c][0] == "snubber"]
    mounts = tuple((i, name) for i, name, _ in isolators)
    return [CasePeaks(mounts, peaks.ymin[j].reshape(-1, 2), peaks.ymax[j].reshape(-1, 2), peaks.pair_max[j],
                      {label: float(peaks.force_max[j, c]) for c, label in labels}) for j in range(len(peaks.ymin))]


@dataclass(frozen=True, eq=False)
class _BatchSetup:
    """B parameter sets' plants side by side, as the C route takes them where none has mount
    states: what :func:`_setup`, :func:`_tracked_rows` and :func:`batch_peaks` form one by one, as
    arrays (:func:`_batch_setup`)."""

    plan: _SetupPlan
    P: np.ndarray             # (B, n_par) the sets
    K: np.ndarray             # (B, n, n), for the static states (Bk is in fields)
    contacts: _ContactArrays
    fields: dict              # the rest state's matrices and the contacts, as _plant_fields forms them
    tracked: tuple            # Tx (B, R, ns), Tu, Tud (B, R, m): the isolators' deflections
    top_hz: np.ndarray        # (B,) each set's highest undamped frequency


def _batch_setup(model, P, spec, mats, statics):
    """The :class:`_BatchSetup` of the checked sets P from their matrices ``mats``
    (:func:`isoride.analysis.transfer.signal_matrices`, batched) and :func:`_batch_statics`;
    None where a set needs its own set-up, which then says what is wrong or takes what the batch
    does not: a mount with states, a set without a finite static state, output maps that cannot
    carry the contacts or whose deflections read the accelerations, a tyre without static load."""
    from .mounts import frequency_dependent_axes

    if frequency_dependent_axes(model) or any(st is None for st in statics):
        return None
    plan = _setup_plan(model, spec)
    if _maps_refused(plan, mats[5:], batched=True) is not None:
        return None
    tyre_load = np.array([st[0].tyre_load for st in statics], float).reshape(len(P), -1)
    if plan.tyres and not np.all(tyre_load > 0):
        return None
    M, C, K, Bk, Bc, Cq, Cv, Ca, Du, Dud = mats
    tracked = _tracked_maps(mats[5:], _isolator_rows(plan.signals, plan.isolators), 2 * K.shape[1])
    if tracked is None:
        return None
    ca = _contact_arrays(plan, Cq, Du, Dud, tyre_load)
    Minv = np.linalg.inv(M)
    A0, Bm = _rest_matrices(Minv, K, C)
    fields = dict(A0=A0, Bm=Bm, Minv=Minv, Bk=Bk, Bc=Bc, a=ca.a, b=ca.b, sign=ca.sign, offset=ca.offset,
                  damping=ca.damping, segments=np.tile(ca.segments, (len(P), 1)), pens=ca.pens, forces=ca.forces,
                  baseline=ca.baseline.astype(int))
    return _BatchSetup(plan, P, K, ca, fields, tracked, np.array([st[1] for st in statics]))


def _peaks_batch(model, lc, bs: _BatchSetup, threads, memo, dt=None):
    """Each set's :class:`CasePeaks` of one load case by the C integrator, set up from the
    batch's arrays (as :func:`_prepared` and :func:`batch_peaks` do set by set: the same grids,
    start and held states); None where a set needs its own route: an engine running at the start,
    a start without a static state."""
    plan, ca, P = bs.plan, bs.contacts, bs.P
    B, n = bs.K.shape[0], bs.K.shape[1]
    key = ("context", id(bs))                            # the memo keeps bs, so its id holds
    if key not in memo:
        memo[key] = (_context(model, P[0], plan.inputs), bs)
    base = memo[key][0]
    if lc.running(base):
        return None
    wheelbase = P[:, model.parameter_names.index("p")]
    n_out = len(plan.signals)
    contexts, grids, times, keys, ctx_of = {}, {}, [], [], []
    for b in range(B):                                   # the grids: one timing per wheelbase, one grid
        wb = float(wheelbase[b])                         # (times, key) per wheelbase and step count
        if wb not in contexts:
            ctx = dataclasses.replace(base, wheelbase=wb)
            contexts[wb] = (ctx, _timing(lc, ctx), _case_key(lc, ctx))
        ctx, (duration, scale, kinks), case = contexts[wb]
        steps, _ = _grid_steps(duration, float(bs.top_hz[b]), scale, dt)
        if (wb, steps) not in grids:                     # as _prepared checks each set, in their order
            check_allocation(8.0 * steps * (n_out + 4 * n + 12), f"the event ({steps} samples)")
            grids[wb, steps] = (_times(float(duration), steps, kinks), (case, wb, float(duration), steps, kinks))
        grid, key = grids[wb, steps]
        times.append(grid)
        keys.append(key)
        ctx_of.append(ctx)

    def statics_under(U0, sets):                         # the static states of sets ``sets`` under U0 (each row)
        key = ("batch static", id(bs), np.asarray(sets).tobytes(), U0.tobytes())
        if key not in memo:
            memo[key] = (_static_batch(bs.K[sets], bs.fields["Bk"][sets], ca.a[sets], ca.b[sets], ca.sign[sets],
                                       ca.offset[sets], bs.fields["segments"][sets], ca.pens[sets],
                                       ca.forces[sets], ca.baseline, U0), bs)
        return memo[key][0]

    at_wheelbase = {}                                    # per wheelbase: the preload, the inputs at 0 and at the end
    for wb, (ctx, (duration, _, _), case) in contexts.items():
        at_wheelbase[wb] = (np.asarray(lc.preload(ctx), float).ravel(), _signals_at(lc, ctx, case, 0.0, memo),
                            _signals_at(lc, ctx, case, float(duration), memo))
    mine = [at_wheelbase[float(w)] for w in wheelbase]
    q, _, found = statics_under(np.array([x[0] for x in mine]), np.arange(B))
    if not found.all():
        return None
    u0, ud0 = (np.array([x[1][i][0] for x in mine]) for i in range(2))
    rows = (ca.a, ca.b, ca.sign, ca.offset)
    pen, pend = _gap_rows(rows, q, np.zeros_like(q), u0, ud0)
    state0 = _contact_states(pen, pend, ca.damping, ca.segments, ca.pens, ca.forces)
    x0 = np.concatenate([q, np.zeros_like(q)], axis=1)
    ends = [x[2] for x in mine]
    held = [None] * B                                    # the state the case may settle in (as _peaks_c says)
    still = np.array([b for b in range(B) if not np.any(ends[b][1])] if len(ca.names) else [], int)
    if still.size:
        _, states, found = statics_under(np.array([ends[b][0][0] for b in still]), still)
        for i, b in enumerate(still):
            held[b] = tuple(states[i].tolist()) if found[i] else None
    signals = [(lambda t, ctx=ctx: lc.signals(t, ctx)) for ctx in ctx_of]
    pairs = np.arange(2 * len(plan.isolators)).reshape(-1, 2)
    peaks = _batch_run(bs.fields, signals, times, x0, state0, bs.tracked, pairs, threads, keys, None, memo,
                       (("batch", id(bs)), bs), held, ca.names)
    return _case_peaks_of(peaks, plan.isolators, ca.names, ca.elements)


ENGINES = ("auto", "c", "python")


def case_peaks(model, case, P, engine="auto", threads=None, dt=None) -> list:
    """Each parameter set's peaks over one load case (a :class:`CasePeaks` per row of ``P``).

    ``engine``: "c" the batched C integrator (csrc/isoride_events.c, the sets split over
    ``threads``), "python" :func:`integrate` set by set, "auto" C where a compiler builds it.
    Both integrate the same piecewise-linear system exactly between changes of contact state;
    where a change falls inside a step, Python fits the inputs' cubic again over the rest of the
    step, C restricts the step's cubic to it (the two differ by the cubic's interpolation error).
    ``dt``: the sample interval, s (default: a tenth of each set's highest mode's period, as
    :func:`event`); the peaks are over the samples (and each change of state), so a coarser one
    is faster and may miss a peak between samples by up to about 1 - cos(pi f dt) of the motion
    at f.
    """
    peaks_of, P = _peaks_route(model, P, engine, threads, dt)
    return peaks_of(load_case(model, case), P)


def _peaks_route(model, P, engine, threads, dt=None):
    """(lc, P -> [CasePeaks], P checked (B, n_par)): the route ``engine`` picks, checked once for
    any number of load cases."""
    from ..kernels.threads import resolve_threads

    if engine not in ENGINES:
        raise InputError(f"engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if dt is not None:
        dt = check_number(dt, "dt", 1e-7, 1.0, "s")
    P = np.atleast_2d(model.check_params(P))
    spec = contacts_of(model.config)
    if engine != "python":
        from ..kernels.eventkernel import events_library

        if events_library() is not None:
            n_threads, memo = resolve_threads(threads), {}      # the memo serves every load case of this call
            return (lambda lc, P: _peaks_c(model, lc, P, spec, n_threads, memo, dt)), P
        if engine == "c":
            raise InputError("engine='c': the load cases' C integrator could not be built (no C compiler?)")
    return (lambda lc, P: _peaks_python(model, lc, P, spec, dt)), P


def _isolator_named(model, mount) -> str:
    """``mount`` as an isolator's name ("all" stays), from its name or ``iso<i>``; an InputError
    naming the choices for anything else."""
    names = tuple(model.config.isolator_names) or tuple(f"iso{i}" for i in range(1, model.topology.n_isolators + 1))
    aliases = {f"iso{i + 1}": n for i, n in enumerate(names)}
    if mount == "all" or mount in names:
        return mount
    if mount in aliases:
        return aliases[mount]
    raise InputError(f"mount must be \"all\", an isolator's name ({', '.join(names)}) or iso1..iso{len(names)}, "
                     f"got {mount!r}")


def snubber_forces(model, cases, P, mount="all", engine="auto", threads=None, dt=None) -> np.ndarray:
    """The largest snubber force (N) of ``mount`` (an isolator's name or ``iso<i>``, or "all"),
    any axis and side, over the load ``cases`` (as for :func:`excursions`), for each
    parameter set of ``P`` (B, P): (B,). ``engine``, ``threads``, ``dt``: as :func:`case_peaks`."""
    wanted = _isolator_named(model, mount)
    peaks_of, P = _peaks_route(model, P, engine, threads, dt)
    lcs = [load_case(model, c) for c in cases]           # every case checked before any work
    out = np.zeros(P.shape[0])
    for lc in lcs:
        for b, peaks in enumerate(peaks_of(lc, P)):
            for label, force in peaks.snubbers.items():
                if wanted in ("all", label.rsplit(" ", 1)[0]):
                    out[b] = max(out[b], force)
    return out


def excursions(model, cases, P, mount="all", axis="any", engine="auto", threads=None, dt=None) -> np.ndarray:
    """The largest deflection (m) of ``mount`` (an isolator's name or ``iso<i>``, or "all") along
    ``axis`` ("x", "y": the largest size either way; "any": in any direction) over the load
    ``cases`` (names of the config's [load_cases] or load cases), for each parameter set of
    ``P`` (B, P): (B,). ``engine``, ``threads``, ``dt``: as :func:`case_peaks`."""
    wanted = _isolator_named(model, mount)
    if axis not in ("x", "y", "any"):
        raise InputError(f'axis must be "x", "y" or "any", got {axis!r}')
    peaks_of, P = _peaks_route(model, P, engine, threads, dt)
    lcs = [load_case(model, c) for c in cases]           # every case checked before any work
    out = np.zeros(P.shape[0])
    for lc in lcs:
        for b, peaks in enumerate(peaks_of(lc, P)):
            for j, (index, name) in enumerate(peaks.isolators):
                if wanted not in ("all", name):
                    continue
                if axis == "any":
                    value = peaks.largest[j]
                else:
                    k = "xy".index(axis)
                    value = max(abs(peaks.least[j, k]), abs(peaks.largest_xy[j, k]))
                out[b] = max(out[b], value)
    return out
