"""Time response of Eq. 10 to a road, integrated exactly for piecewise-linear input.

Between samples the road displacement u is linear (first-order hold) and its rate constant,
so the input term Khat u + Chat ud is linear in time and one matrix exponential of an
augmented system gives the exact step: no fixed-step explicit scheme, no step-size error
beyond the input's interpolation. A model's Maxwell and hydraulic mounts add their internal
states to the state vector (:meth:`isoride.kernels.system.LinearSystem.state_matrix`), so the
response with them is exact too. A fractional or table mount has no state form: it is replaced
by its Maxwell approximation (:func:`isoride.analysis.mounts.maxwell_approximation`) over the
band the record resolves, from 1 / (its length) to 1 / (2 dt), and the result states each
approximation's worst error over that band (``mount_approximations``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..core.limits import check_allocation, check_number
from ..kernels.options import check_route
from ..kernels.system import _real_array
from ..kernels.threads import resolve_threads
from .common import batch_params, one_set, small_angle_notes, systems_at

__all__ = ["TimeResponse", "time_response", "time_grid", "foh_step_matrices", "DEFAULT_DURATION", "DEFAULT_DT"]

DEFAULT_DURATION = 3.0      # s: the record of the paper's Figs. 8-10
DEFAULT_DT = 5e-4           # s: 2 kHz, well above ISO 2631-1's 80 Hz band


@dataclass(frozen=True)
class TimeResponse:
    """Time histories (a batch adds a leading axis); ``np.asarray(result)`` is the displacement."""

    t: np.ndarray
    displacement: np.ndarray     # (len(t), n_dof), m and rad
    velocity: np.ndarray
    acceleration: np.ndarray
    road: np.ndarray             # (len(t), 2): front and rear road displacement, m
    dofs: tuple
    dof_units: tuple
    internal: np.ndarray = None  # (len(t), n_internal): the mounts' states (empty without them); a
    internal_states: tuple = ()  # (name, unit) of each      batch whose sets' states differ: one per set
    mount_approximations: tuple = ()   # (axis name, MaxwellApproximation) of each mount without a state form

    def __array__(self, dtype=None, copy=None):
        return np.asarray(self.displacement, dtype=dtype)

    def notes(self) -> list:
        """What the result says of its own validity: each rotation beyond the small-angle model
        (:func:`isoride.analysis.common.beyond_small_angles`; the response is linear, so a road
        large enough takes any rotation)."""
        return small_angle_notes(self.dofs, self.dof_units, self.displacement)

    def to_dict(self) -> dict:
        return {"dofs": list(self.dofs), "t": self.t, "displacement": self.displacement, "notes": self.notes(),
                "road": self.road, "peak_abs": np.abs(self.displacement).max(-2),      # over time
                "units": {"t": "s", "displacement": list(self.dof_units), "road": "m",
                          "peak_abs": list(self.dof_units)}}

    def csv_rows(self):
        from ..core.units import column

        one_set(self.displacement, 2, "a CSV holds")
        header = [column("t", "s"), column("u_f", "m"), column("u_r", "m"),
                  *(column(d, u) for d, u in zip(self.dofs, self.dof_units))]
        return header, [[t, *u, *q] for t, u, q in zip(self.t, self.road, self.displacement)]

    def plot(self, dofs=None, ax=None, acceleration=None):
        """Displacement (mm, deg; and acceleration) of ``dofs`` (default all) beside the road: one
        Axes (two with ``acceleration``) gets every curve, labelled with DOF and unit; one (two)
        per DOF one DOF each. Returns the figure."""
        from ..present.plots import plot_time

        one_set(self.displacement, 2, "a plot draws")
        return plot_time(self, dofs=dofs, ax=ax, acceleration=acceleration)


def foh_step_matrices(A, B, h):
    """Phi, G0, G1 with x(t+h) = Phi x + G0 w(t) + G1 w'(t) for w linear over the step."""
    from scipy.linalg import expm

    ns, m = A.shape[0], B.shape[1]
    E = np.zeros((ns + 2 * m, ns + 2 * m))
    E[:ns, :ns], E[:ns, ns:ns + m] = A, B
    E[ns:ns + m, ns + m:] = np.eye(m)
    F = expm(E * h)
    return F[:ns, :ns], F[:ns, ns:ns + m], F[:ns, ns + m:]


def _positive(value, what: str) -> float:
    v = check_number(value, what, unit="s")          # a finite number
    if v <= 0:
        raise InputError(f"{what} must be positive, got {value!r}")
    return v


def time_grid(model_or_system, duration=DEFAULT_DURATION, dt=DEFAULT_DT, params=None) -> np.ndarray:
    """Uniform times 0, dt, 2 dt, ... up to ``duration`` (s) for :func:`time_response`.

    Parameters
    ----------
    model_or_system : Model or LinearSystem
        The model the record is for: ``dt`` must resolve its highest undamped mode.
    duration : float
        Length of the record, s; the last time is the multiple of ``dt`` nearest to it.
    dt : float
        Sample interval, s: at most half the period of the highest mode (a tenth of it or less
        follows its motion closely).
    params : array_like, optional
        One parameter vector (P,) or a batch (B, P), SI: the highest mode of any set counts.

    Returns
    -------
    ndarray
        The times, s.

    Raises
    ------
    InputError
        ``duration`` or ``dt`` not positive and finite, a record too large for memory (checked
        before any work), or ``dt`` too coarse for the highest mode.
    """
    from .modal import modal

    duration, dt = _positive(duration, "duration"), _positive(dt, "dt")
    steps = np.floor(duration / dt + 0.5) + 1
    check_allocation(8.0 * steps * (5 * len(model_or_system.dofs) + 7),
                     f"the time response ({steps:.3g} steps of {dt:g} s over {duration:g} s)")
    f_top = float(np.max(modal(model_or_system, params=params).undamped_hz))
    if dt > 0.5 / f_top:
        raise InputError(f"dt = {dt:g} s does not resolve the highest mode ({f_top:.1f} Hz): "
                         f"dt must be at most {0.5 / f_top:.2g} s (half its period); {0.1 / f_top:.2g} s "
                         "(a tenth of it) or less draws it well")
    return np.arange(0.0, duration + 0.5 * dt, dt)


def time_response(model_or_system, t, road, params=None, route="auto", threads=None) -> TimeResponse:
    """Response to ``road`` at the times ``t``, from rest at ``t[0]``.

    Parameters
    ----------
    model_or_system : Model or LinearSystem
    t : array_like
        Times, s: 1-D, finite, strictly increasing, at least two. Uniform steps cost one
        matrix exponential in all; uneven ones one per step. :func:`time_grid` gives a
        uniform grid whose step resolves the model's highest mode.
    road : Sinusoid or ISO8608
        A road of :mod:`isoride.analysis.roads` (anything with ``inputs(t, wheelbase)``).
    params : array_like, optional
        One parameter vector (P,) or a batch (B, P), SI: a batch adds a leading axis.
    route : str
        One of :data:`isoride.kernels.options.ROUTES`: which kernel assembles the matrices; a
        LinearSystem takes "auto".
    threads : int, optional
        Checked as everywhere; the sets are integrated one after another in this thread.

    Returns
    -------
    TimeResponse
        Displacement (m, rad), velocity (m/s, rad/s) and acceleration (m/s², rad/s²) of every
        DOF, (len(t), n), and the road under each tyre (len(t), 2), m.
    """
    route = check_route(route)
    resolve_threads(threads)
    t = _real_array(t, "t")
    if t.ndim != 1 or t.size < 2:
        raise InputError(f"t must be a 1-D array of at least two times, got shape {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InputError("t must be finite and strictly increasing")
    if not callable(getattr(road, "inputs", None)):
        raise InputError(f"road must be a road of isoride.analysis.roads (Sinusoid, ISO8608), got {road!r}; "
                         "for a PSD use model.psd(f, speed, road)")
    p, batched = batch_params(model_or_system, params)
    n_dof = len(model_or_system.dofs)
    sets = p.shape[0] if batched else 1
    check_allocation(8.0 * t.size * (5 * n_dof + 6) * sets, f"the time response ({t.size} steps)")
    parts = [_response(s, t, road) for s in systems_at(model_or_system, p, batched, route)]
    if not batched:
        return parts[0]
    first = parts[0]
    stack = lambda name: np.stack([getattr(r, name) for r in parts])  # noqa: E731
    same = all(r.internal_states == first.internal_states for r in parts)   # a set's Maxwell fit may differ
    return TimeResponse(t, stack("displacement"), stack("velocity"), stack("acceleration"), stack("road"),
                        first.dofs, first.dof_units,
                        stack("internal") if same else tuple(r.internal for r in parts),
                        first.internal_states if same else tuple(r.internal_states for r in parts),
                        tuple(r.mount_approximations for r in parts))


def _response(sys, t, road) -> TimeResponse:
    n = sys.n
    u, ud = road.inputs(t, sys.wheelbase)
    sys, approximations = _with_state_forms(sys, (1 / (t[-1] - t[0]), 0.5 / np.min(np.diff(t))))
    A = sys.state_matrix()
    # Input w = [u, ud]: over a step u is linear and ud its (constant) slope.
    B = np.hstack(sys.state_input_matrices())
    h = np.diff(t)
    slope = np.diff(u, axis=0) / h[:, None]
    w0 = np.hstack([u[:-1], slope])
    w1 = np.hstack([slope, np.zeros_like(slope)])
    x = np.zeros((t.size, A.shape[0]))
    uniform = np.allclose(h, h[0], rtol=1e-9, atol=0)
    if uniform:
        Phi, G0, G1 = foh_step_matrices(A, B, h[0])
        drive = w0 @ G0.T + w1 @ G1.T
        for k in range(h.size):
            x[k + 1] = Phi @ x[k] + drive[k]
    else:
        for k in range(h.size):
            Phi, G0, G1 = foh_step_matrices(A, B, h[k])
            x[k + 1] = Phi @ x[k] + G0 @ w0[k] + G1 @ w1[k]
    if not np.all(np.isfinite(x)):
        raise InputError("the time response is not finite: the model is unstable or its values unphysical")
    q, qd = x[:, :n], x[:, n:2 * n]
    if sys.mounts:
        qdd = x @ A[n:2 * n].T + np.hstack([u, ud]) @ B[n:2 * n].T
        internal_states = sys.internal_states
    else:   # the same, term by term as Eq. 10
        Minv = np.linalg.inv(sys.M)
        qdd = (Minv @ (sys.Khat @ u.T + sys.Chat @ ud.T - sys.K @ q.T - sys.C @ qd.T)).T
        internal_states = ()
    return TimeResponse(t, q, qd, qdd, u, sys.dofs, sys.dof_units, x[:, 2 * n:], internal_states, approximations)


def _with_state_forms(sys, band_hz):
    """``sys`` with each mount that has no state form replaced by its Maxwell approximation over
    ``band_hz``, and ((axis name, approximation), ...)."""
    import dataclasses

    from .mounts import with_state_forms

    if sys.has_state_form:
        return sys, ()
    axes, notes = with_state_forms(sys.mounts, band_hz)
    return dataclasses.replace(sys, mounts=axes), notes
