"""ride_sim.sweep.runner: studies that grow (--resume by content key), the estimate before a run.

Serial runs of a 2-DOF quarter car at 500 Hz for 2 s: a case costs milliseconds.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from ride_sim.cli import main
from ride_sim.sweep import load_sweep, runner
from ride_sim.sweep.results import TIMING_COLUMNS, parts_folder, read_metadata

BASE = (
    "base: {model: quarter_car_2dof, road: iso8608_C, controller: skyhook, duration_s: 2.0, rate_hz: 500, "
    "settle_s: 0.5}"
)


def study(
    dampings: str = "[800, 1600]",
    speeds: str = "[10]",
    realisations: int = 2,
    roads: str = "{C: 1}",
) -> str:
    return textwrap.dedent(f"""\
        name: growing
        {BASE}
        conditions:
          road: {roads}
          speed_m_s: {speeds}
          realisations: {realisations}
        axes:
          controller.damping_n_s_m: {dampings}
        """)


def comparable(table) -> list[dict]:
    return table.drop_columns(list(TIMING_COLUMNS)).to_pylist()


@pytest.fixture
def counted(monkeypatch):
    """The case keys every chunk computes (serial runs call runner.run_chunk_encoded)."""
    keys: list[str] = []
    real = runner.run_chunk_encoded

    def counting(cases, schema, digest):
        keys.extend(c.key for c in cases)
        return real(cases, schema, digest)

    monkeypatch.setattr(runner, "run_chunk_encoded", counting)
    return keys


def fresh(tmp_path: Path, text: str, name: str):
    """A run of ``text`` from nothing (the reference a grown result must equal)."""
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    out = tmp_path / f"{name}.parquet"
    runner.run_sweep(load_sweep(path), out, serial=True, stream=None)
    return pq.read_table(out)


def test_a_study_grows_by_an_axis_value_a_condition_and_realisations_computing_only_new_cases(
    tmp_path, counted
):
    path = tmp_path / "study.yaml"
    out = tmp_path / "study.parquet"
    steps = [
        study(),  # 2 designs x 1 condition x 2 roads
        study(dampings="[800, 1200, 1600]"),  # a value inserted: cases renumbered
        study(dampings="[800, 1200, 1600]", speeds="{10: 1, 25: 3}"),  # a condition
        study(dampings="[800, 1200, 1600]", speeds="{10: 1, 25: 3}", realisations=3),
    ]
    seen: set[str] = set()
    for i, text in enumerate(steps):
        path.write_text(text)
        spec = load_sweep(path)
        keys = [c.key for c in spec.iter_cases()]
        counted.clear()
        summary = runner.run_sweep(spec, out, serial=True, stream=None, resume=i > 0)
        new = [k for k in keys if k not in seen]
        assert sorted(counted) == sorted(new) and summary.computed == len(new), (
            i
        )  # only the new cases ran
        assert summary.already_done == len(keys) - len(new) and summary.rows == spec.n_cases
        seen.update(keys)
        grown = pq.read_table(out)
        assert grown.column("case_key").to_pylist() == keys and grown.column(
            "case_id"
        ).to_pylist() == list(range(spec.n_cases))
        assert comparable(grown) == comparable(fresh(tmp_path, text, f"fresh{i}")), i
        assert read_metadata(out)["ride_sim.sweep_digest"] == spec.digest
    assert len(seen) == 3 * 2 * 3 and not parts_folder(out).exists()


def test_new_weights_compute_nothing_and_rewrite_the_weights(tmp_path, counted):
    path = tmp_path / "study.yaml"
    out = tmp_path / "study.parquet"
    path.write_text(study(speeds="[10, 25]"))
    runner.run_sweep(load_sweep(path), out, serial=True, stream=None)
    text = study(speeds="{10: 1, 25: 3}")
    path.write_text(text)
    counted.clear()
    summary = runner.run_sweep(load_sweep(path), out, serial=True, stream=None, resume=True)
    assert counted == [] and summary.computed == 0
    table = pq.read_table(out)
    assert sorted(set(table.column("weight").to_pylist())) == [0.25, 0.75]
    assert comparable(table) == comparable(fresh(tmp_path, text, "fresh"))


def test_rows_of_removed_values_are_refused_in_one_line_or_dropped_when_asked(
    tmp_path, capsys, counted
):
    path = tmp_path / "study.yaml"
    out = tmp_path / "study.parquet"
    path.write_text(study(dampings="[800, 1200, 1600]"))
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    before = out.read_bytes()
    text = study(dampings="[800, 1600]")
    path.write_text(text)
    capsys.readouterr()
    counted.clear()
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial", "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert (
        err.count("\n") == 0
        and "2 row(s) that are no case of this sweep file" in err
        and "--drop-foreign" in err
    )
    assert out.read_bytes() == before and not parts_folder(out).exists() and counted == []
    assert (
        main(
            [
                "sweep",
                "run",
                str(path),
                "--out",
                str(out),
                "--serial",
                "--resume",
                "--drop-foreign",
                "--quiet",
            ]
        )
        == 0
    )
    assert "dropped 2 row(s)" in capsys.readouterr().out and counted == []
    assert comparable(pq.read_table(out)) == comparable(fresh(tmp_path, text, "fresh"))
    # --drop-foreign is for --resume only
    assert (
        main(
            [
                "sweep",
                "run",
                str(path),
                "--out",
                str(tmp_path / "new.parquet"),
                "--serial",
                "--drop-foreign",
            ]
        )
        == 2
    )
    assert "--drop-foreign" in capsys.readouterr().err


def test_a_result_of_another_sweep_is_refused_not_merged(tmp_path, capsys):
    path = tmp_path / "study.yaml"
    out = tmp_path / "study.parquet"
    path.write_text(study())
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial", "--quiet"]) == 0
    before = out.read_bytes()
    other = tmp_path / "other.yaml"
    other.write_text(study().replace("duration_s: 2.0", "duration_s: 1.5"))  # every case differs
    capsys.readouterr()
    assert main(["sweep", "run", str(other), "--out", str(out), "--serial", "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "4 row(s) that are no case of this sweep file" in err, err
    assert out.read_bytes() == before


def test_the_estimate_is_printed_before_the_run(tmp_path, capsys):
    path = tmp_path / "study.yaml"
    path.write_text(study())
    out = tmp_path / "r.parquet"
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial"]) == 0
    err = capsys.readouterr().err
    line = next(x for x in err.splitlines() if "estimate for 4 case(s) to compute" in x)
    assert "result " in line and "driver memory about" in line and "on 1 worker thread(s)" in line
    assert "calibration" in line and err.index("estimate") < err.index(
        "sweep ["
    )  # before the progress bar


def test_calibration_is_the_cpu_of_a_case_scaled_to_the_duration(tmp_path):
    path = tmp_path / "study.yaml"
    path.write_text(study())
    spec = load_sweep(path)
    per_case, how = runner.calibrate(spec)
    assert 0 < per_case < 60 and "1 s calibration of 2 case(s)" in how


@pytest.mark.parametrize("what", ["disk", "memory"])
def test_a_run_over_the_disk_or_memory_is_refused_in_one_line_unless_allow_large(
    what, tmp_path, capsys, monkeypatch
):
    from ride_sim.app import limits

    if what == "disk":
        monkeypatch.setattr(limits, "disk_space", lambda p: (10_000, 10**12, tmp_path))
    else:
        monkeypatch.setattr(limits, "available_memory_bytes", lambda: 1_000_000)
    path = tmp_path / "study.yaml"
    path.write_text(study())
    out = tmp_path / "r.parquet"
    assert main(["sweep", "run", str(path), "--out", str(out), "--serial", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert (
        err.count("\n") == 0
        and "--allow-large" in err
        and ("disk" if what == "disk" else "memory") in err
    ), err
    assert not out.exists() and not parts_folder(out).exists()
    assert (
        main(["sweep", "run", str(path), "--out", str(out), "--serial", "--quiet", "--allow-large"])
        == 0
    )
    assert pq.read_table(out).num_rows == 4


def test_the_options_the_refusals_name_are_options_of_sweep_run(capsys):
    with pytest.raises(SystemExit):
        main(["sweep", "run", "--help"])
    text = capsys.readouterr().out
    assert "--allow-large" in text and "--drop-foreign" in text
