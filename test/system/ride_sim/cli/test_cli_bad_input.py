"""Configuration mistakes through the installed ``ride-sim`` executable, a read-only mount and a
full tmpfs: one line naming file, key and value, exit code 2 (the in-process cases:
test/ride_sim/cli/test_cli_bad_input.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from cli_checks import refused
from readonly_fs import read_only_folder
from yaml_inputs import alias_bomb

ROOT = Path(__file__).resolve().parents[4]
EXE = str(Path(sys.executable).parent / "ride-sim")
pytestmark = pytest.mark.skipif(not (Path(sys.executable).parent / "ride-sim").exists(),
                                reason="no ride-sim console script beside this Python (pip install -e .)")


def cli(*args):
    return subprocess.run([EXE, *args], capture_output=True, text=True, cwd=ROOT, timeout=120)


def assert_one_line_exit_2(proc, *words):
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = [l for l in proc.stderr.splitlines() if l.strip() and not l.startswith("ride-sim: warning")]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_road_with_a_class_that_does_not_exist(tmp_path):
    road = write(tmp_path, "road.yaml", "type: iso8608\nclass: Z\n")
    assert_one_line_exit_2(cli("simulate", "--model", "quarter_car", "--road", road, "--duration", "1"),
                           road, "class", "Z")


def test_road_csv_with_a_bad_line(tmp_path):
    csv = write(tmp_path, "profile.csv", "distance_m,elevation_m\n0,0\n1,0.01\nx,y\n")
    road = write(tmp_path, "road.yaml", f"type: measured\nfile: {csv}\n")
    assert_one_line_exit_2(cli("simulate", "--model", "quarter_car", "--road", road, "--duration", "1"), "line 4")


def test_controller_measuring_an_output_the_model_lacks(tmp_path):
    ctl = write(tmp_path, "ctl.yaml", "type: pid\nloops:\n  a:\n    measure: nose.z.vel\n    gains: {p: 1.0}\n"
                                      "    actuators: suspension\n")
    assert_one_line_exit_2(cli("simulate", "--model", "quarter_car", "--road", "flat", "--controller", ctl,
                               "--duration", "1"), ctl, "nose.z.vel")


def test_unstable_closed_loop_is_refused_before_running(tmp_path):
    ctl = write(tmp_path, "hot.yaml", "type: pid\nloops:\n  a:\n    measure: body.z.vel\n    gains: {p: 2.0e6}\n"
                                      "    actuators: suspension\n")
    proc = cli("run", "--model", "quarter_car_2dof", "--road", "flat", "--controller", ctl, "--duration", "1",
               "--bag", str(tmp_path / "bag"))
    assert_one_line_exit_2(proc, "unstable")
    assert not (tmp_path / "bag").exists()  # nothing started


def test_run_parameter_file_with_an_unknown_key_and_a_bad_value(tmp_path):
    bad_key = write(tmp_path, "p1.yaml", "/**:\n  ros__parameters:\n    model: quarter_car\n    rate: 1000.0\n")
    assert_one_line_exit_2(cli("run", "--params-file", bad_key, "--road", "flat", "--bag", str(tmp_path / "b1")),
                           bad_key, "rate")
    bad_mode = write(tmp_path, "p2.yaml", "/**:\n  ros__parameters:\n    mode: warp\n")
    assert_one_line_exit_2(cli("run", "--params-file", bad_mode, "--road", "flat", "--bag", str(tmp_path / "b2")),
                           "mode", "warp")


@pytest.mark.parametrize("args, words", [
    (["simulate", "--model", "quarter_car", "--road", "flat", "--rate", "-5"], ["--rate", "-5"]),
    (["simulate", "--model", "quarter_car", "--road", "flat", "--duration", "soon"], ["--duration", "soon"]),
    (["run", "--model", "quarter_car", "--road", "flat", "--mode", "warp", "--bag", "x"], ["--mode", "warp"]),
    (["simulate", "--model", "quarter_car", "--road", "flat", "--set", "links.tyre.stiffness_n_m=-1"],
     ["links.tyre.stiffness_n_m"]),
    (["simulate", "--model", "quarter_car", "--road", "flat", "--set", "links.nothing.k=1"], ["links.nothing"]),
    (["simulate", "--model", "quarter_car", "--road", "flat", "--actuator-delay", "-1"], ["actuator_delay"]),
])
def test_bad_command_line_arguments(args, words):
    assert_one_line_exit_2(cli(*args), *words)


def test_zero_delay_with_an_algebraic_loop(tmp_path):
    """0 only without an algebraic loop: a body accelerometer feels the actuator's force at once."""
    path = write(tmp_path, "acc.yaml", "name: acc\ntype: pid\nloops:\n  b:\n    measure: body.z.acc\n"
                 "    gains: {p: 50.0, i: 0.0, d: 0.0}\n    actuators: suspension\n")
    assert_one_line_exit_2(cli("simulate", "--model", "quarter_car_2dof", "--road", "flat", "--actuator-delay", "0",
                               "--controller", str(path)), "actuator_delay", "algebraic loop")


def test_rate_too_low_for_the_fastest_mode_warns_with_the_frequency():
    proc = cli("simulate", "--model", "quarter_car", "--road", "flat", "--duration", "1", "--rate", "200")
    assert proc.returncode == 0, proc.stderr
    assert "warning" in proc.stderr and "118" in proc.stderr and "Hz" in proc.stderr


def test_alias_bomb_through_the_console_script(tmp_path):
    path = tmp_path / "bomb.yaml"
    path.write_text(alias_bomb())
    proc = cli("model", "info", str(path))
    assert_one_line_exit_2(proc, str(path), "alias")


def test_read_only_out_through_the_console_script(tmp_path, monkeypatch):
    with read_only_folder(tmp_path, monkeypatch) as (ro, real):
        if not real:
            pytest.skip("no read-only mount here (the in-process test covers it with a stand-in)")
        proc = cli("simulate", "-m", "quarter_car_2dof", "-r", "flat", "--duration", "0.1", "--out", str(ro / "x.npz"))
        assert_one_line_exit_2(proc, str(ro / "x.npz"), "read-only file system")


@pytest.mark.parametrize("command", ["simulate", "run"])
def test_a_semi_active_controller_on_a_model_without_a_semi_active_damper(tmp_path, command):
    bag = ["--bag", str(tmp_path / "b")] if command == "run" else []
    proc = cli(command, "--controller", "skyhook_semi_active", "--model", "quarter_car", "--road", "flat",
               "--duration", "0.1", *bag)
    assert_one_line_exit_2(proc, "skyhook_semi_active.yaml: semi_active: a semi-active controller needs a "
                                 "semi-active damper", "quarter_car (suspension)",
                           "--set actuators.suspension.semi_active=cdc")
    assert "semi_active: semi_active" not in proc.stderr and not (tmp_path / "b").exists()


def _names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_road_export_on_a_full_disk_keeps_the_old_csv_and_leaves_no_partial_one(capsys, small_disk):
    csv = small_disk / "road.csv"
    csv.write_text("t,wheel\n0,0\n")
    # 500,001 rows of about 20 bytes: 10 MB on a 4 MiB disk
    road = ["road", "export", "seed_sine_bump", "--model", "quarter_car", "--duration", "100", "--rate", "5000",
            "--out", csv, "--overwrite"]
    refused(capsys, road, csv, "No space left on device", code=2)
    assert csv.read_text() == "t,wheel\n0,0\n" and _names(small_disk) == ["road.csv"]
    (small_disk / "new.csv").unlink(missing_ok=True)
    refused(capsys, road[:-3] + ["--out", small_disk / "new.csv"], "No space left on device")
    assert _names(small_disk) == ["road.csv"]  # no partial new.csv either
