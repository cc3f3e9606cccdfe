"""sweep sobol: SALib's Sobol indices of a sweep file's range axes, against closed forms."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ride_sim.cli import main
from ride_sim.sweep.report import load_designs
from ride_sim.sweep.sobol import indices, read_indices, saltelli_unit

ROOT = Path(__file__).resolve().parents[3]
BASE = (
    "base: {model: quarter_car_2dof, road: iso8608_C, controller: passive, duration_s: 1.0, "
    "rate_hz: 500, "
    "settle_s: 0.2}"
)


def _problem(d: int) -> dict:
    return {"num_vars": d, "names": [f"x{i}" for i in range(d)], "bounds": [[0.0, 1.0]] * d}


def test_an_output_of_one_input_only_has_all_of_its_variance_on_that_input():
    p = _problem(3)
    u = saltelli_unit(p, 256, seed=1)
    assert u.shape == (256 * 5, 3) and u.min() >= 0 and u.max() < 1
    r = indices(p, np.sin(2 * math.pi * u[:, 1]) + u[:, 1] ** 2, seed=1)
    assert r["ST"][1] == pytest.approx(1.0, abs=0.1) and r["S1"][1] == pytest.approx(1.0, abs=0.1)
    # the other inputs never change the output: their estimators are exactly 0
    assert np.all(r["ST"][[0, 2]] == 0) and np.all(r["S1"][[0, 2]] == 0)


def test_the_ishigami_function_gives_its_analytic_indices():
    # Ishigami (a = 7, b = 0.1) on [-pi, pi]^3:
    # S1 = (0.3139, 0.4424, 0), ST = (0.5576, 0.4424, 0.2437)
    a, b = 7.0, 0.1
    p = _problem(3)
    u = saltelli_unit(p, 2048, seed=3)
    x = -math.pi + 2 * math.pi * u
    y = np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])
    var = a**2 / 8 + b * math.pi**4 / 5 + b**2 * math.pi**8 / 18 + 0.5
    v1 = 0.5 * (1 + b * math.pi**4 / 5) ** 2
    v2 = a**2 / 8
    v13 = b**2 * math.pi**8 * (1 / 18 - 1 / 50)
    r = indices(p, y, seed=3)
    assert r["S1"] == pytest.approx([v1 / var, v2 / var, 0.0], abs=0.04)
    assert r["ST"] == pytest.approx([(v1 + v13) / var, v2 / var, v13 / var], abs=0.04)
    assert np.all(r["S1_conf"] > 0) and np.all(r["S1_conf"] < 0.1)


def test_a_real_spec_an_axis_that_changes_nothing_has_no_share(tmp_path, capsys):
    # the bump stop's stiffness with bump_stops off changes no case: ST 0 exactly for it; the damper
    # then explains all of every metric's variance
    spec = tmp_path / "s.yaml"
    spec.write_text(
        f"name: inert\n{BASE}\nconditions: {{road: {{C: 0.6, D: 0.4}}, realisations: 2}}\naxes:\n"
        "  links.suspension.damping_n_s_m: {min: 300, max: 3000, scale: log, count: 2}\n"
        "  links.suspension.bump_stop.stiffness_n_m: {min: 100000, max: 900000, count: 2}\n"
        "  bodies.body.mass_kg: [375]\n"
    )
    out = tmp_path / "sobol"
    assert (
        main(
            [
                "sweep",
                "sobol",
                str(spec),
                "--out",
                str(out),
                "--samples",
                "16",
                "--serial",
                "--quiet",
            ]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "| head_a_w_m_s2 | links.suspension.damping_n_s_m |" in printed
    rows = {(r["metric"], r["axis"]): r for r in read_indices(out / "sobol.csv")}
    for m in ("head_a_w_m_s2", "tyre_load_ratio_rms", "suspension_travel_peak_m"):
        damper, inert = (
            rows[(m, "links.suspension.damping_n_s_m")],
            rows[(m, "links.suspension.bump_stop.stiffness_n_m")],
        )
        assert inert["ST"] == 0 and inert["S1"] == 0, inert
        assert damper["ST"] == pytest.approx(1.0, abs=0.25) and damper["S1"] == pytest.approx(
            1.0, abs=0.3
        )
    # a passive car has no actuator force: that metric does not vary, no indices, said so
    assert (
        "does not vary" in rows[("actuator_force_peak_n", "links.suspension.damping_n_s_m")]["note"]
    )
    assert (out / "sobol.png").stat().st_size > 10_000
    # the cases: a sweep result of 16 x (2 + 2) designs, which report and best read
    table = pq.read_table(out / "cases.parquet")
    assert table.num_rows == 64 * 4 and sorted(set(table.column("sample").to_pylist())) == list(
        range(64)
    )
    assert set(table.column("bodies.body.mass_kg").to_pylist()) == {375.0}
    _, _, _, _, d = load_designs(out / "cases.parquet")
    assert d.n == 64
    assert main(["sweep", "best", str(out / "cases.parquet"), "--count", "1"]) == 0


def test_the_shipped_liftoff_sobol_spec_at_a_small_size(tmp_path, capsys):
    # config/sweeps/liftoff_sobol.yaml samples its two suspension axes by a Sobol' sequence; its
    # indices at N = 2 (8 designs, nonlinear per-step cases of 5 s): every one computed, in range
    out = tmp_path / "ls"
    assert (
        main(
            [
                "sweep",
                "sobol",
                str(ROOT / "config/sweeps/liftoff_sobol.yaml"),
                "--out",
                str(out),
                "--samples",
                "2",
                "--serial",
                "--quiet",
            ]
        )
        == 0
    )
    with (out / "sobol.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert {r["axis"] for r in rows} == {
        "links.suspension.stiffness_n_m",
        "links.suspension.damping_n_s_m",
    }
    head = [r for r in rows if r["metric"] == "head_a_w_m_s2"]
    assert len(head) == 2 and all(math.isfinite(float(r["ST"])) and not r["note"] for r in head)
    assert pq.read_table(out / "cases.parquet").num_rows == 8


HEAD = f"name: x\n{BASE}\nconditions: {{road: [C]}}\naxes:\n"
DAMPER = "  links.suspension.damping_n_s_m: {min: 300, max: 900, count: 2}\n"


@pytest.mark.parametrize("body, extra, words", [
    (HEAD + "  links.suspension.damping_n_s_m: [500, 900]\n", [], "axes: no range axis"),
    (HEAD + DAMPER + "  bodies.body.mass_kg: [300, 400]\n", [],
     "axes.bodies.body.mass_kg: a listed axis is held"),
    (HEAD + DAMPER, ["--samples", "12"], "--samples: must be a power of 2"),
    (HEAD + DAMPER, ["--samples", "0"], "--samples: must be a power of 2"),
    (HEAD + DAMPER, ["--seed", "-3"], "--seed: must be >= 0"),
])
def test_bad_input_is_one_line_exit_2_and_nothing_written(body, extra, words, tmp_path, capsys):
    spec = tmp_path / "s.yaml"
    spec.write_text(body)
    out = tmp_path / "deep" / "out"
    assert (
        main(["sweep", "sobol", str(spec), "--out", str(out), "--serial", "--quiet", *extra]) == 2
    )
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and words in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]


def test_existing_files_are_kept_without_overwrite(tmp_path, capsys):
    spec = tmp_path / "s.yaml"
    spec.write_text(
        f"name: x\n{BASE}\nconditions: {{road: [C]}}\naxes:\n"
        "  links.suspension.damping_n_s_m: {min: 300, max: 900, count: 2}\n"
    )
    out = tmp_path / "out"
    out.mkdir()
    (out / "sobol.csv").write_text("keep")
    assert (
        main(
            [
                "sweep",
                "sobol",
                str(spec),
                "--out",
                str(out),
                "--samples",
                "2",
                "--serial",
                "--quiet",
            ]
        )
        == 2
    )
    assert "exists" in capsys.readouterr().err and (out / "sobol.csv").read_text() == "keep"
    assert sorted(p.name for p in out.iterdir()) == ["sobol.csv"]
    assert (
        main(
            [
                "sweep",
                "sobol",
                str(spec),
                "--out",
                str(out),
                "--samples",
                "2",
                "--serial",
                "--quiet",
                "--overwrite",
            ]
        )
        == 0
    )
    assert sorted(p.name for p in out.iterdir()) == ["cases.parquet", "sobol.csv", "sobol.png"]
