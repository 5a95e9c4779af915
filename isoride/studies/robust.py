"""Tolerances: a Monte Carlo over the production scatter of every parameter.

Each parameter scatters as a normal about its config value whose three sigma is its kind's
default production scatter (:attr:`isoride.core.spec.Parameter.scatter`: stiffness and damping
±15 %, masses and inertias ±2 %, lengths ±2 mm, angles ±1 deg), or what a study file's
``[scatter]`` table (or the ``scatter`` argument) states for it::

    [scatter]
    iso1_ky = "20 %"        # relative: three sigma is 20 % of the value
    iso1_x = "3 mm"         # absolute, with a unit as in configs (a bare number is SI)
    m = "0"                 # held at the config's value

The draws are a scrambled Sobol sequence or a Latin hypercube (:mod:`scipy.stats.qmc`), seeded,
mapped through the normal's inverse CDF. Every quantity of the study (its objectives and
constraints; without a study, the model's undamped natural frequencies) is evaluated over the
drawn sets in chunks through a :class:`~isoride.studies.distributed.Pool`, as ``optimize`` and
``sweep`` are.

Where every scattered parameter is a connector's stiffness or damping rate, a set's matrices
differ from the config's by a rank-one term per connector axis, and the road quantities
(``seat_av``, ``rms_acc``, ``rms_output``), the engine-order ``frame_force`` and the statics
(``sag``, ``handling``) may take the low-rank path (``path="low-rank"``; ``"auto"`` takes it
where its r x r work per set costs no more arithmetic than the direct n x n solve,
:func:`isoride.kernels.lowrank.low_rank_pays`: up to nine axes for the eight DOFs of kaul2019): one
factorisation of the config's dynamic stiffness per frequency, then an r x r solve per set
(:mod:`isoride.kernels.lowrank`, r the number of axes), within 1e-9 of each direct value (the
bound is derived and checked in tests/test_lowrank.py; where a connector is stiff enough that a
mode's own rounding, eps times the highest eigenvalue over its own, passes that, the two differ
by the direct path's rounding). On that path the undamped modes (``mode_hz``, ``band_clearance``;
not with frequency-dependent mounts) come
from the config's mass factor L: a set's L^-1 K L^-T is the config's plus a rank-r update,
one symmetric eigendecomposition per set (bound checked in the same tests); the other
quantities are evaluated directly in the same chunks.
"""
from __future__ import annotations

import math
import os
import re
import warnings
from dataclasses import dataclass

import numpy as np

from ..core.errors import ConfigError, InputError, KernelError
from ..core.spec import parameter_set_problems
from ..core.units import UnitSyntaxError, parse_quantity

__all__ = ["RobustResult", "robust", "load_robust_study", "read_scatter", "scattered_parameters", "low_rank_plan",
           "low_rank_chunk", "LowRankPlan", "PATHS", "LOW_RANK_KINDS",
           "standard_normal_draws", "quantities_chunk", "QUANTILES", "MIN_SAMPLES", "MAX_SAMPLES", "METHODS"]

METHODS = ("sobol", "lhs")
MIN_SAMPLES, MAX_SAMPLES = 2, 10**7
QUANTILES = (0.5 * math.erfc(3 / math.sqrt(2)), 0.5 * math.erfc(-3 / math.sqrt(2)))   # ±3 sigma: 0.135 %, 99.865 %
_PERCENT = re.compile(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*%\s*\Z")
_ZERO = re.compile(r"\s*[+-]?(?:0+\.?0*|\.0+)(?:[eE][+-]?\d+)?\s*\Z")
_STATS_ROWS = 1 << 16             # rows per pass of the sensitivities' sums

DIRECT_HINT = "path='direct'; --path direct on the command line"   # what a refused low-rank path takes instead
NOT_A_RATE = "parameter, not a rate"       # a low-rank refusal for a parameter's kind


# --- the scatter --------------------------------------------------------------------------

def _tolerance(value, par, fail):
    """("relative" | "absolute", three sigma) of one ``[scatter]`` value."""
    hint = f"such as '20 %', '{par.kind.example}' or '0' (held fixed)"
    if isinstance(value, tuple) and len(value) == 2 and value[0] in ("relative", "absolute"):
        how, size = value[0], value[1]                               # as read already
        if isinstance(size, bool) or not isinstance(size, (int, float)):
            fail(f"expected a number as the three sigma of {value!r}")
        size = float(size)
    elif isinstance(value, bool) or not isinstance(value, (int, float, str)):
        fail(f"expected a tolerance {hint}, got {value!r}")
    elif isinstance(value, str):
        m = _PERCENT.match(value)
        if m:
            how, size = "relative", float(m.group(1)) / 100
        elif _ZERO.match(value):
            how, size = "absolute", 0.0
        else:
            try:
                how, size = "absolute", parse_quantity(value, par.unit)
            except UnitSyntaxError as exc:
                fail(f"cannot read {value!r} as a tolerance of {par.kind.what} ({exc}): write one {hint}")
    else:
        how, size = "absolute", float(value)
    if not (math.isfinite(size) and size >= 0):
        fail(f"a tolerance must be finite and not negative, got {value!r}")
    return how, size


def read_scatter(table, model, source=None) -> dict:
    """{parameter name: (kind, three sigma)} of a ``[scatter]`` table (or the ``scatter``
    argument of :func:`robust`): ``"20 %"`` relative, ``"3 mm"`` absolute (a bare number is
    SI), ``"0"`` held fixed; a tolerance as read, ``("relative", 0.2)``, is taken as it is.

    Raises
    ------
    ConfigError
        Naming ``source`` and the key, where ``source`` is given (a study file).
    InputError
        Otherwise: an unknown parameter, a value without a unit or of the wrong dimension, a
        negative or non-finite tolerance.
    """
    def failer(key):
        def fail(message):
            if source is not None:
                raise ConfigError(source, f"scatter.{key}", message)
            raise InputError(f"scatter[{key!r}]: {message}")
        return fail

    if not isinstance(table, dict):
        message = f"expected a table of parameter = tolerance, got {table!r}"
        if source is not None:
            raise ConfigError(source, "scatter", message)
        raise InputError(f"scatter: {message}")
    params = {p.name: p for p in model.parameters}
    out = {}
    for key, value in table.items():
        if key not in params:
            failer(key)(f"unknown parameter {key!r}; this model's parameters are {', '.join(model.parameter_names)}")
        out[key] = _tolerance(value, params[key], failer(key))
    return out


def scattered_parameters(model, overrides=None) -> list:
    """(index, parameter, kind, three sigma, sigma in SI) of every parameter that scatters
    (a non-zero sigma), in kernel order: the spec's default scatter, replaced by ``overrides``
    ({name: (kind, three sigma)}, :func:`read_scatter`)."""
    overrides = overrides or {}
    base = model.parameter_vector()
    out = []
    for j, par in enumerate(model.parameters):
        how, three_sigma = overrides.get(par.name, par.scatter)
        sigma = three_sigma / 3 * (abs(base[j]) if how == "relative" else 1.0)
        if sigma > 0:
            out.append((j, par, how, three_sigma, sigma))
    return out


def load_robust_study(path, model):
    """(study or None, ``[scatter]`` overrides, source) of a study file, or a shipped study's
    name. The file is a layout study (:func:`isoride.studies.study.parse_study`, which reads
    its ``[scatter]`` table into :attr:`~isoride.studies.study.Study.scatter`); one with nothing
    but ``[study]`` and ``[scatter]`` gives no study (the model's natural frequencies are
    evaluated).

    Raises
    ------
    ConfigError
        Naming the file and the key.
    """
    from ..core.config import read_toml, resolve_path
    from .study import TABLES, parse_study, study_head

    path = resolve_path(path, "study")
    data = read_toml(path)
    for key in data:
        if key not in TABLES:
            raise ConfigError(str(path), key, f"unknown table; allowed: {', '.join(TABLES)}")
    if set(data) <= {"study", "scatter"}:
        study_head(data, str(path))
        return None, read_scatter(data.get("scatter", {}), model, source=str(path)), str(path)
    study = parse_study(data, model, source=path, design=False)       # (no design varies: [variables] optional)
    return study, dict(study.scatter), str(path)


# --- evaluation -----------------------------------------------------------------------------

def quantities_chunk(spec, P, quantities):
    """(values (B, Q),) of the quantities over one chunk of parameter sets (runs on a worker)."""
    from .distributed import _build_model

    model = _build_model(spec)
    cache = {}
    return (np.stack([np.asarray(q.values(model, P, cache), float).reshape(-1) for q in quantities], axis=-1),)


# --- the low-rank path ----------------------------------------------------------------------
# Where only connector rates scatter, a set's matrices differ from the nominal by rank-one terms
# per axis (isoride.kernels.lowrank): one factorisation of the nominal per frequency serves every
# set. The road and engine-order quantities and the statics take that path; the undamped modes
# come from the nominal's mass factor and the stiffness update; the others are evaluated directly
# in the same chunk.

PATHS = ("auto", "direct", "low-rank")
LOW_RANK_KINDS = ("seat_av", "rms_acc", "rms_output", "frame_force", "sag", "handling")
MODAL_KINDS = ("mode_hz", "band_clearance")    # (powertrain_hz reads the isolators' energy: direct)
_RATE_KINDS = ("stiffness", "damping")


@dataclass(frozen=True)
class _LowRankQuantity:
    """One quantity over scattered sets from the nominal's factorisation: ``reduce`` "rms"
    (sqrt of the weighted mean square of the outputs), "peak_force" (the engine-order force's
    peak magnitude, its max or rms over the rpm grid), "max_abs" (the largest output) or
    "value" (the one output)."""

    response: object                      # isoride.kernels.lowrank.LowRankResponse, or None (zero)
    reduce: str
    weights: np.ndarray | None = None
    grid: tuple = ()                      # (rpm points, orders) of "peak_force"
    statistic: str = "max"

    def values(self, dk, dc, cache=None) -> np.ndarray:
        if self.response is None:
            return np.zeros(dk.shape[0])
        if self.reduce == "rms":
            return np.sqrt(self.response.mean_square(dk, dc, self.weights))
        Y = self.response.responses(dk, dc)[..., 0]                   # (B, N, m)
        if self.reduce == "peak_force":
            from ..analysis.engine import peak_magnitude

            mag = peak_magnitude(Y[..., 0], Y[..., 1]).reshape(Y.shape[0], *self.grid)
            if self.statistic == "max":
                return mag.max(axis=(-2, -1))
            return np.sqrt(np.mean(np.sum(mag**2, -1), -1))
        if self.reduce == "max_abs":
            return np.abs(Y.real).max(axis=(-2, -1))
        return Y.real[:, 0, 0]


@dataclass(frozen=True)
class _ModalUpdate:
    """The undamped frequencies of sets whose stiffness differs from the nominal's by
    U diag(dk) U^T, the mass matrix held: with L the nominal's Cholesky factor of M, a set's
    L^-1 K L^-T is ``A0 + W diag(dk) W^T`` (W = L^-1 U), whose eigenvalues are its w^2."""

    A0: np.ndarray                        # (n, n) the nominal's L^-1 K L^-T
    W: np.ndarray                         # (n, r)

    def modes(self, dk):
        """The frequencies (B, n) in Hz, ascending."""
        A = self.A0 + (self.W * dk[:, None, :]) @ self.W.T
        A = (A + np.swapaxes(A, -1, -2)) / 2
        return np.sqrt(np.clip(np.linalg.eigvalsh(A), 0, None)) / (2 * np.pi)


@dataclass(frozen=True)
class _LowRankMode:
    """A modal quantity (:data:`MODAL_KINDS`) of scattered sets from the :class:`_ModalUpdate`
    its plan shares (one eigendecomposition per chunk, kept in ``cache``)."""

    quantity: object
    update: _ModalUpdate

    def values(self, dk, dc, cache=None) -> np.ndarray:
        from .objectives import _mode_pick

        cache = {} if cache is None else cache
        if "modes" not in cache:
            cache["modes"] = self.update.modes(dk)
        f = cache["modes"]
        fk = f[np.arange(f.shape[0]), _mode_pick(self.quantity, None, f, None)]
        if self.quantity.kind == "band_clearance":
            lo, hi = self.quantity.options["band"]
            return np.maximum(lo - fk, fk - hi)
        return fk


def _modal_update(mats, factors) -> _ModalUpdate:
    """The :class:`_ModalUpdate` of the config's matrices ``mats`` (:func:`signal_matrices`) and
    axes."""
    M, K = mats[0], mats[2]
    inv_l = np.linalg.inv(np.linalg.cholesky(M))
    A0 = inv_l @ K @ inv_l.T
    return _ModalUpdate((A0 + A0.T) / 2, inv_l @ factors.U)


@dataclass(frozen=True)
class LowRankPlan:
    """The low-rank evaluation of a study's quantities: the scattered parameters' places
    ``indices`` and nominal values ``base``, the map of their changes to the axes' rates
    (:class:`isoride.kernels.lowrank.LowRankFactors`) and per quantity its evaluator, or None
    where it is evaluated directly."""

    indices: tuple
    base: np.ndarray
    k_map: np.ndarray
    c_map: np.ndarray
    evaluators: tuple

    @property
    def rank(self) -> int:
        return self.k_map.shape[1]

    def rates(self, P):
        dP = np.asarray(P, float)[:, list(self.indices)] - self.base
        return dP @ self.k_map, dP @ self.c_map


def _low_rank_quantity(q, model, mats, factors, base):
    """A :class:`_LowRankQuantity` for a catalogue quantity of :data:`LOW_RANK_KINDS`, else None
    (also where the model has frequency-dependent mounts, whose K*(w) the factors do not hold)."""
    from ..analysis.comfort import AXES, FACTORS, weighting
    from ..analysis.common import POINT_AXES, point_map
    from ..analysis.engine import shaking_orders
    from ..analysis.roads import road_spectrum
    from ..analysis.static import gravity_load, unit_lift
    from ..kernels.lowrank import LowRankResponse
    from ..kernels.system import wheelbase_delay
    from .objectives import (Quantity, _frame_force_setup, _grid, _kept_orders, _load_vector, _sag_rows,
                             trapezoid_weights)

    if not isinstance(q, Quantity) or q.kind not in LOW_RANK_KINDS or q.mounted:
        return None
    kind, options = q.kind, q.options
    M, C, K, Bk, Bc, Cq, Cv, Ca, Du, Dud = mats
    U, E, Dd = factors.U, factors.E, factors.Dd
    inputs, outs = [s.name for s in model.inputs], [s.name for s in model.outputs]

    def response(w, cols, u, rows=None, Cy=None):
        """The outputs ``rows`` (or ``Cy`` (N, m, n)) of the inputs ``cols`` combined by ``u`` (N, len(cols))."""
        W = w[:, None, None]
        u = u[..., None]
        R = (Bk[:, cols][None] + 1j * W * Bc[:, cols][None]) @ u
        if rows is not None:
            Cy = Cq[rows][None] + 1j * W * Cv[rows][None] - W**2 * Ca[rows][None]
            F = (Du[rows][:, cols][None] + 1j * W * Dud[rows][:, cols][None]) @ u
            return LowRankResponse(M, C, K, U, w, R, E=E[cols].T[None] @ u, Cy=Cy, F=F, Dd=Dd[rows])
        return LowRankResponse(M, C, K, U, w, R, E=E[cols].T[None] @ u, Cy=Cy)

    if kind in ("seat_av", "rms_acc", "rms_output"):
        f, v = _grid(q), options["speed"]
        w = 2 * np.pi * f
        spectrum = road_spectrum(options["road"])
        cols = [inputs.index("road_front"), inputs.index("road_rear")]
        u = np.stack([np.ones(f.size), wheelbase_delay(f, v, base[model.parameter_names.index("p")])], -1)
        wt = trapezoid_weights(f)
        if kind == "seat_av":
            A = point_map(model.dofs, model.seat)
            weights = np.stack([FACTORS[a] ** 2 * np.abs(weighting(AXES[a], f)) ** 2 for a in POINT_AXES], -1)
            weights *= (spectrum.acceleration_input(f, v) * wt)[:, None]
            return _LowRankQuantity(response(w, cols, u, Cy=-(w**2)[:, None, None] * A[None]), "rms", weights)
        if kind == "rms_acc":
            A = np.eye(len(model.dofs))[[model.dofs.index(options["dof"])]]
            weights = (spectrum.acceleration_input(f, v) * wt)[:, None]
            return _LowRankQuantity(response(w, cols, u, Cy=-(w**2)[:, None, None] * A[None]), "rms", weights)
        weights = (spectrum.temporal(f, v) * wt)[:, None]
        return _LowRankQuantity(response(w, cols, u, rows=[outs.index(options["output"])]), "rms", weights)
    if kind == "frame_force":
        rpm, names = _frame_force_setup(q, model)
        orders, amp = shaking_orders(model.engine)
        keep = _kept_orders(q, orders)
        if keep.size == 0:
            return _LowRankQuantity(None, "zero")
        w_crank = 2 * np.pi * rpm / 60
        forcing = (w_crank**2)[:, None, None] * amp[keep][None]          # (R, K, 3)
        w = (orders[keep][None, :] * w_crank[:, None]).reshape(-1)       # order k at k rpm / 60 Hz
        cols = [inputs.index(n) for n in ("engine_fx", "engine_fy", "engine_m")]
        return _LowRankQuantity(response(w, cols, forcing.reshape(-1, 3), rows=[outs.index(n) for n in names]),
                                "peak_force", grid=(rpm.size, keep.size), statistic=options["statistic"])
    w0 = np.zeros(1)
    if kind == "sag":
        F = gravity_load(M, unit_lift(model))[None, :, None]
        rows = _sag_rows(q, model, outs)
        return _LowRankQuantity(LowRankResponse(M, C, K, U, w0, F, Cy=Cq[rows][None], Dd=Dd[rows]), "max_abs")
    g = _load_vector(model, q)
    return _LowRankQuantity(LowRankResponse(M, C, K, U, w0, g[None, :, None], Cy=g[None, None, :]), "value")


def low_rank_plan(model, indices, quantities, shift):
    """(plan or None, refused): the low-rank evaluation of ``quantities`` under the scatter of
    the parameters at ``indices`` (kernel order), and {name: reason} of the scattered parameters
    it cannot take. A parameter qualifies where its sensitivities are of the low-rank form
    (:func:`isoride.kernels.lowrank.low_rank_factors`: a connector's stiffness or damping,
    nothing of the masses or positions) at the config's values and at the values moved by
    ``shift`` (len(indices),), so that the matrices are affine in it over the scatter. The plan
    is None where a parameter is refused or no quantity has a low-rank form (none has with
    frequency-dependent mounts).
    """
    from ..analysis.transfer import signal_matrices
    from ..kernels.lowrank import RANK_RTOL, low_rank_factors
    from .objectives import Quantity

    idx = list(indices)
    names = [model.parameter_names[j] for j in idx]
    refused = {n: f"{p.kind.name} {NOT_A_RATE}"
               for n, p in ((model.parameter_names[j], model.parameters[j]) for j in idx)
               if p.kind.name not in _RATE_KINDS}
    if refused:
        return None, refused
    if not any(getattr(q, "kind", None) in LOW_RANK_KINDS for q in quantities):
        return None, {}
    base = model.parameter_vector()

    def sensitivities(p):
        J, S = model.matrix_jacobians(p), model.signal_jacobians(p)
        return (J.M[idx], J.C[idx], J.K[idx], np.concatenate([J.Khat[idx], S.B[idx]], -1),
                np.concatenate([J.Chat[idx], np.zeros_like(S.B[idx])], -1), S.Cq[idx], S.Cv[idx], S.Ca[idx],
                S.Du[idx], S.Dud[idx])

    at_base = sensitivities(base)
    factors = low_rank_factors(*at_base)
    refused = {names[j]: why for j, why in factors.refused.items()}
    moved = base.copy()
    moved[idx] += shift
    for a, b in zip(at_base, sensitivities(moved)):
        for j, name in enumerate(names):
            if name not in refused and np.abs(a[j] - b[j]).max() > RANK_RTOL * np.abs(a[j]).max():
                refused[name] = "its sensitivities change with the scattered values"
    if refused:
        return None, refused
    mats = signal_matrices(model, base)
    evaluators = [_low_rank_quantity(q, model, mats, factors, base) for q in quantities]
    if all(e is None for e in evaluators):
        return None, {}
    modal = [k for k, q in enumerate(quantities) if isinstance(q, Quantity) and q.kind in MODAL_KINDS and not q.mounted]
    if modal:
        update = _modal_update(mats, factors)
        for k in modal:
            evaluators[k] = _LowRankMode(quantities[k], update)
    return LowRankPlan(tuple(idx), base[idx], factors.k_map, factors.c_map, tuple(evaluators)), {}


def low_rank_chunk(spec, P, plan, quantities):
    """(values (B, Q),) of one chunk by the low-rank ``plan`` (or a :class:`LocalRef` to it), the
    quantities it has no evaluator for directly (runs on a worker)."""
    from .distributed import _LOCAL, LocalRef, _build_model

    plan = _LOCAL[plan.key] if isinstance(plan, LocalRef) else plan
    dk, dc = plan.rates(P)
    model, cache, shared, columns = None, {}, {}, []
    for q, evaluator in zip(quantities, plan.evaluators):
        if evaluator is None:
            model = _build_model(spec) if model is None else model
            columns.append(np.asarray(q.values(model, P, cache), float).reshape(-1))
        else:
            columns.append(evaluator.values(dk, dc, shared))
    return (np.stack(columns, axis=-1),)


def _display(study, quantities):
    """(unit, SI units per unit) of each of ``quantities`` (:func:`_quantities` of ``study``): a
    constraint's as its bounds are written ("7 mm"), else the quantity's SI unit."""
    def written(c):
        return (c.display_unit, c.display_scale) if c.probability is None and c.display_unit else None

    shown = [None] * len(getattr(study, "objectives", ())) + [written(c) for c in getattr(study, "constraints", ())]
    shown += [None] * (len(quantities) - len(shown))               # the natural frequencies of no study
    return tuple(w or (q.unit or "1", 1.0) for w, (q, *_) in zip(shown, quantities))


def _quantities(model, study):
    """[(quantity, role, lower, upper)] of a study, or the model's natural frequencies."""
    if study is None:
        from .objectives import read_quantity

        return [(read_quantity("<robust>", f"modes[{k}]", {"quantity": "mode_hz", "mode": k + 1}, model),
                 "mode", -math.inf, math.inf) for k in range(len(model.dofs))]
    return ([(o.quantity, "objective", -math.inf, math.inf) for o in study.objectives]
            + [(c.quantity, "constraint", c.lower, c.upper) for c in study.constraints])


def _draw(method, n, d, seed, notes):
    """(n, d) points in (0, 1)."""
    from scipy.stats import qmc

    rng = np.random.default_rng(seed)
    cls = qmc.Sobol if method == "sobol" else qmc.LatinHypercube
    try:
        engine = cls(d, scramble=True, rng=rng)
    except TypeError:                            # SciPy before 1.15 names it seed
        engine = cls(d, scramble=True, seed=rng)
    if method == "sobol" and n & (n - 1):
        notes.append(f"{n} samples is not a power of two: the Sobol points lose their balance "
                     f"(2^{math.ceil(math.log2(n))} = {1 << math.ceil(math.log2(n))} keep it)")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            return engine.random(n)
    return engine.random(n)


def standard_normal_draws(method, n, d, seed):
    """(Z (n, d) standard normal, notes): scrambled Sobol points (``"sobol"``) or a Latin
    hypercube (``"lhs"``), seeded, through the normal's inverse CDF; the notes say where a
    Sobol count is not a power of two."""
    notes = []
    return _norm_ppf(_draw(method, n, d, seed, notes)), notes


def _sensitivities(Z, Y):
    """(shares (Q, S), R^2 (Q,)): squared standardized regression coefficients of each column
    of ``Y`` (N, Q) on the columns of ``Z`` (N, S), from one least-squares fit with intercept."""
    n, s = Z.shape
    mz, my = Z.mean(axis=0), Y.mean(axis=0)
    Sxx, Sxy, syy = np.zeros((s, s)), np.zeros((s, Y.shape[1])), np.zeros(Y.shape[1])
    for a in range(0, n, _STATS_ROWS):
        z, y = Z[a:a + _STATS_ROWS] - mz, Y[a:a + _STATS_ROWS] - my
        Sxx += z.T @ z
        Sxy += z.T @ y
        syy += np.einsum("ij,ij->j", y, y)
    b = np.linalg.solve(Sxx, Sxy)                                   # (S, Q): per unit of each z
    with np.errstate(invalid="ignore", divide="ignore"):
        src = b * np.sqrt(np.diag(Sxx))[:, None] / np.sqrt(syy)[None]
        r2 = np.einsum("sq,sq->q", Sxy, b) / syy
    constant = syy == 0
    src[:, constant] = 0.0
    r2[constant] = np.nan
    return (src ** 2).T, r2


@dataclass(frozen=True)
class RobustResult:
    """A Monte Carlo over production scatter: per quantity its spread, tails and what drives it.

    Arrays over quantities are (Q,) in the order of :attr:`labels`; over scattered parameters
    (S,) in the order of :attr:`parameters`; ``values`` (N, Q) and ``samples`` (N, S) hold the
    N evaluated sets (those the spec accepts), SI units.

    ``shares[q, j]`` is the share of quantity q's variance explained by parameter j's scatter
    to first order: the squared standardized regression coefficient of a linear least-squares
    fit of the quantity on the standardized scattered parameters, whose coefficient of
    determination is ``r2[q]``. It is the linear share: the shares sum to ``r2`` where the
    drawn parameters are uncorrelated (to sampling error), and ``1 - r2`` is what the linear
    fit leaves unexplained (curvature, interactions).
    """

    model: str
    study: str | None
    method: str
    seed: int
    drawn: int                    # parameter sets drawn
    excluded: int                 # of them refused by the parameter spec
    parameters: tuple             # scattered parameters' names
    parameter_units: tuple
    scatter: tuple                # ("relative" | "absolute", three sigma) of each
    nominal_parameters: np.ndarray    # (S,) config values, SI
    sigma: np.ndarray             # (S,) SI
    labels: tuple                 # quantities
    units: tuple
    roles: tuple                  # "objective", "constraint" or "mode"
    lower: np.ndarray             # (Q,) constraint bounds, -inf/+inf where none
    upper: np.ndarray
    nominal: np.ndarray           # (Q,) at the config's values
    mean: np.ndarray
    std: np.ndarray
    low: np.ndarray               # (Q,) QUANTILES[0] quantile (-3 sigma of a normal)
    high: np.ndarray              # (Q,) QUANTILES[1] quantile (+3 sigma)
    p_met: np.ndarray             # (Q,) share of the sets within bounds (NaN but for constraints)
    shares: np.ndarray            # (Q, S)
    r2: np.ndarray                # (Q,)
    values: np.ndarray            # (N, Q)
    samples: np.ndarray           # (N, S)
    indices: tuple                # scattered parameters' places in the parameter vector
    base: np.ndarray              # (P,) the config's parameter vector
    warnings: tuple = ()
    where: str = ""
    path: str = "direct"          # "direct" or "low-rank" (:func:`robust`)
    display: tuple = ()           # (unit, SI units per unit) per quantity, as the study writes its bounds

    @property
    def evaluated(self) -> int:
        return self.values.shape[0]

    def index(self, quantity) -> int:
        """The position of ``quantity`` (a label of :attr:`labels`, or a position)."""
        if isinstance(quantity, (int, np.integer)) and not isinstance(quantity, bool):
            if not 0 <= quantity < len(self.labels):
                raise InputError(f"quantity {quantity} is out of range: this result has {len(self.labels)}")
            return int(quantity)
        if quantity not in self.labels:
            raise InputError(f"unknown quantity {quantity!r}; this result has {', '.join(map(repr, self.labels))}")
        return self.labels.index(quantity)

    def top(self, quantity, n=3) -> list:
        """[(parameter, share)] of the ``n`` largest variance shares of ``quantity``."""
        row = self.shares[self.index(quantity)]
        order = [j for j in np.argsort(-np.nan_to_num(row, nan=-1.0), kind="stable")[:n]]
        return [(self.parameters[j], float(row[j])) for j in order]

    def parameter_sets(self) -> np.ndarray:
        """The evaluated parameter sets (N, P), SI."""
        P = np.tile(self.base, (self.evaluated, 1))
        P[:, list(self.indices)] = self.samples
        return P

    def to_dict(self) -> dict:
        quantities = []
        for q, label in enumerate(self.labels):
            unit = self.units[q]
            entry = {"label": label, "role": self.roles[q], "nominal": self.nominal[q], "mean": self.mean[q],
                     "sigma": self.std[q], "quantiles": [self.low[q], self.high[q]]}
            units = {"nominal": unit, "mean": unit, "sigma": unit, "quantiles": unit}
            if self.roles[q] == "constraint":
                for key, bound in (("min", self.lower[q]), ("max", self.upper[q])):
                    if math.isfinite(bound):
                        entry[key] = bound
                        units[key] = unit
                entry["p_met"] = self.p_met[q]
                units["p_met"] = "1"
            entry["r2"] = self.r2[q]
            entry["shares"] = dict(zip(self.parameters, self.shares[q]))
            entry["units"] = {**units, "r2": "1", "shares": "1"}
            quantities.append(entry)
        return {"model": self.model, "study": self.study, "method": self.method, "seed": self.seed,
                "drawn": self.drawn, "excluded": self.excluded, "evaluated": self.evaluated,
                "warnings": list(self.warnings), "where": self.where, "path": self.path,
                "quantile_levels": list(QUANTILES),
                "scatter": {"parameters": list(self.parameters), "kind": [s[0] for s in self.scatter],
                            "three_sigma": [s[1] for s in self.scatter], "value": self.nominal_parameters,
                            "sigma": self.sigma,
                            "units": {"three_sigma": [u if s[0] == "absolute" else "1"
                                                      for s, u in zip(self.scatter, self.parameter_units)],
                                      "value": list(self.parameter_units), "sigma": list(self.parameter_units)}},
                "quantities": quantities, "units": {"quantile_levels": "1"}}

    def csv_rows(self):
        """One row per evaluated set: the scattered parameters, then every quantity."""
        from ..core.units import column

        header = [*map(column, self.parameters, self.parameter_units),
                  *(column(label, unit) for label, unit in zip(self.labels, self.units))]
        return header, (np.concatenate([s, v]) for s, v in zip(self.samples, self.values))

    def plot(self, ax=None, quantity=0, bins=None):
        """Histogram of ``quantity`` (a label or position) with its 0.135 % and 99.865 %
        quantiles and, for a constraint, its bounds marked; on ``ax`` or a new figure.
        Returns the figure."""
        from ..present.plots import figure

        q = self.index(quantity)
        if ax is None:
            fig, axes = figure(1, 1)
            ax = axes[0, 0]
        elif not (callable(getattr(ax, "hist", None)) and hasattr(ax, "figure")):
            raise InputError(f"ax must be a matplotlib Axes, got {ax!r}")
        v = self.values[:, q]
        v = v[np.isfinite(v)]
        unit = self.units[q]
        ax.hist(v, bins=bins or min(100, max(10, int(math.sqrt(v.size)))), color="0.7", edgecolor="0.5")
        for x, text in ((self.low[q], "0.135 %"), (self.high[q], "99.865 %")):
            ax.axvline(x, color="C0", linestyle="--", label=f"{text} quantile")
        if self.roles[q] == "constraint":
            for x, text in ((self.lower[q], "min"), (self.upper[q], "max")):
                if math.isfinite(x):
                    ax.axvline(x, color="C3", linewidth=2, label=f"constraint {text}")
        ax.axvline(self.nominal[q], color="k", linewidth=1, label="nominal")
        ax.set_xlabel(f"{self.labels[q]} [{unit}]")
        ax.set_ylabel(f"sets (of {self.evaluated})")
        ax.legend(fontsize=7)
        return ax.figure


def robust(model, samples=10000, study=None, seed=0, method="sobol", scatter=None, pool=None,
           progress=None, path="auto") -> RobustResult:
    """Spread of every quantity of ``study`` under production scatter of the parameters.

    Parameters
    ----------
    model : isoride.Model
    samples : int
        Parameter sets drawn, from :data:`MIN_SAMPLES` to :data:`MAX_SAMPLES`; a Sobol count
        keeps its balance where it is a power of two (another is drawn and noted in
        ``warnings``).
    study : Study, str or os.PathLike, optional
        A layout study (its objectives and constraints are evaluated at the config's values,
        their nominal quantities, whatever its ``[robust]`` table; its variables play no part;
        its ``[scatter]`` table applies), or a study file's path or shipped name
        (:func:`load_robust_study`). Default: the model's undamped natural frequencies.
    seed : int
        Seed of the scrambling (Sobol) or of the hypercube (LHS): the same seed, the same sets.
    method : {"sobol", "lhs"}
        Scrambled Sobol sequence, or Latin hypercube.
    scatter : dict, optional
        {parameter name: tolerance} as in ``[scatter]`` (``"20 %"``, ``"3 mm"``, ``"0"``),
        over the spec's default scatter and the study file's.
    pool : Pool, optional
        An open :class:`~isoride.studies.distributed.Pool`; default a local one (an
        in-process Dask cluster, or this process without Dask). Every pool gives the same
        numbers as one batch in this process.
    progress : callable, optional
        Called with the number of sets of each chunk as it finishes (and once with the
        number excluded), so the calls add up to ``samples``.
    path : {"auto", "direct", "low-rank"}
        How the road, engine-order and static quantities are evaluated: "direct" solves every
        set; "low-rank" factors the config's matrices once per frequency and updates them per
        set by the scattered connector rates (:func:`low_rank_plan`; within 1e-9 of the direct
        values), which needs every scattered parameter to be a stiffness or damping rate and
        no frequency-dependent mounts;
        "auto" takes it where they all are and its r x r work costs no more arithmetic than the
        direct solve (:func:`isoride.kernels.lowrank.low_rank_pays`). On it the
        undamped modes update the config's reduced stiffness; the other quantities are
        evaluated directly.

    Returns
    -------
    RobustResult
        Per quantity its mean, sigma, 0.135 % and 99.865 % quantiles, for a constraint the
        share of sets that meet it, and the linear variance shares of the scattered
        parameters (:class:`RobustResult`: squared standardized regression coefficients, with
        the fit's R^2). Drawn sets the parameter spec refuses (a stiffness drawn negative under a wide
        tolerance) are counted in ``excluded``, left out of every statistic, and named in
        ``warnings`` (each also issued as a :class:`UserWarning`).

    Raises
    ------
    InputError
        For a bad argument, nothing that scatters, or no drawn set the spec accepts.
    ConfigError
        For a bad study file, naming it and the key.
    """
    from ..core.limits import check_allocation
    from .distributed import Pool, model_spec

    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) \
            or not MIN_SAMPLES <= samples <= MAX_SAMPLES:
        raise InputError(f"samples must be a whole number from {MIN_SAMPLES} to {MAX_SAMPLES}, got {samples!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"seed must be a non-negative whole number, got {seed!r}")
    if method not in METHODS:
        raise InputError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    if not isinstance(path, str) or path not in PATHS:
        raise InputError(f"path must be one of {', '.join(map(repr, PATHS))}, got {path!r}")
    samples, seed = int(samples), int(seed)
    from .study import Study

    if isinstance(study, (str, os.PathLike)):
        study, overrides, _ = load_robust_study(study, model)
    elif study is not None and not isinstance(study, Study):
        raise InputError(f"study must be a Study, a study file's path or a shipped study's name, or None for the "
                         f"model's natural frequencies, got {study!r}")
    elif study is not None and getattr(study, "model", model) is not model:
        raise InputError("the study is bound to another model: load it for this one")
    else:
        overrides = dict(getattr(study, "scatter", None) or {})
    if scatter is not None:
        overrides = {**overrides, **read_scatter(scatter, model)}
    chosen = scattered_parameters(model, overrides)
    if not chosen:
        raise InputError("nothing scatters: every parameter is held at its value")
    quantities = _quantities(model, study)
    base = model.parameter_vector()
    idx = [j for j, *_ in chosen]
    sigma = np.array([s for *_, s in chosen])
    S, Q = len(chosen), len(quantities)
    check_allocation(8.0 * samples * (3 * S + base.size + 2 * Q), f"a Monte Carlo of {samples} sets",
                     hint="ask for fewer samples")

    Z, notes = standard_normal_draws(method, samples, S, seed)     # (N, S)
    P = np.tile(base, (samples, 1))
    P[:, idx] = base[idx] + Z * sigma
    problems = parameter_set_problems(model.parameters, P)
    if problems:
        k, message = next(iter(problems.items()))
        if len(problems) == samples:
            raise InputError(f"every one of the {samples} drawn sets is refused by the parameter spec, "
                             f"e.g. set {k}: {message}: narrow the scatter")
        notes.append(f"{len(problems)} of {samples} drawn sets ({100 * len(problems) / samples:.3g} %) are refused "
                     f"by the parameter spec and excluded from every statistic, e.g. set {k}: {message}")
        keep = np.ones(samples, bool)
        keep[list(problems)] = False
        Z, P = Z[keep], P[keep]
    for text in notes:
        warnings.warn(text, UserWarning, stacklevel=2)
    if problems and progress is not None:
        progress(len(problems))                                     # done with: never evaluated

    nominal = np.array([np.asarray(q.values(model, base[None], {}), float).reshape(-1)[0] for q, *_ in quantities])
    qs = tuple(q for q, *_ in quantities)
    plan, refused = None, {}
    if path == "low-rank":
        from ..analysis.mounts import refuse_mounts

        refuse_mounts(model, "the low-rank path", DIRECT_HINT)
        plan, refused = low_rank_plan(model, idx, qs, sigma)
    elif path == "auto":
        from ..kernels.lowrank import low_rank_pays

        try:
            plan, refused = low_rank_plan(model, idx, qs, sigma)
        except KernelError:                 # no sensitivities for this topology: solve every set
            pass
        if plan is not None and not low_rank_pays(plan.rank, len(model.dofs)):
            plan = None                     # an r x r solve costlier than the direct n x n one
    if path == "low-rank" and plan is None:
        if refused:
            by_reason = {}                  # one reason, the parameters it refuses
            for name, why in refused.items():
                by_reason.setdefault(why, []).append(name)
            rates = any(why.endswith(NOT_A_RATE) for why in by_reason)
            raise InputError("the low-rank path cannot take the scatter of " + "; ".join(
                f"{', '.join(names)} ({why.removesuffix(' ' + NOT_A_RATE)})" for why, names in by_reason.items())
                + (" (only stiffness and damping rates are low-rank)" if rates else "")
                + f": hold them (scatter '0') or take the direct path ({DIRECT_HINT})")
        raise InputError(f"none of the quantities has a low-rank form (those of kinds {', '.join(LOW_RANK_KINDS)} "
                         f"do): take the direct path ({DIRECT_HINT})")

    def run(p):
        if plan is None:
            return p.map_rows(quantities_chunk, p.handle(model, model_spec), P, qs, progress=progress)[0], p.where
        return p.map_rows(low_rank_chunk, p.handle(model, model_spec), P, p.handle(plan, lambda obj: obj), qs,
                          progress=progress)[0], p.where

    if pool is None:
        with Pool() as own:
            Y, where = run(own)
    else:
        Y, where = run(pool)

    lower = np.array([lo for *_, lo, _ in quantities], float)
    upper = np.array([hi for *_, hi in quantities], float)
    roles = tuple(r for _, r, _, _ in quantities)
    lo_q, hi_q = np.quantile(Y, QUANTILES, axis=0)
    met = (Y >= lower) & (Y <= upper)
    p_met = np.where([r == "constraint" for r in roles], met.mean(axis=0), np.nan)
    n = Y.shape[0]
    if n > S + 1:
        shares, r2 = _sensitivities(Z, Y)
    else:
        shares, r2 = np.full((Q, S), np.nan), np.full(Q, np.nan)
        text = f"{n} evaluated sets cannot fit the sensitivities to {S} scattered parameters: draw more than {S + 1}"
        notes.append(text)
        warnings.warn(text, UserWarning, stacklevel=2)
    return RobustResult(
        model=model.name, study=getattr(study, "name", None), method=method, seed=seed, drawn=samples,
        excluded=len(problems), parameters=tuple(p.name for _, p, *_ in chosen),
        parameter_units=tuple(p.unit for _, p, *_ in chosen), scatter=tuple((h, t) for _, _, h, t, _ in chosen),
        nominal_parameters=base[idx], sigma=sigma, labels=tuple(q.label for q in qs),
        units=tuple(q.unit or "1" for q in qs), roles=roles, lower=lower, upper=upper, nominal=nominal,
        mean=Y.mean(axis=0), std=Y.std(axis=0, ddof=1), low=lo_q, high=hi_q, p_met=p_met, shares=shares, r2=r2,
        values=Y, samples=P[:, idx], indices=tuple(idx), base=base, warnings=tuple(notes), where=where,
        path="direct" if plan is None else "low-rank", display=_display(study, quantities))


def _norm_ppf(U):
    from scipy.stats import norm

    return norm.ppf(U)
