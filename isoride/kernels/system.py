"""The numeric form every analysis works on: M, C, K, Khat, Chat and what names them.

A :class:`LinearSystem` can come from a model (``model.system()``, which names its DOFs and
their units from the model's mechanism) or be built by hand (the tests build single- and
two-DOF systems with known closed forms this way).

A system may carry frequency-dependent isolator axes (:class:`MountAxis`): the matrices hold
each as a spring k beside a damper c on its elongation e = a^T q, and the axis' law K*(w)
replaces k + i w c. Where every such law has a state form (Maxwell, hydraulic), the state
vector is x = [q, qd, z], z the mounts' internal states, and the state matrix is exact.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..core.mechanism import standard_mechanism

__all__ = ["LinearSystem", "MountAxis", "mount_state_matrix", "mount_force_map", "default_dof_units", "as_system", "frequency_grid", "default_grid", "check_speed", "check_frequencies",
           "DEFAULT_BAND_HZ", "DEFAULT_POINTS", "MAX_SPEED", "MIN_SPEED", "MAX_POINTS", "MAX_FREQUENCY_HZ",
           "transmissibility", "wheelbase_delay", "wheelbase_filter", "integrate_rms"]


# The unit of each DOF of the paper's motorcycle (every body, the powertrain's too).
_PAPER_DOF_UNITS = {d.name: d.unit for b in standard_mechanism("paper", True, 1).bodies for d in b.dofs}


def default_dof_units(dofs) -> tuple:
    """Units for DOFs named without them (a hand-built system): those of the paper's motorcycle's
    DOFs of the same names, m for any other."""
    return tuple(_PAPER_DOF_UNITS.get(d, "m") for d in dofs)


@dataclass(frozen=True)
class MountAxis:
    """A frequency-dependent isolator axis: elongation e = a^T q, held in the matrices as k and c,
    whose law (an :class:`isoride.analysis.mounts.Mount`) gives K*(w) and, where it has one,
    its state form (f = d0 e + d1 e' + c^T z, z' = A z + b e)."""

    name: str               # e.g. "front y"
    a: np.ndarray           # (n,)
    k: float                # N/m
    c: float                # N*s/m
    law: object

    @property
    def model(self) -> str:
        return self.law.model

    @property
    def state_form(self):
        return self.law.state_form

    def stiffness(self, w):
        """K* (complex N/m) at w rad/s."""
        return self.law.dynamic_stiffness(w)


@dataclass(frozen=True)
class LinearSystem:
    """``M qdd + C qd + K q = Khat u + Chat ud``; u = (front, rear) road displacement.

    ``dof_units`` default: :func:`default_dof_units`; ``dof_descriptions`` default: the DOF names;
    ``mounts``: its frequency-dependent isolator axes (:class:`MountAxis`), none by default.
    """

    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    Khat: np.ndarray
    Chat: np.ndarray
    dofs: tuple
    wheelbase: float
    dof_units: tuple = ()
    dof_descriptions: tuple = ()
    name: str = ""
    mounts: tuple = ()

    def __post_init__(self):
        n = len(self.dofs)
        for key, shape in (("M", (n, n)), ("C", (n, n)), ("K", (n, n)), ("Khat", (n, 2)), ("Chat", (n, 2))):
            a = np.asarray(getattr(self, key), dtype=float)
            if a.shape != shape:
                raise InputError(f"{key} must have shape {shape}, got {a.shape}")
            object.__setattr__(self, key, a)
        if not self.dof_units:
            object.__setattr__(self, "dof_units", default_dof_units(self.dofs))
        elif len(self.dof_units) != n:
            raise InputError(f"dof_units must name one unit per DOF ({n}), got {len(self.dof_units)}")
        if not self.dof_descriptions:
            object.__setattr__(self, "dof_descriptions", tuple(self.dofs))

    @property
    def n(self) -> int:
        return len(self.dofs)

    @property
    def has_state_form(self) -> bool:
        """Whether every mount axis has a state form (true without mounts)."""
        return all(m.state_form is not None for m in self.mounts)

    @property
    def internal_states(self) -> tuple:
        """(name, unit) of each mount state z, in the order of the state vector."""
        self._require_state_form()
        return tuple((f"{m.name.replace(' ', '_')}_{s}", u) for m in self.mounts
                     for s, u in zip(m.state_form.states, m.state_form.units))

    def _require_state_form(self):
        for m in self.mounts:
            if m.state_form is None:
                raise InputError(f"isolator axis {m.name!r} has a {m.model} mount, which has no state form (no "
                                 "finite set of internal states): take a frequency response, or a Maxwell fit "
                                 "of it (isoride mount fit)")

    def stiffness_at(self, w) -> tuple:
        """K' (n, n) and C' (n, n) with each mount axis' k + i w c replaced by K*(w) at one real
        w > 0 rad/s: K' holds Re K*, C' holds Im K* / w (the equivalent viscous damper)."""
        K, C = self.K.copy(), self.C.copy()
        for m in self.mounts:
            Kw = complex(m.stiffness(w))
            aa = np.outer(m.a, m.a)
            K += (Kw.real - m.k) * aa
            C += (Kw.imag / w - m.c) * aa
        return K, C

    def state_matrix(self) -> np.ndarray:
        """A of Eq. 10: d/dt x = A x + inputs, x = [q, qd] (and the mounts' states z after them)."""
        n = self.n
        Minv = np.linalg.inv(self.M)
        if not self.mounts:
            return np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ self.K, -Minv @ self.C]])
        self._require_state_form()
        return mount_state_matrix(Minv, self.K, self.C, self.mounts)

    def state_input_matrices(self) -> tuple:
        """Bu, Bud (n_states, 2) with d/dt x = A x + Bu u + Bud ud (the road and its rate)."""
        Minv = np.linalg.inv(self.M)
        n, ns = self.n, 2 * self.n + len(self.internal_states if self.mounts else ())
        Bu, Bud = np.zeros((ns, 2)), np.zeros((ns, 2))
        Bu[n:2 * n], Bud[n:2 * n] = Minv @ self.Khat, Minv @ self.Chat
        return Bu, Bud


def mount_state_matrix(Minv, K, C, mounts) -> np.ndarray:
    """The state matrix of x = [q, qd, z] with the mounts' states z, from M^-1 and K, C that
    hold each mount axis as its k and c (:class:`MountAxis`, each with a state form)."""
    n = K.shape[0]
    K, C = K.copy(), C.copy()
    for m in mounts:
        aa = np.outer(m.a, m.a)
        K += (m.state_form.d0 - m.k) * aa
        C += (m.state_form.d1 - m.c) * aa
    nz = sum(m.state_form.b.size for m in mounts)
    A = np.zeros((2 * n + nz, 2 * n + nz))
    A[:n, n:2 * n] = np.eye(n)
    A[n:2 * n, :n], A[n:2 * n, n:2 * n] = -Minv @ K, -Minv @ C
    at = 2 * n
    for m in mounts:
        form = m.state_form
        z = slice(at, at + form.b.size)
        A[n:2 * n, z] = -Minv @ np.outer(m.a, form.c)        # the states' force c^T z along a
        A[z, :n] = np.outer(form.b, m.a)                     # z' = A z + b a^T q
        A[z, z] = form.A
        at += form.b.size
    return A


def mount_force_map(n, mounts) -> np.ndarray:
    """F (r, 2 n + n_z) with F x each mount's force beyond the k e + c e' its axis holds in K and C,
    x = [q, qd, z]: (d0 - k) e + (d1 - c) e' + c^T z (each :class:`MountAxis` with a state form)."""
    nz = sum(m.state_form.b.size for m in mounts)
    F = np.zeros((len(mounts), 2 * n + nz))
    at = 2 * n
    for j, m in enumerate(mounts):
        form, size = m.state_form, m.state_form.b.size
        F[j, :n], F[j, n:2 * n] = (form.d0 - m.k) * m.a, (form.d1 - m.c) * m.a
        F[j, at:at + size] = form.c
        at += size
    return F


def as_system(obj, params=None) -> LinearSystem:
    """A LinearSystem from a Model (at ``params``) or a LinearSystem itself."""
    if isinstance(obj, LinearSystem):
        if params is not None:
            raise InputError("params only apply to a Model, not to a LinearSystem")
        return obj
    if not callable(getattr(obj, "system", None)):
        raise InputError(f"expected an isoride Model or LinearSystem, got {type(obj).__name__}")
    return obj.system(params)


# One band and grid for every quantity integrated over frequency (rms, comfort): ISO 2631-1's
# 0.5-80 Hz band, log-spaced. With 1000 points the seat a_v of kaul2019 is within 2e-6 of a
# 20,000-point grid's.
DEFAULT_BAND_HZ = (0.5, 80.0)
DEFAULT_POINTS = 1000
MAX_SPEED = 200.0   # m/s: beyond any motorcycle, and keeps the wheelbase phase representable
MIN_SPEED = 0.1     # m/s: below it the road barely moves and the wheelbase delay is minutes long
MAX_FREQUENCY_HZ = 1e7   # beyond any ride, engine or structural frequency; keeps w^2 M far from overflow


def default_grid() -> np.ndarray:
    """The default frequency grid (Hz): :data:`DEFAULT_POINTS` log-spaced over :data:`DEFAULT_BAND_HZ`."""
    return np.geomspace(*DEFAULT_BAND_HZ, DEFAULT_POINTS)


def frequency_grid(fmin: float, fmax: float, points: int, log: bool = True) -> np.ndarray:
    """A frequency grid in Hz, checked: 0 <= fmin < fmax (fmin > 0 on a log grid), points >= 2.

    Parameters
    ----------
    fmin, fmax : float
        Band edges, in Hz.
    points : int
        Number of grid points (at most :data:`MAX_POINTS`).
    log : bool
        Log-spaced (default) or linear.
    """
    if not (np.isfinite(fmin) and np.isfinite(fmax)):
        raise InputError(f"fmin and fmax must be finite, got {fmin}, {fmax}")
    if fmin >= fmax:
        raise InputError(f"fmin must be below fmax, got fmin={fmin:g} Hz, fmax={fmax:g} Hz")
    if isinstance(points, bool) or int(points) != points or points < 2:
        raise InputError(f"the grid needs at least 2 points (an integer), got {points!r}")
    if points > MAX_POINTS:
        raise InputError(f"the grid may have at most {MAX_POINTS} points, got {points}")
    if log:
        if fmin <= 0:
            raise InputError(f"a log grid needs fmin > 0, got {fmin:g} Hz (use a linear grid)")
        return np.geomspace(fmin, fmax, int(points))
    if fmin < 0:
        raise InputError(f"fmin must not be negative, got {fmin:g} Hz")
    return np.linspace(fmin, fmax, int(points))


MAX_POINTS = 1_000_000


def _real_array(x, what: str) -> np.ndarray:
    """``x`` as a float array; complex, strings, None and objects are an InputError."""
    try:
        a = np.asarray(x)
    except Exception as exc:  # ragged lists and the like
        raise InputError(f"{what} must be an array of real numbers ({exc})") from None
    if a.dtype.kind not in "biuf":
        kind = "complex" if a.dtype.kind == "c" else f"{a.dtype} values"
        raise InputError(f"{what} must be real numbers, got {kind}")
    return a.astype(float, copy=False)


def check_frequencies(f_hz) -> np.ndarray:
    """A frequency grid (Hz) as given: 1-D, real, finite, in 0 to :data:`MAX_FREQUENCY_HZ` and
    strictly increasing."""
    f = _real_array(f_hz, "f_hz")
    if f.ndim != 1 or f.size == 0:
        raise InputError(f"f_hz must be a non-empty 1-D array, got shape {f.shape}")
    if f.size > MAX_POINTS:
        raise InputError(f"f_hz may have at most {MAX_POINTS} points, got {f.size}")
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise InputError("f_hz must be finite and non-negative")
    if f.max() > MAX_FREQUENCY_HZ:
        raise InputError(f"f_hz must lie between 0 and {MAX_FREQUENCY_HZ:g} Hz, got up to {f.max():g} Hz")
    if np.any(np.diff(f) <= 0):
        raise InputError("f_hz must be strictly increasing (sort it and drop repeats)")
    return f


def check_speed(speed) -> float:
    """Forward speed in m/s: a real number with :data:`MIN_SPEED` <= speed <= :data:`MAX_SPEED`."""
    if isinstance(speed, bool) or not isinstance(speed, (int, float, np.integer, np.floating)):
        raise InputError(f"speed must be a number in m/s, got {speed!r}")
    v = float(speed)
    if not MIN_SPEED <= v <= MAX_SPEED:     # also NaN
        raise InputError(f"speed must be between {MIN_SPEED:g} and {MAX_SPEED:g} m/s, got {speed!r}")
    return v


def transmissibility(M, C, K, Khat, Chat, f_hz, mounts=()) -> np.ndarray:
    """T of Eq. 9 for one system, shape (len(f_hz), n, 2), by a solve per frequency; ``mounts``
    (:class:`MountAxis`): each axis' k + i w c in the matrices replaced by its K*(w)."""
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    Z = K[None] - (w**2)[:, None, None] * M[None] + 1j * w[:, None, None] * C[None]
    for m in mounts:
        Z = Z + (m.stiffness(w) - (m.k + 1j * w * m.c))[:, None, None] * np.outer(m.a, m.a)[None]
    rhs = Khat[None] + 1j * w[:, None, None] * Chat[None]
    return np.linalg.solve(Z, rhs)


def wheelbase_delay(f_hz, speed, wheelbase) -> np.ndarray:
    """The rear road input as a phasor of the front one, e^(-i w p/V): the rear tyre meets the
    front's road p/V seconds later.

    Parameters
    ----------
    f_hz : array_like, shape (N,)
        Frequencies, Hz (w = 2 pi f).
    speed : float
        Forward speed V, m/s.
    wheelbase : float or array_like, shape (B,)
        Wheelbase p, m; one per parameter set of a batch.

    Returns
    -------
    ndarray, complex, shape (N,) or (B, N)
        Its derivative by the wheelbase is -i w/V times it.
    """
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    return np.exp(-1j * np.multiply.outer(np.asarray(wheelbase, dtype=float) / speed, w))


def wheelbase_filter(H, f_hz, speed, wheelbase) -> np.ndarray:
    """Fold front and rear columns with the rear delay p/V: (..., N, n, 2) -> (..., N, n)."""
    return H[..., 0] + H[..., 1] * wheelbase_delay(f_hz, speed, wheelbase)[:, None]


def integrate_rms(f_hz, S, axis=-2) -> np.ndarray:
    """sqrt of the integral of S over f (trapezoid rule) along ``axis``."""
    return np.sqrt(np.trapezoid(S, f_hz, axis=axis))


