import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
GENERATED = ROOT / "generated"
sys.path.insert(0, str(Path(__file__).resolve().parent))


def random_values(topology, rng):
    """A plausible random parameter set (SI) for a topology: positive where it must be."""
    v = {}
    for par in topology.parameters:
        n = par.name
        if par.unit in ("kg", "kg*m^2"):
            v[n] = rng.uniform(0.5, 2.0) * {"m": 200, "I": 38, "m_f": 15, "m_r": 18, "m_p": 125, "I_p": 8}[n]
        elif par.unit == "N/m":
            v[n] = 10 ** rng.uniform(4, 6) if n != "k_sa" else 10 ** rng.uniform(7, 8.5)
        elif par.unit == "N*s/m":
            v[n] = 10 ** rng.uniform(1, 3.5)
        elif par.unit == "rad":
            v[n] = rng.uniform(-0.6, 0.6)
        else:  # lengths
            v[n] = rng.uniform(-0.4, 0.4)
    v["p"] = rng.uniform(1.2, 1.6)
    v["b"] = rng.uniform(0.3, 0.7) * v["p"]
    return v


@pytest.fixture
def rng():
    return np.random.default_rng(20190601)


def c_compiler():
    return shutil.which("cc") or shutil.which("gcc")


@pytest.fixture
def cc():
    compiler = c_compiler()
    if compiler is None:
        pytest.skip("no C compiler on PATH: the C kernel tests cannot run here")
    return compiler


ISORIDE = [sys.executable, "-m", "isoride"]


def run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, **kw)
