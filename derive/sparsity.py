"""The structure of Z = K - w^2 M + i w C, for the C solver's symmetric path.

From the symbolic matrices: whether M, C and K are symmetric, which entries can be nonzero
(an entry SymPy holds as exactly 0 is zero for every parameter set), an elimination order
that keeps the factor sparse (greedy minimum degree) and the factor's pattern in that order,
fill-in included. The solver (csrc/isoride_solver.h) skips every structural zero at compile
time; the order only affects speed, never which answer is accepted: its threshold test
decides that per block of frequencies, and partial pivoting takes any block it refuses.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from isoride.core.errors import InputError

from .lagrange import Matrices

__all__ = ["Structure", "structure", "minimum_degree_order", "factor_pattern"]


@dataclass(frozen=True)
class Structure:
    symmetric: bool
    order: tuple          # elimination order: row/column order[r] of Z is eliminated r-th
    M: tuple              # bit mask per column j (DOF order): bit i set if entry (i, j) can be nonzero
    C: tuple
    K: tuple
    Khat: tuple           # per input column
    Chat: tuple
    L: tuple              # per column k of the factor, in the elimination order, below the diagonal
    updates: int          # complex multiply-adds of one factorisation with these zeros skipped
    dense_updates: int    # the same for a dense symmetric factorisation

    def masks(self, name: str) -> str:
        """A C initializer of one pattern: {0x.., ...}."""
        return "{" + ", ".join(f"{m:#x}" for m in getattr(self, name)) + "}"


def _columns(A: sp.Matrix) -> tuple:
    return tuple(sum(1 << i for i in range(A.rows) if A[i, j] != 0) for j in range(A.cols))


def minimum_degree_order(nonzero) -> tuple:
    """Greedy minimum degree on the graph of a symmetric pattern (nonzero[i][j] booleans):
    eliminate the vertex with the fewest remaining neighbours (the lowest index on a tie),
    joining its neighbours into a clique."""
    n = len(nonzero)
    adjacent = [{j for j in range(n) if j != i and nonzero[i][j]} for i in range(n)]
    left, order = set(range(n)), []
    while left:
        v = min(left, key=lambda i: (len(adjacent[i] & left), i))
        near = adjacent[v] & left
        for a in near:
            adjacent[a] |= near - {a}
        order.append(v)
        left.remove(v)
    return tuple(order)


def factor_pattern(nonzero, order) -> tuple:
    """The pattern of L (below the diagonal) of P Z P^T, P the order: bit i of entry k set if
    L[i][k] can be nonzero (symbolic elimination: column k's rows fill each other's)."""
    n = len(order)
    filled = [[bool(nonzero[order[i]][order[j]]) for j in range(n)] for i in range(n)]
    for k in range(n):
        rows = [i for i in range(k + 1, n) if filled[i][k]]
        for i in rows:
            for j in rows:
                filled[i][j] = True
    return tuple(sum(1 << i for i in range(k + 1, n) if filled[i][k]) for k in range(n))


def _updates(L: tuple, n: int) -> int:
    """Complex multiply-adds of the left-looking factor: column j takes, from every column
    k < j with L[j][k] nonzero, the rows i >= j where L[i][k] is nonzero."""
    return sum(1 for j in range(n) for k in range(j) if L[k] >> j & 1 for i in range(j, n) if L[k] >> i & 1)


def structure(m: Matrices) -> Structure:
    n = m.M.rows
    if n > 64 or m.Khat.cols > 64:
        raise InputError(f"the solver's row masks are 64 bits wide: {n} DOFs and {m.Khat.cols} inputs")
    symmetric = all(sp.expand(A[i, j] - A[j, i]) == 0 for A in (m.M, m.C, m.K) for i in range(n) for j in range(i))
    nonzero = [[any(A[i, j] != 0 for A in (m.M, m.C, m.K)) for j in range(n)] for i in range(n)]
    order = minimum_degree_order(nonzero)
    L = factor_pattern(nonzero, order)
    dense = factor_pattern([[True] * n] * n, tuple(range(n)))
    return Structure(symmetric=symmetric, order=order, M=_columns(m.M), C=_columns(m.C), K=_columns(m.K),
                     Khat=_columns(m.Khat), Chat=_columns(m.Chat), L=L, updates=_updates(L, n),
                     dense_updates=_updates(dense, n))
