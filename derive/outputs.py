"""Named inputs and outputs: every output as a linear map of the states and the inputs,

    y = Cq q + Cv qd + Ca qdd + Du u + Dud ud,   u = (road_front, road_rear, engine_fx, engine_fy, engine_m)

so that in the frequency domain Y = (Cq + i w Cv - w^2 Ca) X + (Du + i w Dud) U. Each output is
written from the connectors' elongations (:mod:`.energies`) and the powertrain's motion
(:mod:`.loads`), then the five matrices are read off as Jacobians; a remainder that does not
vanish stops the build. Sign conventions are stated with each output (and in the generated
equations document).
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .energies import DerivationError, Energies, rate
from .loads import LOAD_INPUTS, accelerations, load_matrix, load_symbols, offset, powertrain_motion, rate_of
from .lagrange import Differentiator
from .printers import CPrinter, Entry, PythonPrinter

__all__ = ["INPUT_NAMES", "Output", "outputs", "point_outputs", "SignalSpec", "signal_spec"]

INPUT_NAMES = ("road_front", "road_rear", *LOAD_INPUTS)
INPUT_UNITS = ("m", "m", "N", "N", "N*m")
INPUT_DESCRIPTIONS = (
    "road displacement under the front tyre, up",
    "road displacement under the rear tyre, up",
    "force on the powertrain at its CoM, forward (frame axes)",
    "force on the powertrain at its CoM, up (frame axes)",
    "moment on the powertrain, counter-clockwise (nose up)",
)
OUTPUT_MATRICES = ("Cq", "Cv", "Ca", "Du", "Dud")


@dataclass(frozen=True)
class Output:
    name: str
    unit: str
    description: str      # with its sign convention
    expr: sp.Expr         # linear in q, qd, qdd, u, ud


class _Vars:
    """The symbols outputs are written in, topology coordinates."""

    def __init__(self, e: Energies):
        c = e.coords
        self.q, self.qd, self.qdd = c.q, c.qd, accelerations(e)
        self.u = (*c.u, *load_symbols())
        self.ud = (*c.ud, *(sp.Symbol(f"{s.name}_dot", real=True) for s in load_symbols()))


def _connector_force(e: Energies, v: _Vars, name: str):
    """(elongation, rate, k e + c edot) of a connector, in topology coordinates."""
    found = [c for c in e.connectors if c.name == name]
    if len(found) != 1:
        raise DerivationError(f"{e.topology.name}: {len(found)} connectors named {name!r}, expected one")
    (con,) = found
    el, rt = con.elongation, rate(con.elongation, e.coords)
    return el, rt, con.k * el + con.c * rt


def outputs(e: Energies) -> list:
    """Every named output of a topology, in kernel order (sprung-body points excluded)."""
    top = e.topology
    P = dict(zip(top.parameter_names, e.params))
    v = _Vars(e)
    out = []
    units = top.dof_units
    for d, q, u in zip(top.dofs, v.q, units):
        out.append(Output(d, u, f"{d}: displacement (DOF)", q))
    for d, qd, u in zip(top.dofs, v.qd, units):
        out.append(Output(f"{d}_vel", f"{u}/s", f"{d}: velocity", qd))
    for d, qdd, u in zip(top.dofs, v.qdd, units):
        out.append(Output(f"{d}_acc", f"{u}/s²", f"{d}: acceleration", qdd))

    Fe = v.u[2:]  # engine_fx, engine_fy, engine_m
    theta = v.q[1]
    # Swing arm: tension T > 0 pulls the pivot toward the rear axle.
    _, _, T = _connector_force(e, v, "swing arm")
    a = P["alpha_sa"]
    f_sa = (-T * sp.cos(a), -T * sp.sin(a))                       # on the powertrain
    m_sa = P["sa_x"] * f_sa[1] - P["sa_y"] * f_sa[0]              # about the powertrain CoM

    if top.isolated:
        frame = [sp.S.Zero, sp.S.Zero, sp.S.Zero]
        for i in range(1, top.n_isolators + 1):
            ex, _, fx = _connector_force(e, v, f"isolator {i} x")
            ey, _, fy = _connector_force(e, v, f"isolator {i} y")
            phi = P[f"iso{i}_angle"]
            Fx = fx * sp.cos(phi) - fy * sp.sin(phi)               # on the frame, frame axes
            Fy = fx * sp.sin(phi) + fy * sp.cos(phi)
            # Moment on the sprung body: the isolator's generalised force on theta.
            Mth = -(fx * sp.diff(ex, theta) + fy * sp.diff(ey, theta))
            out += [
                Output(f"iso{i}_fx", "N", f"isolator {i}: force on the frame, forward", Fx),
                Output(f"iso{i}_fy", "N", f"isolator {i}: force on the frame, up", Fy),
                Output(f"iso{i}_dx", "m", f"isolator {i}: deflection along its own x axis "
                       "(powertrain end relative to frame end)", ex),
                Output(f"iso{i}_dy", "m", f"isolator {i}: deflection along its own y axis "
                       "(powertrain end relative to frame end)", ey),
            ]
            frame = [frame[0] + Fx, frame[1] + Fy, frame[2] + Mth]
    else:
        # Bolted: the mounts carry what the powertrain does not take up as its own inertia.
        xP, yP, gP = powertrain_motion(e)
        acc = [rate_of(rate_of(s, v.q, v.qd), v.qd, v.qdd) for s in (xP, yP, gP)]
        Fx = Fe[0] + f_sa[0] - P["m_p"] * acc[0]
        Fy = Fe[1] + f_sa[1] - P["m_p"] * acc[1]
        d = offset(e)
        Mth = Fe[2] + m_sa - P["I_p"] * acc[2] + d[0] * Fy - d[1] * Fx
        frame = [Fx, Fy, Mth]
    mount = "isolators" if top.isolated else "mount (bolted powertrain)"
    out += [
        Output("frame_fx", "N", f"total force of the {mount} on the frame, forward", frame[0]),
        Output("frame_fy", "N", f"total force of the {mount} on the frame, up", frame[1]),
        Output("frame_m", "N*m", f"moment of the {mount} on the sprung body about its CoM, "
               "counter-clockwise (generalised force on theta)", frame[2]),
        Output("swingarm_force", "N", "swing-arm axial force, positive in tension", T),
    ]
    for side in ("front", "rear"):
        _, _, f = _connector_force(e, v, f"{side} tyre")
        out.append(Output(f"tyre_{side}", "N", f"{side} dynamic tyre load (ground on tyre), "
                          "positive when the load grows", -f))
    for side in ("front", "rear"):
        el, _, _ = _connector_force(e, v, f"{side} suspension")
        out.append(Output(f"susp_{side}", "m", f"{side} suspension travel, positive in "
                          "compression (wheel up relative to the frame)", el))
    for c in top.extras.connectors:       # a config's connectors: force and deflection
        stages = [_connector_force(e, v, c.name)] + ([_connector_force(e, v, f"{c.name} node")] if c.node else [])
        out += [Output(f"{c.name}_force", "N", f"{c.name}: force, positive in extension ({c.start} moving "
                       f"along +{c.direction} relative to {c.end})", stages[-1][2]),
                Output(f"{c.name}_defl", "m", f"{c.name}: extension along {c.direction} ({c.start} relative "
                       f"to {c.end})", sum((s[0] for s in stages), sp.S.Zero))]
    return out


def point_outputs(e: Energies):
    """Acceleration of a point (pt_x, pt_y) of the sprung body, from its CoM: (ax, ay) outputs."""
    pt = (sp.Symbol("pt_x", real=True), sp.Symbol("pt_y", real=True))
    qdd = accelerations(e)
    ax, ay = -pt[1] * qdd[1], qdd[0] + pt[0] * qdd[1]   # point on a body: (u - r_y phi, v + r_x phi)
    return pt, [Output("ax", "m/s²", "acceleration, forward", ax),
                Output("ay", "m/s²", "acceleration, up", ay)]


def output_matrices(e: Energies, outs) -> dict:
    """Cq, Cv, Ca, Du, Dud of a list of outputs, read off as first derivatives.

    Each output is checked to be linear: every derivative free of the states and inputs (so
    the output is affine in them) and the output zero where they all are (no constant part).
    """
    v = _Vars(e)
    groups = dict(zip(OUTPUT_MATRICES, (v.q, v.qd, v.qdd, v.u, v.ud)))
    states = frozenset(s for syms in groups.values() for s in syms)
    d = Differentiator()
    mats = {name: sp.Matrix([[d(o.expr, s) for s in syms] for o in outs]) for name, syms in groups.items()}
    zero = {s: 0 for s in states}
    for i, o in enumerate(outs):
        row = [x for name in mats for x in mats[name].row(i)]
        offending = sorted({s.name for x in row for s in d.free_symbols(x) & states})
        if offending or sp.expand(sp.sympify(o.expr).xreplace(zero)) != 0:
            what = f"its derivatives hold {', '.join(offending)}" if offending else "it has a constant part"
            raise DerivationError(f"{e.topology.name}: output {o.name} is not linear in the states and inputs ({what})")
    return mats


def signal_matrices(e: Energies):
    """({"B": B, "Cq": ..., "Dud": ...} of the base rows, {"Cq": ..., "Dud": ...} of one
    sprung-body point), derived once per topology for the kernel and its sensitivities."""
    key = (e.topology, e.topology.parameter_names)
    if key not in _SIGNALS:
        base = {"B": load_matrix(e), **output_matrices(e, outputs(e))}
        _SIGNALS.clear()                   # one topology at a time
        _SIGNALS[key] = (base, output_matrices(e, point_outputs(e)[1]))
    return _SIGNALS[key]


_SIGNALS = {}


# --- printed for the templates ----------------------------------------------------------------
@dataclass(frozen=True)
class SignalSpec:
    input_names: tuple
    input_units: tuple
    input_descriptions: tuple
    outputs: tuple            # (name, unit, description)
    shapes: dict              # "B", "Cq", ... -> (rows, cols) (outputs: base rows only)
    load_entries: tuple       # Entry of B
    temporaries: tuple        # (name, python, c) of the output matrices
    entries: tuple            # Entry of Cq ... Dud
    point_outputs: tuple      # (suffix, unit, description)
    point_entries: tuple      # Entry, row within a point's block, in pt_x, pt_y
    operation_count: int
    load_parameters: tuple    # (index, name) of the parameters B depends on
    used_parameters: tuple    # (index, name) of the parameters the output matrices depend on
    load_latex: tuple         # (row, col, LaTeX) of the nonzero entries of B


def _flat(mats):
    return [(name, i, j, A.cols, A[i, j]) for name, A in mats.items()
            for i in range(A.rows) for j in range(A.cols) if A[i, j] != 0]


def signal_spec(e: Energies) -> SignalSpec:
    top = e.topology
    cpr, ppr = CPrinter(), PythonPrinter()
    base, pmats = signal_matrices(e)
    B = base["B"]
    outs = outputs(e)
    mats = {k: base[k] for k in OUTPUT_MATRICES}
    load_entries = tuple(Entry("B", i, j, i * cols + j, ppr.doprint(x), cpr.doprint(x))
                         for name, i, j, cols, x in _flat({"B": B}))
    flat = _flat(mats)
    temps, reduced = sp.cse([x for *_, x in flat], symbols=sp.numbered_symbols("s"), order="canonical")
    temporaries = tuple((str(s), ppr.doprint(x), cpr.doprint(x)) for s, x in temps)
    entries = tuple(Entry(name, i, j, i * cols + j, ppr.doprint(r), cpr.doprint(r))
                    for (name, i, j, cols, _), r in zip(flat, reduced))
    _, pouts = point_outputs(e)
    point_entries = tuple(Entry(name, i, j, i * cols + j, ppr.doprint(x), cpr.doprint(x))
                          for name, i, j, cols, x in _flat(pmats))
    used = set().union(*(x.free_symbols for _, x in temps), *(r.free_symbols for r in reduced))
    names, load_names = {s.name for s in used}, {s.name for s in B.free_symbols}
    n = len(top.dofs)
    shapes = {"B": (n, 3), **{k: (len(outs), A.cols) for k, A in mats.items()}}
    return SignalSpec(
        input_names=INPUT_NAMES, input_units=INPUT_UNITS, input_descriptions=INPUT_DESCRIPTIONS,
        outputs=tuple((o.name, o.unit, o.description) for o in outs), shapes=shapes,
        load_entries=load_entries, temporaries=temporaries, entries=entries,
        point_outputs=tuple((o.name, o.unit, o.description) for o in pouts), point_entries=point_entries,
        operation_count=int(sp.count_ops([x for _, x in temps] + list(reduced))),
        load_parameters=tuple((i, nm) for i, nm in enumerate(top.parameter_names) if nm in load_names),
        used_parameters=tuple((i, nm) for i, nm in enumerate(top.parameter_names) if nm in names),
        load_latex=tuple((i, j, sp.latex(B[i, j])) for i in range(B.rows) for j in range(B.cols) if B[i, j] != 0),
    )
