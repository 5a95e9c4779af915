"""Config files: units, the shipped models, and a clear error for every kind of bad input."""
import math
import re

import numpy as np
import pytest

import isoride
from conftest import ISORIDE, ROOT, run
from isoride.core.config import load_config, shipped_models
from isoride.core.errors import ConfigError

BASE = (ROOT / "models" / "kaul2019.toml").read_text()


def variant(tmp_path, old, new, count=1):
    assert old in BASE, old
    path = tmp_path / "bad.toml"
    path.write_text(BASE.replace(old, new, count))
    return path


def test_units_are_converted_to_si():
    c = load_config("kaul2019")
    assert c.values["k_f"] == 15e3
    assert c.values["iso1_kx"] == pytest.approx(358.5e3)
    assert c.values["iso2_x"] == pytest.approx(-0.320)
    assert c.isolator_names == ("front", "rear")


def test_angles_in_degrees(tmp_path):
    path = tmp_path / "bike.toml"
    path.write_text(BASE.replace('angle = "0 deg"', 'angle = "30 deg"', 1))
    assert load_config(path).values["iso1_angle"] == pytest.approx(math.radians(30))


def test_bare_numbers_are_si(tmp_path):
    path = variant(tmp_path, 'stiffness = "15 kN/m"', "stiffness = 15000.0")
    assert load_config(path).values["k_f"] == 15000.0


@pytest.mark.parametrize("name", shipped_models())
def test_every_shipped_model_loads(name):
    m = isoride.load(name)
    M, C, K, *_ = m.matrices()
    assert np.linalg.eigvalsh(M).min() > 0 and np.linalg.eigvalsh(K).min() > 0


BAD = [
    ('mass = "200 kg"', 'mass = "200 kg"\ncolour = "red"', r"sprung\.colour: unknown key"),
    ('inertia = "38 kg*m^2"           # [paper] I\n', "", r"sprung\.inertia: missing"),
    ('"358.5 N/mm", "258.7 N/mm"', '"358.5 N", "258.7 N/mm"',
     r"isolators\[0\]\.stiffness\[0\]: expected a stiffness .*'358\.5 N'"),
    ('mass = "15 kg"', 'mass = "-15 kg"', r"front_unsprung\.mass: must be positive"),
    ('inertia = "8 kg*m^2"', 'inertia = "0 kg*m^2"', r"powertrain\.inertia: must be positive"),
    ('wheelbase = "1.4 m"', 'wheelbase = "0 m"', r"sprung\.wheelbase: must be positive"),
    ('stiffness = "24 kN/m"', 'stiffness = "-24 kN/m"', r"rear_suspension\.stiffness: must be positive"),
    ('[front_suspension]\nstiffness = "15 kN/m"           # [paper] k_f\ndamping',
     '[front_suspension]\nstiffness = "15 kN/m"\ndamping = "-1 N*s/m"\n#', r"front_suspension\.damping: must not be negative"),
    ('mass = "18 kg"', "mass = nan", r"rear_unsprung\.mass: must be finite"),
    ('stiffness = "180 kN/m"          # [paper] k_pf', "stiffness = inf", r"front_tyre\.stiffness: must be finite"),
    ('rear_contact_to_cg = "0.7 m"', 'rear_contact_to_cg = "1.5 m"', r"sprung\.rear_contact_to_cg: must lie strictly between 0 and the wheelbase"),
    ('name = "rear"', 'name = "front"', r"isolators\[1\]\.name: duplicate isolator name 'front'"),
    ('kinematics = "paper"', 'kinematics = "exact"', r"model\.kinematics: must be one of"),
    ('position = ["-100 mm", "250 mm"]', 'position = ["900 mm", "250 mm"]', r"seat\.position\[0\]: the seat must lie within the wheelbase"),
    ('inertia = "8 kg*m^2"            # [paper] I_p', 'inertia = "8 kg*m^2"\ncg_offset = ["10 mm", "0 mm"]', r"powertrain\.cg_offset: paper kinematics"),
    ('mass = "200 kg"', 'mass = "200 blorps"', r"sprung\.mass: cannot read '200 blorps'"),
    ('mass = "200 kg"', "mass = true", r"sprung\.mass: expected a mass"),
    ('pivot = ["-270 mm", "-30 mm"]', 'pivot = ["-270 mm"]', r"swingarm\.pivot: expected a list of two values"),
    ('[rear_tyre]', '[rear_tyres]', r"rear_tyres: unknown table"),
]


@pytest.mark.parametrize("old,new,message", BAD, ids=[b[2].split(":")[0].replace("\\", "") for b in BAD])
def test_bad_config_is_a_clear_error(tmp_path, old, new, message):
    path = variant(tmp_path, old, new)
    with pytest.raises(ConfigError) as info:
        isoride.load(path)
    text = str(info.value)
    assert text.startswith(str(path)), text
    assert re.search(message, text), text


def test_isolated_powertrain_without_isolators(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BASE.split("[[isolators]]")[0])
    with pytest.raises(ConfigError, match=r"isolators: an isolated powertrain needs at least one"):
        load_config(path)


def test_isolators_on_a_rigid_powertrain(tmp_path):
    path = variant(tmp_path, 'powertrain = "isolated"', 'powertrain = "rigid"')
    with pytest.raises(ConfigError, match=r"isolators: a rigid powertrain has no isolators"):
        load_config(path)


def test_unrestrained_powertrain_is_singular_k(tmp_path):
    # One isolator at the swing-arm pivot: the powertrain can rotate about that point freely.
    one = BASE.split("[[isolators]]")
    text = one[0] + "[[isolators]]" + one[1].replace('position = ["325 mm", "20 mm"]', 'position = ["-270 mm", "-30 mm"]')
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"isolators: the stiffness matrix is singular.*gamma"):
        isoride.load(path)


def test_invalid_toml(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[model\nname=1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(path)


def test_cli_reports_bad_config_without_traceback(tmp_path):
    path = variant(tmp_path, '"358.5 N/mm", "258.7 N/mm"', '"358.5 N", "258.7 N/mm"')
    r = run([*ISORIDE, "matrices", str(path), "--json"])
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and r.stdout == ""
    assert str(path) in r.stderr and "isolators[0].stiffness[0]" in r.stderr


def test_cli_matrices_json():
    import json

    r = run([*ISORIDE, "matrices", "kaul2019", "--json"])
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["dofs"] == ["y", "theta", "y_f", "x_r", "y_r", "x_p", "y_p", "gamma"]
    assert np.array(out["Khat"]).shape == (8, 2) and np.array(out["M"]).shape == (8, 8)
    ref = isoride.load("kaul2019").matrices()
    np.testing.assert_allclose(np.array(out["K"]), ref.K, rtol=1e-15)


def test_more_than_eight_isolators(tmp_path):
    head, iso = BASE.split("[[isolators]]", 1)
    block = "[[isolators]]" + iso.split("[[isolators]]")[0]
    blocks = [block.replace('name = "front"', f'name = "i{k}"') for k in range(9)]
    path = tmp_path / "nine.toml"
    path.write_text(head + "".join(blocks))
    with pytest.raises(ConfigError, match=r"isolators: at most 8 isolators are supported, got 9"):
        load_config(path)
