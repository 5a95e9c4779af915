"""The report's engine-isolation section: force on the frame per mount over engine speed (first
and second order, isolated beside rigid mount), force transmissibility, static sag, and the
modes' kinetic-energy distribution. Numbers from :meth:`Model.engine_response`,
:meth:`Model.static` and :func:`isoride.analysis.modal.modal`."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.errors import IsorideError
from .content import Table

__all__ = ["engine_section", "statics_section", "rigid_mount_shares", "RPM_POINTS"]

RPM_POINTS = 201
EXPOSURE_HOURS = 2.0  # a day's riding, for the exposure table
MASS_LINE = 100.0     # x the highest mode: where the rigid mount's shares are read


def rigid_mount_shares(model) -> tuple:
    """(fore-aft, vertical): |frame_fx / engine_fx| and |frame_fy / engine_fy| of a bolted
    powertrain well above every mode (the mass line), where inertia alone divides the force:
    of ``model``'s rigid-mount twin where it has isolators, else of ``model`` itself.

    The frame has no fore-aft DOF: in paper kinematics the fore-aft force passes whole (1) and
    the vertical one in the frame's share of a free body, m / (m + m_p); a powertrain CoM off
    the sprung CoM (rigid-body kinematics) adds pitch to both (docs/engine.md).
    """
    rigid = model.rigid() if model.topology.isolated else model
    f = MASS_LINE * float(np.max(rigid.modal().undamped_hz))
    H = rigid.transfer([f], inputs=["engine_fx", "engine_fy"], outputs=["frame_fx", "frame_fy"], route="solve")
    return float(abs(H[0, 0, 0])), float(abs(H[0, 1, 1]))


def _directions_note(rigid) -> str:
    """What the figures can and cannot show, for their captions."""
    fore_aft, vertical = rigid_mount_shares(rigid)
    return (f". The model's frame has no fore-aft DOF: it is held fore-aft, as by the ground. Bolted, the "
            f"powertrain passes {fore_aft:.2f} of a fore-aft shaking force to it and {vertical:.2f} of a vertical one "
            "at high frequency (the rigid mount's transmissibility lies between the two, by the direction of each "
            "order's force); the isolators isolate fore-aft against that fixed frame, vertically and in pitch "
            "against the frame's inertia. Lateral, roll and yaw (a parallel twin's rocking couples) are outside "
            "this planar model")


def _spec(model):
    try:
        return model.engine
    except (AttributeError, IsorideError):
        return None


def _forces(resp, model):
    """{label: (R, n_orders) peak force on the frame, N}: each mount, and their total."""
    out = {}
    for i, name in enumerate(getattr(model.config, "isolator_names", ()) or ()):
        out[f"isolator {i + 1} ({name})"] = resp.force_magnitude(f"iso{i + 1}_fx", f"iso{i + 1}_fy")
    out["frame, total"] = resp.frame_force
    return out


def _hours(h) -> str:
    return "never" if not np.isfinite(h) else (f"{h:.1f} h" if h >= 0.1 else f"{60 * h:.1f} min")


def engine_section(model, out: Path, figures: list, save, speed: float = 20.0, road="A") -> dict | None:
    """Draw the section's figures into ``out`` (through ``save(fig, out, stem, figures, caption)``)
    and return its tables, or None when the model has no engine table or no isolators."""
    spec = _spec(model)
    if spec is None or not model.topology.isolated:
        return None
    from .plots import figure

    rigid = model.rigid()
    rpm = np.linspace(spec.idle_rpm, spec.redline_rpm, RPM_POINTS)
    iso = model.engine_response(rpm)
    rig = rigid.engine_response(rpm)
    f_iso, f_rig = _forces(iso, model), {"frame, total (rigid mount)": rig.frame_force}
    orders = [float(k) for k in iso.orders]

    fig, axes = figure(1, len(orders), figsize=(4.8 * len(orders), 3.9), sharey=True)
    for k, order in enumerate(orders):
        a = axes[0, k]
        for label, F in f_iso.items():
            a.semilogy(rpm, F[:, k], lw=1.6 if "total" in label else 1.2, label=f"isolated: {label}")
        for label, F in f_rig.items():
            a.semilogy(rpm, F[:, k], "k--", lw=1.4, label=label)
        a.semilogy(rpm, iso.shaking_force[:, k], ":", color="0.5", label="shaking force")
        a.set_title(f"order {order:g} ({order:g} × rpm / 60 Hz)", fontsize=9)
        a.set_xlabel("engine speed [rpm]")
        a.grid(which="both", alpha=0.3)
    axes[0, 0].set_ylabel("peak in-plane force [N]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize=8, frameon=False)
    cap = f"Fig. 17: engine force on the frame through each mount, {spec.layout} engine, {spec.idle_rpm:g}–{spec.redline_rpm:g} rpm"
    fig.suptitle(cap.split(": ", 1)[1].capitalize(), fontsize=10.5)
    note = _directions_note(rigid)
    save(fig, out, "fig17_engine_frame_force", figures, cap + note)

    fig, axes = figure(1, 1, figsize=(7.5, 3.6))
    a = axes[0, 0]
    for k, order in enumerate(orders):
        a.semilogy(rpm, iso.transmissibility[:, k], label=f"isolated, order {order:g}")
        a.semilogy(rpm, rig.transmissibility[:, k], "--", label=f"rigid mount, order {order:g}")
    a.axhline(1.0, color="0.4", lw=0.8)
    a.set_xlabel("engine speed [rpm]")
    a.set_ylabel("|frame force| / |shaking force| [-]")
    a.grid(which="both", alpha=0.3)
    fig.legend(*a.get_legend_handles_labels(), loc="outside lower center", ncols=2, fontsize=8, frameon=False)
    cap = "Fig. 18: force transmissibility from the engine to the frame"
    fig.suptitle(cap.split(": ", 1)[1].capitalize(), fontsize=10.5)
    save(fig, out, "fig18_engine_transmissibility", figures, cap + note)

    worst = []
    for label, F in list(f_iso.items()) + list(f_rig.items()):
        for k, order in enumerate(orders):
            j = int(np.argmax(F[:, k]))
            worst.append([label if "rigid" in label else f"isolated: {label}", f"{order:g}",
                          f"{F[j, k]:.1f} N", f"{rpm[j]:.0f} rpm", f"{F[-1, k]:.1f} N"])
    worst_table = Table(["where", "order", "worst force", "at", f"at {spec.redline_rpm:g} rpm (redline)"], worst,
                        numeric=[1, 2, 3, 4])

    exposure_rows = []
    for r in (spec.idle_rpm, 0.5 * (spec.idle_rpm + spec.redline_rpm), spec.redline_rpm):
        x = model.exposure(rpm=float(r), speed=speed, road=road, hours=EXPOSURE_HOURS)
        to = {lev: x.time_to(lev) for lev in ("action", "limit")}
        for where in (*x.a_hv, "seat"):
            value = x.a_hv[where] if where != "seat" else x.a_w
            exposure_rows.append([where, f"{r:.0f} rpm", f"{value:.3f} m/s²", f"{x.a8[where]:.3f} m/s²",
                                  _hours(to["action"][where]), _hours(to["limit"][where])])
    exposure = Table(["where", "engine", "a_hv (seat: health a_w)", f"A(8) for {EXPOSURE_HOURS:g} h a day",
                      "time to the action value", "time to the limit value"], exposure_rows, numeric=[2, 3, 4, 5])

    k1 = 0
    headline = (f"Engine order {orders[k1]:g} over {spec.idle_rpm:g}–{spec.redline_rpm:g} rpm: at most "
                f"{f_iso['frame, total'][:, k1].max():.0f} N on the frame through the isolators, "
                f"{rig.frame_force[:, k1].max():.0f} N with the rigid mount.")
    return {"headline": headline, "worst": worst_table, "exposure": exposure,
            "exposure_setting": f"{speed:g} m/s on road {getattr(road, 'label', road)}",
            "engine": (f"{spec.layout} engine: reciprocating mass {spec.reciprocating_mass:g} kg, crank radius "
                       f"{spec.crank_radius * 1e3:g} mm, con-rod {spec.conrod_length * 1e3:g} mm, from {Path(spec.source).name}")}


def statics_section(model) -> dict | None:
    """The mounts' static sag and tyre loads, each mode's kinetic energy over the DOFs and the
    powertrain modes' decoupling with the firing margin: tables for any model with isolators
    (an [engine] table adds the firing frequency), None without."""
    if not model.topology.isolated:
        return None
    st = model.static()
    names = getattr(model.config, "isolator_names", ()) or ()
    sag_rows = []
    for i in range(st.isolator_deflection.shape[0]):
        dx, dy = st.isolator_deflection[i]
        fx, fy = st.isolator_force[i]
        sag_rows.append([f"isolator {i + 1} ({names[i] if i < len(names) else ''})", f"{dx * 1e3:+.3f} mm",
                         f"{dy * 1e3:+.3f} mm", f"{fx:+.1f} N", f"{fy:+.1f} N"])
    sag = Table(["mount", "deflection along its x", "deflection along its y", "force on the frame along x",
                 "along y"], sag_rows, numeric=[1, 2, 3, 4])
    tyre = f"static tyre loads: front {st.tyre_load[0]:.0f} N, rear {st.tyre_load[1]:.0f} N"

    m = model.modal()
    E = m.energy_distribution
    energy = Table(["mode", "Hz", *model.dofs],
                   [[str(k + 1), f"{m.undamped_hz[k]:.2f}", *(f"{100 * e:.0f} %" if e >= 0.005 else "" for e in E[k])]
                    for k in range(E.shape[0])], numeric=list(range(0, 2 + len(model.dofs))))
    dec = model.decoupling().to_dict()
    strained = dec["isolator_share"]            # the share of each mode's potential energy in the isolators
    decoupling = Table(["intended motion", "mode", "undamped Hz", "share in it",
                        *(["isolators' share of its energy"] if strained is not None else []), "largest other share"],
                       [[f"{p['motion']} ({p['dof']})", str(int(p["mode"])), f"{float(p['frequency_hz']):.2f}",
                         f"{100 * float(p['share']):.1f} %",
                         *([f"{100 * float(strained[int(p['mode']) - 1]):.1f} %"] if strained is not None else []),
                         f"{p['other_dof']} {100 * float(p['other_share']):.1f} %"]
                        for p in dec["powertrain"]], numeric=[1, 2, 3] + ([4] if strained is not None else []))
    if dec["margin_hz"] is None:
        firing = f"no firing margin: {dec['note']}"
    else:
        m = float(dec["margin_hz"])
        firing = (f"idle firing frequency {dec['firing_hz']:.2f} Hz ({dec['note']}): the mount modes should lie below "
                  f"{dec['limit_hz']:.2f} Hz (its 1/√2); the highest powertrain mode lies {abs(m):.2f} Hz "
                  f"{'below' if m >= 0 else 'above'} it")

    return {"sag": sag, "tyre": tyre, "energy": energy, "decoupling": decoupling, "firing": firing}
