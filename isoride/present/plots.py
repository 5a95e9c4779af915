"""Matplotlib figures for the results (non-interactive backend). Each function takes a
result object and returns the figure it drew on."""
from __future__ import annotations

import numpy as np

from ..core.errors import InputError, MissingDependency

__all__ = ["plot_modes", "plot_frf", "plot_psd", "plot_time", "figure"]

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


def _axes(ax, n, **kw):
    """(figure, axes (n, 1)): new ones, or the caller's ``ax`` (one Axes for n = 1, or n Axes)."""
    if ax is None:
        return figure(n, 1, **kw)
    axes = np.atleast_1d(np.asarray(ax, dtype=object)).ravel()
    if axes.size != n:
        raise InputError(f"ax must hold {n} Axes (one per DOF drawn), got {axes.size}")
    return axes[0].figure, axes.reshape(n, 1)


def _label(dof, unit):
    return f"{dof} [{unit}]"


def plot_modes(result, ax=None):
    """Mode shapes as bars over the DOFs (as the paper's Fig. 2); on one given Axes, as lines."""
    n = len(result.undamped_hz)
    if ax is not None and not np.iterable(ax):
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
    x = np.arange(1, len(result.dofs) + 1)
    for k in range(rows * cols):
        a = axes[k // cols, k % cols]
        if k >= n:
            a.axis("off")
            continue
        a.bar(x, result.mode_shapes[k], color="tab:blue")
        a.axhline(0, color="k", lw=0.6)
        a.set_ylim(-1.15, 1.15)
        a.set_title(f"mode {k + 1}: {result.undamped_hz[k]:.2f} Hz", fontsize=9)
        a.set_xticks(x, [f"{i}\n{d}" for i, d in zip(x, result.dofs)], fontsize=7)
        a.set_ylabel("amplitude [-]", fontsize=8)
        a.grid(alpha=0.3)
    fig.suptitle("Natural modes (largest component +1)")
    return fig


def plot_frf(result, dofs=None, ax=None, title=None):
    """|FRF| of the chosen DOFs, each to the front and the rear input (or wheelbase-filtered)."""
    dofs = list(dofs or result.dofs)
    fig, axes = _axes(ax, len(dofs), sharex=True)
    for a, d in zip(axes[:, 0], dofs):
        i = result.dofs.index(d)
        if result.filtered:
            a.loglog(result.f_hz, np.abs(result.values[:, i]), label=f"V = {result.speed:g} m/s")
        else:
            for j, (label, ls) in INPUT_STYLE.items():
                a.loglog(result.f_hz, np.abs(result.values[:, i, j]), ls, label=label)
        a.set_ylabel(_label(d, result.unit(i)))
        a.grid(which="both", alpha=0.3)
        a.legend(fontsize=8)
    axes[-1, 0].set_xlabel("frequency [Hz]")
    if ax is None:
        fig.suptitle(title or f"{result.kind.capitalize()} transmissibility")
    return fig


def plot_psd(result, dofs=None, ax=None, label=None, others=(), title=None):
    """Acceleration PSD of the chosen DOFs; ``others`` adds (result, label) curves beside it."""
    dofs = list(dofs or result.dofs)
    fig, axes = _axes(ax, len(dofs), sharex=True)
    curves = [(result, label or f"{result.speed:g} m/s")] + list(others)
    for a, d in zip(axes[:, 0], dofs):
        for k, (res, lab) in enumerate(curves):
            if d not in res.dofs:
                continue
            i = res.dofs.index(d)
            a.semilogx(res.f_hz, res.values[:, i], "-" if k == 0 else "--", label=lab)
        i = result.dofs.index(d)
        a.set_ylabel(f"{d} [{result.unit(i)}]", fontsize=8)
        a.grid(which="both", alpha=0.3)
        a.legend(fontsize=8)
    axes[-1, 0].set_xlabel("frequency [Hz]")
    if ax is None:
        fig.suptitle(title or f"Acceleration PSD, {result.road.label}")
    return fig


ROAD_SEEN = {"y": 0, "y_f": 0, "y_p": 0, "y_r": 1}   # which tyre's road a vertical DOF is drawn against


def plot_time(result, dofs=None, ax=None, title=None):
    """Displacements against time (rotations in degrees); vertical DOFs beside the road under
    their tyre (the rear hop beside the rear input)."""
    dofs = list(dofs or result.dofs)
    fig, axes = _axes(ax, len(dofs), sharex=True)
    for a, d in zip(axes[:, 0], dofs):
        i = result.dofs.index(d)
        if result.dof_units[i] == "rad":
            a.plot(result.t, np.degrees(result.displacement[:, i]), label=d)
            a.set_ylabel(f"{d} [deg]")
        else:
            a.plot(result.t, 1e3 * result.displacement[:, i], label=d)
            if d in ROAD_SEEN:
                j = ROAD_SEEN[d]
                a.plot(result.t, 1e3 * result.road[:, j], ":", color="0.5", label=f"road, {('front', 'rear')[j]}")
            a.set_ylabel(f"{d} [mm]")
        a.grid(alpha=0.3)
        a.legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    if ax is None:
        fig.suptitle(title or "Time response")
    return fig
