"""Optimisers for layout studies: NSGA-II (pymoo) for several objectives; differential
evolution (SciPy, a population per call) then a gradient polish (SLSQP with exact gradients)
for one. Each generation's population is evaluated as one batch through a
:class:`~isoride.studies.distributed.Pool` (a robust study's: the scattered parameter sets of
every design, :func:`evaluate_designs`). Seeded: a seed and a chunk size give the same designs
whatever the number of workers.

Convergence is recorded as the hypervolume of each generation's feasible front
(:class:`HypervolumeRecord`); ``[optimizer] stall_generations = N`` stops a run whose
hypervolume has grown by no more than a relative :data:`STALL_GROWTH` over N generations.
"""
from __future__ import annotations

import inspect
import time
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import ConfigError, InputError, MissingDependency
from ..core.limits import available_memory
from .distributed import Pool

__all__ = ["OptimizeResult", "optimize", "nsga2", "differential_evolution", "polish", "pareto_mask",
           "Progress", "optimizer_memory", "dominance_sort_bytes", "check_size", "check_feasible",
           "violation", "evaluate_designs", "hypervolume", "HypervolumeRecord", "STALL_GROWTH",
           "REFERENCE_MARGIN"]

STALL_GROWTH = 1e-6        # relative hypervolume growth below which generations count as stalled
REFERENCE_MARGIN = 0.1     # the reference point: this far beyond the first feasible front's nadir


@dataclass
class OptimizeResult:
    """The non-dominated designs of a run (one design for a single objective).

    Attributes
    ----------
    X : ndarray (K, n_var)
        Search coordinates (``study.values(X)`` gives SI values).
    objectives : ndarray (K, n_obj)
        Objective values, the quantities' units.
    margins : ndarray (K, n_con)
        Constraint margins, the quantities' units (negative: violated).
    feasible : ndarray of bool (K,)
    method : str
    evaluations : int
        Designs evaluated.
    seconds : float
    history : list of dict
        Per generation: designs evaluated so far and the best (first) objective.
    polish : dict or None
        The gradient polish's record: start and end objective, function and gradient calls.
    closest : ndarray (n_con,) or None
        Per constraint, the largest margin any evaluated design reached (negative: no design
        met it), the quantity's unit.
    hypervolume : list
        Per generation, the hypervolume of its feasible front (None before any design is
        feasible), :class:`HypervolumeRecord`.
    reference : dict or None
        How the hypervolume is measured (:meth:`HypervolumeRecord.reference`).
    stopped : str or None
        Why the run stopped before its last generation (a stalled hypervolume), else None.
    notes : list of str
        What the run left out and why (the polish of a study without gradients).
    sets_per_design : int
        Parameter sets evaluated per design: a robust study's samples, else 1.
    """

    X: np.ndarray
    objectives: np.ndarray
    margins: np.ndarray
    feasible: np.ndarray
    method: str
    evaluations: int
    seconds: float
    history: list = field(default_factory=list)
    polish: dict | None = None
    closest: np.ndarray | None = None
    hypervolume: list = field(default_factory=list)
    reference: dict | None = None
    stopped: str | None = None
    notes: list = field(default_factory=list)
    sets_per_design: int = 1


def evaluate_designs(study, pool: Pool, X):
    """(objectives, margins) of the designs ``X`` (B, n_var) through ``pool``. A robust
    study's scattered sets of every design (B * samples, :meth:`Study.evaluation_sets`) run as
    one batch of parameter sets, cut into the pool's chunks of sets; the statistics are taken
    here, so the answer equals ``study.evaluate(X)`` whatever the chunks and workers."""
    if study.robust is None:
        return pool.evaluate(study, X)
    from .distributed import model_spec
    from .robust import quantities_chunk

    X = np.atleast_2d(np.asarray(X, float))
    Y, = pool.map_rows(quantities_chunk, pool.handle(study.model, model_spec), study.evaluation_sets(X),
                       study.quantities)
    e = study.reduce(Y)
    return e.objectives, e.margins


def hypervolume(F, reference) -> float:
    """The hypervolume (minimisation) that the points ``F`` (K, m) dominate up to ``reference``
    (m,): pymoo's :class:`~pymoo.indicators.hv.HV` for several objectives, ``reference - min``
    for one. Points that do not lie strictly below the reference in every objective add
    nothing."""
    F = np.asarray(F, float).reshape(-1, np.size(reference))
    reference = np.asarray(reference, float)
    F = F[np.all(F < reference, axis=1)]
    if len(F) == 0:
        return 0.0
    if reference.size == 1:
        return float(reference[0] - F.min())
    from pymoo.indicators.hv import HV

    return float(HV(ref_point=reference)(F))


class HypervolumeRecord:
    """The hypervolume of each generation's feasible front, in a frame fixed for the run.

    Each objective is taken as minimised (a maximised one negated, as the optimisers search)
    and scaled so that the first generation with a feasible design spans 0 (the ideal of its
    feasible designs) to 1 (their nadir); an objective on which they tie is scaled by its
    magnitude there (by 1 where that is 0). The reference point is 1 + :data:`REFERENCE_MARGIN`
    in every scaled objective. Frame and reference stay fixed from that generation on, so the
    values of one run compare with each other, and a better front has a larger hypervolume.
    Generations before any feasible design record None.
    """

    def __init__(self, n_obj):
        self.n_obj = n_obj
        self.values = []
        self.offset = self.span = None
        self.generation = None

    def add(self, F) -> float | None:
        """Record the generation whose feasible front has the (minimised) objectives ``F`` (K, m)."""
        F = np.asarray(F, float).reshape(-1, self.n_obj)
        F = F[np.all(np.isfinite(F), axis=1)]
        if self.offset is None and len(F):
            ideal, nadir = F.min(axis=0), F.max(axis=0)
            span = nadir - ideal
            size = np.where(np.abs(nadir) > 0, np.abs(nadir), 1.0)
            self.offset, self.span = ideal, np.where(span > 0, span, size)
            self.generation = len(self.values) + 1
        value = None if self.offset is None else hypervolume((F - self.offset) / self.span, self.point)
        self.values.append(value)
        return value

    @property
    def point(self) -> np.ndarray:
        return np.full(self.n_obj, 1.0 + REFERENCE_MARGIN)

    def stalled(self, generations) -> bool:
        """Whether the hypervolume grew by no more than a relative :data:`STALL_GROWTH` over the
        last ``generations`` generations (both ends recorded)."""
        if not generations or len(self.values) <= generations:
            return False
        old, new = self.values[-1 - generations], self.values[-1]
        return old is not None and new - old <= STALL_GROWTH * abs(old)

    def reference(self, units) -> dict | None:
        """The frame: the generation it was fixed at, each objective's offset and span (as
        minimised, in ``units``), and the reference point in it."""
        if self.offset is None:
            return None
        return {"generation": self.generation, "offset": self.offset, "span": self.span, "point": self.point,
                "rule": "each objective (maximised ones negated) less the ideal of the first generation's "
                        "feasible designs, over their span (their nadir less the ideal), reference point "
                        f"{1 + REFERENCE_MARGIN:g} in each",
                "units": {"offset": list(units), "span": list(units), "point": "1"}}

    def stop_reason(self, generations, total) -> str:
        old, new = self.values[-1 - generations], self.values[-1]
        return (f"stopped after generation {len(self.values)} of {total}: the hypervolume grew by no more than "
                f"a relative {STALL_GROWTH:g} over the last {generations} generations ({old:.9g} to {new:.9g})")


def _polish_note(study) -> str:
    """Why a study of one objective is not polished."""
    if study.robust is not None and any(c.probability is not None for c in study.constraints):
        return ("the exact-gradient polish is skipped: a probability constraint (a share of the scattered sets) "
                "has no gradient")
    rough = [q.label for q in (*study.objectives, *study.constraints) if not q.quantity.smooth]
    return f"the exact-gradient polish is skipped: {', '.join(rough)} has no exact gradient"


def pareto_mask(F) -> np.ndarray:
    """Rows of ``F`` (K, m) that no other row dominates (minimisation), duplicates kept once."""
    F = np.asarray(F, float)
    keep = np.ones(len(F), bool)
    for i in range(len(F)):
        others = np.delete(np.arange(len(F)), i)
        dominated = np.all(F[others] <= F[i], 1) & np.any(F[others] < F[i], 1)
        same_earlier = np.all(F[:i] == F[i], 1)
        keep[i] = not dominated.any() and not same_earlier.any()
    return keep


class Progress:
    """Generations, designs evaluated, designs/s and the best so far, on stderr (tqdm);
    silent when ``quiet`` or when stderr is not a terminal."""

    def __init__(self, total, label, quiet=False):
        from ..core.output import terminal_bar

        self.t0 = time.perf_counter()
        self.bar = terminal_bar(total, label, "gen", quiet)

    def update(self, evaluations, best):
        if self.bar is None:
            return
        rate = evaluations / max(time.perf_counter() - self.t0, 1e-9)
        self.bar.set_postfix_str(f"{evaluations} designs, {rate:.3g}/s, best {best:.5g}")
        self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _closest(best, G):
    """The largest margin per constraint so far, with the margins ``G`` (B, n_con) of a batch."""
    G = np.asarray(G, float)
    if G.shape[-1] == 0 or G.size == 0:
        return best
    top = np.fmax.reduce(G.reshape(-1, G.shape[-1]), axis=0)          # NaN (a failed design) is no margin
    return top if best is None else np.fmax(best, top)


def violation(study, G) -> np.ndarray:
    """Total violation of each design's constraints, each margin of ``G`` (K, n_con) over its
    constraint's :attr:`~isoride.studies.study.Constraint.scale` (0: all met; inf: a margin
    that is not a number)."""
    G = np.asarray(G, float)
    if G.shape[-1] == 0:
        return np.zeros(G.shape[:-1])
    v = np.sum(np.maximum(-G / np.array([c.scale for c in study.constraints]), 0.0), axis=-1)
    return np.where(np.isnan(v), np.inf, v)


def _scaled(study, F, G):
    sense = np.array([o.sense for o in study.objectives])
    scale = np.array([c.scale for c in study.constraints]) if study.constraints else np.ones(0)
    return F * sense, -G / scale


def nsga2(study, pool: Pool, population, generations, seed, progress=None) -> OptimizeResult:
    """NSGA-II (pymoo) on ``study``: each generation's population is one batch."""
    try:
        from pymoo.algorithms.moo.nsga2 import NSGA2
        from pymoo.core.callback import Callback
        from pymoo.core.problem import Problem
        from pymoo.optimize import minimize
    except ImportError:
        raise MissingDependency("isoride optimize needs pymoo for several objectives, which is not "
                                "installed: pip install 'isoride[optimize]'") from None
    from pymoo.core.termination import Termination

    lo, hi = study.bounds()
    n_con = len(study.constraints)
    t0 = time.perf_counter()
    count = [0]
    closest = [None]
    history = []
    record = HypervolumeRecord(len(study.objectives))
    stall = study.optimizer.get("stall_generations")
    stopped = []

    class Layout(Problem):
        def __init__(self):
            super().__init__(n_var=study.n_var, n_obj=len(study.objectives), n_ieq_constr=n_con, xl=lo, xu=hi)

        def _evaluate(self, X, out, *args, **kwargs):
            F, G = evaluate_designs(study, pool, X)
            count[0] += len(X)
            closest[0] = _closest(closest[0], G)
            out["F"], g = _scaled(study, F, G)
            if n_con:
                out["G"] = g

    class Generations(Termination):
        """The generations, or fewer where the front's hypervolume stalls; records it each generation."""

        def _update(self, algorithm):
            opt = algorithm.opt
            record.add(opt.get("F")[opt.get("FEAS").ravel()])
            if stall and record.stalled(stall) and algorithm.n_gen < generations:
                stopped.append(record.stop_reason(stall, generations))
                return 1.0
            return algorithm.n_gen / generations

    class Report(Callback):
        def notify(self, algorithm):
            F = algorithm.opt.get("F")
            best = float(np.min(F[:, 0])) * study.objectives[0].sense if len(F) else float("nan")
            history.append({"generation": algorithm.n_gen, "evaluations": count[0], "best": best})
            if progress is not None:
                progress.update(count[0], best)

    res = minimize(Layout(), NSGA2(pop_size=population), Generations(), seed=seed,
                   callback=Report(), verbose=False, save_history=False)
    pop = res.pop
    X = pop.get("X")
    F, G = evaluate_designs(study, pool, X)     # the final population's values, in the study's units
    feasible = np.all(G >= 0, 1) if n_con else np.ones(len(X), bool)
    if feasible.any():
        X, F, G, feasible = X[feasible], F[feasible], G[feasible], feasible[feasible]
        keep = pareto_mask(F * np.array([o.sense for o in study.objectives]))
    else:                                   # none feasible: the least violating design
        keep = np.zeros(len(X), bool)
        keep[np.argmin(violation(study, G))] = True
    order = np.lexsort((F[keep] * np.array([o.sense for o in study.objectives]))[:, ::-1].T)
    return OptimizeResult(X[keep][order], F[keep][order], G[keep][order], feasible[keep][order], "nsga2",
                          count[0], time.perf_counter() - t0, history, closest=_closest(closest[0], G),
                          hypervolume=record.values, reference=record.reference(_minimised_units(study)),
                          stopped=stopped[0] if stopped else None, sets_per_design=_sets_per_design(study))


def differential_evolution(study, pool: Pool, population, generations, seed, progress=None,
                           polish_result=True) -> OptimizeResult:
    """SciPy's differential evolution with a population per call, then :func:`polish`."""
    from scipy.optimize import NonlinearConstraint
    from scipy.optimize import differential_evolution as de

    lo, hi = study.bounds()
    sense = study.objectives[0].sense
    memo = {}
    count = [0]
    closest = [None]
    history = []
    record = HypervolumeRecord(1)
    stall = study.optimizer.get("stall_generations")
    stopped = []
    t0 = time.perf_counter()

    def batch(XT):
        X = np.atleast_2d(np.asarray(XT, float).T)
        todo = [x for x in X if x.tobytes() not in memo]
        if todo:
            F, G = evaluate_designs(study, pool, np.array(todo))
            count[0] += len(todo)
            closest[0] = _closest(closest[0], G)
            for x, f, g in zip(todo, F, G):
                memo[x.tobytes()] = (f, g)
        return (np.array([memo[x.tobytes()][0][0] for x in X]) * sense,
                np.array([memo[x.tobytes()][1] for x in X]))

    def objective(XT):
        return batch(XT)[0]

    def margins(XT):
        g = batch(XT)[1] / np.array([c.scale for c in study.constraints])
        return g.T

    cons = (NonlinearConstraint(margins, 0.0, np.inf),) if study.constraints else ()

    def report(intermediate_result):
        best = float(intermediate_result.fun) * sense
        history.append({"generation": len(history) + 1, "evaluations": count[0], "best": best})
        if progress is not None:
            progress.update(count[0], best)
        x = np.asarray(intermediate_result.x, float)
        if x.tobytes() not in memo:
            batch(x[:, None])
        f, g = memo[x.tobytes()]
        record.add([sense * f[0]] if np.all(g >= 0) else [])           # the best, where it is feasible
        if stall and record.stalled(stall) and len(history) < generations:
            stopped.append(record.stop_reason(stall, generations))
            return True
        return False

    popsize = max(1, -(-population // study.n_var))      # SciPy's popsize is per variable
    seeding = {"rng": seed} if "rng" in inspect.signature(de).parameters else {"seed": seed}   # SciPy < 1.15
    r = de(objective, list(zip(lo, hi)), popsize=popsize, maxiter=generations, polish=False,
           vectorized=True, updating="deferred", constraints=cons, callback=report, tol=0, atol=0, **seeding)
    x = np.asarray(r.x, float)
    polished, notes = None, []
    if polish_result and study.smooth:
        x, polished = polish(study, x)
    elif polish_result:
        notes.append(_polish_note(study))
    F, G = evaluate_designs(study, pool, x[None])
    feasible = np.all(G >= 0, 1) if study.constraints else np.ones(1, bool)
    return OptimizeResult(x[None], F, G, feasible, "de", count[0], time.perf_counter() - t0, history, polished,
                          _closest(closest[0], G), hypervolume=record.values,
                          reference=record.reference(_minimised_units(study)),
                          stopped=stopped[0] if stopped else None, notes=notes,
                          sets_per_design=_sets_per_design(study))


def _minimised_units(study):
    return [o.quantity.unit or "1" for o in study.objectives]


def _sets_per_design(study) -> int:
    return 1 if study.robust is None else study.robust.samples


def polish(study, x0, tol=1e-9, maxiter=200, exact=True):
    """SLSQP from ``x0`` on the single objective, with exact gradients (or, with
    ``exact=False``, SciPy's finite differences), within bounds and constraints.

    Returns
    -------
    (x, record)
        The polished search point and a dict: objective before and after, iterations,
        objective and gradient evaluations, seconds.
    """
    from scipy.optimize import minimize

    lo, hi = study.bounds()
    sense = study.objectives[0].sense
    scale = np.array([c.scale for c in study.constraints])
    f0 = float(study.evaluate(x0[None]).objectives[0, 0])
    ref = abs(f0) or 1.0                                   # SLSQP works best near unit size
    calls = {"f": 0, "g": 0}
    memo = {}

    def at(x):
        key = x.tobytes()
        if key not in memo:
            memo.clear()
            memo[key] = study.gradients(x)
            calls["g"] += 1
        return memo[key]

    if exact:
        def fun(x):
            f, df, _, _ = at(x)
            return sense * f[0] / ref, sense * df[0] / ref

        cons = [{"type": "ineq", "fun": lambda x: at(x)[2] / scale, "jac": lambda x: at(x)[3] / scale[:, None]}]
    else:
        def fun(x):
            calls["f"] += 1
            return sense * float(study.evaluate(x[None]).objectives[0, 0]) / ref

        cons = [{"type": "ineq", "fun": lambda x: (calls.__setitem__("f", calls["f"] + 1)
                                                   or study.evaluate(x[None]).margins[0] / scale)}]
    t0 = time.perf_counter()
    r = minimize(fun, np.clip(x0, lo, hi), jac=exact, method="SLSQP", bounds=list(zip(lo, hi)),
                 constraints=cons if study.constraints else (), options={"ftol": tol, "maxiter": maxiter})
    x = np.clip(r.x, lo, hi)
    e = study.evaluate(x[None])
    ok = not study.constraints or np.all(e.margins >= -1e-9 * scale)
    better = sense * e.objectives[0, 0] <= sense * f0
    if ok and better and study.constraints and not np.all(e.margins >= 0):
        x, ok = _back_inside(study, np.clip(x0, lo, hi), x, sense * f0)
    if not (ok and better):                                # keep the start where SLSQP did not help
        x = np.asarray(x0, float)
    record = {"start": f0, "end": float(study.evaluate(x[None]).objectives[0, 0]), "iterations": int(r.nit),
              "function_calls": int(r.nfev if not exact else calls["g"]), "gradient_calls": int(r.njev),
              "exact_gradients": bool(exact), "seconds": time.perf_counter() - t0, "message": str(r.message),
              "accepted": bool(ok and better)}
    return x, record


def _back_inside(study, x0, x, f0, halvings=40):
    """SLSQP meets an active constraint to its own tolerance, so its point may miss it by a
    rounding's worth (1e-16 of a compliance): the point nearest ``x`` on the way back to ``x0``
    that meets every constraint and is no worse than ``f0`` (the minimised start), from one
    batch of points x0 + (1 - 2^-k)(x - x0); ``(x, True)``, or ``(x0, False)`` where none does
    (a start that misses a constraint itself keeps the polish as SLSQP left it)."""
    e0 = study.evaluate(x0[None])
    if not np.all(e0.margins >= 0):
        return x, True
    t = 1.0 - 0.5 ** np.arange(1, halvings + 1)
    X = x0 + t[::-1, None] * (x - x0)                      # nearest x first
    e = study.evaluate(X)
    sense = study.objectives[0].sense
    good = np.all(e.margins >= 0, axis=1) & (sense * e.objectives[:, 0] <= f0)
    if not good.any():
        return x0, False
    return X[int(np.argmax(good))], True


def _method(study) -> str:
    method = study.optimizer["method"]
    if method == "auto":
        method = "nsga2" if len(study.objectives) > 1 else "de"
    return method


def dominance_sort_bytes(n_obj) -> int:
    """Peak bytes per pair of designs of pymoo's NumPy dominance matrix for ``n_obj``
    objectives (see :func:`optimizer_memory`), without margin."""
    return max(25 * n_obj + 1, 16 * n_obj + 26)


def optimizer_memory(study, population=None, generations=None) -> float:
    """Bytes the optimiser holds for a population and a number of generations (default the
    study's), the evaluations aside (they run in chunks of bounded size).

    NSGA-II sorts parents and offspring (2 x population) by dominance, pairwise, and each
    design holds about 2 KiB. The widest of pymoo's sorts (its NumPy fast non-dominated sort)
    builds ``pymoo.util.dominator.Dominator.calc_domination_matrix``, which per pair of
    designs holds at most (:func:`dominance_sort_bytes`) the repeated and the tiled objectives
    (float64 each), then, while comparing, a shifted copy (float64) and the comparison (bool)
    per objective, beside the first answer (bool): 25 n_obj + 1 bytes; or, while combining,
    the objectives, both answers, the int64 +1 and -1 terms and their sum: 16 n_obj + 26
    bytes. The bound is twice that peak. pymoo's compiled sort holds 4 bytes per pair and
    moocore's (pymoo 0.6.2's default) memory grows with the population alone.
    Differential evolution keeps each design it evaluated (about 600 bytes and its numbers)
    over every generation.
    """
    o = study.optimizer
    n = o["population"] if population is None else population
    g = o["generations"] if generations is None else generations
    n_obj, n_con, n_var = len(study.objectives), len(study.constraints), study.n_var
    if _method(study) == "nsga2":
        return 2.0 * float(2 * n) ** 2 * dominance_sort_bytes(n_obj) + 3.0 * n * 2048    # twice the peak
    size = float(-(-n // n_var) * n_var)                      # SciPy's popsize is per variable
    return size * (g + 1) * (600 + 8 * (n_var + n_obj + n_con)) + size * 64 * n_var


def check_size(study) -> None:
    """Refuse a population and generations whose optimiser would need more than half this
    machine's memory (:func:`isoride.core.limits.available_memory`), before any work."""
    o = study.optimizer
    need, limit = optimizer_memory(study), available_memory() // 2
    if need <= limit:
        return
    lo, hi = 4, o["population"]                               # the largest population that fits
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if optimizer_memory(study, population=mid) <= limit else (lo, mid)
    fits = (f"lower the population (--population, or optimizer.population of {study.source}) to at most {lo}"
            if optimizer_memory(study, population=lo) <= limit else "lower the generations (--generations)")
    raise InputError(f"a population of {o['population']} over {o['generations']} generations ({_method(study)}) "
                     f"would need {need / 2**30:.3g} GiB, more than half this machine's memory "
                     f"({limit / 2**30:.3g} GiB): {fits}")


def check_feasible(study, result) -> None:
    """Raise :class:`ConfigError` naming the study's constraints that no design met, and by how
    much the closest came (in the units the study wrote them in); nothing where one did."""
    if not study.constraints or np.any(result.feasible):
        return
    closest = result.closest if result.closest is not None else np.max(result.margins, axis=0)
    missed = [j for j, m in enumerate(closest) if not m >= 0]
    head = f"none of the {result.evaluations} designs evaluated meets "
    if missed:
        head += "this constraint" if len(missed) == 1 else "these constraints"
        tail = "at best"
    else:                      # each was met by some design, never all at once
        closest = result.margins[np.argmin(violation(study, result.margins))]
        missed = [j for j, m in enumerate(closest) if not m >= 0]
        head += "every constraint at once (each alone is met)"
        tail = "by the least violating design"
    parts = []
    for j in missed:
        c = study.constraints[j]
        u, s = c.display_unit or c.quantity.unit or "1", c.display_scale
        bound = " and ".join(f"{side} {b / s:.4g} {u}" for side, b in (("min", c.lower), ("max", c.upper))
                             if np.isfinite(b))
        if c.probability is not None:
            bound += f" with probability {c.probability:g}"
        elif study.robust is not None:
            bound += " at every scattered set"
        if not np.isfinite(closest[j]):
            gap = "an amount that is not finite"
        elif c.probability is not None:
            gap = f"a probability of {-closest[j]:.3g}"
        else:
            gap = f"{-closest[j] / s:.3g} {u}"
        parts.append(f"{c.label} ({bound}) missed by {gap} {tail}")
    keys = ", ".join(f"constraints[{j}]" for j in missed)
    raise ConfigError(study.source, keys, f"{head}: " + "; ".join(parts)
                      + "; relax the constraints or widen the variables' bounds (nothing was written)")


def optimize(study, pool: Pool | None = None, quiet=False) -> OptimizeResult:
    """Run the study's optimiser: NSGA-II for several objectives (or ``method = "nsga2"``),
    differential evolution and a gradient polish for one.

    Raises
    ------
    InputError
        Before any design is evaluated, where the optimiser would not fit (:func:`check_size`).
    """
    o = study.optimizer
    method = _method(study)
    check_size(study)
    own = pool is None
    pool = pool or Pool(chunk=o["chunk"])
    progress = Progress(o["generations"], f"{method} {study.name}", quiet)
    try:
        if own:
            pool.__enter__()
        if method == "nsga2":
            return nsga2(study, pool, o["population"], o["generations"], o["seed"], progress)
        return differential_evolution(study, pool, o["population"], o["generations"], o["seed"], progress,
                                      polish_result=o["polish"])
    finally:
        progress.close()
        if own:
            pool.__exit__(None, None, None)
