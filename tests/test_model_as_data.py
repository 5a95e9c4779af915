"""The model as data: a config's [[bodies]] and [[connectors]] (and ``extends``) against
references built by hand. A connector with a node of its own (two stages in series), the
frequency routes and reciprocity on the added DOFs, the kernel keyed by structure alone, and
every structural mistake refused with the file and the key."""
import re
from pathlib import Path

import numpy as np
import pytest

import isoride
from conftest import dof_vector as unit, ROOT, c_compiler, cli
from isoride.analysis.static import G
from isoride.core.config import load_config
from isoride.core.errors import ConfigError
from isoride.kernels.loader import get_kernel
from reference_assembly import assemble, assemble_with_extras

EPS = np.finfo(float).eps
MARGIN = 10.0                      # every allowance below is this many times its bound
NO_C = pytest.mark.skipif(c_compiler() is None, reason="no C compiler on PATH: the C routes cannot run")
C_STRICT = pytest.mark.filterwarnings("error::isoride.kernels.loader.CFallbackWarning")  # no silent NumPy

# The paper's bike with a handlebar mass on a grip connector of two stages in series.
BAR = """
[model]
name = "kaul2019-bar"
extends = "kaul2019"

[[bodies]]
name = "bar"
description = "handlebar, hands and forearms"
dofs = { y = "y_bar" }
mass = "8 kg"

[[connectors]]
name = "grip"
from = "bar"
to = "sprung"
position = ["550 mm", "300 mm"]
direction = "y"
stiffness = "30 kN/m"
damping = "300 N*s/m"
node = { mass = "0.5 kg", stiffness = "60 kN/m", damping = "200 N*s/m" }
"""


@pytest.fixture(scope="module")
def bar(tmp_path_factory):
    path = tmp_path_factory.mktemp("bar") / "bar.toml"
    path.write_text(BAR)
    return isoride.load(path)


@pytest.fixture(scope="module")
def rider():
    return isoride.load("kaul2019-rider")


def solve_allowance(K, q, size):
    """Relative allowance of a value of size ``size`` read off q = K^-1 F: the solve is good to
    n cond(K) eps of max|q| (LAPACK's backward error), MARGIN times that over the value."""
    return MARGIN * len(q) * np.linalg.cond(K) * EPS * np.abs(q).max() / abs(size)


# --- a connector with a DOF of its own --------------------------------------------------------
def test_the_node_is_a_dof_with_its_parameters(bar):
    assert bar.dofs[-2:] == ("y_bar", "grip_node") and bar.dof_units[-2:] == ("m", "m")
    v = bar.config.values
    assert (v["m_bar"], v["grip_x"], v["grip_y"], v["k_grip"], v["c_grip"]) == (8.0, 0.55, 0.3, 3e4, 300.0)
    assert (v["m_grip_node"], v["k_grip_node"], v["c_grip_node"]) == (0.5, 6e4, 200.0)
    assert {"grip_force", "grip_defl"} <= {s.name for s in bar.outputs}


@pytest.mark.parametrize("route", ["modal", pytest.param("c", marks=[NO_C, C_STRICT])])
def test_node_matrices_are_two_stages_in_series(bar, route):
    """Against a hand assembly written here: the bar's mass on y_bar, the node's on grip_node,
    k1 g1 g1^T + k2 g2 g2^T with g1 = e_y_bar - e_node and g2 = e_node - e_y - x_grip e_theta
    (and the dampers alike); and against reference_assembly.assemble_with_extras. Entries are
    sums of at most a dozen products of a few factors (rounding ~16 eps of max|A|): allowed
    1e-12 relative and 1e-13 of max|A|."""
    v = bar.config.values
    dofs = bar.dofs
    M, C, K, Kh, Ch = assemble(bar.topology, v)          # the paper's bike; the added rows zero
    g1 = unit(dofs, y_bar=1.0, grip_node=-1.0)
    g2 = unit(dofs, grip_node=1.0, y=-1.0, theta=-v["grip_x"])
    M = M + np.diag(unit(dofs, y_bar=v["m_bar"], grip_node=v["m_grip_node"]))
    K = K + v["k_grip"] * np.outer(g1, g1) + v["k_grip_node"] * np.outer(g2, g2)
    C = C + v["c_grip"] * np.outer(g1, g1) + v["c_grip_node"] * np.outer(g2, g2)
    generic = assemble_with_extras(bar.topology, v)
    for name, got, want, other in zip("M C K Khat Chat".split(), bar.matrices(route=route), (M, C, K, Kh, Ch),
                                      generic):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13 * np.abs(want).max(), err_msg=name)
        np.testing.assert_allclose(other, want, rtol=1e-12, atol=1e-13 * np.abs(want).max(), err_msg=name)


def test_series_stages_deflect_as_one_spring_of_k1_k2_over_k1_plus_k2(bar):
    """A force F on the bar alone (K q = F e_y_bar): both stages carry F, so the grip extends
    by F / k_eq, k_eq = k1 k2 / (k1 + k2), and the node sits F / k2 above the frame point.
    The solve is good to n cond(K) eps of max|q| (LAPACK's backward error), and a difference
    of components to that over its own size: allowed MARGIN times it (:func:`solve_allowance`)."""
    v = bar.config.values
    k1, k2 = v["k_grip"], v["k_grip_node"]
    K = bar.matrices().K
    F = 100.0
    q = np.linalg.solve(K, unit(bar.dofs, y_bar=F))
    point = unit(bar.dofs, y=1.0, theta=v["grip_x"]) @ q
    extension, node = q[bar.dofs.index("y_bar")] - point, q[bar.dofs.index("grip_node")] - point
    want = F * (k1 + k2) / (k1 * k2)
    np.testing.assert_allclose(extension, want, rtol=solve_allowance(K, q, want))
    np.testing.assert_allclose(node, F / k2, rtol=solve_allowance(K, q, F / k2))


def test_series_stages_under_gravity(bar):
    """model.static: the first stage carries the bar's weight, the second the bar's and the
    node's, so the grip shortens by m_bar g / k1 + (m_bar + m_node) g / k2, which grip_defl
    reports; grip_force is the second stage's force, -(m_bar + m_node) g; the tyres carry all.
    Allowed: :func:`solve_allowance` of each value (cond(K) = 1.2e5)."""
    v = bar.config.values
    k1, k2, m1, m2 = v["k_grip"], v["k_grip_node"], v["m_bar"], v["m_grip_node"]
    s = bar.static()
    q = s.displacement
    K = bar.matrices().K
    point = unit(bar.dofs, y=1.0, theta=v["grip_x"]) @ q
    want = -(m1 * G / k1 + (m1 + m2) * G / k2)
    second = q[bar.dofs.index("grip_node")] - point
    np.testing.assert_allclose(q[bar.dofs.index("y_bar")] - point, want, rtol=solve_allowance(K, q, want))
    np.testing.assert_allclose(s.output("grip_defl"), want, rtol=solve_allowance(K, q, want))
    np.testing.assert_allclose(s.output("grip_force"), -(m1 + m2) * G, rtol=solve_allowance(K, q, second))
    weight = G * (v["m"] + v["m_f"] + v["m_r"] + v["m_p"] + m1 + m2)
    tyres = min(abs(q[bar.dofs.index("y_f")]), abs(q[bar.dofs.index("y_r")]))
    np.testing.assert_allclose(s.tyre_load.sum(), weight, rtol=solve_allowance(K, q, tyres))


# --- reciprocity and the frequency routes --------------------------------------------------------
MODELS = ("rider", "bar")
ROUTES = ("auto", "c", "c-lu", "c-modal", "modal", "solve")


def sets_of(model):
    """Two parameter sets: the config's, and one with the added parts softer and lighter."""
    v = dict(model.config.values)
    other = dict(v)
    for name in model.parameter_names:
        if name.startswith(("k_cushion", "k_grip")):
            other[name] *= 0.6
        if name.startswith(("m_rider", "m_bar", "m_grip")):
            other[name] *= 0.8
    return [v, other]


def frequencies(model):
    """The routes' usual grid and every undamped natural frequency (the hardest places)."""
    return np.unique(np.concatenate([np.geomspace(0.3, 300.0, 37), model.modal().undamped_hz]))


@pytest.mark.parametrize("which", MODELS)
def test_force_receptance_is_symmetric(which, request):
    """H = (K - w^2 M + i w C)^-1 from model.matrices(), driven at every DOF, the added ones
    included: H = H^T to 1e-9 of max|H|, test_properties' reciprocity bound."""
    model = request.getfixturevalue(which)
    M, C, K, _, _ = model.matrices()
    for f in frequencies(model):
        w = 2 * np.pi * f
        H = np.linalg.solve(K - w * w * M + 1j * w * C, np.eye(len(model.dofs)))
        np.testing.assert_allclose(H, H.T, rtol=0, atol=1e-9 * np.abs(H).max())


def reference_frf(sets, model, f):
    """(B, N, n, 2): numpy.linalg.solve on the hand assembly per frequency, with one step of
    refinement on an extended-precision residual (as test_properties' reference)."""
    out = np.empty((len(sets), f.size, len(model.dofs), 2), complex)
    for b, values in enumerate(sets):
        M, C, K, Kh, Ch = assemble_with_extras(model.topology, values)
        for k, fk in enumerate(f):
            w = 2 * np.pi * fk
            Z, rhs = K - w * w * M + 1j * w * C, Kh + 1j * w * Ch
            x = np.linalg.solve(Z, rhs)
            r = rhs.astype(np.clongdouble) - Z.astype(np.clongdouble) @ x.astype(np.clongdouble)
            out[b, k] = x + np.linalg.solve(Z, r.astype(complex))
    return out


def close(got, want, factor=1.0):
    """Every element within 1e-9 of the largest DOF response at its frequency and input: the
    bound the routes module promises and test_properties holds every route to."""
    err = np.abs(got - want) / np.abs(want).max(axis=2, keepdims=True)
    assert np.all(err <= factor * 1e-9), f"{err.max():.2e} of the largest response"


@pytest.mark.parametrize("route", ROUTES)
@pytest.mark.parametrize("which", MODELS)
@NO_C
@C_STRICT
def test_every_route_matches_a_per_frequency_solve(which, route, request):
    """model.frf over a batch of two sets, per input and wheelbase-filtered, against the hand
    assembly solved per frequency; and the road-input reciprocity T[y_r, front] / (k_tf +
    i w c_tf) = T[y_f, rear] / (k_tr + i w c_tr) to 2e-9 of the larger side (test_properties)."""
    model = request.getfixturevalue(which)
    sets = sets_of(model)
    P = np.array([[s[n] for n in model.parameter_names] for s in sets])
    f = frequencies(model)
    w = 2 * np.pi * f
    ref = reference_frf(sets, model, f)
    T = model.frf(f, params=P, route=route, threads=2).values
    close(T, ref)
    speed = 20.0
    p = np.array([s["p"] for s in sets])
    delay = np.exp(-1j * np.outer(p / speed, w))
    H = -(w**2)[None, :, None] * (ref[..., 0] + delay[:, :, None] * ref[..., 1])
    close(model.frf(f, kind="acceleration", speed=speed, params=P, route=route, threads=2).values, H)

    yf, yr = model.dofs.index("y_f"), model.dofs.index("y_r")
    tyre = lambda k, c: np.array([s[k] for s in sets])[:, None] + 1j * np.outer([s[c] for s in sets], w)  # noqa: E731
    front, rear = T[..., 0] / tyre("k_tf", "c_tf")[..., None], T[..., 1] / tyre("k_tr", "c_tr")[..., None]
    scale = np.maximum(np.abs(front).max(2), np.abs(rear).max(2))
    assert np.all(np.abs(front[:, :, yr] - rear[:, :, yf]) <= 2e-9 * scale)


# --- structure keys the kernel ---------------------------------------------------------------------
RIDER_TOML = (ROOT / "models" / "kaul2019-rider.toml").read_text()


def variant(tmp_path, name, *edits, text=RIDER_TOML):
    """The shipped rider config with text replaced (each edit an (old, new) pair found once)."""
    for old, new in edits:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


def test_values_share_the_kernel_and_structure_names_a_new_one(tmp_path, rider):
    """Configs that differ from kaul2019-rider in values only share its topology name and its
    kernel object; any change of structure (direction, DOF name, a node, a body's name) gives
    another name, readable: the bike's, the added bodies' names, 6 hex digits."""
    base = rider.topology.name
    assert re.fullmatch(r"paper_iso2_rider_[0-9a-f]{6}", base), base
    values_only = [
        variant(tmp_path, "values", ('mass = "50 kg"', 'mass = "62 kg"'), ('"-100 mm", "250 mm"', '"-50 mm", "300 mm"'),
                ('"49.348 kN/m"', '"38 kN/m"'), ('"1492.3 N*s/m"', '"900 N*s/m"')),
        variant(tmp_path, "extends", text='[model]\nname = "softer front"\nextends = "kaul2019-rider"\n'
                                          '[front_suspension]\nstiffness = "13 kN/m"\n'),
    ]
    for path in values_only:
        config = load_config(path)
        assert config.topology.name == base, path.name
        assert config.values != rider.config.values
        assert get_kernel(config.topology) is rider.kernel
        assert isoride.load(path).kernel is rider.kernel
    structural = {
        "direction": [('direction = "y"', 'direction = "x"'),              # (a body must move along it)
                      ('dofs = { y = "y_rider" }', 'dofs = { x = "x_rider", y = "y_rider" }')],
        "dof": [('y = "y_rider"', 'y = "y_torso"')],
        "node": [('damping = "1492.3 N*s/m"',
                  'damping = "1492.3 N*s/m"\nnode = { mass = "1 kg", stiffness = "1e5 N/m", damping = "100 N*s/m" }')],
        "body": [('name = "rider"', 'name = "driver"'), ('from = "rider"', 'from = "driver"')],
    }
    names = {base}
    for label, edits in structural.items():
        name = load_config(variant(tmp_path, label, *edits)).topology.name
        assert name not in names, label
        assert re.fullmatch(r"paper_iso2_(rider|driver)_[0-9a-f]{6}", name), name
        names.add(name)
    assert any(n.startswith("paper_iso2_driver_") for n in names)


# --- structural mistakes ---------------------------------------------------------------------------
HEAD = '[model]\nname = "bad"\nextends = "kaul2019"\n'
BODY = '[[bodies]]\nname = "rider"\ndofs = { y = "y_rider" }\nmass = "50 kg"\n'
CONNECTOR = ('[[connectors]]\nname = "cushion"\nfrom = "rider"\nto = "sprung"\nposition = ["-100 mm", "250 mm"]\n'
             'direction = "y"\nstiffness = "49 kN/m"\ndamping = "1500 N*s/m"\n')


def edit(text, old, new):
    assert text.count(old) == 1, old
    return text.replace(old, new)


MISTAKES = {   # id: (config text, the key the error names, or the keys either of which may be named)
    "unknown key": (HEAD + BODY + 'colour = "red"\n' + CONNECTOR, "bodies[0].colour"),
    "missing name": (HEAD + edit(BODY, 'name = "rider"\n', "") + CONNECTOR, "bodies[0].name"),
    "missing from": (HEAD + BODY + edit(CONNECTOR, 'from = "rider"\n', ""), "connectors[0].from"),
    "missing to": (HEAD + BODY + edit(CONNECTOR, 'to = "sprung"\n', ""), "connectors[0].to"),
    "missing direction": (HEAD + BODY + edit(CONNECTOR, 'direction = "y"\n', ""), "connectors[0].direction"),
    "duplicate name": (HEAD + BODY + edit(BODY, '"y_rider"', '"y_rider2"') + CONNECTOR, "bodies[1].name"),
    "name of the model": (HEAD + edit(BODY, '"rider"', '"powertrain"') + CONNECTOR, "bodies[0].name"),
    "connector named as a body": (HEAD + BODY + edit(CONNECTOR, '"cushion"', '"rider"'), "connectors[0].name"),
    "held by nothing": (HEAD + BODY + edit(edit(BODY, '"rider"', '"hands"'), '"y_rider"', '"y_hands"') + CONNECTOR,
                        "bodies[1]"),
    "rotation without inertia": (HEAD + edit(BODY, '{ y = "y_rider" }', '{ y = "y_rider", rotation = "phi_rider" }')
                                 + CONNECTOR, "bodies[0].inertia"),
    "inertia without rotation": (HEAD + BODY + 'inertia = "2 kg*m^2"\n' + CONNECTOR, "bodies[0].inertia"),
    "dof name taken": (HEAD + edit(BODY, '"y_rider"', '"theta"') + CONNECTOR, "bodies[0].dofs.y"),
    "unknown motion": (HEAD + edit(BODY, "{ y = ", "{ z = ") + CONNECTOR, "bodies[0].dofs.z"),
    "unknown body in to": (HEAD + BODY + edit(CONNECTOR, 'to = "sprung"', 'to = "saddle"'), "connectors[0].to"),
    "from is to": (HEAD + BODY + edit(CONNECTOR, 'to = "sprung"', 'to = "rider"'), "connectors[0].to"),
    "bad direction": (HEAD + BODY + edit(CONNECTOR, 'direction = "y"', 'direction = "z"'), "connectors[0].direction"),
    "bad node": (HEAD + BODY + CONNECTOR + 'node = { mass = "1 kg", spring = "1e5 N/m" }\n', "connectors[0].node.spring"),
    "node key misspelt": (HEAD + BODY + CONNECTOR + 'node = { mass = "1 kg", stiffness = "1e5 N/m", dampng = "9 N*s/m" }\n',
                          "connectors[0].node.dampng"),
    "direction the body cannot move in": (HEAD + BODY + edit(CONNECTOR, 'direction = "y"', 'direction = "x"'),
                                          "connectors[0].direction"),      # the rider moves in y alone
    "parameter name taken": (HEAD + edit(BODY, '"rider"', '"f"') + edit(CONNECTOR, '"rider"', '"f"'),
                             "bodies[0].mass"),                           # m_f is the front wheel's
    "extends a missing file": (edit(HEAD, '"kaul2019"', '"no-such-model.toml"') + BODY + CONNECTOR, "model.extends"),
    "dof name of a node": (HEAD + edit(BODY, '"y_rider"', '"cushion_node"') + CONNECTOR
                           + 'node = { mass = "1 kg", stiffness = "1e5 N/m", damping = "100 N*s/m" }\n',
                           ("bodies[0].dofs.y", "connectors[0].node")),    # the node's DOF is cushion_node
    "dof named as an output": (HEAD + edit(BODY, '"y_rider"', '"frame_fx"') + CONNECTOR, "bodies[0].dofs.y"),
    "dof whose velocity is an output": (HEAD + edit(BODY, '"y_rider"', '"y"') + CONNECTOR, "bodies[0].dofs.y"),
    "dof named as a point's output": (HEAD + edit(BODY, '"y_rider"', '"seat_ax"') + CONNECTOR, "bodies[0].dofs.y"),
    "dof named as an input": (HEAD + edit(BODY, '"y_rider"', '"road_front"') + CONNECTOR, "bodies[0].dofs.y"),
    "dof named as an event output": (HEAD + edit(BODY, '"y_rider"', '"iso1_snubber_x"') + CONNECTOR,
                                     "bodies[0].dofs.y"),
    "connector whose force is an output": (HEAD + BODY + edit(CONNECTOR, 'name = "cushion"', 'name = "swingarm"'),
                                           "connectors[0].name"),
    "dof named as an acceleration symbol": (HEAD + edit(BODY, '"y_rider"', '"y_ddot"') + CONNECTOR,
                                            "bodies[0].dofs.y"),           # it corrupted y_acc
    "dof named as a road input's symbol": (HEAD + edit(BODY, '"y_rider"', '"u_f"') + CONNECTOR, "bodies[0].dofs.y"),
    "dof named as a parameter": (HEAD + edit(BODY, '"y_rider"', '"k_f"') + CONNECTOR, "bodies[0].dofs.y"),
    "dof whose rate is a symbol": (HEAD + edit(BODY, '"y_rider"', '"y_rider"') + CONNECTOR
                                   + '[[bodies]]\nname = "hands"\ndofs = { y = "y_rider_dot" }\nmass = "2 kg"\n'
                                   + edit(CONNECTOR, 'name = "cushion"', 'name = "grip"').replace('"rider"', '"hands"'),
                                   "bodies[1].dofs.y"),
}


def write_mistake(tmp_path, label):
    """The config of a mistake; for the cycle, a.toml extending b.toml extending a.toml."""
    if label == "extends cycle":
        for me, other in (("a", "b"), ("b", "a")):
            (tmp_path / f"{me}.toml").write_text(edit(HEAD, '"kaul2019"', f'"{other}.toml"') + BODY + CONNECTOR)
        return tmp_path / "a.toml", ("model.extends",), (tmp_path / "a.toml", tmp_path / "b.toml")
    text, keys = MISTAKES[label]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path, (keys,) if isinstance(keys, str) else keys, (path,)


def test_a_body_free_in_a_motion_is_named(tmp_path, capsys):
    """A rider that moves in x and y but whose one connector acts along y is free fore-aft: the
    error names the body and says what to add (it named the isolators: 'move or add isolators')."""
    path = tmp_path / "free.toml"
    path.write_text(HEAD + edit(BODY, '{ y = "y_rider" }', '{ x = "x_rider", y = "y_rider" }') + CONNECTOR)
    rc, out, err = cli(capsys, "modal", str(path))
    assert rc == 2 and out == "", err
    last = err.splitlines()[-1]                  # the lowest mode: 0 Hz, or rounding's few microhertz
    assert re.fullmatch(re.escape(f"isoride: error: {path}: bodies[0]: the stiffness matrix is singular: nothing "
                                  "restrains a motion of mostly x_rider (lowest mode ") + r"[0-9.e+-]+"
                        + re.escape(" Hz); no connector holds rider along x: add a [[connectors]] entry that does"),
                        last), last


@pytest.mark.parametrize("label", [*MISTAKES, "extends cycle"])
def test_structural_mistakes_name_the_file_and_the_key(tmp_path, capsys, label):
    path, keys, files = write_mistake(tmp_path, label)
    with pytest.raises(ConfigError) as caught:
        load_config(path)
    err = caught.value
    assert err.key in keys, str(err)
    assert any(str(err).startswith(f"{f}: {err.key}: ") for f in files), str(err)
    rc, out, stderr = cli(capsys, "modal", str(path))
    assert rc == 2 and out == ""
    assert stderr.count("\n") == 1 and stderr.startswith("isoride: error: ") and "Traceback" not in stderr
    assert err.key in stderr and any(str(f) in stderr for f in files), stderr


def test_a_bad_value_of_the_base_is_blamed_on_the_base(tmp_path):
    """A bad value a config inherits is named in the base's file (the config that extends it
    only named); one the config sets itself in its own, and so is a fault its own values make of
    the base's (paper kinematics over a base's powertrain offset); a base that is not a config is
    named as the config's model.extends."""
    kaul = (Path(load_config("kaul2019").source)).read_text()
    base = tmp_path / "base.toml"
    assert kaul.count('wheelbase = "1.4 m"') == 1
    base.write_text(kaul.replace('wheelbase = "1.4 m"', 'wheelbase = "-1.4 m"'))
    child = tmp_path / "child.toml"
    child.write_text('[model]\nname = "child"\nextends = "base.toml"\n[sprung]\nmass = "190 kg"\n')
    with pytest.raises(ConfigError) as caught:
        load_config(child)
    assert caught.value.source == str(base) and caught.value.key == "sprung.wheelbase", str(caught.value)
    assert "(inherited by child.toml)" in str(caught.value)
    child.write_text('[model]\nname = "child"\nextends = "base.toml"\n[sprung]\nwheelbase = "-2 m"\n')
    with pytest.raises(ConfigError) as caught:
        load_config(child)
    assert caught.value.source == str(child) and caught.value.key == "sprung.wheelbase", str(caught.value)
    child.write_text('[model]\nname = "child"\nextends = "kaul2019-rigid-body"\nkinematics = "paper"\n')
    with pytest.raises(ConfigError) as caught:                      # the base loads alone: the child's fault
        load_config(child)
    assert caught.value.source == str(child) and "inherited" not in str(caught.value), str(caught.value)
    (tmp_path / "road.csv").write_text("x (m),z (m)\n0,0\n1,0\n")
    child.write_text('[model]\nname = "child"\nextends = "road.csv"\n')
    with pytest.raises(ConfigError, match=r"child\.toml: model\.extends: 'road\.csv' is not a config: .*not valid TOML"):
        load_config(child)


@pytest.mark.parametrize("name", ["kaul2019", "four-isolator", "kaul2019-rigid", "kaul2019-rider"])
def test_the_names_a_config_may_not_take_are_those_the_model_gives(name):
    """reserved_output_names follows derive/outputs.py, the points and the events: for a shipped
    model it is every output, input and event signal the model names (less a config's own
    bodies' and connectors')."""
    from isoride.core.extras import reserved_output_names
    from isoride.core.topology import Topology

    model = isoride.load(name)
    top = model.config.topology
    base = Topology(top.kinematics, "isolated" if top.isolated else "rigid", top.n_isolators)
    from isoride.analysis.events import Bump

    given = {s[0] for s in model.outputs} | {s[0] for s in model.inputs} | {"t", "engine_speed"}
    if name == "kaul2019":                                # an event's own signals (the names, not the motion)
        given |= set(model.event(Bump(0.05, 0.4, 10.0), duration=0.3, dt=1e-3).names)
    dofs = [d for b in top.extras.bodies for _, d in b.dofs] + [f"{c.name}_node" for c in top.extras.connectors
                                                                if c.node]
    own = {n for d in dofs for n in (d, f"{d}_vel", f"{d}_acc")} \
        | {f"{c.name}_{s}" for c in top.extras.connectors for s in ("force", "defl")}
    reserved = reserved_output_names(base, tuple(model.points))
    assert given - own <= reserved
    if name == "kaul2019":                                # snubbers, bump stops and tyres: every name in use
        assert given == reserved


@pytest.mark.parametrize("kinematics, powertrain, n", [("paper", "isolated", 2), ("rigid-body", "rigid", 0),
                                                      ("rigid-body", "isolated", 3)])
def test_the_derivations_symbols_are_those_a_dof_may_not_take(kinematics, powertrain, n):
    """derivation_symbols holds every symbol the derivation names (its energies, equations of
    motion, outputs and point outputs): a DOF of a config's own that took one would be it."""
    pytest.importorskip("sympy")
    from derive import lagrange, outputs
    from derive.energies import energies
    from isoride.core.extras import derivation_symbols
    from isoride.core.topology import Topology

    top = Topology(kinematics, powertrain, n)
    e = energies(top)
    exprs = [e.T, e.V, e.D, *lagrange.equations_of_motion(e), *(o.expr for o in outputs.outputs(e)),
             *(o.expr for o in outputs.point_outputs(e)[1])]
    named = {s.name for x in exprs for s in x.free_symbols}
    named |= {s.name for s in lagrange._accelerations(e.coords.qd)}       # y_dot -> y_dotdot
    assert named <= derivation_symbols(top), sorted(named - derivation_symbols(top))


def test_the_mistakes_base_config_is_good(tmp_path):
    """Each mistake is one edit of a config that loads; so does the connector from the model's
    own body to the added one (the direction rule is of an added body at the connector's start)."""
    path = tmp_path / "good.toml"
    path.write_text(HEAD + BODY + CONNECTOR)
    assert load_config(path).topology.dofs[-1] == "y_rider"
    path.write_text(HEAD + BODY + edit(edit(CONNECTOR, 'from = "rider"', 'from = "sprung"'), 'to = "sprung"',
                                       'to = "rider"'))
    assert load_config(path).topology.dofs[-1] == "y_rider"


def test_values_written_into_a_config_that_extends_another(tmp_path):
    """calibrate and optimize write values into the config itself: an inherited array of
    tables is brought in whole, an inherited table gets its own key, the config's own keys
    are rewritten; the written file loads with exactly those values."""
    from isoride.core.config import load_config, models_dir
    from isoride.core.configwrite import apply_values

    path = models_dir() / "kaul2019-rider.toml"
    cfg = load_config(path)
    values = {"iso1_ky": 2.5e5, "k_f": 1.6e4, "m": 151.0, "m_rider": 48.0}
    text = apply_values(path.read_text(encoding="utf-8"), cfg.topology, values, {}, source="test",
                        config_path=path)
    out = tmp_path / "written.toml"
    out.write_text(text, encoding="utf-8")
    got = load_config(out)
    assert got.topology == cfg.topology
    for name, v in cfg.values.items():
        assert got.values[name] == pytest.approx(values.get(name, v), rel=1e-6), name   # 6 significant digits written
