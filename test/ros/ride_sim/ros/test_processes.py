"""ride_sim.ros.processes with a real node among the children: a parent interrupted by SIGINT,
SIGTERM or SIGKILL leaves no process behind, and the recorder still finalises its bag.

The process-group tests whose children are small Python programs are in
test/ride_sim/ros/test_processes.py.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from process_checks import alive, wait_gone

from ride_sim.ros.domains import isolated_ros_env

ROOT = Path(__file__).resolve().parents[4]


PARENT = textwrap.dedent("""
    import faulthandler, json, os, signal, sys, time
    faulthandler.register(signal.SIGUSR1)  # a parent that does not end says where it is (see the test)
    sys.path.insert(0, {root!r})
    from ride_sim.ros.processes import ProcessGroup
    with ProcessGroup(sigint_timeout_s=5.0, sigterm_timeout_s=3.0) as group:
        rec = group.start_module("recorder", "ride_sim.ros.recorder",
                                 {{"bag": {bag!r}, "topics": ["/x|std_msgs/msg/Float64"]}})
        stubborn = group.start("stubborn", [sys.executable, "-c", '''
    import signal, subprocess, sys, time
    from ride_sim.ros.processes import die_with_parent
    die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    pids = []
    if {grandchild}:
        pids.append(subprocess.Popen([sys.executable, "-c", "import signal, time; "
            "signal.signal(signal.SIGINT, signal.SIG_IGN); signal.signal(signal.SIGTERM, signal.SIG_IGN); "
            "time.sleep(60)"]).pid)
    print("ready", *pids, flush=True)
    time.sleep(60)
    '''])
        while "ready" not in stubborn.stdout_tail() or not os.path.isdir({bag!r}):
            time.sleep(0.02)
        pids = [rec.pid, stubborn.pid] + [int(p) for p in stubborn.stdout_tail().split()[1:]]
        print(json.dumps(pids), flush=True)
        time.sleep(60)
""")


def _proc_state(pid: int) -> str:
    """``STATE wchan`` of a process (``gone`` once it has left), for a failure message."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        wchan = Path(f"/proc/{pid}/wchan").read_text().strip()
    except OSError:
        return "gone"
    return f"{state} {wchan}"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=lambda s: s.name)
def test_interrupted_parent_leaves_no_process_behind(tmp_path, sig):
    """The parent gets SIGINT (Ctrl-C), SIGTERM or even SIGKILL: every child goes too.

    SIGINT unwinds the ``with`` block, SIGTERM runs the parent's handler, and SIGKILL leaves it
    to the kernel: children that called die_with_parent (every ride_sim node does) get SIGTERM,
    so the recorder still finalises its bag.
    """
    bag = tmp_path / "bag"
    code = PARENT.format(root=str(ROOT), bag=str(bag), grandchild=sig != signal.SIGKILL)
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, start_new_session=True, env=isolated_ros_env())
    try:
        line = parent.stdout.readline()
        assert line, parent.stderr.read()
        pids = json.loads(line)
        assert len(pids) == (2 if sig == signal.SIGKILL else 3)
        assert all(alive(p) for p in pids)
        os.kill(parent.pid, sig)
        try:
            parent.wait(timeout=60)
        except subprocess.TimeoutExpired:  # where is it stuck? (bench/DESIGN_NOTES.md, "Timings
            # and incidents behind the tests' margins")
            os.kill(parent.pid, signal.SIGUSR1)
            time.sleep(1.0)
            parent.kill()
            _, err = parent.communicate(timeout=30)
            states = {p: _proc_state(p) for p in pids}
            pytest.fail(f"the parent did not end within 60 s of {sig.name}; its children: {states}; "
                        f"its stacks:\n{err}")
        assert wait_gone(pids, 30.0) == []
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
    # The recorder was stopped with a signal it handles: its bag is finalised.
    assert (bag / "metadata.yaml").is_file()
