"""Fuzzing the config and targets loaders: random TOML documents and mutations of the shipped
files either load (and then satisfy every rule of the parameter spec) or raise ConfigError,
never anything else, never slowly. Derandomised, with a bounded example count, so CI runs
the same examples every time."""
import copy
import datetime
import tomllib

import numpy as np
import pytest
import tomlkit
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import ROOT
from isoride.core.config import load_config, parse_config
from isoride.core.errors import ConfigError
from isoride.core.spec import check_parameter_sets
from isoride.core.units import parse_quantity
from isoride.studies.targets import load_targets

FUZZ = settings(max_examples=150, deadline=5000, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                       HealthCheck.function_scoped_fixture])

parse_quantity("1 kg", "kg")    # load pint's registry once, outside the timed examples
SHIPPED = {p.stem: tomllib.loads(p.read_text()) for p in sorted((ROOT / "models").glob("*.toml"))}
TARGETS = tomllib.loads((ROOT / "models" / "targets" / "paper-table1.toml").read_text())

UNITS = ["kg", "g", "kg*m^2", "kg m**2", "m", "mm", "N/m", "N/mm", "kN/m", "N*s/m", "N s/m", "deg", "rad",
         "", "blorps", "**9**9", "^99", "(kg", "kg)", "m/km", "percent", "degC", "N/(m", "kg^-2", "9**9**9"]
numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(min_value=-1e-290, max_value=1e-290),
    st.integers(min_value=-(10 ** 30), max_value=10 ** 30),
    st.sampled_from([0, 1, -1, 10 ** 400, 1e308, 1e-320, 200, 0.5, 45, 3.2]),
)
unit_strings = st.builds(lambda n, u, pad: f"{n!r}{pad}{u}", numbers, st.sampled_from(UNITS),
                         st.sampled_from([" ", "", "  "]))
scalars = st.one_of(numbers, unit_strings, st.text(max_size=30), st.booleans(),
                    st.just(datetime.date(1979, 5, 27)))
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                        st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                      max_leaves=12)


def check_loaded(cfg):
    """A config that loads is one the batch rules accept too."""
    check_parameter_sets(cfg.topology.parameters, cfg.parameter_vector())
    assert len(cfg.values) == len(cfg.topology.parameter_names)


def paths(node, prefix=()):
    """Every (path) to a value in a nested dict/list document."""
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += paths(v, (*prefix, i))
    return out


def parent(doc, path):
    node = doc
    for part in path[:-1]:
        node = node[part]
    return node


@st.composite
def mutated(draw, base):
    doc = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 4))):
        all_paths = paths(doc)
        if not all_paths:
            break
        path = draw(st.sampled_from(all_paths))
        node, last = parent(doc, path), path[-1]
        action = draw(st.sampled_from(["drop", "retype", "unit", "duplicate", "huge", "rename"]))
        if action == "drop":
            del node[last]
        elif action == "retype":
            node[last] = draw(values)
        elif action == "unit":
            node[last] = draw(unit_strings)
        elif action == "huge":
            node[last] = draw(st.sampled_from([10 ** 400, 1e300, -1e300, 1e-300, "1e-300 kg", "10**400 kg",
                                               "9" * 70 + " kg", float("nan")]))
        elif action == "duplicate" and isinstance(node, list):
            node.append(copy.deepcopy(node[last]))
        elif action == "duplicate" and isinstance(node, dict):
            node[f"{last}_copy"] = copy.deepcopy(node[last])
        elif action == "rename" and isinstance(node, dict):
            node[draw(st.text(min_size=1, max_size=8))] = node.pop(last)
    return doc


def load_or_config_error(load, *args):
    try:
        return load(*args)
    except ConfigError as exc:
        text = str(exc)
        assert "\n" not in text and len(text) < 1000, text
        return None


@FUZZ
@given(st.sampled_from(sorted(SHIPPED)).flatmap(lambda name: mutated(SHIPPED[name])))
def test_mutated_shipped_configs(doc):
    cfg = load_or_config_error(parse_config, doc, "fuzz.toml")
    if cfg is not None:
        check_loaded(cfg)


@FUZZ
@given(st.dictionaries(st.sampled_from([*SHIPPED["kaul2019"], "x"]), values, max_size=6))
def test_random_documents(doc):
    load_or_config_error(parse_config, doc, "fuzz.toml")


@FUZZ
@given(st.sampled_from(sorted(SHIPPED)), st.data())
def test_mutated_config_text(tmp_path_factory, name, data):
    """Byte-level damage to a shipped file: cut, spliced, or overwritten bytes."""
    blob = bytearray((ROOT / "models" / f"{name}.toml").read_bytes())
    for _ in range(data.draw(st.integers(1, 3))):
        at = data.draw(st.integers(0, len(blob)))
        junk = data.draw(st.binary(max_size=8) | st.sampled_from([b'"', b"[", b"]]", b"=", b"\n", b"\xff", b"\x00",
                                                                  b"**9**9", b"1e400", b"\xc3"]))
        cut = data.draw(st.integers(0, 6))
        blob[at:at + cut] = junk
    path = tmp_path_factory.mktemp("fuzz") / "bike.toml"
    path.write_bytes(bytes(blob))
    cfg = load_or_config_error(load_config, path)
    if cfg is not None:
        check_loaded(cfg)


@FUZZ
@given(mutated(TARGETS))
def test_mutated_targets(tmp_path_factory, doc):
    path = tmp_path_factory.mktemp("fuzz") / "targets.toml"
    try:
        text = tomlkit.dumps(doc)
    except Exception:          # a document TOML cannot spell (e.g. mixed arrays of tables)
        return
    path.write_text(text, encoding="utf-8")
    ts = load_or_config_error(load_targets, path)
    if ts is not None:
        for t in ts.targets:
            assert t.values and all(np.isfinite(v) for v in t.values.values())


def test_the_fuzzed_loaders_accept_the_unmutated_files():
    """The property is not vacuous: the shipped files load, and a plain mutation is caught."""
    for name, doc in SHIPPED.items():
        check_loaded(parse_config(copy.deepcopy(doc), name))
    bad = copy.deepcopy(SHIPPED["kaul2019"])
    bad["sprung"]["mass"] = "10**400 kg"
    with pytest.raises(ConfigError, match=r"sprung\.mass"):
        parse_config(bad, "x")
