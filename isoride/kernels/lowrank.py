"""Responses of many parameter sets that differ from a nominal one by low-rank terms.

A connector axis with elongation e = a^T q and rate k + i w c adds (k + i w c) a a^T to the
dynamic stiffness Z(w) = K - w^2 M + i w C. When only such rates scatter, a set's

    Z = Z0 + U D U^T,   R = R0 + U D E^T u,   D = diag(dk_j + i w dc_j),

with U = [a_1 ... a_r] fixed (the positions do not move), R the right-hand side of the input
phasor u (a tyre's rate couples the road in through E), and an output y = Cy X + F u changes by
Dd D (U^T X - E^T u) (a connector force read out). By Sherman-Morrison-Woodbury, with
G = Z0^-1 U, S = U^T G and g0 = U^T X0 - E^T u the nominal elongations less the input's,

    X = X0 + G c,   (I + D S) c = -D g0,   y = (Cy X0 + F u) + (Cy G - Dd) c,

one LU of Z0 per frequency (at construction: ``numpy.linalg.solve`` over the stack of
frequencies, each factored once for the axes and the loads together) and one r x r solve per
set and frequency. That solve is the symmetric capacitance form (D^-1 + S) c = -g0 (S is complex
symmetric as Z0 is), factored as L D L^T without pivoting in NumPy operations over every (set,
frequency) point of a block at once, or in C a SIMD lane per frequency (csrc/isoride_lowrank.c,
the same operations) where a compiler builds it; the sets of a frequency share S and differ in
the diagonal alone. A point whose multipliers exceed :data:`MAX_MULTIPLIER` is solved again as
(I + D S) c = -D g0 by LU with partial pivoting (``numpy.linalg.solve``).

The r x r work per point grows as r^3: it pays where r is well below the n DOFs of the direct
solve (bench/robust.py measures where it stops paying).

:func:`low_rank_factors` reads U, E and Dd from the exact sensitivities of the matrices; this
module takes arrays only.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.errors import InputError

__all__ = ["capacitance_flop_per_point", "lu_flop_per_point", "low_rank_pays", "LowRankFactors", "LowRankResponse",
           "low_rank_factors", "low_rank_frf", "rank_one", "BLOCK_POINTS", "C_BLOCK_POINTS", "MAX_MULTIPLIER",
           "RANK_RTOL"]

BLOCK_POINTS = 4096     # (set, frequency) points per elimination block: bounded memory, long NumPy calls
C_BLOCK_POINTS = 1 << 18    # per call of the C solver: its outputs (m, c, s, N) bounded, few calls per chunk
MAX_MULTIPLIER = 4.0    # largest |L[i, k]| accepted without pivoting
RANK_RTOL = 1e-10       # a sensitivity is rank one where the rest is below this share of it
TINY = 1e-300           # stands for a rate change of exactly zero: its 1/D stays finite


# --- the factors from the sensitivities -----------------------------------------------------

def capacitance_flop_per_point(r: int, m: int) -> int:
    """Floating-point operations of one (set, frequency) point of the low-rank path, r axes, m
    outputs, one right-hand side (a complex multiply-add 8, a multiply 6, a reciprocal 7):

    - D = dk + i w dc and 1/D: 2 + 7 per axis; the diagonal of D^-1 + S: 2 per axis;
    - L D L^T, step k with p = r-1-k rows below the pivot: reciprocal 7, multipliers 6 p, the
      lower triangle's update 8 p (p + 1) / 2, the right-hand side 8 p;
    - D^-1 6 r, back substitution 8 r (r - 1) / 2; the outputs 8 r m, |y|^2 weighted 4 m.

    The nominal's factorisation per frequency is shared by every set and not counted.
    """
    elimination = sum(7 + 6 * p + 4 * p * (p + 1) + 8 * p for p in range(r))
    return 11 * r + elimination + 6 * r + 4 * r * (r - 1) + 8 * r * m + 4 * m


def lu_flop_per_point(n: int) -> int:
    """Floating-point operations of one frequency point of the direct (LU) route, n DOFs, a
    multiply-add counted as two (what DGEMM's 2 n^3 counts):

    - Z = K - w^2 M + i w C: 3 per entry, 3 n^2;
    - the right-hand side (Khat + i w Chat)[1, e^{-i w p/V}]: 10 per row, 10 n;
    - LU with partial pivoting, step k = 0..n-1 with m = n-1-k rows below the pivot: moduli
      3 (m + 1), reciprocal of the pivot 4, multipliers 6 m, the complex update 8 m^2;
    - forward substitution 8 per entry of L, back substitution 8 per entry of U above the
      diagonal and 6 per diagonal entry: 8 n (n - 1) + 6 n;
    - the wheelbase phase (sincos) 40; PSD |x|^2 w^4 G 4 n + 3, rms accumulation 2 n.

    For n = 8: 192 + 80 + 1428 + 496 + 40 + 35 + 16 = 2287.
    """
    lu = sum(3 * (m + 1) + 4 + 6 * m + 8 * m * m for m in range(n))
    return 3 * n * n + 10 * n + lu + 8 * n * (n - 1) + 6 * n + 40 + 4 * n + 3 + 2 * n


def low_rank_pays(rank: int, n: int) -> bool:
    """Whether a rank-``rank`` update per set costs no more arithmetic per (set, frequency) than
    solving the n-DOF system directly (one output: the road quantities' usual case); e.g. up to
    9 axes for 8 DOFs (2,044 flop against 2,287), 5 for 5."""
    return capacitance_flop_per_point(rank, 1) <= lu_flop_per_point(n)


def rank_one(A, rtol=RANK_RTOL):
    """(a, sign) with A = sign a a^T for a symmetric rank-one ``A`` (n, n), else None."""
    A = np.asarray(A, float)
    scale = np.abs(A).max()
    if scale == 0 or not np.allclose(A, A.T, rtol=0, atol=rtol * scale):
        return None
    lam, V = np.linalg.eigh((A + A.T) / 2)
    top = int(np.argmax(np.abs(lam)))
    a, sign = np.sqrt(abs(lam[top])) * V[:, top], float(np.sign(lam[top]))
    if np.abs(A - sign * np.outer(a, a)).max() > rtol * scale:
        return None
    return a, sign


@dataclass(frozen=True)
class LowRankFactors:
    """The low-rank form of a set of parameters' sensitivities.

    ``U`` (n, r) holds the axes; a change dp (..., p) of the parameters moves axis j's rates
    by dk = dp @ k_map, dc = dp @ c_map (..., r). ``E`` (n_in, r) couples the inputs into the
    axes (dBk/dp = U diag(k_map[p]) E^T, dBc likewise with c_map), ``Dd`` (n_out, r) the axes
    into the outputs (dCq/dp = Dd diag(k_map[p]) U^T, dCv likewise, dDu = -Dd diag(k_map[p]) E^T).
    ``refused`` names the parameters (their positions in the sensitivities given) that are not
    of this form, with the reason.
    """

    U: np.ndarray
    k_map: np.ndarray
    c_map: np.ndarray
    E: np.ndarray
    Dd: np.ndarray
    refused: dict = field(default_factory=dict)

    @property
    def rank(self) -> int:
        return self.U.shape[1]

    def rates(self, dp):
        """(dk, dc) (..., r) of parameter changes ``dp`` (..., p)."""
        dp = np.asarray(dp, float)
        return dp @ self.k_map, dp @ self.c_map


def _coupling(dX, a, sign, scale, rtol):
    """e with dX = sign a e^T (columns of dX along a), else None; dX (n, m)."""
    e = sign * (a @ dX) / (a @ a)
    return e if np.abs(dX - sign * np.outer(a, e)).max() <= rtol * scale else None


def _row_coupling(dX, a, sign, scale, rtol):
    """d with dX = sign d a^T (rows of dX along a), else None; dX (m, n)."""
    d = sign * (dX @ a) / (a @ a)
    return d if np.abs(dX - sign * np.outer(d, a)).max() <= rtol * scale else None


def low_rank_factors(dM, dC, dK, dBk, dBc, dCq=None, dCv=None, dCa=None, dDu=None, dDud=None,
                     rtol=RANK_RTOL) -> LowRankFactors:
    """The axes and couplings of parameters whose sensitivities are rank one.

    Parameters
    ----------
    dM, dC, dK : ndarray (p, n, n)
        Sensitivities of the matrices to each of p parameters.
    dBk, dBc : ndarray (p, n, n_in)
        Of the input matrices (the road's Khat, Chat and any other inputs' load matrices).
    dCq, dCv, dCa : ndarray (p, n_out, n), optional
        Of the output matrices; dDu, dDud (p, n_out, n_in) of the feedthrough. Default: no outputs.

    A parameter is low-rank where it leaves M and Ca alone and moves either K alone (dK = s a a^T,
    dBk = s a e^T, dCq = s d a^T, dDu = -s d e^T, s = +-1; nothing in C, Bc, Cv, Dud) or C alone
    likewise (with Bc, Cv, Dud). Parameters on parallel axes with the same couplings (a
    connector's stiffness and damping) share one column of U.
    """
    dM, dC, dK = (np.asarray(x, float) for x in (dM, dC, dK))
    dBk, dBc = np.asarray(dBk, float), np.asarray(dBc, float)
    p, n = dK.shape[:2]
    n_in = dBk.shape[-1]
    outputs = dCq is not None
    n_out = np.shape(dCq)[1] if outputs else 0
    zero_out = np.zeros((p, n_out, n))
    dCq, dCv, dCa = (zero_out if x is None else np.asarray(x, float) for x in (dCq, dCv, dCa))
    zero_feed = np.zeros((p, n_out, n_in))
    dDu, dDud = (zero_feed if x is None else np.asarray(x, float) for x in (dDu, dDud))

    columns, refused = [], {}                      # columns: (a, [(parameter, "k" or "c", coefficient)], e, d)
    for j in range(p):
        moves = {name: np.any(x[j]) for name, x in (("M", dM), ("C", dC), ("K", dK), ("Bk", dBk), ("Bc", dBc),
                                                     ("Cq", dCq), ("Cv", dCv), ("Ca", dCa), ("Du", dDu),
                                                     ("Dud", dDud))}
        if moves["M"] or moves["Ca"]:
            refused[j] = "it moves the mass matrix" if moves["M"] else "it moves the acceleration outputs"
            continue
        if moves["K"] == moves["C"]:
            refused[j] = "it moves both K and C" if moves["K"] else "it moves neither K nor C"
            continue
        kind = "k" if moves["K"] else "c"
        A, B, Cy, Dx, others = ((dK[j], dBk[j], dCq[j], dDu[j], ("Bc", "Cv", "Dud")) if kind == "k"
                                else (dC[j], dBc[j], dCv[j], dDud[j], ("Bk", "Cq", "Du")))
        if any(moves[o] for o in others):
            refused[j] = f"it moves {', '.join(o for o in others if moves[o])} beside {kind.upper()}"
            continue
        found = rank_one(A, rtol)
        if found is None:
            refused[j] = f"its d{kind.upper()}/dp is not rank one"
            continue
        a, sign = found
        scale = np.abs(A).max()
        e = _coupling(B, a, sign, max(scale, np.abs(B).max()), rtol) if B.size else np.zeros(n_in)
        d = _row_coupling(Cy, a, sign, max(scale, np.abs(Cy).max()), rtol) if n_out else np.zeros(0)
        if e is None or d is None:
            refused[j] = "its input or output sensitivities are not along its axis"
            continue
        if n_out and np.abs(Dx + sign * np.outer(d, e)).max() > rtol * max(np.abs(Dx).max(), np.abs(d).max()
                                                                          * np.abs(e).max(), 1e-300):
            refused[j] = "its feedthrough sensitivity does not match its axis"
            continue
        for col in columns:                         # a parallel axis with the same couplings
            b = col[0]
            t = (a @ b) / (b @ b)
            if np.abs(a - t * b).max() <= rtol * np.abs(a).max() \
                    and np.allclose(e / t, col[2], rtol=rtol, atol=rtol * np.abs(e).max()) \
                    and np.allclose(d / t, col[3], rtol=rtol, atol=rtol * (np.abs(d).max() if d.size else 0)):
                col[1].append((j, kind, sign * t * t))
                break
        else:
            columns.append((a, [(j, kind, sign)], e, d))
    r = len(columns)
    U = np.zeros((n, r))
    k_map, c_map = np.zeros((p, r)), np.zeros((p, r))
    E, Dd = np.zeros((n_in, r)), np.zeros((n_out, r))
    for i, (a, members, e, d) in enumerate(columns):
        U[:, i], E[:, i], Dd[:, i] = a, e, d
        for j, kind, coefficient in members:
            (k_map if kind == "k" else c_map)[j, i] = coefficient
    return LowRankFactors(U, k_map, c_map, E, Dd, refused)


# --- the r x r solves -----------------------------------------------------------------------

def _capacitance_solve(inv_d, S, g0):
    """c = -(diag(inv_d) + S)^-1 g0 at every point, by L D L^T without pivoting.

    ``inv_d`` (r, s, N) is 1/D of s sets at N frequencies, ``S`` (r, r, N) complex symmetric and
    ``g0`` (r, c, N) are shared by the sets. Returns (c (r, c, s, N), ok (s, N)): ok is False
    where a multiplier exceeded :data:`MAX_MULTIPLIER` or the result is not finite; c is not to
    be used there.
    """
    r, s, N = inv_d.shape
    bound = MAX_MULTIPLIER / np.sqrt(2)                       # on |Re L| and |Im L|
    worst = np.zeros((s, 2 * N))
    A = np.empty((r, r, s, N), complex)                      # the lower triangle of the reduced matrix
    for i in range(r):
        A[i, :i + 1] = S[i, :i + 1][:, None, :]
        A[i, i] += inv_d[i]
    b = np.empty((r, g0.shape[1], s, N), complex)
    b[:] = -g0[:, :, None, :]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for k in range(r):
            inv = 1.0 / A[k, k]
            A[k, k] = inv
            if k + 1 == r:
                break
            col = A[k + 1:, k].copy()                         # the reduced column, before scaling
            L = col * inv
            np.maximum(worst, np.abs(L.view(float)).max(axis=0), out=worst)
            for i in range(k + 1, r):
                A[i, k + 1:i + 1] -= L[i - k - 1] * col[:i - k]
            A[k + 1:, k] = L
            b[k + 1:] -= L[:, None] * b[k][None]
        b *= A[np.arange(r), np.arange(r)][:, None]
        for k in range(r - 2, -1, -1):
            for j in range(k + 1, r):
                b[k] -= A[j, k] * b[j]
    ok = np.all(worst.reshape(s, N, 2) <= bound, axis=-1) & np.all(np.isfinite(b), axis=(0, 1))
    return b, ok


# --- the same solves in C (csrc/isoride_lowrank.c), where a compiler builds it ------------------

C_MAX_RANK, C_MAX_COLUMNS = 32, 8


def _c_block():
    """The C block solver, or None (no compiler: NumPy's elimination serves, with one warning)."""
    import ctypes

    from .loader import solver_function

    ptr = ctypes.c_void_p
    return solver_function(["isoride_lowrank.c"], "isoride_lowrank", "isoride_lowrank_block",
                           [ctypes.c_int] * 5 + [ptr] * 11 + [ctypes.c_double] * 2 + [ptr] * 4,
                           "the low-rank C solver is unavailable, using NumPy")


def split_parts(S, g0, H, Y0) -> tuple:
    """The real and imaginary parts of the nominal's arrays apart, contiguous, as
    :func:`c_capacitance_block` takes them."""
    return tuple(np.ascontiguousarray(part) for x in (S, g0, H, Y0) for part in (x.real, x.imag))


def c_capacitance_block(dk, dc, w, parts, weights=None):
    """The capacitance solves of a block of sets at every frequency by the C solver, ``parts``
    the nominal's S (r, r, N), g0 (r, c, N), H (m, r, N), Y0 (m, c, N) from :func:`split_parts`:
    (Y (m, c, s, N), ok (s, N)), or with ``weights`` (m, c, N) each set's sum of weights |y|^2
    over its points that are ok, (ms (s,), ok); None without the solver."""
    fn = _c_block()
    r, N = parts[0].shape[0], parts[0].shape[-1]
    m, c = parts[6].shape[0], parts[6].shape[1]
    s = dk.shape[0]
    if fn is None or r > C_MAX_RANK or c > C_MAX_COLUMNS:
        return None
    reals = [np.ascontiguousarray(x, float) for x in (dk, dc, w)]
    arrays = parts
    ok = np.empty((s, N), np.uint8)
    if weights is None:
        Y, ms, wt = np.empty((m, c, s, N), complex), None, None
    else:
        Y, ms, wt = None, np.empty(s), np.ascontiguousarray(weights, float)
    status = fn(r, s, N, m, c, *(a.ctypes.data for a in reals), *(a.ctypes.data for a in arrays),
                MAX_MULTIPLIER / np.sqrt(2), TINY, None if wt is None else wt.ctypes.data,
                None if Y is None else Y.ctypes.data, None if ms is None else ms.ctypes.data, ok.ctypes.data)
    if status != 0:
        raise InputError("the low-rank C solver is out of memory" if status == 2 else
                         f"the low-rank C solver refused its sizes (r={r}, c={c})")
    return (Y if weights is None else ms), ok.astype(bool)


class LowRankResponse:
    """Outputs of many scattered sets at frequencies ``w`` from one factorisation of the nominal.

    Parameters
    ----------
    M, C, K : ndarray (n, n)
        The nominal matrices (symmetric).
    U : ndarray (n, r)
        The scattered axes (:class:`LowRankFactors`).
    w : ndarray (N,)
        Frequencies, rad/s (0 for statics).
    R : ndarray (N, n, c)
        The nominal right-hand sides at each frequency: (Bk + i w Bc) u for input phasors u.
    E : ndarray (N, r, c), optional
        E^T u: the inputs' coupling into the axes at each frequency (default none).
    Cy : ndarray (N, m, n) or (m, n), optional
        The outputs y = Cy X + F at each frequency; default the DOFs themselves (Cy = I).
    F : ndarray (N, m, c), optional
        The nominal feedthrough (Du + i w Dud) u (default none).
    Dd : ndarray (m, r) or (N, m, r), optional
        The axes' coupling into the outputs (default none).
    engine : {"auto", "numpy"}
        Who runs the r x r solves: the C solver (csrc/isoride_lowrank.c) where it builds, else
        NumPy's elimination; "numpy" always the latter. The two differ by rounding.

    Raises
    ------
    InputError
        Where Z0 is singular at a frequency.
    """

    def __init__(self, M, C, K, U, w, R, E=None, Cy=None, F=None, Dd=None, engine="auto"):
        if engine not in ("auto", "numpy"):
            raise InputError(f"engine must be 'auto' (the C solver where it builds) or 'numpy', got {engine!r}")
        self.engine = engine
        M, C, K, U = (np.asarray(x, float) for x in (M, C, K, U))
        w = np.atleast_1d(np.asarray(w, float))
        R = np.asarray(R, complex)
        n, r = U.shape
        nf, c = w.size, R.shape[-1]
        Cy = np.eye(n) if Cy is None else np.asarray(Cy, complex)
        Cy = np.broadcast_to(Cy, (nf, *Cy.shape[-2:]))
        m = Cy.shape[1]
        E = np.zeros((nf, r, c)) if E is None else np.broadcast_to(E, (nf, r, c))
        F = np.zeros((nf, m, c)) if F is None else np.broadcast_to(F, (nf, m, c))
        Dd = np.zeros((nf, m, r)) if Dd is None else np.broadcast_to(Dd, (nf, m, r))
        R = np.broadcast_to(R, (nf, n, c))
        self.w, self.rank, self.shape = w, r, (m, c)
        W = w[:, None, None]
        Z = K[None] - W**2 * M[None] + 1j * W * C[None]
        try:                                   # one LU per frequency, for the axes and the loads at once
            sol = np.linalg.solve(Z, np.concatenate([np.broadcast_to(U, (nf, n, r)), R], axis=-1))
        except np.linalg.LinAlgError:
            raise InputError("the nominal dynamic stiffness is singular at a frequency of the grid") from None
        if not np.all(np.isfinite(sol)):
            raise InputError("the nominal response is not finite at a frequency of the grid")
        G, X0 = sol[..., :r], sol[..., r:]
        Ut = U.T[None]
        S = Ut @ G
        g0 = Ut @ X0 - E
        H = Cy @ G - Dd
        Y0 = Cy @ X0 + F
        S = (S + np.swapaxes(S, 1, 2)) / 2                         # symmetric as Z0 is
        # point-last layouts: (row, column, frequency) for the elimination's broadcasting
        self._S = np.ascontiguousarray(np.moveaxis(S, 0, -1))
        self._g0 = np.ascontiguousarray(np.moveaxis(g0, 0, -1))
        self._H = np.ascontiguousarray(np.moveaxis(H, 0, -1))
        self._Y0 = np.ascontiguousarray(np.moveaxis(Y0, 0, -1))
        self._parts = None                     # their real and imaginary parts apart, for the C solver

    def _rates(self, dk, dc):
        dk, dc = np.atleast_2d(np.asarray(dk, float)), np.atleast_2d(np.asarray(dc, float))
        if dk.shape != dc.shape or dk.shape[-1] != self.rank:
            raise InputError(f"dk and dc must both have shape (S, {self.rank}), got {dk.shape} and {dc.shape}")
        return dk, dc

    def _block(self, dk, dc, weights=None):
        """Outputs (m, c, s, N) of a block of s sets; with ``weights`` (m, c, N) each set's sum of
        weights |y|^2 instead, (s,)."""
        r, w = self.rank, self.w
        if r > 0 and self.engine != "numpy":
            if self._parts is None:
                self._parts = split_parts(self._S, self._g0, self._H, self._Y0)
            done = c_capacitance_block(dk, dc, w, self._parts, weights)
            if done is not None:
                out, ok = done
                if not ok.all():                                                  # pivoted LU there
                    bad = np.nonzero(~ok)
                    Yb = self._pivoted(dk, dc, bad)                               # (k, m, c)
                    if weights is None:
                        out[(slice(None), slice(None), *bad)] = np.moveaxis(Yb, 0, -1)
                    else:
                        np.add.at(out, bad[0], np.einsum("kmc,kmc->k", np.abs(Yb) ** 2,
                                                          np.moveaxis(weights[..., bad[1]], -1, 0)))
                return out
        Y = np.broadcast_to(self._Y0[:, :, None, :], (*self.shape, dk.shape[0], w.size)).copy()
        if r > 0:
            D = dk.T[:, :, None] + 1j * w * dc.T[:, :, None]                     # (r, s, N)
            with np.errstate(divide="ignore", invalid="ignore"):
                inv_d = 1.0 / np.where(D == 0, TINY, D)                           # an axis left alone: c = 0
            cvec, ok = _capacitance_solve(inv_d, self._S, self._g0)
            bad = np.nonzero(~ok)
            cvec[(slice(None), slice(None), *bad)] = 0.0                          # solved below, pivoted
            for j in range(r):
                Y += self._H[:, j][:, None, None, :] * cvec[j][None]
            if bad[0].size:
                Y[(slice(None), slice(None), *bad)] = np.moveaxis(self._pivoted(dk, dc, bad), 0, -1)
        if weights is None:
            return Y
        return np.einsum("mcsn,mcn->s", Y.real ** 2 + Y.imag ** 2, weights)

    def _pivoted(self, dk, dc, bad):
        """y (k, m, c) at the points ``bad`` (set, frequency indices) by LU with partial pivoting of
        (I + D S) c = -D g0."""
        r = self.rank
        Db = dk[bad[0]] + 1j * self.w[bad[1], None] * dc[bad[0]]                   # (k, r)
        Sb = np.moveaxis(self._S[..., bad[1]], -1, 0)
        gb = np.moveaxis(self._g0[..., bad[1]], -1, 0)
        cb = np.linalg.solve(np.eye(r) + Db[:, :, None] * Sb, -Db[:, :, None] * gb)    # (k, r, c)
        Hb = np.moveaxis(self._H[..., bad[1]], -1, 0)                               # (k, m, r)
        return np.moveaxis(self._Y0[..., bad[1]], -1, 0) + Hb @ cb

    def _c_solves(self) -> bool:
        """Whether the C solver takes this response's solves (it builds, and r and c are within its sizes)."""
        return (self.rank > 0 and self.engine != "numpy" and self.rank <= C_MAX_RANK
                and self.shape[1] <= C_MAX_COLUMNS and _c_block() is not None)

    def _blocks(self, dk, dc, weights=None):
        dk, dc = self._rates(dk, dc)
        step = max(1, (C_BLOCK_POINTS if self._c_solves() else BLOCK_POINTS) // max(1, self.w.size))
        for start in range(0, dk.shape[0], step):
            yield start, self._block(dk[start:start + step], dc[start:start + step], weights)

    def responses(self, dk, dc) -> np.ndarray:
        """Outputs (S, N, m, c) of the sets whose axes' rates move by ``dk``, ``dc`` (S, r)."""
        dk, dc = self._rates(dk, dc)
        out = np.empty((dk.shape[0], self.w.size, *self.shape), complex)
        for start, Y in self._blocks(dk, dc):
            out[start:start + Y.shape[2]] = np.moveaxis(Y, (2, 3), (0, 1))
        return out

    def mean_square(self, dk, dc, weights) -> np.ndarray:
        """sum over frequencies and outputs of weights |y|^2 (S,); ``weights`` (N, m) or (N, m, c)."""
        wt = np.asarray(weights, float)
        wt = np.moveaxis(wt if wt.ndim == 3 else wt[..., None], 0, -1)             # (m, c, N)
        wt = np.broadcast_to(wt, (*self.shape, self.w.size))
        wt = np.ascontiguousarray(wt)
        dk, dc = self._rates(dk, dc)
        out = np.empty(dk.shape[0])
        for start, ms in self._blocks(dk, dc, wt):
            out[start:start + ms.shape[0]] = ms
        return out


def low_rank_frf(M, C, K, Bk, Bc, U, E, w, dk, dc, engine="auto") -> np.ndarray:
    """X (S, N, n, n_in) solving (Z0 + U D U^T) X = (Bk + i w Bc) + U D E^T for every set.

    ``M, C, K`` (n, n) and ``Bk, Bc`` (n, n_in) nominal, ``U`` (n, r), ``E`` (n_in, r), ``w``
    (N,) rad/s, ``dk, dc`` (S, r) each set's change of the axes' rates (D = diag(dk + i w dc));
    ``engine`` as for :class:`LowRankResponse`.
    """
    w = np.atleast_1d(np.asarray(w, float))
    R = np.asarray(Bk)[None] + 1j * w[:, None, None] * np.asarray(Bc)[None]
    Et = np.broadcast_to(np.asarray(E, float).T, (w.size, *np.shape(E)[::-1]))
    return LowRankResponse(M, C, K, U, w, R, E=Et, engine=engine).responses(dk, dc)
