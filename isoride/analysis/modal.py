"""Natural modes: undamped (from K and M) and damped (from the state matrix of Eq. 10).

Each damped mode is paired with an undamped one by the modal assurance criterion (MAC) of
their displacement shapes, with a one-to-one assignment: heavily damped modes reorder, so
sort order would pair them wrongly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kernels.options import check_route
from ..kernels.system import LinearSystem
from ..kernels.threads import resolve_threads
from .common import batch_params, systems_at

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

    def to_dict(self) -> dict:
        return {"dofs": list(self.dofs), "undamped_hz": self.undamped_hz, "damped_hz": self.damped_hz,
                "damping_ratio": self.damping_ratio, "mode_shapes": self.mode_shapes,
                "description": list(self.description), "pairing_mac": self.pairing_mac,
                "energy_distribution": self.energy_distribution,
                "units": {"undamped_hz": "Hz", "damped_hz": "Hz", "damping_ratio": "1",
                          "mode_shapes": list(self.dof_units), "pairing_mac": "1", "energy_distribution": "1"}}

    def csv_rows(self):
        from ..core.units import column

        header = ["mode", column("undamped", "Hz"), column("damped", "Hz"), column("damping_ratio", "1"),
                  *[column(f"shape_{d}", u) for d, u in zip(self.dofs, self.dof_units)],
                  *[column(f"energy_{d}", "1") for d in self.dofs], "description"]
        rows = [[k + 1, fu, fd, z, *shape, *energy, desc] for k, (fu, fd, z, shape, energy, desc) in
                enumerate(zip(self.undamped_hz, self.damped_hz, self.damping_ratio, self.mode_shapes,
                              self.energy_distribution, self.description))]
        return header, rows

    def table(self) -> str:
        rows = [f"{'mode':>4} {'undamped Hz':>12} {'damped Hz':>10} {'zeta':>7}  description"]
        for i, (fu, fd, z, d) in enumerate(zip(self.undamped_hz, self.damped_hz, self.damping_ratio, self.description)):
            rows.append(f"{i + 1:>4} {fu:>12.3f} {fd:>10.3f} {z:>7.3f}  {d}")
        return "\n".join(rows)

    def plot(self, ax=None):
        """Mode shapes: as bars, one Axes per mode (new, or ``ax`` holding one per mode), or as
        lines on one given Axes. Returns the figure."""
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
                       stack("eigenvalues"), stack("energy_distribution"), parts[0].dof_units)


def _modal_one(sys: LinearSystem) -> ModalResult:
    f_u, shapes = _undamped(sys)
    lam, f_d, zeta, quality = _damped(sys, shapes)
    descriptions = tuple(describe_mode(s, sys.dof_descriptions) for s in shapes)
    Mphi = shapes @ sys.M                         # rows: (M phi_k)^T, M symmetric
    energy = shapes * Mphi / np.sum(shapes * Mphi, axis=1, keepdims=True)
    return ModalResult(sys.dofs, f_u, f_d, zeta, shapes, descriptions, quality, lam, energy, tuple(sys.dof_units))
