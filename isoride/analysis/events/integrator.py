"""The integration of one plant through its contact states: exact steps of the matrix exponential,
each change of contact state located on the exact solution, and the energy balance."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.errors import InputError
from .plant import Plant, _Mode, _gap, _mount_coordinates, _run_problem, _states_at, _steps_refused


MAX_EVENTS = 20000         # changes of contact state before the contacts count as chattering


_CHUNK = 1024              # steps integrated before their events are looked for


_NODES = (1 - np.cos((2 * np.arange(4) + 1) * np.pi / 8)) / 2           # interior Chebyshev points of [0, 1]


_FIT = np.linalg.inv(_NODES[:, None] ** np.arange(4)[None, :])          # values at the nodes -> s^j coefficients


_FACT = np.array([1.0, 1.0, 2.0, 6.0])


_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(6)


_GAUSS_X, _GAUSS_W = (_GAUSS_X + 1) / 2, _GAUSS_W / 2                     # on [0, 1]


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


def _locate(fun, lo, hi, f_lo, f_hi, tol):
    """(lo, hi) bracketing the first turn of ``fun`` positive, f(lo) <= 0 < f(hi), hi - lo about
    ``tol`` (Brent's method, then the bracket's positive end). Where Brent's root is not past the
    turn (a value of exactly 0, the rounding of a penetration at the instant a contact began), or
    f(lo) is exactly 0, the first point past it, by steps doubling from it, and the bracket halved
    down to ``tol``."""
    from scipy.optimize import brentq

    if f_hi <= 0:
        return lo, lo
    if f_lo == 0:                      # a root at lo itself: the turn is past it
        r = lo
    else:
        r = brentq(fun, lo, hi, xtol=tol, rtol=4 * np.finfo(float).eps, maxiter=200)
        if fun(r) > 0:
            return max(lo, r - tol), r
    a, b, step = r, hi, tol
    while r + step < hi:
        if fun(r + step) > 0:
            b = r + step
            break
        a, step = r + step, 2 * step
    for _ in range(200):                   # (a bound: a midpoint may round to an end)
        if b - a <= tol:
            break
        mid = a + (b - a) / 2
        if fun(mid) > 0:
            b = mid
        else:
            a = mid
    return a, b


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
    why = _run_problem(plant, times, x0, state0, signals)
    if why:
        raise InputError(why)
    times = np.asarray(times, float)
    why = _steps_refused(plant, times, "the longest step")
    if why:
        raise InputError(why)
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
    rates_after = {}      # sample index -> u' just after it: a change at a step's start, where u' may jump
    steps = []            # (mode state, t0, h, x0, U, UD) for the energy quadrature
    events, last, live = [], {}, 0    # the changes (None: undone), each contact's last (t, old, index), their count
    stuck = (None, 0)                 # (time, changes there): changes that do not advance time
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
        new, now = list(state), t0[first] + tau
        stuck = (now, stuck[1] + 1) if stuck[0] is not None and now - stuck[0] <= tol_t else (now, 1)
        if stuck[1] > _STUCK:
            raise InputError(f"{contacts[changes[0][0]].name!r} changes state {_STUCK} times at t = {now:.9g} s "
                             "without time advancing (a progressive spring whose segments the penetration crosses "
                             "faster than the time resolution? widen them)")
        for ci, s, pen in changes:                    # one per contact
            t_last, old, index = last.get(ci, (-np.inf, None, None))
            if now - t_last <= tol_t and old == s:    # undone at once (rounding at a root): no change
                events[index], last[ci] = None, (-np.inf, None, None)
                live -= 1
            else:
                last[ci] = (now, state[ci], len(events))
                events.append((now, ci, state[ci], s, pen))
                live += 1
            new[ci] = s
        if live > max_events:
            raise InputError(f"more than {max_events} changes of contact state, the last at t = {now:.6g} s "
                             f"on {contacts[changes[0][0]].name!r}: the contacts chatter "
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
        if tau == 0:                                  # its inputs too: the rate the step starts with
            rates_after[len(out_t) - 1] = UD[first][0]
    events = [e for e in events if e is not None]
    t_out = np.array(out_t)
    u, ud = signals(t_out)
    for k, rate in rates_after.items():
        ud[k] = rate
    traj_energy = _energy(plant, mode_of, steps, events, np.array(out_x), tuple(out_s), u) if energy else {}
    return Trajectory(t_out, np.array(out_x), u, ud,
                      np.array(out_s, dtype=int).reshape(len(out_s), len(contacts)), tuple(events), traj_energy)


_STUCK = 256          # changes of contact state at one instant (within the time tolerance) before a refusal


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
            deepest = r.x
            pen_of = lambda tau: float(gap_at(tau)[0][ci])  # noqa: E731
            # in, but past the deepest point, where a damper pulls: the contact is on the rise
            if not fun(deepest) > 0 and pen_of(deepest) > 0 >= pen_of(0.0):
                deepest = _locate(pen_of, 0.0, deepest, pen_of(0.0), pen_of(deepest), tol)[1]
            if not fun(deepest) > 0:
                continue
            lo, hi = _locate(fun, 0.0, deepest, f0, fun(deepest), tol)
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
