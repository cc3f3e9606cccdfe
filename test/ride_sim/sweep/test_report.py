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

#: the shipped quarter-car loops at a shorter run and fewer designs and conditions (the rate, models,
#: roads and controllers stay: they decide what the report and the envelope meet); 2 realisations, so
#: that every condition has a confidence interval
SMALL = {"duration_s": 1.0, "settle_s": 0.5, "realisations": 2, "listed": 2, "samples": 8, "count": 2}


def shrink(path: Path, folder: Path) -> Path:
    """A copy of a shipped sweep file at SMALL size (same axes, models, roads, controllers, rate)."""
    data = yaml.safe_load(path.read_text())
    data["base"]["duration_s"] = SMALL["duration_s"]
    data["base"]["settle_s"] = SMALL["settle_s"]
    conditions = data["conditions"]  # the shipped files separate conditions from the design
    conditions["realisations"] = SMALL["realisations"]
    for key in ("road", "speed_m_s"):
        values = conditions.get(key)
        if isinstance(values, list):
            conditions[key] = values[:SMALL["listed"]]
        elif isinstance(values, dict):
            conditions[key] = dict(list(values.items())[:SMALL["listed"]])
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


def independent_designs(result: Path, how: str) -> dict[tuple, dict]:
    """Per design (its axis values): per condition the mean and 95 % CI of each metric over its realisations
    (scipy.stats.t.interval around the mean with the standard error), and the aggregate over the conditions
    (numpy: np.average with the weights, max, or np.percentile with weights, method inverted_cdf), from the
    result's rows alone."""
    import pyarrow.parquet as pq
    from scipy import stats

    from ride_sim.sweep.report import METRICS

    meta = pq.read_schema(result).metadata
    sweep = yaml.safe_load(meta[b"ride_sim.sweep"].decode())
    rows = [r for r in pq.read_table(result).to_pylist() if r["status"] == "ok"]
    axes = [k for k in sweep.get("axes", {}) if k not in ("road", "speed_m_s")]
    out: dict[tuple, dict] = {}
    for r in rows:
        d = out.setdefault(tuple(r[a] for a in axes), {"rows": {}})
        d["rows"].setdefault(r["condition"], []).append(r)
    n_cond = 1 + max(r["condition"] for r in rows)
    for d in out.values():
        weights = np.array([d["rows"][c][0]["weight"] for c in range(n_cond)])
        d["weights"] = weights
        for m in METRICS:
            means, halves = [], []
            for c in range(n_cond):
                x = np.array([r[m] for r in d["rows"][c]], dtype=float)
                mean = x.mean()
                if x.size < 2:
                    half = np.nan
                elif np.std(x) == 0:  # (scipy's interval of a zero standard error is NaN, not 0)
                    half = 0.0
                else:
                    lo, hi = stats.t.interval(0.95, x.size - 1, loc=mean, scale=stats.sem(x))
                    half = (hi - lo) / 2
                means.append(mean)
                halves.append(half)
            means = np.array(means)
            if how == "mean":
                agg = np.average(means, weights=weights)
            elif how == "worst":
                agg = means.max()
            else:
                agg = np.percentile(means, float(how[1:]), weights=weights, method="inverted_cdf")
            d[m] = {"means": means, "ci95": np.array(halves), "aggregate": float(agg)}
    return out


def check_against_independent(out: Path, result: Path, how: str) -> None:
    """designs.csv and conditions.csv of the report in ``out`` against :func:`independent_designs`."""
    from ride_sim.sweep.report import METRICS

    want = independent_designs(result, how)
    designs = list(csv.DictReader((out / "designs.csv").open()))
    conditions = list(csv.DictReader((out / "conditions.csv").open()))
    n_axes = list(designs[0]).index("head_a_w_m_s2")
    assert len(designs) == len(want)

    def key(row: dict) -> tuple:
        return tuple(float(v) if _number(v) else v for v in list(row.values())[:n_axes])

    for row in designs:
        w = want[key(row)]
        for m in METRICS:
            assert float(row[m]) == pytest.approx(w[m]["aggregate"], rel=1e-12, abs=1e-15), (m, row)
    for row in conditions:
        w = want[key(row)]
        c = int(row["condition"])
        assert float(row["weight"]) == pytest.approx(w["weights"][c], rel=1e-12)
        for m in METRICS:
            assert float(row[m]) == pytest.approx(w[m]["means"][c], rel=1e-12, abs=1e-15)
            half = float(row[f"{m}_ci95"])
            assert (math.isnan(half) and math.isnan(w[m]["ci95"][c])) or half == pytest.approx(w[m]["ci95"][c],
                                                                                                rel=1e-9, abs=1e-15)


def leftovers(folder: Path) -> list[str]:
    """Temporary siblings a report or run may leave behind."""
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") and "tmp" in p.name)


def test_the_shipped_sweeps_are_all_tested():
    assert {p.stem for p in SHIPPED} >= {"seat_grid", "controllers_roads", "skyhook_lhs", "liftoff_sobol"}


def test_the_shipped_sweeps_separate_conditions_from_the_design():
    for path in SHIPPED:
        data = yaml.safe_load(path.read_text())
        assert "conditions" in data and not {"road", "speed_m_s"} & set(data["axes"]), path.name


@pytest.mark.parametrize("shipped", SHIPPED, ids=lambda p: p.stem)
def test_every_shipped_sweep_checks_runs_reports_and_ranks(shipped, tmp_path, capsys):
    sweep = shrink(shipped, tmp_path)
    result, out = tmp_path / "r.parquet", tmp_path / "deep" / "report"
    assert main(["sweep", "check", str(sweep)]) == 0
    assert main(["sweep", "run", str(sweep), "--out", str(result), "--serial", "--quiet"]) == 0
    capsys.readouterr()
    assert main(["sweep", "report", str(result), "--out", str(out), "--envelope", "2"]) == 0
    assert capsys.readouterr().err == ""
    for name in ("report.html", "pareto.png", "effects.png", "designs.csv", "conditions.csv"):
        assert (out / name).stat().st_size > 0
    how = yaml.safe_load(sweep.read_text()).get("aggregate", "mean")
    check_against_independent(out, result, how)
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
    # sweep best: the designs within the limits, lowest aggregate head a_w first, from designs.csv independently
    assert main(["sweep", "best", str(result), "--count", "3"]) == 0
    table, spread = best_tables(capsys.readouterr().out)
    fit = sorted((float(d["head_a_w_m_s2"]), i) for i, d in enumerate(designs) if d["within_limits"] == "True")
    assert len(table) == min(3, len(fit))
    n_cond = len({c["condition"] for c in csv.DictReader((out / "conditions.csv").open())})
    assert len(spread) == len(table) * n_cond  # every listed design's every condition, mean +- CI
    header = list(designs[0])
    n_axes = header.index("head_a_w_m_s2")
    for line, (head, i) in zip(table, fit):
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert float(cells[1 + n_axes]) == pytest.approx(head, rel=1e-3)
        for mine, want in zip(cells[1:1 + n_axes], list(designs[i].values())[:n_axes]):
            assert (float(mine) == pytest.approx(float(want), rel=1e-5)) if _number(want) else mine == want


def best_tables(text: str) -> tuple[list[str], list[str]]:
    """The rows of `sweep best`'s two tables: the ranking, then the spread per condition."""
    tables: list[list[str]] = []
    for ln in text.splitlines():
        if ln.startswith("| rank") or ln.startswith("| design rank"):
            tables.append([])
        elif ln.startswith("| ") and tables:
            tables[-1].append(ln)
    tables += [[], []]
    return tables[0], tables[1]


def _number(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


SMALL_SWEEP = ("name: small\nbase: {model: quarter_car_2dof, road: iso8608_C, controller: skyhook, duration_s: 0.5, settle_s: 0.1, "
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

    from ride_sim.core.errors import ConfigError
    from ride_sim.core.model import load_model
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
    sweep.write_text("base: {model: quarter_car_2dof, road: iso8608_C, controller: skyhook, duration_s: 0.5, settle_s: 0.1, "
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
    lines, _ = best_tables(capsys.readouterr().out)
    want = sorted((r for r in rows if r["tyre_load_ratio_peak"] <= bound), key=lambda r: r["head_a_w_m_s2"])
    assert [int(ln.split("|")[-2]) for ln in lines] == [r["case_id"] for r in want]
    assert main(["sweep", "best", str(small_result), "-n", "0"]) == 2
    assert "--count: must be >= 1" in capsys.readouterr().err


WEIGHTED = ("name: weighted\nbase: {model: quarter_car_2dof, road: iso8608_C, controller: skyhook, duration_s: 1.0, "
            "settle_s: 0.3, rate_hz: 500}\nconditions:\n  road: {C: 1, D: 3}\n  speed_m_s: {10: 2, 25: 1}\n"
            "  realisations: 3\naxes:\n  controller.damping_n_s_m: [500, 2000, 6000]\n"
            "  links.suspension.damping_n_s_m: [300, 1500]\n")


@pytest.fixture(scope="module")
def weighted_result(tmp_path_factory):
    folder = tmp_path_factory.mktemp("weighted")
    sweep = folder / "w.yaml"
    sweep.write_text(WEIGHTED)
    result = folder / "r.parquet"
    assert main(["sweep", "run", str(sweep), "--out", str(result), "--serial", "--quiet"]) == 0
    return result


@pytest.mark.parametrize("how", ["mean", "worst", "p90", "p50", "p20"])
def test_the_aggregate_and_the_confidence_intervals_equal_an_independent_computation(weighted_result, how, tmp_path,
                                                                                    capsys):
    """4 conditions of weights 2/12, 1/12, 6/12, 3/12, 3 realisations each: every design's aggregate, and every
    condition's mean and 95 % CI, recomputed from the rows with numpy and scipy.stats; sweep best ranks by it."""
    out = tmp_path / "rep"
    assert main(["sweep", "report", str(weighted_result), "--out", str(out), "--envelope", "0", "--aggregate", how]) == 0
    assert f"aggregate: {how}" in capsys.readouterr().out
    check_against_independent(out, weighted_result, how)
    want = independent_designs(weighted_result, how)
    assert main(["sweep", "best", str(weighted_result), "--aggregate", how, "-n", "6"]) == 0
    table, spread = best_tables(capsys.readouterr().out)
    ranked = sorted(want, key=lambda k: want[k]["head_a_w_m_s2"]["aggregate"])
    assert [tuple(float(c) for c in ln.strip("|").split("|")[1:3]) for ln in table] == ranked
    assert len(spread) == 6 * 4 and all(" +- " in ln for ln in spread)
    first = want[ranked[0]]["head_a_w_m_s2"]  # the spread table: the best design's conditions, mean +- half-width
    for c, ln in enumerate(spread[:4]):
        cell = ln.strip("|").split("|")[4].strip()
        mean, half = (float(x) for x in cell.split(" +- "))
        assert mean == pytest.approx(first["means"][c], rel=1e-3) and half == pytest.approx(first["ci95"][c], rel=1e-1)


def test_the_aggregate_in_closed_form():
    from ride_sim.sweep.report import aggregate, mean_ci

    v = np.array([[3.0, 1.0, 2.0], [1.0, np.nan, 5.0]])
    w = np.array([0.5, 0.2, 0.3])  # sorted values 1, 2, 3 of the first row weigh 0.2, 0.3, 0.5
    assert aggregate(v, w, "mean")[0] == pytest.approx(0.5 * 3 + 0.2 * 1 + 0.3 * 2)
    assert aggregate(v, w, "worst")[0] == 3.0
    assert [aggregate(v, w, f"p{q:g}")[0] for q in (10, 20, 20.1, 50, 50.1, 100)] == [1, 1, 2, 2, 3, 3]
    assert np.isnan(aggregate(v, w, "mean")[1]) and np.isnan(aggregate(v, w, "p90")[1])  # a condition missing
    x = np.array([1.0, 2.0, 4.0])
    mean, half, n = mean_ci(x)  # t(0.975, 2) = 4.302652729749464, s = sqrt(7/3)
    assert (mean, n) == (pytest.approx(7 / 3), 3) and half == pytest.approx(4.302652729749464 * math.sqrt(7 / 3) / math.sqrt(3))
    assert math.isnan(mean_ci(np.array([2.0]))[1])


def test_a_limit_on_a_link_of_the_model_and_on_the_aggregate(weighted_result, capsys):
    """A per-element column (link.suspension.travel_rms_m) can be limited; limits bound the aggregate."""
    want = independent_designs(weighted_result, "worst")
    bound = float(np.median([w["suspension_travel_rms_m"]["aggregate"] for w in want.values()]))
    assert main(["sweep", "best", str(weighted_result), "--aggregate", "worst", "--limit",
                 f"link.suspension.travel_rms_m={bound!r}", "-n", "6"]) == 0
    table, _ = best_tables(capsys.readouterr().out)
    import pyarrow.parquet as pq

    rows = pq.read_table(weighted_result).to_pylist()
    for r in rows:  # one suspension link: the summary is that link's
        assert r["link.suspension.travel_rms_m"] == r["suspension_travel_rms_m"]
    fit = sorted((k for k in want if want[k]["suspension_travel_rms_m"]["aggregate"] <= bound),
                 key=lambda k: want[k]["head_a_w_m_s2"]["aggregate"])
    assert 0 < len(fit) < len(want)  # the limit separates designs
    assert [tuple(float(c) for c in ln.strip("|").split("|")[1:3]) for ln in table] == fit
    assert main(["sweep", "best", str(weighted_result), "--limit", "link.seat.travel_peak_m=1"]) == 2
    assert "no column 'link.seat.travel_peak_m'" in capsys.readouterr().err
    assert main(["sweep", "best", str(weighted_result), "--aggregate", "median"]) == 2
    assert "--aggregate: expected mean, worst or a percentile" in capsys.readouterr().err
