"""`isoride calibrate`: fit free parameters so that the model's modes match targets.

Residuals are relative errors of each target quantity (undamped and damped frequency,
damping ratio) of the isolated model and of its rigid-mount twin, each target tied to a mode
by MAC (see :mod:`isoride.targets`). ``scipy.optimize.least_squares`` with bounds runs from
the config's values and from seeded random starts, within each parameter's identification
bounds from the spec (:mod:`isoride.core.spec`); positive kinds are fitted in log space. Whether the targets determine a parameter is read off the Jacobian at the solution.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..core.spec import check_parameter_sets
from ..analysis.modal import modal
from ..kernels.system import LinearSystem
from .targets import QUANTITIES, TargetSet, match

__all__ = ["calibrate", "CalibrationResult", "search_bounds", "TARGET_PRECISION"]

TARGET_PRECISION = 0.01     # relative precision assumed for the targets (1 %)
IDENTIFIED_SE = 0.10        # a parameter is identified if its standard error is below 10 %
IDENTIFIED_SE_RAD = 0.02    # ... or, for an angle, below 0.02 rad


@dataclass(frozen=True)
class CalibrationResult:
    values: dict             # every parameter, SI, fitted ones replaced
    parameters: list         # per free parameter: name, unit, initial, fitted, std_error, identified
    targets: list            # per target quantity: key, twin, description, quantity, target, fitted, rel_error, mode, fit, note
    cost: float
    starts: int
    best_start: int
    singular_values: list
    targets_title: str = ""  # the target set's title, for the comments of written configs
    config: str = ""         # the calibrated model's config file (``model.config.source``)

    def _fitted(self) -> dict:
        """{kernel name: (fitted value SI, comment detail)}, every member of a tied group."""
        out = {}
        for p in self.parameters:
            se = p["std_error"]
            note = ((f"std. error {se:.1%}" if p["log_space"] else f"std. error {np.degrees(se):.2g} deg")
                    if np.isfinite(se) else "not determined")
            note += (f", tied {p['name']}" if "=" in p["name"] else "")
            note += ("" if p["identified"] else ", weakly determined: a guess")
            for n in p["name"].split("="):
                out[n] = (self.values[n], note)
        return out

    def config_text(self, config=None, to_folder=None) -> str:
        """The text of ``config`` with the fitted values written in.

        Each fitted parameter the config's topology has is written in the unit the config uses
        for it, commented ``[fitted] to <targets> (isoride calibrate): std. error ...``; the
        layout and every other comment stay (:func:`isoride.core.configwrite.apply_values`).

        Parameters
        ----------
        config : str or Path, optional
            A config file or a shipped model's name (e.g. the rigid-mount twin); default the
            calibrated model's own file.
        to_folder : str or Path, optional
            Where the text is to be written, if not beside ``config``: its relative paths (a base
            it extends, a profile's or a mount table's file) are rewritten to hold from there.
        """
        from ..core.config import load_config, resolve_model_path
        from ..core.configwrite import apply_values

        if config is None:
            if not self.config or self.config.startswith("<"):
                raise InputError("the calibrated model was not read from a file: give the config to write into")
            config = self.config
        path = resolve_model_path(config)
        topology = load_config(path).topology
        fitted = {n: v for n, v in self._fitted().items() if n in topology.parameter_names}
        return apply_values(path.read_text(encoding="utf-8"), topology, {n: v for n, (v, _) in fitted.items()},
                            {n: note for n, (_, note) in fitted.items()},
                            source=f"[fitted] to {self.targets_title} (isoride calibrate)", config_path=path,
                            to_folder=to_folder)

    def write_config(self, out, config=None, rigid_twin=None) -> list:
        """Write :meth:`config_text` of ``config`` to ``out``; with ``rigid_twin`` (a rigid-mount
        config file), rewrite that file with the values it shares too. Every text is rendered
        before any file is written, each file atomically: nothing is written half.

        ``out`` may be ``config`` itself (a refit in place). Returns the files written.
        """
        from pathlib import Path

        from ..core.output import write_text_atomic

        texts = [(Path(out), self.config_text(config, to_folder=Path(out).parent))]
        if rigid_twin is not None:
            texts.append((Path(rigid_twin), self.config_text(rigid_twin, to_folder=Path(rigid_twin).parent)))
        for dest, text in texts:
            write_text_atomic(dest, text)
        return [dest for dest, _ in texts]

    def to_dict(self) -> dict:
        """Every record with the units of its numbers; ``std_error`` is relative (1) for a
        parameter fitted in log space, else absolute in its unit (both given beside it)."""
        parameters = []
        for p in self.parameters:
            u = p["unit"]
            parameters.append({**p, **_standard_errors(p),
                               "units": {"initial": u, "fitted": u, "std_error": "1" if p["log_space"] else u,
                                         "std_error_relative": "1", "std_error_absolute": u}})
        targets = [{**t, "units": {"target": _QUANTITY_UNITS[t["quantity"]], "fitted": _QUANTITY_UNITS[t["quantity"]],
                                   "rel_error": "1"}} for t in self.targets]
        return {"parameters": parameters, "targets": targets, "cost": self.cost,
                "starts": self.starts, "best_start": self.best_start,
                "singular_values": self.singular_values, "units": {"cost": "1", "singular_values": "1"}}

    def table(self) -> str:
        lines = [f"{'target':<16} {'quantity':<14} {'target':>10} {'fitted':>10} {'rel err':>9}  description"]
        for t in self.targets:
            fitted = "-" if t["fitted"] is None else f"{t['fitted']:.4g}"
            err = "-" if t["rel_error"] is None else f"{t['rel_error']:+.2%}"
            flag = "" if t["fit"] else "  [not fitted]"
            lines.append(f"{t['key']:<16} {t['quantity']:<14} {t['target']:>10.4g} {fitted:>10} {err:>9}  "
                         f"{t['description']}{flag}")
        lines += ["", f"{'parameter':<12} {'unit':<7} {'initial':>11} {'fitted':>11} {'std error':>12}  determined"]
        for p in self.parameters:
            s = _standard_errors(p)
            if not np.isfinite(p["std_error"]):
                se = "inf"
            elif p["log_space"]:
                se = f"{s['std_error_relative']:.2%}"
            else:
                se = f"{s['std_error_absolute']:.3g} {p['unit']}"
            lines.append(f"{p['name']:<12} {p['unit']:<7} {p['initial']:>11.5g} {p['fitted']:>11.5g} {se:>12}  "
                         + ("yes" if p["identified"] else "no (a guess: the targets barely constrain it)"))
        lines.append(f"\nbest of {self.starts} starts: #{self.best_start}, cost {self.cost:.3e}")
        return "\n".join(lines)


_QUANTITY_UNITS = {"undamped_hz": "Hz", "damped_hz": "Hz", "damping_ratio": "1"}


def _standard_errors(p) -> dict:
    """A free parameter's standard error relative (1) and absolute (its unit): fitted in log
    space it is relative (of the logarithm), else absolute; the other follows to first order."""
    se, value = p["std_error"], abs(p["fitted"])
    if p["log_space"]:
        return {"std_error_relative": se, "std_error_absolute": se * value}
    return {"std_error_relative": se / value if value > 0 else float("inf"), "std_error_absolute": se}


def parse_free(items):
    """Free parameters: each item a name, or names tied to one value ("iso1_cx=iso2_cx"); a
    string is such items separated by commas ("c_f,c_r,iso1_cx=iso2_cx"), as on the command line."""
    if isinstance(items, str):
        items = [item for item in items.split(",") if item.strip()]
    if not isinstance(items, (list, tuple)) or not all(isinstance(item, str) for item in items):
        raise InputError(f"free parameters: expected parameter names (a list, or a string separated by commas), "
                         f"got {items!r}")
    groups = []
    for item in items:
        groups.append(tuple(n.strip() for n in item.split("=") if n.strip()))
    return groups


def search_bounds(parameters, groups):
    """Identification bounds (SI) and log-space flags of the free parameter groups.

    Parameters
    ----------
    parameters : sequence of Parameter
        The model's spec entries (``model.parameters``).
    groups : sequence of tuple of str
        Free parameters, names tied to one value grouped (see :func:`parse_free`).

    Returns
    -------
    lo, hi : ndarray
        Bounds per group: the intersection of its members' identification bounds.
    log : ndarray of bool
        Whether a group is searched in log space (positive kinds).
    """
    by = {p.name: p for p in parameters}
    lo, hi, log = [], [], []
    for g in groups:
        pars = [by[n] for n in g]
        if len({p.kind.name for p in pars}) != 1:
            raise InputError(f"free parameters: tied parameters {'='.join(g)} are of different kinds "
                             f"({', '.join(sorted({p.kind.name for p in pars}))})")
        lo.append(max(p.id_bounds[0] for p in pars))
        hi.append(min(p.id_bounds[1] for p in pars))
        log.append(pars[0].log and lo[-1] > 0)
    return np.array(lo, float), np.array(hi, float), np.array(log, bool)


class _Problem:
    def __init__(self, model, targets: TargetSet, free):
        names = model.parameter_names
        groups = parse_free(free)
        flat = [n for g in groups for n in g]
        unknown = [f for f in flat if f not in names]
        if unknown:
            raise InputError(f"free parameters: unknown {', '.join(unknown)}; this model has "
                             f"{', '.join(names)}")
        if not groups or any(not g for g in groups):
            raise InputError("free parameters: none named; give kernel parameter names, comma-separated "
                             "(a=b ties two), e.g. c_f,c_r,iso1_cx=iso2_cx")
        if len(set(flat)) != len(flat):
            twice = sorted({n for n in flat if flat.count(n) > 1})
            raise InputError(f"free parameters: {', '.join(twice)} named more than once; name each parameter once")
        from ..analysis.mounts import unused_parameters

        idle = {n: why for n, why in unused_parameters(model).items() if n in flat}
        if idle:
            name, why = next(iter(idle.items()))
            raise InputError(f"free parameters: {name} moves nothing: {why}")
        units = {p.name: p.unit for p in model.parameters}
        lo, hi, self.log = search_bounds(model.parameters, groups)
        self.model, self.free = model, ["=".join(g) for g in groups]
        self.units = [units[g[0]] for g in groups]
        self.base = check_parameter_sets(model.parameters, model.parameter_vector(), label=str(model.name))
        self.groups = [[names.index(n) for n in g] for g in groups]
        # A tied group starts from the mean of its members.
        self.start = np.array([np.mean(self.base[g]) for g in self.groups])
        self.iso_targets = [t for t in targets.for_twin("isolated")]
        self.rigid_targets = [t for t in targets.for_twin("rigid")]
        self.rigid = model.rigid() if self.rigid_targets else None
        if self.rigid_targets and not model.topology.isolated:
            raise InputError("rigid_mode targets need an isolated model (its rigid twin is derived from it)")
        if self.rigid is not None:
            self.rigid_index = [names.index(n) for n in self.rigid.parameter_names]
        self.lo, self.hi = self.to_x(lo), self.to_x(hi)

    def to_x(self, v):
        return np.where(self.log, np.log(np.abs(v) + (v == 0)), v)

    def from_x(self, x):
        return np.where(self.log, np.exp(x), x)

    def vector(self, x):
        p = self.base.copy()
        for g, v in zip(self.groups, self.from_x(x)):
            p[g] = v
        return p

    def _modes(self, model, p):
        M = model.kernel.matrices_numpy(model.kernel_params(p))
        sys = LinearSystem(*M, dofs=model.dofs, wheelbase=1.0, dof_descriptions=model.dof_descriptions,
                           mounts=model.mount_axes(p))
        return modal(sys)

    def evaluate(self, x, strict=False):
        """[(target, quantity, fitted value, mode index)] for every target quantity."""
        p = self.vector(x)
        out = []
        for model, targets, pv in ((self.model, self.iso_targets, p),
                                   (self.rigid, self.rigid_targets, p[self.rigid_index] if self.rigid else None)):
            if not targets:
                continue
            for t, k, got in match(targets, self._modes(model, pv), model.dofs, strict=strict,
                                     mechanism=model.topology.mechanism):
                out += [(t, q, got[q], k) for q in QUANTITIES if q in t.values]
        return out

    def residuals(self, x):
        return np.array([fitted / t.values[q] - 1.0 for t, q, fitted, _ in self.evaluate(x) if t.fit])


def calibrate(model, targets: TargetSet, free, starts: int = 8, seed: int = 0) -> CalibrationResult:
    """Fit ``free`` parameters (kernel names) of ``model`` to ``targets``; the result's
    :meth:`~CalibrationResult.write_config` writes the fitted values into a config file."""
    from scipy.optimize import least_squares

    if starts < 1:
        raise InputError("--starts must be at least 1")
    prob = _Problem(model, targets, free)
    try:
        prob.evaluate(prob.to_x(prob.start), strict=True)   # every target must match a mode
    except ValueError as exc:
        raise InputError(f"{targets.source}: {exc}") from None
    x_init = np.clip(prob.to_x(prob.start), prob.lo, prob.hi)
    rng = np.random.default_rng(seed)
    inits = [x_init] + [rng.uniform(prob.lo, prob.hi) for _ in range(starts - 1)]
    best, best_k = None, 0
    for k, x0 in enumerate(inits):
        res = least_squares(prob.residuals, x0, bounds=(prob.lo, prob.hi), method="trf",
                            x_scale=1.0, max_nfev=150 * (len(x0) + 1))
        if best is None or res.cost < best.cost - 1e-15:
            best, best_k = res, k
    x = best.x
    J = best.jac
    sv = np.linalg.svd(J, compute_uv=False)
    cov = TARGET_PRECISION**2 * np.linalg.pinv(J.T @ J, rcond=1e-12)
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    null = sv.size and sv.min() < 1e-9 * sv.max()
    fitted = prob.from_x(x)
    params = []
    for i, name in enumerate(prob.free):
        limit = IDENTIFIED_SE if prob.log[i] else IDENTIFIED_SE_RAD
        # A parameter the residuals do not depend on has a zero Jacobian column.
        flat = np.linalg.norm(J[:, i]) < 1e-9 * max(np.linalg.norm(J), 1e-300)
        params.append({"name": name, "unit": prob.units[i], "initial": float(prob.start[i]),
                       "fitted": float(fitted[i]), "std_error": float("inf") if flat else float(se[i]),
                       "log_space": bool(prob.log[i]),
                       "identified": bool(not flat and se[i] < limit and not (null and se[i] == 0))})
    rows = []
    for t, q, got, k in prob.evaluate(x):
        rows.append({"key": t.key, "twin": t.twin, "description": t.description, "quantity": q,
                     "target": t.values[q], "fitted": got, "rel_error": got / t.values[q] - 1.0,
                     "mode": k + 1, "fit": t.fit, "note": t.note})
    values = dict(zip(model.parameter_names,
                      check_parameter_sets(model.parameters, prob.vector(x), label="the fitted parameters")))
    return CalibrationResult(values, params, rows, float(best.cost), len(inits), best_k, sv.tolist(),
                             targets.title, model.config.source)
