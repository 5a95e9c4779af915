"""FMU export: FMPy as the client, against the time response, closed forms and SciPy."""
import ctypes
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest

import isoride
from isoride.analysis.roads import Sinusoid
from isoride.cli.main import main as cli
from isoride.core.errors import ConfigError, IsorideError
from isoride.export import fmu as F

fmpy = pytest.importorskip("fmpy")
from fmpy.validation import validate_fmu  # noqa: E402

INPUTS = ("road_front", "road_rear", "road_front_rate", "road_rear_rate", "engine_fx", "engine_fy", "engine_m")
pytestmark = pytest.mark.slow        # every test here compiles C


@pytest.fixture(scope="module")
def model():
    return isoride.load("kaul2019")


@pytest.fixture(scope="module")
def fmus(model, tmp_path_factory):
    folder = tmp_path_factory.mktemp("fmu")
    return {kind: F.build_fmu(model, folder / f"kaul2019-{kind}.fmu", kind=kind) for kind in ("cs", "me")}


def signals(t, u, rate, engine=None):
    sig = np.zeros(t.size, dtype=[("time", float), *((n, float) for n in INPUTS)])
    sig["time"] = t
    sig["road_front"], sig["road_rear"] = u[:, 0], u[:, 1]
    sig["road_front_rate"], sig["road_rear_rate"] = rate[:, 0], rate[:, 1]
    if engine is not None:
        sig["engine_fx"], sig["engine_fy"], sig["engine_m"] = engine.T
    return sig


def state_form(model, params=None):
    """A, B of x' = A x + B w, w = (u, r, engine), assembled here from the NumPy kernel's
    matrices and loads."""
    p = model.parameter_vector() if params is None else params
    M, C, K, Kh, Ch = model.matrices(p)
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    B = np.vstack([np.zeros((n, 7)), Minv @ np.hstack([Kh, Ch, model.kernel.module.loads(p)])])
    return A, B


def output_form(model):
    """y = Cx x + Dw w from the NumPy kernel's output matrices (y = Cq q + Cv qd + Ca qdd + Du u
    + Dud ud), with qdd from state_form."""
    from isoride.core.points import sprung_points

    A, B = state_form(model)
    n = len(model.dofs)
    pts = np.array(list(sprung_points(model.config).values()), float).reshape(-1, 2)
    Cq, Cv, Ca, Du, Dud = model.kernel.module.outputs(model.parameter_vector(), pts)
    Cx = np.hstack([Cq, Cv]) + Ca @ A[n:]
    Dw = Ca @ B[n:] + np.hstack([Du[:, :2], Dud[:, :2], Du[:, 2:]])
    return Cx, Dw


def ramp_closed_form(A, B, w0, w1, t):
    """x(t) from rest for w = w0 + w1 t: particular solution p + q t plus e^(At)(-p), e^(At)
    by eigendecomposition."""
    q = -np.linalg.solve(A, B @ w1)
    p = np.linalg.solve(A, q - B @ w0)
    lam, V = np.linalg.eig(A)
    eAt = (V * np.exp(lam * t)) @ np.linalg.inv(V)
    return (p + q * t - eAt @ p).real


def test_validates(fmus):
    for path in fmus.values():
        assert validate_fmu(str(path)) == []


def test_model_description(model, fmus):
    with zipfile.ZipFile(fmus["cs"]) as z:
        names = z.namelist()
        root = ET.fromstring(z.read("modelDescription.xml"))
    assert f"binaries/{fmpy.platform}/kaul2019{fmpy.sharedLibraryExtension}" in names
    variables = {v.get("name"): v for v in root.iter("ScalarVariable")}
    values = model.parameter_vector()
    for p, value in zip(model.parameters, values):
        v = variables[p.name]
        real = v.find("Real")
        assert (v.get("causality"), v.get("variability")) == ("parameter", "tunable")
        assert real.get("unit") == p.unit and float(real.get("start")) == value
        assert v.get("description") == p.description
    for name in INPUTS:
        assert variables[name].get("causality") == "input"
    for sig in model.outputs:
        v = variables[sig.name]
        assert v.get("causality") == "output" and v.find("Real").get("unit") == sig.unit
    assert "seat_ay" in variables and "iso2_fy" in variables
    units = {u.get("name"): u.find("BaseUnit").attrib for u in root.iter("Unit")}
    assert units["N*s/m"] == {"kg": "1", "s": "-1"}
    assert units["kg*m^2"] == {"kg": "1", "m": "2"}
    assert units["rad/s²"] == {"rad": "1", "s": "-2"} and units["m/s²"] == {"m": "1", "s": "-2"}
    assert units["N*m"] == {"kg": "1", "m": "2", "s": "-2"}


def test_kelvin_voigt_has_no_mount_states(model, fmus):
    """Without frequency-dependent mounts the state is [q, qd] and no variable is local."""
    for path in fmus.values():
        assert [v.name for v in fmpy.read_model_description(str(path)).modelVariables if v.causality == "local"] == []
    assert fmpy.read_model_description(str(fmus["me"])).numberOfContinuousStates == 2 * len(model.dofs)


def sinusoid_case(model, dt=1e-3, duration=3.0):
    """The paper's road (20 mm, 6 m, 17 m/s), each rate the slope to the next sample."""
    road = Sinusoid(0.02, 6.0, 17.0)
    t = np.arange(0.0, duration + dt / 2, dt)
    u, _ = road.inputs(t, model.wheelbase)
    slope = np.diff(u, axis=0) / np.diff(t)[:, None]
    return road, t, u, np.vstack([slope, slope[-1]])


def test_cosimulation_reproduces_time_response(model, fmus):
    road, t, u, slope = sinusoid_case(model)
    ref = model.time_response(t, road)
    outputs = [*model.dofs, *(f"{d}_acc" for d in model.dofs)]
    res = fmpy.simulate_fmu(str(fmus["cs"]), stop_time=t[-1], output_interval=t[1], input=signals(t, u, slope),
                            output=outputs)
    assert np.allclose(res["time"], t, rtol=0, atol=1e-12)
    for i, d in enumerate(model.dofs):
        err = np.abs(res[d] - ref.displacement[:, i]).max() / np.abs(ref.displacement[:, i]).max()
        assert err <= 1e-9, (d, err)             # bounce and pitch to 1e-6 asked; about 1e-13 seen
    # accelerations at each sample: the state there, the height there, the rate of the step before
    A, B = state_form(model)
    n = len(model.dofs)
    x = np.hstack([ref.displacement, ref.velocity])
    w = np.hstack([u, np.vstack([np.zeros((1, 2)), slope[:-1]]), np.zeros((t.size, 3))])
    acc = (x @ A.T + w @ B.T)[:, n:]
    got = np.stack([res[f"{d}_acc"] for d in model.dofs], -1)
    assert np.abs(got[1:] - acc[1:]).max() <= 1e-6 * np.abs(acc).max()


def test_named_outputs_on_the_road(model, fmus):
    """Isolator, frame, tyre forces and the seat acceleration (C kernel in the FMU) against the
    NumPy kernel's output matrices applied to the time response."""
    road, t, u, slope = sinusoid_case(model, dt=2e-3, duration=1.0)
    ref = model.time_response(t, road)
    names = ["iso1_fy", "iso2_fx", "frame_fy", "frame_m", "swingarm_force", "tyre_rear", "susp_front",
             "seat_ax", "seat_ay"]
    res = fmpy.simulate_fmu(str(fmus["cs"]), stop_time=t[-1], output_interval=t[1],
                            input=signals(t, u, slope), output=names)
    Cx, Dw = output_form(model)
    all_names = [s.name for s in model.outputs]
    x = np.hstack([ref.displacement, ref.velocity])
    w = np.hstack([u, np.vstack([np.zeros((1, 2)), slope[:-1]]), np.zeros((t.size, 3))])
    y = x @ Cx.T + w @ Dw.T
    for name in names:
        r = y[1:, all_names.index(name)]
        assert np.abs(res[name][1:] - r).max() <= 1e-7 * np.abs(r).max(), name


def test_engine_force(model, fmus):
    """A constant engine force from rest: the closed form, and the static deflection K^-1 B F
    after the transient."""
    F = np.array([40.0, 120.0, -15.0])
    n = len(model.dofs)
    A, B = state_form(model)
    for T in (0.3, 30.0):
        t = np.array([0.0, T])
        res = fmpy.simulate_fmu(str(fmus["cs"]), stop_time=T, output_interval=T,
                                input=signals(t, np.zeros((2, 2)), np.zeros((2, 2)), np.tile(F, (2, 1))),
                                output=[*model.dofs, "frame_fy"])
        got = np.array([res[d][-1] for d in model.dofs])
        x = ramp_closed_form(A, B, np.r_[0, 0, 0, 0, F], np.zeros(7), T)[:n]
        assert np.abs(got - x).max() <= 1e-9 * np.abs(x).max()
    M, C, K, Kh, Ch = model.matrices()
    static = np.linalg.solve(K, model.kernel.module.loads(model.parameter_vector()) @ F)
    assert np.abs(got - static).max() <= 1e-6 * np.abs(static).max()


@pytest.mark.parametrize("T", [0.5, 2.0])
def test_one_step_is_exact_for_a_ramp(model, fmus, T):
    c = np.array([0.01, -0.004])
    t = np.array([0.0, T])
    res = fmpy.simulate_fmu(str(fmus["cs"]), stop_time=T, output_interval=T,
                            input=signals(t, np.outer(t, c), np.tile(c, (2, 1))), output=list(model.dofs))
    assert res.size == 2
    A, B = state_form(model)
    x = ramp_closed_form(A, B, np.r_[0, 0, c, 0, 0, 0], np.r_[c, 0, 0, 0, 0, 0], T)[:len(model.dofs)]
    got = np.array([res[d][-1] for d in model.dofs])
    assert np.abs(got - x).max() <= 1e-9 * np.abs(x).max()


@pytest.mark.parametrize("rates_set", [True, False])
def test_input_derivatives(model, fmus, rates_set):
    """canInterpolateInputs: the heights with their derivative set give the ramp, the rate inputs
    set to the slope too or left at 0 (a height's derivative is its rate: it moves the tyre's
    damper as well; the dampers once read a rate of 0, 15 % of the peak off)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmus["cs"]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmus["cs"])),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="ramp")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    c, h = np.array([0.01, -0.004]), 0.05
    for k in range(10):
        slave.setReal([vr[n] for n in INPUTS[:4]], [*(c * k * h), *(c if rates_set else (0.0, 0.0))])
        slave.setRealInputDerivatives([vr["road_front"], vr["road_rear"]], [1, 1], list(c))
        slave.doStep(k * h, h)
    got = np.array(slave.getReal([vr[d] for d in model.dofs]))
    slave.terminate()
    slave.freeInstance()
    A, B = state_form(model)
    x = ramp_closed_form(A, B, np.r_[0, 0, c, 0, 0, 0], np.r_[c, 0, 0, 0, 0, 0], 10 * h)[:len(model.dofs)]
    assert np.abs(got - x).max() <= 1e-9 * np.abs(x).max()


def test_tunable_parameter(model, fmus):
    road, t, u, slope = sinusoid_case(model, dt=2e-3, duration=1.5)
    k_f = 1.6 * model.config.values["k_f"]
    ref = model.with_values(k_f=k_f).time_response(t, road)
    base = model.time_response(t, road)
    res = fmpy.simulate_fmu(str(fmus["cs"]), stop_time=t[-1], output_interval=t[1], input=signals(t, u, slope),
                            output=["y", "y_f"], start_values={"k_f": k_f})
    for i, d in ((0, "y"), (2, "y_f")):
        scale = np.abs(ref.displacement[:, i]).max()
        assert np.abs(res[d] - ref.displacement[:, i]).max() <= 1e-6 * scale
        assert np.abs(base.displacement[:, i] - ref.displacement[:, i]).max() > 1e-3 * scale


def test_model_exchange_derivatives(model, fmus):
    """The ME unit's derivatives and accelerations against x' = A x + B w at random points."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model

    md = read_model_description(str(fmus["me"]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Model(guid=md.guid, unzipDirectory=extract(str(fmus["me"])),
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    k_sa = 0.7 * model.config.values["k_sa"]
    fmu.setReal([vr["k_sa"]], [k_sa])
    fmu.exitInitializationMode()
    fmu.enterEventMode()
    fmu.newDiscreteStates()
    fmu.enterContinuousTimeMode()
    tuned = model.with_values(k_sa=k_sa)
    A, B = state_form(tuned)
    Cx, Dw = output_form(tuned)
    names = [s.name for s in model.outputs]
    n = len(model.dofs)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, w = rng.normal(size=2 * n) * 1e-2, rng.normal(size=7) * np.r_[[1e-2] * 4, [50.0] * 3]
        fmu.setContinuousStates((ctypes.c_double * (2 * n))(*x), 2 * n)
        fmu.setReal([vr[name] for name in INPUTS], list(w))
        dx = (ctypes.c_double * (2 * n))()
        fmu.getDerivatives(dx, 2 * n)
        dx = np.array(dx)
        ref = A @ x + B @ w
        assert np.abs(dx - ref).max() <= 1e-10 * np.abs(ref).max()
        acc = np.array(fmu.getReal([vr[f"{d}_acc"] for d in model.dofs]))
        assert np.abs(acc - ref[n:]).max() <= 1e-10 * np.abs(ref).max()
        y = np.array(fmu.getReal([vr[name] for name in names]))
        yref = Cx @ x + Dw @ w
        scale = np.abs(Cx) @ np.abs(x) + np.abs(Dw) @ np.abs(w)        # per output, in its unit
        assert np.all(np.abs(y - yref) <= 1e-10 * scale)
    fmu.terminate()
    fmu.freeInstance()


@pytest.mark.parametrize("c", [(0.01, -0.004), (0.01, 0.0)], ids=["both ramps", "front ramp"])
@pytest.mark.parametrize("rtol", [1e-8, 1e-10])
def test_model_exchange_simulates(model, fmus, c, rtol):
    """The model-exchange unit under FMPy's CVode against SciPy's ZOH lsim, the held input given
    as the staircase it is (each jump a repeated time row: FMPy stops there as at an input event
    and restarts CVode; a two-row table, changed only at output points without an event, took
    effect late by up to 1.4 % of a step, about 2e-4 of the peak whatever the rtol). CVode holds
    each step's local error to rtol; its global error over 50 restarted intervals of a stable
    linear system is some tens to hundreds of rtol (40 to 185 here): 1000 rtol of the peak."""
    from scipy import signal

    c, T, h = np.array(c), 0.5, 0.01
    t = np.arange(0.0, T + h / 2, h)
    ts = np.repeat(t, 2)[1:-1]                          # 0, h, h, 2h, 2h, ..., T
    held = np.repeat(np.outer(t, c)[:-1], 2, axis=0)    # the height held over [t_k, t_k+1)
    res = fmpy.simulate_fmu(str(fmus["me"]), stop_time=T, output_interval=h, relative_tolerance=rtol,
                            record_events=False, input=signals(ts, held, np.tile(c, (ts.size, 1))),
                            output=list(model.dofs))
    assert res.size == t.size and np.abs(res["time"] - t).max() < 1e-12
    A, B = state_form(model)
    n = len(model.dofs)
    sys_ = signal.StateSpace(A, B, np.hstack([np.eye(n), np.zeros((n, n))]), np.zeros((n, 7)))
    w = np.hstack([np.outer(t, c), np.tile(c, (t.size, 1)), np.zeros((t.size, 3))])
    _, y, _ = signal.lsim(sys_, w, t, interp=False)
    got = np.stack([res[d] for d in model.dofs], -1)
    assert np.abs(got - y).max() <= 1e3 * rtol * np.abs(y).max()


def test_expm_against_scipy():
    from scipy.linalg import expm

    from isoride.kernels.cbuild import compile_shared, load_library

    src = F._source_dir()
    lib = load_library(compile_shared([src / "expm.c"], [src], "isoride_expm_test", extra_flags=()))
    lib.isoride_expm.restype = ctypes.c_int
    lib.isoride_expm.argtypes = [ctypes.c_size_t, *[np.ctypeslib.ndpointer(np.float64, flags="C")] * 3]
    lib.isoride_expm_work.restype = ctypes.c_size_t
    rng = np.random.default_rng(0)
    for n, scale in [(1, 3.0), (4, 1e-3), (8, 1.0), (24, 10.0), (24, 300.0), (16, 5.3)]:
        A = rng.normal(size=(n, n)) * scale / np.sqrt(n)
        E = np.empty((n, n))
        work = np.empty(lib.isoride_expm_work(n))
        assert lib.isoride_expm(n, np.ascontiguousarray(A), E, work) == 0
        ref = expm(A)
        assert np.abs(E - ref).max() <= 1e-10 * np.abs(ref).max(), (n, scale)
    # the step's augmented matrix of the model: stiff (a 621 Hz mode) over a long step
    m = isoride.load("kaul2019")
    A, B = state_form(m)
    ns, nw = A.shape[0], B.shape[1]
    Em = np.zeros((ns + 2 * nw, ns + 2 * nw))
    Em[:ns, :ns], Em[:ns, ns:ns + nw], Em[ns:ns + nw, ns + nw:] = A, B, np.eye(nw)
    for h in (1e-4, 1e-3, 0.25, 3.0):
        E = np.empty_like(Em)
        assert lib.isoride_expm(Em.shape[0], Em * h, E, np.empty(lib.isoride_expm_work(Em.shape[0]))) == 0
        ref = expm(Em * h)
        assert np.abs(E - ref).max() <= 1e-10 * np.abs(ref).max(), h
    bad = np.full((2, 2), np.nan)
    assert lib.isoride_expm(2, bad, np.empty((2, 2)), np.empty(lib.isoride_expm_work(2))) == -1


def test_cli(tmp_path, capsys):
    out = tmp_path / "bike.fmu"
    assert cli(["fmu", "kaul2019", "--out", str(out), "--kind", "me"]) == 0
    assert "model exchange" in capsys.readouterr().out
    assert validate_fmu(str(out)) == []
    assert fmpy.read_model_description(str(out)).modelExchange is not None


def test_bad_config(tmp_path, capsys):
    from importlib.resources import files

    shipped = files("isoride.models") / "kaul2019.toml"
    cfg = tmp_path / "bad.toml"
    cfg.write_text(shipped.read_text().replace('mass = "200 kg"', 'mass = "-200 kg"'))
    out = tmp_path / "bike.fmu"
    assert cli(["fmu", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("isoride: error:") and "bad.toml" in err[0]
    assert not out.exists()
    with pytest.raises(ConfigError):
        isoride.load(str(cfg))


def test_an_fmu_is_written_under_a_name_ending_in_fmu(capsys, tmp_path):
    """isoride fmu --out f/k.txt is refused before any build, in one line (it wrote an FMU under
    that name)."""
    from conftest import cli

    rc, out, err = cli(capsys, "fmu", "kaul2019", "--out", str(tmp_path / "f" / "k.txt"))
    assert rc == 2 and err.count("\n") == 1 and "must end in .fmu" in err and out == "", err
    assert not (tmp_path / "f").exists()


def test_missing_compiler(model, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    out = tmp_path / "bike.fmu"
    with pytest.raises(F.FMUBuildError, match="no C compiler"):
        F.build_fmu(model, out)
    assert cli(["fmu", "kaul2019", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no C compiler" in err[0]
    assert not out.exists()


def test_missing_fmpy(model, tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "fmpy", None)
    with pytest.raises(IsorideError, match=r"pip install 'isoride\[fmu\]'"):
        F.build_fmu(model, tmp_path / "x.fmu")


def test_bad_kind(model, tmp_path):
    with pytest.raises(IsorideError, match="kind"):
        F.build_fmu(model, tmp_path / "x.fmu", kind="hil")


@pytest.mark.parametrize("name", ["kaul2019-rigid", "kaul2019-rigid-body", "four-isolator"])
def test_every_shipped_topology(name, tmp_path):
    """Each topology's unit validates and follows its time response on the paper's road."""
    m = isoride.load(name)
    path = F.build_fmu(m, tmp_path / f"{name}.fmu")
    assert validate_fmu(str(path)) == []
    road, t, u, slope = sinusoid_case(m, dt=2e-3, duration=1.0)
    ref = m.time_response(t, road)
    res = fmpy.simulate_fmu(str(path), stop_time=t[-1], output_interval=t[1], input=signals(t, u, slope),
                            output=["y", "theta"])
    for i, d in enumerate(("y", "theta")):
        scale = np.abs(ref.displacement[:, i]).max()
        assert np.abs(res[d] - ref.displacement[:, i]).max() <= 1e-9 * scale


def test_a_parameter_the_spec_refuses_is_refused_by_the_unit(model, fmus):
    """The unit refuses a value the parameter spec refuses, naming it (it ran a negative mass to
    diverging numbers): a sign, a plausible range, b < p; the modelDescription states each
    parameter's min and max."""
    from isoride.export.fmu import parameter_range

    md = fmpy.read_model_description(str(fmus["cs"]))
    by_name = {v.name: v for v in md.modelVariables}
    for par in model.parameters:
        lo, hi = parameter_range(par)
        assert float(by_name[par.name].min) == lo and float(by_name[par.name].max) == hi
    for values in ({"m": -200.0}, {"k_tf": -1.8e5}, {"p": 0.0}, {"m": 2e5}):
        with pytest.raises(Exception, match="fmi2SetReal"):
            fmpy.simulate_fmu(str(fmus["cs"]), stop_time=0.01, output_interval=0.005, start_values=values,
                              validate=False)
    with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
        fmpy.simulate_fmu(str(fmus["cs"]), stop_time=0.01, output_interval=0.005, start_values={"b": 2.0})
    ok = fmpy.simulate_fmu(str(fmus["cs"]), stop_time=0.01, output_interval=0.005, start_values={"m": 210.0})
    assert np.isfinite(ok["y"]).all()
