"""What a layout study leaves in its output folder: the Pareto set as CSV and JSON, the chosen
designs as configs (written from the baseline with tomlkit, comments kept, changed values
marked) and, where matplotlib is installed, an HTML page with the Pareto front and the
hypervolume per generation.

Every value is shown in the unit the study wrote it in (a variable's bounds, a constraint's
``max`` or ``min``; else the config's unit of the parameter, or the quantity's SI unit; a
probability constraint's margin is a probability, unit 1), and every CSV column and JSON
object states it. A robust study's objectives are its statistics (mean + k sigma) and its
margins the worst over the scattered sets, or the probability met less the one asked for.
"""
from __future__ import annotations

import base64
import io
import re

import numpy as np

from ..core.configwrite import apply_values, config_unit
from ..core.output import csv_text, dumps
from ..core.units import column

__all__ = ["KIND", "chosen_designs", "pareto_files", "run_summary", "run_notes", "objective_labels"]

KIND = "isoride optimize"


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:40] or "design"


def chosen_designs(study, result) -> dict:
    """{file stem: row of the result}: the best design for each objective and, for several
    objectives, the balanced one (nearest the ideal point with each objective scaled to the
    front's range). Only feasible designs are chosen: none where no design meets the constraints."""
    rows = np.flatnonzero(np.asarray(result.feasible, bool))
    F = result.objectives[rows] * np.array([o.sense for o in study.objectives])
    out = {}
    if rows.size == 0:
        return out
    kinds = [o.quantity.kind for o in study.objectives]
    for k, o in enumerate(study.objectives):       # by its kind; by its label where two share a kind
        name = o.quantity.kind if kinds.count(o.quantity.kind) == 1 else o.quantity.label
        out.setdefault(f"best-{_slug(name if len(study.objectives) > 1 else 'design')}", int(rows[np.argmin(F[:, k])]))
    if len(study.objectives) > 1 and len(F) > 1:
        span = np.ptp(F, 0)
        Z = (F - F.min(0)) / np.where(span > 0, span, 1.0)
        out["best-balanced"] = int(rows[np.argmin(np.linalg.norm(Z, axis=1))])
    return out


def run_summary(result, run: dict) -> str:
    """"80 designs in 1.7 s (47.1/s) on WHERE": the one statement of a run's pace, from ``run``'s
    ``seconds`` (measured once, by the caller) and ``where``; a robust run's adds its parameter
    sets ("80 designs of 32 scattered sets each (2560 sets) in ...")."""
    seconds = run.get("seconds", result.seconds)
    rate = result.evaluations / max(seconds, 1e-9)
    where = f" on {run['where']}" if run.get("where") else ""
    n = getattr(result, "sets_per_design", 1)
    sets = (f" of {n} scattered sets each ({result.evaluations * n} sets)" if n > 1 else "")
    return f"{result.evaluations} designs{sets} in {seconds:.1f} s ({rate:.3g}/s){where}"


def run_notes(study, result) -> list:
    """Sentences on how the run went beyond its pace: the robust statistics, an early stop,
    what was left out."""
    out = []
    r = study.robust
    if r is not None:
        stats = sorted({r.statistic(o.sense) for o in study.objectives})
        text = (f"robust: each design over the same {r.samples} scattered parameter sets ({r.method}, seed "
                f"{r.seed}, {len(r.parameters)} parameters scattered); objectives: "
                + (f"{stats[0]} of each quantity over them" if len(stats) == 1 else
                   ", ".join(f"{r.statistic(o.sense)} of {o.label}" for o in study.objectives)))
        every = [c.label for c in study.constraints if c.probability is None]
        some = [f"{c.label} with probability {c.probability:g}" for c in study.constraints if c.probability is not None]
        if every:
            some.insert(0, f"{', '.join(every)} in every set")
        out.append(text + (f"; constraints met: {'; '.join(some)}" if some else ""))
    if result.stopped:
        out.append(result.stopped)
    return out + list(getattr(result, "notes", []))


def _display(v, value):
    return float(value) / v.display_scale


def _variables_table(study):
    return [{"name": v.name, "parameters": list(v.parameters), "unit": v.display_unit,
             "lower": _display(v, v.lower), "upper": _display(v, v.upper), "baseline": _display(v, v.start),
             "search": "log" if v.log else "linear",
             "units": dict.fromkeys(("lower", "upper", "baseline"), v.display_unit)} for v in study.variables]


# Units of the catalogue's numeric options as pareto.json records them (SI); grid points,
# mode numbers and engine orders are counts.
OPTION_UNITS = {"speed": "m/s", "rpm": "rev/min", "band": "Hz"}


def _option_units(q) -> dict:
    return {k: OPTION_UNITS[k] for k in q.options if k in OPTION_UNITS}


def _margins(study, G) -> np.ndarray:
    """Constraint margins (..., n_con) in each constraint's margin unit."""
    return np.asarray(G, float) / np.array([c.margin_scale for c in study.constraints], float)


def objective_labels(study) -> list:
    """Each objective's label as the outputs head it: a robust study's with its statistic
    ("mean + 3 sigma of seat a_v ...")."""
    if study.robust is None:
        return [o.label for o in study.objectives]
    return [f"{study.robust.statistic(o.sense)} of {o.label}" for o in study.objectives]


def _margin_kind(study, c) -> str:
    if c.probability is not None:
        return "probability margin"
    return "margin" if study.robust is None else "worst margin"


def _robust_record(study):
    r = study.robust
    if r is None:
        return None
    return {"samples": r.samples, "k": r.k, "method": r.method, "seed": r.seed, "parameters": list(r.parameters),
            "objectives": [r.statistic(o.sense) for o in study.objectives],
            "constraints": ["probability" if c.probability is not None else "worst" for c in study.constraints],
            "units": {"samples": "1", "k": "1"}}


def pareto_files(study, result, config_text: str, baseline, run: dict, html: bool = True, out=None) -> dict:
    """{file name: text or bytes} for the output folder.

    Parameters
    ----------
    study : Study
    result : OptimizeResult
    config_text : str
        The baseline config file's text (the chosen designs are written into copies of it).
    baseline : Evaluation
        The baseline design's objectives and margins.
    run : dict
        How the run went (seed, where it ran, its wall time ``seconds`` ...), recorded in
        pareto.json and stated on the page as :func:`run_summary` states it.
    """
    V = study.values(result.X)
    var_units = [v.display_unit for v in study.variables]
    obj_units = [o.quantity.unit or "1" for o in study.objectives]
    bound_units = [c.display_unit or c.quantity.unit or "1" for c in study.constraints]
    con_units = [c.margin_unit for c in study.constraints]
    G = _margins(study, result.margins)
    header = ["design", *map(column, [v.name for v in study.variables], var_units),
              *map(column, objective_labels(study), obj_units),
              *map(column, [f"{_margin_kind(study, c)}: {c.label}" for c in study.constraints], con_units)]
    rows = [[k + 1, *(_display(v, x) for v, x in zip(study.variables, V[k])), *result.objectives[k], *G[k]]
            for k in range(len(V))]
    files = {"pareto.csv": csv_text(header, rows)}
    chosen = chosen_designs(study, result)
    o_labels, c_labels = [o.label for o in study.objectives], [c.label for c in study.constraints]
    designs = [{"design": k + 1,
                "variables": {v.name: _display(v, x) for v, x in zip(study.variables, V[k])},
                "objectives": dict(zip(o_labels, result.objectives[k])),
                "margins": dict(zip(c_labels, G[k])),
                "feasible": bool(result.feasible[k])} for k in range(len(V))]
    seconds = run.get("seconds", result.seconds)
    record = dict(zip(("variables", "objectives", "margins"),
                      (dict(zip([v.name for v in study.variables], var_units)), dict(zip(o_labels, obj_units)),
                       dict(zip(c_labels, con_units)))))
    files["pareto.json"] = dumps({
        "study": study.name, "source": study.source, "model": study.model.name,
        "method": result.method, "evaluations": result.evaluations, **run, "seconds": seconds,
        "designs_per_second": result.evaluations / max(seconds, 1e-9),
        "variables": _variables_table(study),
        "objectives": [{"label": o.label, "quantity": o.quantity.kind, "unit": u,
                        "sense": "min" if o.sense > 0 else "max", "options": o.quantity.options,
                        **({"statistic": study.robust.statistic(o.sense)} if study.robust else {}),
                        "units": {"options": _option_units(o.quantity)}}
                       for o, u in zip(study.objectives, obj_units)],
        "constraints": [{"label": c.label, "quantity": c.quantity.kind, "unit": u,
                         "min": c.lower / c.display_scale, "max": c.upper / c.display_scale,
                         "options": c.quantity.options, "margin_unit": mu,
                         **({"probability": c.probability} if c.probability is not None else {}),
                         "units": {"min": u, "max": u, "probability": "1", "options": _option_units(c.quantity)}}
                        for c, u, mu in zip(study.constraints, bound_units, con_units)],
        "robust": _robust_record(study),
        "baseline": {"objectives": baseline.objectives[0], "margins": _margins(study, baseline.margins)[0]},
        "designs": designs, "chosen": {f"{stem}.toml": k + 1 for stem, k in chosen.items()},
        "history": result.history, "polish": result.polish,
        "hypervolume": result.hypervolume, "hypervolume_reference": result.reference,
        "stopped": result.stopped, "notes": run_notes(study, result),
        "units": {"seconds": "s", "designs_per_second": "1/s", "stall_generations": "1",
                  "baseline": {"objectives": obj_units, "margins": con_units},
                  "designs": record, "history": {"best": obj_units[0]}, "hypervolume": "1",
                  "polish": {"start": obj_units[0], "end": obj_units[0], "seconds": "s"}}})
    top = study.model.topology
    params = {p.name: p for p in study.model.parameters}
    for stem, k in chosen.items():
        values, notes = {}, {}
        for v, x in zip(study.variables, V[k]):
            for n in v.parameters:
                values[n] = float(x)
                shown, scale = config_unit(study.model.config.raw, params[n])
                notes[n] = f"was {v.start / scale:.6g} {shown}"
        files[f"{stem}.toml"] = apply_values(config_text, top, values, notes,
                                             source=f"[optimized] {study.name}, design {k + 1} (isoride optimize)",
                                             config_path=study.model.config.source, to_folder=out)
    if html:
        from ..model import study_sets

        with study_sets():                      # the study's own designs, drawn as they came
            page = _html(study, result, baseline, chosen, run_summary(result, {**run, "seconds": seconds}),
                         run_notes(study, result))
        if page is not None:
            files["index.html"] = page
    return files


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _engine_figure(plt, model, base, chosen, P):
    """Force on the frame versus rpm per engine order, baseline against the chosen designs."""
    from ..core.errors import ConfigError

    try:
        spec = model.engine
    except ConfigError:
        return None
    rpm = np.linspace(spec.idle_rpm, spec.redline_rpm, 200)
    r0 = model.engine_response(rpm, outputs=["frame_fx", "frame_fy"], params=base)
    fig, axes = plt.subplots(1, len(r0.orders), figsize=(5.2 * len(r0.orders), 3.8), squeeze=False)
    runs = [("baseline", r0)] + [(stem, model.engine_response(rpm, outputs=["frame_fx", "frame_fy"], params=p))
                                 for (stem, _), p in zip(chosen.items(), P)]
    for k, (ax, order) in enumerate(zip(axes[0], r0.orders)):
        for label, r in runs:
            ax.plot(rpm, r.frame_force[:, k], "k-" if label == "baseline" else "-", lw=1.4, label=label)
        ax.set_xlabel("engine speed [rpm]")
        ax.set_ylabel("peak force on the frame [N]")
        ax.set_title(f"engine order {order:g}")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    return _png(fig)


def _hypervolume_figure(plt, result):
    """The feasible front's hypervolume per generation, or None where none was recorded."""
    hv = [(g + 1, v) for g, v in enumerate(result.hypervolume) if v is not None]
    if not hv:
        return None
    fig, ax = plt.subplots(figsize=(5.2, 3.4))
    ax.plot(*zip(*hv), "o-", ms=3)
    ax.set_xlabel("generation")
    ax.set_ylabel("hypervolume (scaled objectives)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return _png(fig)


def _html(study, result, baseline, chosen, summary, notes=()):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    from jinja2 import Environment, PackageLoader, StrictUndefined

    m = len(study.objectives)
    labels = objective_labels(study)
    pairs = [(i, j) for i in range(m) for j in range(i + 1, m)] or [(0, None)]
    fig, axes = plt.subplots(1, len(pairs), figsize=(5.2 * len(pairs), 4.2), squeeze=False)
    for ax, (i, j) in zip(axes[0], pairs):
        oi = study.objectives[i]
        if j is None:
            ax.bar(["baseline", "optimised"], [baseline.objectives[0, i], result.objectives[0, i]])
            ax.set_ylabel(f"{labels[i]} [{oi.quantity.unit}]")
            continue
        oj = study.objectives[j]
        ax.plot(result.objectives[:, i], result.objectives[:, j], "o", ms=4, label="Pareto set")
        ax.plot(baseline.objectives[0, i], baseline.objectives[0, j], "k*", ms=12, label="baseline")
        for stem, k in chosen.items():
            ax.annotate(stem, (result.objectives[k, i], result.objectives[k, j]), fontsize=7,
                        xytext=(4, 4), textcoords="offset points")
        ax.set_xlabel(f"{labels[i]} [{oi.quantity.unit}]")
        ax.set_ylabel(f"{labels[j]} [{oj.quantity.unit}]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    fig.tight_layout()
    front = _png(fig)
    V = study.values(result.X)
    model = study.model
    P = study.params(result.X[list(chosen.values())]) if chosen else np.zeros((0, len(model.parameter_names)))
    base = model.parameter_vector()
    modes = {"baseline": model.modal(params=base).undamped_hz}
    for (stem, _), p in zip(chosen.items(), P):
        modes[stem] = model.modal(params=p).undamped_hz
    engine = _engine_figure(plt, model, base, chosen, P)
    hypervolume = _hypervolume_figure(plt, result)
    designs = [{"file": f"{stem}.toml", "design": k + 1,
                "variables": [f"{_display(v, x):.4g}" for v, x in zip(study.variables, V[k])],
                "objectives": [f"{x:.4g}" for x in result.objectives[k]]} for stem, k in chosen.items()]
    env = Environment(loader=PackageLoader("isoride.studies", "templates"), undefined=StrictUndefined,
                      autoescape=True, trim_blocks=True, lstrip_blocks=True)
    return env.get_template("index.html.jinja").render(
        study=study, front=front, engine=engine, modes=[(k, [f"{x:.3g}" for x in v]) for k, v in modes.items()],
        n_modes=len(model.dofs), designs=designs,
        baseline_variables=[f"{_display(v, v.start):.4g}" for v in study.variables],
        baseline_objectives=[f"{x:.4g}" for x in baseline.objectives[0]], count=len(V), result=result,
        summary=summary, notes=list(notes), hypervolume=hypervolume, objective_labels=objective_labels(study))
