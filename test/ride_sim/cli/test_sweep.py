"""ride-sim sweep's command line: the study libraries are imported by their commands only."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
STUDIES = ("optuna", "SALib", "xarray")


def _loaded(argv: list[str]) -> tuple[int, str]:
    """Run ``ride-sim`` with ``argv`` in a fresh interpreter; the study libraries it imported."""
    code = (
        "import io, sys, contextlib; import ride_sim.cli as cli; cli.build_parser(); "
        "contextlib.redirect_stdout(io.StringIO()).__enter__(); "
        f"rc = cli.main({argv!r}); "
        "top = {m.split('.')[0] for m in sys.modules}; "
        f"sys.stderr.write('|' + ','.join(sorted(top & set({STUDIES!r}))))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300
    )
    return proc.returncode, proc.stderr.rpartition("|")[2]


def test_check_and_run_import_no_study_library(tmp_path):
    spec = tmp_path / "s.yaml"
    spec.write_text(
        "name: s\nbase: {model: quarter_car_2dof, road: iso8608_C, duration_s: 0.5, rate_hz: 500, "
        "settle_s: 0.1}\nconditions: {road: [C]}\naxes:\n  links.suspension.damping_n_s_m: [500]\n"
        "optimise: {trials: 3}\n"
    )
    assert _loaded(["sweep", "check", str(spec)]) == (0, "")
    assert _loaded(
        ["sweep", "run", str(spec), "--out", str(tmp_path / "r.parquet"), "--serial", "-q"]
    ) == (0, "")
    # and the check above sees an import: optimise loads optuna
    rc, loaded = _loaded(
        ["sweep", "optimise", str(spec), "--out", str(tmp_path / "o.parquet"), "--serial", "-q"]
    )
    assert rc == 0 and "optuna" in loaded
