"""Optimisers for layout studies: NSGA-II (pymoo) for several objectives; differential
evolution (SciPy, a population per call) then a gradient polish (SLSQP with exact gradients)
for one. Each generation's population is evaluated as one batch through a
:class:`~isoride.studies.distributed.Pool`. Seeded: a seed and a chunk size give the same
designs whatever the number of workers.
"""
from __future__ import annotations

import inspect
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import MissingDependency
from .distributed import Pool

__all__ = ["OptimizeResult", "optimize", "nsga2", "differential_evolution", "polish", "pareto_mask",
           "Progress"]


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
        self.bar = None
        self.t0 = time.perf_counter()
        if quiet or not sys.stderr.isatty():
            return
        try:
            from tqdm import tqdm
        except ImportError:
            return
        self.bar = tqdm(total=total, desc=label, unit="gen", file=sys.stderr, leave=False)

    def update(self, evaluations, best):
        if self.bar is None:
            return
        rate = evaluations / max(time.perf_counter() - self.t0, 1e-9)
        self.bar.set_postfix_str(f"{evaluations} designs, {rate:.3g}/s, best {best:.5g}")
        self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()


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
    lo, hi = study.bounds()
    n_con = len(study.constraints)
    t0 = time.perf_counter()
    count = [0]
    history = []

    class Layout(Problem):
        def __init__(self):
            super().__init__(n_var=study.n_var, n_obj=len(study.objectives), n_ieq_constr=n_con, xl=lo, xu=hi)

        def _evaluate(self, X, out, *args, **kwargs):
            F, G = pool.evaluate(study, X)
            count[0] += len(X)
            out["F"], g = _scaled(study, F, G)
            if n_con:
                out["G"] = g

    class Report(Callback):
        def notify(self, algorithm):
            F = algorithm.opt.get("F")
            best = float(np.min(F[:, 0])) * study.objectives[0].sense if len(F) else float("nan")
            history.append({"generation": algorithm.n_gen, "evaluations": count[0], "best": best})
            if progress is not None:
                progress.update(count[0], best)

    res = minimize(Layout(), NSGA2(pop_size=population), ("n_gen", generations), seed=seed,
                   callback=Report(), verbose=False, save_history=False)
    pop = res.pop
    X = pop.get("X")
    F, G = pool.evaluate(study, X)        # the final population's values, in the study's units
    feasible = np.all(G >= 0, 1) if n_con else np.ones(len(X), bool)
    if feasible.any():
        X, F, G, feasible = X[feasible], F[feasible], G[feasible], feasible[feasible]
        keep = pareto_mask(F * np.array([o.sense for o in study.objectives]))
    else:                                   # none feasible: the least violating design
        keep = np.zeros(len(X), bool)
        keep[np.argmax(np.min(G / np.array([c.scale for c in study.constraints]), 1))] = True
    order = np.lexsort((F[keep] * np.array([o.sense for o in study.objectives]))[:, ::-1].T)
    return OptimizeResult(X[keep][order], F[keep][order], G[keep][order], feasible[keep][order], "nsga2",
                          count[0], time.perf_counter() - t0, history)


def differential_evolution(study, pool: Pool, population, generations, seed, progress=None,
                           polish_result=True) -> OptimizeResult:
    """SciPy's differential evolution with a population per call, then :func:`polish`."""
    from scipy.optimize import NonlinearConstraint
    from scipy.optimize import differential_evolution as de

    lo, hi = study.bounds()
    sense = study.objectives[0].sense
    memo = {}
    count = [0]
    history = []
    t0 = time.perf_counter()

    def batch(XT):
        X = np.atleast_2d(np.asarray(XT, float).T)
        todo = [x for x in X if x.tobytes() not in memo]
        if todo:
            F, G = pool.evaluate(study, np.array(todo))
            count[0] += len(todo)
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

    popsize = max(1, -(-population // study.n_var))      # SciPy's popsize is per variable
    seeding = {"rng": seed} if "rng" in inspect.signature(de).parameters else {"seed": seed}   # SciPy < 1.15
    r = de(objective, list(zip(lo, hi)), popsize=popsize, maxiter=generations, polish=False,
           vectorized=True, updating="deferred", constraints=cons, callback=report, tol=0, atol=0, **seeding)
    x = np.asarray(r.x, float)
    record = None
    if polish_result and study.smooth:
        x, record = polish(study, x)
    F, G = pool.evaluate(study, x[None])
    feasible = np.all(G >= 0, 1) if study.constraints else np.ones(1, bool)
    return OptimizeResult(x[None], F, G, feasible, "de", count[0], time.perf_counter() - t0, history, record)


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
    if not (ok and better):                                # keep the start where SLSQP did not help
        x = np.asarray(x0, float)
    record = {"start": f0, "end": float(study.evaluate(x[None]).objectives[0, 0]), "iterations": int(r.nit),
              "function_calls": int(r.nfev if not exact else calls["g"]), "gradient_calls": int(r.njev),
              "exact_gradients": bool(exact), "seconds": time.perf_counter() - t0, "message": str(r.message),
              "accepted": bool(ok and better)}
    return x, record


def optimize(study, pool: Pool | None = None, quiet=False) -> OptimizeResult:
    """Run the study's optimiser: NSGA-II for several objectives (or ``method = "nsga2"``),
    differential evolution and a gradient polish for one."""
    o = study.optimizer
    method = o["method"]
    if method == "auto":
        method = "nsga2" if len(study.objectives) > 1 else "de"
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
