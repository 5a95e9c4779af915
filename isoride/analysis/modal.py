"""Natural modes: undamped (from K and M) and damped (from the state matrix of Eq. 10).

Each damped mode is paired with an undamped one by the modal assurance criterion (MAC) of
their displacement shapes, with a one-to-one assignment: heavily damped modes reorder, so
sort order would pair them wrongly.

With frequency-dependent mounts (a system's ``mounts``), each undamped mode is that of K
with every mount axis at its storage stiffness Re K*(w) at the mode's own frequency: the k-th
is where the k-th lowest eigenfrequency of (Re K*(w), M) crosses w, found by Brent's method. The damped modes are the eigenvalues of the exact state form where every mount has
one (Maxwell, hydraulic): the structural modes are told apart from the mounts' own (a Maxwell
branch's relaxation, a hydraulic mount's fluid column) by the assignment above, weighted by
the share of each eigenvector in the structure's DOFs rather than in the mounts' states; the
rest are :class:`MountMode`. Without a state form (fractional, table), each damped mode is
that of the equivalent system at the mode's undamped frequency (K' = Re K*, C' = Im K* / w
there): a damped root's own frequency need not give itself back where close modes swap.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError
from ..kernels.options import check_route
from ..kernels.system import LinearSystem
from ..kernels.threads import resolve_threads
from .common import batch_params, one_set, systems_at

__all__ = ["ModalResult", "MountMode", "modal", "mac", "describe_mode"]

FREQUENCY_RTOL = 1e-12     # the tolerance on a mode's frequency with frequency-dependent mounts (Brent's method)
MAX_DOUBLINGS = 60


def mac(a, b) -> np.ndarray:
    """MAC matrix between the columns of ``a`` and ``b`` (complex allowed), in [0, 1]."""
    a, b = np.asarray(a), np.asarray(b)
    num = np.abs(a.conj().T @ b) ** 2
    return num / np.outer(np.sum(np.abs(a) ** 2, 0), np.sum(np.abs(b) ** 2, 0))


def normalise_shape(phi) -> np.ndarray:
    """Largest magnitude 1, and that component positive (as in the paper's Fig. 2)."""
    k = np.argmax(np.abs(phi))
    return phi / phi[k]


def describe_mode(shares, descriptions, strong=0.15, weak=0.05) -> str:
    """"A coupled with B, with some C": DOFs named by their share of the mode's kinetic energy
    (a row of :attr:`ModalResult.energy_distribution`), the largest first; "coupled with" those of
    at least ``strong``, "with some" those of at least ``weak``. Energy shares, not the shape's
    amplitudes, which mix metres and radians (a pitch of 1 rad is no more motion than 1 m)."""
    shares = np.asarray(shares, float)
    order = np.argsort(-shares, kind="stable")
    text = descriptions[order[0]]
    coupled = [descriptions[i] for i in order[1:] if shares[i] >= strong]
    some = [descriptions[i] for i in order[1:] if weak <= shares[i] < strong]
    if coupled:
        text += " coupled with " + ", ".join(coupled)
    if some:
        text += (", " if coupled else " ") + "with some " + ", ".join(some)
    return text


@dataclass(frozen=True)
class MountMode:
    """An eigenvalue of a mount's own states: ``eigenvalue`` rad/s (Im >= 0), ``damped_hz`` (0 for
    a real root), ``damping_ratio`` (1 or more for a real root), ``time_constant_s`` (-1/Re),
    ``mount`` the isolator axis whose states it moves most, ``description``."""

    eigenvalue: complex
    damped_hz: float
    damping_ratio: float
    time_constant_s: float
    mount: str
    description: str

    def to_dict(self) -> dict:
        return {"eigenvalue_re": self.eigenvalue.real, "eigenvalue_im": self.eigenvalue.imag,
                "damped_hz": self.damped_hz, "damping_ratio": self.damping_ratio,
                "time_constant_s": self.time_constant_s, "mount": self.mount, "description": self.description}


@dataclass(frozen=True)
class ModalResult:
    """Modes in ascending undamped frequency; damped values in the same order.

    Attributes (a batch adds a leading axis)
    ----------------------------------------
    undamped_hz, damped_hz : ndarray (n_modes,)
        Natural frequencies, Hz; damped 0 for an overdamped mode.
    damping_ratio : ndarray (n_modes,)
        Dimensionless.
    mode_shapes : ndarray (n_modes, n_dofs)
        Undamped shapes in m and rad, largest magnitude +1.
    description : tuple of str
    pairing_mac : ndarray (n_modes,)
        MAC of each damped mode with its undamped partner.
    eigenvalues : ndarray (n_modes,), complex
        Damped eigenvalue of each mode, rad/s, Im >= 0.
    energy_distribution : ndarray (n_modes, n_dofs)
        Kinetic-energy distribution of each undamped mode over the DOFs,
        phi_i (M phi)_i / (phi^T M phi): rows sum to 1 (entries may dip below 0 where M couples DOFs).
    dof_units : tuple of str
        Unit of each DOF (m, rad): the unit of its shape component.
    mount_modes : tuple of MountMode
        The eigenvalues of the mounts' own states (one tuple per set in a batch); empty without
        internal states.
    """

    dofs: tuple
    undamped_hz: np.ndarray
    damped_hz: np.ndarray        # 0 for an overdamped mode
    damping_ratio: np.ndarray
    mode_shapes: np.ndarray      # (n_modes, n_dofs), largest magnitude +1
    description: tuple
    pairing_mac: np.ndarray      # MAC of each damped mode with its undamped partner
    eigenvalues: np.ndarray      # damped eigenvalue (rad/s) of each mode, Im >= 0
    energy_distribution: np.ndarray = None  # (n_modes, n_dofs): kinetic-energy share, rows sum to 1
    dof_units: tuple = ()                   # unit of each DOF (m, rad)
    mount_modes: tuple = ()

    def to_dict(self) -> dict:
        out = {"dofs": list(self.dofs), "undamped_hz": self.undamped_hz, "damped_hz": self.damped_hz,
               "damping_ratio": self.damping_ratio, "mode_shapes": self.mode_shapes,
               "description": list(self.description), "pairing_mac": self.pairing_mac,
               "energy_distribution": self.energy_distribution,
               "units": {"undamped_hz": "Hz", "damped_hz": "Hz", "damping_ratio": "1",
                         "mode_shapes": list(self.dof_units), "pairing_mac": "1", "energy_distribution": "1"}}
        if self.mount_modes and isinstance(self.mount_modes[0], MountMode):
            out["mount_modes"] = [m.to_dict() for m in self.mount_modes]
            out["units"]["mount_modes"] = {"eigenvalue_re": "rad/s", "eigenvalue_im": "rad/s", "damped_hz": "Hz",
                                           "damping_ratio": "1", "time_constant_s": "s"}
        return out

    def csv_rows(self):
        from ..core.units import column

        one_set(self.undamped_hz, 1, "a CSV holds")
        header = ["mode", column("undamped", "Hz"), column("damped", "Hz"), column("damping_ratio", "1"),
                  *[column(f"shape_{d}", u) for d, u in zip(self.dofs, self.dof_units)],
                  *[column(f"energy_{d}", "1") for d in self.dofs], "description"]
        rows = [[k + 1, fu, fd, z, *shape, *energy, desc] for k, (fu, fd, z, shape, energy, desc) in
                enumerate(zip(self.undamped_hz, self.damped_hz, self.damping_ratio, self.mode_shapes,
                              self.energy_distribution, self.description))]
        return header, rows

    def table(self) -> str:
        one_set(self.undamped_hz, 1, "a table shows")
        rows = [f"{'mode':>4} {'undamped Hz':>12} {'damped Hz':>10} {'zeta':>7}  description"]
        for i, (fu, fd, z, d) in enumerate(zip(self.undamped_hz, self.damped_hz, self.damping_ratio, self.description)):
            rows.append(f"{i + 1:>4} {fu:>12.3f} {fd:>10.3f} {z:>7.3f}  {d}")
        if self.mount_modes and isinstance(self.mount_modes[0], MountMode):
            rows += ["", "the mounts' own modes (eigenvalues of their internal states, not of the structure):",
                     f"{'':>4} {'tau ms':>12} {'damped Hz':>10} {'zeta':>7}  description"]
            for m in self.mount_modes:
                rows.append(f"{'':>4} {1e3 * m.time_constant_s:>12.4g} {m.damped_hz:>10.3f} "
                            f"{m.damping_ratio:>7.3f}  {m.description}")
        return "\n".join(rows)

    def plot(self, ax=None):
        """Mode shapes: as bars, one Axes per mode (new, or ``ax`` holding one per mode), or as
        lines on one given Axes. Returns the figure."""
        from ..present.plots import plot_modes

        one_set(self.undamped_hz, 1, "a plot draws")
        return plot_modes(self, ax=ax)


def _undamped(sys: LinearSystem):
    from scipy.linalg import eigh

    w2, phi = eigh(sys.K, sys.M)
    w2 = np.clip(w2, 0.0, None)
    shapes = np.array([normalise_shape(phi[:, k]) for k in range(sys.n)])
    return np.sqrt(w2) / (2 * np.pi), shapes


def _damped(sys: LinearSystem, shapes):
    """Eigenvalue, damped frequency, damping ratio and MAC of each mode, paired by MAC."""
    from scipy.optimize import linear_sum_assignment

    n = sys.n
    lam, vec = np.linalg.eig(sys.state_matrix())
    disp = vec[:n]
    # Candidates: one of each complex pair (Im > 0), and every real (overdamped) root.
    tol = 1e-9 * np.abs(lam).max()
    cand = np.flatnonzero((lam.imag > tol) | (np.abs(lam.imag) <= tol))
    macs = mac(shapes.T, disp[:, cand])               # (n_modes, n_candidates)
    rows, cols = linear_sum_assignment(-macs)
    out_lam = np.empty(n, complex)
    zeta, fd, quality = np.empty(n), np.empty(n), np.empty(n)
    for r, c in zip(rows, cols):
        k = cand[c]
        out_lam[r], quality[r] = lam[k], macs[r, c]
        if abs(lam[k].imag) > tol:
            wn = abs(lam[k])
            zeta[r], fd[r] = -lam[k].real / wn, lam[k].imag / (2 * np.pi)
        else:  # overdamped: the other real root of the same mode completes the pair
            reals = [j for j in cand if abs(lam[j].imag) <= tol and j != k]
            partner = max(reals, key=lambda j: mac(shapes[r][:, None], disp[:, [j]])[0, 0])
            l1, l2 = lam[k].real, lam[partner].real
            wn = np.sqrt(l1 * l2)
            zeta[r], fd[r] = -(l1 + l2) / (2 * wn), 0.0
    return out_lam, fd, zeta, quality


def modal(model_or_system, params=None, route="auto", threads=None) -> ModalResult:
    """Undamped and damped natural modes of a model (or a :class:`LinearSystem`).

    Parameters
    ----------
    model_or_system : Model or LinearSystem
    params : array_like, optional
        One parameter vector (P,) or a batch (B, P), SI: a batch adds a leading axis to
        every array of the result (``description`` becomes one tuple per set).
    route : str
        One of :data:`isoride.kernels.options.ROUTES`: which kernel assembles the matrices
        (the eigenproblems are LAPACK's either way); a LinearSystem takes "auto".
    threads : int, optional
        Checked as everywhere; the eigenproblems run one set after another in this thread.

    Returns
    -------
    ModalResult
        Frequencies in Hz, damping ratios, shapes (largest component +1), damped eigenvalues
        in rad/s.
    """
    route = check_route(route)
    resolve_threads(threads)
    p, batched = batch_params(model_or_system, params)
    parts = [_modal_one(s) for s in systems_at(model_or_system, p, batched, route)]
    if not batched:
        return parts[0]
    stack = lambda name: np.stack([getattr(r, name) for r in parts])  # noqa: E731
    return ModalResult(model_or_system.dofs, stack("undamped_hz"), stack("damped_hz"), stack("damping_ratio"),
                       stack("mode_shapes"), tuple(r.description for r in parts), stack("pairing_mac"),
                       stack("eigenvalues"), stack("energy_distribution"), parts[0].dof_units,
                       tuple(r.mount_modes for r in parts))


def _modal_one(sys: LinearSystem) -> ModalResult:
    mount_modes = ()
    if not sys.mounts:
        f_u, shapes = _undamped(sys)
        lam, f_d, zeta, quality = _damped(sys, shapes)
    else:
        f_u, shapes = _undamped_mounted(sys)
        if sys.has_state_form:
            lam, f_d, zeta, quality, mount_modes = _damped_state_form(sys, shapes)
        else:
            lam, f_d, zeta, quality = _damped_equivalent(sys, shapes, f_u)
    Mphi = shapes @ sys.M                         # rows: (M phi_k)^T, M symmetric
    energy = shapes * Mphi / np.sum(shapes * Mphi, axis=1, keepdims=True)
    descriptions = tuple(describe_mode(e, sys.dof_descriptions) for e in energy)
    return ModalResult(sys.dofs, f_u, f_d, zeta, shapes, descriptions, quality, lam, energy, tuple(sys.dof_units),
                       mount_modes)


def _crossing(g, w0, what):
    """The w > 0 where g(w) = (a mode's frequency at the mounts' stiffness of w) - w turns from
    positive to negative, bracketed from w0 (halving down, doubling up) and found by Brent's
    method to :data:`FREQUENCY_RTOL`. ``g(w)`` returns (value, payload); returns (w, payload)."""
    from scipy.optimize import brentq

    lo, hi = w0, w0
    for _ in range(MAX_DOUBLINGS):
        if g(lo)[0] >= 0:
            break
        lo /= 2
    else:
        raise InputError(f"{what}: no frequency below {lo / (2 * np.pi):.3g} Hz is under the mode's own")
    for _ in range(MAX_DOUBLINGS):
        if g(hi)[0] < 0:
            break
        hi *= 2
    else:
        raise InputError(f"{what}: the mounts stiffen too fast with frequency for the mode to settle "
                         f"(still above {hi / (2 * np.pi):.3g} Hz)")
    if lo == hi:
        lo = hi / 2
        while g(lo)[0] < 0:
            lo /= 2
    w = brentq(lambda x: g(x)[0], lo, hi, xtol=1e-300, rtol=FREQUENCY_RTOL, maxiter=500)
    return w, g(w)[1]


def _undamped_mounted(sys: LinearSystem):
    """Undamped modes with each mount at Re K* of the mode's own frequency (module docstring): the
    k-th is the frequency at which the k-th lowest eigenfrequency of (Re K*(w), M) equals w (the
    eigenfrequencies in ascending order are continuous in w: no mode tracking to jump)."""
    from scipy.linalg import eigh

    f0, _ = _undamped(sys)                            # the static stiffness: the bracket's start
    freqs, shapes = np.empty(sys.n), np.empty((sys.n, sys.n))
    for k in range(sys.n):
        def g(w, k=k):
            Kw, _ = sys.stiffness_at(w)
            w2, phi = eigh(Kw, sys.M)
            return float(np.sqrt(max(w2[k], 0.0))) - w, phi[:, k]

        w, phi = _crossing(g, max(2 * np.pi * f0[k], 1e-6), f"undamped mode {k + 1}")
        freqs[k], shapes[k] = w / (2 * np.pi), normalise_shape(phi)
    order = np.argsort(freqs, kind="stable")
    return freqs[order], shapes[order]


def _root_values(lam, tol):
    """(wn, zeta, fd) of a complex root (Im > tol)."""
    wn = abs(lam)
    return wn, -lam.real / wn, lam.imag / (2 * np.pi)


def _damped_state_form(sys: LinearSystem, shapes):
    """Damped structural modes and the mounts' own modes from the exact state form."""
    from scipy.optimize import linear_sum_assignment

    n = sys.n
    lam, vec = np.linalg.eig(sys.state_matrix())
    states = sys.internal_states
    disp_states = [2 * n + i for i, (_, unit) in enumerate(states) if unit == "m"]
    disp, inner = vec[:n], vec[disp_states]
    tol = 1e-9 * np.abs(lam).max()
    cand = np.flatnonzero((lam.imag > tol) | (np.abs(lam.imag) <= tol))
    q2 = np.sum(np.abs(disp[:, cand]) ** 2, 0)
    share = q2 / (q2 + np.sum(np.abs(inner[:, cand]) ** 2, 0))     # of the structure, against the mounts' states
    macs = mac(shapes.T, disp[:, cand])
    rows, cols = linear_sum_assignment(-(macs * share))
    out_lam = np.empty(n, complex)
    zeta, fd, quality = np.empty(n), np.empty(n), np.empty(n)
    used = set()
    for r, c in zip(rows, cols):
        k = cand[c]
        used.add(k)
        out_lam[r], quality[r] = lam[k], macs[r, c]
        if abs(lam[k].imag) > tol:
            _, zeta[r], fd[r] = _root_values(lam[k], tol)
        else:  # overdamped: the real root of the same mode that best matches completes the pair
            reals = [j for j in cand if abs(lam[j].imag) <= tol and j != k and j not in used]
            partner = max(reals, key=lambda j: mac(shapes[r][:, None], disp[:, [j]])[0, 0] * share[list(cand).index(j)])
            used.add(partner)
            l1, l2 = lam[k].real, lam[partner].real
            wn = np.sqrt(l1 * l2)
            zeta[r], fd[r] = -(l1 + l2) / (2 * wn), 0.0
    owners = []
    at = 0
    for m in sys.mounts:
        size = sum(1 for u in m.state_form.units if u == "m")
        owners += [m] * size
        at += size
    modes = []
    for k in sorted((j for j in cand if j not in used), key=lambda j: abs(lam[j])):
        m = owners[int(np.argmax(np.abs(inner[:, k])))]
        if abs(lam[k].imag) > tol:
            _, z, f = _root_values(lam[k], tol)
            kind = "fluid column" if m.model == "hydraulic" else "internal resonance"
        else:
            z, f = 1.0, 0.0
            kind = "fluid column (overdamped)" if m.model == "hydraulic" else "branch relaxation"
        modes.append(MountMode(complex(lam[k]), float(f), float(z), float(-1 / lam[k].real), m.name,
                               f"{m.name} {m.model} mount: {kind}"))
    return out_lam, fd, zeta, quality, tuple(modes)


def _damped_equivalent(sys: LinearSystem, shapes, f_u):
    """Damped modes of mounts without a state form: each that of the system with every mount
    axis at K* of the mode's undamped frequency (module docstring)."""
    n = sys.n
    out_lam = np.empty(n, complex)
    zeta, fd, quality = np.empty(n), np.empty(n), np.empty(n)
    for r in range(n):
        Kw, Cw = sys.stiffness_at(2 * np.pi * f_u[r])
        eq = LinearSystem(sys.M, Cw, Kw, sys.Khat, sys.Chat, sys.dofs, sys.wheelbase, sys.dof_units,
                          sys.dof_descriptions, sys.name)
        lam, f, z, q = _damped(eq, shapes)
        out_lam[r], fd[r], zeta[r], quality[r] = lam[r], f[r], z[r], q[r]
    return out_lam, fd, zeta, quality
