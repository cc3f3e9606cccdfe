"""ride-sim sweep report and sweep best: every shipped sweep end to end, a design the envelope cannot
compare, and outputs that appear whole or not at all (serial runs: fast)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from ride_sim.cli import main

ROOT = Path(__file__).resolve().parents[3]
SHIPPED = sorted((ROOT / "config" / "sweeps").glob("*.yaml"))

#: the shipped quarter-car loops at a shorter run and fewer designs (the rate, models, roads and
#: controllers stay: they decide what the report and the envelope meet)
SMALL = {"duration_s": 0.5, "realisations": 1, "listed": 2, "samples": 8, "count": 2}


def shrink(path: Path, folder: Path) -> Path:
    """A copy of a shipped sweep file at SMALL size (same axes, models, roads, controllers, rate)."""
    data = yaml.safe_load(path.read_text())
    data["base"]["duration_s"] = SMALL["duration_s"]
    data["realisations"] = SMALL["realisations"]
    if data.get("sampling", {}).get("method", "grid") != "grid":
        data["sampling"]["samples"] = SMALL["samples"]
    for key, axis in data["axes"].items():
        if isinstance(axis, list) and key != "controller":  # every shipped controller stays
            data["axes"][key] = axis[:SMALL["listed"]]
        elif isinstance(axis, dict) and "count" in axis:
            axis["count"] = SMALL["count"]
    out = folder / path.name
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def leftovers(folder: Path) -> list[str]:
    """Temporary siblings a report or run may leave behind."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") and "tmp" in p.name)


def test_the_shipped_sweeps_are_all_tested():
    assert {p.stem for p in SHIPPED} >= {"seat_grid", "controllers_roads", "skyhook_lhs", "liftoff_sobol"}


@pytest.mark.parametrize("shipped", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_sweep_checks_runs_reports_and_ranks(shipped, tmp_path, capsys):
    sweep = shrink(shipped, tmp_path)
    result, out = tmp_path / "r.parquet", tmp_path / "deep" / "report"
    assert main(["sweep", "check", str(sweep)]) == 0
    assert main(["sweep", "run", str(sweep), "--out", str(result), "--serial", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["sweep", "report", str(result), "--out", str(out), "--envelope", "2"]) == 0
    assert capsys.readouterr().err == ""
    for name in ("report.html", "pareto.png", "effects.png", "designs.csv"):
        assert (out / name).stat().st_size > 0
    assert leftovers(out.parent) == []
    designs = list(csv.DictReader((out / "designs.csv").open()))
    import pyarrow.parquet as pq

    rows = pq.read_table(result).to_pylist()
    assert sum(int(d["cases"]) for d in designs) == sum(r["status"] == "ok" for r in rows) > 0
    # the envelope's designs: a distance in [0, 1) or the reason it could not be compared, never both
    compared = [d for d in designs if d["envelope_distance"] or d["envelope_note"]]
    assert 1 <= len(compared) <= 2
    for d in compared:
        assert bool(d["envelope_distance"]) != bool(d["envelope_note"]), d
        if d["envelope_distance"]:
            assert 0.0 <= float(d["envelope_distance"]) < 1.0
        else:
            assert d["envelope_note"].startswith("not compared: ")
    if yaml.safe_load(sweep.read_text())["base"].get("tyre_lift_off"):
        assert all("not linear" in d["envelope_note"] for d in compared)
    # sweep best: the designs within the limits, lowest mean head a_w first, from designs.csv independently
    assert main(["sweep", "best", str(result), "--count", "3"]) == 0
    table = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| ") and not ln.startswith("| rank")]
    fit = sorted((float(d["head_a_w_m_s2"]), i) for i, d in enumerate(designs) if d["within_limits"] == "True")
    assert len(table) == min(3, len(fit))
    header = list(designs[0])
    n_axes = header.index("head_a_w_m_s2")
    for line, (head, i) in zip(table, fit):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert float(cells[1 + n_axes]) == pytest.approx(head, rel=1e-3)
        for mine, want in zip(cells[1:1 + n_axes], list(designs[i].values())[:n_axes]):
            assert (float(mine) == pytest.approx(float(want), rel=1e-5)) if _number(want) else mine == want


def _number(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


SMALL_SWEEP = ("name: small\nbase: {model: quarter_car_2dof, road: iso8608_C, controller: skyhook, duration_s: 0.5, "
               "rate_hz: 500}\naxes:\n  controller.damping_n_s_m: [400, 1500, 6000]\n"
               "  links.suspension.damping_n_s_m: [300, 3000]\n")


@pytest.fixture
def small_result(tmp_path):
    sweep = tmp_path / "s.yaml"
    sweep.write_text(SMALL_SWEEP)
    result = tmp_path / "r.parquet"
    assert main(["sweep", "run", str(sweep), "--out", str(result), "--serial", "--quiet"]) == 0
    return result


def test_a_design_the_envelope_cannot_compare_is_a_note_and_the_rest_is_reported(small_result, tmp_path, capsys,
                                                                                 monkeypatch):
    from ride_sim.sweep import envelope

    real_gap = envelope.Envelope.gap
    calls = []

    def gap(self, design):
        calls.append(design)
        if len(calls) == 1:  # what scipy raises for an ill-conditioned Riccati equation
            raise ValueError("Failed to find a finite solution.")
        return real_gap(self, design)

    monkeypatch.setattr(envelope.Envelope, "gap", gap)
    out = tmp_path / "rep"
    capsys.readouterr()
    assert main(["sweep", "report", str(small_result), "--out", str(out), "--envelope", "3"]) == 0
    assert "1 of 3 Pareto-front design(s) not compared" in capsys.readouterr().out
    designs = list(csv.DictReader((out / "designs.csv").open()))
    notes = [d["envelope_note"] for d in designs if d["envelope_note"]]
    assert notes == ["not compared: ValueError: Failed to find a finite solution."]
    assert sum(1 for d in designs if d["envelope_distance"]) == 2
    html_text = (out / "report.html").read_text()
    assert "Failed to find a finite solution" in html_text and html_text.count("<td>Lyapunov</td>") == 2


def test_the_envelope_turns_a_riccati_failure_into_one_line(monkeypatch):
    from ride_road.iso8608 import class_gd_n0

    from ride_sim.errors import ConfigError
    from ride_sim.model import load_model
    from ride_sim.sweep import envelope

    env = envelope.Envelope(load_model("quarter_car_2dof"), 500.0, class_gd_n0("C"), 20.0)

    def fail(*args, **kwargs):
        raise ValueError("Failed to find a finite solution.")

    monkeypatch.setattr(envelope.scipy.linalg, "solve_discrete_are", fail)
    with pytest.raises(ConfigError, match="no usable Riccati solution at the weights 1, 2, 3, 4 "
                                          r"\(Failed to find a finite solution.\)"):
        env.solve((1.0, 2.0, 3.0, 4.0))


def test_a_failed_report_leaves_nothing_and_keeps_the_old_one(small_result, tmp_path, capsys, monkeypatch):
    from ride_sim.sweep import report

    out = tmp_path / "new" / "rep"

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(report, "_table", broken)
    assert main(["sweep", "report", str(small_result), "--out", str(out), "--envelope", "0"]) == 1
    assert "No space left on device" in capsys.readouterr().err
    assert not (tmp_path / "new").exists() and leftovers(tmp_path) == []
    monkeypatch.undo()
    assert main(["sweep", "report", str(small_result), "--out", str(out), "--envelope", "0"]) == 0  # no leftover blocks it
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    monkeypatch.setattr(report, "_table", broken)
    assert main(["sweep", "report", str(small_result), "--out", str(out), "--envelope", "0", "--overwrite"]) == 1
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before and leftovers(out.parent) == []


@pytest.mark.parametrize("args, words", [
    (["--limit", "tyre_load_ratio_peak=x"], "--limit: not a number"),
    (["--limit", "nonsense=1"], "--limit: expected KEY=VALUE"),
    (["--envelope", "-1"], "--envelope: must be >= 0"),
    (["--domain-id", "3"], "--domain-id: is for the --verify runs"),
])
def test_a_refused_report_leaves_no_out_folder(small_result, tmp_path, capsys, args, words):
    out = tmp_path / "a" / "rep"
    assert main(["sweep", "report", str(small_result), "--out", str(out)] + args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and words in err, err
    assert not (tmp_path / "a").exists() and leftovers(tmp_path) == []


def test_a_study_with_no_ok_case_is_still_reported(tmp_path, capsys):
    sweep = tmp_path / "s.yaml"
    # each value alone is stable; together they are not (test_sweep.UNSTABLE_COMBINATION)
    sweep.write_text("base: {model: quarter_car_2dof, road: iso8608_C, controller: skyhook, duration_s: 0.5, "
                     "rate_hz: 500}\naxes:\n  controller.damping_n_s_m: [60000]\n  bodies.body.mass_kg: [100]\n")
    result, out = tmp_path / "r.parquet", tmp_path / "rep"
    assert main(["sweep", "check", str(sweep)]) == 0  # a combination is not refused: its cases are 'unstable'
    assert main(["sweep", "run", str(sweep), "--out", str(result), "--serial", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["sweep", "report", str(result), "--out", str(out)]) == 0
    assert "0 designs" in capsys.readouterr().out
    assert "No case has status ok" in (out / "report.html").read_text()
    assert main(["sweep", "best", str(result)]) == 0
    assert "0 of 0 designs" in capsys.readouterr().out


def test_best_designs_are_the_lowest_head_a_w_within_the_limits(small_result, capsys):
    import pyarrow.parquet as pq

    rows = [r for r in pq.read_table(small_result).to_pylist() if r["status"] == "ok"]
    bound = float(np.median([r["tyre_load_ratio_peak"] for r in rows]))
    assert main(["sweep", "best", str(small_result), "--limit", f"tyre_load_ratio_peak={bound!r}", "-n", "10"]) == 0
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("| ") and not ln.startswith("| rank")]
    want = sorted((r for r in rows if r["tyre_load_ratio_peak"] <= bound), key=lambda r: r["head_a_w_m_s2"])
    assert [int(ln.split("|")[-2]) for ln in lines] == [r["case_id"] for r in want]
    assert main(["sweep", "best", str(small_result), "-n", "0"]) == 2
    assert "--count: must be >= 1" in capsys.readouterr().err
