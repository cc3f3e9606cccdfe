"""The system tier: what needs the machine itself (test/README.md). Tests here get the ``system``
marker (test/conftest.py); each fixture below skips, saying why, where the machine cannot give
what it makes: a colcon build (colcon installed beside this Python), a small tmpfs (root).
Network namespaces: the ``two_hosts`` fixture of ride_sim/app/test_cosim.py (root, iproute2)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def colcon_install(tmp_path_factory):
    """A colcon build of a copy of the package, as a ROS 2 workspace would hold it."""
    colcon = Path(sys.executable).parent / "colcon"
    if not colcon.exists():
        pytest.skip(f"no colcon beside {sys.executable} (make setup installs it: requirements-dev.txt)")
    ws = tmp_path_factory.mktemp("ws")
    src = ws / "src" / "ride_sim"
    ignore = shutil.ignore_patterns(".venv", ".git", "out", "build", "install", "log", "__pycache__",
                                    "*.egg-info", ".pytest_cache", ".hypothesis")
    shutil.copytree(ROOT, src, ignore=ignore)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    proc = subprocess.run([str(colcon), "build", "--base-paths", "src"], cwd=ws, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return ws / "install"


@pytest.fixture
def small_disk(tmp_path):
    """A 4 MiB tmpfs (root only): a disk that really fills up. Where mounting is not allowed the
    test skips; the full-disk path is also covered by injected ENOSPC tests in test/ride_sim/bagio/test_repair.py."""
    mount = tmp_path / "disk"
    mount.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root (the injected ENOSPC tests in test/ride_sim/bagio/test_repair.py cover the same path)")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m,mode=0755", "tmpfs", str(mount)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield mount
    finally:
        if subprocess.run(["umount", str(mount)]).returncode != 0:
            subprocess.run(["umount", "-l", str(mount)])
