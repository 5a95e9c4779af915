"""Analyses against independent references: closed forms, time vs frequency domain, the
road spectrum's variance, ISO 8041-1 Annex B, and mode pairing under heavy damping."""
import json

import numpy as np
import scipy.linalg
import pytest

import isoride
from conftest import ISORIDE, run
from isoride.analysis.comfort import comfort, comfort_bands, weighting
from isoride.core.errors import InputError
from isoride.analysis.frf import frf
from isoride.kernels.system import wheelbase_filter
from isoride.analysis.modal import modal
from isoride.analysis.psd import psd
from isoride.analysis.roads import ISO8608, ISO8608_CLASSES, Sinusoid, road_spectrum
from isoride.kernels.system import LinearSystem
from isoride.analysis.timeresp import time_response


def sdof(m=10.0, k=4e4, c=120.0, wheelbase=1.0):
    """Mass on a spring-damper to the front road input: m x'' + c (x' - u') + k (x - u) = 0."""
    return LinearSystem([[m]], [[c]], [[k]], [[k, 0.0]], [[c, 0.0]], dofs=("x",), wheelbase=wheelbase)


def test_sdof_modes_and_transmissibility_peak_closed_form():
    m, k, c = 10.0, 4e4, 120.0
    s = sdof(m, k, c)
    wn, zeta = np.sqrt(k / m), c / (2 * np.sqrt(k * m))
    r = modal(s)
    assert r.undamped_hz[0] == pytest.approx(wn / (2 * np.pi), rel=1e-12)
    assert r.damping_ratio[0] == pytest.approx(zeta, rel=1e-10)
    assert r.damped_hz[0] == pytest.approx(wn * np.sqrt(1 - zeta**2) / (2 * np.pi), rel=1e-10)
    # Base-excitation transmissibility and its peak at r* = sqrt(sqrt(1 + 8 z^2) - 1) / (2 z).
    ratio = np.linspace(0.2, 3, 4001)
    T = frf(s, ratio * wn / (2 * np.pi)).values[:, 0, 0]
    closed = np.sqrt((1 + (2 * zeta * ratio) ** 2) / ((1 - ratio**2) ** 2 + (2 * zeta * ratio) ** 2))
    np.testing.assert_allclose(np.abs(T), closed, rtol=1e-12)
    r_peak = np.sqrt(np.sqrt(1 + 8 * zeta**2) - 1) / (2 * zeta)
    f_fine = np.linspace(0.99, 1.01, 20001) * r_peak * wn / (2 * np.pi)
    got = f_fine[np.argmax(np.abs(frf(s, f_fine).values[:, 0, 0]))]
    assert got == pytest.approx(r_peak * wn / (2 * np.pi), rel=1e-5)


def test_overdamped_modes_closed_form():
    """An overdamped mode has two real roots l1 l2 = wn^2, l1 + l2 = -2 zeta wn: its zeta is
    -(l1 + l2) / (2 sqrt(l1 l2)), its damped frequency 0. A mass on a spring with zeta = 3, and
    a two-DOF system with stiffness-proportional damping (zeta_r = beta w_r / 2) whose upper mode
    is overdamped (1.5) and lower one not. The roots' rounding is that of eig, a few eps of the
    largest |lambda| (under 40 times the smallest here): 1e-12."""
    m, k = 10.0, 4e4
    wn = np.sqrt(k / m)
    r = modal(sdof(m, k, 3 * 2 * np.sqrt(k * m)))
    assert r.damping_ratio[0] == pytest.approx(3.0, rel=1e-12) and r.damped_hz[0] == 0.0
    assert r.eigenvalues[0].real == pytest.approx(-wn * (3 - np.sqrt(8)), rel=1e-12)    # the slower root
    M, K = np.diag([2.0, 1.0]), 1e4 * np.array([[3.0, -1.0], [-1.0, 1.0]])
    w = np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True))
    beta = 2 * 1.5 / w[1]
    two = LinearSystem(M, beta * K, K, np.zeros((2, 2)), np.zeros((2, 2)), ("a", "b"), 1.0)
    r = modal(two)
    np.testing.assert_allclose(r.undamped_hz, w / (2 * np.pi), rtol=1e-12)
    np.testing.assert_allclose(r.damping_ratio, [beta * w[0] / 2, 1.5], rtol=1e-12)
    assert r.damped_hz[1] == 0.0 and r.damped_hz[0] == pytest.approx(w[0] * np.sqrt(1 - (beta * w[0] / 2) ** 2)
                                                                       / (2 * np.pi), rel=1e-12)


def test_an_overdamped_mode_on_a_maxwell_mount_closed_form():
    """A mass on a Maxwell mount (k_inf + a branch k1, c1) and a damper of three times critical:
    m s^2 + c s + k_inf + k1 c1 s / (k1 + c1 s) = 0 is a cubic with three real roots, the fastest
    near the branch's relaxation -k1/c1 (a mount mode), the other two the structure's overdamped
    pair, whose zeta is -(l1 + l2) / (2 sqrt(l1 l2)). np.roots and eig each to a few eps of the
    largest root (100 times the smallest): 1e-11."""
    from isoride.analysis import mounts
    from isoride.kernels.system import MountAxis

    m, k_inf, k1, c1 = 10.0, 4e4, 1e4, 10.0
    c = 3 * 2 * np.sqrt(k_inf * m)
    axis = MountAxis("m y", np.ones(1), k_inf, 0.0, mounts.maxwell(k_inf, [(k1, c1)]))
    zero = np.zeros((1, 2))
    r = modal(LinearSystem([[m]], [[c]], [[k_inf]], zero, zero, ("y",), 1.0, mounts=(axis,)))
    roots = np.roots(np.polymul([m, c, k_inf], [c1, k1]) + [0.0, 0.0, k1 * c1, 0.0])
    assert np.all(np.abs(roots.imag) == 0)
    l_slow, l_fast, l_mount = sorted(roots.real, key=abs)
    assert r.damping_ratio[0] == pytest.approx(-(l_slow + l_fast) / (2 * np.sqrt(l_slow * l_fast)), rel=1e-11)
    assert r.damped_hz[0] == 0.0 and r.eigenvalues[0].real == pytest.approx(l_slow, rel=1e-11)
    assert len(r.mount_modes) == 1 and r.mount_modes[0].eigenvalue.real == pytest.approx(l_mount, rel=1e-11)


def test_two_dof_quarter_car_closed_form_frequencies():
    """Sprung mass on a suspension over an unsprung mass on a tyre: roots of the quartic."""
    ms, mu, ks, kt = 250.0, 35.0, 2e4, 2e5
    M = np.diag([ms, mu])
    K = np.array([[ks, -ks], [-ks, ks + kt]])
    s = LinearSystem(M, np.zeros((2, 2)), K, [[0, 0], [kt, 0]], np.zeros((2, 2)), ("ys", "yu"), 1.0)
    # det(K - w^2 M) = 0  ->  ms mu w^4 - (ms (ks + kt) + mu ks) w^2 + ks kt = 0
    a, b, c = ms * mu, -(ms * (ks + kt) + mu * ks), ks * kt
    w2 = np.sort(np.roots([a, b, c]).real)
    np.testing.assert_allclose(modal(s).undamped_hz, np.sqrt(w2) / (2 * np.pi), rtol=1e-12)
    # Undamped static transmissibility is 1 for both; sprung |T| = ks kt / det at any w.
    f = np.array([0.3, 5.0, 30.0])
    w = 2 * np.pi * f
    det = (ks - w**2 * ms) * (ks + kt - w**2 * mu) - ks**2
    np.testing.assert_allclose(frf(s, f).values[:, 0, 0].real, ks * kt / det, rtol=1e-12)


def test_wheelbase_filter_zeros_for_equal_front_and_rear():
    V, p = 17.0, 1.4
    k = np.arange(4)
    f_zero = (2 * k + 1) * V / (2 * p)
    f = np.concatenate([f_zero, [0.0, V / p]])
    H = np.ones((f.size, 1, 2), complex)
    Hs = wheelbase_filter(H, f, V, p)[:, 0]
    np.testing.assert_allclose(np.abs(Hs[:4]), 0, atol=1e-12)
    np.testing.assert_allclose(np.abs(Hs[4:]) ** 2, 4.0, rtol=1e-12)   # 4 cos^2(w p / 2V) = 4


@pytest.fixture(scope="module")
def paper_model():
    return isoride.load("kaul2019")


def test_time_domain_steady_state_matches_frequency_response(paper_model):
    """The time response's steady state against the FRF, amplitude and phase. The integrator is
    exact for the input it is given, the samples joined by straight lines; that line's component
    at w is the sine's times sinc^2(w h / 2) (the triangle's transform, real: no phase), which is
    divided out. What remains is the start's transient, below exp(-sigma t0) of it at t0 = 12 s,
    sigma = min zeta w = 1.59 /s: 5e-9 times the transient's size over the steady state's, so
    1e-7 allows it 20 times the steady state."""
    road = Sinusoid(0.02, 6.0, 17.0)
    f0 = road.frequency_hz
    dt = 1.0 / (f0 * 400)
    t = np.arange(0.0, 14.0, dt)
    r = time_response(paper_model, t, road)
    modes = paper_model.modal()
    sigma = np.min(modes.damping_ratio * 2 * np.pi * modes.undamped_hz)
    assert np.exp(-sigma * 12.0) < 6e-9
    tail = t > 12.0
    X = np.column_stack([np.sin(2 * np.pi * f0 * t[tail]), np.cos(2 * np.pi * f0 * t[tail])])
    coef, *_ = np.linalg.lstsq(X, r.displacement[tail], rcond=None)
    measured = (coef[0] + 1j * coef[1])  # response = Im(A e^{i w t}) -> A = a_sin + i a_cos
    H = frf(paper_model, [f0], kind="displacement", speed=17.0).values[0]
    wh = 2 * np.pi * f0 * dt
    expected = 0.02 * H * (np.sin(wh / 2) / (wh / 2)) ** 2
    np.testing.assert_allclose(measured / expected, 1.0, rtol=0, atol=1e-7)


def test_time_response_integrates_a_free_sdof_exactly():
    s = sdof(m=2.0, k=800.0, c=4.0)
    # A step of road height 1 at t = 0: x(t) follows the closed form of a step base input.
    class Step:
        def inputs(self, t, wheelbase):
            u = np.where(t >= 0, 1.0, 0.0)
            return np.stack([u, 0 * u], -1), np.zeros((t.size, 2))
    t = np.linspace(0, 2, 2001)
    x = time_response(s, t, Step()).displacement[:, 0]
    wn, z = np.sqrt(400.0), 4.0 / (2 * np.sqrt(1600.0))
    wd = wn * np.sqrt(1 - z**2)
    # With u = 1 from t = 0 (and ud = 0): m x'' + c x' + k x = k -> x = 1 - e^{-z wn t}(cos + z wn/wd sin)
    closed = 1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z * wn / wd * np.sin(wd * t))
    np.testing.assert_allclose(x, closed, atol=1e-12)


def test_paper_claims_on_the_sinusoidal_road(paper_model):
    t = np.arange(0, 3, 5e-4)
    r = time_response(paper_model, t, Sinusoid(0.02, 6.0, 17.0))
    assert np.abs(r.displacement[:, 0]).max() < 0.02      # sprung bounce below the 20 mm input
    assert r.displacement.shape == (t.size, 8)
    assert np.all(r.displacement[0] == 0)                 # starts at rest


def test_road_psd_variance_matches_integral():
    road = ISO8608("C", speed=20.0, seed=7, n_waves=400)
    from scipy.integrate import quad

    integral, _ = quad(road.spectrum.spatial, road.n_min, road.n_max, epsrel=1e-12, limit=200)
    assert road.variance() == pytest.approx(integral, rel=1e-10)
    # Over a length holding a whole number of every component's cycles, the synthesised
    # profile's sample variance is that sum too (bands of 0.01 cycles/m from 0.01: n_i L odd).
    road = ISO8608("C", speed=20.0, seed=7, n_min=0.01, n_max=4.01, n_waves=400)
    x = np.linspace(0, 200.0, 20001)[:-1]
    z, _ = road.profile(x)
    assert np.var(z) == pytest.approx(road.variance(), rel=1e-9)
    integral, _ = quad(road.spectrum.spatial, road.n_min, road.n_max, epsrel=1e-12, limit=200)
    assert np.var(z) == pytest.approx(integral, rel=1e-9)


def test_iso8608_class_table():
    assert ISO8608_CLASSES["A"] == pytest.approx(16e-6)
    assert ISO8608_CLASSES["D"] == pytest.approx(1024e-6)
    assert ISO8608_CLASSES["H"] == pytest.approx(262144e-6)
    s = road_spectrum("b")
    assert s.spatial(0.1) == pytest.approx(64e-6) and s.spatial(1.0) == pytest.approx(64e-8)
    # Temporal PSD for w = 2: Gd(n0) n0^2 V / f^2.
    assert s.temporal(np.array([4.0]), 20.0)[0] == pytest.approx(64e-6 * 0.01 * 20 / 16)
    with pytest.raises(InputError, match="unknown road"):
        road_spectrum("Z")


def test_psd_equals_frf_squared_times_road(paper_model):
    f = np.linspace(0.5, 40, 300)
    P = psd(paper_model, f, 20.0, "A")
    H = frf(paper_model, f, kind="acceleration", speed=20.0).values
    Gz = 16e-6 * 0.1**2 * 20.0 / f**2
    np.testing.assert_allclose(P.values, np.abs(H) ** 2 * Gz[:, None], rtol=1e-12)
    np.testing.assert_allclose(P.rms, np.sqrt(np.trapezoid(P.values, f, axis=0)), rtol=1e-12)


def test_iso_weightings_annex_b():
    assert abs(weighting("Wk", [1.0])[0]) == pytest.approx(0.4825, rel=1e-3)
    assert abs(weighting("Wk", [10**0.6])[0]) == pytest.approx(0.9648, rel=1e-3)
    assert abs(weighting("Wd", [1.0])[0]) == pytest.approx(1.011, rel=1e-3)


def test_comfort_bands_overlap():
    assert comfort_bands(0.2) == ("not uncomfortable",)
    assert comfort_bands(0.55) == ("a little uncomfortable", "fairly uncomfortable")
    assert comfort_bands(3.0) == ("extremely uncomfortable",)


def test_comfort_seat_checks(paper_model):
    with pytest.raises(InputError, match="within the wheelbase"):
        comfort(paper_model, 20.0, seat=(1.0, 0.2))
    r = comfort(paper_model, 20.0, "A")
    assert r.total == pytest.approx(np.sqrt(sum((k * r.weighted_rms[a]) ** 2 for a, k in
                                                 (("vertical", 1), ("fore-aft", 1), ("pitch", 0.4)))))


def _track_by_continuation(system, steps=400):
    """Follow each undamped mode's eigenvalue as damping grows from 0 to its full value."""
    from scipy.linalg import eigh

    w2, _ = eigh(system.K, system.M)
    current = 1j * np.sqrt(w2)
    for s in np.linspace(0, 1, steps + 1)[1:]:
        part = LinearSystem(system.M, s * system.C, system.K, system.Khat, system.Chat, system.dofs, 1.0)
        lam = np.linalg.eigvals(part.state_matrix())
        lam = lam[lam.imag >= 0]
        current = np.array([lam[np.argmin(np.abs(lam - c))] for c in current])
    return current


def test_mode_pairing_survives_heavy_damping(paper_model):
    sys_ = paper_model.system()
    r = modal(sys_)
    assert (r.damping_ratio > 0.5).sum() >= 2      # Table 1 has two modes above 0.5
    # Heavily damped modes reorder: damped frequencies are not in undamped order.
    assert np.any(np.diff(r.damped_hz) < 0)
    tracked = _track_by_continuation(sys_)
    np.testing.assert_allclose(r.eigenvalues, tracked, rtol=1e-6)


def test_batched_frf_and_psd_match_single_calls(paper_model):
    f = np.geomspace(1, 50, 50)
    P = np.tile(paper_model.parameter_vector(), (3, 1))
    P[:, paper_model.parameter_names.index("iso1_ky")] *= [0.5, 1.0, 2.0]
    H = paper_model.frf(f, kind="acceleration", params=P)
    assert H.values.shape == (3, 50, 8, 2)
    S = paper_model.psd(f, speed=20.0, road="A", params=P)
    assert S.values.shape == (3, 50, 8) and S.rms.shape == (3, 8)
    single = paper_model.psd(f, speed=20.0, road="A")
    np.testing.assert_allclose(S.values[1], single.values, rtol=1e-9)   # another route: 1e-9
    np.testing.assert_allclose(S.rms[1], single.rms, rtol=1e-9)


def test_rigid_twin_has_the_merged_dofs(paper_model):
    rigid = paper_model.rigid()
    assert rigid.dofs == ("y", "theta", "y_f", "x_r", "y_r")
    M = rigid.matrices().M
    assert M[0, 0] == 325.0 and M[1, 1] == 46.0


@pytest.mark.parametrize("args,message", [
    (["psd", "kaul2019", "--speed", "0"], "argument --speed: must be a positive finite value in m/s"),
    (["frf", "kaul2019", "--speed", "20 kg"], "argument --speed: cannot read '20 kg' as a value in m/s"),
    (["frf", "kaul2019", "--fmin", "10", "--fmax", "1"], "fmin must be below fmax"),
    (["frf", "kaul2019", "--points", "0"], "argument --points: must be a positive integer"),
    (["psd", "kaul2019", "--road", "Q"], "argument --road: invalid choice: 'Q'"),
    (["comfort", "kaul2019", "--seat", "1.5", "0.3"], "within the wheelbase"),
    (["time", "kaul2019", "--dt", "-1"], "argument --dt: must be a positive finite value in s"),
])
def test_cli_argument_errors(args, message, tmp_path):
    out = tmp_path / "x.csv"
    r = run([*ISORIDE, *args, "--csv", str(out)] if args[0] in ("psd", "frf") else [*ISORIDE, *args])
    assert r.returncode == 2, r.stdout
    assert message in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


def test_cli_speeds_and_times_take_their_units(capsys):
    """--speed "72 km/h" is 20 m/s, --duration "500 ms" 0.5 s, --wavelength "600 cm" 6 m: the
    same results as the bare SI numbers."""
    import json

    from conftest import cli

    for bare, united in ((["psd", "kaul2019", "--points", "9", "--speed", "20"], ["--speed", "72 km/h"]),
                         (["frf", "kaul2019", "--points", "9", "--speed", "20"], ["--speed", "72 km/h"]),
                         (["time", "kaul2019", "--duration", "0.5", "--wavelength", "6"],
                          ["--duration", "500 ms", "--wavelength", "600 cm"])):
        rc, a, err = cli(capsys, *bare, "--json")
        assert rc == 0, err
        swapped = list(bare)
        for k in range(0, len(united), 2):
            swapped[swapped.index(united[k]) + 1] = united[k + 1]
        rc, b, err = cli(capsys, *swapped, "--json")
        assert rc == 0, err
        assert json.loads(a) == json.loads(b)


def test_a_time_response_notes_rotations_beyond_the_small_angle_model(capsys):
    """The response is linear: a 5 m sinusoid on a 6 m wavelength turns theta through 10 rad,
    which the result notes (text, --json) as events do; the paper's road (20 mm, 1.8 deg) has no
    note."""
    import json

    from conftest import cli

    rc, text, err = cli(capsys, "time", "kaul2019", "--amplitude", "5", "--json")
    assert rc == 0, err
    notes = json.loads(text)["notes"]
    assert any(n.startswith("theta reaches") and "beyond the small-angle model's 0.1 rad" in n for n in notes)
    assert [f"isoride: note: {n}" for n in notes] == err.splitlines()
    rc, text, err = cli(capsys, "time", "kaul2019", "--json")
    assert rc == 0 and json.loads(text)["notes"] == [] and err == ""


def test_cli_modal_json_keys():
    r = run([*ISORIDE, "modal", "kaul2019", "--json"])
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert set(out) >= {"dofs", "undamped_hz", "damped_hz", "damping_ratio", "mode_shapes", "description"}
    assert out["undamped_hz"] == sorted(out["undamped_hz"])
    assert all(max(abs(v) for v in s) == pytest.approx(1) and max(s, key=abs) > 0 for s in out["mode_shapes"])


def test_cli_modal_csv(tmp_path):
    out = tmp_path / "modes.csv"
    r = run([*ISORIDE, "modal", "kaul2019", "--csv", str(out)])
    assert r.returncode == 0, r.stderr
    lines = out.read_text().splitlines()
    assert lines[0].startswith("mode,undamped (Hz),damped (Hz),damping_ratio (1),shape_y (m)") and len(lines) == 9
    assert float(lines[1].split(",")[1]) == pytest.approx(isoride.load("kaul2019").modal().undamped_hz[0])


def test_cli_psd_csv(tmp_path):
    out = tmp_path / "psd.csv"
    r = run([*ISORIDE, "psd", "kaul2019", "--points", "20", "--csv", str(out)])
    assert r.returncode == 0, r.stderr
    lines = out.read_text().splitlines()
    assert lines[0].split(",") == ["f (Hz)", *(f"{d} (({u}/s²)²/Hz)" for d, u in
                                               zip(["y", "theta", "y_f", "x_r", "y_r", "x_p", "y_p", "gamma"],
                                                   ["m", "rad", "m", "m", "m", "m", "m", "rad"]))]
    assert len(lines) == 21


def test_compare_pairs_modes_by_shape_not_index():
    """pair_modes against a brute-force search over every one-to-one assignment, with the MAC
    written out; and the pairing follows the shapes when the rigid modes are reordered."""
    import itertools

    from isoride.analysis.compare import compare, pair_modes

    rng = np.random.default_rng(3)
    iso_dofs, rig_dofs = ("a", "b", "c", "d", "e"), ("b", "d", "a")
    iso = rng.normal(size=(5, 5))
    rig = iso[[3, 0, 4]][:, [1, 3, 0]] + 0.05 * rng.normal(size=(3, 3))  # noisy copies of modes 4, 1, 5
    got = pair_modes(iso, iso_dofs, rig, rig_dofs)
    sub = iso[:, [1, 3, 0]]
    macs = lambda r, i: np.dot(rig[r], sub[i]) ** 2 / (np.dot(rig[r], rig[r]) * np.dot(sub[i], sub[i]))  # noqa: E731
    best = max(itertools.permutations(range(5), 3), key=lambda c: sum(macs(r, i) for r, i in enumerate(c)))
    assert [i for _, i, _ in got] == list(best) == [3, 0, 4]
    assert all(m == pytest.approx(macs(r, i), rel=1e-12) for r, i, m in got)
    flipped = pair_modes(iso, iso_dofs, rig[::-1], rig_dofs)
    assert [i for _, i, _ in flipped] == [4, 0, 3]

    c = compare(isoride.load("kaul2019"))
    pairs = {r: i for r, i, _ in c.pairs}
    assert pairs == {0: 0, 1: 1, 2: 5, 3: 6, 4: 7}     # powertrain modes 3-5 have no rigid partner
    assert c.unpaired() == [2, 3, 4]
    assert "paired by mode shape" in c.table() and "(isolated only)" in c.table()


def test_a_mode_is_described_by_its_kinetic_energy_not_its_amplitudes():
    """Two DOFs, one in m (200 kg), one in rad (1 kg m^2), coupled: in the lower mode the rotation
    has the larger amplitude (in rad) but the translation the larger share of the kinetic energy
    (phi_i (M phi)_i / phi^T M phi, computed here from SciPy's eigh); the description names the
    translation first, and names the rotation only at its energy share."""
    from scipy.linalg import eigh

    M, K = np.diag([200.0, 1.0]), np.array([[4.0e4, 2.0e3], [2.0e3, 1.0e3]])
    system = LinearSystem(M, 1e-3 * K, K, np.zeros((2, 2)), np.zeros((2, 2)), ("z", "a"), 1.0,
                          dof_units=("m", "rad"), dof_descriptions=("bounce", "pitch"))
    _, phi = eigh(K, M)
    for k in range(2):
        shape = phi[:, k]
        energy = shape * (M @ shape) / (shape @ M @ shape)
        main, other = np.argmax(energy), np.argmin(energy)
        assert energy[main] > energy[other]
        expected = ("bounce", "pitch")[main]
        if energy[other] >= 0.15:
            expected += " coupled with " + ("bounce", "pitch")[other]
        elif energy[other] >= 0.05:
            expected += " with some " + ("bounce", "pitch")[other]
        assert modal(system).description[k] == expected
    lower = phi[:, 0]
    assert abs(lower[1]) > abs(lower[0]) and "bounce" == modal(system).description[0].split()[0]   # the case bites


def test_the_modes_main_motions_are_the_papers(paper_model):
    """Table 1 names each mode by its main motion first; seven of the eight are the DOF of the
    largest kinetic energy share. The 13.64 Hz mode, which the paper calls powertrain pitch, holds
    47 % of its kinetic energy in powertrain bounce and 18 % in its pitch (amplitudes in rad, not
    energy, make it a pitch), so the model names bounce first there."""
    from isoride.studies.targets import PHRASES, _phrases

    paper = ["Sprung mass bounce coupled with sprung mass pitch, powertrain bounce and powertrain pitch",
             "Sprung mass pitch coupled with powertrain pitch", "Powertrain fore-aft coupled with rear unsprung fore-aft",
             "Powertrain pitch with some powertrain bounce", "Powertrain pitch with some rear unsprung hop",
             "Rear unsprung hop with some powertrain pitch", "Front unsprung hop mode", "Rear unsprung fore-aft mode"]
    r = modal(paper_model.system())
    ours = [_phrases(d, PHRASES)[0][0] for d in r.description]
    theirs = [_phrases(d, PHRASES)[0][0] for d in paper]
    assert [k for k in range(8) if ours[k] != theirs[k]] == [3]
    assert (ours[3], theirs[3]) == ("y_p", "gamma")
    e = r.energy_distribution[3]
    assert e[r.dofs.index("y_p")] > 0.4 and 0.1 < e[r.dofs.index("gamma")] < 0.25
