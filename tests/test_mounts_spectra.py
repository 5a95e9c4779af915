"""Road PSD, seat comfort and exposure of a model with frequency-dependent mounts: against the
road response squared (transfer, route "solve"), against a per-frequency assembly with each
axis' k and c set to its K*(w), batch against the per-set loop, Kelvin-Voigt against no mount,
and the routes that cannot take mounts refused."""
from __future__ import annotations

import numpy as np
import pytest

import isoride
from conftest import ROOT
from isoride.analysis import mounts
from isoride.analysis.common import POINT_AXES
from isoride.analysis.comfort import AXES, FACTORS, comfort_batch, measured_at, weighting
from isoride.analysis.psd import MOUNT_CHUNK
from isoride.analysis.transfer import frequency_response, signal_matrices, signal_names
from isoride.core.errors import InputError

EPS = np.finfo(float).eps
KAUL = (ROOT / "models" / "kaul2019.toml").read_text()
FRONT = 'mount = { model = "fractional", tau = "0.34 ms", alpha = 0.3 }'
REAR = 'mount_y = { model = "maxwell", branches = [["80 N/mm", "250 N*s/m"], ["60 N/mm", "20 N*s/m"]] }'
SPEED = 20.0
GD_B, N0 = 64e-6, 0.1          # ISO 8608 class B: Gd(n0) m^3 at n0 = 0.1 cycles/m, waviness 2


def _config(tmp_path, front, rear, name):
    head, tail = KAUL.split('name = "rear"')
    text = head.replace('angle = "0 deg"\n', f'angle = "0 deg"\n{front}\n') + 'name = "rear"' + \
        tail.replace('angle = "0 deg"\n', f'angle = "0 deg"\n{rear}\n', 1)
    path = tmp_path / name
    path.write_text(text)
    return isoride.load(path)


@pytest.fixture(scope="module")
def mounted(tmp_path_factory):
    return _config(tmp_path_factory.mktemp("mounted"), FRONT, REAR, "mounted.toml")


def _road(f):
    """G_z(f) = Gd(f/V) / V of class B at SPEED, m^2/Hz."""
    return GD_B * (f / SPEED / N0) ** -2.0 / SPEED


def _solve_error(model, p, f):
    """A bound on each entry's error of a backward-stable solve of the mounted Z(w) X = R, per
    frequency: 100 cond(Z) eps times the largest entry at that frequency (the margin of 100 over
    the n = 8 of the norm-wise bound, as in tests/test_mounts.py), per unit of that entry."""
    mats = signal_matrices(model, p)
    A, _, Delta = mounts.mount_terms(model, p, mats[5], f)
    w = 2 * np.pi * f
    M, C, K = mats[:3]
    Z = K - w[:, None, None] ** 2 * M + 1j * w[:, None, None] * C + (A.T * Delta[:, None, :]) @ A
    return 100 * np.linalg.cond(Z) * EPS


def _psd_bound(S, e, Gz):
    """|dS| for S = |h|^2 Gz (N, m) when each h errs by at most e (N, 1): 2 |h| e + e^2, times Gz,
    plus the rounding of the square (4 eps S)."""
    h = np.sqrt(S / np.where(Gz > 0, Gz, 1)[:, None])
    return (2 * h * e + e**2) * Gz[:, None] + 4 * EPS * S


def _entry_error(model, p, f, hmax):
    """A bound (N, 1) on the error of each road response h0 + h1 exp(-i w p/V) of the DOFs: its
    two columns each within :func:`_solve_error` of the largest entry ``hmax`` (N,)."""
    return (2 * _solve_error(model, p, f) * hmax)[:, None]


def _road_response(model, f, outputs, p, route="solve"):
    """H*(f, V) (N, m) of named outputs from transfer, the rear column delayed by p/V."""
    H = model.transfer(f, inputs=["road_front", "road_rear"], outputs=outputs, params=p, route=route)
    delay = np.exp(-2j * np.pi * f * p[model.parameter_names.index("p")] / SPEED)
    return H[..., 0] + H[..., 1] * delay[:, None], np.abs(H).max(axis=(-1, -2))


def test_psd_is_the_road_response_squared(mounted):
    f = np.geomspace(0.5, 80.0, 300)
    p = mounted.parameter_vector()
    S = mounted.psd(f, SPEED, "B")
    dofs = [f"{d}_acc" for d in mounted.dofs]                 # the acceleration outputs: -w^2 q
    y, hmax = _road_response(mounted, f, dofs, p)
    Gz = _road(f)
    ref = np.abs(y) ** 2 * Gz[:, None]
    bound = 2 * _psd_bound(ref, _entry_error(mounted, p, f, hmax), Gz)      # both sides err
    assert np.all(np.abs(S.values - ref) <= bound)
    # the rms: the integral of values within that bound, and the trapezoid rule's rounding
    assert np.all(np.abs(S.rms**2 - np.trapezoid(ref, f, axis=0)) <= np.trapezoid(bound, f, axis=0)
                  + 1e-12 * S.rms**2)
    # the mounts change it: the powertrain's bounce PSD moves by far more than any bound above
    base = isoride.load("kaul2019").psd(f, SPEED, "B")
    assert abs(S.rms[mounted.dofs.index("y_p")] / base.rms[mounted.dofs.index("y_p")] - 1) > 0.05


def test_comfort_is_the_seat_outputs_with_each_axis_at_its_dynamic_stiffness(mounted):
    """A separate assembly: at each frequency every mounted axis a Kelvin-Voigt one with
    k = Re K*(w), c = Im K*(w)/w, its seat outputs (seat_ay, seat_ax, theta_acc) weighted."""
    f = np.geomspace(0.5, 80.0, 240)
    p = mounted.parameter_vector()
    names, outs = mounted.parameter_names, signal_names(mounted, "output")
    seat_rows = [outs.index(n) for n in ("seat_ay", "seat_ax", "theta_acc")]
    rows = seat_rows + [outs.index(f"{d}_acc") for d in mounted.dofs]
    axes = mounts.frequency_dependent_axes(mounted)
    H = np.empty((f.size, len(rows), 2), complex)
    for i, fi in enumerate(f):
        q = p.copy()
        for axis in axes:
            jk, jc = names.index(f"iso{axis.isolator}_k{axis.axis}"), names.index(f"iso{axis.isolator}_c{axis.axis}")
            K = mounts.axis_model(axis, p[jk]).K(fi)
            q[jk], q[jc] = K.real, K.imag / (2 * np.pi * fi)
        H[i] = frequency_response(signal_matrices(mounted, q), [fi], rows, [0, 1])[0]
    y = H[:, :3, 0] + H[:, :3, 1] * np.exp(-2j * np.pi * f * p[names.index("p")] / SPEED)[:, None]
    Gz = _road(f)
    # a seat output is a row of the DOF accelerations (coefficients 1 and the seat's coordinates,
    # sum of magnitudes <= 1.5): its error at most 1.5 times a DOF's
    e = 1.5 * _entry_error(mounted, p, f, np.abs(H[:, 3:]).max(axis=(1, 2)))
    c = mounted.comfort(SPEED, "B", f_hz=f)
    for j, (axis, name) in enumerate((("vertical", "Wk"), ("fore-aft", "Wd"), ("pitch", "We"))):
        W2 = np.abs(weighting(name, f)) ** 2
        S = np.abs(y[:, j:j + 1]) ** 2 * Gz[:, None]
        a2 = np.trapezoid(W2 * S[:, 0], f)
        # each side errs by the solve bound (the two assemblies round apart), the sums by their rounding
        da2 = np.trapezoid(W2 * 2 * _psd_bound(S, e, Gz)[:, 0], f) + 1e-12 * a2
        assert abs(c.weighted_rms[axis] ** 2 - a2) <= da2, axis
    total = np.sqrt(c.weighted_rms["vertical"] ** 2 + c.weighted_rms["fore-aft"] ** 2
                    + (0.4 * c.weighted_rms["pitch"]) ** 2)
    assert c.total == pytest.approx(total, rel=1e-14)


def test_a_batch_is_the_loop_of_its_sets(mounted):
    """Across a chunk's edge (MOUNT_CHUNK sets) and with rms only."""
    f = np.geomspace(0.5, 80.0, 120)
    P = np.tile(mounted.parameter_vector(), (MOUNT_CHUNK + 3, 1))
    names = mounted.parameter_names
    P[:, names.index("iso1_ky")] *= np.linspace(0.6, 1.6, len(P))
    P[:, names.index("iso2_cx")] *= np.linspace(0.5, 2.0, len(P))
    S = mounted.psd(f, SPEED, "B", params=P)
    assert np.array_equal(mounted.psd(f, SPEED, "B", params=P, rms_only=True).rms, S.rms)   # the same chunks
    a_v = mounted.comfort(SPEED, "B", f_hz=f, params=P).total
    assert np.array_equal(comfort_batch(mounted, P, SPEED, "B", f_hz=f), a_v)
    Gz = _road(f)
    A = measured_at(mounted, mounted.seat)
    for b in (0, 1, MOUNT_CHUNK - 1, MOUNT_CHUNK, len(P) - 1):
        one = mounted.psd(f, SPEED, "B", params=P[b])
        _, hmax = _road_response(mounted, f, [f"{d}_acc" for d in mounted.dofs], P[b])
        e = 2 * _entry_error(mounted, P[b], f, hmax)                       # both sides err
        assert np.all(np.abs(S.values[b] - one.values) <= _psd_bound(one.values, e, Gz)), b
        assert np.all(np.abs(S.rms[b] ** 2 - one.rms**2)
                      <= np.trapezoid(_psd_bound(one.values, e, Gz), f, axis=0) + 1e-12 * one.rms**2), b
        # a_v is the norm of the weighted seat response: it moves by at most the norm of its error
        # (Minkowski), each axis' error at most sum_j |A_ij| e
        W2 = sum((FACTORS[a] * np.abs(A[i]).sum()) ** 2 * np.abs(weighting(AXES[a], f)) ** 2
                 for i, a in enumerate(POINT_AXES))
        da = np.sqrt(np.trapezoid(W2 * e[:, 0] ** 2 * Gz, f))
        assert abs(a_v[b] - mounted.comfort(SPEED, "B", f_hz=f, params=P[b]).total) <= da + 1e-12 * a_v[b], b


def test_exposure_takes_the_mounts(mounted):
    """Its seat road part is comfort's; its engine part at the seat is the Wk-weighted seat_ay
    orders of engine_response (the named output, not the DOF map); its hand part is the
    handlebar outputs of transfer."""
    rpm = np.array([3000.0, 6000.0])
    x = mounted.exposure(rpm, SPEED, "B")
    c = mounted.comfort(SPEED, "B")
    assert x.seat_road_rms == c.weighted_rms
    r = mounted.engine_response(rpm, outputs=["seat_ay"])
    fk = rpm[:, None] * r.orders[None, :] / 60
    engine = np.sqrt(np.sum(np.abs(weighting("Wk", fk)) ** 2 * np.abs(r.values[..., 0]) ** 2 / 2, axis=1))
    # the two routes to the seat's vertical acceleration: rows of one solve, combined apart (1e-9)
    assert np.allclose(x.seat_engine_rms["vertical"], engine, rtol=1e-9, atol=0)
    kv = isoride.load("kaul2019").exposure(rpm, SPEED, "B")
    assert np.all(np.abs(x.a_hv["handlebar"] / kv.a_hv["handlebar"] - 1) > 0.01)    # the mounts matter
    P = np.tile(mounted.parameter_vector(), (2, 1))
    P[1, mounted.parameter_names.index("iso1_ky")] *= 1.3
    xb = mounted.exposure(rpm, SPEED, "B", params=P)
    for b in range(2):
        one = mounted.exposure(rpm, SPEED, "B", params=P[b])
        # the same solves batched and alone: the solve bound of the worst-conditioned point, 1e-9 here
        assert np.allclose(xb.a_hv["handlebar"][b], one.a_hv["handlebar"], rtol=1e-9, atol=0)
        assert np.allclose(xb.a_v[b], one.a_v, rtol=1e-9, atol=0)


def test_a_kelvin_voigt_mount_gives_exactly_the_numbers_without_it(tmp_path):
    kv = _config(tmp_path, 'mount = { model = "kelvin-voigt" }', 'mount_x = { model = "kelvin-voigt" }', "kv.toml")
    base = isoride.load("kaul2019")
    f = np.geomspace(0.5, 80.0, 200)
    P = np.tile(base.parameter_vector(), (3, 1))
    P[:, base.parameter_names.index("iso1_ky")] *= [0.8, 1.0, 1.2]
    assert np.array_equal(kv.psd(f, SPEED, "B").values, base.psd(f, SPEED, "B").values)
    assert np.array_equal(kv.psd(f, SPEED, "B", params=P, route="solve").values,
                          base.psd(f, SPEED, "B", params=P, route="solve").values)
    assert kv.comfort(SPEED, "B") == base.comfort(SPEED, "B")
    assert np.array_equal(kv.comfort(SPEED, "B", params=P, route="modal").total,
                          base.comfort(SPEED, "B", params=P, route="modal").total)
    a, b = kv.exposure(6000.0, SPEED, "B"), base.exposure(6000.0, SPEED, "B")
    assert (a.a_hv, a.a_v, a.a_w) == (b.a_hv, b.a_v, b.a_w)


@pytest.mark.parametrize("call", [
    lambda m, f, P: m.psd(f, SPEED, route="modal"),
    lambda m, f, P: m.psd(f, SPEED, params=P, route="c-modal"),
    lambda m, f, P: m.psd(f, SPEED, params=P, rms_only=True, route="modal"),
    lambda m, f, P: m.comfort(SPEED, params=P, route="modal"),
    lambda m, f, P: comfort_batch(m, P, SPEED, route="c-modal"),
    lambda m, f, P: m.exposure(6000.0, SPEED, route="modal"),
], ids=["psd", "psd-batch", "psd-rms", "comfort", "comfort_batch", "exposure"])
def test_routes_that_cannot_take_mounts_are_refused_naming_the_isolator_and_route(mounted, call):
    f = np.geomspace(1.0, 50.0, 5)
    P = np.tile(mounted.parameter_vector(), (2, 1))
    with pytest.raises(InputError, match=r"isolator 'front' has a frequency-dependent fractional mount .* "
                                         r"route '(c-)?modal' does not take: use route=\"solve\""):
        call(mounted, f, P)


def test_the_c_route_takes_the_mounts_or_refuses_them(mounted):
    """Route "c" either applies the mounts (then it agrees with "solve" as every route does, to
    1e-9 of each DOF's peak) or refuses in one line naming the isolator."""
    f = np.geomspace(0.5, 80.0, 100)
    ref = mounted.psd(f, SPEED, "B", route="solve").values
    try:
        got = mounted.psd(f, SPEED, "B", route="c").values
    except InputError as exc:
        assert "isolator 'front'" in str(exc) and "route 'c'" in str(exc) and "\n" not in str(exc)
    else:
        assert np.all(np.abs(got - ref) <= 2e-9 * ref.max(axis=0))      # |S| error: twice that of |H|
