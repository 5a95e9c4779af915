"""From derived matrices to printed code: CSE, then strings for the templates.

The templates only lay files out; every expression is printed here and handed over in a
:class:`KernelSpec`. Output is deterministic: symbols are ordered explicitly and CSE
temporaries are numbered.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from isoride.core.topology import Topology

from .energies import INPUTS, Energies
from .lagrange import Matrices
from .outputs import signal_spec
from .printers import CPrinter, Entry, LaTeXPrinter, PythonPrinter
from .sparsity import Structure, structure

__all__ = ["KernelSpec", "kernel_spec", "MATRIX_NAMES", "C_API", "c_prototype"]

MATRIX_NAMES = ("M", "C", "K", "Khat", "Chat")
LATEX_NAMES = {"M": "M", "C": "C", "K": "K", "Khat": r"\hat K", "Chat": r"\hat C"}


# The exported C functions of every kernel, the one statement of their signatures: the
# header's prototypes and the Python binding's table (generated/<topology>.py, C_FUNCTIONS)
# are both rendered from it. An argument is (name, kind, shape): kind "size" (size_t),
# "int", "double", "in" (const double *), "out" (double *), "out?" (double *, may be NULL),
# "index" (const int *); an array's shape names sizes: other arguments (count, nfreq, nin,
# ...), NDOF, NINPUT, NPARAM, NLOAD (engine loads), NSIGNAL (named inputs: NINPUT + NLOAD),
# rows (named outputs: NOUTPUT + 2 npoints), or nrhs (1 with speed > 0, else NINPUT).
_COUNT = ("count", "size", ())
_PARAMS = ("params", "in", ("count", "NPARAM"))
_NFREQ = ("nfreq", "size", ())
_FREQ = ("f_hz", "in", ("nfreq",))
_ROAD = ("road_psd", "in", ("nfreq",))
_S = ("S", "out?", ("count", "nfreq", "NDOF"))
_RMS = ("rms", "out", ("count", "NDOF"))
_THREADS = ("nthreads", "int", ())
C_API = (
    ("matrices", "void", (("params", "in", ("NPARAM",)), ("M", "out", ("NDOF", "NDOF")),
                          ("C", "out", ("NDOF", "NDOF")), ("K", "out", ("NDOF", "NDOF")),
                          ("Khat", "out", ("NDOF", "NINPUT")), ("Chat", "out", ("NDOF", "NINPUT"))),
     "Assemble the matrices for one parameter vector (every output is fully written)."),
    ("matrices_batch", "void", (_COUNT, ("params", "in", ("count", "NPARAM")),
                                ("M", "out", ("count", "NDOF", "NDOF")), ("C", "out", ("count", "NDOF", "NDOF")),
                                ("K", "out", ("count", "NDOF", "NDOF")), ("Khat", "out", ("count", "NDOF", "NINPUT")),
                                ("Chat", "out", ("count", "NDOF", "NINPUT"))),
     "The same for `count` parameter vectors stored one after another; outputs likewise."),
    ("loads", "void", (("params", "in", ("NPARAM",)), ("B", "out", ("NDOF", "NLOAD"))),
     "B (NDOF x NLOAD, row-major): generalised forces of (engine_fx, engine_fy, engine_m) at the powertrain CoM."),
    ("outputs", "void", (("params", "in", ("NPARAM",)), ("npoints", "size", ()), ("points", "in", ("npoints", 2)),
                         ("Cq", "out", ("rows", "NDOF")), ("Cv", "out", ("rows", "NDOF")), ("Ca", "out", ("rows", "NDOF")),
                         ("Du", "out", ("rows", "NSIGNAL")), ("Dud", "out", ("rows", "NSIGNAL"))),
     "Output matrices for one parameter vector: rows = NOUTPUT + 2 npoints (two rows, ax and ay, per\n"
     "sprung-body point; points (npoints, 2) from the sprung CoM, m). Cq, Cv, Ca are rows x NDOF,\n"
     "Du, Dud rows x NSIGNAL, row-major; every entry is written."),
    ("psd_batch", "int", (_COUNT, _PARAMS, _NFREQ, _FREQ, _ROAD, ("speed", "double", ()), _S, _RMS, _THREADS),
     "Acceleration PSD on a road, for `count` parameter sets over `nfreq` frequencies f_hz (Hz):\n"
     "  S[b][k][i] = |w^2 x_i|^2 road_psd[k],  (K - w^2 M + i w C) x = (Khat + i w Chat) [1, e^{-i w p/V}, 0...]\n"
     "with road_psd the road's displacement PSD at the tyre (m^2/Hz) and speed V (m/s).\n"
     "S (count, nfreq, NDOF) may be NULL; rms[b][i] (count, NDOF) is always written (trapezoid\n"
     "rule over f_hz). nthreads > 1 uses OpenMP where compiled with it. Returns 0, or -1 for\n"
     "nfreq == 0 or speed <= 0."),
    ("frf_batch", "int", (_COUNT, _PARAMS, _NFREQ, _FREQ, ("acceleration", "int", ()), ("speed", "double", ()),
                          ("out", "out", ("count", "nfreq", "NDOF", "nrhs", 2)), _THREADS),
     "Complex FRF (interleaved re, im): displacement (acceleration = 0) or acceleration (1) of every\n"
     "DOF; with speed > 0 wheelbase-filtered, out (count, nfreq, NDOF, 1, 2), else per input,\n"
     "out (count, nfreq, NDOF, NINPUT, 2). Returns 0, or -1 for nfreq == 0."),
    ("modal_psd_batch", "int", (_COUNT, ("lam", "in", ("count", "NDOF", 2)), ("res", "in", ("count", 4, "NDOF", "NDOF")),
                                ("delay", "in", ("count",)), _NFREQ, _FREQ, _ROAD, _S, _RMS, _THREADS),
     "The same PSD by modal superposition, from the poles and residues of each parameter set\n"
     "(computed by the caller, e.g. isoride.kernels.routes.modal_pairs): lam (count, NDOF, 2) holds one\n"
     "pole of each conjugate pair (re, im; every mode oscillating), res (count, 4, NDOF, NDOF) the real\n"
     "and imaginary parts of the front and rear residues [i][m], delay (count) = wheelbase/speed (s)."),
    ("transfer_batch", "int", (_COUNT, _PARAMS, _NFREQ, _FREQ, ("npoints", "size", ()), ("points", "in", ("npoints", 2)),
                               ("nin", "size", ()), ("in_index", "index", ("nin",)),
                               ("nout", "size", ()), ("out_index", "index", ("nout",)),
                               ("out", "out", ("count", "nfreq", "nout", "nin", 2)), _THREADS),
     "Complex frequency response (interleaved re, im) between named signals, for `count` parameter sets:\n"
     "out[b][k][y][u] = H(f_hz[k]) from input in_index[u] (0 <= . < NSIGNAL: the road inputs, then the\n"
     "loads) to output row out_index[y] (0 <= . < rows of the outputs function at these points),\n"
     "  H = (Cq + i w Cv - w^2 Ca) Z^-1 r + Du + i w Dud,  Z = K - w^2 M + i w C,\n"
     "r = Khat + i w Chat (road) or B (loads). Returns 0, -1 for an empty grid or selection or an index\n"
     "out of range, -2 when memory runs out."),
)
_C_TYPES = {"size": "size_t", "int": "int", "double": "double", "in": "const double *", "out": "double *",
            "out?": "double *", "index": "const int *"}


def c_prototype(prefix: str, function) -> str:
    """The C declaration of one :data:`C_API` entry, without the semicolon."""
    name, ret, args, _ = function
    params = ", ".join(_C_TYPES[kind] + ("" if kind in ("in", "out", "out?", "index") else " ") + arg
                       for arg, kind, _ in args)
    return f"{ret} {prefix}{name}({params})"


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
    c_api: tuple = C_API         # the exported C functions (name, result, arguments, doc)
    signals: object = None       # derive.outputs.SignalSpec: named inputs, loads and outputs
    structure: Structure = None  # symmetry, sparsity and elimination order of Z, for the C solver

    def c_prototypes(self):
        """(doc lines, declaration) of every exported C function, for the header."""
        return [(f[3].split("\n"), c_prototype(f"{self.name}_", f)) for f in self.c_api]


def kernel_spec(e: Energies, m: Matrices) -> KernelSpec:
    top = e.topology
    mats = m.as_dict()
    flat = [(name, i, j, mats[name][i, j]) for name in MATRIX_NAMES
            for i in range(mats[name].rows) for j in range(mats[name].cols)
            if mats[name][i, j] != 0]
    temps, reduced = sp.cse([v for *_, v in flat], symbols=sp.numbered_symbols("t"), order="canonical")
    cpr, ppr, tex = CPrinter(), PythonPrinter(), LaTeXPrinter().doprint
    temporaries = tuple((str(s), ppr.doprint(v), cpr.doprint(v)) for s, v in temps)
    entries = tuple(
        Entry(name, i, j, i * mats[name].cols + j, ppr.doprint(r), cpr.doprint(r), tex(v))
        for (name, i, j, v), r in zip(flat, reduced))
    ops = sp.count_ops([v for _, v in temps] + list(reduced))
    used = set().union(*(v.free_symbols for _, v in temps), *(r.free_symbols for r in reduced))
    used_names = {s.name for s in used}
    used_parameters = tuple((i, n) for i, n in enumerate(top.parameter_names) if n in used_names)
    imports = tuple(sorted(ppr.module_imports.get("numpy", ())))
    return KernelSpec(
        topology=top, name=top.name, dofs=top.dofs,
        dof_descriptions=top.dof_descriptions, dof_units=top.dof_units,
        inputs=INPUTS, parameters=top.parameters,
        shapes={k: (v.rows, v.cols) for k, v in mats.items()},
        temporaries=temporaries, entries=entries, operation_count=int(ops), used_parameters=used_parameters,
        python_imports=imports,
        energies_latex={"T": tex(e.T), "V": tex(e.V), "D": tex(e.D)},
        connectors=tuple((c.name, str(c.k), str(c.c), tex(c.elongation)) for c in e.connectors
                         if top.isolated or not c.name.startswith("isolator")),
        latex_names=LATEX_NAMES, dof_latex=tuple(tex(q) for q in e.coords.q), wheelbase_index=top.parameter_names.index("p"),
        signals=signal_spec(e), structure=structure(m),
    )
