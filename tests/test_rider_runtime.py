"""Every analysis on a model with an added body (kaul2019-rider): gravity from the mechanism's
unit lift, comfort measured on the rider, and each command of the CLI."""
import json

import numpy as np
import pytest
import scipy.linalg

import isoride
from conftest import c_compiler, cli
from isoride.analysis.comfort import FACTORS, comfort, weighting
from isoride.analysis.static import G, gravity_load, unit_lift
from isoride.analysis.transfer import signal_matrices, signal_names
from isoride.core.errors import InputError

EPS = np.finfo(float).eps
PAPER_VERTICAL = ("y", "y_f", "y_r", "y_p")       # the vertical DOFs of the paper's motorcycle


def gamma(k):
    """Higham's gamma_k = k eps / (1 - k eps): the bound of k rounded operations."""
    return k * EPS / (1 - k * EPS)


@pytest.fixture(scope="module")
def rider():
    return isoride.load("kaul2019-rider")


# --- gravity ------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["kaul2019", "kaul2019-rigid", "kaul2019-rigid-body", "three-isolator"])
def test_unit_lift_is_the_paper_bikes_vertical_dofs(name):
    """On the paper's topologies the mechanism's unit lift is 1 on y, y_f, y_r, y_p and 0
    elsewhere, so the gravity load is the same numbers as before."""
    model = isoride.load(name)
    old = np.array([1.0 if d in PAPER_VERTICAL else 0.0 for d in model.dofs])
    np.testing.assert_array_equal(unit_lift(model), old)
    M = model.matrices().M
    np.testing.assert_array_equal(gravity_load(M, unit_lift(model)), -G * M @ old)


def test_gravity_on_the_rider_is_its_weight(rider):
    """The rider's row of M holds its mass alone, so its gravity load is -m_rider g exactly; the
    lift's kinetic measure t^T M t is the total mass (sums of n products: gamma_n of it)."""
    v = rider.config.values
    M = rider.matrices().M
    t = unit_lift(rider)
    assert t[rider.dofs.index("y_rider")] == 1.0
    F = gravity_load(M, t)
    assert F[rider.dofs.index("y_rider")] == -G * v["m_rider"]
    total = v["m"] + v["m_f"] + v["m_r"] + v["m_p"] + v["m_rider"]
    n = len(t)
    np.testing.assert_allclose(t @ M @ t, total, rtol=2 * gamma(n))


def test_the_static_cushion_force_is_the_riders_weight(rider):
    """The cushion is all that holds the rider: its force (output row Cq_r) is the rider's row of
    K q, which the static solve K q = F makes -m_rider g. LU with partial pivoting solves
    (K + dK) q = F with |dK| <= gamma_3n |L||U| (Higham, Thm. 9.4), so the rider's row misses F_r
    by (gamma_3n |L||U| |q|)_r; evaluating Cq_r q adds gamma_n |Cq_r| |q|, Cq_r differing from K_r
    by rounding adds eps |K_r| |q|, and F_r = -g m_rider is rounded once."""
    v = rider.config.values
    s = rider.static()
    q = s.displacement
    mats = signal_matrices(rider, rider.parameter_vector())
    K, Cq = mats[2], mats[5]
    r = rider.dofs.index("y_rider")
    row = Cq[signal_names(rider, "output").index("cushion_force")]
    np.testing.assert_allclose(row, K[r], rtol=EPS, atol=0)
    P, L, U = scipy.linalg.lu(K)
    n = len(q)
    weight = G * v["m_rider"]
    bound = (gamma(3 * n) * (np.abs(P @ L) @ np.abs(U) @ np.abs(q))[r] + gamma(n) * np.abs(row) @ np.abs(q)
             + EPS * np.abs(K[r]) @ np.abs(q) + EPS * weight)
    assert abs(s.output("cushion_force") + weight) <= bound
    assert s.to_dict()["units"]["displacement"] == list(rider.dof_units)


# --- comfort at the rider -----------------------------------------------------------------------

def test_comfort_at_the_rider_by_hand(rider):
    """a_w vertical at the rider: its acceleration FRF by a solve per frequency of
    Z = K - w^2 M + i w C, the rear input delayed by p/V, on ISO 8608 class A
    (Gd = 16e-6 m^3 (n/0.1)^-2, G_z = Gd(f/V)/V), Wk-weighted, trapezoid over the grid; the
    fore-aft and pitch axes stay the seat's. Both sides solve the same systems: their relative
    forward error is at most n eps cond(Z) each, twice that in |h|^2."""
    v, speed = rider.config.values, 20.0
    f = np.geomspace(0.5, 80.0, 1000)
    w = 2 * np.pi * f
    M, C, K, Kh, Ch = rider.matrices()
    Z = K[None] - (w**2)[:, None, None] * M[None] + 1j * w[:, None, None] * C[None]
    T = np.linalg.solve(Z, Kh[None] + 1j * w[:, None, None] * Ch[None])
    i = rider.dofs.index("y_rider")
    h = -(w**2) * (T[:, i, 0] + T[:, i, 1] * np.exp(-1j * w * v["p"] / speed))
    Gz = 16e-6 * (f / speed / 0.1) ** -2.0 / speed
    y = np.abs(weighting("Wk", f)) ** 2 * np.abs(h) ** 2 * Gz
    aw = np.sqrt(np.sum((y[1:] + y[:-1]) / 2 * np.diff(f)))

    at_rider = comfort(rider, speed, "A", f_hz=f, at="y_rider")
    at_seat = comfort(rider, speed, "A", f_hz=f)
    rtol = 4 * len(rider.dofs) * EPS * np.linalg.cond(Z).max()
    np.testing.assert_allclose(at_rider.weighted_rms["vertical"], aw, rtol=rtol)
    for axis in ("fore-aft", "pitch"):
        assert at_rider.weighted_rms[axis] == at_seat.weighted_rms[axis]
    total = np.sqrt(sum((FACTORS[a] * at_rider.weighted_rms[a]) ** 2 for a in FACTORS))
    np.testing.assert_allclose(at_rider.total, total, rtol=4 * EPS)
    assert at_rider.at == "y_rider" and at_rider.to_dict()["at"] == "y_rider" and at_seat.at == "seat"
    # On the cushion the rider is isolated from the seat's vertical acceleration above its 5 Hz.
    assert at_rider.weighted_rms["vertical"] < at_seat.weighted_rms["vertical"]


def test_comfort_at_names_the_same_acceleration_alike(rider):
    """A DOF and its _acc output are one acceleration, the seat and seat_ay another: equal numbers.
    A batch gives each set's single-set value: on the "solve" route both solve each set's systems
    alone, the same operations."""
    f = np.geomspace(0.5, 80.0, 200)
    one = lambda at, **kw: comfort(rider, 20.0, "B", f_hz=f, at=at, **kw)  # noqa: E731
    assert one("y_rider").to_dict() | {"at": None} == one("y_rider_acc").to_dict() | {"at": None}
    assert one("seat_ay").weighted_rms == one(None).weighted_rms == one("seat").weighted_rms
    p = rider.parameter_vector()
    P = np.stack([p, p])
    P[1, rider.parameter_names.index("k_cushion")] *= 1.5
    batch = one("y_rider", params=P, route="solve")
    assert batch.at == "y_rider"
    np.testing.assert_array_equal(batch.total, [one("y_rider", params=q, route="solve").total for q in P])


@pytest.mark.parametrize("at", ["x_r", "theta", "seat_ax", "cushion_force", "rider", 3])
def test_comfort_at_refuses_what_is_no_vertical_acceleration(rider, at):
    with pytest.raises(InputError, match="vertical"):
        comfort(rider, 20.0, "A", at=at)


# --- the API and the CLI on the rider model -----------------------------------------------------

def test_static_and_state_space_carry_the_rider(rider):
    s = rider.static()
    assert s.dofs == rider.dofs and len(s.displacement) == len(rider.dofs)
    ss = rider.state_space(library="scipy", outputs=["y_rider_acc", "cushion_force"], inputs=["road_front"])
    assert ss.A.shape == (2 * len(rider.dofs),) * 2 and ss.C.shape[0] == 2


CLI = {   # command line, and what its text shows of the rider
    "modal": (["modal", "kaul2019-rider"], "rider's upper body"),
    "frf": (["frf", "kaul2019-rider", "--points", "50"], "y_rider:"),
    "psd": (["psd", "kaul2019-rider", "--points", "50"], "y_rider "),
    "transfer": (["transfer", "kaul2019-rider", "--points", "50", "--input", "road_front",
                  "--output", "y_rider_acc,cushion_force"], "cushion_force / road_front"),
    "time": (["time", "kaul2019-rider", "--duration", "0.5"], "y_rider:"),
    "comfort": (["comfort", "kaul2019-rider", "--at", "y_rider"], "at y_rider (vertical)"),
    "engine": (["engine", "kaul2019-rider", "--rpm", "2000:9000:8"], "frame"),
    "compare": (["compare", "kaul2019-rider"], "y_rider "),
    "sweep": (["sweep", "kaul2019-rider", "--vary", "k_cushion=0.8x:1.2x:3", "--points", "20", "--workers", "1",
               "--comfort"], "lowest rms y_rider"),
}


@pytest.mark.parametrize("command", list(CLI))
def test_each_command_runs_on_the_rider_model(capsys, command):
    argv, shown = CLI[command]
    rc, out, err = cli(capsys, *argv)
    assert rc == 0, err
    assert shown in out, out


def test_cli_comfort_at_the_rider_is_the_api(capsys, rider):
    rc, out, err = cli(capsys, "comfort", "kaul2019-rider", "--speed", "15", "--at", "y_rider", "--json")
    assert rc == 0, err
    assert json.loads(out) == json.loads(json.dumps(comfort(rider, 15.0, "A", at="y_rider").to_dict()))
    rc, out, err = cli(capsys, "comfort", "kaul2019-rider", "--at", "x_r")
    assert rc == 2 and "not a vertical motion" in err


@pytest.mark.slow
def test_report_on_the_rider_model(capsys, tmp_path):
    rc, out, err = cli(capsys, "report", "kaul2019-rider", "--out", str(tmp_path / "report"))
    assert rc == 0, err
    page = (tmp_path / "report" / "index.html").read_text(encoding="utf-8")
    assert "vertical at y_rider" in page
    added = sorted(p.name for p in (tmp_path / "report").glob("fig*_added_*.png"))
    assert [n.split("_", 1)[1] for n in added] == ["added_transmissibility.png", "added_time.png", "added_psd.png"]


@pytest.mark.slow
@pytest.mark.skipif(c_compiler() is None, reason="no C compiler on PATH: the FMU cannot be built")
def test_fmu_of_the_rider_model(capsys, tmp_path):
    rc, out, err = cli(capsys, "fmu", "kaul2019-rider", "--out", str(tmp_path / "rider.fmu"))
    assert rc == 0, err
    assert (tmp_path / "rider.fmu").stat().st_size > 0
