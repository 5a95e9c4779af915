"""What the mount model changes on kaul2019 with its engine (docs/mounts.md): the worst engine-order
force on the frame and the seat a_v, with (a) the Kelvin-Voigt isolators as shipped, (b) a rubber
mount of the same static stiffness on every axis, (c) that rubber fore-aft and a hydraulic mount
tuned to the powertrain bounce mode vertically.

    .venv/bin/python bench/mounts_compare.py          # prints the Markdown tables of docs/mounts.md
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import isoride  # noqa: E402
from isoride.analysis.mounts import axis_model  # noqa: E402
from isoride.core.mounts import axis_mounts  # noqa: E402

SPEED, ROAD = 20.0, "B"              # the seat's road: ISO 8608 class B at 20 m/s
RPM_POINTS = 201                      # idle to redline, as the report's engine section

# (b) rubber: fractional Kelvin-Voigt K* = k (1 + (i w tau)^alpha) on the axis' static k
RUBBER = 'mount = { model = "fractional", tau = "0.34 ms", alpha = 0.3 }'

# (c) hydraulic, vertical axes: piston area A_p = 20 cm^2; upper chamber A_p^2 / C1 = 250 N/mm
# (the mount's stiffening once the track's fluid stops moving), lower bellows ten times as
# compliant (C2 = 10 C1); track resonance f_t = sqrt((1/C1 + 1/C2) / I_i) / 2 pi at the
# powertrain bounce mode (I_i = rho L / a: 1100 kg/m^3 glycol in a track of 4 mm bore and about
# 110 mm length); track damping ratio R_i / (2 sqrt(I_i (1/C1 + 1/C2))) = 0.3; rubber path
# damping c_r = 100 N*s/m.
A_P = 20e-4
C1 = A_P**2 / 250e3
C2 = 10 * C1
ZETA_TRACK = 0.3
C_R = 100.0


def bounce_hz(model) -> float:
    """The powertrain bounce mode's undamped frequency, Hz (Model.decoupling)."""
    (mode,) = [p for p in model.decoupling().to_dict()["powertrain"] if p["motion"] == "bounce"]
    return float(mode["frequency_hz"])


def hydraulic_line(f_t: float) -> tuple:
    """The ``mount_y`` line of a hydraulic mount whose track resonates at ``f_t`` Hz, and (I_i, R_i)."""
    stiff = 1 / C1 + 1 / C2
    I_i = stiff / (2 * np.pi * f_t) ** 2
    R_i = 2 * ZETA_TRACK * np.sqrt(I_i * stiff)
    line = (f'mount_y = {{ model = "hydraulic", c_r = "{C_R:g} N*s/m", A_p = "{A_P:.6g} m^2", C1 = "{C1:.6g} m^5/N", '
            f'C2 = "{C2:.6g} m^5/N", I_i = "{I_i:.6g} kg/m^4", R_i = "{R_i:.6g} N*s/m^5" }}')
    return line, I_i, R_i


def with_lines(folder: Path, name: str, *lines) -> isoride.Model:
    """kaul2019 with ``lines`` added to each [[isolators]] table."""
    text = (ROOT / "models" / "kaul2019.toml").read_text()
    path = folder / f"{name}.toml"
    path.write_text(text.replace('angle = "0 deg"\n', 'angle = "0 deg"\n' + "".join(f"{x}\n" for x in lines)))
    return isoride.load(path)


def worst(resp, k):
    """(worst frame force N, at rpm) of order index k."""
    F = resp.frame_force[:, k]
    j = int(np.argmax(F))
    return float(F[j]), float(resp.rpm[j])


def main() -> int:
    base = isoride.load("kaul2019")
    spec = base.engine
    rpm = np.linspace(spec.idle_rpm, spec.redline_rpm, RPM_POINTS)
    f_b = bounce_hz(base)
    line, I_i, R_i = hydraulic_line(f_b)
    with tempfile.TemporaryDirectory() as tmp:
        models = {"(a) Kelvin–Voigt, as shipped": base,
                  "(b) rubber, every axis": with_lines(Path(tmp), "rubber", RUBBER),
                  "(c) rubber fore-aft, hydraulic vertical": with_lines(Path(tmp), "hydraulic", RUBBER, line)}
        resp = {name: m.engine_response(rpm) for name, m in models.items()}
        a_v = {name: m.comfort(SPEED, ROAD).total for name, m in models.items()}
        hyd = models["(c) rubber fore-aft, hydraulic vertical"]
        mount = axis_model(axis_mounts(hyd.config)[1], hyd.config.values["iso1_ky"])   # the front y axis
    orders = resp["(a) Kelvin–Voigt, as shipped"].orders
    print(f"kaul2019, {spec.layout} engine, {spec.idle_rpm:g}–{spec.redline_rpm:g} rpm ({RPM_POINTS} speeds); "
          f"seat a_v on ISO 8608 class {ROAD} at {SPEED:g} m/s (0.5–80 Hz, 1000 points).")
    print(f"Powertrain bounce mode {f_b:.2f} Hz; hydraulic: A_p = {A_P * 1e4:g} cm², C1 = {C1:.4g} m⁵/N, "
          f"C2 = {C2:.4g} m⁵/N, I_i = {I_i:.4g} kg/m⁴, R_i = {R_i:.4g} N·s/m⁵, c_r = {C_R:g} N·s/m.")
    f = np.geomspace(1, 400, 4000)
    d = np.degrees(np.angle(mount.K(f)))
    print(f"Its front vertical axis: static {mount.static / 1e3:.1f} N/mm; loss angle peak {d.max():.1f}° at "
          f"{f[np.argmax(d)]:.1f} Hz; |K*| {abs(mount.K(f_b)) / 1e3:.0f} N/mm at the bounce mode, "
          f"{abs(mount.K(spec.idle_rpm / 60)) / 1e3:.0f} N/mm at idle's first order ({spec.idle_rpm / 60:.1f} Hz), "
          f"{abs(mount.K(175.0)) / 1e3:.0f} N/mm at 175 Hz.")
    above = f >= f_b
    ratio = abs(mount.K(f[above])) / mount.static
    print(f"From the bounce mode up to 400 Hz |K*| is {ratio.min():.2f} to {ratio.max():.2f} times static (the most "
          f"at {f[above][np.argmax(ratio)]:.1f} Hz, the least at {f[above][np.argmin(ratio)]:.0f} Hz).\n")
    head = "| mount | " + " | ".join(f"order {k:g}: worst frame force" for k in orders) + " | seat a_v |"
    print(head)
    print("|---" * (len(orders) + 2) + "|")
    kv = resp["(a) Kelvin–Voigt, as shipped"]
    for name, r in resp.items():
        cells = []
        for k in range(len(orders)):
            F, at = worst(r, k)
            cells.append(f"{F:.1f} N at {at:.0f} rpm")
        print(f"| {name} | " + " | ".join(cells) + f" | {a_v[name]:.3f} m/s² |")
    print("\nKelvin–Voigt force / this model's, per order: worst against worst, and the range over the speeds")
    print("\n| mount | " + " | ".join(f"order {k:g}: worst / worst | at each speed" for k in orders) + " |")
    print("|---" * (2 * len(orders) + 1) + "|")
    for name, r in list(resp.items())[1:]:
        cells = []
        for k in range(len(orders)):
            ratio = kv.frame_force[:, k] / r.frame_force[:, k]
            cells += [f"{worst(kv, k)[0] / worst(r, k)[0]:.2f}", f"{ratio.min():.2f} to {ratio.max():.2f}"]
        print(f"| {name} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
