"""Does the mount model change the optimiser's layout? (docs/mounts.md, "The optimiser's choice").

Runs models/studies/kaul2019-isolators.toml (NSGA-II, its seed) on kaul2019 as shipped
(Kelvin-Voigt isolators) and on kaul2019 with a rubber mount on every axis (fractional, the
static stiffness kept: tau = 0.34 ms, alpha = 0.3), then evaluates each run's best-frame-force,
best-seat-av and best-balanced layouts with the rubber mounts: the Kelvin-Voigt run's layouts
built with real mounts against the layouts chosen knowing them.

    .venv/bin/python bench/mounts_layout.py [--out build/bench/mounts_layout]
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")    # before NumPy is imported

import argparse  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import isoride  # noqa: E402
from isoride.studies.study import load_study  # noqa: E402

RUBBER = 'mount = { model = "fractional", tau = "0.34 ms", alpha = 0.3 }'
BEST = ("best-frame-force", "best-seat-av", "best-balanced")


def with_rubber(text: str) -> str:
    """A config's text with the rubber mount on both axes of every isolator."""
    return text.replace('angle = "0 deg"', f'angle = "0 deg"\n{RUBBER}')


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("build/bench/mounts_layout"))
    args = ap.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    rubber = out / "kaul2019-rubber.toml"
    rubber.write_text(with_rubber((ROOT / "models" / "kaul2019.toml").read_text()))
    isoride_cli = [sys.executable, "-m", "isoride"]
    for name, config in (("kelvin-voigt", "kaul2019"), ("rubber", str(rubber))):
        subprocess.run([*isoride_cli, "optimize", config, "--study", "kaul2019-isolators", "--out", str(out / name),
                        "--workers", "1"], check=True)
    print("each best layout, evaluated with the rubber mounts (the study's objectives):")
    print(f"{'layout':<18} {'chosen with':<14} {'frame force N':>14} {'seat a_v m/s²':>15}")
    for best in BEST:
        for name in ("kelvin-voigt", "rubber"):
            path = out / name / f"{best}.toml"
            if name == "kelvin-voigt":
                built = out / name / f"{best}-rubber.toml"
                built.write_text(with_rubber(path.read_text()))
                path = built
            model = isoride.load(path)
            study = load_study("kaul2019-isolators", model)
            ev = study.evaluate(study.start()[None])
            print(f"{best:<18} {name:<14} {ev.objectives[0, 0]:>14.3f} {ev.objectives[0, 1]:>15.4f}")


if __name__ == "__main__":
    main()
