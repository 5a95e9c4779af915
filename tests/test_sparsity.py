"""derive/sparsity.py: the structure of Z the generator hands the C solver's symmetric path."""
import numpy as np
import pytest
import sympy as sp

from isoride.derive.lagrange import Matrices
from isoride.derive.sparsity import factor_pattern, minimum_degree_order, structure


def numeric_factor_nonzeros(A, order):
    """Bit masks of L's nonzeros (below the diagonal) from an actual LDL^T of P A P^T."""
    P = A[np.ix_(order, order)].astype(float).copy()
    n = len(order)
    for k in range(n):
        P[k + 1:, k] /= P[k, k]
        P[k + 1:, k + 1:] -= np.outer(P[k + 1:, k], P[k, k + 1:])
    return tuple(sum(1 << i for i in range(k + 1, n) if P[i, k] != 0) for k in range(n))


@pytest.mark.parametrize("seed", range(6))
def test_factor_pattern_is_the_fill_of_a_numeric_factorisation(seed):
    """Random sparse symmetric, diagonally dominant matrices (generic values: no cancellation):
    the symbolic fill equals the nonzeros of a numeric LDL^T, in the natural and the minimum
    degree order, and minimum degree never fills more."""
    rng = np.random.default_rng(seed)
    n = 9
    mask = np.triu(rng.random((n, n)) < 0.3, 1)
    mask = mask | mask.T
    A = np.where(mask, rng.normal(size=(n, n)), 0.0)
    A = A + A.T + np.diag(np.abs(A).sum(axis=1) * 2 + 1)
    nonzero = (A != 0).tolist()
    natural = tuple(range(n))
    md = minimum_degree_order(nonzero)
    assert sorted(md) == list(natural)
    for order in (natural, md):
        assert factor_pattern(nonzero, order) == numeric_factor_nonzeros(A, order)
    count = lambda L: sum(bin(x).count("1") for x in L)
    assert count(factor_pattern(nonzero, md)) <= count(factor_pattern(nonzero, natural))


def test_minimum_degree_eliminates_an_arrow_hub_last():
    """An arrow matrix (row and column 0 full, else diagonal): eliminating the hub first fills
    everything; minimum degree leaves it to the end and fills nothing."""
    n = 6
    nonzero = [[i == j or i == 0 or j == 0 for j in range(n)] for i in range(n)]
    order = minimum_degree_order(nonzero)
    assert 0 in order[-2:]                  # (with one leaf left, hub and leaf tie)
    assert sum(bin(x).count("1") for x in factor_pattern(nonzero, order)) == n - 1    # no fill
    assert factor_pattern(nonzero, tuple(range(n)))[0] == sum(1 << i for i in range(1, n))


def test_structure_of_a_symbolic_system():
    """Symmetry is decided on the expressions, patterns are SymPy's exact zeros, and the
    operation counts follow."""
    a, b, c = sp.symbols("a b c", positive=True)
    M = sp.diag(a, b, c)
    K = sp.Matrix([[a + b, -b, 0], [-b, b + c, -c], [0, -c, c]])
    C = sp.zeros(3)
    C[0, 0] = a * b
    Kh, Ch = sp.Matrix([[a, 0], [0, 0], [0, 0]]), sp.zeros(3, 2)
    s = structure(Matrices(M=M, C=C, K=K, Khat=Kh, Chat=Ch))
    assert s.symmetric
    assert s.M == (0b001, 0b010, 0b100) and s.C == (0b001, 0, 0) and s.K == (0b011, 0b111, 0b110)
    assert s.Khat == (0b001, 0) and s.Chat == (0, 0)
    assert s.masks("K") == "{0x3, 0x7, 0x6}"
    assert s.order == (0, 1, 2) and s.L == (0b010, 0b100, 0)     # a chain: no fill
    assert s.updates == 2 and s.dense_updates == 4
    K2 = K.copy()
    K2[0, 1] = -2 * b
    assert not structure(Matrices(M=M, C=C, K=K2, Khat=Kh, Chat=Ch)).symmetric
