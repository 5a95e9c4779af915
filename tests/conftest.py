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
    """A plausible random parameter set (SI) for a topology, drawn within each parameter's
    design bounds from the spec: log-uniform for positive kinds, uniform otherwise."""
    v = {}
    for par in topology.parameters:
        lo, hi = par.bounds
        v[par.name] = float(np.exp(rng.uniform(np.log(lo), np.log(hi))) if par.log else rng.uniform(lo, hi))
    return v


@pytest.fixture
def rng():
    return np.random.default_rng(20190601)


def slow_beyond(values, keep, ids=None):
    """``values`` as parametrize entries, every one but those in ``keep`` (values, or ids where
    ``ids`` are given) marked slow: the default suite (``make test``) runs one representative
    case, ``make test-all`` every case."""
    ids = list(ids) if ids is not None else [None] * len(values)
    return [pytest.param(v, id=i, marks=() if (i if i is not None else v) in keep else pytest.mark.slow)
            for v, i in zip(values, ids)]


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


def cli(capsys, *argv):
    """Run the CLI in this process: (status, stdout, stderr)."""
    from isoride.cli.main import main

    try:
        rc = main(list(argv))
    except SystemExit as exc:       # argparse's usage errors
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def dof_vector(dofs, **entries):
    """A vector over ``dofs`` with the named entries set (``dof_vector(dofs, y=1.0, theta=0.1)``)."""
    v = np.zeros(len(dofs))
    for name, value in entries.items():
        v[dofs.index(name)] = value
    return v
