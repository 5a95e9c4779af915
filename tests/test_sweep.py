"""Parameter sweeps: the batched grid equals one PSD per parameter set."""
import numpy as np
import pytest

import isoride
from conftest import ISORIDE, run
from isoride.core.errors import InputError
from isoride.studies.sweep import parse_vary, parse_varied, sweep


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
    ("iso1_ky=-1:2:3", r"iso1_ky \(isolators\[0\]\.stiffness\[1\]\) = -1 N/m: must be positive"),
    ("c_f=-5:2:3", "must not be negative"),
    ("c_f=a:2:3", "'a' is not a number"),
    ("p=0:1:3", r"p \(sprung\.wheelbase\) = 0 m: must be positive"),
    ("c_f=nan:1:3", r"c_f \(front_suspension\.damping\) = nan N\*s/m: must be finite"),
    ("k_f=1:inf:3", "must be finite"),
    ("m_f=1e-12:1:2", r"m_f .* = 1e-12 kg: is not a plausible mass"),
    ("alpha_sa=0:5:2", r"alpha_sa \(swingarm\.angle\) = 5 rad: is not a plausible angle"),
    ("c_f=1:2:100000000", "N must be from 1 to 1000000"),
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


@pytest.mark.parametrize("specs,message", [
    (["b=2x:3x:3"], r"sweep: set 0 \(b = 1\.4\): b \(sprung\.rear_contact_to_cg\) = 1\.4 m: must lie strictly "
                    r"between 0 and the wheelbase p = 1\.4 m; 2 more sets are invalid"),
    (["p=0.5:1.4:4", "b=0.7:0.7:1"], r"sweep: set 0 \(p = 0\.5, b = 0\.7\): b .* must lie strictly between 0 and "
                                     r"the wheelbase p = 0\.5 m$"),
])
def test_sets_that_break_a_rule_between_parameters(model, specs, message):
    with pytest.raises(InputError, match=message):
        sweep(model, parse_varied(model, specs), np.geomspace(1, 10, 5), 20.0)


def test_a_parameter_varied_twice_is_an_error(model):
    with pytest.raises(InputError, match=r"--vary 'c_r=3:4:2': c_r is varied twice"):
        parse_varied(model, ["c_r=1:2:3", "iso1_ky=1x:2x:2", "c_r=3:4:2"])
    varied = parse_varied(model, ["c_r=400:900:2", "iso1_ky=1x:2x:2"])
    assert list(varied) == ["c_r", "iso1_ky"] and list(varied["c_r"]) == [400.0, 900.0]


def test_wheelbase_sweep_within_the_rules_matches_single_calls(model):
    """p varied where 0 < b < p holds everywhere: the batched sweep equals one model per value."""
    f = np.geomspace(0.5, 50.0, 60)
    r = sweep(model, parse_varied(model, ["p=1.0:1.6:3"]), f, 20.0, "A")
    for k, (p,) in enumerate(r.values):
        single = model.with_values(p=p).psd(f, 20.0, "A")
        np.testing.assert_allclose(r.rms[k], single.rms, rtol=1e-9)
