"""sweep optimise: Optuna trials over a sweep file's design axes, recorded as a sweep result."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from ride_sim.cli import main
from ride_sim.sweep import load_sweep
from ride_sim.sweep.report import load_designs, pareto_mask, within_limits
from ride_sim.sweep.results import read_metadata

#: 1 s at 500 Hz of the 2-DOF quarter car, passive: a case costs milliseconds.
BASE = (
    "base: {model: quarter_car_2dof, road: iso8608_C, controller: passive, duration_s: 1.0, "
    "rate_hz: 500, "
    "settle_s: 0.2}"
)
SPEC = f"""
name: opt
{BASE}
conditions: {{road: {{C: 0.75, D: 0.25}}, realisations: 2}}
sampling: {{method: lhs, samples: 4}}
axes:
  links.suspension.damping_n_s_m: {{min: 200, max: 4000, scale: log}}
  links.suspension.stiffness_n_m: {{min: 10000, max: 40000}}
  bodies.body.mass_kg: [300, 450]
"""
TIMING = ("road_s", "loop_s", "metrics_s")


def write(tmp_path: Path, text: str, name: str = "opt.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def rows_of(path: Path) -> list[dict]:
    return [
        {k: v for k, v in r.items() if k not in TIMING} for r in pq.read_table(path).to_pylist()
    ]


def optimise(spec: Path, out: Path, *extra: str) -> int:
    return main(["sweep", "optimise", str(spec), "--out", str(out), "--quiet", *extra])


def test_trials_are_rows_of_a_sweep_result_with_the_reports_aggregate_as_objective(
    tmp_path, capsys
):
    spec = write(tmp_path, SPEC + "optimise: {trials: 6, seed: 1, batch: 3}\n")
    out = tmp_path / "o.parquet"
    assert optimise(spec, out, "--serial") == 0
    printed = capsys.readouterr().out
    rows = rows_of(out)
    per = 2 * 2  # conditions x realisations
    assert len(rows) == 6 * per
    assert [r["case_id"] for r in rows] == list(range(6 * per))
    assert [r["trial"] for r in rows] == [i // per for i in range(6 * per)]
    assert {r["trial_state"] for r in rows} == {"COMPLETE"} and {r["status"] for r in rows} == {
        "ok"
    }
    # every trial is one design in range, on every condition and realisation of the file
    for t in range(6):
        mine = [r for r in rows if r["trial"] == t]
        assert (
            len({(r["links.suspension.damping_n_s_m"], r["bodies.body.mass_kg"]) for r in mine})
            == 1
        )
        assert sorted((r["condition"], r["realisation"]) for r in mine) == [
            (0, 0),
            (0, 1),
            (1, 0),
            (1, 1),
        ]
        assert 200 <= mine[0]["links.suspension.damping_n_s_m"] <= 4000
        assert 10000 <= mine[0]["links.suspension.stiffness_n_m"] <= 40000
        assert mine[0]["bodies.body.mass_kg"] in (300.0, 450.0)
    # the objective: the weighted mean over the conditions of the realisations' mean, by hand
    meta = json.loads(read_metadata(out)["ride_sim.optimise"])
    by_trial = {}
    for t in range(6):
        mine = [r for r in rows if r["trial"] == t]
        means = [np.mean([r["head_a_w_m_s2"] for r in mine if r["condition"] == c]) for c in (0, 1)]
        by_trial[t] = 0.75 * means[0] + 0.25 * means[1]
    best = min(by_trial, key=by_trial.get)
    assert [b["trial"] for b in meta["best"]] == [best]
    assert meta["best"][0]["values"]["head_a_w_m_s2"] == pytest.approx(by_trial[best], rel=1e-12)
    assert f"| {best} |" in printed
    # sweep report's and best's reading of the same file: one design per trial, the same aggregate
    _, _, axes, _, d = load_designs(out)
    assert d.n == 6
    for i in range(d.n):
        t = rows[d.case_ids[i][0]]["trial"]
        assert d.metrics["head_a_w_m_s2"][i] == pytest.approx(by_trial[t], rel=1e-12)
    assert main(["sweep", "best", str(out), "--count", "2"]) == 0
    # its case ids number trials, not the file's cases: `sweep run --resume` does not complete it
    before = out.read_bytes()
    capsys.readouterr()
    assert main(["sweep", "run", str(spec), "--out", str(out), "--resume", "--serial", "-q"]) == 2
    assert "holds the results of another sweep" in capsys.readouterr().err
    assert out.read_bytes() == before
    assert (
        main(["sweep", "report", str(out), "--out", str(tmp_path / "rep"), "--envelope", "0"]) == 0
    )
    assert "6 designs" in capsys.readouterr().out


def test_the_same_seed_gives_the_same_trials_serially_and_on_the_cluster(tmp_path):
    spec = write(tmp_path, SPEC + "optimise: {trials: 5, batch: 2}\n")
    a, b, c, d = (tmp_path / f"{x}.parquet" for x in "abcd")
    assert optimise(spec, a, "--serial", "--seed", "4") == 0
    assert optimise(spec, b, "--serial", "--seed", "4") == 0
    assert (
        optimise(spec, c, "--workers", "2", "--seed", "4") == 0
    )  # a LocalCluster: the same trials
    assert optimise(spec, d, "--serial", "--seed", "5") == 0
    assert rows_of(a) == rows_of(b) == rows_of(c)
    assert [r["links.suspension.damping_n_s_m"] for r in rows_of(a)] != [
        r["links.suspension.damping_n_s_m"] for r in rows_of(d)
    ]
    assert json.loads(read_metadata(c)["ride_sim.optimise"])["where"].startswith(
        "LocalCluster, 2 worker"
    )


def test_limits_are_constraints_and_infeasible_trials_are_known(tmp_path):
    # a limit the softest suspensions break: the best trial is the best feasible one, not the best
    text = (
        SPEC.replace("  bodies.body.mass_kg: [300, 450]\n", "")
        + "limits: {suspension_travel_peak_m: 0.034}\n"
    )
    spec = write(tmp_path, text + "optimise: {trials: 12, seed: 2, sampler: random}\n")
    out = tmp_path / "o.parquet"
    assert optimise(spec, out, "--serial") == 0
    rows = rows_of(out)
    meta = json.loads(read_metadata(out)["ride_sim.optimise"])
    _, _, _, limits, d = load_designs(out)
    fit = within_limits(d, limits)
    assert 0 < fit.sum() < d.n, "the limit should separate the trials"
    trial_of = [rows[ids[0]]["trial"] for ids in d.case_ids]
    feasible = {r["trial"]: r["trial_feasible"] for r in rows}
    assert [feasible[t] for t in trial_of] == list(fit)  # the same verdict as the report's limits
    head = d.metrics["head_a_w_m_s2"]
    best_feasible = trial_of[int(np.argmin(np.where(fit, head, np.inf)))]
    assert [b["trial"] for b in meta["best"]] == [best_feasible]
    assert meta["constraints"] == {"suspension_travel_peak_m": 0.034}
    assert not fit[int(np.argmin(head))], "the best unconstrained trial should break the limit"


def test_several_objectives_make_a_pareto_front_of_feasible_trials(tmp_path, capsys):
    text = SPEC + (
        "limits: {suspension_travel_peak_m: 0.036}\n"
        "optimise: {objectives: [head_a_w_m_s2, tyre_load_ratio_rms], trials: 10, seed: 0}\n"
    )
    out = tmp_path / "o.parquet"
    assert optimise(write(tmp_path, text), out, "--serial") == 0
    assert "feasible Pareto-optimal trials" in capsys.readouterr().out
    meta = json.loads(read_metadata(out)["ride_sim.optimise"])
    _, _, _, limits, d = load_designs(out)
    rows = rows_of(out)
    fit = within_limits(d, limits)
    points = np.column_stack([d.metrics["head_a_w_m_s2"], d.metrics["tyre_load_ratio_rms"]])[fit]
    trials = np.array([rows[ids[0]]["trial"] for ids in d.case_ids])[fit]
    expected = sorted(int(t) for t in trials[pareto_mask(points)])
    assert [b["trial"] for b in meta["best"]] == expected and expected
    assert meta["directions"] == ["minimize", "minimize"]


def test_a_repeated_design_is_told_again_not_run_again(tmp_path):
    # two categorical values, six trials: designs repeat; the report still sees two designs
    text = (
        f"name: rep\n{BASE}\nconditions: {{road: [C], realisations: 2}}\naxes:\n"
        "  links.suspension.damping_n_s_m: [500, 1500]\noptimise: {trials: 6, seed: 0, batch: 2}\n"
    )
    out = tmp_path / "o.parquet"
    assert optimise(write(tmp_path, text), out, "--serial") == 0
    rows = rows_of(out)
    repeats = [r for r in rows if r["status"] == "repeat"]
    assert len(rows) == 12 and len(repeats) >= 8  # at most two trials ran cases
    key = ("links.suspension.damping_n_s_m", "realisation")
    first = {tuple(r[k] for k in key): r for r in rows if r["status"] == "ok"}
    for r in repeats:
        assert r["head_a_w_m_s2"] == first[tuple(r[k] for k in key)]["head_a_w_m_s2"]
        assert r["message"].startswith("the design of trial ")
    _, _, _, _, d = load_designs(out)
    assert d.n == 2 and list(d.counts.ravel()) == [2, 2]
    # the best trial once, the first with that design (its repeats tie with it)
    best = json.loads(read_metadata(out)["ride_sim.optimise"])["best"]
    assert len(best) == 1 and rows[best[0]["trial"] * 2]["status"] == "ok"


def test_a_design_with_no_ok_case_is_a_failed_trial_never_the_best(tmp_path):
    # each value alone is stable on the base; skyhook 60 kN s/m on a 100 kg body is not
    # (test_sweep's UNSTABLE_COMBINATION): that trial's cases are `unstable`, the trial FAIL
    text = ("name: fail\nbase: {model: quarter_car_2dof, road: iso8608_C, controller: skyhook, "
            "duration_s: 1.0, rate_hz: 500, settle_s: 0.2}\n"
            "conditions: {road: [C], realisations: 2}\n"
            "axes:\n  controller.damping_n_s_m: [1000, 60000]\n  bodies.body.mass_kg: [375, 100]\n"
            "optimise: {trials: 8, seed: 1, sampler: random}\n")
    out = tmp_path / "o.parquet"
    assert optimise(write(tmp_path, text), out, "--serial") == 0
    rows = rows_of(out)
    unstable = {(r["controller.damping_n_s_m"], r["bodies.body.mass_kg"]) for r in rows
                if r["status"] == "unstable"}
    assert unstable == {(60000.0, 100.0)}, "the random trials should reach the unstable design"
    for r in rows:
        design = (r["controller.damping_n_s_m"], r["bodies.body.mass_kg"])
        assert (r["trial_state"] == "FAIL") == (design in unstable)
        assert r["trial_feasible"] == (design not in unstable)
    meta = json.loads(read_metadata(out)["ride_sim.optimise"])
    assert meta["states"]["FAIL"] >= 1 and meta["best"]
    assert all(tuple(b["params"].values()) not in unstable for b in meta["best"])


@pytest.mark.parametrize(
    "text, extra, words",
    [
        (SPEC, ["--trials", "0"], "--trials: must be >= 1, got 0"),
        (SPEC + "optimise: {trials: 0}\n", [], "optimise.trials: must be a whole number >= 1, got 0"),
        (
            SPEC + "optimise: {objectives: [comfort]}\n",
            [],
            "optimise.objectives: unknown objective 'comfort'",
        ),
        (
            SPEC + "optimise: {objectives: [link.seat.travel_peak_m]}\n",
            [],
            "no column 'link.seat.travel_peak_m'",
        ),
        (SPEC + "optimise: {objectives: []}\n", [], "optimise.objectives: expected a metric name"),
        (SPEC + "optimise: {sampler: cmaes}\n", [], "optimise.sampler: unknown value 'cmaes'"),
        (SPEC + "optimise: {trails: 3}\n", [], "optimise.trails: unknown key"),
        (SPEC, ["--seed", "-1"], "--seed"),
        (SPEC, ["--serial", "--workers", "2"], "--serial"),
        (SPEC, ["--resume", "--overwrite"], "--resume: --resume completes the study"),
        (f"name: none\n{BASE}\nconditions: {{road: [C, D]}}\n", [], "no design axes"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(text, extra, words, tmp_path, capsys):
    out = tmp_path / "o.parquet"
    assert optimise(write(tmp_path, text), out, *extra) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and words in err, err
    assert list(tmp_path.iterdir()) == [tmp_path / "opt.yaml"]


def test_an_existing_result_is_kept_without_overwrite(tmp_path, capsys):
    spec = write(tmp_path, SPEC + "optimise: {trials: 2}\n")
    out = tmp_path / "o.parquet"
    out.write_text("keep")
    assert optimise(spec, out, "--serial") == 2
    assert "exists" in capsys.readouterr().err and out.read_text() == "keep"
    assert optimise(spec, out, "--serial", "--overwrite") == 0 and len(rows_of(out)) == 8


def test_sweep_check_checks_the_optimise_section_and_its_digest_ignores_it(tmp_path, capsys):
    plain = load_sweep(write(tmp_path, SPEC, "a.yaml"))
    withopt = load_sweep(
        write(tmp_path, SPEC + "optimise: {trials: 7, objectives: tyre_load_ratio_rms}\n", "b.yaml")
    )
    assert plain.optimise is None and withopt.optimise.trials == 7
    assert withopt.optimise.objectives == ("tyre_load_ratio_rms",)
    assert plain.digest == withopt.digest  # the cases of the file are the same
    assert (
        main(["sweep", "check", str(write(tmp_path, SPEC + "optimise: {batch: 0}\n", "c.yaml"))])
        == 2
    )
    assert "optimise.batch: must be a whole number >= 1, got 0" in capsys.readouterr().err


@pytest.mark.ros
def test_verify_reruns_the_best_trial_through_the_cosimulation(tmp_path, capsys):
    text = (
        "name: vopt\nbase: {model: quarter_car_2dof, road: iso8608_C, controller: skyhook, "
        "duration_s: 0.5, "
        "rate_hz: 500, speed_m_s: 20, settle_s: 0.2}\nconditions: {road: [D, C], realisations: 1}\n"
        "axes:\n  controller.damping_n_s_m: {min: 500, max: 4000, count: 2}\n"
        "optimise: {trials: 3, seed: 0}\n"
    )
    out = tmp_path / "o.parquet"
    assert optimise(write(tmp_path, text), out, "--serial") == 0
    best = json.loads(read_metadata(out)["ride_sim.optimise"])["best"][0]["trial"]
    capsys.readouterr()
    assert (
        main(
            [
                "sweep",
                "report",
                str(out),
                "--out",
                str(tmp_path / "rep"),
                "--envelope",
                "0",
                "--verify",
                "1",
            ]
        )
        == 0
    )
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("verify case")]
    assert len(lines) == 1 and ": equal," in lines[0], lines
    assert int(lines[0].split()[2].rstrip(":")) == best * 2  # the best trial's first case


# -- an interrupted study, resumed -------------------------------------------------------------

#: Three studies a replay must get right: TPE beyond its 10 random start-up trials (the told
#: values steer the asks), a small categorical space (repeats of stored trials, across the
#: interruption), constraints with two objectives (states and feasibility told again).
RESUMED = {
    "tpe": SPEC + "optimise: {trials: 13, seed: 1, batch: 3}\n",
    "repeats": (
        f"name: rep\n{BASE}\nconditions: {{road: [C], realisations: 2}}\naxes:\n"
        "  links.suspension.damping_n_s_m: [500, 1500]\noptimise: {trials: 7, seed: 0, batch: 2}\n"
    ),
    "constrained": SPEC + (
        "limits: {suspension_travel_peak_m: 0.036}\n"
        "optimise: {objectives: [head_a_w_m_s2, tyre_load_ratio_rms], trials: 8, seed: 3, "
        "batch: 3, sampler: random}\n"
    ),
}


def study_of(path: Path) -> dict:
    """What must not change between an interrupted-and-resumed study and an uninterrupted one
    (the metadata's ``where`` and the run's wall time aside)."""
    meta = json.loads(read_metadata(path)["ride_sim.optimise"])
    return {k: v for k, v in meta.items() if k != "where"}


def interrupt_after_first_batch(spec: Path, out: Path, **options) -> None:
    """run_optimise stopped by SIGINT's KeyboardInterrupt once its first batch is told."""
    from ride_sim.sweep.optimise import run_optimise, settings_for

    s = load_sweep(spec)

    def stop(done: int) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt, match="--resume to complete the study"):
        run_optimise(s, out, settings_for(s), stream=None, on_batch=stop, **options)


def parts_of(out: Path) -> dict[str, bytes]:
    folder = out.with_name(out.name + ".parts")
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())} if folder.is_dir() else {}


@pytest.mark.parametrize("kind", sorted(RESUMED))
def test_an_interrupted_study_keeps_its_trials_and_resume_completes_it_identically(
    kind, tmp_path
):
    spec = write(tmp_path, RESUMED[kind])
    settings = load_sweep(spec).optimise
    whole, cut = tmp_path / "whole.parquet", tmp_path / "cut.parquet"
    assert optimise(spec, whole, "--serial") == 0
    interrupt_after_first_batch(spec, cut, serial=True)
    assert not cut.exists()
    kept = parts_of(cut)
    assert len(kept) == settings.batch  # one part a trial, the first batch's
    first = pq.read_table(cut.with_name(cut.name + ".parts")).to_pylist()
    assert sorted({r["trial"] for r in first}) == list(range(settings.batch))
    assert optimise(spec, cut, "--serial") == 2  # parts and no --resume: refused, kept
    assert parts_of(cut) == kept
    assert optimise(spec, cut, "--serial", "--resume") == 0
    assert not cut.with_name(cut.name + ".parts").exists()
    # the same trials, designs, rows (the timing columns aside) and best trials
    assert rows_of(cut) == rows_of(whole)
    assert study_of(cut) == study_of(whole)
    # the first batch's rows are the stored ones, wall times and all: not run again
    resumed = {r["case_id"]: r for r in pq.read_table(cut).to_pylist()}
    assert all(resumed[r["case_id"]] == r for r in first)
    assert json.loads(read_metadata(cut)["ride_sim.run"])["resumed"] == settings.batch


@pytest.mark.parametrize("error, code", [(RuntimeError("a worker was lost"), 1),
                                         (KeyboardInterrupt(), 130)])
def test_a_study_stopped_in_its_second_batch_says_resume_in_one_line(
    error, code, tmp_path, capsys, monkeypatch
):
    from ride_sim.sweep import optimise as mod

    spec = write(tmp_path, RESUMED["tpe"])
    out, whole = tmp_path / "o.parquet", tmp_path / "whole.parquet"
    real = mod.DesignRunner.run
    calls = []

    def failing(self, designs):
        calls.append(len(designs))
        if len(calls) == 2:
            raise error
        return real(self, designs)

    monkeypatch.setattr(mod.DesignRunner, "run", failing)
    assert optimise(spec, out, "--serial") == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "after 3 of 13 trials" in err[0], err
    assert "rerun with --resume to complete the study" in err[0]
    assert (type(error).__name__ in err[0]) == (code == 1)
    assert len(parts_of(out)) == 3 and not out.exists()
    monkeypatch.setattr(mod.DesignRunner, "run", real)
    assert optimise(spec, out, "--serial", "--resume") == 0
    assert optimise(spec, whole, "--serial") == 0
    assert rows_of(out) == rows_of(whole) and study_of(out) == study_of(whole)


def test_resume_refuses_another_seed_or_another_sweep_file_and_deletes_nothing(
    tmp_path, capsys
):
    spec = write(tmp_path, RESUMED["tpe"])
    out = tmp_path / "o.parquet"
    interrupt_after_first_batch(spec, out, serial=True)
    kept = parts_of(out)
    capsys.readouterr()
    other_base = write(tmp_path, RESUMED["tpe"].replace("duration_s: 1.0", "duration_s: 1.2"),
                       "other.yaml")
    other_axis = write(tmp_path, RESUMED["tpe"].replace("max: 4000", "max: 5000"), "axis.yaml")
    for file, extra, words in [
        (spec, ["--seed", "2"], "trial 0 of the earlier run has links.suspension.damping_n_s_m"),
        (other_base, [], "trial 0 of the earlier run"),
        (other_axis, [], "trial 0 of the earlier run"),
    ]:
        assert optimise(file, out, "--serial", "--resume", *extra) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and words in err and "--overwrite" in err, err
        assert parts_of(out) == kept and not out.exists()
    # a `sweep run` result is no study to resume
    ran = tmp_path / "ran.parquet"
    assert main(["sweep", "run", str(spec), "--out", str(ran), "--serial", "-q"]) == 0
    before = ran.read_bytes()
    capsys.readouterr()
    assert optimise(spec, ran, "--serial", "--resume") == 2
    assert "is not the result of a `sweep optimise` study" in capsys.readouterr().err
    assert ran.read_bytes() == before
    # a larger batch asks the same random start-up trials: it is not refused, and the result
    # is the uninterrupted result of the larger batch
    bigger = write(tmp_path, RESUMED["tpe"].replace("batch: 3", "batch: 4"), "bigger.yaml")
    assert optimise(bigger, out, "--serial", "--resume") == 0
    assert optimise(bigger, tmp_path / "b.parquet", "--serial") == 0
    assert rows_of(out) == rows_of(tmp_path / "b.parquet")


def test_resume_refuses_stored_trials_the_study_would_tell_otherwise(tmp_path, capsys):
    # the same cases (one digest), another limit: trial 0 is stored feasible, replayed not
    spec = write(tmp_path, RESUMED["constrained"])
    out = tmp_path / "o.parquet"
    interrupt_after_first_batch(spec, out, serial=True)
    kept = parts_of(out)
    stricter = write(tmp_path, RESUMED["constrained"].replace("0.036", "0.001"), "strict.yaml")
    capsys.readouterr()
    assert optimise(stricter, out, "--serial", "--resume") == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "trial 0 of the earlier run has state COMPLETE" in err, err
    assert parts_of(out) == kept


def test_resume_without_parts_runs_and_extends_a_finished_study_to_more_trials(
    tmp_path, capsys
):
    spec = write(tmp_path, SPEC + "optimise: {trials: 4, seed: 1, batch: 3}\n")
    out, whole = tmp_path / "o.parquet", tmp_path / "whole.parquet"
    assert optimise(spec, out, "--serial", "--resume") == 0  # nothing to resume: a plain run
    assert optimise(spec, whole, "--serial") == 0
    assert rows_of(out) == rows_of(whole)
    capsys.readouterr()
    assert optimise(spec, out, "--serial") == 2
    assert "exists (use --resume to complete it, or --overwrite)" in capsys.readouterr().err
    before = out.read_bytes()
    assert optimise(spec, out, "--serial", "--resume") == 0  # complete: nothing run, not written
    assert out.read_bytes() == before
    assert optimise(spec, out, "--serial", "--resume", "--trials", "3") == 2
    assert "holds 4 trials, more than the 3 of this study" in capsys.readouterr().err
    assert optimise(spec, out, "--serial", "--resume", "--trials", "8") == 0
    assert "8 trials, 4 of them from the earlier run" in capsys.readouterr().out
    assert optimise(spec, whole, "--serial", "--overwrite", "--trials", "8") == 0
    assert rows_of(out) == rows_of(whole) and study_of(out) == study_of(whole)


def test_a_study_interrupted_on_the_local_cluster_resumes_there_identically(tmp_path):
    spec = write(tmp_path, RESUMED["tpe"])
    out, whole = tmp_path / "o.parquet", tmp_path / "whole.parquet"
    interrupt_after_first_batch(spec, out, n_workers=1)
    assert len(parts_of(out)) == 3
    assert optimise(spec, out, "--workers", "1", "--resume") == 0
    assert optimise(spec, whole, "--serial") == 0
    assert rows_of(out) == rows_of(whole) and study_of(out) == study_of(whole)
    assert json.loads(read_metadata(out)["ride_sim.optimise"])["where"].startswith("LocalCluster")


def test_help_names_resume(capsys):
    with pytest.raises(SystemExit):
        main(["sweep", "optimise", "--help"])
    assert "--resume" in capsys.readouterr().out
