"""Population evaluation on Dask: chunks give the same numbers as one batch; a local in-process
cluster and a real cluster on the loopback interface (a scheduler and two worker processes
started here) give the same Pareto set and the same sweep as this process."""
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import isoride
from isoride.core.errors import InputError
from isoride.studies.distributed import Pool, resolve_scheduler
from isoride.studies.optimize import optimize
from isoride.studies.study import parse_study
from isoride.studies.sweep import sweep

distributed = pytest.importorskip("dask.distributed", reason="the distributed extra is not installed")

STUDY = {"variables": {"iso1_ky": ["0.5x", "2x"], "iso2_ky": ["0.5x", "2x"], "iso1_x": ["250 mm", "400 mm"]},
         "objectives": [{"quantity": "seat_av", "speed": "20 m/s", "road": "B", "points": 100},
                        {"quantity": "handling"}],
         "constraints": [{"quantity": "powertrain_hz", "which": "max", "max": "30 Hz"}],
         "optimizer": {"population": 10, "generations": 3, "seed": 4, "chunk": 4}}


@pytest.fixture(scope="module")
def kaul():
    return isoride.load("kaul2019")


def test_chunks_equal_one_batch(kaul):
    s = parse_study(STUDY, kaul, "s.toml")
    lo, hi = s.bounds()
    X = lo + (hi - lo) * np.random.default_rng(0).random((11, 3))
    whole = s.evaluate(X)
    with Pool(local="process", chunk=3) as pool:
        F, G = pool.evaluate(s, X)
    np.testing.assert_allclose(F, whole.objectives, rtol=1e-13)
    np.testing.assert_allclose(G, whole.margins, rtol=1e-13, atol=1e-12)


def test_scheduler_address_is_checked(monkeypatch):
    monkeypatch.setenv("ISORIDE_SCHEDULER", "tcp://127.0.0.1:1")
    assert resolve_scheduler() == "tcp://127.0.0.1:1"
    assert resolve_scheduler("tcp://127.0.0.1:2") == "tcp://127.0.0.1:2"
    monkeypatch.delenv("ISORIDE_SCHEDULER")
    assert resolve_scheduler() is None
    assert resolve_scheduler("tls://[::1]:8786") == "tls://[::1]:8786"
    assert resolve_scheduler("tcp://sched.example:8786") == "tcp://sched.example:8786"
    for bad in ("127.0.0.1", "127.0.0.1:8786", "tcp://127.0.0.1", "tcp://127.0.0.1:x", "tcp://:1",
                "tcp://127.0.0.1:0", "tcp://127.0.0.1:65536", "http://127.0.0.1:1", 8786):
        with pytest.raises(InputError, match="tcp://HOST:PORT"):
            resolve_scheduler(bad)


def test_nothing_listening_is_refused_at_once():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    t = time.monotonic()
    with pytest.raises(InputError, match=f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}: "
                                         "connection refused"):
        with Pool(scheduler=f"tcp://127.0.0.1:{port}"):
            pass
    assert time.monotonic() - t < 10              # not the client's 20 s of retries


def test_chunks_stream_with_a_bounded_number_in_flight():
    """imap_rows keeps at most _in_flight() chunks submitted and not yet handed back, and
    map_rows places every chunk by its rows."""
    def double(spec, rows, scale):
        return rows * scale, None

    rows = np.arange(23.0)[:, None]
    with Pool(local="dask", workers=2, chunk=2) as pool:
        window = pool._in_flight()
        assert window == 4
        submit, submitted = pool.client.submit, [0]

        def counting(*a, **kw):
            submitted[0] += 1
            return submit(*a, **kw)

        pool.client.submit = counting
        starts = []
        for k, (s, (part, none)) in enumerate(pool.imap_rows(double, None, rows, 3.0), 1):
            assert submitted[0] - k <= window
            starts.append(s)
            np.testing.assert_array_equal(part, rows[s:s + 2] * 3.0)
            assert none is None
        assert sorted(starts) == list(range(0, 23, 2)) and submitted[0] == 12
        out, none = pool.map_rows(double, None, rows, 3.0)
    np.testing.assert_array_equal(out, rows * 3.0)
    assert none is None


@pytest.mark.slow
def test_local_cluster_equals_this_process(kaul):
    s = parse_study(STUDY, kaul, "s.toml")
    with Pool(local="process", chunk=4) as pool:
        a = optimize(s, pool, quiet=True)
    with Pool(local="dask", workers=2, chunk=4) as pool:
        assert "local Dask cluster" in pool.where
        b = optimize(s, pool, quiet=True)
    np.testing.assert_array_equal(a.X, b.X)
    np.testing.assert_array_equal(a.objectives, b.objectives)


def _free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A scheduler and two single-threaded worker processes on 127.0.0.1, torn down after."""
    tmp_path = tmp_path_factory.mktemp("cluster")
    dask = str(Path(sys.executable).with_name("dask"))
    if not os.path.exists(dask):
        pytest.skip("the dask command is not installed beside this Python")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "ISORIDE_CACHE_DIR": str(tmp_path / "cache")}
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)]
    try:
        for k in range(2):
            procs.append(subprocess.Popen(
                [dask, "worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                 "--host", "127.0.0.1", "--local-directory", str(tmp_path / f"w{k}")],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
        deadline = time.monotonic() + 90
        client = None
        while client is None:
            try:
                client = distributed.Client(address, timeout="5s")
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.5)
        client.wait_for_workers(2, timeout=90)
        client.close()
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


@pytest.mark.slow
def test_real_cluster_gives_the_local_pareto_set(kaul, cluster):
    s = parse_study(STUDY, kaul, "s.toml")
    with Pool(local="process", chunk=4) as pool:
        local = optimize(s, pool, quiet=True)
    with Pool(scheduler=cluster, chunk=4) as pool:
        assert pool.where == f"the Dask cluster at {cluster}"
        assert len(pool.client.scheduler_info()["workers"]) == 2
        remote = optimize(s, pool, quiet=True)
    np.testing.assert_allclose(remote.X, local.X, rtol=0, atol=0)
    np.testing.assert_allclose(remote.objectives, local.objectives, rtol=1e-12)
    np.testing.assert_allclose(remote.margins, local.margins, rtol=1e-12, atol=1e-12)


@pytest.mark.slow
def test_real_cluster_gives_the_sweep_of_this_process(kaul, cluster):
    """21 sets in chunks of 4: more chunks than the 4 kept in flight on two worker threads."""
    f = np.geomspace(0.5, 50, 64)
    varied = {"iso1_ky": np.linspace(2e5, 4e5, 7), "iso2_x": np.linspace(-0.35, -0.3, 3)}
    here = sweep(kaul, varied, f, 20.0, "B", comfort=True, chunk=4, local="process")
    default = sweep(kaul, varied, f, 20.0, "B", comfort=True, chunk=4)
    there = sweep(kaul, varied, f, 20.0, "B", comfort=True, chunk=4, scheduler=cluster)
    assert there.where == f"the Dask cluster at {cluster}" and default.where.startswith("a local Dask cluster")
    for r in (default, there):
        np.testing.assert_array_equal(r.values, here.values)
        np.testing.assert_allclose(r.rms, here.rms, rtol=1e-13)
        np.testing.assert_allclose(r.comfort, here.comfort, rtol=1e-13)


@pytest.mark.slow
def test_cli_sweep_on_the_cluster_equals_this_process(kaul, cluster):
    r = subprocess.run([sys.executable, "-m", "isoride", "sweep", "kaul2019", "--vary", "iso1_ky=0.5x:2x:6",
                        "--points", "50", "--scheduler", cluster, "--json"], capture_output=True, text=True,
                       env={k: v for k, v in os.environ.items() if k != "ISORIDE_SCHEDULER"})
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    from isoride.kernels.system import DEFAULT_BAND_HZ, frequency_grid

    here = sweep(kaul, {"iso1_ky": np.array(doc["values"])[:, 0]}, frequency_grid(*DEFAULT_BAND_HZ, 50),
                 20.0, "A", local="process")
    np.testing.assert_allclose(np.array(doc["rms"]), here.rms, rtol=1e-13)


@pytest.mark.slow
def test_cli_takes_the_scheduler_from_the_environment(tmp_path, cluster):
    study = tmp_path / "study.toml"
    import tomlkit

    study.write_text(tomlkit.dumps(STUDY))
    out = tmp_path / "out"
    env = {**os.environ, "ISORIDE_SCHEDULER": cluster}
    r = subprocess.run([sys.executable, "-m", "isoride", "optimize", "kaul2019", "--study", str(study),
                        "--out", str(out), "--json", "--no-html"], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["where"] == f"the Dask cluster at {cluster}"
    kaul = isoride.load("kaul2019")
    with Pool(local="process", chunk=4) as pool:
        local = optimize(parse_study(STUDY, kaul, str(study)), pool, quiet=True)
    assert len(doc["designs"]) == len(local.X)
    got = np.array([list(d["objectives"].values()) for d in doc["designs"]])
    np.testing.assert_allclose(got, local.objectives, rtol=1e-12)


def test_a_worker_elsewhere_rebuilds_a_relative_config_with_its_files(tmp_path, monkeypatch):
    """A config loaded by a relative path, with a road profile relative to it: the task carries
    the config's absolute path, so a worker started in another folder reads the profile."""
    import isoride
    from isoride.studies import distributed

    (tmp_path / "road.csv").write_text("x (m),z (mm)\n0,0\n0.5,20\n1.0,0\n")
    (tmp_path / "c.toml").write_text('[model]\nextends = "kaul2019"\nname = "c"\n'
                                     '[load_cases]\nramp = { kind = "profile", file = "road.csv", speed = "5 m/s" }\n')
    monkeypatch.chdir(tmp_path)
    model = isoride.load("c.toml")
    here = model.event("ramp", duration=0.6).displacement
    spec = distributed.model_spec(model)
    assert spec.source == str((tmp_path / "c.toml").resolve())
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    rebuilt = distributed._build_model(spec)
    np.testing.assert_array_equal(rebuilt.event("ramp", duration=0.6).displacement, here)
