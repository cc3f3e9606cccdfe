"""``ride-sim report seed --quick``: the seed's three experiments through real co-simulation runs,
its Tables 4-6 printed next to ours, checked against the bags and the seed's text."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest

from ride_sim import cli
from ride_sim.app import experiments
from ride_sim.analysis import seed
from ride_sim.analysis.rundata import load_run
from ride_sim.core.engine import simulate_batch
from ride_sim.core.model import load_model
from ride_road import load_road

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[4]
SEED_TEXT = ROOT.parent / "shared" / "seed" / "000_17bd344f704fed4d.txt"


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("seed")
    return experiments.report_seed(out, experiments.SeedOptions.quick(), progress=False), out


def rows(path: Path) -> dict[str, dict]:
    with open(path, newline="") as f:
        return {r["component"]: r for r in csv.DictReader(f)}


def test_every_experiment_ran_through_the_cosimulation(report):
    result, out = report
    assert result.ok and not result.skipped, result.skipped
    for exp in ("quarter_sine", "quarter_random", "half_sine"):
        for ctrl in ("passive", "pid_seed"):
            run = load_run(out / "bags" / exp / ctrl)
            assert not run.problems and run.summary["failsafe_steps"] == 0
            assert run.document["controller_name"] == ctrl
    assert load_run(out / "bags" / "half_sine" / "pid_seed").document["model_name"] == "half_car"
    assert load_run(out / "bags" / "quarter_random" / "passive").document["road_spec"]["class"] == "C"


def test_seed_tables_next_to_ours(report):
    _, out = report
    t4 = rows(out / "seed_quarter_sine_peak.csv")
    head = t4["Head"]
    # the seed's numbers as printed in its Table 4 ...
    assert (float(head["seed: without PID"]), float(head["seed: with PID"]),
            float(head["seed: % decrease (printed)"])) == (111.5, 9.44, 91.8)
    assert float(head["seed: % decrease (recomputed)"]) == pytest.approx(100 * (111.5 - 9.44) / 111.5)
    # ... and ours, from the bags
    for comp, key in (("Head", "head"), ("Wheel", "wheel"), ("Vehicle Body", "body")):
        a = np.max(np.abs(load_run(out / "bags" / "quarter_sine" / "passive").output(f"{key}.z.acc")))
        b = np.max(np.abs(load_run(out / "bags" / "quarter_sine" / "pid_seed").output(f"{key}.z.acc")))
        assert float(t4[comp]["ours: passive"]) == pytest.approx(a, rel=1e-8)
        assert float(t4[comp]["ours: % decrease pid_seed"]) == pytest.approx(100 * (a - b) / a, rel=1e-7)
    t6 = rows(out / "seed_half_sine_peak.csv")
    assert set(t6) == {r[0] for r in seed.SEED_TABLE_6}
    pitch = np.max(np.abs(load_run(out / "bags" / "half_sine" / "passive").output("body.pitch.acc")))
    assert float(t6["Pitch"]["ours: passive"]) == pytest.approx(pitch, rel=1e-8)
    t5 = rows(out / "seed_quarter_random_peak.csv")
    assert float(t5["Wheel"]["seed: % decrease (recomputed)"]) == pytest.approx(100 * (0.0223 - 6.85e-4) / 0.0223)


def test_seed_data_are_the_seed_text():
    """Every number copied from the seed appears in its Tables 4-6 as printed."""
    if not SEED_TEXT.exists():
        pytest.skip(f"the seed paper's text (cited in CITATION.cff, not part of the repository) is not at {SEED_TEXT}")
    text = SEED_TEXT.read_text()
    tables = text[text.index("Table 4: Percentage"):]
    for table, rows_ in (("Table 4", seed.SEED_TABLE_4), ("Table 5", seed.SEED_TABLE_5), ("Table 6", seed.SEED_TABLE_6)):
        start = tables.index(table)
        end = tables.find("Table ", start + 8)
        block = tables[start:end if end > 0 else None]
        for comp, _, without, with_, printed in rows_:
            line = next(line for line in block.splitlines() if f"\t{comp}\t" in line)
            numbers = [float(m.replace("×10^{", "e").replace("}", ""))
                       for m in re.findall(r"\d+(?:\.\d+)?(?:×10\^\{-?\d+\})?", line.split(comp, 1)[1])]
            assert numbers[:3] == pytest.approx([without, with_, printed]), (table, comp, line)


def test_report_files_assumptions_and_explanations(report):
    result, out = report
    md = (out / "seed_report.md").read_text()
    html = (out / "seed_report.html").read_text()
    referenced = set(re.findall(r'<img src="([^"]+)"', html))
    pngs = {p.relative_to(out).as_posix() for p in (out / "figures").rglob("*.png")}
    assert pngs and referenced == pngs
    assert "time_head_z_acc.png" in " ".join(pngs) and "time_body_pitch_vel.png" in " ".join(pngs)
    for exp in ("quarter_sine", "quarter_random", "half_sine"):
        assert (out / exp / "analysis.html").exists() and f'href="{exp}/analysis.html"' in html
    # assumptions read from the stored specs
    assert "amplitude A = 50 mm" in md and "speed V = 20 m/s" in md and "62.83 rad/s" in md
    assert "measured output actuator.suspension.upper.vel" in md and "P = 94.205" in md
    assert "ISO 8608 class C" in md and "Seat at x = -0.2 m" in md
    # the disagreements are explained with numbers
    assert "not physically plausible" in md and "no ISO class at road speed gives 1e-3 m/s^2" in md
    assert "does not follow from its own values" in md
    assert result.summary.count("| Head |") == 3  # the peak tables of Tables 4, 5 and 6 are printed
    # one document: the HTML carries the Markdown's headings, in the same order, and its disagreements
    md_headings = re.findall(r"(?m)^#+ (.*)$", md)
    html_headings = [h.replace("&#x27;", "'") for h in re.findall(r"<h[1-3]>(.*?)</h[1-3]>", html)]
    assert md_headings == html_headings
    numbered = re.findall(r"(?m)^\d+\. (.*)$", md)
    assert numbered and html.count("<li>") >= len(numbered) and "does not follow from its own values" in html


def test_iso_class_prediction_matches_an_offline_ensemble():
    """The transfer-function prediction of the random-road RMS against simulated realisations."""
    model = load_model("quarter_car")
    table = seed.iso_class_prediction(model, 20.0, ["body", "head"])
    by_class = {r[0]: r for r in table.rows}
    i = table.columns.index("body RMS a m/s^2")
    assert by_class["B"][i] / by_class["A"][i] == pytest.approx(2.0)  # RMS grows as sqrt(Gd(n0))
    road = load_road("iso8608_C")
    batch = simulate_batch(model, road, 6, seed=0, duration_s=20.0, rate_hz=500.0, outputs=["body.z.acc", "head.z.acc"])
    for name, col in (("body", i), ("head", table.columns.index("head RMS a m/s^2"))):
        sim = np.sqrt(np.mean(batch.output(f"{name}.z.acc")[:, 1000:] ** 2))
        assert sim == pytest.approx(by_class["C"][col], rel=0.12), name


def test_controllers_must_start_with_passive(tmp_path, capsys):
    code = cli.main(["report", "seed", "--out", str(tmp_path), "--controllers", "pid_seed,passive"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "must start with passive" in err[0]


def test_hardware_table_is_the_functions_output(report):
    """The passive / semi-active / active table in the report: the numbers of
    ride_sim.app.hardware_comparison (the README's function), at the report's run length."""
    from ride_sim.app.hardware_comparison import hardware_comparison

    _, out = report
    options = experiments.SeedOptions.quick()
    expected = hardware_comparison(duration_s=options.hardware_duration_s, rate_hz=options.rate_hz).table()
    with open(out / "hardware_comparison.csv", newline="") as f:
        got = list(csv.reader(f))
    assert got[0] == expected.columns
    assert got[1:] == [[str(c) for c in row] for row in expected.rows]
    assert expected.markdown() in (out / "seed_report.md").read_text()
