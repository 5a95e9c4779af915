"""The static equilibrium with the contacts at a load case's start, set by set or for many sets at
once."""
from __future__ import annotations

import math

import numpy as np

from ...core.errors import InputError
from .plant import _Mode, _gap, _padded_slopes, _rest_state, _states_at


def _static_key(plant, u0) -> tuple:
    """The memo key of ``plant``'s static state under the constant inputs ``u0``."""
    return ("static", id(plant), np.asarray(u0, float).tobytes())


def _unsettled(plant, states) -> str:
    """Why the contact states ``states`` (the iteration's, in order) found no static equilibrium: the
    contacts whose state changes among them, named."""
    names = [c.name for i, c in enumerate(plant.contacts) if len({st[i] for st in states}) > 1] or \
        [c.name for c in plant.contacts]              # (the damped steps stalled in one state)
    return ("no static equilibrium with the contacts at the start of the load case (t = 0): the state of "
            + ", ".join(repr(n) for n in names) + " does not settle (in and out by turns as the preload is "
            "solved with each contact state)")


def _state_of(plant, q, u0) -> tuple:
    """The contact state at rest at q under u0: each contact's segment where it penetrates, else -1."""
    pen, _ = _gap(plant, q, np.zeros(plant.n), u0, np.zeros_like(u0))
    return tuple(int(c.segment(p)) if p > 0 else -1 for c, p in zip(plant.contacts, pen))


def _solved_in(plant, state, u0) -> np.ndarray:
    """q of the linear balance of contact state ``state`` under u0; an InputError where it is singular."""
    mode = _Mode(plant, state)
    try:
        return np.linalg.solve(mode.K, mode.Bk @ u0 + mode.f0)
    except np.linalg.LinAlgError:
        off = [c.name for c, s in zip(plant.contacts, state) if c.baseline and s < 0]
        raise InputError("no static equilibrium under the load case's inputs: the stiffness is singular with "
                         + (", ".join(off) + " off the ground" if off else "the contacts as they are")) from None


def _out_of_balance(plant, q, u0) -> float:
    """The size of the static balance's residual at q (the linear balance of the contact state q is
    in: continuous in q, as every spring starts from zero force)."""
    mode = _Mode(plant, _state_of(plant, q, u0))
    return float(np.linalg.norm(mode.K @ q - mode.Bk @ u0 - mode.f0))


def _damped(plant, q, u0, tried):
    """The static equilibrium from q where the contact states' plain iteration runs in a cycle:
    Newton's steps on the piecewise-linear balance (each the solution in the contact state q is in),
    each halved until it reduces the residual. ``tried``: the states so far, for the message."""
    size = _out_of_balance(plant, q, u0)
    for _ in range(200):
        state = _state_of(plant, q, u0)
        full = _solved_in(plant, state, u0)
        if _state_of(plant, full, u0) == state:
            return full, state
        tried.append(state)
        step, alpha = full - q, 1.0
        while alpha > 2.0 ** -40:
            trial = q + alpha * step
            trial_size = _out_of_balance(plant, trial, u0)
            if trial_size < (1 - 1e-4 * alpha) * size:
                break
            alpha /= 2
        else:
            break
        q, size = trial, trial_size
    raise InputError(_unsettled(plant, tried[-8:]))


MAX_TRIED = 4096     # contact states tried one by one at most, where the iterations find none


def _tried_outright(plant, u0):
    """The static equilibrium by trying every contact state (each contact out or on one of its
    segments) until one is consistent, the rest state's neighbours first: where the iterations
    find none (a stiffness singular in the states they meet, or damped steps that stall). None
    where there are more than MAX_TRIED states or none is consistent."""
    import itertools

    choices = [(-1,) + tuple(range(c.segments)) for c in plant.contacts]
    if math.prod(len(c) for c in choices) > MAX_TRIED:
        return None
    rest = _rest_state(plant.contacts)
    for state in sorted(itertools.product(*choices), key=lambda st: sum(a != b for a, b in zip(st, rest))):
        try:
            q = _solved_in(plant, state, u0)
        except InputError:                             # singular in this state
            continue
        if _state_of(plant, q, u0) == state:
            return q, state
    return None


def _static_state(plant, u0, memo=None):
    """The static equilibrium (q, state) under the constant inputs u0, contacts included (their
    springs), by iterating the contact states (and, should that run in a cycle, by damped Newton
    steps on the balance); qd = 0. ``memo``: a dict where :func:`_static_states` may have put it."""
    if memo is not None:
        found = memo.get(_static_key(plant, u0))
        if found is not None:
            if isinstance(found[0], InputError):          # none there, and why
                raise InputError(str(found[0]))
            return found[0]
    state = _rest_state(plant.contacts)
    tried = [state]                                    # the states tried, in order
    try:
        for _ in range(64):
            q = _solved_in(plant, state, u0)
            if not plant.contacts:
                return q, state
            new = _state_of(plant, q, u0)
            if new == state:
                return q, state
            if new in tried:                           # a cycle
                return _damped(plant, q, u0, tried)
            tried.append(new)
            state = new
        return _damped(plant, q, u0, tried)
    except InputError:                                 # singular where the iteration went, or stalled
        if not plant.contacts:
            raise
        found = _tried_outright(plant, u0)
        if found is None:
            raise
        return found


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
    slopes = _padded_slopes(pens, forces)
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
