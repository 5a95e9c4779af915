"""Engine excitation, statics and mode character: slider-crank forces against a numerical
differentiation of the exact piston motion, engine response against the transfer functions,
static sag against K^-1 of a hand-assembled gravity load, bad tables, the CLI."""
import json

import numpy as np
import pytest

from conftest import ISORIDE, ROOT, random_values, run
from reference_assembly import assemble, assemble_outputs
from isoride.analysis.engine import cylinders, peak_magnitude, shaking_force, shaking_orders
from isoride.analysis.modal import modal
from isoride.core.engine import LAYOUTS, parse_engine
from isoride.core.errors import ConfigError, InputError
from isoride.core.units import parse_quantity
from isoride.kernels.system import LinearSystem
from isoride.model import load

G = 9.80665
BASE = {"reciprocating_mass": "0.45 kg", "rotating_mass": "0.12 kg", "crank_radius": "33 mm",
        "conrod_length": "118 mm", "cylinder_angle": "25 deg", "crank_position": ["50 mm", "-70 mm"],
        "counterweight": 0.3}


def _exact_positions(spec, phi):
    """Piston (along its axis, exact slider-crank) and crank-pin positions of every cylinder."""
    s = 1.0 if spec.rotation == "forward" else -1.0
    r, l = spec.crank_radius, spec.conrod_length
    cyl = cylinders(spec)
    psi1 = cyl[0][0]
    out = []
    for psi, delta in cyl:
        phik = phi + delta - s * (psi - psi1)
        x = r * np.cos(phik) + np.sqrt(l**2 - (r * np.sin(phik)) ** 2)      # crank axis to piston pin
        a = psi1 + s * (phi + delta)
        out.append((x[:, None] * np.array([np.sin(psi), np.cos(psi)]),
                    r * np.stack([np.sin(a), np.cos(a)], axis=-1)))
    return out


@pytest.mark.parametrize("layout", [x for x in LAYOUTS if x != "table"])
@pytest.mark.parametrize("rotation", ["forward", "backward"])
def test_slider_crank_forces_match_differentiated_piston_motion(layout, rotation):
    spec = parse_engine({**BASE, "layout": layout, "rotation": rotation})
    rpm = 6000.0
    w = 2 * np.pi * rpm / 60
    t = np.linspace(0, 2 * 60 / rpm, 401)
    h = 1e-4 / w
    acc = lambda fn: (fn(t + h) - 2 * fn(t) + fn(t - h)) / h**2  # noqa: E731  (d^2/dt^2)
    F = np.zeros((t.size, 2))
    pins = 1 if layout == "v-twin-90" else len(cylinders(spec))      # a V-twin's rods share one pin
    for k in range(len(cylinders(spec))):
        piston = lambda tt, k=k: _exact_positions(spec, w * tt)[k][0]  # noqa: E731
        pin = lambda tt, k=k: _exact_positions(spec, w * tt)[k][1]     # noqa: E731
        F -= spec.reciprocating_mass * acc(piston)
        if k < pins:
            F -= (spec.rotating_mass - spec.counterweight * spec.reciprocating_mass) * acc(pin)
    got = shaking_force(spec, t, rpm)
    lam = spec.crank_ratio
    # the series keeps orders 1 and 2: the exact series adds lambda^3/4 (cos 2phi - cos 4phi) + ...
    # per cylinder, so the gap stays below lambda^3/2 m r w^2 (plus O(lambda^5))
    bound = 0.6 * len(cylinders(spec)) * spec.reciprocating_mass * spec.crank_radius * w**2 * lam**3
    assert np.max(np.abs(got[:, :2] - F)) < bound
    assert np.max(np.abs(F)) > 10 * bound                       # the comparison is not empty
    dx, dy = spec.crank_position
    np.testing.assert_allclose(got[:, 2], dx * got[:, 1] - dy * got[:, 0], atol=1e-9 * np.abs(got).max())


def test_single_cylinder_orders_against_the_closed_form():
    spec = parse_engine({**BASE, "layout": "single", "counterweight": 0.0, "rotating_mass": 0.0,
                         "cylinder_angle": "0 deg", "crank_position": [0, 0]})
    orders, a = shaking_orders(spec)
    m, r, lam = spec.reciprocating_mass, spec.crank_radius, spec.crank_ratio
    np.testing.assert_array_equal(orders, [1.0, 2.0])
    np.testing.assert_allclose(a[:, 1], [m * r, m * r * lam], rtol=1e-12)          # along the vertical axis
    np.testing.assert_allclose(a[:, [0, 2]], 0, atol=1e-15)
    # 50 % overbalance turns the primary into a rotating force of half the magnitude
    half = shaking_orders(parse_engine({**BASE, "layout": "single", "counterweight": 0.5, "rotating_mass": 0.0}))[1]
    np.testing.assert_allclose(peak_magnitude(half[0, 0], half[0, 1]), 0.5 * m * r, rtol=1e-12)
    np.testing.assert_allclose(abs(half[0, 0]), abs(half[0, 1]), rtol=1e-12)


def test_layout_resultants_from_the_balance_notes():
    m, r = 0.45, 0.033
    lam = 33 / 118
    amp = {lay: shaking_orders(parse_engine({**BASE, "layout": lay, "counterweight": 0.0, "rotating_mass": 0.0}))[1]
           for lay in ("single", "twin-180", "twin-270", "twin-360", "v-twin-90")}
    mag = {k: peak_magnitude(v[:, 0], v[:, 1]) for k, v in amp.items()}
    np.testing.assert_allclose(mag["twin-360"], 2 * mag["single"], rtol=1e-12)
    np.testing.assert_allclose(mag["twin-180"], [0, 2 * m * r * lam], atol=1e-15)
    np.testing.assert_allclose(mag["twin-270"], [np.sqrt(2) * m * r, 0], atol=1e-15)
    np.testing.assert_allclose(mag["v-twin-90"], [m * r, np.sqrt(2) * lam * m * r], atol=1e-15)
    v = amp["v-twin-90"]
    np.testing.assert_allclose(abs(v[0, 0]), abs(v[0, 1]), rtol=1e-12)       # primary: rotating
    bisector = np.radians(25)                                                 # secondary: across it
    np.testing.assert_allclose(np.sin(bisector) * v[1, 0] + np.cos(bisector) * v[1, 1], 0, atol=1e-15)
    bal = shaking_orders(parse_engine({**BASE, "layout": "single", "primary_balancer": 1.0, "secondary_balancer": 0.25}))[1]
    np.testing.assert_allclose(bal[0], 0, atol=1e-15)
    np.testing.assert_allclose(bal[1], 0.75 * amp["single"][1], rtol=1e-12)   # order 2: no counterweight part


def test_a_v_twins_shared_pin_takes_its_counterweight_once():
    """The 90-degree V-twin's two cylinders share one pin: its primary, a rotating force of one
    cylinder's m r w^2, is cancelled by a counterweight of one cylinder's reciprocating mass
    (beta = 1), and a rotating mass on the pin adds m_rot r w^2 once (the closed forms of
    docs/engine.md; counting the pin per cylinder gave beta = 1/2 and 2 m_rot r w^2)."""
    m, r = 0.45, 0.033
    orders = lambda **v: shaking_orders(parse_engine({**BASE, "layout": "v-twin-90", **v}))[1]  # noqa: E731
    np.testing.assert_allclose(orders(counterweight=1.0, rotating_mass=0.0)[0], 0, atol=1e-15)
    half = orders(counterweight=0.5, rotating_mass=0.0)[0]
    np.testing.assert_allclose(peak_magnitude(half[0], half[1]), 0.5 * m * r, rtol=1e-12)
    pin = orders(counterweight=1.0, rotating_mass="2 kg", reciprocating_mass="0 kg")[0]
    np.testing.assert_allclose(peak_magnitude(pin[0], pin[1]), 2.0 * r, rtol=1e-12)
    assert abs(abs(pin[0]) - abs(pin[1])) <= 1e-15                     # rotating with the pin
    # a 360-degree twin has a pin per cylinder: at beta = 1/2 each turns its cylinder's primary into
    # a rotating force of half its size, together one of m r w^2
    twin = shaking_orders(parse_engine({**BASE, "layout": "twin-360", "counterweight": 0.5, "rotating_mass": 0.0}))[1]
    np.testing.assert_allclose(peak_magnitude(twin[0, 0], twin[0, 1]), m * r, rtol=1e-12)
    np.testing.assert_allclose(abs(twin[0, 0]), abs(twin[0, 1]), rtol=1e-12)


def test_engine_response_equals_transfer_times_the_order_forces():
    model = load("kaul2019")
    spec = model.engine
    rpm = np.linspace(spec.idle_rpm, spec.redline_rpm, 9)
    r = model.engine_response(rpm)
    orders, a = shaking_orders(spec)
    w2 = (2 * np.pi * rpm / 60) ** 2
    for k, order in enumerate(orders):
        H = model.transfer(order * rpm / 60, inputs=["engine_fx", "engine_fy", "engine_m"])
        np.testing.assert_allclose(r.values[:, k], H @ (a[k] * 1.0) * w2[:, None], rtol=1e-12)
    fx, fy = r.output("frame_fx"), r.output("frame_fy")
    # peak magnitude of the force ellipse, against a sampled cycle: |F|^2 = P + |Q| cos(2 th + phi),
    # so the largest sample falls short of the peak by at most (pi / 20000)^2 = 2.5e-8 of it
    th = np.linspace(0, 2 * np.pi, 20001)[:, None, None]
    sampled = np.max(np.hypot((fx * np.exp(1j * th)).real, (fy * np.exp(1j * th)).real), axis=0)
    np.testing.assert_allclose(r.frame_force, sampled, rtol=1e-6)
    np.testing.assert_allclose(r.transmissibility, r.frame_force / peak_magnitude(a[:, 0] * w2[:, None], a[:, 1] * w2[:, None]),
                               rtol=1e-12)
    rigid = model.rigid().engine_response(rpm, outputs=["frame_fx", "frame_fy"])
    assert rigid.values.shape == (9, 2, 2)
    assert np.all(rigid.frame_force[-1] > r.frame_force[-1])      # isolation at redline


def test_user_order_table_adds_to_the_built_in_orders():
    spec = parse_engine({**BASE, "layout": "twin-270",
                         "orders": [{"order": 0.5, "m": [0.02, "90 deg"]}, {"order": 1, "fx": 0.001}]})
    base = shaking_orders(parse_engine({**BASE, "layout": "twin-270"}))[1]
    orders, a = shaking_orders(spec)
    np.testing.assert_array_equal(orders, [0.5, 1.0, 2.0])
    np.testing.assert_allclose(a[0], [0, 0, 0.02j], atol=1e-15)
    np.testing.assert_allclose(a[1], base[0] + [0.001, 0, 0], rtol=1e-12)
    table = parse_engine({"orders": [{"order": 0.5, "m": 0.01}]})
    assert table.layout == "table"
    np.testing.assert_allclose(shaking_orders(table)[1], [[0, 0, 0.01]])


@pytest.mark.parametrize("table, key", [
    ({"layout": "inline-4"}, "engine.layout"),
    ({"layout": "single", "crank_radius": "30 mm", "conrod_length": "100 mm"}, "engine.reciprocating_mass"),
    ({**BASE, "layout": "single", "crank_radius": "3 kg"}, "engine.crank_radius"),
    ({**BASE, "layout": "single", "conrod_length": "20 mm"}, "engine.conrod_length"),
    ({**BASE, "layout": "single", "primary_balancer": 1.5}, "engine.primary_balancer"),
    ({**BASE, "layout": "single", "idle_rpm": 9000, "redline_rpm": 8000}, "engine.redline_rpm"),
    ({**BASE, "layout": "single", "bore": "70 mm"}, "engine.bore"),
    ({**BASE, "layout": "single", "rotation": "clockwise"}, "engine.rotation"),
    ({"layout": "table"}, "engine.orders"),
    ({"orders": [{"order": 0.5, "m": [1, 2, 3]}]}, "engine.orders[0].m"),
    ({"orders": [{"fx": 1.0}]}, "engine.orders[0].order"),
])
def test_bad_engine_tables_get_one_clear_error(table, key):
    with pytest.raises(ConfigError) as err:
        parse_engine(table, "bike.toml")
    assert str(err.value).startswith(f"bike.toml: {key}: ")


def test_no_engine_table_and_bad_rpm():
    model = load("kaul2019-rigid-body")
    with pytest.raises(ConfigError, match=r"engine: the config has no \[engine\] table"):
        model.engine_response([3000.0])
    with pytest.raises(InputError, match="rpm"):
        load("kaul2019").engine_response([-1.0])


def _gravity_by_hand(top, v):
    """Weights of the bodies as generalised forces, written body by body."""
    dofs = list(top.dofs)
    F = np.zeros(len(dofs))
    F[dofs.index("y")] -= v["m"] * G
    F[dofs.index("y_f")] -= v["m_f"] * G
    F[dofs.index("y_r")] -= v["m_r"] * G
    if top.isolated:
        F[dofs.index("y_p")] -= v["m_p"] * G
    else:                                   # at the powertrain CoM, d from the sprung CoM
        dx = v["d_x"] if top.has_cg_offset else 0.0
        F[dofs.index("y")] -= v["m_p"] * G
        F[dofs.index("theta")] -= v["m_p"] * G * dx
    return F


@pytest.mark.parametrize("config", ["kaul2019", "three-isolator", "kaul2019-rigid-body"])
@pytest.mark.parametrize("rigid", [False, True])
def test_static_sag_against_k_inverse_of_the_gravity_load(config, rigid, rng):
    model = load(config)
    model = model.rigid() if rigid else model
    top = model.topology
    for _ in range(2):
        v = random_values(top, rng)
        p = np.array([v[n] for n in top.parameter_names])
        s = model.static(params=p)
        _, _, K, _, _ = assemble(top, v)
        q = np.linalg.solve(K, _gravity_by_hand(top, v))
        np.testing.assert_allclose(s.displacement, q, rtol=1e-9, atol=1e-12 * np.abs(q).max())
        _, rows = assemble_outputs(top, v)
        for i in range(1, top.n_isolators + 1):
            defl = [rows[f"iso{i}_d{a}"]["Cq"] @ q for a in "xy"]
            np.testing.assert_allclose(s.isolator_deflection[i - 1], defl, rtol=1e-8, atol=1e-13)
            np.testing.assert_allclose(s.isolator_force[i - 1], [v[f"iso{i}_kx"] * defl[0], v[f"iso{i}_ky"] * defl[1]],
                                       rtol=1e-8, atol=1e-9)
        total = G * (v["m"] + v["m_f"] + v["m_r"] + v["m_p"])
        np.testing.assert_allclose(s.tyre_load.sum(), total, rtol=1e-9)   # the tyres carry the weight


def test_paper_kinematics_moves_the_tyre_loads_by_the_isolators_horizontal_moment():
    """docs/engine.md: under paper kinematics the moment of the isolators' horizontal forces,
    sum y_i F_ix, never reaches the frame, so the front tyre carries it over the wheelbase less
    than the rigid twin's lever rule (20.8 N on kaul2019); with rigid-body kinematics the isolated
    model's tyre loads are its rigid twin's. Solves of K q = F: 1e-9 of the weight."""
    paper = load("kaul2019")
    s, r = paper.static(), paper.rigid().static()
    F = np.asarray(s.isolator_force)
    ys = [iso["position"][1] for iso in paper.config.raw["isolators"]]
    y = [parse_quantity(v, "m") for v in ys]
    moment = sum(y[i] * F[i, 0] for i in range(len(y)))
    wheelbase = paper.parameter_vector()[paper.parameter_names.index("p")]
    weight = s.tyre_load.sum()
    np.testing.assert_allclose(s.tyre_load - r.tyre_load, [-moment / wheelbase, moment / wheelbase],
                               rtol=0, atol=1e-9 * weight)
    assert moment / wheelbase == pytest.approx(20.8, abs=0.05)
    body = load("kaul2019-rigid-body")
    np.testing.assert_allclose(body.static().tyre_load, body.rigid().static().tyre_load, rtol=0, atol=1e-9 * weight)


def test_static_extra_load_and_frame_force_balance():
    """A drive-torque reaction alone: the frame takes it all through the isolators (no net
    force, moment equal to the torque in rigid-body kinematics where the arms are exact)."""
    model = load("kaul2019-rigid-body")
    s = model.static(loads={"engine_m": 100.0}, gravity=False)
    assert abs(s.output("frame_fx")) < 1e-9 and abs(s.output("frame_fy")) < 1e-9
    np.testing.assert_allclose(s.output("frame_m"), 100.0, rtol=1e-9)
    with pytest.raises(InputError, match="unknown input 'torque'"):
        model.static(loads={"torque": 1.0})


def test_energy_distribution_rows_sum_to_one_and_match_a_decoupled_system():
    model = load("kaul2019")
    r = model.modal()
    np.testing.assert_allclose(r.energy_distribution.sum(axis=1), 1.0, rtol=1e-12)
    # two uncoupled oscillators: each mode's kinetic energy sits in its own DOF
    M, K = np.diag([2.0, 3.0]), np.diag([200.0, 3000.0])
    sys_ = LinearSystem(M, 0.01 * K, K, np.zeros((2, 2)), np.zeros((2, 2)), dofs=("a", "b"), wheelbase=1.0)
    np.testing.assert_allclose(modal(sys_).energy_distribution, np.eye(2), atol=1e-12)
    # a two-DOF chain: shares from the kinetic energy of each mass, m_i phi_i^2 / sum
    M, K = np.diag([1.0, 4.0]), np.array([[300.0, -100.0], [-100.0, 100.0]])
    e = modal(LinearSystem(M, 0.0 * K, K, np.zeros((2, 2)), np.zeros((2, 2)), dofs=("a", "b"), wheelbase=1.0))
    for shape, share in zip(e.mode_shapes, e.energy_distribution):
        ke = np.diag(M) * shape**2
        np.testing.assert_allclose(share, ke / ke.sum(), rtol=1e-12)


def test_cli_engine_prints_json_and_text(tmp_path):
    r = run([*ISORIDE, "engine", "kaul2019", "--rpm", "1000:11000:21", "--json", "--csv", str(tmp_path / "e.csv")])
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    model = load("kaul2019")
    resp = model.engine_response(np.linspace(1000, 11000, 21))
    frame = out["worst"][0]
    assert frame["where"] == "frame"
    np.testing.assert_allclose(frame["isolated_N"], resp.frame_force.max(), rtol=1e-12)
    rigid = model.rigid().engine_response(np.linspace(1000, 11000, 21))
    np.testing.assert_allclose(frame["rigid_N"], rigid.frame_force.max(), rtol=1e-12)
    assert [w["where"] for w in out["worst"]] == ["frame", "mount front", "mount rear"]
    lines = (tmp_path / "e.csv").read_text().splitlines()
    assert len(lines) == 1 + 21 * 2
    text = run([*ISORIDE, "engine", "kaul2019", "--rpm", "2000:9000:8"])
    assert text.returncode == 0 and "rigid mount" in text.stdout and "mount front" in text.stdout
    bad = run([*ISORIDE, "engine", "kaul2019", "--rpm", "9000:2000:8"])
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--rpm" in bad.stderr
    noeng = run([*ISORIDE, "engine", "kaul2019-rigid-body"])
    assert noeng.returncode == 2 and "[engine]" in noeng.stderr
    engine = "".join(line for line in (ROOT / "models" / "kaul2019.toml").read_text().splitlines(True)
                     if line.startswith(("[engine]", "layout", "reciprocating_mass", "crank_radius", "conrod_length")))
    bolted = tmp_path / "bolted.toml"                             # a config bolted itself: labelled so
    bolted.write_text('[model]\nextends = "kaul2019-rigid"\nname = "bolted"\n' + engine)
    text = run([*ISORIDE, "engine", str(bolted), "--rpm", "2000:9000:8"])
    assert text.returncode == 0 and "isolated" not in text.stdout, text.stdout + text.stderr
    assert "transmissibility to the frame (rigid mount)" in text.stdout
