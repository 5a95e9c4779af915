"""Acceleration PSD of every DOF on a random road (Eq. 13):

    S_i(f) = |H*_i(f, V)|^2 G_z(f),   G_z(f) = Gd(f/V) / V   (one-sided, per Hz)

with rms values by integration over the grid (trapezoid rule).

A model with frequency-dependent mounts (:mod:`isoride.analysis.mounts`) takes the road's
columns of :func:`isoride.analysis.transfer.signal_response`, which applies each mount's K*(w),
in chunks of parameter sets (:func:`mounted_road_response`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .frf import frf
from .roads import RoadSpectrum, road_spectrum
from ..core.errors import InputError
from ..core.limits import check_allocation
from ..core.units import column, psd_unit
from ..kernels.options import check_route
from ..kernels.system import LinearSystem, check_frequencies, check_speed, integrate_rms, wheelbase_delay
from ..kernels.threads import resolve_threads
from .common import batch_params, one_set, require_finite

__all__ = ["PSDResult", "psd", "mount_route", "mounted_road_response", "MOUNT_CHUNK"]

MOUNT_CHUNK = 64   # parameter sets per response of a model with frequency-dependent mounts


@dataclass(frozen=True)
class PSDResult:
    """Acceleration PSD of every DOF: ``np.asarray(result)`` is :attr:`values`.

    Attributes
    ----------
    f_hz : ndarray (N,)
        Frequencies, Hz; the rms integrates over exactly this grid (:attr:`band_hz`).
    values : ndarray or None
        (N, n_dof), batch axis first: (m/s²)²/Hz and (rad/s²)²/Hz; None with ``rms_only``.
    rms : ndarray
        (n_dof,), batch axis first: m/s² and rad/s², trapezoid rule over ``f_hz``.
    speed : float
        m/s.
    road : RoadSpectrum
    dofs, dof_units : tuple
    """

    f_hz: np.ndarray
    values: np.ndarray
    rms: np.ndarray
    speed: float
    road: RoadSpectrum
    dofs: tuple
    dof_units: tuple

    def __array__(self, dtype=None, copy=None):
        if self.values is None:
            raise InputError("this PSD was computed with rms_only=True: it has rms, no values")
        return np.asarray(self.values, dtype=dtype)

    @property
    def band_hz(self) -> tuple:
        """(lowest, highest) frequency of the grid the rms integrates over, Hz."""
        return float(self.f_hz[0]), float(self.f_hz[-1])

    def unit(self, i) -> str:
        """Unit of DOF i's PSD: ``(m/s²)²/Hz``, ``(rad/s²)²/Hz``."""
        return psd_unit(f"{self.dof_units[i]}/s²")

    def peak_hz(self) -> np.ndarray:
        """Frequency (Hz) of each DOF's PSD maximum (batch axis first)."""
        if self.values is None:
            raise InputError("this PSD was computed with rms_only=True: it has no peaks")
        return self.f_hz[np.argmax(self.values, axis=-2)]

    def to_dict(self) -> dict:
        acc = [f"{u}/s²" for u in self.dof_units]
        return {"dofs": list(self.dofs), "speed": self.speed, "road": self.road.label,
                "gd_n0": self.road.gd_n0, "waviness": self.road.waviness,
                "rms_band_hz": list(self.band_hz), "points": int(self.f_hz.size), "f_hz": self.f_hz,
                "values": self.values, "rms": self.rms,
                "peak_hz": None if self.values is None else self.peak_hz(),
                "units": {"speed": "m/s", "gd_n0": "m^3", "waviness": "1", "rms_band_hz": "Hz",
                          "f_hz": "Hz", "values": [self.unit(i) for i in range(len(self.dofs))], "rms": acc,
                          "peak_hz": "Hz"}}

    def csv_rows(self):
        if self.values is None:
            raise InputError("this PSD was computed with rms_only=True: it has no values for a CSV (its rms is in "
                             "the JSON)")
        one_set(self.values, 2, "a CSV holds")
        header = [column("f", "Hz"), *(column(d, self.unit(i)) for i, d in enumerate(self.dofs))]
        return header, [[f, *row] for f, row in zip(self.f_hz, self.values)]

    def plot(self, dofs=None, ax=None, label=None):
        """PSD of ``dofs`` (default all): one Axes gets every curve, labelled with DOF and unit;
        one per DOF one DOF each. Returns the figure."""
        from ..present.plots import plot_psd

        if self.values is not None:
            one_set(self.values, 2, "a plot draws")
        return plot_psd(self, dofs=dofs, ax=ax, label=label)


def psd(model_or_system, f_hz, speed, road="A", params=None, rms_only=False, route="auto",
        threads=None) -> PSDResult:
    """Acceleration PSD of every DOF at ``speed`` on ``road`` (Eq. 13), and its rms.

    Parameters
    ----------
    model_or_system : Model or LinearSystem
    f_hz : array_like
        Frequencies, Hz: 1-D, non-negative, strictly increasing. The rms integrates over this
        grid; :func:`isoride.kernels.system.default_grid` is the band every command uses.
    speed : float
        Forward speed, m/s.
    road : str or RoadSpectrum
        An ISO 8608 class ("A" ... "H") or a :class:`~isoride.analysis.roads.RoadSpectrum`.
    params : array_like, optional
        One parameter vector (P,) or a batch (B, P), SI: a batch adds a leading axis.
    rms_only : bool
        Keep only the rms (``values`` None): for a batch, memory bounded whatever B is.
    route : str
        One of :data:`isoride.kernels.options.ROUTES` (see :mod:`isoride.kernels.routes`),
        taken for a single set too; "auto" as for :func:`~isoride.analysis.frf.frf`. A model
        with frequency-dependent mounts takes the routes of :func:`mount_route` ("auto" and
        "solve", or one InputError naming the isolator and the route), with its mounts.
    threads : int, optional
        Threads over the batch on the C routes; checked on every route.
    """
    route = check_route(route)
    f = check_frequencies(f_hz)
    v = check_speed(speed)
    spectrum = road_spectrum(road)
    threads = resolve_threads(threads)
    p, batched = batch_params(model_or_system, params)
    m = model_or_system
    if not isinstance(m, LinearSystem) and mount_route(m, route, "psd") is not None:
        return _mounted_psd(m, f, v, spectrum, m.parameter_vector() if p is None else p, bool(rms_only), route,
                            threads)
    if not isinstance(m, LinearSystem) and (batched or route != "auto"):
        from ..kernels.routes import psd_batch

        sets = p if batched else (m.parameter_vector() if p is None else p)[None]
        values, rms = psd_batch(m.kernel, f, m.kernel_params(sets), v, spectrum, rms_only=bool(rms_only), route=route,
                                threads=threads)
        require_finite(rms, "acceleration PSD", batched)
        if not batched:
            values, rms = None if values is None else values[0], rms[0]
        return PSDResult(f, values, rms, v, spectrum, m.dofs, m.dof_units)
    H = frf(m, f, kind="acceleration", speed=v, params=p, route=route, threads=threads)
    S = np.abs(H.values) ** 2 * spectrum.acceleration_input(f, v)[:, None]
    return PSDResult(f, None if rms_only else S, integrate_rms(f, S, axis=0), v, spectrum, H.dofs, H.dof_units)


def mount_route(model, route, what: str):
    """None for a model without frequency-dependent mounts; else the route its responses take
    (:func:`isoride.analysis.transfer.transfer_route`), or one InputError naming the first
    isolator and ``route`` where that route cannot take them (modal superposition, and every
    route :func:`~isoride.analysis.transfer.transfer_route` refuses)."""
    from .mounts import frequency_dependent_axes, refuse_mounts
    from .transfer import TRANSFER_ROUTES, transfer_route

    if not frequency_dependent_axes(model):
        return None
    route = check_route(route)
    if route in TRANSFER_ROUTES:
        try:
            return transfer_route(model, route)
        except InputError:
            pass                     # refused: say so naming the analysis
    refuse_mounts(model, f"{what} route {route!r}", 'route="solve" (or "auto")')   # raises: the model has mounts


def mounted_road_response(model, f, speed, p, route="auto", threads=None, chunk=MOUNT_CHUNK):
    """The wheelbase-filtered acceleration response of every DOF to the road, H*(f, V) of Eq. 12
    with each frequency-dependent mount's K*(w), per chunk of parameter sets.

    Parameters
    ----------
    model : Model
    f : ndarray (N,)
        A checked grid, Hz.
    speed : float
        m/s.
    p : ndarray (P,) or (B, P)
        Checked parameters.
    route, threads
        As for :func:`isoride.analysis.transfer.signal_response`.
    chunk : int
        Parameter sets per response: memory stays bounded whatever B is.

    Yields
    ------
    (start, H) : the chunk's first set and H (b, N, n) complex, (m/s²)/m and (rad/s²)/m.
    """
    from .transfer import select, signal_names, signal_response

    rows = select(list(model.dofs), signal_names(model, "output"), "output")
    cols = select(["road_front", "road_rear"], signal_names(model, "input"), "input")
    sets = np.atleast_2d(p)
    ip = model.parameter_names.index("p")
    accel = -(2 * np.pi * f) ** 2
    for start in range(0, sets.shape[0], chunk):
        part = sets[start:start + chunk]
        T = signal_response(model, f, rows, cols, part, route, threads)          # (b, N, n, 2)
        y = T[..., 0] + T[..., 1] * wheelbase_delay(f, speed, part[:, ip])[..., None]
        yield start, accel[:, None] * y


def _mounted_psd(model, f, speed, spectrum, p, rms_only, route, threads) -> PSDResult:
    """:func:`psd` of a model with frequency-dependent mounts (:func:`mounted_road_response`)."""
    sets = np.atleast_2d(p)
    B, n = sets.shape[0], len(model.dofs)
    if not rms_only:
        check_allocation(8.0 * B * f.size * n, f"the PSD ({B} sets x {f.size} frequencies x {n} DOFs)",
                         "use rms_only=True or fewer points")
    Gz = spectrum.acceleration_input(f, speed)
    rms = np.empty((B, n))
    values = None if rms_only else np.empty((B, f.size, n))
    for start, H in mounted_road_response(model, f, speed, sets, route, threads):
        S = (H.real**2 + H.imag**2) * Gz[:, None]
        rms[start:start + len(S)] = integrate_rms(f, S, axis=1)
        if values is not None:
            values[start:start + len(S)] = S
    require_finite(rms, "acceleration PSD", p.ndim == 2)
    if p.ndim == 1:
        values, rms = None if values is None else values[0], rms[0]
    return PSDResult(f, values, rms, speed, spectrum, model.dofs, model.dof_units)
