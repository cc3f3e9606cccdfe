"""colcon builds the repo as an ordinary ament_python package."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
EXECUTABLES = ("plant", "road", "controller", "recorder", "player", "ride-sim")


def test_colcon_install_tree_has_executables_and_ament_marker(colcon_install):
    prefix = colcon_install / "ride_sim"
    for exe in EXECUTABLES:
        path = prefix / "lib" / "ride_sim" / exe
        assert path.is_file() and os.access(path, os.X_OK), exe
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "ride_sim").is_file()
    assert (prefix / "share" / "ride_sim" / "package.xml").is_file()
    assert (prefix / "share" / "ride_sim" / "config" / "models" / "quarter_car.yaml").is_file()
    assert (prefix / "share" / "ride_sim" / "config" / "models" / "parts" / "human_wan_schimmels_1995.yaml").is_file()


def test_installed_package_finds_its_shipped_config(colcon_install):
    site = next((colcon_install / "ride_sim" / "lib").glob("python3*/site-packages"))
    code = "from ride_sim.core.config import config_root; print(config_root())"
    env = dict(os.environ, PYTHONPATH=str(site))
    out = subprocess.run([sys.executable, "-c", code], cwd="/", env=env, capture_output=True, text=True, check=True)
    assert Path(out.stdout.strip()) == colcon_install / "ride_sim" / "share" / "ride_sim" / "config"


def test_installed_package_reads_its_data_files(colcon_install):
    """The seed's tables and the disagreement templates are package data the installed code reads."""
    site = next((colcon_install / "ride_sim" / "lib").glob("python3*/site-packages"))
    for name in ("seed_tables.yaml", "seed_disagreements.yaml"):
        assert (site / "ride_sim" / "data" / name).is_file(), name
    code = ("from ride_sim.analysis import seed; "
            "print(seed.__file__); print(seed.disagreements({}, None, 'x')[0][:20])")
    env = dict(os.environ, PYTHONPATH=str(site))
    out = subprocess.run([sys.executable, "-c", code], cwd="/", env=env, capture_output=True, text=True, check=True)
    module_file, first = out.stdout.strip().splitlines()
    assert Path(module_file).is_relative_to(site) and first == "The seed calls its i"
