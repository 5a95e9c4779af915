"""Vibration exposure: the hand-arm weighting Wh against its closed form, A(8) and the times to
the Directive's values by hand, the hand-arm values at kaul2019's grips from the engine orders and
from the road against hand computations, the study quantities' exact gradients against central
differences, and the command line."""
import json
import math

import numpy as np
import pytest

import isoride
from conftest import cli
from isoride.analysis.comfort import weighting
from isoride.analysis.exposure import HAND_BAND_HZ, HAND_POINTS, THRESHOLDS, daily_exposure, hand_grid, time_to_reach
from isoride.analysis.engine import shaking_orders
from isoride.core.errors import InputError
from isoride.studies.study import parse_study
from test_output_units import check_units, read_csv

EPS = np.finfo(float).eps
# ISO 8041-1's exact parameters of Wh, Hz
F1, F2, F3, F4, Q4 = 10 ** 0.8, 10 ** 3.1, 100 / (2 * math.pi), 100 / (2 * math.pi), 0.64


@pytest.fixture(scope="module")
def kaul():
    return isoride.load("kaul2019")


def wh_squared(f):
    """|Wh(f)|² from the magnitudes of its factors: Butterworth high- and low-pass of second order,
    |H|² = f⁴/(f⁴ + f1⁴) and f2⁴/(f⁴ + f2⁴), and the transition (1 + s/w3)/(1 + s/(Q4 w4) + s²/w4²)."""
    f = np.asarray(f, float)
    high = f ** 4 / (f ** 4 + F1 ** 4)
    low = F2 ** 4 / (f ** 4 + F2 ** 4)
    transition = (1 + (f / F3) ** 2) / ((1 - (f / F4) ** 2) ** 2 + (f / (Q4 * F4)) ** 2)
    return high * low * transition


# --------------------------------------------------------------------------- the weighting

def test_wh_is_the_closed_form():
    """Wh against ISO 8041-1's closed form evaluated anew: in 50-digit complex arithmetic (mpmath),
    and as the product of its factors' magnitudes.

    (ISO 5349-1's tabulated one-third-octave factors: test_wh_against_iso_5349_1_table_a2.) Each factor takes about ten floating-point operations, each within eps/2 relative, on terms
    whose modulus does not cancel (where a real part cancels, at a corner, the imaginary part is
    of order 1): the complex value is within 30 eps, and rtol = 100 eps bounds that.
    """
    mpmath = pytest.importorskip("mpmath")
    mpmath.mp.dps = 50
    f = np.geomspace(0.1, 5000.0, 60)
    W = weighting("Wh", f)
    w1, w2 = 2 * mpmath.pi * mpmath.power(10, mpmath.mpf("0.8")), 2 * mpmath.pi * mpmath.power(10, mpmath.mpf("3.1"))
    w3 = w4 = mpmath.mpf(100)                                        # f3 = f4 = 100 / (2 pi) Hz
    q4 = mpmath.mpf("0.64")
    for fk, Wk in zip(f, W):
        s = 2j * mpmath.pi * mpmath.mpf(fk)
        high = 1 / (1 + mpmath.sqrt(2) * w1 / s + (w1 / s) ** 2)
        low = 1 / (1 + mpmath.sqrt(2) * s / w2 + (s / w2) ** 2)
        exact = high * low * (1 + s / w3) / (1 + s / (q4 * w4) + (s / w4) ** 2)
        assert abs(complex(exact) - Wk) <= 100 * EPS * abs(complex(exact)), fk
    # the magnitudes' product: each factor within a few eps, 100 eps in all
    np.testing.assert_allclose(np.abs(W) ** 2, wh_squared(f), rtol=100 * EPS)
    assert weighting("Wh", [0.0])[0] == 0


# ISO 5349-1:2001 Table A.2: Wh's weighting factor in each one-third-octave band, 4 Hz to 2000 Hz
# (band n at exactly 10^(n/10) Hz, n = 6 .. 33), as printed: three significant figures. The standard
# itself is not available to this project; these are its values as transcribed in third-party public
# code (a hand-arm vibration script's band weights), which agree with ISO 8041-1's filter here.
WH_TABLE_A2 = (0.375, 0.545, 0.727, 0.873, 0.951, 0.958, 0.896, 0.782, 0.647, 0.519, 0.411, 0.324, 0.256, 0.202,
               0.160, 0.127, 0.101, 0.0799, 0.0634, 0.0503, 0.0398, 0.0314, 0.0245, 0.0186, 0.0135, 0.00894,
               0.00536, 0.00295)


def test_wh_against_iso_5349_1_table_a2():
    """|Wh| at each band's exact centre frequency rounds to the table's printed value: within half
    a unit of its third significant figure (the table carries no more, so a check to four figures
    cannot be made from it), plus the closed form's 100 eps. Slips in the filter's constants show at
    this precision (each tried once on a copy of the formula): the band-limiting Q rounded to 0.71
    (|Wh(6.3 Hz)| 0.7302) fails 12 of the 28 bands, Wk's Q4 = 0.63 for 0.64 fails 12, f3 = f4 = 16 Hz
    for 100/(2 pi) fails 22; ISO 5349-1 Table A.1's rounded constants (6.31, 1258.9, 15.915 Hz) pass."""
    n = np.arange(6, 34)
    f = 10.0 ** (n / 10)
    W = np.abs(weighting("Wh", f))
    table = np.array(WH_TABLE_A2)
    half_unit = 0.5 * 10.0 ** (np.floor(np.log10(table)) - 2)          # 0.0005 for 0.727, 0.000005 for 0.00894
    assert np.all(np.abs(W - table) <= half_unit + 100 * EPS * W), np.c_[f, W, table][np.abs(W - table) > half_unit]


def test_wh_band_limits_and_slopes():
    """ISO 5349-1's band limiting: at f1 the second-order Butterworth high-pass is 3 dB down,
    |Hh(f1)| = 1/sqrt(2) exactly, so |Wh(f1)| is 1/sqrt(2) of the other factors' product there,
    |Hl(f1)| |Ht(f1)|; at f2 the low-pass likewise. The closed form gives |Wh(f1)| = 0.7272 (the
    transition is 1.028 there) and |Wh(f2)| = 0.008940 (it has fallen as f4/f above f4).

    Outside the band: |Wh| f1² / f² -> 1 as f -> 0, off by (f/f1)⁴/2 from the high-pass and
    0.28 (f/f4)² from the transition (|Ht|² = 1 + (3 - 1/Q4²) (f/f4)² + ...); |Wh| f³ / (f2² f4) -> 1
    as f -> infinity, off by (f2/f)⁴/2 from the low-pass and below (f4/f)² from the transition.
    """
    high = lambda f: f ** 2 / math.sqrt(f ** 4 + F1 ** 4)                              # noqa: E731
    low = lambda f: F2 ** 2 / math.sqrt(f ** 4 + F2 ** 4)                              # noqa: E731
    transition = lambda f: math.sqrt((1 + (f / F3) ** 2)                               # noqa: E731
                                     / ((1 - (f / F4) ** 2) ** 2 + (f / (Q4 * F4)) ** 2))
    at1, at2 = abs(weighting("Wh", [F1])[0]), abs(weighting("Wh", [F2])[0])
    assert at1 / (low(F1) * transition(F1)) == pytest.approx(1 / math.sqrt(2), rel=100 * EPS)
    assert at2 / (high(F2) * transition(F2)) == pytest.approx(1 / math.sqrt(2), rel=100 * EPS)
    assert at1 == pytest.approx(0.7272, abs=5e-5) and at2 == pytest.approx(0.008940, abs=5e-7)
    for f in (1e-3, 1e-2):
        assert abs(weighting("Wh", [f])[0]) * F1 ** 2 / f ** 2 == pytest.approx(1, rel=(f / F1) ** 4 + (f / F4) ** 2)
    for f in (1e5, 1e6):
        slope = abs(weighting("Wh", [f])[0]) * f ** 3 / (F2 ** 2 * F4)
        assert slope == pytest.approx(1, rel=(F2 / f) ** 4 + (F4 / f) ** 2)


# --------------------------------------------------------------------------- A(8) and the times

def test_daily_exposure_and_the_times_to_the_values_by_hand():
    # a_hv = 3 m/s² for 2 h: A(8) = 3 sqrt(2/8) = 1.5; 2.5 m/s² after 8 (2.5/3)² = 50/9 h, 5 after 200/9 h
    assert daily_exposure(3.0, 2.0) == pytest.approx(1.5, rel=EPS)
    assert time_to_reach(3.0, 2.5) == pytest.approx(50 / 9, rel=2 * EPS)
    assert time_to_reach(3.0, 5.0) == pytest.approx(200 / 9, rel=2 * EPS)
    # whole body: 0.8 m/s² reaches 0.5 after 8 (0.5/0.8)² = 3.125 h and 1.15 after 16.53 h
    assert time_to_reach(0.8, 0.5) == pytest.approx(3.125, rel=2 * EPS)
    assert time_to_reach(0.8, 1.15) == pytest.approx(8 * 1.15 ** 2 / 0.64, rel=2 * EPS)
    assert time_to_reach(0.0, 2.5) == math.inf
    assert THRESHOLDS == {"hand-arm": {"action": 2.5, "limit": 5.0}, "whole-body": {"action": 0.5, "limit": 1.15}}


def test_the_result_applies_them_to_every_point(kaul):
    r = kaul.exposure(6000, 20.0, "C", hours=2.0)
    assert set(r.points) == {"handlebar", "footpegs"} and r.points["handlebar"] == (0.55, 0.45)
    a8, action, limit = r.a8, r.time_to("action"), r.time_to("limit")
    for where, a in r.values.items():
        group = "whole-body" if where == "seat" else "hand-arm"
        assert a8[where] == pytest.approx(a * 0.5, rel=EPS)                  # sqrt(2 h / 8 h)
        assert action[where] == pytest.approx(8 * (THRESHOLDS[group]["action"] / a) ** 2, rel=4 * EPS)
        assert limit[where] == pytest.approx(8 * (THRESHOLDS[group]["limit"] / a) ** 2, rel=4 * EPS)
        assert r.exceeds("action")[where] == (a8[where] > THRESHOLDS[group]["action"])
    for n in r.points:
        assert r.a_hv[n] == pytest.approx(math.hypot(*r.hand_rms[n].values()), rel=2 * EPS)
        for axis, total in r.hand_rms[n].items():
            assert total == pytest.approx(math.hypot(r.hand_road_rms[n][axis], r.hand_engine_rms[n][axis]), rel=2 * EPS)
    seat = r.seat_rms
    assert r.a_w == pytest.approx(max(1.4 * seat["fore-aft"], seat["vertical"]), rel=EPS)
    assert r.a_v == pytest.approx(math.sqrt(seat["vertical"] ** 2 + seat["fore-aft"] ** 2 + (0.4 * seat["pitch"]) ** 2),
                                  rel=2 * EPS)
    # the seat's road part is comfort's
    c = kaul.comfort(20.0, "C")
    for axis, a_w in c.weighted_rms.items():
        assert r.seat_road_rms[axis] == pytest.approx(a_w, rel=1e-12)


# --------------------------------------------------------------------------- against hand computations

def _forced(kaul, rpm, outputs):
    """Amplitudes (R, K, m) of ``outputs`` under the engine orders, from model.transfer of the
    three engine inputs at each order's frequency and the orders' forcing phasors w² F_k."""
    orders, amp = shaking_orders(kaul.engine)
    w = 2 * np.pi * np.asarray(rpm) / 60
    f = (np.asarray(rpm)[:, None] * orders[None] / 60).ravel()
    H = kaul.transfer(f, inputs=["engine_fx", "engine_fy", "engine_m"], outputs=outputs, route="solve")
    forcing = ((w ** 2)[:, None, None] * amp[None]).reshape(-1, 3)
    return np.einsum("nmi,ni->nm", H, forcing).reshape(w.size, orders.size, len(outputs)), f.reshape(w.size, -1)


def test_handlebar_engine_part_by_hand(kaul):
    """Each order a sinusoid of amplitude |Y_k|: rms |Wh(f_k)| |Y_k| / sqrt(2), the orders in power.
    The same solver (route "solve") on both sides: what differs is |Wh|², within 100 eps of the
    closed form (above), and the order of two-term sums: rtol 200 eps."""
    rpm = np.array([1300.0, 4000.0, 10500.0])
    Y, f = _forced(kaul, rpm, ["handlebar_ax", "handlebar_ay"])
    want = np.sqrt(np.sum(wh_squared(f)[..., None] * np.abs(Y) ** 2 / 2, axis=1))          # (R, 2)
    r = kaul.exposure(rpm, 20.0, "A", points=["handlebar"], route="solve")
    got = np.stack([r.hand_engine_rms["handlebar"]["fore-aft"], r.hand_engine_rms["handlebar"]["vertical"]], -1)
    np.testing.assert_allclose(got, want, rtol=200 * EPS)
    assert np.all(want > 0)


def test_handlebar_road_part_by_hand(kaul):
    """The road's rms: sqrt(∫ |Wh|² |H_f + H_r e^(-i w p/V)|² G_z df) by the trapezoid rule on the
    same grid, G_z = Gd(n0) (f / (V n0))⁻² / V with ISO 8608 class A's Gd(n0) = 16e-6 m³. The same
    solver on both sides; |Wh|² within 100 eps, and sums of 2000 positive terms in another order
    within 2000 eps: rtol 2100 eps on the mean square, so 2000 eps on the rms."""
    v, f = 20.0, hand_grid()
    assert (f[0], f[-1], f.size) == (*HAND_BAND_HZ, HAND_POINTS)
    H = kaul.transfer(f, inputs=["road_front", "road_rear"], outputs=["handlebar_ax", "handlebar_ay"], route="solve")
    y = H[..., 0] + H[..., 1] * np.exp(-2j * np.pi * f * kaul.wheelbase / v)[:, None]
    Gz = 16e-6 * (f / v / 0.1) ** -2.0 / v
    S = wh_squared(f)[:, None] * np.abs(y) ** 2 * Gz[:, None]
    want = np.sqrt(np.sum((S[1:] + S[:-1]) / 2 * np.diff(f)[:, None], axis=0))
    r = kaul.exposure(6000.0, v, "A", route="solve")
    assert r.hand_band_hz == HAND_BAND_HZ and r.hand_grid_points == HAND_POINTS
    got = [r.hand_road_rms["handlebar"][a] for a in ("fore-aft", "vertical")]
    np.testing.assert_allclose(got, want, rtol=2000 * EPS)


def test_batches_and_rpm_ranges_are_each_set_and_speed(kaul):
    names = kaul.parameter_names
    P = np.tile(kaul.parameter_vector(), (3, 1))
    P[1, names.index("iso1_ky")] *= 2
    P[2, names.index("c_f")] *= 0.7
    rpm = np.array([1300.0, 6000.0])
    r = kaul.exposure(rpm, 15.0, "B", params=P)
    assert np.shape(r.a_hv["handlebar"]) == (3, 2) and np.shape(r.a_w) == (3, 2)
    for b in range(3):
        for k in range(2):
            one = kaul.exposure(rpm[k], 15.0, "B", params=P[b])
            assert r.a_hv["footpegs"][b, k] == pytest.approx(one.a_hv["footpegs"], rel=1e-9)
            assert r.a_w[b, k] == pytest.approx(one.a_w, rel=1e-9)
    with pytest.raises(InputError, match="one parameter set"):
        r.csv_rows()


@pytest.mark.parametrize("call, match", [
    (lambda m: m.exposure(6000, 20.0, points=["grip"]), "unknown point 'grip'.*handlebar, footpegs"),
    (lambda m: m.exposure(6000, 20.0, points=["seat"]), "unknown point 'seat'"),
    (lambda m: m.exposure(6000, 20.0, hours=0), "above 0 h"),
    (lambda m: m.exposure(6000, 20.0, hours=25), "hours must be between 0 and 24 h"),
    (lambda m: m.exposure(0.5, 20.0), "rpm must lie between"),
    (lambda m: m.exposure(6000, 0.0), "speed"),
    (lambda m: m.exposure(6000, 20.0, road="Z"), "unknown road"),
])
def test_bad_arguments_are_refused(kaul, call, match):
    with pytest.raises(InputError, match=match):
        call(kaul)


def test_plot_draws_every_point_and_both_values(kaul):
    pytest.importorskip("matplotlib")
    r = kaul.exposure(np.linspace(1300, 10500, 12), 20.0, "B", hours=4.0)
    fig = r.plot()
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "handlebar a_hv [m/s²]" in labels and "footpegs a_hv [m/s²]" in labels
    assert "action value: A(8) 2.5 m/s² in 4 h" in labels and "limit value: A(8) 5 m/s² in 4 h" in labels
    lines = fig.axes[0].get_lines()
    np.testing.assert_allclose(lines[0].get_ydata(), r.a_hv["handlebar"])
    assert lines[-1].get_ydata()[0] == pytest.approx(5 * math.sqrt(2))          # A(8) 5 m/s² over 4 h


# --------------------------------------------------------------------------- study quantities

SRC = "s.toml"
VARS = {"iso1_ky": ["0.5x", "2x"], "iso2_x": ["-400 mm", "-250 mm"], "iso1_angle": ["-10 deg", "10 deg"],
        "iso1_cx = iso2_cx": {}, "p": ["1.3 m", "1.5 m"]}
QUANTITIES = [
    {"quantity": "hav", "point": "handlebar", "rpm": 6000, "speed": "20 m/s", "road": "B", "points": 300},
    {"quantity": "hav", "point": "footpegs", "rpm": [1300, 9000], "rpm_points": 16, "speed": "15 m/s", "road": "C",
     "points": 300},
    {"quantity": "wbv", "rpm": "3000 rpm", "speed": "20 m/s", "road": "B", "points": 200},
    {"quantity": "wbv", "rpm": [1300, 9000], "rpm_points": 16, "speed": "25 m/s", "road": "A", "points": 200},
]


@pytest.mark.parametrize("q", QUANTITIES, ids=lambda q: f"{q['quantity']}-{q.get('point', 'seat')}-{q['rpm']}")
def test_exact_gradient_against_central_differences(kaul, q):
    """As tests/test_optimize.py checks every smooth quantity: central differences at h and h/2,
    Richardson-extrapolated (truncation O(h⁴)), against the exact gradient, rtol 2e-5."""
    s = parse_study({"variables": VARS, "objectives": [q]}, kaul, SRC)
    assert s.smooth
    x0 = s.start() + np.array([0.05, -0.01, 0.02, 0.1, 0.02])       # off the config's values
    f, df, _, _ = s.gradients(x0)
    assert f[0] == pytest.approx(s.evaluate(x0[None]).objectives[0, 0], rel=1e-9)
    h = 1e-4
    X = np.concatenate([x0 + d * np.eye(5) for d in (h, -h, h / 2, -h / 2)])
    col = s.evaluate(X).objectives[:, 0].reshape(4, 5)
    fd = (4 * (col[2] - col[3]) / h - (col[0] - col[1]) / (2 * h)) / 3
    np.testing.assert_allclose(df[0], fd, rtol=2e-5, atol=2e-6 * np.abs(fd).max())
    assert np.abs(df[0]).max() > 0


def test_the_quantities_are_the_exposure_values(kaul):
    from isoride.studies.objectives import read_quantity

    P = np.tile(kaul.parameter_vector(), (2, 1))
    P[1, kaul.parameter_names.index("iso2_ky")] *= 1.5
    rpm = np.linspace(1300, 9000, 16)
    hav = read_quantity(SRC, "objectives[0]", {"quantity": "hav", "point": "handlebar", "rpm": [1300, 9000],
                                                "rpm_points": 16, "speed": "20 m/s", "road": "B"}, kaul)
    wbv = read_quantity(SRC, "objectives[1]", {"quantity": "wbv", "rpm": 6000, "speed": "20 m/s", "road": "B"}, kaul)
    assert hav.unit == wbv.unit == "m/s²" and hav.options["points"] == HAND_POINTS
    assert hav.label == "a_hv at handlebar, worst of 1300-9000 rpm, class B at 20 m/s"
    np.testing.assert_allclose(hav.values(kaul, P), kaul.exposure(rpm, 20.0, "B", params=P).a_hv["handlebar"].max(-1),
                               rtol=1e-12)
    np.testing.assert_allclose(wbv.values(kaul, P), kaul.exposure(6000.0, 20.0, "B", params=P).a_w, rtol=1e-12)


@pytest.mark.parametrize("table, key, match", [
    ({"quantity": "hav", "point": "grip", "rpm": 6000, "speed": 20, "road": "A"}, "objectives[0].point",
     "unknown point"),
    ({"quantity": "hav", "rpm": 6000, "speed": 20, "road": "A"}, "objectives[0].point", "missing"),
    ({"quantity": "wbv", "rpm": [9000, 1300], "speed": 20, "road": "A"}, "objectives[0].rpm", "empty"),
    ({"quantity": "wbv", "rpm": "fast", "speed": 20, "road": "A"}, "objectives[0].rpm", "rpm"),
])
def test_bad_options_name_their_key(kaul, table, key, match):
    from isoride.core.errors import ConfigError
    from isoride.studies.objectives import read_quantity

    with pytest.raises(ConfigError, match=match) as info:
        read_quantity(SRC, "objectives[0]", table, kaul)
    assert key in str(info.value)


# --------------------------------------------------------------------------- command line

def test_cli_text_json_and_csv_are_the_api_values(kaul, capsys, tmp_path):
    argv = ["exposure", "kaul2019", "--rpm", "6000", "--speed", "72 km/h", "--road", "C", "--hours", "90 min"]
    rc, out, err = cli(capsys, *argv)
    assert rc == 0, err
    r = kaul.exposure(6000.0, 20.0, "C", hours=1.5)
    for where, a in r.values.items():
        line = next(ln for ln in out.splitlines() if ln.split()[0] == where)
        assert f": {a:.4g} m/s², A(8) {r.a8[where]:.4g} m/s²" in line
        assert ("action value after" in line) and ("limit value after" in line)
    rc, out, err = cli(capsys, *argv, "--json")
    assert rc == 0, err
    doc = json.loads(out)
    check_units(doc)
    assert doc == json.loads(json.dumps(r.to_dict(), default=float))
    at = doc["hand_arm"]["at"]["handlebar"]
    assert at["a_hv"] == pytest.approx(r.a_hv["handlebar"], rel=1e-15) and at["units"]["a_hv"] == "m/s²"
    rc, _, err = cli(capsys, "exposure", "kaul2019", "--rpm-range", "1300:10500:5", "--csv", str(tmp_path / "e.csv"))
    assert rc == 0, err
    cols = read_csv(tmp_path / "e.csv")
    rr = kaul.exposure(np.linspace(1300, 10500, 5), 20.0, "A")
    assert cols["rpm"][0] == "rev/min" and cols["handlebar_to_limit"][0] == "h"
    np.testing.assert_allclose(cols["handlebar_a_hv"][1], rr.a_hv["handlebar"], rtol=1e-15)
    np.testing.assert_allclose(cols["seat_A8"][1], rr.a_w, rtol=1e-15)            # 8 h: A(8) = a_w


@pytest.mark.parametrize("argv, says", [
    (["--rpm", "6000", "--rpm-range", "1300:9000:5"], "give one"),
    (["--rpm", "0.2"], "--rpm must lie between"),
    (["--rpm-range", "9000:1300:5"], "--rpm-range must be LO:HI:N"),
    (["--speed", "20 kg"], "--speed"),
    (["--hours", "30"], "--hours must be between 0 and 24 h"),
    (["--road", "Q"], "--road"),
])
def test_cli_bad_input_is_one_line_without_traceback(capsys, tmp_path, argv, says):
    rc, out, err = cli(capsys, "exposure", "kaul2019", *argv, "--csv", str(tmp_path / "e.csv"))
    assert rc == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert says in err, err
    assert not (tmp_path / "e.csv").exists()


def test_cli_rpm_takes_a_unit_and_a_speed_past_redline_is_noted(capsys):
    """--rpm "6000 rpm" (or "100 Hz", 6000 rev/min) is --rpm 6000; a speed past the config's
    redline (10,500 rpm for kaul2019) is computed and noted on stderr, as `isoride event` notes it."""
    texts = []
    for value in ("6000", "6000 rpm", "100 Hz"):
        rc, out, err = cli(capsys, "exposure", "kaul2019", "--rpm", value, "--json")
        assert rc == 0 and not err, err
        texts.append(json.loads(out))
    assert texts[0] == texts[1] == texts[2]
    rc, out, err = cli(capsys, "exposure", "kaul2019", "--rpm", "12000 rpm")
    assert rc == 0 and err == ("isoride: note: the engine reaches 12000 rpm, past the config's redline "
                               "(10500 rpm): its shaking orders are extrapolated there\n"), err
    rc, out, err = cli(capsys, "engine", "kaul2019", "--rpm", "1000:12000:3")
    assert rc == 0 and "past the config's redline (10500 rpm)" in err and err.count("\n") == 1, err
    rc, out, err = cli(capsys, "engine", "kaul2019", "--rpm", "1000:10500:3")
    assert rc == 0 and not err, err
