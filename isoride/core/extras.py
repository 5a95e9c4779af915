"""A config's own bodies and connectors: the ``[[bodies]]`` and ``[[connectors]]`` tables.

They add to the paper's motorcycle (:func:`isoride.core.mechanism.standard_mechanism`); a
rider on the seat cushion is one body and one connector::

    [[bodies]]
    name = "rider"
    description = "rider's upper body"
    dofs = { y = "y_rider" }          # motion (x, y, rotation) = DOF name
    mass = "45 kg"                    # and inertia = "..." for a body that rotates

    [[connectors]]
    name = "cushion"
    from = "rider"                    # from this body's CoM ...
    to = "sprung"                     # ... to a point of this body,
    position = ["-100 mm", "250 mm"]  # here from its CoM
    direction = "y"                   # along x or y
    stiffness = "40 kN/m"
    damping = "800 N*s/m"
    # node = { mass = "0.5 kg", stiffness = "...", damping = "..." }   # a DOF of its own

Here only the structure is read (names, DOFs, ends, directions): it fixes the kernel. The
values are spec entries (:func:`isoride.core.mechanism.extra_parameters`), read with every
other parameter by :mod:`isoride.core.config`.
"""
from __future__ import annotations

import re

from .errors import ConfigError
from .mechanism import MOTIONS, ROADS, ExtraBody, ExtraConnector, Extras, extra_parameters
from .topology import Topology

__all__ = ["parse_extras", "reserved_output_names", "derivation_symbols", "STRUCTURAL_KEYS", "MAX_EXTRAS"]

NAME = re.compile(r"[a-z][a-z0-9_]{0,23}")
MAX_EXTRAS = 8            # bodies, and connectors, a config may add
STRUCTURAL_KEYS = {"bodies": ("name", "description", "dofs"),
                   "connectors": ("name", "description", "from", "to", "direction", "node")}
VALUE_KEYS = {"bodies": ("mass", "inertia"), "connectors": ("position", "stiffness", "damping")}


def _fail(source, key, problem):
    raise ConfigError(source, key, problem)


def _entries(data, table, source):
    raw = data.get(table, [])
    if not isinstance(raw, list) or not all(isinstance(t, dict) for t in raw):
        _fail(source, table, f"expected an array of tables [[{table}]]")
    if len(raw) > MAX_EXTRAS:
        _fail(source, table, f"at most {MAX_EXTRAS} entries are supported, got {len(raw)}")
    for i, entry in enumerate(raw):
        allowed = (*STRUCTURAL_KEYS[table], *VALUE_KEYS[table])
        for key in entry:
            if key not in allowed:
                _fail(source, f"{table}[{i}].{key}", f"unknown key; allowed: {', '.join(allowed)}")
    return raw


def _name(source, key, value, taken, what):
    if not isinstance(value, str) or not NAME.fullmatch(value):
        _fail(source, key, f"expected a {what} name of lower-case letters, digits and _ (at most 24, "
                           f"starting with a letter), got {value!r}")
    if value in taken:
        _fail(source, key, f"the name {value!r} is taken ({taken[value]})")
    return value


def _text(source, key, value):
    if not isinstance(value, str) or len(value) > 200 or any(c in value for c in "\r\n\x00"):
        _fail(source, key, "expected a one-line text of at most 200 characters")
    return value


def reserved_output_names(top: Topology, points=("seat",)) -> set:
    """The names a model of topology ``top`` (no bodies or connectors of a config's own) gives
    its signals, as derive/outputs.py, the sprung-body points and the load cases in time name
    them: each DOF and its _vel and _acc, the isolators', frame's, swing arm's, tyres' and
    suspensions' outputs, each point's _ax and _ay, an event's snubber, bump-stop and total
    forces, the inputs, and an event table's t and engine_speed. A config's body DOF or
    connector may not take one (tests/test_model_as_data.py holds this to the kernels)."""
    names = {"t", "engine_speed", "road_front", "road_rear", "engine_fx", "engine_fy", "engine_m",
             "frame_fx", "frame_fy", "frame_m", "swingarm_force", "frame_total_fx", "frame_total_fy",
             "frame_total_m"}
    for body in top.mechanism.bodies:
        for d in body.dofs:
            names |= {d.name, f"{d.name}_vel", f"{d.name}_acc"}
    for i in range(1, top.n_isolators + 1 if top.isolated else 1):
        names |= {f"iso{i}_{s}" for s in ("fx", "fy", "dx", "dy", "snubber_x", "snubber_y", "total_fx", "total_fy")}
    for side in ("front", "rear"):
        names |= {f"tyre_{side}", f"susp_{side}", f"bump_stop_{side}", f"tyre_{side}_load"}
    for point in points:
        names |= {f"{point}_ax", f"{point}_ay"}
    return names


def derivation_symbols(top: Topology) -> set:
    """The names the derivation gives its SymPy symbols for a topology ``top`` (no bodies or
    connectors of a config's own), one namespace with a config's DOFs (derive/energies.py,
    loads.py, lagrange.py, outputs.py): the parameters, the road inputs (u_f, u_r) and the
    engine's loads with their rates (_dot), each DOF with its velocity (_dot) and acceleration
    (_ddot, _dotdot), and a sprung-body point's pt_x, pt_y. A DOF that took one would be that
    symbol (y_ddot corrupted y_acc)."""
    names = set(top.parameter_names) | {"pt_x", "pt_y"}
    for u in (*ROADS.values(), "engine_fx", "engine_fy", "engine_m"):
        names |= {u, f"{u}_dot"}
    for body in top.mechanism.bodies:
        for d in body.dofs:
            names |= {d.name, f"{d.name}_dot", f"{d.name}_ddot", f"{d.name}_dotdot"}
    return names


def _dof_symbols(d: str) -> tuple:
    return (d, f"{d}_dot", f"{d}_ddot", f"{d}_dotdot")


def _claim(source, key, names, taken, what):
    """Refuse the first of ``names`` (an added DOF's or connector's outputs or symbols) that
    ``taken`` (each name: what takes it) holds, else record them as ``key``'s."""
    for name in names:
        if name in taken:
            _fail(source, key, f"its name {name!r} is taken ({taken[name]}): rename the {what}")
    taken.update({name: f"by {key}" for name in names})


def _claim_dof(source, key, d, symbols, outputs, what):
    """An added DOF ``d``'s symbols (itself and its rates) and outputs (itself, _vel, _acc)."""
    _claim(source, key, _dof_symbols(d), symbols, what)
    _claim(source, key, (d, f"{d}_vel", f"{d}_acc"), outputs, what)


def parse_extras(data: dict, source, kinematics: str, isolated: bool, n_isolators: int) -> Extras:
    """The structure of a config's ``[[bodies]]`` and ``[[connectors]]`` (ConfigError naming
    the key on any problem)."""
    if "bodies" not in data and "connectors" not in data:
        return Extras()
    paper_bike = Topology(kinematics, "isolated" if isolated else "rigid", n_isolators)
    base = paper_bike.mechanism
    taken = {b.name: "a body of the model" for b in base.bodies}
    dofs = {d.name: "a DOF of the model" for b in base.bodies for d in b.dofs}
    points = ("seat", *(p for p in data.get("points", {}) if isinstance(p, str))) \
        if isinstance(data.get("points", {}), dict) else ("seat",)
    signal = "a signal of the model: an output, input, point or event"
    outputs = {name: signal + (" column" if name in ("t", "engine_speed") else "")
               for name in reserved_output_names(paper_bike, points)}
    symbols = {name: "a symbol of the model's derivation: a parameter, input or DOF rate"
               for name in derivation_symbols(paper_bike)}
    bodies = []
    for i, entry in enumerate(_entries(data, "bodies", source)):
        key = f"bodies[{i}]"
        if "name" not in entry:
            _fail(source, f"{key}.name", "missing")
        name = _name(source, f"{key}.name", entry["name"], taken, "body")
        taken[name] = key
        description = _text(source, f"{key}.description", entry.get("description", ""))
        table = entry.get("dofs")
        if not isinstance(table, dict) or not table:
            _fail(source, f"{key}.dofs", "expected a table of motion = DOF name, e.g. { y = \"y_rider\" }, "
                                         f"with motions from {', '.join(MOTIONS)}")
        own = []
        for motion in MOTIONS:                 # DOF order: x, y, rotation
            if motion in table:
                own.append((motion, _name(source, f"{key}.dofs.{motion}", table[motion], dofs, "DOF")))
                dofs[own[-1][1]] = f"{key}.dofs.{motion}"
                _claim_dof(source, f"{key}.dofs.{motion}", own[-1][1], symbols, outputs, "DOF")
        for motion in table:
            if motion not in MOTIONS:
                _fail(source, f"{key}.dofs.{motion}", f"unknown motion; allowed: {', '.join(MOTIONS)}")
        body = ExtraBody(name, tuple(own), description)
        if body.rotates != ("inertia" in entry):
            _fail(source, f"{key}.inertia", "a body with a rotation DOF needs its inertia" if body.rotates
                  else "a body without a rotation DOF has no inertia: remove it or add dofs.rotation")
        bodies.append(body)
    names = {b.name for b in base.bodies} | {b.name for b in bodies}
    connected = set()
    connectors = []
    conn_taken = {c.name: "a connector of the model" for c in base.connectors} | dict(taken)
    for j, entry in enumerate(_entries(data, "connectors", source)):
        key = f"connectors[{j}]"
        for required in ("name", "from", "to", "direction"):
            if required not in entry:
                _fail(source, f"{key}.{required}", "missing")
        name = _name(source, f"{key}.name", entry["name"], conn_taken, "connector")
        conn_taken[name] = key
        _claim(source, f"{key}.name", (f"{name}_force", f"{name}_defl"), outputs, "connector")
        ends = []
        for end in ("from", "to"):
            value = entry[end]
            if not isinstance(value, str) or value not in names:
                _fail(source, f"{key}.{end}", f"expected a body: one of {', '.join(sorted(names))}; got {value!r}")
            ends.append(value)
        if ends[0] == ends[1]:
            _fail(source, f"{key}.to", f"a connector joins two bodies, got {ends[0]!r} at both ends")
        if entry["direction"] not in ("x", "y"):
            _fail(source, f"{key}.direction", f"expected \"x\" (forward) or \"y\" (up), got {entry['direction']!r}")
        start = next((b for b in bodies if b.name == ends[0]), None)     # from an added body's CoM
        if start is not None and entry["direction"] not in {m for m, _ in start.dofs}:
            _fail(source, f"{key}.direction", f"body {start.name!r} has no {entry['direction']} DOF (its DOFs: "
                                              f"{', '.join(f'{m} = {d}' for m, d in start.dofs)}): a connector from "
                                              f"its CoM along {entry['direction']} would hold nothing of it")
        node = entry.get("node")
        if node is not None and not isinstance(node, dict):
            _fail(source, f"{key}.node", "expected a table { mass = ..., stiffness = ..., damping = ... }")
        for k in node or ():
            if k not in ("mass", "stiffness", "damping"):
                _fail(source, f"{key}.node.{k}", "unknown key; a node has mass, stiffness and damping")
        if node is not None:
            _name(source, f"{key}.node", f"{name}_node", dofs, "node DOF")
            dofs[f"{name}_node"] = f"{key}.node"
            _claim_dof(source, f"{key}.node", f"{name}_node", symbols, outputs, "connector")
        connectors.append(ExtraConnector(name, ends[0], ends[1], entry["direction"], node is not None,
                                         _text(source, f"{key}.description", entry.get("description", ""))))
        connected |= set(ends)
    for i, b in enumerate(bodies):
        if b.name not in connected:
            _fail(source, f"bodies[{i}]", f"body {b.name!r} is held by no connector: add a [[connectors]] entry "
                                          "from or to it")
    extras = Extras(tuple(bodies), tuple(connectors))
    for name, _, path, _ in extra_parameters(extras):       # symbols: the parameters and every DOF, added too
        if name in symbols:
            _fail(source, path, f"its parameter name {name!r} is taken by the model: rename the body or connector")
    return extras
