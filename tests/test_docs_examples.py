"""Every Python block of README.md and docs/*.md runs as written: the blocks of one file in order,
in one namespace, in a scratch folder (what they write lands there)."""
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)
PAGES = [p for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))] if BLOCK.search(p.read_text())]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_the_pages_python_runs(page, tmp_path, monkeypatch):
    pytest.importorskip("fmpy")                     # docs/fmu.md drives its units with FMPy
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace = {"__name__": "__docs__"}
    for k, block in enumerate(BLOCK.findall(page.read_text())):
        try:
            exec(compile(block, f"{page.name}, block {k + 1}", "exec"), namespace)
        except Exception as exc:                     # name the block, not only the line
            raise AssertionError(f"{page.name}, block {k + 1} ({block.splitlines()[0]!r}): "
                                 f"{type(exc).__name__}: {exc}") from exc
