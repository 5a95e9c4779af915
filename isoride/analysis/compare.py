"""The isolated model beside its rigid-mount twin, as the paper's Section 3 does.

Each rigid-mount mode is paired with the isolated mode of the most similar shape (MAC over the
DOFs both have, one-to-one assignment), never by sort order: isolation inserts powertrain
modes between the rigid-mount ones, so the n-th mode of one is rarely the n-th of the other.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kernels.system import check_frequencies, default_grid
from .comfort import comfort
from .modal import mac
from .psd import psd

__all__ = ["Comparison", "compare", "pair_modes"]


def pair_modes(iso_shapes, iso_dofs, rigid_shapes, rigid_dofs):
    """[(rigid mode, isolated mode, MAC)] pairing every rigid-mount mode with one isolated mode.

    Parameters
    ----------
    iso_shapes, rigid_shapes : array_like, shape (n_modes, n_dofs)
        Mode shapes (m, rad) over ``iso_dofs`` and ``rigid_dofs``.

    Returns
    -------
    list of (int, int, float)
        In rigid-mode order; MAC over the DOFs common to both, one-to-one (the assignment
        maximises the sum of MACs).
    """
    from scipy.optimize import linear_sum_assignment

    common = [d for d in rigid_dofs if d in iso_dofs]
    a = np.asarray(iso_shapes)[:, [list(iso_dofs).index(d) for d in common]]
    b = np.asarray(rigid_shapes)[:, [list(rigid_dofs).index(d) for d in common]]
    score = mac(b.T, a.T)                                   # (rigid, isolated)
    rows, cols = linear_sum_assignment(-score)
    return [(int(r), int(c), float(score[r, c])) for r, c in sorted(zip(rows, cols))]


@dataclass(frozen=True)
class Comparison:
    isolated: dict
    rigid: dict
    common_dofs: tuple
    speed: float
    road: str
    pairs: tuple = ()        # (rigid mode, isolated mode, MAC), see :func:`pair_modes`
    band_hz: tuple = ()      # (low, high) of the grid the rms integrate over, Hz

    def to_dict(self) -> dict:
        def side(s):
            """One model's summary with the units of its values (comfort carries its own)."""
            acc = dict(zip(s["dofs"], s["acc_units"]))
            units = {"undamped_hz": "Hz", "damped_hz": "Hz", "damping_ratio": "1",
                     "mode_shapes": list(s["dof_units"]), "rms": {d: acc[d] for d in s["rms"]}, "peak_hz": "Hz"}
            return {**s, "units": units}

        return {"speed": self.speed, "road": self.road, "common_dofs": list(self.common_dofs),
                "band_hz": list(self.band_hz),
                "pairs": [{"rigid_mode": r + 1, "isolated_mode": i + 1, "mac": m} for r, i, m in self.pairs],
                "isolated": side(self.isolated), "rigid": side(self.rigid),
                "units": {"speed": "m/s", "band_hz": "Hz", "pairs": {"mac": "1"}}}

    def unpaired(self) -> list:
        """Isolated modes (indices from 0) with no rigid-mount partner: the powertrain's own."""
        taken = {i for _, i, _ in self.pairs}
        return [i for i in range(len(self.isolated["undamped_hz"])) if i not in taken]

    def table(self) -> str:
        iso, rig = self.isolated, self.rigid
        lines = [f"Natural modes (isolated: {len(iso['undamped_hz'])}, rigid mount: {len(rig['undamped_hz'])}), "
                 "paired by mode shape (MAC over the common DOFs)",
                 f"{'rigid':>5} {'Hz':>9} {'zeta':>6}  {'isolated':>8} {'Hz':>9} {'zeta':>6} {'MAC':>5}  rigid-mount shape"]
        for r, i, m in self.pairs:
            lines.append(f"{r + 1:>5} {rig['undamped_hz'][r]:9.3f} {rig['damping_ratio'][r]:6.3f}  {i + 1:>8} "
                         f"{iso['undamped_hz'][i]:9.3f} {iso['damping_ratio'][i]:6.3f} {m:5.2f}  {rig['description'][r]}")
        for i in self.unpaired():
            lines.append(f"{'-':>5} {'':>9} {'':>6}  {i + 1:>8} {iso['undamped_hz'][i]:9.3f} "
                         f"{iso['damping_ratio'][i]:6.3f} {'':>5}  (isolated only) {iso['description'][i]}")
        band = f", {self.band_hz[0]:g}-{self.band_hz[1]:g} Hz" if self.band_hz else ""
        w = max([6, *map(len, self.common_dofs)])
        lines += ["", f"Acceleration PSD at {self.speed:g} m/s on {self.road}{band}",
                  f"{'DOF':>{w}} {'rms iso':>10} {'rms rigid':>10} {'unit':>8} {'peak iso Hz':>12} {'peak rigid Hz':>14}"]
        units = dict(zip(iso["dofs"], iso.get("acc_units", ())))
        for d in self.common_dofs:
            lines.append(f"{d:>{w}} {iso['rms'][d]:10.4g} {rig['rms'][d]:10.4g} {units.get(d, ''):>8} "
                         f"{iso['peak_hz'][d]:12.2f} {rig['peak_hz'][d]:14.2f}")
        lines += ["", "Comfort at the seat (ISO 2631-1): a_v isolated "
                  f"{iso['comfort']['total']:.3f} m/s² ({', '.join(iso['comfort']['bands'])}), rigid "
                  f"{rig['comfort']['total']:.3f} m/s² ({', '.join(rig['comfort']['bands'])})"]
        return "\n".join(lines)


def _summary(model, f, speed, road):
    m = model.modal()
    p = psd(model, f, speed, road)
    c = comfort(model, speed, road, f_hz=f)
    return {"model": model.name, "dofs": list(model.dofs), "undamped_hz": m.undamped_hz,
            "damped_hz": m.damped_hz, "damping_ratio": m.damping_ratio,
            "description": list(m.description), "mode_shapes": m.mode_shapes,
            "dof_units": list(model.dof_units), "acc_units": [f"{u}/s²" for u in model.dof_units],
            "rms": dict(zip(model.dofs, p.rms)), "peak_hz": dict(zip(model.dofs, p.peak_hz())),
            "comfort": c.to_dict()}


def compare(model, speed=20.0, road="A", f_hz=None) -> Comparison:
    """Modes, PSD rms and peaks per DOF, and comfort: isolated versus rigid mount."""
    f = default_grid() if f_hz is None else check_frequencies(f_hz)
    rigid = model.rigid()
    iso, rig = _summary(model, f, speed, road), _summary(rigid, f, speed, road)
    common = tuple(d for d in model.dofs if d in rigid.dofs)
    pairs = pair_modes(iso["mode_shapes"], model.dofs, rig["mode_shapes"], rigid.dofs)
    return Comparison(iso, rig, common, float(speed), iso["comfort"]["road"], tuple(pairs),
                      (float(f[0]), float(f[-1])))
