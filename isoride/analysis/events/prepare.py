"""A parameter set's plant for a load case: its contacts from the config, its static start and its
sample grid."""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from ...core.contacts import ContactSpec
from ...core.errors import InputError
from ...core.limits import check_allocation, check_number
from ...core.mechanism import FRAME
from .cases import SETTLE, RoadProfile, _Context, _RoadEvent
from .plant import Contact, Plant, _contact_rates, _floor3, _longest_step, _step_refused
from .statics import _initial


MAX_SAMPLES = 2_000_000    # samples of one event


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
    top_hz: float = 0.0                # the bound on the highest undamped frequency of its contact states, Hz
    fastest: tuple = (0.0, "")         # (Hz, name): the contact whose own frequency is the highest (_contact_hz)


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
    sign, offset, damping (B, k), segments (k,), pens, forces (B, k, s + 1) padded with NaN; rows
    (k,): each contact's output row (two contacts on one row are the two sides of one deflection)."""

    names: tuple
    elements: tuple
    rows: tuple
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
    rows = tuple(c[1] for c in fixed) + tuple(row for _, row, _ in plan.tyres)
    return _ContactArrays(names, elements, rows, baseline, a, b, sign, offset, damping, segments, pens, forces)


def _contact_hz(top_hz, Minv, K, ca: _ContactArrays) -> tuple:
    """Per set of the contacts ``ca`` with inverse masses Minv and stiffnesses K (B, n, n) and
    highest undamped frequency ``top_hz`` (B,) at rest: (the bound on the highest undamped
    frequency of any of its contact states, Hz (B,); the highest own frequency of one contact,
    Hz (B,), and its contact's index).

    A contact in adds the rank-one stiffness k a^T a (k its spring's stiffest segment) to K, which
    raises the largest eigenvalue of M^-1 K by at most k a M^-1 a^T (Weyl's inequality, on
    M^-1/2 K M^-1/2); the stops on one side of a deflection may all be in at once, but never with
    those on its other side, and a tyre leaving only removes stiffness (:func:`_contact_rates`)."""
    added_c, own = _contact_rates(ca.a, Minv, K, ca.pens, ca.forces, ca.baseline)
    added = np.zeros(own.shape[0])
    for row in dict.fromkeys(ca.rows):                                 # the worse side of each deflection
        sides = [[c for c, r in enumerate(ca.rows) if r == row and ca.sign[0, c] == side] for side in (-1.0, 1.0)]
        added += np.max([added_c[:, side].sum(axis=1) for side in sides], axis=0)
    bound = np.sqrt((2 * np.pi * np.asarray(top_hz, float)) ** 2 + added) / (2 * np.pi)
    which = own.argmax(axis=1) if own.shape[1] else np.zeros(own.shape[0], int)
    fastest = np.sqrt(own.max(axis=1, initial=0.0)) / (2 * np.pi)
    return bound, fastest, which


def _setup(model, p, spec: ContactSpec, mats=None, batch=None, plan=None) -> _Setup:
    """The plant and what the results need at the checked parameter vector ``p`` (``mats``: its
    :func:`isoride.analysis.transfer.signal_matrices`, computed when not given; ``batch``: its
    static state and highest frequency from :func:`_batch_statics`, where made for many sets;
    ``plan``: the model's :func:`_setup_plan`, with its maps checked by :func:`_maps_refused` for
    the whole batch, where made for many sets)."""
    from ..static import equilibrium
    from ..transfer import signal_matrices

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
    from ..mounts import mount_axes

    axes, columns = mount_axes(model, p, Cq)
    plant = Plant(M, C, K, Bk, Bc, tuple(contacts), axes)
    top, fastest, which = _contact_hz([_highest_hz(plant) if batch is None else batch[1]], plant.Minv[None],
                                      plant.K[None], ca)
    return _Setup(plant, plan.signals, (Cq, Cv, Ca, Du, Dud), plan.inputs, st.tyre_load, st.isolator_deflection,
                  tuple(elements), isolators, plan.rotation, plan.dofs, plan.dof_units, columns, top_hz=float(top[0]),
                  fastest=(float(fastest[0]), ca.names[which[0]] if ca.names else ""))


@dataclass(frozen=True)
class _Statics:
    tyre_load: np.ndarray
    isolator_deflection: np.ndarray


def _batch_statics(model, mats) -> list:
    """Per set of the batch ``mats`` (:func:`isoride.analysis.transfer.signal_matrices` of many
    sets): (its static tyre loads and isolator deflections under gravity, its highest undamped
    frequency, Hz), as :func:`_setup` forms them one by one; None for a set where that is not
    finite (its own set-up then says why)."""
    from ..static import gravity_load, unit_lift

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
    from ..engine import shaking_orders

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
    engine_speed: object = None   # t -> the engine's speed (rpm) where the case turns it, else None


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
    steps, dt = _grid_steps(duration, setup.top_hz, scale, dt, setup.fastest)
    if not all(m.state_form is not None for m in plant.mounts):     # fractional, table: their Maxwell fits
        setup = _with_state_forms(setup, (1 / duration, 0.5 / dt))
        plant = setup.plant
    check_allocation(8.0 * steps * (len(setup.outputs) + 4 * plant.n + 12), f"the event ({steps} steps of its sample grid)")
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
                (case, ctx.wheelbase, float(duration), steps, kinks), lambda t: lc.engine_speed(t, ctx))


def _timing(lc, ctx, duration=None) -> tuple:
    """(duration (the case's end and SETTLE, unless given), the inputs' shortest time scale, their
    kinks) of load case ``lc`` at ``ctx``: what a set's grid takes from the case. A duration given
    must hold the whole road (the rear wheel off a bump or a profile's end) and reach past the
    case's first change; an engine's torque or speed may be cut (the start of a run-down)."""
    if duration is None:
        duration = lc.end(ctx) + SETTLE
    else:
        duration = check_number(duration, "duration", *DURATION_RANGE, "s")
        for part in lc.parts():
            end = part.end(ctx) if isinstance(part, _RoadEvent) else 0.0
            if duration < end * (1 - 1e-12):
                raise InputError(f"the road is longer than the duration {duration:g} s: {part.describe()} ends at "
                                 f"{end:.6g} s, the rear wheel off it; give a duration of {_ceil4(end):g} s or more, "
                                 "or none")
        begin = min(lc.breakpoints(ctx), default=0.0)
        if duration <= begin:
            raise InputError(f"the duration {duration:g} s ends before the load case begins ({lc.describe()}, at "
                             f"{begin:.6g} s); give more, or none")
    return duration, lc.time_scale(ctx), tuple(float(b) for b in lc.breakpoints(ctx))


MIN_DT = 1e-6     # s: the finest sample step of an event
DURATION_RANGE = (1e-6, 3600.0)   # s: an event's duration given
INPUT_STEPS = 10  # a dt given is at most this fraction of the inputs' shortest time scale


def _ceil4(x) -> float:
    """``x`` > 0 rounded up to four significant digits."""
    unit = 10.0 ** (math.floor(math.log10(x)) - 3)
    return math.ceil(x / unit * (1 - 1e-12)) * unit


class AtMost(float):
    """A sample interval that a set whose fastest contact needs a finer one (:func:`_step_refused`)
    takes finer: many sets' peaks (a study's ``sample``) are not stopped by one stiff design."""


def _grid_steps(duration, top_hz, time_scale, dt=None, fastest=(0.0, "")) -> tuple:
    """(steps, dt) of a set's sample grid over ``duration``: ``dt`` given, or by default a tenth of
    the period of its highest mode ``top_hz`` (in any contact state: :func:`_contact_hz`) or a
    fiftieth of the inputs' ``time_scale`` where less, at most 1 ms, the step count on the ladder
    (:func:`_on_ladder`). ``fastest``: (Hz, name) the contact of the highest own frequency; a
    ``dt`` given must be at most a quarter of its period, so that no contact (about half that
    period long) is shorter than a step, where it could be missed (an :class:`AtMost` one is made
    that fine instead, its step count rounded up to the next of REFINED_LADDER per octave, so
    that the sets of a batch share a few grids)."""
    default_dt, refined = dt is None, False
    if default_dt:
        by_mode = 0.1 / top_hz if top_hz > 0 else 1e-3
        dt = min(by_mode, time_scale / 50, 1e-3)
        if time_scale / 50 < by_mode:
            cause = f"a fiftieth of the inputs' shortest time scale ({time_scale:.3g} s)"
        elif fastest[1]:
            cause = (f"a tenth of the period of the fastest mode of any contact state ({top_hz:.4g} Hz; the contact "
                     f"of the fastest own mode: {fastest[1]})")
        else:
            cause = f"a tenth of the period of the fastest mode ({top_hz:.4g} Hz)"
    else:
        capped = isinstance(dt, AtMost)
        dt = check_number(dt, "dt", MIN_DT, 1.0, "s")
        why = _step_refused(fastest, dt, "dt")
        if why and not capped:
            raise InputError(why + ", or no dt")
        refined = bool(why)
        if why:                                                    # an upper bound: as fine as the contact needs
            dt = _longest_step(fastest)
            cause = f"a quarter of the period of {fastest[1]}'s own mode ({fastest[0]:.4g} Hz)"
        if dt > (1 + 1e-9) * time_scale / INPUT_STEPS:             # the inputs' cubic per step must follow them
            if not capped:
                raise InputError(f"dt = {dt:g} s is longer than a tenth of the inputs' shortest time scale "
                                 f"({time_scale:.4g} s: a bump's passage, a ramp, an engine order's period), whose "
                                 f"peaks it would step over; give dt <= {_floor3(time_scale / INPUT_STEPS):g} s, "
                                 "or no dt")
            dt = time_scale / INPUT_STEPS
            cause = f"a tenth of the inputs' shortest time scale ({time_scale:.3g} s)"
            refined = False                                        # (the case's own, not the set's)
    if dt < MIN_DT:
        raise InputError(f"the event needs a sample step of {dt:.3g} s, below {MIN_DT:g} s: {cause}")
    wanted = duration / dt
    steps = max(int(math.ceil(wanted - 1e-9)), 1) if wanted <= MAX_SAMPLES else MAX_SAMPLES + 1
    if default_dt and _on_ladder(steps) <= MAX_SAMPLES:            # uniform, at most dt apart
        steps = _on_ladder(steps)
    elif refined and _on_ladder(steps, REFINED_LADDER) <= MAX_SAMPLES:   # each set's own contact: coarse
        steps = _on_ladder(steps, REFINED_LADDER)                  # rungs, so that a batch's sets share a few grids
    if steps > MAX_SAMPLES:
        longest = min(time_scale / INPUT_STEPS, _longest_step(fastest), 1.0)
        if duration / longest > MAX_SAMPLES:                      # no dt serves: the case is too long
            raise InputError(f"the event lasts {duration:.4g} s: even at the longest step its contacts and inputs "
                             f"allow ({_floor3(longest):g} s) that is {duration / longest:.3g} samples, more than "
                             f"{MAX_SAMPLES}; give a shorter case (a shorter road, a faster speed), or a shorter "
                             "duration where no road sets it")
        raise InputError(f"{max(wanted, steps):.3g} samples of {dt:g} s over {duration:g} s: more than "
                         f"{MAX_SAMPLES}; give dt between {_ceil4(duration / MAX_SAMPLES):g} s and "
                         f"{_floor3(longest):g} s, or a shorter duration")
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


LADDER = 32          # step counts per octave of the default grid
REFINED_LADDER = 4   # ... of a study's sample interval made finer for a set's fastest contact


def _on_ladder(steps: int, rungs: int = LADDER) -> int:
    """``steps`` rounded up to the next of ``rungs`` counts per octave (a power of two; at most
    1/rungs more), so that parameter sets whose highest modes lie close share one sample grid, and
    the fit of its inputs."""
    unit = 1 << max(steps.bit_length() - rungs.bit_length(), 0)
    return -(-steps // unit) * unit


def _with_state_forms(setup, band_hz):
    """The setup with each mount without a state form replaced by its Maxwell approximation over
    ``band_hz`` (as :func:`isoride.analysis.timeresp.time_response` does)."""
    from ..mounts import with_state_forms

    axes, notes = with_state_forms(setup.plant.mounts, band_hz)
    return dataclasses.replace(setup, plant=dataclasses.replace(setup.plant, mounts=axes),
                               mount_approximations=notes)
