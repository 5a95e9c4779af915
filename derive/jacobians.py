"""Exact matrix sensitivities: dM/dp, dC/dp, dK/dp, dKhat/dp, dChat/dp for every parameter.

Each entry of each derived matrix is differentiated by each parameter symbolically; the
nonzero derivatives go through one CSE pass and are printed for the generated NumPy module
``<topology>_jacobians.py`` (template ``templates/jacobians.py.jinja``). Layout studies use
them for exact gradients of frequency-domain objectives (dH = -Z^-1 (dZ/dp) H). Output is
deterministic: parameters, matrices and entries are walked in a fixed order and the CSE
temporaries are numbered.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .energies import Energies
from .lagrange import Matrices
from .printers import PythonPrinter

__all__ = ["JacobianSpec", "JacobianEntry", "jacobian_spec", "jacobian_matrices", "SUFFIX"]

MATRIX_NAMES = ("M", "C", "K", "Khat", "Chat")
SUFFIX = "_jacobians"         # the generated module is <topology>_jacobians.py


@dataclass(frozen=True)
class JacobianEntry:
    matrix: str
    parameter: int     # index in the parameter vector
    row: int
    col: int
    python: str


@dataclass(frozen=True)
class JacobianSpec:
    name: str                    # the module's name: <topology>_jacobians
    topology: str
    parameters: tuple            # isoride.core.spec.Parameter, kernel order
    shapes: dict                 # matrix name -> (rows, cols)
    used_parameters: tuple       # (index, name) the derivatives depend on
    temporaries: tuple           # (name, python)
    entries: tuple               # JacobianEntry, nonzero only
    nonzero: dict                # matrix name -> number of nonzero derivative entries
    depends: tuple               # names of the parameters some matrix depends on
    operation_count: int
    python_imports: tuple


def jacobian_matrices(e: Energies, m: Matrices) -> dict:
    """{matrix name: [d matrix / d p_k for k in parameter order]} (SymPy matrices)."""
    mats = m.as_dict()
    return {name: [sp.Matrix(mats[name].rows, mats[name].cols,
                             lambda i, j, s=s, X=mats[name]: sp.diff(X[i, j], s))
                   for s in e.params] for name in MATRIX_NAMES}


def jacobian_spec(e: Energies, m: Matrices) -> JacobianSpec:
    top = e.topology
    mats = m.as_dict()
    flat = []
    for name in MATRIX_NAMES:
        X = mats[name]
        for k, s in enumerate(e.params):
            for i in range(X.rows):
                for j in range(X.cols):
                    if X[i, j] == 0 or s not in X[i, j].free_symbols:
                        continue
                    d = sp.diff(X[i, j], s)
                    if d != 0:
                        flat.append((name, k, i, j, d))
    temps, reduced = sp.cse([d for *_, d in flat], symbols=sp.numbered_symbols("t"), order="canonical")
    ppr = PythonPrinter()
    temporaries = tuple((str(s), ppr.doprint(v)) for s, v in temps)
    entries = tuple(JacobianEntry(name, k, i, j, ppr.doprint(r)) for (name, k, i, j, _), r in zip(flat, reduced))
    used = set().union(set(), *(v.free_symbols for _, v in temps), *(r.free_symbols for r in reduced))
    used_names = {s.name for s in used}
    names = top.parameter_names
    depends = {flat_k for _, flat_k, *_ in flat}
    return JacobianSpec(
        name=f"{top.name}{SUFFIX}", topology=top.name, parameters=top.parameters,
        shapes={k: (v.rows, v.cols) for k, v in mats.items()},
        used_parameters=tuple((i, n) for i, n in enumerate(names) if n in used_names),
        temporaries=temporaries, entries=entries,
        nonzero={name: sum(1 for f in flat if f[0] == name) for name in MATRIX_NAMES},
        depends=tuple(names[k] for k in sorted(depends)),
        operation_count=int(sp.count_ops([v for _, v in temps] + list(reduced))),
        python_imports=tuple(sorted(ppr.module_imports.get("numpy", ()))),
    )
