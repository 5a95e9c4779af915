"""The command line is a thin caller of the API: calibrate's config rewrite, the time grid of
``isoride time``, the DOFs of the sweep's summary, comfort's roads and the paper's test road
each live in one API function, and the CLI gives the API's numbers."""
import dataclasses
import json
import re
import shutil

import numpy as np
import pytest

import isoride
from conftest import ROOT, cli
from isoride.analysis.roads import PAPER_SINUSOID, RoadSpectrum, Sinusoid
from isoride.analysis.timeresp import DEFAULT_DT, DEFAULT_DURATION, time_grid
from isoride.core.config import load_config
from isoride.core.errors import ConfigError, InputError
from isoride.studies.calibrate import calibrate
from isoride.studies.targets import load_targets


@pytest.fixture(scope="module")
def model():
    return isoride.load("kaul2019")


# The paper's test road ------------------------------------------------------------------------

def test_the_paper_road_is_the_papers():
    # Kaul (2019), Section 3.1: 20 mm amplitude, 6 m wavelength, 17 m/s.
    assert (PAPER_SINUSOID.amplitude, PAPER_SINUSOID.wavelength, PAPER_SINUSOID.speed) == (0.02, 6.0, 17.0)
    assert PAPER_SINUSOID.frequency_hz == pytest.approx(17.0 / 6.0, rel=1e-15)


def test_the_paper_road_is_written_once_in_the_runtime():
    literal = re.compile(r"Sinusoid\(\s*0?\.020?\b|\(0?\.020?, 6\.0, 17\.0\)")
    hits = [p.relative_to(ROOT).as_posix() for p in (ROOT / "isoride").rglob("*.py")
            if literal.search(p.read_text(encoding="utf-8"))]
    assert hits == ["isoride/analysis/roads.py"]


def test_the_report_and_the_claims_use_the_paper_road(model, monkeypatch):
    from isoride.present.report import REPORT_SETTINGS
    from isoride.studies import reproduce

    assert REPORT_SETTINGS["sinusoid"] is PAPER_SINUSOID
    seen = []
    real = reproduce.time_response
    monkeypatch.setattr(reproduce, "time_response", lambda m, t, road: seen.append(road) or real(m, t, road))
    reproduce.paper_claims(model)
    assert seen == [PAPER_SINUSOID]


# isoride time: the road and the time grid -----------------------------------------------------

def test_time_grid_defaults(model):
    t = time_grid(model)
    assert (DEFAULT_DURATION, DEFAULT_DT) == (3.0, 5e-4)
    assert t.size == 6001 and t[0] == 0.0 and t[-1] == pytest.approx(3.0, abs=1e-12)
    assert np.allclose(np.diff(t), 5e-4, rtol=1e-9, atol=0)
    assert time_grid(model, 1.0, 2.5e-4).size == 4001
    assert time_grid(model, 1.0001, 2.5e-4)[-1] == pytest.approx(1.0, abs=1e-12)    # nearest multiple of dt


def test_time_grid_refuses_a_step_that_misses_the_highest_mode(model):
    M, C, K, *_ = model.matrices()
    f_top = float(np.sqrt(np.max(np.linalg.eigvals(np.linalg.solve(M, K)).real)) / (2 * np.pi))
    assert time_grid(model, 0.1, 0.5 / f_top * (1 - 1e-9)).size > 1        # half the period: accepted
    with pytest.raises(InputError, match=rf"dt = .* does not resolve the highest mode \({f_top:.1f} Hz\): "
                                         rf"dt must be at most {0.5 / f_top:.2g} s \(half its period\); "
                                         rf"{0.1 / f_top:.2g} s \(a tenth of it\) or less draws it well"):
        time_grid(model, 0.1, 0.5 / f_top * (1 + 1e-6))


def test_time_grid_checks_every_set_of_a_batch(model):
    P = np.tile(model.parameter_vector(), (2, 1))
    P[1, model.parameter_names.index("k_sa")] *= 4.0        # a stiffer swing arm: a higher top mode
    single = float(model.modal().undamped_hz.max())
    both = float(model.modal(params=P).undamped_hz.max())
    assert both > 1.2 * single
    dt = 0.5 / (1.1 * single)
    assert time_grid(model, 0.1, dt).size > 1
    with pytest.raises(InputError, match="does not resolve the highest mode"):
        time_grid(model, 0.1, dt, params=P)


@pytest.mark.parametrize("kw,message", [
    ({"dt": 0.0}, "dt must be positive"), ({"dt": -1e-3}, "dt must be positive"),
    ({"duration": float("nan")}, "duration must be finite"), ({"dt": "1e-3"}, "dt must be a number"),
    ({"duration": True}, "duration must be a number"), ({"duration": float("inf")}, "duration must be finite"),
])
def test_time_grid_refuses_bad_values(model, kw, message):
    with pytest.raises(InputError, match=message):
        time_grid(model, **kw)


def test_time_grid_refuses_a_record_too_big_before_any_work(model, monkeypatch):
    import isoride.analysis.modal as modal

    monkeypatch.setattr(modal, "modal", lambda *a, **k: pytest.fail("the modes were computed"))
    with pytest.raises(InputError, match=r"time response \(1e\+10 steps .* would need"):
        time_grid(model, 10.0, 1e-9)


def test_cli_time_gives_the_api_response_on_the_paper_road(capsys, model):
    rc, out, err = cli(capsys, "time", "kaul2019", "--duration", "0.5", "--json")
    assert rc == 0, err
    got = json.loads(out)
    t = time_grid(model, 0.5, 5e-4)
    ref = model.time_response(t, Sinusoid(0.02, 6.0, 17.0))
    assert np.array_equal(got["t"], t)
    assert np.allclose(got["displacement"], ref.displacement, rtol=1e-12, atol=1e-15)


def test_cli_time_replaces_only_what_is_given(capsys, model):
    rc, out, err = cli(capsys, "time", "kaul2019", "--duration", "0.2", "--speed", "12", "--wavelength", "4",
                       "--json")
    assert rc == 0, err
    ref = model.time_response(time_grid(model, 0.2), Sinusoid(0.02, 4.0, 12.0))
    assert np.allclose(json.loads(out)["displacement"], ref.displacement, rtol=1e-12, atol=1e-15)
    rc, _, err = cli(capsys, "time", "kaul2019", "--dt", "0.01")
    assert rc == 2 and "does not resolve the highest mode" in err


# isoride comfort: the road descriptions the API takes -----------------------------------------

def test_comfort_takes_a_class_name_or_a_spectrum(model):
    a = model.comfort(20.0, "b").to_dict()
    assert model.comfort(20.0, "B").to_dict() == a
    assert model.comfort(20.0, RoadSpectrum(64e-6, label="ISO 8608 class B")).to_dict() == a


@pytest.mark.parametrize("argv,road", [
    (["--road", "B"], "B"),
    (["--gd", "3e-5", "--waviness", "2.5"], RoadSpectrum(3e-5, 2.5)),
    ([], "A"),
])
def test_cli_comfort_is_the_api_comfort(capsys, model, argv, road):
    rc, out, err = cli(capsys, "comfort", "kaul2019", "--speed", "15", "--seat", "-0.1", "0.25", *argv, "--json")
    assert rc == 0, err
    ref = json.loads(json.dumps(model.comfort(15.0, road, seat=(-0.1, 0.25)).to_dict()))
    assert json.loads(out) == ref


# isoride sweep: the DOFs of the summary come from the model -----------------------------------

SWEEP = ["--vary", "k_f=0.8x:1.2x:3", "--points", "20", "--workers", "1"]


@pytest.mark.parametrize("name", ["kaul2019", "kaul2019-rigid"])
def test_cli_sweep_summary_names_every_dof_of_the_model(capsys, name):
    rc, out, err = cli(capsys, "sweep", name, *SWEEP)
    assert rc == 0, err
    named = re.findall(r"lowest rms (\S+):", out)
    assert named == list(isoride.load(name).dofs)


def test_cli_sweep_dofs_option(capsys):
    rc, out, err = cli(capsys, "sweep", "kaul2019", *SWEEP, "--dofs", "gamma,y", "--dofs", "x_r")
    assert rc == 0, err
    assert re.findall(r"lowest rms (\S+):", out) == ["gamma", "y", "x_r"]
    rc, out, err = cli(capsys, "sweep", "kaul2019-rigid", *SWEEP, "--dofs", "gamma")
    assert rc == 2 and "--dofs: unknown DOFs gamma; this model has y, theta" in err
    rc, out, err = cli(capsys, "sweep", "kaul2019", *SWEEP, "--dofs", "y", "--json")
    assert rc == 2 and "--dofs" in err and "--json" in err


def test_sweep_best_names_an_unknown_dof(model):
    from isoride.studies.sweep import parse_varied, sweep

    r = sweep(model, parse_varied(model, ["k_f=0.8x:1.2x:3"]), np.geomspace(0.5, 50, 20), 20.0, local="process")
    assert r.best("y") in range(3)
    with pytest.raises(InputError, match="unknown DOF 'q'"):
        r.best("q")


# isoride calibrate: the config rewrite --------------------------------------------------------

@pytest.fixture(scope="module")
def fit():
    return calibrate(isoride.load("kaul2019"), load_targets("paper-table1"), ["c_tf", "iso1_cx=iso2_cx"], starts=1)


def test_write_config_writes_the_fitted_values(tmp_path, fit):
    src, twin = tmp_path / "bike.toml", tmp_path / "bike-rigid.toml"
    shutil.copy(ROOT / "models" / "kaul2019.toml", src)
    shutil.copy(ROOT / "models" / "kaul2019-rigid.toml", twin)
    before = load_config(twin).values
    out = tmp_path / "fitted.toml"
    assert fit.write_config(out, src, rigid_twin=twin) == [out, twin]
    got, rigid = load_config(out).values, load_config(twin).values
    fitted = {"c_tf": fit.values["c_tf"], "iso1_cx": fit.values["iso1_cx"], "iso2_cx": fit.values["iso1_cx"]}
    base = load_config(src).values
    for name, value in got.items():
        assert value == pytest.approx(fitted.get(name, base[name]), rel=5e-6), name   # six digits written
    for name, value in rigid.items():                                                 # no isolators here
        assert value == pytest.approx(fitted["c_tf"] if name == "c_tf" else before[name], rel=5e-6), name
    text = out.read_text(encoding="utf-8")
    assert text.count("[fitted] to Kaul (2019), Table 1 and Section 3.1 (isoride calibrate)") >= 2
    assert "tied iso1_cx=iso2_cx" in text
    assert text == fit.config_text(src)


def test_write_config_defaults_to_the_models_file_and_renders_all_first(tmp_path, fit):
    assert fit.config == str(ROOT / "models" / "kaul2019.toml")
    assert fit.config_text() == fit.config_text("kaul2019")
    out = tmp_path / "fitted.toml"
    with pytest.raises(ConfigError, match="missing.toml"):
        fit.write_config(out, rigid_twin=tmp_path / "missing.toml")
    assert not out.exists()                           # nothing written half
    with pytest.raises(InputError, match="not read from a file"):
        dataclasses.replace(fit, config="<config>").config_text()


def test_cli_calibrate_writes_what_the_api_writes(capsys, tmp_path, fit):
    src, out = tmp_path / "bike.toml", tmp_path / "fitted.toml"
    shutil.copy(ROOT / "models" / "kaul2019.toml", src)
    rc, stdout, err = cli(capsys, "calibrate", str(src), "--targets", "paper-table1", "--free", "c_tf,iso1_cx=iso2_cx",
                          "--starts", "1", "--out", str(out))
    assert rc == 0, err
    assert stdout.rstrip().endswith(f"wrote {out}")
    assert out.read_text(encoding="utf-8") == fit.config_text(src)
