"""Every CSV column and JSON value states its unit, and the numbers are in it: each command's
CSV and JSON parsed and checked against independent references (a direct solve of Eq. 9 for
the FRF and Eq. 13 for the PSD, eigenvalues of K and M, the time response's DOFs in rad);
the layout study's files in the study's units, its configs read back to the same SI values;
an infeasible study and a population the machine cannot hold refused in one line."""
import csv
import io
import json
import re
import tracemalloc

import numpy as np
import pytest

import isoride
from conftest import cli
from isoride.core.config import resolve_model_path
from isoride.core.configwrite import apply_values
from isoride.core.errors import InputError

COUNTS = {"points", "starts", "best_start", "mode", "design", "evaluations", "generation", "rigid_mode",
          "isolated_mode", "population", "generations", "seed", "iterations", "function_calls",
          "gradient_calls", "chunk", "order", "chosen"}    # counts and indices (design numbers)


def split_header(h):
    """("name", "unit") of a header "name (unit)", the unit in its last balanced parentheses."""
    assert h.endswith(")"), h
    depth = 0
    for i in range(len(h) - 1, -1, -1):
        depth += {")": 1, "(": -1}.get(h[i], 0)
        if depth == 0:
            assert h[i - 1] == " ", h
            return h[:i - 1], h[i + 1:-1]
    raise AssertionError(h)


def read_csv(path, plain=("mode", "design", "description")):
    """{name: (unit, column values)}: every column but ``plain`` ones must state its unit."""
    rows = list(csv.reader(io.StringIO(path.read_text(encoding="utf-8"))))
    out = {}
    for j, h in enumerate(rows[0]):
        if h in plain:
            continue
        name, unit = split_header(h)
        assert unit, h
        out[name] = (unit, np.array([float(r[j]) for r in rows[1:]]))
    return out


def numeric(v):
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, float)):
        return True
    return isinstance(v, list) and any(numeric(x) for x in v) and all(numeric(x) or x is None for x in v)


def trailing(units, value) -> bool:
    """Whether a (nested) list of units has the shape of the value's last axes, every unit named."""
    shape, vshape = np.shape(units), np.shape(np.array(value, dtype=object))
    return (0 < len(shape) <= len(vshape) and vshape[len(vshape) - len(shape):] == shape
            and all(isinstance(u, str) and u for u in np.ravel(units)))


def check_units(doc, units=None, path="$"):
    """Every number of ``doc`` has a unit: in its object's "units", or the enclosing one's entry."""
    units = {**(units or {}), **(doc.get("units") or {})}
    for key, value in doc.items():
        where = f"{path}.{key}"
        if key == "units" or key in COUNTS:
            continue
        sub = units.get(key)
        if isinstance(value, dict):
            if not isinstance(sub, str):
                check_units(value, sub if isinstance(sub, dict) else None, where)
        elif isinstance(value, list) and value and all(isinstance(x, dict) for x in value):
            for i, rec in enumerate(value):
                check_units(rec, sub if isinstance(sub, dict) else None, f"{where}[{i}]")
        elif numeric(value):
            assert sub, f"{where} has no unit"
            if isinstance(sub, list):
                assert trailing(sub, value), where
            else:
                assert isinstance(sub, str), where


@pytest.fixture(scope="module")
def kaul():
    return isoride.load("kaul2019")


def direct_frf(model, f, kind="displacement"):
    """T (N, n, 2) of Eq. 9 by one dense solve per frequency."""
    M, C, K, Kh, Ch = model.matrices()
    T = np.array([np.linalg.solve(K - w * w * M + 1j * w * C, Kh + 1j * w * Ch) for w in 2 * np.pi * f])
    return T if kind == "displacement" else -((2 * np.pi * f) ** 2)[:, None, None] * T


# ------------------------------------------------------------------------ analysis commands

def test_time_csv_states_si_units_and_theta_is_in_rad(kaul, capsys, tmp_path):
    from isoride.analysis.roads import Sinusoid

    rc, out, err = cli(capsys, "time", "kaul2019", "--duration", "0.5", "--csv", str(tmp_path / "t.csv"))
    assert rc == 0, err
    cols = read_csv(tmp_path / "t.csv")
    want = {"t": "s", "u_f": "m", "u_r": "m", **dict(zip(kaul.dofs, kaul.dof_units))}
    assert {n: u for n, (u, _) in cols.items()} == want
    assert cols["theta"][0] == "rad"
    r = kaul.time_response(cols["t"][1], Sinusoid(0.02, 6.0, 17.0))
    for i, d in enumerate(kaul.dofs):
        np.testing.assert_allclose(cols[d][1], r.displacement[:, i], rtol=1e-12, atol=1e-18)
    # the console prints degrees; the file holds radians
    peak_deg = float(re.search(r"theta: ([\d.]+) deg", out).group(1))
    assert np.degrees(np.abs(cols["theta"][1]).max()) == pytest.approx(peak_deg, abs=1e-4)
    assert np.abs(cols["u_f"][1]).max() == pytest.approx(0.02, rel=1e-3)         # m, not mm


def test_psd_csv_is_h_squared_times_the_road_in_the_stated_unit(kaul, capsys, tmp_path):
    rc, _, err = cli(capsys, "psd", "kaul2019", "--speed", "20", "--road", "B", "--points", "7",
                     "--csv", str(tmp_path / "p.csv"))
    assert rc == 0, err
    cols = read_csv(tmp_path / "p.csv")
    unit, f = cols.pop("f")
    assert unit == "Hz"
    for d, u in zip(kaul.dofs, kaul.dof_units):
        assert cols[d][0] == f"({u}/s²)²/Hz"
    # Eq. 13 by hand: one-sided per Hz, ISO 8608 class B Gd(0.1 /m) = 64e-6 m^3, waviness 2.
    v = 20.0
    H = direct_frf(kaul, f, "acceleration")
    Hs = H[..., 0] + H[..., 1] * np.exp(-2j * np.pi * f * kaul.wheelbase / v)[:, None]
    Gz = 64e-6 * (f / v / 0.1) ** -2.0 / v
    want = np.abs(Hs) ** 2 * Gz[:, None]
    np.testing.assert_allclose(np.column_stack([cols[d][1] for d in kaul.dofs]), want, rtol=1e-9)


def test_an_acceleration_is_spelt_one_way_in_every_result(kaul):
    """m/s² and rad/s²: the generated outputs (time and event CSVs, the FMU), the analysis
    results (PSD, comfort, exposure) and the study quantities write accelerations alike."""
    from isoride.studies.objectives import CATALOGUE

    outputs = {u for _, u, _ in kaul.outputs}
    assert {u for u in outputs if u.endswith(("s²", "s^2"))} == {"m/s²", "rad/s²"}
    psd = kaul.psd(np.array([2.0, 5.0]), 20.0, road="B")
    assert {psd.unit(i) for i in range(len(kaul.dofs))} == {"(m/s²)²/Hz", "(rad/s²)²/Hz"}
    assert {CATALOGUE[q].unit for q in ("seat_av", "hav", "wbv")} == {"m/s²"}
    assert not [u for u in outputs | {e.unit for e in CATALOGUE.values()} if "^" in u]
    from isoride.studies.objectives import read_quantity

    for dof, unit in (("y", "m/s²"), ("theta", "rad/s²")):      # rms_acc's unit is its DOF's
        table = {"quantity": "rms_acc", "dof": dof, "speed": "20 m/s", "road": "B"}
        assert read_quantity("<test>", "q", table, kaul).unit == unit


@pytest.mark.parametrize("kind, symbol", [("displacement", "|T|"), ("acceleration", "|H|")])
def test_frf_csv_magnitude_and_phase_units(kaul, capsys, tmp_path, kind, symbol):
    rc, _, err = cli(capsys, "frf", "kaul2019", "--kind", kind, "--points", "6", "--csv", str(tmp_path / "f.csv"))
    assert rc == 0, err
    cols = read_csv(tmp_path / "f.csv")
    f = cols["f"][1]
    T = direct_frf(kaul, f, kind)
    for i, (d, u) in enumerate(zip(kaul.dofs, kaul.dof_units)):
        for j, side in enumerate(("front", "rear")):
            unit, mag = cols[f"{d}/{side} {symbol}"]
            assert unit == (f"{u}/m" if kind == "displacement" else f"({u}/s²)/m")
            np.testing.assert_allclose(mag, np.abs(T[:, i, j]), rtol=1e-9)
            unit, phase = cols[f"{d}/{side} phase"]
            assert unit == "rad"
            np.testing.assert_allclose(np.exp(1j * phase), np.exp(1j * np.angle(T[:, i, j])), atol=1e-9)


@pytest.mark.parametrize("speed", [None, "20"])
def test_frf_json_units_follow_the_magnitudes_last_axes(kaul, capsys, speed):
    more = () if speed is None else ("--speed", speed)
    rc, out, err = cli(capsys, "frf", "kaul2019", "--kind", "acceleration", "--points", "5", "--json", *more)
    assert rc == 0, err
    doc = json.loads(out)
    check_units(doc)
    per_dof = [f"({u}/s²)/m" for u in kaul.dof_units]
    mag = np.array(doc["magnitude"])
    H = direct_frf(kaul, np.array(doc["f_hz"]), "acceleration")
    if speed is None:                                    # (N, n, 2): front and rear per DOF
        assert mag.shape == (5, len(kaul.dofs), 2) and doc["inputs"] == ["front", "rear"]
        assert doc["units"]["magnitude"] == [[u, u] for u in per_dof]
    else:                                                # (N, n): wheelbase-filtered
        assert mag.shape == (5, len(kaul.dofs)) and doc["units"]["speed"] == "m/s"
        assert doc["units"]["magnitude"] == per_dof
        H = H[..., 0] + H[..., 1] * np.exp(-2j * np.pi * np.array(doc["f_hz"]) * kaul.wheelbase / 20.0)[:, None]
    np.testing.assert_allclose(mag, np.abs(H), rtol=1e-9)


def test_matrices_json_gives_each_entry_its_si_unit(kaul, capsys):
    import pint

    rc, out, err = cli(capsys, "matrices", "kaul2019", "--json")
    assert rc == 0, err
    doc = json.loads(out)
    check_units(doc)
    units = doc["units"]
    spec = {"m": "kg", "I": "kg*m^2", "p": "m", "k_f": "N/m", "c_f": "N*s/m", "alpha_sa": "rad", "iso1_ky": "N/m"}
    got = dict(zip(doc["parameter_names"], units["parameters"]))
    assert {k: got[k] for k in spec} == spec and len(units["parameters"]) == len(doc["parameters"])
    y, theta = kaul.dofs.index("y"), kaul.dofs.index("theta")
    assert units["M"][theta][theta] == "kg*m^2" and units["M"][y][y] == "kg"
    assert units["K"][y][y] == "N/m" and units["K"][theta][theta] == "N*m/rad"
    assert units["C"][theta][theta] == "N*m*s/rad" and units["K"][theta][y] == "N"
    assert units["Khat"][y] == ["N/m", "N/m"] and units["Chat"][theta] == ["N*s", "N*s"]
    # every entry: (its unit) x (DOF j's, or the road's, unit per s^k) is the force or moment on
    # DOF i, in SI (factor 1), a radian counting as 1
    ureg = pint.UnitRegistry()
    load = {"m": "N", "rad": "N*m"}
    cols = {"M": (kaul.dof_units, "/s**2"), "C": (kaul.dof_units, "/s"), "K": (kaul.dof_units, ""),
            "Khat": (("m", "m"), ""), "Chat": (("m", "m"), "/s")}
    for name, (col_units, per) in cols.items():
        assert np.shape(units[name]) == np.shape(doc[name])
        for i, row in enumerate(units[name]):
            for j, u in enumerate(row):
                q = ureg(u.replace("^", "**")) * ureg(col_units[j] + per)
                assert q.to(load[kaul.dof_units[i]]).magnitude == pytest.approx(1.0, rel=1e-15), (name, i, j, u)


def test_modal_csv_and_json_state_units(kaul, capsys, tmp_path):
    rc, out, err = cli(capsys, "modal", "kaul2019", "--json", "--csv", str(tmp_path / "m.csv"))
    assert rc == 0, err
    doc = json.loads(out)
    check_units(doc)
    assert doc["units"]["undamped_hz"] == "Hz" and doc["units"]["mode_shapes"] == list(kaul.dof_units)
    cols = read_csv(tmp_path / "m.csv")
    M, _, K, _, _ = kaul.matrices()
    want = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real)) / (2 * np.pi)
    assert cols["undamped"][0] == "Hz"
    np.testing.assert_allclose(cols["undamped"][1], want, rtol=1e-9)
    assert cols["damping_ratio"][0] == "1" and cols["shape_theta"][0] == "rad" and cols["shape_y"][0] == "m"


def test_sweep_csv_and_json_state_the_varied_parameters_and_rms_units(kaul, capsys, tmp_path):
    rc, out, err = cli(capsys, "sweep", "kaul2019", "--vary", "iso1_ky=0.5x:1.5x:3", "--points", "30",
                       "--comfort", "--json", "--csv", str(tmp_path / "s.csv"))
    assert rc == 0, err
    doc = json.loads(out)
    check_units(doc)
    assert doc["units"]["values"] == ["N/m"] and doc["units"]["comfort_av"] == "m/s²"
    cols = read_csv(tmp_path / "s.csv")
    unit, k = cols["iso1_ky"]
    assert unit == "N/m"
    np.testing.assert_allclose(k, kaul.config.values["iso1_ky"] * np.array([0.5, 1.0, 1.5]), rtol=1e-12)
    assert cols["rms_theta"][0] == "rad/s²" and cols["rms_y"][0] == "m/s²" and cols["comfort_av"][0] == "m/s²"
    np.testing.assert_allclose(cols["rms_y"][1], np.array(doc["rms"])[:, 0], rtol=1e-12)


def test_engine_csv_and_json_state_units(capsys, tmp_path):
    rc, out, err = cli(capsys, "engine", "kaul2019", "--rpm", "1000:9000:5", "--json", "--csv", str(tmp_path / "e.csv"))
    assert rc == 0, err
    doc = json.loads(out)
    check_units(doc)
    # the speed range in rev/min; how many speeds is a count, with no unit
    assert doc["rpm"] == [1000.0, 9000.0] and doc["points"] == 5 and doc["units"]["rpm"] == "rev/min"
    assert "points" not in doc["units"]
    cols = read_csv(tmp_path / "e.csv")
    assert cols["rpm"][0] == "rev/min" and cols["order"][0] == "1"
    assert {u for n, (u, _) in cols.items() if n not in ("rpm", "order")} == {"N"}


def test_engine_response_units_are_keyed_by_field(kaul):
    from isoride.core.output import to_jsonable

    r = kaul.engine_response([2000.0, 6000.0], outputs=["frame_fy", "frame_m", "iso1_fx"])
    doc = to_jsonable(r.to_dict())
    check_units(doc)
    assert doc["units"] == {"rpm": "rev/min", "orders": "1", "magnitude": ["N", "N*m", "N"], "phase_rad": "rad"}
    assert np.shape(doc["magnitude"]) == (2, len(r.orders), 3)


def test_transfer_json_units_sit_beside_the_values(capsys):
    rc, out, err = cli(capsys, "transfer", "kaul2019", "--input", "engine_fy,engine_m", "--output", "frame_m",
                       "--points", "4", "--json")
    assert rc == 0, err
    doc = json.loads(out)
    check_units(doc)
    assert doc["units"]["magnitude"] == [["(N*m)/N", "(N*m)/(N*m)"]]


def test_comfort_and_compare_json_state_units(capsys):
    rc, out, err = cli(capsys, "comfort", "kaul2019", "--json")
    assert rc == 0, err
    doc = json.loads(out)
    check_units(doc)
    assert doc["units"]["weighted_rms"] == {"vertical": "m/s²", "fore-aft": "m/s²", "pitch": "rad/s²"}
    assert doc["units"]["total"] == "m/s²" and doc["units"]["factors"]["pitch"] == "m/rad"
    rc, out, err = cli(capsys, "compare", "kaul2019", "--json")
    assert rc == 0, err
    doc = json.loads(out)
    check_units(doc)
    assert doc["isolated"]["units"]["rms"]["theta"] == "rad/s²"
    assert doc["rigid"]["comfort"]["units"]["total"] == "m/s²"


def test_static_result_states_units_and_carries_the_weight(kaul):
    from isoride.analysis.static import G
    from isoride.core.output import to_jsonable

    doc = to_jsonable(kaul.static().to_dict())
    check_units(doc)
    assert doc["units"]["tyre_load"] == "N" and doc["units"]["outputs"]["theta"] == "rad"
    assert doc["units"]["outputs"]["tyre_front"] == "N"
    v = kaul.config.values
    weight = G * sum(v[k] for k in ("m", "m_f", "m_r", "m_p"))
    assert sum(doc["tyre_load"]) == pytest.approx(weight, rel=1e-9)


# ------------------------------------------------------------------------------ calibration

def test_calibration_table_states_relative_or_absolute_standard_errors():
    from isoride.studies.calibrate import CalibrationResult

    params = [{"name": "c_f", "unit": "N*s/m", "initial": 500.0, "fitted": 536.62, "std_error": 0.0148,
               "log_space": True, "identified": True},
              {"name": "alpha_sa", "unit": "rad", "initial": 0.07, "fitted": 0.0676, "std_error": 0.0277,
               "log_space": False, "identified": False}]
    targets = [{"key": "m1", "twin": "isolated", "description": "bounce", "quantity": "undamped_hz", "target": 1.5,
                "fitted": 1.52, "rel_error": 0.0133, "mode": 1, "fit": True, "note": ""}]
    r = CalibrationResult({}, params, targets, 1e-3, 1, 0, [1.0])
    lines = {ln.split()[0]: ln for ln in r.table().splitlines() if ln.strip()}
    assert "1.48%" in lines["c_f"] and "0.0148" not in lines["c_f"]
    assert "0.0277 rad" in lines["alpha_sa"]
    doc = r.to_dict()
    check_units(doc)
    c_f, alpha = doc["parameters"]
    assert c_f["units"]["std_error"] == "1" and c_f["std_error_absolute"] == pytest.approx(0.0148 * 536.62)
    assert alpha["units"]["std_error"] == "rad" and alpha["std_error_relative"] == pytest.approx(0.0277 / 0.0676)
    assert doc["targets"][0]["units"] == {"target": "Hz", "fitted": "Hz", "rel_error": "1"}


# ------------------------------------------------------------------------- config writing

def test_values_are_written_in_the_unit_the_config_used(kaul):
    text = resolve_model_path("kaul2019").read_text(encoding="utf-8")
    out = apply_values(text, kaul.topology, {"iso1_ky": 541464.0, "iso1_x": 0.35}, {}, source="[t]")
    assert 'stiffness = ["358.5 N/mm", "541.464 N/mm"]' in out
    assert 'position = ["350 mm", "20 mm"]' in out
    bare = text.replace('stiffness = ["358.5 N/mm", "258.7 N/mm"]', 'stiffness = [358500.0, "258.7 N/mm"]')
    out = apply_values(bare, kaul.topology, {"iso1_kx": 400000.0}, {}, source="[t]")
    assert 'stiffness = ["400000 N/m", "258.7 N/mm"]' in out                 # SI as the config had it


# --------------------------------------------------------------------------- layout studies

STUDY = """
[variables]
iso1_ky = ["0.5x", "2x"]
iso1_x = ["250 mm", "400 mm"]
[[objectives]]
quantity = "seat_av"
speed = "20 m/s"
road = "B"
points = 64
[[objectives]]
quantity = "handling"
[[constraints]]
quantity = "sag"
max = "{sag}"
[optimizer]
population = 8
generations = 2
seed = 2
"""


def test_study_outputs_in_the_study_units_and_configs_read_back(capsys, tmp_path):
    study = tmp_path / "s.toml"
    study.write_text(STUDY.format(sag="2.5 mm"))
    out = tmp_path / "out"
    rc, text, err = cli(capsys, "optimize", "kaul2019", "--study", str(study), "--out", str(out), "--workers", "1")
    assert rc == 0, err
    doc = json.loads((out / "pareto.json").read_text())
    check_units(doc)
    cols = read_csv(out / "pareto.csv")
    assert cols["iso1_ky"][0] == "N/mm" and cols["iso1_x"][0] == "mm"           # the config's, the study's
    unit, margin = cols["margin: isolator static sag (both)"]
    assert unit == "mm" and doc["constraints"][0]["max"] == 2.5
    assert doc["chosen"], doc
    for name, k in doc["chosen"].items():
        written = (out / name).read_text()
        assert re.search(r'stiffness = \["358.5 N/mm", "[\d.]+ N/mm"\]', written), name
        model = isoride.load(out / name)
        d = doc["designs"][k - 1]
        # six significant digits: within half a unit of the sixth
        assert model.config.values["iso1_ky"] == pytest.approx(d["variables"]["iso1_ky"] * 1e3, rel=5e-6)
        assert model.config.values["iso1_x"] == pytest.approx(d["variables"]["iso1_x"] * 1e-3, rel=5e-6)
        sag = np.abs(model.static().isolator_deflection).max()                    # m
        assert margin[k - 1] == pytest.approx(2.5 - sag * 1e3, rel=1e-4)
        assert d["margins"]["isolator static sag (both)"] == pytest.approx(margin[k - 1], rel=1e-12)
    # one measurement of the run, stated the same way on the console, in the page and the JSON
    stated = re.search(r"(\d+ designs in [\d.]+ s \([^)]*\) on [^;]+);", text).group(1)
    assert stated in " ".join((out / "index.html").read_text().split())
    assert f"in {doc['seconds']:.1f} s" in stated


def test_an_infeasible_study_says_so_and_writes_no_best(capsys, tmp_path, kaul):
    import tomllib

    from isoride.studies.study import parse_study

    study = tmp_path / "s.toml"
    study.write_text(STUDY.format(sag="0.5 mm"))
    out = tmp_path / "out"
    rc, text, err = cli(capsys, "optimize", "kaul2019", "--study", str(study), "--out", str(out), "--workers", "1")
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err and "best" not in text
    assert "constraints[0]" in err and "max 0.5 mm" in err
    gap = float(re.search(r"missed by ([\d.e+-]+) mm", err).group(1))
    # no design inside the bounds sags more than the worst of a grid over them (with margin)
    s = parse_study(tomllib.loads(STUDY.format(sag="0.5 mm")), kaul, "s.toml")
    lo, hi = s.bounds()
    X = np.array([[a, b] for a in np.linspace(lo[0], hi[0], 5) for b in np.linspace(lo[1], hi[1], 5)])
    sag_mm = 0.5 - s.evaluate(X).margins[:, 0] * 1e3
    assert 0 < gap <= 1.1 * (sag_mm.max() - 0.5)
    assert not out.exists()


def test_no_best_design_is_chosen_among_infeasible_ones(kaul):
    from isoride.studies.optimize import OptimizeResult
    from isoride.studies.pareto import chosen_designs
    from isoride.studies.study import parse_study
    import tomllib

    s = parse_study(tomllib.loads(STUDY.format(sag="2.5 mm")), kaul, "s.toml")
    r = OptimizeResult(np.zeros((2, 2)), np.array([[1.0, 2.0], [2.0, 1.0]]), np.array([[-1.0], [0.5]]),
                       np.array([False, True]), "nsga2", 2, 0.1)
    assert set(chosen_designs(s, r).values()) == {1}
    r.feasible[:] = False
    assert chosen_designs(s, r) == {}


def test_two_objectives_of_one_kind_get_a_best_file_each(kaul):
    """Two frame_force objectives (orders 1 and 2) each have their best design's file, named by
    their labels (by kind they were both best-frame-force, and the second was lost); a worst
    margin and a probability on one quantity are two constraints, not one label twice."""
    from isoride.studies.optimize import OptimizeResult
    from isoride.studies.pareto import chosen_designs
    from isoride.studies.study import parse_study

    force = {"quantity": "frame_force", "rpm": ["1300 rpm", "9000 rpm"]}
    data = {"variables": {"iso1_ky": ["100 N/mm", "600 N/mm"]},
            "objectives": [{**force, "order": 1}, {**force, "order": 2}]}
    s = parse_study(data, kaul, "s.toml")
    r = OptimizeResult(np.zeros((2, 1)), np.array([[1.0, 2.0], [2.0, 1.0]]), np.zeros((2, 0)),
                       np.array([True, True]), "nsga2", 2, 0.1)
    chosen = chosen_designs(s, r)
    assert len(chosen) == 3 and chosen["best-balanced"] in (0, 1), chosen
    assert {k: v for k, v in chosen.items() if k != "best-balanced"} == {
        "best-max-peak-force-on-the-frame-order-1-1300": 0, "best-max-peak-force-on-the-frame-order-2-1300": 1}
    sag = {"quantity": "sag", "axis": "y", "max": "2.5 mm"}
    both = parse_study({**data, "robust": {"samples": 8}, "constraints": [sag, {**sag, "probability": 0.9}]}, kaul,
                       "s.toml")
    assert [c.probability for c in both.constraints] == [None, 0.9]


def test_a_population_the_machine_cannot_hold_is_refused_before_the_work(capsys, tmp_path, monkeypatch, kaul):
    import tomllib

    from isoride.studies.optimize import check_size, optimizer_memory
    from isoride.studies.study import parse_study

    monkeypatch.setenv("ISORIDE_MAX_BYTES", str(2**30))                          # the limit: 512 MiB
    study = tmp_path / "s.toml"
    study.write_text(STUDY.format(sag="2.5 mm"))
    out = tmp_path / "out"
    rc, _, err = cli(capsys, "optimize", "kaul2019", "--study", str(study), "--out", str(out),
                     "--population", "100000000")
    assert rc == 2 and err.count("\n") == 1 and "100000000" in err and "GiB" in err
    assert not out.exists()
    s = parse_study(tomllib.loads(STUDY.format(sag="2.5 mm")), kaul, "s.toml")
    fits = int(re.search(r"at most (\d+)", err).group(1))
    assert optimizer_memory(s, population=fits) <= 2**29 < optimizer_memory(s, population=fits + 1)
    s.optimizer["population"] = fits
    check_size(s)                                                               # the largest that fits runs
    s.optimizer["population"] = fits + 1
    with pytest.raises(InputError, match=f"population of {fits + 1}"):
        check_size(s)


@pytest.mark.parametrize("n_obj", [1, 2, 3, 5])
def test_the_derived_dominance_sort_peak_covers_pymoos(n_obj):
    from pymoo.util.dominator import Dominator
    from pymoo.util.nds.fast_non_dominated_sort import fast_non_dominated_sort

    from isoride.studies.optimize import dominance_sort_bytes

    n = 600
    random = np.random.default_rng(0).random((n, n_obj))
    chain = np.repeat(np.arange(n, dtype=float)[:, None], n_obj, 1)        # every pair dominated: longest lists
    for sort, F in ((Dominator.calc_domination_matrix, random), (fast_non_dominated_sort, random),
                    (fast_non_dominated_sort, chain)):
        tracemalloc.start()
        sort(F)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert peak <= n * n * dominance_sort_bytes(n_obj) + 4096, (sort, n_obj)     # a few Python objects aside


def test_the_nsga2_memory_bound_is_twice_pymoos_dominance_sort(kaul):
    import tomllib

    from pymoo.util.dominator import Dominator

    from isoride.studies.optimize import optimizer_memory
    from isoride.studies.study import parse_study

    s = parse_study(tomllib.loads(STUDY.format(sag="2.5 mm")), kaul, "s.toml")
    population = 400
    F = np.random.default_rng(0).random((2 * population, len(s.objectives)))     # parents and offspring
    tracemalloc.start()
    Dominator.calc_domination_matrix(F)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert 2 * peak <= optimizer_memory(s, population=population)


def test_the_size_is_checked_once_by_the_library(capsys, tmp_path, monkeypatch, kaul):
    import tomllib

    from isoride.studies import optimize as opt
    from isoride.studies.study import parse_study

    calls = []
    check = opt.check_size
    monkeypatch.setattr(opt, "check_size", lambda study: calls.append(study) or check(study))
    study = tmp_path / "s.toml"
    study.write_text(STUDY.format(sag="2.5 mm"))
    rc, _, err = cli(capsys, "optimize", "kaul2019", "--study", str(study), "--out", str(tmp_path / "out"),
                     "--workers", "1", "--no-html", "--quiet")
    assert rc == 0, err
    assert len(calls) == 1
    # the API is refused as the command line is, before any design is evaluated
    s = parse_study(tomllib.loads(STUDY.format(sag="2.5 mm")), kaul, "s.toml")
    s.optimizer["population"] = 10**8
    monkeypatch.setattr(type(s), "evaluate", lambda *a: pytest.fail("evaluated"))
    with pytest.raises(InputError, match="population of 100000000"):
        opt.optimize(s, quiet=True)


TWO_CONSTRAINTS = STUDY.replace('max = "{sag}"', 'max = "2.5 mm"\n[[constraints]]\nquantity = "sag"\nmin = "1 mm"')


def test_constraints_met_apart_are_reported_for_the_least_violating_design(kaul):
    import tomllib

    from isoride.core.errors import ConfigError
    from isoride.studies.optimize import OptimizeResult, check_feasible, violation
    from isoride.studies.study import parse_study

    s = parse_study(tomllib.loads(TWO_CONSTRAINTS), kaul, "s.toml")
    # the first design misses min 1 mm by 0.05 mm (5% of it), the second max 2.5 mm by 0.1 mm (4%)
    G = np.array([[1e-3, -0.05e-3], [-0.1e-3, 0.5e-3]])
    np.testing.assert_allclose(violation(s, G), [0.05, 0.04], rtol=1e-12)
    r = OptimizeResult(np.zeros((2, 2)), np.ones((2, 2)), G, np.array([False, False]), "nsga2", 2, 0.1,
                       closest=G.max(axis=0))
    with pytest.raises(ConfigError) as e:
        check_feasible(s, r)
    msg = str(e.value)
    assert "each alone is met" in msg and "constraints[0]" in msg and "constraints[1]" not in msg
    assert "(max 2.5 mm) missed by 0.1 mm by the least violating design" in msg
    assert violation(s, np.array([[np.nan, 1e-3]]))[0] == np.inf
