"""The load cases' batched C integrator (csrc/isoride_events.c through
isoride.analysis.events.batch_peaks): a one-DOF oscillator between stops against its closed
form, a two-DOF plant with a snubber under a road bump against SciPy's Radau with event location,
the snubbed kaul2019 against the Python integrator, on two threads, and the C source alone under
AddressSanitizer and UndefinedBehaviorSanitizer.

Tolerances. The C and Python integrators take the same exact step (the exponential of the same
augmented system) and locate each change of state to 8 eps of the end time; they differ in the
exponential's implementation (each within a few eps of e^{Ah}), in summation order and where a
change falls inside a step (Python fits the inputs' cubic again over the rest of the step, C
restricts the step's cubic: the same cubic where the inputs are cubic over the step, else they
differ by its interpolation error, below 1e-13 of the input for the cases here: h^4 max|u''''|
/ 3072 with h = 0.14 ms and a 78 rad/s half-sine). Rounding of 1e-16 per step over the 8000
steps of a case, through propagators of norm below 10, bounds their difference near 1e-11 of a
peak: 1e-9 leaves a hundredfold margin.
"""
import dataclasses
import functools
import math
import re

import numpy as np
import pytest

import isoride
from conftest import run, slow_beyond
from test_events import SNUBBED, _exact_oscillator, _oscillator_at
from isoride.analysis.events import (Contact, Plant, RoadProfile, batch_peaks, case_peaks, excursions, integrate,
                                     snubber_forces)
from isoride.core.contacts import contacts_of
from isoride.core.errors import InputError


@pytest.fixture
def c_integrator(cc):
    from isoride.kernels.eventkernel import events_library

    if events_library() is None:
        pytest.fail("a C compiler is on PATH but the load cases' C integrator was not built")
    return events_library()


def _zero(t):
    return np.zeros((np.size(t), 1)), np.zeros((np.size(t), 1))


@pytest.mark.parametrize("lower,upper", [(-0.01, 0.01), (-0.005, 0.015)], ids=["symmetric", "asymmetric"])
def test_a_batch_of_one_dof_oscillators_between_stops_is_piecewise_harmonic(c_integrator, lower, upper):
    """Three oscillators (three start velocities) in one call on two threads: each one's least
    and largest deflection, its stops' largest forces and its number of changes of state against
    the closed form at the same samples (the grid's and each change's). Both are exact up to
    rounding and each change's location (1e-15 s): 1e-8 of the largest deflection is wide."""
    m, k, c, ks, cs = 2.0, 800.0, 2.0, 2e4, 20.0
    law = dict(pens=(0.0, 1.0), forces=(0.0, ks), damping=cs)
    stops = (Contact("upper", [1.0], [0.0], 1.0, upper, **law), Contact("lower", [1.0], [0.0], -1.0, lower, **law))
    plant = Plant([[m]], [[c]], [[k]], np.zeros((1, 1)), np.zeros((1, 1)), stops)
    t = np.arange(0.0, 1.5 + 5e-4, 1e-3)
    speeds = (0.6, 0.45, -0.7)
    tracked = (np.array([[1.0, 0.0]]), np.zeros((1, 1)), np.zeros((1, 1)))
    peaks = batch_peaks([plant] * 3, [_zero] * 3, [t] * 3, [[0.0, v] for v in speeds], [None] * 3, [tracked] * 3,
                        np.zeros((0, 2), int), threads=2)
    for j, v0 in enumerate(speeds):
        phases, changes = _exact_oscillator(m, k, c, ks, cs, lower, upper, v0, t[-1])
        samples = np.union1d(t, changes)
        x = _oscillator_at(phases, m, k, c, ks, cs, lower, upper, samples)
        scale = np.abs(x).max()
        assert peaks.events[j] == len(changes) >= 6
        assert peaks.ymin[j, 0] == pytest.approx(x.min(), abs=1e-8 * scale)
        assert peaks.ymax[j, 0] == pytest.approx(x.max(), abs=1e-8 * scale)
        # the rate from the closed form's right-sided slopes over 1e-7 and 5e-8 s (each sample's own
        # phase), Richardson-combined: error about h^2 |x'''| / 3 ~ 5e-11 m/s (|x'''| ~ w^3 |x| ~ 2e4 m/s^3),
        # rounding eps |x| / h ~ 1e-10 m/s: cs times that is below 1e-10 of the peak force, against 1e-8
        slope = lambda h: (_oscillator_at(phases, m, k, c, ks, cs, lower, upper, samples + h) - x) / h  # noqa: E731
        v = 2 * slope(5e-8) - slope(1e-7)
        f_up = np.maximum(ks * (x - upper) + cs * v, 0.0) * (x > upper)
        f_lo = np.maximum(ks * (lower - x) - cs * v, 0.0) * (x < lower)
        assert peaks.force_max[j, 0] == pytest.approx(f_up.max(), rel=1e-8)
        assert peaks.force_max[j, 1] == pytest.approx(f_lo.max(), rel=1e-8)


def _two_dof():
    """A 40 kg body on a 6 kg wheel: tyre 2e5 N/m on the road, suspension 2e4 N/m, 600 N s/m, a
    snubber 5 mm out on the suspension's compression (2e6 N/m, 800 N s/m)."""
    M = np.diag([40.0, 6.0])
    K = np.array([[2e4, -2e4], [-2e4, 2.2e5]])
    C = np.array([[600.0, -600.0], [-600.0, 600.0]])
    Bk, Bc = np.array([[0.0], [2e5]]), np.zeros((2, 1))
    snubber = Contact("snubber", [-1.0, 1.0], [0.0], 1.0, 0.005, (0.0, 1.0), (0.0, 2e6), 800.0)
    return Plant(M, C, K, Bk, Bc, (snubber,))


def _bump(height, length_s):
    """u = h sin^2(pi t / T) for t < T (smooth at both ends), u' its rate."""
    def signals(t):
        t = np.asarray(t, float)
        inside = (t > 0) & (t < length_s)
        w = np.pi / length_s
        u = np.where(inside, height * np.sin(w * t) ** 2, 0.0)
        ud = np.where(inside, height * w * np.sin(2 * w * t), 0.0)
        return u[:, None], ud[:, None]
    return signals


def _radau(plant, signals, t_grid):
    """The reference: SciPy's Radau with the exact Jacobian, rtol 1e-12, ending at each change of
    the snubber's state (min(pen, force) through zero), restarted in the new state; the states at
    the grid's samples and at each change."""
    from scipy.integrate import solve_ivp

    M, C, K, Bk = plant.M, plant.C, plant.K, plant.Bk
    c = plant.contacts[0]
    a = c.a
    ks, cs = c.forces[1], c.damping
    Minv = np.linalg.inv(M)

    def matrices(on):
        Ke = K + (ks * np.outer(a, a) if on else 0.0)
        Ce = C + (cs * np.outer(a, a) if on else 0.0)
        f0 = ks * c.offset * a if on else np.zeros(2)
        A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ Ke, -Minv @ Ce]])
        return A, f0

    def g(x):
        pen, pend = a @ x[:2] - c.offset, a @ x[2:]
        return min(pen, ks * pen + cs * pend)

    t, x, on = 0.0, np.zeros(4), False
    samples, states, changes = [0.0], [x.copy()], 0
    while t < t_grid[-1]:
        A, f0 = matrices(on)

        def rhs(tt, xx):
            u, _ = signals(np.array([tt]))
            return A @ xx + np.concatenate([np.zeros(2), Minv @ (Bk @ u[0] + f0)])

        event = (lambda tt, xx: g(xx)) if not on else (lambda tt, xx: -g(xx))
        event.terminal, event.direction = True, 1.0
        r = solve_ivp(rhs, (t, t_grid[-1]), x, method="Radau", jac=lambda tt, xx: A, rtol=1e-12,
                      atol=1e-15, dense_output=True, events=event, max_step=2e-4)
        end = r.t[-1]
        inside = t_grid[(t_grid > t) & (t_grid <= end)]
        samples.extend(inside)
        states.extend(r.sol(inside).T)
        t, x = end, r.y[:, -1].copy()
        if r.status == 1:
            on = not on
            changes += 1
            samples.append(t)
            states.append(x.copy())
    return np.array(samples), np.array(states), changes


def test_a_two_dof_bump_against_scipy_radau(c_integrator):
    """The snubber closes and opens over a 45 mm bump; the C integrator (two sets, two threads)
    against Radau at rtol 1e-12. The C side's inputs are a cubic per 0.2 ms step: for this
    70 rad/s sin^2 its error is below (w h)^4 / 3072 ~ 1e-10 of the height; Radau's is near its
    rtol: 1e-8 of each peak is a wide margin for both."""
    plant = _two_dof()
    signals = _bump(0.045, 0.045)
    t = np.linspace(0.0, 0.4, 2001)
    tracked = (np.array([[-1.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]]), np.zeros((2, 1)), np.zeros((2, 1)))
    peaks = batch_peaks([plant, plant], [signals, signals], [t, t], [None, None], [None, None], [tracked, tracked],
                        [[0, 1]], threads=2)
    samples, X, changes = _radau(plant, signals, t)
    assert changes >= 2 and peaks.events[0] == changes
    y = X @ tracked[0].T
    for j in range(2):
        for r in range(2):
            scale = np.abs(y[:, r]).max()
            assert peaks.ymax[j, r] == pytest.approx(y[:, r].max(), abs=1e-8 * scale)
            assert peaks.ymin[j, r] == pytest.approx(y[:, r].min(), abs=1e-8 * scale)
        assert peaks.pair_max[j, 0] == pytest.approx(np.hypot(y[:, 0], y[:, 1]).max(), rel=1e-8)
    c = plant.contacts[0]
    pen, pend = X[:, :2] @ c.a - c.offset, X[:, 2:] @ c.a
    force = np.where(pen > 0, np.maximum(c.forces[1] * pen + c.damping * pend, 0.0), 0.0)
    assert peaks.force_max[0, 0] == pytest.approx(force.max(), rel=1e-8)


@pytest.fixture(scope="module")
def snubbed(tmp_path_factory):
    path = tmp_path_factory.mktemp("events_c") / "snubbed.toml"
    path.write_text(SNUBBED)
    return isoride.load(path)


def _designs(model):
    p = model.parameter_vector()
    P = np.tile(p, (3, 1))
    for j, name in enumerate(model.parameter_names):
        if name.startswith("iso") and name.endswith(("_kx", "_ky")):
            P[1, j] *= 0.7
            P[2, j] *= 1.3
    return P


@pytest.mark.parametrize("case", slow_beyond(["kerb", "pull", "kerb_pull"], {"kerb"}))
def test_the_c_route_is_the_python_integrator_on_the_snubbed_model(c_integrator, snubbed, case):
    """Three designs (the isolators' rates at 0.7x, 1x, 1.3x), two threads: each isolator's
    least, largest and largest-in-any-direction deflection and each snubber's largest force,
    to 1e-9 of the peak (the module's bound)."""
    P = _designs(snubbed)
    c = case_peaks(snubbed, case, P, engine="c", threads=2)
    py = case_peaks(snubbed, case, P, engine="python")
    for a, b in zip(c, py):
        assert a.isolators == b.isolators
        scale = np.abs(b.largest).max()
        np.testing.assert_allclose(a.least, b.least, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(a.largest_xy, b.largest_xy, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(a.largest, b.largest, rtol=0, atol=1e-9 * scale)
        assert a.snubbers.keys() == b.snubbers.keys()
        top = max(b.snubbers.values())
        for label, force in b.snubbers.items():
            assert a.snubbers[label] == pytest.approx(force, abs=1e-9 * max(top, 1.0))
    if case == "kerb":
        assert max(max(b.snubbers.values()) for b in py) > 100.0       # the snubbers do engage


def test_the_quantities_take_either_engine(c_integrator, snubbed):
    from isoride.analysis import events as ev

    P = _designs(snubbed)
    a = excursions(snubbed, ["kerb"], P, mount="front", axis="y", engine="c", threads=1)
    b = excursions(snubbed, ["kerb"], P, mount="front", axis="y", engine="python")
    np.testing.assert_allclose(a, b, rtol=1e-9)
    a = snubber_forces(snubbed, ["kerb", "pull"], P, engine="c")          # two cases: one setup per set serves both
    b = snubber_forces(snubbed, ["kerb", "pull"], P, engine="python")
    np.testing.assert_allclose(a, b, rtol=1e-9)
    both = excursions(snubbed, ["pull", "kerb"], P, engine="c")
    np.testing.assert_allclose(both, np.maximum(excursions(snubbed, ["kerb"], P, engine="c"),
                                                excursions(snubbed, ["pull"], P, engine="c")), rtol=1e-12)
    whole = case_peaks(snubbed, "kerb", P, engine="c")
    ev.batch.BATCH_SETS, size = 2, ev.batch.BATCH_SETS                  # the same sets in calls of two
    try:
        parts = case_peaks(snubbed, "kerb", P, engine="c")
    finally:
        ev.batch.BATCH_SETS = size
    for x, y in zip(whole, parts):                         # a batch's matrices may round otherwise: the bound
        np.testing.assert_allclose(x.largest, y.largest, rtol=1e-9)
    ev.batch._FITS.clear()                                       # the inputs' fits kept across calls: the same peaks
    fresh = case_peaks(snubbed, "kerb", P, engine="c")
    assert len(ev.batch._FITS) == 1
    again = case_peaks(snubbed, "kerb", P, engine="c")
    for x, y in zip(fresh, again):
        np.testing.assert_array_equal(x.largest, y.largest)
    other = dataclasses.replace(ev.load_case(snubbed, "kerb"), height=0.02)   # another case: its own fit
    case_peaks(snubbed, other, P[:1], engine="c")
    assert len(ev.batch._FITS) == 2
    x = np.linspace(0.0, 2.0, 41)                          # two profiles on the same distances: each its own
    low, high = (RoadProfile(x, h * np.sin(np.pi * x / 2.0) ** 2, 10.0) for h in (0.004, 0.04))
    a = excursions(snubbed, [high], P[:1], engine="c")
    excursions(snubbed, [low], P[:1], engine="c")
    np.testing.assert_array_equal(excursions(snubbed, [high], P[:1], engine="c"), a)
    np.testing.assert_allclose(a, excursions(snubbed, [high], P[:1], engine="python"), rtol=1e-9)
    with pytest.raises(InputError, match="engine must be one of auto, c, python"):
        case_peaks(snubbed, "kerb", P, engine="fortran")
    with pytest.raises(Exception, match="curb"):
        excursions(snubbed, ["kerb", "curb"], P)
    with pytest.raises(InputError, match=r"mount must be \"all\", an isolator's name \(front, rear\) or iso1..iso2, "
                                         r"got 'middle'"):
        excursions(snubbed, ["kerb"], P, mount="middle")           # not a silent zero
    with pytest.raises(InputError, match="mount must be"):
        snubber_forces(snubbed, ["kerb"], P, mount="middle")
    with pytest.raises(InputError, match=r'axis must be "x", "y" or "any", got \'z\''):
        excursions(snubbed, ["kerb"], P, axis="z")
    np.testing.assert_array_equal(excursions(snubbed, ["kerb"], P[:1], mount="iso1", axis="y", engine="c"),
                                  excursions(snubbed, ["kerb"], P[:1], mount="front", axis="y", engine="c"))


def _beating(stop):
    """Two 1 kg masses on 1e4 N/m springs coupled by 500 N/m, lightly damped (0.5 N s/m each): the
    first released from 1 mm, its energy passes to the second and back (a beat of about 1.3 s);
    a stop ``stop`` m out on the second mass' travel."""
    M, k, kc, c = np.eye(2), 1e4, 500.0, 0.5
    K = np.array([[k + kc, -kc], [-kc, k + kc]])
    law = dict(pens=(0.0, 1.0), forces=(0.0, 1e6), damping=10.0)
    stops = (Contact("stop", [0.0, 1.0], [0.0], 1.0, stop, **law),)
    return Plant(M, c * np.eye(2), K, np.zeros((2, 1)), np.zeros((2, 1)), stops)


def test_the_inputs_fits_of_a_studys_grids_are_kept_across_generations(monkeypatch):
    """Two load cases on a few grids each (sets whose highest modes differ) are all kept: the next
    generation fits none again; the oldest goes once the kept fits pass their count or their bytes."""
    from isoride.analysis import events as ev

    monkeypatch.setattr(ev.batch, "_FITS", {})
    fits = []

    def signals(t):
        fits.append(len(t))
        return np.outer(np.sin(t), [1.0, 0.0]), np.outer(np.cos(t), [1.0, 0.0])

    grids = [np.linspace(0.0, 1.0, steps + 1) for steps in range(100, 124)]        # 24 grids
    for generation in range(2):
        for j, t in enumerate(grids):
            fit, used = ev.batch._fitted(("case", j), signals, t)
            assert used.tolist() == [True, False]
    assert len(fits) == 2 * len(grids)                     # each grid's signals taken twice (fit, samples), once
    monkeypatch.setattr(ev.batch, "_FITS_BYTES", 1.5 * ev.batch._fit_bytes(ev.batch._FITS[("case", 0)]))
    ev.batch._fitted(("case", 99), signals, grids[0])
    kept = list(ev.batch._FITS)                            # the newest, within four times that in all
    first = kept[0][1]
    assert kept == [("case", j) for j in range(first, 24)] + [("case", 99)] and first > 0
    total = sum(map(ev.batch._fit_bytes, ev.batch._FITS.values()))
    older = ev.batch._fit_bytes((ev.batch._grid_inputs(signals, grids[first - 1]), None))
    assert total <= 4 * ev.batch._FITS_BYTES < total + older


def test_the_kept_fits_are_safe_to_share_between_threads(monkeypatch):
    """A local Dask cluster's threads fit grids at once: keeping and dropping fits from several
    threads never fails (the dropping loop read the dict as others changed it: "dictionary
    changed size during iteration"), and the count stays bounded."""
    import itertools
    import sys
    import threading

    from isoride.analysis import events as ev

    monkeypatch.setattr(ev.batch, "_FITS", {})
    t = np.linspace(0.0, 1.0, 11)
    keys, errors = itertools.count(), []

    def signals(tt):
        return np.outer(np.sin(tt), [1.0, 0.0]), np.outer(np.cos(tt), [1.0, 0.0])

    def work():
        try:
            for _ in range(500):
                ev.batch._fitted(("case", next(keys)), signals, t)
        except Exception as exc:                           # noqa: BLE001 (what the test looks for)
            errors.append(repr(exc))

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)                            # switch threads as often as can be
    try:
        threads = [threading.Thread(target=work) for _ in range(4)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    finally:
        sys.setswitchinterval(interval)
    assert errors == [] and len(ev.batch._FITS) == ev.batch._FITS_KEPT


@pytest.mark.parametrize("stop", [0.002, 0.0007], ids=["clear", "touched"])
def test_blocks_of_steps_keep_every_peak_of_a_beat(c_integrator, stop):
    """The second mass' motion grows for half a beat, so a block may be taken only where its bound
    says the motion cannot reach the peak so far; with the stop touched near the beat's top, only
    where it cannot reach the stop. Blocks (stride 16: blocks of 16 and 4 steps, the only ones this
    beat allows) against the Python integrator's samples on the same grid: the kernel's bound keeps
    each peak within 1e-10 of the step-by-step one, the rest is rounding (about 1e-13 over 3000
    steps): 1e-9 of the peak."""
    plant = _beating(stop)
    t = np.linspace(0.0, 3.0, 3001)
    tracked = (np.eye(4)[:2], np.zeros((2, 1)), np.zeros((2, 1)))
    x0 = [0.001, 0.0, 0.0, 0.0]
    traj = integrate(plant, _zero, t, x0=x0, energy=False)
    y = traj.x @ tracked[0].T
    peaks = batch_peaks([plant], [_zero], [t], [x0], [None], [tracked], [[0, 1]], stride=16)
    steps = batch_peaks([plant], [_zero], [t], [x0], [None], [tracked], [[0, 1]], stride=1)
    assert peaks.blocks[0] > 10 and peaks.stretched[0] > 10 and steps.blocks[0] == steps.stretched[0] == 0
    assert peaks.events[0] == steps.events[0] == len(traj.events)
    assert (len(traj.events) > 0) == (stop < 0.001)          # it reaches about 0.85 mm at 0.64 s
    for r in range(2):
        scale = np.abs(y[:, r]).max()
        assert peaks.ymax[0, r] == pytest.approx(y[:, r].max(), abs=1e-9 * scale)
        assert peaks.ymin[0, r] == pytest.approx(y[:, r].min(), abs=1e-9 * scale)
        assert peaks.ymax[0, r] == pytest.approx(steps.ymax[0, r], abs=1e-9 * scale)
    assert peaks.pair_max[0, 0] == pytest.approx(np.hypot(y[:, 0], y[:, 1]).max(), rel=1e-9)
    assert peaks.force_max[0, 0] == pytest.approx(steps.force_max[0, 0], abs=1e-9 * max(steps.force_max[0, 0], 1.0))


@pytest.mark.parametrize("case", slow_beyond(["kerb", "pull", "kerb_pull"], {"pull"}))
def test_blocks_of_steps_change_no_peak_of_the_snubbed_model(c_integrator, snubbed, case):
    """The C integrator with blocks (the default) and step by step (stride 1) on three designs:
    each tracked peak and force to 1e-9 of the peak (the blocks' 1e-10 and rounding), with blocks
    taken."""
    from isoride.analysis import events as ev
    from isoride.kernels import eventkernel

    captured = {}
    original = eventkernel.c_events

    def capture(arrays, threads=1, max_events=20000):
        captured["arrays"] = arrays
        return original(arrays, threads, max_events)

    eventkernel.c_events = capture
    try:
        ev.case_peaks(snubbed, case, _designs(snubbed), engine="c", threads=2)
    finally:
        eventkernel.c_events = original
    arrays = captured["arrays"]
    blocks = original(arrays, threads=2)
    arrays.stride = 1
    steps = original(arrays, threads=2)
    assert np.all(blocks.blocks > 0) and np.all(steps.blocks == 0)
    scale = np.abs(steps.pair_max).max()
    np.testing.assert_allclose(blocks.ymax, steps.ymax, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(blocks.ymin, steps.ymin, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(blocks.pair_max, steps.pair_max, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(blocks.force_max, steps.force_max, rtol=0, atol=1e-9 * max(steps.force_max.max(), 1.0))


def _ramp(T):
    return lambda t: (5.0 * np.asarray(t, float)[:, None] / T, np.full((np.size(t), 1), 5.0 / T))


def _parabola(T):
    return lambda t: (5.0 * (np.asarray(t, float)[:, None] / T) ** 2, 10.0 * np.asarray(t, float)[:, None] / T**2)


@pytest.mark.parametrize("shape", [_ramp, _parabola], ids=["ramp", "parabola"])
def test_blocks_under_a_ramp_keep_every_peak(c_integrator, shape):
    """A damped oscillator released from 2 mm with a force rising from 0 to 5 N over the whole run,
    linearly or as a parabola (the input never constant; the blocks' cubic of degree 1 or 2): blocks
    and stretches are taken under it once the free motion has decayed below its first peak (the
    bound adds the forced motion's travel), and the peaks are those of stepping sample by sample and
    of the Python integrator at the same samples (1e-9)."""
    m, k, c = 1.0, 1e4, 4.0
    plant = Plant([[m]], [[c]], [[k]], np.array([[1.0]]), np.zeros((1, 1)), ())
    T = 2.0
    ramp = shape(T)
    t = np.linspace(0.0, T, 4001)
    tracked = (np.array([[1.0, 0.0]]), np.zeros((1, 1)), np.zeros((1, 1)))
    args = ([plant], [ramp], [t], [[0.002, 0.0]], [()], [tracked], np.zeros((0, 2), int))
    blocks, steps = batch_peaks(*args, stride=64), batch_peaks(*args, stride=1)
    assert blocks.blocks[0] > 1000 and blocks.stretched[0] > 0 and steps.blocks[0] == 0
    y = integrate(plant, ramp, t, x0=[0.002, 0.0], energy=False).x[:, 0]
    for peaks in (blocks, steps):
        assert peaks.ymax[0, 0] == pytest.approx(y.max(), abs=1e-9 * 0.002)
        assert peaks.ymin[0, 0] == pytest.approx(y.min(), abs=1e-9 * 0.002)


def test_a_ramp_into_a_stop_meets_it_where_stepping_does(c_integrator):
    """A force ramping from 0 to 30 N over 2 s pushes a damped oscillator (static 3 mm) into a stop
    1 mm out: the blocks under the ramp (the forced motion's travel in their bound) must end before
    the contact, found as stepping sample by sample and the Python integrator find it: the same
    changes, the rate's extremes (tracked: they come early, so blocks may follow) and the stop's
    force to 1e-9."""
    m, k, c = 1.0, 1e4, 4.0
    stop = Contact("stop", [1.0], [0.0], 1.0, 0.001, (0.0, 1.0), (0.0, 1e6), 10.0)
    plant = Plant([[m]], [[c]], [[k]], np.array([[1.0]]), np.zeros((1, 1)), (stop,))
    ramp = lambda t: (15.0 * np.asarray(t, float)[:, None], np.full((np.size(t), 1), 15.0))   # noqa: E731
    t = np.linspace(0.0, 2.0, 4001)
    tracked = (np.array([[0.0, 1.0]]), np.zeros((1, 1)), np.zeros((1, 1)))     # the rate: its peak comes early
    args = ([plant], [ramp], [t], [[0.0, 0.0]], [None], [tracked], np.zeros((0, 2), int))
    blocks, steps = batch_peaks(*args, stride=64), batch_peaks(*args, stride=1)
    traj = integrate(plant, ramp, t, energy=False)
    assert blocks.blocks[0] > 500 and len(traj.events) >= 1
    assert blocks.events[0] == steps.events[0] == len(traj.events)
    v = traj.x[:, 1]
    assert blocks.ymax[0, 0] == pytest.approx(v.max(), abs=1e-9 * v.max())
    assert blocks.ymin[0, 0] == pytest.approx(v.min(), abs=1e-9 * v.max())
    assert blocks.force_max[0, 0] == pytest.approx(steps.force_max[0, 0], rel=1e-9)


def _ramp_and_hold(t):
    """A force rising from 0 to 30 N over 0.5 s, then held."""
    t = np.asarray(t, float)
    return 30.0 * np.minimum(t / 0.5, 1.0)[:, None], np.where(t < 0.5, 60.0, 0.0)[:, None]


def test_blocks_and_stretches_in_a_contact_state_held_at_the_end(c_integrator):
    """A damped oscillator (static 3 mm under the held 30 N) pushed onto a stop 1 mm out, where it
    settles: with the held state's modal data (the static state under the final inputs) the blocks
    go on in contact, where without them every step is stepped; and where a peak may still come
    the steps are a stretch. The peaks, the stop's largest force and the changes are those of
    stepping sample by sample and of the Python integrator on the same samples (1e-9)."""
    from isoride.analysis.events.statics import _static_state

    m, k, c = 1.0, 1e4, 4.0
    stop = Contact("stop", [1.0], [0.0], 1.0, 0.001, (0.0, 1.0), (0.0, 1e5), 20.0)
    plant = Plant([[m]], [[c]], [[k]], np.array([[1.0]]), np.zeros((1, 1)), (stop,))
    t = np.linspace(0.0, 2.0, 4001)
    held = _static_state(plant, np.array([30.0]))[1]
    assert held == (0,)                                       # on the stop at the end
    tracked = (np.eye(2), np.zeros((2, 1)), np.zeros((2, 1)))
    args = ([plant], [_ramp_and_hold], [t], [[0.0, 0.0]], [None], [tracked], np.zeros((0, 2), int))
    with_held = batch_peaks(*args, stride=64, held=[held])
    rest_only = batch_peaks(*args, stride=64)
    steps = batch_peaks(*args, stride=1)
    traj = integrate(plant, _ramp_and_hold, t, energy=False)
    assert with_held.blocks[0] > rest_only.blocks[0] + 1000 and with_held.stretched[0] > 0
    assert with_held.events[0] == rest_only.events[0] == steps.events[0] == len(traj.events) >= 1
    for r in range(2):
        y = traj.x[:, r]
        scale = np.abs(y).max()
        for peaks in (with_held, rest_only, steps):
            assert peaks.ymax[0, r] == pytest.approx(y.max(), abs=1e-9 * scale)
            assert peaks.ymin[0, r] == pytest.approx(y.min(), abs=1e-9 * scale)
    assert with_held.force_max[0, 0] == pytest.approx(steps.force_max[0, 0], rel=1e-9)
    for bad in ((0, 0), (1,), (-2,)):                         # not a state of the one one-rate stop
        with pytest.raises(InputError, match=r"held\[0\] must be a state of each of the 1 contacts"):
            batch_peaks(*args, stride=64, held=[bad])
    with pytest.raises(InputError, match="held must give a contact state"):
        batch_peaks(*args, stride=64, held=[held, held])


def test_a_run_ends_early_only_where_its_inputs_stay_constant_to_the_end(c_integrator):
    """A well damped oscillator (damping ratio 0.75) under a force of 1000 N that creeps up by 0.9e-12
    of itself a step (below what a block's cubic keeps: each block takes it as constant) over 4000
    steps: its deflection follows the force, so its peak is at the last sample, 3.6e-9 of itself
    above where the run could otherwise have ended. The blocks end a run early only where the samples
    left stay within 1e-12 of each other, so the peak is stepping's to 3e-10; under a force constant
    to the end (the same plant released from 3 mm off its static deflection), the peaks are
    stepping's too."""
    m, k, c = 1.0, 1e4, 150.0
    plant = Plant([[m]], [[c]], [[k]], np.array([[1.0]]), np.zeros((1, 1)), ())
    t = np.linspace(0.0, 2.0, 4001)
    slope = 0.9e-12 * 1000.0 / (t[1] - t[0])
    creep = lambda tt: (1000.0 + slope * np.asarray(tt, float)[:, None],   # noqa: E731
                        np.full((np.size(tt), 1), slope))
    tracked = (np.array([[1.0, 0.0]]), np.zeros((1, 1)), np.zeros((1, 1)))
    x0 = [0.1, 0.0]                                     # the static deflection under the first 1000 N
    args = ([plant], [creep], [t], [x0], [()], [tracked], np.zeros((0, 2), int))
    blocks, steps = batch_peaks(*args, stride=64), batch_peaks(*args, stride=1)
    assert blocks.blocks[0] > 1000
    # the blocks' own bound (1e-10 of the peak) plus a block's constant against the creep it leaves
    # out, at most 64 steps x 0.9e-12: 1.6e-10, taken twice; an early end would lose about 2.5e-9
    assert blocks.ymax[0, 0] == pytest.approx(steps.ymax[0, 0], rel=3e-10)
    assert steps.ymax[0, 0] - 0.1 > 3e-9 * 0.1                 # the creep is there to be missed
    held = lambda tt: (np.full((np.size(tt), 1), 1000.0), np.zeros((np.size(tt), 1)))   # noqa: E731
    args = ([plant], [held], [t], [[0.103, 0.0]], [()], [tracked], np.zeros((0, 2), int))
    blocks, steps = batch_peaks(*args, stride=64), batch_peaks(*args, stride=1)
    assert blocks.blocks[0] > 1000
    assert blocks.ymax[0, 0] == pytest.approx(steps.ymax[0, 0], rel=1e-10)
    assert blocks.ymin[0, 0] == pytest.approx(steps.ymin[0, 0], rel=1e-10)


def test_blocks_without_inputs_and_with_blocks_off(c_integrator):
    """A plant with no inputs (m = 0) takes blocks (its block vector is [x, 1]), and step by step
    (stride 1, the modal data not passed) gives the same peaks, on several sets: a damped oscillator
    released from 1 mm, its largest deflection the closed form's at the samples (1e-9)."""
    m, k, c = 1.0, 1e4, 2.0
    plant = Plant([[m]], [[c]], [[k]], np.zeros((1, 0)), np.zeros((1, 0)), ())
    zero = lambda t: (np.zeros((np.size(t), 0)), np.zeros((np.size(t), 0)))   # noqa: E731
    t = np.linspace(0.0, 1.0, 2001)
    tracked = (np.array([[1.0, 0.0]]), np.zeros((1, 0)), np.zeros((1, 0)))
    args = ([plant] * 3, [zero] * 3, [t] * 3, [[0.001, 0.0]] * 3, [()] * 3, [tracked] * 3, np.zeros((0, 2), int))
    blocks, steps = batch_peaks(*args, stride=64), batch_peaks(*args, stride=1)
    assert np.all(blocks.blocks > 0) and np.all(steps.blocks == 0)
    wd, z = math.sqrt(k / m - (c / (2 * m)) ** 2), c / (2 * m)
    x = 0.001 * np.exp(-z * t) * (np.cos(wd * t) + z / wd * np.sin(wd * t))
    np.testing.assert_allclose(blocks.ymin[:, 0], x.min(), rtol=0, atol=1e-9 * 0.001)
    np.testing.assert_allclose(steps.ymin[:, 0], x.min(), rtol=0, atol=1e-9 * 0.001)
    np.testing.assert_allclose(blocks.ymax[:, 0], 0.001, rtol=0, atol=1e-12)


def test_chattering_contacts_are_refused_naming_the_set(c_integrator):
    """A stiff undamped stop against an undamped spring driven into it: more changes of state
    than allowed is an InputError naming the parameter set, the contact and the time."""
    from isoride.kernels import eventkernel

    m, k, ks = 1.0, 100.0, 1e6
    stop = Contact("upper", [1.0], [0.0], 1.0, 1e-4, (0.0, 1.0), (0.0, ks))
    plant = Plant([[m]], [[0.0]], [[k]], np.zeros((1, 1)), np.zeros((1, 1)), (stop,))
    t = np.arange(0.0, 2.0, 1e-3)
    tracked = (np.array([[1.0, 0.0]]), np.zeros((1, 1)), np.zeros((1, 1)))
    original = eventkernel.c_events
    try:
        eventkernel.c_events = lambda arrays, threads=1, max_events=0: original(arrays, threads, 5)
        with pytest.raises(InputError, match=r"parameter set 1: more than 5 changes of contact state, the last at "
                                             r"t = 0\.\d+ s on 'upper'"):
            batch_peaks([plant, plant], [_zero] * 2, [t, t], [[0.0, 0.0], [0.0, 0.5]], [None] * 2, [tracked] * 2,
                        np.zeros((0, 2), int))
    finally:
        eventkernel.c_events = original
    with pytest.raises(InputError, match=r"^more than 5 changes of contact state, the last at t = 0\.\d+ s on 'upper'"):
        integrate(plant, _zero, t, x0=[0.0, 0.5], max_events=5)        # the Python integrator says the same


HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>

#include "isoride_events.h"

static void *take(FILE *f, size_t count, size_t size)
{
    void *p = malloc(count * size + 1);
    if (!p || fread(p, size, count, f) != count) { fprintf(stderr, "short input\n"); exit(2); }
    return p;
}

int main(int argc, char **argv)
{
    FILE *f = fopen(argv[1], "rb");
    int d[11];
    if (argc < 3 || !f || fread(d, sizeof(int), 11, f) != 11) return 2;
    size_t B = d[0], n = d[1], ns = d[2], m = d[3], k = d[4], s1 = d[5] + 1, R = d[6], P = d[7], N = d[8];
    double *A0 = take(f, B * ns * ns, 8), *Minv = take(f, B * n * n, 8), *Bk = take(f, B * n * m, 8);
    double *Bc = take(f, B * n * m, 8), *ca = take(f, B * k * n, 8), *cb = take(f, B * k * m, 8);
    double *sign = take(f, B * k, 8), *offset = take(f, B * k, 8), *damping = take(f, B * k, 8);
    double *pens = take(f, B * k * s1, 8), *forces = take(f, B * k * s1, 8);
    int *baseline = take(f, k, 4), *segments = take(f, B * k, 4), *G = take(f, 1, 4);
    size_t g = (size_t)*G;
    int *grid = take(f, B, 4), *steps = take(f, g, 4);
    double *nominal = take(f, g, 8), *times = take(f, g * (N + 1), 8), *U = take(f, g * N * 4 * m, 8);
    double *UD = take(f, g * N * 4 * m, 8), *us = take(f, g * (N + 1) * m, 8), *uds = take(f, g * (N + 1) * m, 8);
    double *x0 = take(f, B * ns, 8);
    int *state0 = take(f, B * k, 4);
    double *Tx = take(f, B * R * ns, 8), *Tu = take(f, B * R * m, 8), *Tud = take(f, B * R * m, 8);
    int *pairs = take(f, 2 * P, 4), *stride = take(f, 1, 4), *K = take(f, 1, 4);
    size_t e = B * (size_t)*K;
    int *modal = take(f, e, 4), *mkeys = take(f, e * k, 4);
    double *cond = take(f, e, 8), *lam = take(f, e * ns, 8), *Vr = take(f, e * ns * ns, 8);
    double *Vi = take(f, e * ns * ns, 8), *TVa = take(f, e * R * ns, 8), *Pr = take(f, e * k * ns, 8);
    double *Pi = take(f, e * k * ns, 8), *Dr = take(f, e * k * ns, 8), *Di = take(f, e * k * ns, 8);
    double *Xinf = take(f, e * 4 * ns * n, 8);
    fclose(f);
    double *ymin = malloc(B * R * 8 + 8), *ymax = malloc(B * R * 8 + 8), *pmax = malloc(B * P * 8 + 8);
    double *fmax = malloc(B * k * 8 + 8);
    int *events = malloc(B * 4 + 4), *status = malloc(B * 4 + 4), *last = malloc(B * 4 + 4);
    int *blocks = malloc(B * 4 + 4), *stretched = malloc(B * 4 + 4);
    double *when = malloc(B * 8 + 8);
    int code = isoride_events_batch(d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7], d[8], d[9], d[10], A0, Minv,
                                    Bk, Bc, ca, cb, sign, offset, damping, pens, forces, baseline, segments, *G,
                                    grid, steps, nominal, times, U, UD, us, uds, x0, state0, Tx, Tu, Tud, pairs,
                                    *stride, *K,
                                    modal, mkeys, cond, lam, Vr, Vi, TVa, Pr, Pi, Dr, Di, Xinf, ymin, ymax, pmax,
                                    fmax, events, last, when, status, blocks, stretched);
    FILE *o = fopen(argv[2], "wb");
    if (code != 0 || !o) return 3;
    fwrite(ymin, 8, B * R, o); fwrite(ymax, 8, B * R, o); fwrite(pmax, 8, B * P, o); fwrite(fmax, 8, B * k, o);
    fwrite(events, 4, B, o); fwrite(status, 4, B, o); fwrite(blocks, 4, B, o); fwrite(stretched, 4, B, o);
    fclose(o);
    free(A0); free(Minv); free(Bk); free(Bc); free(ca); free(cb); free(sign); free(offset); free(damping);
    free(pens); free(forces); free(baseline); free(segments); free(G); free(grid); free(steps); free(nominal); free(times); free(U);
    free(UD); free(us); free(uds); free(x0); free(state0); free(Tx); free(Tu); free(Tud); free(pairs);
    free(ymin); free(ymax); free(pmax); free(fmax); free(events); free(status); free(last); free(when);
    free(stride); free(K); free(modal); free(mkeys); free(cond); free(lam); free(Vr); free(Vi); free(TVa); free(Pr); free(Pi); free(Dr);
    free(Di); free(Xinf); free(blocks); free(stretched);
    return 0;
}
"""

BUILDS = {"strict": ["-O2"], "sanitizers": ["-O1", "-g", "-fsanitize=address,undefined", "-fno-sanitize-recover=all"]}


@pytest.mark.parametrize("case", ["kerb", "hard launch"])
@pytest.mark.parametrize("build", slow_beyond(list(BUILDS), {"sanitizers"}))
def test_the_c_source_on_its_own_two_threads(c_integrator, snubbed, cc, tmp_path, build, case):
    """The kernel's source with the FMU's exponential, strict C99 with -Wall -Wextra -Werror
    (and under the sanitizers), OpenMP on two threads, on the snubbed model's kerb and on a launch
    of 1500 N m (under which the powertrain settles on its snubbers: blocks in a second contact
    state) for three designs: the same peaks as the library (1e-9 of each: the module's bound, for
    another build's rounding)."""
    from pathlib import Path

    from isoride.analysis import events as ev
    from isoride.kernels import eventkernel

    root = Path(__file__).resolve().parent.parent / "csrc"
    captured = {}
    original = eventkernel.c_events

    def capture(arrays, threads=1, max_events=20000):
        captured["arrays"], captured["max_events"] = arrays, max_events
        return original(arrays, threads, max_events)

    eventkernel.c_events = capture
    try:
        lc = ev.load_case(snubbed, "kerb") if case == "kerb" else \
            dataclasses.replace(ev.load_case(snubbed, "pull"), torque=1500.0)
        want = ev.case_peaks(snubbed, lc, _designs(snubbed), engine="c", threads=2)
    finally:
        eventkernel.c_events = original
    a = captured["arrays"]
    B, ns, n, m, k = a.A0.shape[0], a.A0.shape[1], a.Bk.shape[1], a.Bk.shape[2], a.sign.shape[1]
    R, P, N = a.Tx.shape[1], a.pairs.shape[0], a.U.shape[1]
    f64, i32 = (lambda x: np.ascontiguousarray(x, np.float64).tobytes()), (lambda x: np.ascontiguousarray(x, np.int32).tobytes())
    blob = np.array([B, n, ns, m, k, a.pens.shape[2] - 1, R, P, N, 2, captured["max_events"]], np.int32).tobytes()
    blob += b"".join([f64(a.A0), f64(a.Minv), f64(a.Bk), f64(a.Bc), f64(a.a), f64(a.b), f64(a.sign), f64(a.offset),
                      f64(a.damping), f64(a.pens), f64(a.forces), i32(a.baseline), i32(a.segments),
                      i32([a.times.shape[0]]), i32(a.grid), i32(a.steps),
                      f64(a.nominal), f64(a.times), f64(a.U), f64(a.UD), f64(a.us), f64(a.uds), f64(a.x0),
                      i32(a.state0), f64(a.Tx), f64(a.Tu), f64(a.Tud), i32(a.pairs), i32([a.stride]),
                      i32([a.modal.shape[1]]), i32(a.modal), i32(a.modal_states), f64(a.cond), f64(a.lam_abs), f64(a.Vinv.real), f64(a.Vinv.imag), f64(a.TVa), f64(a.PV.real),
                      f64(a.PV.imag), f64(a.DV.real), f64(a.DV.imag), f64(a.Xinf)])
    (tmp_path / "in.bin").write_bytes(blob)
    (tmp_path / "main.c").write_text(HARNESS)
    exe = tmp_path / "main"
    r = run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-fopenmp", *BUILDS[build], "-I", str(root),
             "-I", str(root / "fmu"),
             "-o", str(exe), str(tmp_path / "main.c"), str(root / "isoride_events.c"), str(root / "fmu" / "expm.c"),
             "-lm"])
    assert r.returncode == 0, r.stderr
    r = run([str(exe), str(tmp_path / "in.bin"), str(tmp_path / "out.bin")])
    assert r.returncode == 0, r.stderr
    out = np.frombuffer((tmp_path / "out.bin").read_bytes()[:8 * B * (2 * R + P + k)], np.float64)
    ymin, ymax = out[:B * R].reshape(B, R), out[B * R:2 * B * R].reshape(B, R)
    pmax = out[2 * B * R:2 * B * R + B * P].reshape(B, P)
    tail = np.frombuffer((tmp_path / "out.bin").read_bytes()[8 * B * (2 * R + P + k):], np.int32)
    assert np.all(tail[B:2 * B] == 0), tail                             # every set's status
    assert a.stride >= 2 and np.all(a.modal[:, 0] == 1) and np.all(tail[2 * B:3 * B] > 0)   # blocks were taken
    assert case == "kerb" or (a.modal.shape[1] == 2 and np.any(a.modal[:, 1] == 1))       # and a held state
    for j, peaks in enumerate(want):
        scale = np.abs(peaks.largest).max()
        np.testing.assert_allclose(ymin[j].reshape(-1, 2), peaks.least, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(ymax[j].reshape(-1, 2), peaks.largest_xy, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(pmax[j], peaks.largest, rtol=0, atol=1e-9 * scale)


def test_the_other_states_matrices_are_each_states_own(snubbed):
    """The state matrices of the blocks' other contact states (each tyre lifted off, a snubber
    leaning, a table's second segment), formed for many sets at once from the rest matrix, against
    the plant's own in that state (:class:`_Mode`): to the rounding of the rank-one updates, 1e-12
    of the matrix' largest entry."""
    from types import SimpleNamespace

    from isoride.analysis import events as ev

    spec = ev.prepare._snubbed(snubbed, contacts_of(snubbed.config))
    plants = [ev.prepare._setup(snubbed, row, spec).plant for row in _designs(snubbed)]
    contacts = plants[0].contacts
    k, smax = len(contacts), max(c.segments for c in contacts)
    rest = tuple(0 if c.baseline else -1 for c in contacts)
    pens, forces = np.full((3, k, smax + 1), np.nan), np.full((3, k, smax + 1), np.nan)
    for j, plant in enumerate(plants):
        for c, con in enumerate(plant.contacts):
            pens[j, c, :con.pens.size], forces[j, c, :con.forces.size] = con.pens, con.forces
    arrays = SimpleNamespace(A0=np.array([ev.plant._Mode(p, rest).A for p in plants]),
                             Minv=np.array([p.Minv for p in plants]),
                             baseline=np.array([c.baseline for c in contacts]), pens=pens, forces=forces,
                             a=np.array([[c.a for c in p.contacts] for p in plants]),
                             damping=np.array([[c.damping for c in p.contacts] for p in plants]))
    table = next(c for c, con in enumerate(contacts) if con.segments > 1)
    lifted = [rest[:c] + (-1,) + rest[c + 1:] for c, con in enumerate(contacts) if con.baseline]
    states = lifted + [rest[:table] + (1,) + rest[table + 1:], (0,) + rest[1:]]
    assert len(states) == 4 and all(st != rest for st in states)
    assert ev.batch._other_states([c.baseline for c in contacts], [c.segments for c in contacts], 2,
                             [None, states[2]]) == [[], [states[2]]]
    sets = np.repeat(np.arange(3), len(states))
    A = ev.batch._state_matrices(arrays, sets, np.array(states * 3))
    for r, (j, st) in enumerate(zip(sets, states * 3)):
        want = ev.plant._Mode(plants[j], st).A
        assert np.abs(A[r] - want).max() <= 1e-12 * np.abs(want).max()


def test_the_batch_set_up_is_each_sets_own(snubbed):
    """The set-up formed for a batch (one plan, the maps checked for every set at once) equals each
    set's own, contact by contact; and the batch check refuses what a set's own refuses, in its
    words: a snubbed deflection that reads a velocity, a tyre load that is no spring and damper."""
    from isoride.analysis import events as ev
    from isoride.analysis.transfer import signal_matrices

    spec = ev.prepare._snubbed(snubbed, contacts_of(snubbed.config))
    P = _designs(snubbed)
    mats = signal_matrices(snubbed, P)
    plan = ev.prepare._setup_plan(snubbed, spec)
    assert ev.prepare._maps_refused(plan, mats[5:], batched=True) is None
    for b, p in enumerate(P):
        own = ev.prepare._setup(snubbed, p, spec)
        shared = ev.prepare._setup(snubbed, p, spec, tuple(x[b] for x in mats), plan=plan)
        assert [c.name for c in own.plant.contacts] == [c.name for c in shared.plant.contacts]
        assert own.elements == shared.elements and own.isolators == shared.isolators
        for mine, theirs in zip(own.plant.contacts, shared.plant.contacts):
            for field in ("a", "b", "pens", "forces"):
                assert np.array_equal(getattr(mine, field), getattr(theirs, field))
            assert (mine.sign, mine.offset, mine.damping) == (theirs.sign, theirs.offset, theirs.damping)
    names = [s.name for s in snubbed.outputs]
    bad_iso = [np.array(x, copy=True) for x in mats[5:]]
    bad_iso[1][1, names.index("iso1_dx"), 0] = 1.0             # set 1's front deflection reads a velocity
    bad_tyre = [np.array(x, copy=True) for x in mats[5:]]
    bad_tyre[1][2, names.index("tyre_rear"), 0] += 1.0          # set 2's rear tyre load: no spring-damper pair
    for bad, words in ((bad_iso, "deflection is not a map of the displacements alone"),
                       (bad_tyre, "rear tyre's load is not a spring and damper")):
        why = ev.prepare._maps_refused(plan, bad, batched=True)
        assert why is not None and words in why
        b = 1 if bad is bad_iso else 2
        with pytest.raises(InputError, match=words):
            ev.prepare._setup(snubbed, P[b], spec, tuple(x[b] for x in mats[:5]) + tuple(x[b] for x in bad))
        assert ev.prepare._maps_refused(plan, [x[0] for x in bad]) is None      # set 0 was left as it was


def test_the_batched_rest_matrices_are_each_plants_own(c_integrator, snubbed, monkeypatch):
    """batch_peaks forms the rest state's A, M^-1, Bk, Bc of plants without mount states in one
    batch: each against the plant's own (:class:`_Mode`), to the rounding of the products M^-1 K,
    M^-1 C (1e-13 of the largest entry)."""
    from isoride.analysis import events as ev
    from isoride.kernels import eventkernel

    seen = []
    kernel = eventkernel.c_events
    monkeypatch.setattr(eventkernel, "c_events", lambda arrays, **kw: seen.append(arrays) or kernel(arrays, **kw))
    P = _designs(snubbed)
    case_peaks(snubbed, "kerb", P, engine="c")
    spec = ev.prepare._snubbed(snubbed, contacts_of(snubbed.config))
    arrays = seen[-1]
    for j, p in enumerate(P):
        plant = ev.prepare._setup(snubbed, p, spec).plant
        assert not plant.mounts
        own = ev.plant._Mode(plant, ev.plant._rest_state(plant.contacts))
        for got, want in ((arrays.A0[j], own.A), (arrays.Minv[j], own.Minv)):
            assert np.abs(got - want).max() <= 1e-13 * np.abs(want).max()
        keep = [i for i, s in enumerate(snubbed.inputs) if s.name.startswith("road_")]   # the kerb's inputs
        assert arrays.Bk.shape[2] == len(keep) == 2
        for got, want in ((arrays.Bk[j], own.Bk[:, keep]), (arrays.Bc[j], own.Bc[:, keep])):
            assert np.array_equal(got, want)


@pytest.mark.parametrize("case", ["kerb", "pull"])
def test_the_batch_route_is_the_per_set_route(c_integrator, snubbed, case, monkeypatch):
    """The C route set up from the batch's arrays (no plant per set) gives every set's peaks
    exactly as the route that sets each one up alone: the same grids, starts, held states,
    tracked rows and matrices, formed by the same operations set by set, so equal to the bit."""
    from isoride.analysis import events as ev

    rng = np.random.default_rng(5)
    P = np.tile(snubbed.parameter_vector(), (6, 1))
    for j, name in enumerate(snubbed.parameter_names):
        if name.startswith("iso") and name.endswith(("_kx", "_ky")):
            P[:, j] *= np.exp(0.3 * rng.standard_normal(6))
    P = snubbed.check_params(P)
    routes = []
    batched = ev.batch._peaks_batch
    monkeypatch.setattr(ev.batch, "_peaks_batch", lambda *a, **k: routes.append("batch") or batched(*a, **k))
    together = case_peaks(snubbed, case, P, engine="c")
    monkeypatch.setattr(ev.batch, "_batch_setup", lambda *a, **k: None)
    alone = case_peaks(snubbed, case, P, engine="c")
    assert routes == ["batch"]                      # the first call took the batch route, the second not
    for x, y in zip(together, alone):
        assert x.isolators == y.isolators and x.snubbers == y.snubbers
        for field in ("least", "largest_xy", "largest"):
            assert np.array_equal(getattr(x, field), getattr(y, field))


def test_a_singular_set_leaves_the_other_sets_static_states():
    """The static states iterated side by side: a set whose stiffness turns singular on the way (its
    tyre lifted, nothing else holding it) is not found, and the others' iteration goes on as it
    would alone (one DOF on a tyre and a stop; set 0 pulled off the ground, set 1 pushed onto
    its stop)."""
    from isoride.analysis import events as ev

    def arrays(B):
        return (np.full((B, 1, 1), 1000.0), np.ones((B, 1, 1)), np.ones((B, 2, 1)), np.zeros((B, 2, 1)),
                np.full((B, 2), -1.0), np.tile([0.01, -0.005], (B, 1)), np.ones((B, 2), int),
                np.tile([[0.0, 1.0], [0.0, 1.0]], (B, 1, 1)), np.tile([[0.0, 1000.0], [0.0, 5e4]], (B, 1, 1)),
                np.array([True, False]))

    U = np.array([[20.0], [-10.0]])
    q, state, found = ev.statics._static_batch(*arrays(2), U)
    q1, state1, found1 = ev.statics._static_batch(*arrays(1), U[1:])
    assert found.tolist() == [False, True] and found1.tolist() == [True]
    assert np.array_equal(q[1], q1[0]) and np.array_equal(state[1], state1[0])
    assert state1[0].tolist() == [0, 0]                  # on its tyre and on its stop


def test_the_batch_route_with_no_contacts(c_integrator, tmp_path, monkeypatch):
    """A model with no snubbers, no bump stops and its tyres held to the road: the batch route's
    spring tables still have the one segment the kernel takes, and its peaks are the per-set
    route's."""
    from isoride.analysis import events as ev

    path = tmp_path / "bare.toml"
    path.write_text('[model]\nextends = "three-isolator"\nname = "bare"\n\n[contacts]\ntyre_lift_off = false\n')
    bare = isoride.load(path)
    P = np.tile(bare.parameter_vector(), (2, 1))
    kerb = ev.Bump(0.05, 0.4, 10.0)
    together = case_peaks(bare, kerb, P, engine="c")
    monkeypatch.setattr(ev.batch, "_batch_setup", lambda *a, **k: None)
    alone = case_peaks(bare, kerb, P, engine="c")
    for x, y in zip(together, alone):
        assert np.array_equal(x.largest, y.largest) and np.array_equal(x.least, y.least)
        assert x.snubbers == y.snubbers == {}


def test_a_change_undone_at_its_own_instant_is_no_change(c_integrator):
    """kaul2019's kerb throws the front wheel off at 0.12 s with the tyre still compressed (its
    damper's pull takes the load to zero): at that root the landing test reads the load back at
    +0 by rounding, and a lift-off, a landing and a lift-off came within 1e-13 s. Such a pair is
    no change: each tyre now leaves once and lands once per bump, and the C kernel counts the
    changes the Python integrator lists."""
    from isoride.analysis import events as ev

    model = isoride.load("kaul2019")
    run = ev.prepare._prepared(model, ev.load_case(model, "kerb"), model.parameter_vector(),
                               ev.prepare._snubbed(model, contacts_of(model.config)))
    plant = run.setup.plant
    traj = integrate(plant, run.signals, run.times, run.x0, run.state0, energy=False)
    names = [plant.contacts[e[1]].name for e in traj.events]
    assert names.count("tyre front") == names.count("tyre rear") == 2, names
    for c in {e[1] for e in traj.events}:
        t = [e[0] for e in traj.events if e[1] == c]
        assert np.all(np.diff(t) > 1e-9), (plant.contacts[c].name, t)
    tracked = ev.batch._tracked_rows(run.setup)
    peaks = batch_peaks([plant], [run.signals], [run.times], [run.x0], [run.state0], [tracked], [[0, 1]])
    assert peaks.events[0] == len(traj.events)


def _radau_samples(run, rtol=1e-10):
    """One set's run by SciPy's Radau (the exact Jacobian, steps at most the sample step),
    restarted at each change of contact state (each event function terminal) and at each kink of
    the inputs: the state at every sample of the run's grid and at each change (t, X)."""
    from scipy.integrate import solve_ivp

    from isoride.analysis.events import integrator as integ
    from isoride.analysis.events import plant as pl

    plant = run.setup.plant
    n = plant.n
    x, state = run.x0.copy(), tuple(run.state0)
    times = run.times
    t, t_end = float(times[0]), float(times[-1])
    scale = np.abs(x).max() + 1e-3
    out_t, out_x = [t], [x.copy()]
    while t < t_end:
        mode = pl._Mode(plant, state)
        A = mode.A

        def rhs(tt, xx, mode=mode):
            u, ud = run.signals(np.array([tt]))
            return A @ xx + mode.Bm @ (mode.Bk @ u[0] + mode.Bc @ ud[0] + mode.f0)

        watch = integ._Watch(plant, state)
        funcs = []
        for ci, what, seg in watch.items:
            def g(tt, xx, c=plant.contacts[ci], ci=ci, what=what, seg=seg):
                u, ud = run.signals(np.array([tt]))
                pen, pend = pl._gap(plant, xx[None, :n], xx[None, n:2 * n], u, ud)
                return float(integ._Watch.value(c, what, seg, pen[0, ci], pend[0, ci]))
            g.terminal, g.direction = True, 1.0
            funcs.append(g)
        inside = times[times > t + 1e-12]
        stop = float(inside[0]) if inside.size else t_end      # each grid time is a kink or a sample: one at a time
        r = solve_ivp(rhs, (t, stop), x, method="Radau", jac=lambda tt, xx: A, rtol=rtol, atol=rtol * scale,
                      events=funcs, max_step=run.dt)
        assert r.status in (0, 1), r.message
        t, x = float(r.t[-1]), r.y[:, -1].copy()
        out_t.append(t)
        out_x.append(x.copy())
        if r.status == 1:
            new = list(state)
            for k in [k for k, te in enumerate(r.t_events) if te.size]:
                ci, what, seg = watch.items[k]
                uu, uud = run.signals(np.array([t]))
                pen, _ = pl._gap(plant, x[None, :n], x[None, n:2 * n], uu, uud)
                new[ci] = integ._Watch.new_state(plant.contacts[ci], what, seg, float(pen[0, ci]))
            state = tuple(new)
    return np.array(out_t), np.array(out_x)


@pytest.mark.slow
def test_the_c_kernel_is_scipys_radau_on_the_paper_model(c_integrator):
    """kaul2019's kerb (50 mm x 0.4 m at 10 m/s: each tyre's lift-off, the front snubber; 0.3 s)
    for two designs on two threads, the second against SciPy's Radau (rtol 1e-10, the exact Jacobian,
    restarted at every change of contact state, each state taken at every sample): each
    isolator's least and largest deflection along its own axes to 1e-8 of the largest, the
    issue's bound (the kernel's blocks keep 1e-10; the two were seen to agree to about 1e-12, and to
    4e-11 with Radau at rtol 1e-8: rounding on another CPU is far inside the bound)."""
    from isoride.analysis import events as ev

    model = isoride.load("kaul2019")
    lc = ev.load_case(model, "kerb")
    spec = ev.prepare._snubbed(model, contacts_of(model.config))
    P = np.tile(model.parameter_vector(), (2, 1))
    P[1, model.parameter_names.index("iso1_ky")] *= 0.7
    runs = [ev.prepare._prepared(model, lc, p, spec, duration=0.3) for p in P]
    tracked = [ev.batch._tracked_rows(r.setup) for r in runs]
    c = batch_peaks([r.setup.plant for r in runs], [r.signals for r in runs], [r.times for r in runs],
                    [r.x0 for r in runs], [r.state0 for r in runs], tracked, [[0, 1]], threads=2)
    for j, r in list(enumerate(runs))[1:]:                     # (the reference takes about a minute a set)
        t, X = _radau_samples(r)
        u, ud = r.signals(t)
        Tx, Tu, Tud = tracked[j]
        y = X @ Tx.T + u @ Tu.T + ud @ Tud.T
        scale = np.abs(y).max()
        assert scale > 1e-3                                     # millimetres: the snubber is reached
        np.testing.assert_allclose(c.ymax[j], y.max(axis=0), rtol=0, atol=1e-8 * scale)
        np.testing.assert_allclose(c.ymin[j], y.min(axis=0), rtol=0, atol=1e-8 * scale)


@pytest.mark.parametrize("make, problem", [
    (lambda: Contact("s", [-1.0, 1.0], [0.0], 2.0, 0.005, (0.0, 1.0), (0.0, 2e6)), "sign must be 1 or -1"),
    (lambda: Contact("s", [-1.0, 1.0], [0.0], 1.0, 0.005, (0.001, 1.0), (0.0, 2e6)), "start at (0, 0)"),
    (lambda: Contact("s", [-1.0, 1.0], [0.0], 1.0, 0.005, (0.0, 0.0, 1.0), (0.0, 0.0, 2e6)), "must increase"),
    (lambda: Contact("s", [-1.0, 1.0], [0.0], 1.0, 0.005, (0.0,), (0.0,)), "at least two points"),
    (lambda: Contact("s", [-1.0, np.nan], [0.0], 1.0, 0.005, (0.0, 1.0), (0.0, 2e6)), "finite numbers"),
    (lambda: Contact("s", [-1.0, 1.0], [0.0], 1.0, 0.005, (0.0, 1.0), (0.0, 2e6), -5.0), "damping must be"),
    (lambda: Plant(np.eye(2), np.eye(2), [[1.0, np.nan], [0.0, 1.0]], np.ones((2, 1)), np.zeros((2, 1))),
     "K must be finite"),
    (lambda: Plant(np.eye(2), np.eye(2), np.eye(3), np.ones((2, 1)), np.zeros((2, 1))), "K must be 2 x 2"),
    (lambda: Plant(np.eye(2), np.eye(2), np.eye(2), np.ones((2, 1)), np.zeros((2, 1)),
                   (Contact("s", [1.0], [0.0], 1.0, 0.0, (0.0, 1.0), (0.0, 1.0)),)), "the plant's 2 DOF"),
])
def test_a_bad_contact_or_plant_is_refused_naming_what(make, problem):
    with pytest.raises(InputError, match=re.escape(problem)):
        make()


def test_bad_run_arguments_are_refused_on_both_routes(c_integrator):
    """Each of these is one InputError from integrate and from batch_peaks alike (before, the C
    kernel read outside its arrays for a state past a spring's segments, and dropped NaN inputs)."""
    plant = _two_dof()
    signals = _bump(0.045, 0.045)
    t = np.linspace(0.0, 0.2, 1001)
    tracked = (np.array([[-1.0, 1.0, 0.0, 0.0]]), np.zeros((1, 1)), np.zeros((1, 1)))

    def nan_after(s):
        def sig(tt):
            u, ud = s(tt)
            return np.where(np.asarray(tt)[:, None] > 0.1, np.nan, u), ud
        return sig

    runs = [(dict(times=t[::-1]), "the sample times must increase"),
            (dict(times=np.concatenate([t[:5], t[4:]])), "the sample times must increase"),
            (dict(times=t[:1]), "at least two finite numbers"),
            (dict(x0=np.array([0.0, np.nan, 0.0, 0.0])), "x0 must be 4 finite numbers"),
            (dict(state0=(1,)), "state0 must give each of the 1 contacts its state"),
            (dict(state0=(-2,)), "state0 must give each of the 1 contacts its state"),
            (dict(signals=nan_after(signals)), "inputs are not finite at t = 0.1002 s")]
    for change, problem in runs:
        args = dict(signals=signals, times=t, x0=None, state0=None) | change
        with pytest.raises(InputError, match=re.escape(problem)):
            integrate(plant, args["signals"], args["times"], x0=args["x0"], state0=args["state0"])
        with pytest.raises(InputError, match=re.escape(problem)):
            batch_peaks([plant], [args["signals"]], [args["times"]], [args["x0"]], [args["state0"]], [tracked], [])
    for kw, problem in ((dict(pairs=[[0, 1]]), "pairs must be (P, 2) indices of the 1 tracked rows"),
                        (dict(stride=3), "stride must be a power of two"), (dict(threads=0), "threads must be"),
                        (dict(tracked=[(tracked[0], np.zeros((1, 2)), tracked[2])]), "tracked[0] must be Tx")):
        args = dict(pairs=[], stride=None, threads=1, tracked=[tracked]) | kw
        with pytest.raises(InputError, match=re.escape(problem)):
            batch_peaks([plant], [signals], [t], [None], [None], args["tracked"], args["pairs"], threads=args["threads"],
                        stride=args["stride"])


def test_a_batch_of_plants_whose_springs_differ_in_width_is_each_alone(c_integrator):
    """A one-rate snubber and a two-segment one in one batch (the wider second: its table was cut to
    the first's width before), in either order: each set's peaks are those of its plant alone."""
    one = _two_dof()
    s = one.contacts[0]
    two = Plant(one.M, one.C, one.K, one.Bk, one.Bc,
                (Contact("snubber", s.a, s.b, s.sign, s.offset, (0.0, 0.001, 1.0), (0.0, 2e3, 4e6), s.damping),))
    signals = _bump(0.045, 0.045)
    t = np.linspace(0.0, 0.3, 1501)
    tracked = (np.array([[-1.0, 1.0, 0.0, 0.0]]), np.zeros((1, 1)), np.zeros((1, 1)))
    alone = [batch_peaks([p], [signals], [t], [None], [None], [tracked], []) for p in (one, two)]
    assert alone[0].ymax[0, 0] != alone[1].ymax[0, 0]
    for order in ((0, 1), (1, 0)):
        plants = [(one, two)[k] for k in order]
        both = batch_peaks(plants, [signals] * 2, [t] * 2, [None] * 2, [None] * 2, [tracked] * 2, [])
        for row, k in enumerate(order):
            assert both.ymax[row, 0] == alone[k].ymax[0, 0] and both.ymin[row, 0] == alone[k].ymin[0, 0]
            assert both.events[row] == alone[k].events[0]


def test_a_damped_stop_grazed_for_two_microseconds(c_integrator):
    """A stop (3.8e5 N/m, 593 N s/m) touched for 1.8 us, 6e-13 m deep, inside one 1.87 ms step: the
    penetration rounds to exactly 0 just after the touch, so Brent's method on the release's event
    function stopped there, and the search past it doubled its step over the release (at 1.8 us)
    to 3.6 us: the C kernel held the damper on twice as long and its graze changed the later peak
    of the stop's deflection rate by 8e-10 of it instead of 1.6e-8 (SciPy's Radau at rtol 1e-13:
    1.624e-8, as the Python integrator). Now C and Python agree to 1e-9 of the peak (the module's
    bound) and the graze's effect is there."""
    M = np.diag([1.1611717743654157, 10.397664548603844])
    C = np.array([[2.874940281621041, -0.25318726663673885], [-0.25318726663673885, 6.023708413051237]])
    K = np.array([[2116.5235236060375, -186.3958041632839], [-186.3958041632839, 4872.413877270967]])
    Bk = np.array([[0.0], [437.77548249436165]])
    stop = Contact("stop", [-1.0, 1.0], [0.0], -1.0, -0.0008149792947938334, (0.0, 1.0), (0.0, 380087.64480847993),
                   593.209931686013)
    plant, free = Plant(M, C, K, Bk, np.zeros((2, 1)), (stop,)), Plant(M, C, K, Bk, np.zeros((2, 1)))
    signals = _bump(0.007906449005710227, 0.3401482016396556)
    t = np.linspace(0.0, 1.8689461628552504, 1001)
    tracked = (np.array([[0.0, 0.0, -1.0, 1.0]]), np.zeros((1, 1)), np.zeros((1, 1)))
    untouched = (integrate(free, signals, t).x @ tracked[0].T)[:, 0]
    py = integrate(plant, signals, t)
    c = batch_peaks([plant], [signals], [t], [None], [None], [tracked], [])
    scale = np.abs(untouched).max()
    assert len(py.events) == c.events[0] == 2
    graze = (py.x @ tracked[0].T)[:, 0].max() - untouched.max()
    assert graze < -1e-8 * scale                      # the graze's effect, well above the bound
    assert abs(c.ymax[0, 0] - untouched.max() - graze) <= 1e-9 * scale


@pytest.mark.parametrize("depth", [1e-12, 1e-10, 1e-8])
def test_a_damped_stop_just_reached_at_a_free_peak_is_touched(c_integrator, depth):
    """A 1 kg oscillator (1e4 N/m, 2 N s/m) set moving at 1 m/s meets a damped stop (3.7e5 N/m,
    290 N s/m) placed `depth` of the way below its first free peak (closed form), the peak inside a
    step: the stop is touched. Past the deepest point the penetration is flat to rounding while the
    damper already pulls, so a search for the deepest point that lands there saw no contact (the C
    kernel missed such grazes up to 3e-9 of the peak); both routes now take the contact on its rise:
    two changes each, and the same peaks."""
    m, k, c = 1.0, 1e4, 2.0
    w = math.sqrt(k / m)
    zeta = c / (2 * m * w)
    wd = w * math.sqrt(1 - zeta**2)
    t_peak = math.atan(wd / (zeta * w)) / wd
    peak = (1.0 / wd) * math.exp(-zeta * w * t_peak) * math.sin(wd * t_peak)
    stop = Contact("stop", [1.0], [0.0], 1.0, peak * (1 - depth), (0.0, 1.0), (0.0, 3.7e5), 290.0)
    plant = Plant([[m]], [[c]], [[k]], np.zeros((1, 1)), np.zeros((1, 1)), (stop,))
    h = t_peak / 40.4                                      # the peak 0.4 of the way into a step
    t = np.arange(0.0, 0.05, h)
    x0 = np.array([0.0, 1.0])
    zero = lambda tt: (np.zeros((np.size(tt), 1)), np.zeros((np.size(tt), 1)))   # noqa: E731
    tracked = (np.array([[1.0, 0.0]]), np.zeros((1, 1)), np.zeros((1, 1)))
    py = integrate(plant, zero, t, x0=x0)
    cs = batch_peaks([plant], [zero], [t], [x0], [None], [tracked], [], stride=1)
    assert len(py.events) == 2 and cs.events[0] == 2
    y = py.x[:, 0]
    assert cs.ymax[0, 0] == pytest.approx(y.max(), rel=1e-9) and cs.ymin[0, 0] == pytest.approx(y.min(), rel=1e-9)
    assert cs.force_max[0, 0] > 0


def test_a_zero_clearance_snubber_engages_when_the_launch_begins(c_integrator, tmp_path):
    """A front snubber with no clearance: at rest its penetration is exactly 0, so the first
    contact's event function is 0 at the start of the step where the launch's torque begins, and
    the change came at that step's end (t = 0.1 + dt for any dt); now at 0.1 s on both routes."""
    path = tmp_path / "zero.toml"
    path.write_text('[model]\nextends = "kaul2019"\nname = "zero"\n[snubbers]\n'
                    'front = { clearance = ["0 mm", "0 mm"], stiffness = "2000 N/mm", damping = "500 N*s/m" }\n')
    model = isoride.load(path)
    for dt in (2e-4, 5e-5):
        first = model.event("pull_away", dt=dt, duration=0.3).events[0]
        assert first.t == pytest.approx(0.1, abs=1e-9), (dt, first)


def _stretch_case(file="stretch_case.npz"):
    """A random 13-DOF plant (26 states) with a two-sided snubber, two one-sided stops (one of three
    segments), a tyre and three inputs, each grid step's inputs an exact cubic (both integrators see
    the same inputs): found by fuzzing the C kernel against the Python integrator, stored in
    tests/data/stretch_case.npz (or another fuzzed plant stored so, ``file``)."""
    from pathlib import Path

    d = np.load(Path(__file__).parent / "data" / file)
    contacts = tuple(Contact(str(name), d[f"c{i}_a"], d[f"c{i}_b"], float(d[f"c{i}_scalars"][0]),
                             float(d[f"c{i}_scalars"][1]), d[f"c{i}_pens"], d[f"c{i}_forces"],
                             float(d[f"c{i}_scalars"][2]), bool(d[f"c{i}_scalars"][3]))
                     for i, name in enumerate(d["names"]))
    plant = Plant(d["M"], d["C"], d["K"], d["Bk"], d["Bc"], contacts)
    times = d["times"]
    if "sin2" in d:                                # one input, H sin^2(pi (t - t0) / T) over (t0, t0 + T)
        start, T, H = d["sin2"]

        def signals(t):
            tau = np.asarray(t, float).ravel() - start
            inside, w = (tau > 0) & (tau < T), np.pi / T
            return (np.where(inside, H * np.sin(w * tau) ** 2, 0.0)[:, None],
                    np.where(inside, H * w * np.sin(2 * w * tau), 0.0)[:, None])
    else:                                          # each grid step's inputs an exact cubic
        cu, cud = d["cu"], d["cud"]
        t0, h = times[:-1], np.diff(times)

        def signals(t):
            t = np.asarray(t, float).ravel()
            k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, t0.size - 1)
            pw = ((t - t0[k]) / h[k])[:, None] ** np.arange(4)[None, :]
            return np.einsum("sj,sjm->sm", pw, cu[k]), np.einsum("sj,sjm->sm", pw, cud[k])
    tracked = (d["Tx"], d["Tu"], d["Tud"]) if "Tx" in d else None
    return plant, signals, times, d["x0"], tracked, d["pairs"] if "pairs" in d else None


@functools.lru_cache(maxsize=1)
def _stretch_case_python():
    """The fuzzed case by the Python integrator: each contact's largest force, the changes."""
    from isoride.analysis.events.plant import _gap

    plant, signals, times, x0, _, _ = _stretch_case()
    traj = integrate(plant, signals, times, x0=x0, energy=False)
    n = plant.n
    pen, pend = _gap(plant, traj.x[:, :n], traj.x[:, n:], traj.u, traj.ud)
    force = np.stack([np.where(traj.states[:, i] >= 0, np.maximum(c.spring(pen[:, i]) + c.damping * pend[:, i], 0), 0)
                      for i, c in enumerate(plant.contacts)], -1).max(0)
    return force, len(traj.events)


def _stretch_case_errors(stride):
    plant, signals, times, x0, tracked, pairs = _stretch_case()
    force, changes = _stretch_case_python()
    c = batch_peaks([plant], [signals], [times], [x0], [None], [tracked], pairs, threads=1, stride=stride)
    assert c.events[0] == changes
    assert c.stretched[0] > 0 or stride == 1             # the stretches are exercised
    hit = force > 0
    return float(np.max(np.abs(c.force_max[0][hit] - force[hit]) / force[hit]))


STRETCH_CASE_TOL = 2e-9   # of each force: 10x the 2e-10 stepping gives here (the plant is ill-conditioned:
                          # the Python integrator alone moves 7e-11 under a 1e-13 change of K)


def test_a_fuzzed_plant_stepped_sample_by_sample_agrees_with_python():
    """The fuzzed case stepped sample by sample (stride 1): every contact's largest force within
    STRETCH_CASE_TOL of Python's, the same number of changes."""
    assert _stretch_case_errors(1) < STRETCH_CASE_TOL


def test_a_fuzzed_plant_in_stretches_agrees_with_python():
    """The same in stretches (stride 16). A small input (a sine of 7e-3) beside
    a large one (a ramp to 4.5) once let a stretch carry the small one's cubic on while it drifted
    by 1e-12 of the large one's size: 2.1e-8 of this barely entered stop's force. (At stride 64
    the sine's cubic now carries over no 64 steps, so no stretch is taken there.)"""
    assert _stretch_case_errors(16) < STRETCH_CASE_TOL


def test_a_change_at_the_start_where_the_input_rate_jumps_reads_the_rate_after_it(c_integrator):
    """A wheel on its tyre meets a half-sine dip at t = 0: the road's rate jumps from 0 to H w
    there and the tyre lifts off at once. Both routes record that sample as its right limit, the
    state and the input rate after the change: the least u' is H w (the Python integrator read the
    signal's value at t = 0, 0, and so found the least u' a sample later)."""
    m, kt, ct, weight = 10.0, 1e5, 400.0, 50.0
    H, T = -0.01, 0.05
    w = np.pi / T
    tyre = Contact("tyre", [-1.0], [1.0], 1.0, -weight / kt, (0.0, 1.0), (0.0, kt), ct, baseline=True)
    plant = Plant([[m]], [[ct]], [[kt]], [[kt]], [[ct]], (tyre,))

    def signals(t):
        t = np.asarray(t, float)
        inside = (t > 0) & (t < T)
        return (np.where(inside, H * np.sin(w * t), 0.0)[:, None],
                np.where(inside, H * w * np.cos(w * t), 0.0)[:, None])

    t = np.linspace(0.0, 0.2, 401)
    tracked = (np.zeros((1, 2)), np.zeros((1, 1)), np.ones((1, 1)))          # y = u'
    traj = integrate(plant, signals, t, x0=np.zeros(2), energy=False)
    assert traj.events[0][0] == 0.0 and traj.t[0] == 0.0
    c = batch_peaks([plant], [signals], [t], [np.zeros(2)], [None], [tracked], np.zeros((0, 2), int), threads=2)
    assert c.events[0] == len(traj.events)
    # the fit's cubic over the first step gives the rate after 0 within its interpolation error, (w h)^4 / 192
    bound = (w * (t[1] - t[0])) ** 4 / 192 * abs(H * w)
    assert abs(traj.ud[:, 0].min() - H * w) <= bound and abs(c.ymin[0, 0] - H * w) <= bound
    assert abs(c.ymin[0, 0] - traj.ud[:, 0].min()) <= 1e-12 * abs(H * w)


def test_a_contact_that_flips_state_without_time_advancing_is_refused():
    """A fuzzed 2-DOF plant whose progressive snubber has segments 3e-8 wide, crossed at 5e7 per
    second: faster than the time tolerance, so on the machine that found it the state flipped
    between two segments at one instant, each pair undone at once, and the Python integrator
    never ended. It ends now: refused, naming the contact and the instant, where the rounding
    makes it flip (as it did there); integrated, where another CPU's rounding does not."""
    plant, signals, times, x0, _, _ = _stretch_case("stuck_case.npz")
    try:
        traj = integrate(plant, signals, times, x0=x0, energy=False)
    except InputError as exc:
        assert re.fullmatch(r"'snub1\+' changes state 256 times at t = 0\.28\d* s without time advancing \(.*",
                            str(exc)), str(exc)
    else:
        assert traj.t[-1] == times[-1] and len(traj.events) < 20_000


def test_a_large_input_costs_the_python_integrator_no_accuracy():
    """A fuzzed 4-DOF plant under one sin^2 input of 900 (its forcing column 2.5e11 beside a state
    matrix of 7e6): the Python integrator's exponential within a step lost A's accuracy to the
    column's size, and its largest force drifted 3.6e-8 from C's (C agreeing with DOP853 to
    1e-14); with the column scaled to A's size, 5e-12. Checked at 1e-9 of each force: the C
    kernel's own 1e-12, and 200 times what the two give here."""
    from isoride.analysis.events.plant import _gap

    plant, signals, times, x0, tracked, pairs = _stretch_case("scaled_case.npz")
    traj = integrate(plant, signals, times, x0=x0, energy=False)
    n = plant.n
    pen, pend = _gap(plant, traj.x[:, :n], traj.x[:, n:], traj.u, traj.ud)
    force = np.stack([np.where(traj.states[:, i] >= 0, np.maximum(c.spring(pen[:, i]) + c.damping * pend[:, i], 0), 0)
                      for i, c in enumerate(plant.contacts)], -1).max(0)
    c = batch_peaks([plant], [signals], [times], [x0], [None], [tracked], pairs, threads=2)
    assert c.events[0] == len(traj.events)
    hit = force > 1e-9 * force.max()
    assert np.max(np.abs(c.force_max[0][hit] - force[hit]) / force[hit]) < 1e-9
