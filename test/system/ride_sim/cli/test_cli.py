"""The installed ``ride-sim`` executable: version and help, one-line errors with exit code 2, and
the commands that write files (the in-process tests: test/ride_sim/cli/test_cli.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ride_sim import __version__

ROOT = Path(__file__).resolve().parents[4]
pytestmark = pytest.mark.skipif(not (Path(sys.executable).parent / "ride-sim").exists(),
                                reason="no ride-sim console script beside this Python (pip install -e .)")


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
