"""Acceleration PSD of every DOF on a random road (Eq. 13):

    S_i(f) = |H*_i(f, V)|^2 G_z(f),   G_z(f) = Gd(f/V) / V   (one-sided, per Hz)

with rms values by integration over the grid (trapezoid rule).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .frf import frf
from .roads import RoadSpectrum, road_spectrum
from ..kernels.system import check_frequencies, check_speed, integrate_rms

__all__ = ["PSDResult", "psd"]


@dataclass(frozen=True)
class PSDResult:
    f_hz: np.ndarray
    values: np.ndarray       # (N, n_dof) [or (B, N, n_dof)]: (m/s²)²/Hz, (rad/s²)²/Hz
    rms: np.ndarray          # (n_dof,) [or (B, n_dof)]: m/s², rad/s²
    speed: float
    road: RoadSpectrum
    dofs: tuple
    dof_units: tuple

    def unit(self, i) -> str:
        return f"({self.dof_units[i]}/s²)²/Hz"

    def peak_hz(self) -> np.ndarray:
        return self.f_hz[np.argmax(self.values, axis=-2)]

    def to_dict(self) -> dict:
        return {"dofs": list(self.dofs), "speed": self.speed, "road": self.road.label,
                "gd_n0": self.road.gd_n0, "waviness": self.road.waviness, "f_hz": self.f_hz,
                "values": self.values, "rms": self.rms, "peak_hz": self.peak_hz(),
                "units": [self.unit(i) for i in range(len(self.dofs))]}

    def csv_rows(self):
        return ["f_hz", *self.dofs], [[f, *row] for f, row in zip(self.f_hz, self.values)]

    def plot(self, dofs=None, ax=None, label=None):
        from ..present.plots import plot_psd

        return plot_psd(self, dofs=dofs, ax=ax, label=label)


def psd(model_or_system, f_hz, speed, road="A", params=None, rms_only=False, route="auto",
        threads=None) -> PSDResult:
    """Acceleration PSD of every DOF at ``speed`` (m/s) on ``road`` (ISO 8608 class or spectrum).

    With ``params`` of shape (B, P), values are (B, N, n_dof) and rms (B, n_dof), computed by
    ``route`` ("auto": C where it builds, else NumPy modal superposition; see
    :mod:`isoride.fast`) on ``threads`` threads; ``rms_only`` keeps memory bounded.
    """
    f = check_frequencies(f_hz)
    v = check_speed(speed)
    spectrum = road_spectrum(road)
    if params is not None and np.ndim(params) == 2:
        from ..kernels.routes import psd_batch

        values, rms = psd_batch(model_or_system, f, np.asarray(params, float), v, spectrum,
                                rms_only=rms_only, route=route, threads=threads)
        m = model_or_system
        return PSDResult(f, values, rms, v, spectrum, m.dofs, m.dof_units)
    H = frf(model_or_system, f, kind="acceleration", speed=v, params=params)
    S = np.abs(H.values) ** 2 * spectrum.acceleration_input(f, v)[:, None]
    return PSDResult(f, S, integrate_rms(f, S, axis=0), v, spectrum, H.dofs, H.dof_units)
