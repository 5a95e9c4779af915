"""Mounts with internal states (Maxwell branches, a hydraulic mount's fluid column) in the modes,
the time response and the state-space form, against closed forms and the frequency response."""
import contextlib
import pathlib

import numpy as np
import pytest

import isoride
from isoride.analysis import mounts
from isoride.analysis.modal import modal
from isoride.analysis.roads import Sinusoid
from isoride.core.errors import InputError
from isoride.export.statespace import state_space_matrices
from isoride.kernels.system import LinearSystem, MountAxis
from isoride.model import study_sets

ROOT = pathlib.Path(__file__).resolve().parents[1]
KAUL = (ROOT / "models" / "kaul2019.toml").read_text()
MAXWELL_Y = 'mount_y = { model = "maxwell", branches = [["80 N/mm", "250 N*s/m"], ["60 N/mm", "20 N*s/m"]] }'
HYDRAULIC_Y = ('mount_y = { model = "hydraulic", c_r = "100 N*s/m", A_p = "3e-3 m^2", C1 = 3e-11, C2 = 5e-10, '
               'I_i = 5e5, R_i = 1e7 }')
FRACTIONAL = 'mount = { model = "fractional", tau = "0.34 ms", alpha = 0.3 }'
HYDRAULIC = dict(k_r=2e5, c_r=100.0, A_p=3e-3, C1=3e-11, C2=5e-10, I_i=5e5, R_i=1e7)


def _with_mount(tmp_path, line):
    path = tmp_path / "m.toml"
    path.write_text(KAUL.replace('angle = "0 deg"\n', f'angle = "0 deg"\n{line}\n'))
    return isoride.load(path)


def _one_dof(law, m=100.0, c=300.0):
    """A mass m on the mount ``law`` (the matrices hold it as its static k and some c)."""
    k = law.static
    axis = MountAxis("m y", np.ones(1), k, c, law)
    zero = np.zeros((1, 2))
    return LinearSystem([[m]], [[c]], [[k]], zero, zero, ("y",), 1.0, mounts=(axis,))


def _all_roots(result):
    lam = [result.eigenvalues[0]] + [mm.eigenvalue for mm in result.mount_modes]
    return np.array(sorted([*lam, *(np.conj(x) for x in lam if abs(x.imag) > 0)], key=lambda z: (z.real, z.imag)))


def _sorted(z):
    return np.array(sorted(z, key=lambda x: (x.real, x.imag)))


# --- the state forms against the closed forms --------------------------------------------------

@pytest.mark.parametrize("law", [mounts.kelvin_voigt(3e5, 800), mounts.maxwell(3e5, [(8e4, 250), (6e4, 20)]),
                                 mounts.hydraulic(**HYDRAULIC)], ids=["kelvin-voigt", "maxwell", "hydraulic"])
def test_state_form_is_the_closed_form(law):
    w = 2 * np.pi * np.geomspace(0.1, 2000, 80)
    # the state form's solve of an (m x m) system with m <= 2: a few eps of |K*|
    assert np.allclose(law.state_form.stiffness(1j * w), law.K(w / (2 * np.pi)), rtol=1e-13, atol=0)


def test_fractional_and_table_mounts_have_no_state_form():
    assert mounts.fractional(3e5, 5e-4, 0.25).state_form is None
    f = np.geomspace(1, 100, 5)
    assert mounts.table(f, np.full(5, 3e5), np.full(5, 0.1)).state_form is None


# --- a one-DOF mass on each rational mount: its roots against the characteristic polynomial ------

def test_one_dof_maxwell_roots_are_the_cubic():
    """m s^2 + k + k1 s tau / (1 + s tau) = 0, i.e. m tau s^3 + m s^2 + (k + k1) tau s + k = 0."""
    m, k, k1, c1 = 100.0, 1e5, 5e4, 100.0
    tau = c1 / k1
    result = modal(_one_dof(mounts.maxwell(k, [(k1, c1)]), m))
    expected = _sorted(np.roots([m * tau, m, (k + k1) * tau, k]))
    # both are eigenvalues of 3 x 3 matrices of norm ~ 1e4: backward errors ~ 1e-12 relative
    assert np.allclose(_all_roots(result), expected, rtol=1e-9, atol=0)
    assert len(result.mount_modes) == 1 and result.mount_modes[0].description.endswith("branch relaxation")


def test_one_dof_hydraulic_roots_are_the_quartic():
    """(m s^2 + c_r s + k_r)(C1 Y + C2) + A_p^2 Y = 0 with Y = 1 + C2 R_i s + C2 I_i s^2."""
    h, m = HYDRAULIC, 100.0
    Y = np.array([h["C2"] * h["I_i"], h["C2"] * h["R_i"], 1.0])
    expected = _sorted(np.roots(np.polyadd(np.polymul([m, h["c_r"], h["k_r"]], h["C1"] * Y + np.array([0, 0, h["C2"]])),
                                           h["A_p"] ** 2 * Y)))
    result = modal(_one_dof(mounts.hydraulic(**h), m))
    # the quartic's coefficients span ~1e-13 to 1e0 (C1 C2 I_i m down to k_r C2 ...): scaled by
    # np.roots' companion matrix, its roots keep ~1e-12 relative accuracy; 1e-9 leaves margin
    assert np.allclose(_all_roots(result), expected, rtol=1e-9, atol=0)
    assert [mm.description for mm in result.mount_modes] == ["m y hydraulic mount: fluid column"]


def test_one_dof_undamped_mode_is_at_the_storage_stiffness_of_its_own_frequency():
    law, m = mounts.fractional(1e5, 5e-4, 0.3), 50.0
    result = modal(_one_dof(law, m))
    w = 2 * np.pi * result.undamped_hz[0]
    # Brent's method's tolerance is 1e-12 of w
    assert w == pytest.approx(np.sqrt(law.K(w / (2 * np.pi)).real / m), rel=1e-10)
    # damped: the root of m s^2 + c' s + k' = 0 with k' + i w c' = K* at the undamped frequency
    lam = result.eigenvalues[0]
    Ku = law.K(w / (2 * np.pi))
    assert abs(m * lam**2 + Ku.real + lam * Ku.imag / w) <= 1e-9 * abs(Ku)


# --- the motorcycle ---------------------------------------------------------------------------------

@pytest.mark.parametrize("line", [MAXWELL_Y, HYDRAULIC_Y], ids=["maxwell", "hydraulic"])
def test_every_eigenvalue_makes_the_dynamic_stiffness_singular(tmp_path, line):
    model = _with_mount(tmp_path, line)
    sys = model.system()
    result = model.modal()
    assert result.mount_modes                        # the mounts' own roots are reported apart
    scale = np.linalg.norm(sys.K, 2)
    for lam in [*result.eigenvalues, *(mm.eigenvalue for mm in result.mount_modes)]:
        Z = lam**2 * sys.M + lam * sys.C + sys.K
        for ax in sys.mounts:
            Z = Z + np.outer(ax.a, ax.a) * (ax.stiffness(-1j * lam) - ax.k - lam * ax.c)
        smallest = np.linalg.svd(Z, compute_uv=False)[-1]
        # an eigenvalue of the state matrix is exact to ~eps ||A|| / |dZ/ds|-scaled: far below 1e-8
        assert smallest <= 1e-8 * scale, (lam, smallest / scale)


@pytest.mark.parametrize("line", [MAXWELL_Y, HYDRAULIC_Y], ids=["maxwell", "hydraulic"])
def test_state_space_is_the_frequency_response(tmp_path, line):
    model = _with_mount(tmp_path, line)
    ss = state_space_matrices(model)
    assert ss.A.shape[0] > 2 * len(model.dofs) and ss.states[-1].startswith(("front_y", "rear_y"))
    f = np.geomspace(0.5, 300, 50)
    s = 2j * np.pi * f
    H = ss.frequency_response(f)
    H = np.concatenate([H[..., 0:2] + s[:, None, None] * H[..., 2:4], H[..., 4:]], axis=-1)
    ref = model.transfer(f, route="solve")
    peak = np.abs(ref).max(axis=0)
    # two dense solves of a well-scaled 20-state system and of the 8-DOF Z: ~1e-12 of each peak
    assert np.all(np.abs(H - ref).max(axis=0) <= 1e-9 * peak + 1e-300)


def test_time_response_settles_to_the_frequency_response(tmp_path):
    model = _with_mount(tmp_path, MAXWELL_Y)
    road = Sinusoid(0.005, 2.5, 20.0)                # 8 Hz
    w = 2 * np.pi * road.frequency_hz
    slowest = min(-lam.real for lam in model.modal().eigenvalues)
    h = 1.25e-5
    t = np.arange(0.0, 20 / slowest + 1.0, h)        # the start's transient decays below e^-20
    r = model.time_response(t, road)
    assert r.internal.shape == (t.size, 4) and len(r.internal_states) == 4
    H = model.frf([road.frequency_hz], kind="displacement", speed=road.speed).values[0]
    last = t > t[-1] - 1.0
    steady = np.imag(road.amplitude * H[None, :] * np.exp(1j * w * t[last])[:, None])
    err = np.abs(r.displacement[last] - steady).max(0) / np.abs(steady).max(0)
    # the road is sampled linearly between steps: its error is at most (w h)^2 / 8 = 5e-8 of the
    # amplitude; with the response's gain of order one at and above the drive, 1e-6 leaves 20x
    assert (w * h) ** 2 / 8 < 5.2e-8
    assert np.all(err < 1e-6), err


def test_kelvin_voigt_mount_keeps_every_number(tmp_path):
    base = isoride.load("kaul2019")
    kv = _with_mount(tmp_path, 'mount = { model = "kelvin-voigt" }')
    a, b = base.modal(), kv.modal()
    assert np.array_equal(a.eigenvalues, b.eigenvalues) and b.mount_modes == ()
    assert np.array_equal(state_space_matrices(base).A, state_space_matrices(kv).A)


def test_fractional_mount_modes_and_its_refusals(tmp_path):
    model = _with_mount(tmp_path, FRACTIONAL)
    result = model.modal()
    sys = model.system()
    for k in range(len(model.dofs)):                  # each undamped mode at its own storage stiffness
        w = 2 * np.pi * result.undamped_hz[k]
        Kw, _ = sys.stiffness_at(w)
        from scipy.linalg import eigh

        w_at = np.sqrt(eigh(Kw, sys.M, eigvals_only=True))
        assert np.min(np.abs(w_at - w)) <= 1e-9 * w
    with pytest.raises(InputError, match="front x.*fractional mount, which has no state form"):
        model.state_space(library="scipy")


def test_fractional_time_response_is_its_maxwell_approximation(tmp_path):
    """The time response of a fractional mount is that of its stated Maxwell approximation: its
    steady state equals the frequency response of a model with those Maxwell mounts."""
    model = _with_mount(tmp_path, FRACTIONAL)
    road = Sinusoid(0.005, 2.5, 20.0)
    h = 1.25e-5
    slowest = min(-lam.real for lam in model.modal().eigenvalues)
    t = np.arange(0.0, 20 / slowest + 1.0, h)
    r = model.time_response(t, road)
    assert [name for name, _ in r.mount_approximations] == ["front x", "front y", "rear x", "rear y"]
    fit = r.mount_approximations[1][1]
    assert fit.band_hz == pytest.approx((1 / t[-1], 0.5 / h))
    f = np.geomspace(*fit.band_hz, 4000)              # 10 x the fit's own grid: the stated error holds between
    exact = mounts.fractional(fit.mount.static, 0.34e-3, 0.3).K(f)
    Kf = fit.mount.K(f)
    assert np.max(np.abs(np.abs(Kf) / np.abs(exact) - 1)) * 100 <= 1.05 * fit.worst_magnitude_pct + 1e-3
    assert fit.worst_magnitude_pct < 1 and fit.worst_loss_angle_deg < 1
    lines = []
    for iso in ("front", "rear"):
        for ax in ("x", "y"):
            fa = dict(r.mount_approximations)[f"{iso} {ax}"]
            br = ", ".join(f'[{k:.17g}, {c:.17g}]' for k, c in fa.mount.values["branches"])
            lines.append((iso, f"mount_{ax} = {{ model = \"maxwell\", branches = [{br}] }}"))
    text = KAUL
    for iso, line in lines:                           # each [[isolators]] table gets its own two lines
        at = text.index(f'name = "{iso}"')
        end = text.index('angle = "0 deg"\n', at) + len('angle = "0 deg"\n')
        text = text[:end] + line + "\n" + text[end:]
    (tmp_path / "mx.toml").write_text(text)
    twin = isoride.load(tmp_path / "mx.toml")
    H = twin.frf([road.frequency_hz], kind="displacement", speed=road.speed).values[0]
    w = 2 * np.pi * road.frequency_hz
    last = t > t[-1] - 1.0
    steady = np.imag(road.amplitude * H[None, :] * np.exp(1j * w * t[last])[:, None])
    err = np.abs(r.displacement[last] - steady).max(0) / np.abs(steady).max(0)
    assert np.all(err < 1e-6), err                   # as test_time_response_settles_to_the_frequency_response


def test_the_fmu_refuses_a_mount_without_internal_states(tmp_path):
    """A fractional mount has no finite set of states for the FMU to carry (Maxwell and
    hydraulic ones it carries: tests/test_fmu_mounts.py)."""
    from isoride.export.fmu import build_fmu

    model = _with_mount(tmp_path, FRACTIONAL)
    with pytest.raises(InputError, match="fractional mount.*the FMU"):
        build_fmu(model, tmp_path / "m.fmu")
    assert not (tmp_path / "m.fmu").exists()


def test_study_quantities_with_frequency_dependent_mounts(tmp_path):
    """Every quantity evaluates a model with mounts through analyses that take them, and keeps its
    exact gradient (tests/test_mount_gradients.py checks them), so a one-objective study is polished."""
    from isoride.studies.distributed import Pool
    from isoride.studies.objectives import read_quantity
    from isoride.studies.optimize import optimize
    from isoride.studies.study import parse_study

    model = _with_mount(tmp_path, FRACTIONAL)
    top = read_quantity("s.toml", "constraints[0]", {"quantity": "powertrain_hz", "which": "max"}, model)
    got = top.values(model, model.parameter_vector()[None])[0]
    undamped = model.modal().undamped_hz                   # each mode at its mounts' storage stiffness
    assert np.min(np.abs(undamped - got)) <= 1e-12 * got
    kv = isoride.load("kaul2019")
    assert abs(got - top.values(kv, kv.parameter_vector()[None])[0]) > 1e-3 * got
    seat = read_quantity("s.toml", "objectives[0]", {"quantity": "seat_av", "speed": "20 m/s", "road": "B",
                                                     "points": 100}, model)
    assert seat.mounted and seat.smooth
    study = parse_study({"variables": {"iso1_ky": ["0.5x", "2x"], "iso1_tau": ["0.1 ms", "1 ms"]},
                         "objectives": [{"quantity": "seat_av", "speed": "20 m/s", "road": "B", "points": 100}],
                         "constraints": [{"quantity": "sag", "max": "5 mm"}],
                         "optimizer": {"population": 6, "generations": 2, "seed": 2}}, model, "s.toml")
    with Pool(local="process") as pool:
        result = optimize(study, pool, quiet=True)
    assert result.polish is not None and not any("no exact gradient" in n for n in result.notes)
    # the study's value of its best design is the model's comfort there, mounts and tau included
    p = study.params(result.X)[0]
    assert p[model.parameter_names.index("iso1_tau")] != model.config.values["iso1_tau"]
    f = np.geomspace(0.5, 80, 100)
    expected = model.comfort(20.0, "B", f_hz=f, params=p).total
    assert result.objectives[0, 0] == pytest.approx(expected, rel=1e-12)


def test_calibration_modes_take_the_mounts(tmp_path):
    from isoride.studies.calibrate import _Problem
    from isoride.studies.targets import load_targets

    model = _with_mount(tmp_path, HYDRAULIC_Y)
    prob = _Problem(model, load_targets("paper-table1"), ["iso1_ky"])
    got = prob._modes(model, model.parameter_vector())
    assert np.array_equal(got.undamped_hz, model.modal().undamped_hz) and got.mount_modes


class _Ramp:
    """The road under the front tyre rising at a constant rate (smooth: no kinks to integrate over)."""

    rate = 0.1          # m/s

    def inputs(self, t, wheelbase):
        t = np.asarray(t, float)
        u = np.zeros((t.size, 2))
        u[:, 0] = self.rate * t
        ud = np.zeros_like(u)
        ud[:, 0] = self.rate
        return u, ud


def test_energy_balance_with_the_branch_dampers():
    """A mass on a Maxwell mount, driven through a tyre spring and damper by a ramp: the road's
    work equals the kinetic and potential energy plus what the tyre's and the branch's dampers
    dissipate."""
    from scipy.integrate import simpson

    from isoride.analysis.timeresp import time_response

    m, k_inf, k1, c1, k_t, c_t, c_m = 120.0, 8e4, 6e4, 120.0, 2e5, 400.0, 300.0
    law = mounts.maxwell(k_inf, [(k1, c1)])
    axis = MountAxis("m y", np.ones(1), k_inf, c_m, law)
    sys = LinearSystem([[m]], [[c_m + c_t]], [[k_inf + k_t]], [[k_t, 0.0]], [[c_t, 0.0]], ("y",), 1.0,
                       mounts=(axis,))
    road = _Ramp()
    t = np.arange(0.0, 0.5 + 1e-12, 2e-5)
    r = time_response(sys, t, road)
    q, v, z = r.displacement[:, 0], r.velocity[:, 0], r.internal[:, 0]
    u, ud = road.inputs(t, 1.0)
    u, ud = u[:, 0], ud[:, 0]
    zd = (q - z) * k1 / c1                                    # the branch damper's rate
    work = simpson((k_t * (u - q) + c_t * (ud - v)) * ud, x=t)
    dissipated = simpson(c_t * (ud - v) ** 2 + c1 * zd**2, x=t)
    stored = 0.5 * m * v[-1] ** 2 + 0.5 * k_t * (u[-1] - q[-1]) ** 2 + 0.5 * k_inf * q[-1] ** 2 \
        + 0.5 * k1 * (q[-1] - z[-1]) ** 2
    # composite Simpson with h = 2e-5 s on signals whose fastest time scale is the branch's
    # c1/k1 = 2 ms: error ~ (h/tau)^4 / 180 = 6e-11 of the work; the integration itself is exact
    assert abs(work - stored - dissipated) <= 1e-9 * abs(work)
    branch = simpson(c1 * zd**2, x=t)
    assert branch > 1e-6 * work                               # the branch's share is 1000 x the tolerance


# --- load cases with the mounts' states -------------------------------------------------------------

@pytest.mark.parametrize("line", [MAXWELL_Y, HYDRAULIC_Y], ids=["maxwell", "hydraulic"])
def test_below_the_clearances_an_event_is_the_mounted_time_response(tmp_path, line):
    """As tests/test_events.py's check for Kelvin-Voigt mounts: a piecewise-linear road whose kinks
    lie on the grid is integrated exactly by both, so they differ by rounding alone."""
    from test_events import event_below_the_clearances

    model = _with_mount(tmp_path, line)
    r, lin, t, road, x, dt = event_below_the_clearances(model)
    assert r.events == () and r.t.size == t.size
    for got, want in ((r.displacement, lin.displacement), (r.velocity, lin.velocity)):
        assert np.all(np.abs(got - want) <= 1e-9 * np.abs(want).max(0))
    # the isolator force output takes the mount's force: against the state space's output map
    ss = state_space_matrices(model)
    col = ss.outputs.index("iso1_fy")
    X = np.hstack([lin.displacement, lin.velocity, lin.internal])
    u, ud = road.inputs(t, model.wheelbase)
    w = np.hstack([u, ud, np.zeros((t.size, ss.B.shape[1] - 4))])
    want = X @ ss.C[col] + w @ ss.D[col]
    kinks = np.concatenate([0.1 + x / 10, 0.1 + 0.14 + x / 10])
    smooth = np.abs(t[:, None] - kinks[None, :]).min(1) > dt / 2     # the force reads the road's rate
    got = r.output("iso1_fy")
    assert np.all(np.abs(got[smooth] - want[smooth]) <= 1e-9 * np.abs(want).max())
    assert abs(r.energy["residual"]) <= 1e-8 * abs(r.energy["input"])


@pytest.mark.parametrize("line", [MAXWELL_Y, HYDRAULIC_Y, FRACTIONAL], ids=["maxwell", "hydraulic", "fractional"])
def test_a_snubbed_kerb_with_mounts_closes_its_energy_balance(tmp_path, line):
    """kaul2019's kerb with its snubbers and bump stops, on each mount."""
    model = _with_mount(tmp_path, line)
    r = model.event("kerb", duration=0.6)
    assert r.events                                   # contacts change state
    # the exact integration's balance (Gauss quadrature of the dampers' power per step)
    assert abs(r.energy["residual"]) <= 1e-8 * abs(r.energy["input"])
    assert bool(r.mount_approximations) == (line is FRACTIONAL)


@pytest.mark.parametrize("law", [mounts.maxwell(3e5, [(8e4, 250), (6e4, 20)]), mounts.hydraulic(**HYDRAULIC),
                                 mounts.fractional(3e5, 3.4e-4, 0.3)])
def test_a_systems_frequency_response_takes_its_mounts(law):
    """frf of a LinearSystem with a mount axis: a mass on the mount and on a tyre against the
    closed form (k_t + i w c_t) / (K*(w) + k_t + i w c_t - w^2 m); route 'modal' (constant
    matrices) refused."""
    from isoride.analysis.frf import frf

    m, k_t, c_t, c = 40.0, 2e5, 150.0, 300.0
    k = law.static
    axis = MountAxis("m y", np.ones(1), k, c, law)
    sys = LinearSystem([[m]], [[c + c_t]], [[k + k_t]], [[k_t, 0.0]], [[c_t, 0.0]], ("y",), 1.0, mounts=(axis,))
    f = np.geomspace(0.5, 300, 40)
    w = 2 * np.pi * f
    want = (k_t + 1j * w * c_t) / (law.dynamic_stiffness(w) + k_t + 1j * w * c_t - w**2 * m)
    for route in ("auto", "solve"):
        got = np.asarray(frf(sys, f, route=route))[:, 0, 0]
        np.testing.assert_allclose(got, want, rtol=1e-12)
    with pytest.raises(InputError, match=r"route 'modal' cannot take the system's frequency-dependent mounts \(m y\)"):
        frf(sys, f, route="modal")


def test_a_models_system_gives_the_models_frf_and_psd(tmp_path):
    """model.system() carries the mounts, and its frf and psd are the model's (another assembly:
    the model's transfer with the mounts' corrections)."""
    from isoride.analysis.frf import frf
    from isoride.analysis.psd import psd

    model = _with_mount(tmp_path, HYDRAULIC_Y)
    sys = model.system()
    assert sys.mounts
    f = np.geomspace(0.5, 80, 60)
    want = np.asarray(model.frf(f, kind="acceleration", speed=15.0))
    got = np.asarray(frf(sys, f, kind="acceleration", speed=15.0))
    # two dense solves of the 8-DOF Z, as test_state_space_is_the_frequency_response bounds them
    assert np.abs(got - want).max() <= 1e-9 * np.abs(want).max()
    np.testing.assert_allclose(psd(sys, f, 20.0, "A").rms, model.psd(f, 20.0, "A").rms, rtol=1e-9)


def test_a_hydraulic_set_without_a_rubber_path_is_named(tmp_path):
    """A batch whose piston area leaves one set's hydraulic mount no rubber path (k_r <= 0) names
    that set and the mount's values (it named neither)."""
    model = _with_mount(tmp_path, HYDRAULIC_Y)
    P = np.tile(model.parameter_vector(), (200, 1))            # more sets than a chunk of the solvers
    P[150, model.parameter_names.index("iso1y_A_p")] *= 4
    f = np.geomspace(1, 20, 5)
    for call in (lambda: model.frf(f, params=P), lambda: model.psd(f, 20.0, params=P),
                 lambda: model.comfort(20.0, params=P)):
        for inside_a_study in (False, True):    # a study's quantities take their sets so; still the caller's index
            with study_sets() if inside_a_study else contextlib.nullcontext():
                with pytest.raises(InputError, match=r"params\[150\] \(iso1_ky = .*iso1y_A_p = 0\.012.*\): "
                                                     r"isolator 'front', axis y: .* k_r = .* not positive"):
                    call()
