"""The shipped rider model (models/kaul2019-rider.toml) against references built by hand: its
matrices and cushion outputs, the limit of a rigid cushion, the time response against the
frequency response, and the static sag under the rider's weight."""
import numpy as np
import pytest
from scipy.linalg import eigh

import isoride
from conftest import dof_vector as unit, c_compiler
from isoride.analysis.roads import Sinusoid
from isoride.analysis.static import G
from reference_assembly import assemble, assemble_with_extras

EPS = np.finfo(float).eps
MARGIN = 10.0                      # every allowance below is this many times its bound
SEAT = (-0.1, 0.25)                # m from the sprung CoM: where the shipped config puts the cushion
NO_C = pytest.mark.skipif(c_compiler() is None, reason="no C compiler on PATH: the C kernel cannot run")
C_STRICT = pytest.mark.filterwarnings("error::isoride.kernels.loader.CFallbackWarning")  # no silent NumPy


@pytest.fixture(scope="module")
def rider():
    return isoride.load("kaul2019-rider")


def by_hand(model, values=None):
    """M, C, K, Khat, Chat: the paper's bike at the rider model's values (tests/reference_assembly),
    plus the rider's mass on y_rider and the cushion, k a a^T and c a a^T with
    a = e_y_rider - e_y - x_seat e_theta (the rider's height over the seat point)."""
    v = model.config.values if values is None else values
    dofs = model.dofs
    M, C, K, Kh, Ch = assemble(model.topology, v)
    e = unit(dofs, y_rider=1.0)
    a = unit(dofs, y_rider=1.0, y=-1.0, theta=-v["cushion_x"])
    return (M + v["m_rider"] * np.outer(e, e), C + v["c_cushion"] * np.outer(a, a),
            K + v["k_cushion"] * np.outer(a, a), Kh, Ch)


def close_entries(got, want, name):
    """Entries are sums of at most a dozen products of three or four factors: each within
    ~16 eps of the sum of its terms' sizes, at most of max|A|. Allowed: 1e-12 relative and
    1e-13 of max|A| (over 10x that bound, 3.6e-15)."""
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13 * np.abs(want).max(), err_msg=name)


# --- matrices ---------------------------------------------------------------------------------
def test_the_shipped_rider_is_where_the_config_says(rider):
    v = rider.config.values
    assert rider.dofs[-1] == "y_rider" and rider.dof_units[-1] == "m"
    assert (v["cushion_x"], v["cushion_y"]) == SEAT == rider.seat
    assert (v["m_rider"], v["m"], v["k_cushion"]) == (50.0, 150.0, 49348.0)


@pytest.mark.parametrize("route", ["modal", pytest.param("c", marks=[NO_C, C_STRICT])])
def test_matrices_are_the_bike_plus_the_rider_on_the_cushion(rider, route):
    """model.matrices() (NumPy kernel; C kernel for "c"), one set and a batch, against the hand
    assembly; the generic assembly of a config's bodies (reference_assembly.assemble_extras)
    agrees with the one written here for the rider."""
    v = rider.config.values
    for name, got, want, generic in zip("M C K Khat Chat".split(), rider.matrices(route=route), by_hand(rider),
                                        assemble_with_extras(rider.topology, v)):
        close_entries(got, want, name)
        close_entries(generic, want, f"{name} (generic)")
    other = dict(v, m_rider=62.0, k_cushion=3.1e4, c_cushion=950.0, cushion_x=0.05, cushion_y=0.3, m=140.0)
    P = np.array([[s[n] for n in rider.parameter_names] for s in (v, other)])
    batch = rider.matrices(P, route=route)
    for b, values in enumerate((v, other)):
        for name, got, want in zip("M C K Khat Chat".split(), batch, by_hand(rider, values)):
            close_entries(got[b], want, f"{name}[{b}]")


def test_cushion_outputs_are_its_extension_and_force(rider):
    """cushion_defl = a . q and cushion_force = (k + i w c) a . q from the hand-assembled FRF.
    The extension is a difference of DOF responses (nearly equal below the cushion's 5 Hz),
    so its yardstick is sum |a_i| max |T|: each T_i of the solve is good to 1e-9 of max |T|
    (the routes' own bound), hence the allowance 1e-9 of that sum."""
    v = rider.config.values
    M, C, K, Kh, Ch = by_hand(rider)
    f = np.geomspace(0.3, 300.0, 25)
    w = 2 * np.pi * f
    T = np.array([np.linalg.solve(K - wk**2 * M + 1j * wk * C, Kh + 1j * wk * Ch) for wk in w])   # (N, n, 2)
    a = unit(rider.dofs, y_rider=1.0, y=-1.0, theta=-v["cushion_x"])
    defl = np.einsum("i,nij->nj", a, T)
    force = (v["k_cushion"] + 1j * w * v["c_cushion"])[:, None] * defl
    got = rider.transfer(f, inputs=["road_front", "road_rear"], outputs=["cushion_defl", "cushion_force"])
    scale = np.abs(a).sum() * np.abs(T).max(axis=1)                  # (N, 2)
    assert np.all(np.abs(got[:, 0] - defl) <= 1e-9 * scale)
    assert np.all(np.abs(got[:, 1] - force) <= 1e-9 * np.abs(v["k_cushion"] + 1j * w * v["c_cushion"])[:, None]
                  * scale)


# --- a rigid cushion --------------------------------------------------------------------------
def fixed_rider_hz(model):
    """Undamped frequencies of the bike with the rider's mass fixed to the frame at the seat
    point: the base matrices without y_rider, plus m_rider b b^T in M, b = e_y + x_seat e_theta
    (the rider has no fore-aft DOF, so the seat point's vertical motion is all it follows)."""
    v = model.config.values
    M, _, K, _, _ = assemble(model.topology, v)
    keep = [i for i, d in enumerate(model.dofs) if d != "y_rider"]
    M, K = M[np.ix_(keep, keep)], K[np.ix_(keep, keep)]
    b = unit([model.dofs[i] for i in keep], y=1.0, theta=v["cushion_x"])
    M = M + v["m_rider"] * np.outer(b, b)
    return np.sqrt(eigh(K, M, eigvals_only=True)) / (2 * np.pi)


def test_a_stiff_cushion_approaches_the_rider_fixed_at_the_seat(rider):
    """k_cushion x 1e5 and x 1e6 (the spec's ceiling of 1e11 N/m for a stiffness allows at most
    x 2e6; below x 1e5 the cushion's own mode still lies under the swing arm's 621 Hz). The
    undamped frequencies do not depend on the damping, which keeps its value.

    Physics: stiffening raises every eigenvalue towards the constrained one (Courant-Fischer),
    so the eight lower modes approach the fixed rider's from below, with an error A_k/s (1 +
    O((f_k / f_cushion)^2)) once the cushion's mode f_cushion is far above them; that mode
    grows as sqrt(s). Rounding: eigh(K, M) gives lambda_k to n eps lambda_max (after the
    Cholesky reduction), a relative n eps (f_max / f_k)^2 / 2 in frequency, for the model and
    for the reference alike: the floor below is MARGIN times their sum (1.3e-7 at x 1e6).
    Checked: at x 1e6 within 1e-6; the error falls tenfold from x 1e5 to x 1e6 within the
    O((f_k / f_cushion)^2) term and the floors; the ninth mode grows by sqrt(10)."""
    ref = fixed_rider_hz(rider)
    n = len(rider.dofs)
    k0 = rider.config.values["k_cushion"]
    errors, floors, second, top = {}, {}, {}, {}
    for s in (1e5, 1e6):
        f = rider.with_values(k_cushion=s * k0).modal().undamped_hz
        low, top[s] = f[:-1], f[-1]
        floor = MARGIN * n * EPS * ((top[s] / low) ** 2 + (ref[-1] / ref) ** 2) / 2
        assert np.all(low <= ref * (1 + floor)), (s, low, ref)           # from below
        e = (ref - low) / ref
        worst = int(np.argmax(e))
        errors[s], floors[s], second[s] = e[worst], floor[worst], (ref[worst] / top[s]) ** 2
    assert errors[1e6] <= 1e-6, errors
    ratio = errors[1e5] / errors[1e6]               # 10 (1 + O(second[1e5])), give or take the floors
    allowed = MARGIN * second[1e5] + floors[1e5] / errors[1e5] + floors[1e6] / errors[1e6]
    assert abs(ratio / 10 - 1) <= allowed, (ratio, allowed)
    # f_cushion^2 = s k0 (1/m_rider + a' M^-1 a) (1 + O(f_k^2 / f_cushion^2)): up by sqrt(10).
    np.testing.assert_allclose(top[1e6] / top[1e5], np.sqrt(10), rtol=MARGIN * (ref[-1] / top[1e5]) ** 2)


# --- time domain against frequency domain ----------------------------------------------------
def test_steady_sinusoidal_response_matches_the_frf(rider):
    """The paper's road (20 mm, 6 m, 17 m/s: 2.83 Hz), sampled at h = 1 / (400 f0), from rest;
    the steady state fitted over 12-14 s against 0.02 H(f0) of model.frf (wheelbase-filtered).

    time_response holds the road linear between samples, which passes the road frequency with
    the gain sinc^2(w h / 2) exactly (the hat function's spectrum; 1 - 2.1e-5 here) and folds
    the hold's images at f0 + k / h back onto f0 with weights (w h / 2)^2 / (pi k)^2 (sum over
    k != 0, both signs of w: (w h)^2 / 6), each times |T| there (front and rear) over |H(f0)|,
    bounded by its largest over |k| <= 3 (|T| falls above the modes). The transient left
    after 12 s is at most exp(-12 sigma) (sigma: the slowest modal decay, zeta w_n, 1.57/s),
    relative to the steady response it starts from. Allowed: MARGIN times their sum, per DOF."""
    road = Sinusoid(0.02, 6.0, 17.0)
    f0 = road.frequency_hz
    w, h = 2 * np.pi * f0, 1.0 / (400 * f0)
    t = np.arange(0.0, 14.0, h)
    r = rider.time_response(t, road)
    tail = t >= 12.0
    X = np.column_stack([np.sin(w * t[tail]), np.cos(w * t[tail])])
    coef, *_ = np.linalg.lstsq(X, r.displacement[tail], rcond=None)
    measured = coef[0] + 1j * coef[1]              # response = Im(A e^{i w t}): A = a_sin + i a_cos
    H = rider.frf([f0], speed=road.speed).values[0]
    want = np.sinc(w * h / (2 * np.pi)) ** 2 * road.amplitude * H

    images = np.sort(np.abs(f0 + np.array([-3, -2, -1, 1, 2, 3]) / h))
    T = np.abs(rider.frf(images).values).sum(axis=2)                 # (6, n): front + rear
    modes = rider.modal()
    sigma = np.min(modes.damping_ratio * 2 * np.pi * modes.undamped_hz)
    bound = (w * h) ** 2 / 6 * T.max(axis=0) / np.abs(H) + np.exp(-sigma * 12.0)
    err = np.abs(measured - want) / np.abs(want)
    assert np.all(err <= MARGIN * bound), (err, bound)
    # The hold's gain is seen: without it the response is 2.1e-5 off.
    assert np.all(np.abs(measured - road.amplitude * H) / np.abs(want) > 0.5 * (w * h) ** 2 / 12)


# --- statics ---------------------------------------------------------------------------------
def test_the_cushion_carries_the_riders_weight(rider):
    """Under gravity the cushion is compressed by m_rider g / k_cushion, with the force
    -m_rider g, and the tyres carry the whole weight, the rider's included. The sag solves
    K q = F, good to n cond(K) eps of max|q| (LAPACK's backward error; cond(K) = 6e4): a value
    read off q is good to that over its own size; allowed MARGIN times it (1e-8 for the
    cushion, a tenth of the largest sag)."""
    v = rider.config.values
    s = rider.static()
    q = s.displacement
    K = rider.matrices().K
    rel = lambda size: MARGIN * len(q) * np.linalg.cond(K) * EPS * np.abs(q).max() / abs(size)  # noqa: E731
    defl = -v["m_rider"] * G / v["k_cushion"]
    np.testing.assert_allclose(s.output("cushion_defl"), defl, rtol=rel(defl))
    np.testing.assert_allclose(s.output("cushion_force"), -v["m_rider"] * G, rtol=rel(defl))
    weight = G * (v["m"] + v["m_f"] + v["m_r"] + v["m_p"] + v["m_rider"])
    tyres = min(abs(q[rider.dofs.index("y_f")]), abs(q[rider.dofs.index("y_r")]))
    np.testing.assert_allclose(s.tyre_load.sum(), weight, rtol=rel(tyres))
