"""The command line: help and version everywhere, one-line errors with exit code 2."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ride_sim import __version__
from ride_sim.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[3]


def subcommand_paths(parser=None, prefix=()):
    parser = parser or build_parser()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield prefix + (name,)
                yield from subcommand_paths(sub, prefix + (name,))


def test_every_subcommand_has_help(capsys):
    paths = list(subcommand_paths())
    assert ("simulate",) in paths and ("model", "info") in paths
    for path in paths:
        with pytest.raises(SystemExit) as exit_info:
            main([*path, "--help"])
        assert exit_info.value.code == 0, path
        out = capsys.readouterr().out
        assert "usage: ride-sim" in out, path


def test_version_and_help_from_the_console_script():
    exe = Path(sys.executable).parent / "ride-sim"
    out = subprocess.run([str(exe), "--version"], capture_output=True, text=True, check=True).stdout
    assert out.strip() == f"ride-sim {__version__}"
    out = subprocess.run([str(exe), "--help"], capture_output=True, text=True, check=True).stdout
    assert "simulate" in out and "model" in out


def run_cli(*args):
    exe = Path(sys.executable).parent / "ride-sim"
    return subprocess.run([str(exe), *args], capture_output=True, text=True, cwd=ROOT)


@pytest.mark.parametrize("text, words", [
    ("bodies:\n  wheel: {mass_kg: -3}\n", "bodies.wheel.mass_kg"),
    ("bodies:\n  wheel: {mass_kg: 3, colour: red}\n", "bodies.wheel.colour"),
    ("bodies: [1, 2\n", "line"),
])
def test_bad_model_file_is_one_line_exit_2(tmp_path, text, words):
    path = tmp_path / "bad_model.yaml"
    path.write_text(text)
    proc = run_cli("model", "info", str(path))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr
    assert str(path) in lines[0] and words in lines[0]


def test_bad_arguments_are_one_line_exit_2():
    for args in (["simulate", "--model", "quarter_car", "--road", "seed_sine_bump", "--duration", "-1"],
                 ["simulate", "--model", "no_such_model", "--road", "seed_sine_bump"],
                 ["simulate", "--model", "quarter_car", "--road", "iso8608_Z"],
                 ["no-such-command"]):
        proc = run_cli(*args)
        assert proc.returncode == 2, args
        assert len(proc.stderr.strip().splitlines()) == 1, (args, proc.stderr)
        assert "Traceback" not in proc.stderr


def test_simulate_writes_npz_and_prints_peaks(tmp_path):
    out = tmp_path / "bump.npz"
    proc = run_cli("simulate", "--model", "quarter_car", "--road", "seed_sine_bump", "--duration", "2",
                   "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "head" in proc.stdout and "peak |a|" in proc.stdout
    # and each segment's ISO 2631-1 a_w and comfort class, those of ride_sim.analysis for the run saved
    from ride_sim.analysis.metrics import segment_report

    data = np.load(out)
    report = segment_report({"head": data["head.z.acc"], "seat": data["seat.z.acc"]}, 1000.0)
    for name in ("head", "seat"):
        row = next(line for line in proc.stdout.splitlines() if line.split()[:3] == [name, "Wk", "a_w"])
        assert f"{report[name]['weighted_rms_m_s2']:.4g} m/s^2" in row and row.endswith(report[name]["comfort"])
    data = np.load(out)
    assert "t" in data and "head.z.acc" in data and "road.wheel.z" in data


def test_model_info_prints_modes_and_rigid_seat_peaks(tmp_path):
    png = tmp_path / "info.png"
    proc = run_cli("model", "info", "half_car", "--plot", str(png))
    assert proc.returncode == 0, proc.stderr
    assert "9 DOF" in proc.stdout and "transmissibility peak" in proc.stdout and "apparent mass peak" in proc.stdout
    assert png.stat().st_size > 10_000


# -- an answer at once: nothing heavy is imported before a command runs ------------------------

HEAVY = ("scipy", "matplotlib", "rclpy", "rosbags", "dask", "pandas")


def test_importing_the_command_line_loads_nothing_heavy():
    # a fresh interpreter: this one has imported everything already. The parser is built too (what
    # --help needs), and `model list` runs: neither may load the heavy packages.
    code = ("import io, sys, contextlib; import ride_sim.cli as cli; cli.build_parser(); "
            "contextlib.redirect_stdout(io.StringIO()).__enter__(); cli.main(['model', 'list']); "
            f"sys.stderr.write(','.join(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == "", f"loaded by `import ride_sim.cli` / model list: {proc.stderr}"


def test_the_check_above_would_see_a_heavy_import():
    code = f"import sys, ride_sim.cli, scipy.signal; print(sorted(set({HEAVY!r}) & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120).stdout
    assert "scipy" in out


# -- the shipped names: listed, in every help, and suggested for a misspelt one ----------------

def _help(capsys, *path):
    with pytest.raises(SystemExit) as exit_info:
        main([*path, "--help"])
    assert exit_info.value.code == 0
    return " ".join(capsys.readouterr().out.split())


@pytest.mark.parametrize("path", [("run",), ("simulate",), ("tune", "optimise"), ("tune", "passive"),
                                  ("road", "export"), ("sweep", "envelope")])
def test_every_name_option_lists_every_shipped_name(capsys, path):
    from ride_sim.core.config import shipped_names

    text = _help(capsys, *path)
    for kind in ("models", "controllers", "roads"):
        names = shipped_names(kind)
        if kind == "roads" and path == ("sweep", "envelope"):
            names = [n for n in names if n.startswith("iso8608_")]  # what it takes
        if kind == "controllers" and path in (("road", "export"),):
            continue
        assert names and all(n in text for n in names), (path, kind)


def test_controller_list_and_road_list_name_every_shipped_one(capsys):
    from ride_sim.core.config import shipped_names

    for kind, argv in (("controllers", ["controller", "list"]), ("roads", ["road", "list"])):
        assert main(argv) == 0
        lines = capsys.readouterr().out.splitlines()
        assert [line.split()[0] for line in lines] == shipped_names(kind)
        assert all(len(line.split()) > 1 for line in lines)  # a description on each
    main(["controller", "list"])
    out = capsys.readouterr().out
    assert "skyhook_semi_active" in out and "needs a semi-active damper" in out.split("skyhook_semi_active", 1)[1]


@pytest.mark.parametrize("argv, words", [
    (["simulate", "-m", "quater_car", "-r", "flat"], ["unknown model 'quater_car'", "did you mean 'quarter_car'?",
                                                      "half_car"]),
    (["simulate", "-m", "quarter_car", "-r", "flatt"], ["unknown road 'flatt'", "did you mean 'flat'?", "pothole"]),
    (["simulate", "-m", "quarter_car", "-r", "flat", "-c", "skyhok"], ["did you mean 'skyhook'?", "lqr_clipped"]),
])
def test_a_misspelt_name_gets_the_nearest_one(capsys, argv, words):
    assert main([*argv, "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    for word in words:
        assert word in err


@pytest.mark.parametrize("argv, line", [
    (["run", "--rate", "1k"], "ride-sim: error: run: --rate: expected a positive number in Hz, e.g. 1000 or 2.5e3; "
                              "got '1k'"),
    (["simulate", "--duration", "abc"], "ride-sim: error: simulate: --duration: expected a positive number in s, "
                                        "e.g. 5 or 0.5; got 'abc'"),
    (["simulate", "--seed", "x1"], "ride-sim: error: simulate: --seed: expected a whole number, e.g. 3; got 'x1'"),
    (["tune", "optimise", "--realisations", "four"], "--realisations: expected a whole number, e.g. 3; got 'four'"),
    (["sweep", "envelope", "--speed", "fast"], "--speed: expected a positive number in m/s"),
    (["road", "export", "flat", "--rate", "1k"], "--rate: expected a number in Hz, e.g. 1000 or 2.5e3; got '1k'"),
])
def test_a_malformed_number_says_the_form_expected(capsys, argv, line):
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "-m", "quarter_car"] if argv[0] in ("run", "simulate", "tune") else argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and line in err, err
