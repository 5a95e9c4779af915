"""What a load case gives: one set's :class:`EventResult` (outputs against time, the envelopes) and
many sets' :class:`CasePeaks`."""
from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from ...core.contacts import ContactSpec, contacts_of
from ...core.errors import ConfigError, InputError
from ..common import SMALL_ANGLE, beyond_small_angles, small_angle_notes
from .cases import load_case
from .integrator import integrate
from .plant import _Mode, _gap
from .prepare import _prepared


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
    largest of each axis, the largest in any direction and when it is first reached, to 1e-9 of
    itself (``at``, s: 0 where it is the static deflection a case starts from), the snubber
    clearance of each axis ((negative, positive), None without one) and the static deflection
    under gravity."""

    name: str
    index: int
    minimum: tuple
    maximum: tuple
    largest: float
    clearance: tuple
    static: tuple
    at: float = math.nan       # s: when the largest in any direction is first reached (to 1e-9 of it)

    def to_dict(self) -> dict:
        return {"name": self.name, "isolator": f"iso{self.index}", "min": list(self.minimum), "max": list(self.maximum),
                "largest": self.largest, "at": self.at,
                "clearance": [None if c is None else list(c) for c in self.clearance], "static": list(self.static)}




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
    engine_rpm: np.ndarray | None = None   # (N,) the engine's speed where the case turns it (a run-down, a run-up)
    redline_rpm: float | None = None       # the config's engine redline
    case_notes: tuple = ()                 # the load case's own (a reversal that does not reverse)

    @property
    def outputs(self):
        return MappingProxyType({n: self.values[:, i] for i, n in enumerate(self.names)})

    def output(self, name) -> np.ndarray:
        if name not in self.names:
            raise InputError(f"unknown output {name!r}; the event's outputs: {', '.join(self.names)}")
        return self.values[:, self.names.index(name)]

    def beyond_small_angles(self, limit=SMALL_ANGLE) -> tuple:
        """:func:`isoride.analysis.common.beyond_small_angles` of the result's rotations."""
        return beyond_small_angles(self.dofs, self.dof_units, self.displacement, limit)

    def engine_rpm_at(self, t) -> float | None:
        """The engine's speed (rpm) at time ``t`` (s) of a run-down or run-up, else None."""
        return None if self.engine_rpm is None else float(np.interp(t, self.t, self.engine_rpm))

    @property
    def largest_deflection(self) -> float:
        """The largest deflection of any mount in any direction, m."""
        return max((e.largest for e in self.envelope), default=0.0)

    def notes(self) -> list:
        """What the result says of its own validity: the case's own notes (a torque reversal that
        does not reverse), each rotation beyond the small-angle model, and an engine turned past
        the config's redline."""
        notes = list(self.case_notes)
        notes += small_angle_notes(self.dofs, self.dof_units, self.displacement)
        if self.engine_rpm is not None and self.redline_rpm is not None:
            from ..engine import redline_note

            past = redline_note(self.engine_rpm, self.redline_rpm)
            notes += [past] if past else []
        return notes

    def to_dict(self) -> dict:
        speed = {} if self.engine_rpm is None else {"engine_speed": self.engine_rpm}
        return {"model": self.model, "case": self.case, "notes": self.notes(), "t": self.t, **speed,
                "outputs": {n: self.values[:, i] for i, n in enumerate(self.names)},
                "inputs": {n: self.inputs[:, i] for i, n in enumerate(self.input_names)},
                "envelope": [e.to_dict() for e in self.envelope], "peak_forces": self.peak_forces,
                "events": [{"t": e.t, "element": e.element, "what": e.what} for e in self.events],
                "energy": self.energy, "dt": self.dt,
                "units": {"t": "s", **{k: "rpm" for k in speed}, "outputs": dict(zip(self.names, self.units)),
                          "inputs": dict(zip(self.input_names, ("m", "m", "N", "N", "N*m"))),
                          "envelope": {"min": "m", "max": "m", "largest": "m", "at": "s", "clearance": "m",
                                       "static": "m"},
                          "peak_forces": _peak_units(self.peak_forces), "events": {"t": "s"},
                          "energy": "J", "dt": "s"}}

    def csv_rows(self):
        from ...core.units import column

        units = ("m", "m", "N", "N", "N*m")
        speed = () if self.engine_rpm is None else (column("engine_speed", "rpm"),)
        header = [column("t", "s"), *speed, *(column(n, u) for n, u in zip(self.input_names, units)),
                  *(column(n, u) for n, u in zip(self.names, self.units))]
        if self.engine_rpm is None:
            return header, ([t, *u, *y] for t, u, y in zip(self.t, self.inputs, self.values))
        return header, ([t, w, *u, *y] for t, w, u, y in zip(self.t, self.engine_rpm, self.inputs, self.values))

    def table(self) -> str:
        lines = [f"{self.case} on {self.model}: 0 to {self.t[-1]:.4g} s ({self.t.size} samples, dt "
                 f"{self.dt * 1e3:.3g} ms), {len(self.events)} contact changes"]
        if self.envelope:
            gaps = " [clearance]" if any(g is not None for e in self.envelope for g in e.clearance) else ""
            lines.append(f"  mount deflection from the ride position (mm): min, max per own axis{gaps}; "
                         "largest in any direction and when" + (" (the engine's speed then)" if self.engine_rpm is not None
                                                                 else "") + "; peak force through the mount")
        width = max([10] + [len(e.name) for e in self.envelope])
        for e in self.envelope:
            axes = []
            for k, axis in enumerate("xy"):
                gap = e.clearance[k]
                clear = f" [{gap[0] * 1e3:g}, {gap[1] * 1e3:g}]" if gap is not None else ""
                axes.append(f"{axis} {e.minimum[k] * 1e3:8.3f} {e.maximum[k] * 1e3:8.3f}{clear}")
            when = f" at {e.at:.4g} s"
            if self.engine_rpm is not None:
                when += f" ({self.engine_rpm_at(e.at):.0f} rpm)"
            lines.append(f"  {e.name:<{width}} {';  '.join(axes)};  largest {e.largest * 1e3:.3f} mm{when};  "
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
        lines += [f"  note: {note}" for note in self.notes()]
        return "\n".join(lines)

    def plot(self, ax=None, outputs=None):
        """Each mount's deflection along its own axes (mm) against time with its clearances
        (dashed), one Axes per mount; or the ``outputs`` named, one Axes per output. One Axes
        given draws every curve on it, labelled with name and unit. Returns the figure."""
        from ...present.plots import _axes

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
    named = _named_cases(model, case) if duration is None and dt is None else None     # (else the call's own)
    return _event(model, lc, p, spec, duration, dt, named=named)


def _named_cases(model, case) -> str | None:
    """How refusals of a case of the config's alone name it ("FILE: load_cases.kerb"), else None."""
    names = [case] if isinstance(case, str) else list(case) if isinstance(case, (list, tuple)) else []
    if not names or not all(isinstance(n, str) for n in names):
        return None
    return f"{model.config.source}: {', '.join(f'load_cases.{n}' for n in names)}"


def _event(model, lc, p, spec, duration=None, dt=None, energy=True, named=None) -> EventResult:
    try:
        run = _prepared(model, lc, p, spec, duration, dt)
    except InputError as exc:            # refused before any work: say which of the config's cases
        if named is None or isinstance(exc, ConfigError):
            raise
        raise InputError(f"{named}: {exc}") from None
    traj = integrate(run.setup.plant, run.signals, run.times, run.x0, run.state0, energy=energy)
    rpm = None if run.engine_speed is None else run.engine_speed(traj.t)
    return _result(model, run.setup, lc, traj, run.dt, None if rpm is None else np.asarray(rpm, float))


def _result(model, setup, lc, traj, dt, engine_rpm=None) -> EventResult:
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
        size = np.hypot(d[:, 0], d[:, 1])
        envelope.append(MountEnvelope(name, i, tuple(map(float, d.min(0))), tuple(map(float, d.max(0))),
                                      float(size.max()), clearance, tuple(map(float, setup.static_isolators[i - 1])),
                                      float(traj.t[int(np.argmax(size >= size.max() * (1 - 1e-9)))])))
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
                       tuple(c.name for c in plant.contacts), setup.mount_approximations, engine_rpm,
                       None if engine_rpm is None else model.engine.redline_rpm, tuple(lc.notes()))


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


def _case_peaks_of(peaks, isolators, names, elements) -> list:
    """Each set's :class:`CasePeaks` from the kernel's :class:`EventPeaks` of sets with these
    ``isolators`` (index, name, angle) and contacts (``names``, ``elements``)."""
    labels = [(c, name.split(" ", 1)[-1]) for c, name in enumerate(names) if elements[c][0] == "snubber"]
    mounts = tuple((i, name) for i, name, _ in isolators)
    return [CasePeaks(mounts, peaks.ymin[j].reshape(-1, 2), peaks.ymax[j].reshape(-1, 2), peaks.pair_max[j],
                      {label: float(peaks.force_max[j, c]) for c, label in labels}) for j in range(len(peaks.ymin))]
