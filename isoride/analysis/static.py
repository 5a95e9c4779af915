"""Static equilibrium: the sag under gravity (and extra steady loads), K q = F.

The coordinates are measured from the unloaded springs' free lengths, so the gravity load is
F_g = -g M t, with t the vertical translation of every body by 1 m (the mechanism's
:meth:`~isoride.core.mechanism.Mechanism.unit_lift`: 1 on vertical DOFs, 0 on rotations and
fore-aft DOFs): t^T M qd is the total vertical momentum, so each body's weight comes from its
mass in M. Extra loads are named inputs held constant (``engine_m`` for a drive-torque
reaction, road displacements).
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..core.limits import check_number
from .transfer import output_signals, select, signal_matrices, signal_names

__all__ = ["G", "StaticResult", "static", "gravity_load", "unit_lift"]

G = 9.80665                            # m/s^2, standard gravity


def unit_lift(model) -> np.ndarray:
    """t (n,): the DOF vector of every mass of ``model`` moved up by 1 m."""
    return np.array(model.topology.mechanism.unit_lift(), dtype=float)


def gravity_load(M, lift) -> np.ndarray:
    """Generalised gravity forces -g M t, (..., n), for the unit lift t (:func:`unit_lift`)."""
    return -G * M @ np.asarray(lift, dtype=float)


@dataclass(frozen=True)
class StaticResult:
    dofs: tuple
    displacement: np.ndarray          # (n,), m and rad
    isolator_deflection: np.ndarray   # (n_iso, 2): along each isolator's own x, y axes, m
    isolator_force: np.ndarray        # (n_iso, 2): force on the frame along the same axes, N
    tyre_load: np.ndarray             # (2,): front, rear, N (ground on tyre, up)
    outputs: tuple                    # every output name
    values: np.ndarray                # (n_outputs,): static value of each output
    output_units: tuple = ()          # SI unit of each output
    dof_units: tuple = ()             # SI unit of each DOF (m, rad)

    def output(self, name) -> float:
        (i,) = select([name], self.outputs, "output")
        return float(self.values[i])

    def to_dict(self) -> dict:
        units = dict(zip(self.outputs, self.output_units))
        return {"dofs": list(self.dofs), "displacement": self.displacement,
                "isolator_deflection": self.isolator_deflection, "isolator_force": self.isolator_force,
                "tyre_load": self.tyre_load, "outputs": dict(zip(self.outputs, self.values)),
                "units": {"displacement": list(self.dof_units), "isolator_deflection": "m",
                          "isolator_force": "N", "tyre_load": "N",
                          "outputs": {n: units.get(n) for n in self.outputs}}}


def static(model, loads=None, gravity=True, params=None) -> StaticResult:
    """Static equilibrium of the model.

    Parameters
    ----------
    model : Model
    loads : dict, optional
        Constant named inputs, each a finite number in the input's SI unit, e.g.
        ``{"engine_m": -120.0}`` (N*m) or ``{"road_front": 0.01}`` (m).
    gravity : bool
        Include the weight of every body (standard gravity).
    params : array_like, shape (P,), optional
        One parameter vector; default: the config's.

    Returns
    -------
    StaticResult
        Tyre loads are the static parts the springs carry (their sum is the total weight
        under gravity alone).
    """
    if loads is not None and not isinstance(loads, Mapping):
        raise InputError(f"loads must be a dict of input name to value, e.g. {{'engine_m': -120.0}}, got {loads!r}")
    if not isinstance(gravity, (bool, np.bool_)):
        raise InputError(f"gravity must be True or False, got {gravity!r}")
    names = signal_names(model, "input")
    load = {}
    for name, value in (loads or {}).items():
        (j,) = select([name], names, "input")
        load[j] = check_number(value, f"loads[{name!r}]")
    p = model.check_params(params)
    if p.ndim != 1:
        raise InputError("static() takes one parameter vector (P,)")
    return equilibrium(model, p, signal_matrices(model, p), load, gravity)


def equilibrium(model, p, mats, load=None, gravity=True) -> StaticResult:
    """:func:`static` at the checked parameter vector ``p`` whose
    :func:`isoride.analysis.transfer.signal_matrices` are ``mats``, under the constant inputs
    ``load`` ({input index: value})."""
    load = load or {}
    names = signal_names(model, "input")
    M, C, K, Bk, Bc, Cq, Cv, Ca, Du, Dud = mats
    u = np.zeros(Bk.shape[-1])
    u[list(load)] = list(load.values())
    F = Bk @ u + (gravity_load(M, unit_lift(model)) if gravity else 0.0)
    try:
        with np.errstate(all="ignore"):
            q = np.linalg.solve(K, F)
            values = Cq @ q + Du @ u
    except np.linalg.LinAlgError:
        raise InputError("the stiffness matrix is singular: no static equilibrium") from None
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(values))):
        raise InputError("the static equilibrium is not finite: "
                         + (f"loads {', '.join(names[j] for j in load)} are beyond what the arithmetic resolves"
                            if load else "the model's values are unphysical"))
    signals = getattr(model, "outputs", None) or output_signals(model)
    outs = [s.name for s in signals]
    n_iso = model.topology.n_isolators
    v = dict(zip(model.parameter_names, p))
    defl = np.array([[values[outs.index(f"iso{i}_d{a}")] for a in "xy"] for i in range(1, n_iso + 1)]).reshape(n_iso, 2)
    stiff = np.array([[v[f"iso{i}_k{a}"] for a in "xy"] for i in range(1, n_iso + 1)]).reshape(n_iso, 2)
    tyres = np.array([values[outs.index("tyre_front")], values[outs.index("tyre_rear")]])
    return StaticResult(model.dofs, q, defl, stiff * defl, tyres, tuple(outs), values,
                        tuple(s.unit for s in signals), tuple(model.dof_units))
