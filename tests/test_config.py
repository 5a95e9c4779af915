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


# --- files that are not configs ---------------------------------------------------------------

def write_bytes(tmp_path, blob, name="bad.toml"):
    path = tmp_path / name
    path.write_bytes(blob)
    return path


@pytest.mark.parametrize("blob,message", [
    (bytes(range(256)) * 4, r"not UTF-8 text \(byte 0x80 at offset 128\)"),
    (BASE.replace("Kaul", "Kaül").encode("latin-1"), r"not UTF-8 text \(byte 0xfc at offset \d+\): save it as UTF-8"),
    (BASE.encode("utf-16"), r"is UTF-16 text: save it as UTF-8"),
    (b"a = " + b"9" * 5000 + b"\n", r"not valid TOML"),
    (b"a = " + b"[" * 100_000 + b"\n", r"not valid TOML"),
    (b"x" * (1 << 20) + b"x", r"larger than 1024 KiB: not a config file"),
])
def test_unreadable_file_is_a_clear_error(tmp_path, blob, message):
    path = write_bytes(tmp_path, blob)
    with pytest.raises(ConfigError, match=message) as info:
        load_config(path)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


def test_utf8_with_a_byte_order_mark_loads(tmp_path):
    path = write_bytes(tmp_path, b"\xef\xbb\xbf" + BASE.encode())
    assert load_config(path).values == load_config("kaul2019").values


@pytest.mark.parametrize("path,message", [("/dev/zero", "not a regular file"), ("/", "not a regular file"),
                                          ("/nonexistent/x.toml", "cannot read: No such file")])
def test_devices_and_folders_are_refused(path, message):
    with pytest.raises(ConfigError, match=message):
        load_config(path)


def test_load_config_of_a_non_path_is_a_config_error():
    with pytest.raises(ConfigError, match="expected a config path"):
        load_config(None)


# --- values ------------------------------------------------------------------------------------

VALUES = [
    ('"10**400 kg"', r"sprung\.mass: cannot read '10\*\*400 kg' as a mass .*expected a unit name before '\*\*'"),
    ('"9**9**9 kg"', r"sprung\.mass: cannot read '9\*\*9\*\*9 kg'"),
    ("9" * 400, r"sprung\.mass: the number 999999999999\.\.\. \(400 digits\) is not a mass"),
    ("1e-300", r"sprung\.mass: is not a plausible mass: expected 0\.01 to 100000 kg, got 1e-300 kg"),
    ('"1e-300 kg"', r"is not a plausible mass"),
    ('"1e400 kg"', r"sprung\.mass: must be finite, got '1e400 kg'"),
    ("1e400", r"sprung\.mass: must be finite"),
    ("-inf", r"sprung\.mass: must be finite"),
    ('"nan kg"', r"sprung\.mass: cannot read 'nan kg' as a mass .*expected a number followed by a unit"),
    ('"200"', r"sprung\.mass: cannot read '200' as a mass such as '200 kg': has no unit"),
    ("false", r"sprung\.mass: expected a mass such as '200 kg', got False"),
    ("[1, 2]", r"sprung\.mass: expected a mass such as '200 kg', got \[1, 2\]"),
    ("{ value = 200 }", r"sprung\.mass: expected a mass"),
    ("1979-05-27", r"sprung\.mass: expected a mass"),
    ('"200 kg kg kg kg kg kg kg kg kg kg kg kg kg kg kg kg kg kg kg kg kg kg"', r"longer than 64 characters"),
    ('"200 kg^9"', r"power must be a whole number from -6 to 6"),
    ('"200 (kg"', r"unbalanced '\('"),
    ('"200 kg / "', r"the unit ends early"),
    ('"200 lb*m/m"', None),
]


@pytest.mark.parametrize("value,message", VALUES, ids=[v for v, _ in VALUES])
def test_bad_value_is_a_clear_error(tmp_path, value, message):
    path = variant(tmp_path, 'mass = "200 kg"', f"mass = {value}")
    if message is None:        # a valid spelling, for contrast
        assert load_config(path).values["m"] == pytest.approx(200 * 0.45359237)
        return
    with pytest.raises(ConfigError, match=message) as info:
        load_config(path)
    assert str(info.value).startswith(f"{path}: sprung.mass: ") and "\n" not in str(info.value)


def test_a_power_tower_does_not_hang(tmp_path):
    """pint evaluates 9**9**9 (it never returns); the value is refused before pint sees it."""
    path = variant(tmp_path, 'mass = "200 kg"', 'mass = "9**9**9 kg"')
    code = f"import isoride; isoride.load({str(path)!r})"
    r = run([*ISORIDE[:1], "-c", code], timeout=60)
    assert r.returncode == 1 and "ConfigError" in r.stderr and "9**9**9" in r.stderr


@pytest.mark.parametrize("value,message", [
    ('"45"', r"swingarm\.angle: cannot read '45' as an angle .*has no unit; for degrees write '45 deg'"),
    ("45", r"swingarm\.angle: is not a plausible angle: expected at most 3\.14159 rad \(180 deg\) either way, "
           r"got 45 rad; a bare number is in radians, for degrees write '45 deg'"),
    ('"45 percent"', r"swingarm\.angle: expected an angle such as '5 deg', got '45 percent': it is a pure number"),
    ('"3 m/km"', r"expected an angle .*: it is a pure number"),
    ('"3 m"', r"expected an angle .*: it is a unit of a length \(m\)"),
])
def test_an_angle_needs_an_angle_unit(tmp_path, value, message):
    path = variant(tmp_path, 'angle = "3.87279 deg"', f"angle = {value}")
    with pytest.raises(ConfigError, match=message):
        load_config(path)


@pytest.mark.parametrize("value,si", [('"0.1 rad"', 0.1), ("0.1", 0.1), ('"10 deg"', math.radians(10)),
                                      ('"100 mrad"', 0.1), ('"0.6 turn"', None)])
def test_angle_spellings(tmp_path, value, si):
    path = variant(tmp_path, 'angle = "3.87279 deg"', f"angle = {value}")
    if si is None:
        with pytest.raises(ConfigError, match="is not a plausible angle"):
            load_config(path)
    else:
        assert load_config(path).values["alpha_sa"] == pytest.approx(si, rel=1e-14)


def test_unit_strings_agree_with_pint(rng):
    """The bounded reader gives what pint gives on the same (well-formed) strings."""
    import pint

    from isoride.core.units import parse_quantity

    ureg = pint.UnitRegistry()
    units = {"N/m": ["N/m", "kN/m", "N/mm", "lbf/inch", "kg/s^2", "N / (mm)", "kN*m^-1"],
             "kg*m^2": ["kg*m^2", "g*cm**2", "kg m^2", "lb*ft^2", "(kg)*(m)^2"],
             "N*s/m": ["N*s/m", "N s / m", "kN*s/m", "kg/s", "N*ms/mm"],
             "rad": ["deg", "rad", "mrad", "arcmin", "degree"], "m": ["mm", "m", "inch", "cm", "km"]}
    for si, names in units.items():
        for name in names:
            number = float(rng.uniform(-1e3, 1e3))
            text = f"{number!r} {name}"
            want = ureg.Quantity(f"{number!r} * {name.replace('^', '**')}").to(si.replace("^", "**")).magnitude
            assert parse_quantity(text, si) == pytest.approx(want, rel=1e-13), text


# --- structure ----------------------------------------------------------------------------------

STRUCTURE = [
    ('[[isolators]]\nname = "front"', 'isolators = 5\n[[isolatorsx]]\nname = "front"', r"isolatorsx: unknown table"),
    ('name = "kaul2019"', "name = 7", r"model\.name: expected a string, got 7"),
    ('name = "kaul2019"', 'name = "a\\nb"', r"model\.name: expected a one-line text"),
    ('name = "rear"', "name = [1]", r"isolators\[1\]\.name: expected a string"),
    ('name = "rear"\n', "", r"isolators\[1\]\.name: missing"),
    ('[model]', '"bad key\\nwith newline" = 1\n[model]', r"'bad key\\nwith newline': unknown table"),
]


@pytest.mark.parametrize("old,new,message", STRUCTURE, ids=[m.split(":")[0] for *_, m in STRUCTURE])
def test_bad_structure_is_a_clear_error(tmp_path, old, new, message):
    path = variant(tmp_path, old, new)
    with pytest.raises(ConfigError, match=message) as info:
        load_config(path)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("key,value,message", [
    ("isolators", [1, 2], r"isolators\[0\]: expected a table, got 1"),
    ("isolators", {"name": "x"}, r"isolators: expected an array of tables"),
    ("sprung", 3, r"sprung: expected a table, got 3"),
    ("seat", {"position": ["1 m", "2 m", "3 m"]}, r"seat\.position: expected a list of two values"),
    ("model", [], r"model: expected a table"),
])
def test_tables_of_the_wrong_type(key, value, message):
    import tomllib

    from isoride.core.config import parse_config

    data = tomllib.loads(BASE)
    data[key] = value
    with pytest.raises(ConfigError, match=message):
        parse_config(data, "x.toml")


def test_parse_config_of_a_non_table():
    from isoride.core.config import parse_config

    with pytest.raises(ConfigError, match=r"x\.toml: expected a TOML document"):
        parse_config([1, 2], "x.toml")


# --- singular and absurd models: the key to blame -------------------------------------------------

@pytest.mark.parametrize("old,new,message", [
    ('angle = "3.87279 deg"', 'angle = "90 deg"',
     r"swingarm\.angle: the stiffness matrix is singular: nothing restrains a motion of mostly x_r "
     r"\(lowest mode 0 Hz\); changing alpha_sa restrains it most"),
    ('mass = "15 kg"', 'mass = "1e-12 kg"', r"front_unsprung\.mass: is not a plausible mass"),
    ('stiffness = "15 kN/m"', 'stiffness = "1e15 N/m"', r"front_suspension\.stiffness: is not a plausible stiffness"),
])
def test_singular_or_absurd_model_blames_its_key(tmp_path, old, new, message):
    path = variant(tmp_path, old, new)
    with pytest.raises(ConfigError, match=message):
        isoride.load(path)


def test_swing_arm_near_vertical_still_loads_and_restrains_x_r(tmp_path):
    """At 80 deg the swing arm still restrains the rear unsprung fore-aft motion: its mode,
    against the closed form sqrt(k_sa cos^2(alpha) / m_r) of the axle on the arm alone,
    is the same order."""
    path = variant(tmp_path, 'angle = "3.87279 deg"', 'angle = "80 deg"')
    m = isoride.load(path)
    lam = np.linalg.eigvals(np.linalg.solve(m.matrices().M, m.matrices().K)).real
    assert lam.min() > (2 * np.pi * 0.01) ** 2


def test_modes_spread_too_wide_blame_the_stiffest_part(tmp_path):
    text = BASE.replace('stiffness = "15 kN/m"', 'stiffness = "100 N/m"').replace(
        'stiffness = "24 kN/m"', 'stiffness = "100 N/m"').replace('mass = "15 kg"', 'mass = "0.01 kg"').replace(
        'stiffness = "180 kN/m"', 'stiffness = "1e11 N/m"', 1)
    path = tmp_path / "spread.toml"
    path.write_text(text)
    cfg = load_config(path)          # every value is plausible on its own
    assert cfg.values["k_tf"] == 1e11
    with pytest.raises(ConfigError, match=r"front_tyre\.stiffness: the modes span too wide a range "
                                          r"\(0\.1\d+ Hz to 5\.0\de\+05 Hz\)"):
        isoride.load(path)
    # The closed form of the highest mode: the front wheel on its tyre, sqrt(k_tf / m_f).
    assert math.sqrt(1e11 / 0.01) / (2 * math.pi) == pytest.approx(5.03e5, rel=1e-2)


@pytest.mark.parametrize("value,unit,told", [("2000 N", "N/m", "'N' is not a unit of N/m: it is a unit of a force (N)"),
                                             ("2 m", "s", "'m' is not a unit of s: it is a unit of a length (m)"),
                                             ("3 kg*m/s", "N", "'kg*m/s' is not a unit of N: it is a unit of "
                                                               "[mass] * [length] / [time]")])
def test_a_unit_of_another_dimension_is_named_by_what_it_measures(value, unit, told):
    """The refusal says what the unit given measures (a force, a length), not the dimensions
    beside the unit wanted, which read as if they were the wanted unit's."""
    from isoride.core.units import DimensionError, parse_quantity

    with pytest.raises(DimensionError) as info:
        parse_quantity(value, unit)
    assert str(info.value) == told
