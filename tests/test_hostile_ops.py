"""Hostile input on the files, cache and cluster side: no output overwrites an input of the
same command; the cache (the FMU's build folder included) is private whatever the umask and
verified before anything is compiled from it; JSON and CSV writing is bounded in memory; a
Dask cluster that does not answer, has no workers or loses them is reported in one line
within a stated time."""
import hashlib
import io
import json
import os
import shutil
import socket
import stat
import subprocess
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT
from isoride.cli.main import main
from isoride.core.errors import InputError
from isoride.core.output import (OutputError, check_apart, count_numbers, csv_text, dumps, to_jsonable,
                                 write_csv, write_folder, write_json)
from isoride.studies.distributed import ClusterError, Pool, resolve_scheduler

CONFIG = ROOT / "models" / "kaul2019.toml"


def digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def refused(capsys, argv, *names):
    """Run the CLI; it must exit 2 with one line on stderr naming every one of ``names``."""
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    for name in names:
        assert str(name) in lines[0], (name, lines[0])
    return lines[0]


# ------------------------------------------------------------------ outputs over inputs

@pytest.fixture()
def cfg(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "cfg.toml"
    shutil.copy(CONFIG, path)
    os.link(path, tmp_path / "hard.toml")
    os.symlink("cfg.toml", tmp_path / "sym.toml")
    return path


@pytest.mark.parametrize("argv", [
    ["transfer", "cfg.toml", "--input", "engine_fy", "--output", "iso1_fy", "--csv", "cfg.toml"],
    ["engine", "cfg.toml", "--csv", "hard.toml"],                    # a hard link of the config
    ["fmu", "cfg.toml", "--out", "sym.toml"],                        # a symbolic link to it
    ["frf", "hard.toml", "--csv", "./cfg.toml"],
    ["psd", "sym.toml", "--csv", "cfg.toml"],
    ["modal", "cfg.toml", "--csv", "hard.toml"],
    ["sweep", "cfg.toml", "--vary", "iso1_ky=0.5x:2x:3", "--csv", "cfg.toml"],
    ["time", "cfg.toml", "--csv", "cfg.toml"],
    ["calibrate", "cfg.toml", "--targets", "paper-table1", "--free", "c_f", "--out", "x.toml",
     "--rigid-twin", "hard.toml"],                                   # only --out may update CONFIG
    ["reproduce", "cfg.toml", "--out", "cfg.toml"],
])
def test_an_output_may_not_overwrite_the_config(cfg, capsys, argv):
    before = digest(cfg)
    line = refused(capsys, argv, "reads", "CONFIG")
    assert argv[-1] in line
    assert digest(cfg) == before and os.path.samefile(cfg.parent / "hard.toml", cfg)


def test_every_kind_of_input_is_protected(cfg, capsys, tmp_path):
    targets = tmp_path / "targets.toml"
    shutil.copy(ROOT / "models" / "targets" / "paper-table1.toml", targets)
    study = tmp_path / "s" / "study.toml"
    study.parent.mkdir()
    shutil.copy(ROOT / "models" / "studies" / "kaul2019-isolators.toml", study)
    refused(capsys, ["calibrate", "cfg.toml", "--targets", "targets.toml", "--free", "c_f", "--out", "targets.toml"],
            "--targets", "--out")
    refused(capsys, ["reproduce", "cfg.toml", "--targets", str(targets), "--out", "targets.toml"], "--targets")
    refused(capsys, ["optimize", "cfg.toml", "--study", "s/study.toml", "--out", "s"], "--study", "holds")
    # a shipped file named by its name is the file it resolves to
    from isoride.core.config import resolve_path

    shipped = resolve_path("kaul2019", "model")
    refused(capsys, ["reproduce", "kaul2019", "--out", str(shipped)], str(shipped))
    # two outputs on one file: the second would replace the first
    refused(capsys, ["calibrate", "cfg.toml", "--targets", "paper-table1", "--free", "c_f", "--out", "x.toml",
                     "--rigid-twin", "x.toml"], "--out", "--rigid-twin")
    assert digest(targets) == digest(ROOT / "models" / "targets" / "paper-table1.toml")
    assert not (tmp_path / "x.toml").exists()


def test_an_output_folder_may_not_hold_an_input(cfg, capsys, tmp_path):
    folder = tmp_path / "out"
    write_folder(folder, {"cfg.toml": CONFIG.read_text(encoding="utf-8")}, kind="isoride report")
    inner = folder / "cfg.toml"
    before = digest(inner)
    refused(capsys, ["report", str(inner), "--out", str(folder)], "holds", str(inner))
    refused(capsys, ["derive", str(inner), "--out", str(folder), "--check"], "holds", str(inner))
    assert digest(inner) == before


def test_check_apart_keeps_an_in_place_update_and_streams(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("x", encoding="utf-8")
    in_place = {("--rigid-twin", "--rigid-twin"), ("--out", "CONFIG")}
    check_apart([("--rigid-twin", cfg)], [("--rigid-twin", cfg, False)], in_place)   # read and rewritten
    check_apart([("CONFIG", cfg)], [("--out", cfg, False)], in_place)
    check_apart([("CONFIG", cfg), ("CONFIG", tmp_path / "missing.toml")],
                [("--csv", os.devnull, False), ("--out", tmp_path / "new.csv", False), ("--out", None, False)])
    with pytest.raises(OutputError, match="--rigid-twin"):          # only the pairs declared
        check_apart([("--rigid-twin", cfg)], [("--rigid-twin", cfg, False)])
    with pytest.raises(OutputError, match="CONFIG"):
        check_apart([("CONFIG", cfg)], [("--rigid-twin", cfg, False)], in_place)
    with pytest.raises(OutputError, match="CONFIG"):
        check_apart([("CONFIG", cfg)], [("--csv", cfg, False)], in_place)
    with pytest.raises(OutputError, match="holds"):
        check_apart([("CONFIG", cfg)], [("--out", tmp_path, True)], in_place)


def _makefile_command(target):
    """The argv of the ``isoride`` command of a Makefile target's recipe, variables expanded."""
    import re
    import shlex

    text = (ROOT / "Makefile").read_text(encoding="utf-8").replace("\\\n", " ")
    variables = dict(re.findall(r"^([A-Z_]+) :?= *(.*)$", text, flags=re.M))
    recipe = re.search(rf"^{target}:.*\n((?:\t.*\n)+)", text, flags=re.M)[1]
    line = next(ln for ln in recipe.splitlines() if "/bin/isoride " in ln)
    line = re.sub(r"\$\((\w+)\)", lambda m: variables.get(m[1], m[0]), line)
    return shlex.split(line.split("/bin/isoride ", 1)[1])


def _collisions(argv):
    """refuse_collisions on the parsed ``argv``, as the command line runs it before the command."""
    from isoride.cli.main import build_parser
    from isoride.cli.options import refuse_collisions

    parser = build_parser()
    refuse_collisions(parser.parse_args(argv), parser)


def test_make_calibrate_may_refit_its_config_in_place(monkeypatch):
    from isoride.core.config import resolve_path

    monkeypatch.chdir(ROOT)
    argv = _makefile_command("calibrate")
    assert argv[:2] == ["calibrate", "kaul2019"] and "--out" in argv and "--rigid-twin" in argv
    out = Path(argv[argv.index("--out") + 1])
    assert os.path.samefile(out, resolve_path("kaul2019", "model"))      # --out is CONFIG itself
    _collisions(argv)                                                     # and is let through
    # every other collision of that command line stays refused
    twin = argv[argv.index("--rigid-twin") + 1]
    targets = str(resolve_path("paper-table1", "targets"))
    for name, value, refused in (("--rigid-twin", str(out), "--out .*: it is --rigid-twin"),   # twin = CONFIG
                                 ("--out", twin, "--out .*: it is --rigid-twin"),
                                 ("--out", targets, "--out .*: it is --targets"),
                                 ("--rigid-twin", targets, "--rigid-twin .*: it is --targets")):
        bad = list(argv)
        bad[bad.index(name) + 1] = value
        with pytest.raises(OutputError, match=f"refusing to write {refused} .*which this command reads"):
            _collisions(bad)
    for cmd in (["transfer", "kaul2019", "--csv", str(out)], ["reproduce", "kaul2019", "--out", str(out)],
                ["psd", "kaul2019", "--csv", str(out)]):
        with pytest.raises(OutputError, match="it is CONFIG"):
            _collisions(cmd)


@pytest.mark.slow
def test_calibrate_rewrites_its_config_and_twin_in_place(cfg, tmp_path, capsys):
    twin = tmp_path / "twin.toml"
    shutil.copy(ROOT / "models" / "kaul2019-rigid.toml", twin)
    from isoride.model import load

    before = {p: p.read_text(encoding="utf-8").splitlines() for p in (cfg, twin)}
    assert main(["calibrate", "cfg.toml", "--targets", "paper-table1", "--free", "c_f", "--starts", "1",
                 "--out", "cfg.toml", "--rigid-twin", "twin.toml", "--json"]) == 0
    (fit,) = json.loads(capsys.readouterr().out)["parameters"]
    for p, lines in before.items():                 # each file read, then rewritten: one line changed
        new = p.read_text(encoding="utf-8").splitlines()
        changed = [k for k, (a, b) in enumerate(zip(lines, new)) if a != b]
        assert len(new) == len(lines) and len(changed) == 1, (p, changed)
        assert f"std. error {fit['std_error']:.1%}" in new[changed[0]]
        model = load(p)
        c_f = model.parameter_vector()[list(model.parameter_names).index("c_f")]
        assert c_f == pytest.approx(fit["fitted"], rel=1e-5)         # written to 6 significant digits


# -------------------------------------------------------------- the cache, umask 000

def test_private_folders_are_0700_whatever_the_umask(tmp_path):
    old = os.umask(0)
    try:
        from isoride.kernels.cache import cache_subdir

        os.environ["ISORIDE_CACHE_DIR"] = str(tmp_path / "a" / "b" / "cache")
        try:
            entry = cache_subdir("c", "x") / "entry"
        finally:
            del os.environ["ISORIDE_CACHE_DIR"]

        def content(stage):                # as a compiler writes its output: 0777 & ~umask
            (stage / "sub").mkdir()
            fd = os.open(stage / "sub" / "lib.so", os.O_WRONLY | os.O_CREAT, 0o777)
            os.close(fd)

        write_folder(entry, content, kind="k", private=True, replace=False)
    finally:
        os.umask(old)
    created = [tmp_path / "a", tmp_path / "a" / "b"]
    for root, dirs, files in os.walk(tmp_path / "a"):
        created += [Path(root) / d for d in dirs]
        for name in files:
            assert stat.S_IMODE(os.stat(Path(root) / name).st_mode) & 0o077 == 0, name
    assert {stat.S_IMODE(os.stat(d).st_mode) for d in created} == {0o700}
    assert stat.S_IMODE(os.stat(entry / "sub" / "lib.so").st_mode) == 0o700    # its execute bit kept


def _fmu_ready():
    try:
        import fmpy  # noqa: F401
    except ImportError:
        return False
    return shutil.which(os.environ.get("CC", "cc").split()[0]) is not None


@pytest.mark.slow
@pytest.mark.skipif(not _fmu_ready(), reason="needs FMPy and a C compiler")
def test_fmu_build_folder_is_private_and_verified(tmp_path, monkeypatch):
    import isoride
    from isoride.export.fmu import CONFIG_HEADER, build_fmu

    monkeypatch.setenv("ISORIDE_CACHE_DIR", str(tmp_path / "u" / "cache"))
    model = isoride.load("kaul2019")
    old = os.umask(0)
    try:
        build_fmu(model, tmp_path / "one.fmu")
    finally:
        os.umask(old)
    for root, dirs, files in os.walk(tmp_path / "u"):
        for d in dirs:
            assert stat.S_IMODE(os.stat(Path(root) / d).st_mode) == 0o700, d
        for name in files:
            assert stat.S_IMODE(os.stat(Path(root) / name).st_mode) & 0o022 == 0, name
    (header,) = (tmp_path / "u" / "cache" / "fmu").glob(f"*/{CONFIG_HEADER}")
    good = header.read_bytes()
    header.write_bytes(b'#error "tampered"\n')      # the manifest still names the old SHA-256
    build_fmu(model, tmp_path / "two.fmu")          # would fail at the #error if compiled
    assert header.read_bytes() == good


def test_compile_refuses_a_tampered_cache_entry(tmp_path, monkeypatch):
    from isoride.kernels.cache import cache_subdir
    from isoride.kernels.cbuild import CompilerUnavailable, compile_shared

    if shutil.which(os.environ.get("CC", "cc").split()[0]) is None:
        pytest.skip("no C compiler")
    monkeypatch.setenv("ISORIDE_CACHE_DIR", str(tmp_path / "cache"))
    entry = cache_subdir("fmu") / "e"
    write_folder(entry, {"conf.h": "#define X 1\n"}, kind="isoride FMU config", private=True, replace=False)
    (entry / "conf.h").write_text('#error "tampered"\n', encoding="utf-8")
    src = tmp_path / "s.c"
    src.write_text('#include "conf.h"\nint f(void) { return X; }\n', encoding="utf-8")
    with pytest.raises(CompilerUnavailable, match="failed the cache's verification.*conf.h was changed"):
        compile_shared([src], [entry], "t", extra_flags=())
    assert not entry.exists()                               # removed, to be written again
    planted = cache_subdir("fmu") / "planted"               # no manifest at all
    planted.mkdir()
    with pytest.raises(CompilerUnavailable, match="in no cache entry"):
        compile_shared([src], [planted], "t", extra_flags=())
    assert not any((tmp_path / "cache").glob("c/*/libt.so"))


# --------------------------------------------------------------- serialisation bounds

OBJECTS = [
    {"a": np.arange(42.0).reshape(7, 3, 2) / 7, "b": [1, 2.5, float("nan"), True, None, "x\u00e9"], "c": {},
     "d": [], "e": np.zeros((0, 3)), "f": np.arange(3) + 1j * np.arange(3), "g": np.arange(4), "h": np.float32(1.5),
     "i": np.array(2.0), "j": (1, (2, 3)), "k": {1: np.inf}, "l": np.array([np.nan, -np.inf, 1e300, -0.0]),
     "m": 3 + 4j, "n": np.array([[True, False]]), "o": [[], {}], "p": np.int64(5)},
    np.linspace(0, 1, 70000),
    [],
]


@pytest.mark.parametrize("obj", OBJECTS, ids=["mixed", "long", "empty"])
def test_streamed_json_is_the_json_text(obj):
    reference = json.dumps(to_jsonable(obj), indent=2) + "\n"
    assert dumps(obj) == reference
    buf = io.StringIO()
    write_json(obj, buf)
    assert buf.getvalue() == reference


def test_json_and_csv_writing_is_bounded_in_memory(tmp_path):
    a = np.random.default_rng(1).random((20000, 2, 2))          # 80000 numbers: 3.5 MB of JSON text
    assert count_numbers({"x": a, "y": [1.0, 2.0], "z": a[0, 0, 0] + 1j}) == 80004

    class Sink:
        def write(self, text):
            pass

    tracemalloc.start()
    write_json({"x": a}, Sink())
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 1 << 20                    # built whole: 3.5 MB of text, 24 MB as lists
    b = np.random.default_rng(2).random((100000, 4))            # 7.6 MB of CSV text
    rows = (row for row in b)
    tracemalloc.start()
    write_csv(tmp_path / "t.csv", ["a", "b", "c", "d"], rows)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 4 << 20                    # a block of rows at a time, whatever their number
    text = (tmp_path / "t.csv").read_text(encoding="utf-8").splitlines()
    assert len(text) == 100001 and text[-1] == ",".join(repr(float(v)) for v in b[-1])


def test_text_that_would_not_fit_is_refused_before_it_is_built(monkeypatch, capsys, tmp_path):
    monkeypatch.setenv("ISORIDE_MAX_BYTES", str(20 << 20))       # 10 MiB may be used
    with pytest.raises(InputError, match=r"2e\+05 numbers as JSON text.*\(10 MiB\)"):
        dumps({"x": np.zeros(200000)})
    with pytest.raises(InputError, match=r"numbers as CSV text.*\(10 MiB\)"):
        csv_text(["a", "b"], [[0.0, 1.0]] * 100000)
    # the transfer table's CSV: refused before the responses are computed, naming the sizes
    import isoride

    n_out = len(isoride.load("kaul2019").outputs)
    line = refused(capsys, ["transfer", "kaul2019", "--points", "100000", "--csv", str(tmp_path / "h.csv")],
                   f"100000 frequencies x {n_out} outputs x 5 inputs", "CSV text", "10 MiB")
    assert not (tmp_path / "h.csv").exists() and line.startswith("isoride: error:")


# ------------------------------------------------------------------------- the cluster

try:
    from dask import distributed
except ImportError:
    distributed = None
needs_dask = pytest.mark.skipif(distributed is None, reason="the distributed extra is not installed")


@needs_dask
def test_unsupported_protocols_are_input_errors(capsys):
    for bad in ("ucx://127.0.0.1:8786", "inproc://127.0.0.1:1", "udp://127.0.0.1:1"):
        with pytest.raises(InputError, match=f"{bad.split(':')[0]!r} is not supported; use one of tcp, tls, ws, wss"):
            resolve_scheduler(bad)
    refused(capsys, ["sweep", "kaul2019", "--vary", "iso1_ky=0.5x:2x:3", "--scheduler", "ucx://127.0.0.1:8786"],
            "'ucx' is not supported", "tcp, tls, ws, wss")


@pytest.fixture()
def silent_server():
    """A loopback TCP server that accepts connections and never answers; it stops by itself
    after 30 s at most."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    srv.settimeout(0.2)
    stop, held = threading.Event(), []

    def serve():
        end = time.monotonic() + 30
        while not stop.is_set() and time.monotonic() < end:
            try:
                held.append(srv.accept()[0])
            except OSError:
                pass
        for c in held:
            c.close()
        srv.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    stop.set()
    thread.join(5)


@needs_dask
def test_a_scheduler_that_never_answers_times_out(silent_server, monkeypatch):
    import isoride.studies.distributed as dist

    monkeypatch.setattr(dist, "CONNECT_TIMEOUT_S", 2)
    t = time.monotonic()
    with pytest.raises(ClusterError, match=f"the Dask scheduler at {silent_server} accepted the connection but "
                                           "did not answer within 2 s"):
        with Pool(scheduler=silent_server):
            pass
    assert time.monotonic() - t < 15


@pytest.fixture()
def tls_config(tmp_path):
    """dask's configuration with a self-signed certificate (made by openssl) for the scheduler,
    its workers and clients, as a TLS cluster's users set it."""
    import subprocess

    import dask

    openssl = shutil.which("openssl")
    if openssl is None:
        pytest.skip("no openssl on PATH to make a test certificate")
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run([openssl, "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
                    "-nodes", "-keyout", str(key), "-out", str(cert), "-days", "1", "-subj", "/CN=isoride-test"],
                   check=True, capture_output=True, timeout=60)
    config = {"distributed.comm.tls.ca-file": str(cert)}
    for role in ("scheduler", "worker", "client"):
        config |= {f"distributed.comm.tls.{role}.cert": str(cert), f"distributed.comm.tls.{role}.key": str(key)}
    with dask.config.set(config):
        yield


def _loopback_cluster(n_workers, protocol="tcp", **kw):
    """An in-process Dask cluster on 127.0.0.1 (threads, no dashboard, quiet)."""
    import logging

    return distributed.LocalCluster(n_workers=n_workers, processes=False, protocol=protocol, host="127.0.0.1",
                                    dashboard_address=None, silence_logs=logging.CRITICAL,
                                    scheduler_kwargs={"dashboard": False}, **kw)


@needs_dask
def test_a_tls_scheduler_is_reached_through_tls(tls_config):
    with _loopback_cluster(0, "tls", security=distributed.Security()) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tls://127.0.0.1:")
        t = time.monotonic()
        # probed and connected in TLS: what is missing is a worker, not an answer
        with pytest.raises(ClusterError, match=f"the Dask cluster at {address} has no workers: none arrived "
                                               "within 1.5 s"):
            with Pool(scheduler=address, worker_timeout=1.5):
                pass
        assert time.monotonic() - t < 15


@needs_dask
def test_a_tls_server_that_never_answers_times_out(silent_server, tls_config, monkeypatch):
    import isoride.studies.distributed as dist

    monkeypatch.setattr(dist, "CONNECT_TIMEOUT_S", 2)
    address = silent_server.replace("tcp://", "tls://")
    t = time.monotonic()
    with pytest.raises(ClusterError, match=f"the Dask scheduler at {address} accepted the connection but "
                                           "did not answer within 2 s"):
        with Pool(scheduler=address):
            pass
    assert time.monotonic() - t < 15


@needs_dask
def test_tls_without_certificates_is_refused_before_connecting(silent_server, capsys, monkeypatch):
    import dask

    import isoride.studies.distributed as dist

    def never(*args):
        raise AssertionError("probed")
    monkeypatch.setattr(dist, "_answers", never)
    monkeypatch.setattr(dist, "_reachable", never)
    address = silent_server.replace("tcp://", "tls://")
    with dask.config.set({"distributed.comm.tls.ca-file": None, "distributed.comm.tls.client.cert": None}):
        with pytest.raises(InputError, match=f"the Dask scheduler at {address} speaks TLS, but dask's "
                                             "configuration has no certificates for it: set distributed.comm.tls"):
            with Pool(scheduler=address):
                pass
        refused(capsys, ["sweep", "kaul2019", "--vary", "iso1_ky=0.5x:2x:3", "--scheduler", address],
                address, "distributed.comm.tls.ca-file")
    with dask.config.set({"distributed.comm.require-encryption": True}):
        with pytest.raises(InputError, match=f"requires encryption .* but {silent_server} is not encrypted"):
            with Pool(scheduler=silent_server):
                pass


@needs_dask
def test_a_cluster_without_workers_is_reported():
    with _loopback_cluster(0) as cluster:
        address = cluster.scheduler_address
        t = time.monotonic()
        with pytest.raises(ClusterError, match=f"the Dask cluster at {address} has no workers: none arrived "
                                               "within 1.5 s"):
            with Pool(scheduler=address, worker_timeout=1.5):
                pass
        assert time.monotonic() - t < 15


def test_timeouts_are_checked(monkeypatch):
    for bad in (0, -1, float("inf"), float("nan"), "5", True):
        with pytest.raises(InputError, match="worker_timeout must be a positive number of seconds"):
            Pool(worker_timeout=bad)
    monkeypatch.setenv("ISORIDE_TASK_TIMEOUT", "soon")
    with pytest.raises(InputError, match="ISORIDE_TASK_TIMEOUT must be a positive number of seconds, got 'soon'"):
        Pool()
    monkeypatch.setenv("ISORIDE_TASK_TIMEOUT", "7")
    assert Pool().task_timeout == 7.0


def _slow_rows(spec, rows, seconds):
    time.sleep(seconds)
    return rows * 2.0, None


@pytest.mark.slow
@needs_dask
def test_a_lost_worker_is_retried_and_losing_all_is_reported():
    rows = np.arange(8.0)[:, None]
    with _loopback_cluster(1) as cluster:
        address = cluster.scheduler_address
        with Pool(scheduler=address, chunk=2, worker_timeout=3) as pool:
            out = []
            for k, (s, (part, _)) in enumerate(pool.imap_rows(_slow_rows, None, rows, 0.3)):
                out.append((s, part))
                if k == 0:                            # the worker goes, a new one comes
                    cluster.scale(0)
                    cluster.scale(1)
            assert sorted(s for s, _ in out) == [0, 2, 4, 6]
            for s, part in out:
                np.testing.assert_array_equal(part, rows[s:s + 2] * 2.0)
            t = time.monotonic()
            with pytest.raises(ClusterError, match=f"the Dask cluster at {address} lost its workers: none for 3 s"):
                for k, _ in enumerate(pool.imap_rows(_slow_rows, None, rows, 0.3)):
                    if k == 0:
                        cluster.scale(0)
            assert time.monotonic() - t < 30


@pytest.mark.parametrize("text", ["abc", "0", "-5", "inf", "nan"])
@pytest.mark.parametrize("name", ["ISORIDE_CC_TIMEOUT", "ISORIDE_WORKER_TIMEOUT", "ISORIDE_TASK_TIMEOUT"])
def test_a_bad_time_limit_in_the_environment_names_the_variable(monkeypatch, name, text):
    """Every time limit read from the environment goes through one reader: a value that is not a
    positive finite number of seconds is an InputError naming the variable; unset or blank
    gives the default."""
    from isoride.core.limits import seconds_from_env
    from isoride.kernels.cbuild import DEFAULT_CC_TIMEOUT, compiler_timeout

    monkeypatch.setenv(name, text)
    with pytest.raises(InputError, match=name):
        seconds_from_env(name, 1.0)
    monkeypatch.setenv(name, " ")
    assert seconds_from_env(name, 7.5) == 7.5
    monkeypatch.setenv(name, "2.5")
    assert seconds_from_env(name, 7.5) == 2.5
    monkeypatch.delenv("ISORIDE_CC_TIMEOUT", raising=False)
    assert compiler_timeout() == DEFAULT_CC_TIMEOUT


def test_an_output_may_not_overwrite_a_base_config_or_a_file_a_config_names(tmp_path, capsys):
    """A config's base (down its extends chain) and the files its tables name (a road profile) are
    read as much as the config itself: --csv onto any of them is refused, the file left as it was."""
    from conftest import cli

    (tmp_path / "road.csv").write_text("x (m),z (mm)\n0,0\n0.5,20\n1.0,0\n")
    (tmp_path / "base.toml").write_text('[model]\nextends = "kaul2019"\nname = "base"\n'
                                        '[load_cases]\nramp = { kind = "profile", file = "road.csv", speed = "5 m/s" }\n')
    (tmp_path / "child.toml").write_text('[model]\nextends = "base.toml"\nname = "child"\n')
    for target, what in (("base.toml", "the config child.toml extends"), ("road.csv", "load_cases.ramp.file in base.toml")):
        before = (tmp_path / target).read_text()
        rc, out, err = cli(capsys, "event", str(tmp_path / "child.toml"), "--case", "ramp",
                           "--csv", str(tmp_path / target))
        assert rc == 2 and err.count("\n") == 1 and f"it is {what}" in err, err
        assert (tmp_path / target).read_text() == before


def test_a_config_on_a_pipe_is_read_once_by_the_command(tmp_path):
    """The outputs' check reads a config's base and files, but not a config on a pipe: the
    command itself reads it, once."""
    from conftest import ISORIDE, ROOT

    text = (ROOT / "models" / "kaul2019.toml").read_text()
    proc = subprocess.run(ISORIDE + ["modal", "/dev/stdin"], input=text, capture_output=True, text=True)
    assert proc.returncode == 0 and "undamped Hz" in proc.stdout, proc.stderr


def test_a_linked_config_s_files_are_guarded_where_the_loader_reads_them(tmp_path, capsys):
    """B/link.toml -> ../A/cfg.toml names file = "road.csv": the loader reads B/road.csv (beside
    the name the config was given by), so --csv onto B/road.csv is refused, and B's file kept."""
    from conftest import cli

    (tmp_path / "A").mkdir()
    (tmp_path / "B").mkdir()
    road = "x (m),z (mm)\n0,0\n1,5\n2,0\n"
    for folder in ("A", "B"):
        (tmp_path / folder / "road.csv").write_text(road)
    (tmp_path / "A" / "cfg.toml").write_text('[model]\nextends = "kaul2019"\nname = "s"\n[load_cases]\n'
                                             'r1 = { kind = "profile", file = "road.csv", speed = "10 m/s" }\n')
    (tmp_path / "B" / "link.toml").symlink_to(Path("..") / "A" / "cfg.toml")
    rc, out, err = cli(capsys, "modal", str(tmp_path / "B" / "link.toml"), "--csv", str(tmp_path / "B" / "road.csv"))
    assert rc == 2 and "it is load_cases.r1.file in link.toml" in err, err
    assert (tmp_path / "B" / "road.csv").read_text() == road


def test_a_failed_write_leaves_no_folder_it_made(tmp_path, monkeypatch):
    """Nothing is written half, folders included: a write that fails removes the folders it made
    for its files (where still empty), for a pair of files, one file and a whole folder; a folder
    that was there before stays."""
    from isoride.core import output

    (tmp_path / "plain.txt").write_text("x\n")
    with pytest.raises(OutputError):                      # the second file cannot be: neither is, nor new/a
        output.write_files_atomic([(tmp_path / "new" / "a" / "fit.toml", b"1"),
                                   (tmp_path / "plain.txt" / "fit.png", b"2")])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plain.txt"]

    def refused(src, dst):
        raise PermissionError(13, "Permission denied")

    (tmp_path / "kept").mkdir()
    monkeypatch.setattr(output.os, "replace", refused)
    with pytest.raises(OutputError, match="Permission denied"):
        output.write_bytes_atomic(tmp_path / "kept" / "b" / "c" / "x.csv", b"1")
    with pytest.raises(OutputError, match="Permission denied"):
        output.write_files_atomic([(tmp_path / "new" / "x.csv", b"1")])
    monkeypatch.undo()

    def half(stage):
        (stage / "part.txt").write_text("1")
        raise OSError(28, "No space left on device")

    with pytest.raises(OutputError, match="No space left"):
        write_folder(tmp_path / "kept" / "d" / "report", half, kind="report")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept", "plain.txt"]
    assert list((tmp_path / "kept").iterdir()) == []


def test_a_failed_write_keeps_a_folder_another_made_meanwhile(tmp_path, monkeypatch):
    """Of the folders missing when a write began, one that another writer makes meanwhile is not
    the failed write's to remove: only the levels it made itself go."""
    from isoride.core import output

    mkdir, theirs = os.mkdir, tmp_path / "shared"

    def raced(path, mode=0o777):
        if Path(path) == theirs:
            mkdir(path, mode)                             # the other writer, a moment before
            raise FileExistsError(17, "File exists", str(path))
        return mkdir(path, mode)

    def refused(src, dst):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(output.os, "mkdir", raced)
    monkeypatch.setattr(output.os, "replace", refused)
    with pytest.raises(OutputError, match="Permission denied"):
        output.write_bytes_atomic(theirs / "mine" / "x.csv", b"1")
    assert theirs.is_dir() and list(theirs.iterdir()) == []
