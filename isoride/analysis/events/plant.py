"""The contacts (snubbers, bump stops, tyre lift-off) on the linear model's matrices: the plant, and
its state matrices in each contact state."""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ...core.errors import InputError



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
        why = self._problem()
        if why:
            raise InputError(f"contact {self.name!r}: {why}")

    def _problem(self) -> str | None:
        """What is wrong with the contact's numbers, or None."""
        pens, forces = self.pens, self.forces
        if self.a.ndim != 1 or self.b.ndim != 1 or not (np.isfinite(self.a).all() and np.isfinite(self.b).all()):
            return "its rows a and b must be vectors of finite numbers"
        if self.sign not in (1, -1) or not np.isfinite(self.offset):
            return f"sign must be 1 or -1 and offset finite, got sign {self.sign!r}, offset {self.offset!r}"
        if not (np.isfinite(self.damping) and self.damping >= 0):
            return f"damping must be finite and 0 or more, got {self.damping!r}"
        if pens.ndim != 1 or pens.shape != forces.shape or pens.size < 2:
            return (f"its spring is two lists of one length, at least two points from (0, 0), got {pens.size} "
                    f"penetrations and {forces.size} forces")
        if not (np.isfinite(pens).all() and np.isfinite(forces).all()) or pens[0] != 0 or forces[0] != 0:
            return "its spring's points must be finite and start at (0, 0)"
        if np.any(np.diff(pens) <= 0):
            return f"its spring's penetrations must increase, got {pens.tolist()}"
        return None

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


STEPS_PER_CONTACT = 4   # steps per period of a contact's own mode, at least


def _padded_slopes(pens, forces) -> np.ndarray:
    """Each segment's rate of springs side by side, their points pens, forces (..., s + 1) padded
    with NaN past each spring's own: (..., s), 0 past a spring's own segments."""
    with np.errstate(invalid="ignore"):
        return np.nan_to_num((forces[..., 1:] - forces[..., :-1]) / (pens[..., 1:] - pens[..., :-1]))


def _contact_rates(a, Minv, K, pens, forces, baseline) -> tuple:
    """Per contact (B, k), from its rows a (B, k, n), the inverse masses Minv and stiffnesses K
    (B, n, n) and its spring's points pens, forces (B, k, s + 1) (NaN past its own), in (rad/s)^2:
    (added: k g, g = a M^-1 a^T and k its spring's stiffest segment, by which it can raise the
    largest eigenvalue of M^-1 K (Weyl's inequality; 0 for a tyre, whose leaving only removes
    stiffness); own: its own mode, the Rayleigh quotient of K + k a^T a at v = M^-1 a^T, the shape
    an impulse at the contact starts: (a M^-1 K M^-1 a^T) / g + k g). Exact for one mass; never
    above the contact state's highest mode, never below the stop and the structure's static
    stiffness at it against the mass it moves (Cauchy-Schwarz); a contact in lasts about half that
    mode's period."""
    stiffest = np.maximum(np.max(_padded_slopes(pens, forces), axis=-1, initial=0.0), 0.0)
    stiffest = np.where(np.asarray(baseline, bool)[None, :], 0.0, stiffest)
    v = np.einsum("bij,bcj->bci", Minv, a)                             # M^-1 a^T of each contact
    g = np.einsum("bci,bci->bc", a, v)
    local = np.einsum("bci,bij,bcj->bc", v, K, v) / np.where(g > 0, g, 1.0)
    return stiffest * g, np.where(g > 0, np.maximum(local, 0.0) + stiffest * g, 0.0)


def _floor3(x) -> float:
    """``x`` > 0 rounded down to three significant digits."""
    unit = 10.0 ** (np.floor(np.log10(x)) - 2)
    return float(np.floor(x / unit * (1 + 1e-12)) * unit)


def _run_problem(plant, times, x0, state0, signals=None) -> str | None:
    """What is wrong with a run's sample ``times``, start ``x0`` (or None) and contact states
    ``state0`` (or None) for ``plant``, and with its inputs at the samples where ``signals`` is
    given; or None."""
    t = np.asarray(times, float)
    if t.ndim != 1 or t.size < 2 or not np.isfinite(t).all():
        return f"the sample times must be at least two finite numbers in a row, got shape {t.shape}"
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = int(back[0]) + 1
        return f"the sample times must increase, got {t[k]:.17g} s after {t[k - 1]:.17g} s (sample {k})"
    if x0 is not None:
        x = np.asarray(x0, float)
        if x.shape != (plant.ns,) or not np.isfinite(x).all():
            return f"x0 must be {plant.ns} finite numbers (q, qd and the mounts' states), got shape {x.shape}"
    if state0 is not None:
        st = tuple(state0)
        if len(st) != len(plant.contacts) or not all(
                isinstance(s, (int, np.integer)) and -1 <= s < c.segments for s, c in zip(st, plant.contacts)):
            return (f"state0 must give each of the {len(plant.contacts)} contacts its state (-1 out, or its "
                    f"segment 0 .. {[c.segments - 1 for c in plant.contacts]}), got {st}")
    if signals is not None:
        u, ud = signals(t)
        bad = np.flatnonzero(~(np.isfinite(u).all(axis=-1) & np.isfinite(ud).all(axis=-1)))
        if bad.size:
            return f"the inputs are not finite at t = {t[bad[0]]:.6g} s (sample {int(bad[0])})"
    return None


def _steps_refused(plant, times, what) -> str | None:
    """:func:`_step_refused` for the longest step of the sample ``times`` given to ``plant``."""
    return _step_refused(plant.fastest_contact, float(np.diff(np.asarray(times, float)).max(initial=0.0)), what)


def _longest_step(fastest) -> float:
    """The longest step (s) the contact ``fastest`` (Hz, name) allows: a quarter of its own mode's
    period (inf without a contact)."""
    return 1.0 / (STEPS_PER_CONTACT * fastest[0]) if fastest[0] > 0 else np.inf


def _step_refused(fastest, h, what="a step"):
    """Why ``what`` of ``h`` s is too long for the contact ``fastest`` (Hz, name), or None: a contact
    lasts about half the period of its own mode (:func:`_contact_rates`), so a step longer than a
    quarter of it may hold a whole contact and miss its release."""
    hz, name = fastest
    longest = _longest_step(fastest)
    if h > (1 + 1e-9) * longest:
        return (f"{what} = {h:g} s is longer than a quarter of the period of {name}'s own mode ({hz:.4g} Hz: the "
                f"motion an impulse there starts), so a contact could be shorter than a step and be missed; give "
                f"{what} <= {_floor3(longest):g} s")
    return None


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
        M = self.M
        if M.ndim != 2 or M.shape[0] != M.shape[1] or M.shape[0] < 1:
            raise InputError(f"a plant's M must be square, got shape {M.shape}")
        n = M.shape[0]
        for key in ("C", "K"):
            if getattr(self, key).shape != (n, n):
                raise InputError(f"a plant's {key} must be {n} x {n} as M is, got shape {getattr(self, key).shape}")
        if self.Bk.ndim != 2 or self.Bk.shape[0] != n or self.Bc.shape != self.Bk.shape:
            raise InputError(f"a plant's Bk and Bc must be {n} x m alike, got shapes {self.Bk.shape}, {self.Bc.shape}")
        bad = [key for key in ("M", "C", "K", "Bk", "Bc") if not np.isfinite(getattr(self, key)).all()]
        if bad:
            raise InputError(f"a plant's {', '.join(bad)} must be finite")
        k, m = len(self.contacts), self.Bk.shape[1]
        for c in self.contacts:
            if c.a.size != n or c.b.size != m:
                raise InputError(f"contact {c.name!r}: its rows a and b must have the plant's {n} DOF and {m} "
                                 f"inputs, got {c.a.size} and {c.b.size}")
        rows = (np.array([c.a for c in self.contacts]).reshape(k, n),
                np.array([c.b for c in self.contacts]).reshape(k, m),
                np.array([c.sign for c in self.contacts], float), np.array([c.offset for c in self.contacts], float))
        object.__setattr__(self, "rows", rows)
        object.__setattr__(self, "Minv", np.linalg.inv(self.M))

    @property
    def n(self) -> int:
        return self.M.shape[0]

    @functools.cached_property
    def fastest_contact(self) -> tuple:
        """(Hz, name): the contact of the highest own frequency (:func:`_contact_rates`); (0, "") with none."""
        if not self.contacts:
            return 0.0, ""
        _, _, pens, forces = self.laws
        own = _contact_rates(self.rows[0][None], self.Minv[None], self.K[None], pens[None], forces[None],
                             [c.baseline for c in self.contacts])[1][0]
        c = int(own.argmax())
        return float(np.sqrt(own[c]) / (2 * np.pi)), self.contacts[c].name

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
        from ...kernels.system import mount_force_map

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
            from ...kernels.system import mount_state_matrix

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
        column = self.Bm @ F.T
        # The forcing's chain scaled to A's size, its start by as much (the same solution): a
        # column many orders above A (a large input) would cost the exponential A's accuracy.
        big, size = float(np.abs(column).max()), float(np.abs(self.A).max())
        scale = big / size if size > 0 and big > size else 1.0
        E[:n2, n2:] = column / scale
        E[n2 + 1, n2], E[n2 + 2, n2 + 1], E[n2 + 3, n2 + 2] = 1.0, 1.0, 1.0
        z0 = np.concatenate([x0, [scale, 0.0, 0.0, 0.0]])
        return (expm(E * tau) @ z0)[:n2]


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


def _mount_coordinates(plant, x):
    """(mount, y = [e, z] (..., 1 + m), e (...,)) of each mount at the states x (..., ns)."""
    n, at = plant.n, 2 * plant.n
    for m in plant.mounts:
        size = m.state_form.b.size
        e = x[..., :n] @ m.a
        yield m, np.concatenate([e[..., None], x[..., at:at + size]], axis=-1), e
        at += size
