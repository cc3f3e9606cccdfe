"""ride-sim sweep: the sweep file, its cases, the rows, the result file and --resume (serial, fast).

The Dask runs (a real scheduler and workers as OS processes) are in test/cluster/ride_sim/sweep/test_distributed.py.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ride_sim import __version__
from ride_sim.cli import main
from ride_sim.core.errors import ConfigError
from ride_sim.sweep import load_sweep
from ride_sim.sweep.evaluate import run_chunk, run_chunk_encoded
from ride_sim.sweep.results import TIMING_COLUMNS, ResultStore, parts_folder, read_metadata
from ride_sim.sweep.runner import DEFAULT_CHUNK_CASES, MIN_DEFAULT_CHUNKS, default_chunk_size, run_sweep

ROOT = Path(__file__).resolve().parents[3]

#: 2 s at 500 Hz of the 2-DOF quarter car: a case costs milliseconds.
BASE = "base: {model: quarter_car_2dof, road: iso8608_C, controller: skyhook, duration_s: 2.0, rate_hz: 500, settle_s: 0.5}"

#: Each value alone is stable on the base (skyhook 2500 N s/m, body 375 kg); the combination
#: 60 kN s/m with a 100 kg body is not (spectral radius 1.089): recorded, not refused.
UNSTABLE_COMBINATION = f"""
name: combo
{BASE}
realisations: 2
axes:
  controller.damping_n_s_m: [1000, 60000]
  bodies.body.mass_kg: [375, 100]
"""


def write(tmp_path: Path, text: str, name: str = "sweep.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def comparable(table) -> list[dict]:
    """Rows without the timing columns (which differ from run to run)."""
    return table.drop_columns(list(TIMING_COLUMNS)).to_pylist()


BAD = {
    "unknown model key": ("axes:\n  links.seat.stiffness_n_m: [1000, 2000]", "axes.links.seat.stiffness_n_m"),
    "empty list": ("axes:\n  speed_m_s: []", "empty list"),
    "unstable value": ("axes:\n  controller.damping_n_s_m: [1000, 1.0e6]", "unstable"),
    "unknown controller": ("axes:\n  controller: [skyhook, no_such_controller]", "no_such_controller"),
    "gain key a controller lacks": ("axes:\n  controller: [skyhook, passive]\n  controller.damping_n_s_m: [1000]",
                                    "axes.controller.damping_n_s_m"),
    "unknown road": ("axes:\n  road: [C, Q]", "unknown road 'Q'"),
    "negative speed": ("axes:\n  speed_m_s: [10, -5]", "speeds must be positive"),
    "range on a grid without count": ("axes:\n  bodies.body.mass_kg: {min: 300, max: 400}", "needs count"),
    "sobol not a power of 2": ("sampling: {method: sobol, samples: 10}\naxes:\n  bodies.body.mass_kg: {min: 300, max: 400}",
                               "power of 2"),
    "lhs without a range": ("sampling: {method: lhs, samples: 8}\naxes:\n  speed_m_s: [10, 20]", "range axis"),
    "unknown top-level key": ("realisation: 3\naxes:\n  speed_m_s: [10]", "realisation: unknown key"),
    "no axes": ("axes: {}", "no axes"),
    "string for a number": ("axes:\n  bodies.body.mass_kg: [300, heavy]", "finite numbers"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_sweep_files_are_one_line_exit_2_before_any_work(case, tmp_path, capsys):
    body, words = BAD[case]
    path = write(tmp_path, f"{BASE}\n{body}\n")
    out = tmp_path / "r.parquet"
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("ride-sim: error:"), err
    assert str(path) in err and words in err, err
    assert not out.exists() and not parts_folder(out).exists()


def test_an_unstable_base_scenario_is_refused_like_simulate_refuses_it(tmp_path, capsys):
    path = write(tmp_path, BASE.replace("duration_s: 2.0", "controller_set: {damping_n_s_m: 1.0e6}, duration_s: 2.0")
                 + "\naxes:\n  speed_m_s: [10]\n")
    assert main(["sweep", "check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{path}: base:" in err and "unstable at 500 Hz" in err, err


def test_check_counts_the_cases_of_the_shipped_examples(capsys):
    expected = {"seat_grid": 648, "controllers_roads": 108, "skyhook_lhs": 128, "liftoff_sobol": 32}
    for name, n in expected.items():
        assert main(["sweep", "check", str(ROOT / "config" / "sweeps" / f"{name}.yaml")]) == 0
        assert f"{n:,} cases" in capsys.readouterr().out


def test_grid_order_conditions_then_realisations_innermost_and_seeds(tmp_path):
    spec = load_sweep(write(tmp_path, f"""
        {BASE}
        conditions:
          speed_m_s: [10, 20]
          road: {{B: 3, iso8608_D: 1}}
          realisations: 3
        axes:
          controller.damping_n_s_m: [1000, 2000]
        """))
    cases = list(spec.iter_cases())
    assert spec.n_cases == len(cases) == 24 and spec.n_designs == 2 and len(spec.conditions) == 4
    assert [c.case_id for c in cases] == list(range(24))
    # road outer, speed inner (CONDITION_KEYS order), the realisation innermost
    assert [(c.values["controller.damping_n_s_m"], c.values["road"], c.values["speed_m_s"], c.values["condition"],
             c.values["realisation"]) for c in cases[:4]] == [
        (1000.0, "iso8608_B", 10.0, 0, 0), (1000.0, "iso8608_B", 10.0, 0, 1), (1000.0, "iso8608_B", 10.0, 0, 2),
        (1000.0, "iso8608_B", 20.0, 1, 0)]
    assert [c.values["weight"] for c in cases[::3][:4]] == pytest.approx([3 / 8, 3 / 8, 1 / 8, 1 / 8])
    assert [c.scenario.road_seed for c in cases[:3]] == [1, 2, 3]  # base road_seed 1 + realisation
    assert cases[11].scenario.speed_m_s == 20.0 and cases[11].scenario.road == "iso8608_D"
    assert cases[12].values["controller.damping_n_s_m"] == 2000.0 and cases[12].values["condition"] == 0


def test_an_older_file_with_road_and_speed_axes_takes_them_as_equally_weighted_conditions(tmp_path, capsys):
    """Without conditions:, road and speed axes are the conditions (crossed in file order, equal weights): the
    same cases, rows and ranking as the file written with conditions:, and check and the report say so."""
    old = write(tmp_path, f"""
        {BASE}
        realisations: 2
        axes:
          speed_m_s: [10, 20]
          controller.damping_n_s_m: [1000, 2500]
          road: [B, D]
        """, "old.yaml")
    new = write(tmp_path, f"""
        {BASE}
        conditions: {{list: [{{speed_m_s: 10, road: B}}, {{speed_m_s: 10, road: D}}, {{speed_m_s: 20, road: B}},
                             {{speed_m_s: 20, road: D}}], realisations: 2}}
        axes:
          controller.damping_n_s_m: [1000, 2500]
        """, "new.yaml")
    a, b = load_sweep(old), load_sweep(new)
    assert a.legacy_conditions == ("speed_m_s", "road") and b.legacy_conditions == ()
    assert a.axis_keys == b.axis_keys == ["controller.damping_n_s_m"] and a.n_designs == 2
    assert [c.weight for c in a.conditions] == [0.25] * 4
    assert [(c.case_id, c.values, c.scenario) for c in a.iter_cases()] == [(c.case_id, c.values, c.scenario)
                                                                          for c in b.iter_cases()]
    assert main(["sweep", "check", str(old)]) == 0
    out = capsys.readouterr().out
    assert "2 designs x 4 condition(s) x 2 road realisation(s)" in out
    assert "the axes speed_m_s, road are taken as operating conditions with equal weights" in out
    ra, rb = tmp_path / "a.parquet", tmp_path / "b.parquet"
    for sweep, result in ((old, ra), (new, rb)):
        assert main(["sweep", "run", str(sweep), "--out", str(result), "--serial", "--quiet"]) == 0
    assert comparable(pq.read_table(ra).select(pq.read_table(rb).column_names)) == comparable(pq.read_table(rb))
    capsys.readouterr()
    tables = []
    for result in (ra, rb):
        assert main(["sweep", "best", str(result)]) == 0
        tables.append(capsys.readouterr().out)
    assert "taken as operating conditions with equal weights" in tables[0]
    assert "taken as operating conditions" not in tables[1]
    assert tables[0].splitlines()[3:] == tables[1].splitlines()[3:]  # the same ranking, aggregates and spread
    assert main(["sweep", "report", str(ra), "--out", str(tmp_path / "rep"), "--envelope", "0"]) == 0
    assert "taken as operating conditions with equal weights" in capsys.readouterr().out
    assert "taken as operating conditions with equal weights" in (tmp_path / "rep" / "report.html").read_text()


@pytest.mark.parametrize("body, words", [
    ("conditions: {road: [C]}\naxes:\n  road: [B]", "axes.road: road is an operating condition"),
    ("realisations: 2\nconditions: {road: [C]}\naxes:\n  speed_m_s: [10]", "realisations: with conditions:"),
    ("conditions: {road: {C: 0}}", "conditions.road: the weight of 'C' must be a positive number"),
    ("conditions: {speed_m_s: [10, 10]}", "conditions.speed_m_s: repeated value"),
    ("conditions: {realisations: 2}", "conditions: no road: or speed_m_s:"),
    ("conditions: {road: [C], list: [{road: D}]}", "conditions.list: give either list: or road:"),
    ("conditions: {list: [{road: C, speed: 3}]}", "conditions.list[0].speed: unknown key"),
    ("conditions: {road: [C]}\naggregate: p0", "aggregate: expected mean, worst or a percentile"),
    ("conditions: {road: [C]}\naggregate: median", "aggregate: expected mean, worst or a percentile"),
    ("sampling: {method: lhs, samples: 4}\naxes:\n  speed_m_s: {min: 5, max: 30}\n  bodies.body.mass_kg: {min: 300, max: 400}",
     "axes.speed_m_s: speed_m_s is an operating condition"),
])
def test_bad_conditions_are_one_line_exit_2(body, words, tmp_path, capsys):
    path = write(tmp_path, f"{BASE}\n{body}\n")
    assert main(["sweep", "check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and words in err, err


def test_a_settle_window_that_leaves_nothing_to_measure_is_refused(tmp_path, capsys):
    for base, words in (("duration_s: 2.0, settle_s: 0.5", None),
                        ("duration_s: 2.0, settle_s: 2.0", "base.settle_s: settle_s of 2 s leaves nothing of duration_s 2 s"),
                        ("duration_s: 1.5", "base.duration_s: the default settle_s for an ISO 8608 road that starts at "
                                            "its random height (iso8608_C) of 2 s leaves nothing")):
        path = write(tmp_path, f"base: {{model: quarter_car_2dof, road: iso8608_C, controller: passive, {base}, "
                               "rate_hz: 500}\nconditions: {road: [C]}\n")
        assert main(["sweep", "check", str(path)]) == (0 if words is None else 2)
        err = capsys.readouterr().err.strip()
        assert words is None or (err.count("\n") == 0 and words in err), err


def test_lhs_is_seeded_stratified_and_in_range(tmp_path):
    text = f"""
        {BASE}
        sampling: {{method: lhs, samples: 16, seed: SEED}}
        axes:
          controller.damping_n_s_m: {{min: 500, max: 5000, scale: log}}
          bodies.body.mass_kg: {{min: 300, max: 450}}
          speed_m_s: [10, 20]
        """
    a = load_sweep(write(tmp_path, text.replace("SEED", "4"), "a.yaml"), check=False)
    b = load_sweep(write(tmp_path, text.replace("SEED", "4"), "b.yaml"), check=False)
    c = load_sweep(write(tmp_path, text.replace("SEED", "5"), "c.yaml"), check=False)
    pa_, pb, pc = a.sampled_points(), b.sampled_points(), c.sampled_points()
    assert a.n_cases == 32 and pa_.shape == (16, 2)
    assert np.array_equal(pa_, pb) and not np.allclose(pa_, pc)
    assert a.digest == b.digest != c.digest
    mass_bins = np.floor((pa_[:, 1] - 300) / 150 * 16).astype(int)
    damp_bins = np.floor(np.log(pa_[:, 0] / 500) / np.log(10) * 16).astype(int)
    assert sorted(mass_bins) == list(range(16)) and sorted(damp_bins) == list(range(16))  # one per stratum
    ids = [(cs.values["speed_m_s"], cs.values["controller.damping_n_s_m"]) for cs in a.iter_cases()]
    assert len(set(ids)) == 32  # every sampled design at every listed speed


def test_a_row_equals_the_per_step_engine_and_segment_report(tmp_path):
    """The sweep's numbers are the engine's: one case recomputed by hand, from t = settle_s on (BASE's 0.5 s;
    the Wk weighting from t = 0, as segment_report weights a whole signal)."""
    from ride_controller import load_controller
    from ride_road import load_road
    from ride_sim.core import engine
    from ride_sim.analysis import metrics
    from ride_sim.core.iso2631 import weight
    from ride_sim.core.model import load_model

    spec = load_sweep(write(tmp_path, f"""
        {BASE}
        realisations: 2
        axes:
          controller.damping_n_s_m: [1500]
          speed_m_s: [15]
        """))
    rows = run_chunk(list(spec.iter_cases()))
    assert [r["engine"] for r in rows] == ["batch", "batch"] and [r["status"] for r in rows] == ["ok", "ok"]
    model = load_model("quarter_car_2dof")
    ctl_yaml = write(tmp_path, "type: skyhook\ndamping_n_s_m: 1500\n", "sky.yaml")
    ctl = load_controller(str(ctl_yaml), model, 500.0)
    k = 250  # 0.5 s at 500 Hz
    for row in rows:
        assert row["settle_s"] == 0.5
        road = load_road("iso8608_C", seed=row["road_seed"], speed_m_s=15.0)
        ref = engine.simulate(model, road, ctl, duration_s=2.0, rate_hz=500.0)
        for seg in ("body", "wheel"):
            acc = ref.output(f"{seg}.z.acc")
            w = weight(acc, 500.0, "Wk", "auto")[k:]
            assert row[f"seg.{seg}.a_w_m_s2"] == pytest.approx(np.sqrt(np.mean(w ** 2)), rel=1e-9)
            assert row[f"seg.{seg}.vdv_m_s1_75"] == pytest.approx(metrics.vdv(w, 500.0, weighting=None), rel=1e-9)
            assert row[f"seg.{seg}.mtvv_m_s2"] == pytest.approx(metrics.mtvv(w, 500.0, weighting=None), rel=1e-9)
            assert row[f"seg.{seg}.peak_m_s2"] == pytest.approx(np.abs(acc[k:]).max(), rel=1e-9)
            assert row[f"seg.{seg}.comfort"] == metrics.comfort_reaction(row[f"seg.{seg}.a_w_m_s2"])
        d, ratio = ref.output("suspension.deflection")[k:], ref.output("tyre.load_ratio")[k:]
        assert row["suspension_travel_peak_m"] == pytest.approx(np.abs(d).max(), rel=1e-9)
        assert row["suspension_travel_rms_m"] == pytest.approx(np.sqrt(np.mean(d ** 2)), rel=1e-9)
        assert row["tyre_load_ratio_peak"] == pytest.approx(np.abs(ratio).max(), rel=1e-9)
        assert row["tyre_load_ratio_rms"] == pytest.approx(np.sqrt(np.mean(ratio ** 2)), rel=1e-9)
        assert row["link.suspension.travel_rms_m"] == row["suspension_travel_rms_m"]
        assert row["tyre.tyre.load_ratio_rms"] == row["tyre_load_ratio_rms"]
        f, v = ref.output("actuator.suspension.force")[k:], ref.output("actuator.suspension.stroke_rate")[k:]
        assert row["actuator_force_peak_n"] == pytest.approx(np.abs(f).max(), rel=1e-9) and row["actuator_force_peak_n"] > 0
        assert row["actuator_power_peak_w"] == pytest.approx(np.abs(f * v).max(), rel=1e-9)
    assert rows[0]["seg.body.a_w_m_s2"] != rows[1]["seg.body.a_w_m_s2"]  # two different roads


def test_nonlinear_cases_run_per_step_and_lift_off_is_timed(tmp_path):
    spec = load_sweep(write(tmp_path, """
        base: {model: quarter_car_2dof, road: iso8608_F, controller: passive, duration_s: 2.0, rate_hz: 500, settle_s: 0.5,
               tyre_lift_off: true}
        axes:
          speed_m_s: [30]
        """))
    (row,) = run_chunk(list(spec.iter_cases()))
    assert row["status"] == "ok" and row["engine"] == "per_step"
    assert row["liftoff_s"] > 0 and row["tyre.tyre.liftoff_s"] == row["liftoff_s"]


def test_unstable_combination_is_recorded_not_raised(tmp_path):
    path = write(tmp_path, UNSTABLE_COMBINATION)
    out = tmp_path / "r.parquet"
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    rows = pq.read_table(out).to_pylist()
    assert len(rows) == 8
    bad = [r for r in rows if r["status"] == "unstable"]
    assert {(r["controller.damping_n_s_m"], r["bodies.body.mass_kg"]) for r in bad} == {(60000.0, 100.0)}
    assert len(bad) == 2 and all(r["spectral_radius"] > 1 and r["head_a_w_m_s2"] is None for r in bad)
    assert all(r["status"] == "ok" and r["head_a_w_m_s2"] > 0 for r in rows if r not in bad)


def test_metadata_and_refusing_to_overwrite(tmp_path, capsys):
    path = write(tmp_path, UNSTABLE_COMBINATION)
    out = tmp_path / "r.parquet"
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    meta = read_metadata(out)
    assert meta["ride_sim.sweep"] == path.read_text() and meta["ride_sim.version"] == __version__
    assert '"cpus"' in meta["ride_sim.machine"] and meta["ride_sim.sweep_source"] == str(path)
    capsys.readouterr()
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial"]) == 2
    assert "--resume" in capsys.readouterr().err
    other = write(tmp_path, UNSTABLE_COMBINATION.replace("duration_s: 2.0", "duration_s: 1.5"), "other.yaml")
    assert main(["sweep", "run", str(other), "--out", str(out), "--serial", "--resume"]) == 2
    assert "8 row(s) that are no case of this sweep file" in capsys.readouterr().err


class Interrupt(Exception):
    pass


def test_resume_after_an_interruption_computes_only_the_missing_cases(tmp_path):
    spec = load_sweep(write(tmp_path, f"""
        {BASE}
        realisations: 2
        axes:
          controller.damping_n_s_m: [800, 1600, 3200]
          speed_m_s: [10, 25]
        """))
    reference = tmp_path / "ref.parquet"
    run_sweep(spec, reference, serial=True, chunk_size=2, stream=None)
    out = tmp_path / "r.parquet"
    written = []

    def stop_after_two(n: int) -> None:
        written.append(n)
        if len(written) == 2:
            raise Interrupt

    with pytest.raises(Interrupt):
        run_sweep(spec, out, serial=True, chunk_size=2, stream=None, on_part=stop_after_two)
    assert not out.exists() and len(list(parts_folder(out).glob("part-*.parquet"))) == 2
    with pytest.raises(ConfigError, match="--resume"):
        run_sweep(spec, out, serial=True, chunk_size=2, stream=None)
    summary = run_sweep(spec, out, serial=True, chunk_size=2, stream=None, resume=True)
    assert summary.already_done == 4 and summary.computed == spec.n_cases - 4 == 8
    assert not parts_folder(out).exists()
    table = pq.read_table(out)
    assert table.column("case_id").to_pylist() == list(range(12))
    assert comparable(table) == comparable(pq.read_table(reference))
    # a second resume of a complete result computes nothing and keeps every row
    again = run_sweep(spec, out, serial=True, stream=None, resume=True)
    assert again.computed == 0 and again.rows == 12
    assert comparable(pq.read_table(out)) == comparable(table)


def test_report_pareto_front_effects_and_best_designs(tmp_path, capsys):
    path = write(tmp_path, f"""
        {BASE}
        realisations: 2
        axes:
          controller.damping_n_s_m: [500, 1500, 4000]
          links.suspension.damping_n_s_m: [300, 1200]
        limits: {{suspension_travel_peak_m: 1.0}}
        """)
    result, out = tmp_path / "r.parquet", tmp_path / "rep"
    assert main(["sweep", "run", str(path), "--out", str(result), "--serial", "--quiet"]) == 0
    assert main(["sweep", "report", str(result), "--out", str(out), "--limit", "tyre_load_ratio_peak=0.6",
                 "--envelope", "0"]) == 0  # the envelope's distances: test_envelope.py
    assert "6 designs" in capsys.readouterr().out
    for name in ("report.html", "pareto.png", "effects.png", "designs.csv", "conditions.csv"):
        assert (out / name).stat().st_size > 0
    import csv

    designs = list(csv.DictReader((out / "designs.csv").open()))
    table = pq.read_table(result).to_pylist()
    assert len(designs) == 6 and all(d["cases"] == "2" for d in designs)
    for d in designs:  # one condition: every metric is the mean over the two roads (realisations)
        mine = [r for r in table if r["controller.damping_n_s_m"] == float(d["controller.damping_n_s_m"])
                and r["links.suspension.damping_n_s_m"] == float(d["links.suspension.damping_n_s_m"])]
        for k in ("head_a_w_m_s2", "tyre_load_ratio_peak", "tyre_load_ratio_rms", "suspension_travel_rms_m"):
            assert float(d[k]) == pytest.approx(np.mean([r[k] for r in mine]), rel=1e-12)
        assert (d["within_limits"] == "True") == (float(d["tyre_load_ratio_peak"]) <= 0.6)
    pts = np.array([[float(d[k]) for k in ("head_a_w_m_s2", "tyre_load_ratio_rms", "suspension_travel_peak_m")]
                    for d in designs])
    for i, d in enumerate(designs):  # on the front exactly when no other design is at least as good on all three
        dominated = any(np.all(pts[j] <= pts[i]) and np.any(pts[j] < pts[i]) for j in range(6) if j != i)
        assert (d["pareto"] == "True") == (not dominated)
    html_text = (out / "report.html").read_text()
    assert "tyre_load_ratio_peak &lt;= 0.6" in html_text and "Pareto front" in html_text
    assert main(["sweep", "report", str(result), "--out", str(out)]) == 2  # no silent replacement
    assert "--overwrite" in capsys.readouterr().err


def test_a_batch_that_reaches_the_force_limit_is_rerun_per_step(tmp_path):
    spec = load_sweep(write(tmp_path, f"""
        {BASE}
        realisations: 2
        axes:
          controller.damping_n_s_m: [20000]
          road: [F]
          speed_m_s: [30]
        """))
    rows = run_chunk(list(spec.iter_cases()))
    assert [r["status"] for r in rows] == ["ok", "ok"] and [r["engine"] for r in rows] == ["per_step", "per_step"]
    limit = 3000.0  # quarter_car_2dof's suspension actuator (N)
    assert all(r["actuator_force_peak_n"] == pytest.approx(limit, rel=1e-12) for r in rows)


# (designs, realisations, expected cases a chunk): min(64, ceil(cases / 16)), at least 1, rounded
# up to whole designs
@pytest.mark.parametrize("designs, realisations, expected", [
    (1, 1, 1), (3, 2, 2), (10, 1, 1), (50, 4, 16), (400, 1, 25), (2000, 1, 64), (100, 100, 100), (7, 300, 300)])
def test_default_chunks_are_whole_designs_of_at_most_64_cases_and_16_or_more_chunks(designs, realisations, expected,
                                                                                     tmp_path):
    values = ", ".join(str(300 + i) for i in range(designs))
    spec = load_sweep(write(tmp_path, f"""
        name: chunks
        {BASE}
        realisations: {realisations}
        axes:
          bodies.body.mass_kg: [{values}]
        """), check=False)
    assert (DEFAULT_CHUNK_CASES, MIN_DEFAULT_CHUNKS) == (64, 16)
    assert default_chunk_size(spec) == expected


def test_an_encoded_part_holds_the_chunks_rows_and_the_sweep_digest(tmp_path):
    spec = load_sweep(write(tmp_path, UNSTABLE_COMBINATION))
    cases = list(spec.iter_cases())
    store = ResultStore(tmp_path / "r.parquet", spec)
    part = run_chunk_encoded(cases, store.schema, spec.digest)
    path = store.write_encoded(part)
    assert (part.first_case_id, part.n_cases) == (0, len(cases))
    assert part.statuses == {"ok": 6, "unstable": 2}
    table = pq.read_table(path)
    assert read_metadata(path)["ride_sim.sweep_digest"] == spec.digest
    reference = ResultStore(tmp_path / "ref.parquet", spec)
    assert comparable(table) == comparable(pq.read_table(reference.write_part(run_chunk(cases))))


def _rewrite(path: Path, table) -> None:
    """``table`` into ``path`` with the metadata ``path`` had (the same sweep digest)."""
    meta = pq.read_schema(path).metadata
    pq.write_table(table.replace_schema_metadata(meta), path)


def test_resume_of_a_complete_result_computes_nothing_starts_nothing_and_writes_nothing(tmp_path, capsys):
    path = write(tmp_path, UNSTABLE_COMBINATION)
    out = tmp_path / "r.parquet"
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    before, stamp = out.read_bytes(), out.stat().st_mtime_ns
    capsys.readouterr()
    # a scheduler nobody listens on: a cluster started (or reached) would be an error
    assert main(["sweep", "run", str(path), "--out", str(out), "--resume", "--scheduler", "tcp://127.0.0.1:9"]) == 0
    assert "8 of 8 cases; this run computed 0" in capsys.readouterr().out
    assert out.read_bytes() == before and out.stat().st_mtime_ns == stamp and not parts_folder(out).exists()


@pytest.mark.parametrize("keys, words", [(["0" * 32], "1 row(s)"), (["x", "y", "z"], "3 row(s)")])
def test_resume_refuses_rows_of_no_case_of_the_sweep(keys, words, tmp_path, capsys):
    import pyarrow as pa

    path = write(tmp_path, UNSTABLE_COMBINATION)
    out = tmp_path / "r.parquet"
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    table = pq.read_table(out)
    i = table.schema.get_field_index("case_key")
    extra = table.slice(0, len(keys)).set_column(i, table.schema.field(i), pa.array(keys, pa.string()))
    _rewrite(out, pa.concat_tables([table.slice(1), extra]))  # case 0 missing, rows of no case added
    before = out.read_bytes()
    capsys.readouterr()
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial", "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--resume" in err and words in err and "the first: case_id 0" in err, err
    assert out.read_bytes() == before and not parts_folder(out).exists()


def test_resume_numbers_rows_by_their_content_and_keeps_one_row_per_case(tmp_path, capsys):
    import pyarrow as pa

    path = write(tmp_path, UNSTABLE_COMBINATION)
    out = tmp_path / "r.parquet"
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    table = pq.read_table(out)
    wrong = table.set_column(0, table.schema.field(0), pa.array([10**12 + i for i in range(8)], pa.int64()))
    _rewrite(out, pa.concat_tables([wrong.slice(2), wrong.slice(3, 2)]))  # renumbered, 2 missing, 2 twice
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial", "--resume", "--quiet"]) == 0
    assert "8 of 8 cases; this run computed 2" in capsys.readouterr().out
    merged = pq.read_table(out)
    assert merged.column("case_id").to_pylist() == list(range(8)) and comparable(merged) == comparable(table)


@pytest.mark.parametrize("change", ["drop", "retype"])
def test_resume_refuses_a_result_of_the_same_sweep_missing_columns_every_time(change, tmp_path, capsys):
    import pyarrow as pa

    path = write(tmp_path, UNSTABLE_COMBINATION)
    out = tmp_path / "r.parquet"
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    table = pq.read_table(out).slice(2)  # two cases to do
    if change == "drop":
        table = table.drop_columns(["seg.body.vdv_m_s1_75"])
    else:
        i = table.schema.get_field_index("seg.body.vdv_m_s1_75")
        table = table.set_column(i, "seg.body.vdv_m_s1_75", pa.array([str(v) for v in table.column(i).to_pylist()]))
    _rewrite(out, table)
    before = out.read_bytes()
    for _ in range(2):  # and again: nothing was left behind that changes the answer
        capsys.readouterr()
        assert main(["sweep", "run", str(path), "--out", str(out), "--serial", "--resume"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "seg.body.vdv_m_s1_75" in err and "--overwrite" in err, err
        assert out.read_bytes() == before and not parts_folder(out).exists()


@pytest.mark.parametrize("text, key, words", [
    (BASE.replace("controller: skyhook", "road_seed: 1180591620717411303424, controller: skyhook")
     + "\naxes:\n  speed_m_s: [10]\n", "base.road_seed", "above 9,223,372,036,854,775,807"),
    (BASE.replace("controller: skyhook", f"road_seed: {2**63 - 2}, controller: skyhook")
     + "\nrealisations: 3\naxes:\n  speed_m_s: [10]\n", "base.road_seed", "with 3 realisation(s)"),
    (BASE.replace("duration_s: 2.0", "duration_s: 1.0e6") + "\naxes:\n  speed_m_s: [10]\n", "base.duration_s",
     "500,000,000 steps a case (1e+06 s at 500 Hz), more than the limit of 10,000,000 steps a case"),
    (BASE + "\naxes:\n  bodies.body.mass_kg: {min: 300, max: 400, count: 1000000000}\n", "axes",
     "1,000,000,000 cases, more than the limit of 100,000,000"),
])
def test_a_sweep_too_large_or_out_of_range_is_one_line_exit_2_without_work(text, key, words, tmp_path, capsys):
    import time

    path = write(tmp_path, text)
    out = tmp_path / "r.parquet"
    for command in (["sweep", "check", str(path)], ["sweep", "run", str(path), "--out", str(out), "--serial"]):
        t0 = time.monotonic()
        assert main(command) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and f"{path}: {key}: " in err and words in err, err
        assert "--allow-large" not in err and time.monotonic() - t0 < 30
    assert not out.exists() and not parts_folder(out).exists()


def test_check_of_a_long_range_checks_its_ends_only(tmp_path, capsys, monkeypatch):
    from ride_sim.sweep import check

    probed = []
    real = check.evaluate.build_system
    monkeypatch.setattr(check.evaluate, "build_system", lambda scn: probed.append(scn) or real(scn))
    path = write(tmp_path, BASE + "\naxes:\n  bodies.body.mass_kg: {min: 300, max: 400, count: 100000}\n")
    assert main(["sweep", "check", str(path)]) == 0
    assert "100,000 cases" in capsys.readouterr().out
    masses = sorted(dict(s.model_set).get("bodies.body.mass_kg") for s in probed[1:])
    assert len(probed) == 3 and masses == [300.0, 400.0]  # the base, then the range's two ends


def test_out_of_memory_in_a_sweep_command_does_not_point_at_an_option_it_lacks(tmp_path, capsys, monkeypatch):
    from ride_sim.sweep import check

    def no_memory(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(check, "load_sweep", no_memory)
    assert main(["sweep", "check", str(write(tmp_path, UNSTABLE_COMBINATION))]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "sweep check: out of memory" in err and "--allow-large" not in err, err
