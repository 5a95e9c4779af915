"""Kinetic energy T, potential energy V and Rayleigh dissipation D of a mechanism.

Built from the model's description alone (:class:`isoride.core.mechanism.Mechanism`):

- every body (and connector node) adds ``m (xdot**2 + ydot**2) / 2 + I gammadot**2 / 2`` for
  the motion of its CoM, its own DOFs or, for a body fixed by a joint, the motion of the
  point it is fixed to;
- a point at r from a body's CoM moves by (u - r_y gamma, v + r_x gamma) for small motions;
- every connector axis is a linear spring with a damper beside it, acting on one scalar
  elongation ``e = n . (u_start - u_end)``, linear in the coordinates and the road inputs:
  ``V += k e**2 / 2`` and ``D += c edot**2 / 2``.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from isoride.core.errors import KernelError
from isoride.core.mechanism import ROADS, Mechanism
from isoride.core.topology import Topology

__all__ = ["Energies", "Connector", "DerivationError", "energies", "coordinates", "INPUTS", "rate",
           "Kinematics"]

INPUTS = tuple(ROADS.values())  # road displacement under the front and the rear tyre


class DerivationError(KernelError):
    """A topology's energies or signals do not give the linear model the kernels need: names
    the topology and the term, equation or output at fault."""


@dataclass(frozen=True)
class Coordinates:
    q: tuple       # displacements, in DOF order
    qd: tuple      # their rates
    u: tuple       # road inputs (front, rear)
    ud: tuple      # their rates


@dataclass(frozen=True)
class Connector:
    """One spring-damper stage along one axis (an isolator has two: "isolator 1 x", "... y")."""

    name: str
    k: sp.Expr
    c: sp.Expr
    elongation: sp.Expr  # in the topology's coordinates and the road inputs
    direction: tuple = (sp.S.Zero, sp.S.One)   # unit vector of its axis, frame axes


@dataclass(frozen=True)
class Energies:
    topology: Topology
    coords: Coordinates
    params: tuple        # sympy symbols, in the topology's parameter order
    T: sp.Expr
    V: sp.Expr
    D: sp.Expr
    connectors: tuple    # Connector, for the outputs, the documentation and the paper check
    kinematics: "Kinematics" = None


def coordinates(dofs) -> Coordinates:
    return Coordinates(
        q=tuple(sp.Symbol(d, real=True) for d in dofs),
        qd=tuple(sp.Symbol(f"{d}_dot", real=True) for d in dofs),
        u=tuple(sp.Symbol(u, real=True) for u in INPUTS),
        ud=tuple(sp.Symbol(f"{u}_dot", real=True) for u in INPUTS),
    )


def rate(expr, c: Coordinates):
    """Time derivative of an expression linear in displacements and inputs."""
    return sum((sp.diff(expr, a) * b for a, b in zip(c.q + c.u, c.qd + c.ud)), sp.S.Zero)


def point(translation, rotation, r):
    """Small displacement of the point at ``r`` on a body that translates and rotates."""
    (u, v), (rx, ry) = translation, r
    return (u - ry * rotation, v + rx * rotation)


class Kinematics:
    """Displacements of bodies and points of a mechanism, in its coordinates."""

    def __init__(self, mech: Mechanism, params: dict, coords: Coordinates):
        self.mech, self.P, self.coords = mech, params, coords
        self.symbol = dict(zip((d.name for d in mech.dofs), coords.q))
        self._motion = {}

    def expr(self, text: str):
        """A description's expression of parameter names (``"p - b"``, ``"iso1_angle + pi/2"``)."""
        return sp.sympify(text, locals={**self.P, "pi": sp.pi})

    def motion(self, name: str) -> tuple:
        """(x, y, rotation) of a body's CoM."""
        if name not in self._motion:
            joint = next((j for j in self.mech.joints if j.body == name), None)
            if joint is not None:
                parent, _ = joint.to.split(".", 1)
                self._motion[name] = (*self.end(joint.to), self.motion(parent)[2])
            else:
                own = {d.motion: self.symbol[d.name] for d in self.mech.body(name).dofs}
                self._motion[name] = tuple(own.get(m, sp.S.Zero) for m in ("x", "y", "rotation"))
        return self._motion[name]

    def end(self, ref: str, vertical_only: bool = False) -> tuple:
        """(x, y) displacement of a connector end: ``body``, ``body.point`` or a road input."""
        if ref in ROADS:
            return (sp.S.Zero, sp.Symbol(ROADS[ref], real=True))
        name, _, pt = ref.partition(".")
        x, y, rot = self.motion(name)
        r = tuple(self.expr(s) for s in self.mech.body(name).point(pt)) if pt else (sp.S.Zero, sp.S.Zero)
        u, v = point((x, y), rot, r)
        return (sp.S.Zero if vertical_only else u, v)


def _stages(kin: Kinematics, con, P) -> list:
    """The spring-damper stages (Connector) of one connector of the description."""
    start = kin.end(con.start)
    end = kin.end(con.end, vertical_only=con.paper_kinematics)
    rel = (start[0] - end[0], start[1] - end[1])
    out = []
    for axis in con.axes:
        angle = kin.expr(axis.angle)
        n = (sp.cos(angle), sp.sin(angle))
        name = f"{con.name} {axis.label}" if axis.label else con.name
        if con.node is None:
            out.append(Connector(name, P[axis.stiffness], P[axis.damping], n[0] * rel[0] + n[1] * rel[1], n))
            continue
        w = kin.symbol[con.node.dof]
        out.append(Connector(name, P[axis.stiffness], P[axis.damping], n[0] * start[0] + n[1] * start[1] - w, n))
        out.append(Connector(f"{con.name} node", P[con.node.stiffness], P[con.node.damping],
                             w - (n[0] * end[0] + n[1] * end[1]), n))
    return out


def energies(top: Topology) -> Energies:
    mech = top.mechanism
    P = {n: sp.Symbol(n, real=True) for n in top.parameter_names}
    coords = coordinates(mech.dof_names)
    kin = Kinematics(mech, P, coords)
    speed = dict(zip(coords.q, coords.qd))

    def dt(expr):
        return sum((sp.diff(expr, q) * speed[q] for q in expr.free_symbols if q in speed), sp.S.Zero)

    T = sp.S.Zero
    for body in mech.bodies:
        x, y, rot = (dt(s) for s in kin.motion(body.name))
        T += P[body.mass] * (x**2 + y**2) / 2
        if body.inertia is not None:
            T += P[body.inertia] * rot**2 / 2
    for con in mech.connectors:
        if con.node is not None:
            T += P[con.node.mass] * speed[kin.symbol[con.node.dof]]**2 / 2

    cs = [stage for con in mech.connectors for stage in _stages(kin, con, P)]
    V = sum((c.k * c.elongation**2 / 2 for c in cs), sp.S.Zero)
    D = sum((c.c * rate(c.elongation, coords)**2 / 2 for c in cs), sp.S.Zero)
    if mech.joints:                  # as the substitution of a constraint into T, V, D gives them
        T, V, D = (sp.expand(e) for e in (T, V, D))
    return Energies(top, coords, tuple(P[n] for n in top.parameter_names), T, V, D, tuple(cs), kin)
