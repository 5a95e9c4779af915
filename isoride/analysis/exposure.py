"""Daily vibration exposure of the rider: hands and feet (ISO 5349-1) and the seat (ISO 2631-1),
against the action and limit values of Directive 2002/44/EC.

At one operating point (engine speed, road speed, ISO 8608 road) the weighted rms of each axis
is the power sum of two parts:

- the road's, random: a_w² = ∫ |W|² |H*|² G_z df over a grid, H* the output's response to the
  road under both tyres, the rear's input delayed by p/V (trapezoid rule);
- the engine orders', sinusoids of amplitude |Y_k| at k rpm / 60 Hz:
  a_w² = Σ_k |W(f_k)|² |Y_k|² / 2.

Hands and feet: each named point of the config's ``[points]`` (``handlebar``, ``footpegs``),
Wh on its fore-aft (``<point>_ax``) and vertical (``<point>_ay``) acceleration; the vibration
total value a_hv = sqrt(a_wx² + a_wy²) (ISO 5349-1, 4.3; the planar model has no lateral axis).
At the feet Wh and the hand-arm values are a proxy: no standard sets limits for vibration
entering through the feet.

Seat: Wd fore-aft, Wk vertical and We pitch, as :mod:`isoride.analysis.comfort` weighs them; the
comfort total a_v, and the health value A(8) is made of: the highest of 1.4 a_wx, 1.4 a_wy and
a_wz (ISO 2631-1, 7.2; Directive 2002/44/EC, Art. 2(b)), here of 1.4 a_wx and a_wz (no lateral
axis; rotation does not enter).

Daily exposure A(8) = a sqrt(T / 8 h) for T hours a day; a value a_lim is reached after
8 h (a_lim / a)². Directive 2002/44/EC, Art. 3: hand-arm action value 2.5 m/s², limit value
5 m/s²; whole body 0.5 and 1.15 m/s² (A(8); or VDV 9.1 and 21 m/s^1.75, not computed here).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..core.limits import check_number
from ..core.units import column
from .comfort import AXES, FACTORS, SEAT, check_band, comfort, measured_at, weighting
from .common import map_motion
from .engine import check_rpm, engine_response
from .psd import mount_route
from .roads import road_spectrum
from .transfer import transfer
from ..kernels.system import check_speed, wheelbase_delay

__all__ = ["HAND_BAND_HZ", "HAND_POINTS", "HAND_WEIGHTING", "HAND_AXES", "HEALTH_FACTORS", "THRESHOLDS", "LEVELS",
           "REFERENCE_HOURS", "hand_grid", "hand_points", "hand_arm_rms", "seat_rms", "daily_exposure",
           "time_to_reach", "check_hours", "ExposureResult", "exposure"]

# The hand-arm road rms integrates over this band: from the whole-body band's start to above
# ISO 5349-1's highest one-third-octave band (1000 Hz, upper edge 1122 Hz), near Wh's
# band-limiting corner f2 = 1259 Hz.
HAND_BAND_HZ = (0.5, 1250.0)
HAND_POINTS = 2000
HAND_WEIGHTING = "Wh"
HAND_AXES = {"fore-aft": "ax", "vertical": "ay"}          # axis: the point's output suffix
HEALTH_FACTORS = {"fore-aft": 1.4, "vertical": 1.0}       # ISO 2631-1 7.2.3, seated
# Directive 2002/44/EC, Art. 3: daily exposure A(8), m/s²
THRESHOLDS = {"hand-arm": {"action": 2.5, "limit": 5.0}, "whole-body": {"action": 0.5, "limit": 1.15}}
LEVELS = ("action", "limit")
REFERENCE_HOURS = 8.0
MAX_HOURS = 24.0
CHUNK = 64            # parameter sets per road solve


def hand_grid(points: int = HAND_POINTS) -> np.ndarray:
    """``points`` log-spaced frequencies over :data:`HAND_BAND_HZ`, Hz."""
    return np.geomspace(*HAND_BAND_HZ, points)


def hand_points(model, points=None) -> tuple:
    """The names of the hand and foot points: ``points`` (a name or names of ``model.points``
    other than the seat), checked; default every point of the config's ``[points]``."""
    available = [n for n in model.points if n != SEAT]
    if points is None:
        return tuple(available)
    names = [points] if isinstance(points, str) else points
    if isinstance(names, (bytes, dict)) or not hasattr(names, "__iter__"):
        raise InputError(f"points must be a point's name or a list of names, got {points!r}")
    names = list(names)
    bad = [n for n in names if not isinstance(n, str) or n not in available]
    if bad:
        have = ", ".join(available) or "none: add a [points] table (e.g. handlebar = [\"550 mm\", \"450 mm\"])"
        raise InputError(f"unknown point{'s' if len(bad) > 1 else ''} {', '.join(map(repr, bad))} (the seat's "
                         f"whole-body value is always given); the config's points: {have}")
    return tuple(dict.fromkeys(names))


def check_hours(hours, what: str = "hours") -> float:
    """Daily exposure time, h: a number above 0 and at most 24; else an InputError naming ``what``."""
    h = check_number(hours, what, 0.0, MAX_HOURS, "h")
    if h <= 0:
        raise InputError(f"{what} must be above 0 h (a daily exposure time), got {hours!r}")
    return h


def daily_exposure(a, hours):
    """A(8) = a sqrt(T / 8 h), m/s² (``a`` in m/s², ``hours`` T in h)."""
    return np.asarray(a, float) * np.sqrt(hours / REFERENCE_HOURS)


def time_to_reach(a, a_lim):
    """Hours a day after which A(8) reaches ``a_lim``: 8 h (a_lim / a)² (inf where ``a`` is 0)."""
    a = np.asarray(a, float)
    with np.errstate(divide="ignore"):
        return np.where(a > 0, REFERENCE_HOURS * (a_lim / np.where(a > 0, a, 1.0)) ** 2, np.inf)


def _orders_ms(values, orders, rpm, name):
    """Σ_k |W(k rpm / 60)|² |Y_k|² / 2 of engine-order amplitudes ``values`` (..., R, K, m)."""
    W2 = np.abs(weighting(name, rpm[:, None] * orders[None, :] / 60)) ** 2       # (R, K)
    return np.einsum("rk,...rkm->...rm", W2, np.abs(values) ** 2) / 2


def _road_ms(model, f, speed, spectrum, outputs, W2, p, route, threads):
    """∫ W2 |H*|² G_z df of named outputs on the road, (..., m): trapezoid rule over ``f``."""
    G = W2 * spectrum.acceleration_input(f, speed)
    ip = model.parameter_names.index("p")
    sets = p if p.ndim == 2 else p[None]
    out = np.empty((sets.shape[0], len(outputs)))
    for start in range(0, sets.shape[0], CHUNK):            # memory bounded whatever the batch size
        part = sets[start:start + CHUNK]
        H = transfer(model, f, inputs=["road_front", "road_rear"], outputs=outputs, params=part, route=route,
                     threads=threads)                        # (b, N, m, 2)
        y = H[..., 0] + H[..., 1] * wheelbase_delay(f, speed, part[:, ip])[..., None]
        out[start:start + part.shape[0]] = np.trapezoid(np.abs(y) ** 2 * G[:, None], f, axis=-2)
    return out if p.ndim == 2 else out[0]


def hand_arm_rms(model, rpm, speed, road="A", points=None, params=None, f_hz=None, route="auto", threads=None):
    """Wh-weighted rms of the hand and foot points, the road's and the engine orders' parts.

    Returns
    -------
    (road, engine) : dicts ``{point: {axis: a_w}}`` over :data:`HAND_AXES`, m/s²; ``road``
        values have the batch shape of ``params`` (a float for one set), ``engine`` ones an
        rpm axis after it (..., R).
    """
    r = check_rpm(rpm)
    v = check_speed(speed)
    spectrum = road_spectrum(road)
    names = hand_points(model, points)
    f = hand_grid() if f_hz is None else check_band(f_hz)
    p = model.check_params(params)
    if not names:
        return {}, {}
    outputs = [f"{n}_{s}" for n in names for s in HAND_AXES.values()]
    road_ms = _road_ms(model, f, v, spectrum, outputs, np.abs(weighting(HAND_WEIGHTING, f)) ** 2, p, route, threads)
    resp = engine_response(model, r, outputs=outputs, params=p, route=route, threads=threads)
    engine_ms = _orders_ms(resp.values, resp.orders, r, HAND_WEIGHTING)
    road_rms, engine_rms, j = {}, {}, 0
    for n in names:
        road_rms[n], engine_rms[n] = {}, {}
        for axis in HAND_AXES:
            road_rms[n][axis] = _scalar(np.sqrt(road_ms[..., j]))
            engine_rms[n][axis] = np.sqrt(engine_ms[..., j])
            j += 1
    return road_rms, engine_rms


def seat_rms(model, rpm, speed, road="A", params=None, f_hz=None, route="auto", threads=None):
    """ISO 2631-1 weighted rms at the seat (:data:`~isoride.analysis.comfort.AXES`), the road's
    part (:func:`~isoride.analysis.comfort.comfort`, over ``f_hz``: default its grid) and the
    engine orders'.

    Returns
    -------
    (road, engine, band_hz, points) : ``road`` and ``engine`` dicts ``{axis: a_w}`` (m/s²;
        pitch rad/s²) shaped as :func:`hand_arm_rms`'s; the road grid's band (Hz) and size.
    """
    r = check_rpm(rpm)
    p = model.check_params(params)
    c = comfort(model, speed, road, f_hz=f_hz, params=p, route=route, threads=threads)
    acc = [f"{d}_acc" for d in model.dofs]
    resp = engine_response(model, r, outputs=acc, params=p, route=route, threads=threads)
    engine = {}
    for axis, a in map_motion(measured_at(model, model.seat), resp.values).items():
        engine[axis] = np.sqrt(_orders_ms(a[..., None], resp.orders, r, AXES[axis])[..., 0])
    return c.weighted_rms, engine, c.band_hz, c.points


def _scalar(x):
    return float(x) if np.ndim(x) == 0 else x


def _total(road, engine, single):
    """sqrt(road² + engine²) over the rpm axis, without it for one engine speed."""
    t = np.sqrt(np.asarray(road, float)[..., None] ** 2 + engine ** 2)
    return _scalar(t[..., 0]) if single else t


@dataclass(frozen=True)
class ExposureResult:
    """Vibration exposure at one road and engine speed, or over engine speeds.

    Every value has the shape of ``rpm`` (a float for one speed, (R,) for several), with a
    leading batch axis for a batch of parameter sets; the road's parts have no rpm axis.

    Attributes
    ----------
    model : str
    rpm : float or ndarray
        Engine speed(s), rev/min.
    speed : float
        Road speed, m/s.
    road : str
        The road's label.
    hours : float
        Daily exposure time T, h.
    points : dict
        ``{name: (x, y)}`` of the hand and foot points, m from the sprung CoM.
    hand_road_rms, hand_engine_rms, hand_rms : dict
        ``{point: {axis: a_w}}``, Wh-weighted, m/s²: the road's part, the engine orders', and
        both (in power).
    a_hv : dict
        ``{point: a_hv}``, the vibration total value, m/s².
    seat : tuple
        (x, y) of the seat, m.
    seat_road_rms, seat_engine_rms, seat_rms : dict
        ``{axis: a_w}`` at the seat (vertical Wk, fore-aft Wd: m/s²; pitch We: rad/s²).
    a_v : float or ndarray
        The seat's ISO 2631-1 comfort total sqrt(Σ (k a_w)²), factors 1, 1, 0.4 m/rad, m/s².
    a_w : float or ndarray
        The seat's health value, the highest of 1.4 a_wx and a_wz (:data:`HEALTH_FACTORS`), m/s².
    hand_band_hz, seat_band_hz : tuple
        The grids the road's rms integrate over, Hz; ``hand_grid_points``, ``seat_grid_points``
        their sizes.
    """

    model: str
    rpm: object
    speed: float
    road: str
    hours: float
    points: dict
    hand_road_rms: dict
    hand_engine_rms: dict
    hand_rms: dict
    a_hv: dict
    seat: tuple
    seat_road_rms: dict
    seat_engine_rms: dict
    seat_rms: dict
    a_v: object
    a_w: object
    hand_band_hz: tuple
    hand_grid_points: int
    seat_band_hz: tuple
    seat_grid_points: int

    @property
    def values(self) -> dict:
        """``{where: a}``: each point's a_hv and the seat's health value a_w (``"seat"``), m/s²."""
        return {**self.a_hv, SEAT: self.a_w}

    @staticmethod
    def group(where: str) -> str:
        """``"whole-body"`` for the seat, ``"hand-arm"`` for a hand or foot point."""
        return "whole-body" if where == SEAT else "hand-arm"

    @property
    def a8(self) -> dict:
        """``{where: A(8)}`` for :attr:`hours` a day, m/s²."""
        return {w: _scalar(daily_exposure(a, self.hours)) for w, a in self.values.items()}

    def time_to(self, level: str) -> dict:
        """``{where: hours}`` a day after which A(8) reaches the ``level`` ("action" or "limit") value."""
        if level not in LEVELS:
            raise InputError(f"level must be one of {', '.join(LEVELS)}, got {level!r}")
        return {w: _scalar(time_to_reach(a, THRESHOLDS[self.group(w)][level])) for w, a in self.values.items()}

    def exceeds(self, level: str) -> dict:
        """``{where: bool}``: whether :attr:`hours` a day pass the ``level`` value (A(8) above it)."""
        return {w: np.asarray(t) < self.hours if np.ndim(t) else bool(t < self.hours)
                for w, t in self.time_to(level).items()}

    def to_dict(self) -> dict:
        a8, to = self.a8, {lev: self.time_to(lev) for lev in LEVELS}
        over = {lev: self.exceeds(lev) for lev in LEVELS}
        axes = {a: "rad/s²" if a == "pitch" else "m/s²" for a in FACTORS}

        def daily(where):
            return {"A8": a8[where], **{f"time_to_{lev}_h": to[lev][where] for lev in LEVELS},
                    **{f"exceeds_{lev}": over[lev][where] for lev in LEVELS}}

        daily_units = {"A8": "m/s²", "time_to_action_h": "h", "time_to_limit_h": "h"}
        hand = {n: {"position": list(xy), "weighted_rms": self.hand_rms[n], "road_rms": self.hand_road_rms[n],
                    "engine_rms": self.hand_engine_rms[n], "a_hv": self.a_hv[n], **daily(n),
                    "units": {"position": "m", "weighted_rms": "m/s²", "road_rms": "m/s²", "engine_rms": "m/s²",
                              "a_hv": "m/s²", **daily_units}}
                for n, xy in self.points.items()}
        seat = {"position": list(self.seat), "weightings": dict(AXES), "factors": FACTORS,
                "health_factors": HEALTH_FACTORS, "band_hz": list(self.seat_band_hz), "points": self.seat_grid_points,
                "weighted_rms": self.seat_rms, "road_rms": self.seat_road_rms, "engine_rms": self.seat_engine_rms,
                "a_v": self.a_v, "a_w": self.a_w, **daily(SEAT),
                "units": {"position": "m", "factors": {a: "m/rad" if a == "pitch" else "1" for a in FACTORS},
                          "health_factors": "1", "band_hz": "Hz", "weighted_rms": axes, "road_rms": axes,
                          "engine_rms": axes, "a_v": "m/s²", "a_w": "m/s²", **daily_units}}
        return {"model": self.model, "rpm": self.rpm, "speed": self.speed, "road": self.road, "hours": self.hours,
                "reference_hours": REFERENCE_HOURS, "thresholds": THRESHOLDS,
                "thresholds_source": "Directive 2002/44/EC, Art. 3 (daily exposure A(8))",
                "hand_arm": {"weighting": HAND_WEIGHTING, "band_hz": list(self.hand_band_hz),
                             "points": self.hand_grid_points, "at": hand, "units": {"band_hz": "Hz"}},
                "whole_body": seat,
                "units": {"rpm": "rev/min", "speed": "m/s", "hours": "h", "reference_hours": "h",
                          "thresholds": "m/s²"}}

    def _one_set(self, what):
        if np.ndim(self.a_w) > np.ndim(self.rpm):
            raise InputError(f"{what} one parameter set: this result holds a batch of {np.shape(self.a_w)[0]}")

    def csv_rows(self):
        """One row per engine speed: each point's a_hv, A(8) and times, then the seat's."""
        self._one_set("a CSV holds")
        rpm = np.atleast_1d(self.rpm)
        a8, to = self.a8, {lev: self.time_to(lev) for lev in LEVELS}
        header, cols = [column("rpm", "rev/min")], [rpm]
        for where, a in self.values.items():
            named = "seat_a_w" if where == SEAT else f"{where}_a_hv"
            header += [column(named, "m/s²"), column(f"{where}_A8", "m/s²"),
                       *(column(f"{where}_to_{lev}", "h") for lev in LEVELS)]
            cols += [a, a8[where], *(to[lev][where] for lev in LEVELS)]
        header.append(column("seat_a_v", "m/s²"))
        cols.append(self.a_v)
        cols = [np.broadcast_to(np.asarray(c, float), rpm.shape) for c in cols]
        return header, [[float(c[i]) for c in cols] for i in range(rpm.size)]

    def plot(self, ax=None):
        """a_hv of every point against engine speed, with the action and limit values as the
        a_hv that reaches them in :attr:`hours` a day (A(8) 2.5 and 5 m/s²). Returns the figure."""
        from ..present.plots import _axes

        self._one_set("plot")
        fig, axes, _ = _axes(ax, 1, figsize=(7.5, 3.6))
        a = axes[0, 0]
        rpm = np.atleast_1d(self.rpm)
        style = "-" if rpm.size > 1 else "o"
        for n in self.points:
            a.plot(rpm, np.broadcast_to(self.a_hv[n], rpm.shape), style, label=f"{n} a_hv [m/s²]")
        scale = np.sqrt(REFERENCE_HOURS / self.hours)
        for lev, colour, ls in zip(LEVELS, ("0.3", "tab:red"), (":", "--")):
            lim = THRESHOLDS["hand-arm"][lev]
            a.axhline(lim * scale, color=colour, ls=ls, lw=1.2,
                      label=f"{lev} value: A(8) {lim:g} m/s² in {self.hours:g} h")
        a.set_xlabel("engine speed [rpm]")
        a.set_ylabel("a_hv [m/s²]")
        a.set_ylim(bottom=0)
        a.grid(alpha=0.3)
        if ax is not None:
            a.legend(fontsize=8)
        else:
            fig.legend(*a.get_legend_handles_labels(), loc="outside lower center", ncols=2, fontsize=8,
                       frameon=False)
            fig.suptitle(f"Hand-arm vibration (ISO 5349-1, Wh), {self.road} at {self.speed:g} m/s", fontsize=10.5)
        return fig


def exposure(model, rpm, speed, road="A", points=None, hours=REFERENCE_HOURS, params=None, f_hz=None,
             route="auto", threads=None) -> ExposureResult:
    """Hand-arm exposure at the hand and foot points and whole-body exposure at the seat, from
    the road and the engine orders together (see the module's docstring).

    Parameters
    ----------
    model : Model
    rpm : float or array_like (R,)
        Engine speed(s), rev/min; a sequence gives every value per speed.
    speed : float
        Road speed, m/s.
    road : str or RoadSpectrum
        ISO 8608 class or spectrum.
    points : str or list of str, optional
        Hand and foot points of ``model.points`` (default: every point but the seat).
    hours : float
        Daily exposure time, h (0 to 24; default 8).
    params : array_like, optional
        One parameter vector (P,) or a batch (B, P): a batch adds a leading axis.
    f_hz : array_like, optional
        The grid the hand-arm road rms integrates over; default :func:`hand_grid`. The seat's
        is ISO 2631-1's, :func:`isoride.kernels.system.default_grid`.
    route, threads
        As for :func:`isoride.analysis.transfer.transfer`; every part takes a model's
        frequency-dependent mounts (routes: :func:`isoride.analysis.psd.mount_route`).

    Raises
    ------
    InputError
        For a bad argument (checked before any work) or a response that is not finite.
    """
    single = np.ndim(rpm) == 0
    r = check_rpm(rpm)
    v = check_speed(speed)
    spectrum = road_spectrum(road)
    names = hand_points(model, points)
    h = check_hours(hours)
    f = hand_grid() if f_hz is None else check_band(f_hz)
    p = model.check_params(params)
    mount_route(model, route, "exposure")            # a route that cannot take the mounts: refused before any work
    hand_road, hand_engine = hand_arm_rms(model, r, v, spectrum, names, p, f, route, threads)
    seat_road, seat_engine, seat_band, seat_points = seat_rms(model, r, v, spectrum, p, None, route, threads)
    shape = lambda x: _scalar(x[..., 0]) if single else x                 # noqa: E731
    hand_rms = {n: {a: _total(hand_road[n][a], hand_engine[n][a], single) for a in HAND_AXES} for n in names}
    a_hv = {n: _scalar(np.sqrt(sum(np.asarray(x) ** 2 for x in hand_rms[n].values()))) for n in names}
    seat = {a: _total(seat_road[a], seat_engine[a], single) for a in AXES}
    a_v = _scalar(np.sqrt(sum((FACTORS[a] * np.asarray(seat[a])) ** 2 for a in AXES)))
    a_w = _scalar(np.maximum(*(HEALTH_FACTORS[a] * np.asarray(seat[a]) for a in HEALTH_FACTORS)))   # fore-aft, vertical
    return ExposureResult(
        model=model.name, rpm=float(r[0]) if single else r, speed=v, road=spectrum.label, hours=h,
        points={n: tuple(model.points[n]) for n in names}, hand_road_rms=hand_road,
        hand_engine_rms={n: {a: shape(x) for a, x in d.items()} for n, d in hand_engine.items()},
        hand_rms=hand_rms, a_hv=a_hv, seat=tuple(model.seat), seat_road_rms=seat_road,
        seat_engine_rms={a: shape(x) for a, x in seat_engine.items()}, seat_rms=seat, a_v=a_v, a_w=a_w,
        hand_band_hz=(float(f[0]), float(f[-1])), hand_grid_points=int(f.size), seat_band_hz=seat_band,
        seat_grid_points=seat_points)
