"""Frequency-dependent isolator mounts: each model's K* against an independent form, the fit's
recoveries, the CLI, the config keys and the rank-one corrections in a model's responses."""
from __future__ import annotations

import numpy as np
import pytest

import isoride
from conftest import ROOT, cli
from isoride.analysis import mounts
from isoride.analysis.transfer import frequency_response, signal_matrices, signal_names
from isoride.analysis.mounts import read_mount_csv
from isoride.cli.mount import fit_mount
from isoride.core.errors import ConfigError, InputError

F = np.geomspace(5.0, 300.0, 60)
EPS = np.finfo(float).eps
SHIPPED_CSV = ROOT / "models" / "mounts" / "rubber-mount.csv"
HYDRAULIC = dict(k_r=2.5e5, c_r=100.0, A_p=5e-3, C1=3e-11, C2=3e-10, I_i=5e6, R_i=3e8)
MAXWELL = (3e5, [(4e4, 4e4 / (2 * np.pi * 10)), (6e4, 6e4 / (2 * np.pi * 50)), (8e4, 8e4 / (2 * np.pi * 200))])


# --- each model's K* ------------------------------------------------------------------------------

def test_kelvin_voigt_and_maxwell_are_their_sums():
    w = 2 * np.pi * F
    assert np.allclose(mounts.kelvin_voigt(3e5, 800).K(F), 3e5 + 1j * w * 800, rtol=1e-15, atol=0)
    k_inf, branches = MAXWELL
    # each branch a spring k_i in series with a damper c_i: 1/K_i = 1/k_i + 1/(i w c_i)
    series = sum(1 / (1 / k + 1 / (1j * w * c)) for k, c in branches)
    assert np.allclose(mounts.maxwell(k_inf, branches).K(F), k_inf + series, rtol=1e-13, atol=0)
    m = mounts.maxwell(k_inf, branches)
    assert m.static == k_inf
    assert abs(m.K(1e9) - (k_inf + sum(k for k, _ in branches))) < 1e-4 * k_inf


def test_fractional_is_the_complex_power():
    k, tau, alpha = 3e5, 5e-4, 0.25
    expected = k * (1 + (1j * 2 * np.pi * F * tau) ** alpha)          # principal branch of the power
    assert np.allclose(mounts.fractional(k, tau, alpha).K(F), expected, rtol=1e-13, atol=0)
    assert mounts.fractional(k, tau, alpha).static == k
    # its loss angle tends to alpha pi / 2 at high frequency, short of it by at most 1/x, x = (w tau)^alpha
    x = (2 * np.pi * 1e12 * tau) ** alpha
    assert 0 < alpha * np.pi / 2 - np.angle(mounts.fractional(k, tau, alpha).K(1e12)) < 1 / x


def test_hydraulic_closed_form_is_the_direct_solve_of_its_equations():
    """At each frequency the chamber, track and force equations solved as a linear system."""
    h = HYDRAULIC
    K = mounts.hydraulic(**h).K(F)
    for f, k in zip(F, K):
        s = 2j * np.pi * f
        # unknowns (p1, p2, q) for x = 1: C1 s p1 + q = A s; C2 s p2 - q = 0; -p1 + p2 + (I s + R) q = 0
        A = np.array([[h["C1"] * s, 0, 1], [0, h["C2"] * s, -1], [-1, 1, h["I_i"] * s + h["R_i"]]])
        p1 = np.linalg.solve(A, np.array([h["A_p"] * s, 0, 0]))[0]
        direct = h["k_r"] + h["c_r"] * s + h["A_p"] * p1
        assert abs(k - direct) <= 1e-9 * abs(direct)
    assert np.isclose(mounts.hydraulic(**h).static, h["k_r"] + h["A_p"] ** 2 / (h["C1"] + h["C2"]), rtol=1e-14)


def test_table_interpolates_in_log_f_and_refuses_outside_its_band():
    ref = mounts.fractional(3e5, 5e-4, 0.25)
    t = mounts.table(F, np.abs(ref.K(F)), np.angle(ref.K(F)))
    assert np.allclose(t.K(F), ref.K(F), rtol=1e-12)
    mid = np.sqrt(F[10] * F[11])          # halfway in log f: the mean of the logs of |K*|
    assert np.isclose(abs(t.K(mid)), np.sqrt(abs(ref.K(F[10])) * abs(ref.K(F[11]))), rtol=1e-12)
    with pytest.raises(InputError, match="covers 5 to 300 Hz"):
        t.K(400.0)
    with pytest.raises(InputError, match="covers"):
        t.static
    held = mounts.table(F, np.abs(ref.K(F)), np.angle(ref.K(F)), extrapolate=True)
    assert held.K(1000.0) == held.K(300.0) and held.static == held.K(5.0).real
    assert "table" in held.describe()


@pytest.mark.parametrize("bad", [lambda: mounts.fractional(3e5, 5e-4, 1.2), lambda: mounts.maxwell(3e5, []),
                                 lambda: mounts.kelvin_voigt(-1, 2), lambda: mounts.table([1, 1], [1, 1], [0, 0])])
def test_bad_parameters_are_refused(bad):
    with pytest.raises(InputError):
        bad()


# --- a one-DOF mass on each mount, through the model's correction code -----------------------------

@pytest.mark.parametrize("mount", [mounts.kelvin_voigt(3e5, 800), mounts.maxwell(*MAXWELL),
                                   mounts.fractional(3e5, 5e-4, 0.25), mounts.hydraulic(**HYDRAULIC)],
                         ids=["kelvin-voigt", "maxwell", "fractional", "hydraulic"])
def test_one_dof_transmissibility_is_the_closed_form(mount):
    """A mass on the mount, base excited: x / x_b = K* / (K* - w^2 m)."""
    m, k, c = 20.0, 2e5, 300.0                     # the matrices' Kelvin-Voigt axis, corrected to K*
    f = np.geomspace(1.0, 300.0, 80)
    w = 2 * np.pi * f
    delta = (mount.K(f) - k - 1j * w * c)[:, None]
    M, C, K = (np.array([[v]]) for v in (m, c, k))
    zero = np.zeros((1, 1))
    # the input is the base force K* x_b, given as (k + i w c) plus its correction per frequency
    ones = np.ones((1, 1))
    X = np.empty(f.size, complex)
    for i in range(f.size):                        # the right-hand side K*(w_i) x_b, one frequency at a time
        Kstar = mount.K(f[i])
        mats = (M, C, K, np.array([[Kstar.real]]), np.array([[Kstar.imag / w[i]]]), ones, zero, zero, zero, zero)
        X[i] = frequency_response(mats, f[i:i + 1], mounts=(ones, zero, delta[i:i + 1]))[0, 0, 0]
    expected = mount.K(f) / (mount.K(f) - w**2 * m)
    assert np.max(np.abs(X - expected) / np.abs(expected)) <= 1e-9


# --- the fit --------------------------------------------------------------------------------------

def _recovers(fit, truth):
    assert np.max(np.abs(fit.values / truth - 1)) <= 1e-6, (fit.values, truth)


def test_maxwell_fit_recovers_three_branches():
    m = mounts.maxwell(*MAXWELL)
    K = m.K(F)
    fit = fit_mount(F, np.abs(K), np.angle(K), "maxwell", 3, starts=6, seed=0)
    k_inf, br = MAXWELL
    order = np.argsort([c / k for k, c in br])
    truth = np.r_[k_inf, [br[i][0] for i in order], [br[i][1] / br[i][0] for i in order]]
    _recovers(fit, truth)


def test_fractional_fit_recovers_its_parameters():
    K = mounts.fractional(3e5, 5e-4, 0.2).K(F)
    _recovers(fit_mount(F, np.abs(K), np.angle(K), "fractional", starts=4), np.array([3e5, 5e-4, 0.2]))


def test_hydraulic_fit_recovers_its_parameters_given_area_and_inertance():
    h = HYDRAULIC
    K = mounts.hydraulic(**h).K(F)
    fit = fit_mount(F, np.abs(K), np.angle(K), "hydraulic", piston_area=h["A_p"], inertance=h["I_i"], starts=6)
    _recovers(fit, np.array([h["k_r"], h["c_r"], h["C1"], h["C2"], h["R_i"]]))


def test_the_shipped_set_is_its_stated_model_and_a_three_branch_maxwell_fits_it():
    f, mag, delta = read_mount_csv(SHIPPED_CSV)
    K = mounts.fractional(300e3, 0.0104, 0.2).K(f)
    rng = np.random.default_rng(19)          # the header's recipe: 1 % multiplicative noise
    noisy_mag = np.abs(K) * (1 + 0.01 * rng.standard_normal(f.size))
    noisy_delta = np.angle(K) * (1 + 0.01 * rng.standard_normal(f.size))
    assert np.allclose(mag, noisy_mag, rtol=1e-5) and np.allclose(delta, noisy_delta, rtol=1e-5)  # 6 digits
    assert f[0] == 5 and f[-1] == 300 and 7.5 < np.degrees(delta).min() and np.degrees(delta).max() < 12.5
    fit = fit_mount(f, mag, delta, "maxwell", 3)
    assert fit.worst_magnitude_pct <= 5 and fit.worst_loss_angle_deg <= 2


def test_a_loss_angle_column_without_an_angle_unit_is_refused_naming_deg_and_rad(tmp_path):
    """'delta (1)' could be radians or the loss factor tan(delta): refused, the message naming
    the units that are read, and 'delta (rad)' read as radians."""
    path = tmp_path / "m.csv"
    path.write_text("f (Hz),|K*| (N/m),delta (1)\n1,1e5,0.1\n10,2e5,0.2\n")
    with pytest.raises(InputError, match=r"m.csv: column 'delta \(1\)'.*'deg' or 'rad'.*loss factor"):
        read_mount_csv(path)
    path.write_text("f (Hz),|K*| (N/m),delta (rad)\n1,1e5,0.1\n10,2e5,0.2\n")
    assert np.allclose(read_mount_csv(path)[2], [0.1, 0.2])


# --- the command line -----------------------------------------------------------------------------

def test_cli_fits_writes_the_fragment_and_the_plot(capsys, tmp_path):
    pytest.importorskip("matplotlib")
    out, png = tmp_path / "fragment.toml", tmp_path / "fit.png"
    rc, text, err = cli(capsys, "mount", "fit", str(SHIPPED_CSV), "--model", "fractional", "--out", str(out),
                        "--plot", str(png), "--starts", "3")
    assert rc == 0, err
    assert "alpha" in text and "std. error" in text and "worst error over the band" in text
    import tomllib

    fragment = tomllib.loads(out.read_text())
    assert fragment["mount"]["model"] == "fractional" and 0 < fragment["mount"]["alpha"] < 1
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_plot_is_written_in_the_format_its_name_asks_for(capsys, tmp_path):
    """--plot fit.pdf writes a PDF and fit.svg an SVG; a name of another format is refused before
    the fit, and nothing is written."""
    pytest.importorskip("matplotlib")
    for name, magic in (("fit.pdf", b"%PDF"), ("fit.svg", b"<?xml")):
        rc, _, err = cli(capsys, "mount", "fit", str(SHIPPED_CSV), "--plot", str(tmp_path / name), "--starts", "1")
        assert rc == 0, err
        assert (tmp_path / name).read_bytes()[:len(magic)] == magic
    rc, out, err = cli(capsys, "mount", "fit", str(SHIPPED_CSV), "--plot", str(tmp_path / "fit.xyz"))
    assert rc == 2 and err.count("\n") == 1 and out == "", err
    assert "the figure's format is read from its name, which must end in .png, .pdf, .svg" in err
    assert not (tmp_path / "fit.xyz").exists()


def test_cli_writes_both_files_or_neither(capsys, tmp_path, monkeypatch):
    """A --plot without matplotlib is refused before the fit; a fragment that cannot be written
    leaves the figure as it was, new or not, and no staged file behind (it wrote the one file,
    or replaced an earlier figure, then failed with exit 2)."""
    pytest.importorskip("matplotlib")
    import errno
    import sys

    from isoride.core import output

    out, png = tmp_path / "fragment.toml", tmp_path / "fit.png"
    argv = ("mount", "fit", str(SHIPPED_CSV), "--out", str(out), "--plot", str(png), "--starts", "1")
    with monkeypatch.context() as m:
        m.setitem(sys.modules, "matplotlib", None)                   # import matplotlib: ImportError
        rc, text, err = cli(capsys, *argv)
    assert rc == 2 and err.count("\n") == 1 and text == "" and "pip install 'isoride[plot]'" in err, err
    assert not out.exists() and not png.exists()
    real = output._create

    def no_space_for_the_fragment(path, data, *args, **kw):
        if ".fragment.toml." in path.name:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, data, *args, **kw)

    monkeypatch.setattr(output, "_create", no_space_for_the_fragment)
    for earlier in (None, b"an earlier figure"):
        if earlier is not None:
            png.write_bytes(earlier)
        rc, text, err = cli(capsys, *argv)
        assert rc == 2 and err.count("\n") == 1 and "No space left on device" in err and text == "", err
        assert not out.exists()
        assert (png.read_bytes() == earlier) if earlier is not None else not png.exists()
        assert sorted(f.name for f in tmp_path.iterdir()) == ([] if earlier is None else ["fit.png"])
    monkeypatch.undo()
    rc, text, err = cli(capsys, *argv)
    assert rc == 0 and out.exists() and png.read_bytes()[:4] == b"\x89PNG" and "std. error" in text, err


def test_cli_a_bad_value_in_the_table_names_the_file(capsys, tmp_path):
    bad = tmp_path / "neg.csv"
    bad.write_text("f (Hz),|K*| (N/mm),delta (deg)\n5,300,8\n5.5,-3,8\n10,310,9\n")
    rc, _, err = cli(capsys, "mount", "fit", str(bad))
    assert rc == 2 and err.count("\n") == 1 and f"{bad}: a table's |K*| must be positive: at f = 5.5 Hz" in err, err


@pytest.mark.parametrize("argv,match", [
    (["--model", "hydraulic"], "--piston-area and --inertance"),
    (["--model", "fractional", "--terms", "2"], "--terms applies"),
    (["--model", "maxwell", "--piston-area", "50 cm^2"], "hydraulic only"),
])
def test_cli_bad_input_is_one_line(capsys, argv, match):
    rc, out, err = cli(capsys, "mount", "fit", str(SHIPPED_CSV), *argv)
    assert rc == 2 and err.count("\n") == 1 and match in err and "Traceback" not in err, err


@pytest.mark.parametrize("option", ["--out", "--plot"])
def test_cli_fit_refuses_to_write_over_its_data(capsys, tmp_path, option):
    """`mount fit DATA --out DATA` (or --plot DATA) is refused before any work, and DATA is left as
    it was (the fragment, or a PNG, had replaced the measurements); a count of starts beyond
    reason is refused too."""
    data = tmp_path / "mount.csv"
    data.write_bytes(SHIPPED_CSV.read_bytes())
    rc, out, err = cli(capsys, "mount", "fit", str(data), "--model", "fractional", option, str(data))
    assert rc == 2 and err.count("\n") == 1 and f"refusing to write {option}" in err and "DATA" in err, err
    assert data.read_bytes() == SHIPPED_CSV.read_bytes() and out == ""
    rc, out, err = cli(capsys, "mount", "fit", str(data), "--starts", "100000000")
    assert rc == 2 and "--starts: must be at most 1000" in err, err


def test_cli_hydraulic_fit_reads_the_piston_area_and_inertance_with_units(capsys, tmp_path):
    """The hydraulic fit's known fluid column from the command line, with units: the fit runs and
    its fragment carries them in SI (50 cm^2 = 5e-3 m^2). (It once stopped on a missing import.)"""
    import tomllib

    out = tmp_path / "h.toml"
    rc, text, err = cli(capsys, "mount", "fit", str(SHIPPED_CSV), "--model", "hydraulic", "--piston-area", "50 cm^2",
                        "--inertance", "5e6 kg/m^4", "--out", str(out))
    assert rc == 0 and "hydraulic fit" in text and "R_i" in text, err
    mount = tomllib.loads(out.read_text())["mount"]
    assert mount["model"] == "hydraulic" and mount["A_p"] == "0.005 m^2" and mount["I_i"] == "5000000 kg/m^4", mount


def test_cli_bad_csv_is_one_line(capsys, tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("f,|K*| (N/mm),delta (deg)\n5,300,8\n10,310,9\n")
    rc, out, err = cli(capsys, "mount", "fit", str(bad))
    assert rc == 2 and err.count("\n") == 1 and "states no unit" in err, err


# --- mounts in the model ----------------------------------------------------------------------------

KAUL = (ROOT / "models" / "kaul2019.toml").read_text()


def _with_mount(tmp_path, line, name="m.toml"):
    path = tmp_path / name
    path.write_text(KAUL.replace('angle = "0 deg"\n', f'angle = "0 deg"\n{line}\n'))
    return isoride.load(path)


def test_explicit_kelvin_voigt_gives_the_same_numbers(tmp_path):
    base, kv = isoride.load("kaul2019"), _with_mount(tmp_path, 'mount = { model = "kelvin-voigt" }')
    f = np.geomspace(0.5, 200, 40)
    assert np.array_equal(kv.transfer(f), base.transfer(f))
    assert np.array_equal(np.asarray(kv.frf(f)), np.asarray(base.frf(f)))
    assert np.array_equal(kv.modal().undamped_hz, base.modal().undamped_hz)
    rpm = np.linspace(1300, 10500, 11)
    assert np.array_equal(kv.engine_response(rpm).values, base.engine_response(rpm).values)


def test_model_mounts_are_each_axis_with_its_dynamic_stiffness(tmp_path):
    """Per frequency, the mount model is the Kelvin-Voigt model whose k and c are Re K* and Im K*/w."""
    model = _with_mount(tmp_path, 'mount = { model = "fractional", tau = "0.34 ms", alpha = 0.3 }')
    f = np.geomspace(2.0, 300.0, 12)
    H = model.transfer(f, params=np.tile(model.parameter_vector(), (2, 1)))[0]
    p = model.parameter_vector()
    names = model.parameter_names
    for i, fi in enumerate(f):
        q = p.copy()
        for n in (1, 2):
            for ax in "xy":
                K = mounts.fractional(p[names.index(f"iso{n}_k{ax}")], 0.34e-3, 0.3).K(fi)
                q[names.index(f"iso{n}_k{ax}")], q[names.index(f"iso{n}_c{ax}")] = K.real, K.imag / (2 * np.pi * fi)
        ref = frequency_response(signal_matrices(model, q), [fi])[0]
        # both solve Z X = R of the same entries, summed in another order: rounding of cond(Z) eps
        cond = np.linalg.cond(signal_matrices(model, q)[2] - (2 * np.pi * fi) ** 2 * signal_matrices(model, q)[0])
        assert np.max(np.abs(H[i] - ref)) <= 100 * cond * EPS * np.max(np.abs(ref)), fi
    frf = np.asarray(model.frf(f, route="solve"))
    dofs = [signal_names(model, "output").index(d) for d in model.dofs]
    assert np.allclose(frf, H[:, dofs, :2], rtol=0, atol=1e-12 * np.abs(frf).max())


def test_routes_that_cannot_take_mounts_refuse_naming_the_isolator(tmp_path):
    model = _with_mount(tmp_path, 'mount_y = { model = "maxwell", branches = [["80 N/mm", "250 N*s/m"]] }')
    f = np.geomspace(1, 50, 5)
    for call in (lambda: model.psd(f, 20.0, route="modal"), lambda: model.frf(f, route="modal")):
        with pytest.raises(InputError, match="isolator 'front'.*route=\"solve\""):
            call()
    model.engine_response(np.linspace(2000, 6000, 5))      # "auto": the C route with the mounts


@pytest.mark.parametrize("line,key", [
    ('mount = { model = "rubber" }', "isolators[0].mount.model"),
    ('mount = { model = "fractional", tau = "0.5 ms" }', "isolators[0].mount.alpha"),
    ('mount = { model = "fractional", tau = "0.5 N", alpha = 0.2 }', "isolators[0].mount.tau"),
    ('mount_x = { model = "maxwell", branches = [["1 N/mm"]] }', "isolators[0].mount_x.branches[0]"),
    ('mount = { model = "kelvin-voigt", tau = "1 s" }', "isolators[0].mount.tau"),
    ('mount = { model = "fractional", tau = "0.5 ms", alpha = 1.0 }',
     "isolators[0].mount.alpha: expected a number above 0 and below 1 (the fractional order), got 1.0"),
])
def test_bad_mount_keys_name_the_file_and_key(tmp_path, line, key):
    with pytest.raises(ConfigError) as exc:
        _with_mount(tmp_path, line)
    assert key in str(exc.value) and "m.toml" in str(exc.value)


def test_a_hydraulic_mount_stiffer_than_its_axis_is_refused(tmp_path):
    line = ('mount = { model = "hydraulic", c_r = "100 N*s/m", A_p = "50 cm^2", C1 = "3e-11 m^5/N", '
            'C2 = "3e-11 m^5/N", I_i = "5e6 kg/m^4", R_i = "3e8 N*s/m^5" }')
    with pytest.raises(ConfigError, match="k_r would not be positive"):
        _with_mount(tmp_path, line).transfer([10.0])


@pytest.mark.parametrize("f, mag, delta, words", [
    ([1, 2, 3], [1e5, -5e4, 1e5], [0.1] * 3, "|K*| must be positive: at f = 2 Hz, -50000 N/m"),
    ([1, 3, 2], [1e5] * 3, [0.1] * 3, "strictly increasing: at f = 2 Hz, not above the frequency before it"),
    ([0, 1, 2], [1e5] * 3, [0.1] * 3, "strictly increasing: at f = 0 Hz, not positive"),
    ([1, 2, 3], [1e5] * 3, [0.1, 0.1, 1.6], "within +-90 deg: at f = 3 Hz, 91.6732 deg"),
])
def test_a_bad_table_names_the_frequency_of_its_first_bad_point(f, mag, delta, words):
    with pytest.raises(isoride.InputError) as caught:
        mounts.table(f, mag, delta)
    assert words in str(caught.value), str(caught.value)
