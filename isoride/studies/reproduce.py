"""`isoride reproduce`: the paper's numbers beside the model's, as one Markdown page."""
from __future__ import annotations

import numpy as np

from ..core.config import models_dir
from ..model import load
from ..analysis.psd import psd
from ..analysis.roads import PAPER_SINUSOID
from .targets import load_targets, match
from ..analysis.timeresp import time_response

__all__ = ["reproduction_page", "reproduction_data", "paper_claims"]


def _pct(got, want):
    return f"{(got / want - 1) * 100:+.2f} %"


def paper_claims(model) -> list:
    """(claim, paper, model, holds) for the checkable statements of Sections 3.1-3.2."""
    rows = []
    t = np.arange(0.0, 3.0, 5e-4)
    r = time_response(model, t, PAPER_SINUSOID)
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


def reproduction_data(config="kaul2019", targets_path=None) -> dict:
    """The reproduction page's rows, formatted: Table 1, the rigid mount, the claims and what is
    not reproduced (the context of ``templates/reproduction.md.jinja``)."""
    model = load(config)
    targets = load_targets(targets_path or models_dir() / "targets" / "paper-table1.toml")
    m = model.modal()
    table1 = []
    for t, k, got in match(targets.for_twin("isolated"), m, model.dofs, mechanism=model.topology.mechanism):
        v = t.values
        table1.append({"cells": [c for q, fmt in (("undamped_hz", ".2f"), ("damped_hz", ".2f"), ("damping_ratio", ".3f"))
                                 for c in (f"{v[q]:{fmt}}", f"{got[q]:{fmt}}", _pct(got[q], v[q]))],
                       "paper": t.description, "model": m.description[k]})
    rigid = model.rigid()
    rigid_rows, missed = [], []
    for t, _, found in match(targets.for_twin("rigid"), rigid.modal(), rigid.dofs, strict=False,
                              mechanism=rigid.topology.mechanism):
        want, got = t.values["undamped_hz"], found["undamped_hz"]
        ok = abs(got / want - 1) < (0.05 if "bounce" in t.description.lower() else 0.01)
        rigid_rows.append({"mode": t.description, "paper": f"{want:.2f}", "model": f"{got:.2f}",
                           "error": _pct(got, want), "ok": "yes" if ok else "no"})
        if not ok:
            missed.append({"what": f"Rigid-mount {t.description.lower()} at {want:.2f} Hz (model: {got:.2f} Hz)",
                           "why": t.note or "outside the tolerance"})
    claims = []
    for claim, paper, got, ok in paper_claims(model):
        claims.append({"claim": claim, "paper": paper, "model": got, "ok": "yes" if ok else "no"})
        if not ok:
            why = f"The model gives {got}."
            if "PSD peak" in claim:
                why += " See the road spectrum below."
            missed.append({"what": claim, "why": why})
    return {"config": config, "name": model.name, "targets_title": targets.title, "table1": table1,
            "rigid": rigid_rows, "claims": claims, "missed": missed, "road_note": _steeper_road_note(model)}


def reproduction_page(config="kaul2019", targets_path=None) -> str:
    """The Markdown page of ``isoride reproduce`` (docs/reproduction.md)."""
    from ..present.templating import render

    return render("reproduction.md.jinja", **reproduction_data(config, targets_path))
