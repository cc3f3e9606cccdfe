"""The ROS 2 command-line tools (ros2cli, launch, launch_ros) for tests that use them as a user
would.

No PyPI wheel carries ``ros2`` or ``ros2 launch``, so these tests take them from a harness built
outside the repository: a ``setup.bash`` that, once sourced, puts ``ros2`` on the PATH with the
ros2cli verbs (run, topic, param, node) and ``ros2 launch`` (launch, launch_ros and the
interface packages they import). ``RIDE_SIM_ROS2_SETUP`` names that file; a ROS 2 distro's own
(``/opt/ros/<distro>/setup.bash``) serves as well. Without one the tests skip, naming the
variable (CI has no harness).
"""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path
from typing import Mapping

import pytest

from ride_sim.ros.domains import PARENT_PID_ENV, isolated_ros_env

SETUP_ENV = "RIDE_SIM_ROS2_SETUP"
DEFAULT_SETUP = "/work/harness/setup.bash"
#: ``ros2`` as a ProcessGroup starts it: ProcessGroup tells its child who its parent is
#: (RIDE_SIM_PARENT_PID, for ride_sim.ros.processes.die_with_parent), and a node started by
#: ``ros2 run`` or ``ros2 launch`` would inherit it, find another parent (the tool) and stop
#: itself; a user's shell sets no such variable
ROS2 = ("env", "-u", PARENT_PID_ENV, "ros2")


def setup_script() -> Path:
    """The harness's setup.bash (``RIDE_SIM_ROS2_SETUP``, else the default); skips without one."""
    path = Path(os.environ.get(SETUP_ENV) or DEFAULT_SETUP)
    if not path.is_file():
        pytest.skip(f"no ROS 2 command-line harness: {SETUP_ENV} names no setup.bash ({path} is "
                    f"not a file); set {SETUP_ENV} to a setup.bash that puts ros2 (ros2cli, "
                    "launch, launch_ros) on the PATH")
    return path


def ros2_env(install: Path, domain_id: int, home: Path,
             base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of a shell that sourced the harness, then the colcon install tree.

    Args:
        install: the colcon install folder (its ``setup.bash`` is sourced after the harness's).
        domain_id: the ROS domain (localhost discovery, as ``isolated_ros_env`` sets it).
        home: gets ROS's logs (ROS_HOME) and the temporary files of ``ros2 launch`` (TMPDIR),
            which would otherwise go to the home folder and /tmp.
        base: the environment to start from (default: this process's).

    Returns:
        The environment, with the isolation of ``isolated_ros_env`` kept.
    """
    setup = setup_script()
    env = isolated_ros_env(base, domain_id=domain_id)
    home.mkdir(parents=True, exist_ok=True)
    env.update(ROS_HOME=str(home), ROS_LOG_DIR=str(home / "log"), TMPDIR=str(home))
    script = 'source "$1" >/dev/null && source "$2" >/dev/null && env -0'
    done = subprocess.run(["bash", "-c", script, "bash", str(setup), str(install / "setup.bash")],
                          env=env, capture_output=True, timeout=60)
    assert done.returncode == 0, done.stderr.decode(errors="replace")
    pairs = (item.split("=", 1) for item in done.stdout.decode().split("\0") if "=" in item)
    sourced = dict(pairs)
    # the sourced scripts change paths, never the isolation
    for name in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION"):
        sourced[name] = env[name]
    sourced.pop(PARENT_PID_ENV, None)
    return sourced


def ros2(env: Mapping[str, str], *args: str, timeout_s: float = 120.0,
         cwd: str | os.PathLike | None = None) -> subprocess.CompletedProcess:
    """``ros2 ARGS...`` run to its end (stdout and stderr as text); its process group is killed
    if it outlives ``timeout_s`` (an AssertionError then)."""
    proc = subprocess.Popen([*ROS2, *args], env=dict(env), cwd=cwd, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        raise AssertionError(f"ros2 {' '.join(args)} still running after {timeout_s:g} s:\n"
                             f"{out}\n{err}") from None
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
