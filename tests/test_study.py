"""Layout study files: variables, ties, multiples, the catalogue's values against independent
references (per-design analyses, the reference assembly, LAPACK's modes), and one clear
ConfigError per mistake naming the file and the key."""
import math

import numpy as np
import pytest

import isoride
from isoride.core.errors import ConfigError
from isoride.studies.study import load_study, parse_study
from reference_assembly import assemble

SRC = "s.toml"


@pytest.fixture(scope="module")
def kaul():
    return isoride.load("kaul2019")


def study(model, variables=None, objectives=None, constraints=(), **extra):
    data = {"variables": variables or {"iso1_ky": ["100 N/mm", "600 N/mm"]},
            "objectives": list(objectives or [{"quantity": "handling"}]), "constraints": list(constraints), **extra}
    return parse_study(data, model, SRC)


def test_variables_bounds_ties_and_multiples(kaul):
    s = study(kaul, {"iso1_x": ["250 mm", "400 mm"], "iso1_ky": {"bounds": ["0.5x", "2x"]},
                     "iso1_cx = iso2_cx": {}, "iso2_angle": ["-5 deg", "5 deg"]})
    x1, ky, cx, ang = s.variables
    assert (x1.lower, x1.upper, x1.log) == (0.25, 0.4, False)
    assert ky.lower == pytest.approx(0.5 * 258.7e3) and ky.upper == pytest.approx(2 * 258.7e3) and ky.log
    spec = {p.name: p for p in kaul.parameters}["iso1_cx"]
    assert (cx.parameters, cx.lower, cx.upper) == (("iso1_cx", "iso2_cx"), *spec.bounds)
    assert ang.lower == pytest.approx(-5 * math.pi / 180)
    lo, hi = s.bounds()
    np.testing.assert_allclose(lo[1], np.log10(0.5 * 258.7e3))
    X = np.array([[0.3, np.log10(3e5), np.log10(700.0), 0.01]])
    P = s.params(X)[0]
    names = kaul.parameter_names
    assert P[names.index("iso1_x")] == 0.3 and P[names.index("iso1_ky")] == pytest.approx(3e5)
    assert P[names.index("iso1_cx")] == P[names.index("iso2_cx")] == pytest.approx(700.0)
    untouched = [k for k, n in enumerate(names) if n not in ("iso1_x", "iso1_ky", "iso1_cx", "iso2_cx", "iso2_angle")]
    np.testing.assert_array_equal(P[untouched], kaul.parameter_vector()[untouched])
    # 10 ** log10(v) round trip: within (ln 10 |log10 v| + 1) ulp, 3.8e-15 for v up to 1e7
    np.testing.assert_allclose(s.params(s.start())[0], kaul.parameter_vector(), rtol=1e-13)


def test_road_quantities_against_single_design_analyses(kaul):
    s = study(kaul, {"iso1_ky": ["0.5x", "2x"], "iso2_y": ["-100 mm", "0 mm"]},
              [{"quantity": "seat_av", "speed": "72 km/h", "road": "B", "points": 300},
               {"quantity": "rms_acc", "dof": "gamma", "speed": "20 m/s", "road": "C", "points": 300}])
    rng = np.random.default_rng(1)
    lo, hi = s.bounds()
    X = lo + (hi - lo) * rng.random((5, 2))
    F = s.evaluate(X).objectives
    f = np.geomspace(0.5, 80, 300)
    for k, p in enumerate(s.params(X)):
        av = kaul.comfort(20.0, "B", f_hz=f, params=p).total          # the per-design route
        rms = kaul.psd(f, 20.0, "C", params=p).rms[kaul.dofs.index("gamma")]
        assert F[k, 0] == pytest.approx(av, rel=1e-9)
        assert F[k, 1] == pytest.approx(rms, rel=1e-9)


def test_handling_against_the_reference_assembly(kaul):
    for direction in ("fore-aft", "vertical"):
        s = study(kaul, objectives=[{"quantity": "handling", "direction": direction}])
        X = np.array([[np.log10(2e5)], [np.log10(5e5)]])
        c = s.evaluate(X).objectives[:, 0]
        for k, p in enumerate(s.params(X)):
            K = assemble(kaul.topology, dict(zip(kaul.parameter_names, p)))[2]
            d = list(kaul.dofs)
            # a unit load pair: up on the rear axle, down on the frame above it
            g = np.zeros(len(d))
            if direction == "fore-aft":
                g[d.index("x_r")] = 1
            else:
                g[d.index("y_r")], g[d.index("y")], g[d.index("theta")] = 1, -1, kaul.config.values["b"]
            u = np.linalg.solve(K, g)
            assert c[k] == pytest.approx(g @ u, rel=1e-10) and c[k] > 0


def test_mode_quantities_against_modal(kaul):
    s = study(kaul, {"iso1_ky": ["0.5x", "2x"], "iso1_x": ["250 mm", "400 mm"]},
              constraints=[{"quantity": "mode_hz", "mode": 3, "max": "40 Hz"},
                           {"quantity": "powertrain_hz", "which": "max", "max": "40 Hz"},
                           {"quantity": "band_clearance", "band": ["5 Hz", "9 Hz"], "min": "0 Hz"}])
    rng = np.random.default_rng(2)
    lo, hi = s.bounds()
    X = lo + (hi - lo) * rng.random((4, 2))
    G = s.evaluate(X).margins
    for k, p in enumerate(s.params(X)):
        r = kaul.modal(params=p)                            # SciPy's eigh, one design
        f = r.undamped_hz
        assert 40 - G[k, 0] == pytest.approx(f[2], rel=1e-9)
        mass = np.diag(kaul.matrices(p).M)                  # diagonal in paper kinematics
        energy = mass * r.mode_shapes**2
        share = energy[:, 5:].sum(1) / energy.sum(1)        # x_p, y_p, gamma
        assert 40 - G[k, 1] == pytest.approx(f[np.argsort(-share)[:3]].max(), rel=1e-9)
        clear = min(max(5 - x, x - 9) for x in f)
        assert G[k, 2] == pytest.approx(clear, rel=1e-9, abs=1e-9)


def test_powertrain_modes_are_the_powertrain_ones(kaul):
    """With the isolators 100x stiffer the powertrain modes go far above the others."""
    s = study(kaul, constraints=[{"quantity": "powertrain_hz", "which": "min", "min": "0 Hz"}])
    stiff = {n: 100 * kaul.config.values[n] for n in kaul.parameter_names if n.startswith("iso") and "_k" in n}
    m = kaul.with_values(**stiff)
    f = np.sort(m.modal().undamped_hz)
    lowest_pt = s.constraints[0].quantity.values(m, m.parameter_vector()[None])[0]
    assert lowest_pt == pytest.approx(f[4], rel=1e-9)      # modes 5-7: the powertrain on stiff mounts


def test_study_file_and_shipped_example(tmp_path, kaul):
    from importlib.resources import files

    path = files("isoride.models.studies") / "kaul2019-isolators.toml"
    s = load_study(path, kaul)
    assert len(s.variables) == 8 and len(s.objectives) == 2
    assert np.all(s.evaluate(s.start()[None]).margins >= 0)        # the baseline is feasible


@pytest.mark.parametrize("data, key, words", [
    ({"variables": {"iso9_x": ["1 mm", "2 mm"]}}, "variables.iso9_x", "unknown parameter"),
    ({"variables": {"iso1_x": ["400 mm", "250 mm"]}}, "variables.iso1_x.bounds", "empty"),
    ({"variables": {"iso1_x": ["400 mm", "500 mm"]}}, "variables.iso1_x", "infeasible"),
    ({"variables": {"iso1_x": ["1 kg", "2 kg"]}}, "variables.iso1_x.bounds[0]", "length"),
    ({"variables": {"iso1_angle": ["0.5x", "2x"]}}, "variables.iso1_angle.bounds[0]", "value is 0"),
    ({"variables": {"iso1_x = iso1_kx": {}}}, "variables.'iso1_x = iso1_kx'", "one kind"),
    ({"variables": {}}, "variables", "at least one"),
    ({"objectives": [{"quantity": "lap_time"}]}, "objectives[0].quantity", "unknown quantity"),
    ({"objectives": [{"quantity": "seat_av", "road": "B"}]}, "objectives[0].speed", "missing"),
    ({"objectives": [{"quantity": "seat_av", "speed": "20 m/s", "road": "Z"}]}, "objectives[0].road", "ISO 8608"),
    ({"objectives": [{"quantity": "rms_acc", "dof": "z", "speed": 20, "road": "A"}]}, "objectives[0].dof", "unknown DOF"),
    ({"objectives": [{"quantity": "handling", "colour": "red"}]}, "objectives[0].colour",
     "unknown option of handling; allowed: direction, name, sense"),      # an objective's: no min or max
    ({"constraints": [{"quantity": "handling", "colour": "red", "max": 1}]}, "constraints[0].colour",
     "unknown option of handling; allowed: direction, name, min, max, probability"),
    ({"objectives": []}, "objectives", "at least one"),
    ({"objectives": [{"quantity": "ratio", "of": ["iso1_x", "iso2_angle"]}]}, "objectives[0].of", "may be zero"),
    ({"objectives": [{"quantity": "ratio", "of": ["iso1_ky", "c_f"]}]}, "objectives[0].of", "may be zero"),
    ({"constraints": [{"quantity": "mode_hz", "mode": 2}]}, "constraints[0]", "min, max"),
    ({"constraints": [{"quantity": "mode_hz", "mode": 2, "max": "3 kg"}]}, "constraints[0].max", "Hz"),
    ({"constraints": [{"quantity": "sag", "min": "3 mm", "max": "2.5 mm"}]}, "constraints[0]",
     "min must be below max, got 3 mm and 2.5 mm"),                        # in the unit written (it gave m)
    ({"constraints": [{"quantity": "band_clearance", "band": ["9 Hz", "5 Hz"], "min": 0}]},
     "constraints[0].band", "empty"),
    ({"optimizer": {"population": 2}}, "optimizer.population", "at least 4"),
    ({"optimizer": {"speed": 2}}, "optimizer.speed", "unknown key"),
    ({"extras": {}}, "extras", "unknown table"),
    ({"study": {"nmae": "x"}}, "study.nmae", "unknown key"),
    ({"study": {"name": 5}}, "study.name", "expected text"),
    ({"study": {"description": ["a"]}}, "study.description", "expected text"),
    ({"objectives": [{"quantity": "handling", "name": {"a": 1}}]}, "objectives[0].name", "expected text"),
    ({"objectives": [{"quantity": "handling"}, {"quantity": "handling"}]}, "objectives[1]", "the same label as"),
    ({"objectives": [{"quantity": "handling", "name": "x"}, {"quantity": "mode_hz", "mode": 1, "name": "x"}]},
     "objectives[1]", "the same label as objectives[0] ('x')"),
    ({"constraints": [{"quantity": "mode_hz", "mode": 1, "max": "9 Hz", "name": "m"},
                      {"quantity": "mode_hz", "mode": 1, "max": "9 Hz", "name": "m"}]}, "constraints[1]", "same label"),
    ({"objectives": [{"quantity": "frame_force", "rpm": ["1300 rpm", "9000 rpm"], "order": 7}]},
     "objectives[0].order", "the engine has no order 7: its shaking orders are 1, 2, or 'all'"),
    ({"objectives": [{"quantity": "frame_force", "rpm": ["1300 rpm", "9000 rpm"], "order": float("nan")}]},
     "objectives[0].order", "the engine has no order nan"),
])
def test_one_clear_error_naming_file_and_key(kaul, data, key, words):
    base = {"variables": {"iso1_ky": ["100 N/mm", "600 N/mm"]}, "objectives": [{"quantity": "handling"}]}
    with pytest.raises(ConfigError) as info:
        parse_study({**base, **data}, kaul, SRC)
    assert info.value.source == SRC and info.value.key == key, str(info.value)
    assert words in str(info.value)
    assert "\n" not in str(info.value)


def test_powertrain_quantities_need_an_isolated_powertrain(kaul):
    with pytest.raises(ConfigError, match="isolated powertrain"):
        study(kaul.rigid(), {"k_r": ["0.5x", "2x"]}, constraints=[{"quantity": "powertrain_hz", "max": 20}])


def test_engine_output_and_sag_quantities(kaul):
    s = study(kaul, {"iso1_ky": ["0.5x", "2x"], "iso2_x": ["-400 mm", "-250 mm"]},
              [{"quantity": "frame_force", "rpm": ["1300 rpm", 9000], "points": 40},
               {"quantity": "frame_force", "rpm": [1300, 9000], "points": 40, "order": 2, "mount": "iso2"},
               {"quantity": "rms_output", "output": "y_acc", "speed": "20 m/s", "road": "B", "points": 300}],
              [{"quantity": "sag", "axis": "y", "max": "10 mm"}])
    assert s.constraints[0].quantity.unit == "m" and s.objectives[0].quantity.unit == "N"
    X = np.array([s.start(), s.start() + np.array([0.1, 0.02])])
    e = s.evaluate(X)
    rpm = np.linspace(1300, 9000, 40)
    f = np.geomspace(0.5, 80, 300)
    d = list(kaul.dofs)
    for k, p in enumerate(s.params(X)):
        r = kaul.engine_response(rpm, params=p)                 # one design at a time
        assert e.objectives[k, 0] == pytest.approx(r.frame_force.max(), rel=1e-10)
        two = list(r.orders).index(2.0)
        assert e.objectives[k, 1] == pytest.approx(r.force_magnitude("iso2_fx", "iso2_fy")[:, two].max(), rel=1e-10)
        # rms of the output y_acc is the rms acceleration of the DOF y, through another route
        assert e.objectives[k, 2] == pytest.approx(kaul.psd(f, 20.0, "B", params=p).rms[d.index("y")], rel=1e-8)
        # sag: K^-1 of the gravity load assembled by hand, isolator deflections in closed form
        v = dict(zip(kaul.parameter_names, p))
        M, _, K, _, _ = assemble(kaul.topology, v)
        t = np.array([1.0 if n in ("y", "y_f", "y_r", "y_p") else 0.0 for n in d])
        q = np.linalg.solve(K, -9.80665 * M @ t)
        y, th, yp, ga = (q[d.index(n)] for n in ("y", "theta", "y_p", "gamma"))
        sag = max(abs(yp + v[f"iso{i}_x"] * ga - (y + v[f"iso{i}_x"] * th)) for i in (1, 2))
        assert 10e-3 - e.margins[k, 0] == pytest.approx(sag, rel=1e-9)


def test_engine_quantities_are_checked(kaul):
    with pytest.raises(ConfigError) as info:
        study(kaul, objectives=[{"quantity": "frame_force", "rpm": [9000, 1300]}])
    assert info.value.key == "objectives[0].rpm"
    with pytest.raises(ConfigError) as info:
        study(kaul, objectives=[{"quantity": "frame_force", "rpm": [1300, 9000], "mount": "iso7"}])
    assert info.value.key == "objectives[0].mount"
    with pytest.raises(ConfigError) as info:
        study(kaul, objectives=[{"quantity": "rms_output", "output": "tyre_middle", "speed": 20, "road": "A"}])
    assert info.value.key == "objectives[0].output"
