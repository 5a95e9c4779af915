"""Frequency responses to road input at the tyres.

Displacement transmissibility (Eq. 9):  T(w) = (K - w^2 M + i w C)^-1 (Khat + i w Chat)
Acceleration FRF (Eq. 11):              H(w) = -w^2 T(w)
Wheelbase filter (Eq. 12):              H*(w, V) = H(w) [1, exp(-i w p / V)]^T
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kernels.system import as_system, check_frequencies, check_speed, transmissibility, wheelbase_filter

__all__ = ["FRFResult", "frf", "KINDS"]

KINDS = ("displacement", "acceleration")


@dataclass(frozen=True)
class FRFResult:
    f_hz: np.ndarray
    values: np.ndarray       # (N, n, 2) per input, or (N, n) wheelbase-filtered; batch axis first
    kind: str
    dofs: tuple
    dof_units: tuple
    speed: float | None

    @property
    def filtered(self) -> bool:
        return self.speed is not None

    def unit(self, i) -> str:
        u = self.dof_units[i]
        return f"{u}/m" if self.kind == "displacement" else f"{u}/s²/m"

    def to_dict(self) -> dict:
        v = self.values
        return {"kind": self.kind, "dofs": list(self.dofs), "speed": self.speed, "f_hz": self.f_hz,
                "magnitude": np.abs(v), "phase_rad": np.angle(v),
                "inputs": None if self.filtered else ["front", "rear"]}

    def csv_rows(self):
        cols = ["f_hz"]
        inputs = [""] if self.filtered else ["_front", "_rear"]
        for d in self.dofs:
            for s in inputs:
                cols += [f"{d}{s}_mag", f"{d}{s}_phase_rad"]
        rows = []
        for k, f in enumerate(self.f_hz):
            v = self.values[k].reshape(len(self.dofs), -1)
            row = [f]
            for i in range(len(self.dofs)):
                for j in range(v.shape[1]):
                    row += [abs(v[i, j]), float(np.angle(v[i, j]))]
            rows.append(row)
        return cols, rows

    def plot(self, dofs=None, ax=None):
        from ..present.plots import plot_frf

        return plot_frf(self, dofs=dofs, ax=ax)


def frf(model_or_system, f_hz, kind="displacement", speed=None, params=None, route="auto",
        threads=None) -> FRFResult:
    """FRF of every DOF to the front and the rear tyre (or wheelbase-filtered, with ``speed``).

    Parameters
    ----------
    f_hz : array_like
        Frequencies, in Hz.
    kind : {"displacement", "acceleration"}
        Eq. 9 (m/m, rad/m) or Eq. 11 (m/s² per m, rad/s² per m).
    speed : float, optional
        Forward speed in m/s: returns H* of Eq. 12, shape (N, n).
    params : array_like, optional
        One parameter vector (P,) or a batch (B, P): a leading batch axis is added.
    route, threads
        For a batch: see :mod:`isoride.fast`.
    """
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    f = check_frequencies(f_hz)
    v = None if speed is None else check_speed(speed)
    if params is not None and np.ndim(params) == 2:
        return _frf_batch(model_or_system, f, kind, v, np.asarray(params, dtype=float), route, threads)
    sys = as_system(model_or_system, params)
    T = transmissibility(sys.M, sys.C, sys.K, sys.Khat, sys.Chat, f)
    if kind == "acceleration":
        T = -((2 * np.pi * f) ** 2)[:, None, None] * T
    if v is not None:
        T = wheelbase_filter(T, f, v, sys.wheelbase)
    return FRFResult(f, T, kind, sys.dofs, sys.dof_units, v)


def _frf_batch(model, f, kind, speed, params, route, threads):
    from ..kernels.routes import frf_batch

    values = frf_batch(model, f, params, kind=kind, speed=speed, route=route, threads=threads)
    return FRFResult(f, values, kind, model.dofs, model.dof_units, speed)
