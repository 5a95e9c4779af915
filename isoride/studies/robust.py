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
"""
from __future__ import annotations

import math
import os
import re
import warnings
from dataclasses import dataclass

import numpy as np

from ..core.errors import ConfigError, InputError
from ..core.spec import parameter_set_problems
from ..core.units import UnitSyntaxError, parse_quantity

__all__ = ["RobustResult", "robust", "load_robust_study", "read_scatter", "scattered_parameters",
           "quantities_chunk", "QUANTILES", "MIN_SAMPLES", "MAX_SAMPLES", "METHODS"]

METHODS = ("sobol", "lhs")
MIN_SAMPLES, MAX_SAMPLES = 2, 10**7
QUANTILES = (0.5 * math.erfc(3 / math.sqrt(2)), 0.5 * math.erfc(-3 / math.sqrt(2)))   # ±3 sigma: 0.135 %, 99.865 %
_PERCENT = re.compile(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*%\s*\Z")
_ZERO = re.compile(r"\s*[+-]?(?:0+\.?0*|\.0+)(?:[eE][+-]?\d+)?\s*\Z")
_STATS_ROWS = 1 << 16             # rows per pass of the sensitivities' sums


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
    name. The file is a layout study (:func:`isoride.studies.study.parse_study`) with an
    optional ``[scatter]`` table; one with nothing but ``[study]`` and ``[scatter]`` gives no
    study (the model's natural frequencies are evaluated).

    Raises
    ------
    ConfigError
        Naming the file and the key.
    """
    from ..core.config import read_toml, resolve_path
    from .study import TABLES, parse_study

    path = resolve_path(path, "study")
    data = dict(read_toml(path))
    for key in data:
        if key not in (*TABLES, "scatter"):
            raise ConfigError(str(path), key, f"unknown table; allowed: {', '.join((*TABLES, 'scatter'))}")
    overrides = read_scatter(data.pop("scatter", {}), model, source=str(path))
    if set(data) <= {"study"}:
        head = data.get("study", {})
        if not isinstance(head, dict) or any(k not in ("name", "description") for k in head):
            raise ConfigError(str(path), "study", "expected a table with name and description")
        return None, overrides, str(path)
    return parse_study(data, model, source=path), overrides, str(path)


# --- evaluation -----------------------------------------------------------------------------

def quantities_chunk(spec, P, quantities):
    """(values (B, Q),) of the quantities over one chunk of parameter sets (runs on a worker)."""
    from .distributed import _build_model

    model = _build_model(spec)
    cache = {}
    return (np.stack([np.asarray(q.values(model, P, cache), float).reshape(-1) for q in quantities], axis=-1),)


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
                "warnings": list(self.warnings), "where": self.where, "quantile_levels": list(QUANTILES),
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
           progress=None) -> RobustResult:
    """Spread of every quantity of ``study`` under production scatter of the parameters.

    Parameters
    ----------
    model : isoride.Model
    samples : int
        Parameter sets drawn, from :data:`MIN_SAMPLES` to :data:`MAX_SAMPLES`; a Sobol count
        keeps its balance where it is a power of two (another is drawn and noted in
        ``warnings``).
    study : Study, str or os.PathLike, optional
        A layout study (its objectives and constraints are evaluated; its variables play no
        part), or a study file's path or shipped name whose ``[scatter]`` table is read too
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
    samples, seed = int(samples), int(seed)
    overrides = {}
    if isinstance(study, (str, os.PathLike)):
        study, overrides, _ = load_robust_study(study, model)
    elif study is not None and getattr(study, "model", model) is not model:
        raise InputError("the study is bound to another model: load it for this one")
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

    notes = []
    Z = _norm_ppf(_draw(method, samples, S, seed, notes))          # (N, S) standard normal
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

    def run(p):
        return p.map_rows(quantities_chunk, p.handle(model, model_spec), P, qs, progress=progress)[0], p.where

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
        values=Y, samples=P[:, idx], indices=tuple(idx), base=base, warnings=tuple(notes), where=where)


def _norm_ppf(U):
    from scipy.stats import norm

    return norm.ppf(U)
