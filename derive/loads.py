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

from .energies import Energies, coordinates
from isoride.core.topology import ISOLATED_DOFS

__all__ = ["LOAD_INPUTS", "load_symbols", "powertrain_motion", "to_topology", "load_matrix",
           "accelerations", "rate_of"]

LOAD_INPUTS = ("engine_fx", "engine_fy", "engine_m")


def load_symbols() -> tuple:
    """SymPy symbols of the load inputs (F_x, F_y, M), named as the inputs."""
    return tuple(sp.Symbol(n, real=True) for n in LOAD_INPUTS)


def accelerations(e: Energies) -> tuple:
    """Acceleration symbols of the topology's DOFs (``y`` -> ``y_ddot``)."""
    return tuple(sp.Symbol(f"{q.name}_ddot", real=True) for q in e.coords.q)


def offset(e: Energies) -> tuple:
    """Powertrain CoM from the sprung CoM (zero in paper kinematics)."""
    if not e.topology.has_cg_offset:
        return (sp.S.Zero, sp.S.Zero)
    P = dict(zip(e.topology.parameter_names, e.params))
    return (P["d_x"], P["d_y"])


def to_topology(expr, e: Energies):
    """Write an expression of the full (isolated) coordinates and rates in the topology's.

    For a rigid powertrain the constraint x_p = -d_y theta, y_p = y + d_x theta,
    gamma = theta (and its rates and accelerations) is substituted.
    """
    if e.topology.isolated:
        return expr
    full = coordinates(ISOLATED_DOFS)
    acc = tuple(sp.Symbol(f"{q}_ddot", real=True) for q in ISOLATED_DOFS)
    d = offset(e)
    sub = {}
    for level in (full.q, full.qd, acc):
        y, th = level[0], level[1]
        sub[level[5]] = -d[1] * th
        sub[level[6]] = y + d[0] * th
        sub[level[7]] = th
    return sp.expand(sp.sympify(expr).xreplace(sub))


def powertrain_motion(e: Energies) -> tuple:
    """(x_P, y_P, gamma_P): the powertrain CoM's displacement and rotation, topology coordinates."""
    full = coordinates(ISOLATED_DOFS)
    return tuple(to_topology(s, e) for s in full.q[5:8])


def rate_of(expr, frm, to):
    """Time derivative of an expression linear in the symbols ``frm`` (their rates: ``to``)."""
    return sum((sp.diff(expr, a) * b for a, b in zip(frm, to)), sp.S.Zero)


def load_matrix(e: Energies) -> sp.Matrix:
    """B (n x 3): generalised forces of (F_x, F_y, M) at the powertrain CoM, by virtual work."""
    F = load_symbols()
    work = sum((f * s for f, s in zip(F, powertrain_motion(e))), sp.S.Zero)
    Q = [sp.expand(sp.diff(work, q)) for q in e.coords.q]
    return sp.Matrix([[sp.diff(Qj, f) for f in F] for Qj in Q])
