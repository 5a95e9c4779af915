"""Layout studies: a TOML file naming design variables, objectives and constraints.

    [study]
    name = "kaul2019: isolator positions and stiffnesses"

    [variables]                               # any parameter of model.parameters
    iso1_x = ["250 mm", "400 mm"]             # bounds, with units as in configs
    iso1_ky = { bounds = ["0.5x", "2x"] }     # multiples of the config's value
    "iso1_cx = iso2_cx" = {}                  # tied; bounds from the parameter spec

    [[objectives]]                            # from the catalogue (isoride.studies.objectives)
    quantity = "seat_av"
    speed = "20 m/s"
    road = "B"

    [[constraints]]
    quantity = "powertrain_hz"
    max = "12 Hz"

    [optimizer]
    population = 40
    generations = 25
    seed = 1

    [scatter]                                 # production scatter, as isoride robust reads it
    iso1_ky = "20 %"

    [robust]                                  # optimise under that scatter
    samples = 64

With ``[robust]`` every design is evaluated over ``samples`` scattered parameter sets, the same
standard-normal draws (one seeded Sobol or Latin-hypercube draw) for every design: an objective
becomes mean + k sigma of its quantity over them (mean - k sigma for ``sense = "max"``), a
constraint its worst margin over them or, with ``probability = 0.9973``, the share of the sets
that meet it less that probability.

Values are read as config values are (:func:`isoride.core.config.read_scalar`), in SI.
Positive kinds (stiffness, damping, mass) are searched in log space. Every problem is one
:class:`~isoride.core.errors.ConfigError` naming the study file and the key.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field

import numpy as np

from ..core.config import read_scalar, read_toml, resolve_path
from ..core.configwrite import config_unit
from ..core.errors import ConfigError
from ..core.spec import format_key
from ..core.units import written_unit
from .objectives import Quantity, read_quantity
from .robust import METHODS, read_scatter, scattered_parameters, standard_normal_draws

__all__ = ["Variable", "Objective", "Constraint", "Robustness", "Study", "parse_study", "load_study",
           "Evaluation", "OPTIMIZER_DEFAULTS", "ROBUST_DEFAULTS", "ROBUST_SAMPLES"]

TABLES = ("study", "variables", "objectives", "constraints", "optimizer", "scatter", "robust")
OPTIMIZER_DEFAULTS = {"method": "auto", "population": 40, "generations": 25, "seed": 0, "polish": True,
                      "chunk": 256, "stall_generations": None}
ROBUST_DEFAULTS = {"samples": 64, "k": 3.0, "method": "sobol", "seed": 0}
ROBUST_SAMPLES = (2, 100_000)             # scattered sets per design
_MULTIPLE = re.compile(r"\s*([+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*x\s*\Z")


@dataclass(frozen=True)
class Variable:
    """A design variable: one parameter, or several tied to one value.

    ``lower``/``upper`` and ``start`` are SI; the optimisers search ``log10`` of the value
    where ``log`` (positive kinds), else the value itself. Outputs show it in
    ``display_unit`` (one of them is ``display_scale`` SI units): the unit of the study's
    bounds, else the unit the config writes the parameter in.
    """

    name: str
    parameters: tuple
    indices: tuple
    lower: float
    upper: float
    start: float
    log: bool
    unit: str
    display_unit: str
    display_scale: float

    def to_search(self, value):
        return np.log10(value) if self.log else np.asarray(value, float)

    def from_search(self, x):
        return 10.0 ** np.asarray(x, float) if self.log else np.asarray(x, float)

    def dvalue_dx(self, value):
        """d value / d search coordinate."""
        return np.asarray(value, float) * math.log(10.0) if self.log else np.ones_like(value, float)


@dataclass(frozen=True)
class Objective:
    quantity: Quantity
    sense: float             # +1 minimise, -1 maximise

    @property
    def label(self) -> str:
        return self.quantity.label


@dataclass(frozen=True)
class Constraint:
    """Bounds (SI, the quantity's unit) on a quantity; outputs show its values and margins in
    ``display_unit`` (one of them is ``display_scale`` of the quantity's unit), the unit of the
    study's ``max`` or ``min``.

    ``probability`` (robust studies only): the share of the scattered sets that must meet the
    bounds; the margin is then the share that meets them less that probability (unit 1), not a
    distance."""

    quantity: Quantity
    lower: float             # -inf where absent
    upper: float             # +inf where absent
    display_unit: str = ""
    display_scale: float = 1.0
    probability: float | None = None

    @property
    def label(self) -> str:
        return self.quantity.label

    @property
    def scale(self) -> float:
        """A size for the margin, so constraints of different units weigh alike."""
        if self.probability is not None:
            return 1.0
        finite = [abs(b) for b in (self.lower, self.upper) if math.isfinite(b) and b != 0]
        return max(finite) if finite else 1.0

    @property
    def margin_unit(self) -> str:
        """The unit the outputs show the margin in."""
        if self.probability is not None:
            return "1"
        return self.display_unit or self.quantity.unit or "1"

    @property
    def margin_scale(self) -> float:
        """SI (or probability) units per unit of :attr:`margin_unit`."""
        return 1.0 if self.probability is not None else self.display_scale

    def met(self, values):
        """Where ``values`` lie within the bounds (NaN: not)."""
        v = np.asarray(values, float)
        return (v >= self.lower) & (v <= self.upper)

    def margin(self, values):
        """How far ``values`` lie inside the bounds (negative: violated), the quantity's unit."""
        v = np.asarray(values, float)
        return np.minimum(v - self.lower, self.upper - v)


@dataclass(frozen=True)
class Evaluation:
    """Objective values (B, n_obj) and constraint margins (B, n_con), the quantities' units."""

    objectives: np.ndarray
    margins: np.ndarray


@dataclass(frozen=True)
class Robustness:
    """A robust study's Monte Carlo: ``draws`` (samples, S) standard-normal values, drawn once
    (seeded), scatter the parameters at ``indices`` of every design by ``draws * sigma``, where
    sigma is a third of ``three_sigma``: of the design's value where ``relative``, else SI."""

    samples: int
    k: float
    method: str
    seed: int
    parameters: tuple        # the scattered parameters' names
    indices: tuple           # their places in the parameter vector
    relative: np.ndarray = field(repr=False, compare=False)      # (S,) bool
    three_sigma: np.ndarray = field(repr=False, compare=False)   # (S,) relative, or SI
    draws: np.ndarray = field(repr=False, compare=False)         # (samples, S)
    notes: tuple = ()

    def sigma(self, P) -> np.ndarray:
        """(B, S) standard deviations of the scattered parameters about the sets ``P`` (B, P)."""
        values = np.asarray(P, float)[:, list(self.indices)]
        return np.where(self.relative, np.abs(values), 1.0) * (self.three_sigma / 3)

    def scattered(self, P) -> np.ndarray:
        """(B * samples, P) sets: each row of ``P`` (B, P) once per draw, design by design."""
        from ..core.limits import check_allocation

        P = np.atleast_2d(np.asarray(P, float))
        B, n = P.shape[0], self.samples
        check_allocation(8.0 * B * n * (P.shape[1] + 2 * len(self.indices)),
                         f"the scattered sets of {B} designs ({n} each)", hint="lower the population or the samples")
        out = np.repeat(P, n, axis=0)
        shift = self.draws[None] * self.sigma(P)[:, None, :]           # (B, n, S)
        out[:, list(self.indices)] += shift.reshape(B * n, -1)
        return out

    def statistic(self, sense) -> str:
        """"mean + 3 sigma" (a minimised objective) or "mean - 3 sigma" (a maximised one)."""
        return f"mean {'+' if sense > 0 else '-'} {self.k:g} sigma"


@dataclass(frozen=True)
class Study:
    """A parsed study bound to its model.

    ``scatter`` holds the ``[scatter]`` table as read ({parameter: (kind, three sigma)},
    :func:`isoride.studies.robust.read_scatter`); ``robust`` the ``[robust]`` table's Monte
    Carlo, None for a study of nominal values.
    """

    source: str
    name: str
    model: object
    variables: tuple
    objectives: tuple
    constraints: tuple
    optimizer: dict
    raw: dict = field(default_factory=dict, repr=False, compare=False)
    scatter: dict = field(default_factory=dict, compare=False)
    robust: Robustness | None = None

    # --- search space ----------------------------------------------------------------
    @property
    def n_var(self) -> int:
        return len(self.variables)

    def bounds(self):
        """(lower, upper) of the search coordinates, (n_var,) each."""
        lo = np.array([v.to_search(v.lower) for v in self.variables])
        hi = np.array([v.to_search(v.upper) for v in self.variables])
        return lo, hi

    def start(self) -> np.ndarray:
        """The config's design in search coordinates."""
        return np.array([v.to_search(v.start) for v in self.variables])

    def values(self, X) -> np.ndarray:
        """Variable values (SI) of search points ``X`` (B, n_var) or (n_var,)."""
        X = np.asarray(X, float)
        return np.stack([v.from_search(X[..., j]) for j, v in enumerate(self.variables)], axis=-1)

    def params(self, X) -> np.ndarray:
        """Parameter sets (B, P) of search points ``X`` (B, n_var): the config's values with the
        variables (and the parameters tied to them) replaced."""
        X = np.atleast_2d(np.asarray(X, float))
        V = self.values(X)
        P = np.tile(self.model.parameter_vector(), (X.shape[0], 1))
        for j, v in enumerate(self.variables):
            P[:, list(v.indices)] = V[:, j:j + 1]
        return P

    # --- evaluation ------------------------------------------------------------------
    @property
    def quantities(self) -> tuple:
        """The objectives' quantities, then the constraints'."""
        return tuple(q.quantity for q in (*self.objectives, *self.constraints))

    def evaluation_sets(self, X) -> np.ndarray:
        """The parameter sets that evaluating the designs ``X`` (B, n_var) takes: (B, P), or for
        a robust study (B * samples, P), each design's scattered sets in turn."""
        P = self.params(X)
        return P if self.robust is None else self.robust.scattered(P)

    def reduce(self, Y) -> Evaluation:
        """Objectives and margins from the quantities' values ``Y`` (rows, n_obj + n_con) over the
        :meth:`evaluation_sets`: each quantity itself, or for a robust study its statistics over
        each design's scattered sets."""
        Y = np.asarray(Y, float)
        n_obj = len(self.objectives)
        if self.robust is None:
            F = Y[:, :n_obj]
            G = (np.stack([c.margin(Y[:, n_obj + i]) for i, c in enumerate(self.constraints)], axis=-1)
                 if self.constraints else np.zeros((Y.shape[0], 0)))
            return Evaluation(F, G)
        r = self.robust
        Y = Y.reshape(-1, r.samples, Y.shape[-1])                          # (B, samples, Q)
        sense = np.array([o.sense for o in self.objectives])
        F = Y[..., :n_obj].mean(axis=1) + sense * r.k * Y[..., :n_obj].std(axis=1, ddof=1)
        margins = []
        for i, c in enumerate(self.constraints):
            y = Y[..., n_obj + i]
            margins.append(c.met(y).mean(axis=1) - c.probability if c.probability is not None
                           else c.margin(y).min(axis=1))                   # NaN: a failed set, no margin
        G = np.stack(margins, axis=-1) if margins else np.zeros((Y.shape[0], 0))
        return Evaluation(F, G)

    def evaluate(self, X) -> Evaluation:
        """Every objective and constraint of the designs ``X`` (B, n_var), their parameter sets
        (with a robust study's scattered ones) as one batch."""
        P = self.evaluation_sets(X)
        cache = {}
        Y = np.stack([q.values(self.model, P, cache) for q in self.quantities], axis=-1)
        return self.reduce(Y)

    def gradients(self, x):
        """Objectives, margins and their exact gradients by the search coordinates at one ``x``.

        A robust study's gradients are those of its statistics over the fixed draws: the mean's
        is the mean of the sets' gradients, sigma's sum((f_i - mean) df_i) / ((n - 1) sigma), a
        worst margin's that of its worst set; each set's gradient by the design's parameters
        carries d p_i / d p = 1 + z_i t / 3 of a relative tolerance t.

        Returns
        -------
        (f, df, g, dg)
            f (n_obj,), df (n_obj, n_var), g (n_con,), dg (n_con, n_var).

        Raises
        ------
        InputError
            For a robust study with a ``probability`` constraint (a count has no gradient).
        """
        x = np.asarray(x, float)
        p = self.params(x)[0]
        idx = [k for v in self.variables for k in v.indices]
        owner = [j for j, v in enumerate(self.variables) for _ in v.indices]
        chain = np.array([self.variables[j].dvalue_dx(p[k]) for j, k in zip(owner, idx)])
        if self.robust is None:
            sets, dset = p[None], np.ones((1, len(idx)))
        else:
            r = self.robust
            if any(c.probability is not None for c in self.constraints):
                from ..core.errors import InputError

                raise InputError("a probability constraint has no gradient: the share of sets that meet it "
                                 "changes in steps")
            sets = r.scattered(p[None])
            dset = np.ones((r.samples, len(idx)))                           # d sets[:, k] / d p[k]
            col = {k: s for s, k in enumerate(r.indices)}
            for a, k in enumerate(idx):
                s = col.get(k)
                if s is not None and r.relative[s]:
                    dset[:, a] += r.draws[:, s] * r.three_sigma[s] / 3 * np.sign(p[k])

        def per_set(q):
            """(values (n,), gradients (n, n_var)) over the sets."""
            values, grads = np.empty(len(sets)), np.zeros((len(sets), self.n_var))
            for i, pi in enumerate(sets):
                values[i], grad = q.gradient(self.model, pi, idx)
                np.add.at(grads[i], owner, np.asarray(grad) * dset[i] * chain)
            return values, grads

        f, df = [], []
        for o in self.objectives:
            values, grads = per_set(o.quantity)
            if self.robust is None:
                f.append(values[0])
                df.append(grads[0])
                continue
            mean, sd = values.mean(), values.std(ddof=1)
            dsd = (values - mean) @ grads / ((len(values) - 1) * sd) if sd > 0 else np.zeros(self.n_var)
            f.append(mean + o.sense * self.robust.k * sd)
            df.append(grads.mean(axis=0) + o.sense * self.robust.k * dsd)
        g, dg = [], []
        for c in self.constraints:
            values, grads = per_set(c.quantity)
            lo_side = values - c.lower <= c.upper - values
            margins = np.where(lo_side, values - c.lower, c.upper - values)
            worst = int(np.argmin(margins))
            g.append(margins[worst])
            dg.append(grads[worst] * (1.0 if lo_side[worst] else -1.0))
        return (np.array(f), np.array(df).reshape(len(f), self.n_var),
                np.array(g), np.array(dg).reshape(len(g), self.n_var))

    @property
    def smooth(self) -> bool:
        """Whether every objective and margin has an exact gradient (:meth:`gradients`)."""
        if self.robust is not None and any(c.probability is not None for c in self.constraints):
            return False
        return all(q.quantity.smooth for q in (*self.objectives, *self.constraints))

    def token(self) -> str:
        """A digest of the study and its model's config (workers cache a built study by it)."""
        blob = json.dumps([self.raw, self.model.config.raw, self.source, self.model.config.source],
                          sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


# --- reading --------------------------------------------------------------------------

def _variable(source, key, spec, model) -> Variable:
    names = [n.strip() for n in key.split("=")]
    where = format_key(("variables", key))
    params = {p.name: (k, p) for k, p in enumerate(model.parameters)}
    from ..analysis.mounts import unused_parameters

    idle = unused_parameters(model)
    for n in names:
        if n not in params:
            raise ConfigError(source, where, f"unknown parameter {n!r}; this model's parameters are "
                                             f"{', '.join(model.parameter_names)}")
        if n in idle:
            raise ConfigError(source, where, f"{n} moves nothing: {idle[n]}")
    if len(set(names)) != len(names):
        raise ConfigError(source, where, "a parameter is tied to itself")
    if isinstance(spec, list):
        spec = {"bounds": spec}
    if not isinstance(spec, dict):
        raise ConfigError(source, where, f"expected [low, high] or a table with bounds, got {spec!r}")
    for k in spec:
        if k not in ("bounds",):
            raise ConfigError(source, f"{where}.{k}", "unknown key; allowed: bounds")
    par = params[names[0]][1]
    kinds = {params[n][1].kind.name for n in names}
    if len(kinds) > 1:
        raise ConfigError(source, where, f"tied parameters must be of one kind, got {', '.join(sorted(kinds))}")
    base = model.config.values[names[0]]
    bounds = spec.get("bounds", list(par.bounds))
    if not isinstance(bounds, list) or len(bounds) != 2:
        raise ConfigError(source, f"{where}.bounds", f"expected [low, high] such as "
                                                     f"['{par.kind.example}', ...], got {bounds!r}")
    lo, hi = (_bound(source, ("variables", key, "bounds", i), b, par, base) for i, b in enumerate(bounds))
    if not lo < hi:
        raise ConfigError(source, f"{where}.bounds", f"the bounds are empty: {lo:g} to {hi:g} {par.unit}")
    log = par.log and lo > 0
    for n in names:
        v = model.config.values[n]
        if not lo <= v <= hi:
            raise ConfigError(source, where, f"the config's {n} = {v:g} {par.unit} lies outside the bounds "
                                             f"{lo:g} to {hi:g} {par.unit}: the start would be infeasible")
    written = [written_unit(b, par.unit) for b in bounds]
    shown, scale = next((w for w in written if w is not None), None) or config_unit(model.config.raw, par)
    return Variable("=".join(names), tuple(names), tuple(params[n][0] for n in names), lo, hi, base, log,
                    par.unit, shown, scale)


def _bound(source, path, value, par, base) -> float:
    """A bound with a unit, a bare SI number or a multiple of the config's value ("2x")."""
    m = _MULTIPLE.match(value) if isinstance(value, str) else None
    if m:
        if base == 0:
            raise ConfigError(source, format_key(path), "the config's value is 0: give the bound with a "
                                                        f"unit, such as '{par.kind.example}'")
        value = float(m.group(1)) * base
    return read_scalar(source, path, value, par)


def _optimizer(source, table) -> dict:
    out = dict(OPTIMIZER_DEFAULTS)
    if not isinstance(table, dict):
        raise ConfigError(source, "optimizer", "expected a table")
    for k, v in table.items():
        where = f"optimizer.{k}"
        if k not in OPTIMIZER_DEFAULTS:
            raise ConfigError(source, where, f"unknown key; allowed: {', '.join(OPTIMIZER_DEFAULTS)}")
        if k == "method":
            if v not in ("auto", "nsga2", "de"):
                raise ConfigError(source, where, f"must be 'auto', 'nsga2' or 'de', got {v!r}")
        elif k == "polish":
            if not isinstance(v, bool):
                raise ConfigError(source, where, f"expected true or false, got {v!r}")
        else:
            low = 0 if k == "seed" else (4 if k == "population" else 1)
            if isinstance(v, bool) or not isinstance(v, int) or not low <= v <= 10**7:
                raise ConfigError(source, where, f"expected a whole number of at least {low}, got {v!r}")
        out[k] = v
    return out


def _whole(source, where, value, low, high):
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigError(source, where, f"expected a whole number from {low} to {high}, got {value!r}")
    return value


def _robust(source, table, model, scatter, variables=()) -> Robustness:
    """The Monte Carlo of a ``[robust]`` table over the study's scatter; an absolute scatter of a
    positive kind is checked at the lowest value the ``variables`` (or the config) give it."""
    if not isinstance(table, dict):
        raise ConfigError(source, "robust", f"expected a table with {', '.join(ROBUST_DEFAULTS)}, got {table!r}")
    out = dict(ROBUST_DEFAULTS)
    for key, value in table.items():
        where = f"robust.{key}"
        if key not in ROBUST_DEFAULTS:
            raise ConfigError(source, where, f"unknown key; allowed: {', '.join(ROBUST_DEFAULTS)}")
        if key == "samples":
            _whole(source, where, value, *ROBUST_SAMPLES)
        elif key == "seed":
            _whole(source, where, value, 0, 2**63 - 1)
        elif key == "method":
            if value not in METHODS:
                raise ConfigError(source, where, f"must be one of {', '.join(map(repr, METHODS))}, got {value!r}")
        elif isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < math.inf:
            raise ConfigError(source, where, f"expected a number of sigmas, 0 or more (3 is usual), got {value!r}")
        out[key] = value
    chosen = scattered_parameters(model, scatter)
    if not chosen:
        raise ConfigError(source, "scatter", "nothing scatters: every parameter is held at its value, so [robust] "
                                             "has nothing to sample")
    draws, notes = standard_normal_draws(out["method"], out["samples"], len(chosen), out["seed"])
    for j, (par_index, par, how, three, _) in enumerate(chosen):   # relative: each draw scales every design alike
        if how == "relative" and par.sign in ("positive", "non-negative") and three > 0 and draws[:, j].min() < 0:
            low = 1 + draws[:, j].min() * three / 3
            if low < 0 or (low == 0 and par.sign == "positive"):
                limit = "to zero or below" if par.sign == "positive" else "below zero"
                raise ConfigError(source, f"scatter.{par.name}", f"{100 * three:g} % at three sigma: the lowest of the "
                                  f"{out['samples']} draws scales {par.name} by {low:.3g}, {limit}, for every "
                                  f"design; narrow it (below {300 / -draws[:, j].min():.3g} % with these draws)")
        if how != "relative" and par.sign in ("positive", "non-negative") and three > 0 and draws[:, j].min() < 0:
            held = [v for v in variables if par.name in v.parameters]        # absolute: the lowest design's
            base = held[0].lower if held else float(model.parameter_vector()[par_index])
            low = base + draws[:, j].min() * three / 3
            if low < 0 or (low == 0 and par.sign == "positive"):
                where = f"variables.{held[0].name}'s lower bound" if held else "the config's value"
                raise ConfigError(source, f"scatter.{par.name}", f"{three:g} {par.unit} at three sigma: the lowest of "
                                  f"the {out['samples']} draws takes {par.name} from {where}, {base:g} {par.unit}, "
                                  f"to {low:.4g} {par.unit}; narrow it (below {3 * base / -draws[:, j].min():.4g} "
                                  f"{par.unit} with these draws){' or raise the bound' if held else ''}")
    return Robustness(out["samples"], float(out["k"]), out["method"], out["seed"],
                      tuple(par.name for _, par, *_ in chosen), tuple(j for j, *_ in chosen),
                      np.array([how == "relative" for _, _, how, _, _ in chosen]),
                      np.array([t for *_, t, _ in chosen], float), draws, tuple(notes))


def _probability(source, where, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value < 1:
        raise ConfigError(source, where, f"expected a probability between 0 and 1 (exclusive), such as 0.9973 "
                                         f"(three sigma), got {value!r}")
    return float(value)


def study_head(data: dict, source) -> dict:
    """A study document's ``[study]`` table (``{}`` where absent), checked: name and description,
    each text."""
    head = data.get("study", {})
    if not isinstance(head, dict):
        raise ConfigError(source, "study", f"expected a table with name and description, got {head!r}")
    for k, v in head.items():
        if k not in ("name", "description"):
            raise ConfigError(source, f"study.{k}", "unknown key; a [study] table has name and description")
        if not isinstance(v, str) or not v.strip():
            raise ConfigError(source, f"study.{k}", f"expected text, got {v!r}")
    return head


def parse_study(data: dict, model, source="<study>", design=True) -> Study:
    """A study from its TOML document, bound to ``model``; with ``design`` False (a study of the
    production scatter about the config alone, :func:`isoride.studies.robust.load_robust_study`)
    its ``[variables]`` may be left out.

    Raises
    ------
    ConfigError
        Naming ``source``, the key and the problem: unknown tables, keys, parameters or
        quantities, empty bounds, a config value outside its variable's bounds (an
        infeasible start), a study without variables or objectives, a bad ``[scatter]`` or
        ``[robust]`` value, a ``probability`` without ``[robust]``.
    """
    source = str(source)
    for key in data:
        if key not in TABLES:
            raise ConfigError(source, key, f"unknown table; allowed: {', '.join(TABLES)}")
    head = study_head(data, source)
    raw_vars = data.get("variables", None if design else {})
    if not isinstance(raw_vars, dict) or (design and not raw_vars):
        raise ConfigError(source, "variables", "missing: a study needs at least one design variable")
    variables = tuple(_variable(source, k, v, model) for k, v in raw_vars.items())
    seen = {}
    for v in variables:
        for n in v.parameters:
            if n in seen:
                raise ConfigError(source, f"variables.{v.name}", f"{n} is also in variables.{seen[n]}")
            seen[n] = v.name

    def tables(name):
        items = data.get(name, [])
        if not isinstance(items, list) or not all(isinstance(t, dict) for t in items):
            raise ConfigError(source, name, f"expected an array of tables [[{name}]]")
        return items

    objectives = []
    for i, t in enumerate(tables("objectives")):
        q = read_quantity(source, f"objectives[{i}]", t, model)
        if "min" in t or "max" in t:
            raise ConfigError(source, f"objectives[{i}]", "an objective has no min or max: make it a constraint")
        sense = t.get("sense", "min")
        if sense not in ("min", "max"):
            raise ConfigError(source, f"objectives[{i}].sense", f"must be 'min' or 'max', got {sense!r}")
        objectives.append(Objective(q, 1.0 if sense == "min" else -1.0))
    if not objectives:
        raise ConfigError(source, "objectives", "missing: a study needs at least one objective")
    scatter = read_scatter(data.get("scatter", {}), model, source=source)
    robust = (_robust(source, data["robust"], model, scatter, variables if design else ())   # no design: the config's
              if "robust" in data else None)
    if robust is not None:
        import warnings

        for text in robust.notes:
            warnings.warn(f"{source}: robust: {text}", UserWarning, stacklevel=2)
    constraints = []
    for i, t in enumerate(tables("constraints")):
        key = f"constraints[{i}]"
        probability = None
        if "probability" in t:
            if robust is None:
                raise ConfigError(source, f"{key}.probability", "a probability is of the scattered sets: it needs "
                                                                "a [robust] table")
            probability = _probability(source, f"{key}.probability", t["probability"])
            t = {k: v for k, v in t.items() if k != "probability"}
        q = read_quantity(source, key, t, model)
        if "sense" in t:
            raise ConfigError(source, f"{key}.sense", "a constraint has min and/or max, not a sense")
        if "min" not in t and "max" not in t:
            raise ConfigError(source, key, "a constraint needs min, max or both")
        unit = q.unit or "1"
        lo, hi = (_limit(source, f"{key}.{side}", t[side], unit) if side in t else default
                  for side, default in (("min", -math.inf), ("max", math.inf)))
        written = [written_unit(t[side], unit if unit != "1" else "dimensionless")
                   for side in ("max", "min") if side in t]
        shown, scale = next((w for w in written if w is not None and w[0] != "dimensionless"), None) or (unit, 1.0)
        if not lo < hi:
            u = "" if shown in ("1", "dimensionless") else f" {shown}"
            raise ConfigError(source, key, f"min must be below max, got {lo / scale:g}{u} and {hi / scale:g}{u}")
        constraints.append(Constraint(q, lo, hi, shown, scale, probability))
    for what, items in (("objectives", objectives), ("constraints", constraints)):
        labels = {}                      # the outputs' columns: one per objective, one per constraint's margin
        for i, item in enumerate(items):          # (a worst margin and a probability's margin: two columns)
            label = item.quantity.label
            column = (label,) if what == "objectives" else (label, item.lower, item.upper, item.probability)  # (a min and
            #                                                  a max of one quantity apart are two constraints)
            if column in labels:
                raise ConfigError(source, f"{what}[{i}]", f"the same label as {labels[column]} ({label!r}): "
                                                          "drop one, or tell them apart with name = \"...\"")
            labels[column] = f"{what}[{i}]"
    optimizer = _optimizer(source, data.get("optimizer", {}))
    if optimizer["method"] == "de" and len(objectives) > 1:
        raise ConfigError(source, "optimizer.method", "differential evolution takes one objective; "
                                                      "use 'nsga2' for several")
    return Study(source, str(head.get("name", "study")), model, variables, tuple(objectives),
                 tuple(constraints), optimizer, data, scatter, robust)


def _limit(source, where, value, unit) -> float:
    from .objectives import _si

    return _si(source, where, value, unit if unit != "1" else "dimensionless")


def load_study(path, model) -> Study:
    """Read a study file, or a shipped study by name (``"kaul2019-isolators"``), for ``model``
    (raises :class:`ConfigError`)."""
    path = resolve_path(path, "study")
    return parse_study(read_toml(path), model, source=path)
