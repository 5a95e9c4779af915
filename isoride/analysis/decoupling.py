"""Decoupling of the powertrain modes and their margin below the idle firing frequency.

The kinetic-energy share of mode r in DOF j, with a full mass matrix M, is
phi_jr (M phi_r)_j / (phi_r^T M phi_r): the shares of a mode sum to one (an entry may dip
below zero where M couples DOFs). A well-decoupled mount puts at least 90 % of each
powertrain mode's energy in its intended motion.

The powertrain modes are found by content, never by index: as many modes as the powertrain
body (from the model's mechanism) has DOFs, those with the largest share of their potential
energy in the isolators (the modes in which the powertrain moves on its mounts; a frame mode
it rides along in, such as the whole machine's bounce on its suspension, strains them little),
each given its intended motion by a one-to-one assignment to those DOFs that maximises the
summed kinetic-energy shares of the chosen modes in their DOFs. Other DOFs given (and a
LinearSystem's, which has no isolators) take the modes with the largest kinetic-energy share in
them. With a transverse crankshaft the powertrain's pitch mode is its torque-roll mode.

A four-stroke fires each cylinder once per two revolutions: the firing frequency at idle is
n_cyl * idle_rpm / 120 Hz (the mean over the cycle for an unevenly firing layout). The common
isolation target puts every powertrain mode at or below it / sqrt(2); the margin is that limit
minus the highest powertrain mode (negative: a mode above the limit).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.engine import EngineSpec, engine_of
from ..core.errors import ConfigError, InputError
from ..core.mechanism import MOTION_WORDS
from ..core.mechanism import POWERTRAIN
from ..kernels.system import LinearSystem
from .common import one_set

__all__ = ["DecouplingResult", "decoupling", "energy_shares", "isolator_energy_shares", "assign_modes",
           "powertrain_dofs", "idle_firing_hz", "MOTION_WORDS"]

STROKES = 4                  # the firing frequency assumes a four-stroke: one firing per cylinder per 2 revolutions


def energy_shares(M, phi) -> np.ndarray:
    """Kinetic-energy shares (..., n_modes, n_dofs) of the modes in the columns of ``phi``
    (..., n_dofs, n_modes), any scaling, with the mass matrix ``M`` (..., n_dofs, n_dofs)."""
    phi = np.asarray(phi, float)
    e = phi * (np.asarray(M, float) @ phi)
    return np.swapaxes(e / e.sum(axis=-2, keepdims=True), -1, -2)


def isolator_energy_shares(model, params, phi, hz=None) -> np.ndarray | None:
    """Each mode's share of its potential energy in the isolators, phi^T K_iso phi / (phi^T K phi),
    (..., n_modes) for the modes in the columns of ``phi`` (..., n_dofs, n_modes) at the parameter
    sets ``params`` (..., P); None for a model without isolators. K is linear in the isolators'
    rates ``iso<i>_k<x|y>``, so K_iso is K less K with those rates at zero (the generated kernel's
    assembly, twice: no output maps).

    With frequency-dependent mounts a mode's stiffness is that at its own frequency (``hz``,
    (..., n_modes), required then), as :func:`isoride.analysis.modal.modal` takes it: each such
    axis adds (Re K*(w) - k) (a^T phi)^2 to both the isolators' and the whole energy."""
    n_iso = model.topology.n_isolators
    if not n_iso:
        return None
    P = np.atleast_2d(np.asarray(params, float))
    bare = P.copy()
    bare[:, [model.parameter_names.index(f"iso{i}_k{a}") for i in range(1, n_iso + 1) for a in "xy"]] = 0.0
    K, K_rest = model.kernel.matrices_numpy(model.kernel_params(np.concatenate([P, bare])))[2].reshape(
        (2, P.shape[0]) + (len(model.dofs),) * 2)
    phi = np.asarray(phi, float).reshape((P.shape[0],) + np.shape(phi)[-2:])
    total = np.sum(phi * (K @ phi), axis=-2)
    strained = total - np.sum(phi * (K_rest @ phi), axis=-2)
    storage = _mount_storage(model, P, phi, hz)
    return ((strained + storage) / (total + storage)).reshape(np.shape(params)[:-1] + (phi.shape[-1],))


def _mount_storage(model, P, phi, hz):
    """sum over the frequency-dependent axes of (Re K*(w_r) - k) (a^T phi_r)^2: (B, n_modes), zero
    without such axes."""
    from .mounts import frequency_dependent_axes, mount_axes
    from .transfer import point_array

    out = np.zeros((P.shape[0], phi.shape[-1]))
    if getattr(model, "config", None) is None or not frequency_dependent_axes(model):
        return out
    if hz is None:
        raise InputError("isolator_energy_shares: a model with frequency-dependent mounts needs each mode's "
                         "frequency (hz=), at which its mounts' stiffness is taken")
    w = 2 * np.pi * np.asarray(hz, float).reshape(out.shape)
    Cq = model.kernel.module.outputs(model.kernel_params(P), point_array(model))[0]    # one batch; sets checked
    for b in range(P.shape[0]):                                                       # by the caller
        for axis in mount_axes(model, P[b], Cq[b])[0]:
            stored = np.array([complex(axis.stiffness(x)).real for x in w[b]]) - axis.k
            out[b] += stored * (axis.a @ phi[b]) ** 2
    return out


def assign_modes(share, columns, isolator_share=None) -> np.ndarray:
    """The mode (index from 0) assigned to each DOF of ``columns``: (..., len(columns)).

    The len(columns) modes with the largest ``isolator_share`` (..., n_modes) where it is given
    (:func:`isolator_energy_shares`), else with the largest summed kinetic-energy share in those
    columns of ``share`` (..., n_modes, n_dofs); each given the DOF of a one-to-one assignment
    that maximises the summed share of every chosen mode in its DOF.
    """
    from scipy.optimize import linear_sum_assignment

    share = np.asarray(share, float)
    cols = list(columns)
    lead = share.shape[:-2]
    sub = share[..., cols].reshape((math.prod(lead), share.shape[-2], len(cols)))
    strained = None if isolator_share is None else np.asarray(isolator_share, float).reshape(sub.shape[:2])
    out = np.empty((sub.shape[0], len(cols)), int)
    for b, s in enumerate(sub):
        content = s.sum(axis=-1) if strained is None else strained[b]
        chosen = np.argsort(-content, kind="stable")[:len(cols)]
        modes, dofs = linear_sum_assignment(-s[chosen])
        out[b, dofs] = chosen[modes]
    return out.reshape(lead + (len(cols),))


def powertrain_dofs(model) -> tuple:
    """``((name, motion word), ...)`` of the powertrain body's own DOFs, in DOF order ("fore-aft",
    "bounce", "pitch"); empty where the powertrain is bolted to the frame."""
    body = model.topology.mechanism.body(POWERTRAIN)
    return tuple((d.name, MOTION_WORDS[d.motion]) for d in body.dofs if d.name in model.dofs)


def idle_firing_hz(engine: EngineSpec) -> float:
    """Firing frequency at idle, Hz: n_cyl * idle_rpm / 120 for a four-stroke of the layout's cylinders.

    Raises
    ------
    ConfigError
        For ``layout = "table"``, which names no cylinders.
    """
    from .engine import cylinders

    n = len(cylinders(engine))
    if n == 0:
        raise ConfigError(engine.source, "engine.layout",
                          f"layout {engine.layout!r} names no cylinders, so it has no firing frequency")
    return n * engine.idle_rpm / (60 * STROKES / 2)


@dataclass(frozen=True)
class DecouplingResult:
    """Kinetic-energy content of every mode and the powertrain modes it identifies.

    Attributes (a batch adds a leading axis to every array)
    ------------------------------------------------------
    dofs, dof_descriptions : tuple of str
    frequency_hz : ndarray (n_modes,)
        Undamped natural frequencies, ascending, Hz.
    energy_share : ndarray (n_modes, n_dofs)
        Kinetic-energy share of each mode in each DOF; rows sum to 1.
    powertrain_dofs, powertrain_motions : tuple of str
        The powertrain's DOFs and their motions ("fore-aft", "bounce", "pitch", or the DOF's
        description for a LinearSystem); empty where it has none of its own.
    powertrain_modes : ndarray (n_powertrain,) of int
        The mode (index from 0) whose intended motion is each powertrain DOF.
    firing_hz, limit_hz : float or None
        Idle firing frequency and its / sqrt(2) limit, Hz; None without an engine.
    margin_hz : float, ndarray (B,) or None
        ``limit_hz`` minus the highest powertrain mode, Hz; None where ``note`` says why.
    note : str
        How the firing frequency was found, or why there is no margin.
    isolator_share : ndarray (n_modes,) or None
        Each mode's share of its potential energy in the isolators, which chose the powertrain
        modes (:func:`isolator_energy_shares`); None for a LinearSystem.
    """

    dofs: tuple
    dof_descriptions: tuple
    frequency_hz: np.ndarray
    energy_share: np.ndarray
    powertrain_dofs: tuple
    powertrain_motions: tuple
    powertrain_modes: np.ndarray
    firing_hz: float | None
    limit_hz: float | None
    margin_hz: float | np.ndarray | None
    note: str
    isolator_share: np.ndarray | None = None

    # --- per mode ---------------------------------------------------------------------
    @property
    def dominant(self) -> np.ndarray:
        """Index of the DOF with the largest share, per mode (n_modes,)."""
        return np.argmax(self.energy_share, axis=-1)

    @property
    def dominant_dof(self) -> np.ndarray:
        """Name of the DOF with the largest share, per mode (n_modes,)."""
        return np.asarray(self.dofs, dtype=object)[self.dominant]

    @property
    def dominant_share(self) -> np.ndarray:
        return np.take_along_axis(self.energy_share, self.dominant[..., None], -1)[..., 0]

    # --- per powertrain DOF -----------------------------------------------------------
    @property
    def _columns(self) -> list:
        return [self.dofs.index(d) for d in self.powertrain_dofs]

    @property
    def powertrain_hz(self) -> np.ndarray:
        """Frequency of each powertrain mode (n_powertrain,), Hz."""
        return np.take_along_axis(self.frequency_hz, self.powertrain_modes, -1)

    @property
    def powertrain_share(self) -> np.ndarray:
        """Share of each powertrain mode in its intended motion (n_powertrain,)."""
        rows = np.take_along_axis(self.energy_share, self.powertrain_modes[..., None], -2)   # (..., n_pt, n_dofs)
        return rows[..., np.arange(len(self._columns)), self._columns]

    def _other(self):
        """DOF index (n_powertrain,) and share of the largest share of each powertrain mode
        outside its intended motion (NaN for a model of one DOF)."""
        rows = np.take_along_axis(self.energy_share, self.powertrain_modes[..., None], -2).copy()
        for k, j in enumerate(self._columns):
            rows[..., k, j] = -np.inf
        other = np.argmax(rows, axis=-1)
        share = np.take_along_axis(rows, other[..., None], -1)[..., 0]
        return other, np.where(np.isneginf(share), np.nan, share)

    # --- output -----------------------------------------------------------------------
    def to_dict(self) -> dict:
        other, other_share = self._other()
        names = np.asarray(self.dofs, dtype=object)
        share, hz = self.powertrain_share, self.powertrain_hz
        powertrain = [{"dof": d, "motion": m, "mode": self.powertrain_modes[..., k] + 1,
                       "frequency_hz": hz[..., k], "share": share[..., k],
                       "other_dof": names[other[..., k]], "other_share": other_share[..., k]}
                      for k, (d, m) in enumerate(zip(self.powertrain_dofs, self.powertrain_motions))]
        return {"dofs": list(self.dofs), "frequency_hz": self.frequency_hz, "energy_share": self.energy_share,
                "dominant_dof": self.dominant_dof, "dominant_share": self.dominant_share,
                "powertrain": powertrain, "firing_hz": self.firing_hz, "limit_hz": self.limit_hz,
                "margin_hz": self.margin_hz, "note": self.note, "isolator_share": self.isolator_share,
                "units": {"frequency_hz": "Hz", "energy_share": "1", "dominant_share": "1", "isolator_share": "1",
                          "powertrain": {"frequency_hz": "Hz", "share": "1", "other_share": "1"},
                          "firing_hz": "Hz", "limit_hz": "Hz", "margin_hz": "Hz"}}

    def mode_columns(self):
        """Per-mode CSV columns beside the modal table's: the dominant share, and for each
        powertrain DOF ``intended_<dof>``, the share of the mode intended for it (NaN in the others)."""
        from ..core.units import column

        one_set(self.frequency_hz, 1, "a CSV holds")
        header = [column("dominant_share", "1"), *(column(f"intended_{d}", "1") for d in self.powertrain_dofs)]
        n = self.frequency_hz.shape[-1]
        intended = np.full((n, len(self.powertrain_dofs)), np.nan)
        for k, (r, s) in enumerate(zip(self.powertrain_modes, self.powertrain_share)):
            intended[r, k] = s
        rows = [[d, *row] for d, row in zip(self.dominant_share, intended)]
        if self.isolator_share is not None:
            header.append(column("isolator_share", "1"))
            rows = [[*row, e] for row, e in zip(rows, self.isolator_share)]
        return header, rows

    def csv_rows(self):
        from ..core.units import column

        extra_header, extra = self.mode_columns()
        header = ["mode", column("undamped", "Hz"), *(column(f"energy_{d}", "1") for d in self.dofs), *extra_header]
        return header, [[k + 1, f, *e, *x]
                        for k, (f, e, x) in enumerate(zip(self.frequency_hz, self.energy_share, extra))]

    def table(self) -> str:
        """The powertrain modes (intended motion, frequency, share, largest other share) and the
        firing margin, for one parameter set."""
        one_set(self.frequency_hz, 1, "a table shows")
        lines = ["Powertrain modes, assigned by kinetic-energy share in the powertrain's DOFs" if self.isolator_share is None
                 else "Powertrain modes: those that strain the isolators most (isolators %: their share of the mode's "
                      "potential energy), each assigned its motion by kinetic-energy share"]
        if not self.powertrain_dofs:
            lines.append("  none: the powertrain has no DOFs of its own")
        else:
            other, other_share = self._other()
            intended = [f"{m} ({d})" for d, m in zip(self.powertrain_dofs, self.powertrain_motions)]
            w = max(16, *map(len, intended))
            strained = self.isolator_share is not None
            lines.append(f"{'intended motion':<{w}} {'mode':>4} {'undamped Hz':>12} {'share %':>8}  "
                         + (f"{'isolators %':>11}  " if strained else "") + "largest other share")
            for k, text in enumerate(intended):
                j, r = int(other[k]), int(self.powertrain_modes[k])
                lines.append(f"{text:<{w}} {r + 1:>4} {self.powertrain_hz[k]:>12.3f} "
                             f"{100 * self.powertrain_share[k]:>8.1f}  "
                             + (f"{100 * self.isolator_share[r]:>11.1f}  " if strained else "")
                             + f"{self.dof_descriptions[j]} ({self.dofs[j]}) {100 * other_share[k]:.1f} %")
        if self.margin_hz is None:
            lines.append(f"Firing margin: none ({self.note})")
        else:
            lines.append(f"Firing margin: {self.margin_hz:.3f} Hz, the highest powertrain mode "
                         f"{np.max(self.powertrain_hz):.3f} Hz against {self.limit_hz:.3f} Hz = idle firing "
                         f"{self.firing_hz:.3f} Hz / sqrt(2) ({self.note})")
        return "\n".join(lines)


def _engine(model_or_system, engine):
    """(EngineSpec or None, why there is none)."""
    if engine is not None:
        if not isinstance(engine, EngineSpec):
            raise InputError(f"engine must be an EngineSpec (isoride.core.engine.parse_engine of an [engine] "
                             f"table) or None for the config's, got {engine!r}")
        return engine, ""
    if isinstance(model_or_system, LinearSystem):
        return None, "a LinearSystem has no engine: pass engine="
    if "engine" not in (getattr(model_or_system.config, "raw", None) or {}):
        return None, "the config has no [engine] table"
    return engine_of(model_or_system.config), ""


def _powertrain(model_or_system, powertrain):
    """(DOF names, motions) of the powertrain's DOFs: the model's powertrain body's, or those given."""
    dofs = tuple(model_or_system.dofs)
    if powertrain is None:
        if isinstance(model_or_system, LinearSystem):
            return (), ()
        pairs = powertrain_dofs(model_or_system)
        return tuple(n for n, _ in pairs), tuple(m for _, m in pairs)
    try:
        names = [powertrain] if isinstance(powertrain, str) else list(powertrain)
    except TypeError:
        names = None
    if names is None or not all(isinstance(n, str) for n in names):
        raise InputError(f"powertrain must name distinct DOFs of {', '.join(dofs)} (a name or a list of them), "
                         f"got {powertrain!r}")
    unknown = [n for n in names if n not in dofs]
    if unknown or len(set(names)) != len(names):
        raise InputError(f"powertrain must name distinct DOFs of {', '.join(dofs)}, got {names!r}")
    names = [d for d in dofs if d in names]                                # DOF order
    if isinstance(model_or_system, LinearSystem):
        motions = [model_or_system.dof_descriptions[dofs.index(n)] for n in names]
    else:
        by_name = {d.name: MOTION_WORDS[d.motion] for d in model_or_system.topology.mechanism.dofs}
        motions = [by_name[n] for n in names]
    return tuple(names), tuple(motions)


def decoupling(model_or_system, params=None, powertrain=None, engine=None, route="auto",
               threads=None) -> DecouplingResult:
    """Kinetic-energy shares of every mode, the powertrain modes and the idle firing margin.

    Parameters
    ----------
    model_or_system : Model or LinearSystem
    params : array_like, optional
        One parameter vector (P,) or a batch (B, P), SI, as for :func:`isoride.analysis.modal.modal`.
    powertrain : sequence of str, optional
        The DOFs whose modes are assigned; default the model's powertrain body's (none for a
        LinearSystem). The modes of the powertrain body's DOFs are those that strain the
        isolators most; of other DOFs, those with the most kinetic energy in them.
    engine : EngineSpec, optional
        Default: the config's ``[engine]`` table, where it has one.
    route, threads
        As for :func:`isoride.analysis.modal.modal`.

    Returns
    -------
    DecouplingResult
        ``margin_hz`` None (``note`` says why) without an engine, for an engine with no
        cylinders (``layout = "table"``) or a powertrain with no DOFs of its own.
    """
    from .modal import modal

    names, motions = _powertrain(model_or_system, powertrain)
    spec, note = _engine(model_or_system, engine)
    modes = modal(model_or_system, params=params, route=route, threads=threads)
    dofs = tuple(model_or_system.dofs)
    share = modes.energy_distribution
    f = modes.undamped_hz
    strained = None                 # the isolators' energy picks the powertrain body's own modes
    if names and not isinstance(model_or_system, LinearSystem) and names == _powertrain(model_or_system, None)[0]:
        p = model_or_system.check_params(params, restrained=False)      # (modal() refused a free set)
        strained = isolator_energy_shares(model_or_system, p, np.swapaxes(np.asarray(modes.mode_shapes), -1, -2), f)
    assigned = assign_modes(share, [dofs.index(n) for n in names], strained)
    firing = limit = margin = None
    if spec is not None:
        from .engine import cylinders

        try:
            firing = idle_firing_hz(spec)
        except ConfigError as exc:
            note = exc.problem
        else:
            limit = firing / math.sqrt(2)
            n_cyl = len(cylinders(spec))
            note = (f"{spec.layout} layout, {n_cyl} cylinder{'s' if n_cyl > 1 else ''}, four-stroke, idle "
                    f"{spec.idle_rpm:g} rpm" if names else "the powertrain has no DOFs of its own")
    if limit is not None and names:
        top = np.take_along_axis(f, assigned, -1).max(axis=-1)
        margin = limit - top if np.ndim(top) else float(limit - top)
    return DecouplingResult(dofs, tuple(model_or_system.dof_descriptions), f, share, names, motions, assigned,
                            firing, limit, margin, note, strained)
