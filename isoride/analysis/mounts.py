"""Dynamic stiffness of isolator models: K*(f) = K' + i K'' per axis, SI units (N/m).

|K*| is the dynamic stiffness, delta = atan2(K'', K') the loss angle. The models:

- Kelvin-Voigt: K* = k + i w c.
- Generalised Maxwell (Prony series): K* = k_inf + sum_i k_i i w tau_i / (1 + i w tau_i),
  tau_i = c_i / k_i; static stiffness k_inf, high-frequency limit k_inf + sum k_i.
- Fractional Kelvin-Voigt: K* = k (1 + (i w tau)^alpha), 0 < alpha < 1.
- Measured table: |K*| and delta interpolated linearly in log f.
- Lumped hydraulic mount with an inertia track (Singh, Kim & Ravindra, JSV 158, 1992; Kim &
  Singh, JSV 163, 1993): top displacement x, chamber pressures p1, p2 (compliances C1, C2),
  track flow q (inertance I_i, resistance R_i), piston area A_p, rubber path k_r, c_r:

      C1 s p1 = A_p s x - q,   C2 s p2 = q,   (I_i s + R_i) q = p1 - p2,
      F = (k_r + c_r s) x + A_p p1.

  With s = i w, q = p1 / (I_i s + R_i + 1/(C2 s)) and p1 = A_p s x / (C1 s + 1/(I_i s + R_i + 1/(C2 s))),
  so that, with Y = 1 + C2 R_i s + C2 I_i s^2,

      K* = k_r + c_r s + A_p^2 Y / (C1 Y + C2),

  regular at s = 0: static stiffness k_r + A_p^2 / (C1 + C2) (both chambers in series), and
  k_r + c_r s + A_p^2 / C1 once the track's fluid no longer moves (high frequency).

State form (:class:`StateForm`): a Maxwell or hydraulic mount is linear with internal states z,
its force on the elongation e

    f = d0 e + d1 e' + c^T z,   z' = A z + b e,   so that K*(s) = d0 + d1 s + c^T (s I - A)^-1 b.

- Maxwell: z_i the deflection of branch i's damper (m): z_i' = (e - z_i) / tau_i, and
  f = (k_inf + sum k_i) e - sum k_i z_i.
- Hydraulic: the fluid column as the equivalent piston displacement x_f = V / A_p (m), V the
  volume through the track: a mass m_f = I_i A_p^2 between the upper chamber's spring
  k_1 = A_p^2 / C1 (to the top) and the lower one's k_2 = A_p^2 / C2 with the track's damper
  c_f = R_i A_p^2 (to the housing):

      m_f x_f'' + c_f x_f' + (k_1 + k_2) x_f = k_1 e,   f = (k_r + k_1) e + c_r e' - k_1 x_f,

  which is the closed form above (the fluid's inertia is taken relative to the housing, as the
  lumped model takes it). Its states are x_f and x_f'.
"""
from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..core.errors import InputError
from ..core.units import parse_quantity

__all__ = ["Mount", "StateForm", "read_mount_csv", "unused_parameters", "with_state_forms", "MaxwellApproximation", "maxwell_approximation", "kelvin_voigt", "maxwell", "fractional", "table", "hydraulic", "loss_angle",
           "HYDRAULIC_UNITS", "MODELS"]

MODELS = ("kelvin-voigt", "maxwell", "fractional", "hydraulic", "table")
HYDRAULIC_UNITS = {"k_r": "N/m", "c_r": "N*s/m", "A_p": "m^2", "C1": "m^5/N", "C2": "m^5/N",
                   "I_i": "kg/m^4", "R_i": "N*s/m^5"}


def _positive(name, value, allow_zero=False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise InputError(f"{name} must be {'non-negative' if allow_zero else 'positive'} and finite, got {value!r}")
    return v


def _frequencies(f) -> np.ndarray:
    f = np.asarray(f, dtype=float)
    if not np.all(np.isfinite(f)) or np.any(f < 0):
        raise InputError("frequencies must be finite and non-negative (Hz)")
    return f


def loss_angle(K) -> np.ndarray:
    """delta = atan2(K'', K'), rad."""
    return np.angle(K)


@dataclass(frozen=True)
class StateForm:
    """f = d0 e + d1 e' + c^T z, z' = A z + b e (see the module's docstring); SI units."""

    d0: float               # N/m
    d1: float               # N*s/m
    A: np.ndarray           # (m, m), 1/s and 1/s^2
    b: np.ndarray           # (m,)
    c: np.ndarray           # (m,), N/m per unit of each state
    states: tuple           # name of each state (suffixes such as "branch1", "fluid", "fluid_vel")
    units: tuple            # its SI unit
    storage: np.ndarray = None      # S (1 + m, 1 + m): stored energy 1/2 y^T S y of y = [e, z], J
    dissipation: np.ndarray = None  # D (1 + m, 1 + m): the internal dampers' power y^T D y, W

    def power_check(self, e, ed, z) -> float:
        """f e' - d/dt(1/2 y^T S y) - d1 e'^2 - y^T D y at one state: 0 for a passive form whose
        storage and dissipation are stated (the energy balance's terms)."""
        y = np.r_[e, z]
        yd = np.r_[ed, self.A @ z + self.b * e]
        f = self.d0 * e + self.d1 * ed + self.c @ z
        return float(f * ed - y @ self.storage @ yd - self.d1 * ed**2 - y @ self.dissipation @ y)

    def stiffness(self, s) -> np.ndarray:
        """K*(s) at complex s (rad/s) from the state form."""
        s = np.asarray(s, dtype=complex)
        m = self.b.size
        out = np.empty(s.shape, complex)
        for i, si in np.ndenumerate(s):
            out[i] = self.d0 + self.d1 * si + self.c @ np.linalg.solve(si * np.eye(m) - self.A, self.b)
        return out


@dataclass(frozen=True)
class Mount:
    """A mount model: ``K(f)`` complex N/m at f Hz, ``static`` K*(0), ``describe()``, and
    ``state_form`` (a :class:`StateForm`) where it is linear with finitely many states
    (Kelvin-Voigt with none, Maxwell, hydraulic); None for a fractional or a table mount."""

    model: str
    values: dict            # the model's parameters, SI
    units: dict             # their SI units
    _k: object = None       # w (rad/s) -> K*
    state_form: StateForm | None = None

    def K(self, f_hz) -> np.ndarray:
        """Complex dynamic stiffness at ``f_hz`` (Hz), N/m, shaped as ``f_hz``."""
        return np.asarray(self._k(2 * np.pi * _frequencies(f_hz)), dtype=complex)

    def dynamic_stiffness(self, w) -> np.ndarray:
        """K* at angular frequency ``w`` (rad/s), unchecked: a real w >= 0, or for a rational model
        (Kelvin-Voigt, Maxwell, hydraulic) a complex one, w = s / i (the closed form, not the state form)."""
        return np.asarray(self._k(w), dtype=complex)

    @property
    def static(self) -> float:
        """K*(0), N/m."""
        return float(np.real(self.K(0.0)))

    def describe(self) -> str:
        parts = []
        for name, value in self.values.items():
            if isinstance(value, (list, tuple)):
                parts.append(f"{name} = [{', '.join(f'({a:.6g}, {b:.6g})' for a, b in value)}] {self.units[name]}")
            else:
                parts.append(f"{name} = {value:.6g} {self.units[name]}".rstrip())
        return f"{self.model}: " + ", ".join(parts)


def kelvin_voigt(k, c) -> Mount:
    """K* = k + i w c (k N/m, c N*s/m)."""
    k, c = _positive("k", k), _positive("c", c, allow_zero=True)
    empty = np.zeros(0)
    return Mount("kelvin-voigt", {"k": k, "c": c}, {"k": "N/m", "c": "N*s/m"}, lambda w: k + 1j * w * c,
                 StateForm(k, c, np.zeros((0, 0)), empty, empty, (), (), np.array([[k]]), np.zeros((1, 1))))


def maxwell(k_inf, branches) -> Mount:
    """K* = k_inf + sum k_i i w tau_i / (1 + i w tau_i), tau_i = c_i / k_i; ``branches`` [(k_i N/m, c_i N*s/m)]."""
    k_inf = _positive("k_inf", k_inf)
    try:
        pairs = [(float(a), float(b)) for a, b in branches]
    except (TypeError, ValueError):
        raise InputError(f"branches must be a list of (k_i, c_i) pairs, got {branches!r}") from None
    if not pairs:
        raise InputError("a Maxwell model needs at least one branch (k_i, c_i)")
    pairs = [(_positive(f"branch {i} k_i", a), _positive(f"branch {i} c_i", b)) for i, (a, b) in enumerate(pairs)]
    taus = np.array([c / k for k, c in pairs])
    ks = np.array([k for k, _ in pairs])

    def K(w):
        iwt = 1j * np.multiply.outer(w, taus)
        return k_inf + np.sum(ks * iwt / (1 + iwt), axis=-1)
    rate = 1 / taus
    # stored: 1/2 k_inf e^2 + sum 1/2 k_i (e - z_i)^2; dissipated: sum c_i z_i'^2 = (k_i^2 / c_i) (e - z_i)^2
    m = ks.size
    S = np.zeros((m + 1, m + 1))
    S[0, 0], S[0, 1:], S[1:, 0], S[1:, 1:] = k_inf + ks.sum(), -ks, -ks, np.diag(ks)
    g = ks**2 / (ks * taus)
    D = np.zeros((m + 1, m + 1))
    D[0, 0], D[0, 1:], D[1:, 0], D[1:, 1:] = g.sum(), -g, -g, np.diag(g)
    form = StateForm(k_inf + ks.sum(), 0.0, np.diag(-rate), rate, -ks,
                     tuple(f"branch{i + 1}" for i in range(ks.size)), ("m",) * ks.size, S, D)
    return Mount("maxwell", {"k_inf": k_inf, "branches": pairs}, {"k_inf": "N/m", "branches": "(N/m, N*s/m)"}, K,
                 form)


def fractional(k, tau, alpha) -> Mount:
    """K* = k (1 + (i w tau)^alpha), k N/m, tau s, 0 < alpha < 1."""
    k, tau, alpha = _positive("k", k), _positive("tau", tau), _positive("alpha", alpha)
    if not alpha < 1:
        raise InputError(f"alpha must lie between 0 and 1, got {alpha:g}")
    # (i w tau)^alpha = (w tau)^alpha e^{i alpha pi / 2} for w >= 0
    phase = np.exp(0.5j * np.pi * alpha)
    return Mount("fractional", {"k": k, "tau": tau, "alpha": alpha}, {"k": "N/m", "tau": "s", "alpha": ""},
                 lambda w: k * (1 + (np.asarray(w) * tau) ** alpha * phase))


def hydraulic(k_r, c_r, A_p, C1, C2, I_i, R_i) -> Mount:
    """The lumped inertia-track hydraulic mount (see the module's docstring; units :data:`HYDRAULIC_UNITS`)."""
    given = {"k_r": k_r, "c_r": c_r, "A_p": A_p, "C1": C1, "C2": C2, "I_i": I_i, "R_i": R_i}
    v = {n: _positive(n, x, allow_zero=n in ("c_r", "R_i")) for n, x in given.items()}

    def K(w):
        s = 1j * np.asarray(w)
        Y = 1 + v["C2"] * v["R_i"] * s + v["C2"] * v["I_i"] * s**2
        return v["k_r"] + v["c_r"] * s + v["A_p"] ** 2 * Y / (v["C1"] * Y + v["C2"])
    m_f, c_f = v["I_i"] * v["A_p"] ** 2, v["R_i"] * v["A_p"] ** 2
    k1, k2 = v["A_p"] ** 2 / v["C1"], v["A_p"] ** 2 / v["C2"]
    # stored: 1/2 k_r e^2 + 1/2 k_1 (e - x_f)^2 + 1/2 k_2 x_f^2 + 1/2 m_f x_f'^2; dissipated: c_r e'^2 + c_f x_f'^2
    S = np.array([[v["k_r"] + k1, -k1, 0.0], [-k1, k1 + k2, 0.0], [0.0, 0.0, m_f]])
    form = StateForm(v["k_r"] + k1, v["c_r"], np.array([[0.0, 1.0], [-(k1 + k2) / m_f, -c_f / m_f]]),
                     np.array([0.0, k1 / m_f]), np.array([-k1, 0.0]), ("fluid", "fluid_vel"), ("m", "m/s"),
                     S, np.diag([0.0, 0.0, c_f]))
    return Mount("hydraulic", v, dict(HYDRAULIC_UNITS), K, form)


def table(f, magnitude, loss_angle, extrapolate=False, where="the mount table",
          allow="extrapolate=True holds its end values") -> Mount:
    """Measured |K*| (N/m) and delta (rad) at ``f`` (Hz), interpolated linearly in log f.

    Outside the measured band the table is refused (an InputError naming ``where`` and the band,
    and saying ``allow``) unless ``extrapolate``, which holds the end values; ``static`` is then
    the lowest point's K'.
    """
    f, mag, delta = (np.asarray(x, dtype=float).ravel() for x in (f, magnitude, loss_angle))
    if not (f.size == mag.size == delta.size) or f.size < 2:
        raise InputError("a table needs at least two rows of f, |K*| and delta of the same length")
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(mag)) and np.all(np.isfinite(delta))):
        raise InputError("a table's f, |K*| and delta must be finite")
    def first(bad, what):                # the lowest-listed point that breaks a rule, by its frequency
        j = int(np.flatnonzero(bad)[0])
        return f"{what}: at f = {f[j]:g} Hz, {{}}".format

    if np.any(f <= 0) or np.any(np.diff(f) <= 0):
        bad = np.r_[f[:1] <= 0, np.diff(f) <= 0]
        raise InputError(first(bad, "a table's frequencies must be positive and strictly increasing")(
            "not above the frequency before it" if np.any(np.diff(f) <= 0) and f[0] > 0 else "not positive"))
    if np.any(mag <= 0):
        raise InputError(first(mag <= 0, "a table's |K*| must be positive")(f"{mag[mag <= 0][0]:g} N/m"))
    if np.any(np.abs(delta) >= np.pi / 2):
        bad = np.abs(delta) >= np.pi / 2
        raise InputError(first(bad, "a table's loss angle must lie within +-90 deg")(
            f"{np.degrees(delta[bad][0]):g} deg"))
    lo, hi = f[0], f[-1]
    logf, logm = np.log(f), np.log(mag)

    def K(w):
        fq = np.asarray(w) / (2 * np.pi)
        if not extrapolate and np.any((fq < lo * (1 - 1e-12)) | (fq > hi * (1 + 1e-12))):
            raise InputError(f"{where} covers {lo:g} to {hi:g} Hz only; asked for "
                             f"{np.min(fq):g} to {np.max(fq):g} Hz ({allow})")
        x = np.log(np.clip(fq, lo, hi))
        return np.exp(np.interp(x, logf, logm)) * np.exp(1j * np.interp(x, logf, delta))
    return Mount("table", {"f_min": lo, "f_max": hi, "points": float(f.size)},
                 {"f_min": "Hz", "f_max": "Hz", "points": ""}, K)


# --- a measured table from its CSV ------------------------------------------------------------

MAX_ROWS = 100_000          # rows of a mount CSV


def _unit_of(header: str, name: str, si_unit: str, path) -> float:
    """The SI factor of the unit in parentheses of a CSV header ``name (unit)``."""
    text = header.strip()
    if "(" not in text or not text.endswith(")"):
        raise InputError(f"{path}: column {header!r} states no unit; write it as '{name} ({si_unit})'")
    unit = text[text.index("(") + 1:-1].strip()
    try:
        return parse_quantity(f"1 {unit}", si_unit)
    except ValueError as exc:
        got = getattr(exc, "got", None)              # a unit of another dimension, or no unit at all
        why = f"it is {got}" if got else str(exc)
        if si_unit == "rad":                         # a bare number could be radians or the loss factor tan(delta)
            why += "; write the angle in 'deg' or 'rad' (a loss factor tan(delta) is not an angle)"
        raise InputError(f"{path}: column {header!r}: {unit!r} is not a unit of {si_unit} ({why})") from None


def read_mount_csv(path):
    """(f Hz, |K*| N/m, delta rad) from a CSV with columns ``f (Hz)``, ``|K*| (N/m)`` (any unit of
    stiffness), ``delta (deg)`` (or rad); lines starting with # are comments."""
    try:
        with open(path, encoding="utf-8-sig") as fh:
            text = fh.read(1 << 24)
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not UTF-8 text") from None
    lines = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    if len(rows) < 2:
        raise InputError(f"{path}: expected a header 'f (Hz), |K*| (N/m), delta (deg)' and data rows")
    header = [h.strip() for h in rows[0]]
    wanted = {"f": "Hz", "|K*|": "N/m", "delta": "rad"}
    found = {}
    for i, h in enumerate(header):
        key = h.split("(")[0].strip()
        if key in wanted:
            found[key] = (i, _unit_of(h, key, wanted[key], path))
    missing = [k for k in wanted if k not in found]
    if missing:
        raise InputError(f"{path}: no column {', '.join(repr(m) for m in missing)}; the header has "
                         f"{', '.join(map(repr, header))} (expected 'f (Hz)', '|K*| (N/m)', 'delta (deg)')")
    if len(rows) - 1 > MAX_ROWS:
        raise InputError(f"{path}: more than {MAX_ROWS} rows")
    data = np.empty((len(rows) - 1, 3))
    for r, row in enumerate(rows[1:]):
        for j, key in enumerate(wanted):
            i, factor = found[key]
            try:
                data[r, j] = float(row[i]) * factor
            except (IndexError, ValueError):
                raise InputError(f"{path}: row {r + 2}: cannot read column {header[i]!r} as a number") from None
    order = np.argsort(data[:, 0])
    data = data[order]
    try:
        table(*data.T)               # the same checks as a table: positive, increasing, |delta| < 90 deg
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    return data[:, 0], data[:, 1], data[:, 2]



# --- a Maxwell approximation of a mount without a state form -----------------------------------

BRANCHES_PER_DECADE = 2


@dataclass(frozen=True)
class MaxwellApproximation:
    """A Maxwell model standing in for a fractional or table mount over ``band_hz``, with its worst
    errors there: |K*| in %, delta in degrees."""

    mount: Mount
    band_hz: tuple
    worst_magnitude_pct: float
    worst_loss_angle_deg: float

    def describe(self) -> str:
        return (f"Maxwell approximation over {self.band_hz[0]:g}-{self.band_hz[1]:g} Hz, "
                f"{len(self.mount.values['branches'])} branches: worst error |K*| "
                f"{self.worst_magnitude_pct:.3g} %, delta {self.worst_loss_angle_deg:.3g} deg")


def maxwell_approximation(mount: Mount, band_hz, per_decade=BRANCHES_PER_DECADE) -> MaxwellApproximation:
    """The Maxwell model with the mount's static stiffness and relaxation times log-spaced
    ``per_decade`` over ``band_hz`` (and half a decade beyond each end) whose branch stiffnesses,
    non-negative (so that the model is passive and stable), fit K* over the band in relative
    least squares (SciPy's NNLS)."""
    from scipy.optimize import nnls

    lo, hi = (float(x) for x in band_hz)
    if not 0 < lo < hi:
        raise InputError(f"the band of a Maxwell approximation must have 0 < f_lo < f_hi, got {lo:g}, {hi:g} Hz")
    decades = np.log10(hi / lo)
    f = np.geomspace(lo, hi, int(np.ceil(40 * decades)) + 2)
    K = mount.K(f)
    w = 2 * np.pi * f
    taus = 1 / (2 * np.pi * np.geomspace(lo / 10**0.5, hi * 10**0.5, int(np.ceil(per_decade * (decades + 1))) + 1))
    iwt = 1j * np.multiply.outer(w, taus)
    basis = (iwt / (1 + iwt)) / np.abs(K)[:, None]
    if mount.model == "table":          # no static stiffness given: k_inf is fitted too
        basis = np.hstack([(1 / np.abs(K))[:, None], basis])
        target = K / np.abs(K)
    else:
        target = (K - mount.static) / np.abs(K)
    k, _ = nnls(np.vstack([basis.real, basis.imag]), np.r_[target.real, target.imag])
    if mount.model == "table":
        k_inf, k = k[0], k[1:]
        if not k_inf > 0:
            raise InputError(f"the mount table's K* over {lo:g}-{hi:g} Hz has no Maxwell form with a positive "
                             "static stiffness")
    else:
        k_inf = mount.static
    keep = k > 0
    if not np.any(keep):
        raise InputError(f"a {mount.model} mount with no rise of |K*| over {lo:g}-{hi:g} Hz has no Maxwell form")
    fitted = maxwell(k_inf, [(ki, ki * ti) for ki, ti in zip(k[keep], taus[keep])])
    Kf = fitted.K(f)
    return MaxwellApproximation(fitted, (lo, hi), float(np.max(np.abs(np.abs(Kf) / np.abs(K) - 1))) * 100,
                                float(np.degrees(np.max(np.abs(np.angle(Kf) - np.angle(K))))))


def with_state_forms(axes, band_hz) -> tuple:
    """(axes, notes): the mount axes (:class:`isoride.kernels.system.MountAxis`) with each one that
    has no state form (fractional, table) given its :func:`maxwell_approximation` over ``band_hz``,
    and ((axis name, approximation), ...) of those."""
    import dataclasses

    out, notes = [], []
    for m in axes:
        if m.state_form is None:
            fit = maxwell_approximation(m.law, band_hz)
            m = dataclasses.replace(m, law=fit.mount)
            notes.append((m.name, fit))
        out.append(m)
    return tuple(out), tuple(notes)


# --- mounts in a model's frequency responses ----------------------------------------------------

def axis_model(axis, k) -> Mount:
    """The :class:`Mount` of a config's frequency-dependent axis (an
    :class:`isoride.core.mounts.AxisMount`) whose static stiffness is ``k`` (N/m)."""
    v = axis.values
    if axis.model == "fractional":
        return fractional(k, v["tau"], v["alpha"])
    if axis.model == "maxwell":
        return maxwell(k, v["branches"])
    if axis.model == "hydraulic":
        k_r = k - v["A_p"] ** 2 / (v["C1"] + v["C2"])
        if not k_r > 0:
            raise InputError(f"isolator {axis.name!r}, axis {axis.axis}: a static stiffness of {k:g} N/m leaves its "
                             f"hydraulic mount's rubber path k_r = {k_r:g} N/m, not positive")
        return hydraulic(k_r, v["c_r"], v["A_p"], v["C1"], v["C2"], v["I_i"], v["R_i"])
    if axis.model == "table":                 # measured: the axis' k is its static stiffness, for statics
        return _table_file(v["file"], bool(v.get("extrapolate", False)), axis.key, getattr(axis, "source", ""))
    raise InputError(f"isolator {axis.name!r}, axis {axis.axis}: no frequency-dependent model {axis.model!r}")


@lru_cache(maxsize=32)
def _table_file(path, extrapolate, key, source="") -> Mount:
    """The table mount of a CSV file (read once per path) as config key ``key`` of ``source`` names it."""
    where = f"{source}: {key}" if source else key
    try:
        return table(*read_mount_csv(path), extrapolate=extrapolate, where=f"{where} ({path})",
                     allow=f"extrapolate = true in {key} holds its end values")
    except InputError as exc:
        if str(path) in str(exc):
            raise
        raise InputError(f"{path}: {exc}") from None


def axis_stiffness(axis, k, f_hz) -> np.ndarray:
    """K* (B, N) of a config's frequency-dependent axis at static stiffnesses ``k`` (B,) N/m and
    ``f_hz`` (N,) Hz: :func:`axis_model`'s K* per set, the frequency dependence evaluated once. A set
    enters through its k alone, as a factor (fractional: K* = k (1 + (i w tau)^alpha)) or a term
    (Maxwell: k_inf = k; hydraulic: k_r = k - A_p^2 / (C1 + C2)), whose rest is evaluated at the
    config's k (``axis.values["k"]``), so that a set's K* does not depend on the others in its batch;
    the softest set is checked."""
    k = np.asarray(k, dtype=float)
    axis_model(axis, float(k.min()))            # an InputError where it leaves no model (hydraulic k_r <= 0)
    if axis.model == "fractional":
        return k[:, None] * axis_model(axis, 1.0).K(f_hz)
    if axis.model in ("maxwell", "hydraulic"):
        ref = float(axis.values["k"])
        return k[:, None] + (axis_model(axis, ref).K(f_hz) - ref)
    if axis.model == "table":                 # measured: the same K* whatever the set's k
        return np.broadcast_to(axis_model(axis, float(k[0])).K(f_hz), (k.size, np.size(f_hz))).copy()
    ks, which = np.unique(k, return_inverse=True)
    return np.stack([axis_model(axis, x).K(f_hz) for x in ks])[which]


def _parameter_indices(axis, pnames) -> list:
    """Indices in ``pnames`` of the mount's own parameters (:meth:`AxisMount.parameter_names`)."""
    names = axis.parameter_names()
    flat = [n for key, v in names.items() for n in ([x for pair in v for x in pair] if key == "branches" else [v])]
    return [pnames.index(n) for n in flat]


def unused_parameters(model) -> dict:
    """{parameter name: why} for the parameters a model's mounts leave without effect: the damping
    of an axis whose mount's K* replaces it (its stiffness stays the static one)."""
    return {f"iso{a.isolator}_c{a.axis}": f"isolator {a.name!r} axis {a.axis} has a {a.model} mount ({a.key}), "
                                          "whose K* replaces its damping"
            for a in (frequency_dependent_axes(model) if getattr(model, "config", None) is not None else ())}


def frequency_dependent_axes(model) -> tuple:
    """The model's frequency-dependent isolator axes (:func:`isoride.core.mounts.axis_mounts`, read
    once per model: ``Model.mount_definitions``)."""
    return model.mount_definitions


def refuse_mounts(model, what: str, instead: str = 'route="solve" of transfer, engine_response or frf') -> None:
    """An InputError where ``model`` has frequency-dependent mounts, which ``what`` cannot take."""
    axes = frequency_dependent_axes(model) if getattr(model, "config", None) is not None else ()
    if axes:
        a = axes[0]
        more = f" (and {len(axes) - 1} more axes)" if len(axes) > 1 else ""
        raise InputError(f"isolator {a.name!r} has a frequency-dependent {a.model} mount ({a.key}){more}, which "
                         f"{what} does not take: use {instead}")


_INPUTS_CHECKED = set()      # (kernel name, stiffness index) whose stiffness moves no input matrix


def _check_inputs(model, axis, jk):
    """An InputError where the axis' stiffness moves an input matrix (Khat or the engine loads): a
    property of the kernel's structure, checked once per kernel at the config's values."""
    key = (model.kernel.name, jk)
    if key in _INPUTS_CHECKED:
        return
    p = model.parameter_vector()
    moved = (np.abs(model.matrix_jacobians(p).Khat[jk]).max()
             + np.abs(model.signal_jacobians(p, np.zeros((0, 2))).B[jk]).max())
    if moved > 0:
        raise InputError(f"isolator {axis.name!r}: its stiffness moves an input matrix; a frequency-dependent "
                         "mount there is not supported")
    _INPUTS_CHECKED.add(key)


def _axis_columns(model, axis, p, Cq):
    """(jk, jc, a, d) of one axis: its stiffness' and damping's parameter indices, its elongation
    row a of ``Cq`` (the outputs at ``p``, with the config's points) and the output column d that
    its force moves. The outputs are affine in the stiffness k (each force output is k e plus the
    others' terms), so d a^T = (Cq(k) - Cq(0)) / k, exact to rounding."""
    from .transfer import point_array

    names = [o[0] for o in model.kernel.module.OUTPUTS]
    pnames = model.parameter_names
    jk = pnames.index(f"iso{axis.isolator}_k{axis.axis}")
    jc = pnames.index(f"iso{axis.isolator}_c{axis.axis}")
    _check_inputs(model, axis, jk)
    a = Cq[..., names.index(f"iso{axis.isolator}_d{axis.axis}"), :]
    kp = model.kernel_params(np.asarray(p, float)).copy()
    k = kp[..., jk].copy()
    kp[..., jk] = 0.0
    Cq0 = model.kernel.module.outputs(kp, point_array(model))[0]
    d = np.einsum("...on,...n->...o", Cq - Cq0, a) / (k * np.einsum("...n,...n->...", a, a))[..., None]
    return jk, jc, a, d


def _axis_at(axis, own, values, pnames):
    """``axis`` with its own parameters (indices ``own`` into ``pnames``) at ``values``."""
    return axis.at(dict(zip((pnames[c] for c in own), values)).__getitem__)


def _own_groups(axis, P, pnames):
    """The distinct sets of ``axis``' own parameters among the rows of P (g, own), each row's set
    (B,), and the axis at one set of them (row -> axis)."""
    own = _parameter_indices(axis, pnames)
    if np.all(P[:, own] == P[:1, own]):           # (the common case: shared by every set, no sort)
        groups, which = P[:1, own], np.zeros(P.shape[0], dtype=np.intp)
    else:
        groups, which = np.unique(P[:, own], axis=0, return_inverse=True)
    return groups, which.reshape(-1), lambda row: _axis_at(axis, own, row, pnames)


def _check_sets(axis, P, jk, groups, which, at, batched, pnames):
    """Each group's softest set leaves ``axis`` a mount model (a hydraulic mount's k_r > 0), else
    the InputError of :func:`axis_model`, naming the set (``params[b]``, its static stiffness and
    the mount's own parameters) in a batch."""
    found = _set_problem(axis, P, jk, groups, which, at, pnames)
    if found is not None:
        b, text = found
        raise InputError(text if not batched else f"params[{b}] {text}")


def _set_problem(axis, P, jk, groups, which, at, pnames):
    """(set, "(its values): what is wrong") of the first group's softest set that leaves ``axis``
    no mount model, or None."""
    own = [jk, *_parameter_indices(axis, pnames)]
    for g, row in enumerate(groups):
        rows = np.flatnonzero(which == g)
        b = int(rows[np.argmin(P[rows, jk])])
        try:
            axis_model(at(row), float(P[b, jk]))
        except InputError as exc:
            values = ", ".join(f"{pnames[c]} = {P[b, c]:.4g}" for c in own)
            return b, f"({values}): {exc}"
    return None


def mount_set_problem(model, P):
    """(index, what is wrong) of the first parameter set of ``P`` (B, P) that leaves one of the
    model's frequency-dependent axes no mount model (a hydraulic mount without a rubber path),
    or None; :meth:`isoride.model.Model.check_params` names it before any chunk of a batch runs."""
    pnames = model.parameter_names
    for axis in frequency_dependent_axes(model):
        jk = pnames.index(f"iso{axis.isolator}_k{axis.axis}")
        groups, which, at = _own_groups(axis, P, pnames)
        found = _set_problem(axis, P, jk, groups, which, at, pnames)
        if found is not None:
            return found
    return None


def mount_terms(model, p, Cq, f_hz):
    """Rank-one corrections of the model's frequency-dependent axes at parameters ``p`` (P,) or
    (B, P), or None where it has none.

    An axis' elongation is e = a^T q (its ``iso{n}_d{x,y}`` row of ``Cq``); as a Kelvin-Voigt
    axis it adds (k + i w c) a a^T to Z(w) and (k + i w c) d e to each output, d its column of
    dCq/dk. Its mount replaces k + i w c by K*(w), so that

        Z <- Z + sum_j a_j Delta_j a_j^T,  y <- y + sum_j d_j Delta_j a_j^T X,
        Delta_j(w) = K*_j(w) - k_j - i w c_j.

    Returns (A (..., r, n), Dd (..., n_out, r), Delta (..., N, r)).
    """
    axes = frequency_dependent_axes(model)
    if not axes:
        return None
    w = 2 * np.pi * np.asarray(f_hz, float)
    P = np.atleast_2d(p)
    pnames = model.parameter_names
    A, Dd = [], []
    Delta = np.empty((P.shape[0], w.size, len(axes)), complex)          # filled axis by axis: no stacking
    for j, axis in enumerate(axes):
        jk, jc, a, d = _axis_columns(model, axis, p, Cq)
        groups, which, at = _own_groups(axis, P, pnames)
        _check_sets(axis, P, jk, groups, which, at, np.ndim(p) == 2, pnames)
        if len(groups) == 1:
            delta = axis_stiffness(at(groups[0]), P[:, jk], f_hz)
        else:
            delta = np.empty((P.shape[0], w.size), complex)
            for g, row in enumerate(groups):
                sel = which == g
                delta[sel] = axis_stiffness(at(row), P[sel, jk], f_hz)
        np.subtract(delta, P[:, jk, None] + 1j * w * P[:, jc, None], out=Delta[..., j])    # K* - k - i w c
        A.append(a)
        Dd.append(d)
    return np.stack(A, axis=-2), np.stack(Dd, axis=-1), (Delta if np.ndim(p) == 2 else Delta[0])


def axis_factors(axis, k, f_hz) -> tuple:
    """:func:`axis_stiffness` less the static stiffness, factored: (G (n, N) complex, which (B,) int,
    s (B,), t (B,)) such that K*[b] - k[b] = s[b] G[which[b]] + t[b] (N/m), the frequency dependence
    G evaluated once per distinct set of what it depends on besides k (a set's K* the same numbers as
    :func:`axis_stiffness`'s, to rounding):

    - fractional, K* = k K1(w), K1 = 1 + (i w tau)^alpha: s = k, G = K1, t = -k;
    - Maxwell and hydraulic, K* = k + (K_ref(w) - k_ref) at the config's k_ref: s = 1, G = K_ref - k_ref, t = 0;
    - a table, K* = K_tab(w): s = 1, G = K_tab, t = -k;
    - any other model: one G = K*(w) per distinct k, s = 1, t = -k.
    """
    k = np.asarray(k, dtype=float)
    axis_model(axis, float(k.min()))            # an InputError where it leaves no model (hydraulic k_r <= 0)
    ones, zeros = np.ones_like(k), np.zeros(k.size, dtype=np.intp)
    if axis.model == "fractional":
        return axis_model(axis, 1.0).K(f_hz)[None], zeros, k.copy(), -k
    if axis.model in ("maxwell", "hydraulic"):
        ref = float(axis.values["k"])
        return (axis_model(axis, ref).K(f_hz) - ref)[None], zeros, ones, np.zeros_like(k)
    if axis.model == "table":                 # measured: the same K* whatever the set's k
        return axis_model(axis, float(k[0])).K(f_hz)[None], zeros, ones, -k
    ks, which = np.unique(k, return_inverse=True)
    return np.stack([axis_model(axis, x).K(f_hz) for x in ks]), which.reshape(-1), ones, -k


def mount_factors(model, p, Cq, f_hz):
    """:func:`mount_terms` with each Delta in factored form, for the C route to form per set
    (csrc/isoride_transfer.h, ``transfer_mounts_factored_batch``), or None where the model has no
    frequency-dependent axes:

        Delta[b, :, j] = s[b, j] G[group[b, j], :, j] + t[b, j] - i w c[b, j],

    G per group of sets sharing axis j's mount parameters (and, for a model that needs it, its
    static stiffness: :func:`axis_factors`), c the axis' Kelvin-Voigt damping. Nothing per set and
    frequency is formed.

    Returns (A (..., r, n), Dd (..., n_out, r), G (ngroup, N, r) complex, group (..., r) intc,
    coef (..., r, 3) = (s, t, c)); A and Dd as :func:`mount_terms`'.
    """
    axes = frequency_dependent_axes(model)
    if not axes:
        return None
    P = np.atleast_2d(p)
    pnames = model.parameter_names
    A, Dd, Gs = [], [], []
    group = np.empty((P.shape[0], len(axes)), dtype=np.intc)
    coef = np.empty((P.shape[0], len(axes), 3))
    for j, axis in enumerate(axes):
        jk, jc, a, d = _axis_columns(model, axis, p, Cq)
        groups, which, at = _own_groups(axis, P, pnames)
        _check_sets(axis, P, jk, groups, which, at, np.ndim(p) == 2, pnames)
        rows = []
        for g, row in enumerate(groups):
            sel = which == g if len(groups) > 1 else slice(None)
            G, index, s, t = axis_factors(at(row), P[sel, jk], f_hz)
            group[sel, j] = sum(len(x) for x in rows) + index
            coef[sel, j, 0], coef[sel, j, 1] = s, t
            rows.append(G)
        coef[:, j, 2] = P[:, jc]
        Gs.append(np.concatenate(rows))
        A.append(a)
        Dd.append(d)
    G = np.zeros((max(len(x) for x in Gs), np.size(f_hz), len(axes)), complex)
    for j, x in enumerate(Gs):
        G[:len(x), :, j] = x
    one = np.ndim(p) == 1
    return (np.stack(A, axis=-2), np.stack(Dd, axis=-1), G, group[0] if one else group,
            coef[0] if one else coef)


def mount_axes(model, p, Cq) -> tuple:
    """The model's frequency-dependent axes at one parameter vector ``p`` (P,) as
    :class:`isoride.kernels.system.MountAxis` (elongation row from ``Cq``, the outputs' matrix at
    ``p``), and the output column d of each (n_out, r): the outputs its force moves."""
    from ..kernels.system import MountAxis

    axes = frequency_dependent_axes(model)
    if not axes:
        return (), None
    out, cols = [], []
    for axis in axes:
        jk, jc, a, d = _axis_columns(model, axis, p, Cq)
        own = _parameter_indices(axis, model.parameter_names)
        law = axis_model(_axis_at(axis, own, p[own], model.parameter_names), p[jk])
        out.append(MountAxis(f"{axis.name} {axis.axis}", a, float(p[jk]), float(p[jc]), law))
        cols.append(d)
    return tuple(out), np.stack(cols, axis=-1)


# --- derivatives of K*: by each model's parameters and by frequency -----------------------------

def stiffness_derivatives(mount: Mount, w) -> dict:
    """{parameter: dK*/dtheta} (complex, shaped as ``w``, rad/s >= 0) of a mount's closed form, by
    the parameters it is made of: Kelvin-Voigt k, c; Maxwell k_inf and each branch's k1, c1, k2 ...
    (at fixed c_i: tau_i = c_i / k_i moves with k_i); fractional k, tau, alpha; hydraulic k_r, c_r,
    A_p, C1, C2, I_i, R_i. A table has none (its data are not parameters)."""
    w = np.asarray(w, dtype=float)
    v = mount.values
    if mount.model == "kelvin-voigt":
        return {"k": np.ones(w.shape, complex), "c": 1j * w}
    if mount.model == "maxwell":
        out = {"k_inf": np.ones(w.shape, complex)}
        for i, (k, c) in enumerate(v["branches"]):
            u = 1j * w * (c / k)
            out[f"k{i + 1}"] = u**2 / (1 + u) ** 2             # k u/(1+u) with u = i w c/k
            out[f"c{i + 1}"] = 1j * w / (1 + u) ** 2
        return out
    if mount.model == "fractional":
        k, tau, alpha = v["k"], v["tau"], v["alpha"]
        x = w * tau
        z = x**alpha * np.exp(0.5j * np.pi * alpha)            # (i w tau)^alpha
        with np.errstate(divide="ignore", invalid="ignore"):
            log = np.where(x > 0, np.log(np.where(x > 0, x, 1.0)), 0.0) + 0.5j * np.pi
        return {"k": 1 + z, "tau": k * alpha * z / tau, "alpha": np.where(x > 0, k * z * log, 0.0)}
    if mount.model == "hydraulic":
        s = 1j * w
        A, C1, C2, I, R = v["A_p"], v["C1"], v["C2"], v["I_i"], v["R_i"]
        Y = 1 + C2 * R * s + C2 * I * s**2
        D = C1 * Y + C2
        dY = A**2 * C2 / D**2                                  # dK*/dY
        return {"k_r": np.ones(w.shape, complex), "c_r": s, "A_p": 2 * A * Y / D, "C1": -A**2 * Y**2 / D**2,
                "C2": -A**2 * Y / D**2 + dY * (R * s + I * s**2), "I_i": dY * C2 * s**2, "R_i": dY * C2 * s}
    if mount.model == "table":
        return {}
    raise InputError(f"no derivatives of a {mount.model!r} mount")


def frequency_derivative(mount: Mount, w) -> np.ndarray:
    """dK*/dw (complex, shaped as ``w``, rad/s > 0) of a mount's closed form; a table's is its
    interpolation's slope: use :func:`table_frequency_derivative`."""
    w = np.asarray(w, dtype=float)
    v = mount.values
    if mount.model == "kelvin-voigt":
        return np.full(w.shape, 1j * v["c"])
    if mount.model == "maxwell":
        out = np.zeros(w.shape, complex)
        for k, c in v["branches"]:
            out = out + 1j * c / (1 + 1j * w * (c / k)) ** 2
        return out
    if mount.model == "fractional":
        k, tau, alpha = v["k"], v["tau"], v["alpha"]
        return k * alpha * (w * tau) ** alpha * np.exp(0.5j * np.pi * alpha) / w
    if mount.model == "hydraulic":
        s = 1j * w
        C1, C2, I, R = v["C1"], v["C2"], v["I_i"], v["R_i"]
        D = C1 * (1 + C2 * R * s + C2 * I * s**2) + C2
        return 1j * (v["c_r"] + v["A_p"] ** 2 * C2 / D**2 * (C2 * R + 2 * C2 * I * s))
    raise InputError(f"a {mount.model} mount's dK*/dw: use table_frequency_derivative")


def table_frequency_derivative(f, magnitude, loss_angle, w, extrapolate=False) -> np.ndarray:
    """dK*/dw of :func:`table`'s interpolation at ``w`` (rad/s > 0): K* (slope of log|K*| + i slope
    of delta, per unit of log f) / w on the segment holding w (the one above a node), 0 where an
    extrapolated table holds its end values."""
    f, mag, delta = (np.asarray(x, dtype=float).ravel() for x in (f, magnitude, loss_angle))
    w = np.asarray(w, dtype=float)
    K = table(f, mag, delta, extrapolate=extrapolate).dynamic_stiffness(w)
    logf = np.log(f)
    x = np.log(w / (2 * np.pi))
    seg = np.clip(np.searchsorted(logf, x, side="right") - 1, 0, f.size - 2)
    slope = (np.diff(np.log(mag)) + 1j * np.diff(delta)) / np.diff(logf)
    inside = (x >= logf[0]) & (x <= logf[-1])
    return np.where(inside, K * slope[seg] / w, 0.0)


def _named(axis) -> dict:
    """{value key of :func:`stiffness_derivatives`: parameter name} of a config's axis."""
    names = axis.parameter_names()
    out = {key: name for key, name in names.items() if key != "branches"}
    for i, (kn, cn) in enumerate(names.get("branches", ())):
        out[f"k{i + 1}"], out[f"c{i + 1}"] = kn, cn
    return out


def axis_derivatives(axis, k, w) -> dict:
    """{parameter name: dK*/dp} (complex, shaped as ``w``, rad/s) of a config's frequency-dependent
    axis (an :class:`isoride.core.mounts.AxisMount` at one set's values) whose static stiffness is
    ``k`` N/m, by the model's parameters: the axis' stiffness ``iso{n}_k{x,y}`` and the mount's own.
    The static stiffness enters as :func:`axis_stiffness` takes it: k_inf = k (Maxwell), the factor
    k (fractional), k_r = k - A_p^2/(C1 + C2) (hydraulic, so A_p, C1 and C2 move k_r too); a
    table's K* moves with none."""
    law = axis_model(axis, k)
    own = stiffness_derivatives(law, w)
    kname = f"iso{axis.isolator}_k{axis.axis}"
    zero = np.zeros(np.shape(w), complex)
    if axis.model == "table":
        return {kname: zero}
    names = _named(axis)
    if axis.model == "maxwell":
        out = {kname: own.pop("k_inf")}
    elif axis.model == "fractional":
        out = {kname: own.pop("k")}
    else:                                     # hydraulic: k_r = k - A_p^2 / (C1 + C2)
        v = law.values
        out = {kname: own.pop("k_r")}
        C = v["C1"] + v["C2"]
        own["A_p"] = own["A_p"] - 2 * v["A_p"] / C
        own["C1"] = own["C1"] + v["A_p"] ** 2 / C**2
        own["C2"] = own["C2"] + v["A_p"] ** 2 / C**2
    out.update({names[key]: d for key, d in own.items()})
    return out


@lru_cache(maxsize=32)
def _table_data(path) -> tuple:
    return read_mount_csv(path)


def axis_frequency_derivative(axis, k, w) -> np.ndarray:
    """dK*/dw (rad/s > 0) of a config's frequency-dependent axis at static stiffness ``k``."""
    if axis.model == "table":
        return table_frequency_derivative(*_table_data(axis.values["file"]), w,
                                          bool(axis.values.get("extrapolate", False)))
    return frequency_derivative(axis_model(axis, k), w)


def mount_term_derivatives(model, p, Cq, dCq, f_hz, indices):
    """:func:`mount_terms` at one parameter vector ``p`` (P,) and their exact derivatives by
    ``p[indices]``: ((A, Dd, Delta), (dA, dDd, dDelta)) with dA (len(indices), r, n), dDd
    (len(indices), n_out, r), dDelta (len(indices), N, r); None without frequency-dependent axes.

    ``dCq`` (P, n_out, n) is dCq/dp at ``p`` (:meth:`isoride.Model.signal_jacobians`, zero rows for
    the mounts' own parameters). da is a row of dCq; d = (Cq - Cq0) a / (k a^T a), Cq0 the outputs at
    the axis' k = 0, so dd follows from dCq and dCq0 (the sensitivities at k = 0: Cq is affine in k,
    so this is exact); dDelta = dK*/dp - [p is k] - i w [p is c] (:func:`axis_derivatives`).
    """
    from ..kernels.loader import sensitivities
    from .transfer import point_array

    terms = mount_terms(model, p, Cq, f_hz)
    if terms is None:
        return None
    A, Dd, _ = terms
    axes = frequency_dependent_axes(model)
    w = 2 * np.pi * np.asarray(f_hz, float)
    pnames = model.parameter_names
    kp = model.kernel_params(np.asarray(p, float))
    nk = kp.shape[-1]                           # the mounts' own parameters move no Cq
    n_idx = len(indices)
    dA = np.zeros((n_idx, *A.shape))
    dDd = np.zeros((n_idx, *Dd.shape))
    dDelta = np.zeros((n_idx, w.size, len(axes)), complex)
    names = [o[0] for o in model.kernel.module.OUTPUTS]
    for j, axis in enumerate(axes):
        jk, jc, a, d = _axis_columns(model, axis, p, Cq)
        row = names.index(f"iso{axis.isolator}_d{axis.axis}")
        kp0 = kp.copy()
        kp0[jk] = 0.0
        Cq0 = model.kernel.module.outputs(kp0, point_array(model))[0]
        dCq0 = sensitivities(model.kernel).signal_jacobians(kp0, point_array(model)).Cq
        own = _parameter_indices(axis, pnames)
        at = _axis_at(axis, own, p[own], pnames)
        dK = axis_derivatives(at, float(p[jk]), w)
        aa = a @ a
        for i, k in enumerate(indices):
            if k < nk:
                da = dCq[k, row]
                dN = (dCq[k] - (0.0 if k == jk else dCq0[k])) @ a + (Cq - Cq0) @ da
                dden = (a @ a if k == jk else 0.0) + 2 * p[jk] * (a @ da)
                dA[i, j] = da
                dDd[i, :, j] = (dN - d * dden) / (p[jk] * aa)
            dDelta[i, :, j] = dK.get(pnames[k], 0.0) - (k == jk) - 1j * w * (k == jc)
    return terms, (dA, dDd, dDelta)


def storage_terms(model, p, Cq, dCq, w, indices):
    """The mounts' part of the undamped stiffness at one w rad/s (> 0), as
    :func:`isoride.analysis.modal.modal` takes it: S = sum_j (Re K*_j(w) - k_j) a_j a_j^T (n, n),
    dS/dp[indices] at fixed w (len(indices), n, n) and dS/dw (n, n); None without
    frequency-dependent axes. ``dCq`` as for :func:`mount_term_derivatives`."""
    axes = frequency_dependent_axes(model)
    if not axes:
        return None
    pnames = model.parameter_names
    names = [o[0] for o in model.kernel.module.OUTPUTS]
    n, nk = Cq.shape[-1], model.kernel_params(np.asarray(p, float)).shape[-1]
    S, dS, dSdw = np.zeros((n, n)), np.zeros((len(indices), n, n)), np.zeros((n, n))
    for axis in axes:
        jk, _, a, _ = _axis_columns(model, axis, p, Cq)
        row = names.index(f"iso{axis.isolator}_d{axis.axis}")
        own = _parameter_indices(axis, pnames)
        at = _axis_at(axis, own, p[own], pnames)
        k = float(p[jk])
        s = float(np.real(axis_model(at, k).dynamic_stiffness(w))) - k
        aa = np.outer(a, a)
        S += s * aa
        dK = axis_derivatives(at, k, np.asarray(float(w)))
        for i, q in enumerate(indices):
            if q < nk:                            # the mounts' own parameters move no Cq
                da = dCq[q, row]
                dS[i] += s * (np.outer(da, a) + np.outer(a, da))
            dS[i] += (float(np.real(dK.get(pnames[q], 0.0))) - (q == jk)) * aa
        dSdw += float(np.real(axis_frequency_derivative(at, k, np.asarray(float(w))))) * aa
    return S, dS, dSdw
