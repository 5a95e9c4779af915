"""The report's mounts section: drawn only for a config with frequency-dependent mounts, its
band the engine orders over idle to redline, its table each axis' K* from the closed forms."""
from __future__ import annotations

import numpy as np
import pytest

import isoride
from conftest import ROOT
from isoride.present.mounts_section import mounts_section, order_band

KAUL = (ROOT / "models" / "kaul2019.toml").read_text()
TAU, ALPHA = 0.34e-3, 0.3
HYDRAULIC = ('mount_y = { model = "hydraulic", c_r = "100 N*s/m", A_p = "50 cm^2", C1 = "3e-11 m^5/N", '
             'C2 = "3e-10 m^5/N", I_i = "5e6 kg/m^4", R_i = "3e8 N*s/m^5" }')


def _save(fig, out, stem, figures, caption):
    fig.savefig(out / f"{stem}.png", dpi=60)
    figures.append({"stem": stem, "caption": caption})


@pytest.fixture(scope="module")
def mounted(tmp_path_factory):
    head, tail = KAUL.split('name = "rear"')
    text = (head.replace('angle = "0 deg"\n', f'angle = "0 deg"\nmount = {{ model = "fractional", tau = "0.34 ms", '
                                              f'alpha = {ALPHA} }}\n')
            + 'name = "rear"' + tail.replace('angle = "0 deg"\n', f'angle = "0 deg"\n{HYDRAULIC}\n', 1))
    path = tmp_path_factory.mktemp("report") / "mounted.toml"
    path.write_text(text)
    return isoride.load(path)


def test_no_section_without_frequency_dependent_mounts(tmp_path):
    figures = []
    assert mounts_section(isoride.load("kaul2019"), tmp_path, figures, _save, 19) is None
    assert figures == [] and list(tmp_path.iterdir()) == []


def test_the_band_is_the_orders_over_idle_to_redline(mounted):
    spec = mounted.engine                                   # a single: orders 1 and 2, 1300-10500 rpm
    assert order_band(spec) == (1 * 1300 / 60, 2 * 10500 / 60)


def test_the_section_draws_each_mount_and_tables_its_closed_form(mounted, tmp_path):
    figures = []
    sec = mounts_section(mounted, tmp_path, figures, _save, 19)
    assert [f["stem"] for f in figures] == ["fig19_mounts"] and (tmp_path / "fig19_mounts.png").is_file()
    assert "Fig. 19" in figures[0]["caption"] and "21.7–350.0 Hz" in figures[0]["caption"]
    firing, top = 1300 / 120, 2 * 10500 / 60                # one cylinder, four-stroke: rpm / 120
    assert sec["band"] == "21.7–350.0 Hz" and sec["firing"] == f"{firing:.2f} Hz"
    table = sec["table"]
    assert [r[:2] for r in table.rows] == [["front", "x"], ["front", "y"], ["rear", "y"]]
    v = mounted.config.values

    def cell(K):
        return f"{abs(K) / 1e3:.0f} N/mm, {np.degrees(np.angle(K)):.1f}°"

    for row, (name, ax) in zip(table.rows[:2], (("iso1", "x"), ("iso1", "y"))):
        k = v[f"{name}_k{ax}"]
        fractional = lambda f: k * (1 + (2j * np.pi * f * TAU) ** ALPHA)    # noqa: E731
        assert row[3] == f"{k / 1e3:.1f} N/mm"
        assert row[4:] == [cell(fractional(firing)), cell(fractional(top))]
    # the hydraulic axis: its rubber path k_r = k - A_p^2 / (C1 + C2); K* by a direct solve of the
    # chamber, track and force equations (x = 1): C1 s p1 + q = A s, C2 s p2 = q, (I s + R) q = p1 - p2
    k = v["iso2_ky"]
    A_p, C1, C2, I_i, R_i, c_r = 50e-4, 3e-11, 3e-10, 5e6, 3e8, 100.0
    k_r = k - A_p**2 / (C1 + C2)

    def hydraulic(f):
        s = 2j * np.pi * f
        M = np.array([[C1 * s, 0, 1], [0, C2 * s, -1], [-1, 1, I_i * s + R_i]])
        p1 = np.linalg.solve(M, np.array([A_p * s, 0, 0]))[0]
        return k_r + c_r * s + A_p * p1

    row = table.rows[2]
    assert row[2].startswith("hydraulic") and row[3] == f"{k / 1e3:.1f} N/mm"
    assert row[4:] == [cell(hydraulic(firing)), cell(hydraulic(top))]
    assert len(table.header) == 6
