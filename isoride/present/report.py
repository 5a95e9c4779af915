"""`isoride report`: the paper's figures and tables for a model, as PNG, SVG and one HTML page.

The report is built in a staging folder beside the target and moved into place when whole,
so a failed run leaves no partial report; a folder that is not an earlier report is never
replaced (:func:`isoride.core.output.write_folder`).
"""
from __future__ import annotations

import html
import re
from pathlib import Path

import numpy as np

from ..analysis.comfort import comfort
from ..analysis.compare import compare
from ..analysis.frf import frf
from ..analysis.psd import psd
from ..analysis.roads import Sinusoid
from ..core.output import MANIFEST, check_folder_target, write_folder

__all__ = ["write_report", "REPORT_SETTINGS", "REPORT_KIND"]

REPORT_KIND = "isoride report"

REPORT_SETTINGS = {
    "frf_hz": (0.5, 100.0, 800),     # Figs. 3-7
    "psd_hz": (0.5, 50.0, 1000),     # Figs. 11-15 (log grid)
    "sinusoid": (0.020, 6.0, 17.0),  # Figs. 8-10: amplitude m, wavelength m, speed m/s
    "duration_s": 3.0,
    "psd_speeds": (20.0, 17.0),
    "road": "A",
}


def _save(fig, out: Path, stem: str, figures: list, caption: str):
    fig.savefig(out / f"{stem}.png", dpi=110)
    fig.savefig(out / f"{stem}.svg")
    import matplotlib.pyplot as plt

    plt.close(fig)
    figures.append((stem, caption))


def _figures(model, out: Path, settings) -> list:
    from .plots import plot_frf, plot_modes, plot_psd, plot_time

    figures = []
    rigid = model.rigid() if model.topology.isolated else None
    _save(plot_modes(model.modal()), out, "fig02_modes", figures, "Fig. 2: natural modes")
    T = frf(model, np.geomspace(*settings["frf_hz"]), kind="displacement")
    groups = [("fig03_front_unsprung", ["y_f"], "Fig. 3: displacement transmissibility, front unsprung hop"),
              ("fig04_rear_unsprung_hop", ["y_r"], "Fig. 4: displacement transmissibility, rear unsprung hop"),
              ("fig05_rear_unsprung_fore_aft", ["x_r"], "Fig. 5: displacement transmissibility, rear unsprung fore-aft"),
              ("fig06_powertrain", ["x_p", "y_p", "gamma"], "Fig. 6: displacement transmissibility, powertrain"),
              ("fig07_sprung", ["y", "theta"], "Fig. 7: displacement transmissibility, sprung mass")]
    for stem, dofs, caption in groups:
        dofs = [d for d in dofs if d in model.dofs]
        if dofs:
            _save(plot_frf(T, dofs, title=caption.split(": ", 1)[1]), out, stem, figures, caption)

    amp, wavelength, speed = settings["sinusoid"]
    road = Sinusoid(amp, wavelength, speed)
    t = np.linspace(0.0, settings["duration_s"], int(settings["duration_s"] * 2000) + 1)
    resp = model.time_response(t, road)
    for stem, dofs, caption in (("fig08_time_sprung", ["y", "theta"], "Fig. 8: response to the sinusoidal road, sprung mass"),
                                ("fig09_time_unsprung", ["y_f", "x_r", "y_r"], "Fig. 9: response to the sinusoidal road, unsprung masses"),
                                ("fig10_time_powertrain", ["x_p", "y_p", "gamma"], "Fig. 10: response to the sinusoidal road, powertrain")):
        dofs = [d for d in dofs if d in model.dofs]
        if dofs:
            title = f"{caption.split(': ', 1)[1]} ({amp * 1e3:g} mm, {wavelength:g} m, {speed:g} m/s)"
            _save(plot_time(resp, dofs, title=title), out, stem, figures, caption)

    f = np.geomspace(*settings["psd_hz"])
    v1, v2 = settings["psd_speeds"]
    P1, P2 = psd(model, f, v1, settings["road"]), psd(model, f, v2, settings["road"])
    R1 = psd(rigid, f, v1, settings["road"]) if rigid else None
    tag = "isolated" if model.topology.isolated else "rigid mount"
    _save(plot_psd(P1, ["y", "theta"], label=f"{tag}, {v1:g} m/s", others=[(P2, f"{tag}, {v2:g} m/s")],
                   title=f"Sprung mass acceleration PSD ({P1.road.label})"),
          out, "fig11_psd_sprung", figures, f"Fig. 11: sprung mass acceleration PSD at {v1:g} and {v2:g} m/s")
    if "x_p" in model.dofs:
        _save(plot_psd(P1, ["x_p", "y_p", "gamma"], label=f"{tag}, {v1:g} m/s",
                       title=f"Powertrain acceleration PSD ({P1.road.label})"),
              out, "fig12_psd_powertrain", figures, f"Fig. 12: powertrain acceleration PSD at {v1:g} m/s")
    _save(plot_psd(P1, ["y_f", "x_r", "y_r"], label=f"{tag}, {v1:g} m/s",
                   title=f"Unsprung mass acceleration PSD ({P1.road.label})"),
          out, "fig13_psd_unsprung", figures, f"Fig. 13: unsprung mass acceleration PSD at {v1:g} m/s")
    if R1 is not None:
        _save(plot_psd(R1, ["y", "theta"], label=f"rigid mount, {v1:g} m/s", others=[(P1, f"isolated, {v1:g} m/s")],
                       title="Sprung mass acceleration PSD without isolation"),
              out, "fig14_psd_sprung_rigid", figures, "Fig. 14: sprung mass acceleration PSD without isolation (isolated dashed)")
        _save(plot_psd(R1, ["y_f", "x_r", "y_r"], label=f"rigid mount, {v1:g} m/s", others=[(P1, f"isolated, {v1:g} m/s")],
                       title="Unsprung mass acceleration PSD without isolation"),
              out, "fig15_psd_unsprung_rigid", figures, "Fig. 15: unsprung mass acceleration PSD without isolation (isolated dashed)")
    return figures, resp


def _table(header, rows) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _targets_table(model, targets) -> str:
    """The targets (e.g. the paper's Table 1) beside the model's modes, paired by MAC."""
    from ..studies.targets import match

    parts = [f"<h2>Against {html.escape(targets.title)}</h2>"]
    for twin, mod in (("isolated", model), ("rigid", model.rigid() if model.topology.isolated else None)):
        ts = targets.for_twin(twin) if mod is not None else []
        if not ts:
            continue
        rows = []
        for t, _, got in match(ts, mod.modal(), mod.dofs, strict=False):
            cells = []
            for q in ("undamped_hz", "damped_hz", "damping_ratio"):
                if q in t.values:
                    cells.append(f"{t.values[q]:.4g} / {got[q]:.4g} ({100 * (got[q] / t.values[q] - 1):+.1f} %)")
                else:
                    cells.append("")
            rows.append((t.description + ("" if t.fit else " (not reproducible)"), *cells))
        label = "isolated" if twin == "isolated" else "rigid mount"
        parts.append(_table([f"{label}: mode (target's words)", "undamped Hz: target / model",
                             "damped Hz: target / model", "damping ratio: target / model"], rows))
    return "\n".join(parts)


def _html(model, figures, resp, settings, targets=None) -> str:
    m = model.modal()
    modes = _table(["mode", "undamped (Hz)", "damped (Hz)", "damping ratio", "mode shape"],
                   [(i + 1, f"{fu:.2f}", f"{fd:.2f}", f"{z:.3f}", d) for i, (fu, fd, z, d)
                    in enumerate(zip(m.undamped_hz, m.damped_hz, m.damping_ratio, m.description))])
    parts = [f"<h1>isoride report: {html.escape(model.name)}</h1>",
             f"<p>{html.escape(model.config.description)} Topology <code>{model.topology.name}</code>, "
             f"DOFs {', '.join(model.dofs)}.</p>", "<h2>Natural modes (as Table 1)</h2>", modes]
    if targets is not None:
        parts.append(_targets_table(model, targets))
    v = settings["psd_speeds"][0]
    if model.topology.isolated:
        c = compare(model, speed=v, road=settings["road"])
        rows = [(d, f"{c.isolated['rms'][d]:.4g}", f"{c.rigid['rms'][d]:.4g}",
                 f"{c.isolated['peak_hz'][d]:.2f}", f"{c.rigid['peak_hz'][d]:.2f}") for d in c.common_dofs]
        rig = c.rigid
        parts += ["<h2>Rigid mount</h2>",
                  _table(["mode", "undamped (Hz)", "damping ratio", "mode shape"],
                         [(i + 1, f"{fu:.2f}", f"{z:.3f}", d) for i, (fu, z, d)
                          in enumerate(zip(rig["undamped_hz"], rig["damping_ratio"], rig["description"]))]),
                  f"<h2>Isolated versus rigid mount: acceleration at {v:g} m/s, {html.escape(c.road)}</h2>",
                  _table(["DOF", "rms isolated", "rms rigid", "PSD peak isolated (Hz)", "PSD peak rigid (Hz)"], rows),
                  "<p>rms in m/s² for translations, rad/s² for rotations.</p>"]
        comforts = [("isolated", c.isolated["comfort"]), ("rigid mount", c.rigid["comfort"])]
    else:
        comforts = [("rigid mount", comfort(model, v, settings["road"]).to_dict())]
    parts += [f"<h2>Ride comfort at the seat (ISO 2631-1), {v:g} m/s</h2>",
              _table(["mount", "vertical a_w (m/s²)", "fore-aft a_w (m/s²)", "pitch a_w (rad/s²)", "total a_v (m/s²)", "Annex C"],
                     [(name, f"{d['weighted_rms']['vertical']:.3f}", f"{d['weighted_rms']['fore-aft']:.3f}",
                       f"{d['weighted_rms']['pitch']:.3f}", f"{d['total']:.3f}", ", ".join(d["bands"]))
                      for name, d in comforts])]
    peak = np.abs(resp.displacement).max(0)
    amp, wl, sp = settings["sinusoid"]
    parts += [f"<h2>Sinusoidal road ({amp * 1e3:g} mm, {wl:g} m, {sp:g} m/s): peak displacements</h2>",
              _table(["DOF", "peak"], [(d, f"{np.degrees(x):.3f} deg" if u == "rad" else f"{x * 1e3:.3f} mm")
                                      for d, u, x in zip(resp.dofs, resp.dof_units, peak)])]
    parts.append("<h2>Figures</h2>")
    for stem, caption in figures:
        parts.append(f'<figure><img src="{stem}.png" alt="{html.escape(caption)}">'
                     f'<figcaption>{html.escape(caption)} (<a href="{stem}.svg">SVG</a>)</figcaption></figure>')
    style = ("body{font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em}"
             "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:.25em .6em}"
             "th{background:#eee}figure{margin:1.5em 0}img{max-width:100%}")
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>isoride report: "
            f"{html.escape(model.name)}</title><style>{style}</style></head><body>\n"
            + "\n".join(parts) + "\n</body></html>\n")


def write_report(model, out_dir, settings=None, targets=None) -> Path:
    """Write the figures and ``index.html`` into ``out_dir``; with ``targets`` (a
    :class:`~isoride.studies.targets.TargetSet`) the page sets them beside the modes.

    The report is built in a staging folder and renamed into place whole. ``out_dir`` must be
    new, empty or an earlier report (its manifest lists every file, unchanged): anything else
    is refused before any work, with an :class:`~isoride.core.output.OutputError`.
    """
    settings = {**REPORT_SETTINGS, **(settings or {})}
    out_dir = check_folder_target(out_dir, REPORT_KIND, owned=earlier_report)

    def fill(stage: Path):
        figures, resp = _figures(model, stage, settings)
        (stage / "index.html").write_text(_html(model, figures, resp, settings, targets), encoding="utf-8")

    return write_folder(out_dir, fill, kind=REPORT_KIND, owned=earlier_report) / "index.html"


def earlier_report(folder: Path) -> bool:
    """A report written before reports carried a manifest: its ``index.html`` (titled
    "isoride report") and ``figNN_*.png``/``.svg`` files, nothing else."""
    names = [p.name for p in Path(folder).iterdir()]
    if "index.html" not in names or (Path(folder) / MANIFEST).exists():
        return False
    if not all(n == "index.html" or re.fullmatch(r"fig\d\d_\w+\.(png|svg)", n) for n in names):
        return False
    if not all((Path(folder) / n).is_file() and not (Path(folder) / n).is_symlink() for n in names):
        return False
    with open(Path(folder) / "index.html", encoding="utf-8", errors="replace") as fh:
        return "<title>isoride report:" in fh.read(2000)
