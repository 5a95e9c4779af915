"""From derived matrices to printed code: CSE, then strings for the templates.

The templates only lay files out; every expression is printed here and handed over in a
:class:`KernelSpec`. Output is deterministic: symbols are ordered explicitly and CSE
temporaries are numbered.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from isoride.core.topology import DOF_DESCRIPTIONS, DOF_UNITS, Topology

from .energies import INPUTS, Energies
from .lagrange import Matrices
from .outputs import signal_spec
from .printers import CPrinter, PythonPrinter

__all__ = ["KernelSpec", "kernel_spec", "MATRIX_NAMES"]

MATRIX_NAMES = ("M", "C", "K", "Khat", "Chat")
LATEX_NAMES = {"M": "M", "C": "C", "K": "K", "Khat": r"\hat K", "Chat": r"\hat C"}


@dataclass(frozen=True)
class Entry:
    matrix: str
    row: int
    col: int
    index: int       # flat row-major index within the matrix
    python: str
    c: str
    latex: str


@dataclass(frozen=True)
class KernelSpec:
    topology: Topology
    name: str
    dofs: tuple
    dof_descriptions: tuple
    dof_units: tuple
    inputs: tuple
    parameters: tuple            # isoride.core.topology.Parameter
    shapes: dict                 # matrix name -> (rows, cols)
    temporaries: tuple           # (name, python, c)
    entries: tuple               # Entry, nonzero only
    operation_count: int
    used_parameters: tuple       # (index, name) of the parameters the matrices depend on
    python_imports: tuple        # numpy functions used
    energies_latex: dict         # "T", "V", "D" -> LaTeX
    connectors: tuple            # (name, stiffness, damping, elongation LaTeX)
    latex_names: dict
    dof_latex: tuple             # the DOFs as LaTeX
    wheelbase_index: int         # index of the wheelbase p in the parameter vector
    lanes: int = 4               # frequencies solved at once by the C kernel
    signals: object = None       # derive.outputs.SignalSpec: named inputs, loads and outputs


def kernel_spec(e: Energies, m: Matrices) -> KernelSpec:
    top = e.topology
    mats = m.as_dict()
    flat = [(name, i, j, mats[name][i, j]) for name in MATRIX_NAMES
            for i in range(mats[name].rows) for j in range(mats[name].cols)
            if mats[name][i, j] != 0]
    temps, reduced = sp.cse([v for *_, v in flat], symbols=sp.numbered_symbols("t"), order="canonical")
    cpr, ppr = CPrinter(), PythonPrinter()
    temporaries = tuple((str(s), ppr.doprint(v), cpr.doprint(v)) for s, v in temps)
    entries = tuple(
        Entry(name, i, j, i * mats[name].cols + j, ppr.doprint(r), cpr.doprint(r), sp.latex(v))
        for (name, i, j, v), r in zip(flat, reduced))
    ops = sp.count_ops([v for _, v in temps] + list(reduced))
    used = set().union(*(v.free_symbols for _, v in temps), *(r.free_symbols for r in reduced))
    used_names = {s.name for s in used}
    used_parameters = tuple((i, n) for i, n in enumerate(top.parameter_names) if n in used_names)
    imports = tuple(sorted(ppr.module_imports.get("numpy", ())))
    return KernelSpec(
        topology=top, name=top.name, dofs=top.dofs,
        dof_descriptions=tuple(DOF_DESCRIPTIONS[d] for d in top.dofs),
        dof_units=tuple(DOF_UNITS.get(d, "m") for d in top.dofs),
        inputs=INPUTS, parameters=top.parameters,
        shapes={k: (v.rows, v.cols) for k, v in mats.items()},
        temporaries=temporaries, entries=entries, operation_count=int(ops), used_parameters=used_parameters,
        python_imports=imports,
        energies_latex={"T": sp.latex(e.T), "V": sp.latex(e.V), "D": sp.latex(e.D)},
        connectors=tuple((c.name, str(c.k), str(c.c), sp.latex(c.elongation)) for c in e.connectors
                         if top.isolated or not c.name.startswith("isolator")),
        latex_names=LATEX_NAMES, dof_latex=tuple(sp.latex(q) for q in e.coords.q), wheelbase_index=top.parameter_names.index("p"),
        signals=signal_spec(e),
    )
