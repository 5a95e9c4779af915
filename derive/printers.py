"""Printers: SymPy's NumPy, C99 and LaTeX printers, overriding only what they must.

The code printers run with ``strict=True``: an expression that cannot be printed stops the
build. Every printer takes a sum's terms and a product's factors in SymPy's own canonical
order (``order="none"``) instead of sorting them by degree, which is much of the printing
time; that order is a fixed function of the expression, so the text is the same on every
run. :class:`Entry` is one printed matrix entry, as the templates read it.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp
from sympy.printing.c import C99CodePrinter
from sympy.printing.latex import LatexPrinter
from sympy.printing.numpy import NumPyPrinter

__all__ = ["CPrinter", "PythonPrinter", "LaTeXPrinter", "Entry"]


@dataclass(frozen=True)
class Entry:
    """One nonzero entry of a generated matrix, printed for the templates."""
    matrix: str
    row: int
    col: int
    index: int       # flat row-major index within the matrix
    python: str
    c: str
    latex: str = ""  # for the equations document, where it shows the entry


class CPrinter(C99CodePrinter):
    """C99 with small integer powers as products (``x*x``, not ``pow(x, 2)``)."""

    def __init__(self):
        super().__init__({"strict": True, "order": "none"})

    def _print_Pow(self, expr):
        base, exp = expr.as_base_exp()
        if exp.is_Integer and 2 <= int(exp) <= 4:
            b = self.parenthesize(base, sp.printing.precedence.PRECEDENCE["Mul"])
            return "*".join([b] * int(exp))
        if exp.is_Integer and -4 <= int(exp) <= -1:
            return f"1.0/({self._print(base ** -exp)})"
        return super()._print_Pow(expr)


class PythonPrinter(NumPyPrinter):
    """NumPy functions by bare name (the template imports them from numpy)."""

    def __init__(self):
        super().__init__({"fully_qualified_modules": False, "strict": True, "order": "none"})


class LaTeXPrinter(LatexPrinter):
    """LaTeX, each symbol's name translated once (``iso1_kx`` -> ``iso_{1 kx}``)."""

    def __init__(self):
        super().__init__({"order": "none"})
        self._symbols = {}

    def _print_Symbol(self, expr, style="plain"):
        key = (expr, style)
        if key not in self._symbols:
            self._symbols[key] = super()._print_Symbol(expr, style)
        return self._symbols[key]
