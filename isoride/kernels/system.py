"""The numeric form every analysis works on: M, C, K, Khat, Chat and what names them.

A :class:`LinearSystem` can come from a model (``model.system()``) or be built by hand (the
tests build single- and two-DOF systems with known closed forms this way).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError

__all__ = ["LinearSystem", "as_system", "frequency_grid", "check_speed", "check_frequencies",
           "transmissibility", "wheelbase_filter", "integrate_rms"]


@dataclass(frozen=True)
class LinearSystem:
    """``M qdd + C qd + K q = Khat u + Chat ud``; u = (front, rear) road displacement."""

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

    def __post_init__(self):
        n = len(self.dofs)
        for key, shape in (("M", (n, n)), ("C", (n, n)), ("K", (n, n)), ("Khat", (n, 2)), ("Chat", (n, 2))):
            a = np.asarray(getattr(self, key), dtype=float)
            if a.shape != shape:
                raise ValueError(f"{key} must have shape {shape}, got {a.shape}")
            object.__setattr__(self, key, a)
        if not self.dof_units:
            object.__setattr__(self, "dof_units", tuple("rad" if d in ("theta", "gamma") else "m" for d in self.dofs))
        if not self.dof_descriptions:
            object.__setattr__(self, "dof_descriptions", tuple(self.dofs))

    @property
    def n(self) -> int:
        return len(self.dofs)

    def state_matrix(self) -> np.ndarray:
        """A of Eq. 10: d/dt [q, qd] = A [q, qd] + inputs."""
        n = self.n
        Minv = np.linalg.inv(self.M)
        return np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ self.K, -Minv @ self.C]])


def as_system(obj, params=None) -> LinearSystem:
    """A LinearSystem from a Model (at ``params``) or a LinearSystem itself."""
    if isinstance(obj, LinearSystem):
        if params is not None:
            raise TypeError("params only apply to a Model")
        return obj
    return obj.system(params)


def frequency_grid(fmin: float, fmax: float, points: int, log: bool = True) -> np.ndarray:
    """A frequency grid in Hz, checked: 0 <= fmin < fmax (fmin > 0 on a log grid), points >= 2."""
    if not (np.isfinite(fmin) and np.isfinite(fmax)):
        raise InputError(f"--fmin/--fmax must be finite, got {fmin}, {fmax}")
    if fmin >= fmax:
        raise InputError(f"fmin must be below fmax, got fmin={fmin:g} Hz, fmax={fmax:g} Hz")
    if points < 2:
        raise InputError(f"the grid needs at least 2 points, got {points}")
    if log:
        if fmin <= 0:
            raise InputError(f"a log grid needs fmin > 0, got {fmin:g} Hz (use --linear)")
        return np.geomspace(fmin, fmax, points)
    if fmin < 0:
        raise InputError(f"fmin must not be negative, got {fmin:g} Hz")
    return np.linspace(fmin, fmax, points)


def check_frequencies(f_hz) -> np.ndarray:
    f = np.asarray(f_hz, dtype=float)
    if f.ndim != 1 or f.size == 0:
        raise InputError(f"f_hz must be a non-empty 1-D array, got shape {f.shape}")
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise InputError("f_hz must be finite and non-negative")
    return f


def check_speed(speed) -> float:
    v = float(speed)
    if not np.isfinite(v) or v <= 0:
        raise InputError(f"speed must be positive (m/s), got {speed!r}")
    return v


def transmissibility(M, C, K, Khat, Chat, f_hz) -> np.ndarray:
    """T of Eq. 9 for one system, shape (len(f_hz), n, 2), by a solve per frequency."""
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    Z = K[None] - (w**2)[:, None, None] * M[None] + 1j * w[:, None, None] * C[None]
    rhs = Khat[None] + 1j * w[:, None, None] * Chat[None]
    return np.linalg.solve(Z, rhs)


def wheelbase_filter(H, f_hz, speed, wheelbase) -> np.ndarray:
    """Fold front and rear columns with the rear delay p/V: (..., N, n, 2) -> (..., N, n)."""
    w = 2 * np.pi * np.asarray(f_hz, dtype=float)
    delay = np.exp(-1j * w * wheelbase / speed)
    return H[..., 0] + H[..., 1] * delay[:, None]


def integrate_rms(f_hz, S, axis=-2) -> np.ndarray:
    """sqrt of the integral of S over f (trapezoid rule) along ``axis``."""
    return np.sqrt(np.trapezoid(S, f_hz, axis=axis))


