"""Exact sensitivities to every parameter: of the matrices (dM/dp, dC/dp, dK/dp, dKhat/dp,
dChat/dp) and of the signal matrices (the engine-load matrix B and the output matrices Cq, Cv,
Ca, Du, Dud, sprung-body point rows included).

Each entry of each derived matrix is differentiated by each parameter symbolically (by
:class:`~.lagrange.Differentiator`, which differentiates a shared subexpression once); the
nonzero derivatives go through one CSE pass per generated function and are printed for the
NumPy module ``<topology>_jacobians.py`` (template ``templates/jacobians.py.jinja``). The point
rows are functions of the point's coordinates (pt_x, pt_y), which stay arguments as in the
kernel's ``outputs``. The static equilibrium under gravity needs nothing more: its load is
-g M t (:mod:`isoride.analysis.static`), so its sensitivity is -g (dM/dp) t.

Layout studies use them for exact gradients of frequency-domain objectives
(dH = -Z^-1 (dZ/dp) H), of named outputs (dY = dCy X + Cy dX + dD) and of static deflections
(dq = K^-1 (dF - dK q)). Output is deterministic: parameters, matrices and entries are walked
in a fixed order and the CSE temporaries are numbered.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .energies import Energies
from .lagrange import Differentiator, Matrices
from .outputs import OUTPUT_MATRICES, signal_matrices
from .printers import PythonPrinter

__all__ = ["JacobianSpec", "JacobianEntry", "jacobian_spec", "jacobian_matrices", "signal_jacobian_matrices",
           "SUFFIX", "MATRIX_NAMES", "SIGNAL_NAMES"]

MATRIX_NAMES = ("M", "C", "K", "Khat", "Chat")
SIGNAL_NAMES = ("B", *OUTPUT_MATRICES)     # B of ``loads``; Cq, Cv, Ca, Du, Dud of ``outputs``
SUFFIX = "_jacobians"         # the generated module is <topology>_jacobians.py


@dataclass(frozen=True)
class JacobianEntry:
    matrix: str
    parameter: int     # index in the parameter vector
    row: int           # for a point entry: the row within the point's block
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
    # the signal matrices: B (n x 3) and the output matrices (base rows; points appended)
    signal_shapes: dict = None           # "B", "Cq", ... -> (rows, cols), outputs: base rows only
    n_outputs: int = 0                   # base output rows
    point_rows: int = 2                  # rows per sprung-body point
    signal_used_parameters: tuple = ()   # (index, name)
    signal_temporaries: tuple = ()       # (name, python)
    signal_entries: tuple = ()           # JacobianEntry of B, Cq ... Dud, base rows
    point_entries: tuple = ()            # JacobianEntry of a point's rows, in pt_x, pt_y
    signal_nonzero: dict = None          # matrix name -> number of nonzero derivative entries
    signal_depends: tuple = ()           # names of the parameters some signal matrix depends on
    signal_operation_count: int = 0


def jacobian_matrices(e: Energies, m: Matrices) -> dict:
    """{matrix name: [d matrix / d p_k for k in parameter order]} (SymPy matrices)."""
    mats, d = m.as_dict(), Differentiator()
    return {name: [sp.Matrix(mats[name].rows, mats[name].cols, lambda i, j, s=s, X=mats[name]: d(X[i, j], s))
                   for s in e.params] for name in MATRIX_NAMES}


def _signal_matrices(e: Energies):
    """({"B": B, "Cq": ..., "Dud": ...} base rows, {"Cq": ..., "Dud": ...} of one point)."""
    return signal_matrices(e)


def signal_jacobian_matrices(e: Energies) -> dict:
    """{name: [d matrix / d p_k]} of B and of the output matrices' base rows (SymPy matrices)."""
    (base, _), d = _signal_matrices(e), Differentiator()
    return {name: [sp.Matrix(X.rows, X.cols, lambda i, j, s=s, X=X: d(X[i, j], s)) for s in e.params]
            for name, X in base.items()}


def _derivatives(mats: dict, params, d: Differentiator) -> list:
    """(matrix, k, row, col, derivative) of every nonzero derivative: matrices, parameters,
    rows, columns in that fixed order."""
    flat = []
    for name, X in mats.items():
        entries = [(i, j, X[i, j]) for i in range(X.rows) for j in range(X.cols) if X[i, j] != 0]
        for k, s in enumerate(params):
            for i, j, x in entries:
                dx = d(x, s)
                if dx != 0:
                    flat.append((name, k, i, j, dx))
    return flat


def _printed(flat, ppr):
    """(temporaries, entries, used symbol names, operation count) of one CSE pass."""
    temps, reduced = sp.cse([d for *_, d in flat], symbols=sp.numbered_symbols("t"), order="canonical")
    temporaries = tuple((str(s), ppr.doprint(v)) for s, v in temps)
    entries = tuple(JacobianEntry(name, k, i, j, ppr.doprint(r)) for (name, k, i, j, _), r in zip(flat, reduced))
    used = set().union(set(), *(v.free_symbols for _, v in temps), *(r.free_symbols for r in reduced))
    return temporaries, entries, {s.name for s in used}, int(sp.count_ops([v for _, v in temps] + list(reduced)))


def jacobian_spec(e: Energies, m: Matrices) -> JacobianSpec:
    top = e.topology
    mats = m.as_dict()
    names = top.parameter_names
    ppr, derivative = PythonPrinter(), Differentiator()
    flat = _derivatives({name: mats[name] for name in MATRIX_NAMES}, e.params, derivative)
    temporaries, entries, used_names, ops = _printed(flat, ppr)
    depends = {flat_k for _, flat_k, *_ in flat}

    base, point = _signal_matrices(e)
    sflat = _derivatives(base, e.params, derivative)
    s_temporaries, s_entries, s_used, s_ops = _printed(sflat, ppr)
    pflat = _derivatives(point, e.params, derivative)     # in pt_x, pt_y: printed whole inside the points' loop
    point_entries = tuple(JacobianEntry(name, k, i, j, ppr.doprint(d)) for name, k, i, j, d in pflat)
    s_used |= {s.name for *_, d in pflat for s in d.free_symbols}
    s_depends = {k for _, k, *_ in sflat} | {k for _, k, *_ in pflat}
    n_out = base["Cq"].rows
    return JacobianSpec(
        name=f"{top.name}{SUFFIX}", topology=top.name, parameters=top.parameters,
        shapes={k: (v.rows, v.cols) for k, v in mats.items()},
        used_parameters=tuple((i, n) for i, n in enumerate(names) if n in used_names),
        temporaries=temporaries, entries=entries,
        nonzero={name: sum(1 for f in flat if f[0] == name) for name in MATRIX_NAMES},
        depends=tuple(names[k] for k in sorted(depends)),
        operation_count=ops,
        python_imports=tuple(sorted(ppr.module_imports.get("numpy", ()))),
        signal_shapes={k: (v.rows, v.cols) for k, v in base.items()},
        n_outputs=n_out, point_rows=point["Cq"].rows,
        signal_used_parameters=tuple((i, n) for i, n in enumerate(names) if n in s_used),
        signal_temporaries=s_temporaries, signal_entries=s_entries, point_entries=point_entries,
        signal_nonzero={name: sum(1 for f in sflat if f[0] == name) + sum(1 for f in pflat if f[0] == name)
                        for name in SIGNAL_NAMES},
        signal_depends=tuple(names[k] for k in sorted(s_depends)),
        signal_operation_count=s_ops,
    )
