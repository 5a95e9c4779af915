"""Engine shaking forces in the plane of the bike, and the response to them.

Slider-crank to second order in lambda = r/l (docs/engine.md gives each formula and its
source). Angles are measured clockwise from vertical in the side view (x forward, y up), so a
direction at angle a is (sin a, cos a). Crank angle phi = w t, zero at top dead centre of the
first cylinder; s = +1 when the crank turns forward (like the wheels), -1 backward. Cylinder k
has axis angle psi_k and crank throw offset delta_k; its crank pin points at
a_k = psi_1 + s (phi + delta_k), and its crank angle from its own TDC is
phi_k = phi + delta_k - s (psi_k - psi_1). The shaking force on the housing is

    F = w^2 r [ sum_k m_rec (cos phi_k + lambda cos 2 phi_k) u_k + sum_j (m_rot - beta m_rec) e(a_j) ]

with u_k = e(psi_k) the cylinder axis (toward the head), j over the crank throws (one per
cylinder, but one pin for both of a 90-degree V-twin: m_rot and the counterweight are per
throw), and beta the counterweight overbalance as a fraction of one cylinder's m_rec; balance shafts remove the fractions b1, b2 of the net first and second orders.
The moment on the powertrain is M = d_x F_y - d_y F_x, (d_x, d_y) the crank axis from the
powertrain CoM. The terms of size lambda^3 and smaller are dropped: orders 4, 6, …, and the
second order's own lambda^3 / 4 (1.8 % of it at lambda = 0.27).

Every amplitude is a phasor per (rad/s)^2 of crank speed: F(t) = Re(F_k w^2 exp(i k w t)).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.engine import EngineSpec, engine_of
from ..core.errors import InputError
from ..core.limits import RPM_RANGE
from ..kernels.system import MAX_POINTS, _real_array
from .transfer import output_signals, require_finite_response, select, signal_names, signal_response

__all__ = ["cylinders", "throws", "redline_note", "shaking_orders", "shaking_force", "peak_magnitude", "EngineResponse",
           "engine_response", "check_rpm"]

_SAMPLES = 16      # per revolution: exact for the orders 1 and 2 of the truncated series


def cylinders(spec: EngineSpec) -> list:
    """(axis angle psi_k, throw offset delta_k) of each cylinder, rad."""
    psi = spec.cylinder_angle
    return {
        "single": [(psi, 0.0)],
        "twin-360": [(psi, 0.0), (psi, 0.0)],
        "twin-180": [(psi, 0.0), (psi, np.pi)],
        "twin-270": [(psi, 0.0), (psi, 1.5 * np.pi)],
        "v-twin-90": [(psi - np.pi / 4, 0.0), (psi + np.pi / 4, 0.0)],   # one crank pin
        "table": [],
    }[spec.layout]


def throws(spec: EngineSpec) -> list:
    """The throw offset delta_j of each crank throw (pin), rad: one per cylinder, except the
    90-degree V-twin's two cylinders on one pin."""
    if spec.layout == "v-twin-90":
        return [0.0]
    return [delta for _, delta in cylinders(spec)]


def _direction(a):
    return np.stack([np.sin(a), np.cos(a)], axis=-1)


def _slider_crank_force(spec: EngineSpec, phi):
    """Shaking force (..., 2) at crank speed 1 rad/s, second-order series, before balance shafts."""
    phi = np.asarray(phi, dtype=float)
    s = 1.0 if spec.rotation == "forward" else -1.0
    lam, r = spec.crank_ratio, spec.crank_radius
    cyl = cylinders(spec)
    if not cyl:
        return np.zeros(phi.shape + (2,))
    psi1 = cyl[0][0]
    F = np.zeros(phi.shape + (2,))
    for psi, delta in cyl:
        phik = phi + delta - s * (psi - psi1)
        F += r * spec.reciprocating_mass * (np.cos(phik) + lam * np.cos(2 * phik))[..., None] * _direction(psi)
    for delta in throws(spec):                     # each pin's unbalance and counterweight, once
        F += r * (spec.rotating_mass - spec.counterweight * spec.reciprocating_mass) * _direction(psi1 + s * (phi + delta))
    return F


def shaking_orders(spec: EngineSpec):
    """Orders (n,) and phasors (n, 3) of (F_x, F_y, M) per (rad/s)^2, N and N*m.

    Built-in layouts give orders 1 and 2 (balance shafts applied); user orders are added
    (to an existing order of the same number, or as a new one). Orders come sorted.
    """
    amp = {}
    if spec.layout != "table":
        phi = 2 * np.pi * np.arange(_SAMPLES) / _SAMPLES
        F = _slider_crank_force(spec, phi)
        for k, keep in ((1, 1 - spec.primary_balancer), (2, 1 - spec.secondary_balancer)):
            fk = keep * 2.0 / _SAMPLES * np.sum(F * np.exp(-1j * k * phi)[:, None], axis=0)
            dx, dy = spec.crank_position
            amp[float(k)] = np.array([fk[0], fk[1], dx * fk[1] - dy * fk[0]])
    for o in spec.orders:
        add = np.array([o.fx, o.fy, o.m])
        amp[o.order] = amp.get(o.order, 0) + add
    orders = np.array(sorted(amp))
    return orders, np.array([amp[k] for k in orders], dtype=complex).reshape(-1, 3)


def shaking_force(spec: EngineSpec, t, rpm):
    """(F_x, F_y, M)(t) (..., 3), N and N*m, at constant rpm: the orders summed in time."""
    w = 2 * np.pi * float(rpm) / 60
    orders, a = shaking_orders(spec)
    t = np.asarray(t, dtype=float)
    return np.real(w**2 * np.sum(a[None] * np.exp(1j * np.multiply.outer(t, orders) * w)[..., None], axis=-2))


def peak_magnitude(vx, vy):
    """Largest |Re((vx, vy) e^{i wt})| over a cycle: the semi-major axis of the force ellipse."""
    vx, vy = np.asarray(vx), np.asarray(vy)
    s = np.abs(vx) ** 2 + np.abs(vy) ** 2
    return np.sqrt(np.maximum(0.5 * (s + np.abs(vx * vx + vy * vy)), 0.0))


def redline_note(rpm, redline_rpm) -> str | None:
    """The note for engine speeds ``rpm`` past the config's ``redline_rpm`` (its shaking orders
    are extrapolated there), or None."""
    top = float(np.max(rpm))
    if top <= redline_rpm:
        return None
    return (f"the engine reaches {top:.0f} rpm, past the config's redline ({redline_rpm:g} rpm): "
            "its shaking orders are extrapolated there")


def check_rpm(rpm, what: str = "rpm") -> np.ndarray:
    """Engine speeds (R,), rev/min: a 1-D array of at most ``MAX_POINTS`` speeds within
    :data:`isoride.core.limits.RPM_RANGE`; else an InputError naming ``what``."""
    r = np.atleast_1d(_real_array(rpm, what))
    if r.ndim != 1 or r.size == 0 or r.size > MAX_POINTS:
        raise InputError(f"{what} must be a 1-D array of 1 to {MAX_POINTS} engine speeds, got shape {r.shape}")
    lo, hi = RPM_RANGE
    bad = ~((r >= lo) & (r <= hi))                      # also NaN
    if bad.any():
        raise InputError(f"{what} must lie between {lo:g} and {hi:g} rev/min, got {r[bad][0]:g}")
    return r


@dataclass(frozen=True)
class EngineResponse:
    """Complex amplitudes of outputs per engine speed and order: y(t) = Re(values e^{i k w t})."""

    rpm: np.ndarray          # (R,)
    orders: np.ndarray       # (n_orders,)
    outputs: tuple           # output names
    units: tuple
    values: np.ndarray       # (R, n_orders, n_outputs), or (B, R, n_orders, n_outputs)
    forcing: np.ndarray      # (R, n_orders, 3): (F_x, F_y, M) phasors, N and N*m

    def output(self, name) -> np.ndarray:
        """The amplitudes of one output, (R, n_orders) (batch axis first)."""
        (i,) = select([name], self.outputs, "output")
        return self.values[..., i]

    def force_magnitude(self, fx, fy) -> np.ndarray:
        """Peak magnitude of the in-plane force made of two outputs (e.g. iso1_fx, iso1_fy)."""
        return peak_magnitude(self.output(fx), self.output(fy))

    @property
    def frame_force(self) -> np.ndarray:
        """Peak magnitude of the total in-plane force on the frame, N: (R, n_orders)."""
        return self.force_magnitude("frame_fx", "frame_fy")

    @property
    def shaking_force(self) -> np.ndarray:
        """Peak magnitude of the in-plane shaking force, N: (R, n_orders)."""
        return peak_magnitude(self.forcing[..., 0], self.forcing[..., 1])

    @property
    def transmissibility(self) -> np.ndarray:
        """Force transmissibility to the frame, |frame force| / |shaking force| (NaN where no force)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            shaking = self.shaking_force
            return np.where(shaking > 0, self.frame_force / np.where(shaking > 0, shaking, 1), np.nan)

    def plot(self, ax=None, outputs=None, orders=None):
        """Amplitude of ``outputs`` (default: ``frame_fx``, ``frame_fy``, ``frame_m``) against rpm,
        one Axes per order of ``orders`` (default all): one given Axes gets every curve, labelled
        with output, order and unit. Returns the figure."""
        from ..present.plots import plot_engine

        return plot_engine(self, outputs=outputs, orders=orders, ax=ax)

    def to_dict(self) -> dict:
        return {"rpm": self.rpm, "orders": self.orders, "outputs": list(self.outputs),
                "magnitude": np.abs(self.values), "phase_rad": np.angle(self.values),
                "units": {"rpm": "rev/min", "orders": "1", "magnitude": list(self.units), "phase_rad": "rad"}}


def engine_response(model, rpm, outputs=None, params=None, engine=None, route="auto", threads=None) -> EngineResponse:
    """Response of named outputs to the engine's shaking orders over engine speed.

    Parameters
    ----------
    model : Model
    rpm : array_like, shape (R,)
        Engine speeds, rev/min, within :data:`isoride.core.limits.RPM_RANGE`; order k excites
        k * rpm / 60 Hz.
    outputs : list of str, optional
        Names from ``model.outputs`` (default: all).
    params : array_like, shape (P,) or (B, P), optional
        Parameter vector(s); default: the config's. A batch adds a leading axis to ``values``.
    engine : EngineSpec, optional
        Default: the config's ``[engine]`` table.
    route, threads
        As for :func:`isoride.analysis.transfer.transfer` (C where it builds, else NumPy).

    Returns
    -------
    EngineResponse

    Raises
    ------
    InputError
        For bad speeds, names, params or ``engine``, and for a response that is not finite
        (naming the speed and order and, in a batch, the set).
    """
    if engine is not None and not isinstance(engine, EngineSpec):
        raise InputError(f"engine must be an EngineSpec (isoride.core.engine.parse_engine of an [engine] "
                         f"table) or None for the config's, got {engine!r}")
    spec = engine if engine is not None else engine_of(model.config)
    r = check_rpm(rpm)
    signals = getattr(model, "outputs", None) or output_signals(model)     # built once per model
    names = [s.name for s in signals]
    rows = select(outputs, names, "output")
    cols = select(["engine_fx", "engine_fy", "engine_m"], signal_names(model, "input"), "input")
    p = model.check_params(params)
    orders, amp = shaking_orders(spec)
    w2 = (2 * np.pi * r / 60) ** 2
    forcing = w2[:, None, None] * amp[None]                        # (R, n_orders, 3)
    f = (r[:, None] * orders[None, :] / 60).reshape(-1)              # order k at k rpm / 60 Hz, (R * n_orders,)
    H = signal_response(model, f, rows, cols, p, route, threads)   # one solve for all
    at = lambda k: f"{r[k // orders.size]:.6g} rpm, order {orders[k % orders.size]:g} ({f[k]:.6g} Hz)"  # noqa: E731
    require_finite_response(H, f, p, "rpm", at)
    H = H.reshape(H.shape[:-3] + (r.size, orders.size) + H.shape[-2:])     # (..., R, n_orders, n_out, 3)
    values = np.einsum("...rkoi,rki->...rko", H, forcing)
    require_finite_response(values.reshape(values.shape[:-3] + (-1, values.shape[-1], 1)), f, p, "rpm", at)
    return EngineResponse(r, orders, tuple(names[i] for i in rows), tuple(signals[i].unit for i in rows),
                          values, forcing)
