"""Equations of motion by Lagrange's equations, and their matrices.

    d/dt(dL/dqdot) - dL/dq + dD/dqdot = 0,   L = T - V

gives, for small motions, ``M qdd + C qd + K q = Khat u + Chat ud``. The equations are linear
with constant coefficients when dL/dqd, dL/dq and dD/dqd are affine in z = (q, qd, u, ud), as
for quadratic energies, and the matrices are then second derivatives (X_a,b the matrix of
d2X / da_i db_j):

    M = L_qd,qd    C = L_qd,q - L_q,qd + D_qd,qd    K = D_qd,q - L_q,q
    Khat = L_q,u - D_qd,u    Chat = L_q,ud - L_qd,u - D_qd,ud

Checked on the way: every second derivative used is free of z, the road accelerations'
coefficient L_qd,ud vanishes and so does the equations' constant part (D_qd - L_q at z = 0).
Where a check fails, the expanded equations are read term by term (:func:`read_off`), which
names the term at fault.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .energies import DerivationError, Energies

__all__ = ["Matrices", "Differentiator", "equations_of_motion", "matrices", "read_off", "time_derivative"]


@dataclass(frozen=True)
class Matrices:
    M: sp.Matrix
    C: sp.Matrix
    K: sp.Matrix
    Khat: sp.Matrix   # n x 2: road displacement input, columns front, rear
    Chat: sp.Matrix   # n x 2: road velocity input

    def as_dict(self):
        return {"M": self.M, "C": self.C, "K": self.K, "Khat": self.Khat, "Chat": self.Chat}


class Differentiator:
    """d expr / dx, equal to ``sp.diff(expr, x)``, by the sum, product and power rules and
    those of sin and cos (anything else goes to ``sp.diff``), remembered per subexpression:
    a factor shared by many expressions is differentiated once, and an expression free of x
    is skipped without a walk (its free symbols are remembered too). A product's terms are
    built in one ``Mul``, so that a number such as the 2 of d(e**2) meets the product's other
    numbers before it could be distributed over a sum: k*e**2/2 gives k*e*de, not
    k*e*(2*de)/2."""

    def __init__(self):
        self._symbols, self._derivatives = {}, {}

    def free_symbols(self, expr) -> frozenset:
        found = self._symbols.get(expr)
        if found is None:
            if expr.is_Symbol:
                found = frozenset((expr,))
            elif expr.is_Add or expr.is_Mul or expr.is_Pow or isinstance(expr, (sp.sin, sp.cos)):
                found = frozenset().union(*map(self.free_symbols, expr.args))
            else:
                found = frozenset(expr.free_symbols)
            self._symbols[expr] = found
        return found

    def _factors(self, expr, x) -> tuple:
        """Factors whose product is d expr / dx, for expr holding x."""
        if expr.is_Symbol:
            return ()
        if expr.is_Pow and x not in self.free_symbols(expr.exp):
            base, n = expr.args
            return (n, base ** (n - 1), self(base, x))
        if isinstance(expr, sp.cos):
            return (sp.S.NegativeOne, sp.sin(expr.args[0]), self(expr.args[0], x))
        if isinstance(expr, sp.sin):
            return (sp.cos(expr.args[0]), self(expr.args[0], x))
        return (self(expr, x),)

    def __call__(self, expr, x):
        if x not in self.free_symbols(expr):
            return sp.S.Zero
        key = (expr, x)
        found = self._derivatives.get(key)
        if found is not None:
            return found
        if expr.is_Symbol:
            found = sp.S.One
        elif expr.is_Add:
            found = sp.Add(*[self(a, x) for a in expr.args])
        elif expr.is_Mul:
            args = expr.args
            found = sp.Add(*[sp.Mul(*args[:k], *self._factors(a, x), *args[k + 1:])
                             for k, a in enumerate(args) if x in self.free_symbols(a)])
        elif expr.is_Pow and x not in self.free_symbols(expr.exp) or isinstance(expr, (sp.sin, sp.cos)):
            found = sp.Mul(*self._factors(expr, x))
        else:
            found = sp.diff(expr, x)
        self._derivatives[key] = found
        return found


def _accelerations(syms):
    return tuple(sp.Symbol(f"{s.name}dot", real=True) for s in syms)  # y_dot -> y_dotdot


def time_derivative(expr, e: Energies):
    """Total time derivative of f(q, qd, u, ud)."""
    c = e.coords
    pairs = list(zip(c.q, c.qd)) + list(zip(c.qd, _accelerations(c.qd)))
    pairs += list(zip(c.u, c.ud)) + list(zip(c.ud, _accelerations(c.ud)))
    return sum((sp.diff(expr, a) * b for a, b in pairs), sp.S.Zero)


def equations_of_motion(e: Energies) -> list:
    """One expression per DOF, equal to zero along motions."""
    L = e.T - e.V
    c = e.coords
    return [sp.expand(time_derivative(sp.diff(L, qd), e) - sp.diff(L, q) + sp.diff(e.D, qd))
            for q, qd in zip(c.q, c.qd)]


def read_off(e: Energies) -> Matrices:
    """M, C, K, Khat, Chat read off the expanded equations of motion, term by term.

    Every term must hold exactly one coordinate, rate, acceleration or input to the first
    power; anything else means the energies were not quadratic: a :class:`DerivationError`
    naming the topology, the equation's DOF and the term.
    """
    c = e.coords
    columns = {}
    for name, syms, sign in (("M", _accelerations(c.qd), 1), ("C", c.qd, 1), ("K", c.q, 1),
                             ("Khat", c.u, -1), ("Chat", c.ud, -1)):
        for j, s in enumerate(syms):
            columns[s] = (name, j, sign)
    n = len(c.q)
    terms = {name: [[[] for _ in range(2 if name in ("Khat", "Chat") else n)] for _ in range(n)]
             for name in ("M", "C", "K", "Khat", "Chat")}
    for i, eq in enumerate(equations_of_motion(e)):
        for term in sp.Add.make_args(eq):
            found = [s for s in term.free_symbols if s in columns]
            if len(found) != 1 or sp.degree(term, found[0]) != 1:
                raise DerivationError(f"{e.topology.name}: the equation of {c.q[i].name} has the term {term}, "
                                      "not linear in one coordinate, rate, acceleration or road input")
            name, j, sign = columns[found[0]]
            terms[name][i][j].append(sign * term / found[0])
    return Matrices(*(sp.Matrix([[sp.Add(*t) for t in row] for row in terms[name]])
                      for name in ("M", "C", "K", "Khat", "Chat")))


class _NotQuadratic(Exception):
    pass


class _Quadratic:
    """An energy X's second derivatives d2X / da db (a, b in z, one of them among ``rows``),
    each summed over the terms of X that hold both and checked to be free of z, and the
    constant parts of dX/da for a among ``rows``."""

    def __init__(self, X, z: tuple, rows: set, d: Differentiator):
        self.index = {s: k for k, s in enumerate(z)}
        parts, self.constants = {}, {}
        for term in sp.Add.make_args(sp.sympify(X)):
            symbols = d.free_symbols(term)
            held = [s for s in z if s in symbols]
            for ka, a in enumerate(held):
                first = d(term, a)
                if a in rows:
                    self.constants.setdefault(a, []).append(first.xreplace({s: 0 for s in held}))
                for b in held[ka:]:
                    if a in rows or b in rows:
                        parts.setdefault((a, b), []).append(d(first, b))
        zs = set(z)
        self.second = {}
        for key, p in parts.items():
            value = sp.Add(*p)
            if value.free_symbols & zs and sp.expand(value).free_symbols & zs:
                raise _NotQuadratic
            self.second[key] = value

    def __call__(self, a, b):
        """d2X / da db: one expression for (a, b) and (b, a)."""
        key = (a, b) if self.index[a] <= self.index[b] else (b, a)
        return self.second.get(key, sp.S.Zero)

    def constant(self, a):
        """dX/da at z = 0."""
        return sp.Add(*self.constants.get(a, ()))


def matrices(e: Energies) -> Matrices:
    """M, C, K, Khat, Chat as second derivatives of the energies (see the module's docstring).

    A symmetric entry pair of M, C or K is one expression. Energies whose equations are not
    linear go to :func:`read_off`, which raises a :class:`DerivationError` naming the
    topology, the equation's DOF and the term.
    """
    c = e.coords
    z = c.q + c.qd + c.u + c.ud
    d = Differentiator()
    try:
        T, V = (_Quadratic(X, z, set(c.q + c.qd), d) for X in (e.T, e.V))
        D = _Quadratic(e.D, z, set(c.qd), d)
    except _NotQuadratic:
        return read_off(e)
    if any(T(qd, ud) - V(qd, ud) != 0 for qd in c.qd for ud in c.ud):
        return read_off(e)
    for q, qd in zip(c.q, c.qd):
        constant = D.constant(qd) - T.constant(q) + V.constant(q)
        if constant != 0 and sp.expand(constant) != 0:
            return read_off(e)
    n, q, qd, u, ud = len(c.q), c.q, c.qd, c.u, c.ud
    matrix = lambda f, cols: sp.Matrix(n, cols, f)  # noqa: E731
    # L = T - V, each sum led by the term that is usually nonzero
    return Matrices(
        M=matrix(lambda i, j: T(qd[i], qd[j]) - V(qd[i], qd[j]), n),
        C=matrix(lambda i, j: D(qd[i], qd[j]) + T(qd[i], q[j]) - V(qd[i], q[j]) - T(q[i], qd[j]) + V(q[i], qd[j]), n),
        K=matrix(lambda i, j: V(q[i], q[j]) - T(q[i], q[j]) + D(qd[i], q[j]), n),
        Khat=matrix(lambda i, j: -V(q[i], u[j]) + T(q[i], u[j]) - D(qd[i], u[j]), len(u)),
        Chat=matrix(lambda i, j: -D(qd[i], ud[j]) + T(q[i], ud[j]) - V(q[i], ud[j]) - T(qd[i], u[j]) + V(qd[i], u[j]),
                    len(ud)),
    )
