"""Parameter sweeps: the batched grid equals one PSD per parameter set."""
import numpy as np
import pytest

import isoride
from conftest import ISORIDE, run
from isoride.core.errors import InputError
from isoride.studies.sweep import parse_vary, parse_varied, sweep


@pytest.fixture(scope="module")
def model():
    return isoride.load("kaul2019")


def test_sweep_matches_single_psd_calls(model):
    f = np.geomspace(0.5, 50.0, 200)
    varied = dict([parse_vary(model, "iso1_ky=0.5x:2x:3"), parse_vary(model, "c_r=400:900:2")])
    r = sweep(model, varied, f, 20.0, "A")
    assert r.values.shape == (6, 2) and r.rms.shape == (6, 8)
    for k, (ky, cr) in enumerate(r.values):
        single = model.with_values(iso1_ky=ky, c_r=cr).psd(f, 20.0, "A")
        np.testing.assert_allclose(r.rms[k], single.rms, rtol=1e-9)
    base = model.config.values["iso1_ky"]
    assert sorted(set(r.values[:, 0])) == pytest.approx([0.5 * base, 1.25 * base, 2 * base])


@pytest.mark.parametrize("spec,message", [
    ("iso1_ky=1:2", "expected NAME=LO:HI:N"),
    ("nope=1:2:3", "unknown parameter 'nope'"),
    ("iso1_ky=-1:2:3", r"iso1_ky \(isolators\[0\]\.stiffness\[1\]\) = -1 N/m: must be positive"),
    ("c_f=-5:2:3", "must not be negative"),
    ("c_f=a:2:3", "cannot read 'a' as a number"),
    ("iso1_ky=100 kg:2x:3", r"cannot read '100 kg' as a number \(SI\), a multiple .* or a value in N/m: 'kg' is not a unit of N/m"),
    ("p=0:1:3", r"p \(sprung\.wheelbase\) = 0 m: must be positive"),
    ("c_f=nan:1:3", r"c_f \(front_suspension\.damping\) = nan N\*s/m: must be finite"),
    ("k_f=1:inf:3", "must be finite"),
    ("iso1_angle=0.5x:2x:3", r"the config's value of iso1_angle is 0, so every multiple of it is 0: give '0\.5x' "
                             r"in SI or with its unit"),     # it ran three equal sets
    ("iso1_ky=1e5:1e999 N/mm:3", r"iso1_ky \(isolators\[0\]\.stiffness\[1\]\) = inf N/m: must be finite"),  # was nan
    ("m_f=1e-12:1:2", r"m_f .* = 1e-12 kg: is not a plausible mass"),
    ("alpha_sa=0:5:2", r"alpha_sa \(swingarm\.angle\) = 5 rad: is not a plausible angle"),
    ("c_f=1:2:100000000", "N must be from 1 to 1000000"),
])
def test_bad_vary(model, spec, message):
    with pytest.raises(InputError, match=message):
        parse_vary(model, spec)


def test_vary_takes_values_with_their_units(model):
    """LO and HI with a unit are converted to the parameter's SI unit (100 N/mm = 1e5 N/m, 1.2 kN*s/m
    = 1200 N*s/m), beside SI numbers and multiples of the config's value."""
    name, values = parse_vary(model, "iso1_ky=100 N/mm:400 N/mm:4")
    assert name == "iso1_ky" and list(values) == [1e5, 2e5, 3e5, 4e5]
    base = model.config.values["c_r"]
    assert list(parse_vary(model, "c_r=0.5x:1.2 kN*s/m:2")[1]) == pytest.approx([0.5 * base, 1200.0], rel=1e-15)


def test_cli_sweep_csv(tmp_path):
    out = tmp_path / "sweep.csv"
    r = run([*ISORIDE, "sweep", "kaul2019", "--vary", "iso2_ky=0.5x:1.5x:5", "--points", "50", "--csv", str(out)])
    assert r.returncode == 0, r.stderr
    lines = out.read_text().splitlines()
    assert lines[0].startswith("iso2_ky (N/m),rms_y (m/s²),rms_theta (rad/s²)") and len(lines) == 6
    assert "lowest rms theta" in r.stdout


def test_sweep_comfort_matches_single_comfort(model):
    """a_v, like the rms, over the sweep's own grid (not the default band)."""
    from isoride.analysis.comfort import comfort

    varied = dict([parse_vary(model, "c_r=400:1200:3")])
    f = np.geomspace(0.5, 50.0, 50)
    r = sweep(model, varied, f, 20.0, "A", comfort=True)
    for k, (cr,) in enumerate(r.values):
        single = comfort(model.with_values(c_r=cr), 20.0, "A", f_hz=f)
        assert r.comfort[k] == pytest.approx(single.total, rel=1e-9)
        assert abs(single.total / comfort(model.with_values(c_r=cr), 20.0, "A").total - 1) > 1e-6


@pytest.mark.parametrize("specs,message", [
    (["b=2x:3x:3"], r"sweep: set 0 \(b = 1\.4\): b \(sprung\.rear_contact_to_cg\) = 1\.4 m: must lie strictly "
                    r"between 0 and the wheelbase p = 1\.4 m; 2 more sets are invalid"),
    (["p=0.5:1.4:4", "b=0.7:0.7:1"], r"sweep: set 0 \(p = 0\.5, b = 0\.7\): b .* must lie strictly between 0 and "
                                     r"the wheelbase p = 0\.5 m$"),
])
def test_sets_that_break_a_rule_between_parameters(model, specs, message):
    with pytest.raises(InputError, match=message):
        sweep(model, parse_varied(model, specs), np.geomspace(1, 10, 5), 20.0)


def test_a_parameter_varied_twice_is_an_error(model):
    with pytest.raises(InputError, match=r"--vary 'c_r=3:4:2': c_r is varied twice"):
        parse_varied(model, ["c_r=1:2:3", "iso1_ky=1x:2x:2", "c_r=3:4:2"])
    varied = parse_varied(model, ["c_r=400:900:2", "iso1_ky=1x:2x:2"])
    assert list(varied) == ["c_r", "iso1_ky"] and list(varied["c_r"]) == [400.0, 900.0]


def test_wheelbase_sweep_within_the_rules_matches_single_calls(model):
    """p varied where 0 < b < p holds everywhere: the batched sweep equals one model per value."""
    f = np.geomspace(0.5, 50.0, 60)
    r = sweep(model, parse_varied(model, ["p=1.0:1.6:3"]), f, 20.0, "A")
    for k, (p,) in enumerate(r.values):
        single = model.with_values(p=p).psd(f, 20.0, "A")
        np.testing.assert_allclose(r.rms[k], single.rms, rtol=1e-9)


def _one_batch(model, varied, f, speed, road, comfort=False):
    """The sweep as one batched call in this process: the reference every route must equal."""
    import itertools

    from isoride.analysis.comfort import comfort_batch

    grid = np.array(list(itertools.product(*varied.values())), dtype=float)
    P = np.tile(model.parameter_vector(), (len(grid), 1))
    for j, name in enumerate(varied):
        P[:, model.parameter_names.index(name)] = grid[:, j]
    rms = model.psd(f, speed, road, params=P, rms_only=True).rms
    return grid, rms, comfort_batch(model, P, speed, road, f_hz=f) if comfort else None


def test_sweep_by_default_equals_one_batch_in_this_process(model):
    """Chunks of 4 of 15 sets (the last one short), on the local Dask cluster where Dask is
    installed: the same numbers in the same order as one batch, and as chunks in this process."""
    f = np.geomspace(0.5, 50.0, 40)
    varied = parse_varied(model, ["iso1_ky=0.5x:2x:5", "c_r=400:900:3"])
    grid, rms, av = _one_batch(model, varied, f, 20.0, "B", comfort=True)
    default = sweep(model, varied, f, 20.0, "B", comfort=True, chunk=4)
    here = sweep(model, varied, f, 20.0, "B", comfort=True, chunk=4, local="process")
    try:
        import dask.distributed  # noqa: F401
        assert default.where == "a local Dask cluster (1 thread)"
    except ImportError:
        assert default.where == "this process"
    assert here.where == "this process"
    for r in (default, here):
        np.testing.assert_array_equal(r.values, grid)
        np.testing.assert_array_equal(r.rms, rms)
        np.testing.assert_array_equal(r.comfort, av)


def test_without_dask_a_sweep_runs_here_and_a_scheduler_names_the_extra(model, monkeypatch):
    from isoride.core.errors import MissingDependency
    from isoride.studies import distributed

    def missing():
        raise MissingDependency("a Dask cluster needs dask.distributed, which is not installed: "
                                "pip install 'isoride[distributed]'")

    monkeypatch.setattr(distributed, "_dask", missing)
    f = np.geomspace(0.5, 50.0, 30)
    varied = parse_varied(model, ["c_r=400:900:3"])
    r = sweep(model, varied, f, 20.0, "A", chunk=2)
    assert r.where == "this process"
    np.testing.assert_array_equal(r.rms, _one_batch(model, varied, f, 20.0, "A")[1])
    with pytest.raises(MissingDependency, match=r"isoride\[distributed\]"):
        sweep(model, varied, f, 20.0, "A", scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(MissingDependency, match=r"isoride\[distributed\]"):
        sweep(model, varied, f, 20.0, "A", local="dask")


def test_a_model_without_a_config_document_sweeps_here_not_on_a_cluster(model):
    """In this process (and its local cluster) the chunks use the model object itself; a
    cluster's workers need the config document to rebuild it from."""
    import dataclasses

    from isoride.model import Model
    from isoride.studies.distributed import model_spec

    bare = Model(dataclasses.replace(model.with_values(c_r=700.0).config, raw={}))
    f = np.geomspace(0.5, 50.0, 30)
    varied = parse_varied(bare, ["iso1_ky=1x:2x:3"])
    np.testing.assert_array_equal(sweep(bare, varied, f, 20.0, "A", chunk=2).rms,
                                  _one_batch(bare, varied, f, 20.0, "A")[1])
    with pytest.raises(InputError, match="no config document"):
        model_spec(bare)


def _main(capsys, monkeypatch, *argv, env=None):
    from isoride.cli.main import main

    monkeypatch.delenv("ISORIDE_SCHEDULER", raising=False)
    for k, v in (env or {}).items():
        monkeypatch.setenv(k, v)
    try:
        rc = main(list(argv))
    except SystemExit as exc:
        rc = exc.code
    out, err = capsys.readouterr()
    return rc, out, err


def _closed_port():
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]          # nothing listens there once the socket is closed


@pytest.mark.parametrize("address,message", [
    ("127.0.0.1:8786", r"looks like tcp://HOST:PORT, got '127\.0\.0\.1:8786'"),
    ("tcp://127.0.0.1:port", "looks like tcp://HOST:PORT"),
    ("tcp://127.0.0.1:70000", "the port must be from 1 to 65535"),
    ("http://127.0.0.1:8786", "use one of tcp, tls, ws, wss"),
    ("tcp://:8786", "looks like tcp://HOST:PORT"),
    ("closed", "cannot reach the Dask scheduler at tcp://127.0.0.1:[0-9]+: connection refused"),
])
@pytest.mark.parametrize("via", ["option", "environment"])
def test_cli_sweep_bad_scheduler_is_one_line_and_status_2(capsys, monkeypatch, address, message, via):
    pytest.importorskip("dask.distributed", reason="the distributed extra is not installed")
    import re

    if address == "closed":
        address = f"tcp://127.0.0.1:{_closed_port()}"
    argv = ["sweep", "kaul2019", "--vary", "c_r=400:900:2", "--points", "8"]
    if via == "option":
        rc, out, err = _main(capsys, monkeypatch, *argv, "--scheduler", address)
    else:
        rc, out, err = _main(capsys, monkeypatch, *argv, env={"ISORIDE_SCHEDULER": address})
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and out == "" and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("isoride: error: ") and re.search(message, lines[0]), lines[0]


def test_cli_sweep_workers_of_the_local_cluster(capsys, monkeypatch):
    pytest.importorskip("dask.distributed", reason="the distributed extra is not installed")
    rc, out, err = _main(capsys, monkeypatch, "sweep", "kaul2019", "--vary", "c_r=400:900:3", "--points", "20",
                         "--workers", "2")
    assert rc == 0, err
    assert "on a local Dask cluster (2 threads)" in out.splitlines()[0]
    rc, out, err = _main(capsys, monkeypatch, "sweep", "kaul2019", "--vary", "c_r=400:900:3", "--workers", "0")
    assert rc == 2 and "--workers" in err


@pytest.mark.parametrize("local", ["auto", "process"])
def test_sweep_reports_its_progress_chunk_by_chunk(model, local):
    """progress(k) is called once per chunk with its sets: 15 sets in chunks of 4 give
    4, 4, 4, 3 in some order, 15 in all, and the numbers are those of a sweep without it."""
    varied = dict([parse_vary(model, "c_r=400:1200:5"), parse_vary(model, "k_r=0.8x:1.2x:3")])
    f = np.geomspace(0.5, 50.0, 40)
    seen = []
    r = sweep(model, varied, f, 20.0, "A", chunk=4, local=local, progress=seen.append)
    assert sorted(seen) == [3, 4, 4, 4]
    np.testing.assert_array_equal(r.rms, sweep(model, varied, f, 20.0, "A", chunk=4, local=local).rms)


def test_cli_sweep_draws_a_progress_bar_on_a_terminal(tmp_path, monkeypatch):
    """With stderr a terminal, `isoride sweep` draws tqdm's bar there (sets done of the total,
    rate and time left; cleared when done); into a pipe it stays quiet."""
    pytest.importorskip("tqdm")
    import io

    from isoride.cli.main import main

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    for stream, drawn in ((Terminal(), True), (io.StringIO(), False)):
        monkeypatch.setattr("sys.stderr", stream)
        rc = main(["sweep", "kaul2019", "--vary", "c_r=400:1200:30", "--points", "50",
                   "--csv", str(tmp_path / "s.csv"), "--workers", "1"])
        assert rc == 0
        text = stream.getvalue()
        assert (("sweep kaul2019" in text) and ("/30 " in text)) == drawn, text
