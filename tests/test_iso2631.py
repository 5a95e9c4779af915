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
    """After the filter's transient, a weighted sinusoid is |W(f0)| times it: its VDV over a
    whole number of cycles is a_peak (3T/8)^(1/4) with a_peak = |W(f0)| A."""
    fs, A = 2000.0, 2.0
    n_cyc = int(round(fs / f0))
    t = np.arange(int(60 * f0) * n_cyc) / fs          # 60 s
    aw = iso2631.weighted(A * np.sin(2 * np.pi * f0 * t), fs, name)
    tail = aw[-int(20 * f0) * n_cyc:]                  # the last 20 s: transient gone
    T = tail.size / fs
    peak = abs(weighting(name, f0)) * A
    assert iso2631.vdv(tail, fs) == pytest.approx(peak * (3 * T / 8) ** 0.25, rel=2e-3)
    assert iso2631.crest_factor(tail) == pytest.approx(np.sqrt(2), rel=2e-3)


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


def test_time_domain_weighted_rms_matches_the_frequency_domain():
    """Seat acceleration on the sinusoidal road, weighted in the time domain, against the
    FRF at the road's frequency times the analytic weighting."""
    model = isoride.load("kaul2019")
    amp, wl, v = 0.005, 6.0, 17.0
    f0 = v / wl
    fs = 1000.0
    t = np.arange(0, 30.0, 1 / fs)
    resp = model.time_response(t, Sinusoid(amp, wl, v))
    seat = model.seat
    acc = iso2631.seat_accelerations(resp, seat)
    H = model.frf([f0], kind="acceleration", speed=v).values[0]
    i_y, i_th = model.dofs.index("y"), model.dofs.index("theta")
    seat_h = {"vertical": H[i_y] + seat[0] * H[i_th], "fore-aft": -seat[1] * H[i_th], "pitch": H[i_th]}
    tail = slice(int(10 * fs), None)                    # the last 20 s (56.7 cycles): transient gone
    for axis, w in iso2631.AXES.items():
        aw = iso2631.weighted(acc[axis], fs, w)[tail]
        want = abs(weighting(w, f0) * seat_h[axis]) * amp / np.sqrt(2)
        assert np.sqrt(np.mean(aw ** 2)) == pytest.approx(want, rel=3e-3), axis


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
        win = int(fs)
        mt = max(np.sqrt(np.mean(aw[k:k + win] ** 2)) for k in range(0, aw.size - win + 1, 50))
        assert m.mtvv[axis] >= mt * (1 - 1e-12) and m.mtvv[axis] == pytest.approx(mt, rel=0.02)
    assert m.duration == pytest.approx(3.0)
    d = m.to_dict()
    assert set(d["needs_additional_method"]) == {"vertical", "fore-aft", "pitch"}


def test_shock_measures_refuse_uneven_times():
    model = isoride.load("kaul2019")
    t = np.concatenate([np.linspace(0, 1, 500), [1.5]])
    resp = model.time_response(t, Sinusoid(0.01, 6.0, 17.0))
    with pytest.raises(InputError, match="uniformly"):
        iso2631.shock_measures(resp, model.seat)
