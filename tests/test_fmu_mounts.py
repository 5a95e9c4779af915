"""FMUs of models with Maxwell and hydraulic mounts: their internal states in the FMU's state,
against the state space and the time response with the same mounts, and each mount's own law."""
import ctypes
import pathlib
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest

import isoride
from isoride.analysis import mounts
from isoride.analysis.roads import Sinusoid
from isoride.cli.main import main as cli
from isoride.core.errors import InputError
from isoride.export import fmu as F
from isoride.export.statespace import state_space_matrices

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Model, FMU2Slave  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

pytestmark = pytest.mark.slow        # every test here compiles C

ROOT = pathlib.Path(__file__).resolve().parents[1]
KAUL = (ROOT / "models" / "kaul2019.toml").read_text()
INPUTS = ("road_front", "road_rear", "road_front_rate", "road_rear_rate", "engine_fx", "engine_fy", "engine_m")
MOUNTS = {
    "maxwell": 'mount_y = { model = "maxwell", branches = [["80 N/mm", "250 N*s/m"], ["60 N/mm", "20 N*s/m"]] }',
    "hydraulic": ('mount_y = { model = "hydraulic", c_r = "100 N*s/m", A_p = "3e-3 m^2", C1 = 3e-11, C2 = 5e-10, '
                  'I_i = 5e5, R_i = 1e7 }'),
}
# a few of each model's values changed for a run: a mount's own, the axis' static stiffness, and
# a geometry value that moves the axis a and the outputs its force moves
TUNED = {"maxwell": {"iso1y_c1": 600.0, "iso2y_k2": 3e4, "iso1_ky": 3.1e5, "iso1_x": 0.29},
         "hydraulic": {"iso1y_R_i": 2.5e7, "iso2y_c_r": 250.0, "iso2_ky": 4.0e5, "iso2_y": -0.07}}


def _with_mount(folder, line):
    """kaul2019 with ``line`` in both [[isolators]] tables."""
    path = folder / "mounted.toml"
    path.write_text(KAUL.replace('angle = "0 deg"\n', f'angle = "0 deg"\n{line}\n'))
    return isoride.load(path)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """mount model -> (mount model, model, {kind: FMU path}) for kaul2019 with that mount on both
    y axes, each built once."""
    cache = {}

    def get(mount):
        if mount not in cache:
            folder = tmp_path_factory.mktemp(mount)
            model = _with_mount(folder, MOUNTS[mount])
            cache[mount] = mount, model, {k: F.build_fmu(model, folder / f"{k}.fmu", kind=k) for k in ("cs", "me")}
        return cache[mount]
    return get


@pytest.fixture(params=sorted(MOUNTS))
def case(request, built):
    return built(request.param)


def _road_case(model, dt=1e-3, duration=1.0):
    """The paper's road (20 mm, 6 m, 17 m/s); each rate the slope to the next sample."""
    road = Sinusoid(0.02, 6.0, 17.0)
    t = np.arange(0.0, duration + dt / 2, dt)
    u, _ = road.inputs(t, model.wheelbase)
    slope = np.diff(u, axis=0) / np.diff(t)[:, None]
    sig = np.zeros(t.size, dtype=[("time", float), *((n, float) for n in INPUTS)])
    sig["time"] = t
    sig["road_front"], sig["road_rear"] = u.T
    sig["road_front_rate"], sig["road_rear_rate"] = np.vstack([slope, slope[-1]]).T
    # the inputs at each sample as the FMU holds them: the height there, the rate of the step before
    w = np.hstack([u, np.vstack([np.zeros((1, 2)), slope]), np.zeros((t.size, 3))])
    return road, t, sig, w


def _params(model, values):
    p = model.parameter_vector().copy()
    for name, v in values.items():
        p[model.parameter_names.index(name)] = v
    return p


def test_model_description_holds_the_mount_states(case):
    """Each mount state of the state space a local variable at rest beside its rate; in model
    exchange the continuous states [q, qd, z] in the state space's order."""
    kind, model, fmus = case
    ss = state_space_matrices(model)
    n = len(model.dofs)
    internal = ss.states[2 * n:]
    assert len(internal) == 4                      # two per mount: branches or the fluid column
    for k, path in fmus.items():
        assert validate_fmu(str(path)) == []
        md = read_model_description(str(path))
        variables = {v.name: v for v in md.modelVariables}
        for name in internal:
            z, dz = variables[name], variables[f"der({name})"]
            assert (z.causality, z.initial, float(z.start)) == ("local", "exact", 0.0)
            assert dz.causality == "local" and dz.unit == (f"{z.unit}²" if z.unit == "m/s" else f"{z.unit}/s")
            assert (dz.derivative is z) == (k == "me")
        if k == "me":                              # the state vector [q, qd, z], as the state space's
            assert md.numberOfContinuousStates == len(ss.states) == 2 * n + 4
            states = [d.variable.derivative.name for d in md.derivatives]
            assert states == list(ss.states)
    with zipfile.ZipFile(fmus["cs"]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    text = {v.get("name"): v.get("description") for v in root.iter("ScalarVariable")}
    assert f"{kind} mount (isolators[0].mount_y), whose K* replaces its damping" in text["iso1_cy"]
    assert text["iso1_cx"] == next(p.description for p in model.parameters if p.name == "iso1_cx")


def test_cosimulation_is_the_mounted_time_response(case):
    """The co-simulation unit on the paper's road against model.time_response with the same
    mounts: DOFs, mount states and every output (the state space's C x + D w on its states)."""
    kind, model, fmus = case
    road, t, sig, w = _road_case(model)
    ref = model.time_response(t, road)
    ss = state_space_matrices(model)
    names = [s.name for s in model.outputs]
    internal = [name for name, _ in ref.internal_states]
    res = fmpy.simulate_fmu(str(fmus["cs"]), stop_time=t[-1], output_interval=t[1], input=sig,
                            output=[*names, *internal])
    # Both step the same linear system exactly (a matrix exponential per step, ~1e-15 relative,
    # carried over 1000 steps of a stable system): 1e-9 of each peak leaves a wide margin
    x = np.hstack([ref.displacement, ref.velocity, ref.internal])
    got = np.stack([res[s] for s in ss.states], -1)
    for i, s in enumerate(ss.states):
        assert np.abs(got[:, i] - x[:, i]).max() <= 1e-9 * np.abs(x[:, i]).max(), s
    # outputs: |C| |x| + |D| |w| bounds each output's terms, so its rounding too
    y = x @ ss.C.T + w @ ss.D.T
    scale = (np.abs(x) @ np.abs(ss.C).T + np.abs(w) @ np.abs(ss.D).T).max(0)
    for j, name in enumerate(names):
        assert np.abs(res[name][1:] - y[1:, j]).max() <= 1e-9 * scale[j], name
    # the mounts move the ride: the Kelvin-Voigt model's bounce is not this one
    kv = isoride.load("kaul2019").time_response(t, road).displacement[:, 0]
    assert np.abs(kv - ref.displacement[:, 0]).max() > 1e-3 * np.abs(kv).max()


def _law_force(kind, values, e, ed, z):
    """The mount's force from its own law (isoride.analysis.mounts) at elongation e, its rate
    ed and its states z: f = d0 e + d1 e' + c^T z."""
    form = {"maxwell": lambda: mounts.maxwell(values["k"], values["branches"]),
            "hydraulic": lambda: mounts.hydraulic(values["k"] - values["A_p"] ** 2 / (values["C1"] + values["C2"]),
                                                  *(values[k] for k in ("c_r", "A_p", "C1", "C2", "I_i", "R_i")))}
    sf = form[kind]().state_form
    return sf.d0 * e + sf.d1 * ed + z @ sf.c


def test_isolator_force_is_the_mount_law(case):
    """Each mounted axis' force output against the mount's law applied to the unit's own deflection
    output, its rate (the deflection row of the state space on the velocities) and the unit's
    mount states, with tuned values: a route that does not use the force map of the state space."""
    kind, model, fmus = case
    tuned = model.with_values(**TUNED[kind])
    road, t, sig, _ = _road_case(model, dt=2e-3, duration=0.6)
    ss = state_space_matrices(tuned)
    n = len(model.dofs)
    internal = ss.states[2 * n:]
    res = fmpy.simulate_fmu(str(fmus["cs"]), stop_time=t[-1], output_interval=t[1], input=sig,
                            output=[*ss.states, "iso1_fy", "iso1_dy", "iso2_fy", "iso2_dy"], start_values=TUNED[kind])
    qd = np.stack([res[f"{d}_vel"] for d in model.dofs], -1)
    for j, definition in enumerate(tuned.mount_definitions):
        i = definition.isolator
        a = ss.C[ss.outputs.index(f"iso{i}_dy"), :n]                # e = a^T q, and it has no qd part
        z = np.stack([res[s] for s in internal[2 * j:2 * j + 2]], -1)
        f = _law_force(kind, definition.values, res[f"iso{i}_dy"], qd @ a, z)
        # f and the unit's output are sums of terms of at most |f|'s peak times a few; both exact
        assert np.abs(res[f"iso{i}_fy"] - f).max() <= 1e-9 * np.abs(f).max(), (i, kind)
        k, c = (tuned.config.values[f"iso{i}_{s}y"] for s in "kc")   # not a spring beside a damper
        kv = k * res[f"iso{i}_dy"] + c * (qd @ a)
        assert np.abs(kv - f).max() > 1e-2 * np.abs(f).max()


def test_tuned_values_in_cosimulation(case):
    """Mount values, an axis' static stiffness and the geometry set as start values: the unit
    recomputes the state forms and axes, as the time response at those parameters."""
    kind, model, fmus = case
    road, t, sig, _ = _road_case(model, dt=2e-3, duration=1.0)
    p = _params(model, TUNED[kind])
    ref = model.time_response(t, road, params=p)
    base = model.time_response(t, road)
    res = fmpy.simulate_fmu(str(fmus["cs"]), stop_time=t[-1], output_interval=t[1], input=sig,
                            output=list(model.dofs), start_values=TUNED[kind])
    for i, d in enumerate(model.dofs):
        scale = np.abs(ref.displacement[:, i]).max()
        assert np.abs(res[d] - ref.displacement[:, i]).max() <= 1e-9 * scale, d
    assert np.abs(base.displacement - ref.displacement).max() > 1e-3 * np.abs(ref.displacement).max()


def test_model_exchange_derivatives_are_the_state_space(case):
    """The ME unit's derivatives, der(z) and outputs at random states and inputs against the
    state space's A x + B w and C x + D w, at tuned parameters."""
    kind, model, fmus = case
    md = read_model_description(str(fmus["me"]))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unit = FMU2Model(guid=md.guid, unzipDirectory=extract(str(fmus["me"])),
                     modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me")
    unit.instantiate()
    unit.setupExperiment(startTime=0.0)
    unit.enterInitializationMode()
    unit.setReal([vr[k] for k in TUNED[kind]], list(TUNED[kind].values()))
    unit.exitInitializationMode()
    unit.enterEventMode()
    unit.newDiscreteStates()
    unit.enterContinuousTimeMode()
    ss = state_space_matrices(model, params=_params(model, TUNED[kind]))
    untuned = state_space_matrices(model)
    ns, n = len(ss.states), len(model.dofs)
    rng = np.random.default_rng(5)
    for _ in range(5):
        x = rng.normal(size=ns) * 1e-2
        w = rng.normal(size=7) * np.r_[[1e-2] * 4, [50.0] * 3]
        unit.setContinuousStates((ctypes.c_double * ns)(*x), ns)
        unit.setReal([vr[name] for name in INPUTS], list(w))
        dx = (ctypes.c_double * ns)()
        unit.getDerivatives(dx, ns)
        dx = np.array(dx)
        ref = ss.A @ x + ss.B @ w
        # M^-1 by LU beside NumPy's inverse, the mounts' axes by the same outputs: rounding of
        # the terms, each at most |A| |x| + |B| |w|
        bound = 1e-10 * (np.abs(ss.A) @ np.abs(x) + np.abs(ss.B) @ np.abs(w))
        assert np.all(np.abs(dx - ref) <= bound)
        assert np.abs(untuned.A @ x + untuned.B @ w - ref).max() > 1e3 * bound.max()     # the tuning shows
        dz = np.array(unit.getReal([vr[f"der({s})"] for s in ss.states[2 * n:]]))
        assert np.all(np.abs(dz - ref[2 * n:]) <= bound[2 * n:])
        y = np.array(unit.getReal([vr[name] for name in ss.outputs]))
        yref = ss.C @ x + ss.D @ w
        assert np.all(np.abs(y - yref) <= 1e-10 * (np.abs(ss.C) @ np.abs(x) + np.abs(ss.D) @ np.abs(w)))
    unit.terminate()
    unit.freeInstance()


def _slave(path, name="bad"):
    md = read_model_description(str(path))
    unit = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                     instanceName=name)
    unit.instantiate()
    return unit, {v.name: v.valueReference for v in md.modelVariables}


@pytest.mark.parametrize("mount, values, when, message", [
    ("maxwell", {"iso1y_c1": -250.0}, "fmi2SetReal",
     "parameter iso1y_c1 = -250 is outside what it may be: 1e-09 to 1e+07 (SI units"),
    ("hydraulic", {"iso2y_C1": 0.0}, "fmi2SetReal", "parameter iso2y_C1 = 0 is outside what it may be: 1e-20 to 0.001"),
    ("hydraulic", {"iso1_ky": 1.5e4}, "fmi2ExitInitializationMode",
     "iso1_ky = 15000 N/m leaves the front y hydraulic mount's rubber path k_r = "),
], ids=["maxwell damping", "hydraulic compliance", "hydraulic rubber path"])
def test_values_that_leave_no_mount_are_refused_at_run_time(built, mount, values, when, message, capsys):
    """Tuned values that leave no mount are refused, the log naming the parameter: one the
    parameter spec refuses as it is set, one that leaves no rubber path at the initialization."""
    _, _, fmus = built(mount)
    unit, vr = _slave(fmus["cs"])
    unit.setupExperiment(startTime=0.0)
    unit.enterInitializationMode()
    with pytest.raises(FMICallException, match=when):
        unit.setReal([vr[k] for k in values], list(values.values()))
        unit.exitInitializationMode()
    assert message in capsys.readouterr().out
    unit.freeInstance()


@pytest.mark.parametrize("line", [
    'mount = { model = "fractional", tau = "0.34 ms", alpha = 0.3 }',
    f'mount_y = {{ model = "table", file = "{ROOT / "models" / "mounts" / "rubber-mount.csv"}", extrapolate = true }}',
], ids=["fractional", "table"])
def test_mounts_without_a_state_form_are_refused(tmp_path, capsys, line):
    """No state form, no FMU: one line naming the mount and the Maxwell fit that the FMU takes."""
    model = _with_mount(tmp_path, line)
    kind = "fractional" if "fractional" in line else "table"
    with pytest.raises(InputError, match=rf"{kind} mount .*the FMU does not take.*Maxwell mount"
                                         r".*isoride mount fit .* --model maxwell"):
        F.build_fmu(model, tmp_path / "m.fmu")
    assert not (tmp_path / "m.fmu").exists()
    assert cli(["fmu", str(tmp_path / "mounted.toml"), "--out", str(tmp_path / "m.fmu")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{kind} mount" in err[0] and "--model maxwell" in err[0]
    assert not (tmp_path / "m.fmu").exists()


def test_cli_names_the_mount_states(case, tmp_path, capsys):
    kind, model, _ = case
    out = tmp_path / "bike.fmu"
    assert cli(["fmu", model.config.source, "--out", str(out), "--kind", "me"]) == 0
    text = capsys.readouterr().out
    n = len(model.dofs)
    assert f"4 mount states ({', '.join(state_space_matrices(model).states[2 * n:])}) beside {2 * n} DOF states" in text
    assert read_model_description(str(out)).numberOfContinuousStates == 2 * n + 4
