"""Frequency responses to road input at the tyres.

Displacement transmissibility (Eq. 9):  T(w) = (K - w^2 M + i w C)^-1 (Khat + i w Chat)
Acceleration FRF (Eq. 11):              H(w) = -w^2 T(w)
Wheelbase filter (Eq. 12):              H*(w, V) = H(w) [1, exp(-i w p / V)]^T
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..core.units import column, ratio_unit
from ..kernels.options import check_route
from ..kernels.system import (LinearSystem, as_system, check_frequencies, check_speed, transmissibility,
                              wheelbase_filter)
from ..kernels.threads import resolve_threads
from .common import DEFAULT_KIND, KINDS, batch_params, check_kind, one_set, require_finite

__all__ = ["FRFResult", "frf", "KINDS", "DEFAULT_KIND", "MOUNTED_ROUTES"]

MOUNTED_ROUTES = ("auto", "c", "c-lu", "solve")     # the routes of a model with frequency-dependent mounts


@dataclass(frozen=True)
class FRFResult:
    """Frequency response: ``np.asarray(result)`` is :attr:`values`.

    Attributes
    ----------
    f_hz : ndarray (N,)
        Frequencies, Hz.
    values : ndarray, complex
        (N, n, 2) per input (front, rear), or (N, n) wheelbase-filtered; batch axis first.
        Displacement: m/m and rad/m; acceleration: (m/s²)/m and (rad/s²)/m of road.
    kind : str
        "displacement" or "acceleration".
    dofs, dof_units : tuple
        DOF names and units (m, rad).
    speed : float or None
        Forward speed (m/s) of the wheelbase filter, None per input.
    """

    f_hz: np.ndarray
    values: np.ndarray
    kind: str
    dofs: tuple
    dof_units: tuple
    speed: float | None

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.values, dtype=dtype)

    @property
    def filtered(self) -> bool:
        return self.speed is not None

    def unit(self, i) -> str:
        """Unit of DOF i's response per m of road: ``m/m``, ``(m/s²)/m``."""
        u = self.dof_units[i]
        return ratio_unit(u if self.kind == "displacement" else f"{u}/s²", "m")

    def to_dict(self) -> dict:
        v = self.values
        units = [self.unit(i) for i in range(len(self.dofs))]
        return {"kind": self.kind, "dofs": list(self.dofs), "speed": self.speed, "f_hz": self.f_hz,
                "magnitude": np.abs(v), "phase_rad": np.angle(v),
                "inputs": None if self.filtered else ["front", "rear"],
                "units": {"speed": "m/s", "f_hz": "Hz", "phase_rad": "rad",
                          "magnitude": units if self.filtered else [[u, u] for u in units]}}

    def csv_rows(self):
        one_set(self.values, 2 if self.filtered else 3, "a CSV holds")
        symbol = "|T|" if self.kind == "displacement" else "|H|"
        cols = [column("f", "Hz")]
        inputs = [""] if self.filtered else ["/front", "/rear"]
        for i, d in enumerate(self.dofs):
            for s in inputs:
                cols += [column(f"{d}{s} {symbol}", self.unit(i)), column(f"{d}{s} phase", "rad")]
        rows = []
        for k, f in enumerate(self.f_hz):
            v = self.values[k].reshape(len(self.dofs), -1)
            row = [f]
            for i in range(len(self.dofs)):
                for j in range(v.shape[1]):
                    row += [abs(v[i, j]), float(np.angle(v[i, j]))]
            rows.append(row)
        return cols, rows

    def plot(self, dofs=None, ax=None, phase=None):
        """|FRF| (and phase) of ``dofs`` (default all): one Axes gets every curve, labelled with
        DOF, input and unit; one per DOF (two with ``phase``) one DOF each. Returns the figure."""
        from ..present.plots import plot_frf

        one_set(self.values, 2 if self.filtered else 3, "a plot draws")
        return plot_frf(self, dofs=dofs, ax=ax, phase=phase)


def frf(model_or_system, f_hz, kind=DEFAULT_KIND, speed=None, params=None, route="auto",
        threads=None) -> FRFResult:
    """FRF of every DOF to the front and the rear tyre (or wheelbase-filtered, with ``speed``).

    Parameters
    ----------
    model_or_system : Model or LinearSystem
    f_hz : array_like
        Frequencies, in Hz: 1-D, non-negative, strictly increasing.
    kind : {"displacement", "acceleration"}
        Eq. 9 (m/m, rad/m) or Eq. 11 ((m/s²)/m, (rad/s²)/m).
    speed : float, optional
        Forward speed in m/s: returns H* of Eq. 12, shape (N, n).
    params : array_like, optional
        One parameter vector (P,) or a batch (B, P), SI, in the order of
        ``model.parameter_names``: a batch adds a leading axis.
    route : str
        One of :data:`isoride.kernels.options.ROUTES` (see :mod:`isoride.kernels.routes`), taken
        for a single set as for a batch, except "auto": a batch on C where it builds (else
        "modal"), a single set one NumPy solve per frequency. A LinearSystem has no C kernel:
        "auto", "modal" or "solve" ("auto" or "solve" where it has frequency-dependent mounts,
        whose K*(w) replaces their k + i w c). A model with frequency-dependent mounts takes
        :data:`MOUNTED_ROUTES` ("auto" the C solver with the mounts, for one set too, where it
        builds).
    threads : int, optional
        Threads over the batch on the C routes (default ``$ISORIDE_THREADS`` or every core);
        checked on every route.

    Returns
    -------
    FRFResult
        ``values`` complex, (N, n, 2) per input or (N, n) filtered, batch axis first.
    """
    kind = check_kind(kind)
    route = check_route(route)
    f = check_frequencies(f_hz)
    v = None if speed is None else check_speed(speed)
    threads = resolve_threads(threads)
    p, batched = batch_params(model_or_system, params)
    m = model_or_system
    if not isinstance(m, LinearSystem):
        from .mounts import frequency_dependent_axes, refuse_mounts

        if frequency_dependent_axes(m):
            if route not in MOUNTED_ROUTES:
                refuse_mounts(m, f"frf route {route!r}", 'route="solve" (or "auto", "c", "c-lu")')
            return _mounted_frf(m, f, kind, v, m.parameter_vector() if p is None else p, batched, route, threads)
    if not isinstance(m, LinearSystem) and (batched or route != "auto"):
        from ..kernels.routes import frf_batch

        sets = p if batched else (m.parameter_vector() if p is None else p)[None]
        values = frf_batch(m.kernel, f, m.kernel_params(sets), kind=kind, speed=v, route=route, threads=threads)
        require_finite(values, "frequency response", batched)
        return FRFResult(f, values if batched else values[0], kind, m.dofs, m.dof_units, v)
    sys = as_system(m, p)
    if sys.mounts and route == "modal":      # (modes of constant matrices)
        raise InputError(f"route 'modal' cannot take the system's frequency-dependent mounts "
                         f"({', '.join(a.name for a in sys.mounts)}): take route 'auto' or 'solve'")
    if route == "auto" or (route == "solve" and sys.mounts):      # one set: a NumPy solve per frequency
        T = transmissibility(sys.M, sys.C, sys.K, sys.Khat, sys.Chat, f, sys.mounts)
        if kind == "acceleration":
            T = -((2 * np.pi * f) ** 2)[:, None, None] * T
        if v is not None:
            T = wheelbase_filter(T, f, v, sys.wheelbase)
    elif route in ("modal", "solve"):
        from ..kernels.routes import numpy_frf

        mats = tuple(np.asarray(x)[None] for x in (sys.M, sys.C, sys.K, sys.Khat, sys.Chat))
        T = numpy_frf(mats, f, np.array([sys.wheelbase]), route, kind == "acceleration", v)[0]
    else:
        raise InputError(f"route {route!r} runs a Model's generated C kernel; a LinearSystem takes "
                         "route 'auto', 'modal' or 'solve'")
    require_finite(T, "frequency response", False)
    return FRFResult(f, T, kind, sys.dofs, sys.dof_units, v)


def _mounted_frf(model, f, kind, speed, p, batched, route, threads) -> FRFResult:
    """:func:`frf` of a model with frequency-dependent mounts: the road columns of the DOF rows of
    :func:`isoride.analysis.transfer.signal_response` with the mounts' corrections, on its C route
    (``route`` "auto", "c", "c-lu": the C solver where it builds) or NumPy's ("solve")."""
    from .transfer import select, signal_names, signal_response

    rows = select(list(model.dofs), signal_names(model, "output"), "output")
    cols = select(["road_front", "road_rear"], signal_names(model, "input"), "input")
    T = signal_response(model, f, rows, cols, p, route, threads)
    if kind == "acceleration":
        T = -((2 * np.pi * f) ** 2)[:, None, None] * T
    if speed is not None:
        wheelbase = p[..., model.parameter_names.index("p")]
        T = (np.stack([wheelbase_filter(t, f, speed, b) for t, b in zip(T, wheelbase)]) if batched
             else wheelbase_filter(T, f, speed, float(wheelbase)))
    require_finite(T, "frequency response", batched)
    return FRFResult(f, T, kind, model.dofs, model.dof_units, speed)
