"""The docs' benchmark figures are those of the committed bench/*.json (bench/docs_numbers.py)."""
import copy
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def dn():
    spec = importlib.util.spec_from_file_location("docs_numbers", ROOT / "bench" / "docs_numbers.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def committed(dn):
    return dn.load(ROOT)


def _region(text, name):
    m = re.search(rf"<!-- bench:start {name} -->\n(.*?)<!-- bench:end {name} -->", text, re.S)
    assert m, f"no bench region {name}"
    return " ".join(m.group(1).split())


def test_committed_docs_state_the_committed_benchmark(dn):
    assert dn.stale(ROOT) == [], "run python bench/docs_numbers.py (make bench-update does)"
    assert dn.main(["--check"]) == 0


def test_every_region_is_present(dn):
    names = {name: re.findall(r"<!-- bench:start ([\w-]+) -->", (ROOT / name).read_text()) for name in dn.DOCS}
    assert names == {"README.md": ["speed"], "docs/optimization.md": ["optimize-bench"]}


def _number(text, pattern):
    """The number before ``pattern`` in ``text`` (1.41e7, 3,430, 177)."""
    m = re.search(r"([\d.,]+(?:e-?\d+)?)" + pattern, text)
    assert m, pattern
    return float(m.group(1).replace(",", ""))


def test_the_figures_are_the_json_values(committed):
    results, optimize = committed
    rows = {r["name"]: r for r in results["rows"]}
    readme = _region((ROOT / "README.md").read_text(), "speed")
    opt = _region((ROOT / "docs/optimization.md").read_text(), "optimize-bench")
    c1 = rows["isoride-c-1t"]
    close = lambda x, ref: x == pytest.approx(ref, rel=5e-3)  # noqa: E731  three significant figures
    assert close(_number(readme, r" points/s on one thread \("), c1["points_per_s"])
    assert abs(_number(readme, r" % of that DGEMM") - 100 * c1["fraction_of_peak"]) <= 0.5
    assert close(_number(readme, r" GFLOP/s before"), results["dgemm_gflops_before_after"][0])
    assert close(_number(readme, r" designs/s batched"), optimize["batched_designs_per_s"])
    assert close(_number(opt, r" designs/s;"), optimize["batched_designs_per_s"])
    assert close(_number(opt, r"× faster batched"), optimize["speedup"])
    assert _number(opt, r" objective evaluations") == optimize["polish"]["finite_differences"]["objective_calls"]


def test_a_new_benchmark_changes_the_figures_and_the_goals(dn, committed):
    results, optimize = copy.deepcopy(committed)
    for r in results["rows"]:
        if r["name"] == "isoride-c-lu-1t":
            r["fraction_of_peak"], r["points_per_s"] = 0.75, 2.5e7
    optimize["batched_designs_per_s"], optimize["speedup"] = 123456.0, 6000.0
    speed = " ".join(dn.render_speed(results, optimize).split())
    row = {r["name"]: r for r in committed[0]["rows"]}
    c, rms = (dn.pct(row[n]["fraction_of_peak"]) for n in ("isoride-c-1t", "isoride-c-rms-1t"))
    assert f"is met by the `c`, rms-only and `c-lu` rows ({c}, {rms}, 75 %);" in speed
    assert "2e7 points/s on one thread is met (2.50e7 at best)" in speed
    assert "1.23e5 designs/s batched" in speed and "(6,000×)" in speed
    assert "**6,000× faster batched**" in dn.render_optimize(results, optimize)


def test_a_hand_edited_region_is_stale_and_rewritten(dn, committed, tmp_path):
    (tmp_path / "bench").mkdir()
    (tmp_path / "docs").mkdir()
    for name in ("bench/results.json", "bench/optimize.json", "README.md", "docs/optimization.md"):
        (tmp_path / name).write_text((ROOT / name).read_text())
    doc = tmp_path / "docs/optimization.md"
    figure = f"**{dn.times(committed[1]['speedup'])} faster batched**"       # the committed run's
    assert figure in doc.read_text()
    doc.write_text(doc.read_text().replace(figure, "**18× faster batched**"))
    assert dn.stale(tmp_path) == ["docs/optimization.md"]
    assert dn.main(["--check", "--root", str(tmp_path)]) == 1
    assert dn.main(["--root", str(tmp_path)]) == 0
    assert doc.read_text() == (ROOT / "docs/optimization.md").read_text()
    assert dn.stale(tmp_path) == []


@pytest.mark.parametrize("text, match", [
    ("a <!-- bench:start speed --> b", "unbalanced"),
    ("<!-- bench:start speed -->\nx\n<!-- bench:end optimize-bench -->\n", "unbalanced"),
    ("<!-- bench:start nope -->\nx\n<!-- bench:end nope -->\n", "unknown bench region 'nope'"),
])
def test_broken_markers_are_refused(dn, committed, text, match):
    with pytest.raises(ValueError, match=match):
        dn.update(text, *committed)


RATE = re.compile(r"\d[\d.,]*(?:e-?\d+)?\s*(?:points/s|designs/s|GFLOP/s|(?:points|designs|evaluations) per "
                  r"(?:CPU-)?second|per second)")
DATE = re.compile(r"\b20\d\d-\d\d-\d\d\b")


def test_no_performance_figure_outside_the_regions_without_its_date():
    """A rate typed by hand (not from bench/*.json) carries the date it was measured."""
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        text = re.sub(r"<!-- bench:start ([\w-]+) -->.*?<!-- bench:end \1 -->", "", path.read_text(), flags=re.S)
        for para in re.split(r"\n\s*\n", text):
            if RATE.search(para):
                assert DATE.search(para), f"{path.name}: undated performance figure in: {para[:200]!r}"


@pytest.mark.slow     # compiles the FMU's C
def test_the_fmpy_example_of_docs_fmu_runs_and_matches_the_time_response(tmp_path):
    """examples/fmu_fmpy.py, as docs/fmu.md runs it: exit status 0 only when every DOF of the
    FMU's run on the paper's road, and with k_f tuned, is within 1e-9 of model.time_response."""
    import subprocess
    import sys

    pytest.importorskip("fmpy")
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "fmu_fmpy.py"), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert (tmp_path / "kaul2019.fmu").is_file()
    rows = [line.split() for line in r.stdout.splitlines() if line.startswith("  ")]
    assert [row[0] for row in rows] == ["y", "theta", "y_f", "x_r", "y_r", "x_p", "y_p", "gamma"]
    for row in rows:
        assert float(row[1]) <= 1e-9 and float(row[-1]) <= 1e-9, row
