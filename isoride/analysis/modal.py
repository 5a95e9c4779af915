"""Natural modes: undamped (from K and M) and damped (from the state matrix of Eq. 10).

Each damped mode is paired with an undamped one by the modal assurance criterion (MAC) of
their displacement shapes, with a one-to-one assignment: heavily damped modes reorder, so
sort order would pair them wrongly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kernels.system import LinearSystem, as_system

__all__ = ["ModalResult", "modal", "mac", "describe_mode"]


def mac(a, b) -> np.ndarray:
    """MAC matrix between the columns of ``a`` and ``b`` (complex allowed), in [0, 1]."""
    a, b = np.asarray(a), np.asarray(b)
    num = np.abs(a.conj().T @ b) ** 2
    return num / np.outer(np.sum(np.abs(a) ** 2, 0), np.sum(np.abs(b) ** 2, 0))


def normalise_shape(phi) -> np.ndarray:
    """Largest magnitude 1, and that component positive (as in the paper's Fig. 2)."""
    k = np.argmax(np.abs(phi))
    return phi / phi[k]


def describe_mode(shape, descriptions, strong=0.5, weak=0.15) -> str:
    """"A coupled with B, with some C": DOFs named by their share of the shape."""
    order = np.argsort(-np.abs(shape))
    main = descriptions[order[0]]
    coupled = [descriptions[i] for i in order[1:] if abs(shape[i]) >= strong]
    some = [descriptions[i] for i in order[1:] if weak <= abs(shape[i]) < strong]
    text = main
    if coupled:
        text += " coupled with " + ", ".join(coupled)
    if some:
        text += (", " if coupled else " ") + "with some " + ", ".join(some)
    return text


@dataclass(frozen=True)
class ModalResult:
    """Modes in ascending undamped frequency; damped values in the same order."""

    dofs: tuple
    undamped_hz: np.ndarray
    damped_hz: np.ndarray        # 0 for an overdamped mode
    damping_ratio: np.ndarray
    mode_shapes: np.ndarray      # (n_modes, n_dofs), largest magnitude +1
    description: tuple
    pairing_mac: np.ndarray      # MAC of each damped mode with its undamped partner
    eigenvalues: np.ndarray      # damped eigenvalue (rad/s) of each mode, Im >= 0

    def to_dict(self) -> dict:
        return {"dofs": list(self.dofs), "undamped_hz": self.undamped_hz, "damped_hz": self.damped_hz,
                "damping_ratio": self.damping_ratio, "mode_shapes": self.mode_shapes,
                "description": list(self.description), "pairing_mac": self.pairing_mac}

    def csv_rows(self):
        header = ["mode", "undamped_hz", "damped_hz", "damping_ratio", *[f"shape_{d}" for d in self.dofs], "description"]
        rows = [[k + 1, fu, fd, z, *shape, desc] for k, (fu, fd, z, shape, desc) in
                enumerate(zip(self.undamped_hz, self.damped_hz, self.damping_ratio, self.mode_shapes, self.description))]
        return header, rows

    def table(self) -> str:
        rows = [f"{'mode':>4} {'undamped Hz':>12} {'damped Hz':>10} {'zeta':>7}  description"]
        for i, (fu, fd, z, d) in enumerate(zip(self.undamped_hz, self.damped_hz, self.damping_ratio, self.description)):
            rows.append(f"{i + 1:>4} {fu:>12.3f} {fd:>10.3f} {z:>7.3f}  {d}")
        return "\n".join(rows)

    def plot(self, ax=None):
        from ..present.plots import plot_modes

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


def modal(model_or_system, params=None) -> ModalResult:
    """Undamped and damped natural modes of a model (or a :class:`LinearSystem`)."""
    sys = as_system(model_or_system, params)
    f_u, shapes = _undamped(sys)
    lam, f_d, zeta, quality = _damped(sys, shapes)
    descriptions = tuple(describe_mode(s, sys.dof_descriptions) for s in shapes)
    return ModalResult(sys.dofs, f_u, f_d, zeta, shapes, descriptions, quality, lam)
