"""The isolated model beside its rigid-mount twin, as the paper's Section 3 does."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kernels.system import check_frequencies, default_grid
from .comfort import comfort
from .psd import psd

__all__ = ["Comparison", "compare"]


@dataclass(frozen=True)
class Comparison:
    isolated: dict
    rigid: dict
    common_dofs: tuple
    speed: float
    road: str

    def to_dict(self) -> dict:
        return {"speed": self.speed, "road": self.road, "common_dofs": list(self.common_dofs),
                "isolated": self.isolated, "rigid": self.rigid}

    def table(self) -> str:
        iso, rig = self.isolated, self.rigid
        lines = [f"Natural modes (isolated: {len(iso['undamped_hz'])}, rigid mount: {len(rig['undamped_hz'])})",
                 f"{'':>4} {'isolated Hz':>12} {'zeta':>6}  {'rigid Hz':>9} {'zeta':>6}"]
        for i in range(max(len(iso["undamped_hz"]), len(rig["undamped_hz"]))):
            a = (f"{iso['undamped_hz'][i]:12.3f} {iso['damping_ratio'][i]:6.3f}"
                 if i < len(iso["undamped_hz"]) else " " * 19)
            b = (f"{rig['undamped_hz'][i]:9.3f} {rig['damping_ratio'][i]:6.3f}"
                 if i < len(rig["undamped_hz"]) else "")
            lines.append(f"{i + 1:>4} {a}  {b}")
        lines += ["", f"Acceleration PSD at {self.speed:g} m/s on {self.road}",
                  f"{'DOF':>6} {'rms iso':>10} {'rms rigid':>10} {'peak iso Hz':>12} {'peak rigid Hz':>14}"]
        for d in self.common_dofs:
            lines.append(f"{d:>6} {iso['rms'][d]:10.4g} {rig['rms'][d]:10.4g} "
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
            "description": list(m.description),
            "rms": dict(zip(model.dofs, p.rms)), "peak_hz": dict(zip(model.dofs, p.peak_hz())),
            "comfort": c.to_dict()}


def compare(model, speed=20.0, road="A", f_hz=None) -> Comparison:
    """Modes, PSD rms and peaks per DOF, and comfort: isolated versus rigid mount."""
    f = default_grid() if f_hz is None else check_frequencies(f_hz)
    rigid = model.rigid()
    iso, rig = _summary(model, f, speed, road), _summary(rigid, f, speed, road)
    common = tuple(d for d in model.dofs if d in rigid.dofs)
    return Comparison(iso, rig, common, float(speed), iso["comfort"]["road"])
