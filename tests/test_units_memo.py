"""Unit conversions pint made are remembered in the cache, so a config whose units were all
seen before loads without importing pint; a damaged memo only costs time."""
import json
import os
import subprocess
import sys

import pytest

PROBE = """
import sys, isoride
from isoride.core.units import parse_quantity
m = isoride.load("kaul2019")
print("pint" in sys.modules, repr(float(m.config.values["iso1_kx"])), repr(parse_quantity("358.5 N/mm", "N/m")))
"""


def _run(cache):
    env = {**os.environ, "ISORIDE_CACHE_DIR": str(cache)}
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True)
    used_pint, kx, q = out.stdout.split()
    return used_pint == "True", float(kx), float(q)


def test_a_second_load_needs_no_pint_and_gives_the_same_values(tmp_path):
    first = _run(tmp_path)
    second = _run(tmp_path)
    assert first[0] and not second[0]
    assert first[1:] == second[1:] == (358.5e3, 358.5e3)     # N/mm -> N/m is exactly 1000


@pytest.mark.parametrize("damage", ["not json", json.dumps(["a list"]),
                                    json.dumps({"N/mm|N/m": -1.0, "kg|kg": "heavy", "mm|m": float("nan")})])
def test_a_damaged_memo_is_ignored(tmp_path, damage):
    _run(tmp_path)
    (memo,) = (tmp_path / "units").glob("pint-*.json")
    memo.write_text(damage, encoding="utf-8")
    used_pint, kx, q = _run(tmp_path)
    assert used_pint and kx == q == 358.5e3
