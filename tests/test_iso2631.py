"""ISO 2631-1 measures against the standard's definitions and closed forms."""
import numpy as np
import pytest
from scipy.signal import sosfreqz

import isoride
from isoride.analysis import iso2631
from isoride.analysis.comfort import comfort, weighting
from isoride.analysis.roads import Sinusoid
from isoride.core.errors import InputError


@pytest.mark.parametrize("name", ["Wk", "Wd", "We"])
@pytest.mark.parametrize("fs", [1000.0, 2000.0, 4000.0])
def test_digital_weighting_follows_the_analytic_one(name, fs):
    """Over ISO 2631-1's band the digital filter's complex response (magnitude and phase)
    follows the analytic weighting, within 2.5 % at 1 kHz and better as 1/fs²."""
    f = np.geomspace(0.1, 80.0, 400)
    _, h = sosfreqz(iso2631.weighting_sos(name, fs), worN=f, fs=fs)
    W = weighting(name, f)
    assert np.max(np.abs(h / W - 1)) < 0.025 * (1000.0 / fs) ** 2


def test_weighting_refuses_a_rate_below_twice_the_band_limit():
    with pytest.raises(InputError, match="above 200 Hz"):
        iso2631.weighting_sos("Wk", 150.0)
    with pytest.raises(InputError, match="unknown weighting"):
        iso2631.weighting_sos("Wx", 1000.0)


def test_vdv_and_crest_factor_of_a_sinusoid_closed_form():
    fs, f0, cycles, A = 1000.0, 5.0, 40, 1.7
    t = np.arange(int(cycles * fs / f0)) / fs         # a whole number of cycles, 200 samples each
    a = A * np.sin(2 * np.pi * f0 * t)
    T = t.size / fs
    assert iso2631.vdv(a, fs) == pytest.approx(A * (3 * T / 8) ** 0.25, rel=1e-12)
    assert iso2631.crest_factor(a) == pytest.approx(np.sqrt(2), rel=1e-12)   # samples hit the peaks
    r = iso2631.running_rms(a, fs, 1.0)
    assert np.allclose(r, A / np.sqrt(2), rtol=1e-12)


@pytest.mark.parametrize("name,f0", [("Wk", 5.0), ("Wd", 2.0), ("We", 8.0), ("Wk", 40.0)])
def test_vdv_of_a_weighted_sinusoid(name, f0):
    """After the filter's transient, a weighted sinusoid is |H| A sin(w t + arg H), H the
    digital filter's response at f0 (its agreement with the analytic W is the test above):
    over a whole number of cycles its VDV is |H| A (3T/8)^(1/4) and its crest factor sqrt(2)
    times its largest sample |sin(w t_k + arg H)|.

    The slowest pole (the 0.4 Hz high-pass, |z| = 0.99911 at 2 kHz) has decayed by 1e-31 over
    the 40 s left out, so what separates the two is rounding of the recursion, amplified at
    most 1/(1 - |z|)^2 = 1.3e6-fold by a pole pair: 3e-10, and rel=1e-8 is 30 times that.
    """
    fs, A = 2000.0, 2.0
    n_cyc = int(round(fs / f0))
    t = np.arange(int(60 * f0) * n_cyc) / fs          # 60 s
    aw = iso2631.weighted(A * np.sin(2 * np.pi * f0 * t), fs, name)
    keep = int(20 * f0) * n_cyc                        # the last 20 s: transient gone
    tail, t_tail = aw[-keep:], t[-keep:]
    T = tail.size / fs
    H = sosfreqz(iso2631.weighting_sos(name, fs), worN=[f0], fs=fs)[1][0]
    assert iso2631.vdv(tail, fs) == pytest.approx(abs(H) * A * (3 * T / 8) ** 0.25, rel=1e-8)
    sampled_peak = np.abs(np.sin(2 * np.pi * f0 * t_tail + np.angle(H))).max()
    assert iso2631.crest_factor(tail) == pytest.approx(np.sqrt(2) * sampled_peak, rel=1e-8)


def test_band_values_of_a_flat_psd_closed_form():
    f = np.geomspace(1.0, 100.0, 3000)
    bands = iso2631.band_values(f, np.full(f.size, 0.3))
    inner = slice(1, -1)          # the end bands are clipped to the grid
    width = bands.centre_hz[inner] * (10 ** 0.05 - 10 ** -0.05)
    assert np.allclose(bands.rms[inner], np.sqrt(0.3 * width), rtol=1e-12)
    assert bands.nominal[:4] == ("1", "1.25", "1.6", "2") and bands.nominal[-1] == "100"
    assert bands.total() == pytest.approx(np.sqrt(0.3 * 99.0), rel=1e-12)


def test_seat_bands_sum_in_power_to_the_broadband_weighted_rms():
    model = isoride.load("kaul2019")
    bands = iso2631.seat_bands(model, 20.0, "A")
    c = comfort(model, 20.0, "A")
    for axis, b in bands.items():
        assert b.total() == pytest.approx(c.weighted_rms[axis], rel=1e-10)
    # the vertical band values peak in the band of the sprung bounce (1.6 Hz)
    v = bands["vertical"]
    assert v.nominal[int(np.argmax(v.rms))] in ("1.6", "2", "12.5", "16")


def test_the_hand_arm_weighting_digital_as_its_docstring_states():
    """The bilinear Wh (band to 1250 Hz) against the analytic weighting over 8-1000 Hz: the
    transform warps a frequency f by about (pi f / fs)^2 / 3 of itself, so the error falls as
    1/fs^2 (a quarter as fs doubles, to within 10 %) and is at most (pi 1000 / fs)^2 / 2 (1.2 %
    at 20 kHz and 4.9 % at 10 kHz, where the docstring states 0.9 % and 3.7 %)."""
    from isoride.analysis.comfort import weighting

    f = np.geomspace(8, 1000, 200)
    err = {fs: np.abs(sosfreqz(iso2631.weighting_sos("Wh", fs), worN=f, fs=fs)[1] / weighting("Wh", f) - 1).max()
           for fs in (10000.0, 20000.0)}
    assert err[20000.0] <= (np.pi * 1000 / 20000) ** 2 / 2 and err[10000.0] <= (np.pi * 1000 / 10000) ** 2 / 2
    assert 0.9 * 4 <= err[10000.0] / err[20000.0] <= 1.1 * 4


def test_time_domain_weighted_rms_matches_the_frequency_domain():
    """Seat acceleration on the sinusoidal road, weighted in the time domain, against the FRF at
    the road's frequency times the digital weighting's response there: the complex amplitude
    fitted to the tail's samples (amplitude and phase, so its rms too), at 1 and 2 kHz.

    The time response is exact for the samples joined by straight lines, whose component at w is
    the sine's times sinc^2(w h / 2), divided out here; what the samples of the acceleration then
    hold besides is of order (w h)^2 (that line's images at k fs +- f0, aliased onto f0 by the
    sampling, which the acceleration passes at its high-frequency gain). So the error is below
    (w h)^2 (3.2e-4 at 2.83 Hz and 1 ms) and falls by 4 (3.6 to 4.4) as h halves; the transients
    left after 10 s (1.2e-7, the bounce mode; 2e-8, the weighting) sit far below both."""
    model = isoride.load("kaul2019")
    amp, wl, v = 0.005, 6.0, 17.0
    f0 = v / wl
    H = model.frf([f0], kind="acceleration", speed=v).values[0]
    i_y, i_th = model.dofs.index("y"), model.dofs.index("theta")
    seat = model.seat
    seat_h = {"vertical": H[i_y] + seat[0] * H[i_th], "fore-aft": -seat[1] * H[i_th], "pitch": H[i_th]}
    errors = {}
    for fs in (1000.0, 2000.0):
        t = np.arange(0, 30.0, 1 / fs)
        acc = iso2631.seat_accelerations(model.time_response(t, Sinusoid(amp, wl, v)), seat)
        tail = slice(int(10 * fs), None)                    # the last 20 s (56.7 cycles): transient gone
        X = np.column_stack([np.sin(2 * np.pi * f0 * t[tail]), np.cos(2 * np.pi * f0 * t[tail])])
        wh = 2 * np.pi * f0 / fs
        hold = (np.sin(wh / 2) / (wh / 2)) ** 2
        for axis, w in iso2631.AXES.items():
            aw = iso2631.weighted(acc[axis], fs, w)[tail]
            (a_sin, a_cos), *_ = np.linalg.lstsq(X, aw, rcond=None)
            G = sosfreqz(iso2631.weighting_sos(w, fs), worN=[f0], fs=fs)[1][0] * seat_h[axis] * amp * hold
            errors[fs, axis] = abs((a_sin + 1j * a_cos) / G - 1)      # Im(G e^{iwt}) = a_sin sin + a_cos cos
            assert errors[fs, axis] <= wh ** 2, (fs, axis, errors[fs, axis])
    for axis in iso2631.AXES:
        assert 3.6 <= errors[1000.0, axis] / errors[2000.0, axis] <= 4.4, axis


def test_shock_measures_of_the_paper_road():
    model = isoride.load("kaul2019")
    fs = 1000.0
    t = np.arange(0, 3.0, 1 / fs)
    resp = model.time_response(t, Sinusoid(0.020, 6.0, 17.0))
    m = iso2631.shock_measures(resp, model.seat)
    acc = iso2631.seat_accelerations(resp, model.seat)
    for axis, w in iso2631.AXES.items():
        aw = iso2631.weighted(acc[axis], fs, w)
        # direct sums of the definitions, independent of the module's helpers
        assert m.vdv[axis] == pytest.approx((np.sum(aw ** 4) / fs) ** 0.25, rel=1e-12)
        assert m.crest_factor[axis] == pytest.approx(np.abs(aw).max() / np.sqrt(np.mean(aw ** 2)), rel=1e-12)
        # every 1 s window (ISO 2631-1 Eq. 4); the module's cumulative sums round to within
        # 2 * 3000 eps of the record's energy, at most 3 times the largest window's: 2e-12 of
        # its rms, and rel=1e-10 is 50 times that
        win = int(fs)
        mt = max(np.sqrt(np.mean(aw[k:k + win] ** 2)) for k in range(aw.size - win + 1))
        assert m.mtvv[axis] == pytest.approx(mt, rel=1e-10)
    assert m.duration == pytest.approx(3.0)
    d = m.to_dict()
    assert set(d["needs_additional_method"]) == {"vertical", "fore-aft", "pitch"}


def test_shock_measures_refuse_uneven_times():
    model = isoride.load("kaul2019")
    t = np.concatenate([np.linspace(0, 1, 500), [1.5]])
    resp = model.time_response(t, Sinusoid(0.01, 6.0, 17.0))
    with pytest.raises(InputError, match="uniformly"):
        iso2631.shock_measures(resp, model.seat)
