"""The model as data: bodies, their points, joints and connectors.

A :class:`Mechanism` is everything the derivation needs to build the kinetic energy T, the
potential energy V and the dissipation D; it holds no numbers, only parameter names (the
values come from the config, through the spec). The derivation (``derive/energies.py``)
reads nothing else.

- A **body** is a planar rigid body or a point mass: its mass, its pitch inertia (if it
  rotates), the in-plane motions it has as DOFs (``x``, ``y``, ``rotation``, each with the
  DOF's name and a description) and its named points, from its CoM, as sums of length
  parameters (``"p - b"``). A motion a body lacks is zero.
- A **joint** fixes a body to a point of another: its motions are then the other body's
  motion at that point (the rigid-mount twin is a joint, not a separate model).
- A **connector** is a linear spring with a damper beside it between two ends (``body`` for
  its CoM, ``body.point``, or a road input ``road.front``), along one axis or a pair of
  axes, each at an angle (an expression of parameters) with its own stiffness and damping.
  The elongation along an axis of direction n is n . (u_from - u_to). A connector may own a
  DOF: a ``node`` mass between two spring-damper stages in series along its one axis. The
  ``paper_kinematics`` option keeps the paper's simplified isolator (Eqs. 1-8): the ``to``
  end moves only up, y + x theta.

The paper's motorcycle (:func:`standard_mechanism`) is built from the three switches of a
:class:`~isoride.core.topology.Topology`; a config's ``[[bodies]]`` and ``[[connectors]]``
tables add to it (:class:`Extras`, read by :mod:`isoride.core.extras`). This module is pure
Python: the runtime and the derivation both use it.
"""
from __future__ import annotations

import hashlib
import json
import re
from dataclasses import asdict, dataclass

__all__ = ["MOTIONS", "Dof", "Body", "Axis", "Node", "Connector", "Joint", "Mechanism", "Extras",
           "ExtraBody", "ExtraConnector", "standard_mechanism", "ROADS", "FRAME", "POWERTRAIN", "MOTION_WORDS"]

MOTIONS = ("x", "y", "rotation")
ROADS = {"road.front": "u_f", "road.rear": "u_r"}   # road inputs: vertical displacement under the tyres
FRAME = "sprung"              # the body whose points are the comfort and point outputs
POWERTRAIN = "powertrain"     # the body the engine loads act on (at its CoM)
UNITS = {"x": "m", "y": "m", "rotation": "rad"}
MOTION_WORDS = {"x": "fore-aft", "y": "bounce", "rotation": "pitch"}


@dataclass(frozen=True)
class Dof:
    name: str
    motion: str               # "x", "y" or "rotation"
    description: str

    @property
    def unit(self) -> str:
        return UNITS[self.motion]


@dataclass(frozen=True)
class Body:
    name: str
    mass: str                 # parameter name
    inertia: str | None       # parameter name; None for a point mass
    dofs: tuple               # Dof, in DOF order
    points: tuple = ()        # (name, (x expression, y expression)) from the CoM
    description: str = ""

    def point(self, name: str) -> tuple:
        for n, xy in self.points:
            if n == name:
                return xy
        raise KeyError(f"body {self.name} has no point {name!r}")


@dataclass(frozen=True)
class Axis:
    angle: str                # expression of parameters, counter-clockwise from forward
    stiffness: str            # parameter name
    damping: str              # parameter name
    label: str = ""           # "x", "y" for a pair of axes


@dataclass(frozen=True)
class Node:
    """A mass between two spring-damper stages in series along a connector's one axis: the
    ``from`` end, the connector's own stiffness and damping, the node, these, the ``to`` end.
    Its DOF is its displacement along the axis."""

    dof: str
    mass: str
    stiffness: str
    damping: str
    description: str = ""


@dataclass(frozen=True)
class Connector:
    name: str
    start: str                # "body", "body.point" or a road input
    end: str
    axes: tuple               # Axis
    paper_kinematics: bool = False
    node: Node | None = None
    description: str = ""


@dataclass(frozen=True)
class Joint:
    body: str                 # the body fixed ...
    to: str                   # ... to this point of another body ("sprung.powertrain_cg")


@dataclass(frozen=True)
class Mechanism:
    bodies: tuple
    connectors: tuple
    joints: tuple = ()

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise KeyError(f"no body {name!r}")

    def connector(self, name: str) -> Connector:
        for c in self.connectors:
            if c.name == name:
                return c
        raise KeyError(f"no connector {name!r}")

    @property
    def jointed(self) -> set:
        return {j.body for j in self.joints}

    @property
    def dofs(self) -> tuple:
        """Every DOF, in kernel order: the free bodies' in body order, then the connectors' nodes."""
        out = [d for b in self.bodies if b.name not in self.jointed for d in b.dofs]
        out += [Dof(c.node.dof, "x", c.node.description or f"{c.name}: node displacement along its axis")
                for c in self.connectors if c.node is not None]
        return tuple(out)

    @property
    def dof_names(self) -> tuple:
        return tuple(d.name for d in self.dofs)

    @property
    def dof_units(self) -> tuple:
        return tuple(d.unit for d in self.dofs)

    @property
    def dof_descriptions(self) -> tuple:
        return tuple(d.description for d in self.dofs)

    def unit_lift(self) -> tuple:
        """The DOF vector of every mass moved up by 1 m (gravity's load is -g M t): 1 on the
        vertical DOFs of free bodies and on nodes of vertical connectors, else 0."""
        out = [1.0 if d.motion == "y" else 0.0 for b in self.bodies if b.name not in self.jointed for d in b.dofs]
        out += [1.0 if c.axes[0].angle == "pi/2" else 0.0 for c in self.connectors if c.node is not None]
        return tuple(out)


# --- what a config adds ---------------------------------------------------------------------

@dataclass(frozen=True)
class ExtraBody:
    """A body a config adds (``[[bodies]]``); its parameters are ``m_<name>`` (and ``I_<name>``)."""

    name: str
    dofs: tuple               # (motion, DOF name), in order
    description: str = ""

    @property
    def rotates(self) -> bool:
        return any(m == "rotation" for m, _ in self.dofs)


@dataclass(frozen=True)
class ExtraConnector:
    """A connector a config adds (``[[connectors]]``): from a body's CoM to a point of another
    body at ``<name>_x``, ``<name>_y`` from its CoM, along ``direction`` ("x" or "y"), with
    ``k_<name>``, ``c_<name>``, and optionally a node (``m_<name>_node``, ``k_<name>_node``,
    ``c_<name>_node``)."""

    name: str
    start: str
    end: str
    direction: str
    node: bool = False
    description: str = ""


@dataclass(frozen=True)
class Extras:
    bodies: tuple = ()
    connectors: tuple = ()

    def __bool__(self):
        return bool(self.bodies or self.connectors)

    @classmethod
    def from_json(cls, text: str) -> "Extras":
        """The inverse of :meth:`structure` (a generated kernel's ``EXTRAS``)."""
        doc = json.loads(text)
        return cls(tuple(ExtraBody(b["name"], tuple(tuple(d) for d in b["dofs"]), b["description"]) for b in doc["bodies"]),
                   tuple(ExtraConnector(**c) for c in doc["connectors"]))

    def structure(self) -> str:
        """Canonical text of the structure (no values): the kernel key's part from the config."""
        return json.dumps(asdict(self), sort_keys=True, separators=(",", ":"))

    @property
    def tag(self) -> str:
        """Readable and unique: ``rider_3fa9c1`` (added body names, then 6 hex digits of the
        structure's SHA-256)."""
        names = [b.name for b in self.bodies] or [c.name for c in self.connectors]
        slug = "_".join(names)[:24].strip("_")
        return f"{slug}_{hashlib.sha256(self.structure().encode()).hexdigest()[:6]}"


def extra_parameters(extras: Extras) -> list:
    """(name, kind, path, description) of every parameter the extras bring, in kernel order."""
    out = []
    for i, b in enumerate(extras.bodies):
        what = b.name
        out.append((f"m_{b.name}", "mass", f"bodies[{i}].mass", f"{what}: mass"))
        if b.rotates:
            out.append((f"I_{b.name}", "inertia", f"bodies[{i}].inertia", f"{what}: pitch inertia about its CoM"))
    for j, c in enumerate(extras.connectors):
        what = c.name
        out += [(f"{c.name}_x", "length", f"connectors[{j}].position[0]", f"{what}: attachment on {c.end}, forward of its CoM"),
                (f"{c.name}_y", "length", f"connectors[{j}].position[1]", f"{what}: attachment on {c.end}, up from its CoM"),
                (f"k_{c.name}", "stiffness", f"connectors[{j}].stiffness", f"{what}: stiffness along {c.direction}"),
                (f"c_{c.name}", "damping", f"connectors[{j}].damping", f"{what}: damping along {c.direction}")]
        if c.node:
            out += [(f"m_{c.name}_node", "mass", f"connectors[{j}].node.mass", f"{what}: node mass"),
                    (f"k_{c.name}_node", "stiffness", f"connectors[{j}].node.stiffness",
                     f"{what}: stiffness of the stage from the node to {c.end}"),
                    (f"c_{c.name}_node", "damping", f"connectors[{j}].node.damping",
                     f"{what}: damping of the stage from the node to {c.end}")]
    return out


# --- the paper's motorcycle -------------------------------------------------------------------

def standard_mechanism(kinematics: str, isolated: bool, n_isolators: int, extras: Extras = Extras()) -> Mechanism:
    """The paper's motorcycle (Kaul 2019, Section 2) for one set of switches, plus ``extras``.

    Sprung body (bounce y, pitch theta); front unsprung (hop y_f); rear unsprung (fore-aft
    x_r, hop y_r); powertrain (x_p, y_p, gamma) on ``n_isolators`` isolators, or fixed to the
    sprung body at its CoM (``isolated`` False). The swing arm is an axial link from the rear
    axle to its pivot on the powertrain. In "paper" kinematics the powertrain CoM is at the
    sprung CoM and the isolators use the paper's simplified kinematics; in "rigid-body" the
    CoM is offset by (d_x, d_y) and every point moves as a point of its body.
    """
    rigid_body = kinematics == "rigid-body"
    offset = (lambda s, k: f"{'d_x' if k == 0 else 'd_y'} + {s}") if rigid_body else (lambda s, k: s)
    iso = range(1, n_isolators + 1)
    sprung_points = [("front_axle", ("p - b", "0")), ("rear_axle", ("-b", "0")),
                     ("powertrain_cg", ("d_x", "d_y") if rigid_body else ("0", "0"))]
    sprung_points += [(f"iso{i}", (offset(f"iso{i}_x", 0), offset(f"iso{i}_y", 1))) for i in iso]
    bodies = [
        Body(FRAME, "m", "I", (Dof("y", "y", "sprung mass bounce"), Dof("theta", "rotation", "sprung mass pitch")),
             tuple(sprung_points), "sprung mass (chassis + rider)"),
        Body("front_unsprung", "m_f", None, (Dof("y_f", "y", "front unsprung hop"),), (), "front wheel"),
        Body("rear_unsprung", "m_r", None, (Dof("x_r", "x", "rear unsprung fore-aft"), Dof("y_r", "y", "rear unsprung hop")),
             (), "rear wheel"),
        Body(POWERTRAIN, "m_p", "I_p",
             (Dof("x_p", "x", "powertrain fore-aft"), Dof("y_p", "y", "powertrain bounce"),
              Dof("gamma", "rotation", "powertrain pitch")),
             (("pivot", ("sa_x", "sa_y")), *((f"iso{i}", (f"iso{i}_x", f"iso{i}_y")) for i in iso)), "powertrain"),
    ]
    up = "pi/2"
    connectors = [
        Connector("front suspension", "front_unsprung", "sprung.front_axle", (Axis(up, "k_f", "c_f"),)),
        Connector("rear suspension", "rear_unsprung", "sprung.rear_axle", (Axis(up, "k_r", "c_r"),)),
        Connector("front tyre", "front_unsprung", "road.front", (Axis(up, "k_tf", "c_tf"),)),
        Connector("rear tyre", "rear_unsprung", "road.rear", (Axis(up, "k_tr", "c_tr"),)),
        Connector("swing arm", "powertrain.pivot", "rear_unsprung", (Axis("alpha_sa", "k_sa", "c_sa"),),
                  description="axial link from the rear axle to its pivot on the powertrain"),
    ]
    if isolated:
        connectors += [Connector(f"isolator {i}", f"powertrain.iso{i}", f"sprung.iso{i}",
                                 (Axis(f"iso{i}_angle", f"iso{i}_kx", f"iso{i}_cx", "x"),
                                  Axis(f"iso{i}_angle + pi/2", f"iso{i}_ky", f"iso{i}_cy", "y")),
                                 paper_kinematics=not rigid_body) for i in iso]
    joints = () if isolated else (Joint(POWERTRAIN, f"{FRAME}.powertrain_cg"),)

    # The config's additions: bodies with their DOFs; connectors from a body's CoM to a point
    # of another body.
    for b in extras.bodies:
        bodies.append(Body(b.name, f"m_{b.name}", f"I_{b.name}" if b.rotates else None,
                           tuple(Dof(n, m, f"{b.description or b.name}: {MOTION_WORDS[m]}") for m, n in b.dofs),
                           (), b.description))
    for c in extras.connectors:
        angle = "0" if c.direction == "x" else up
        node = (Node(f"{c.name}_node", f"m_{c.name}_node", f"k_{c.name}_node", f"c_{c.name}_node",
                     f"{c.description or c.name}: node displacement along {c.direction}") if c.node else None)
        end_body = next(b for b in bodies if b.name == c.end)
        bodies[bodies.index(end_body)] = Body(end_body.name, end_body.mass, end_body.inertia, end_body.dofs,
                                              (*end_body.points, (c.name, (f"{c.name}_x", f"{c.name}_y"))),
                                              end_body.description)
        connectors.append(Connector(c.name, c.start, f"{c.end}.{c.name}", (Axis(angle, f"k_{c.name}", f"c_{c.name}"),),
                                    node=node, description=c.description))
    return Mechanism(tuple(bodies), tuple(connectors), joints)



def expression_names(text: str) -> set:
    """The parameter names an expression of a mechanism uses (``pi`` excluded)."""
    return set(re.findall(r"[A-Za-z_][A-Za-z0-9_]*", text)) - {"pi"}
