"""The ROS processes the recorder and player tests start, and the helpers they share.

This file is the publishers the tests start::

    python test/ros_stand_ins.py publish -n N [--rate HZ] [--commands] [--config] [--wait-recorded]
    python test/ros_stand_ins.py plant -n N [--rate HZ] [--joints K]      # a stand-in plant
    python test/ros_stand_ins.py controller -n N                          # publishes, then idles
    python test/ros_stand_ins.py late -n N [--hang]   # a road that fell behind: N after the plant left
    python test/ros_stand_ins.py forge-sensors [--token run|foreign] [--every K] [--rename SIGNAL --at K]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))

from ride_sim.ros.processes import ProcessGroup  # noqa: E402

JS = "sensor_msgs/msg/JointState"
NAMES = [f"j{k}" for k in range(7)]
STREAM = "/ride_sim/sensors"  # a JointState stream of the topic table (the plant stand-in publishes it)
DIAGNOSTICS = "/ride_sim/diagnostics"
RUN_CONFIG = "/ride_sim/run_config"
COMMANDS = "/ride_sim/actuator/commands"


def expected_position(i: int) -> list[float]:
    return [i + 0.125 * k for k in range(len(NAMES))]


# --------------------------------------------------------------------------------------------
# The publisher processes
# --------------------------------------------------------------------------------------------

def _start_node(name: str, ros):
    from ride_sim.ros import runtime

    context, stop, _ = runtime.init([sys.argv[0], *ros])
    node = runtime.rclpy.create_node(name, context=context)
    executor = runtime.make_executor("single", context)
    executor.add_node(node)
    return runtime, context, stop, node, executor


def _recorder_watch(node):
    from diagnostic_msgs.msg import DiagnosticStatus

    from ride_sim.ros.qos import LATCHED_QOS
    from ride_sim.ros.runtime import counts_from_status

    recorded: dict[str, int] = {}
    node.create_subscription(DiagnosticStatus, "/recorder/status", lambda m: recorded.update(counts_from_status(m)),
                             LATCHED_QOS)
    return recorded


def publisher_main(argv) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("-n", type=int, required=True)
    parser.add_argument("--rate", type=float, default=0.0, help="messages/s (0: as fast as possible)")
    parser.add_argument("--commands", action="store_true", help="also publish /commands (no header)")
    parser.add_argument("--config", action="store_true", help="publish a latched /run_config first")
    parser.add_argument("--wait-recorded", action="store_true", help="exit once the recorder has all")
    args, ros = parser.parse_known_args(argv)

    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String

    from ride_sim.ros.qos import LATCHED_QOS, STREAM_QOS

    runtime, context, stop, node, executor = _start_node("test_publisher", ros)
    if args.config:
        config = node.create_publisher(String, "/run_config", LATCHED_QOS)
        config.publish(String(data="model: quarter_car\nduration_s: 2.0\n"))
    pub = node.create_publisher(JointState, "/joint_states", STREAM_QOS)
    cmd = node.create_publisher(Float64MultiArray, "/commands", STREAM_QOS) if args.commands else None
    recorded = _recorder_watch(node)
    # Every topic must be matched before the first message: discovery is per topic, and a
    # volatile message published before its subscriber matched is gone for that subscriber.
    publishers = [p for p in (pub, cmd) if p is not None]
    if not runtime.spin_until(executor, stop, lambda: all(p.get_subscription_count() > 0 for p in publishers),
                              deadline_s=30):
        print("publisher: no subscriber", file=sys.stderr)
        return 3
    print("publishing", flush=True)
    start = time.perf_counter()
    for i in range(args.n):
        msg = JointState()
        msg.header.stamp.sec = 100 + i // 1000  # sim time 100 s on: unlike the wall clock
        msg.header.stamp.nanosec = (i % 1000) * 1_000_000
        msg.header.frame_id = "base_link"
        msg.name = NAMES
        msg.position = expected_position(i)
        msg.velocity = [0.5 * k - i for k in range(len(NAMES))]
        msg.effort = [] if i % 3 == 0 else [float(i * k) for k in range(len(NAMES))]
        runtime.publish(pub, msg)
        if cmd is not None:
            runtime.publish(cmd, Float64MultiArray(data=[float(i), -float(i)]))
        if args.rate:
            executor.spin_once(timeout_sec=0)
            delay = start + (i + 1) / args.rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        if stop.requested:
            break
    if args.wait_recorded:
        # the latched configuration too: a late-joining recorder gets it only after a heartbeat
        want = {"/joint_states": args.n, **({"/commands": args.n} if cmd else {}),
                **({"/run_config": 1} if args.config else {})}
        done = runtime.spin_until(executor, stop, lambda: all(recorded.get(t, 0) >= n for t, n in want.items()),
                                  deadline_s=60, timeout_sec=0.02)
        if not done:
            print(f"publisher: the recorder reports {recorded}, wanted {want}", file=sys.stderr)
            return 4
    print(f"published {args.n} in {time.perf_counter() - start:.3f} s", flush=True)
    runtime.shutdown(context, node)
    return 0


def plant_main(argv) -> int:
    """What the recorder sees of a plant: run configuration, a stream, the summary at the end;
    then it waits (as the plant does) until the recorder holds everything, and exits."""
    parser = argparse.ArgumentParser()
    parser.add_argument("-n", type=int, required=True)
    parser.add_argument("--rate", type=float, default=0.0, help="steps/s (0: as fast as possible)")
    parser.add_argument("--joints", type=int, default=len(NAMES), help="joints per message (bigger messages)")
    parser.add_argument("--wait-s", type=float, default=60.0, help="how long to wait for the recorder at the end")
    args, ros = parser.parse_known_args(argv)

    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from ride_sim.ros.qos import LATCHED_QOS, STREAM_QOS

    runtime, context, stop, node, executor = _start_node("plant", ros)
    config = node.create_publisher(String, RUN_CONFIG, LATCHED_QOS)
    state = node.create_publisher(JointState, STREAM, STREAM_QOS)
    diag = node.create_publisher(DiagnosticArray, DIAGNOSTICS, STREAM_QOS)
    recorded = _recorder_watch(node)
    config.publish(String(data="model: stand_in\n"))
    print("up", flush=True)
    if not runtime.spin_until(executor, stop, lambda: state.get_subscription_count() > 0 and
                              diag.get_subscription_count() > 0, deadline_s=60):
        print("plant: no recorder", file=sys.stderr)
        return 3
    names = [f"j{k}" for k in range(args.joints)]
    print("publishing", flush=True)
    start = time.perf_counter()
    sent = 0
    for i in range(args.n):
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
        msg.name = names
        msg.position = [i + 0.125 * k for k in range(args.joints)]
        runtime.publish(state, msg)
        sent += 1
        if args.rate:
            executor.spin_once(timeout_sec=0)
            delay = start + (i + 1) / args.rate - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        if stop.requested:
            break
    counts = {STREAM: sent, RUN_CONFIG: 1, DIAGNOSTICS: 1}
    summary = DiagnosticArray()
    summary.header.stamp.sec, summary.header.stamp.nanosec = divmod(sent * 1_000_000, 1_000_000_000)
    summary.status.append(DiagnosticStatus(name="ride_sim/plant/summary", message="finished", values=[
        KeyValue(key="steps", value=str(sent)), KeyValue(key="counts", value=json.dumps(counts)),
        KeyValue(key="node", value=node.get_fully_qualified_name())]))
    runtime.publish(diag, summary)
    print(f"published {sent}, summary out", flush=True)
    done = runtime.spin_until(executor, stop, lambda: all(recorded.get(t, 0) >= n for t, n in counts.items()),
                              deadline_s=args.wait_s, timeout_sec=0.02)
    print(json.dumps({"node": "plant", "counts": counts, "all_delivered": done}), flush=True)
    runtime.shutdown(context, node)
    return 0


def controller_main(argv) -> int:
    """Publishes ``-n`` commands once the recorder is there, then idles until stopped (a
    controller that does not exit at the end of the run)."""
    parser = argparse.ArgumentParser()
    parser.add_argument("-n", type=int, required=True)
    args, ros = parser.parse_known_args(argv)

    from sensor_msgs.msg import JointState

    from ride_sim.ros.qos import STREAM_QOS

    runtime, context, stop, node, executor = _start_node("controller", ros)
    pub = node.create_publisher(JointState, COMMANDS, STREAM_QOS)
    if not runtime.spin_until(executor, stop, lambda: pub.get_subscription_count() > 0, deadline_s=60):
        return 3
    for i in range(args.n):
        msg = JointState(name=["suspension"], effort=[float(i)])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
        runtime.publish(pub, msg)
    print("commands out", flush=True)
    runtime.spin_until(executor, stop)  # until SIGINT/SIGTERM
    runtime.shutdown(context, node)
    return 0


def late_main(argv) -> int:
    """A node that owes the recorder a summary and delivers late, as a road that fell behind: it
    publishes on the diagnostics topic from its start, waits until the plant (the publisher of
    the stream topic, STREAM) has come and gone, then longer than the recorder's end_idle_s, then
    publishes ``-n`` messages on /joint_states and its summary, and exits once the recorder lists
    it. ``--hang``: it never publishes (a node stuck for good)."""
    parser = argparse.ArgumentParser()
    parser.add_argument("-n", type=int, required=True)
    parser.add_argument("--hang", action="store_true")
    args, ros = parser.parse_known_args(argv)

    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState

    from ride_sim.ros.qos import STREAM_QOS

    runtime, context, stop, node, executor = _start_node("late", ros)
    pub = node.create_publisher(JointState, "/joint_states", STREAM_QOS)
    diag = node.create_publisher(DiagnosticArray, DIAGNOSTICS, STREAM_QOS)
    watch = runtime.RecorderWatch(node)
    # "up" once the recorder has matched the diagnostics publisher: from then on the recorder
    # knows this node owes it a summary (a test starts the plant after this line)
    if not runtime.spin_until(executor, stop, lambda: diag.get_subscription_count() > 0, deadline_s=120):
        print("late: no recorder", file=sys.stderr)
        return 3
    print("up", flush=True)
    seen = []
    # the plant has come and gone: seen in the graph and gone, or its stream already in the
    # recorder (a plant that lives a fraction of a second may come and go between two looks)
    runtime.spin_until(executor, stop, lambda: seen.append(node.count_publishers(STREAM)) or (
        (max(seen) > 0 or watch.counts.get(STREAM, 0) > 0) and seen[-1] == 0), deadline_s=120, timeout_sec=0.02)
    if args.hang:
        runtime.spin_until(executor, stop)
        return 0
    runtime.spin_until(executor, stop, deadline_s=2.0)  # past the recorder's end_idle_s (1 s)
    for i in range(args.n):
        msg = JointState(name=NAMES, position=expected_position(i))
        msg.header.stamp.sec = 1
        runtime.publish(pub, msg)
    counts = {"/joint_states": args.n, DIAGNOSTICS: 1}
    runtime.publish(diag, runtime.node_summary(node, "test/late/summary", 0, counts))
    done = runtime.deliver(executor, watch, [pub, diag], counts, timeout_s=60,
                           summary_of=node.get_fully_qualified_name())
    print(json.dumps({"node": "late", "counts": counts, "all_delivered": done}), flush=True)
    runtime.shutdown(context, node)
    return 0


FOREIGN_TOKEN = "feedfacefeedface"


def sensor_forger_main(argv) -> int:
    """Forged measurements on the sensor topic beside a live run (issue 30, item 4): for every
    ``--every``-th measurement of the plant it sees (stamp of step k), one stamped for step k + 1
    with the plant's values plus ``--offset`` and the measurement's token (``--token foreign``:
    another one), published before the plant's own k + 1. ``--rename SIGNAL``: one message only,
    for the step after ``--at``, with SIGNAL renamed ``forged.signal`` (a name the run does not
    have, in place of one the controller reads), once the controller and the recorder have
    matched it. Prints "ready" once up, and at the end (the plant has left) one
    JSON line ``{"forged": n, "seen": m}``."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--token", choices=["run", "foreign"], default="run")
    parser.add_argument("--every", type=int, default=1)
    parser.add_argument("--offset", type=float, default=5.0)
    parser.add_argument("--rename", default=None, metavar="SIGNAL")
    parser.add_argument("--at", type=int, default=300)
    parser.add_argument("--rate", type=float, default=1000.0, help="the run's rate_hz (stamps of the steps)")
    parser.add_argument("--timeout-s", type=float, default=300.0)
    args, ros = parser.parse_known_args(argv)

    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from ride_sim.ros.qos import STREAM_QOS
    from ride_sim.core.simtime import measurement_step, stamp_ns

    runtime, context, stop, node, executor = _start_node("forger", ros)
    pub = node.create_publisher(JointState, STREAM, STREAM_QOS)
    own: set[tuple] = set()  # what this node published: its own subscription hears it too
    state = {"forged": 0, "seen": 0}

    def on_sensors(msg) -> None:
        ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if (ns, tuple(msg.position)) in own:
            return
        state["seen"] += 1
        k = measurement_step(ns, args.rate)
        if k is None:
            return
        # only once the controller, the recorder and this node's own reader have matched its
        # publisher: a forgery sent before that reaches nobody, and would be counted as tried
        if pub.get_subscription_count() < 3:
            return
        if args.rename:
            if state["forged"] or k < args.at:  # once
                return
        elif state["seen"] % args.every:
            return
        forged = JointState(name=list(msg.name), position=[v + args.offset for v in msg.position])
        if args.rename:
            forged.name = ["forged.signal" if n == args.rename else n for n in forged.name]
        forged.header.frame_id = msg.header.frame_id if args.token == "run" else FOREIGN_TOKEN
        forged.header.stamp.sec, forged.header.stamp.nanosec = divmod(stamp_ns(k + 1, args.rate), 1_000_000_000)
        own.add((stamp_ns(k + 1, args.rate), tuple(forged.position)))
        pub.publish(forged)
        state["forged"] += 1

    node.create_subscription(JointState, STREAM, on_sensors, QoSProfile(depth=1000,
                                                                        reliability=ReliabilityPolicy.BEST_EFFORT))
    print("ready", flush=True)
    # until the plant has come and gone (this node's own publisher stays on the topic)
    runtime.spin_until(executor, stop, lambda: state["seen"] > 0 and node.count_publishers(STREAM) <= 1,
                       deadline_s=args.timeout_s, timeout_sec=0.02)
    print(json.dumps(state), flush=True)
    runtime.shutdown(context, node)
    return 0


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------

def start_script(group: ProcessGroup, name: str, mode: str, *args, cwd=None):
    return group.start(name, [sys.executable, str(Path(__file__).resolve()), mode, *map(str, args), "--ros-args"],
                       cwd=cwd)


def start_publisher(group: ProcessGroup, *args):
    return start_script(group, "publisher", "publish", *args)


def start_recorder(group: ProcessGroup, bag: Path | None, topics=None, *, cwd=None, params_file=None, **params):
    argv = [sys.executable, "-m", "ride_sim.ros.recorder"]
    from ride_sim.ros.processes import ros_args

    params = {**({"bag": str(bag)} if bag is not None else {}), **({"topics": topics} if topics else {}), **params}
    ros = ros_args(params)
    if params_file is not None:
        ros[1:1] = ["--params-file", str(params_file)]
    from ride_sim.ros.domains import recorder_profile_env

    return group.start("recorder", argv + ros, cwd=cwd, env_overrides=recorder_profile_env())


def finish(group, publisher, recorder, timeout_s=90):
    pub = publisher.wait(timeout_s=timeout_s)
    assert pub.returncode == 0, pub.stderr_tail + "\n--- recorder:\n" + recorder.stderr_tail()
    rec = recorder.stop()
    assert rec.returncode == 0 and rec.stopped_with == "SIGINT", rec.stderr_tail
    from ride_sim.ros.recorder import summary_from_output

    return summary_from_output(rec.stdout_tail)


def wait_for(predicate, what: str, timeout_s: float = 60.0, poll_s: float = 0.05):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(poll_s)


def error_lines(stderr: str, node: str = "recorder") -> list[str]:
    """The one-line errors of a node: ``node: error: ...`` or the ROS logger's ``[ERROR] ... [node]: ...``."""
    return [line for line in stderr.splitlines()
            if line.startswith(f"{node}: error:") or (line.startswith("[ERROR]") and f"[{node}]" in line)]

if __name__ == "__main__":
    modes = {"publish": publisher_main, "plant": plant_main, "controller": controller_main, "late": late_main,
             "forge-sensors": sensor_forger_main}
    if sys.argv[1:2] and sys.argv[1] in modes:
        sys.exit(modes[sys.argv[1]](sys.argv[2:]))
    sys.exit(f"usage: {sys.argv[0]} publish|plant|controller|late -n N ... | forge-sensors ...")
