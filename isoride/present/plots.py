"""Matplotlib figures for the results (non-interactive backend). Each function takes a
result object and returns the figure it drew on."""
from __future__ import annotations

import numpy as np

from ..core.errors import InputError, MissingDependency
from ..core.mechanism import standard_mechanism

__all__ = ["plot_modes", "plot_mode_outlines", "plot_frf", "plot_psd", "plot_time", "plot_engine", "plot_bands",
           "figure"]

TITLE_SIZE = 10.5
INPUT_STYLE = {0: ("front tyre input", "-"), 1: ("rear tyre input", "--")}


def _plt():
    try:
        import matplotlib
    except ImportError:
        raise MissingDependency("plotting needs matplotlib: pip install 'isoride[plot]'") from None

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def figure(nrows=1, ncols=1, **kw):
    plt = _plt()
    kw.setdefault("figsize", (7.5, 2.6 * nrows + 0.6))
    kw.setdefault("constrained_layout", True)
    fig, axes = plt.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def _axes(ax, n, cols=1, per="DOF", **kw):
    """(figure, axes (rows, cols), one_row): new ones (n rows of ``cols``), or the caller's ``ax``:
    ``cols`` Axes draw every curve on one row (one_row True), ``n * cols`` one row per ``per``."""
    if ax is None:
        fig, axes = figure(n, cols, **kw)
        return fig, axes, False
    axes = np.atleast_1d(np.asarray(ax, dtype=object)).ravel()
    if not all(callable(getattr(a, "plot", None)) and hasattr(a, "figure") for a in axes):
        raise InputError(f"ax must be a matplotlib Axes or an array of them, got {ax!r}")
    if axes.size == cols:
        return axes[0].figure, axes.reshape(1, cols), True
    if axes.size != n * cols:
        raise InputError(f"ax must hold {cols} Axes (every curve on {'it' if cols == 1 else 'them'}) or "
                         f"{n * cols} ({cols} per {per} drawn), got {axes.size}")
    return axes[0].figure, axes.reshape(n, cols), False


def _rows(axes, one_row, n):
    """The row of Axes each of n curve groups is drawn on."""
    return [axes[0]] * n if one_row else list(axes)


def _shared_unit(units):
    """The unit of a y axis holding curves of these units ("units in the legend" where they differ)."""
    units = list(dict.fromkeys(units))
    return units[0] if len(units) == 1 else "units in the legend"


def plot_modes(result, ax=None):
    """Mode shapes as bars over the DOFs (as the paper's Fig. 2), one Axes per mode (new, or ``ax``
    holding one per mode); on one given Axes, as lines."""
    n = len(result.undamped_hz)
    if ax is not None:
        fig, axes, one_row = _axes(ax, n, per="mode")
        if not one_row:
            _mode_bars(result, axes[:, 0])
            return fig
        ax = axes[0, 0]
        x = np.arange(1, len(result.dofs) + 1)
        for k in range(n):
            ax.plot(x, result.mode_shapes[k], "o-", label=f"mode {k + 1}: {result.undamped_hz[k]:.2f} Hz")
        ax.set_xticks(x, list(result.dofs))
        ax.axhline(0, color="k", lw=0.6)
        ax.set_ylabel("amplitude [-]")
        ax.legend(fontsize=7)
        return ax.figure
    cols = 2
    rows = int(np.ceil(n / cols))
    fig, axes = figure(rows, cols, figsize=(8, 1.9 * rows + 0.6), sharex=True)
    for a in axes.ravel()[n:]:
        a.axis("off")
    _mode_bars(result, axes.ravel()[:n])
    fig.suptitle("Natural modes (largest component +1)")
    return fig


def _mode_bars(result, axes):
    """Mode k as bars over the DOFs on axes[k]."""
    x = np.arange(1, len(result.dofs) + 1)
    for k, a in enumerate(axes):
        a.bar(x, result.mode_shapes[k], color="tab:blue")
        a.axhline(0, color="k", lw=0.6)
        a.set_ylim(-1.15, 1.15)
        a.set_title(f"mode {k + 1}: {result.undamped_hz[k]:.2f} Hz", fontsize=9)
        a.set_xticks(x, [f"{i}\n{d}" for i, d in zip(x, result.dofs)], fontsize=7)
        a.set_ylabel("amplitude [-]", fontsize=8)
        a.grid(alpha=0.3)


def _legend(fig, axes, ax_given):
    """One legend for the figure, above the plots (never over a curve); on a caller's Axes, a
    legend on each."""
    if ax_given:
        for a in np.ravel(axes):
            if a.get_legend_handles_labels()[0]:
                a.legend(fontsize=8)
        return
    seen = {}
    for a in np.ravel(axes):
        for h, lab in zip(*a.get_legend_handles_labels()):
            seen.setdefault(lab, h)
    if seen:
        fig.legend(list(seen.values()), list(seen), loc="outside lower center", ncols=min(len(seen), 4),
                   fontsize=8, frameon=False)


def _chosen_dofs(dofs, result) -> list:
    """The DOFs to plot: ``dofs`` (one name or several; default all of the result's), each one of
    the result's, else an InputError naming it."""
    chosen = list(result.dofs) if dofs is None or (not isinstance(dofs, str) and len(dofs) == 0) else \
        [dofs] if isinstance(dofs, str) else list(dofs)
    for d in chosen:
        if d not in result.dofs:
            raise InputError(f"dofs: unknown DOF {d!r}; the result has {', '.join(result.dofs)}")
    return chosen


def plot_frf(result, dofs=None, ax=None, title=None, phase=None):
    """|FRF| of the chosen DOFs, each to the front and the rear input (or wheelbase-filtered),
    with the phase (deg, unwrapped) beside the magnitude (``phase``: default on new figures).

    ``ax``: one Axes (two with ``phase``) draws every curve on it, each labelled with its DOF,
    input and unit; one (two) per DOF draws each DOF on its own.
    """
    dofs = _chosen_dofs(dofs, result)
    phase = ax is None if phase is None else phase
    cols = 2 if phase else 1
    fig, axes, one_row = _axes(ax, len(dofs), cols, sharex=True,
                               figsize=(9.5 if phase else 7.5, 2.3 * len(dofs) + 1.0))
    curves = ([(result.values[:, :], f"V = {result.speed:g} m/s", "-")] if result.filtered else
              [(result.values[:, :, j], label, ls) for j, (label, ls) in INPUT_STYLE.items()])
    units = [result.unit(result.dofs.index(d)) for d in dofs]
    for row, d, unit in zip(_rows(axes, one_row, len(dofs)), dofs, units):
        i = result.dofs.index(d)
        for vals, label, ls in curves:
            label = f"{d}, {label} [{unit}]" if one_row else label
            row[0].loglog(result.f_hz, np.abs(vals[:, i]), ls, label=label)
            if phase:
                row[1].semilogx(result.f_hz, np.degrees(np.unwrap(np.angle(vals[:, i]))), ls, label=label)
        if not one_row:
            row[0].set_ylabel(f"|{d}| [{unit}]")
            if phase:
                row[1].set_ylabel(f"phase of {d} [deg]")
    if one_row:
        axes[0, 0].set_ylabel(f"|{dofs[0]}| [{unit}]" if len(dofs) == 1 else f"magnitude [{_shared_unit(units)}]")
        if phase:
            axes[0, 1].set_ylabel("phase [deg]")
    for a in axes.ravel():
        a.grid(which="both", alpha=0.3)
    for a in axes[-1]:
        a.set_xlabel("frequency [Hz]")
    _legend(fig, axes, ax is not None)
    if ax is None:
        fig.suptitle(title or f"{result.kind.capitalize()} transmissibility", fontsize=TITLE_SIZE)
    return fig


def plot_psd(result, dofs=None, ax=None, label=None, others=(), title=None):
    """Acceleration PSD of the chosen DOFs; ``others`` adds (result, label) curves beside it.

    ``ax``: one Axes draws every curve on it, each labelled with its DOF and unit; one per DOF
    draws each DOF on its own.
    """
    if result.values is None:
        raise InputError("this PSD was computed with rms_only=True: it has no values to plot")
    dofs = _chosen_dofs(dofs, result)
    fig, axes, one_row = _axes(ax, len(dofs), sharex=True)
    curves = [(result, label or f"{result.speed:g} m/s")] + list(others)
    units = [result.unit(result.dofs.index(d)) for d in dofs]
    for a, d, unit in zip(_rows(axes[:, 0], one_row, len(dofs)), dofs, units):
        for k, (res, lab) in enumerate(curves):
            if d not in res.dofs:
                continue
            i = res.dofs.index(d)
            lab = (f"{d}, {lab} [{unit}]" if others else f"{d} [{unit}]") if one_row else lab
            a.semilogx(res.f_hz, res.values[:, i], "-" if k == 0 else "--", label=lab)
        if not one_row:
            a.set_ylabel(f"{d} [{unit}]", fontsize=8)
    if one_row:
        axes[0, 0].set_ylabel(f"{dofs[0]} [{units[0]}]" if len(dofs) == 1 else f"PSD [{_shared_unit(units)}]",
                              fontsize=8)
    for a in axes[:, 0]:
        a.grid(which="both", alpha=0.3)
    axes[-1, 0].set_xlabel("frequency [Hz]")
    _legend(fig, axes, ax is not None)
    if ax is None:
        fig.suptitle(title or f"Acceleration PSD, {result.road.label}", fontsize=TITLE_SIZE)
    return fig


def _road_seen(mechanism) -> dict:
    """{vertical DOF: 0 (front) or 1 (rear)}: the tyre whose road a DOF is drawn against, the
    rear for the body on the rear tyre, the front for every other."""
    rear = next(c.start for c in mechanism.connectors if c.end == "road.rear")
    return {d.name: int(b.name == rear) for b in mechanism.bodies for d in b.dofs if d.motion == "y"}


ROAD_SEEN = _road_seen(standard_mechanism("paper", True, 1))     # the paper's motorcycle's DOFs


def plot_time(result, dofs=None, ax=None, title=None, acceleration=None):
    """Displacements against time (translations in mm, rotations in degrees), vertical DOFs
    beside the road under their tyre (the rear hop beside the rear input); the accelerations
    beside them (``acceleration``: default on new figures).

    ``ax``: one Axes (two with ``acceleration``) draws every curve on it, each labelled with its
    DOF and unit, and each road drawn once; one (two) per DOF draws each DOF on its own.
    """
    dofs = _chosen_dofs(dofs, result)
    acceleration = ax is None if acceleration is None else acceleration
    cols = 2 if acceleration else 1
    fig, axes, one_row = _axes(ax, len(dofs), cols, sharex=True,
                               figsize=(9.5 if acceleration else 7.5, 2.3 * len(dofs) + 1.0))
    roads, units, acc_units = set(), [], []
    for row, d in zip(_rows(axes, one_row, len(dofs)), dofs):
        i = result.dofs.index(d)
        a = row[0]
        rot = result.dof_units[i] == "rad"
        k, unit = (np.degrees(1.0), "deg") if rot else (1e3, "mm")
        acc_unit = f"{result.dof_units[i]}/s²"
        units.append(unit)
        acc_units.append(acc_unit)
        a.plot(result.t, k * result.displacement[:, i], color=None if one_row else "tab:blue",
               label=f"{d} [{unit}]" if one_row else "response")
        if not rot and d in ROAD_SEEN and (ROAD_SEEN[d] not in roads or not one_row):
            j = ROAD_SEEN[d]
            roads.add(j)
            a.plot(result.t, 1e3 * result.road[:, j], ":", color="0.45",
                   label=f"road under the {('front', 'rear')[j]} tyre" + (" [mm]" if one_row else ""))
        if not one_row:
            a.set_ylabel(f"{d} [{unit}]")
        if acceleration:
            row[1].plot(result.t, result.acceleration[:, i], color=None if one_row else "tab:red", lw=1.0,
                        label=f"d²{d}/dt² [{acc_unit}]" if one_row else "acceleration")
            if not one_row:
                row[1].set_ylabel(f"d²{d}/dt² [{acc_unit}]")
    if one_row:
        axes[0, 0].set_ylabel(f"{dofs[0]} [{units[0]}]" if len(dofs) == 1 else
                              f"displacement [{_shared_unit(units)}]")
        if acceleration:
            axes[0, 1].set_ylabel(f"d²{dofs[0]}/dt² [{acc_units[0]}]" if len(dofs) == 1 else
                                  f"acceleration [{_shared_unit(acc_units)}]")
    for a in axes.ravel():
        a.grid(alpha=0.3)
    for a in axes[-1]:
        a.set_xlabel("time [s]")
    _legend(fig, axes, ax is not None)
    if ax is None:
        fig.suptitle(title or "Time response", fontsize=TITLE_SIZE)
    return fig


FRAME_OUTPUTS = ("frame_fx", "frame_fy", "frame_m")


def plot_engine(result, outputs=None, orders=None, ax=None, title=None):
    """Amplitude of the chosen outputs against engine speed, one Axes per engine order.

    ``outputs``: names from ``result.outputs`` (default: the frame's ``frame_fx``, ``frame_fy``,
    ``frame_m`` where the response has them, else every output); ``orders``: engine orders
    (default: all). ``ax``: one Axes draws every curve on it, each labelled with its output,
    order and unit; one per order draws each order on its own.
    """
    if np.ndim(result.values) != 3:
        raise InputError(f"plot one parameter set: the response holds a batch of {np.shape(result.values)[0]}; "
                         "plot each set's response on its own")
    if outputs is None:
        outputs = [o for o in FRAME_OUTPUTS if o in result.outputs] or list(result.outputs)
    outputs = [outputs] if isinstance(outputs, str) else list(outputs)
    for o in outputs:
        if o not in result.outputs:
            raise InputError(f"outputs: unknown output {o!r}; the response has {', '.join(result.outputs)}")
    have = [float(k) for k in result.orders]
    orders = have if orders is None else [float(k) for k in np.atleast_1d(orders)]
    for k in orders:
        if k not in have:
            raise InputError(f"orders: the response has no order {k:g}; it has {', '.join(f'{h:g}' for h in have)}")
    fig, axes, one_row = _axes(ax, len(orders), per="order", figsize=(7.5, 2.6 * len(orders) + 0.6), sharex=True)
    units = [result.units[result.outputs.index(o)] for o in outputs]
    for a, k in zip(_rows(axes[:, 0], one_row, len(orders)), orders):
        j = have.index(k)
        for o, unit in zip(outputs, units):
            label = f"{o}, order {k:g} [{unit}]" if one_row else f"{o} [{unit}]"
            a.semilogy(result.rpm, np.abs(result.values[:, j, result.outputs.index(o)]), label=label)
        if not one_row:
            a.set_title(f"order {k:g} ({k:g} × rpm / 60 Hz)", fontsize=9)
            a.set_ylabel(f"amplitude [{_shared_unit(units)}]")
    if one_row:
        axes[0, 0].set_ylabel(f"amplitude [{_shared_unit(units)}]")
    for a in axes[:, 0]:
        a.grid(which="both", alpha=0.3)
    axes[-1, 0].set_xlabel("engine speed [rpm]")
    _legend(fig, axes, ax is not None)
    if ax is None:
        fig.suptitle(title or "Engine-order response", fontsize=TITLE_SIZE)
    return fig


ROLE_STYLE = {  # colour, line width, fill
    "ground": ("0.35", 1.0, None), "wheel": ("0.15", 1.6, None), "suspension": ("tab:green", 2.0, None),
    "sprung": ("tab:blue", 1.5, "#cfe0f3"), "powertrain": ("tab:orange", 1.5, "#fde0c2"),
    "swingarm": ("tab:purple", 2.5, None), "isolator": ("tab:red", 2.5, None), "seat": ("k", 1.0, "k"),
    "cg": ("tab:blue", 1.0, "tab:blue"),
}


def _draw_outline(a, parts, ghost=False):
    import matplotlib.patches as mp

    for part in parts:
        colour, lw, fill = ROLE_STYLE[part.role]
        if ghost:
            colour, fill, lw = "0.8", None, 0.8
        if part.kind == "circle":
            c = part.points[0]
            a.add_patch(mp.Circle(c, part.radius, fill=fill is not None, facecolor=fill or "none",
                                  edgecolor=colour, lw=lw))
        elif part.kind == "polygon":
            a.add_patch(mp.Polygon(part.points, closed=True, facecolor=fill or "none", edgecolor=colour,
                                   lw=lw, alpha=0.9 if fill else 1.0))
        else:
            a.plot(part.points[:, 0], part.points[:, 1], color=colour, lw=lw, solid_capstyle="round")


def plot_mode_outlines(model, result=None, title=None, cols=2):
    """Each mode drawn on a side view of the bike (grey: at rest), displaced to its largest
    amplitude (:mod:`isoride.present.outline`)."""
    from .outline import DRAWN_AMPLITUDE, mode_scale, outline

    result = model.modal() if result is None else result
    n = len(result.undamped_hz)
    rows = int(np.ceil(n / cols))
    fig, axes = figure(rows, cols, figsize=(4.6 * cols, 2.45 * rows + 0.7))
    rest = outline(model)
    xs = np.concatenate([p.points[:, 0] for p in rest])
    for k in range(rows * cols):
        a = axes[k // cols, k % cols]
        a.set_axis_off()
        if k >= n:
            continue
        shape = result.mode_shapes[k]
        _draw_outline(a, rest, ghost=True)
        _draw_outline(a, outline(model, shape, mode_scale(model, shape)))
        a.set_aspect("equal")
        a.set_xlim(xs.min() - 0.12, xs.max() + 0.12)
        a.set_ylim(-0.05, 1.15)
        desc = result.description[k]
        a.set_title(f"mode {k + 1}: {result.undamped_hz[k]:.2f} Hz, ζ = {result.damping_ratio[k]:.3f}\n"
                    f"{_wrap(desc, 60)}", fontsize=8)
    fig.suptitle(title or "Natural modes on the bike's outline (grey: at rest; largest displacement "
                 f"drawn as {100 * DRAWN_AMPLITUDE:.0f} cm)", fontsize=TITLE_SIZE)
    return fig


def _wrap(text, width):
    import textwrap

    return "\n".join(textwrap.wrap(text, width)[:2])


def plot_bands(bands_by_case, title=None):
    """One-third-octave band values of the weighted seat acceleration, per axis, for each case
    ({label: {axis: BandValues}})."""
    axes_names = list(next(iter(bands_by_case.values())))
    fig, axes = figure(len(axes_names), 1, sharex=True, figsize=(9.5, 2.0 * len(axes_names) + 1.0))
    width = 0.8 / len(bands_by_case)
    units = {"vertical": "m/s²", "fore-aft": "m/s²", "pitch": "rad/s²"}
    for a, axis in zip(axes[:, 0], axes_names):
        for c, (label, bands) in enumerate(bands_by_case.items()):
            b = bands[axis]
            x = np.arange(len(b.centre_hz)) + (c - (len(bands_by_case) - 1) / 2) * width
            a.bar(x, b.rms, width, label=label)
        a.set_ylabel(f"{axis} a_w\n[{units.get(axis, '')}]", fontsize=8)
        a.grid(axis="y", alpha=0.3)
    first = next(iter(bands_by_case.values()))[axes_names[0]]
    axes[-1, 0].set_xticks(np.arange(len(first.centre_hz)), first.nominal, rotation=90, fontsize=7)
    axes[-1, 0].set_xlabel("one-third-octave band centre [Hz]")
    _legend(fig, axes, False)
    fig.suptitle(title or "Weighted seat acceleration per one-third-octave band", fontsize=TITLE_SIZE)
    return fig
