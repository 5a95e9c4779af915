"""Ride comfort at the rider's seat (ISO 2631-1), from the acceleration PSDs.

Frequency weightings in analytic form (ISO 8041-1): H = H_h H_l H_t H_s with p = i 2 pi f.
Weighted rms a_w^2 = integral of |W|^2 G_a df over 0.5-80 Hz; total a_v = sqrt(sum k^2 a_w^2)
with seated comfort factors vertical 1, fore-aft 1, pitch 0.4 m/rad.

The three axes are the seat point's motion (:func:`~isoride.analysis.common.point_map`); the
vertical one may be measured elsewhere instead (``at``): on a vertical DOF, such as a seated
rider's bounce on the cushion, or a vertical acceleration output (:func:`measured_at`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..core.limits import check_number
from ..core.spec import KINDS
from .common import map_motion, point_map
from .frf import frf
from .psd import mount_route, mounted_road_response
from .roads import road_spectrum
from ..kernels.system import LinearSystem, check_frequencies, check_speed, default_grid

__all__ = ["WEIGHTINGS", "AXES", "weighting", "ComfortResult", "comfort", "comfort_batch", "comfort_bands", "BANDS",
           "check_band", "measured_at", "SEAT"]

INF = float("inf")
# name: (f1, f2, f3, f4, Q4, f5, Q5, f6, Q6), Hz
WEIGHTINGS = {
    "Wk": (0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91),
    "Wd": (0.4, 100.0, 2.0, 2.0, 0.63, INF, None, INF, None),
    "We": (0.4, 100.0, 1.0, 1.0, 0.63, INF, None, INF, None),
    # hand-arm, ISO 5349-1 / ISO 8041-1: exact parameters (ISO 5349-1 Table A.1 rounds them)
    "Wh": (10 ** 0.8, 10 ** 3.1, 100 / (2 * np.pi), 100 / (2 * np.pi), 0.64, INF, None, INF, None),
}
# ISO 2631-1 Annex C: (low, high, label); the bands overlap.
BANDS = ((0.0, 0.315, "not uncomfortable"), (0.315, 0.63, "a little uncomfortable"),
         (0.5, 1.0, "fairly uncomfortable"), (0.8, 1.6, "uncomfortable"),
         (1.25, 2.5, "very uncomfortable"), (2.0, INF, "extremely uncomfortable"))
AXES = {"vertical": "Wk", "fore-aft": "Wd", "pitch": "We"}   # seated rider, ISO 2631-1 Table 1
FACTORS = {"vertical": 1.0, "fore-aft": 1.0, "pitch": 0.4}
COMFORT_CHUNK = 256   # parameter sets per FRF call in a batch
SEAT = "seat"         # ``at`` for the seat point's own vertical acceleration


def weighting(name: str, f_hz) -> np.ndarray:
    """Complex ISO 2631-1 weighting ``name`` ("Wk", "Wd", "We") at ``f_hz``."""
    if not isinstance(name, str) or name not in WEIGHTINGS:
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
    """ISO 2631-1 seat comfort (a batch makes every number an array over the sets).

    Attributes
    ----------
    speed : float
        m/s.
    road : str
        The road's label.
    seat : tuple
        (x, y) of the seat from the sprung CoM, m.
    at : str
        Where the vertical acceleration is measured: ``"seat"`` (the seat point), or the
        vertical DOF or output named (:func:`measured_at`); fore-aft and pitch are the seat's.
    band_hz : tuple
        (low, high) of the log-spaced grid the rms integrates over, Hz; ``points`` its size.
    weighted_rms, unweighted_rms : dict
        Per axis ("vertical", "fore-aft": m/s²; "pitch": rad/s²): a_w and the plain rms.
    total : float
        a_v = sqrt(sum (k a_w)^2), m/s², factors :data:`FACTORS`.
    bands : tuple
        ISO 2631-1 Annex C labels of ``total`` (per set for a batch).
    """

    speed: float
    road: str
    seat: tuple
    weighted_rms: dict
    unweighted_rms: dict
    total: float
    bands: tuple
    band_hz: tuple = (0.5, 80.0)
    points: int = 0
    at: str = SEAT

    def to_dict(self) -> dict:
        axes = {a: "rad/s²" if a == "pitch" else "m/s²" for a in FACTORS}
        return {"speed": self.speed, "road": self.road, "seat": list(self.seat), "at": self.at,
                "band_hz": list(self.band_hz), "points": self.points,
                "weighted_rms": self.weighted_rms, "unweighted_rms": self.unweighted_rms,
                "factors": FACTORS, "total": self.total, "bands": list(self.bands),
                "units": {"speed": "m/s", "seat": "m", "band_hz": "Hz", "weighted_rms": axes,
                          "unweighted_rms": axes, "factors": {a: "m/rad" if a == "pitch" else "1" for a in FACTORS},
                          "total": "m/s²"}}


def _check_seat(model, seat):
    """The seat (x, y) in m: two finite numbers, x within the wheelbase, y a plausible length."""
    if seat is None:
        seat = model.seat
    if isinstance(seat, (str, bytes)) or not hasattr(seat, "__len__") or len(seat) != 2:
        raise InputError(f"seat must be (x, y): two numbers in m from the sprung CoM, got {seat!r}")
    reach = KINDS["length"].limits[1]
    seat = tuple(check_number(v, f"seat[{i}]", -reach, reach, "m") for i, v in enumerate(seat))
    b, p = model.config.values["b"], model.wheelbase
    if not -b < seat[0] < p - b:
        raise InputError(f"the seat must lie within the wheelbase: {-b:g} m < x < {p - b:g} m "
                         f"from the sprung CoM, got x = {seat[0]:g} m")
    return seat


def check_band(f_hz) -> np.ndarray:
    """A grid to integrate over (Hz): :func:`~isoride.kernels.system.check_frequencies`, and at
    least two points (one point spans no band: its integral would be 0); default the default grid."""
    if f_hz is None:
        return default_grid()
    f = check_frequencies(f_hz)
    if f.size < 2:
        raise InputError(f"f_hz must have at least two frequencies to integrate over, got {f.size}")
    return f


def measured_at(model, seat, at=None) -> np.ndarray:
    """What comfort measures: the map A (3, n) from the DOF accelerations to the axes of
    :data:`~isoride.analysis.common.POINT_AXES`.

    Fore-aft and pitch are those of the seat point ``seat`` (m from the sprung CoM); the
    vertical one too for ``at`` None or ``"seat"``. Otherwise ``at`` names where the vertical
    acceleration is taken instead: a vertical DOF of the model (1 in its mechanism's
    :meth:`~isoride.core.mechanism.Mechanism.unit_lift`, e.g. ``"y_rider"``), that DOF's
    acceleration output (``"y_rider_acc"``) or a point's vertical acceleration output
    (``"<point>_ay"``).
    """
    A = point_map(model.dofs, seat)
    if at is None or at == SEAT:
        return A
    dofs = tuple(model.dofs)
    vertical = [d for d, t in zip(dofs, model.topology.mechanism.unit_lift()) if t == 1.0]
    points = getattr(model, "points", {})
    choices = (f"'{SEAT}', a vertical DOF ({', '.join(vertical)}), its _acc output or a point's _ay output "
               f"({', '.join(f'{p}_ay' for p in points)})")
    if not isinstance(at, str):
        raise InputError(f"at must name where the vertical acceleration is measured: {choices}; got {at!r}")
    dof = at[:-len("_acc")] if at.endswith("_acc") and at[:-len("_acc")] in dofs else at
    if dof in dofs:
        if dof not in vertical:
            raise InputError(f"at={at!r}: {dof} is not a vertical motion; use {choices}")
        row = np.zeros(len(dofs))
        row[dofs.index(dof)] = 1.0
    elif at.endswith("_ay") and at[:-len("_ay")] in points:
        row = point_map(dofs, points[at[:-len("_ay")]])[0]
    else:
        raise InputError(f"at={at!r} names no vertical acceleration of this model; use {choices}")
    A = A.copy()
    A[0] = row
    return A


def _seat_rms(H, A, f, Gz):
    """Weighted and plain rms per axis from DOF acceleration FRFs H (..., N, n) mapped by A
    (:func:`measured_at`): dicts of arrays (...)."""
    weighted, plain = {}, {}
    for axis, h in map_motion(A, H).items():
        S = np.abs(h) ** 2 * Gz
        plain[axis] = np.sqrt(np.trapezoid(S, f, axis=-1))
        weighted[axis] = np.sqrt(np.trapezoid(np.abs(weighting(AXES[axis], f)) ** 2 * S, f, axis=-1))
    total = np.sqrt(sum((FACTORS[a] * weighted[a]) ** 2 for a in weighted))
    return weighted, plain, total


def comfort(model, speed, road="A", seat=None, f_hz=None, params=None, route="auto",
            threads=None, at=None) -> ComfortResult:
    """ISO 2631-1 comfort at the seat, a point (x, y) on the sprung mass, m from its CoM.

    The seat's vertical, fore-aft and pitch accelerations
    (:func:`~isoride.analysis.common.point_motion`), weighted :data:`AXES` (Wk, Wd, We); with
    ``at``, the vertical one measured there instead (:func:`measured_at`).

    Parameters
    ----------
    model : Model
    speed : float
        m/s.
    road : str or RoadSpectrum
        ISO 8608 class or spectrum.
    seat : (float, float), optional
        Seat position from the sprung CoM, m; default the config's ``[seat]``.
    f_hz : array_like, optional
        The grid the rms integrates over; default :func:`isoride.kernels.system.default_grid`
        (ISO 2631-1's 0.5-80 Hz band, the same for every command).
    params : array_like, optional
        One parameter vector (P,) or a batch (B, P): a batch gives arrays over the sets.
    route, threads
        As for :func:`isoride.analysis.frf.frf`; a model with frequency-dependent mounts takes
        the routes of :func:`isoride.analysis.psd.mount_route` (its mounts on every one).
    at : str, optional
        Where the vertical acceleration is measured: ``"seat"`` (default: the seat point), a
        vertical DOF such as ``"y_rider"``, or a vertical acceleration output.
    """
    if isinstance(model, LinearSystem):            # no seat, no named outputs
        raise InputError("comfort takes a Model (its seat and its sprung body's point motion), not a LinearSystem: "
                         "take psd() of the system for its DOFs' accelerations")
    v = check_speed(speed)
    seat = _check_seat(model, seat)
    A = measured_at(model, seat, at)
    at = SEAT if at is None else at
    f = check_band(f_hz)
    spectrum = road_spectrum(road)
    Gz = spectrum.acceleration_input(f, v)          # 0 at 0 Hz, where the acceleration vanishes
    p = model.check_params(params)
    mounted = mount_route(model, route, "comfort") is not None
    if p.ndim == 1 and not mounted:
        H = frf(model, f, kind="acceleration", speed=v, params=p, route=route, threads=threads).values
        weighted, plain, total = _seat_rms(H, A, f, Gz)
    else:   # in chunks of sets, so memory stays bounded whatever the batch size
        if mounted:     # each frequency-dependent mount's K*(w)
            chunks = (H for _, H in mounted_road_response(model, f, v, p, route, threads))
        else:
            chunks = (frf(model, f, kind="acceleration", speed=v, params=p[start:start + COMFORT_CHUNK],
                          route=route, threads=threads).values for start in range(0, p.shape[0], COMFORT_CHUNK))
        parts = [_seat_rms(H, A, f, Gz) for H in chunks]
        weighted = {a: np.concatenate([w[a] for w, _, _ in parts]) for a in FACTORS}
        plain = {a: np.concatenate([q[a] for _, q, _ in parts]) for a in FACTORS}
        total = np.concatenate([tot for *_, tot in parts])
        if p.ndim == 1:     # one set, mounted: its own values
            weighted, plain, total = {a: x[0] for a, x in weighted.items()}, {a: x[0] for a, x in plain.items()}, total[0]
    band = (float(f[0]), float(f[-1]))
    if not np.all(np.isfinite(total)):
        where = "" if np.ndim(total) == 0 else f" of parameter set {int(np.flatnonzero(~np.isfinite(total))[0])}"
        raise InputError(f"the seat value{where} is not finite: the road's spectrum overflows on this grid "
                         f"(f_hz from {f[0]:.3g} Hz; start it higher, e.g. at 0.5 Hz)")
    if np.ndim(total) == 0:
        total = float(total)
        return ComfortResult(v, spectrum.label, seat, {k: float(x) for k, x in weighted.items()},
                             {k: float(x) for k, x in plain.items()}, total, comfort_bands(total), band, f.size, at)
    return ComfortResult(v, spectrum.label, seat, weighted, plain, total,
                         tuple(comfort_bands(a) for a in total), band, f.size, at)


def comfort_batch(model, params, speed, road="A", seat=None, f_hz=None, route="auto", threads=None,
                  at=None) -> np.ndarray:
    """Total seat value a_v (m/s²) for each parameter set of ``params`` (B, P)."""
    p = model.check_params(params)
    if p.ndim != 2:
        raise InputError(f"comfort_batch takes a batch (B, P), got shape {p.shape}")
    return comfort(model, speed, road, seat, f_hz=f_hz, params=p, route=route, threads=threads, at=at).total
