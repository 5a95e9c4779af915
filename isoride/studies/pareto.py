"""What a layout study leaves in its output folder: the Pareto set as CSV and JSON, the chosen
designs as configs (written from the baseline with tomlkit, comments kept, changed values
marked) and, where matplotlib is installed, an HTML page with the Pareto front.
"""
from __future__ import annotations

import base64
import io
import re

import numpy as np

from ..core.configwrite import apply_values
from ..core.output import csv_text, dumps

__all__ = ["KIND", "chosen_designs", "pareto_files"]

KIND = "isoride optimize"


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:40] or "design"


def chosen_designs(study, result) -> dict:
    """{file stem: row of the result}: the best design for each objective and, for several
    objectives, the balanced one (nearest the ideal point with each objective scaled to the
    front's range)."""
    F = result.objectives * np.array([o.sense for o in study.objectives])
    out = {}
    for k, o in enumerate(study.objectives):
        out.setdefault(f"best-{_slug(o.quantity.kind if len(study.objectives) > 1 else 'design')}",
                       int(np.argmin(F[:, k])))
    if len(study.objectives) > 1 and len(F) > 1:
        span = np.ptp(F, 0)
        Z = (F - F.min(0)) / np.where(span > 0, span, 1.0)
        out["best-balanced"] = int(np.argmin(np.linalg.norm(Z, axis=1)))
    return out


def _display(v, value):
    return float(value) / v.display_scale


def _variables_table(study):
    return [{"name": v.name, "parameters": list(v.parameters), "unit": v.display_unit,
             "lower": _display(v, v.lower), "upper": _display(v, v.upper), "baseline": _display(v, v.start),
             "search": "log" if v.log else "linear"} for v in study.variables]


def pareto_files(study, result, config_text: str, baseline, run: dict, html: bool = True) -> dict:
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
        How the run went (seed, where it ran, designs per second ...), recorded in pareto.json.
    """
    V = study.values(result.X)
    names = [f"{v.name} [{v.display_unit}]" for v in study.variables]
    obj = [f"{o.label} [{o.quantity.unit or '1'}]" for o in study.objectives]
    con = [f"margin: {c.label} [{c.quantity.unit or '1'}]" for c in study.constraints]
    rows = [[k + 1, *(_display(v, x) for v, x in zip(study.variables, V[k])), *result.objectives[k],
             *result.margins[k]] for k in range(len(V))]
    files = {"pareto.csv": csv_text(["design", *names, *obj, *con], rows)}
    chosen = chosen_designs(study, result)
    designs = [{"design": k + 1,
                "variables": {v.name: _display(v, x) for v, x in zip(study.variables, V[k])},
                "objectives": dict(zip([o.label for o in study.objectives], result.objectives[k])),
                "margins": dict(zip([c.label for c in study.constraints], result.margins[k])),
                "feasible": bool(result.feasible[k])} for k in range(len(V))]
    files["pareto.json"] = dumps({
        "study": study.name, "source": study.source, "model": study.model.name,
        "method": result.method, "evaluations": result.evaluations, "seconds": result.seconds, **run,
        "variables": _variables_table(study),
        "objectives": [{"label": o.label, "quantity": o.quantity.kind, "unit": o.quantity.unit,
                        "sense": "min" if o.sense > 0 else "max", "options": o.quantity.options}
                       for o in study.objectives],
        "constraints": [{"label": c.label, "quantity": c.quantity.kind, "unit": c.quantity.unit,
                         "min": c.lower, "max": c.upper, "options": c.quantity.options} for c in study.constraints],
        "baseline": {"objectives": baseline.objectives[0], "margins": baseline.margins[0]},
        "designs": designs, "chosen": {f"{stem}.toml": k + 1 for stem, k in chosen.items()},
        "history": result.history, "polish": result.polish})
    top = study.model.topology
    for stem, k in chosen.items():
        values, notes = {}, {}
        for v, x in zip(study.variables, V[k]):
            for n in v.parameters:
                values[n] = float(x)
                notes[n] = f"was {_display(v, v.start):.6g} {v.display_unit}"
        files[f"{stem}.toml"] = apply_values(config_text, top, values, notes,
                                             source=f"[optimized] {study.name}, design {k + 1} (isoride optimize)")
    if html:
        page = _html(study, result, baseline, chosen)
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


def _html(study, result, baseline, chosen):
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    from jinja2 import Environment, PackageLoader, StrictUndefined

    m = len(study.objectives)
    pairs = [(i, j) for i in range(m) for j in range(i + 1, m)] or [(0, None)]
    fig, axes = plt.subplots(1, len(pairs), figsize=(5.2 * len(pairs), 4.2), squeeze=False)
    for ax, (i, j) in zip(axes[0], pairs):
        oi = study.objectives[i]
        if j is None:
            ax.bar(["baseline", "optimised"], [baseline.objectives[0, i], result.objectives[0, i]])
            ax.set_ylabel(f"{oi.label} [{oi.quantity.unit}]")
            continue
        oj = study.objectives[j]
        ax.plot(result.objectives[:, i], result.objectives[:, j], "o", ms=4, label="Pareto set")
        ax.plot(baseline.objectives[0, i], baseline.objectives[0, j], "k*", ms=12, label="baseline")
        for stem, k in chosen.items():
            ax.annotate(stem, (result.objectives[k, i], result.objectives[k, j]), fontsize=7,
                        xytext=(4, 4), textcoords="offset points")
        ax.set_xlabel(f"{oi.label} [{oi.quantity.unit}]")
        ax.set_ylabel(f"{oj.label} [{oj.quantity.unit}]")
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
    designs = [{"file": f"{stem}.toml", "design": k + 1,
                "variables": [f"{_display(v, x):.4g}" for v, x in zip(study.variables, V[k])],
                "objectives": [f"{x:.4g}" for x in result.objectives[k]]} for stem, k in chosen.items()]
    env = Environment(loader=PackageLoader("isoride.studies", "templates"), undefined=StrictUndefined,
                      autoescape=True, trim_blocks=True, lstrip_blocks=True)
    return env.get_template("index.html.jinja").render(
        study=study, front=front, engine=engine, modes=[(k, [f"{x:.3g}" for x in v]) for k, v in modes.items()],
        n_modes=len(model.dofs), designs=designs,
        baseline_variables=[f"{_display(v, v.start):.4g}" for v in study.variables],
        baseline_objectives=[f"{x:.4g}" for x in baseline.objectives[0]], count=len(V), result=result)
