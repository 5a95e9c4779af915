"""The report's mounts section, for a config with frequency-dependent mounts (docs/mounts.md):
each mount axis' dynamic stiffness |K*| and loss angle delta against frequency, beside the
Kelvin-Voigt axis of the same k and c, with the engine orders' band over the engine table's
speeds marked, and a table of each axis' values at the idle firing frequency and at the top of
the band. Numbers from :func:`isoride.analysis.mounts.axis_model`."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..analysis.decoupling import idle_firing_hz
from ..analysis.engine import shaking_orders
from ..analysis.mounts import axis_model, frequency_dependent_axes, kelvin_voigt
from ..core.errors import IsorideError
from .content import Table

__all__ = ["mounts_section", "order_band", "MOUNT_POINTS", "MOUNT_BAND_HZ"]

MOUNT_POINTS = 400                  # log-spaced frequencies of the figure
MOUNT_BAND_HZ = (1.0, 500.0)        # its range, widened to hold the engine orders' band


def order_band(spec) -> tuple:
    """(lowest, highest) frequency of the engine's shaking orders over idle to redline, Hz:
    order k at k rpm / 60."""
    orders, _ = shaking_orders(spec)
    return float(orders.min() * spec.idle_rpm / 60), float(orders.max() * spec.redline_rpm / 60)


def _engine(model):
    try:
        return model.engine
    except (AttributeError, IsorideError):
        return None


def _firing(spec):
    try:
        return idle_firing_hz(spec)
    except IsorideError:            # a layout with no cylinders has no firing frequency
        return None


def _at(mount, f) -> str:
    K = complex(mount.K(f))
    return f"{abs(K) / 1e3:.0f} N/mm, {np.degrees(np.angle(K)):.1f}°"


def mounts_section(model, out: Path, figures: list, save, number: int) -> dict | None:
    """Draw Fig. ``number`` into ``out`` (through ``save(fig, out, stem, figures, caption)``)
    and return the section's table and notes, or None for a model without frequency-dependent
    mounts."""
    axes = frequency_dependent_axes(model)
    if not axes:
        return None
    from .plots import figure

    spec = _engine(model)
    band = order_band(spec) if spec is not None else None
    firing = _firing(spec) if spec is not None else None
    lo, hi = MOUNT_BAND_HZ
    if band is not None:
        lo, hi = min(lo, band[0] / 2), max(hi, 2 * band[1])
    f = np.geomspace(lo, hi, MOUNT_POINTS)
    values = model.config.values
    models = []
    for axis in axes:
        k, c = values[f"iso{axis.isolator}_k{axis.axis}"], values[f"iso{axis.isolator}_c{axis.axis}"]
        models.append((axis, axis_model(axis, k), kelvin_voigt(k, c)))

    fig, ax = figure(2, 1, figsize=(7.5, 6.0), sharex=True)
    for j, (axis, mount, kv) in enumerate(models):
        colour = f"C{j % 10}"
        label = f"{axis.name} {axis.axis}: {axis.model}"
        for a, fn in ((ax[0, 0], lambda K: np.abs(K) / 1e3), (ax[1, 0], lambda K: np.degrees(np.angle(K)))):
            a.semilogx(f, fn(mount.K(f)), color=colour, lw=1.5, label=label)
            a.semilogx(f, fn(kv.K(f)), color=colour, lw=0.9, ls="--", label=f"{axis.name} {axis.axis}: Kelvin–Voigt")
    for a in ax[:, 0]:
        if band is not None:
            a.axvspan(*band, color="0.85", zorder=0, label="engine orders, idle to redline")
        if firing is not None:
            a.axvline(firing, color="k", ls=":", lw=1.0, label="idle firing frequency")
        a.grid(which="both", alpha=0.3)
    ax[0, 0].set_ylabel("|K*| [N/mm]")
    ax[1, 0].set_ylabel("loss angle δ [deg]")
    ax[1, 0].set_xlabel("frequency [Hz]")
    handles, labels = ax[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=2, fontsize=8, frameon=False)
    where = (f"; shaded: the engine orders over {spec.idle_rpm:g}–{spec.redline_rpm:g} rpm "
             f"({band[0]:.1f}–{band[1]:.1f} Hz)" if band is not None else "")
    cap = (f"Fig. {number}: each mount's dynamic stiffness |K*| and loss angle δ against frequency, "
           f"the Kelvin–Voigt axis of the same k and c dashed{where}")
    fig.suptitle("Each mount's dynamic stiffness and loss angle", fontsize=10.5)
    save(fig, out, f"fig{number:02d}_mounts", figures, cap)

    header = ["isolator", "axis", "model", "static stiffness"]
    if firing is not None:
        header.append(f"|K*|, δ at idle firing ({firing:.1f} Hz)")
    if band is not None:
        header.append(f"|K*|, δ at the band's top ({band[1]:.0f} Hz)")
    rows = []
    for axis, mount, _ in models:
        row = [axis.name, axis.axis, mount.describe(), f"{mount.static / 1e3:.1f} N/mm"]
        row += [_at(mount, x) for x in (firing, band[1] if band is not None else None) if x is not None]
        rows.append(row)
    table = Table(header, rows, numeric=list(range(3, len(header))))
    return {"table": table, "band": None if band is None else f"{band[0]:.1f}–{band[1]:.1f} Hz",
            "firing": None if firing is None else f"{firing:.2f} Hz"}
