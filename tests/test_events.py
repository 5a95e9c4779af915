"""Large loads in time (isoride.analysis.events): the nonlinear integration against the linear
time response below the clearances, a one-DOF oscillator between stops against its exact
piecewise-harmonic motion, the energy balance, snubbers, tyre lift-off, the config's tables,
the command line and the study quantity."""
import json
import math

import re

import numpy as np
import pytest

import isoride
from conftest import cli
from test_output_units import check_units, read_csv
from isoride.analysis.events import (Bump, Combined, Contact, Launch, Plant, Pothole, Reversal, RoadProfile,
                                    integrate)
from isoride.core.contacts import SPEED_RANGE, ContactSpec, contacts_of, parse_contacts
from isoride.core.errors import ConfigError, InputError
from isoride.core.profiles import read_profile_csv

SNUBBED = """
[model]
extends = "kaul2019"
name = "kaul2019 snubbed"

[snubbers]
front = { clearance = ["-4 mm", "4 mm"], stiffness = "2000 N/mm", damping = "500 N*s/m" }
rear = { clearance = { y = ["-3 mm", "5 mm"] }, force = [["0 mm", "0 N"], ["1 mm", "900 N"], ["3 mm", "6000 N"]] }

[bump_stops]
front = { compression = "80 mm", extension = "20 mm", stiffness = "200 N/mm" }
rear = { compression = "60 mm", stiffness = { compression = "300 N/mm" } }

[load_cases]
kerb = { kind = "bump", height = "50 mm", length = "0.4 m", speed = "10 m/s" }
pull = { kind = "launch", torque = "400 N*m", ramp = "0.2 s" }
kerb_pull = { combine = ["kerb", "pull"] }
"""
KERB = Bump(0.05, 0.4, 10.0)


@pytest.fixture(scope="module")
def model():
    return isoride.load("kaul2019")


@pytest.fixture(scope="module")
def snubbed_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("events") / "snubbed.toml"
    path.write_text(SNUBBED)
    return path


@pytest.fixture(scope="module")
def snubbed(snubbed_path):
    return isoride.load(snubbed_path)


@pytest.fixture(scope="module")
def kerb(snubbed):
    return snubbed.event("kerb")


# --- the checks: linear below the clearances, the exact one-DOF motion, the energy balance -------------

def event_below_the_clearances(model):
    """(event, time_response, sample times, road, its profile's points x, dt) over a 4 mm
    piecewise-linear road whose kinks (front, and rear p/V later) lie on the 1 ms grid, snubbers
    40 mm away (never reached)."""
    spec = parse_contacts({"isolators": [{"name": "front"}, {"name": "rear"}],
                           "snubbers": {"front": {"clearance": ["-40 mm", "40 mm"], "stiffness": "2000 N/mm"}}})
    x = np.arange(0.0, 2.01, 0.05)                       # 5 ms apart at 10 m/s; p/V = 0.14 s
    road = RoadProfile(x, 0.004 * np.sin(2 * np.pi * x / 0.8) * (x <= 1.6), 10.0, start=0.1)
    dt = 1e-3
    t = np.arange(0.0, 1.5 + dt / 2, dt)
    return model.event(road, dt=dt, duration=1.5, contacts=spec), model.time_response(t, road), t, road, x, dt


def test_below_the_clearances_the_event_is_the_linear_time_response(model):
    """A piecewise-linear road whose kinks (front, and rear p/V later) lie on the sample grid:
    time_response is exact for it, and so is the event's integration (matrix exponentials,
    the inputs interpolated exactly), so the two differ by rounding alone: about N eps times the
    exponentials' growth over N = 1500 steps, far below the 1e-9 of the peak asserted. No contact
    is reached: snubbers 40 mm away, the tyres loaded throughout."""
    r, lin, t, _, x, dt = event_below_the_clearances(model)
    assert r.events == () and r.t.size == t.size
    np.testing.assert_allclose(r.t, t, rtol=0, atol=1e-15)
    for got, want in ((r.displacement, lin.displacement), (r.velocity, lin.velocity)):
        assert np.all(np.abs(got - want) <= 1e-9 * np.abs(want).max(0))        # per DOF, of its peak
    # Accelerations where the road's slope is defined on both sides (off its kinks).
    kinks = np.concatenate([0.1 + x / 10, 0.1 + 0.14 + x / 10])
    smooth = np.abs(t[:, None] - kinks[None, :]).min(1) > dt / 2
    assert np.all(np.abs(r.acceleration[smooth] - lin.acceleration[smooth]) <= 1e-9 * np.abs(lin.acceleration).max(0))
    assert abs(r.energy["residual"]) <= 1e-8 * abs(r.energy["input"])


def _exact_oscillator(m, k, c, ks, cs, lower, upper, v0, t_end):
    """The motion of m x'' + c x' + k x = contact force from x = 0, x' = v0, with stops at
    ``lower`` < 0 < ``upper`` (stiffness ks, damping cs on the penetration, the force only
    pushing): closed-form damped harmonics per phase, each change of phase found by Brent's
    method on the closed form. Returns the phases [(t0, side, x0, v0)] and the change times."""
    from scipy.optimize import brentq

    def law(side):               # (k_eff, c_eff, constant force)
        return {0: (k, c, 0.0), 1: (k + ks, c + cs, ks * upper), -1: (k + ks, c + cs, ks * lower)}[side]

    def motion(side, x0, v0, s):
        ke, ce, f = law(side)
        w0 = math.sqrt(ke / m)
        a = ce / (2 * m)
        wd = math.sqrt(w0**2 - a**2)
        xe = f / ke
        y0 = x0 - xe
        e, cw, sw = np.exp(-a * s), np.cos(wd * s), np.sin(wd * s)
        return xe + e * (y0 * cw + (v0 + a * y0) / wd * sw), e * (v0 * cw - (a * v0 + w0**2 * y0) / wd * sw)

    def gaps(x, v):              # min(penetration, trial force) past each stop
        pen_up, pen_lo = x - upper, lower - x
        return (np.minimum(pen_up, ks * pen_up + cs * v), np.minimum(pen_lo, ks * pen_lo - cs * v))

    phases, changes, t, side, x0, vel = [], [], 0.0, 0, 0.0, v0
    while t < t_end:
        phases.append((t, side, x0, vel))
        grid = np.linspace(0.0, t_end - t, int((t_end - t) * 4000) + 2)
        xs, vs = motion(side, x0, vel, grid)
        up, lo = gaps(xs, vs)
        if side == 0:                        # the first sample past the start where a stop engages
            hit = [(np.flatnonzero(g[1:] > 0) + 1, s) for g, s in ((up, 1), (lo, -1))]
        else:                                # ... or where the contact lets go
            g = up if side == 1 else lo
            hit = [(np.flatnonzero(g[1:] <= 0) + 1, 0)]
        hit = [(int(h[0]), s) for h, s in hit if h.size]
        if not hit:
            break
        i, new = min(hit)
        g_of = (lambda s_, sd=side, nw=new: gaps(*motion(sd, x0, vel, s_))[0 if (nw or sd) == 1 else 1])
        sign = 1.0 if side == 0 else -1.0
        s = brentq(lambda s_: sign * g_of(s_), grid[i - 1], grid[i], xtol=1e-15, rtol=8.9e-16)
        x0, vel = (float(v) for v in motion(side, x0, vel, s))
        t, side = t + s, new
        changes.append(t)
    return phases, changes


def _oscillator_at(phases, m, k, c, ks, cs, lower, upper, t):
    """x at the times ``t`` from the phases of :func:`_exact_oscillator`."""
    starts = np.array([p[0] for p in phases])
    out = np.empty_like(t)
    for j, (t0, side, x0, v0) in enumerate(phases):
        sel = (t >= t0) & ((t < starts[j + 1]) if j + 1 < len(phases) else True)
        ke, ce, f = {0: (k, c, 0.0), 1: (k + ks, c + cs, ks * upper), -1: (k + ks, c + cs, ks * lower)}[side]
        w0, a = math.sqrt(ke / m), ce / (2 * m)
        wd, xe = math.sqrt(w0**2 - a**2), f / ke
        s = t[sel] - t0
        out[sel] = xe + np.exp(-a * s) * ((x0 - xe) * np.cos(wd * s) + (v0 + a * (x0 - xe)) / wd * np.sin(wd * s))
    return out


@pytest.mark.parametrize("lower,upper", [(-0.01, 0.01), (-0.005, 0.015)], ids=["symmetric", "asymmetric"])
def test_a_one_dof_oscillator_between_stops_is_piecewise_harmonic(lower, upper):
    """The same integrator on a one-DOF plant against the closed form: every contact and release
    (the release where the damped contact force falls to zero, before the penetration does) and
    the motion. Both are exact up to rounding and the location of each change (to 1e-15 s), so
    1e-8 (of the largest deflection; of the period for the times) is a wide margin."""
    m, k, c, ks, cs, v0 = 2.0, 800.0, 2.0, 2e4, 20.0, 0.6
    law = dict(pens=(0.0, 1.0), forces=(0.0, ks), damping=cs)
    stops = (Contact("upper", [1.0], [0.0], 1.0, upper, **law), Contact("lower", [1.0], [0.0], -1.0, lower, **law))
    plant = Plant([[m]], [[c]], [[k]], np.zeros((1, 1)), np.zeros((1, 1)), stops)
    t = np.arange(0.0, 1.5 + 5e-4, 1e-3)
    zero = lambda tt: (np.zeros((np.size(tt), 1)), np.zeros((np.size(tt), 1)))  # noqa: E731
    traj = integrate(plant, zero, t, x0=[0.0, v0])
    phases, changes = _exact_oscillator(m, k, c, ks, cs, lower, upper, v0, t[-1])
    period = 2 * np.pi / math.sqrt(k / m)
    assert len(changes) >= 8 and len(traj.events) == len(changes)
    np.testing.assert_allclose([e[0] for e in traj.events], changes, rtol=0, atol=1e-8 * period)
    assert [e[3] >= 0 for e in traj.events] == [p[1] != 0 for p in phases[1:]]
    want = _oscillator_at(phases, m, k, c, ks, cs, lower, upper, traj.t)
    np.testing.assert_allclose(traj.x[:, 0], want, rtol=0, atol=1e-8 * np.abs(want).max())
    released_inside = [e for e in traj.events if e[3] < 0 and e[4] > 0]
    assert released_inside, "the damped contact force reaches zero before the penetration does"


def test_a_contact_shorter_than_a_step_is_found():
    """A stop 0.1 mm inside the free amplitude is touched for 7.8 ms: with steps of 10 and 15 ms
    both samples around it lie clear, and the penetration's Hermite over the step finds it; the
    contact and release times are those of 0.1 ms steps (each located to about 1e-15 s). A step
    longer than a quarter of the stop's own period (63 ms) is refused."""
    m, k, ks = 2.0, 800.0, 2e4
    stop = Contact("upper", [1.0], [0.0], 1.0, 0.6 / math.sqrt(k / m) - 1e-4, (0.0, 1.0), (0.0, ks))
    plant = Plant([[m]], [[0.0]], [[k]], np.zeros((1, 1)), np.zeros((1, 1)), (stop,))
    zero = lambda tt: (np.zeros((np.size(tt), 1)), np.zeros((np.size(tt), 1)))  # noqa: E731
    fine = integrate(plant, zero, np.arange(0.0, 0.5, 1e-4), x0=[0.0, 0.6])
    assert len(fine.events) == 4 and fine.events[1][0] - fine.events[0][0] < 0.008
    for dt in (1e-2, 1.5e-2):
        coarse = integrate(plant, zero, np.arange(0.0, 0.5, dt), x0=[0.0, 0.6])
        np.testing.assert_allclose([e[0] for e in coarse.events], [e[0] for e in fine.events], rtol=0, atol=1e-12)
    with pytest.raises(InputError, match="longer than a quarter of the period of upper's own mode"):
        integrate(plant, zero, np.arange(0.0, 0.5, 2.3e-2), x0=[0.0, 0.6])


def test_a_stiff_stop_is_released_at_any_step_it_allows():
    """1 kg on 100 N/m hits a stop 1 mm out of 1e8 N/m at 0.2 m/s: in contact it rings at
    1592 Hz, so the contact lasts half that period, pi / sqrt(k_s / m), and ends with the speed
    reversed. Every step up to a quarter of the period finds that release (a longer one is
    refused: it could hold the whole contact and miss it). Reference: the two harmonic arcs."""
    m, k, ks, gap, v0 = 1.0, 100.0, 1e8, 1e-3, 0.2
    stop = Contact("stop", [1.0], [0.0], 1.0, gap, (0.0, 1.0), (0.0, ks))
    plant = Plant([[m]], [[0.0]], [[k]], np.zeros((1, 1)), np.zeros((1, 1)), (stop,))
    zero = lambda tt: (np.zeros((np.size(tt), 1)), np.zeros((np.size(tt), 1)))  # noqa: E731
    w0 = math.sqrt(k / m)
    t_on = math.asin(gap * w0 / v0) / w0                       # x = v0 / w0 sin(w0 t) reaches the gap
    v_on = v0 * math.cos(w0 * t_on)
    w1, x_eq = math.sqrt((k + ks) / m), ks * gap / (k + ks)    # in contact: about x_eq, at w1
    t_off = t_on + 2 * math.atan2(v_on / w1, gap - x_eq) / w1   # back at the gap, x - x_eq = R cos(w1 t - phi)
    assert plant.fastest_contact[1] == "stop"
    assert plant.fastest_contact[0] == pytest.approx(w1 / 2 / math.pi, rel=1e-12)      # one mass: its contact mode
    limit = 0.25 / plant.fastest_contact[0]
    for dt in np.linspace(1e-5, limit, 12):
        traj = integrate(plant, zero, np.arange(0.0, 0.012, dt), x0=[0.0, v0], energy=False)
        times = [e[0] for e in traj.events]
        assert len(times) == 2 and [e[3] for e in traj.events] == [0, -1], (dt, traj.events)
        np.testing.assert_allclose(times, [t_on, t_off], rtol=0, atol=1e-12)
    with pytest.raises(InputError, match="longer than a quarter of the period of stop's own mode"):
        integrate(plant, zero, np.arange(0.0, 0.012, 1.01 * limit), x0=[0.0, v0])


@pytest.mark.parametrize("ground", [None, 100.0], ids=["on ground", "on a second mass"])
def test_a_soft_stop_grazed_by_a_stiff_oscillator_is_found_at_any_step_it_allows(ground):
    """1 kg on 1e4 N/m swinging 10 mm grazes a soft stop (100 N/m) 9 mm out for about 9 ms each
    half period; the 1e4 N/m holds it to the ground, or to a 100 kg mass on 100 N/m (whose static
    stiffness at the stop is then only about 99 N/m). The stop alone would ring at 1.6 Hz; the
    contact's own mode, the Rayleigh quotient at the shape an impulse at it starts (here the 1 kg
    mass alone), is sqrt((1e4 + 100) / 1) rad/s either way, so steps up to a quarter of its period
    find every contact and release that 0.1 ms steps find, and longer ones are refused."""
    m, k, ks = 1.0, 1e4, 100.0
    if ground is None:
        M, K, a, x0 = [[m]], [[k]], [1.0], [0.0, 1.0]
    else:
        M, K, a, x0 = np.diag([m, 100.0]), [[k, -k], [-k, k + ground]], [1.0, 0.0], [0.0, 0.0, 1.0, 0.0]
    n = len(a)
    stop = Contact("stop", a, [0.0], 1.0, 0.009, (0.0, 1.0), (0.0, ks))
    plant = Plant(M, np.zeros((n, n)), K, np.zeros((n, 1)), np.zeros((n, 1)), (stop,))
    zero = lambda tt: (np.zeros((np.size(tt), 1)), np.zeros((np.size(tt), 1)))  # noqa: E731
    assert plant.fastest_contact[0] == pytest.approx(math.sqrt((k + ks) / m) / 2 / math.pi, rel=1e-12)
    limit = 0.25 / plant.fastest_contact[0]
    fine = integrate(plant, zero, np.arange(0.0, 0.6, 1e-4), x0=x0, energy=False)
    assert len(fine.events) >= 18
    for dt in (5e-3, 1e-2, limit):
        coarse = integrate(plant, zero, np.arange(0.0, 0.6, dt), x0=x0, energy=False)
        assert len(coarse.events) == len(fine.events), dt
        np.testing.assert_allclose([e[0] for e in coarse.events], [e[0] for e in fine.events], rtol=0, atol=1e-12)
    with pytest.raises(InputError, match="longer than a quarter of the period of stop's own mode"):
        integrate(plant, zero, np.arange(0.0, 0.6, 0.03), x0=x0)


def test_the_default_step_resolves_every_contact_states_highest_mode(model):
    """The default sample step is a tenth of the period of a bound on the highest mode of any
    contact state (Weyl: each contact in adds k a M^-1 a^T to the top eigenvalue of M^-1 K, the
    two sides of one deflection never at once). Checked against the eigenvalues of every state
    of kaul2019's snubbers on one side, its bump stops in, and with its snubbers made stiff (also
    with a second pair of stops on one deflection: both stops of a side may be in at once)."""
    import dataclasses
    import itertools

    from isoride.analysis.events import prepare

    def states_top_hz(plant):
        """The highest undamped frequency over the states: per deflection none in, or every stop of
        one side in (more stiffness only raises it, so these are the worst)."""
        tops = []
        sides = {}
        for c, con in enumerate(plant.contacts):
            if not con.baseline:
                sides.setdefault(tuple(np.round(con.a, 12)), {}).setdefault(con.sign, []).append(c)
        for pick in itertools.product(*[[[]] + list(by_sign.values()) for by_sign in sides.values()]):
            K = plant.K.copy()
            for c in itertools.chain(*pick):
                con = plant.contacts[c]
                K += np.max(np.diff(con.forces) / np.diff(con.pens)) * np.outer(con.a, con.a)
            tops.append(np.sqrt(np.linalg.eigvals(np.linalg.solve(plant.M, K)).real.max()) / (2 * np.pi))
        return max(tops)

    from isoride.core.contacts import contacts_of

    spec = prepare._snubbed(model, contacts_of(model.config))
    front_y = [sn for sn in spec.snubbers if sn.isolator == "front" and sn.axis == "y"][0]
    doubled = dataclasses.replace(spec, snubbers=spec.snubbers + (dataclasses.replace(
        front_y, lower=2 * front_y.lower, upper=2 * front_y.upper),))     # two stops on each side of one deflection
    for scale, contacts in ((1.0, spec), (1e4, spec), (1e4, doubled)):
        stiff = dataclasses_replace_snubbers(contacts, scale)
        setup = prepare._setup(model, model.parameter_vector(), stiff)
        true_top = states_top_hz(setup.plant)
        rows = len({tuple(np.round(c.a, 12)) for c in setup.plant.contacts if not c.baseline})
        assert true_top <= setup.top_hz * (1 + 1e-12), (scale, true_top, setup.top_hz)
        # and not far above it: bound^2 = top^2 + the sides' sum <= (1 + rows) true_top^2, for each own
        # k a M^-1 a^T is at most true_top^2 (the Rayleigh quotient at M^-1 a^T)
        assert setup.top_hz <= math.sqrt(1 + rows) * true_top, (scale, true_top, setup.top_hz)
    assert setup.top_hz > 5 * prepare._highest_hz(setup.plant)         # the stiff snubbers set it


def dataclasses_replace_snubbers(spec, scale):
    """``spec`` with each snubber's rate (or force table) ``scale`` times."""
    import dataclasses

    def law(lw):
        if lw.force:
            return dataclasses.replace(lw, force=tuple((p, f * scale) for p, f in lw.force))
        return dataclasses.replace(lw, stiffness=lw.stiffness * scale)

    return dataclasses.replace(spec, snubbers=tuple(dataclasses.replace(s, law=law(s.law)) for s in spec.snubbers))


def test_the_energy_balance_closes_with_contact_damping(kerb):
    """Input work (and the work of the tyre forces removed in the air) = kinetic + potential +
    dissipated, contact damping and the spring energy of clipped releases included. Each term is
    a Gauss-Legendre quadrature (6 points per step) of the exact solution: its error, and
    rounding, are orders below the 1e-8 of the work asserted."""
    e = kerb.energy
    work = abs(e["input"]) + abs(e["lift_off"])
    assert any(ev.element.startswith("snubber") for ev in kerb.events)
    assert e["dissipated"] > 0 and work > 1.0
    assert abs(e["input"] + e["lift_off"] - e["kinetic"] - e["potential"] - e["dissipated"]) <= 1e-8 * work
    assert abs(e["residual"]) <= 1e-8 * work


def test_the_energy_terms_are_the_closed_forms_on_the_oscillator_between_stops():
    """The energy terms against an independent reference: the damped oscillator between damped
    stops of the piecewise-harmonic check, whose motion is known in closed form per phase. The
    dissipation is SciPy's adaptive quadrature of c v^2 (and cs v^2 in contact) over each phase of
    the closed form, plus the stop's spring energy ks pen^2 / 2 at each release where the damped
    force reached zero first; the kinetic and potential changes from the closed form's end. Both
    sides are exact to rounding and quadrature (quad to 1e-13 of each phase's integral), so 1e-9
    of the initial energy is a wide margin (about 1e-14 is seen); and the balance needs the
    released spring energy: about 2 % of the energy here, so leaving it out fails."""
    from scipy.integrate import quad

    m, k, c, ks, cs, v0 = 2.0, 800.0, 2.0, 2e4, 20.0, 0.6
    lower, upper = -0.005, 0.015
    law = dict(pens=(0.0, 1.0), forces=(0.0, ks), damping=cs)
    stops = (Contact("upper", [1.0], [0.0], 1.0, upper, **law), Contact("lower", [1.0], [0.0], -1.0, lower, **law))
    plant = Plant([[m]], [[c]], [[k]], np.zeros((1, 1)), np.zeros((1, 1)), stops)
    t = np.arange(0.0, 1.5 + 5e-4, 1e-3)
    zero = lambda tt: (np.zeros((np.size(tt), 1)), np.zeros((np.size(tt), 1)))  # noqa: E731
    e = integrate(plant, zero, t, x0=[0.0, v0]).energy
    phases, _ = _exact_oscillator(m, k, c, ks, cs, lower, upper, v0, t[-1])
    ends = [p[0] for p in phases[1:]] + [float(t[-1])]

    def velocity(tt, j):                                     # the closed form's x' in phase j, by its x
        h = 1e-6 * (ends[j] - phases[j][0])
        return (_oscillator_at(phases[j:j + 1], m, k, c, ks, cs, lower, upper, np.array([tt + h]))[0]
                - _oscillator_at(phases[j:j + 1], m, k, c, ks, cs, lower, upper, np.array([tt - h]))[0]) / (2 * h)

    def v_of(tt, j):                                         # exact x' from the phase's damped harmonic
        t0, side, x0, vv0 = phases[j]
        ke, ce = (k, c) if side == 0 else (k + ks, c + cs)
        f = 0.0 if side == 0 else ks * (upper if side == 1 else lower)
        w0, a = math.sqrt(ke / m), ce / (2 * m)
        wd, y0, sx = math.sqrt(w0**2 - a**2), x0 - f / ke, tt - t0
        return math.exp(-a * sx) * (vv0 * math.cos(wd * sx) - (a * vv0 + w0**2 * y0) / wd * math.sin(wd * sx))

    dissipated = released = 0.0
    for j, (t0, side, x0, _) in enumerate(phases):
        ce = c if side == 0 else c + cs
        value, err = quad(lambda tt: ce * v_of(tt, j) ** 2, t0, ends[j], epsabs=0.0, epsrel=1e-13, limit=200)
        dissipated += value
        if side != 0 and j + 1 < len(phases):              # the release: the spring's energy at its pen
            x_rel = phases[j + 1][2]
            pen = x_rel - upper if side == 1 else lower - x_rel
            released += 0.5 * ks * max(pen, 0.0) ** 2
    assert abs(v_of(phases[1][0] - 1e-9, 0) - velocity(phases[1][0] - 1e-9, 0)) < 1e-6      # v_of is x'
    x_end = float(_oscillator_at(phases, m, k, c, ks, cs, lower, upper, np.array([t[-1]]))[0])
    v_end = v_of(float(t[-1]), len(phases) - 1)
    e0 = 0.5 * m * v0**2
    scale = 1e-9 * e0
    assert released > 1e-3 * e0                              # the clipped releases matter here
    assert e["input"] == 0.0 and e["lift_off"] == 0.0
    assert e["kinetic"] == pytest.approx(0.5 * m * v_end**2 - e0, abs=scale)
    assert e["potential"] == pytest.approx(0.5 * k * x_end**2, abs=scale)       # out of contact at the end
    assert e["dissipated"] == pytest.approx(dissipated + released, abs=scale)
    assert phases[-1][1] == 0


# --- snubbers, tyres, the config's tables -----------------------------------------------------------

def test_a_bump_closes_a_snubber_and_its_force_acts_only_in_contact(kerb):
    env = {e.name: e for e in kerb.envelope}
    front = env["front"]
    assert front.clearance == ((-0.004, 0.004), (-0.004, 0.004))
    assert env["rear"].clearance == (None, (-0.003, 0.005))
    assert front.maximum[1] >= 0.004                          # the envelope reaches the clearance
    d, f = kerb.output("iso1_dy"), kerb.output("iso1_snubber_y")
    assert np.all(f >= 0) and f.max() > 0                     # the positive side's only; it only pushes
    assert np.all(d[f > 0] >= 0.004 - 1e-12)                  # force only in contact
    assert np.all(f[d < 0.004 - 1e-12] == 0)
    assert kerb.peak_forces["snubbers"]["front y+"] == pytest.approx(f.max())
    whats = [(ev.element, ev.what) for ev in kerb.events if ev.element == "snubber front y+"]
    assert whats[0] == ("snubber front y+", "contact") and ("snubber front y+", "release") in whats
    # The frame carries the isolators and the snubbers.
    total = kerb.output("frame_total_fy") - kerb.output("frame_fy")
    snub = sum(kerb.output(f"iso{i}_snubber_y") for i in (1, 2))        # both isolators at 0 deg
    np.testing.assert_allclose(total, snub, rtol=0, atol=1e-9 * np.abs(snub).max())


def test_a_tyre_never_pulls(model):
    """A 50 mm pothole at 10 m/s: both wheels leave the road; the tyre's load never falls below
    zero, as the linear model's would."""
    pothole = Pothole(0.05, 0.4, 10.0)
    r = model.event(pothole, duration=0.7)
    for wheel in ("front", "rear"):
        load = r.output(f"tyre_{wheel}_load")
        assert load.min() == 0.0 and r.peak_forces["tyres"][wheel]["airborne"] > 0.005
        np.testing.assert_allclose(r.output(f"tyre_{wheel}"), load - load[0], rtol=0, atol=1e-9 * load.max())
    whats = [ev.what for ev in r.events if ev.element == "tyre front"]
    assert whats[:2] == ["lift-off", "landing"]
    linear = model.event(pothole, duration=0.7, contacts=ContactSpec(tyre_lift_off=False))
    assert linear.events == () and linear.output("tyre_front_load").min() < -1000.0


def test_config_cases_by_name_and_combined(snubbed, kerb):
    again = snubbed.event(KERB)
    np.testing.assert_array_equal(again.values, kerb.values)
    both = snubbed.event("kerb_pull", duration=0.8)
    assert both.case == Combined((KERB, Launch(400.0, 0.2))).describe()
    assert both.inputs[:, both.input_names.index("engine_m")].max() == pytest.approx(400.0)
    from isoride.core.contacts import load_cases_of

    named = ", ".join(load_cases_of(snubbed.config))           # its own and those kaul2019's it inherits
    assert {"kerb", "pull", "kerb_pull"} <= set(load_cases_of(snubbed.config))
    with pytest.raises(InputError, match=re.escape(f"no load case 'curb' in the config's [load_cases] (named there: {named})")):
        snubbed.event("curb")


@pytest.mark.parametrize("table,key,message", [
    ('[snubbers]\nmiddle = { clearance = ["-4 mm", "4 mm"], stiffness = "2 N/mm" }', "snubbers.middle",
     "no isolator named 'middle' (the config's isolators: front, rear)"),
    ('[snubbers]\nfront = { clearance = ["4 mm", "4 mm"], stiffness = "2 N/mm" }', r"snubbers.front.clearance\[0\]",
     "the negative clearance must be 0 or below"),
    ('[snubbers]\nfront = { clearance = ["-4 mm", "4 mm"] }', "snubbers.front", "give one of stiffness"),
    ('[snubbers]\nfront = { clearance = ["-4 mm", "4 kg"], stiffness = "2 N/mm" }', r"snubbers.front.clearance\[1\]",
     "cannot read '4 kg' as a clearance"),
    ('[snubbers]\nfront = { clearance = ["-4 mm", "4 mm"], force = [["0 mm", "0 N"], ["1 mm", "9 N"], '
     '["1 mm", "90 N"]] }', r"snubbers.front.force\[2\]\[0\]", "penetrations must increase"),
    ('[bump_stops]\nfront = { stiffness = "200 N/mm" }', "bump_stops.front", "give the travel to the stop"),
    ('[bump_stops]\nmiddle = { compression = "80 mm", stiffness = "200 N/mm" }', "bump_stops.middle", "unknown key"),
    ('[contacts]\ntyre_lift_off = "yes"', "contacts.tyre_lift_off", "expected true or false"),
    ('[load_cases]\nkerb = { kind = "bump", height = "50 mm", length = "0.4 m" }', "load_cases.kerb.speed", "missing"),
    ('[load_cases]\nkerb = { kind = "bump", height = "50 mm", length = "0.4 m", speed = "300 m/s" }',
     "load_cases.kerb.speed", "must lie between 0.1 and 200 m/s"),
    ('[load_cases]\nkerb = { kind = "hump" }', "load_cases.kerb.kind", "must be one of bump, pothole"),
    ('[load_cases]\nboth = { combine = ["curb", "pull"] }', r"load_cases.both.combine\[0\]", "no load case 'curb'"),
    ('[load_cases]\nbump = { kind = "bump", height = "5 mm", length = "1 m", speed = "5 m/s" }', "load_cases.bump",
     "not a kind"),
])
def test_a_bad_contact_or_load_case_table_names_the_file_and_key(tmp_path, table, key, message):
    path = tmp_path / "bad.toml"
    path.write_text(f'[model]\nextends = "kaul2019"\nname = "bad"\n{table}\n')
    with pytest.raises(ConfigError) as info:
        isoride.load(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and "\n" not in text
    assert info.value.key is not None
    import re

    assert re.fullmatch(key, info.value.key), info.value.key
    assert message in info.value.problem, info.value.problem


def test_load_cases_check_their_fields():
    with pytest.raises(InputError, match="bump height: must lie above 0"):
        Bump(-0.05, 0.4, 10.0)
    with pytest.raises(InputError, match="launch torque: must not be 0"):
        Launch(0.0, 0.2)
    with pytest.raises(InputError, match="distances must increase"):
        RoadProfile([0.0, 1.0, 1.0], [0.0, 0.01, 0.0], 10.0)
    assert SPEED_RANGE == (isoride.kernels.system.MIN_SPEED, isoride.kernels.system.MAX_SPEED)


# --- the command line and the study quantity ------------------------------------------------------

def test_the_command_line_reports_the_envelope_with_units(capsys, tmp_path, snubbed_path):
    rc, out, err = cli(capsys, "event", str(snubbed_path), "--case", "bump", "--height", "50 mm", "--length",
                       "0.4 m", "--speed", "10 m/s", "--duration", "0.5 s")
    assert rc == 0 and err == "", err
    assert "mount deflection from the ride position (mm)" in out and "[-4, 4]" in out
    assert "snubber front y+: peak" in out and "tyre front: load 0 N" in out
    csv_path = tmp_path / "kerb.csv"
    rc, out, err = cli(capsys, "event", str(snubbed_path), "--case", "kerb", "--duration", "0.3", "--json",
                       "--csv", str(csv_path))
    assert rc == 0 and err == "", err
    doc = json.loads(out)
    check_units(doc)
    assert doc["units"]["outputs"]["iso1_dy"] == "m" and doc["units"]["outputs"]["frame_total_m"] == "N*m"
    assert doc["envelope"][0]["clearance"] == [[-0.004, 0.004], [-0.004, 0.004]]
    table = read_csv(csv_path)
    assert list(table)[:2] == ["t", "road_front"] and table["iso1_snubber_y"][0] == "N"
    assert table["t"][1].size == len(doc["t"]) and table["iso1_dy"][0] == "m"


@pytest.mark.parametrize("argv,message", [
    (["--case", "bump", "--height", "50 mm", "--length", "0.4 m"], "a bump needs --speed"),
    (["--case", "bump", "--height", "50 mm", "--length", "0.4 m", "--speed", "10", "--torque", "5"],
     "--torque has no effect on --case bump"),
    (["--case", "bump", "--height", "50 kg", "--length", "0.4 m", "--speed", "10"], "cannot read '50 kg'"),
    (["--case", "hump"], "unknown load case 'hump'"),
    (["--case", "launch", "--torque", "400", "--ramp", "0.2", "--duration", "-1"], "must be a positive time"),
    (["--case", "profile", "--profile", "/nonexistent/road.csv", "--speed", "10"], "cannot read the road profile"),
    (["--case", "bump", "--height", "50 mm", "--length", "5 m", "--speed", "10", "--duration", "0.3"],
     "the road is longer than the duration 0.3 s"),
    (["--case", "kerb", "--dt", "5e-7"], "dt must be between 1e-06 and 1 s"),
    (["--case", "kerb", "--dt", "0.01"], "longer than a quarter of the period of snubber"),
    (["--case", "reversal", "--drive", "300", "--overrun", "-150", "--time", "0.1", "--duration", "0.02"],
     "ends before the load case begins"),
])
def test_a_bad_event_request_is_one_line(capsys, argv, message):
    rc, out, err = cli(capsys, "event", "kaul2019", *argv)
    assert rc == 2 and out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert message in err, err


def test_excursion_is_the_largest_mount_deflection_over_the_cases(snubbed_path, snubbed, kerb, tmp_path):
    from isoride.studies.study import load_study

    study = tmp_path / "study.toml"
    study.write_text('[study]\nname = "snubbed"\n[variables]\niso1_ky = ["0.5x", "2x"]\n'
                     '[[objectives]]\nquantity = "excursion"\ncases = ["kerb"]\nmount = "front"\naxis = "y"\n'
                     '[[constraints]]\nquantity = "excursion"\ncases = ["kerb", "pull"]\nmax = "6 mm"\n')
    s = load_study(study, snubbed)
    assert not s.smooth                                      # no exact gradient: no polish
    q = s.objectives[0].quantity
    front = next(e for e in kerb.envelope if e.name == "front")
    p = snubbed.parameter_vector()
    value = q.values(snubbed, p[None])
    assert value[0] == pytest.approx(max(abs(front.minimum[1]), front.maximum[1]), rel=1e-9)   # C or Python route
    bad = tmp_path / "bad.toml"
    bad.write_text('[study]\nname = "x"\n[variables]\niso1_ky = ["0.5x", "2x"]\n'
                   '[[objectives]]\nquantity = "excursion"\ncases = ["curb"]\n')
    with pytest.raises(ConfigError, match=r"objectives\[0\]\.cases\[0\]: no load case 'curb'"):
        load_study(bad, snubbed)


def test_an_excursion_sampled_coarser_is_the_event_at_that_sample_interval(snubbed, tmp_path):
    """``sample = "1 ms"``: the quantity is the event's envelope at dt = 1 ms (either route: the C
    integrator's 1e-9 bound), not the default grid's; bad intervals are refused naming the key."""
    from isoride.studies.study import load_study

    head = '[study]\nname = "x"\n[variables]\niso1_ky = ["0.5x", "2x"]\n[[objectives]]\nquantity = "excursion"\n'
    study = tmp_path / "study.toml"
    study.write_text(head + 'cases = ["kerb"]\nmount = "front"\naxis = "y"\nsample = "1 ms"\n')
    q = load_study(study, snubbed).objectives[0].quantity
    assert q.label.endswith("sampled at most every 1 ms")
    p = snubbed.parameter_vector()
    front = next(e for e in snubbed.event("kerb", dt=1e-3).envelope if e.name == "front")
    fine = next(e for e in snubbed.event("kerb").envelope if e.name == "front")
    value = q.values(snubbed, p[None])[0]
    assert value == pytest.approx(max(abs(front.minimum[1]), front.maximum[1]), rel=1e-9)
    assert value != pytest.approx(max(abs(fine.minimum[1]), fine.maximum[1]), rel=1e-9)     # another grid
    wrong = 'expected "auto" or a sample interval from 1 us to 10 ms such as "1 ms", got '
    for bad, message in (('"1 kg"', "'1 kg' (cannot read '1 kg' as a value in s)"), ('"50 ms"', "'50 ms'"),
                         ("-1", "-1"), ('"AUTO"', "'AUTO' (cannot read 'AUTO' as a value in s)"), ("true", "True"),
                         ('["1 ms"]', "['1 ms']")):
        study.write_text(head + f'cases = ["kerb"]\nsample = {bad}\n')
        with pytest.raises(ConfigError) as refused:
            load_study(study, snubbed)
        assert str(refused.value).endswith("objectives[0].sample: " + wrong + message), str(refused.value)


def test_the_result_plots_each_mount_against_its_clearances(kerb):
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    fig = kerb.plot()
    axes = fig.axes
    assert len(axes) == 2 and axes[0].get_ylabel() == "deflection [mm]"
    assert [ln.get_label() for ln in axes[0].get_lines()][:1] == ["iso1_dx [mm]"]
    dashed = sorted({round(ln.get_ydata()[0], 9) for ln in axes[1].get_lines() if ln.get_linestyle() == "--"})
    assert dashed == [-3.0, 5.0]                                  # the rear mount's y clearance, mm
    fig, ax = plt.subplots()
    assert kerb.plot(ax=ax, outputs=["tyre_front_load", "tyre_rear_load"]) is fig
    assert [ln.get_label() for ln in ax.get_lines()] == ["tyre_front_load [N]", "tyre_rear_load [N]"]
    with pytest.raises(InputError, match="unknown output 'tyre'"):
        kerb.plot(outputs=["tyre"])
    plt.close("all")


def test_a_run_down_starts_in_the_engines_periodic_steady_state(model):
    """Held at idle before it runs down, the engine's response repeats each crank revolution
    (orders 1 and 2): the start is the linear steady state. The cubic interpolation of the
    shaking force over each step errs by about (2 w h)^4 / 192 = 2e-8 of it at h = T/300."""
    from isoride.analysis.events import RunDown

    period = 60.0 / model.engine.idle_rpm
    r = model.event(RunDown(1.0, start=0.2), dt=period / 300, duration=0.25)
    k = int(np.argmin(np.abs(r.t - period)))
    assert abs(r.t[k] - period) < 1e-12
    np.testing.assert_allclose(r.displacement[k], r.displacement[0], rtol=0,
                               atol=1e-6 * np.abs(r.displacement[:k]).max())
    assert r.inputs[:, r.input_names.index("engine_fy")].std() > 1.0


def test_an_engine_speed_case_gives_the_speed_and_when_each_mount_peaks(tmp_path, capsys, model):
    """A run-down's engine speed against time, in the result, its CSV and its JSON, is the case's
    own law (idle until the start, then linear to rest over its time); each mount's largest
    deflection comes at the sample where |(dx, dy)| of its outputs is largest, and the text says
    when and at what engine speed. A road case has no speed column; two engine-speed cases
    cannot be combined (the engine turns at one speed)."""
    from isoride.analysis.events import Reversal, RunDown, RunUp

    idle, start, time = model.engine.idle_rpm, 0.05, 0.2
    r = model.event(RunDown(time, start=start), duration=0.3)
    expected = np.where(r.t < start, idle, idle * (1 - np.clip(r.t - start, 0, time) / time))
    np.testing.assert_allclose(r.engine_rpm, expected, rtol=1e-12, atol=1e-9)
    assert r.engine_rpm[-1] == 0.0 and r.engine_rpm[0] == idle
    for e in r.envelope:
        size = np.hypot(r.output(f"iso{e.index}_dx"), r.output(f"iso{e.index}_dy"))
        assert e.at == r.t[int(np.argmax(size >= (1 - 1e-9) * size.max()))] and e.largest == size.max()
    rc, out, err = cli(capsys, "event", "kaul2019", "--case", "rundown", "--time", "0.2 s", "--csv",
                       str(tmp_path / "rd.csv"))
    assert rc == 0, err
    front = next(line for line in out.splitlines() if line.strip().startswith("front"))
    assert re.search(r"largest [\d.]+ mm at [\d.]+ s \(\d+ rpm\)", front), front
    cols = read_csv(tmp_path / "rd.csv")
    assert cols["engine_speed"][0] == "rpm" and cols["engine_speed"][1][0] == idle
    up = model.event(RunUp(0.2, rpm=3000.0, start=0.05), duration=0.3)
    np.testing.assert_allclose(up.engine_rpm, 3000.0 * np.clip(up.t - 0.05, 0, 0.2) / 0.2, rtol=1e-12, atol=1e-9)
    d = up.to_dict()
    assert d["units"]["engine_speed"] == "rpm" and d["envelope"][0]["at"] == up.envelope[0].at
    assert up.notes() == []                                       # 3000 rpm: below the redline
    past = model.event(RunUp(0.2, rpm=model.engine.redline_rpm + 500, start=0.05), duration=0.3)
    assert past.notes() == [f"the engine reaches {model.engine.redline_rpm + 500:.0f} rpm, past the config's redline "
                            f"({model.engine.redline_rpm:g} rpm): its shaking orders are extrapolated there"]
    kerb = model.event("kerb")
    assert kerb.engine_rpm is None and not any("engine_speed" in h for h in kerb.csv_rows()[0])
    held = model.event(Reversal(400.0, -50.0, 0.05))               # the drive's static deflection is the largest:
    assert [e.at for e in held.envelope] == [0.0, 0.0]              # at the start, not at a sample of rounding
    with pytest.raises(InputError, match="a run-down that ends at 0.3 s and a run-up that starts at 0.1 s turn the "
                                         "engine at once"):
        Combined((RunDown(0.2), RunUp(0.2)))
    with pytest.raises(InputError, match=r"holds 2 engine-speed cases \(runup, runup\) that turn the engine at once"):
        Combined((RunUp(0.2), RunUp(0.2, start=0.5)))
    both = model.event(Combined((RunDown(0.1, start=0.05), RunUp(0.1, rpm=2000.0, start=0.2))), duration=0.4)
    down = np.where(both.t < 0.05, idle, idle * (1 - np.clip(both.t - 0.05, 0, 0.1) / 0.1))
    up = 2000.0 * np.clip(both.t - 0.2, 0, 0.1) / 0.1                 # key-off, then a restart: one speed at a time
    np.testing.assert_allclose(both.engine_rpm, np.maximum(down, up), rtol=1e-12, atol=1e-9)


def test_a_profile_from_a_csv_file_with_units(tmp_path, capsys, model):
    csv_path = tmp_path / "road.csv"
    csv_path.write_text("x (m),z (mm)\n0,0\n0.5,20\n1.0,0\n")
    cfg = tmp_path / "road.toml"
    cfg.write_text('[model]\nextends = "kaul2019"\nname = "road"\n'
                   '[load_cases]\nramp = { kind = "profile", file = "road.csv", speed = "5 m/s" }\n')
    r = isoride.load(cfg).event("ramp", duration=0.6)
    front = r.inputs[:, r.input_names.index("road_front")]
    t = r.t
    want = np.interp(5.0 * (t - 0.1), [0.0, 0.5, 1.0], [0.0, 0.02, 0.0])
    np.testing.assert_allclose(front, want, rtol=0, atol=1e-15)
    rc, out, err = cli(capsys, "event", "kaul2019", "--case", "profile", "--profile", str(csv_path), "--speed", "5",
                       "--csv", str(csv_path))
    assert rc == 2 and "refusing to write --csv" in err and err.count("\n") == 1, err
    assert csv_path.read_text().startswith("x (m)")
    holed = tmp_path / "holed.csv"
    holed.write_text("x (m),z (mm)\n0,0\n\n1,nan\n")
    rc, out, err = cli(capsys, "event", "kaul2019", "--case", "profile", "--profile", str(holed), "--speed", "5")
    assert rc == 2 and err.count("\n") == 1 and \
        f"{holed}, line 4: the road profile's distances and heights must be finite, got 1, nan" in err, err


def test_snubber_force_quantity_is_the_events_peak_over_cases_and_mounts(tmp_path):
    """``snubber_force`` over a batch equals the largest peak snubber force of each set's own
    events, as model.event reports them, over every mount or over the one named (the batch runs
    on the C integrator where one is built: 1e-9, the bound of tests/test_events_c.py)."""
    from isoride.studies.objectives import read_quantity

    model = isoride.load("kaul2019")
    q = read_quantity("s.toml", "constraints[0]", {"quantity": "snubber_force", "cases": ["kerb", "hole"]}, model)
    p0 = model.parameter_vector()
    stiff = p0.copy()
    for n in ("iso1_ky", "iso2_ky", "iso1_kx", "iso2_kx"):
        stiff[model.parameter_names.index(n)] *= 4.0           # a stiffer mount: less travel
    got = q.values(model, np.stack([p0, stiff]))
    for b, p in enumerate((p0, stiff)):
        want = max(max(model.event(c, params=p).peak_forces["snubbers"].values()) for c in ("kerb", "hole"))
        assert got[b] == pytest.approx(want, rel=1e-9)
    assert got[0] > 0.0
    rear = read_quantity("s.toml", "c", {"quantity": "snubber_force", "cases": ["kerb"], "mount": "rear"}, model)
    assert rear.values(model, p0[None])[0] == pytest.approx(
        max(v for k, v in model.event("kerb").peak_forces["snubbers"].items() if k.startswith("rear ")), rel=1e-9)


def test_the_static_states_of_many_sets_at_once_are_each_sets_own(snubbed):
    """The batched static solve (the contact states iterated side by side) against the one set at a
    time, on five designs of the snubbed model under torques that leave the snubbers clear, lean on
    the front one and push the rear one onto its progressive table's second segment: the same
    contact states, and q within the solve's rounding bound (10 n cond(K) eps |q|: the two assemble
    the stiffness in another order)."""
    from isoride.analysis import events as ev

    spec = ev.prepare._snubbed(snubbed, contacts_of(snubbed.config))
    p = snubbed.parameter_vector()
    P = np.tile(p, (5, 1))
    for j, name in enumerate(snubbed.parameter_names):
        if name.startswith("iso") and name.endswith(("_kx", "_ky")):
            P[:, j] *= np.linspace(0.6, 1.4, 5)
    plants = [ev.prepare._setup(snubbed, row, spec).plant for row in P]
    column = [s.name for s in snubbed.inputs].index("engine_m")
    seen = set()
    for torque in (0.0, 400.0, -400.0, 1500.0, -1500.0):
        u0 = np.zeros(len(snubbed.inputs))
        u0[column] = torque
        memo = {}
        ev.statics._static_states(plants, [u0] * len(plants), memo)
        for plant in plants:
            q_batch, state_batch = ev.statics._static_state(plant, u0, memo)
            q_one, state_one = ev.statics._static_state(plant, u0)
            assert state_batch == state_one
            Km = ev.plant._Mode(plant, state_one).K
            bound = 10 * plant.n * np.linalg.cond(Km) * np.finfo(float).eps * np.abs(q_one).max()
            assert np.abs(q_batch - q_one).max() <= bound
            seen.add(state_one)
    assert len(seen) >= 3                     # rest, and contacts on either side


def test_the_static_loads_and_top_frequency_of_a_batch_are_each_sets_own(snubbed):
    """_batch_statics (the gravity equilibrium and the highest undamped frequency of many sets in
    one batch) against equilibrium and _highest_hz set by set, on five designs: the tyre loads and
    isolator deflections within the rounding of a product in another order (4 n eps |Cq| |q|),
    the frequency within 1e-12 (the same eigenvalue routine on the same matrix)."""
    from isoride.analysis import events as ev
    from isoride.analysis.static import equilibrium
    from isoride.analysis.transfer import signal_matrices

    p = snubbed.parameter_vector()
    P = np.tile(p, (5, 1))
    for j, name in enumerate(snubbed.parameter_names):
        if name.startswith("iso") and name.endswith(("_kx", "_ky")):
            P[:, j] *= np.linspace(0.6, 1.4, 5)
    mats = signal_matrices(snubbed, P)
    batch = ev.prepare._batch_statics(snubbed, mats)
    spec = ev.prepare._snubbed(snubbed, contacts_of(snubbed.config))
    for b in range(5):
        one = tuple(x[b] for x in mats)
        st = equilibrium(snubbed, P[b], one)
        Cq = one[5]
        bound = 4 * Cq.shape[1] * np.finfo(float).eps * (np.abs(Cq) @ np.abs(st.displacement))
        names = [s.name for s in snubbed.outputs]
        rows_t = [names.index("tyre_front"), names.index("tyre_rear")]
        assert np.all(np.abs(batch[b][0].tyre_load - st.tyre_load) <= bound[rows_t])
        rows_i = [names.index(f"iso{i}_d{a}") for i in (1, 2) for a in "xy"]
        assert np.all(np.abs(batch[b][0].isolator_deflection - st.isolator_deflection).ravel() <= bound[rows_i])
        top = ev.prepare._highest_hz(ev.prepare._setup(snubbed, P[b], spec, one).plant)
        assert batch[b][1] == pytest.approx(top, rel=1e-12)


def test_the_contact_states_read_side_by_side_are_each_contacts_own():
    """_states_at (every contact's segment and force from the plant's padded laws at once) against
    each Contact's own segment() and spring(), on 2,000 random states of a plant with a one-rate
    stop, a three-point table on the input and a tyre: the same states, each one."""
    from isoride.analysis.events.plant import _states_at

    rng = np.random.default_rng(1)
    contacts = (Contact("stop", [1.0, 0.0], [0.0], 1.0, 0.001, (0.0, 1.0), (0.0, 1e5), 20.0),
                Contact("table", [0.0, 1.0], [1.0], -1.0, -0.002, (0.0, 0.001, 0.003), (0.0, 900.0, 6000.0), 5.0),
                Contact("tyre", [1.0, -1.0], [1.0], 1.0, -0.01, (0.0, 1.0), (0.0, 2e5), 100.0, baseline=True))
    plant = Plant(np.eye(2), np.eye(2), np.eye(2), np.ones((2, 1)), np.zeros((2, 1)), contacts)
    seen = set()
    for _ in range(2000):
        q, qd = rng.normal(0, 0.005, 2), rng.normal(0, 0.5, 2)
        u, ud = rng.normal(0, 0.005, 1), rng.normal(0, 0.5, 1)
        pen = [c.sign * (c.a @ q + c.b @ u - c.offset) for c in contacts]
        pend = [c.sign * (c.a @ qd + c.b @ ud) for c in contacts]
        own = tuple(int(c.segment(p)) if min(p, c.spring(p) + c.damping * pd) > 0 else -1
                    for c, p, pd in zip(contacts, pen, pend))
        assert _states_at(plant, q, qd, u, ud) == own
        seen.add(own)
    assert {s[1] for s in seen} == {-1, 0, 1} and {s[0] for s in seen} == {-1, 0}   # both table segments


def test_a_result_beyond_the_small_angle_model_says_so(model):
    """The model is linear in its rotations: the kerb stays well inside 0.1 rad and says nothing;
    a torque reversal of 1e5 N*m (250 times a motorcycle's) turns the bike over and the result's
    table says which rotations pass 0.1 rad."""
    from isoride.analysis.events import Reversal

    kerb = model.event("kerb")
    pitch = [k for k, u in enumerate(kerb.dof_units) if u == "rad"]
    assert pitch and np.abs(kerb.displacement[:, pitch]).max() < 0.05
    assert kerb.beyond_small_angles() == () and "small-angle" not in kerb.table()
    wild = model.event(Reversal(1e5, -1e5, 0.1), duration=0.3)
    beyond = dict(wild.beyond_small_angles())
    assert beyond and all(a > 0.1 for a in beyond.values())
    assert all(f"note: {dof} reaches" in wild.table() for dof in beyond)


def test_the_tables_header_names_clearances_only_where_mounts_have_them(capsys, model):
    """A config without snubbers prints no clearance column, so its header promises none."""
    rc, out, err = cli(capsys, "event", "three-isolator", "--case", "bump", "--height", "50mm", "--length", "0.4m",
                       "--speed", "10")
    assert rc == 0, err
    header = next(line for line in out.splitlines() if "mount deflection" in line)
    assert "per own axis;" in header and "[" not in header
    kerb = model.event("kerb").table()
    assert "per own axis [clearance];" in kerb and "[-4, 4]" in kerb


def test_each_module_of_the_events_package_is_its_attribute():
    """No name the package exports hides one of its modules (``events.integrate``, the function,
    once hid the module that defines it)."""
    import importlib
    import pkgutil

    import isoride.analysis.events as ev

    modules = [info.name for info in pkgutil.iter_modules(ev.__path__)]
    assert len(modules) == 8
    for name in modules:
        assert getattr(ev, name) is importlib.import_module(f"{ev.__name__}.{name}"), name


def test_the_step_bound_counts_every_stop_of_one_side():
    """One mass (1 kg on 1e4 N/m) with two stops of 1e8 N/m on one side (at 1 and 2 mm) and one on
    the other: with both of a side in, the top is sqrt(1e4 + 2e8) rad/s, which the bound must reach
    (the two sides never at once: not sqrt(1e4 + 3e8))."""
    from isoride.analysis.events import prepare

    k, ks = 1e4, 1e8
    one = np.ones((1, 3, 1))
    pens = np.tile([0.0, 1.0], (1, 3, 1))
    forces = np.tile([0.0, ks], (1, 3, 1))
    ca = prepare._ContactArrays(("a+", "b+", "c-"), (None,) * 3, (0, 0, 0), np.zeros(3, bool), one,
                                np.zeros((1, 3, 1)), np.array([[1.0, 1.0, -1.0]]), np.array([[1e-3, 2e-3, -1e-3]]),
                                np.zeros((1, 3)), np.ones(3, int), pens, forces)
    top = math.sqrt(k) / (2 * math.pi)
    bound, fastest, which = prepare._contact_hz([top], np.eye(1)[None], k * np.eye(1)[None], ca)
    assert bound[0] == pytest.approx(math.sqrt(k + 2 * ks) / (2 * math.pi), rel=1e-12)
    assert fastest[0] == pytest.approx(math.sqrt(k + ks) / (2 * math.pi), rel=1e-12) and which[0] == 0


@pytest.mark.parametrize("engine", ["c", "python"])
def test_a_batch_sample_too_coarse_for_a_set_is_made_fine_enough_for_it(model, engine):
    """A study's ``sample`` is an upper bound: a set whose fastest contact needs a finer step takes
    a quarter of that contact's period (its step count rounded up to the next of four per octave)
    instead of stopping the batch, and gets the peaks of that step given exactly; one event asked
    for at the coarse step is refused, naming the contact."""
    from isoride.analysis.events import excursions, prepare
    from isoride.core.contacts import contacts_of

    if engine == "c":
        from isoride.kernels.eventkernel import events_library

        if events_library() is None:
            pytest.skip("no C compiler: the C integrator is not built")
    spec = prepare._snubbed(model, contacts_of(model.config))
    P = np.tile(model.parameter_vector(), (2, 1))
    P[1, model.parameter_names.index("k_sa")] *= 1.5         # a stiffer swing arm: a faster front snubber x
    (hz0, name0), (hz1, _) = (prepare._setup(model, p, spec).fastest for p in P)
    assert hz1 > 1.05 * hz0
    dt = 0.5 * (0.25 / hz0 + 0.25 / hz1)                       # set 0 keeps it, set 1 needs finer
    both = excursions(model, ["kerb"], P, engine=engine, dt=dt)
    assert both[0] == excursions(model, ["kerb"], P[:1], engine=engine, dt=dt)[0]
    duration = model.event("kerb", P[1], dt=0.25 / hz1).t[-1]
    steps = math.ceil(duration / (0.25 / hz1) - 1e-9)
    unit = 1 << max(steps.bit_length() - 3, 0)                # four counts per octave: 4, 5, 6, 7 x 2^k
    fine = duration / (-(-steps // unit) * unit)
    assert 0.8 * 0.25 / hz1 <= fine <= 0.25 / hz1
    assert both[1] == excursions(model, ["kerb"], P[1:], engine=engine, dt=fine)[0]
    assert both[0] != excursions(model, ["kerb"], P[:1], engine=engine, dt=fine)[0]
    with pytest.raises(InputError, match=re.escape(f"quarter of the period of {name0}'s own mode")):
        model.event("kerb", dt=3 * 0.25 / hz0)


@pytest.mark.parametrize("kind", ["rundown", "runup"])
def test_an_engine_case_on_a_model_without_an_engine_says_so_first(capsys, kind):
    """Whatever else is asked (here a dt too coarse for its tyres), a run-down or run-up on a model
    without an [engine] table is refused for that, in one line."""
    rc, out, err = cli(capsys, "event", "three-isolator", "--case", kind, "--time", "1 s", "--dt", "0.02")
    assert rc == 2 and err.count("\n") == 1 and f"a {kind} needs the config's [engine] table" in err, err


def test_a_batch_step_the_fastest_contact_would_take_below_1_us_is_refused():
    """An upper-bound sample made as fine as a contact needs is still held to 1 us: a contact of
    300 kHz would need 0.83 us, and is refused naming it, not run at a step too long for it."""
    from isoride.analysis.events import prepare

    steps, dt = prepare._grid_steps(1.0, 1e3, math.inf, prepare.AtMost(1e-3), (1e3, "soft"))
    assert steps == 4096 and dt == 1 / 4096           # 4,000 steps of 0.25 ms, up to the next of 4 per octave
    with pytest.raises(InputError, match=r"below 1e-06 s: a quarter of the period of hard's own mode \(3e\+05 Hz\)"):
        prepare._grid_steps(1.0, 1e3, math.inf, prepare.AtMost(1e-3), (3e5, "hard"))


def test_sets_whose_fastest_contacts_refine_a_study_sample_share_a_few_grids():
    """A study's sample interval coarser than its sets' fastest contacts allow makes each set's step
    a quarter of its contact's period, rounded finer onto four step counts per octave: 48 sets
    whose contacts spread over an octave share at most five grids (each a fit of the inputs, kept
    across generations), each step within that quarter period and at most a fifth finer; sets
    whose contacts allow the sample keep it exactly."""
    from isoride.analysis.events import prepare

    hz = np.geomspace(200.0, 400.0, 48)
    grids = [prepare._grid_steps(1.1, 600.0, math.inf, prepare.AtMost(5e-3), (f, "front_x")) for f in hz]
    assert len({steps for steps, _ in grids}) <= 5
    for f, (steps, dt) in zip(hz, grids):
        quarter = 1 / (4 * f)
        assert 0.8 * quarter <= dt <= quarter
    assert prepare._grid_steps(1.0, 600.0, math.inf, prepare.AtMost(2e-3), (100.0, "soft")) == (500, 2e-3)
    steps, dt = prepare._grid_steps(95.0, 600.0, math.inf, prepare.AtMost(1e-3), (5000.0, "stiff"))
    assert (steps, dt) == (1_900_000, 5e-5)        # its rung (2^21) past the most samples: the step it needs


def test_a_static_start_whose_contact_iteration_cycles_is_found():
    """Three stops on two DOF where solving with each contact state in turn and taking the next
    from the penetrations runs in a cycle (checked here); the balance is convex (K symmetric and
    positive, each stop a spring from zero force), so it has one equilibrium: found by enumerating
    all eight contact states, and found by _static_state's damped Newton steps, the same q."""
    import itertools

    from isoride.analysis.events.statics import _solved_in, _state_of, _static_state

    K = np.array([[1.0, -0.35], [-0.35, 0.37]])
    stops = (Contact("stop A", [0.38, 0.5], [0.0], -1.0, 0.46, (0.0, 1.0), (0.0, 30.0)),
             Contact("stop B", [-1.66, 0.15], [0.0], -1.0, -0.24, (0.0, 1.0), (0.0, 11.0)),
             Contact("stop C", [2.58, 1.4], [0.0], -1.0, 0.32, (0.0, 1.0), (0.0, 14.0)))
    plant = Plant(np.eye(2), np.zeros((2, 2)), K, np.array([[2.0], [-0.6]]), np.zeros((2, 1)), stops)
    u0 = np.array([1.0])
    state, tried = (-1, -1, -1), []
    while state not in tried:                       # the plain iteration
        tried.append(state)
        state = _state_of(plant, _solved_in(plant, state, u0), u0)
    assert state != tried[-1]                       # it returned to an earlier state: a cycle, not a fixed point
    consistent = [(st, _solved_in(plant, st, u0)) for st in itertools.product((-1, 0), repeat=3)
                  if _state_of(plant, _solved_in(plant, st, u0), u0) == st]
    assert [st for st, _ in consistent] == [(0, 0, -1)]
    q, found = _static_state(plant, u0)
    assert found == (0, 0, -1)
    np.testing.assert_allclose(q, consistent[0][1], rtol=1e-12)


@pytest.mark.parametrize("text, line, problem", [
    ("x (m),z (mm)\n0,0\n1,10\n0.8,20\n", 4, "distances must increase, got 0.8 after 1"),
    ("x (m),z (mm)\n0,0\n1,10\n1,20\n", 4, "distances must increase, got 1 after 1"),
    ("x (m),z (mm)\n0,0\n1\n2,30\n", 3, "row is two values (distance, height), got 1"),
    ("x (m),z (mm)\n0,0\n1,abc\n", 3, "'abc' is not a number"),
    ("x (m),z (m)\n0,0\n1,0.01\n2,30\n", 4, "the height 30 is more than 10 m from the first"),
    ("z (mm),x (m)\n0,0\n10,1\n", 1, "columns are distance, then height"),
    ("# a comment\nx (m),z (kg)\n0,0\n1,10\n", 2, "'kg' is not a unit of m"),
])
def test_a_bad_profile_csv_is_refused_naming_the_file_and_line(tmp_path, capsys, text, line, problem):
    """Each problem of a road profile's CSV in one line naming the file and the line (a comment
    line counted, not read)."""
    path = tmp_path / "road.csv"
    path.write_text(text)
    rc, out, err = cli(capsys, "event", "kaul2019", "--case", "profile", "--profile", str(path), "--speed", "5")
    assert rc == 2 and err.count("\n") == 1 and f"{path}, line {line}: " in err and problem in err, err


def test_a_base_configs_road_profile_is_read_beside_the_base(tmp_path):
    """A profile case inherited through [model] extends reads its CSV from the folder of the config
    that declares it, not from the one that extends it."""
    base, child = tmp_path / "base", tmp_path / "child"
    base.mkdir()
    child.mkdir()
    (base / "road.csv").write_text("x (m),z (mm)\n0,0\n0.5,20\n1.0,0\n")
    (base / "parent.toml").write_text('[model]\nextends = "kaul2019"\nname = "parent"\n'
                                      '[load_cases]\nramp = { kind = "profile", file = "road.csv", speed = "5 m/s" }\n')
    (child / "child.toml").write_text('[model]\nextends = "../base/parent.toml"\nname = "child"\n')
    r = isoride.load(child / "child.toml").event("ramp", duration=0.6)
    front = r.inputs[:, r.input_names.index("road_front")]
    np.testing.assert_allclose(front, np.interp(5.0 * (r.t - 0.1), [0.0, 0.5, 1.0], [0.0, 0.02, 0.0]),
                               rtol=0, atol=1e-15)


def test_a_run_down_and_run_up_on_the_command_line_point_to_the_config(capsys, tmp_path):
    """The command line gives both kinds one --start, --time and --rpm, so the pair always turns
    the engine at once: refused saying where such a pair is written; named from a config it runs."""
    rc, out, err = cli(capsys, "event", "kaul2019", "--case", "rundown,runup", "--time", "1 s", "--rpm", "5000",
                       "--start", "2")
    assert rc == 2 and out == "" and err.count("\n") == 1
    assert "share one --start, --time and --rpm" in err and "config's [load_cases]" in err, err
    config = tmp_path / "c.toml"
    config.write_text('[model]\nextends = "kaul2019"\nname = "c"\n[load_cases]\n'
                      'rd = { kind = "rundown", time = "0.2 s" }\nru = { kind = "runup", time = "0.2 s", start = "0.4 s" }\n'
                      'both = { combine = ["rd", "ru"] }\n')
    rc, out, err = cli(capsys, "event", str(config), "--case", "both", "--json")
    assert rc == 0, err
    assert json.loads(out)["t"][-1] > 0.6


def test_combinations_nest_and_refuse_a_cycle_or_a_case_added_twice(tmp_path, capsys):
    """A combination may name combinations (before or after it in the table): it adds up their
    cases; one that names itself through others, or adds a case twice, is refused when the config
    loads, and so is a case named twice on the command line or in a study's cases."""
    from isoride.analysis.events import load_case

    def config(cases):
        path = tmp_path / "c.toml"
        path.write_text('[model]\nextends = "kaul2019"\nname = "c"\n[load_cases]\n' + cases)
        return path

    nested = isoride.load(config('d = { combine = ["c", "pull_away"] }\nc = { combine = ["kerb", "hole"] }\n'))
    assert [p.kind for p in load_case(nested, "d").parts()] == ["bump", "pothole", "launch"]
    r = nested.event("d", duration=0.6)
    want = nested.event(["kerb", "hole", "pull_away"], duration=0.6)
    np.testing.assert_array_equal(r.displacement, want.displacement)
    with pytest.raises(ConfigError, match=r"load_cases\.a\.combine: the combinations name one another in a cycle: "
                                          r"a -> b -> a"):
        isoride.load(config('a = { combine = ["kerb", "b"] }\nb = { combine = ["hole", "a"] }\n'))
    with pytest.raises(ConfigError, match=r"load_cases\.e\.combine: adds load case 'kerb' twice"):
        isoride.load(config('c = { combine = ["kerb", "hole"] }\ne = { combine = ["c", "kerb"] }\n'))
    chain = "".join(f'l{i} = {{ combine = ["l{i - 1}", "l{i - 1}"] }}\n' for i in range(2, 40))
    with pytest.raises(ConfigError, match=r"load_cases\.l2\.combine: adds load case 'kerb' twice"):
        isoride.load(config('l1 = { combine = ["kerb", "hole"] }\n' + chain))   # refused at the first, not
        #                                                                          expanded 2^38 times
    for case in ("kerb,kerb", "bump,bump"):
        rc, out, err = cli(capsys, "event", "kaul2019", "--case", case, "--height", "50 mm", "--length", "0.4 m",
                           "--speed", "10 m/s") if case == "bump,bump" else cli(capsys, "event", "kaul2019",
                                                                                  "--case", case)
        assert rc == 2 and err.count("\n") == 1 and "twice" in err, err
    with pytest.raises(InputError, match="add 'kerb' twice"):
        load_case(isoride.load("kaul2019"), ["kerb", "kerb"])


def test_a_given_dt_must_follow_the_inputs():
    """Where no contact limits the step, a dt given is still held to a tenth of the inputs'
    shortest time scale (a bump's 40 ms passage: 4 ms); a study's upper bound is made that fine; a
    case too long to sample at the longest step allowed says so, not to give a larger dt."""
    from isoride.analysis.events.prepare import AtMost, _grid_steps

    with pytest.raises(InputError, match=r"dt = 0\.5 s is longer than a tenth of the inputs' shortest time scale "
                                         r"\(0\.04 s.*give dt <= 0\.004 s"):
        _grid_steps(1.0, 600.0, 0.04, 0.5)
    assert _grid_steps(1.0, 600.0, 0.04, 0.004) == (250, 0.004)
    steps, dt = _grid_steps(1.0, 600.0, 0.04, AtMost(0.5))
    assert steps == 250 and dt == pytest.approx(0.004, rel=1e-12)
    with pytest.raises(InputError, match=r"even at the longest step its contacts and inputs allow \(0\.001 s\).*"
                                         r"a faster speed\), or a shorter duration where no road sets it$"):
        _grid_steps(1e4, 600.0, 0.04, None, (250.0, "stop"))


def test_the_json_of_a_result_beyond_the_model_says_so(capsys):
    """The small-angle note is in the JSON ("notes") and on stderr, as it is in the table."""
    rc, out, err = cli(capsys, "event", "kaul2019", "--case", "bump", "--height", "300 mm", "--length", "0.5 m",
                       "--speed", "15 m/s", "--json")
    notes = json.loads(out)["notes"]
    assert rc == 0 and notes and all("beyond the small-angle model" in n for n in notes)
    assert err.count("isoride: note: ") == len(notes)


def test_the_docs_config_blocks_are_toml_and_the_contacts_block_loads(tmp_path):
    """Every ```toml block of the docs and the README parses; docs/events.md's contacts block,
    put on kaul2019, loads and gives the rear isolator one snubbed axis."""
    import pathlib
    import tomllib

    from isoride.core.contacts import contacts_of

    root = pathlib.Path(__file__).resolve().parent.parent
    blocks = {}
    for doc in sorted(root.glob("docs/*.md")) + [root / "README.md"]:
        for k, m in enumerate(re.finditer(r"```toml\n(.*?)```", doc.read_text(), re.S)):
            tomllib.loads(m.group(1))                      # raises, naming the line, where it is not TOML
            blocks[doc.name, k] = m.group(1)
    contacts = next(b for (name, _), b in blocks.items() if name == "events.md" and "[snubbers]" in b)
    path = tmp_path / "doc.toml"
    path.write_text('[model]\nextends = "kaul2019"\nname = "doc"\n' + contacts)
    spec = contacts_of(isoride.load(path).config)
    rear = [s for s in spec.snubbers if s.isolator == "rear"]
    assert rear and {s.axis for s in rear} == {"y"}


def test_locating_a_turn_past_a_root_of_rounding():
    """The event function is exactly 0 just after the bracket's start (a penetration's rounding at
    the instant a contact began), then negative, and turns positive at 3 us: Brent's method stops
    at the zero; the turn is then found by steps doubling from it and the bracket halved to the
    tolerance (the doubling alone overshot to 4.3 us)."""
    from isoride.analysis.events.integrator import _locate

    def fun(t):
        return -1e-19 if t == 0 else 0.0 if t <= 1e-9 else -1.0 if t < 3e-6 else 1.0

    tol = 1e-15
    lo, hi = _locate(fun, 0.0, 1e-4, fun(0.0), fun(1e-4), tol)
    assert fun(lo) <= 0 < fun(hi) and lo < 3e-6 <= hi and hi - lo <= tol


def test_an_engine_speed_in_hertz_and_the_cli_naming_its_options(capsys):
    """An engine speed in Hz is revolutions per second (25 Hz = 1500 rpm, the same run-down); a
    --dt or --duration out of range is refused naming the option."""
    from isoride.core.units import parse_quantity

    assert parse_quantity("25 Hz", "rpm") == pytest.approx(1500.0, rel=1e-15)
    assert parse_quantity("1 rps", "rpm") == pytest.approx(60.0, rel=1e-15)
    with pytest.raises(ValueError, match="is not a unit of rpm"):
        parse_quantity("2 s", "rpm")
    # and back: a rotation rate given for a frequency is its cycles per second (it was refused as
    # "not a unit of Hz: it is a unit of a frequency")
    assert parse_quantity("1500 rpm", "Hz") == pytest.approx(25.0, rel=1e-15)
    assert parse_quantity(f"{2 * np.pi} rad/s", "Hz") == pytest.approx(1.0, rel=1e-15)
    with pytest.raises(ValueError, match="is not a unit of Hz"):
        parse_quantity("2 s", "Hz")
    with pytest.raises(ValueError, match=r"'rpm' is not a unit of m/s: it is a unit of a rotation rate \(rad/s, rpm\)"):
        parse_quantity("3 rpm", "m/s")
    from isoride.core.contacts import read_case_field

    def fail(field, problem):
        raise InputError(f"{field}: {problem}")
    assert read_case_field("rpm", "idle", fail) == "idle"          # the default, given by name
    with pytest.raises(InputError, match="rpm: cannot read 'fast'"):
        read_case_field("rpm", "fast", fail)
    rc, out, err = cli(capsys, "event", "kaul2019", "--case", "kerb", "--dt", "1e-7")
    assert rc == 2 and err.startswith("isoride: error: --dt must be between") and err.count("\n") == 1, err
    rc, out, err = cli(capsys, "event", "kaul2019", "--case", "kerb", "--duration", "5000")
    assert rc == 2 and err.startswith("isoride: error: --duration must be between") and err.count("\n") == 1, err


def test_locating_a_turn_just_past_a_bracket_starting_at_zero():
    """The event function exactly 0 at the step's start (a second stop at the instant the first one
    changed, its penetration rounding to 0) and positive from 1 ns on: the change is there, not at
    the step's end (a mirror-symmetric pair of stops took its second 0.8 of a step late)."""
    from isoride.analysis.events.integrator import _locate

    def fun(t):
        return 0.0 if t < 1e-9 else 1.0

    tol = 1e-15
    lo, hi = _locate(fun, 0.0, 1e-3, 0.0, 1.0, tol)
    assert fun(lo) <= 0 < fun(hi) and lo < 1e-9 <= hi and hi - lo <= tol


def test_a_static_start_on_a_body_held_only_by_a_stop():
    """A second mass on no spring but a stop (1e5 N/m, 2 mm away), pushed into it by 50 N: the rest
    state's stiffness is singular, so the contact-state iteration cannot begin; the states tried
    outright find the stop in, q2 = 2 mm + 50 N / 1e5 N/m (closed form)."""
    from isoride.analysis.events.statics import _static_state

    stop = Contact("stop", [0.0, 1.0], [0.0], 1.0, 0.002, (0.0, 1.0), (0.0, 1e5))
    plant = Plant(np.eye(2), np.zeros((2, 2)), np.diag([1e4, 0.0]), np.array([[0.0], [50.0]]), np.zeros((2, 1)),
                  (stop,))
    q, state = _static_state(plant, np.array([1.0]))
    assert state == (0,)
    np.testing.assert_allclose(q, [0.0, 0.002 + 50.0 / 1e5], rtol=1e-12, atol=1e-18)


def test_a_written_design_config_keeps_its_paths_from_its_new_folder(tmp_path):
    """An optimiser's best-*.toml is the config's text written into --out: a relative extends and a
    road profile's file are rewritten to hold from there, so the written config loads and runs."""
    from isoride.core.configwrite import apply_values

    src, out = tmp_path / "cfg", tmp_path / "out"
    (src / "sub").mkdir(parents=True)
    out.mkdir()
    (src / "sub" / "base.toml").write_text('[model]\nextends = "kaul2019"\nname = "base"\n')
    (src / "road.csv").write_text("x (m),z (mm)\n0,0\n0.5,20\n1.0,0\n")
    child = src / "child.toml"
    child.write_text('[model]\nextends = "sub/base.toml"\nname = "child"\n'
                     '[load_cases]\nramp = { kind = "profile", file = "road.csv", speed = "5 m/s" }\n')
    model = isoride.load(child)
    written = out / "best.toml"
    written.write_text(apply_values(child.read_text(), model.topology, {}, {}, config_path=child, to_folder=out))
    assert '"../cfg/sub/base.toml"' in written.read_text() and '"../cfg/road.csv"' in written.read_text()
    r = isoride.load(written).event("ramp", duration=0.6)
    np.testing.assert_array_equal(r.displacement, model.event("ramp", duration=0.6).displacement)
    same = apply_values(child.read_text(), model.topology, {}, {}, config_path=child, to_folder=src)
    assert same == child.read_text()                      # written beside it: the paths stay as they are


def test_a_config_load_case_is_checked_as_every_config_value(tmp_path):
    """A string without a unit is refused as everywhere in a config; a run-down in a config
    without [engine] is refused when the config loads, naming the case; the cases keep the
    config's order, combinations among them."""
    from isoride.core.contacts import load_cases_of

    def config(extra, base="kaul2019"):
        path = tmp_path / "c.toml"
        path.write_text(f'[model]\nextends = "{base}"\nname = "c"\n[load_cases]\n' + extra)
        return path

    with pytest.raises(ConfigError, match=r"load_cases\.b\.height: '0\.05' has no unit"):
        isoride.load(config('b = { kind = "bump", height = "0.05", length = "0.4 m", speed = "10 m/s" }\n'))
    assert isoride.load(config('b = { kind = "bump", height = 0.05, length = "0.4 m", speed = "10 m/s" }\n'))
    with pytest.raises(ConfigError, match=r"load_cases\.rd\.kind: a rundown needs the config's \[engine\] table"):
        isoride.load(config('rd = { kind = "rundown", time = "2 s" }\n', base="three-isolator"))
    with pytest.raises(ConfigError, match=r"load_cases\.both\.combine: a run-down that ends at 2\.1 s and a run-up "
                                          r"that starts at 0\.1 s turn the engine at once"):
        isoride.load(config('rd = { kind = "rundown", time = "2 s" }\nru = { kind = "runup", time = "2 s" }\n'
                            'both = { combine = ["rd", "ru"] }\n'))
    assert isoride.load(config('rd = { kind = "rundown", time = "2 s" }\n'           # a restart after key-off
                               'ru = { kind = "runup", time = "2 s", start = "2.1 s" }\nboth = { combine = ["rd", "ru"] }\n'))
    cases = load_cases_of(isoride.load(config('z = { combine = ["kerb", "hole"] }\n'
                                              'a = { kind = "launch", torque = "300 N*m", ramp = "0.1 s" }\n')).config)
    assert list(cases)[-2:] == ["z", "a"]


def test_a_snubber_force_where_there_is_no_snubber_is_refused(tmp_path):
    """A study's snubber_force on a config without [snubbers], or of a mount without one, would be
    0 throughout: refused when the study is read, naming its key."""
    from isoride.studies.study import parse_study

    path = tmp_path / "c.toml"
    path.write_text('[model]\nextends = "three-isolator"\nname = "c"\n[load_cases]\n'
                    'kerb = { kind = "bump", height = "50 mm", length = "0.4 m", speed = "10 m/s" }\n')
    model = isoride.load(path)
    raw = {"study": {"name": "s"}, "variables": {"iso1_ky": ["0.5x", "2x"]},
           "objectives": [{"quantity": "excursion", "cases": ["kerb"]}],
           "constraints": [{"quantity": "snubber_force", "cases": ["kerb"], "max": "1 kN"}]}
    with pytest.raises(ConfigError, match=r"constraints\[0\]: a snubber force, but the config has no \[snubbers\]"):
        parse_study(raw, model, "s")
    path.write_text(path.read_text() + '[snubbers]\nfront = { clearance = ["-4 mm", "4 mm"], stiffness = "2000 N/mm" }\n')
    one = isoride.load(path)
    raw["constraints"][0]["mount"] = "top"
    with pytest.raises(ConfigError, match=r"constraints\[0\]\.mount: 'top' has no snubber \(snubbed: front\)"):
        parse_study(raw, one, "s")
    for mount in ("front", "iso1", "all"):
        raw["constraints"][0]["mount"] = mount
        parse_study(raw, one, "s")


def test_a_config_case_refused_before_any_work_names_the_file_and_the_case(tmp_path, capsys):
    """A case of the config too long to sample (a 100 km road at 15 m/s) is refused naming the
    config's file and load_cases key, from model.event, the command line and the report."""
    (tmp_path / "long.csv").write_text("x (m),z (m)\n0,0\n100000,0.01\n")
    path = tmp_path / "long.toml"
    path.write_text('[model]\nextends = "kaul2019"\nname = "long"\n'
                    '[load_cases]\nroad = { kind = "profile", file = "long.csv", speed = "15 m/s" }\n')
    model = isoride.load(path)
    with pytest.raises(InputError, match=rf"^{re.escape(str(path))}: load_cases\.road: the event lasts 6668 s"):
        model.event("road")
    for argv in (["event", str(path), "--case", "road"], ["report", str(path), "--out", str(tmp_path / "r")]):
        rc, out, err = cli(capsys, *argv)
        assert rc == 2 and err.count("\n") == 1 and f"{path}: load_cases.road: the event lasts" in err, err
    assert not (tmp_path / "r").exists()


def test_the_reports_envelope_table_is_each_cases_own_envelope(tmp_path, model):
    """The report's large-load table: a row per load case of the config (in its order) and mount,
    each the envelope model.event gives (least / largest per axis, the largest in any direction
    and when it comes, the share of the clearance used, the peak force); a run-down's row adds
    the engine speed then. The figure is saved once, through the save given."""
    from isoride.present.events_section import events_section

    path = tmp_path / "rd.toml"
    path.write_text('[model]\nextends = "kaul2019"\nname = "rd"\n[load_cases]\nrd = { kind = "rundown", time = "0.3 s" }\n')
    rd = isoride.load(path)
    saved = []
    out = events_section(rd, tmp_path, [], lambda fig, o, stem, figures, cap: saved.append((stem, cap)), 9)
    names = ["kerb", "hole", "pull_away", "rd"]                     # kaul2019's, then the config's own
    rows = out["table"].rows
    assert [r[0] for r in rows] == [n for n in names for _ in range(2)] and len(saved) == 1, rows
    for row in rows:
        r = rd.event(row[0])
        env = next(e for e in r.envelope if e.name == row[1])
        assert row[2] == f"{1e3 * env.minimum[0]:+.2f} / {1e3 * env.maximum[0]:+.2f} mm"
        assert row[4].startswith(f"{1e3 * env.largest:.2f} mm at {env.at:.3f} s")
        size = np.hypot(r.output(f"iso{env.index}_dx"), r.output(f"iso{env.index}_dy"))
        assert env.at == r.t[int(np.argmax(size >= (1 - 1e-9) * size.max()))]
        if row[0] == "rd":
            assert row[4].endswith(f"({float(np.interp(env.at, r.t, r.engine_rpm)):.0f} rpm)")
        else:
            assert "rpm" not in row[4]
        used = max(max(env.maximum[k] / g[1], env.minimum[k] / g[0]) for k, g in enumerate(env.clearance))
        assert row[5] == f"{100 * used:.0f} %" and row[6] == f"{r.peak_forces['mounts'][env.name]:.0f} N"


def test_the_report_says_why_a_bolted_configs_load_cases_have_no_envelope(tmp_path):
    """A config whose powertrain is bolted to the frame has no mount to envelope: the report's
    large-load section names its load cases and says where their forces are, not nothing."""
    from isoride.present.events_section import events_section

    path = tmp_path / "bolted.toml"
    path.write_text('[model]\nextends = "kaul2019-rigid"\nname = "bolted"\n'
                    '[load_cases]\nkerb = { kind = "bump", height = "50 mm", length = "0.4 m", speed = "10 m/s" }\n')
    out = events_section(isoride.load(path), tmp_path, [], lambda *a: pytest.fail("nothing to draw"), 9)
    assert out["table"] is None and out["cases"] == "kerb" and "bolted to the frame" in out["note"]
    assert events_section(isoride.load("kaul2019-rigid"), tmp_path, [], None, 9) is None    # no load cases


@pytest.mark.parametrize("body,problem", [
    ("x (m),z (mm)\n0,0\n1,5\n2,abc\n3,0\n", "road.csv, line 4: 'abc' is not a number"),
    ("x (m),z (mm)\n0,0\n1,5\n,\n3,0\n", "road.csv, line 4: an empty row (a spreadsheet's blank row?)"),
    (",\nx (m),z (mm)\n0,0\n1,5\n", "road.csv, line 1: an empty row"),
    ("x (m),z (mm)\n0,0\n1,\n3,0\n", "road.csv, line 3: an empty cell (a row left blank?)"),
    (None, "road.csv: cannot read the road profile"),
])
def test_a_profile_case_s_file_is_read_when_the_config_loads(tmp_path, body, problem):
    """A bad row (or no file) in a [load_cases] profile fails isoride.load itself, naming the
    config, the case's key, the file and its line: not the first command that integrates it."""
    if body is not None:
        (tmp_path / "road.csv").write_text(body)
    cfg = tmp_path / "p.toml"
    cfg.write_text('[model]\nextends = "kaul2019"\nname = "p"\n'
                   '[load_cases]\nrough = { kind = "profile", file = "road.csv", speed = "10 m/s" }\n')
    with pytest.raises(ConfigError, match=re.escape("p.toml: load_cases.rough.file: ") + ".*" + re.escape(problem)):
        isoride.load(cfg)


def test_a_blank_line_in_a_profile_is_no_row(tmp_path):
    path = tmp_path / "road.csv"
    path.write_text("x (m),z (mm)\n0,0\n\n1,5\n   \n3,0\n")
    x, z = read_profile_csv(path)
    np.testing.assert_array_equal(x, [0.0, 1.0, 3.0])
    np.testing.assert_allclose(z, [0.0, 0.005, 0.0], rtol=0, atol=1e-18)


def test_an_inherited_snubber_of_an_isolator_the_config_no_longer_has(tmp_path):
    """A config that renames kaul2019's isolators inherits its [snubbers] entries by name: the
    error names the inherited key, where it comes from and the two ways out; `rear = "none"`
    drops it (and `front = "none"` a snubber whose isolator is still there)."""
    isolators = "".join(f'[[isolators]]\nname = "{n}"\nposition = ["{x} mm", "{y} mm"]\n'
                        f'stiffness = ["300 N/mm", "250 N/mm"]\ndamping = ["600 N*s/m", "500 N*s/m"]\n'
                        for n, x, y in (("front", 300, 30), ("rear-lower", -300, -60)))
    head = '[model]\nextends = "kaul2019"\nname = "renamed"\n' + isolators
    cfg = tmp_path / "renamed.toml"
    cfg.write_text(head)
    with pytest.raises(ConfigError, match=re.escape(
            "renamed.toml: snubbers.rear: no isolator named 'rear' (the config's isolators: front, rear-lower); "
            "snubbers.rear comes from kaul2019.toml, which renamed.toml extends: give snubbers.rear in renamed.toml, "
            'or drop it there with rear = "none"')):
        isoride.load(cfg)
    cfg.write_text(head + '[snubbers]\nrear = "none"\n')
    assert {s.isolator for s in contacts_of(isoride.load(cfg).config).snubbers} == {"front"}
    cfg.write_text(head + '[snubbers]\nrear = "none"\nfront = "none"\n[bump_stops]\nfront = "none"\n')
    spec = contacts_of(isoride.load(cfg).config)
    base = contacts_of(isoride.load("kaul2019").config)
    assert not spec.snubbers and {b.wheel for b in spec.bump_stops} == {b.wheel for b in base.bump_stops} - {"front"}


def test_a_reversal_that_does_not_reverse_is_run_and_noted(model):
    """drive 400 and overrun +150 N*m (a minus sign left out) is run as given, and noted; -150 is
    not noted; a combination carries its parts' notes."""
    same = Reversal(400.0, 150.0, 0.05)
    assert same.notes() == ["the torque reversal does not reverse: drive 400 N*m and overrun 150 N*m have one "
                            "sign (an overrun is usually negative: a minus sign left out?)"]
    assert Reversal(400.0, -150.0, 0.05).notes() == [] and Bump(0.05, 0.4, 10.0).notes() == []
    assert Combined((Bump(0.05, 0.4, 10.0), same)).notes() == same.notes()
    r = model.event(same, duration=0.3)
    assert r.notes()[0] == same.notes()[0] and r.to_dict()["notes"][0] == same.notes()[0]


def test_a_profile_is_read_again_only_where_its_file_changed(tmp_path, monkeypatch):
    """The profile's parsed points are kept by the file's path, modification time and size: a
    second read of the same file does not parse it again, a changed file is read anew."""
    import isoride.core.profiles as profiles

    path = tmp_path / "road.csv"
    path.write_text("x (m),z (mm)\n0,0\n1,5\n")
    parsed = []
    real = profiles._read
    monkeypatch.setattr(profiles, "_read", lambda p: parsed.append(p) or real(p))
    first = read_profile_csv(path)
    first[1][:] = 99.0                                      # a caller's copy: the kept points are not touched
    second = read_profile_csv(path)
    assert len(parsed) == 1 and np.allclose(second[1], [0.0, 0.005])
    path.write_text("x (m),z (mm)\n0,0\n1,50\n2,0\n")
    assert np.allclose(read_profile_csv(path)[1], [0.0, 0.05, 0.0]) and len(parsed) == 2


def test_an_array_of_tables_key_gets_no_inherited_hint_and_a_rigid_child_drops_snubbers(tmp_path):
    """A bad value in the config's own [[isolators]] is its own (no "comes from" hint, which
    would be garbled for isolators[0]); a rigid child of kaul2019 drops its snubbers with "none"
    (and is told so where it does not)."""
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[model]\nextends = "kaul2019"\nname = "bad"\n'
                   + "".join(f'[[isolators]]\nname = "{n}"\nposition = ["{x} mm", "0 mm"]\n'
                             f'stiffness = ["300 N/mm", "{k} N/mm"]\ndamping = ["600 N*s/m", "500 N*s/m"]\n'
                             for n, x, k in (("front", 300, -250), ("rear", -300, 250))))
    with pytest.raises(ConfigError) as info:
        isoride.load(cfg)
    assert str(info.value).endswith("isolators[0].stiffness[1]: must be positive, got '-250 N/mm'"), str(info.value)
    rigid = tmp_path / "rigid.toml"
    rigid.write_text('isolators = []\n[model]\nextends = "kaul2019"\nname = "rigid"\npowertrain = "rigid"\n')
    with pytest.raises(ConfigError, match='no isolators to snub .*writing each as "none"'):
        isoride.load(rigid)
    rigid.write_text(rigid.read_text() + '[snubbers]\nfront = "none"\nrear = "none"\n')
    assert not contacts_of(isoride.load(rigid).config).snubbers
