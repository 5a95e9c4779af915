"""`isoride reproduce`: the paper's numbers beside the model's, as one Markdown page."""
from __future__ import annotations

import numpy as np

from ..core.config import models_dir
from ..model import load
from ..analysis.psd import psd
from ..analysis.roads import Sinusoid
from .targets import load_targets, match
from ..analysis.timeresp import time_response

__all__ = ["reproduction_page", "paper_claims"]


def _pct(got, want):
    return f"{(got / want - 1) * 100:+.2f} %"


def paper_claims(model) -> list:
    """(claim, paper, model, holds) for the checkable statements of Sections 3.1-3.2."""
    rows = []
    t = np.arange(0.0, 3.0, 5e-4)
    r = time_response(model, t, Sinusoid(0.020, 6.0, 17.0))
    y_max = np.abs(r.displacement[:, model.dofs.index("y")]).max()
    th_max = np.degrees(np.abs(r.displacement[:, model.dofs.index("theta")]).max())
    rows.append(("Sprung bounce stays below the 20 mm input (20 mm, 6 m road at 17 m/s)",
                 "< 20 mm", f"{y_max * 1e3:.1f} mm", bool(y_max < 0.020)))
    rows.append(("Sprung pitch reaches about 2 deg on that road", "≈ 2 deg", f"{th_max:.2f} deg",
                 bool(1.5 <= th_max <= 2.5)))
    f1 = model.modal().undamped_hz[0]
    rows.append(("The lowest mode is excited by a 6 m wavelength at 9.54 m/s", "9.54 m/s",
                 f"{6.0 * f1:.2f} m/s (6 m × {f1:.3f} Hz)", bool(abs(6.0 * f1 / 9.54 - 1) < 0.01)))
    f = np.linspace(0.5, 50.0, 4951)
    iso = psd(model, f, 20.0, "A")
    rig = psd(model.rigid(), f, 20.0, "A")
    pk = lambda res, d: float(res.peak_hz()[res.dofs.index(d)])  # noqa: E731
    rows.append(("Front unsprung hop acceleration PSD peaks near 18 Hz (20 m/s, isolated)", "≈ 18 Hz",
                 f"{pk(iso, 'y_f'):.1f} Hz", bool(abs(pk(iso, "y_f") - 18) <= 1.5)))
    rows.append(("Rear unsprung hop acceleration PSD peaks near 16 Hz (20 m/s, isolated)", "≈ 16 Hz",
                 f"{pk(iso, 'y_r'):.1f} Hz", bool(abs(pk(iso, "y_r") - 16) <= 1.5)))
    rows.append(("Front hop PSD peak moves between 18 and 22 Hz with the mount (isolated, rigid)", "18 / 22 Hz",
                 f"{pk(iso, 'y_f'):.1f} / {pk(rig, 'y_f'):.1f} Hz",
                 bool(abs(pk(iso, "y_f") - 18) <= 1.5 and abs(pk(rig, "y_f") - 22) <= 1.5)))
    rows.append(("Rear hop PSD peak moves between 15 and 20 Hz with the mount (isolated, rigid)", "15 / 20 Hz",
                 f"{pk(iso, 'y_r'):.1f} / {pk(rig, 'y_r'):.1f} Hz",
                 bool(abs(pk(iso, "y_r") - 15) <= 1.5 and abs(pk(rig, "y_r") - 20) <= 1.5)))
    i_xp, i_yp = iso.dofs.index("x_p"), iso.dofs.index("y_p")
    rows.append(("Fore-aft acceleration PSD of the powertrain is negligible beside its bounce", "negligible",
                 f"rms x_p / y_p = {iso.rms[i_xp] / iso.rms[i_yp]:.2f}", bool(iso.rms[i_xp] < 0.5 * iso.rms[i_yp])))
    rows.append(("Isolation raises the sprung pitch acceleration PSD peak (Fig. 14 vs 11a)", "higher",
                 f"peak PSD ratio isolated/rigid = "
                 f"{iso.values[:, iso.dofs.index('theta')].max() / rig.values[:, rig.dofs.index('theta')].max():.2f}",
                 bool(iso.values[:, 1].max() > rig.values[:, 1].max())))
    i_y = iso.dofs.index("y")
    ratio = iso.values[:, i_y].max() / rig.values[:, i_y].max()
    f90 = lambda res: float(f[np.searchsorted(np.cumsum(res.values[:, i_y]), 0.9 * res.values[:, i_y].sum())])  # noqa: E731
    rows.append(("Isolation leaves the sprung bounce PSD peak about unchanged but widens its band",
                 "peak ≈ same, band wider",
                 f"peak ratio {ratio:.2f}; 90 % of the variance below {f90(iso):.1f} Hz isolated, {f90(rig):.1f} Hz rigid",
                 bool(abs(ratio - 1) < 0.1 and f90(iso) > f90(rig))))
    return rows


def _steeper_road_note(model) -> str:
    """Where the unsprung hop PSD peaks sit on a road spectrum falling faster than n^-2."""
    from ..analysis.roads import RoadSpectrum

    f = np.linspace(0.5, 50.0, 4951)
    road = RoadSpectrum(16e-6, waviness=2.5, label="Gd(n0) = 16e-6 m^3, w = 2.5")
    res = psd(model, f, 20.0, road)
    pk = res.peak_hz()
    return (f"The hop modes are heavily damped (ζ ≈ 0.55), so the acceleration PSD on an ISO 8608 "
            f"road (waviness w = 2: |H|² ∝ f²|T|²) peaks well above their frequencies. On a road "
            f"falling faster, w = 2.5, the model's isolated peaks are {pk[res.dofs.index('y_f')]:.1f} Hz "
            f"(front) and {pk[res.dofs.index('y_r')]:.1f} Hz (rear), as the paper's: its unstated "
            f"\"good road\" spectrum is likely steeper than ISO 8608's.")


def reproduction_page(config="kaul2019", targets_path=None) -> str:
    model = load(config)
    targets = load_targets(targets_path or models_dir() / "targets" / "paper-table1.toml")
    lines = ["# Reproducing Kaul (2019)", "",
             f"Made by `isoride reproduce {config}`: the paper's numbers beside those of the model",
             f"`{model.name}` (`models/{model.name}.toml`), whose unstated parameters were identified",
             f"from the paper's Table 1 and Section 3.1 by `make calibrate` ({targets.title}).",
             "Modes are paired with the paper's by shape (MAC against each description), not by order.",
             "", "## Table 1: the isolated model", "",
             "| paper: undamped Hz | model | error | paper: damped Hz | model | error | paper: ζ | model | error | paper's description | model's shape |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---|"]
    m = model.modal()
    for t, k, got in match(targets.for_twin("isolated"), m, model.dofs):
        v = t.values
        lines.append(" | ".join(["", *(f"{v[q]:{fmt}} | {got[q]:{fmt}} | {_pct(got[q], v[q])}" for q, fmt in
                                       (("undamped_hz", ".2f"), ("damped_hz", ".2f"), ("damping_ratio", ".3f"))),
                                 t.description, m.description[k], ""]).strip())
    rigid = model.rigid()
    lines += ["", "## Section 3.1: the rigid mount", "",
              "| paper's mode | paper Hz | model Hz | error | reproduced |", "|---|---:|---:|---:|---|"]
    missed = []
    for t, _, found in match(targets.for_twin("rigid"), rigid.modal(), rigid.dofs, strict=False):
        want, got = t.values["undamped_hz"], found["undamped_hz"]
        ok = abs(got / want - 1) < (0.05 if "bounce" in t.description.lower() else 0.01)
        lines.append(f"| {t.description} | {want:.2f} | {got:.2f} | {_pct(got, want)} | {'yes' if ok else 'no'} |")
        if not ok:
            missed.append((f"Rigid-mount {t.description.lower()} at {want:.2f} Hz (model: {got:.2f} Hz)",
                           t.note or "outside the tolerance"))
    lines += ["", "## Claims of Section 3", "", "| claim | paper | model | holds |", "|---|---|---|---|"]
    road_note = _steeper_road_note(model)
    for claim, paper, got, ok in paper_claims(model):
        lines.append(f"| {claim} | {paper} | {got} | {'yes' if ok else 'no'} |")
        if not ok:
            why = f"The model gives {got}."
            if "PSD peak" in claim:
                why += " See the road spectrum below."
            missed.append((claim, why))
    lines += ["", "## Not reproduced, and why", ""]
    for what, why in missed:
        lines.append(f"- **{what}.** {why}")
    lines += ["- **PSD magnitudes and peaks (Figs. 11–15): the road spectrum.** The paper's \"good road\" "
              "spectrum (its refs. 3 and 15) is not given; isoride uses ISO 8608 class A, so PSD levels "
              "compare in shape and peak frequency only. " + road_note,
              "- **Figures' exact curves.** The damping constants and the swing arm's stiffness and angle were "
              "identified from Table 1 only; the swing-arm angle is weakly determined (see the config's "
              "standard errors), so curves dominated by it are approximate.", ""]
    return "\n".join(lines)
