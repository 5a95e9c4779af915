"""Hostile arguments to the analyses: every one is an InputError (or a ConfigError) naming the
argument, before any work; sizes are bounded by the machine's memory; results that overflow
are errors naming the input; named signals and points are built once per model."""
import re
import textwrap

import numpy as np
import pytest

from isoride.analysis import roads
from isoride.analysis.iso2631 import seat_psd
from isoride.analysis.roads import ISO8608, RoadSpectrum, Sinusoid
from isoride.core import points as points_module
from isoride.core.errors import ConfigError, InputError
from isoride.core.limits import MAX_WAVES, check_number
from isoride.kernels.system import default_grid
from isoride.model import load
from conftest import ROOT, cli


@pytest.fixture(scope="module")
def model():
    return load("kaul2019")


def one_line(text):
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in text, text
    return lines[0]


def config_with(tmp_path, extra="", replace=()):
    """kaul2019's config with lines replaced and TOML appended, as a file."""
    text = (ROOT / "models" / "kaul2019.toml").read_text()
    for old, new in replace:
        assert old in text
        text = text.replace(old, new, 1)
    path = tmp_path / "bike.toml"
    path.write_text(text + textwrap.dedent(extra))
    return path


# ------------------------------------------------------------------------ check_number

@pytest.mark.parametrize("value, kw, message", [
    (True, {}, "must be a number"), ("1", {}, "must be a number"), (None, {}, "must be a number"),
    (np.array([1.0]), {}, "must be a number"), (float("nan"), {}, "must be finite"),
    (float("inf"), {"lo": 0}, "must be at least 0"), (1.5, {"integer": True}, "must be an integer"),
    (-1, {"lo": 0, "integer": True}, "must be at least 0"), (11.0, {"lo": 0, "hi": 10, "unit": "m"},
                                                            "must be between 0 and 10 m"),
])
def test_check_number_names_the_argument_and_the_rule(value, kw, message):
    with pytest.raises(InputError, match=rf"^x {message}, got "):
        check_number(value, "x", **kw)


def test_check_number_returns_python_numbers():
    assert check_number(np.int64(3), "x", integer=True) == 3 and type(check_number(np.int64(3), "x", integer=True)) is int
    assert check_number(np.float32(0.5), "x") == 0.5 and type(check_number(2, "x")) is float
    assert check_number(10**30, "seed", 0, integer=True) == 10**30     # no float overflow on big integers


# ------------------------------------------------------------------------------ roads

@pytest.mark.parametrize("seed", [-1, 1.5, True, None, "1", np.array([1, 2])])
def test_a_road_seed_must_be_a_non_negative_integer(seed):
    with pytest.raises(InputError, match=r"^seed must be"):
        ISO8608("A", 20.0, seed=seed)


@pytest.mark.parametrize("n_waves", [0, -5, 2.5, True, None, 10**9, MAX_WAVES + 1])
def test_n_waves_is_refused_before_anything_is_allocated(n_waves):
    with pytest.raises(InputError, match=r"^n_waves must be"):
        ISO8608("A", 20.0, n_waves=n_waves)


def test_n_waves_that_do_not_fit_in_memory_are_refused_with_their_size(monkeypatch):
    monkeypatch.setenv("ISORIDE_MAX_BYTES", str(10**6))
    with pytest.raises(InputError, match=r"the road's 100000 waves \(n_waves\) would need 3\.81 MiB"):
        ISO8608("A", 20.0, n_waves=100_000)


def test_the_profile_in_small_blocks_is_the_profile(monkeypatch):
    road = ISO8608("B", 20.0, seed=3, n_waves=300)
    x = np.linspace(-2.0, 40.0, 777)
    n, amp, phase = road.components()
    arg = 2 * np.pi * np.multiply.outer(x, n) + phase
    monkeypatch.setattr(roads, "_BLOCK_ELEMENTS", 1000)         # 3 positions per block
    z, slope = road.profile(x)
    np.testing.assert_allclose(z, np.cos(arg) @ amp, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(slope, -np.sin(arg) @ (2 * np.pi * n * amp), rtol=1e-13, atol=1e-14)


@pytest.mark.parametrize("kw, name", [
    ({"n_min": "x"}, "n_min"), ({"n_max": np.inf}, "n_max"), ({"n_min": 1e-300}, "n_min"),
    ({"n_max": 1e300}, "n_max"), ({"n_min": 2.0, "n_max": 1.0}, "n_min < n_max"),
])
def test_road_wavenumbers_must_be_plausible(kw, name):
    with pytest.raises(InputError, match=re.escape(name)):
        ISO8608("A", 20.0, **kw)


@pytest.mark.parametrize("args, name", [
    ((1e300, 6.0, 17.0), "amplitude"), ((0.0, 6.0, 17.0), "amplitude"), (("x", 6.0, 17.0), "amplitude"),
    ((0.02, 1e-300, 17.0), "wavelength"), ((0.02, None, 17.0), "wavelength"), ((0.02, 6.0, 1e-300), "speed"),
])
def test_sinusoid_arguments_must_be_plausible(args, name):
    with pytest.raises(InputError, match=rf"^{name} must"):
        Sinusoid(*args)


@pytest.mark.parametrize("args, name", [
    ((1e300,), r"Gd\(n0\)"), (("x",), r"Gd\(n0\)"), ((1e-5, 1e3), "waviness"), ((1e-5, None), "waviness"),
])
def test_road_spectrum_arguments_must_be_plausible(args, name):
    with pytest.raises(InputError, match=rf"^{name} must"):
        RoadSpectrum(*args)


def test_a_road_spectrum_that_overflows_names_the_frequency(model):
    with pytest.raises(InputError, match=r"overflows at f_hz = 1e-300 Hz"):
        model.psd(np.array([1e-300, 1.0, 2.0]), 20.0, "A")


def test_psd_on_a_grid_that_overflows_the_road_is_status_2(capsys):
    rc, out, err = cli(capsys, "psd", "kaul2019", "--fmin", "1e-300", "--points", "10")
    assert rc == 2 and out == "" and "f_hz" in one_line(err)


# ------------------------------------------------------------------------------ engine

@pytest.mark.parametrize("rpm", [[1e300], [1e20], [0.5], [np.nan], [1000.0, -1.0]])
def test_implausible_engine_speeds_are_refused(model, rpm):
    with pytest.raises(InputError, match=r"^rpm must lie between 1 and 100000 rev/min"):
        model.engine_response(rpm)


@pytest.mark.parametrize("engine", ["single", 5, {}])
def test_engine_must_be_an_engine_spec(model, engine):
    with pytest.raises(InputError, match=r"^engine must be an EngineSpec"):
        model.engine_response([3000.0], engine=engine)


@pytest.mark.parametrize("argv", [["--rpm", "1e300"], ["--rpm", "1:1e300:3"], ["--rpm", "1000:2000:100000000000"]])
def test_engine_speeds_on_the_command_line_are_status_2(capsys, argv):
    rc, out, err = cli(capsys, "engine", "kaul2019", *argv)
    assert rc == 2 and out == "" and "--rpm" in one_line(err)


@pytest.mark.parametrize("replace, extra, key", [
    ((), "[[engine.orders]]\norder = 1e300\nfx = 1.0\n", "engine.orders[0].order"),
    ((), "[[engine.orders]]\norder = 0.5\nfx = 1e300\n", "engine.orders[0].fx"),
    ((), "[[engine.orders]]\norder = 0.5\nm = [1e300, \"90 deg\"]\n", "engine.orders[0].m"),
    ((('reciprocating_mass = "0.40 kg"', 'reciprocating_mass = "1e200 kg"'),), "", "engine.reciprocating_mass"),
    ((('crank_radius = "31 mm"', 'crank_radius = "1e200 m"'),), "", "engine.crank_radius"),
    ((("redline_rpm = 10500", "redline_rpm = 1e300"),), "", "engine.redline_rpm"),
])
def test_implausible_engine_tables_name_the_key(tmp_path, replace, extra, key):
    path = config_with(tmp_path, "\n" + extra, replace)
    with pytest.raises(ConfigError, match=re.escape(f"{path}: {key}: ")):
        load(path).engine


def test_an_engine_response_that_overflows_names_the_speed_and_order(model, monkeypatch):
    import isoride.analysis.engine as engine

    real = engine.signal_response

    def overflowing(model, f, rows, cols, p, route="auto", threads=None):
        H = real(model, f, rows, cols, p, route, threads)
        H[..., 3, 0, 0] = np.inf          # rpm index 1, order index 1 (two orders per speed)
        return H

    assert list(model.engine_response([2000.0, 3000.0]).orders) == [1.0, 2.0]
    monkeypatch.setattr(engine, "signal_response", overflowing)
    with pytest.raises(InputError, match=r"not finite at 3000 rpm, order 2 \(100 Hz\)"):
        model.engine_response([2000.0, 3000.0])
    P = np.tile(model.parameter_vector(), (3, 1))
    with pytest.raises(InputError, match=r"^parameter set 0: the response is not finite at 3000 rpm, order 2"):
        model.engine_response([2000.0, 3000.0], params=P, route="solve")


# --------------------------------------------------------------- transfer and named signals

@pytest.mark.parametrize("kw, name", [({"inputs": 5}, "inputs"), ({"outputs": 5}, "outputs"),
                                      ({"inputs": {"engine_fy": 1}}, "inputs"), ({"outputs": b"y"}, "outputs")])
def test_signal_names_must_be_names(model, kw, name):
    with pytest.raises(InputError, match=rf"^{name} must be a name or a list of names"):
        model.transfer(np.array([1.0, 2.0]), **kw)


def test_a_frequency_beyond_the_plausible_range_is_named(model):
    for call in (lambda f: model.transfer(f, inputs=["engine_fy"], outputs=["frame_fy"]),
                 lambda f: model.frf(f), lambda f: model.psd(f, 20.0, "A")):
        with pytest.raises(InputError, match=r"^f_hz must lie between 0 and 1e\+07 Hz, got up to 1e\+200 Hz"):
            call(np.array([1.0, 1e200]))


@pytest.mark.parametrize("command", [["transfer"], ["frf"], ["psd"]])
def test_an_overflowing_frequency_is_one_line_and_status_2(capsys, command):
    """Refused before the solve: no NumPy overflow warnings ahead of the error."""
    rc, out, err = cli(capsys, *command, "kaul2019", "--fmax", "1e300", "--points", "20")
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1 and "f_hz" in one_line(err), err


def _points_config(tmp_path, n):
    """kaul2019 with ``n`` points beside its own two (handlebar, footpegs): ``n + 2`` in all."""
    body = "".join(f'p{i} = ["{i} mm", "{-i} mm"]\n' for i in range(n))
    folder = tmp_path / f"n{n}"
    folder.mkdir()
    grips = 'handlebar = ["550 mm", "450 mm"]'
    return config_with(folder, replace=[(grips, body + grips)])


def test_the_engine_command_reads_each_point_once_per_model(tmp_path, monkeypatch, capsys):
    """Linear in the number of [points]: each point's two coordinates are read once per model
    (the isolated one and its rigid twin) however many outputs the points add."""
    paths = {n: _points_config(tmp_path, n) for n in (10, 40)}
    calls = {}
    real = points_module.parse_quantity

    def counting(*args, **kw):
        calls["n"] += 1
        return real(*args, **kw)

    monkeypatch.setattr(points_module, "parse_quantity", counting)
    for n, path in paths.items():
        calls["n"] = 0
        rc, out, err = cli(capsys, "engine", str(path), "--rpm", "2000:4000:3", "--json")
        assert rc == 0, err
        after_load = calls["n"]
        model = load(path)
        calls["n"] = 0
        r = model.engine_response([2000.0, 3000.0])
        assert len(r.outputs) == len(model.outputs) and f"p{n - 1}_ay" in r.outputs
        model.transfer(np.array([1.0, 2.0]))
        model.static()
        assert calls["n"] == 2 * (n + 2)        # one model: every point read once, in all three
        assert after_load <= 5 * 2 * (n + 2), after_load   # the command: the config check, two models


def test_select_keeps_the_first_of_repeated_names():
    from isoride.analysis.transfer import select

    assert select(["b", "a", "b"], ["a", "b", "c", "b"], "output") == [1, 0, 1]
    assert select(None, ["a", "b"], "output") == [0, 1]


# ------------------------------------------------------------------------------ statics

@pytest.mark.parametrize("loads, message", [
    ({"engine_m": "abc"}, r"^loads\['engine_m'\] must be a number"),
    ({"engine_m": np.nan}, r"^loads\['engine_m'\] must be finite"),
    ({"engine_m": np.inf}, r"^loads\['engine_m'\] must be finite"),
    ({"engine_m": [1, 2]}, r"^loads\['engine_m'\] must be a number"),
    ({"engine_m": True}, r"^loads\['engine_m'\] must be a number"),
    ({"engine_m": 1j}, r"^loads\['engine_m'\] must be a number"),
    ({"engine_m": 1e308, "engine_fy": 1e308}, r"^the static equilibrium is not finite: loads engine_m, engine_fy"),
    (5, r"^loads must be a dict"), ([("engine_m", 1.0)], r"^loads must be a dict"),
    ({"wheelie": 1.0}, r"^unknown input 'wheelie'"),
])
def test_static_loads_are_checked(model, loads, message):
    with pytest.raises(InputError, match=message):
        model.static(loads=loads)


def test_static_gravity_is_a_bool(model):
    with pytest.raises(InputError, match=r"^gravity must be True or False, got 'no'"):
        model.static(gravity="no")
    np.testing.assert_array_equal(model.static(gravity=np.bool_(False)).displacement, 0.0)


# ------------------------------------------------------------------------------ comfort

@pytest.mark.parametrize("seat, message", [
    ((0.1, 0.2, 0.3), r"^seat must be \(x, y\)"), ((0.1,), r"^seat must be \(x, y\)"),
    ((), r"^seat must be \(x, y\)"), (0.1, r"^seat must be \(x, y\)"), ("ab", r"^seat must be \(x, y\)"),
    ((None, 0.1), r"^seat\[0\] must be a number"), ((0.0, np.inf), r"^seat\[1\] must be"),
    ((0.0, 1e300), r"^seat\[1\] must be between -10 and 10 m"),
])
def test_the_seat_is_two_plausible_numbers(model, seat, message):
    with pytest.raises(InputError, match=message):
        model.comfort(20.0, seat=seat)


def test_comfort_on_one_frequency_is_refused(model):
    with pytest.raises(InputError, match=r"^f_hz must have at least two frequencies"):
        model.comfort(20.0, f_hz=[5.0])


def test_comfort_on_a_grid_from_0_hz_adds_the_first_trapezoid():
    """At 0 Hz the seat acceleration and its weighting vanish: the grid's first interval adds
    half its width times the weighted PSD at its upper end, per axis."""
    model = load("kaul2019")
    grid = np.linspace(0.0, 80.0, 801)
    full = model.comfort(20.0, "B", f_hz=grid)
    rest = model.comfort(20.0, "B", f_hz=grid[1:])
    _, G = seat_psd(model, 20.0, "B", f_hz=grid[1:])
    for axis, aw in full.weighted_rms.items():
        assert np.isfinite(aw)
        np.testing.assert_allclose(aw ** 2, rest.weighted_rms[axis] ** 2 + 0.5 * grid[1] * G[axis][0], rtol=1e-12)
    assert full.band_hz == (0.0, 80.0)


def test_speeds_below_walking_pace_are_refused(model):
    with pytest.raises(InputError, match=r"^speed must be between 0.1 and 200 m/s"):
        model.comfort(1e-300)


def test_comfort_default_grid_value_is_unchanged(model):
    """The default grid starts at 0.5 Hz: the value is the one of the paper's analyses."""
    f = default_grid()
    r = model.comfort(20.0, "A")
    _, G = seat_psd(model, 20.0, "A", f_hz=f)
    aw = {a: np.sqrt(np.trapezoid(g, f)) for a, g in G.items()}
    for axis in aw:
        np.testing.assert_allclose(r.weighted_rms[axis], aw[axis], rtol=1e-12)


# ------------------------------------------------------------------------------ model

def test_with_values_names_the_parameter(model):
    with pytest.raises(InputError, match=r"^iso1_kx must be a number, got 'x'"):
        model.with_values(iso1_kx="x")
    with pytest.raises(InputError, match=r"^iso1_kx must be finite"):
        model.with_values(iso1_kx=float("nan"))


def test_points_and_signals_are_read_only_and_built_once(model):
    assert model.outputs is model.outputs and model.inputs is model.inputs
    assert list(model.points) == ["seat", "handlebar", "footpegs"] and model.points["seat"] == tuple(model.seat)
    with pytest.raises(TypeError):
        model.points["handlebar"] = (0.5, 0.4)


def test_a_batch_results_csv_table_and_plot_are_refused_naming_the_batch(model):
    """A CSV, a table or a plot shows one parameter set: of a batch result each is an InputError
    saying so (they raised IndexError or TypeError, or wrote a row per set holding whole arrays);
    a PSD without values has no CSV."""
    pytest.importorskip("matplotlib").use("Agg")
    P = np.tile(model.parameter_vector(), (3, 1))
    P[1, 0] *= 1.1
    f = np.geomspace(1.0, 50.0, 6)
    batch = [(model.modal(params=P), ("csv_rows", "table", "plot")),
             (model.frf(f, params=P), ("csv_rows", "plot")),
             (model.frf(f, speed=20.0, params=P), ("csv_rows", "plot")),
             (model.psd(f, 20.0, "A", params=P), ("csv_rows", "plot")),
             (model.decoupling(params=P), ("csv_rows", "table", "mode_columns")),
             (model.time_response(np.linspace(0.0, 0.1, 21), Sinusoid(0.01, 6.0, 17.0), params=P), ("csv_rows", "plot"))]
    for result, methods in batch:
        for name in methods:
            with pytest.raises(InputError, match=r"one parameter set: this result holds a batch of 3; index its"):
                getattr(result, name)()
    with pytest.raises(InputError, match="rms_only=True: it has no values for a CSV"):
        model.psd(f, 20.0, "A", rms_only=True).csv_rows()
    batch_time = batch[-1][0]                                  # a batch's peaks are over time, per set
    np.testing.assert_array_equal(batch_time.to_dict()["peak_abs"], np.abs(batch_time.displacement).max(axis=1))
    header, rows = model.modal().csv_rows()                    # one set: a row per mode
    assert len(rows) == len(model.dofs) and all(np.ndim(x) == 0 for x in rows[0][1:-1])


def test_arguments_of_the_wrong_type_are_named(model):
    from isoride.analysis.comfort import comfort
    from isoride.studies.robust import robust

    with pytest.raises(InputError, match=r"powertrain must name distinct DOFs of y, theta.* got 3"):
        model.decoupling(powertrain=3)
    with pytest.raises(InputError, match=r"study must be a Study, a study file's path .* got 3"):
        robust(model, samples=4, study=3)
    with pytest.raises(InputError, match=r"comfort takes a Model .* not a LinearSystem"):
        comfort(model.system(), 20.0)


def test_a_set_that_leaves_a_motion_free_is_named(model):
    """A batch (or one params=) whose stiffness restrains nothing in some motion is refused as a
    config would be (check_restrained), naming the set: a swing arm at 90 degrees leaves the rear
    axle free fore-aft (it gave a 0 Hz mode and finite, meaningless responses)."""
    P = np.tile(model.parameter_vector(), (3, 1))
    P[2, model.parameter_names.index("alpha_sa")] = np.pi / 2
    for call in (lambda: model.modal(params=P), lambda: model.psd(np.geomspace(1, 20, 5), 20.0, params=P)):
        with pytest.raises(InputError, match=r"params\[2\]: the stiffness matrix is singular: nothing restrains a "
                                             r"motion of mostly x_r \(lowest mode"):
            call()
    with pytest.raises(InputError, match=r"^params: the stiffness matrix is singular"):
        model.modal(params=P[2])
    assert model.modal(params=P[:2]).undamped_hz.shape == (2, len(model.dofs))
    assert np.linalg.matrix_rank(model.matrices(params=P[2]).K) < len(model.dofs)    # its K can be looked at


def test_the_set_named_is_the_callers_whatever_the_chunks(model, monkeypatch, capsys):
    """The restraint check runs in chunks; the set it names is the caller's index, and a sweep
    names its own set and values before any chunk runs (they named a row of an inner chunk)."""
    import isoride.model as model_module

    monkeypatch.setattr(model_module, "RESTRAINT_CHUNK", 2)
    P = np.tile(model.parameter_vector(), (5, 1))
    P[3, model.parameter_names.index("alpha_sa")] = np.pi / 2
    with pytest.raises(InputError, match=r"^params\[3\]: the stiffness matrix is singular"):
        model.check_params(P)
    rc, out, err = cli(capsys, "sweep", "kaul2019", "--vary", "alpha_sa=1.5:1.5707963267948966:300")
    assert rc == 2 and out == "" and one_line(err).startswith(
        "isoride: error: sweep: set 293 (alpha_sa = 1.56938): the stiffness matrix is singular: nothing restrains")
