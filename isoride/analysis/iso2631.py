"""ISO 2631-1 beyond a_w: weighted time histories, VDV, crest factor, MTVV and one-third-octave
band values.

The time-domain weighting is a digital filter designed from the analytic weighting of
:func:`isoride.analysis.comfort.weighting`: each analog stage (band limits, transition, upward
step) is mapped by the bilinear transform prewarped at its own corner frequency, so every corner
sits where the standard puts it. Band values integrate a PSD over the one-third-octave bands
of ISO 266 (exact centres 10^(k/10) Hz, edges a factor 10^(±1/20) away).

Definitions (ISO 2631-1:1997, 6.3): crest factor = max |a_w(t)| / a_w,rms; running rms over
tau = 1 s, MTVV its maximum; VDV = (integral of a_w(t)^4 dt)^(1/4), m/s^1.75 (rad/s^1.75 for
rotation). The standard asks for MTVV or VDV beside a_w when the crest factor exceeds 9, or
when MTVV/a_w > 1.5 or VDV/(a_w T^(1/4)) > 1.75.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..kernels.system import _real_array, check_frequencies, check_speed, default_grid
from .comfort import AXES, FACTORS, WEIGHTINGS, _check_seat, measured_at, weighting
from .common import map_motion, point_motion
from .frf import frf
from .roads import road_spectrum

__all__ = ["AXES", "weighting_sos", "weighted", "vdv", "crest_factor", "running_rms",
           "seat_accelerations", "ShockMeasures", "shock_measures", "total_value",
           "BandValues", "band_values", "seat_psd", "seat_bands"]

UNITS = {"vertical": "m/s²", "fore-aft": "m/s²", "pitch": "rad/s²"}


def _bilinear(b, a, fs, f_warp):
    """Digital (b, a) of the analog b(s)/a(s), bilinear transform exact at ``f_warp`` Hz."""
    from scipy.signal import bilinear

    w = 2 * np.pi * f_warp
    return bilinear(b, a, fs=w / (2 * np.tan(w / (2 * fs))))


def weighting_sos(name: str, fs: float) -> np.ndarray:
    """Second-order sections of the digital ISO 2631-1 weighting ``name`` at ``fs`` Hz.

    Parameters
    ----------
    name : str
        "Wk", "Wd" or "We"; or "Wh" (ISO 5349-1, hand-arm), whose band reaches 1259 Hz.
    fs : float
        Sampling rate, Hz; it must exceed twice the band limit f2 (100 Hz; 1259 Hz for Wh). Over
        0.1-80 Hz the complex response is within 0.6 % of the analytic one at 2 kHz (2.3 % at
        1 kHz; the error falls as 1/fs²). Wh needs a faster rate for the same accuracy: over
        8-1000 Hz it is within 0.9 % at 20 kHz, 3.7 % at 10 kHz, but 87 % off at 2.6 kHz.

    Returns
    -------
    ndarray, shape (n_sections, 6)
        For :func:`scipy.signal.sosfilt`.
    """
    if not isinstance(name, str) or name not in WEIGHTINGS:
        raise InputError(f"unknown weighting {name!r}: use one of {', '.join(WEIGHTINGS)}")
    f1, f2, f3, f4, q4, f5, q5, f6, q6 = WEIGHTINGS[name]
    fs = float(fs)
    if not np.isfinite(fs) or fs <= 2 * f2:
        raise InputError(f"the {name} weighting needs a sampling rate above {2 * f2:g} Hz, got {fs:g} Hz")
    w1, w2, w3, w4 = (2 * np.pi * f for f in (f1, f2, f3, f4))
    stages = [([1.0, 0.0, 0.0], [1.0, np.sqrt(2) * w1, w1 ** 2], f1),          # high-pass
              ([w2 ** 2], [1.0, np.sqrt(2) * w2, w2 ** 2], f2),                  # low-pass
              ([w4 ** 2 / w3, w4 ** 2], [1.0, w4 / q4, w4 ** 2], f4)]            # transition
    if np.isfinite(f5):
        w5, w6 = 2 * np.pi * f5, 2 * np.pi * f6
        stages.append(([1.0, w5 / q5, w5 ** 2], [1.0, w6 / q6, w6 ** 2], np.sqrt(f5 * f6)))   # upward step
    sos = []
    for b, a, fw in stages:
        bz, az = _bilinear(b, a, fs, fw)        # both of length 3 for these second-order stages
        sos.append(np.concatenate([bz, az]) / az[0])
    return np.array(sos)


def _signal(a, name="a"):
    a = _real_array(a, name)
    if a.ndim < 1 or a.shape[0] < 2 or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be finite samples along its first axis (at least two), got shape {a.shape}")
    return a


def weighted(a, fs: float, name: str) -> np.ndarray:
    """The weighted time history of ``a`` (samples along axis 0, uniform at ``fs`` Hz), from rest."""
    from scipy.signal import sosfilt

    return sosfilt(weighting_sos(name, fs), _signal(a), axis=0)


def vdv(aw, fs: float) -> np.ndarray:
    """Vibration dose value (integral of aw^4 dt)^(1/4) along axis 0; units of aw times s^(1/4)."""
    aw = _signal(aw, "aw")
    return (np.sum(aw ** 4, axis=0) / float(fs)) ** 0.25


def crest_factor(aw) -> np.ndarray:
    """max |aw| / rms(aw) along axis 0 (sqrt(2) for a sinusoid)."""
    aw = _signal(aw, "aw")
    return np.abs(aw).max(0) / np.sqrt(np.mean(aw ** 2, axis=0))


def running_rms(aw, fs: float, tau: float = 1.0) -> np.ndarray:
    """Linear-integration running rms over windows of ``tau`` s (ISO 2631-1 Eq. 4's short-term rms)."""
    aw = _signal(aw, "aw")
    n = int(round(tau * fs))
    if n < 1 or n > aw.shape[0]:
        raise InputError(f"tau = {tau:g} s needs between 1 and {aw.shape[0]} samples at {fs:g} Hz")
    c = np.concatenate([np.zeros((1,) + aw.shape[1:]), np.cumsum(aw ** 2, axis=0)])
    return np.sqrt((c[n:] - c[:-n]) / n)


def seat_accelerations(resp, seat) -> dict:
    """Seat accelerations per axis ("vertical", "fore-aft": m/s²; "pitch": rad/s²) from a time
    response, seat (x, y) in m from the sprung CoM (:func:`~isoride.analysis.common.point_motion`)."""
    return point_motion(resp.dofs, seat, resp.acceleration)


@dataclass(frozen=True)
class ShockMeasures:
    """ISO 2631-1 measures of a seat time history, per axis ("vertical", "fore-aft", "pitch").

    Attributes
    ----------
    duration : float
        Record length T, s.
    fs : float
        Sampling rate, Hz.
    seat : tuple
        (x, y) from the sprung CoM, m.
    weighted_rms : dict
        a_w over the record, m/s² (rad/s² for pitch).
    vdv : dict
        Vibration dose value, m/s^1.75 (rad/s^1.75 for pitch).
    crest_factor : dict
        Dimensionless.
    mtvv : dict
        Maximum 1 s running rms, m/s² (rad/s²); NaN for records shorter than 1 s.
    """

    duration: float
    fs: float
    seat: tuple
    weighted_rms: dict
    vdv: dict
    crest_factor: dict
    mtvv: dict

    def needs_additional_method(self) -> dict:
        """Per axis: whether ISO 2631-1 6.3.3 asks for MTVV or VDV beside a_w."""
        out = {}
        for ax, aw in self.weighted_rms.items():
            ratio_vdv = self.vdv[ax] / (aw * self.duration ** 0.25) if aw > 0 else 0.0
            ratio_mtvv = self.mtvv[ax] / aw if aw > 0 and np.isfinite(self.mtvv[ax]) else 0.0
            out[ax] = bool(self.crest_factor[ax] > 9 or ratio_mtvv > 1.5 or ratio_vdv > 1.75)
        return out

    def to_dict(self) -> dict:
        return {"duration": self.duration, "fs": self.fs, "seat": list(self.seat),
                "weighted_rms": self.weighted_rms, "vdv": self.vdv, "crest_factor": self.crest_factor,
                "mtvv": self.mtvv, "needs_additional_method": self.needs_additional_method(),
                "weightings": AXES,
                "units": {"duration": "s", "fs": "Hz", "seat": "m", "weighted_rms": UNITS,
                          "vdv": {a: u.replace("s²", "s^1.75") for a, u in UNITS.items()}, "crest_factor": "1",
                          "mtvv": UNITS}}


def shock_measures(resp, seat, tau: float = 1.0) -> ShockMeasures:
    """a_w, VDV, crest factor and MTVV at the seat for a :class:`~isoride.analysis.timeresp.TimeResponse`.

    Parameters
    ----------
    resp : TimeResponse
        One response (no batch axis) on a uniform time grid from rest.
    seat : (float, float)
        Seat position from the sprung CoM, m (``model.seat``).
    tau : float
        Running-rms window for MTVV, s (the standard's 1 s).
    """
    t = np.asarray(resp.t)
    if resp.acceleration.ndim != 2:
        raise InputError("shock_measures takes one time response, not a batch")
    h = np.diff(t)
    if not np.allclose(h, h[0], rtol=1e-9, atol=0):
        raise InputError("shock_measures needs uniformly spaced times")
    fs = 1.0 / h[0]
    out = {k: {} for k in ("rms", "vdv", "cf", "mtvv")}
    for ax, a in seat_accelerations(resp, seat).items():
        aw = weighted(a, fs, AXES[ax])
        out["rms"][ax] = float(np.sqrt(np.mean(aw ** 2)))
        out["vdv"][ax] = float(vdv(aw, fs))
        out["cf"][ax] = float(crest_factor(aw))
        out["mtvv"][ax] = float(running_rms(aw, fs, tau).max()) if t[-1] - t[0] >= tau else float("nan")
    return ShockMeasures(float(t[-1] - t[0] + h[0]), float(fs), tuple(seat), out["rms"], out["vdv"],
                         out["cf"], out["mtvv"])


_R10 = (1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0)


def _nominal(f):
    """ISO 266 preferred value (R10 series) for an exact band centre."""
    e = int(np.floor(np.log10(f) + 1e-9))
    m = f / 10 ** e
    r = min(_R10 + (10.0,), key=lambda v: abs(np.log(v / m)))
    return f"{r * 10 ** e:.3g}"


@dataclass(frozen=True)
class BandValues:
    """rms per one-third-octave band.

    Attributes
    ----------
    centre_hz : ndarray (n_bands,)
        Exact centres 10^(k/10), Hz; ``nominal`` their ISO 266 labels.
    lower_hz, upper_hz : ndarray (n_bands,)
        Band edges, Hz (clipped to the PSD's grid at the two ends).
    rms : ndarray (n_bands, ...)
        Square root of the PSD's integral over each band, in the PSD's amplitude unit.
    """

    centre_hz: np.ndarray
    nominal: tuple
    lower_hz: np.ndarray
    upper_hz: np.ndarray
    rms: np.ndarray

    def total(self) -> np.ndarray:
        """The bands summed in power: the broadband rms over the covered range."""
        return np.sqrt(np.sum(self.rms ** 2, axis=0))


def band_values(f_hz, G) -> BandValues:
    """One-third-octave band rms of a one-sided PSD ``G`` (along axis 0) on the grid ``f_hz``.

    The PSD is taken as linear between grid points (as the trapezoid rule does), so the bands,
    which tile the grid, sum in power to the trapezoid integral over the whole grid.
    """
    f = check_frequencies(f_hz)
    G = _real_array(G, "G")
    if G.shape[0] != f.size:
        raise InputError(f"G must have one row per frequency ({f.size}), got shape {G.shape}")
    if f.size < 2 or f[0] <= 0:
        raise InputError("band values need a grid of at least two positive frequencies")
    k = np.arange(np.floor(10 * np.log10(f[0]) + 0.5), np.floor(10 * np.log10(f[-1]) + 0.5) + 1)
    centres = 10.0 ** (k / 10)
    lo = np.clip(centres * 10 ** -0.05, f[0], f[-1])
    hi = np.clip(centres * 10 ** 0.05, f[0], f[-1])
    keep = hi > lo
    centres, lo, hi = centres[keep], lo[keep], hi[keep]
    flat = G.reshape(f.size, -1)
    rms = np.empty((centres.size, flat.shape[1]))
    for j, (a, b) in enumerate(zip(lo, hi)):
        inside = (f > a) & (f < b)
        x = np.concatenate([[a], f[inside], [b]])
        y = np.vstack([[np.interp(a, f, c) for c in flat.T], flat[inside], [np.interp(b, f, c) for c in flat.T]])
        rms[j] = np.sqrt(np.trapezoid(y, x, axis=0))
    return BandValues(centres, tuple(_nominal(c) for c in centres), lo, hi,
                      rms.reshape((centres.size,) + G.shape[1:]))


def seat_psd(model, speed, road="A", seat=None, f_hz=None, weighted_by=True, at=None) -> tuple:
    """(f_hz, {axis: PSD}) of the seat accelerations on a random road, ISO 2631-1 weighted
    (``weighted_by=True``) or plain; (m/s²)²/Hz, (rad/s²)²/Hz for pitch. ``at``: where the
    vertical acceleration is measured, as for :func:`isoride.analysis.comfort.comfort`."""
    v = check_speed(speed)
    seat = _check_seat(model, seat)
    A = measured_at(model, seat, at)
    f = default_grid() if f_hz is None else check_frequencies(f_hz)
    Gz = road_spectrum(road).temporal(f, v)
    H = frf(model, f, kind="acceleration", speed=v).values
    out = {}
    for ax, x in map_motion(A, H).items():
        W = np.abs(weighting(AXES[ax], f)) ** 2 if weighted_by else 1.0
        out[ax] = W * np.abs(x) ** 2 * Gz
    return f, out


def seat_bands(model, speed, road="A", seat=None, f_hz=None, at=None) -> dict:
    """{axis: :class:`BandValues`} of the weighted seat acceleration on a random road; their
    power sums are the a_w of :func:`isoride.analysis.comfort.comfort` on the same grid (and
    the same ``at``)."""
    f, G = seat_psd(model, speed, road, seat, f_hz, at=at)
    return {ax: band_values(f, g) for ax, g in G.items()}


def total_value(weighted_rms: dict) -> float:
    """a_v = sqrt(sum (k a_w)^2) with the seated comfort factors, m/s²."""
    return float(np.sqrt(sum((FACTORS[a] * weighted_rms[a]) ** 2 for a in weighted_rms)))
