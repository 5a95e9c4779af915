"""The catalogue of quantities a layout study can minimise or bound.

Each quantity is a small function over a batch of parameter sets (B, P) returning (B,)
values, and an exact gradient at one set through the generated sensitivities of the matrices
(:meth:`isoride.Model.matrix_jacobians`) and of the signal matrices, the engine-load matrix B
and the output matrices Cq, Cv, Ca, Du, Dud (:meth:`isoride.Model.signal_jacobians`):

- ``seat_av``: ISO 2631-1 total a_v at the seat on an ISO 8608 road at a speed (m/s²);
- ``rms_acc``: rms acceleration of one DOF on that road (m/s² or rad/s²);
- ``handling``: static compliance of the rear axle relative to the frame under a unit
  fore-aft (or vertical) load pair, from K (m/N): the isolators let the swing-arm pivot float;
- ``mode_hz``: the k-th undamped natural frequency (Hz);
- ``powertrain_hz``: the highest (or lowest) frequency of the powertrain modes, as many as the
  powertrain has DOFs, those with the largest share of potential energy in the isolators (Hz);
- ``decoupling``: the kinetic-energy share of the powertrain mode whose intended motion is
  ``mode`` ("fore-aft", "bounce", "pitch") in the powertrain DOF of that motion (1; the modes
  assigned by content, :func:`isoride.analysis.decoupling.assign_modes`);
- ``firing_margin``: the idle firing frequency of the config's engine / sqrt(2) less the highest
  of those powertrain modes (Hz; negative where a mode lies above);
- ``band_clearance``: how far the nearest mode lies outside a band (Hz; negative inside);
- ``ratio``: one parameter divided by another that is always positive (e.g. an isolator's stiffness ratio);
- ``frame_force``: the worst (or rms over the band) peak force on the frame, or through one
  mount, from the engine's shaking orders over an rpm band (N; :func:`isoride.analysis.engine.engine_response`);
- ``hav``: the hand-arm vibration total value a_hv (ISO 5349-1, Wh) at a hand or foot point of
  the config's ``[points]``, from the road and the engine orders together, at one engine speed
  or the worst over an rpm band (m/s²; :func:`isoride.analysis.exposure.exposure`);
- ``wbv``: the seat's whole-body health value that A(8) is made of, the highest of 1.4 a_wx and
  a_wz (ISO 2631-1, Directive 2002/44/EC), from the road and the engine orders (m/s²);
- ``rms_output``: rms of a named output (dynamic tyre load, suspension travel ...) on the road
  (its unit; :func:`isoride.analysis.transfer.transfer`, the rear input delayed by p/V);
- ``sag``: the largest static deflection of the isolators under gravity, along their axes (m;
  :func:`isoride.analysis.static.static`).
- ``excursion``: the largest deflection of the mounts (or of one: ``mount``) along ``axis``
  ("any" direction, "x", "y") over a list of the config's load cases (``cases``), integrated in
  time with the config's snubbers, bump stops and tyre lift-off (m;
  :func:`isoride.analysis.events.excursions`), over the samples at most every ``sample`` s
  ("auto": a tenth of the period of the highest mode of any contact state; a coarser one is
  faster and may miss a peak between samples; a design whose fastest contact needs a finer one
  gets a quarter of its period). It has no exact gradient (a largest value over time of a motion with contacts): a
  study holding it is not polished.
- ``snubber_force``: the largest snubber force (N) of the mounts (or of one) over the same
  load cases (:func:`isoride.analysis.events.snubber_forces`); no exact gradient either.

Frequency-domain gradients follow dT/dp = Z^-1 (dR/dp - dZ/dp T) with Z = K - w^2 M + i w C,
R = Khat + i w Chat; eigenvalue gradients d(w^2) = phi^T (dK - w^2 dM) phi for mass-normalised
shapes; the shapes' own for the ``decoupling`` share by the modal expansion over every mode
(exact for a full eigenbasis of distinct frequencies), dphi_r = sum_{s != r} phi_s phi_s^T
(dK - w_r^2 dM) phi_r / (w_r^2 - w_s^2) - phi_r phi_r^T dM phi_r / 2, at a fixed assignment of
the powertrain modes (it changes only where two candidates tie, and the share jumps there); the
compliance's dc/dp = -u^T dK u with u = K^-1 g. A named output Y = Cy X + D U, with
Cy = Cq + i w Cv - w^2 Ca and D = Du + i w Dud, has dY = dCy X + Cy dX + dD U, dX = Z^-1 (dR U
- dZ X) (taken as the adjoint: Cy dX = lambda (dR U - dZ X), lambda = Cy Z^-1); the engine's
orders are fixed forcing phasors (they depend on the rpm, not on the parameters). The static
deflection q = K^-1 F under the gravity load F = -g M t has dq = K^-1 (dF - dK q), dF = -g dM t.
A largest value (of the isolators' sag, of the engine-order force over the rpm grid and the
orders, or of the powertrain modes for ``firing_margin``) is differentiated at the active
maximum, as ``band_clearance`` is at the nearest mode: the gradient is one-sided where two
entries tie. The force's peak magnitude (the semi-major axis
of its ellipse, :func:`isoride.analysis.engine.peak_magnitude`) is not differentiable where the
force turns in a circle (vx^2 + vy^2 = 0); the term of that kink is taken as zero there.

With frequency-dependent mounts (:mod:`isoride.analysis.mounts`) every quantity with a gradient
keeps it exact. Z gains sum_j a_j Delta_j a_j^T and the outputs d_j Delta_j a_j^T X, whose
derivatives (:func:`isoride.analysis.mounts.mount_term_derivatives`) join dZ and dCy above. The
statics take the axes' static stiffness, as without mounts. A mode solves (K + S(w) - w^2 M) phi = 0,
S(w) = sum_j (Re K*_j(w) - k_j) a_j a_j^T (:func:`isoride.analysis.mounts.storage_terms`), so
dw = phi^T (dK + dS - w^2 dM) phi / (2 w - phi^T dS/dw phi), and the ``decoupling`` shape's
expansion is over the eigenbasis of (K + S(w_r), M) with dK + dS + dS/dw dw.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from ..analysis.comfort import AXES, FACTORS, weighting
from ..analysis.common import body_point_map, length_value, point_motion
from ..analysis.exposure import (HAND_AXES, HAND_POINTS, HAND_WEIGHTING, HEALTH_FACTORS, hand_arm_rms, hand_grid,
                                 seat_rms)
from ..analysis.roads import ISO8608_CLASSES, road_spectrum
from ..core.errors import ConfigError
from ..core.mechanism import FRAME, POWERTRAIN
from ..core.units import UnitSyntaxError, parse_quantity
from ..kernels.system import DEFAULT_BAND_HZ, DEFAULT_POINTS, wheelbase_delay

__all__ = ["Quantity", "CATALOGUE", "read_quantity", "trapezoid_weights"]


def trapezoid_weights(f) -> np.ndarray:
    """w with sum(w * S) equal to the trapezoid rule's integral of S over ``f``."""
    d = np.diff(f)
    w = np.zeros_like(f)
    w[:-1] += d / 2
    w[1:] += d / 2
    return w


@dataclass(frozen=True)
class Quantity:
    """One catalogue quantity with its options read; ``values`` and ``gradient`` evaluate it."""

    kind: str
    label: str
    unit: str
    options: dict = field(default_factory=dict)
    mounted: bool = False      # of a model with frequency-dependent mounts (their K* differentiated too)

    @property
    def smooth(self) -> bool:
        """Whether it has an exact gradient (with frequency-dependent mounts too)."""
        return CATALOGUE[self.kind].gradient is not None

    def values(self, model, P, cache=None) -> np.ndarray:
        """(B,) values for the parameter sets ``P`` (B, P), SI, each set as it comes
        (:func:`isoride.model.study_sets`)."""
        from ..model import study_sets

        with study_sets():
            return CATALOGUE[self.kind].values(self, model, np.atleast_2d(P), {} if cache is None else cache)

    def gradient(self, model, p, indices):
        """(value, d value / d p[indices]) at one parameter set ``p`` (P,), exact."""
        from ..model import study_sets

        entry = CATALOGUE[self.kind]
        if entry.gradient is None:
            raise NotImplementedError(f"{self.kind} has no gradient")
        with study_sets():
            return entry.gradient(self, model, np.asarray(p, float), list(indices))


# --- sensitivities with the mounts' own parameters ------------------------------------------

def _padded(J, P):
    """Sensitivities (namedtuple of (P_kernel, ...) arrays) with zero entries appended for the
    mounts' own parameters, which follow the kernel's and move no matrix of the kernel."""
    if all(x.shape[0] == P for x in J):
        return J
    return type(J)(*(np.concatenate([x, np.zeros((P - x.shape[0], *x.shape[1:]), x.dtype)]) for x in J))


def _matrix_jacobians(model, p):
    return _padded(model.matrix_jacobians(p), len(model.parameter_names))


def _signal_jacobians(model, p):
    return _padded(model.signal_jacobians(p), len(model.parameter_names))


def _mount_sensitivity(model, p, f, indices, Cq=None, dCq=None):
    """((A, Dd, Delta), (dA, dDd, dDelta)) of the model's frequency-dependent axes at ``p`` over ``f``
    Hz (:func:`isoride.analysis.mounts.mount_term_derivatives`), or None without them."""
    from ..analysis.mounts import mount_term_derivatives
    from ..analysis.transfer import point_array

    if not _mounted(model):
        return None
    if Cq is None:
        Cq = model.kernel.module.outputs(model.kernel_params(p), point_array(model))[0]
        dCq = _signal_jacobians(model, p).Cq
    return mount_term_derivatives(model, p, Cq, dCq, f, indices)


def _mount_dZ(A, Delta, dA, dDelta):
    """d(A^T diag(Delta) A) per frequency (N, n, n) from dA (r, n) and dDelta (N, r)."""
    At = A.T[None]
    return ((At * dDelta[:, None, :]) @ A + (dA.T[None] * Delta[:, None, :]) @ A
            + (At * Delta[:, None, :]) @ dA)


# --- the road quantities --------------------------------------------------------------

def _grid(q):
    return np.geomspace(*DEFAULT_BAND_HZ, q.options["points"])


def _seat_values(q, model, P, cache):
    from ..analysis.comfort import comfort

    return np.asarray(comfort(model, q.options["speed"], q.options["road"], f_hz=_grid(q), params=P).total,
                      float).reshape(-1)


def _rms_values(q, model, P, cache):
    r = model.psd(_grid(q), q.options["speed"], q.options["road"], params=P, rms_only=True)
    return np.asarray(r.rms)[..., model.dofs.index(q.options["dof"])].reshape(-1)


def _frf_sensitivity(model, p, f, speed, indices):
    """H (N, n) wheelbase-filtered acceleration FRF and dH (len(indices), N, n), exact."""
    M, C, K, Kh, Ch = model.matrices(p, route="solve")
    J = _matrix_jacobians(model, p)
    w = 2 * np.pi * f
    iw = 1j * w[:, None, None]
    Z = K[None] - (w**2)[:, None, None] * M[None] + iw * C[None]
    mounts = _mount_sensitivity(model, p, f, indices)
    if mounts is not None:                                         # Z + A^T diag(Delta) A
        (A, _, Delta), (dA, _, dDelta) = mounts
        Z = Z + (A.T[None] * Delta[:, None, :]) @ A
    Zinv = np.linalg.inv(Z)
    T = Zinv @ (Kh[None] + iw * Ch[None])                          # (N, n, 2)
    ip = model.parameter_names.index("p")
    delay = wheelbase_delay(f, speed, p[ip])[:, None]
    acc = -(w**2)[:, None]
    H = acc * (T[..., 0] + T[..., 1] * delay)
    dH = np.empty((len(indices), *H.shape), complex)
    for j, k in enumerate(indices):
        dZ = J.K[k] - (w**2)[:, None, None] * J.M[k] + iw * J.C[k]
        if mounts is not None:
            dZ = dZ + _mount_dZ(A, Delta, dA[j], dDelta[j])
        dT = Zinv @ (J.Khat[k] + iw * J.Chat[k] - dZ @ T)
        dH[j] = acc * (dT[..., 0] + dT[..., 1] * delay)
        if k == ip:                                                # the rear input's delay
            dH[j] += acc * T[..., 1] * delay * (-1j * w[:, None] / speed)
    return H, dH


def _seat_gradient(q, model, p, indices):
    f = _grid(q)
    v = q.options["speed"]
    Gz = road_spectrum(q.options["road"]).temporal(f, v)
    wt = trapezoid_weights(f)
    H, dH = _frf_sensitivity(model, p, f, v, indices)
    total, dtotal = 0.0, np.zeros(len(indices))
    dseat = point_motion(model.dofs, model.seat, dH)
    for axis, h in point_motion(model.dofs, model.seat, H).items():
        dh = dseat[axis]
        k2w = FACTORS[axis] ** 2 * np.abs(weighting(AXES[axis], f)) ** 2 * Gz * wt
        total += np.sum(k2w * np.abs(h) ** 2)
        dtotal += np.sum(k2w * 2 * np.real(np.conj(h) * dh), axis=-1)
    av = math.sqrt(total)
    return av, dtotal / (2 * av)


def _rms_gradient(q, model, p, indices):
    f = _grid(q)
    v = q.options["speed"]
    G = road_spectrum(q.options["road"]).acceleration_input(f, v) * trapezoid_weights(f)
    i = model.dofs.index(q.options["dof"])
    H, dH = _frf_sensitivity(model, p, f, v, indices)
    return _weighted_rms(G, H[:, i], dH[:, :, i], len(indices))


def _weighted_rms(G, y, dy, n):
    """sqrt(sum G |y|^2) and its gradient from dy (n, N); zero (not NaN) where y vanishes."""
    rms = math.sqrt(np.sum(G * np.abs(y) ** 2))
    if rms == 0:
        return 0.0, np.zeros(n)
    return rms, np.sum(G * 2 * np.real(np.conj(y) * dy), axis=-1) / (2 * rms)


# --- statics ----------------------------------------------------------------------------

def _load_vector(model, q):
    """Generalised forces of the unit load pair: +1 on the rear axle (the CoM of the body on the
    rear tyre), -1 on the frame at its point above the axle (where the rear suspension meets
    it), along x ("fore-aft") or y ("vertical"): each is the transpose of its point's motion map
    (the frame has no fore-aft DOF of its own, so there the load on the frame does no work)."""
    mech = model.topology.mechanism
    axle = next(c.start for c in mech.connectors if c.end == "road.rear")
    frame_point = next(c.end for c in mech.connectors if c.start == axle and c.end.startswith(f"{FRAME}."))
    xy = [length_value(e, model.config.values) for e in mech.body(FRAME).point(frame_point.split(".", 1)[1])]
    row = 1 if q.options["direction"] == "fore-aft" else 0
    return (body_point_map(mech.body(axle), model.dofs, (0.0, 0.0))[row]
            - body_point_map(mech.body(FRAME), model.dofs, xy)[row])


def _handling_values(q, model, P, cache):
    K = model.matrices(P, route="solve").K
    g = _load_vector(model, q)
    u = np.linalg.solve(K, np.broadcast_to(g, K.shape[:-1])[..., None])[..., 0]
    return u @ g


def _handling_gradient(q, model, p, indices):
    K = model.matrices(p, route="solve").K
    dK = _matrix_jacobians(model, p).K                             # zero for the mounts' own: statics take k
    g = _load_vector(model, q)
    u = np.linalg.solve(K, g)
    return float(u @ g), np.array([-u @ dK[k] @ u for k in indices])


# --- modes ------------------------------------------------------------------------------

def _modes(model, P, cache):
    """Undamped frequencies (B, n) in Hz, ascending, mass-normalised shapes (B, n, n), the mass
    matrices (B, n, n) and the eigenvalues w^2 (B, n); cached per batch."""
    if "modes" not in cache and _mounted(model):        # each mode at its mounts' K* (analysis.modal)
        M = model.matrices(P, route="solve").M
        r = model.modal(params=np.atleast_2d(P))
        phi = np.swapaxes(np.asarray(r.mode_shapes), -1, -2)
        phi = phi / np.sqrt(np.einsum("bik,bij,bjk->bk", phi, M, phi))[:, None, :]
        lam = (2 * np.pi * np.asarray(r.undamped_hz)) ** 2
        cache["modes"] = (np.sqrt(np.clip(lam, 0, None)) / (2 * np.pi), phi, M, lam)
    elif "modes" not in cache:
        M, _, K, *_ = model.matrices(P, route="solve")
        lam, phi = _mass_normalised_modes(M, K)                     # columns: phi^T M phi = 1
        cache["modes"] = (np.sqrt(np.clip(lam, 0, None)) / (2 * np.pi), phi, M, lam)
    return cache["modes"]


def _picks(model, P, cache):
    """What picks the powertrain modes (B, n): each mode's share of potential energy in the
    isolators (:func:`isoride.analysis.decoupling.isolator_energy_shares`), or where the model
    has none its powertrain share of kinetic energy (None without powertrain DOFs); cached."""
    if "picks" not in cache:
        f, phi, M, _ = _modes(model, P, cache)
        powertrain = {d.name for d in model.topology.mechanism.body(POWERTRAIN).dofs}
        pt = [i for i, d in enumerate(model.dofs) if d in powertrain]     # none where it is jointed
        if pt and model.topology.n_isolators:
            from ..analysis.decoupling import isolator_energy_shares

            cache["picks"] = isolator_energy_shares(model, P, phi, f)     # f: the mounts' K* per mode
        else:
            cache["picks"] = np.einsum("bik,bij,bjk->bk", phi[:, pt], M[:, pt][:, :, pt], phi[:, pt]) if pt else None
    return cache["picks"]


def _picked_mode(q, model, P, cache):
    """Index (B,) of the mode a quantity reads at the sets ``P`` (B, P)."""
    f = _modes(model, P, cache)[0]
    return _mode_pick(q, model, f, _picks(model, P, cache) if q.kind == "powertrain_hz" else None)


def _mode_pick(q, model, f, share):
    """Index (B,) of the mode a quantity reads, given the modes' frequencies ``f`` (B, n) and, for
    ``powertrain_hz``, what picks the powertrain modes (:func:`_picks`)."""
    if q.kind == "mode_hz":
        return np.full(f.shape[0], q.options["mode"] - 1)
    if q.kind == "powertrain_hz":               # of the powertrain's modes, as many as it has DOFs
        from ..analysis.decoupling import powertrain_dofs

        top = np.argsort(-share, axis=-1, kind="stable")[:, :max(1, len(powertrain_dofs(model)))]
        ft = np.take_along_axis(f, top, -1)
        pick = np.argmax(ft, -1) if q.options["which"] == "max" else np.argmin(ft, -1)
        return np.take_along_axis(top, pick[:, None], -1)[:, 0]
    lo, hi = q.options["band"]
    return np.argmin(np.maximum(lo - f, f - hi), axis=-1)


def _mode_values(q, model, P, cache):
    f = _modes(model, P, cache)[0]
    k = _picked_mode(q, model, P, cache)
    fk = f[np.arange(f.shape[0]), k]
    if q.kind == "band_clearance":
        lo, hi = q.options["band"]
        return np.maximum(lo - fk, fk - hi)
    return fk


def _mode_sensitivity(model, p, lam, v, indices):
    """d(w^2)/dp[indices] of the mode at eigenvalue ``lam`` = w^2 with mass-normalised shape ``v``,
    and, with frequency-dependent mounts, (lam_all, phi_all, dK) for its shape's derivative, else None.

    Without mounts d(w^2) = v^T (dK - w^2 dM) v. With them the mode solves the nonlinear problem
    (K + S(w) - w^2 M) v = 0, S(w) the mounts' storage stiffness at its own frequency
    (:func:`isoride.analysis.mounts.storage_terms`); differentiating it, with g = v^T (dK + dS -
    w^2 dM) v at fixed w and h = v^T dS/dw v, dw = g / (2 w - h), so d(w^2) = 2 w g / (2 w - h).
    dK then holds each parameter's total dK + dS + dS/dw dw, the derivative of the stiffness of
    the linear problem (K + S(w), M) whose eigenbasis (lam_all, phi_all) the shape's expansion takes."""
    from ..analysis.mounts import storage_terms
    from ..analysis.transfer import point_array

    J = _matrix_jacobians(model, p)
    if not _mounted(model):
        return np.array([v @ (J.K[j] - lam * J.M[j]) @ v for j in indices]), None
    w = math.sqrt(lam)
    Cq = model.kernel.module.outputs(model.kernel_params(p), point_array(model))[0]
    S, dS, dSdw = storage_terms(model, p, Cq, _signal_jacobians(model, p).Cq, w, indices)
    g = np.array([v @ (J.K[j] + dS[i] - lam * J.M[j]) @ v for i, j in enumerate(indices)])
    dw = g / (2 * w - v @ dSdw @ v)
    M, _, K, *_ = model.matrices(p, route="solve")
    lam_all, phi_all = _mass_normalised_modes(M, K + S)
    dK = {j: J.K[j] + dS[i] + dSdw * dw[i] for i, j in enumerate(indices)}
    return 2 * w * dw, (lam_all, phi_all, dK)


def _mass_normalised_modes(M, K):
    """Eigenvalues (..., n) ascending and mass-normalised shapes (..., n, n, in columns) of (K, M),
    for one pair of matrices or a stack."""
    Linv = np.linalg.inv(np.linalg.cholesky(M))
    LinvT = np.swapaxes(Linv, -1, -2)
    A = Linv @ K @ LinvT
    lam, V = np.linalg.eigh((A + np.swapaxes(A, -1, -2)) / 2)
    return lam, LinvT @ V


def _mode_gradient(q, model, p, indices):
    cache = {}
    P = p[None]
    f, phi, _, lam = _modes(model, P, cache)
    k = int(_picked_mode(q, model, P, cache)[0])
    fk, v = float(f[0, k]), phi[0, :, k]
    dlam = _mode_sensitivity(model, p, float(lam[0, k]), v, indices)[0]
    df = dlam / (8 * np.pi**2 * fk)
    if q.kind == "band_clearance":
        lo, hi = q.options["band"]
        return (lo - fk, -df) if lo - fk > fk - hi else (fk - hi, df)
    return fk, df


# --- powertrain decoupling and the firing margin ------------------------------------------

def _powertrain_modes(model, P, cache):
    """Kinetic-energy shares (B, n_modes, n_dofs), the mode assigned to each powertrain DOF
    (B, n_pt), the powertrain DOFs' columns and motions, and M (B, n, n); cached per batch."""
    from ..analysis.decoupling import assign_modes, energy_shares, powertrain_dofs

    if "powertrain_modes" not in cache:
        _, phi, M, _ = _modes(model, P, cache)
        picks = _picks(model, P, cache)
        share = energy_shares(M, phi)
        pairs = powertrain_dofs(model)
        cols = [model.dofs.index(n) for n, _ in pairs]
        strained = picks if model.topology.n_isolators else None
        cache["powertrain_modes"] = (share, assign_modes(share, cols, strained), cols, [m for _, m in pairs], M)
    return cache["powertrain_modes"]


def _firing_limit(model) -> float:
    """The idle firing frequency / sqrt(2), Hz: the highest a powertrain mode should be."""
    from ..analysis.decoupling import idle_firing_hz

    return idle_firing_hz(model.engine) / math.sqrt(2)


def _decoupling_values(q, model, P, cache):
    share, assigned, cols, motions, _ = _powertrain_modes(model, P, cache)
    k = motions.index(q.options["mode"])
    return share[np.arange(P.shape[0]), assigned[:, k], cols[k]]


def _firing_margin_values(q, model, P, cache):
    f = _modes(model, P, cache)[0]
    assigned = _powertrain_modes(model, P, cache)[1]
    return _firing_limit(model) - np.take_along_axis(f, assigned, -1).max(axis=-1)


def _share_sensitivity(phi, lam, M, J, r, j, indices):
    """d/dp of mode r's kinetic-energy share in DOF j, for the parameters ``indices``.

    ``phi`` (n, n) holds the mass-normalised modes in its columns, ``lam`` their eigenvalues
    w^2 (distinct). The mode's derivative by the modal expansion over every mode (exact for a
    full eigenbasis): dphi_r = sum_{s != r} phi_s phi_s^T (dK - w_r^2 dM) phi_r / (w_r^2 - w_s^2)
    - phi_r phi_r^T dM phi_r / 2.
    """
    v = phi[:, r]
    Mv = M @ v
    denominator = v @ Mv
    share = v[j] * Mv[j] / denominator
    gap = lam[r] - lam
    gap[r] = 1.0
    out = np.empty(len(indices))
    for i, k in enumerate(indices):
        dMv = J.M[k] @ v
        c = phi.T @ (J.K[k] @ v - lam[r] * dMv) / gap
        c[r] = -0.5 * v @ dMv
        dv = phi @ c
        MdV = M @ dv
        d_numerator = dv[j] * Mv[j] + v[j] * (dMv[j] + MdV[j])
        d_denominator = 2 * v @ MdV + v @ dMv
        out[i] = (d_numerator - share * d_denominator) / denominator
    return share, out


def _decoupling_gradient(q, model, p, indices):
    cache = {}
    P = p[None]
    _, phi, _, lam = _modes(model, P, cache)
    share, assigned, cols, motions, M = _powertrain_modes(model, P, cache)
    k = motions.index(q.options["mode"])
    r = int(assigned[0, k])
    J = _matrix_jacobians(model, p)
    mounted = _mode_sensitivity(model, p, float(lam[0, r]), phi[0, :, r], indices)[1] if _mounted(model) else None
    if mounted is None:
        return _share_sensitivity(phi[0], lam[0], M[0], J, r, cols[k], indices)
    # with mounts: the shape of the linear problem (K + S(w_r), M) at the mode's own frequency,
    # its stiffness moving by the total dK (w_r moving with the parameters)
    lam_all, phi_all, dK = mounted
    r_all = int(np.argmin(np.abs(lam_all - lam[0, r])))
    moved = type(J)(M=J.M, C=J.C, K=dK, Khat=J.Khat, Chat=J.Chat)
    return _share_sensitivity(phi_all, lam_all, M[0], moved, r_all, cols[k], indices)


def _firing_margin_gradient(q, model, p, indices):
    cache = {}
    P = p[None]
    f, phi, _, lam = _modes(model, P, cache)
    assigned = _powertrain_modes(model, P, cache)[1][0]
    r = int(assigned[np.argmax(f[0, assigned])])                   # the active highest powertrain mode
    dlam = _mode_sensitivity(model, p, float(lam[0, r]), phi[0, :, r], indices)[0]
    return _firing_limit(model) - float(f[0, r]), -dlam / (8 * np.pi**2 * f[0, r])


def _check_powertrain_quantity(source, key, kind, options, model) -> None:
    """A ConfigError naming ``key`` where the model cannot give ``kind``: a powertrain without
    the motion asked for, or (firing_margin) no engine with cylinders."""
    from ..analysis.decoupling import idle_firing_hz, powertrain_dofs

    if kind == "decoupling" and options["mode"] not in [m for _, m in powertrain_dofs(model)]:
        raise ConfigError(source, f"{key}.mode", f"this model's powertrain has no {options['mode']} DOF")
    if kind == "firing_margin":
        try:
            idle_firing_hz(model.engine)
        except ConfigError as exc:
            raise ConfigError(source, f"{key}.quantity", f"firing_margin needs the config's [engine] table "
                              f"with cylinders: {exc}") from None


# --- parameter ratios -------------------------------------------------------------------

def _ratio_values(q, model, P, cache):
    a, b = (model.parameter_names.index(n) for n in q.options["of"])
    return P[:, a] / P[:, b]


def _ratio_gradient(q, model, p, indices):
    a, b = (model.parameter_names.index(n) for n in q.options["of"])
    r = p[a] / p[b]
    return r, np.array([(1 / p[b] if k == a else 0.0) - (r / p[b] if k == b else 0.0) for k in indices])


# --- engine orders, named outputs, statics ---------------------------------------------

def _signal_setup(model, p):
    """Signal matrices (:func:`isoride.analysis.transfer.signal_matrices`), the matrix and the
    signal-matrix sensitivities, and the output names, at one parameter set."""
    from ..analysis.transfer import output_signals, signal_matrices

    mats = signal_matrices(model, p)
    return mats, _matrix_jacobians(model, p), _signal_jacobians(model, p), [s.name for s in output_signals(model)]


def _output_response(mats, J, S, rows, cols, w, U, indices, mounts=None):
    """Outputs ``rows`` Y (N, m, c) = Cy Z^-1 R U + D U at w (N,) rad/s, and dY (len(indices), N, m, c).

    R = Bk + i w Bc and D = Du + i w Dud restricted to the input columns ``cols``; U (N, len(cols), c)
    the input phasors per frequency (fixed: they do not depend on the parameters). ``mounts``
    (:func:`_mount_sensitivity` over w / 2 pi): Z gains A^T diag(Delta) A and Cy gains
    Dd diag(Delta) A, each differentiated with its terms.
    """
    M, C, K, Bk, Bc, Cq, Cv, Ca, Du, Dud = mats
    W = w[:, None, None]
    Z = K[None] - W**2 * M[None] + 1j * W * C[None]
    R = (Bk[None][..., cols] + 1j * W * Bc[None][..., cols]) @ U             # (N, n, c)
    Cy = Cq[None, rows] + 1j * W * Cv[None, rows] - W**2 * Ca[None, rows]    # (N, m, n)
    if mounts is not None:
        (A, Dd, Delta), (dA, dDd, dDelta) = mounts
        Z = Z + (A.T[None] * Delta[:, None, :]) @ A
        Cy = Cy + (Dd[rows][None] * Delta[:, None, :]) @ A
    X = np.linalg.solve(Z, R)
    D = Du[rows][:, cols][None] + 1j * W * Dud[rows][:, cols][None]          # (N, m, len(cols))
    Y = Cy @ X + D @ U
    lam = np.swapaxes(np.linalg.solve(np.swapaxes(Z, -1, -2), np.swapaxes(Cy, -1, -2)), -1, -2)  # Cy Z^-1
    n_in = Bk.shape[-1]
    dY = np.empty((len(indices), *Y.shape), complex)
    for j, k in enumerate(indices):
        dZ = J.K[k][None] - W**2 * J.M[k][None] + 1j * W * J.C[k][None]
        dBk = np.concatenate([J.Khat[k], S.B[k]], axis=-1)                   # d [Khat, B]
        dBc = np.concatenate([J.Chat[k], np.zeros((K.shape[0], n_in - J.Chat.shape[-1]))], axis=-1)
        dR = (dBk[None][..., cols] + 1j * W * dBc[None][..., cols]) @ U
        dCy = S.Cq[k][None, rows] + 1j * W * S.Cv[k][None, rows] - W**2 * S.Ca[k][None, rows]
        if mounts is not None:
            dZ = dZ + _mount_dZ(A, Delta, dA[j], dDelta[j])
            D_, dD_ = Dd[rows][None], dDd[j][rows][None]
            dCy = dCy + ((dD_ * Delta[:, None, :]) @ A + (D_ * dDelta[j][:, None, :]) @ A
                         + (D_ * Delta[:, None, :]) @ dA[j])
        dD = S.Du[k][rows][:, cols][None] + 1j * W * S.Dud[k][rows][:, cols][None]
        dY[j] = dCy @ X + lam @ (dR - dZ @ X) + dD @ U
    return Y, dY


def _frame_force_setup(q, model):
    lo, hi = q.options["rpm"]
    rpm = np.linspace(lo, hi, q.options["points"])
    mount = q.options["mount"]
    names = ["frame_fx", "frame_fy"] if mount == "frame" else [f"{mount}_fx", f"{mount}_fy"]
    return rpm, names


def _kept_orders(q, orders):
    order = q.options["order"]
    return np.arange(len(orders)) if order == "all" else np.flatnonzero(np.isclose(orders, float(order)))


def _frame_force_values(q, model, P, cache):
    from ..analysis.engine import peak_magnitude

    rpm, names = _frame_force_setup(q, model)
    r = model.engine_response(rpm, outputs=names, params=P)
    mag = peak_magnitude(r.values[..., 0], r.values[..., 1])          # (B, R, n_orders)
    mag = mag[..., _kept_orders(q, r.orders)]
    if q.options["statistic"] == "max":
        return mag.max(axis=(-2, -1)) if mag.size else np.zeros(P.shape[0])
    return np.sqrt(np.mean(np.sum(mag**2, -1), -1))


def _peak_magnitude_sensitivity(vx, vy, dvx, dvy):
    """peak_magnitude(vx, vy) and its derivative, from the phasors' derivatives (leading axis)."""
    from ..analysis.engine import peak_magnitude

    mag = peak_magnitude(vx, vy)
    c2 = vx * vx + vy * vy
    a = np.abs(c2)
    ds = 2 * np.real(np.conj(vx) * dvx + np.conj(vy) * dvy)
    with np.errstate(invalid="ignore", divide="ignore"):
        da = np.where(a > 0, np.real(np.conj(c2) * 2 * (vx * dvx + vy * dvy)) / np.where(a > 0, a, 1), 0.0)
        dmag = np.where(mag > 0, 0.25 * (ds + da) / np.where(mag > 0, mag, 1), 0.0)
    return mag, dmag


def _frame_force_gradient(q, model, p, indices):
    from ..analysis.engine import shaking_orders

    rpm, names = _frame_force_setup(q, model)
    orders, amp = shaking_orders(model.engine)
    keep = _kept_orders(q, orders)
    if keep.size == 0:
        return 0.0, np.zeros(len(indices))
    mats, J, S, outs = _signal_setup(model, p)
    rows = [outs.index(n) for n in names]
    inputs = [s.name for s in model.inputs]
    cols = [inputs.index(n) for n in ("engine_fx", "engine_fy", "engine_m")]
    w_crank = 2 * np.pi * rpm / 60                                      # (R,)
    forcing = (w_crank**2)[:, None, None] * amp[keep][None]             # (R, K, 3): rpm only
    w = (orders[keep][None, :] * w_crank[:, None]).reshape(-1)          # order k at k rpm / 60 Hz
    Y, dY = _output_response(mats, J, S, rows, cols, w, forcing.reshape(-1, 3)[..., None], indices,
                             _mount_sensitivity(model, p, w / (2 * np.pi), indices, mats[5], S.Cq))
    mag, dmag = _peak_magnitude_sensitivity(Y[:, 0, 0], Y[:, 1, 0], dY[:, :, 0, 0], dY[:, :, 1, 0])
    if q.options["statistic"] == "max":
        a = int(np.argmax(mag))                                         # the active maximum
        return float(mag[a]), dmag[:, a]
    value = math.sqrt(np.sum(mag**2) / len(rpm))
    if value == 0:
        return 0.0, np.zeros(len(indices))
    return value, (dmag @ mag) / (len(rpm) * value)


# --- vibration exposure: hand-arm at a point, whole body at the seat ---------------------

def _exposure_rpm(q):
    """The engine speeds an exposure quantity reads (R,): its one speed, or ``rpm_points`` over its band."""
    lo, hi = q.options["rpm"]
    return np.array([lo]) if lo == hi else np.linspace(lo, hi, q.options["rpm_points"])


def _hav_values(q, model, P, cache):
    point = q.options["point"]
    road, engine = hand_arm_rms(model, _exposure_rpm(q), q.options["speed"], q.options["road"], [point],
                                params=P, f_hz=hand_grid(q.options["points"]))
    ms = sum(np.asarray(road[point][a])[..., None] ** 2 + engine[point][a] ** 2 for a in road[point])   # (B, R)
    return np.sqrt(ms.max(axis=-1))


def _wbv_values(q, model, P, cache):
    road, engine, _, _ = seat_rms(model, _exposure_rpm(q), q.options["speed"], q.options["road"], params=P,
                                  f_hz=_grid(q))
    ms = np.stack([HEALTH_FACTORS[a] ** 2 * (np.asarray(road[a])[..., None] ** 2 + engine[a] ** 2)
                   for a in HEALTH_FACTORS])                          # (axes, B, R)
    return np.sqrt(ms.max(axis=(0, -1)))


def _exposure_sensitivity(q, model, p, indices, names, weightings, f):
    """Weighted mean squares of the outputs ``names`` (each weighted by its ``weightings`` entry):
    the road's over the grid ``f`` (m,) and the engine orders' per engine speed (R, m), with their
    derivatives (len(indices), m) and (len(indices), R, m)."""
    from ..analysis.engine import shaking_orders

    mats, J, S, outs = _signal_setup(model, p)
    rows = [outs.index(n) for n in names]
    inputs = [s.name for s in model.inputs]
    v = q.options["speed"]
    # the road under both tyres, the rear's input delayed by p/V
    w = 2 * np.pi * f
    eye = np.broadcast_to(np.eye(2), (f.size, 2, 2))
    H, dH = _output_response(mats, J, S, rows, [inputs.index("road_front"), inputs.index("road_rear")], w, eye,
                             indices, _mount_sensitivity(model, p, f, indices, mats[5], S.Cq))
    # H (N, m, 2), dH (n, N, m, 2)
    ip = model.parameter_names.index("p")
    delay = wheelbase_delay(f, v, p[ip])[:, None]
    y = H[..., 0] + H[..., 1] * delay
    dy = dH[..., 0] + dH[..., 1] * delay
    for j, k in enumerate(indices):
        if k == ip:                                                    # the rear input's delay
            dy[j] += H[..., 1] * delay * (-1j * w[:, None] / v)
    W2 = np.stack([np.abs(weighting(name, f)) ** 2 for name in weightings], axis=-1)         # (N, m)
    G = (road_spectrum(q.options["road"]).temporal(f, v) * trapezoid_weights(f))[:, None] * W2
    road, droad = np.sum(G * np.abs(y) ** 2, axis=0), np.sum(G * 2 * np.real(np.conj(y) * dy), axis=1)
    # the engine orders: fixed forcing phasors at k rpm / 60 Hz, mean square |W|^2 |Y|^2 / 2 each
    orders, amp = shaking_orders(model.engine)
    w_crank = 2 * np.pi * _exposure_rpm(q) / 60
    forcing = (w_crank ** 2)[:, None, None] * amp[None]                 # (R, K, 3)
    we = (orders[None, :] * w_crank[:, None]).reshape(-1)
    cols = [inputs.index(n) for n in ("engine_fx", "engine_fy", "engine_m")]
    Y, dY = _output_response(mats, J, S, rows, cols, we, forcing.reshape(-1, 3)[..., None], indices,
                             _mount_sensitivity(model, p, we / (2 * np.pi), indices, mats[5], S.Cq))
    Y, dY = Y[..., 0], dY[..., 0]                                       # (RK, m), (n, RK, m)
    W2e = np.stack([np.abs(weighting(name, we / (2 * np.pi))) ** 2 for name in weightings], axis=-1)
    shape = (w_crank.size, orders.size, len(names))
    engine = (W2e * np.abs(Y) ** 2 / 2).reshape(shape).sum(axis=1)
    dengine = (W2e * np.real(np.conj(Y) * dY)).reshape((len(indices), *shape)).sum(axis=2)
    return road, droad, engine, dengine


def _hav_gradient(q, model, p, indices):
    names = [f"{q.options['point']}_{s}" for s in HAND_AXES.values()]
    road, droad, engine, dengine = _exposure_sensitivity(q, model, p, indices, names, [HAND_WEIGHTING] * len(names),
                                                         hand_grid(q.options["points"]))
    ms = road.sum() + engine.sum(axis=-1)                               # (R,)
    a = int(np.argmax(ms))                                              # the active maximum
    value = math.sqrt(ms[a])
    if value == 0:
        return 0.0, np.zeros(len(indices))
    return value, (droad.sum(axis=-1) + dengine[:, a].sum(axis=-1)) / (2 * value)


def _wbv_gradient(q, model, p, indices):
    axes = list(HEALTH_FACTORS)                                         # the seat's outputs, by axis
    names = [{"fore-aft": "seat_ax", "vertical": "seat_ay"}[a] for a in axes]
    road, droad, engine, dengine = _exposure_sensitivity(q, model, p, indices, names, [AXES[a] for a in axes],
                                                         _grid(q))
    k2 = np.array([HEALTH_FACTORS[a] ** 2 for a in axes])
    ms = k2 * (road + engine)                                           # (R, axes)
    r, i = np.unravel_index(int(np.argmax(ms)), ms.shape)               # the active maximum
    value = math.sqrt(ms[r, i])
    if value == 0:
        return 0.0, np.zeros(len(indices))
    return value, k2[i] * (droad[:, i] + dengine[:, r, i]) / (2 * value)


def _rms_output_values(q, model, P, cache):
    f = _grid(q)
    v = q.options["speed"]
    H = np.asarray(model.transfer(f, inputs=["road_front", "road_rear"], outputs=[q.options["output"]],
                                  params=P))                          # (B, N, 1, 2)
    delay = wheelbase_delay(f, v, P[:, model.parameter_names.index("p")])     # (B, N)
    y = H[:, :, 0, 0] + H[:, :, 0, 1] * delay
    G = road_spectrum(q.options["road"]).temporal(f, v)
    return np.sqrt(np.trapezoid(np.abs(y) ** 2 * G, f, axis=-1))


def _rms_output_gradient(q, model, p, indices):
    f = _grid(q)
    v = q.options["speed"]
    mats, J, S, outs = _signal_setup(model, p)
    inputs = [s.name for s in model.inputs]
    cols = [inputs.index("road_front"), inputs.index("road_rear")]
    w = 2 * np.pi * f
    eye = np.broadcast_to(np.eye(2), (f.size, 2, 2))                   # both road inputs, one at a time
    H, dH = _output_response(mats, J, S, [outs.index(q.options["output"])], cols, w, eye, indices,
                             _mount_sensitivity(model, p, f, indices, mats[5], S.Cq))
    ip = model.parameter_names.index("p")
    delay = wheelbase_delay(f, v, p[ip])
    y = H[:, 0, 0] + H[:, 0, 1] * delay
    dy = dH[:, :, 0, 0] + dH[:, :, 0, 1] * delay
    for j, k in enumerate(indices):
        if k == ip:                                                    # the rear input's delay
            dy[j] += H[:, 0, 1] * delay * (-1j * w / v)
    G = road_spectrum(q.options["road"]).temporal(f, v) * trapezoid_weights(f)
    return _weighted_rms(G, y, dy, len(indices))


def _sag_rows(q, model, outs):
    axes = "xy" if q.options["axis"] == "both" else q.options["axis"]
    return [outs.index(f"iso{i}_d{a}") for i in range(1, model.topology.n_isolators + 1) for a in axes]


def _sag_values(q, model, P, cache):
    """The largest isolator deflection under gravity, the whole batch at once: q = K^-1 F with
    F = -g M t per set, through the isolators' deflection rows of Cq (as ``model.static``)."""
    from ..analysis.static import gravity_load, unit_lift
    from ..analysis.transfer import output_signals

    mod = model.kernel.module
    k = model.kernel_params(P)
    M, _, K, _, _ = mod.matrices(k)
    Cq = mod.outputs(k, np.zeros((0, 2)))[0]                           # (B, outputs, n)
    rows = _sag_rows(q, model, [s.name for s in output_signals(model)])
    u = np.linalg.solve(K, gravity_load(M, unit_lift(model))[..., None])[..., 0]
    return np.abs(np.einsum("bri,bi->br", Cq[:, rows], u)).max(axis=1)


def _sag_gradient(q, model, p, indices):
    from ..analysis.static import gravity_load, unit_lift

    mats, J, S, outs = _signal_setup(model, p)
    M, K, Cq = mats[0], mats[2], mats[5]
    lift = unit_lift(model)
    u = np.linalg.solve(K, gravity_load(M, lift))                       # the static deflection, u = 0
    rows = _sag_rows(q, model, outs)
    d = Cq[rows] @ u
    a = int(np.argmax(np.abs(d)))                                       # the active maximum
    row, sign = rows[a], (1.0 if d[a] >= 0 else -1.0)
    lam = np.linalg.solve(K.T, Cq[row])                                 # Cq[row] K^-1
    grad = [S.Cq[k, row] @ u + lam @ (gravity_load(J.M[k], lift) - J.K[k] @ u) for k in indices]
    return float(abs(d[a])), sign * np.array(grad)


def _sample_interval(q):
    return None if q.options["sample"] == "auto" else q.options["sample"]


def _excursion_values(q, model, P, cache):
    from ..analysis.events import excursions

    return excursions(model, q.options["cases"], P, q.options["mount"], q.options["axis"], dt=_sample_interval(q))


def _snubber_force_values(q, model, P, cache):
    from ..analysis.events import snubber_forces

    return snubber_forces(model, q.options["cases"], P, q.options["mount"], dt=_sample_interval(q))


def _sample(source, key, value):
    """The load cases' sample interval: "auto" (a tenth of the highest mode's period) or a time."""
    if value == "auto":
        return value
    wrong = f"expected \"auto\" or a sample interval from 1 us to 10 ms such as \"1 ms\", got {value!r}"
    if isinstance(value, bool) or not isinstance(value, (str, int, float)):
        raise ConfigError(source, key, wrong)
    try:
        dt = _si(source, key, value, "s", positive=True)
    except ConfigError as exc:
        why = exc.problem.split(": ", 1)[0] if exc.problem.startswith("cannot read") else None
        raise ConfigError(source, key, wrong + (f" ({why})" if why else "")) from None
    if not 1e-6 <= dt <= 0.01:
        raise ConfigError(source, key, wrong)
    return dt


def _case_names(source, key, value):
    if (not isinstance(value, list) or not value or len(value) > 16
            or not all(isinstance(v, str) and v for v in value)):
        raise ConfigError(source, key, f"expected a list of 1 to 16 of the config's load case names such as "
                                       f"['kerb'], got {value!r}")
    twice = sorted({v for v in value if value.count(v) > 1})
    if twice:
        raise ConfigError(source, key, f"names {', '.join(map(repr, twice))} twice (the quantity is the largest "
                                       "over the cases, each taken once)")
    return tuple(value)


def _mount_name(source, key, value):
    if not isinstance(value, str) or not value:
        raise ConfigError(source, key, f"expected an isolator's name or 'all', got {value!r}")
    return value


def _check_excursion(source, key, options, model) -> None:
    """The load cases named in the model's config, the mount one of its isolators."""
    from ..core.contacts import load_cases_of

    named = load_cases_of(model.config)
    for i, name in enumerate(options["cases"]):
        if name not in named:
            raise ConfigError(source, f"{key}.cases[{i}]", f"no load case {name!r} in the config's [load_cases] "
                                                         f"({', '.join(named) or 'none'})")
    mounts = ["all", *model.config.isolator_names, *(f"iso{i}" for i in range(1, model.topology.n_isolators + 1))]
    if options["mount"] not in mounts:
        raise ConfigError(source, f"{key}.mount", f"expected one of {', '.join(mounts)}, got {options['mount']!r}")


# --- reading a quantity from a study ----------------------------------------------------

@dataclass(frozen=True)
class _Entry:
    values: object
    gradient: object
    unit: str
    options: dict          # option -> (reader, default); default None: required
    needs_isolated: bool = False


def _speed(source, key, value):
    return _si(source, key, value, "m/s", positive=True)


def _si(source, key, value, unit, positive=False):
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise ConfigError(source, key, f"expected a value in {unit} such as '20 {unit}', got {value!r}")
    try:
        x = parse_quantity(value, unit) if isinstance(value, str) else float(value)
    except UnitSyntaxError as exc:
        raise ConfigError(source, key, f"cannot read {value!r} as a value in {unit}: {exc}") from None
    if not math.isfinite(x) or (positive and x <= 0):
        raise ConfigError(source, key, f"must be a {'positive ' if positive else ''}finite value in {unit}, got {value!r}")
    return x


def _road(source, key, value):
    if not isinstance(value, str) or value.strip().upper() not in ISO8608_CLASSES:
        raise ConfigError(source, key, f"expected an ISO 8608 class {', '.join(ISO8608_CLASSES)}, got {value!r}")
    return value.strip().upper()


def _points(source, key, value):
    if isinstance(value, bool) or not isinstance(value, int) or not 16 <= value <= 20000:
        raise ConfigError(source, key, f"expected a whole number of grid points from 16 to 20000, got {value!r}")
    return value


def _choice(*allowed):
    def read(source, key, value):
        if value not in allowed:
            raise ConfigError(source, key, f"must be one of {', '.join(map(repr, allowed))}, got {value!r}")
        return value
    return read


def _band(source, key, value):
    if not isinstance(value, list) or len(value) != 2:
        raise ConfigError(source, key, f"expected [low, high] in Hz such as ['20 Hz', '40 Hz'], got {value!r}")
    lo, hi = (_si(source, f"{key}[{i}]", v, "Hz") for i, v in enumerate(value))
    if not 0 <= lo < hi:
        raise ConfigError(source, key, f"the band is empty: {lo:g} Hz to {hi:g} Hz")
    return (lo, hi)


def _rpm(source, key, value):
    if not isinstance(value, list) or len(value) != 2:
        raise ConfigError(source, key, f"expected [low, high] engine speeds such as [1300, 9000] (rev/min), got {value!r}")
    lo, hi = (_si(source, f"{key}[{i}]", v, "rpm", positive=True) for i, v in enumerate(value))
    if not lo < hi:
        raise ConfigError(source, key, f"the rpm band is empty: {lo:g} to {hi:g}")
    return (lo, hi)


def _rpm_or_band(source, key, value):
    """A band [low, high] of engine speeds (rev/min) whose worst value counts, or one speed (low = high)."""
    if isinstance(value, list):
        return _rpm(source, key, value)
    rpm = _si(source, key, value, "rpm", positive=True)
    return (rpm, rpm)


def _order(source, key, value):
    if value != "all" and (isinstance(value, bool) or not isinstance(value, (int, float)) or value <= 0):
        raise ConfigError(source, key, f"expected an engine order (1, 2 ...) or 'all', got {value!r}")
    return value


def _mode_index(source, key, value):
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ConfigError(source, key, f"expected a mode number from 1 (the lowest), got {value!r}")
    return value


ROAD = {"speed": (_speed, None), "road": (_road, None), "points": (_points, DEFAULT_POINTS)}
CATALOGUE = {
    "seat_av": _Entry(_seat_values, _seat_gradient, "m/s²", ROAD),
    "rms_acc": _Entry(_rms_values, _rms_gradient, "", {**ROAD, "dof": (None, None)}),
    "handling": _Entry(_handling_values, _handling_gradient, "m/N",
                       {"direction": (_choice("fore-aft", "vertical"), "fore-aft")}),
    "mode_hz": _Entry(_mode_values, _mode_gradient, "Hz", {"mode": (_mode_index, None)}),
    "powertrain_hz": _Entry(_mode_values, _mode_gradient, "Hz", {"which": (_choice("max", "min"), "max")},
                            needs_isolated=True),
    "decoupling": _Entry(_decoupling_values, _decoupling_gradient, "1",
                         {"mode": (_choice("fore-aft", "bounce", "pitch"), None)}, needs_isolated=True),
    "firing_margin": _Entry(_firing_margin_values, _firing_margin_gradient, "Hz", {}, needs_isolated=True),
    "band_clearance": _Entry(_mode_values, _mode_gradient, "Hz", {"band": (_band, None)}),
    "ratio": _Entry(_ratio_values, _ratio_gradient, "", {"of": (None, None)}),
    "frame_force": _Entry(_frame_force_values, _frame_force_gradient, "N",
                          {"rpm": (_rpm, None), "points": (_points, 100), "order": (_order, "all"),
                           "statistic": (_choice("max", "rms"), "max"), "mount": (None, "frame")}),
    "hav": _Entry(_hav_values, _hav_gradient, "m/s²",
                  {"point": (None, None), "rpm": (_rpm_or_band, None), "rpm_points": (_points, 100),
                   **ROAD, "points": (_points, HAND_POINTS)}),
    "wbv": _Entry(_wbv_values, _wbv_gradient, "m/s²",
                  {"rpm": (_rpm_or_band, None), "rpm_points": (_points, 100), **ROAD}),
    "rms_output": _Entry(_rms_output_values, _rms_output_gradient, "", {**ROAD, "output": (None, None)}),
    "sag": _Entry(_sag_values, _sag_gradient, "m", {"axis": (_choice("y", "x", "both"), "both")}, needs_isolated=True),
    "excursion": _Entry(_excursion_values, None, "m", {"cases": (_case_names, None), "mount": (_mount_name, "all"),
                                                       "axis": (_choice("any", "x", "y"), "any"),
                                                       "sample": (_sample, "auto")}, needs_isolated=True),
    "snubber_force": _Entry(_snubber_force_values, None, "N", {"cases": (_case_names, None),
                                                                "mount": (_mount_name, "all"),
                                                                "sample": (_sample, "auto")}, needs_isolated=True),
}
COMMON = ("quantity", "name", "min", "max", "sense")


def _mounted(model) -> bool:
    """Whether ``model`` has frequency-dependent mounts: every quantity's values take them (through
    the analyses, the modes of :func:`isoride.analysis.modal.modal` among them), its exact
    gradients do not."""
    from ..analysis.mounts import frequency_dependent_axes

    return bool(frequency_dependent_axes(model)) if getattr(model, "config", None) is not None else False


def read_quantity(source, key, table: dict, model) -> Quantity:
    """A catalogue quantity from a study table (``quantity = "seat_av"``, its options).

    Raises
    ------
    ConfigError
        Naming ``source`` and ``key`` for an unknown quantity, option or value.
    """
    kind = table.get("quantity")
    if not isinstance(kind, str) or kind not in CATALOGUE:
        raise ConfigError(source, f"{key}.quantity", f"unknown quantity {kind!r}; the catalogue has "
                                                     f"{', '.join(CATALOGUE)}")
    entry = CATALOGUE[kind]
    for opt in table:
        if opt not in entry.options and opt not in COMMON:
            common = (("name", "sense") if str(key).startswith("objectives") else    # what this table takes
                      ("name", "min", "max", "probability") if str(key).startswith("constraints") else COMMON[1:])
            raise ConfigError(source, f"{key}.{opt}", f"unknown option of {kind}; allowed: "
                                                      f"{', '.join([*entry.options, *common])}")
    if entry.needs_isolated and not model.topology.isolated:
        raise ConfigError(source, f"{key}.quantity", f"{kind} needs an isolated powertrain")
    mounted = _mounted(model)
    options = {}
    for opt, (reader, default) in entry.options.items():
        where = f"{key}.{opt}"
        if opt not in table:
            if default is None:
                raise ConfigError(source, where, "missing")
            options[opt] = default
        elif opt == "dof":
            if table[opt] not in model.dofs:
                raise ConfigError(source, where, f"unknown DOF {table[opt]!r}; this model has {', '.join(model.dofs)}")
            options[opt] = table[opt]
        elif opt == "output":
            names = [sig.name for sig in model.outputs]
            if table[opt] not in names:
                raise ConfigError(source, where, f"unknown output {table[opt]!r}; this model has {', '.join(names)}")
            options[opt] = table[opt]
        elif opt == "point":
            points = [n for n in model.points if n != "seat"]
            if table[opt] not in points:
                raise ConfigError(source, where, f"unknown point {table[opt]!r}; the config's [points]: "
                                                 f"{', '.join(points) or 'none'}")
            options[opt] = table[opt]
        elif opt == "mount" and kind not in ("excursion", "snubber_force"):
            mounts = ["frame", *(f"iso{i}" for i in range(1, model.topology.n_isolators + 1))]
            if table[opt] not in mounts:
                raise ConfigError(source, where, f"expected one of {', '.join(mounts)}, got {table[opt]!r}")
            options[opt] = table[opt]
        elif opt == "of":
            pair = table[opt]
            if (not isinstance(pair, list) or len(pair) != 2
                    or any(n not in model.parameter_names for n in pair)):
                raise ConfigError(source, where, f"expected two parameter names [a, b] of this model, got {pair!r}")
            denominator = model.parameters[model.parameter_names.index(pair[1])]
            if denominator.sign != "positive":
                raise ConfigError(source, where, f"{pair[1]} may be zero ({denominator.sign}), so {pair[0]}/{pair[1]} "
                                  "may have no value: divide by a parameter that is always positive")
            options[opt] = tuple(pair)
        else:
            options[opt] = reader(source, where, table[opt])
    if kind in ("excursion", "snubber_force"):
        _check_excursion(source, key, options, model)
    if kind == "snubber_force":                 # a force that would be 0 throughout
        from ..core.contacts import contacts_of

        snubbers = contacts_of(model.config).snubbers
        names = {s.isolator for s in snubbers} | {f"iso{s.index}" for s in snubbers}
        if not snubbers:
            raise ConfigError(source, key, "a snubber force, but the config has no [snubbers]: it would be 0")
        if options["mount"] != "all" and options["mount"] not in names:
            raise ConfigError(source, f"{key}.mount", f"{options['mount']!r} has no snubber (snubbed: "
                                                      f"{', '.join(sorted({s.isolator for s in snubbers}))}): its "
                                                      "force would be 0")
    if kind in ("decoupling", "firing_margin"):
        _check_powertrain_quantity(source, key, kind, options, model)
    if kind == "mode_hz" and options["mode"] > len(model.dofs):
        raise ConfigError(source, f"{key}.mode", f"this model has {len(model.dofs)} modes")
    unit = entry.unit
    if kind == "rms_acc":
        unit = f"{model.dof_units[model.dofs.index(options['dof'])]}/s²"
    if kind == "rms_output":
        unit = next(sig.unit for sig in model.outputs if sig.name == options["output"])
    if kind in ("frame_force", "hav", "wbv"):
        try:
            model.engine
        except ConfigError as exc:
            raise ConfigError(source, f"{key}.quantity", f"{kind} needs the config's [engine] table: {exc}") from None
    if kind == "frame_force" and options["order"] != "all":       # one of the engine's, or the force is 0
        from ..analysis.engine import shaking_orders

        orders = shaking_orders(model.engine)[0]
        if not (math.isfinite(options["order"]) and np.any(np.isclose(orders, float(options["order"])))):
            raise ConfigError(source, f"{key}.order", f"the engine has no order {options['order']!r}: its shaking "
                                                      f"orders are {', '.join(f'{o:g}' for o in orders)}, or 'all'")
    name = table.get("name")
    if name is not None and (not isinstance(name, str) or not name.strip()):
        raise ConfigError(source, f"{key}.name", f"expected text (the quantity's label), got {name!r}")
    return Quantity(kind, _label(kind, options, name), unit, options, mounted)


def _sampled(options) -> str:
    dt = options.get("sample", "auto")
    return "" if dt == "auto" else f", sampled at most every {dt * 1e3:g} ms"


def _rpm_label(rpm) -> str:
    lo, hi = rpm or (0, 0)
    return f"{lo:g} rpm" if lo == hi else f"worst of {lo:g}-{hi:g} rpm"


def _label(kind, o, name) -> str:
    if name is not None:
        return str(name)
    road = f"class {o.get('road')} at {o.get('speed', 0):g} m/s"
    text = {"seat_av": f"seat a_v, {road}", "rms_acc": f"rms {o.get('dof')} acceleration, {road}",
            "handling": f"rear-axle {o.get('direction')} compliance",
            "mode_hz": f"mode {o.get('mode')} frequency",
            "powertrain_hz": f"{o.get('which')} powertrain mode frequency",
            "decoupling": f"kinetic-energy share of the powertrain {o.get('mode')} mode in its motion",
            "firing_margin": "idle firing frequency / sqrt(2) less the highest powertrain mode",
            "band_clearance": "modes clear of {:g}-{:g} Hz".format(*o.get("band", (0, 0))),
            "ratio": "{}/{}".format(*o.get("of", ("a", "b"))),
            "frame_force": "{} {} force on the {}, order {}, {:g}-{:g} rpm".format(
                o.get("statistic"), "peak", "frame" if o.get("mount") == "frame" else f"frame through {o.get('mount')}",
                o.get("order"), *o.get("rpm", (0, 0))),
            "hav": f"a_hv at {o.get('point')}, {_rpm_label(o.get('rpm'))}, {road}",
            "wbv": f"seat whole-body a_w, {_rpm_label(o.get('rpm'))}, {road}",
            "rms_output": f"rms {o.get('output')}, {road}",
            "sag": f"isolator static sag ({o.get('axis')})",
            "excursion": f"largest deflection of {'the mounts' if o.get('mount') == 'all' else o.get('mount')} "
                         f"({o.get('axis')}) over {', '.join(o.get('cases', ()))}{_sampled(o)}",
            "snubber_force": f"largest snubber force of {'the mounts' if o.get('mount') == 'all' else o.get('mount')} "
                             f"over {', '.join(o.get('cases', ()))}{_sampled(o)}"}[kind]
    return re.sub(r"\s+", " ", text)
