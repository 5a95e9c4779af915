"""Static equilibrium: the sag under gravity (and extra steady loads), K q = F.

The coordinates are measured from the unloaded springs' free lengths, so the gravity load is
F_g = -g M t, with t the vertical translation of every body by 1 m (y, y_f, y_r, y_p = 1;
rotations and fore-aft DOFs 0): t^T M qd is the total vertical momentum. Extra loads are
named inputs held constant (``engine_m`` for a drive-torque reaction, road displacements).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from .transfer import input_signals, output_signals, select, signal_matrices

__all__ = ["G", "StaticResult", "static", "gravity_load"]

G = 9.80665                            # m/s^2, standard gravity
_VERTICAL = ("y", "y_f", "y_r", "y_p")


def gravity_load(M, dofs) -> np.ndarray:
    """Generalised gravity forces -g M t, (..., n)."""
    t = np.array([1.0 if d in _VERTICAL else 0.0 for d in dofs])
    return -G * M @ t


@dataclass(frozen=True)
class StaticResult:
    dofs: tuple
    displacement: np.ndarray          # (n,), m and rad
    isolator_deflection: np.ndarray   # (n_iso, 2): along each isolator's own x, y axes, m
    isolator_force: np.ndarray        # (n_iso, 2): force on the frame along the same axes, N
    tyre_load: np.ndarray             # (2,): front, rear, N (ground on tyre, up)
    outputs: tuple                    # every output name
    values: np.ndarray                # (n_outputs,): static value of each output

    def output(self, name) -> float:
        (i,) = select([name], self.outputs, "output")
        return float(self.values[i])

    def to_dict(self) -> dict:
        return {"dofs": list(self.dofs), "displacement": self.displacement,
                "isolator_deflection": self.isolator_deflection, "isolator_force": self.isolator_force,
                "tyre_load": self.tyre_load, "outputs": dict(zip(self.outputs, self.values))}


def static(model, loads=None, gravity=True, params=None) -> StaticResult:
    """Static equilibrium of the model.

    Parameters
    ----------
    model : Model
    loads : dict, optional
        Constant named inputs, e.g. ``{"engine_m": -120.0}`` (N*m) or ``{"road_front": 0.01}`` (m).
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
    p = model.check_params(params)
    if p.ndim != 1:
        raise InputError("static() takes one parameter vector (P,)")
    M, C, K, Bk, Bc, Cq, Cv, Ca, Du, Dud = signal_matrices(model, p)
    u = np.zeros(Bk.shape[-1])
    names = [s.name for s in input_signals(model)]
    for name, value in (loads or {}).items():
        (j,) = select([name], names, "input")
        u[j] = float(value)
    F = Bk @ u + (gravity_load(M, model.dofs) if gravity else 0.0)
    try:
        q = np.linalg.solve(K, F)
    except np.linalg.LinAlgError:
        raise InputError("the stiffness matrix is singular: no static equilibrium") from None
    values = Cq @ q + Du @ u
    outs = [s.name for s in output_signals(model)]
    n_iso = model.topology.n_isolators
    v = dict(zip(model.parameter_names, p))
    defl = np.array([[values[outs.index(f"iso{i}_d{a}")] for a in "xy"] for i in range(1, n_iso + 1)]).reshape(n_iso, 2)
    stiff = np.array([[v[f"iso{i}_k{a}"] for a in "xy"] for i in range(1, n_iso + 1)]).reshape(n_iso, 2)
    tyres = np.array([values[outs.index("tyre_front")], values[outs.index("tyre_rear")]])
    return StaticResult(model.dofs, q, defl, stiff * defl, tyres, tuple(outs), values)
