"""Shipped files found by name, `isoride list`, options that conflict, help on every option,
and the progress of a first-time derivation."""
from __future__ import annotations

import argparse
import json
import logging
import os
import re
import subprocess
import sys
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest

import isoride
from isoride.cli.main import build_parser, main
from isoride.core.config import SHIPPED, load_config, resolve_path, shipped_names
from isoride.core.errors import ConfigError

# The shipped files as the installed packages hold them, listed without isoride's own code.
PACKAGES = {"model": "isoride.models", "study": "isoride.models.studies", "targets": "isoride.models.targets"}


def installed(kind):
    return sorted(p.name[:-5] for p in files(PACKAGES[kind]).iterdir() if p.name.endswith(".toml"))


def shipped_file(kind, name):
    return Path(str(files(PACKAGES[kind]) / f"{name}.toml"))


def run_cli(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture
def elsewhere(tmp_path, monkeypatch):
    """A working folder outside the source tree, with no models/ of its own."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("ISORIDE_SCHEDULER", raising=False)
    return tmp_path


# --------------------------------------------------------------------------- resolution

def test_every_kind_ships_what_its_package_holds():
    assert set(SHIPPED) == set(PACKAGES)
    for kind in SHIPPED:
        assert shipped_names(kind) == installed(kind) and installed(kind), kind
    assert "kaul2019-isolators" in installed("study") and "paper-table1" in installed("targets")


@pytest.mark.parametrize("kind", list(PACKAGES))
def test_a_shipped_file_is_found_by_name_outside_the_clone(elsewhere, kind):
    for name in installed(kind):
        want = shipped_file(kind, name)
        folder = "/".join(("models", *SHIPPED[kind].folder))
        for given in (name, f"{name}.toml", f"{folder}/{name}.toml", f"./{name}", f"../x/{folder}/{name}.toml"):
            assert resolve_path(given, kind).resolve() == want.resolve(), given


def test_an_existing_path_wins_over_a_shipped_name(elsewhere):
    local = elsewhere / "kaul2019.toml"
    local.write_text(shipped_file("model", "kaul2019").read_text().replace('name = "kaul2019"', 'name = "mine"'))
    assert resolve_path("kaul2019.toml") == Path("kaul2019.toml")
    assert load_config("kaul2019.toml").name == "mine"
    assert load_config("kaul2019").name == "kaul2019"        # a bare name without .toml is no file here


@pytest.mark.parametrize("given", ["nope", "nope.toml", "models/studies/nope.toml", "/x/kaul2019-isolators.toml",
                                   "other/kaul2019-isolators.toml", "models/kaul2019-isolators.toml"])
def test_a_missing_file_that_names_nothing_shipped_lists_what_ships(elsewhere, given):
    with pytest.raises(ConfigError) as info:
        resolve_path(given, "study")
    text = str(info.value)
    assert text.startswith(f"{given}: cannot read: No such file") and "\n" not in text
    assert f"not the name of a shipped study (shipped: {', '.join(installed('study'))};" in text
    assert "kaul2019-isolators" in text and "isoride list" in text


def test_the_kind_decides_which_folder_a_name_means(elsewhere):
    with pytest.raises(ConfigError, match=r"shipped target set \(shipped: paper-table1;"):
        resolve_path("kaul2019", "targets")
    with pytest.raises(ConfigError, match="shipped model"):
        resolve_path("paper-table1", "model")
    with pytest.raises(ValueError, match="unknown kind"):
        resolve_path("kaul2019", "mounts")


def test_study_and_targets_load_by_name(elsewhere):
    from isoride.studies.study import load_study
    from isoride.studies.targets import load_targets

    model = isoride.load("kaul2019")
    by_name = load_study("kaul2019-isolators", model)
    by_path = load_study(shipped_file("study", "kaul2019-isolators"), model)
    assert by_name.name == by_path.name == "kaul2019 isolators"
    assert [v.name for v in by_name.variables] == [v.name for v in by_path.variables]
    assert load_targets("paper-table1").targets == load_targets(shipped_file("targets", "paper-table1")).targets


def test_optimize_finds_the_shipped_study_by_name(elsewhere, capsys):
    pytest.importorskip("pymoo")
    for k, given in enumerate(("kaul2019-isolators", "models/studies/kaul2019-isolators.toml")):
        rc, out, err = run_cli(capsys, "optimize", "kaul2019", "--study", given, "--out", f"layout{k}",
                               "--generations", "1", "--population", "8", "--no-html", "--quiet")
        assert rc == 0, err
        assert (elsewhere / f"layout{k}" / "pareto.csv").is_file()
    rc, out, err = run_cli(capsys, "optimize", "kaul2019", "--study", "kaul2019-isolatorz", "--out", "x")
    assert rc == 2 and err.count("\n") == 1 and "shipped: kaul2019-isolators" in err, err


def test_reproduce_takes_targets_by_name(elsewhere, capsys):
    rc, by_name, err = run_cli(capsys, "reproduce", "kaul2019", "--targets", "paper-table1")
    assert rc == 0, err
    rc, by_path, err = run_cli(capsys, "reproduce", "kaul2019", "--targets",
                               str(shipped_file("targets", "paper-table1")))
    assert rc == 0, err
    assert by_name == by_path and "Table 1" in by_name


# --------------------------------------------------------------------------- isoride list

def test_list_shows_every_shipped_file_with_topology_and_dofs(capsys):
    rc, out, err = run_cli(capsys, "list", "--json")
    assert rc == 0 and err == ""
    doc = json.loads(out)
    assert set(doc) == {"models", "studies", "target sets"}
    assert [r["name"] for r in doc["models"]] == installed("model")
    assert [r["name"] for r in doc["studies"]] == installed("study")
    assert [r["name"] for r in doc["target sets"]] == installed("targets")
    import tomllib

    from isoride.core.config import with_base

    for row in doc["models"]:
        path = shipped_file("model", row["name"])
        raw = with_base(tomllib.loads(path.read_text(encoding="utf-8")), path)
        n_iso = len(raw.get("isolators", []))
        kin = {"paper": "paper", "rigid-body": "rigidbody"}[raw["model"]["kinematics"]]
        base = f"{kin}_iso{n_iso}" if n_iso else f"{kin}_rigid"
        added = sum(len(b["dofs"]) for b in raw.get("bodies", []))
        assert row["topology"] == base if not added else row["topology"].startswith(base + "_")
        assert row["dofs"] == (8 if n_iso else 5) + added   # the paper's 8 DOFs; 3 fewer when bolted on
        assert row["description"] == raw["model"].get("description", "")
    study = tomllib.loads(shipped_file("study", "kaul2019-isolators").read_text(encoding="utf-8"))
    assert doc["studies"][0]["description"] == study["study"]["description"]

    rc, text, err = run_cli(capsys, "list")
    assert rc == 0 and err == ""
    for row in doc["models"]:
        line = next(ln for ln in text.splitlines() if ln.split()[:1] == [row["name"]])
        assert f"{row['topology']}" in line and f"{row['dofs']} DOFs" in line
    for name in installed("study") + installed("targets"):
        assert any(ln.split()[:1] == [name] for ln in text.splitlines()), name


def test_help_names_isoride_list_and_the_examples_ship(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "(isoride list describes them)" in text
    assert "list the models, studies and target sets that ship with isoride" in text
    for kind, plural in (("model", "models"), ("study", "studies"), ("targets", "target sets")):
        assert f"{plural}:{','.join(installed(kind))}".replace(" ", "") in text.replace(" ", "")  # wrapped at hyphens


# --------------------------------------------------------------------------- help text

def test_every_option_of_every_command_has_help():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, p in [("isoride", parser), *sub.choices.items()]:
        for action in p._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            if not (action.help or "").strip():
                missing.append(f"{name} {'/'.join(action.option_strings) or action.dest}")
    assert not missing, missing
    assert {"list", "frf", "transfer", "time", "calibrate", "sweep", "optimize", "engine", "fmu"} <= set(sub.choices)


# --------------------------------------------------------------------------- conflicts

@pytest.mark.parametrize("argv,names", [
    (["psd", "kaul2019", "--road", "B", "--gd", "3e-5"], ("--road B", "--gd")),
    (["comfort", "kaul2019", "--road", "C", "--gd", "3e-5"], ("--road C", "--gd")),
    (["compare", "kaul2019", "--road", "a", "--gd", "3e-5"], ("--road A", "--gd")),
    (["sweep", "kaul2019", "--vary", "c_r=400:900:2", "--road", "B", "--gd", "3e-5"], ("--road B", "--gd")),
    (["psd", "kaul2019", "--waviness", "3"], ("--waviness", "--gd")),
    (["comfort", "kaul2019", "--road", "B", "--waviness", "3"], ("--waviness", "--gd")),
    (["time", "kaul2019", "--seed", "3"], ("--seed", "--random")),
    (["calibrate", "kaul2019", "--targets", "paper-table1", "--free", "c_f", "--out", "o", "--starts", "1",
      "--seed", "3"], ("--seed", "--starts 1")),
    (["sweep", "kaul2019", "--vary", "c_r=400:900:2", "--workers", "2", "--scheduler", "tcp://127.0.0.1:9"],
     ("--workers", "--scheduler", "tcp://127.0.0.1:9")),
    (["optimize", "kaul2019", "--study", "kaul2019-isolators", "--out", "o", "--workers", "2",
      "--scheduler", "tcp://127.0.0.1:9"], ("--workers", "--scheduler")),
])
def test_options_without_effect_are_refused(elsewhere, capsys, argv, names):
    rc, out, err = run_cli(capsys, *argv)
    assert rc == 2 and out == "" and err.count("\n") == 1 and err.startswith("isoride: error: "), err
    for n in names:
        assert n in err, (n, err)
    assert not (elsewhere / "o").exists()


def test_workers_with_a_scheduler_from_the_environment_is_refused(elsewhere, capsys, monkeypatch):
    monkeypatch.setenv("ISORIDE_SCHEDULER", "tcp://127.0.0.1:9")
    rc, out, err = run_cli(capsys, "sweep", "kaul2019", "--vary", "c_r=400:900:2", "--workers", "2")
    assert rc == 2 and "$ISORIDE_SCHEDULER" in err and "tcp://127.0.0.1:9" in err, err


@pytest.mark.parametrize("command", [["psd"], ["comfort"], ["compare"], ["sweep", "--vary", "c_r=400:900:2"]])
def test_road_options_keep_their_meaning(command):
    from isoride.analysis.roads import ISO8608_CLASSES, RoadSpectrum, road_spectrum
    from isoride.cli.commands import _road
    from isoride.cli.options import refuse_conflicts

    cases = [([], RoadSpectrum(ISO8608_CLASSES["A"], label="ISO 8608 class A")),
             (["--road", "c"], RoadSpectrum(ISO8608_CLASSES["C"], label="ISO 8608 class C")),
             (["--gd", "3e-5"], RoadSpectrum(3e-5, 2.0)), (["--gd", "3e-5", "--waviness", "2.5"], RoadSpectrum(3e-5, 2.5))]
    for extra, want in cases:
        args = build_parser().parse_args([command[0], "kaul2019", *command[1:], *extra])
        refuse_conflicts(args)
        assert road_spectrum(_road(args)) == want, extra
    assert ISO8608_CLASSES["A"] == 16e-6 and ISO8608_CLASSES["C"] == 256e-6      # ISO 8608 Table 2 (geometric mean)


def test_psd_with_a_custom_road_is_that_road(elsewhere, capsys):
    from isoride.analysis.roads import RoadSpectrum
    from isoride.kernels.system import DEFAULT_BAND_HZ, frequency_grid

    model = isoride.load("kaul2019")
    f = frequency_grid(*DEFAULT_BAND_HZ, 60)
    rc, out, err = run_cli(capsys, "psd", "kaul2019", "--points", "60", "--gd", "3e-5", "--waviness", "2.5")
    assert rc == 0, err
    want = model.psd(f, speed=20.0, road=RoadSpectrum(3e-5, 2.5), route="solve").rms
    rows = [ln.split() for ln in out.splitlines() if ln.split()[:1] in ([d] for d in model.dofs)]
    np.testing.assert_allclose([float(r[1]) for r in rows], want, rtol=1e-3)       # printed to 4 digits


def test_seed_with_a_random_road_is_used(elsewhere, capsys):
    outs = []
    for seed in ("1", "1", "2"):
        rc, out, err = run_cli(capsys, "time", "kaul2019", "--random", "C", "--seed", seed, "--duration", "0.5")
        assert rc == 0, err
        outs.append(out)
    assert "seed 1" in outs[0] and outs[0] == outs[1] and outs[1] != outs[2]
    rc, out, err = run_cli(capsys, "time", "kaul2019", "--random", "C", "--duration", "0.5")
    assert rc == 0 and "seed 0" in out, err


# --------------------------------------------------------------------------- derivation progress

def _fake_derivation(monkeypatch, tmp_path):
    """derive_files replaced by one that runs every step and returns a loadable module."""
    from isoride.derive import build

    monkeypatch.setenv("ISORIDE_CACHE_DIR", str(tmp_path / "cache"))

    def derive_files(name, step=None, sensitivities=True):
        for k, what in enumerate(build.DERIVE_STEPS, 1):
            step(k, what)
        return {f"{name}.py": f"TOPOLOGY = {name!r}\n"}
    monkeypatch.setattr(build, "derive_files", derive_files)


def test_a_derivation_is_quiet_in_library_use_and_logged_when_asked(tmp_path, monkeypatch, capfd, caplog):
    pytest.importorskip("sympy")
    from isoride.derive.build import DERIVE_STEPS
    from isoride.kernels import loader

    _fake_derivation(monkeypatch, tmp_path)
    module, entry = loader._derive_on_the_fly("paper_iso1")
    assert module.TOPOLOGY == "paper_iso1"
    assert capfd.readouterr().err == ""                       # nothing on stderr by default
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]

    caplog.clear()
    with caplog.at_level(logging.INFO, logger="isoride"):
        loader._derive_on_the_fly("paper_iso1")               # cached now: no derivation
        assert caplog.messages == []
        monkeypatch.setenv("ISORIDE_CACHE_DIR", str(tmp_path / "cache2"))
        loader._derive_on_the_fly("paper_iso1")
    msgs = caplog.messages
    assert all(r.name == "isoride.kernels.loader" for r in caplog.records)
    assert msgs[0] == "deriving topology paper_iso1 (first use, with SymPy; cached afterwards)"
    for k, what in enumerate(DERIVE_STEPS, 1):
        assert re.fullmatch(rf"deriving paper_iso1, step {k} of {len(DERIVE_STEPS)}: {re.escape(what)} "
                            r"\(\d+ s so far\)", msgs[k]), msgs[k]
    assert re.fullmatch(r"derived topology paper_iso1 in \d+ s; cached in .*paper_iso1-.*", msgs[-1])
    assert len(msgs) == len(DERIVE_STEPS) + 2


def test_a_derived_kernel_says_when_it_compiles_and_a_committed_one_does_not(monkeypatch, tmp_path, caplog):
    """The C kernel of a derived topology (not committed) is compiled on its first use, some
    seconds: the progress log says so and how long it took, once; a cached library loads quietly,
    and a committed topology's kernel compiles quietly (once per machine)."""
    from isoride.kernels import loader

    committed = loader.get_kernel("paper_iso2")
    if committed.c_library() is None:
        pytest.skip("no C compiler: no kernel to compile")
    monkeypatch.setenv("ISORIDE_CACHE_DIR", str(tmp_path / "cache"))       # nothing compiled yet
    with caplog.at_level(logging.INFO, logger="isoride.kernels.loader"):
        for _ in range(2):                                                   # compiled, then cached
            derived = loader.Kernel(committed.module, committed.source_dir, topology=object())
            assert derived.c_library() is not None
        assert caplog.messages[0] == "compiling the C kernel of paper_iso2 (first use; cached afterwards)"
        assert re.fullmatch(r"compiled the C kernel of paper_iso2 in \d+ s", caplog.messages[1])
        assert len(caplog.messages) == 2, caplog.messages
    asked = []

    def compile_shared(*args, on_build=None):
        asked.append(on_build)
        raise loader.CompilerUnavailable("not this time")

    monkeypatch.setattr(loader, "compile_shared", compile_shared)
    with pytest.warns(loader.CFallbackWarning, match="not this time"):
        loader.Kernel(committed.module, committed.source_dir).c_library()      # committed: compiled quietly
    assert asked == [None]


@pytest.mark.parametrize("json_out", [False, True])
def test_the_cli_shows_isoride_progress_on_stderr(capsys, monkeypatch, json_out):
    import isoride.model as model_module
    from isoride.cli.main import PROGRESS_LOGGER
    from isoride.kernels import loader

    real = model_module.get_kernel

    def get_kernel(top):
        loader.log.info("deriving topology %s (first use, with SymPy; cached afterwards)", top.name)
        loader.log.debug("not shown")
        logging.getLogger("isoride").info("not progress: the package's logger")
        logging.getLogger("isoride.studies.sweep").info("not progress: another module's logger")
        return real(top)
    monkeypatch.setattr(model_module, "get_kernel", get_kernel)
    rc, out, err = run_cli(capsys, "modal", "kaul2019", *(["--json"] if json_out else []))
    assert rc == 0
    assert err == "isoride: deriving topology paper_iso2 (first use, with SymPy; cached afterwards)\n"
    assert loader.log.name == PROGRESS_LOGGER
    for name in ("isoride", PROGRESS_LOGGER):                    # undone after the command
        assert logging.getLogger(name).handlers == [] and logging.getLogger(name).level == logging.NOTSET
    rc, out, err = run_cli(capsys, "modal", "kaul2019")
    assert err.count("deriving") == 1


ONE_ISOLATOR = re.compile(r"\n\[\[isolators\]\]\nname = \"rear\".*?(?=\n\n)", re.S)


@pytest.mark.slow
def test_a_real_first_use_says_so_on_stderr_and_then_is_cached(tmp_path):
    """kaul2019 on its front isolator alone: paper_iso1, which ships no kernel (and which the
    model check then refuses: one isolator leaves the powertrain free to pitch about it)."""
    pytest.importorskip("sympy")
    text = shipped_file("model", "kaul2019").read_text(encoding="utf-8")
    one = ONE_ISOLATOR.sub("", text, count=1)
    one = re.sub(r"\nrear = \{ clearance.*", "", one, count=1)          # and the rear isolator's snubber
    assert one.count("[[isolators]]") == 1
    cfg = tmp_path / "one.toml"
    cfg.write_text(one, encoding="utf-8")
    assert load_config(cfg).topology.name == "paper_iso1"
    env = {**os.environ, "ISORIDE_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("ISORIDE_DEBUG", None)
    cmd = [sys.executable, "-m", "isoride", "modal", str(cfg)]
    first = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    lines = first.stderr.splitlines()
    assert lines[0] == "isoride: deriving topology paper_iso1 (first use, with SymPy; cached afterwards)", lines
    # The kernel's two steps; the sensitivities wait for a gradient.
    assert [ln.split(":")[1] for ln in lines[1:3]] == [" deriving paper_iso1, step 1 of 2",
                                                       " deriving paper_iso1, step 2 of 2"], lines
    assert lines[3].startswith("isoride: derived topology paper_iso1 in ") and "cached in" in lines[3]
    assert first.returncode == 2 and len(lines) == 5 and lines[4].startswith("isoride: error: "), lines
    second = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert second.returncode == 2 and second.stderr.splitlines() == lines[4:]     # loaded from the cache, quietly
