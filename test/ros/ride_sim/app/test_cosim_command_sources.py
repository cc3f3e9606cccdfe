"""Command sources in real runs: a controller killed (kill -9) and started again is taken at once,
and a controller that does not copy the measurement's header is told so at once."""

from __future__ import annotations

import re
import signal
import sys
import time

import pytest

from ride_sim.analysis.rundata import load_run
from ride_sim.app import cosim
from ride_sim.core.runconfig import RunConfig
from timing import LOCKSTEP_WATCHDOG_S

pytestmark = pytest.mark.ros

FIX = "copy the measurement's header (stamp and frame_id) into the command"
GID = re.compile(r"publisher gid ([0-9a-f]{32})")
LOG_TIME = re.compile(r"^\[\w+\] \[(\d+\.\d+)\]")  # rclpy's console line: [LEVEL] [wall time, s]


def log_lines(path, text):
    """(wall time s, line) of each rclpy console line of ``path`` that contains ``text``."""
    found = []
    for line in path.read_text().splitlines():
        m = LOG_TIME.match(line)
        if m and text in line:
            found.append((float(m.group(1)), line))
    return found


def progress_of(group) -> float:
    lines = [
        ln for ln in group["plant"].stderr_tail(50).splitlines() if ln.startswith('{"progress"')
    ]
    return float(lines[-1].split(":")[1].rstrip("}")) if lines else 0.0


def test_a_controller_killed_and_restarted_is_taken_within_a_second_of_its_first_command(
    tmp_path
):
    # The killed process stays in the ROS graph, and matched, for its participant's lease (20 s):
    # the plant must not wait for that. The plant waits for the step's answer (a minute's
    # watchdog: no step runs fail-safe while the new process starts on a loaded machine).
    # ride_sim's shipped profiles: the controller's keeps Fast DDS's 1 s dead-reader check, so
    # the restarted process, which reuses the dead one's port, is sent measurements at once
    # (with a 15 s check it heard nothing for about 30 s, past the lease, and the graph's
    # drop-out could not be told from the plant's own rule: bench/DESIGN_NOTES.md, "A restarted
    # controller: why silence, not the graph")
    config = RunConfig(
        model="quarter_car",
        road="seed_sine_bump",
        controller="pid_seed",
        duration_s=8.0,
        rate_hz=500.0,
        watchdog_timeout_s=LOCKSTEP_WATCHDOG_S,
    )
    logs = tmp_path / "logs"
    restarted = []

    def kill_and_restart(group):
        end = time.monotonic() + 300
        while progress_of(group) < 0.25 and time.monotonic() < end:
            time.sleep(0.02)
        old = group["controller"]
        old.send_signal(signal.SIGKILL)
        while old.returncode is None and time.monotonic() < end:
            time.sleep(0.01)
        # the same node (/controller), from the same parameter file, as the run started it
        restarted.append(
            group.start(
                "controller2",
                [
                    sys.executable,
                    "-m",
                    "ride_controller.node",
                    "--ros-args",
                    "--params-file",
                    str(logs / "params.yaml"),
                ],
            )
        )

    def hook(group):
        import threading

        threading.Thread(target=kill_and_restart, args=(group,), daemon=True).start()

    outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=logs, on_started=hook)
    assert restarted, "the controller was never restarted"
    p = outcome.plant
    assert p["steps"] == config.n_steps
    assert p["failsafe_steps"] == 0, outcome.problems
    assert p["command_source"] == "/controller"
    run = load_run(outcome.bag)
    records = [d for d in run.diagnostics if d["name"] == "ride_sim/plant"]
    sources = [d["values"]["detail"] for d in records if d["message"] == "command_source"]
    lost = [d["values"]["detail"] for d in records if d["message"] == "command_source_lost"]
    assert len(sources) == 2 and len(lost) == 1, [d["message"] for d in records]
    old_gid, new_gid = (GID.search(s).group(1) for s in sources)
    assert old_gid != new_gid and all("/controller" in s for s in sources)
    assert old_gid in lost[0] and "has sent no command for" in lost[0]  # not "left the graph"
    silent = float(re.search(r"has sent no command for (\d+\.\d+) s", lost[0]).group(1))
    assert silent < 20.0, lost[0]  # taken while the dead one was still in the graph (its lease)
    # the plant's own figure: from the new publisher's first command to its taking over
    waited = float(re.search(r"; (\d+\.\d+) s after its first command", sources[1]).group(1))
    assert waited < 1.0, sources[1]
    # and across the processes' clocks: the new controller logs its lock onto the plant's
    # measurements just before its first answer; the plant logs the record when it steps on it.
    # That span also holds the answer's delivery and two processes' scheduling (1.2 s once, with
    # a second run beside it on two cores), so it is bounded far below the lease's 20 s, which
    # the old rule waited for, not at the plant's own 1 s above
    first = log_lines(logs / "controller2.stderr.log", "measurements taken from")
    taken = [
        t
        for t, line in log_lines(logs / "plant.stderr.log", "command_source at step")
        if new_gid in line
    ]
    assert first and taken
    assert 0.0 <= taken[0] - first[0][0] < 5.0, (first, taken)
    # a second publisher of the same node, if the restart was quick enough to be refused first,
    # is told apart from the source by GID
    for d in records:
        if d["message"] == "second_command_publisher":
            detail = d["values"]["detail"]
            assert f"a second publisher of /controller (publisher gid {new_gid})" in detail
            assert f"taken from its publisher gid {old_gid}" in detail


OUTSIDER = r"""
import sys, time, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from sensor_msgs.msg import JointState
rclpy.init()
node = Node("outsider")
pub = node.create_publisher(JointState, "/ride_sim/actuator/commands",
                            QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
sent = []
def on_sensors(msg):
    command = JointState(name=["suspension"], effort=[0.0])
    command.header.stamp = msg.header.stamp  # the stamp, but not the frame_id (the older table)
    pub.publish(command)
    if not sent:
        print(f"first {time.time():.6f}", flush=True)
    sent.append(1)
node.create_subscription(JointState, "/ride_sim/sensors", on_sensors,
                         QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
end = time.monotonic() + 120
while rclpy.ok() and time.monotonic() < end and (not sent or node.count_publishers("/ride_sim/sensors") > 0):
    rclpy.spin_once(node, timeout_sec=0.1)
"""


def test_a_controller_that_does_not_copy_the_frame_id_is_told_at_once_and_not_once_a_message(
    tmp_path,
):
    # the plant waits its start-up timeout for a valid first command; the refusals must be
    # logged from the first one on, naming the fix, not after that timeout
    config = RunConfig(
        model="quarter_car",
        road="seed_sine_bump",
        controller="external",
        duration_s=0.5,
        sensors=["body.z.vel"],
        watchdog_timeout_s=1.0,
    )
    logs = tmp_path / "logs"
    outcome = cosim.run(
        config,
        tmp_path / "bag",
        progress=False,
        log_dir=logs,
        startup_timeout_s=12.0,
        on_started=lambda g: g.start("outsider", [sys.executable, "-c", OUTSIDER]),
    )
    p = outcome.plant
    assert p["commands_used"] == 0 and p["commands_rejected_by_reason"].get("token", 0) > 10
    first = [
        float(line.split()[1])
        for line in (logs / "outsider.stdout.log").read_text().splitlines()
        if line.startswith("first ")
    ]
    refused = log_lines(logs / "plant.stderr.log", "refused (token)")
    assert first and refused, (logs / "plant.stderr.log").read_text()[-3000:]
    assert 0.0 <= refused[0][0] - first[0] < 1.0, (first, refused[0])
    assert (
        FIX in refused[0][1]
        and "/outsider" in refused[0][1]
        and "header.frame_id is empty" in refused[0][1]
    )
    # rate-limited: one line at once, then at most one per 5 s, for hundreds of refused commands
    span = refused[-1][0] - refused[0][0]
    assert len(refused) <= 2 + span / 5.0, [line for _, line in refused]
    assert p["commands_rejected_by_reason"]["token"] > 2 * len(refused)
