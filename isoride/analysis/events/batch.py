"""Many parameter sets at once by the C integrator (csrc/isoride_events.c): their plants' arrays,
the blocks' modal data, and each set's peaks."""
from __future__ import annotations

import dataclasses
import threading
from dataclasses import dataclass

import numpy as np

from ...core.errors import InputError
from ...core.limits import check_allocation
from .integrator import MAX_EVENTS, _fit, _nominal_step, _snapped
from .plant import _Mode, _contact_states, _gap_rows, _rest_state, _run_problem, _states_at, _steps_refused
from .prepare import (_ContactArrays, _SetupPlan, _batch_statics, _case_key, _contact_arrays, _contact_hz, _context,
                      _grid_steps, _maps_refused, _prepared, _setup, _setup_plan, _signals_at, _snubbed, _times,
                      _timing)
from .results import _case_peaks_of, _peaks_python
from .statics import _static_batch, _static_key, _static_states


def _tracked_rows(setup):
    """The isolators' deflections (their own axes) as rows on the state and the inputs:
    (Tx (R, ns), Tu, Tud (R, m)) in the order iso1 x, iso1 y, iso2 x ..., or None where a row
    reads the accelerations."""
    from ...kernels.system import mount_force_map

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
_FITS_LOCK = threading.Lock()   # a local Dask cluster's threads share it


_FITS_KEPT = 64      # grids: a study's load cases, each on a few grids (its sets' highest modes)


_FITS_BYTES = 64e6   # a fit larger than this is not kept; nor more than four times this in all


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
    with _FITS_LOCK:
        fit = _FITS.get(key)
    if fit is None:
        fit = fitted()                                  # (outside the lock: two threads may both fit)
        size = _fit_bytes(fit)
        if size <= _FITS_BYTES:
            with _FITS_LOCK:
                while _FITS and (len(_FITS) >= _FITS_KEPT
                                 or size + sum(map(_fit_bytes, _FITS.values())) > 4 * _FITS_BYTES):
                    _FITS.pop(next(iter(_FITS)))
                _FITS[key] = fit
    return fit


def _fit_bytes(fit):
    return sum(np.asarray(x).nbytes for x in fit[0])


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
    if not plants:
        raise InputError("batch_peaks takes one plant or more")
    first = plants[0]
    ns, k, m = first.ns, len(first.contacts), first.Bk.shape[1]
    if any(plant.ns != ns or len(plant.contacts) != k or plant.Bk.shape[1] != m for plant in plants):
        raise InputError("batch_peaks takes plants of one state size, one number of inputs and of contacts")
    B = len(plants)
    if not all(len(x) == B for x in (signals, times, x0, state0, tracked)):
        raise InputError(f"batch_peaks takes signals, times, x0, state0 and tracked for each of the {B} plants")
    if not isinstance(threads, (int, np.integer)) or isinstance(threads, bool) or threads < 1:
        raise InputError(f"threads must be a whole number of 1 or more, got {threads!r}")
    if stride is not None and not (isinstance(stride, (int, np.integer)) and stride >= 1 and stride & (stride - 1) == 0):
        raise InputError(f"stride must be a power of two (1: no blocks), got {stride!r}")
    R = np.shape(tracked[0][0])[0] if np.ndim(tracked[0][0]) == 2 else -1
    for j, (Tx, Tu, Tud) in enumerate(tracked):
        if np.shape(Tx) != (R, ns) or np.shape(Tu) != (R, m) or np.shape(Tud) != (R, m):
            raise InputError(f"tracked[{j}] must be Tx ({R}, {ns}), Tu and Tud ({R}, {m}) as the first plant's, "
                             f"got {np.shape(Tx)}, {np.shape(Tu)}, {np.shape(Tud)}")
    pairs_a = np.asarray(pairs)
    if pairs_a.size and (pairs_a.ndim != 2 or pairs_a.shape[1] != 2 or pairs_a.min() < 0 or pairs_a.max() >= R
                         or not np.issubdtype(pairs_a.dtype, np.integer)):
        raise InputError(f"pairs must be (P, 2) indices of the {R} tracked rows, got {pairs_a.tolist()}")
    for j, plant in enumerate(plants):
        why = _run_problem(plant, times[j], x0[j], state0[j]) or _steps_refused(plant, times[j],
                                                                               f"plant {j}'s longest step")
        if why:
            raise InputError(f"plant {j}: {why}" if not why.startswith("plant") else why)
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
    smax = max([c.segments for plant in plants for c in plant.contacts] or [1])   # the widest spring of any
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
    from ...kernels.eventkernel import EventArrays, c_events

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
    used = np.zeros(m, bool)                              # the inputs not zero throughout
    fits = {}
    for g, j in grid_of.values():
        t = np.asarray(times[j], float)
        fit, used_g = _fitted(keys[j], signals[j], t)
        bad = np.flatnonzero(~(np.isfinite(fit[3]).all(axis=-1) & np.isfinite(fit[4]).all(axis=-1)))
        if bad.size:
            raise InputError(f"plant {j}'s inputs are not finite at t = {t[bad[0]]:.6g} s (sample {int(bad[0])})")
        fits[g] = (t, fit)
        used |= used_g
    inputs = np.flatnonzero(used) if not used.all() else slice(None)    # only those, filled once
    mu = int(used.sum())
    arrays = EventArrays(
        **{name: fields[name] for name in ("A0", "Minv", "Bk", "Bc", "a", "b", "sign", "offset", "damping", "pens",
                                            "forces", "segments", "baseline")},
        steps=np.zeros(G, int), nominal=np.empty(G), times=np.zeros((G, N + 1)), U=np.zeros((G, N, 4, mu)),
        UD=np.zeros((G, N, 4, mu)), us=np.zeros((G, N + 1, mu)), uds=np.zeros((G, N + 1, mu)),
        grid=np.array([grid_of[key][0] for key in keys]), x0=x0, state0=state0, Tx=Tx, Tu=Tu, Tud=Tud,
        pairs=np.asarray(pairs, int).reshape(-1, 2), names=names, stride=int(stride))
    Bm = fields["Bm"]
    for g, (t, (nominal, U, UD, us, uds)) in fits.items():
        steps = t.size - 1                                # the rest of the rows is padding
        arrays.steps[g], arrays.times[g, :steps + 1], arrays.nominal[g] = steps, t, nominal
        arrays.U[g, :steps], arrays.UD[g, :steps] = U[..., inputs], UD[..., inputs]
        arrays.us[g, :steps + 1], arrays.uds[g, :steps + 1] = us[..., inputs], uds[..., inputs]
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
    zeros, and every product of the integrator shrinks with them. (The grids' inputs, U, UD, us
    and uds, are filled with the used ones alone.)"""
    if used.all():
        return arrays
    keep = np.flatnonzero(used)
    return dataclasses.replace(arrays, Bk=arrays.Bk[:, :, keep], Bc=arrays.Bc[:, :, keep], b=arrays.b[:, :, keep],
                               Tu=arrays.Tu[:, :, keep], Tud=arrays.Tud[:, :, keep])


BATCH_SETS = 128     # parameter sets per call of the C integrator: sets share a grid's inputs (about 2.6 MB for
                     # kaul2019's 8000 steps) where their wheelbase and highest mode agree; at worst 128 grids


def _peaks_c(model, lc, P, spec, threads, memo=None, dt=None) -> list:
    """Each set's :class:`CasePeaks` of one load case by the C integrator; ``memo``: a dict kept across
    the load cases of one call, holding what does not depend on the case (each set's setup, the
    blocks' modal data)."""
    if P.shape[0] > BATCH_SETS:
        return [peaks for start in range(0, P.shape[0], BATCH_SETS)
                for peaks in _peaks_c(model, lc, P[start:start + BATCH_SETS], spec, threads, memo, dt)]
    from ..transfer import signal_matrices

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
    top_hz: np.ndarray        # (B,) each set's bound on the highest undamped frequency of its contact states
    fastest: tuple            # (Hz (B,), contact index (B,)): each set's contact of the highest own frequency


def _batch_setup(model, P, spec, mats, statics):
    """The :class:`_BatchSetup` of the checked sets P from their matrices ``mats``
    (:func:`isoride.analysis.transfer.signal_matrices`, batched) and :func:`_batch_statics`;
    None where a set needs its own set-up, which then says what is wrong or takes what the batch
    does not: a mount with states, a set without a finite static state, output maps that cannot
    carry the contacts or whose deflections read the accelerations, a tyre without static load."""
    from ..mounts import frequency_dependent_axes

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
    top, fastest, which = _contact_hz(np.array([st[1] for st in statics]), Minv, K, ca)
    return _BatchSetup(plan, P, K, ca, fields, tracked, top, (fastest, which))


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
        fastest = (float(bs.fastest[0][b]), ca.names[bs.fastest[1][b]] if ca.names else "")
        steps, _ = _grid_steps(duration, float(bs.top_hz[b]), scale, dt, fastest)
        if (wb, steps) not in grids:                     # as _prepared checks each set, in their order
            check_allocation(8.0 * steps * (n_out + 4 * n + 12), f"the event ({steps} steps of its sample grid)")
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
