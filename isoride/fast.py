"""Batched FRF and PSD over many parameter sets (the design-study hot path).

Routes: ``"numpy"`` (a batched solve per parameter set) and, where built, ``"c"``. The batch
is streamed: with ``rms_only`` memory stays bounded whatever the batch size.
"""
from __future__ import annotations

import numpy as np

from .frf import transmissibility, wheelbase_filter
from .psd import integrate_rms

__all__ = ["frf_batch", "psd_batch"]


def _wheelbase_index(model):
    return model.parameter_names.index("p")


def frf_batch(model, f_hz, params, kind="acceleration", speed=None) -> np.ndarray:
    """(B, N, n, 2), or (B, N, n) with ``speed``."""
    mats = model.matrices(params)
    ip = _wheelbase_index(model)
    w2 = (2 * np.pi * f_hz) ** 2
    out = []
    for b in range(params.shape[0]):
        T = transmissibility(mats.M[b], mats.C[b], mats.K[b], mats.Khat[b], mats.Chat[b], f_hz)
        if kind == "acceleration":
            T = -w2[:, None, None] * T
        if speed is not None:
            T = wheelbase_filter(T, f_hz, speed, params[b, ip])
        out.append(T)
    return np.stack(out)


def psd_batch(model, f_hz, params, speed, spectrum, rms_only=False, chunk=64):
    """Acceleration PSD (B, N, n) and rms (B, n); ``values`` is None with ``rms_only``."""
    Gz = spectrum.temporal(f_hz, speed)
    B = params.shape[0]
    rms = np.empty((B, len(model.dofs)))
    values = None if rms_only else np.empty((B, f_hz.size, len(model.dofs)))
    for start in range(0, B, chunk):
        part = params[start:start + chunk]
        H = frf_batch(model, f_hz, part, kind="acceleration", speed=speed)
        with np.errstate(invalid="ignore"):
            S = np.where(f_hz[None, :, None] > 0, np.abs(H) ** 2 * Gz[None, :, None], 0.0)
        rms[start:start + len(part)] = integrate_rms(f_hz, S, axis=1)
        if values is not None:
            values[start:start + len(part)] = S
    return values, rms
