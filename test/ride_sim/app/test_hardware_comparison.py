"""The passive / semi-active / active table: the README shows exactly what the function gives, and
a semi-active damper never gives energy to the vehicle."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ride_sim.app.hardware_comparison import (README_END, README_START, ROADS, VARIANTS, hardware_comparison,
                                          replace_readme_block)

README = (Path(__file__).resolve().parents[3] / "README.md").read_text()


@pytest.fixture(scope="module")
def comparison():
    """Every variant on every road, on runs short enough for the suite: the semi-active rows step
    the plant with a new damper coefficient (a new exact discretisation) nearly every sample."""
    return hardware_comparison(duration_s=0.5)


def test_readme_table_is_the_functions_output():
    """The README's rows of the linear variants, at the README's run length (10 s), are the
    function's. The whole block, semi-active rows included (minutes of CPU), is checked by
    ``make bench``: python -m ride_sim.app.hardware_comparison --check-readme README.md."""
    assert README.count(README_START) == 1 and README.count(README_END) == 1
    block = README[README.index(README_START):README.index(README_END)]
    linear = [v for v in VARIANTS if not v.semi_active]
    assert len(linear) == 3
    rows = hardware_comparison(variants=linear).table().markdown().splitlines()
    for variant in linear:
        row = next(line for line in rows if line.startswith(f"| {variant.label} |"))
        assert row in block.splitlines(), row  # regenerate: python -m ride_sim.app.hardware_comparison --write-readme


def test_readme_block_replacement_round_trips(comparison):
    block = README[README.index(README_START):README.index(README_END) + len(README_END)]
    assert replace_readme_block(README, block) == README
    swapped = replace_readme_block(README, comparison.readme_block())
    assert comparison.readme_block() in swapped and swapped.count(README_START) == 1


def test_table_numbers_are_the_cells_rounded(comparison):
    table = comparison.table()
    assert [r[0] for r in table.rows] == [v.label for v in VARIANTS]
    for row, (_variant, cells) in zip(table.rows, comparison.rows):
        for i, road in enumerate(ROADS):
            c = cells[road]
            got = [float(x) for x in row[1 + 3 * i: 4 + 3 * i]]
            assert got == [round(c.a_w_m_s2, 3), round(c.tyre_load_rms, 3), round(c.travel_peak_mm, 1)]
            assert all(np.isfinite(got)) and min(got) > 0


def test_semi_active_dampers_never_inject_energy(comparison):
    semi = [(v, cells) for v, cells in comparison.rows if v.semi_active]
    assert len(semi) == 5
    for variant, cells in semi:
        for road, c in cells.items():
            assert c.damper_power_max_w is not None and c.damper_power_max_w <= 0.0, (variant.label, road)
            assert c.clipped_samples > 0  # the controllers do ask for forces it cannot give: they are clipped
    active = [cells for v, cells in comparison.rows if v.controller in ("skyhook", "lqr")]
    assert all(c.damper_power_max_w is None for cells in active for c in cells.values())


def test_passive_row_is_linear_in_the_road_class(comparison):
    """ISO 8608: each class up doubles the road's amplitude, so a linear passive car doubles every
    metric (same seed, same shape): an independent check of the rows' bookkeeping."""
    b, c, d = (comparison.cell("passive", r) for r in ROADS)
    for lo, hi in ((b, c), (c, d)):
        assert hi.a_w_m_s2 == pytest.approx(2 * lo.a_w_m_s2, rel=1e-9)
        assert hi.tyre_load_rms == pytest.approx(2 * lo.tyre_load_rms, rel=1e-9)
        assert hi.travel_peak_mm == pytest.approx(2 * lo.travel_peak_mm, rel=1e-9)
