"""Parameter sweeps: the batched grid equals one PSD per parameter set."""
import numpy as np
import pytest

import isoride
from conftest import ISORIDE, run
from isoride.core.errors import InputError
from isoride.studies.sweep import parse_vary, sweep


@pytest.fixture(scope="module")
def model():
    return isoride.load("kaul2019")


def test_sweep_matches_single_psd_calls(model):
    f = np.geomspace(0.5, 50.0, 200)
    varied = dict([parse_vary(model, "iso1_ky=0.5x:2x:3"), parse_vary(model, "c_r=400:900:2")])
    r = sweep(model, varied, f, 20.0, "A")
    assert r.values.shape == (6, 2) and r.rms.shape == (6, 8)
    for k, (ky, cr) in enumerate(r.values):
        single = model.with_values(iso1_ky=ky, c_r=cr).psd(f, 20.0, "A")
        np.testing.assert_allclose(r.rms[k], single.rms, rtol=1e-9)
    base = model.config.values["iso1_ky"]
    assert sorted(set(r.values[:, 0])) == pytest.approx([0.5 * base, 1.25 * base, 2 * base])


@pytest.mark.parametrize("spec,message", [
    ("iso1_ky=1:2", "expected NAME=LO:HI:N"),
    ("nope=1:2:3", "unknown parameter 'nope'"),
    ("iso1_ky=-1:2:3", "must stay positive"),
    ("c_f=-5:2:3", "must not be negative"),
    ("c_f=a:2:3", "'a' is not a number"),
])
def test_bad_vary(model, spec, message):
    with pytest.raises(InputError, match=message):
        parse_vary(model, spec)


def test_cli_sweep_csv(tmp_path):
    out = tmp_path / "sweep.csv"
    r = run([*ISORIDE, "sweep", "kaul2019", "--vary", "iso2_ky=0.5x:1.5x:5", "--points", "50", "--csv", str(out)])
    assert r.returncode == 0, r.stderr
    lines = out.read_text().splitlines()
    assert lines[0].startswith("iso2_ky,rms_y,rms_theta") and len(lines) == 6
    assert "lowest rms theta" in r.stdout


def test_sweep_comfort_matches_single_comfort(model):
    from isoride.analysis.comfort import comfort

    varied = dict([parse_vary(model, "c_r=400:1200:3")])
    r = sweep(model, varied, np.geomspace(0.5, 50.0, 50), 20.0, "A", comfort=True)
    for k, (cr,) in enumerate(r.values):
        single = comfort(model.with_values(c_r=cr), 20.0, "A")
        assert r.comfort[k] == pytest.approx(single.total, rel=1e-9)
