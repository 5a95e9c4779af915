"""Decoupling of the powertrain modes: kinetic-energy shares against closed forms, the powertrain
modes found by content through a veering, the idle firing margin by hand, the study quantities'
exact gradients against Richardson-extrapolated central differences, and the modal command's
text, JSON and CSV."""
import csv
import io
import json
import math

import numpy as np
import pytest

import isoride
from conftest import ROOT, cli
from isoride.analysis.decoupling import assign_modes, decoupling, idle_firing_hz
from isoride.analysis.modal import mac
from isoride.core.engine import parse_engine
from isoride.core.errors import ConfigError, InputError
from isoride.core.mechanism import POWERTRAIN
from isoride.kernels.system import LinearSystem
from isoride.studies.objectives import read_quantity

EPS = np.finfo(float).eps
SRC = "decoupling.toml"


@pytest.fixture(scope="module")
def kaul():
    return isoride.load("kaul2019")


def gamma(k):
    """Higham's gamma_k = k eps / (1 - k eps): the bound of k rounded operations."""
    return k * EPS / (1 - k * EPS)


def system(M, K, dofs=("a", "b")):
    M, K = np.asarray(M, float), np.asarray(K, float)
    n = len(dofs)
    return LinearSystem(M, 0.01 * K, K, np.zeros((n, 2)), np.zeros((n, 2)), dofs=dofs, wheelbase=1.0)


def share_rounding(M, K):
    """First-order bound on the rounding of every mode's kinetic-energy shares.

    The reduced problem A = L^-1 K L^-T (M = L L^T) is formed and solved with a backward error
    of at most n eps ||K|| / lambda_min(M); a mode's direction then moves by at most that over
    its eigenvalue gap (Davis-Kahan), and a share, phi_j (M phi)_j / (phi^T M phi), by at most
    4 cond(M) times that angle.
    """
    from scipy.linalg import eigh

    mass = np.linalg.eigvalsh(M)
    lam = eigh(K, M, eigvals_only=True)
    gap = np.min(np.abs(np.subtract.outer(lam, lam)) + np.diag(np.full(lam.size, np.inf)))
    backward = len(lam) * EPS * np.linalg.norm(K, 2) / mass[0]
    return 4 * mass[-1] / mass[0] * backward / gap


def mass_stiffness(model, p):
    M, _, K, *_ = model.matrices(p, route="solve")
    return M, K


# --- shares -------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["kaul2019", "kaul2019-rigid-body", "three-isolator"])
def test_shares_sum_to_one(name):
    model = isoride.load(name)
    d = model.decoupling()
    n = len(model.dofs)
    # each share is one quotient by the same computed sum: their sum is 1 to n + 1 roundings
    np.testing.assert_array_less(np.abs(d.energy_share.sum(axis=1) - 1),
                                 gamma(n + 1) * np.abs(d.energy_share).sum(axis=1))
    np.testing.assert_array_equal(d.energy_share, model.modal().energy_distribution)
    assert d.powertrain_dofs == tuple(x.name for x in model.topology.mechanism.body(POWERTRAIN).dofs)
    assert d.powertrain_motions == ("fore-aft", "bounce", "pitch")
    assert len(set(d.powertrain_modes)) == 3


def test_a_decoupled_system_puts_every_mode_in_its_own_dof():
    M, K = np.diag([2.0, 3.0]), np.diag([3000.0, 200.0])
    d = decoupling(system(M, K), powertrain=("a", "b"))
    bound = share_rounding(M, K)
    np.testing.assert_allclose(d.energy_share, [[0, 1], [1, 0]], rtol=0, atol=bound)     # b (5.03 Hz) is lower
    np.testing.assert_array_equal(d.powertrain_modes, [1, 0])
    np.testing.assert_allclose(d.powertrain_share, 1.0, rtol=0, atol=bound)
    np.testing.assert_allclose(d.powertrain_hz, np.sqrt([1500.0, 200.0 / 3]) / (2 * np.pi), rtol=4 * EPS)
    assert d.margin_hz is None and "LinearSystem" in d.note


def test_a_symmetric_coupled_system_shares_each_mode_equally():
    """Equal masses on equal springs, coupled by a third: modes (1, 1) and (1, -1), half the
    energy in each mass."""
    m, k, c = 3.0, 1e4, 2.5e3
    M, K = m * np.eye(2), np.array([[k + c, -c], [-c, k + c]])
    d = decoupling(system(M, K))
    np.testing.assert_allclose(d.energy_share, 0.5, rtol=0, atol=share_rounding(M, K))
    np.testing.assert_allclose(d.frequency_hz, np.sqrt([k / m, (k + 2 * c) / m]) / (2 * np.pi), rtol=8 * EPS)
    assert d.powertrain_dofs == () and d.powertrain_modes.shape == (0,)


def test_a_mass_and_stiffness_coupled_system_against_its_closed_form():
    """lambda solves det(K - l M) = 0, a quadratic; the first row of (K - l M) phi = 0 gives
    phi = (k12 - l m12, l m11 - k11); the shares are phi_j (M phi)_j / (phi^T M phi). Here one
    is negative: the coupling's energy is counted in both DOFs."""
    M, K = np.array([[1.0, 0.9], [0.9, 2.0]]), np.array([[400.0, 150.0], [150.0, 100.0]])
    a = M[0, 0] * M[1, 1] - M[0, 1] ** 2
    b = -(K[0, 0] * M[1, 1] + K[1, 1] * M[0, 0] - 2 * K[0, 1] * M[0, 1])
    c = K[0, 0] * K[1, 1] - K[0, 1] ** 2
    root = math.sqrt(b * b - 4 * a * c)
    lam = np.array([(-b - root) / (2 * a), (-b + root) / (2 * a)])
    want = []
    for l in lam:
        phi = np.array([K[0, 1] - l * M[0, 1], l * M[0, 0] - K[0, 0]])
        e = phi * (M @ phi)
        want.append(e / e.sum())
    d = decoupling(system(M, K), powertrain=("b", "a"))
    # the closed form's own rounding: a few operations on numbers of size |b| / a
    np.testing.assert_allclose(d.energy_share, want, rtol=0, atol=share_rounding(M, K) + gamma(16) * abs(b) / a)
    assert (np.asarray(want) < 0).any()
    np.testing.assert_allclose(d.frequency_hz, np.sqrt(lam) / (2 * np.pi), rtol=gamma(16) * abs(b) / a / lam[0])
    assert d.powertrain_dofs == ("a", "b")                                 # DOF order, whatever the order given
    np.testing.assert_array_equal(d.powertrain_modes, [1, 0])               # a's share 1.125 in the upper mode


def test_assign_modes_takes_the_modes_with_most_powertrain_energy():
    """A frame mode the powertrain rides along in (its share in one powertrain DOF the largest
    of that column) is not taken while a mode with more powertrain energy is left out."""
    share = np.array([[0.55, 0.40, 0.05],        # frame bounce, the powertrain along
                      [0.05, 0.35, 0.60],        # powertrain bounce and pitch, coupled
                      [0.10, 0.30, 0.60]])
    np.testing.assert_array_equal(assign_modes(share, [1, 2]), [1, 2])
    np.testing.assert_array_equal(assign_modes(share[None].repeat(3, 0), [1, 2]), [[1, 2]] * 3)
    np.testing.assert_array_equal(assign_modes(share, [2]), [1])
    with pytest.raises(InputError, match="powertrain must name distinct DOFs"):
        decoupling(system(np.eye(2), np.diag([1.0, 2.0])), powertrain=("a", "c"))


def test_the_powertrain_modes_are_those_that_strain_the_isolators(kaul):
    """A scattered kaul2019 set (tests/data/frame_mode_case.npz) whose 1.6 Hz bounce of the whole
    machine carries more powertrain kinetic energy than its 16.8 Hz pitch mode: the isolators'
    share of potential energy, checked against sum k_a (d_a phi)^2 over the isolators' axes (d_a
    the deflection output's row, another assembly than K's), picks 11.6, 13.2 and 16.8 Hz, and the study's powertrain_hz and
    firing_margin read the same modes. By kinetic energy alone the bounce would be taken."""
    import scipy.linalg

    from isoride.analysis.decoupling import isolator_energy_shares
    from isoride.studies.objectives import read_quantity

    data = np.load(ROOT / "tests" / "data" / "frame_mode_case.npz")
    assert list(data["names"]) == list(kaul.parameter_names)
    p = data["params"]
    d = decoupling(kaul, params=p)
    from isoride.analysis.transfer import signal_matrices

    M, _, K, *_ = kaul.matrices(p, route="solve")
    lam, phi = scipy.linalg.eigh(K, M)
    Cq = signal_matrices(kaul, p[None])[5][0]                          # each isolator axis' deflection row
    names = [sig.name for sig in kaul.outputs]
    strained = sum(p[kaul.parameter_names.index(f"iso{i}_k{a}")] * (Cq[names.index(f"iso{i}_d{a}")] @ phi) ** 2
                   for i in (1, 2) for a in "xy")
    want = strained / lam                                              # phi^T M phi = 1: phi^T K phi = lam
    np.testing.assert_allclose(isolator_energy_shares(kaul, p, phi), want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(d.isolator_share, want, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(d.powertrain_modes, [2, 3, 5])
    hz = np.sqrt(lam) / (2 * np.pi)                                    # eigh's, as the eigensolvers round
    np.testing.assert_allclose(d.powertrain_hz, hz[[2, 3, 5]], rtol=1e-12)
    np.testing.assert_allclose(hz[[2, 3, 5]], [11.6, 13.2, 16.8], atol=0.05)      # as the docstring has them
    assert d.isolator_share[0] < 0.02 and d.isolator_share[5] > 0.5
    kinetic = d.energy_share[:, [5, 6, 7]].sum(axis=1)
    assert kinetic[0] > kinetic[5]                                      # the old rule's pick
    np.testing.assert_array_equal(assign_modes(d.energy_share, [5, 6, 7]), [2, 0, 3])
    top = read_quantity(SRC, "q", {"quantity": "powertrain_hz", "which": "max"}, kaul)
    assert float(top.values(kaul, p[None])[0]) == pytest.approx(hz[5], rel=1e-12)
    margin = read_quantity(SRC, "q", {"quantity": "firing_margin"}, kaul)
    assert float(margin.values(kaul, p[None])[0]) == pytest.approx(d.margin_hz, abs=1e-9)
    # other DOFs given: the modes with most kinetic energy in them, as before (no isolators' share)
    np.testing.assert_array_equal(decoupling(kaul, powertrain=("y", "theta")).powertrain_modes, [0, 1])
    gamma_only = decoupling(kaul, powertrain="gamma")
    assert gamma_only.isolator_share is None and int(gamma_only.powertrain_modes[0]) == 4
    same = decoupling(kaul, params=p, powertrain=np.array(["gamma", "x_p", "y_p"]))     # the body's own, as an array
    np.testing.assert_array_equal(same.powertrain_modes, [2, 3, 5])


def test_the_powertrain_modes_follow_their_content_through_a_veering(kaul):
    """Stiffer isolators fore-aft (x1.5) lift the powertrain's fore-aft mode past its bounce mode:
    the two exchange places in the frequency order (a veering: the eigenvalues do not cross, the
    shapes swap). The assignment follows the shapes, as their MAC against the unperturbed modes
    says, not the index."""
    names = kaul.parameter_names
    P = np.tile(kaul.parameter_vector(), (2, 1))
    for n in ("iso1_kx", "iso2_kx"):
        P[1, names.index(n)] *= 1.5
    d, r = kaul.decoupling(params=P), kaul.modal(params=P)
    fore_aft, bounce = d.powertrain_motions.index("fore-aft"), d.powertrain_motions.index("bounce")
    hz = d.powertrain_hz
    assert hz[0, fore_aft] < hz[0, bounce] and hz[1, fore_aft] > hz[1, bounce]
    before, after = d.powertrain_modes
    for k in range(3):
        old = r.mode_shapes[0, before[k]][:, None]
        same = mac(old, r.mode_shapes[1, after[k]][:, None])[0, 0]
        by_index = mac(old, r.mode_shapes[1, before[k]][:, None])[0, 0]
        assert same > 0.5, (k, same)                                      # the same mode, by shape
        if k in (fore_aft, bounce):
            assert after[k] != before[k] and by_index < 0.5, (k, by_index)
    q = read_quantity(SRC, "objectives[0]", {"quantity": "decoupling", "mode": "fore-aft"}, kaul)
    bound = max(share_rounding(*mass_stiffness(kaul, p)) for p in P)
    np.testing.assert_allclose(q.values(kaul, P), d.powertrain_share[:, fore_aft], rtol=0, atol=2 * bound)


# --- the firing margin ----------------------------------------------------------------------------

def test_the_firing_margin_of_kaul2019_by_hand(kaul):
    """Idle 1300 rpm, one cylinder, four-stroke: firing 1300 / 120 Hz; limit that / sqrt(2); the
    powertrain modes: the three of model.modal() with the most kinetic energy in x_p, y_p, gamma."""
    assert (kaul.engine.layout, kaul.engine.idle_rpm) == ("single", 1300.0)
    modes = kaul.modal()
    pt = [kaul.dofs.index(n) for n in ("x_p", "y_p", "gamma")]
    top = np.argsort(-modes.energy_distribution[:, pt].sum(axis=1))[:3]
    highest = modes.undamped_hz[top].max()
    limit = 1300 / 120 / math.sqrt(2)
    d = kaul.decoupling()
    assert d.firing_hz == pytest.approx(1300 / 120, rel=2 * EPS)
    assert d.limit_hz == pytest.approx(limit, rel=4 * EPS)
    assert sorted(d.powertrain_modes) == sorted(top)
    assert abs(d.margin_hz - (limit - highest)) <= gamma(4) * (limit + highest)
    assert d.margin_hz < 0                          # the paper's mounts: every powertrain mode above 7.66 Hz
    q = read_quantity(SRC, "constraints[0]", {"quantity": "firing_margin", "min": "0 Hz"}, kaul)
    assert q.unit == "Hz"
    assert abs(q.values(kaul, kaul.parameter_vector()[None])[0] - d.margin_hz) <= gamma(4) * (limit + highest) \
        + highest * share_rounding(*mass_stiffness(kaul, kaul.parameter_vector()))


def test_the_firing_frequency_counts_the_layouts_cylinders(kaul):
    table = {**kaul.config.raw["engine"]}
    twin = parse_engine({**table, "layout": "twin-270"})
    assert idle_firing_hz(twin) == pytest.approx(2 * 1300 / 120, rel=2 * EPS)
    d = kaul.decoupling(engine=twin)
    assert d.firing_hz == idle_firing_hz(twin) and "2 cylinders" in d.note
    single = kaul.decoupling()
    assert abs(d.margin_hz - (single.margin_hz + single.limit_hz)) <= gamma(4) * (2 * d.limit_hz + d.margin_hz)
    orders_only = parse_engine({"layout": "table", "orders": [{"order": 0.5, "m": 0.02}]})
    with pytest.raises(ConfigError, match="names no cylinders"):
        idle_firing_hz(orders_only)
    d = kaul.decoupling(engine=orders_only)
    assert d.margin_hz is None and d.firing_hz is None and "names no cylinders" in d.note


def test_no_margin_without_an_engine_or_a_powertrain_of_its_own(kaul):
    d = isoride.load("three-isolator").decoupling()
    assert d.margin_hz is None and d.note == "the config has no [engine] table" and len(d.powertrain_modes) == 3
    r = kaul.rigid().decoupling()
    assert r.margin_hz is None and r.powertrain_dofs == () and "no DOFs of its own" in r.note
    assert "none: the powertrain has no DOFs of its own" in r.table()
    for table, key, words in [
            ({"quantity": "firing_margin"}, "objectives[0].quantity", r"needs the config's \[engine\]"),
            ({"quantity": "decoupling", "mode": "yaw"}, "objectives[0].mode", "must be one of"),
            ({"quantity": "decoupling"}, "objectives[0].mode", "missing")]:
        with pytest.raises(ConfigError, match=words) as exc:
            read_quantity(SRC, "objectives[0]", table, isoride.load("three-isolator"))
        assert exc.value.key == key
    with pytest.raises(ConfigError, match="needs an isolated powertrain"):
        read_quantity(SRC, "objectives[0]", {"quantity": "firing_margin"}, kaul.rigid())


# --- exact gradients --------------------------------------------------------------------------------

def _steps(model, p, h):
    """Steps by each parameter's scale: relative for positive kinds, of the design range otherwise."""
    return np.array([h * abs(v) if par.log else h * (par.bounds[1] - par.bounds[0])
                     for v, par in zip(p, model.parameters)])


def _value_rounding(q, model, p):
    """Bound on the rounding of one value: the share's (share_rounding), or the margin's: the
    highest mode's n eps ||K|| / lambda_min(M) on w^2 (Weyl) over d(w^2)/df = 8 pi^2 f, and four
    roundings of the limit, the root and the difference."""
    M, K = mass_stiffness(model, p)
    if q.kind == "decoupling":
        return share_rounding(M, K)
    d = model.decoupling(params=p)
    f = d.powertrain_hz.max()
    return len(model.dofs) * EPS * np.linalg.norm(K, 2) / np.linalg.eigvalsh(M)[0] / (8 * np.pi**2 * f) \
        + gamma(4) * (d.limit_hz + f)


TABLES = [{"quantity": "decoupling", "mode": "fore-aft"}, {"quantity": "decoupling", "mode": "bounce"},
          {"quantity": "decoupling", "mode": "pitch"}, {"quantity": "firing_margin"}]


@pytest.mark.parametrize("table", TABLES, ids=lambda t: t.get("mode", t["quantity"]))
def test_exact_gradients_against_richardson_central_differences(kaul, table):
    q = read_quantity(SRC, "objectives[0]", table, kaul)
    assert q.smooth
    rng = np.random.default_rng(3)
    p0 = kaul.parameter_vector()
    off = p0 * (1 + 0.05 * rng.uniform(-1, 1, p0.size))
    for p in (p0, kaul.check_params(np.where([par.log for par in kaul.parameters], off, p0))):
        idx = list(range(p.size))
        value, grad = q.gradient(kaul, p, idx)
        delta = _value_rounding(q, kaul, p)
        assert abs(value - q.values(kaul, p[None])[0]) <= 2 * delta
        h = _steps(kaul, p, 1e-3)
        X = np.concatenate([p + s * np.diag(h) for s in (1, -1, 0.5, -0.5, 0.25, -0.25)])
        v = q.values(kaul, X).reshape(6, p.size)
        d1, d2, d4 = ((v[2 * i] - v[2 * i + 1]) / (2 * h / 2**i) for i in range(3))
        r1, r2 = (4 * d2 - d1) / 3, (4 * d4 - d2) / 3            # Richardson: truncation O(h^4)
        # r2's truncation is |r1 - r2| / 15 to leading order (taken whole); its rounding 3 delta / (h / 2)
        tol = np.abs(r1 - r2) + 6 * delta / h + 4 * delta * np.abs(grad)
        assert np.all(np.abs(grad - r2) <= tol), np.max(np.abs(grad - r2) / tol)
        assert np.abs(grad * h).max() > 1e3 * delta                # the check has something to see


# --- the modal command -------------------------------------------------------------------------------

def test_the_modal_command_prints_json_and_csv_with_the_decoupling(kaul, capsys, tmp_path):
    modes, d = kaul.modal(), kaul.decoupling()
    rc, out, err = cli(capsys, "modal", "kaul2019")
    assert rc == 0, err
    assert out.startswith(modes.table() + "\n\n")                     # the modal table as it was
    lines = out.splitlines()
    for k, (dof, motion) in enumerate(zip(d.powertrain_dofs, d.powertrain_motions)):
        row = next(ln for ln in lines if ln.startswith(f"{motion} ({dof})")).split()
        assert int(row[2]) == d.powertrain_modes[k] + 1 and row[3] == f"{d.powertrain_hz[k]:.3f}"
        assert row[4] == f"{100 * d.powertrain_share[k]:.1f}"
    assert f"Firing margin: {d.margin_hz:.3f} Hz" in out and f"{d.limit_hz:.3f} Hz" in out

    rc, out, err = cli(capsys, "modal", "kaul2019", "--json", "--csv", str(tmp_path / "m.csv"))
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["undamped_hz"] == modes.undamped_hz.tolist()
    dec = doc["decoupling"]
    assert dec["margin_hz"] == d.margin_hz and dec["units"]["margin_hz"] == "Hz"
    assert [e["dof"] for e in dec["powertrain"]] == list(d.powertrain_dofs)
    assert [e["mode"] for e in dec["powertrain"]] == (d.powertrain_modes + 1).tolist()
    assert [e["share"] for e in dec["powertrain"]] == d.powertrain_share.tolist()
    assert dec["units"]["powertrain"] == {"frequency_hz": "Hz", "share": "1", "other_share": "1"}
    rows = list(csv.reader(io.StringIO((tmp_path / "m.csv").read_text(encoding="utf-8"))))
    header = rows[0]
    assert header[:len(modes.csv_rows()[0])] == modes.csv_rows()[0]
    for k, dof in enumerate(d.powertrain_dofs):
        col = [float(r[header.index(f"intended_{dof} (1)")]) for r in rows[1:]]
        assert col[d.powertrain_modes[k]] == d.powertrain_share[k]
        assert sum(math.isnan(x) for x in col) == len(kaul.dofs) - 1
