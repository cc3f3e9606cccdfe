"""ride_controller.node as a process: what it says and how it exits when it has nothing to run."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ride_sim.ros.domains import isolated_ros_env

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("controller, words", [
    ("external", ["controller 'external': start your own controller node",
                  "docs/CONTROLLER_INTERFACE.md"]),
    ("passive", ["a passive run has no controller to run"]),
])
def test_a_controller_node_with_nothing_to_run_says_so_and_exits_0(controller, words):
    # `controller: external` is where a controller of your own goes (README, docs/USAGE.md): the
    # shipped node says what to do and steps aside, not "error:" and exit 2
    argv = [sys.executable, "-m", "ride_controller.node", "--ros-args", "-p",
            f"controller:={controller}"]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=120, env=isolated_ros_env())
    text = proc.stdout + proc.stderr
    assert proc.returncode == 0, text
    assert "error" not in text.lower(), text
    said = [line for line in text.splitlines() if words[0] in line]
    assert len(said) == 1 and all(w in said[0] for w in words), text
