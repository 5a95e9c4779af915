"""Calibration: a synthetic round trip, determinism, the paper fit's residuals pinned, and
bad targets rejected with a clear message."""
import json

import numpy as np
import pytest

import isoride
from conftest import ISORIDE, ROOT, run
from isoride.studies.calibrate import _Problem, calibrate
from isoride.core.config import load_config
from isoride.core.errors import ConfigError, InputError
from isoride.studies.targets import Target, TargetSet, load_targets

PAPER_TARGETS = ROOT / "models" / "targets" / "paper-table1.toml"


@pytest.fixture(scope="module")
def paper_model():
    return isoride.load("kaul2019")


def synthetic_targets(model):
    r = model.modal()
    return TargetSet("synthetic", "synthetic", tuple(
        Target("isolated", k, f"mode {k + 1}", tuple(np.abs(r.mode_shapes[k])),
               {"undamped_hz": r.undamped_hz[k], "damped_hz": r.damped_hz[k],
                "damping_ratio": r.damping_ratio[k]}) for k in range(len(r.undamped_hz))))


def test_synthetic_round_trip_recovers_the_parameters(paper_model):
    truth = {"c_f": 700.0, "iso1_cy": 450.0, "k_sa": 2.0e8}
    targets = synthetic_targets(paper_model.with_values(**truth))
    # Forget them: start from the shipped values, which differ from the truth by 10-30 %.
    res = calibrate(paper_model, targets, list(truth), starts=2, seed=3)
    for p in res.parameters:
        assert p["fitted"] == pytest.approx(truth[p["name"]], rel=1e-5), p
        assert p["identified"], p
    assert max(abs(t["rel_error"]) for t in res.targets) < 1e-7


def test_same_seed_same_result(paper_model):
    targets = synthetic_targets(paper_model.with_values(c_r=900.0))
    a = calibrate(paper_model, targets, ["c_r", "c_tr"], starts=3, seed=11)
    b = calibrate(paper_model, targets, ["c_r", "c_tr"], starts=3, seed=11)
    assert [p["fitted"] for p in a.parameters] == [p["fitted"] for p in b.parameters]
    assert a.best_start == b.best_start


def test_a_parameter_the_targets_cannot_see_is_not_identified(paper_model):
    """Only the sum of the two isolators' fore-aft dampers shapes the fore-aft mode."""
    targets = synthetic_targets(paper_model)
    res = calibrate(paper_model, targets, ["iso1_cx", "iso2_cx", "m"], starts=2)
    by = {p["name"]: p for p in res.parameters}
    assert not by["iso1_cx"]["identified"] and not by["iso2_cx"]["identified"]
    assert by["m"]["identified"]


def evaluate_shipped(model):
    prob = _Problem(model, load_targets(PAPER_TARGETS), ["c_f"])
    return prob.evaluate(prob.to_x(prob.start), strict=True)


def test_shipped_paper_fit_meets_the_acceptance_bounds(paper_model):
    rows = evaluate_shipped(paper_model)
    err = {}
    for t, q, got, _ in rows:
        err.setdefault((t.twin, q), []).append((t.description, got / t.values[q] - 1))
    assert max(abs(e) for _, e in err["isolated", "undamped_hz"]) < 0.01
    assert max(abs(e) for _, e in err["isolated", "damping_ratio"]) < 0.05
    assert max(abs(e) for _, e in err["isolated", "damped_hz"]) < 0.03
    rigid = dict(err["rigid", "undamped_hz"])
    for d in ("Rear unsprung hop", "Front unsprung hop", "Rear unsprung fore-aft"):
        assert abs(rigid[d]) < 0.01, d
    assert abs(rigid["Sprung mass bounce"]) < 0.05
    assert rigid["Sprung mass pitch"] < -0.99            # 915.71 Hz: not reproduced, reported


def test_rigid_twin_config_carries_the_same_fitted_values():
    iso, rig = load_config("kaul2019").values, load_config("kaul2019-rigid").values
    for name, value in rig.items():
        assert iso[name] == pytest.approx(value, rel=1e-5), name


def write(tmp_path, text):
    p = tmp_path / "targets.toml"
    p.write_text(text)
    return p


def test_target_that_names_no_body_motion(tmp_path, paper_model):
    p = write(tmp_path, '[[mode]]\ndescription = "Steering wobble"\nundamped_hz = 8.0\n')
    with pytest.raises(InputError, match=r"mode\[0\] .*names no body motion"):
        calibrate(paper_model, load_targets(p), ["c_f"], starts=1)


def test_target_for_a_dof_the_rigid_twin_lacks(tmp_path, paper_model):
    p = write(tmp_path, '[[rigid_mode]]\ndescription = "Powertrain pitch"\nundamped_hz = 8.0\n')
    with pytest.raises(InputError, match=r"names gamma, which this model does not have"):
        calibrate(paper_model, load_targets(p), ["c_f"], starts=1)


def test_target_shape_that_matches_no_mode(tmp_path, paper_model):
    p = write(tmp_path, '[[mode]]\nshape = [1, -1, 1, -1, 1, -1, 1, -1]\nundamped_hz = 8.0\n')
    with pytest.raises(InputError, match=r"matches no mode of the model \(best MAC 0\.\d+"):
        calibrate(paper_model, load_targets(p), ["c_f"], starts=1)


@pytest.mark.parametrize("body,message", [
    ('undamped_hz = -3.0', r"mode\[0\]\.undamped_hz: a frequency must be positive"),
    ('damped_hz = 3.0\ndamping_ratio = 1.2', r"mode\[0\]\.damping_ratio: 1\.2 >= 1 means no oscillation"),
    ('damping_ratio = -0.1', r"must not be negative"),
    ('undamped_hz = "fast"', r"mode\[0\]\.undamped_hz: a bare number in Hz or a value with its unit \('1\.59 Hz'\)"),
    ('undamped_hz = "3 kg"', r"a value with its unit .*'kg' is not a unit of Hz"),
    ('damping_ratio = "0.1"', r"mode\[0\]\.damping_ratio: must be a finite number \(a ratio, no unit\)"),
    ('colour = 3', r"mode\[0\]\.colour: unknown key"),
])
def test_bad_target_values(tmp_path, body, message):
    p = write(tmp_path, f'[[mode]]\ndescription = "Front unsprung hop"\n{body}\n')
    with pytest.raises(ConfigError, match=message) as info:
        load_targets(p)
    assert str(p) in str(info.value)


def test_a_target_frequency_may_carry_its_unit(tmp_path):
    bare = load_targets(write(tmp_path, '[[mode]]\ndescription = "Front unsprung hop"\nundamped_hz = 18.16\n'))
    (tmp_path / "u").mkdir()
    united = load_targets(write(tmp_path / "u", '[[mode]]\ndescription = "Front unsprung hop"\n'
                                                'undamped_hz = "0.01816 kHz"\n'))
    assert united.targets[0].values["undamped_hz"] == pytest.approx(bare.targets[0].values["undamped_hz"], rel=1e-15)


def test_cli_calibrate_writes_a_loadable_config(tmp_path):
    src = tmp_path / "bike.toml"
    src.write_text((ROOT / "models" / "kaul2019.toml").read_text())
    targets = write(tmp_path, "\n".join([
        '[[mode]]', 'description = "Front unsprung hop"', 'undamped_hz = 18.16', 'damping_ratio = 0.5',
        '[[mode]]', 'description = "Rear unsprung hop with some powertrain pitch"', 'damping_ratio = 0.6', '']))
    out = tmp_path / "fitted.toml"
    r = run([*ISORIDE, "calibrate", str(src), "--targets", str(targets), "--free", "c_tf,c_tr",
             "--starts", "2", "--out", str(out), "--json"])
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    fitted = {p["name"]: p["fitted"] for p in res["parameters"]}
    cfg = load_config(out)
    assert cfg.values["c_tf"] == pytest.approx(fitted["c_tf"], rel=1e-5)
    assert "[fitted]" in out.read_text()
    zeta = {t["description"]: t["fitted"] for t in res["targets"] if t["quantity"] == "damping_ratio"}
    assert zeta["Front unsprung hop"] == pytest.approx(0.5, rel=1e-4)


def test_a_config_written_to_another_folder_keeps_its_files(tmp_path):
    """calibrate --out into another folder rewrites the config's relative paths (the base it
    extends, a profile's file) to hold from there: the written config loads and runs the case."""
    src_dir, out_dir = tmp_path / "bikes", tmp_path / "fits" / "today"
    src_dir.mkdir()
    (tmp_path / "base.toml").write_text((ROOT / "models" / "kaul2019.toml").read_text())
    (src_dir / "road.csv").write_text("x (m),z (mm)\n0,0\n1,10\n2,0\n")
    src = src_dir / "my.toml"
    src.write_text('[model]\nextends = "../base.toml"\nname = "my"\n\n'
                   '[load_cases]\nroad = { kind = "profile", file = "road.csv", speed = "15 m/s" }\n')
    out = out_dir / "fitted.toml"
    r = run([*ISORIDE, "calibrate", str(src), "--targets", str(PAPER_TARGETS), "--free", "c_f,c_r",
             "--starts", "1", "--out", str(out)])
    assert r.returncode == 0, r.stderr
    text = out.read_text()
    assert 'extends = "../../base.toml"' in text and 'file = "../../bikes/road.csv"' in text
    r = isoride.load(out).event("road")                       # the profile read from its own folder
    assert r.case.startswith("road profile road.csv (3 points") and np.all(np.isfinite(r.outputs["iso1_dy"]))


def test_cli_calibrate_unknown_free_parameter(tmp_path):
    out = tmp_path / "x.toml"
    r = run([*ISORIDE, "calibrate", "kaul2019", "--targets", str(PAPER_TARGETS), "--free", "c_q",
             "--out", str(out)])
    assert r.returncode == 2 and "unknown c_q" in r.stderr and not out.exists()


def test_reproduction_page_is_current():
    from isoride.studies.reproduce import reproduction_page

    assert (ROOT / "docs" / "reproduction.md").read_text() == reproduction_page("kaul2019")


def test_search_bounds_come_from_the_spec(paper_model):
    """Each free parameter is searched within its own identification bounds: the shipped fit's
    free parameters keep the ranges it was made with, and a tied group takes the tighter one."""
    from isoride.studies.calibrate import search_bounds

    groups = [("c_f",), ("iso1_cx", "iso2_cx"), ("k_sa",), ("alpha_sa",), ("m",), ("I_p",), ("sa_x",), ("p",)]
    lo, hi, log = search_bounds(paper_model.parameters, groups)
    assert list(zip(lo, hi)) == [(1.0, 1e5), (1.0, 1e5), (1e2, 1e10), (-np.pi / 4, np.pi / 4), (1e-2, 1e4),
                                 (1e-3, 1e3), (-2.0, 2.0), (0.2, 5.0)]
    assert list(log) == [True, True, True, False, True, True, False, False]
    with pytest.raises(InputError, match=r"tied parameters c_f=k_f are of different kinds \(damping, stiffness\)"):
        search_bounds(paper_model.parameters, [("c_f", "k_f")])


def test_free_parameters_are_a_list_or_a_string_as_on_the_command_line():
    """calibrate()'s free parameters: a list of names, or the command line's comma-separated
    string, read alike; anything else, and an unknown name, refused in words that fit a call
    (not a command-line flag)."""
    from isoride.studies.calibrate import parse_free

    assert parse_free("c_f, c_r,iso1_cx=iso2_cx") == parse_free(["c_f", "c_r", "iso1_cx=iso2_cx"]) == [
        ("c_f",), ("c_r",), ("iso1_cx", "iso2_cx")]
    with pytest.raises(InputError, match=r"free parameters: expected parameter names .* got 3"):
        parse_free(3)
    with pytest.raises(InputError, match=r"free parameters: expected parameter names .* got \['c_f', 2\]"):
        parse_free(["c_f", 2])
    from isoride.studies.calibrate import _Problem

    model = isoride.load("kaul2019")
    targets = synthetic_targets(model)
    with pytest.raises(InputError, match=r"^free parameters: none named; give kernel parameter names"):
        _Problem(model, targets, "")                          # it said "name each parameter once"
    with pytest.raises(InputError, match=r"^free parameters: c_f named more than once; name each parameter once$"):
        _Problem(model, targets, "c_f,c_r=c_f")


def test_calibration_refuses_an_invalid_start(paper_model):
    import dataclasses

    cfg = paper_model.config
    with pytest.raises(InputError, match=r"m_f \(front_unsprung\.mass\) = -1 kg: must be positive"):
        bad = isoride.Model(dataclasses.replace(cfg, values={**cfg.values, "m_f": -1.0}))   # refused here
        calibrate(bad, synthetic_targets(paper_model), ["c_f"], starts=1)


def test_very_stiff_isolators_near_the_papers_rigid_column_as_the_docs_state():
    """README and docs/reproduction.md: the isolated model's isolator stiffnesses x1.43e6 (past a
    config's plausible range, so on the generated matrices) give 1.65, 16.91, 18.15, 580.66 and
    915.0 Hz, as stated to their printed digits; each within 0.4 % of the paper's rigid-mount
    column (1.65, 16.85, 18.15, 580.85, 915.71 Hz), the claim those numbers support."""
    import scipy.linalg

    from generated import paper_iso2

    model = isoride.load("kaul2019")
    p = model.parameter_vector().copy()
    for j, name in enumerate(model.parameter_names):
        if name.startswith("iso") and name.endswith(("_kx", "_ky")):
            p[j] *= 1.43e6
    mats = paper_iso2.matrices(p)
    hz = np.sqrt(np.sort(scipy.linalg.eigh(mats.K, mats.M, eigvals_only=True))) / (2 * np.pi)
    np.testing.assert_allclose(hz[:4], [1.65, 16.91, 18.15, 580.66], atol=0.005)
    assert hz[4] == pytest.approx(915.0, abs=0.05)
    np.testing.assert_allclose(hz[:5], [1.65, 16.85, 18.15, 580.85, 915.71], rtol=4e-3)     # the paper's
