"""The parameter spec: the kernels agree with it, every consumer reads it, and batches are
checked with the same rules as configs."""
import dataclasses
import importlib
import math
import sys
import tomllib

import numpy as np
import pytest

from conftest import ROOT, random_values, run
from isoride.core.config import load_config, parse_config
from isoride.core.configwrite import apply_values, format_value
from isoride.core.errors import ConfigError, InputError
from isoride.core.spec import (BODIES, KINDS, SPEC, Entry, Group, check_parameter_sets,
                               parameter_set_problems)
from isoride.core.topology import KINEMATICS, MAX_ISOLATORS, Topology
from isoride.studies.calibrate import search_bounds

BASE = (ROOT / "models" / "kaul2019.toml").read_text()


def all_topologies():
    for kin in KINEMATICS:
        yield Topology(kin, "rigid", 0)
        for n in range(1, MAX_ISOLATORS + 1):
            yield Topology(kin, "isolated", n)


def kernel_names():
    """The committed kernel modules (not the sensitivities' nor the package's)."""
    out = []
    for p in sorted((ROOT / "generated").glob("*.py")):
        if p.stem != "__init__" and not p.stem.endswith("_jacobians"):
            out.append(p.stem)
    return out


@pytest.mark.parametrize("name", kernel_names())
def test_generated_kernels_take_the_spec_order(name):
    """The committed kernels were generated from the same order, units and descriptions."""
    mod = importlib.import_module(f"isoride.generated.{name}")
    top = Topology.of_kernel(mod)
    assert top.name == name
    assert tuple(mod.PARAMETER_NAMES) == top.parameter_names
    for p, row in zip(top.parameters, mod.PARAMETERS):
        assert (p.name, p.unit, p.description) == tuple(row[:3])


def test_every_parameter_is_a_full_spec_entry():
    for top in all_topologies():
        pars = top.parameters
        assert len({p.name for p in pars}) == len(pars) and len({p.path for p in pars}) == len(pars)
        for p in pars:
            assert p.unit == KINDS[p.kind.name].unit and p.description and p.display_unit
            lo, hi = p.limits
            # Calibration never searches, and random models never draw, absurd values.
            for b in (p.bounds, p.id_bounds):
                assert b[0] < b[1]
                for v in b:
                    assert p.problem(v) is None, (p.name, v)
            if p.sign == "positive":
                assert lo > 0
            # The path names a real place in a config of this topology.
            assert isinstance(p.path[0], str) and all(isinstance(x, (str, int)) for x in p.path)


def test_shipped_configs_round_trip_through_the_spec_paths():
    """Every parameter's path, read straight from the TOML (over the config it extends) with
    pint, gives the loaded value."""
    import pint

    from isoride.core.config import with_base

    ureg = pint.UnitRegistry()
    for path in sorted((ROOT / "models").glob("*.toml")):
        data = with_base(tomllib.loads(path.read_text()), path)
        cfg = load_config(path)
        for p in cfg.topology.parameters:
            node = data
            try:
                for part in p.path:
                    node = node[part]
            except (KeyError, IndexError):
                assert p.default is not None, (path.name, p.name)
                assert cfg.values[p.name] == p.default
                continue
            want = ureg.Quantity(node).to(p.unit.replace("^", "**")).magnitude if isinstance(node, str) else node
            assert cfg.values[p.name] == pytest.approx(want, rel=1e-12, abs=1e-15), (path.name, p.name)


def test_model_parameters_are_spec_entries():
    import isoride

    m = isoride.load("kaul2019")
    assert [p.name for p in m.parameters] == list(m.parameter_names)
    k = m.parameter_names.index("iso1_ky")
    p = m.parameters[k]
    assert (p.unit, p.path, p.kind.name, p.display_unit) == ("N/m", ("isolators", 0, "stiffness", 1), "stiffness", "N/m")
    assert p.bounds == KINDS["stiffness"].design_bounds and p.id_bounds == (1e2, 1e10)


# --- one added parameter flows everywhere ----------------------------------------------------

FORK = Entry("k_fork", "stiffness", "front_suspension.fork_stiffness", "fork bending stiffness",
             id_bounds=(1e4, 1e8))


def forked_spec():
    bodies = dataclasses.replace(BODIES, entries=BODIES.entries + (FORK,))
    return dataclasses.replace(SPEC, groups=(bodies, *SPEC.groups[1:]))


def test_an_added_parameter_flows_into_validation_writing_and_bounds(tmp_path):
    spec = forked_spec()
    data = tomllib.loads(BASE)
    # Validation: now required, read with units, range-checked.
    with pytest.raises(ConfigError, match=r"front_suspension\.fork_stiffness: missing"):
        parse_config(data, "bike.toml", spec=spec)
    text = BASE.replace('stiffness = "15 kN/m"', 'stiffness = "15 kN/m"\nfork_stiffness = "2 kN/mm"', 1)
    cfg = parse_config(tomllib.loads(text), "bike.toml", spec=spec)
    assert cfg.values["k_fork"] == pytest.approx(2e6)
    names = cfg.topology.parameter_names
    assert names.index("k_fork") == names.index("I_p") + 1 and len(names) == 36
    assert cfg.parameter_vector()[names.index("k_fork")] == pytest.approx(2e6)
    bad = text.replace('"2 kN/mm"', '"-2 kN/mm"')
    with pytest.raises(ConfigError, match=r"front_suspension\.fork_stiffness: must be positive"):
        parse_config(tomllib.loads(bad), "bike.toml", spec=spec)
    # Writing: the value goes to its path, in the unit the config wrote it in, and reads back.
    out = apply_values(text, cfg.topology, {"k_fork": 3.5e6}, {"k_fork": "test"}, source="[fitted]")
    assert 'fork_stiffness = "3.5 kN/mm"' in out
    assert parse_config(tomllib.loads(out), "x", spec=spec).values["k_fork"] == pytest.approx(3.5e6)
    # Bounds: its own identification bounds, log space; batches are checked for it.
    lo, hi, log = search_bounds(cfg.topology.parameters, [("k_fork",), ("c_f",)])
    assert list(lo) == [1e4, 1.0] and list(hi) == [1e8, 1e5] and list(log) == [True, True]
    P = np.tile(cfg.parameter_vector(), (3, 1))
    P[2, names.index("k_fork")] = -1.0
    with pytest.raises(InputError, match=r"params\[2\]: k_fork \(front_suspension\.fork_stiffness\)"):
        check_parameter_sets(cfg.topology.parameters, P)
    # The reference page lists it.
    from isoride.core.specdoc import reference_page

    assert "| `k_fork` | `front_suspension.fork_stiffness` | stiffness |" in reference_page(spec)


def test_the_reference_page_lists_each_parameters_own_plausible_range_and_the_config_keeps_it(tmp_path):
    """A parameter whose plausible range is its own (the wheelbase, a Maxwell branch's damping) is
    listed under its table with that range, and a config value just outside it is refused."""
    from isoride.core.specdoc import reference_page

    page = reference_page()
    assert "Plausible ranges of their own, not their kind's: `p` 0.1 to 10 m (positive), `b` 0.001 to 10 m" in page
    assert "`iso1y_c1` 1e-09 to 1e+07 N*s/m (positive)" in page
    path = tmp_path / "c.toml"
    path.write_text('[model]\nextends = "kaul2019"\nname = "c"\n[sprung]\nwheelbase = "80 mm"\n')
    with pytest.raises(ConfigError, match=r"sprung\.wheelbase: .*expected 0\.1 to 10 m"):
        load_config(path)


def test_a_group_only_some_topologies_have():
    extra = Group((Entry("fork_offset", "length", "front_suspension.offset", "fork offset", default=0.0),),
                  when="cg-offset", unused="only with rigid-body kinematics")
    spec = dataclasses.replace(SPEC, groups=(*SPEC.groups, extra))
    assert "fork_offset" in Topology("rigid-body", "rigid", 0, spec).parameter_names
    assert "fork_offset" not in Topology("paper", "rigid", 0, spec).parameter_names
    data = tomllib.loads(BASE.replace('stiffness = "15 kN/m"', 'stiffness = "15 kN/m"\noffset = "30 mm"', 1))
    with pytest.raises(ConfigError, match=r"front_suspension\.offset: only with rigid-body kinematics"):
        parse_config(data, "bike.toml", spec=spec)


# --- batches --------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def top():
    return Topology("rigid-body", "isolated", 3)


def scalar_problems(pars, row):
    """The reference: the scalar rule per value, then the wheelbase rule, in order."""
    for p, v in zip(pars, row):
        if p.problem(float(v)):
            return p.name
    names = [p.name for p in pars]
    b, p = row[names.index("b")], row[names.index("p")]
    return None if b < p else "b"


def test_batch_rules_match_the_scalar_rules(top, rng):
    pars = top.parameters
    base = np.array([[random_values(top, rng)[n] for n in top.parameter_names] for _ in range(300)])
    P = base.copy()
    for k in range(0, 300, 2):      # corrupt every other set in one random way
        j = rng.integers(len(pars))
        P[k, j] = rng.choice([np.nan, np.inf, -P[k, j], 0.0, P[k, j] * 1e12, P[k, j] * 1e-12])
    P[1::10, top.parameter_names.index("b")] = P[1::10, top.parameter_names.index("p")] * 1.01
    got = parameter_set_problems(pars, P)
    want = {k: scalar_problems(pars, row) for k, row in enumerate(P)}
    want = {k: v for k, v in want.items() if v is not None}
    assert set(got) == set(want) and len(want) > 100
    for k, name in want.items():
        assert got[k].startswith(f"{name} ("), (k, got[k])
    assert check_parameter_sets(pars, base) is not None


@pytest.mark.parametrize("change,message", [
    ({"m_f": -1.0}, r"params\[1\]: m_f \(front_unsprung\.mass\) = -1 kg: must be positive"),
    ({"k_r": np.nan}, r"params\[1\]: k_r \(rear_suspension\.stiffness\) = nan N/m: must be finite"),
    ({"p": 0.0}, r"params\[1\]: p \(sprung\.wheelbase\) = 0 m: must be positive"),
    ({"b": 2.0, "p": 1.4}, r"params\[1\]: b \(sprung\.rear_contact_to_cg\) = 2 m: must lie strictly between 0 "
                           r"and the wheelbase p = 1\.4 m"),
    ({"c_sa": -3.0}, r"c_sa .*must not be negative"),
    ({"iso2_angle": 4.0}, r"iso2_angle \(isolators\[1\]\.angle\) = 4 rad: is not a plausible angle"),
    ({"m_f": 1e-12}, r"m_f .*is not a plausible mass: expected 0\.01 to 100000 kg"),
])
def test_a_bad_set_is_named(top, rng, change, message):
    v = random_values(top, rng)
    P = np.array([[v[n] for n in top.parameter_names]] * 3)
    for name, value in change.items():
        P[1, top.parameter_names.index(name)] = value
    with pytest.raises(InputError, match=message):
        check_parameter_sets(top.parameters, P)
    with pytest.raises(InputError, match=message.replace(r"params\[1\]", "params")):
        check_parameter_sets(top.parameters, P[1])


@pytest.mark.parametrize("values,message", [
    (np.ones(3), r"shape \(44,\) or \(B, 44\).*got \(3,\)"),
    (np.ones((2, 45)), r"got \(2, 45\)"),
    (np.ones((2, 2, 44)), r"got \(2, 2, 44\)"),
    (np.ones(44) + 1j, r"must be real numbers"),
    ("1, 2", r"must be real numbers"),
    ([["a"] * 44], r"must be an array of numbers"),
])
def test_batch_shape_and_type(top, values, message):
    with pytest.raises(InputError, match=message):
        check_parameter_sets(top.parameters, values)


def test_format_value_uses_the_display_unit():
    assert format_value(0.325, "m") == "325 mm"
    assert format_value(math.radians(30), "rad") == "30 deg"
    assert format_value(358500.0, "N/m") == "358500 N/m"


def test_imports_stay_light():
    """The spec needs neither NumPy nor pint to import, and isoride never imports SymPy."""
    code = ("import sys, isoride, isoride.core.spec, isoride.core.topology; "
            "print(sorted(m for m in ('numpy', 'sympy', 'pint') if m in sys.modules))")
    r = run([sys.executable, "-c", code])
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_parameter_reference_is_current():
    from isoride.core.specdoc import reference_page

    assert (ROOT / "docs" / "parameters.md").read_text() == reference_page()
    r = run([sys.executable, "-m", "isoride.core.specdoc", "--out", str(ROOT / "docs" / "parameters.md"),
             "--check"])
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("mount", ["", 'mount = { model = "hydraulic", c_r = "100 N*s/m", A_p = "20 cm^2", '
                                   'C1 = "4e-12 m^5/N", C2 = "4e-11 m^5/N", I_i = "9e6 kg/m^4", R_i = "5e8 N*s/m^5" }\n'])
def test_every_sets_first_broken_rule_is_found_with_all_rules_at_once(tmp_path, mount):
    """parameter_set_problems checks every rule on every set at once: against the rules taken one
    parameter after another (the first broken one of each set named), on sets spoiled at random
    (non-finite, zero, negative, beyond a limit, a length past the wheelbase), on kaul2019 and with
    a hydraulic mount's parameters besides."""
    import isoride
    from isoride.core.spec import parameter_set_problems

    path = tmp_path / "m.toml"
    path.write_text((ROOT / "models" / "kaul2019.toml").read_text().replace('angle = "0 deg"\n',
                                                                           'angle = "0 deg"\n' + mount, 1))
    model = isoride.load(path)
    pars = model.parameters
    rng = np.random.default_rng(7)
    V = np.tile(model.parameter_vector(), (200, 1))
    for k in range(1, 200):                                    # set 0 stays valid
        for j in rng.choice(V.shape[1], size=rng.integers(1, 4), replace=False):
            V[k, j] = rng.choice([np.nan, np.inf, 0.0, -abs(V[k, j]), 1e12, V[k, j] * 1.1])

    def one_by_one(values):
        out, bad = {}, np.zeros(values.shape[0], bool)
        for j, par in enumerate(pars):
            for k in range(values.shape[0]):
                v = float(values[k, j])
                if not bad[k] and par.problem(v) is not None:
                    out[k] = f"{par.name} ({par.toml_key}) = {v:.6g} {par.unit}: {par.problem(v)}"
                    bad[k] = True
        return out, bad

    want, bad = one_by_one(V)
    index = {par.name: j for j, par in enumerate(pars)}
    for rel in SPEC.relations:                                 # then the rules between parameters
        if rel.small in index and rel.large in index:
            for k in np.flatnonzero(~bad & ~(V[:, index[rel.small]] < V[:, index[rel.large]])):
                want[int(k)] = parameter_set_problems(pars, V[k:k + 1])[0]
                bad[k] = True
    got = parameter_set_problems(pars, V)
    assert 0 not in got and len(want) > 150
    assert list(got.items()) == sorted(want.items())          # the same messages, by set in order
    assert parameter_set_problems((), np.zeros((3, 0))) == {}


def test_rewriting_one_component_keeps_the_others_notes():
    """A vector written one component at a time keeps the notes of the components it does not
    write: a source's own ``x ...; y ...`` parts, or another source's whole comment."""
    cfg = parse_config(tomllib.loads(BASE), "kaul2019.toml")
    source = "[fitted] to Kaul (2019), Table 1 and Section 3.1 (isoride calibrate)"
    out = apply_values(BASE, cfg.topology, {"iso1_cx": 900.0}, {"iso1_cx": "std. error 0.5%"}, source=source)
    line = next(ln for ln in out.splitlines() if ln.startswith('damping = ["900 N*s/m"'))
    assert line.endswith(f"# {source}: x std. error 0.5%; y std. error 1.3%")
    out = apply_values(BASE, cfg.topology, {"iso1_ky": 2.5e5}, {"iso1_ky": "best of 40"}, source="[optimised]")
    line = next(ln for ln in out.splitlines() if ln.startswith("stiffness = ["))
    assert line.endswith("# [optimised]: x as before: [paper] k_1fx, k_1fy; y best of 40")
    both = apply_values(BASE, cfg.topology, {"iso1_kx": 3e5, "iso1_ky": 2.5e5}, {"iso1_kx": "a", "iso1_ky": "b"},
                        source="[optimised]")
    assert next(ln for ln in both.splitlines() if ln.startswith("stiffness = [")).endswith("# [optimised]: x a; y b")
    # a note holding "; " (even "; y ...") is written with ", ", and is still the component's note
    # when the other is rewritten
    semi = apply_values(BASE, cfg.topology, {"iso1_kx": 3e5, "iso1_ky": 2.5e5},
                        {"iso1_kx": "tuned; y then x", "iso1_ky": "b"}, source="[optimised]")
    again = apply_values(semi, cfg.topology, {"iso1_ky": 2.6e5}, {"iso1_ky": "c"}, source="[optimised]")
    assert next(ln for ln in again.splitlines() if ln.startswith("stiffness = [")).endswith(
        "# [optimised]: x tuned, y then x; y c")
