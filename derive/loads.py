"""In-plane loads on the powertrain: generalised forces by virtual work.

A force (F_x, F_y) at the powertrain CoM and a moment M, in frame axes (x forward, y up),
do the virtual work

    dW = F_x dx_P + F_y dy_P + M dgamma_P

where (x_P, y_P, gamma_P) is the powertrain's motion written in the topology's coordinates:
its own DOFs when isolated, (-d_y theta, y + d_x theta, theta) when bolted to the sprung body
(for the rigid twin the load acts on the sprung body at the powertrain CoM). The generalised
force on DOF j is Q_j = dW/dq_j, so ``M qdd + C qd + K q = ... + B (F_x, F_y, M)`` with
B_jk = d(x_P, y_P, gamma_P)_k / dq_j.
"""
from __future__ import annotations

import sympy as sp

from isoride.core.mechanism import POWERTRAIN

from .energies import Energies

__all__ = ["LOAD_INPUTS", "load_symbols", "powertrain_motion", "load_matrix", "accelerations", "rate_of", "offset"]

LOAD_INPUTS = ("engine_fx", "engine_fy", "engine_m")


def load_symbols() -> tuple:
    """SymPy symbols of the load inputs (F_x, F_y, M), named as the inputs."""
    return tuple(sp.Symbol(n, real=True) for n in LOAD_INPUTS)


def accelerations(e: Energies) -> tuple:
    """Acceleration symbols of the topology's DOFs (``y`` -> ``y_ddot``)."""
    return tuple(sp.Symbol(f"{q.name}_ddot", real=True) for q in e.coords.q)


def offset(e: Energies) -> tuple:
    """Powertrain CoM from the sprung CoM, where the powertrain is fixed to it (zero in paper
    kinematics)."""
    joint = next((j for j in e.topology.mechanism.joints if j.body == POWERTRAIN), None)
    if joint is None:
        return (sp.S.Zero, sp.S.Zero)
    body, pt = joint.to.split(".", 1)
    return tuple(e.kinematics.expr(s) for s in e.topology.mechanism.body(body).point(pt))


def powertrain_motion(e: Energies) -> tuple:
    """(x_P, y_P, gamma_P): the powertrain CoM's displacement and rotation, topology coordinates."""
    return e.kinematics.motion(POWERTRAIN)


def rate_of(expr, frm, to):
    """Time derivative of an expression linear in the symbols ``frm`` (their rates: ``to``)."""
    return sum((sp.diff(expr, a) * b for a, b in zip(frm, to)), sp.S.Zero)


def load_matrix(e: Energies) -> sp.Matrix:
    """B (n x 3): generalised forces of (F_x, F_y, M) at the powertrain CoM, by virtual work."""
    F = load_symbols()
    work = sum((f * s for f, s in zip(F, powertrain_motion(e))), sp.S.Zero)
    Q = [sp.expand(sp.diff(work, q)) for q in e.coords.q]
    return sp.Matrix([[sp.diff(Qj, f) for f in F] for Qj in Q])
