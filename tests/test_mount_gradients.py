"""Exact gradients with frequency-dependent mounts: each model's dK*/dtheta and dK*/dw against
central differences of its closed form, and every catalogue quantity's gradient on kaul2019 with
a fractional, a Maxwell, a table and a hydraulic mount against central differences of its values;
the one-objective polish of such a study."""
import pathlib

import numpy as np
import pytest

import isoride
from isoride.analysis import mounts
from isoride.studies.objectives import read_quantity

ROOT = pathlib.Path(__file__).resolve().parents[1]
KAUL = (ROOT / "models" / "kaul2019.toml").read_text()
CSV = ROOT / "models" / "mounts" / "rubber-mount.csv"
FRONT = ('mount_x = { model = "fractional", tau = "0.34 ms", alpha = 0.3 }\n'
         'mount_y = { model = "maxwell", branches = [["80 N/mm", "250 N*s/m"], ["60 N/mm", "20 N*s/m"]] }\n')
REAR = (f'mount_x = {{ model = "table", file = "{CSV.as_posix()}", extrapolate = true }}\n'
        'mount_y = { model = "hydraulic", c_r = "100 N*s/m", A_p = "20 cm^2", C1 = "1.6e-11 m^5/N", '
        'C2 = "1.6e-10 m^5/N", I_i = "9.36e6 kg/m^4", R_i = "4.81e8 N*s/m^5" }\n')
EPS = np.finfo(float).eps


@pytest.fixture(scope="module")
def mounted(tmp_path_factory):
    """kaul2019, the front isolator fractional (x) and Maxwell (y), the rear a table (x) and hydraulic (y)."""
    text, end = KAUL, 'angle = "0 deg"\n'
    i = text.index(end) + len(end)
    text = text[:i] + FRONT + text[i:]
    j = text.index(end, i + len(FRONT)) + len(end)
    text = text[:j] + REAR + text[j:]
    path = tmp_path_factory.mktemp("mounted") / "m.toml"
    path.write_text(text)
    return isoride.load(path)


# --------------------------------------------------------------------------- dK*/dtheta, dK*/dw

LAWS = {
    "kelvin-voigt": lambda v: mounts.kelvin_voigt(v["k"], v["c"]),
    "maxwell": lambda v: mounts.maxwell(v["k_inf"], [(v["k1"], v["c1"]), (v["k2"], v["c2"])]),
    "fractional": lambda v: mounts.fractional(v["k"], v["tau"], v["alpha"]),
    "hydraulic": lambda v: mounts.hydraulic(v["k_r"], v["c_r"], v["A_p"], v["C1"], v["C2"], v["I_i"], v["R_i"]),
}
VALUES = {
    "kelvin-voigt": {"k": 3e5, "c": 800.0},
    "maxwell": {"k_inf": 2.5e5, "k1": 8e4, "c1": 250.0, "k2": 6e4, "c2": 20.0},
    "fractional": {"k": 3.585e5, "tau": 0.34e-3, "alpha": 0.3},
    "hydraulic": {"k_r": 1.5e5, "c_r": 100.0, "A_p": 20e-4, "C1": 1.6e-11, "C2": 1.6e-10, "I_i": 9.36e6,
                  "R_i": 4.81e8},
}
W = 2 * np.pi * np.geomspace(0.5, 400, 41)


def _central(fun, x, h):
    """Central difference of a complex function, and its error bound h^2 |f'''| / 6 + eps |f| / h:
    |f'''| from the third difference at step 10 h, times 10 (it varies over the step by less than
    that: every law here is analytic in x on a scale of x itself), the rounding from |f| at x."""
    d = (fun(x + h) - fun(x - h)) / (2 * h)
    H = 10 * h
    third = np.abs(fun(x + 2 * H) - 2 * fun(x + H) + 2 * fun(x - H) - fun(x - 2 * H)) / (2 * H**3)
    return d, 10 * third * h**2 / 6 + 4 * EPS * np.abs(fun(x)) / h


@pytest.mark.parametrize("model", list(LAWS))
def test_stiffness_derivatives_against_central_differences(model):
    v = VALUES[model]
    got = mounts.stiffness_derivatives(LAWS[model](v), W)
    assert set(got) == set(v)
    for name, x in v.items():
        def K(y, name=name):
            return LAWS[model]({**v, name: y}).dynamic_stiffness(W)
        fd, bound = _central(K, x, 1e-4 * x)
        assert np.all(np.abs(got[name] - fd) <= bound), (name, np.max(np.abs(got[name] - fd) / bound))
        assert np.abs(got[name]).max() > 0


@pytest.mark.parametrize("model", list(LAWS))
def test_frequency_derivative_against_central_differences(model):
    law = LAWS[model](VALUES[model])
    got = mounts.frequency_derivative(law, W)
    for i, w in enumerate(W):
        fd, bound = _central(law.dynamic_stiffness, w, 1e-4 * w)
        assert abs(got[i] - fd) <= bound, (model, w)


def test_table_frequency_derivative_is_the_segments_slope():
    """Within a segment the interpolation is exp(a + b log f) e^{i (c + d log f)}, analytic: the
    central difference inside it has the bound above; outside the band the held ends give 0."""
    f, mag, delta = mounts.read_mount_csv(CSV)
    law = mounts.table(f, mag, delta, extrapolate=True)
    mid = np.sqrt(f[:-1] * f[1:])                  # each segment's middle (log f)
    w = 2 * np.pi * mid
    got = mounts.table_frequency_derivative(f, mag, delta, w, extrapolate=True)
    for i, wi in enumerate(w):
        h = 1e-3 * wi                              # well inside the segment (it spans ~7 % in f)
        d = (law.dynamic_stiffness(wi + h) - law.dynamic_stiffness(wi - h)) / (2 * h)
        # the segment's K''' ~ |K| (|slope| + 1)^3 / w^3 (slopes per unit log f below 1)
        bound = 8 * abs(law.dynamic_stiffness(wi)) * h**2 / wi**3 + 4 * EPS * abs(law.dynamic_stiffness(wi)) / h
        assert abs(got[i] - d) <= bound
    outside = mounts.table_frequency_derivative(f, mag, delta, 2 * np.pi * np.array([1.0, 1000.0]), True)
    assert np.all(outside == 0)


def test_axis_derivatives_carry_the_static_stiffness(mounted):
    """The axis' dK*/dp as :func:`axis_stiffness` builds K* from the static stiffness k: against
    central differences of ``axis_stiffness`` itself (a hydraulic mount's A_p, C1, C2 move k_r)."""
    names = mounted.parameter_names
    p = mounted.parameter_vector()
    f = W / (2 * np.pi)
    for axis in mounts.frequency_dependent_axes(mounted):
        own = mounts._parameter_indices(axis, names)
        kname = f"iso{axis.isolator}_k{axis.axis}"
        got = mounts.axis_derivatives(axis, p[names.index(kname)], W)
        assert set(got) == {kname, *(names[i] for i in own)}
        for name, d in got.items():
            x = p[names.index(name)]

            def K(y, name=name):
                q = p.copy()
                q[names.index(name)] = y
                at = axis.at(dict(zip((names[c] for c in own), q[own])).__getitem__)
                return mounts.axis_stiffness(at, np.array([q[names.index(kname)]]), f)[0]
            fd, bound = _central(K, x, 1e-4 * x)
            assert np.all(np.abs(d - fd) <= bound), (axis.model, name)


# --------------------------------------------------------------------------- the quantities

VARIABLES = ["iso1_kx", "iso1_ky", "iso2_kx", "iso2_ky", "iso1_cx", "iso1_x", "iso2_y", "iso1_angle", "m",
             "iso1x_tau", "iso1x_alpha", "iso1y_k1", "iso1y_c2", "iso2y_c_r", "iso2y_A_p", "iso2y_C1",
             "iso2y_C2", "iso2y_I_i", "iso2y_R_i"]
ROAD = {"speed": "20 m/s", "road": "B", "points": 200}
FREQUENCY_DOMAIN = [
    {"quantity": "seat_av", **ROAD},
    {"quantity": "rms_acc", "dof": "y", **ROAD},
    {"quantity": "rms_output", "output": "tyre_rear", **ROAD},
    {"quantity": "rms_output", "output": "frame_m", **ROAD},       # its force columns move with iso1_x
    {"quantity": "frame_force", "rpm": [1300, 9000], "points": 40, "order": 2},
    {"quantity": "frame_force", "rpm": [1300, 9000], "points": 40, "statistic": "rms", "mount": "iso2"},
    {"quantity": "wbv", "rpm": "5000 rpm", **ROAD},
    {"quantity": "hav", "point": "handlebar", "rpm": "5000 rpm", "speed": "20 m/s", "road": "B"},
    {"quantity": "handling"},
    {"quantity": "sag"},
]
MODAL = [
    {"quantity": "mode_hz", "mode": 3},
    {"quantity": "powertrain_hz", "which": "max"},
    {"quantity": "decoupling", "mode": "bounce"},
    {"quantity": "firing_margin"},
    {"quantity": "band_clearance", "band": ["20 Hz", "40 Hz"]},
]


def _check(model, spec, h, rounding):
    """The gradient by log p against central differences at relative steps h and 2h of the values.

    Bound per entry: truncation h^2 |f'''| / 6, estimated as |D(2h) - D(h)| / 3 (D(2h) - D(h) =
    3 h^2 f''' / 6 + O(h^4)), taken twice, plus the values' rounding ``rounding`` (absolute)
    over the step, 2 rounding / (2h), taken twice.
    """
    q = read_quantity("s.toml", "objectives[0]", spec, model)
    assert q.mounted and q.smooth
    names = model.parameter_names
    idx = [names.index(n) for n in VARIABLES]
    p = model.parameter_vector()
    value, grad = q.gradient(model, p, idx)
    assert value == pytest.approx(q.values(model, p[None])[0], rel=1e-11)
    P = []
    for step in (h, 2 * h):
        for k in idx:
            for sign in (1, -1):
                x = p.copy()
                x[k] *= 1 + sign * step
                P.append(x)
    v = q.values(model, np.array(P)).reshape(2, len(idx), 2)
    D = (v[..., 0] - v[..., 1]) / (2 * np.array([h, 2 * h]))[:, None]          # d f / d log p
    bound = 2 * np.abs(D[1] - D[0]) / 3 + 2 * rounding / h
    got = grad * p[idx]
    err = np.abs(got - D[0])
    assert np.all(err <= bound), {n: (g, d, b) for n, g, d, b, e in zip(VARIABLES, got, D[0], bound, err) if e > b}
    assert np.abs(got).max() > 100 * bound.max()          # the check is not empty
    return err, bound, got


def _id(spec):
    return "-".join(str(spec[k]) for k in ("quantity", "output", "statistic", "mount") if k in spec)


@pytest.mark.parametrize("spec", FREQUENCY_DOMAIN, ids=_id)
def test_frequency_domain_and_static_gradients(mounted, spec):
    """Each value is a linear solve per frequency (and a sum): its rounding below 1e-12 of it
    (a few thousand eps: the solves' conditioning)."""
    q = read_quantity("s.toml", "objectives[0]", spec, mounted)
    scale = abs(q.values(mounted, mounted.parameter_vector()[None])[0])
    _check(mounted, spec, 1e-4, 1e-12 * scale)


@pytest.mark.parametrize("spec", MODAL, ids=lambda s: s["quantity"])
def test_modal_gradients(mounted, spec):
    """Each mode is Brent's root of the nonlinear eigenproblem to a relative 1e-12 of its w
    (analysis.modal.FREQUENCY_RTOL): a frequency's error below 4e-12 of it (the tolerance and the
    bracket's last step); a kinetic-energy share moves by less than 100 per unit of log w
    (it changes by O(1) over a modal gap of more than 1 % of w), so its error is below 4e-10."""
    from isoride.analysis.modal import FREQUENCY_RTOL

    assert FREQUENCY_RTOL <= 1e-12
    q = read_quantity("s.toml", "objectives[0]", spec, mounted)
    f0 = abs(q.values(mounted, mounted.parameter_vector()[None])[0])
    top = mounted.modal().undamped_hz.max()
    rounding = 4e-10 if spec["quantity"] == "decoupling" else 4e-12 * (top if "clearance" in spec["quantity"]
                                                                       or "margin" in spec["quantity"] else f0)
    _check(mounted, spec, 1e-4, rounding)


def test_the_isolators_share_takes_each_mode_at_its_mounts_stiffness(mounted):
    """With frequency-dependent mounts a mode's potential energy is that of Re K*(w) at its own
    frequency (as modal() finds it): the isolators' share against sum_a Re K*_a(w) (d_a phi)^2 (d_a
    each axis' deflection row from the output maps) over phi^T K'(w) phi (K' from the system's own
    stiffness_at, another assembly than the kernel's K). Every isolator axis of this model is
    frequency-dependent; the static rates would move a share by more than 1 % of the energy.
    Each share is a ratio of sums of 16 terms, each exact to 1e-15 of the largest: 1e-12 holds."""
    from isoride.analysis.decoupling import decoupling, isolator_energy_shares
    from isoride.analysis.transfer import signal_matrices

    p = mounted.parameter_vector()
    sys = mounted.system()
    r = mounted.modal()
    phi = r.mode_shapes.T                                               # columns: the undamped modes
    w = 2 * np.pi * r.undamped_hz
    Cq = signal_matrices(mounted, p[None])[5][0]
    names = [sig.name for sig in mounted.outputs]
    laws = {m.name: m for m in sys.mounts}
    assert sorted(laws) == ["front x", "front y", "rear x", "rear y"]
    want = np.empty(len(w))
    for k, wk in enumerate(w):
        Kw = sys.stiffness_at(wk)[0]
        strained = sum(complex(laws[f"{side} {a}"].stiffness(wk)).real * (Cq[names.index(f"iso{i}_d{a}")] @ phi[:, k]) ** 2
                       for i, side in ((1, "front"), (2, "rear")) for a in "xy")
        want[k] = strained / (phi[:, k] @ Kw @ phi[:, k])
    got = isolator_energy_shares(mounted, p, phi, r.undamped_hz)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    K = mounted.matrices(p, route="solve").K                           # the static rates: the old rule
    static = sum(p[mounted.parameter_names.index(f"iso{i}_k{a}")] * (Cq[names.index(f"iso{i}_d{a}")] @ phi) ** 2
                 for i in (1, 2) for a in "xy") / np.einsum("ik,ij,jk->k", phi, K, phi)
    assert np.abs(static - want).max() > 0.01
    d = decoupling(mounted)
    np.testing.assert_allclose(d.isolator_share, want, rtol=0, atol=1e-12)
    with pytest.raises(isoride.InputError, match="needs each mode's frequency"):
        isolator_energy_shares(mounted, p, phi)


def test_statics_ignore_the_mounts_own_parameters(mounted):
    """Sag and handling take the axes' static stiffness: the mounts' own parameters have no
    gradient, and the values are the Kelvin-Voigt model's."""
    kv = isoride.load("kaul2019")
    names = mounted.parameter_names
    own = [k for k, n in enumerate(names) if n not in kv.parameter_names]
    for spec in ({"quantity": "sag"}, {"quantity": "handling"}):
        q = read_quantity("s.toml", "c", spec, mounted)
        value, grad = q.gradient(mounted, mounted.parameter_vector(), own)
        assert np.all(grad == 0)
        assert value == read_quantity("s.toml", "c", spec, kv).values(kv, kv.parameter_vector()[None])[0]


def test_optimize_polishes_a_mounted_study(mounted):
    """Differential evolution then the exact-gradient SLSQP polish on a mounted model's seat a_v,
    mount parameters among the variables: the polish runs and does not make the objective worse."""
    from isoride.studies.distributed import Pool
    from isoride.studies.optimize import optimize
    from isoride.studies.study import parse_study

    study = parse_study({"variables": {"iso1_ky": ["0.5x", "2x"], "iso1x_tau": ["0.1 ms", "1 ms"],
                                       "iso2y_R_i": ["0.5x", "2x"]},
                         "objectives": [{"quantity": "seat_av", "speed": "20 m/s", "road": "B", "points": 100}],
                         "constraints": [{"quantity": "sag", "max": "5 mm"}],
                         "optimizer": {"population": 6, "generations": 2, "seed": 2}}, mounted, "s.toml")
    assert study.smooth
    with Pool(local="process") as pool:
        result = optimize(study, pool, quiet=True)
    p = result.polish
    assert p is not None and p["exact_gradients"] and not any("no exact gradient" in n for n in result.notes)
    assert p["end"] <= p["start"] * (1 + 1e-12)
    assert p["accepted"] and p["end"] < p["start"]             # SLSQP moved it downhill from DE's best
    assert result.objectives[0, 0] == pytest.approx(p["end"], rel=1e-12)
