"""The command line: help and version everywhere, one-line errors with exit code 2 (in-process;
through the installed ``ride-sim`` executable: test/system/ride_sim/cli/test_cli.py)."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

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
