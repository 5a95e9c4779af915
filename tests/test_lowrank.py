"""The low-rank path: Sherman-Morrison-Woodbury responses of scattered connector rates against
the direct solve on random layouts, at and between their resonances, within a bound derived from
the conditioning; the factors read from the sensitivities; robust()'s choice of path.

The bound. For one set, frequency and input, SMW computes X = X0 + G c from X0 = Z0^-1 R,
G = Z0^-1 U (LU of Z0) and the capacitance solve (D^-1 + S) c = -g0, S = U^T G, g0 = U^T X0 - E^T u.
A backward-stable solve of A x = b errs componentwise by at most e |A^-1| |A| |x| (Skeel; e = k u,
u the unit round-off, k = 4 m for an m x m matrix: LU's backward error with a growth factor of
order one; every step of SMW takes k = 4 (n + r), which covers the products and sums that join
them). To first order the errors of X0 and G pass into S and g0 and through the capacitance
solve into c; that solve's own error counts in the scaling the elimination is invariant to, D^1/2,
whose equilibrated capacitance Ch = I + D^1/2 S D^1/2 is that of D^-1 + V^T Z0^-1 U:

    |dX0| <= e |Z0^-1| |Z0| |X0|,  |dG| <= e |Z0^-1| |Z0| |G|,
    |dc| <= |(D^-1 + S)^-1| |U^T| (|dG| |c| + |dX0|) + |D^1/2| e |Ch^-1| |Ch| |D^-1/2 c|,
    |dX| <= |dX0| + |dG| |c| + |G| |dc|.

Where Ch is ill-conditioned (a set's resonance moved onto the grid frequency, lightly damped),
|Ch^-1| |Ch| grows and so does the bound: cond(Ch) is computed and reported. The direct solve it
is compared with errs by e |Z^-1| |Z| |X| (Z the set's own dynamic stiffness), so the two differ
by at most the sum; an output y = Cy X by |Cy| times it (Cy the set's own output rows). An rms,
a weighted 2-norm of outputs over the grid, differs by at most the weighted norm of that (the
triangle inequality); a peak force (1-Lipschitz in its two phasors) by the largest over the grid.

The modes. Both routes reduce a set's pencil with the same X = L^-1 of the config's mass matrix
(M does not scatter): the direct one solves A = X K X^T, the low-rank one A0 + W D W^T with
A0 = X K0 X^T, W = X U; in exact arithmetic both are X (K0 + U D U^T) X^T. Eigenvalues of
symmetric matrices move by at most the 2-norm of a change (Weyl), a backward-stable eigensolver
adds e ||A||_2, and the products err componentwise by e times the products of the magnitudes:

    |lam_lr - lam_d| <= || e (|X| |K0| |X^T| + |W| |D| |W^T| + |X| |Ks| |X^T|) + |X| |dK| |X^T| ||_2
                        + e (||A_lr||_2 + ||A_d||_2) + 2 || |dX| |Ks| |X^T| ||_2,

Ks the set's own stiffness, dK = K0 + U D U^T - Ks the factors' representation of it (its
rounding), dX the difference of the two routes' X where they were computed apart; a frequency
f = sqrt(lam) / 2 pi then differs by |lam_lr - lam_d| / (4 pi^2 (f_lr + f_d)). The bound is on the
absolute error, e ||A||_2 with ||A||_2 the highest eigenvalue: relative to the lowest modes it is
(f_max / f)^2 times larger, which the test shows stays within the promise for the modes it reads.
"""
from pathlib import Path

import numpy as np
import pytest

import isoride
from conftest import random_values
from isoride.analysis.transfer import signal_matrices
from isoride.core.errors import ConfigError, InputError
from isoride.kernels import lowrank
from isoride.kernels.lowrank import LowRankResponse, low_rank_factors, low_rank_frf
from isoride.studies.distributed import Pool
from isoride.studies.objectives import read_quantity
from isoride.studies.robust import low_rank_chunk, low_rank_plan, quantities_chunk, robust

U_ROUND = np.finfo(float).eps / 2
RATES = ("stiffness", "damping")
REQUIRED = 1e-9          # the low-rank path's promise, relative to each quantity's value


@pytest.fixture(scope="module")
def kaul():
    return isoride.load("kaul2019")


def rates_only(model):
    """A scatter that holds every parameter but the stiffness and damping rates."""
    return {p.name: "0" for p in model.parameters if p.kind.name not in RATES}


def random_layout(model, seed):
    """The model at a random parameter set within the spec's design bounds (one it accepts)."""
    rng = np.random.default_rng(seed)
    while True:
        try:
            return model.with_values(**random_values(model.topology, rng))
        except (ConfigError, InputError):
            continue


def sensitivities(model, p, idx):
    J, S = model.matrix_jacobians(p), model.signal_jacobians(p)
    return (J.M[idx], J.C[idx], J.K[idx], np.concatenate([J.Khat[idx], S.B[idx]], -1),
            np.concatenate([J.Chat[idx], np.zeros_like(S.B[idx])], -1), S.Cq[idx], S.Cv[idx], S.Ca[idx],
            S.Du[idx], S.Dud[idx])


def rate_indices(model):
    return [j for j, p in enumerate(model.parameters) if p.kind.name in RATES]


def scattered_sets(model, idx, count, seed, spread=0.15):
    """``count`` parameter sets with the rates ``idx`` moved by up to ``spread`` (the production
    three sigma) each way, uniformly: the scatter's extremes as often as its middle."""
    rng = np.random.default_rng(seed)
    P = np.tile(model.parameter_vector(), (count, 1))
    P[:, idx] *= 1 + rng.uniform(-spread, spread, (count, len(idx)))
    return P


def resonances(model, P):
    """The damped natural frequencies (Hz) of the sets ``P``, each once."""
    M, C, K = (np.asarray(x) for x in signal_matrices(model, P)[:3])
    n = M.shape[-1]
    A = np.zeros((len(P), 2 * n, 2 * n))
    A[:, :n, n:] = np.eye(n)
    A[:, n:, :n] = -np.linalg.solve(M, K)
    A[:, n:, n:] = -np.linalg.solve(M, C)
    lam = np.linalg.eigvals(A)
    return np.unique(np.abs(lam.imag[lam.imag > 0]) / (2 * np.pi))


def grid_with_resonances(model, P, base):
    """A log grid, the nominal's resonances and those of the first scattered sets, sorted."""
    f = np.concatenate([base, resonances(model, model.parameter_vector()[None]), resonances(model, P[:3])])
    return np.unique(f[(f > 0.1) & (f < 2e3)])


# --------------------------------------------------------------------------- the bound

def vnorm(x):
    return np.linalg.norm(x, axis=-1)


def smw_bound(M, C, K, U, w, R, Et, dk, dc, Zs, Rs):
    """(componentwise bound on |X_lowrank - X_direct| (S, N, n, c), cond(C) (S, N)) of each set,
    frequency and right-hand side column (the module docstring): ``R`` (N, n, c) the nominal
    right-hand sides, ``Et`` (N, r, c) their coupling into the axes, ``Zs`` (S, N, n, n) and
    ``Rs`` (S, N, n, c) the sets' own."""
    n, r = U.shape
    W = w[:, None, None]
    Z0 = K[None] - W**2 * M[None] + 1j * W * C[None]                    # (N, n, n)
    X0 = np.linalg.solve(Z0, R)                                          # (N, n, c)
    G = np.linalg.solve(Z0, np.broadcast_to(U, (w.size, n, r)).astype(complex))
    S = U.T[None] @ G
    g0 = U.T[None] @ X0 - Et
    D = dk[:, None, :] + 1j * w[None, :, None] * dc[:, None, :]          # (S, N, r)
    root = np.sqrt(D)
    cap = np.eye(r) + root[..., :, None] * S[None] * root[..., None, :]  # the equilibrated capacitance
    y = np.linalg.solve(cap, -root[..., :, None] * g0[None])             # (S, N, r, c)
    c = root[..., :, None] * y
    X = np.linalg.solve(Zs, Rs)                                          # the set's own response
    e_lr, e_d = 4 * (n + r) * U_ROUND, 4 * n * U_ROUND
    skeel0 = np.abs(np.linalg.inv(Z0)) @ np.abs(Z0)                      # |Z0^-1| |Z0|
    dX0 = e_lr * skeel0 @ np.abs(X0)                                     # (N, n, c)
    dG = e_lr * skeel0 @ np.abs(G)                                       # (N, n, r)
    inv_cap = np.linalg.inv(cap)
    inv_full = root[..., :, None] * inv_cap * root[..., None, :]           # (D^-1 + S)^-1
    dc_ = (np.abs(inv_full) @ np.abs(U.T)[None, None] @ (dG[None] @ np.abs(c) + dX0[None])
           + np.abs(root)[..., :, None] * (e_lr * np.abs(inv_cap) @ np.abs(cap) @ np.abs(y)))
    lr = dX0[None] + dG[None] @ np.abs(c) + np.abs(G)[None] @ dc_
    direct = e_d * np.abs(np.linalg.inv(Zs)) @ np.abs(Zs) @ np.abs(X)
    return lr + direct, np.linalg.cond(cap)


def modal_bound(model, plan, P, dk):
    """(bound (S, n) on |f_lowrank - f_direct| of every mode (ascending) of the sets ``P`` (the
    module docstring), the direct route's frequencies (S, n)), the sets' rate changes ``dk``
    (S, r) on the plan's axes."""
    update = next(e for e in plan.evaluators if e is not None and hasattr(e, "update")).update
    n, r = update.W.shape
    e = 4 * (n + r) * U_ROUND
    M0, _, K0 = signal_matrices(model, model.parameter_vector())[:3]
    Ms, _, Ks = signal_matrices(model, P)[:3]
    assert np.array_equal(Ms, np.broadcast_to(M0, Ms.shape))                 # M does not scatter
    X_lr = np.linalg.inv(np.linalg.cholesky(M0))                             # the nominal's L^-1, as the plan forms it
    X_d = np.linalg.inv(np.linalg.cholesky(Ms))                              # as the direct evaluation forms it
    U = np.linalg.solve(X_lr, update.W)                                      # the axes: W = X U
    aX, aK0, aKs = np.abs(X_lr), np.abs(K0), np.abs(Ks)
    dK = K0[None] + (U[None] * dk[:, None, :]) @ U.T - Ks
    terms = (e * (aX @ aK0 @ aX.T + (np.abs(update.W)[None] * np.abs(dk)[:, None, :]) @ np.abs(update.W).T
                  + aX @ aKs @ aX.T) + aX @ np.abs(dK) @ aX.T + 2 * np.abs(X_d - X_lr) @ aKs @ aX.T)
    A_lr = update.A0 + (update.W[None] * dk[:, None, :]) @ update.W.T
    A_d = X_d @ Ks @ np.swapaxes(X_d, -1, -2)
    dlam = np.linalg.norm(terms, 2, axis=(-2, -1)) + e * (np.linalg.norm(A_lr, 2, axis=(-2, -1))
                                                          + np.linalg.norm(A_d, 2, axis=(-2, -1)))
    f_lr = np.sqrt(np.linalg.eigvalsh(A_lr)) / (2 * np.pi)
    f_d = np.sqrt(np.linalg.eigvalsh(A_d)) / (2 * np.pi)
    return dlam[:, None] / (4 * np.pi**2 * (f_lr + f_d)), f_d


def dynamic_stiffness(mats, w):
    M, C, K = mats[:3]
    W = w[None, :, None, None]
    return K[:, None] - W**2 * M[:, None] + 1j * W * C[:, None]


# --------------------------------------------------------------------------- the factors

def test_the_factors_reproduce_every_rate_sensitivity(kaul):
    model = random_layout(kaul, 3)
    p = model.parameter_vector()
    idx = list(range(len(p)))
    dM, dC, dK, dBk, dBc, dCq, dCv, dCa, dDu, dDud = sens = sensitivities(model, p, idx)
    f = low_rank_factors(*sens)
    names = model.parameter_names
    refused = {names[j]: why for j, why in f.refused.items()}
    assert all(par.kind.name not in RATES for par in model.parameters if par.name in refused)
    assert refused["m_p"] == "it moves the mass matrix" and refused["iso1_x"] == "it moves both K and C"
    rates = [j for j in idx if names[j] not in refused]
    assert [names[j] for j in rates] == [names[j] for j in rate_indices(model)]
    assert f.rank == 9                  # a stiffness and its damper share each connector's axis
    # The factors hold by construction to the acceptance rule's share of each sensitivity.
    for j in rates:
        for dX, rebuilt in ((dK[j], f.U @ np.diag(f.k_map[j]) @ f.U.T), (dC[j], f.U @ np.diag(f.c_map[j]) @ f.U.T),
                            (dBk[j], f.U @ np.diag(f.k_map[j]) @ f.E.T), (dBc[j], f.U @ np.diag(f.c_map[j]) @ f.E.T),
                            (dCq[j], f.Dd @ np.diag(f.k_map[j]) @ f.U.T), (dCv[j], f.Dd @ np.diag(f.c_map[j]) @ f.U.T),
                            (dDu[j], -f.Dd @ np.diag(f.k_map[j]) @ f.E.T),
                            (dDud[j], -f.Dd @ np.diag(f.c_map[j]) @ f.E.T)):
            scale = max(np.abs(dK[j]).max(), np.abs(dC[j]).max(), np.abs(dX).max())
            assert np.abs(dX - rebuilt).max() <= 4 * lowrank.RANK_RTOL * scale, names[j]
    tyre = names.index("k_tf")
    assert np.any(f.E[:, np.flatnonzero(f.k_map[tyre])[0]])          # the tyre couples the road in


def test_a_sensitivity_of_rank_two_is_refused():
    a, b = np.eye(3)[0], np.eye(3)[1]
    dK = np.stack([np.outer(a, a) + np.outer(b, b), 2 * np.outer(a + b, a + b)])
    zero = np.zeros((2, 3, 3))
    f = low_rank_factors(zero, zero, dK, np.zeros((2, 3, 1)), np.zeros((2, 3, 1)))
    assert f.refused == {0: "its dK/dp is not rank one"} and f.rank == 1
    np.testing.assert_allclose(f.U @ np.diag(f.k_map[1]) @ f.U.T, dK[1], rtol=0, atol=1e-15)


# --------------------------------------------------------------------------- responses

@pytest.mark.parametrize("seed", [1, 2, 3])
def test_responses_match_the_direct_solve_within_the_bound(kaul, seed):
    model = random_layout(kaul, seed)
    p0 = model.parameter_vector()
    idx = rate_indices(model)
    f = low_rank_factors(*sensitivities(model, p0, idx))
    P = scattered_sets(model, idx, 12, seed)
    freq = grid_with_resonances(model, P, np.geomspace(0.5, 300, 40))
    w = 2 * np.pi * freq
    dk, dc = f.rates(P[:, idx] - p0[idx])
    M, C, K, Bk, Bc = signal_matrices(model, p0)[:5]
    X = low_rank_frf(M, C, K, Bk, Bc, f.U, f.E, w, dk, dc)                      # (S, N, n, 5)
    mats = signal_matrices(model, P)
    Zs = dynamic_stiffness(mats, w)
    Rs = mats[3][:, None] + 1j * w[None, :, None, None] * mats[4][:, None]
    direct = np.linalg.solve(Zs, Rs)
    R = Bk[None] + 1j * w[:, None, None] * Bc[None]
    bound, cond_cap = smw_bound(M, C, K, f.U, w, R, f.E.T[None], dk, dc, Zs, Rs)
    err = np.abs(X - direct)                                                    # (S, N, n, 5)
    assert np.all(err <= bound), (err / bound).max()
    print(f"cond(C) up to {cond_cap.max():.3g}; error up to {(err / bound).max():.3g} of the bound")


@pytest.mark.parametrize("engine", ["numpy", "auto"])
def test_the_pivoted_fallback_gives_the_same_responses(kaul, monkeypatch, engine):
    """Every point pivoted (no multiplier accepted), by NumPy's elimination and by the C solver's."""
    model = kaul
    p0 = model.parameter_vector()
    idx = rate_indices(model)
    f = low_rank_factors(*sensitivities(model, p0, idx))
    P = scattered_sets(model, idx, 6, 5)
    w = 2 * np.pi * grid_with_resonances(model, P, np.geomspace(0.5, 300, 20))
    dk, dc = f.rates(P[:, idx] - p0[idx])
    M, C, K, Bk, Bc = signal_matrices(model, p0)[:5]
    plain = low_rank_frf(M, C, K, Bk, Bc, f.U, f.E, w, dk, dc, engine=engine)
    accepted = []
    if engine == "numpy":
        real = lowrank._capacitance_solve

        def counting(*args):
            c, ok = real(*args)
            accepted.append(int(ok.sum()))
            return c, ok

        monkeypatch.setattr(lowrank, "_capacitance_solve", counting)
    else:
        assert lowrank._c_block() is not None                                 # the C solver builds here
        real = lowrank.c_capacitance_block

        def counting(*args, **kw):
            out, ok = real(*args, **kw)
            accepted.append(int(ok.sum()))
            return out, ok

        monkeypatch.setattr(lowrank, "c_capacitance_block", counting)
    monkeypatch.setattr(lowrank, "MAX_MULTIPLIER", 0.0)                      # every point pivoted
    pivoted = low_rank_frf(M, C, K, Bk, Bc, f.U, f.E, w, dk, dc, engine=engine)
    assert accepted and not any(accepted)
    mats = signal_matrices(model, P)
    Zs = dynamic_stiffness(mats, w)
    Rs = mats[3][:, None] + 1j * w[None, :, None, None] * mats[4][:, None]
    bound, _ = smw_bound(M, C, K, f.U, w, Bk[None] + 1j * w[:, None, None] * Bc[None], f.E.T[None], dk, dc, Zs, Rs)
    # both within the bound of the same direct solve: within twice it of each other
    assert np.all(np.abs(plain - pivoted) <= 2 * bound)


def test_an_axis_left_alone_and_no_axes_at_all(kaul):
    p0 = kaul.parameter_vector()
    idx = rate_indices(kaul)
    f = low_rank_factors(*sensitivities(kaul, p0, idx))
    M, C, K, Bk, Bc = signal_matrices(kaul, p0)[:5]
    w = 2 * np.pi * np.array([0.0, 1.5, 12.0])
    Z = K[None] - (w**2)[:, None, None] * M + 1j * w[:, None, None] * C
    nominal = np.linalg.solve(Z, Bk[None] + 1j * w[:, None, None] * Bc[None])
    # two backward-stable solves of the same Z differ by at most twice the componentwise bound
    bound = 2 * 4 * len(kaul.dofs) * U_ROUND * np.abs(np.linalg.inv(Z)) @ np.abs(Z) @ np.abs(nominal)
    zero = np.zeros((2, f.rank))
    X = low_rank_frf(M, C, K, Bk, Bc, f.U, f.E, w, zero, zero)              # D = 0: the nominal itself
    np.testing.assert_array_equal(X[0], X[1])
    assert np.all(np.abs(X[0] - nominal) <= bound)
    empty = low_rank_frf(M, C, K, Bk, Bc, np.zeros((8, 0)), np.zeros((5, 0)), w, np.zeros((1, 0)), np.zeros((1, 0)))
    assert np.all(np.abs(empty[0] - nominal) <= bound)
    with pytest.raises(InputError, match=r"shape \(S, 9\)"):
        LowRankResponse(M, C, K, f.U, w, (Bk + 0j)[None]).responses(np.zeros((1, 3)), np.zeros((1, 3)))


# --------------------------------------------------------------------------- quantities

QUANTITIES = {
    "seat": {"quantity": "seat_av", "speed": "20 m/s", "road": "B", "points": 200},
    "bounce": {"quantity": "rms_acc", "speed": "25 m/s", "road": "C", "points": 150, "dof": "y_p"},
    "tyre": {"quantity": "rms_output", "speed": "20 m/s", "road": "B", "points": 150, "output": "tyre_front"},
    "force": {"quantity": "frame_force", "rpm": ["1300 rpm", "9000 rpm"], "points": 60, "order": "all"},
    "mount": {"quantity": "frame_force", "rpm": ["1300 rpm", "9000 rpm"], "points": 40, "order": 2,
              "statistic": "rms", "mount": "iso1"},
    "sag": {"quantity": "sag", "axis": "both"},
    "handling": {"quantity": "handling", "direction": "vertical"},
}


def output_error_bound(model, P, f, w, cols, u, rows=None, A=None):
    """Bound (S, N, m) on |y_lowrank - y_direct| of the outputs ``rows`` (or the DOF map ``A``
    times -w^2) of the inputs ``cols`` combined by ``u`` (N, len(cols)): |Cy_s| times the
    response's bound, Cy_s the set's own output rows (they move with a connector force's rate)."""
    p0 = model.parameter_vector()
    idx = rate_indices(model)
    mats0, mats = signal_matrices(model, p0), signal_matrices(model, P)
    M, C, K, Bk, Bc = mats0[:5]
    W = w[:, None, None]
    uu = u[..., None]
    R = (Bk[:, cols][None] + 1j * W * Bc[:, cols][None]) @ uu
    Rs = (mats[3][:, None][..., cols] + 1j * W[None] * mats[4][:, None][..., cols]) @ uu[None]
    dk, dc = f.rates(P[:, idx] - p0[idx])
    b, _ = smw_bound(M, C, K, f.U, w, R, f.E[cols].T[None] @ uu, dk, dc, dynamic_stiffness(mats, w), Rs)
    if rows is None:
        Cy = np.broadcast_to(-(W**2) * A[None], (len(P), w.size, *A.shape))
    else:
        Cq, Cv, Ca = (x[:, rows][:, None] for x in mats[5:8])
        Cy = Cq + 1j * W[None] * Cv - W[None] ** 2 * Ca
    return (np.abs(Cy) @ b)[..., 0]


def quantity_bound(model, q, P, f):
    """The bound on |value_lowrank - value_direct| (S,) of quantity ``q`` over the sets ``P``."""
    from isoride.analysis.comfort import AXES, FACTORS, weighting
    from isoride.analysis.common import POINT_AXES, point_map
    from isoride.analysis.engine import shaking_orders
    from isoride.analysis.roads import road_spectrum
    from isoride.analysis.static import gravity_load, unit_lift
    from isoride.kernels.system import wheelbase_delay
    from isoride.studies.objectives import (_frame_force_setup, _grid, _kept_orders, _load_vector, _sag_rows,
                                            trapezoid_weights)

    o = q.options
    inputs, outs = [s.name for s in model.inputs], [s.name for s in model.outputs]
    if q.kind in ("seat_av", "rms_acc", "rms_output"):
        fr, v = _grid(q), o["speed"]
        w = 2 * np.pi * fr
        cols = [inputs.index("road_front"), inputs.index("road_rear")]
        u = np.stack([np.ones(fr.size), wheelbase_delay(fr, v, model.wheelbase)], -1)
        G = road_spectrum(o["road"])
        if q.kind == "seat_av":
            A = point_map(model.dofs, model.seat)
            dy = output_error_bound(model, P, f, w, cols, u, A=A)
            weight = np.stack([FACTORS[a] ** 2 * np.abs(weighting(AXES[a], fr)) ** 2 for a in POINT_AXES], -1)
            weight = weight * (G.acceleration_input(fr, v) * trapezoid_weights(fr))[:, None]
        elif q.kind == "rms_acc":
            dy = output_error_bound(model, P, f, w, cols, u, A=np.eye(len(model.dofs))[[model.dofs.index(o["dof"])]])
            weight = (G.acceleration_input(fr, v) * trapezoid_weights(fr))[:, None]
        else:
            dy = output_error_bound(model, P, f, w, cols, u, rows=[outs.index(o["output"])])
            weight = (G.temporal(fr, v) * trapezoid_weights(fr))[:, None]
        return np.sqrt(np.sum(weight * dy**2, axis=(1, 2)))          # the weighted norm's triangle inequality
    if q.kind == "frame_force":
        rpm, names = _frame_force_setup(q, model)
        orders, amp = shaking_orders(model.engine)
        keep = _kept_orders(q, orders)
        wc = 2 * np.pi * rpm / 60
        forcing = ((wc**2)[:, None, None] * amp[keep][None]).reshape(-1, 3)
        w = (orders[keep][None] * wc[:, None]).reshape(-1)
        cols = [inputs.index(n) for n in ("engine_fx", "engine_fy", "engine_m")]
        dy = vnorm(output_error_bound(model, P, f, w, cols, forcing, rows=[outs.index(n) for n in names]))
        if o["statistic"] == "max":                 # a peak magnitude is 1-Lipschitz in (vx, vy)
            return dy.max(axis=1)
        return np.sqrt(np.mean(np.sum(dy.reshape(len(P), rpm.size, keep.size) ** 2, -1), -1))
    # statics: the gravity load, or the unit load pair, as the one right-hand side at w = 0
    p0 = model.parameter_vector()
    idx = rate_indices(model)
    mats0, mats = signal_matrices(model, p0), signal_matrices(model, P)
    w = np.zeros(1)
    if q.kind == "sag":
        R = gravity_load(mats0[0], unit_lift(model))[None, :, None]
        Cy = mats[5][:, _sag_rows(q, model, outs)][:, None]
    else:
        g = _load_vector(model, q)
        R, Cy = g[None, :, None], np.broadcast_to(g, (len(P), 1, 1, g.size))
    dk, dc = f.rates(P[:, idx] - p0[idx])
    b, _ = smw_bound(*mats0[:3], f.U, w, R, np.zeros((1, f.rank, 1)), dk, dc, dynamic_stiffness(mats, w),
                     np.broadcast_to(R, (len(P), 1, *R.shape[1:])))
    return (np.abs(Cy) @ b).max(axis=(1, 2, 3))


MODES = {
    "mode 2": {"quantity": "mode_hz", "mode": 2},
    "powertrain": {"quantity": "powertrain_hz", "which": "max"},
    "lowest powertrain": {"quantity": "powertrain_hz", "which": "min"},
    "band": {"quantity": "band_clearance", "band": ["8 Hz", "12 Hz"]},
}


@pytest.mark.parametrize("seed", [4, 5])
def test_quantities_match_the_direct_path_within_their_bounds(kaul, seed):
    model = random_layout(kaul, seed)
    qs = [read_quantity("<test>", key, table, model) for key, table in {**QUANTITIES, **MODES}.items()]
    qs.append(read_quantity("<test>", "decoupling", {"quantity": "decoupling", "mode": "bounce"}, model))
    idx = rate_indices(model)
    sigma = np.array([model.parameter_vector()[j] * 0.05 for j in idx])
    plan, refused = low_rank_plan(model, idx, qs, sigma)
    assert refused == {} and plan.rank == 9 and plan.evaluators[-1] is None    # decoupling: directly
    direct_kinds = [k for k, q in enumerate(qs) if q.kind in ("decoupling", "powertrain_hz")]
    assert [k for k, e in enumerate(plan.evaluators) if e is None] == direct_kinds   # and what reads the shapes
    P = scattered_sets(model, idx, 8, seed)
    f = low_rank_factors(*sensitivities(model, model.parameter_vector(), idx))
    with Pool(local="process") as pool:
        from isoride.studies.distributed import model_spec

        ref = pool.handle(model, model_spec)
        (low,) = low_rank_chunk(ref, P, pool.handle(plan, lambda x: x), qs)
        (direct,) = quantities_chunk(ref, P, qs)
    np.testing.assert_array_equal(low[:, direct_kinds], direct[:, direct_kinds])
    modes, f_d = modal_bound(model, plan, P, plan.rates(P)[0])               # (S, n)
    rows = np.arange(len(P))
    for k, q in enumerate(qs[:-1]):
        if q.kind == "powertrain_hz":
            continue
        if q.kind == "mode_hz":
            bound = modes[:, q.options["mode"] - 1]
        elif q.kind == "band_clearance":   # max(lo - f, f - hi) of the mode nearest the band: 1-Lipschitz
            lo, hi = q.options["band"]
            bound = modes[rows, np.argmin(np.maximum(lo - f_d, f_d - hi), axis=1)]
        else:
            bound = quantity_bound(model, q, P, f)
        assert np.all(np.abs(low[:, k] - direct[:, k]) <= bound), q.label
        assert np.all(bound <= REQUIRED * np.abs(direct[:, k])), q.label    # so the promise holds here
        print(f"{q.label}: error up to {np.max(np.abs(low[:, k] - direct[:, k]) / np.abs(direct[:, k])):.2g}, "
              f"bound up to {np.max(bound / np.abs(direct[:, k])):.2g} of the value")


def test_modes_take_the_eigenvalues_alone(kaul):
    """The low-rank modes are eigenvalues alone (powertrain_hz, which reads the shapes and the
    isolators' energy, is evaluated directly), within the same bound."""
    qs = [read_quantity("<test>", key, table, kaul) for key, table in
          (("seat", QUANTITIES["seat"]), ("mode 2", MODES["mode 2"]), ("band", MODES["band"]))]
    idx = rate_indices(kaul)
    plan, _ = low_rank_plan(kaul, idx, qs, np.array([kaul.parameter_vector()[j] * 0.05 for j in idx]))
    P = scattered_sets(kaul, idx, 8, 6)
    with Pool(local="process") as pool:
        from isoride.studies.distributed import model_spec

        ref = pool.handle(kaul, model_spec)
        (low,) = low_rank_chunk(ref, P, pool.handle(plan, lambda x: x), qs)
        (direct,) = quantities_chunk(ref, P, qs)
    modes, f_d = modal_bound(kaul, plan, P, plan.rates(P)[0])
    lo, hi = qs[2].options["band"]
    nearest = np.argmin(np.maximum(lo - f_d, f_d - hi), axis=1)
    assert np.all(np.abs(low[:, 1] - direct[:, 1]) <= modes[:, 1])
    assert np.all(np.abs(low[:, 2] - direct[:, 2]) <= modes[np.arange(len(P)), nearest])


# --------------------------------------------------------------------------- robust()

@pytest.fixture
def here_pool():
    with Pool(local="process") as pool:
        yield pool


def isolator_rates(model):
    """Hold every parameter but the isolators' stiffness and damping rates (four axes)."""
    return {p.name: "0" for p in model.parameters
            if not (p.name.startswith("iso") and p.kind.name in RATES)}


def test_auto_takes_the_low_rank_path_where_few_rates_scatter(kaul, here_pool):
    study = "kaul2019-isolators"
    low = robust(kaul, 64, study=study, scatter=isolator_rates(kaul), pool=here_pool)
    direct = robust(kaul, 64, study=study, scatter=isolator_rates(kaul), pool=here_pool, path="direct")
    assert (low.path, direct.path) == ("low-rank", "direct") and low.to_dict()["path"] == "low-rank"
    np.testing.assert_array_equal(low.samples, direct.samples)
    # within the promise, which the layout tests above show the bound keeps
    assert np.all(np.abs(low.values - direct.values) <= REQUIRED * np.abs(direct.values))
    np.testing.assert_array_equal(low.nominal, direct.nominal)
    assert robust(kaul, 64, study=study, pool=here_pool).path == "direct"   # masses and positions scatter too
    # every rate: nine axes for eight DOFs, 2,044 flop a point against the direct solve's 2,287, so
    # auto takes the low-rank path still (it solved directly where r >= n), with the same numbers
    every = robust(kaul, 64, study=study, scatter=rates_only(kaul), pool=here_pool)
    direct = robust(kaul, 64, study=study, scatter=rates_only(kaul), pool=here_pool, path="direct")
    assert (every.path, direct.path) == ("low-rank", "direct")
    assert np.all(np.abs(every.values - direct.values) <= REQUIRED * np.abs(direct.values))
    from isoride.kernels.lowrank import capacitance_flop_per_point, low_rank_pays, lu_flop_per_point

    assert (capacitance_flop_per_point(9, 1), lu_flop_per_point(8)) == (2044, 2287)
    assert low_rank_pays(9, 8) and not low_rank_pays(10, 8) and low_rank_pays(5, 5) and not low_rank_pays(6, 5)


def test_the_low_rank_path_names_what_it_cannot_take(kaul, here_pool):
    scatter = {**rates_only(kaul), "m_p": "2 %", "iso1_x": "2 mm"}
    with pytest.raises(InputError, match=r"cannot take the scatter of m_p \(mass\); iso1_x \(length\) \(only stiffness "
                                         r"and damping rates are low-rank\): hold them \(scatter '0'\) or take the "
                                         r"direct path \(path='direct'; --path direct on the command line\)$"):
        robust(kaul, 16, study="kaul2019-isolators", scatter=scatter, pool=here_pool, path="low-rank")
    with pytest.raises(InputError) as every:                     # every parameter's kind named once, in groups
        robust(kaul, 16, study="kaul2019-isolators", pool=here_pool, path="low-rank")
    assert str(every.value).count("low-rank") == 2 and "(mass)" in str(every.value), str(every.value)
    with pytest.raises(InputError, match="none of the quantities has a low-rank form"):
        robust(kaul, 16, scatter=rates_only(kaul), pool=here_pool, path="low-rank")    # the modes alone
    assert robust(kaul, 32, scatter=rates_only(kaul), pool=here_pool).path == "direct"
    with pytest.raises(InputError, match="path must be one of 'auto', 'direct', 'low-rank'"):
        robust(kaul, 16, pool=here_pool, path="smw")


def test_frequency_dependent_mounts_take_the_direct_path(kaul, here_pool, tmp_path):
    """The factors hold the config's rates, not a mount's K*(w): auto solves every set directly
    (the same numbers as path="direct"), and path="low-rank" is refused naming the mount."""
    config = tmp_path / "mounted.toml"
    config.write_text(Path(kaul.config.source).read_text().replace(
        'angle = "0 deg"\n', 'angle = "0 deg"\nmount = { model = "fractional", tau = "0.34 ms", alpha = 0.3 }\n', 1))
    mounted = isoride.load(config)
    scatter = isolator_rates(mounted)
    auto = robust(mounted, 16, study="kaul2019-isolators", scatter=scatter, pool=here_pool)
    direct = robust(mounted, 16, study="kaul2019-isolators", scatter=scatter, pool=here_pool, path="direct")
    assert auto.path == "direct"
    np.testing.assert_array_equal(auto.values, direct.values)
    with pytest.raises(InputError, match=r"frequency-dependent fractional mount .*low-rank path does not take: "
                                         r"use path='direct'; --path direct on the command line"):
        robust(mounted, 16, study="kaul2019-isolators", scatter=scatter, pool=here_pool, path="low-rank")


def test_a_dask_pool_gives_the_low_rank_path_the_same_numbers(kaul, here_pool):
    pytest.importorskip("distributed")
    scatter = isolator_rates(kaul)
    here = robust(kaul, 32, study="kaul2019-isolators", scatter=scatter, pool=here_pool)
    with Pool(local="dask", workers=2, chunk=8) as pool:
        pooled = robust(kaul, 32, study="kaul2019-isolators", scatter=scatter, pool=pool)
    assert pooled.path == "low-rank"
    np.testing.assert_array_equal(pooled.values, here.values)


def test_the_c_solver_is_the_numpy_elimination(kaul):
    """The C solver (csrc/isoride_lowrank.c) runs the NumPy elimination's operations point by
    point: the two differ by the rounding of a few dozen complex operations of multipliers below
    MAX_MULTIPLIER, far below 1e-12 of each response's peak; so do their mean squares."""
    model = kaul
    p0 = model.parameter_vector()
    idx = rate_indices(model)
    f = low_rank_factors(*sensitivities(model, p0, idx))
    P = scattered_sets(model, idx, 40, 7)
    w = 2 * np.pi * grid_with_resonances(model, P, np.geomspace(0.5, 300, 60))
    dk, dc = f.rates(P[:, idx] - p0[idx])
    dk[3, 0] = dc[3, 0] = 0.0                                                # an axis left alone
    M, C, K, Bk, Bc = signal_matrices(model, p0)[:5]
    assert lowrank._c_block() is not None
    c = low_rank_frf(M, C, K, Bk, Bc, f.U, f.E, w, dk, dc)
    ref = low_rank_frf(M, C, K, Bk, Bc, f.U, f.E, w, dk, dc, engine="numpy")
    assert np.all(np.abs(c - ref) <= 1e-12 * np.abs(ref).max(axis=1, keepdims=True))
    R = Bk[None] + 1j * w[:, None, None] * Bc[None]
    wt = np.random.default_rng(3).uniform(0.5, 2.0, (w.size, M.shape[0], Bk.shape[1]))
    a = lowrank.LowRankResponse(M, C, K, f.U, w, R, E=np.broadcast_to(f.E.T, (w.size, *f.E.T.shape)))
    b = lowrank.LowRankResponse(M, C, K, f.U, w, R, E=np.broadcast_to(f.E.T, (w.size, *f.E.T.shape)), engine="numpy")
    assert np.allclose(a.mean_square(dk, dc, wt), b.mean_square(dk, dc, wt), rtol=1e-12, atol=0)


def one_input_case(M, C, K, U, E, w, dk, dc, R0):
    """The C solver's responses and mean squares of one right-hand side ``R0`` (n,) with the
    axes ``U`` (n, r) coupled to it by ``E`` (r,), against the direct solve of each set's own
    Z0 + U D U^T, R0 + U D E: (errors, bounds) of the responses (S, N, n) and of the weighted
    rms (S,) (a weighted 2-norm moves by at most the weighted norm of its argument's change)."""
    n, r = U.shape
    W = w[:, None, None]
    R = np.broadcast_to(R0[:, None] + 0j, (w.size, n, 1))
    Et = np.broadcast_to(E[:, None], (w.size, r, 1))
    response = LowRankResponse(M, C, K, U, w, R, E=Et)
    X = response.responses(dk, dc)[..., 0]                                     # (S, N, n)
    D = dk[:, None, :] + 1j * w[None, :, None] * dc[:, None, :]               # (S, N, r)
    Z0 = K[None] - W**2 * M[None] + 1j * W * C[None]
    Zs = Z0[None] + (U[None, None] * D[:, :, None, :]) @ U.T
    Rs = R[None] + (U[None, None] * D[:, :, None, :]) @ Et[None]
    direct = np.linalg.solve(Zs, Rs)[..., 0]
    bound = smw_bound(M, C, K, U, w, R, Et, dk, dc, Zs, Rs)[0][..., 0]
    wt = np.random.default_rng(r).uniform(0.5, 2.0, (w.size, n))
    rms = np.sqrt(response.mean_square(dk, dc, wt))
    rms_direct = np.sqrt(np.einsum("snk,nk->s", np.abs(direct) ** 2, wt))
    rms_bound = np.sqrt(np.einsum("snk,nk->s", bound**2, wt))
    return (np.abs(X - direct), bound), (np.abs(rms - rms_direct), rms_bound)


@pytest.mark.parametrize("axes", [[0], [0, 1, 2, 3], list(range(9))])
def test_the_c_solver_for_one_input_at_each_rank(kaul, axes):
    """One right-hand side takes the C solver's copy compiled for its rank: an odd number of sets
    (two are solved side by side) at an odd number of frequencies (a part-filled last tile of
    lanes), an axis left alone in one set, within the bound of the direct solve."""
    assert lowrank._c_block() is not None
    p0 = kaul.parameter_vector()
    idx = rate_indices(kaul)
    f = low_rank_factors(*sensitivities(kaul, p0, idx))
    P = scattered_sets(kaul, idx, 7, 11)
    freq = grid_with_resonances(kaul, P, np.geomspace(0.5, 300, 40))
    freq = freq if freq.size % 2 else freq[1:]
    dk, dc = f.rates(P[:, idx] - p0[idx])
    dk[2, 0] = dc[2, 0] = 0.0
    M, C, K, Bk = signal_matrices(kaul, p0)[:4]
    front = [s.name for s in kaul.inputs].index("road_front")
    (err, bound), (rms_err, rms_bound) = one_input_case(M, C, K, f.U[:, axes], f.E[front, axes], 2 * np.pi * freq,
                                                        dk[:, axes], dc[:, axes], Bk[:, front])
    assert np.all(err <= bound) and np.all(rms_err <= rms_bound)


def test_the_c_solver_beyond_its_compiled_ranks():
    """Fourteen axes on twenty DOFs: the C solver's code with the rank at run time, within the
    bound of the direct solve."""
    assert lowrank._c_block() is not None
    rng = np.random.default_rng(8)
    n, r = 20, 14
    Q = rng.standard_normal((n, n))
    M = Q @ Q.T / n + np.eye(n)
    K = 1e4 * (np.diag(rng.uniform(0.5, 2.0, n)) + 0.1 * np.ones((n, n)))
    C = 2e-3 * K + 0.5 * M
    U = rng.standard_normal((n, r))
    dk = 1e3 * rng.uniform(-0.15, 0.15, (5, r))
    dc = rng.uniform(-0.15, 0.15, (5, r))
    w = 2 * np.pi * np.geomspace(0.5, 60, 23)
    (err, bound), (rms_err, rms_bound) = one_input_case(M, C, K, U, rng.standard_normal(r), w, dk, dc,
                                                        rng.standard_normal(n))
    assert np.all(err <= bound) and np.all(rms_err <= rms_bound)
