"""Hardening: outputs never delete what they did not write and keep the umask's permissions,
the kernel cache verifies what it loads, the command line fails in one line, thread counts
stay within the cores available."""
import argparse
import json
import os
import re
import shutil
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import isoride
from conftest import ISORIDE, ROOT, cli, random_values, run
from isoride.cli.main import build_parser
from isoride.core.errors import InputError, KernelError
from isoride.core.output import (MANIFEST, OutputError, check_folder_target, verify_folder, write_folder,
                                 write_text_atomic)
from reference_assembly import assemble


def umask() -> int:
    old = os.umask(0o022)
    os.umask(old)
    return old


def mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def one_line_error(text: str, status_line="isoride"):
    lines = [ln for ln in text.splitlines() if ln.strip()]
    assert len(lines) == 1, text
    assert "Traceback" not in text
    return lines[0]


def env_with(**extra):
    env = {k: v for k, v in os.environ.items() if not k.startswith("ISORIDE_")}
    env.update({k: str(v) for k, v in extra.items()})
    return env


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A private cache folder of this test only."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("ISORIDE_CACHE_DIR", str(folder))
    return folder


# ------------------------------------------------------------------------------- outputs

def test_report_into_the_current_project_folder_is_refused(tmp_path, monkeypatch, capsys):
    (tmp_path / "thesis.tex").write_text("my work\n")
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "run1.csv").write_text("1,2\n")
    monkeypatch.chdir(tmp_path)
    rc, _, err = cli(capsys, "report", "kaul2019", "--out", ".")
    assert rc == 2 and "current folder" in one_line_error(err)
    assert (tmp_path / "thesis.tex").read_text() == "my work\n"
    assert (tmp_path / "data" / "run1.csv").read_text() == "1,2\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "thesis.tex"]


def test_report_into_a_foreign_folder_or_onto_a_file_is_refused(tmp_path, capsys):
    folder = tmp_path / "project"
    folder.mkdir()
    (folder / "notes.md").write_text("keep\n")
    rc, _, err = cli(capsys, "report", "kaul2019", "--out", str(folder))
    assert rc == 2 and "did not write" in one_line_error(err)
    assert [p.name for p in folder.iterdir()] == ["notes.md"]
    target = tmp_path / "existing.txt"
    target.write_text("precious\n")
    rc, _, err = cli(capsys, "report", "kaul2019", "--out", str(target))
    assert rc == 2 and "is a file" in one_line_error(err)
    assert target.read_text() == "precious\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["existing.txt", "project"]   # nothing moved aside


@pytest.fixture
def cheap_report(monkeypatch):
    """write_report with its figures and page replaced by small files of known content."""
    from isoride.present import report

    content = {"fig.png": b"first"}

    def figures(model, out, settings):
        for name, data in content.items():
            (out / name).write_bytes(data)
        return [], None

    monkeypatch.setattr(report, "_figures", figures)
    monkeypatch.setattr(report, "_html", lambda *a, **k: "<html></html>\n")
    return report, content


def test_report_replaces_its_own_output_whole_and_nothing_else(tmp_path, cheap_report):
    report, content = cheap_report
    model = isoride.load("kaul2019")
    out = tmp_path / "rep"
    report.write_report(model, out)
    assert sorted(p.name for p in out.iterdir()) == sorted([MANIFEST, "fig.png", "index.html"])
    assert verify_folder(out, report.REPORT_KIND) is None
    content.clear()
    content["other.png"] = b"second"
    report.write_report(model, out)                      # an earlier report: replaced whole
    assert sorted(p.name for p in out.iterdir()) == sorted([MANIFEST, "other.png", "index.html"])
    assert (out / "other.png").read_bytes() == b"second"
    doc = json.loads((out / MANIFEST).read_text())
    import hashlib

    assert doc["files"]["other.png"] == hashlib.sha256(b"second").hexdigest()
    (out / "mine.txt").write_text("added by hand\n")
    with pytest.raises(OutputError, match="mine.txt"):
        report.write_report(model, out)
    assert (out / "mine.txt").read_text() == "added by hand\n"
    (out / "mine.txt").unlink()
    (out / "index.html").write_text("edited\n")
    with pytest.raises(OutputError, match="changed"):
        report.write_report(model, out)
    assert (out / "index.html").read_text() == "edited\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]         # no staging leftovers


def test_a_report_from_before_manifests_is_replaced_but_a_web_page_is_not(tmp_path, cheap_report):
    report, content = cheap_report
    model = isoride.load("kaul2019")
    old = tmp_path / "old"
    old.mkdir()
    (old / "index.html").write_text('<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
                                    "<title>isoride report: kaul2019</title></head></html>\n")
    (old / "fig02_modes.png").write_bytes(b"old figure")
    report.write_report(model, old)
    assert sorted(p.name for p in old.iterdir()) == sorted([MANIFEST, "fig.png", "index.html"])
    site = tmp_path / "site"
    site.mkdir()
    (site / "index.html").write_text("<title>My page</title>\n")
    (site / "fig01_photo.png").write_bytes(b"mine")
    with pytest.raises(OutputError, match="did not write"):
        report.write_report(model, site)
    assert (site / "index.html").read_text() == "<title>My page</title>\n"


def test_a_failed_report_leaves_the_earlier_one_untouched(tmp_path, cheap_report, monkeypatch):
    report, content = cheap_report
    model = isoride.load("kaul2019")
    out = tmp_path / "rep"
    report.write_report(model, out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def broken(model, out, settings):
        (out / "half.png").write_bytes(b"half")
        raise RuntimeError("plotting failed")

    monkeypatch.setattr(report, "_figures", broken)
    with pytest.raises(RuntimeError):
        report.write_report(model, out)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


def test_derive_refuses_a_folder_it_did_not_write_before_deriving(tmp_path, capsys, monkeypatch):
    pytest.importorskip("sympy")
    from isoride.derive import build

    folder = tmp_path / "src"
    folder.mkdir()
    mine = {"tool.py": "print('mine')\n", "lib.c": "int f(void);\n", "README.md": "# mine\n"}
    for name, text in mine.items():
        (folder / name).write_text(text)
    monkeypatch.setattr(build, "render_tree", lambda *a, **k: pytest.fail("derived before checking"))
    rc, _, err = cli(capsys, "derive", "--out", str(folder))
    assert rc == 2 and "did not write" in one_line_error(err)
    assert {p.name: p.read_text() for p in folder.iterdir()} == mine
    target = tmp_path / "hostname"
    target.write_text("myhost\n")
    rc, _, err = cli(capsys, "derive", "--out", str(target))
    assert rc == 2 and "is a file" in one_line_error(err)
    assert target.read_text() == "myhost\n"


def _generated(name: str, body: str) -> str:
    return f"# Generated by `isoride derive` from templates/x.jinja for topology {name}.\n{body}"


def test_derive_replaces_only_its_own_output(tmp_path):
    pytest.importorskip("sympy")
    from isoride.derive.build import write_tree

    out = tmp_path / "gen"
    first = {"alpha_iso1.py": _generated("alpha_iso1", "A = 1\n"), "beta_iso1.py": _generated("beta_iso1", "B = 1\n")}
    write_tree(first, out, prune=True)
    (out / "__pycache__").mkdir()
    (out / "__pycache__" / "alpha_iso1.cpython-311.pyc").write_bytes(b"\0")
    assert sorted(p.name for p in out.iterdir()) == ["__init__.py", "__pycache__", "alpha_iso1.py", "beta_iso1.py"]
    assert '"alpha_iso1"' in (out / "__init__.py").read_text()
    # Adding one kernel keeps the others; a full run removes the stale ones, and only those.
    write_tree({"gamma_iso1.py": _generated("gamma_iso1", "G = 1\n")}, out, prune=False)
    assert sorted(p.name for p in out.glob("*.py")) == ["__init__.py", "alpha_iso1.py", "beta_iso1.py", "gamma_iso1.py"]
    removed = write_tree({"alpha_iso1.py": _generated("alpha_iso1", "A = 2\n")}, out, prune=True)
    assert removed == ["beta_iso1.py", "gamma_iso1.py"]
    assert sorted(p.name for p in out.iterdir()) == ["__init__.py", "alpha_iso1.py"]
    assert (out / "alpha_iso1.py").read_text().endswith("A = 2\n")
    # A file derive did not write makes the folder someone else's.
    (out / "notes.py").write_text("x = 1  # mine\n")
    with pytest.raises(OutputError, match="did not write"):
        write_tree(first, out, prune=True)
    assert (out / "notes.py").read_text() == "x = 1  # mine\n"


def test_new_files_get_the_umasks_permissions_and_existing_ones_keep_theirs(tmp_path):
    old = os.umask(0o027)
    try:
        write_text_atomic(tmp_path / "new.csv", "a\n")
        assert mode(tmp_path / "new.csv") == 0o666 & ~0o027
        os.umask(0o022)
        write_text_atomic(tmp_path / "other.csv", "a\n")
        assert mode(tmp_path / "other.csv") == 0o644
        existing = tmp_path / "shared.toml"
        existing.write_text("old\n")
        os.chmod(existing, 0o664)
        write_text_atomic(existing, "new\n")
        assert existing.read_text() == "new\n" and mode(existing) == 0o664
        write_folder(tmp_path / "folder", {"a.txt": "x"}, kind="test writer")
        assert mode(tmp_path / "folder") == 0o755 and mode(tmp_path / "folder" / "a.txt") == 0o644
    finally:
        os.umask(old)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", "new.csv", "other.csv", "shared.toml"]


def test_csv_output_is_written_with_the_umask_mode_and_the_models_numbers(tmp_path, capsys):
    path = tmp_path / "modes.csv"
    rc, _, err = cli(capsys, "modal", "kaul2019", "--csv", str(path))
    assert rc == 0, err
    assert mode(path) == 0o666 & ~umask()
    rows = path.read_text().splitlines()
    header = rows[0].split(",")
    col = header.index("undamped (Hz)")
    got = np.sort([float(r.split(",")[col]) for r in rows[1:]])
    M, _, K, _, _ = isoride.load("kaul2019").matrices()
    want = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real) / (2 * np.pi))
    np.testing.assert_allclose(got, want, rtol=1e-9)


@pytest.mark.parametrize("where", ["", "{tmp}", "{tmp}/plain.txt/out.csv"])
def test_csv_to_nowhere_a_folder_or_below_a_file_is_one_line(tmp_path, capsys, where):
    (tmp_path / "plain.txt").write_text("x\n")
    rc, out, err = cli(capsys, "modal", "kaul2019", "--csv", where.format(tmp=tmp_path))
    assert rc == 2 and out == ""
    one_line_error(err)
    assert (tmp_path / "plain.txt").read_text() == "x\n"


@pytest.mark.parametrize("command", [("report", "kaul2019"), ("optimize", "kaul2019", "--study", "kaul2019-isolators")])
def test_an_output_folder_below_a_file_says_so(tmp_path, capsys, command):
    """--out plain.txt/sub: the file in the way is named as no folder (it said permission denied)."""
    (tmp_path / "plain.txt").write_text("x\n")
    rc, out, err = cli(capsys, *command, "--out", str(tmp_path / "plain.txt" / "sub"))
    assert rc == 2 and out == ""
    assert one_line_error(err) == f"isoride: error: cannot write {tmp_path / 'plain.txt' / 'sub'}: " \
                                  f"{tmp_path / 'plain.txt'} is not a folder"


def read_only_folder(tmp_path, name):
    """A folder this user cannot write ``name`` into: a read-only one of its own, or for root
    /sys/fs (root writes anywhere but where the kernel forbids it); skips where there is none."""
    if os.geteuid() == 0:
        ro = Path("/sys/fs")
        if not ro.is_dir() or (ro / name).exists() or os.stat(ro).st_mode & 0o022:
            pytest.skip("no folder here that even root cannot write into")
        return ro
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o700)
    os.chmod(ro, 0o500)
    return ro


def test_csv_into_a_read_only_folder_is_one_line(tmp_path, capsys):
    ro = read_only_folder(tmp_path, "x.csv")
    rc, _, err = cli(capsys, "modal", "kaul2019", "--csv", str(ro / "x.csv"))
    assert rc == 2 and "permission denied" in one_line_error(err).lower()
    assert not (ro / "x.csv").exists()


def test_reproduce_out_to_a_folder_is_one_line(tmp_path, capsys):
    rc, _, err = cli(capsys, "reproduce", "kaul2019", "--out", str(tmp_path))
    assert rc == 2 and "folder" in one_line_error(err)


# --------------------------------------------------------------------------------- cache

def test_cache_folder_from_platformdirs_honouring_xdg_and_the_override(tmp_path, monkeypatch):
    from isoride.kernels.cache import cache_dir, cache_subdir

    monkeypatch.delenv("ISORIDE_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_dir() == tmp_path / "xdg" / "isoride"
    assert mode(tmp_path / "xdg" / "isoride") == 0o700
    monkeypatch.setenv("ISORIDE_CACHE_DIR", str(tmp_path / "mine"))
    assert cache_subdir("c") == tmp_path / "mine" / "c"
    assert mode(tmp_path / "mine") == 0o700 and mode(tmp_path / "mine" / "c") == 0o700
    monkeypatch.setenv("ISORIDE_CACHE_DIR", "")
    with pytest.raises(KernelError, match="empty"):
        cache_dir()


def test_a_cache_folder_others_may_write_or_own_is_refused(tmp_path, monkeypatch):
    from isoride.core import cachedir as cachemod

    folder = tmp_path / "shared"
    folder.mkdir()
    os.chmod(folder, 0o775)
    monkeypatch.setenv("ISORIDE_CACHE_DIR", str(folder))
    with pytest.raises(KernelError, match=re.escape(str(folder)) + ".*writable by group or others.*chmod"):
        cachemod.cache_dir()
    os.chmod(folder, 0o700)
    assert cachemod.cache_dir() == folder
    real = os.geteuid()
    monkeypatch.setattr(cachemod.os, "geteuid", lambda: real + 1)
    with pytest.raises(KernelError, match="belongs to another user.*ISORIDE_CACHE_DIR"):
        cachemod.cache_dir()


def test_an_untrusted_cache_stops_the_c_route_with_one_line(tmp_path, cc):
    folder = tmp_path / "shared"
    folder.mkdir()
    os.chmod(folder, 0o777)
    r = run([*ISORIDE, "sweep", "kaul2019", "--vary", "k_f=0.9x:1.1x:2", "--points", "8", "--route", "c"],
            env=env_with(ISORIDE_CACHE_DIR=folder))
    assert r.returncode == 2
    assert str(folder) in one_line_error(r.stderr) and "writable by group or others" in r.stderr
    assert list(folder.iterdir()) == []


TINY = "int tiny_answer(void) { return 42; }\n"
PLANT = textwrap.dedent("""\
    #include <stdio.h>
    #include <stdlib.h>
    __attribute__((constructor)) static void planted(void) {
        FILE *f = fopen(getenv("PLANT_MARK"), "w");
        if (f) { fputs("constructor ran", f); fclose(f); }
    }
    int tiny_answer(void) { return -1; }
    """)

LOAD_TINY = """
import sys
from isoride.kernels.cbuild import compile_shared, load_library
lib = load_library(compile_shared([sys.argv[1]], [], "tiny"))
print(lib.tiny_answer())
"""


@pytest.fixture
def tiny(tmp_path, cache, cc):
    """A one-function C source and its library, built through the cache."""
    from isoride.kernels.cbuild import compile_shared

    src = tmp_path / "tiny.c"
    src.write_text(TINY)
    lib = compile_shared([src], [], "tiny")
    plant = tmp_path / "plant.c"
    plant.write_text(PLANT)
    subprocess.run([cc, "-shared", "-fPIC", "-o", str(tmp_path / "plant.so"), str(plant)], check=True)
    return src, lib, tmp_path / "plant.so"


def load_tiny(src, cache, mark):
    return run([sys.executable, "-c", LOAD_TINY, str(src)],
               env=env_with(ISORIDE_CACHE_DIR=cache, PLANT_MARK=mark), timeout=600)


def test_cache_entries_are_created_private_with_a_manifest(tiny, cache):
    src, lib, _ = tiny
    assert lib.is_file() and lib.is_relative_to(cache / "c")
    assert mode(cache) == 0o700 and mode(cache / "c") == 0o700 and mode(lib.parent) == 0o700
    assert verify_folder(lib.parent, "isoride C build") is None
    r = load_tiny(src, cache, "/nonexistent/mark")
    assert r.returncode == 0 and r.stdout.split() == ["42"], r.stderr


@pytest.mark.parametrize("how", ["replaced", "without manifest", "truncated", "empty"])
def test_a_planted_or_broken_library_is_rebuilt_not_loaded(tiny, cache, tmp_path, how):
    src, lib, plant = tiny
    mark = tmp_path / "constructor-ran"
    if how == "replaced":
        shutil.copyfile(plant, lib)
    elif how == "without manifest":
        shutil.rmtree(lib.parent)
        lib.parent.mkdir(mode=0o700)
        shutil.copyfile(plant, lib)
    elif how == "truncated":
        data = lib.read_bytes()
        lib.write_bytes(data[: len(data) // 2])
    else:
        lib.write_bytes(b"")
    r = load_tiny(src, cache, mark)
    assert r.returncode == 0 and r.stdout.split() == ["42"], (r.returncode, r.stderr)
    assert not mark.exists()
    assert verify_folder(lib.parent, "isoride C build") is None


def test_a_compiler_that_writes_nothing_leaves_no_library(tmp_path, cache, cc, monkeypatch):
    from isoride.kernels.cbuild import CompilerUnavailable, compile_shared, load_library

    fake = tmp_path / "fakecc"
    fake.write_text("#!/bin/sh\nexit 0\n")
    fake.chmod(0o755)
    src = tmp_path / "tiny.c"
    src.write_text(TINY)
    monkeypatch.setenv("CC", str(fake))
    with pytest.raises(CompilerUnavailable, match="wrote no library"):
        compile_shared([src], [], "tiny")
    assert list((cache / "c").iterdir()) == []
    monkeypatch.delenv("CC")
    assert load_library(compile_shared([src], [], "tiny")).tiny_answer() == 42


def test_a_hanging_compiler_is_stopped(tmp_path, cache):
    fake = tmp_path / "slowcc"
    fake.write_text("#!/bin/sh\nsleep 300 &\nsleep 300\n")       # a child that holds the pipes too
    fake.chmod(0o755)
    src = tmp_path / "tiny.c"
    src.write_text(TINY)
    code = f"""
from isoride.kernels.cbuild import CompilerUnavailable, compile_shared
try:
    compile_shared([{str(src)!r}], [], "tiny")
except CompilerUnavailable as exc:
    print(exc)
"""
    r = run([sys.executable, "-c", code], env=env_with(ISORIDE_CACHE_DIR=cache, CC=fake, ISORIDE_CC_TIMEOUT=1),
            timeout=120)
    assert r.returncode == 0, r.stderr
    assert "did not finish" in r.stdout and "ISORIDE_CC_TIMEOUT" in r.stdout


def test_c_builds_are_keyed_by_the_host_cpu(tiny, monkeypatch):
    from isoride.kernels import cbuild

    src, lib, _ = tiny
    with open("/proc/cpuinfo") as fh:
        flags = next((ln.split(":", 1)[1].split() for ln in fh if ln.startswith(("flags", "Features"))), None)
    if flags is not None:
        assert " ".join(flags) in cbuild.host_cpu()
    monkeypatch.setattr(cbuild, "host_cpu", lambda: "another CPU without avx512f")
    other = cbuild.compile_shared([src], [], "tiny")
    assert other != lib and other.parent.parent == lib.parent.parent
    assert cbuild.load_library(other).tiny_answer() == 42


# ------------------------------------------------------------------- derived-kernel cache

FIVE = "".join(f'''
[[isolators]]
name = "extra{i}"
position = ["{40 * i} mm", "{150 - 30 * i} mm"]
stiffness = ["{100 + 20 * i} N/mm", "{90 + 10 * i} N/mm"]
damping = ["100 N*s/m", "120 N*s/m"]
angle = "{10 * i} deg"
''' for i in range(3))

KERNEL_OF = """
import json, sys
if sys.argv[2] == "no-sympy":
    sys.modules["sympy"] = None
import numpy as np
from isoride.core.topology import Topology
from isoride.kernels.loader import get_kernel
k = get_kernel(sys.argv[1])
P = np.array(json.loads(sys.argv[3]))
print(json.dumps({"dir": str(k.source_dir), "sympy": "sympy" in sys.modules and sys.modules["sympy"] is not None,
                  "M": [m.tolist() for m in k.module.matrices(P)]}))
"""


def kernel_in_subprocess(name, cache, sympy=True, values=None):
    from isoride.core.topology import Topology

    top = Topology.from_name(name)
    values = values or random_values(top, np.random.default_rng(7))
    P = [values[n] for n in top.parameter_names]
    r = run([sys.executable, "-c", KERNEL_OF, name, "sympy" if sympy else "no-sympy", json.dumps(P)],
            env=env_with(ISORIDE_CACHE_DIR=cache), timeout=900)
    return r, top, values


@pytest.fixture(scope="module")
def derived(tmp_path_factory):
    """paper_iso1 (no committed kernel) derived once into a cache of its own."""
    pytest.importorskip("sympy")
    cache = tmp_path_factory.mktemp("derived") / "cache"
    r, _, _ = kernel_in_subprocess("paper_iso1", cache)
    assert r.returncode == 0, r.stderr
    return cache, Path(json.loads(r.stdout)["dir"])


def copy_cache(derived, tmp_path):
    cache, entry = derived
    dest = tmp_path / "cache"
    shutil.copytree(cache, dest)
    return dest, dest / entry.relative_to(cache)


def check_against_reference(r, top, values):
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    for got, want in zip(out["M"], assemble(top, values)):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)
    return out


@pytest.mark.slow
def test_a_derived_kernel_is_looked_up_before_deriving_and_loads_without_sympy(derived, tmp_path):
    cache, entry = copy_cache(derived, tmp_path)
    assert entry.parent == cache / "derived" and entry.name.startswith("paper_iso1-")
    assert mode(entry) == 0o700 and verify_folder(entry, "isoride derived kernel") is None
    r, top, values = kernel_in_subprocess("paper_iso1", cache, sympy=True)
    out = check_against_reference(r, top, values)
    assert out["dir"] == str(entry) and not out["sympy"]          # found in the cache: SymPy never imported
    r, top, values = kernel_in_subprocess("paper_iso1", cache, sympy=False)
    assert check_against_reference(r, top, values)["dir"] == str(entry)
    assert sorted(p.name for p in (cache / "derived").iterdir()) == [entry.name]


@pytest.mark.slow
def test_a_truncated_derived_kernel_is_derived_again(derived, tmp_path):
    cache, entry = copy_cache(derived, tmp_path)
    py = entry / "paper_iso1.py"
    whole = py.read_bytes()
    py.write_bytes(whole[: len(whole) // 2])
    r, _, _ = kernel_in_subprocess("paper_iso1", cache, sympy=False)    # cannot derive: one clear error
    assert r.returncode == 1 and "SyntaxError" not in r.stderr
    assert "isoride[derive]" in r.stderr and "paper_iso1" in r.stderr
    assert not entry.exists()
    cache, entry = copy_cache(derived, tmp_path / "again")
    py = entry / "paper_iso1.py"
    py.write_bytes(whole[: len(whole) // 2])
    r, top, values = kernel_in_subprocess("paper_iso1", cache, sympy=True)
    out = check_against_reference(r, top, values)
    assert (Path(out["dir"]) / "paper_iso1.py").read_bytes() == whole


@pytest.mark.slow
def test_a_planted_derived_module_is_not_run(derived, tmp_path):
    cache, entry = copy_cache(derived, tmp_path)
    mark = tmp_path / "ran"
    (entry / "paper_iso1.py").write_text(f"open({str(mark)!r}, 'w').write('planted')\n")
    r, top, values = kernel_in_subprocess("paper_iso1", cache, sympy=True)
    check_against_reference(r, top, values)
    assert not mark.exists()


def test_a_topology_to_derive_with_a_read_only_cache_is_one_line(tmp_path):
    ro = read_only_folder(tmp_path, "derived")
    cfg = tmp_path / "five.toml"
    cfg.write_text((ROOT / "models" / "kaul2019.toml").read_text() + FIVE)
    r = run([*ISORIDE, "modal", str(cfg)], env=env_with(ISORIDE_CACHE_DIR=ro))
    assert r.returncode == 2, r.stderr
    line = one_line_error(r.stderr)
    assert "paper_iso5" in line and str(ro) in line and "ISORIDE_CACHE_DIR" in line


# -------------------------------------------------------------------- command-line errors

@pytest.mark.parametrize("argv, word", [
    (["time", "kaul2019", "--dt", "nan"], "--dt"),
    (["time", "kaul2019", "--duration", "inf"], "--duration"),
    (["time", "kaul2019", "--dt", "-1e-3"], "--dt"),
    (["time", "kaul2019", "--dt", "0"], "--dt"),
    (["psd", "kaul2019", "--points", "100000000"], "points"),
    (["frf", "kaul2019", "--points", "0"], "--points"),
    (["psd", "kaul2019", "--speed", "nan"], "--speed"),
    (["psd", "kaul2019", "--road", "Z"], "--road"),
    (["frf", "kaul2019", "--kind", "velocity"], "--kind"),
    (["sweep", "kaul2019", "--vary", "k_f=1:2:2", "--threads", "0"], "--threads"),
    (["sweep", "kaul2019", "--vary", "k_f=1:2:2", "--threads", "-1"], "--threads"),
    (["check-paper", "--markdown"], "--markdown"),
])
def test_bad_arguments_are_one_line_and_status_2(capsys, argv, word):
    rc, out, err = cli(capsys, *argv)
    assert rc == 2 and out == ""
    assert word in one_line_error(err)


def test_a_time_response_too_big_for_memory_is_refused_with_its_size(capsys):
    rc, _, err = cli(capsys, "time", "kaul2019", "--dt", "1e-9", "--duration", "10")
    assert rc == 2
    line = one_line_error(err)
    value, unit = re.search(r"would need ([0-9.e+]+) (B|KiB|MiB|GiB|TiB)", line).groups()
    need = float(value) * 1024 ** ("B KiB MiB GiB TiB".split().index(unit))
    assert need >= 8 * (10 / 1e-9)             # the time vector alone: 74.5 GiB


@pytest.mark.parametrize("value", ["0", "-1", "two"])
def test_isoride_threads_nonsense_is_one_line(value):
    r = run([*ISORIDE, "sweep", "kaul2019", "--vary", "k_f=1:2:2", "--points", "8"],
            env=env_with(ISORIDE_THREADS=value))
    assert r.returncode == 2 and "ISORIDE_THREADS" in one_line_error(r.stderr)


def test_a_closed_stdout_is_one_line_not_a_traceback():
    p = subprocess.Popen([*ISORIDE, "modal", "kaul2019"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    p.stdout.close()                          # the reader is gone before anything is written
    err = p.stderr.read()
    assert p.wait() == 2
    assert "closed" in one_line_error(err)


def test_an_interrupt_is_one_line_and_status_130(capsys, monkeypatch):
    from isoride.cli import commands

    def interrupted(args):
        raise KeyboardInterrupt

    monkeypatch.setattr(commands, "cmd_modal", interrupted)
    rc, _, err = cli(capsys, "modal", "kaul2019")
    assert rc == 130 and one_line_error(err) == "isoride: interrupted"


@pytest.mark.parametrize("what, status, line", [("interrupt", 130, "isoride: interrupted"),
                                                 ("termination", 143, "isoride: terminated")])
def test_an_interrupt_swallowed_by_a_callback_still_stops_the_command(capsys, monkeypatch, what, status, line):
    """A Ctrl-C that lands in a weak reference's callback (as one did in a report's run: Python
    printed "Exception ignored in: <WeakSet ...>" and the report ran to its end, exit 0) stops the
    command all the same: one line, status 130, nothing after it run; so does a SIGTERM's
    Terminated (status 143)."""
    import time
    import weakref

    from isoride.cli import commands
    from isoride.cli.main import Terminated

    reached = []

    class Thing:
        pass

    def landed_in_a_callback(ref):
        raise KeyboardInterrupt if what == "interrupt" else Terminated

    def long_command(args):
        thing = Thing()
        ref = weakref.ref(thing, landed_in_a_callback)      # noqa: F841 (held for its callback)
        del thing                                           # the callback runs, its interrupt is swallowed
        for _ in range(2000):                               # the rest of the work: up to 2 s
            time.sleep(1e-3)
        reached.append("the end")

    monkeypatch.setattr(commands, "cmd_modal", long_command)
    rc, _, err = cli(capsys, "modal", "kaul2019")
    assert rc == status and err.splitlines()[-1] == line and reached == [], err
    assert "Exception ignored" not in err


def test_the_interrupt_guard_keeps_another_timer_and_a_late_interrupt():
    """interrupts_not_swallowed leaves another's SIGALRM handler and timer as they were (a test's
    time limit: it cancelled the timer), and an interrupt swallowed just before the block ends is
    raised as it ends (the timer was cancelled before it fired, exit 0)."""
    import signal
    import weakref

    from isoride.cli.main import interrupts_not_swallowed

    if not hasattr(signal, "setitimer"):
        pytest.skip("no interval timer on this platform")
    fired = []
    previous = signal.signal(signal.SIGALRM, lambda *a: fired.append(True))
    try:
        signal.setitimer(signal.ITIMER_REAL, 30.0)
        with interrupts_not_swallowed():
            pass
        remaining = signal.getitimer(signal.ITIMER_REAL)[0]
        assert 29.0 < remaining <= 30.0 and signal.getsignal(signal.SIGALRM) is not None and not fired

        class Thing:
            pass

        def landed_in_a_callback(ref):
            raise KeyboardInterrupt

        with pytest.raises(KeyboardInterrupt):
            with interrupts_not_swallowed():
                thing = Thing()
                ref = weakref.ref(thing, landed_in_a_callback)       # noqa: F841
                del thing                                            # swallowed, then the block ends at once
        assert 28.0 < signal.getitimer(signal.ITIMER_REAL)[0] <= 30.0 and not fired
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def test_an_unexpected_error_is_one_line_asking_for_a_report(capsys, monkeypatch):
    from isoride.cli import commands

    def buggy(args):
        return {}["missing"]

    monkeypatch.setattr(commands, "cmd_modal", buggy)
    rc, _, err = cli(capsys, "modal", "kaul2019")
    line = one_line_error(err)
    assert rc == 1 and "KeyError" in line and "bug" in line and "report" in line
    rc, _, err = cli(capsys, "--traceback", "modal", "kaul2019")
    assert rc == 1 and "Traceback" in err and "KeyError" in err
    monkeypatch.setenv("ISORIDE_DEBUG", "1")
    rc, _, err = cli(capsys, "modal", "kaul2019")
    assert rc == 1 and "Traceback" in err


MISSING = """
import sys
sys.modules[sys.argv[1]] = None
from isoride.cli.main import main
sys.exit(main(sys.argv[2:]))
"""


@pytest.mark.parametrize("module, argv, extra", [
    ("matplotlib", ["report", "kaul2019", "--out", "{tmp}/rep"], "isoride[plot]"),
    ("sympy", ["derive", "--out", "{tmp}/gen"], "isoride[derive]"),
    ("sympy", ["check-paper"], "isoride[derive]"),
])
def test_a_missing_optional_dependency_names_the_extra(tmp_path, module, argv, extra):
    r = run([sys.executable, "-c", MISSING, module, *(a.format(tmp=tmp_path) for a in argv)],
            env=env_with(ISORIDE_CACHE_DIR=tmp_path / "cache"))
    assert r.returncode == 2 and r.stdout == ""
    assert f"pip install '{extra}'" in one_line_error(r.stderr)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != "cache") == []


# ------------------------------------------------------------------------------- threads

def test_thread_counts_are_clamped_to_the_cores_and_nonsense_refused(monkeypatch):
    from isoride.kernels.threads import default_threads, resolve_threads

    cores = len(os.sched_getaffinity(0))
    monkeypatch.delenv("ISORIDE_THREADS", raising=False)
    assert resolve_threads(10000) == cores and resolve_threads(None) == cores == default_threads()
    assert resolve_threads(1) == 1
    for bad in (0, -1, 2.5, True, "4", np.nan):
        with pytest.raises(InputError, match="threads"):
            resolve_threads(bad)
    monkeypatch.setenv("ISORIDE_THREADS", "10000")
    assert default_threads() == cores
    monkeypatch.setenv("ISORIDE_THREADS", "1")
    assert resolve_threads(None) == 1
    for bad in ("0", "-1", "1.5", "many"):
        monkeypatch.setenv("ISORIDE_THREADS", bad)
        with pytest.raises(InputError, match="ISORIDE_THREADS"):
            default_threads()


def test_sweep_with_ten_thousand_threads_runs_on_the_cores(capsys, monkeypatch, tmp_path):
    from isoride.studies import sweep as sweepmod

    seen = []
    real = sweepmod.sweep

    def spy(*args, threads=None, **kw):
        seen.append(threads)
        return real(*args, threads=threads, **kw)

    monkeypatch.setattr(sweepmod, "sweep", spy)
    out = tmp_path / "sweep.csv"
    rc, _, err = cli(capsys, "sweep", "kaul2019", "--vary", "k_f=0.8x:1.2x:3", "--points", "50",
                     "--threads", "10000", "--csv", str(out))
    assert rc == 0, err
    assert seen == [len(os.sched_getaffinity(0))]
    # The rms of each set against a plain batched solve of the same sets.
    m = isoride.load("kaul2019")
    rows = [ln.split(",") for ln in out.read_text().splitlines()]
    header, rows = rows[0], rows[1:]
    k_f = np.array([float(r[header.index("k_f (N/m)")]) for r in rows])
    P = np.tile(m.parameter_vector(), (3, 1))
    P[:, m.parameter_names.index("k_f")] = k_f
    from isoride.kernels.system import DEFAULT_BAND_HZ, frequency_grid

    ref = m.psd(frequency_grid(*DEFAULT_BAND_HZ, 50, log=True), 20.0, "A", params=P, route="solve").rms
    rms_cols = [i for i, h in enumerate(header) if h.startswith("rms")]
    got = np.array([[float(r[i]) for i in rms_cols] for r in rows])
    np.testing.assert_allclose(got, ref[:, :len(rms_cols)], rtol=1e-8)


# --------------------------------------------------------------------------- conventions

def subparser(name):
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


def choices(name, flag):
    return tuple(next(a for a in subparser(name)._actions if flag in a.option_strings).choices)


def test_cli_choices_are_the_apis_constants():
    from isoride.analysis.frf import KINDS
    from isoride.analysis.roads import ISO8608_CLASSES
    from isoride.kernels.options import ROUTES

    assert choices("sweep", "--route") == tuple(ROUTES) == choices("matrices", "--route")
    assert choices("frf", "--kind") == tuple(KINDS)
    assert choices("psd", "--road") == tuple(ISO8608_CLASSES) == choices("time", "--random")
    assert not any("--markdown" in a.option_strings for a in subparser("check-paper")._actions)
    assert not any("--backend" in a.option_strings for a in subparser("matrices")._actions)


def test_derive_takes_its_arguments_without_a_second_parse(tmp_path, monkeypatch, capsys):
    pytest.importorskip("sympy")
    from isoride.derive import build

    calls = []
    monkeypatch.setattr(build, "run", lambda *a, **k: calls.append((a, k)) or 0)
    rc, _, err = cli(capsys, "derive", "kaul2019", "--check", "--out", str(tmp_path), "--jobs", "1")
    assert rc == 0, err
    assert calls == [((["kaul2019"], str(tmp_path)), {"check": True, "jobs": 1})]


def test_check_folder_target_refuses_without_changing_anything(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "x").write_text("x")
    with pytest.raises(OutputError, match="did not write"):
        check_folder_target(tmp_path / "a", "isoride report")
    assert (tmp_path / "a" / "x").read_text() == "x"
    assert check_folder_target(tmp_path / "new", "isoride report") == tmp_path / "new"
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("value", ['{ a = 1 }', '["bump"]'])
@pytest.mark.parametrize("where", ["load case kind", "mount model", "study quantity"])
def test_a_table_or_array_where_a_name_belongs_is_a_config_error(tmp_path, capsys, where, value):
    """A name read from a config (a load case's kind, a mount's model, a study quantity) given as
    a table or an array is refused naming the file and the key, not an internal TypeError from a
    lookup that hashes it."""
    kaul = (ROOT / "models" / "kaul2019.toml").read_text()
    config, argv = tmp_path / "c.toml", ["modal"]
    if where == "load case kind":
        text, key = kaul.replace('kerb = { kind = "bump",', f'kerb = {{ kind = {value},', 1), "load_cases.kerb.kind"
    elif where == "mount model":
        text = kaul.replace('angle = "0 deg"\n', f'angle = "0 deg"\nmount = {{ model = {value} }}\n', 1)
        key = "isolators[0].mount.model"
    else:
        study = tmp_path / "s.toml"
        study.write_text((ROOT / "models" / "studies" / "kaul2019-isolators.toml").read_text().replace(
            'quantity = "sag"', f'quantity = {value}', 1))
        text, key, argv = kaul, "constraints[0].quantity", ["robust", "--samples", "8", "--study", str(study)]
    assert text != kaul or where == "study quantity"
    config.write_text(text)
    rc, out, err = cli(capsys, argv[0], str(config), *argv[1:])
    source = study if where == "study quantity" else config
    assert rc == 2 and err.count("\n") == 1 and f"{source}: {key}: " in err and "internal error" not in err, err


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full (a device that is always full)")
def test_a_full_standard_output_is_named_in_the_error():
    """`--json > /dev/full`: one line naming standard output as what could not be written."""
    with open("/dev/full", "w") as full:
        proc = subprocess.run(ISORIDE + ["modal", "kaul2019", "--json"], stdout=full, stderr=subprocess.PIPE,
                              text=True)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith("isoride: error: ") and proc.stderr.rstrip().endswith("(standard output)"), proc.stderr


@pytest.mark.parametrize("argv, named", [
    (("event", "kaul2019", "--case", "kerb", "--case", "hole"),
     "argument --case: given twice ('kerb', then 'hole'): give it once; combine load cases with commas"),
    (("event", "kaul2019", "--case", "bump", "--height", "50mm", "--height", "30mm", "--length", "0.4m",
      "--speed", "10"), "argument --height: given twice ('50mm', then '30mm'): give it once"),
    (("modal", "kaul2019", "--csv", "a.csv", "--csv", "b.csv"), "argument --csv: given twice"),
])
def test_an_option_given_twice_is_refused(tmp_path, monkeypatch, capsys, argv, named):
    """argparse keeps the last of an option given twice; isoride refuses it, before any work and
    writing nothing (``--case kerb --case hole`` ran the pothole alone)."""
    monkeypatch.chdir(tmp_path)
    rc, out, err = cli(capsys, *argv)
    assert rc == 2 and out == "" and named in one_line_error(err, "isoride " + argv[0])
    assert list(tmp_path.iterdir()) == []
    rc, out, _ = cli(capsys, "modal", "kaul2019", "--csv", "a.csv")          # once is fine
    assert rc == 0 and (tmp_path / "a.csv").exists()
    from isoride.cli.main import build_parser
    from isoride.cli.options import GIVEN

    assert GIVEN not in vars(build_parser().parse_args(["modal", "kaul2019", "--csv", "a.csv"]))   # nor kept


def test_a_termination_removes_the_output_being_written_and_is_status_143(tmp_path):
    """SIGTERM (a job's time limit) while a file is written: the staged file is removed, as after
    an interrupt, one line, status 143 (Python's default ended the process at once and left a
    hidden .tmp of 52 MB behind)."""
    code = """
import importlib, os, signal, sys
from isoride.cli import commands
from isoride.core.output import write_chunks_atomic
cli_main = importlib.import_module("isoride.cli.main")

def writing(args):
    def chunks():
        yield b"x" * 100000
        os.kill(os.getpid(), signal.SIGTERM)
        yield b"y" * 100000
    write_chunks_atomic(sys.argv[1], chunks())
    return 0

commands.cmd_modal = writing
rc = cli_main.main(["modal", "kaul2019"])
assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL      # restored
sys.exit(rc)
"""
    p = run([sys.executable, "-c", code, str(tmp_path / "big.csv")], cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert p.returncode == 143, p.stderr
    assert one_line_error(p.stderr) == "isoride: terminated"
    assert list(tmp_path.iterdir()) == []
