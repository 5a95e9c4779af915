"""Ride comfort at the rider's seat (ISO 2631-1), from the acceleration PSDs.

Frequency weightings in analytic form (ISO 8041-1): H = H_h H_l H_t H_s with p = i 2 pi f.
Weighted rms a_w^2 = integral of |W|^2 G_a df over 0.5-80 Hz; total a_v = sqrt(sum k^2 a_w^2)
with seated comfort factors vertical 1, fore-aft 1, pitch 0.4 m/rad.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from .frf import frf
from .roads import road_spectrum
from ..kernels.system import check_speed

__all__ = ["WEIGHTINGS", "weighting", "ComfortResult", "comfort", "comfort_batch", "comfort_bands", "BANDS"]

INF = float("inf")
# name: (f1, f2, f3, f4, Q4, f5, Q5, f6, Q6), Hz
WEIGHTINGS = {
    "Wk": (0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91),
    "Wd": (0.4, 100.0, 2.0, 2.0, 0.63, INF, None, INF, None),
    "We": (0.4, 100.0, 1.0, 1.0, 0.63, INF, None, INF, None),
}
# ISO 2631-1 Annex C: (low, high, label); the bands overlap.
BANDS = ((0.0, 0.315, "not uncomfortable"), (0.315, 0.63, "a little uncomfortable"),
         (0.5, 1.0, "fairly uncomfortable"), (0.8, 1.6, "uncomfortable"),
         (1.25, 2.5, "very uncomfortable"), (2.0, INF, "extremely uncomfortable"))
FACTORS = {"vertical": 1.0, "fore-aft": 1.0, "pitch": 0.4}
BAND_LIMITS_HZ = (0.5, 80.0)


def weighting(name: str, f_hz) -> np.ndarray:
    """Complex ISO 2631-1 weighting ``name`` ("Wk", "Wd", "We") at ``f_hz``."""
    if name not in WEIGHTINGS:
        raise InputError(f"unknown weighting {name!r}: use one of {', '.join(WEIGHTINGS)}")
    f1, f2, f3, f4, q4, f5, q5, f6, q6 = WEIGHTINGS[name]
    p = 2j * np.pi * np.asarray(f_hz, dtype=float)
    w1, w2, w3, w4 = (2 * np.pi * f for f in (f1, f2, f3, f4))
    with np.errstate(divide="ignore", invalid="ignore"):
        hh = 1 / (1 + np.sqrt(2) * w1 / p + (w1 / p) ** 2)
    hl = 1 / (1 + np.sqrt(2) * p / w2 + (p / w2) ** 2)
    ht = (1 + p / w3) / (1 + p / (q4 * w4) + (p / w4) ** 2)
    if f5 == INF:
        hs = 1.0
    else:
        w5, w6 = 2 * np.pi * f5, 2 * np.pi * f6
        hs = (1 + p / (q5 * w5) + (p / w5) ** 2) / (1 + p / (q6 * w6) + (p / w6) ** 2) * (w5 / w6) ** 2
    return np.where(p == 0, 0.0, hh * hl * ht * hs)


def comfort_bands(a_v: float) -> tuple:
    """The Annex C labels whose range holds ``a_v`` (m/s²); overlapping bands give two."""
    return tuple(label for lo, hi, label in BANDS if lo <= a_v < hi)


@dataclass(frozen=True)
class ComfortResult:
    speed: float
    road: str
    seat: tuple
    weighted_rms: dict      # axis -> a_w (m/s² or rad/s²)
    unweighted_rms: dict
    total: float            # a_v, m/s²
    bands: tuple

    def to_dict(self) -> dict:
        return {"speed": self.speed, "road": self.road, "seat": list(self.seat),
                "weighted_rms": self.weighted_rms, "unweighted_rms": self.unweighted_rms,
                "factors": FACTORS, "total": self.total, "bands": list(self.bands)}


def _check_seat(model, seat):
    seat = tuple(model.seat if seat is None else seat)
    b, p = model.config.values["b"], model.wheelbase
    if not -b < seat[0] < p - b:
        raise InputError(f"the seat must lie within the wheelbase: {-b:g} m < x < {p - b:g} m "
                         f"from the sprung CoM, got x = {seat[0]:g} m")
    return seat


def _seat_rms(H_y, H_th, f, Gz, seat):
    """Weighted and plain rms per axis from sprung FRFs (..., N): dicts of arrays (...)."""
    axes = {"vertical": (H_y + seat[0] * H_th, "Wk"), "fore-aft": (-seat[1] * H_th, "Wd"),
            "pitch": (H_th, "We")}
    weighted, plain = {}, {}
    for axis, (h, w) in axes.items():
        S = np.abs(h) ** 2 * Gz
        plain[axis] = np.sqrt(np.trapezoid(S, f, axis=-1))
        weighted[axis] = np.sqrt(np.trapezoid(np.abs(weighting(w, f)) ** 2 * S, f, axis=-1))
    total = np.sqrt(sum((FACTORS[a] * weighted[a]) ** 2 for a in weighted))
    return weighted, plain, total


def comfort(model, speed, road="A", seat=None, points=2000) -> ComfortResult:
    """ISO 2631-1 comfort at the seat: a point (x, y) on the sprung mass, m from its CoM.

    Vertical acceleration ydd + x*thetadd (Wk), fore-aft -y*thetadd (Wd), pitch thetadd (We).
    """
    v = check_speed(speed)
    seat = _check_seat(model, seat)
    f = np.geomspace(*BAND_LIMITS_HZ, points)
    H = frf(model, f, kind="acceleration", speed=v).values
    i_y, i_th = model.dofs.index("y"), model.dofs.index("theta")
    spectrum = road_spectrum(road)
    weighted, plain, total = _seat_rms(H[:, i_y], H[:, i_th], f, spectrum.temporal(f, v), seat)
    total = float(total)
    return ComfortResult(v, spectrum.label, seat, {k: float(x) for k, x in weighted.items()},
                         {k: float(x) for k, x in plain.items()}, total, comfort_bands(total))


def comfort_batch(model, params, speed, road="A", seat=None, points=400, threads=None) -> np.ndarray:
    """Total seat value a_v (m/s²) for each parameter set (B, P), through the batched FRF."""
    from ..kernels.routes import frf_batch

    v = check_speed(speed)
    seat = _check_seat(model, seat)
    f = np.geomspace(*BAND_LIMITS_HZ, points)
    i_y, i_th = model.dofs.index("y"), model.dofs.index("theta")
    Gz = road_spectrum(road).temporal(f, v)
    out = np.empty(len(params))
    for start in range(0, len(params), 256):
        H = frf_batch(model, f, np.asarray(params[start:start + 256], float), kind="acceleration", speed=v,
                      threads=threads)
        out[start:start + len(H)] = _seat_rms(H[:, :, i_y], H[:, :, i_th], f, Gz, seat)[2]
    return out
