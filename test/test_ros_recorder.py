"""ride_sim.ros.recorder with real processes in an isolated domain: nothing lost, bags anyone reads.

This file is also the publisher the tests start (``python test/test_ros_recorder.py publish``).
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))

from ride_sim.bags import BagReader  # noqa: E402
from ride_sim.ros.environment import ProcessGroup  # noqa: E402

JS = "sensor_msgs/msg/JointState"
NAMES = [f"j{k}" for k in range(7)]


def expected_position(i: int) -> list[float]:
    return [i + 0.125 * k for k in range(len(NAMES))]


# --------------------------------------------------------------------------------------------
# The publisher process
# --------------------------------------------------------------------------------------------

def publisher_main(argv) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("-n", type=int, required=True)
    parser.add_argument("--rate", type=float, default=0.0, help="messages/s (0: as fast as possible)")
    parser.add_argument("--commands", action="store_true", help="also publish /commands (no header)")
    parser.add_argument("--config", action="store_true", help="publish a latched /run_config first")
    parser.add_argument("--wait-recorded", action="store_true", help="exit once the recorder has all")
    args, ros = parser.parse_known_args(argv)

    from diagnostic_msgs.msg import DiagnosticStatus
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, String

    from ride_sim.ros import runtime
    from ride_sim.ros.qos import LATCHED_QOS, STREAM_QOS
    from ride_sim.ros.recorder import counts_from_status

    context, stop, _ = runtime.init([sys.argv[0], *ros])
    node = runtime.rclpy.create_node("test_publisher", context=context)
    executor = runtime.make_executor("single", context)
    executor.add_node(node)
    if args.config:
        config = node.create_publisher(String, "/run_config", LATCHED_QOS)
        config.publish(String(data="model: quarter_car\nduration_s: 2.0\n"))
    pub = node.create_publisher(JointState, "/joint_states", STREAM_QOS)
    cmd = node.create_publisher(Float64MultiArray, "/commands", STREAM_QOS) if args.commands else None
    recorded: dict[str, int] = {}
    node.create_subscription(DiagnosticStatus, "/recorder/status",
                             lambda m: recorded.update(counts_from_status(m)), LATCHED_QOS)
    # Every topic must be matched before the first message: discovery is per topic, and a
    # volatile message published before its subscriber matched is gone for that subscriber.
    publishers = [p for p in (pub, cmd) if p is not None]
    if not runtime.spin_until(executor, stop, lambda: all(p.get_subscription_count() > 0 for p in publishers),
                              deadline_s=20):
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
                                  deadline_s=30, timeout_sec=0.02)
        if not done:
            print(f"publisher: the recorder reports {recorded}, wanted {want}", file=sys.stderr)
            return 4
    print(f"published {args.n} in {time.perf_counter() - start:.3f} s", flush=True)
    runtime.shutdown(context, node)
    return 0


# --------------------------------------------------------------------------------------------
# Tests
# --------------------------------------------------------------------------------------------

def start_publisher(group: ProcessGroup, *args):
    return group.start("publisher", [sys.executable, str(Path(__file__).resolve()), "publish", *map(str, args),
                                     "--ros-args"])


def start_recorder(group: ProcessGroup, bag: Path, topics, **params):
    return group.start_module("recorder", "ride_sim.ros.recorder", {"bag": str(bag), "topics": topics, **params})


def finish(group, publisher, recorder, timeout_s=60):
    pub = publisher.wait(timeout_s=timeout_s)
    assert pub.returncode == 0, pub.stderr_tail + "\n--- recorder:\n" + recorder.stderr_tail()
    rec = recorder.stop()
    assert rec.returncode == 0 and rec.stopped_with == "SIGINT", rec.stderr_tail
    from ride_sim.ros.recorder import summary_from_output

    return summary_from_output(rec.stdout_tail)


@pytest.mark.parametrize("storage,executor", [("mcap", "events"), ("sqlite3", "single")])
def test_recorder_loses_nothing_and_its_bag_reads_everywhere(tmp_path, storage, executor):
    k = 3000 if storage == "mcap" else 1000
    bag = tmp_path / "bag"
    with ProcessGroup() as group:
        publisher = start_publisher(group, "-n", k, "--commands", "--config", "--wait-recorded")
        time.sleep(0.3)  # the latched configuration is out before the recorder exists
        recorder = start_recorder(group, bag, ["/joint_states|sensor_msgs/msg/JointState",
                                               "/commands|std_msgs/msg/Float64MultiArray",
                                               "/run_config|std_msgs/msg/String|latched"],
                                  storage=storage, executor=executor)
        summary = finish(group, publisher, recorder)
    assert summary["counts"] == {"/joint_states": k, "/commands": k, "/run_config": 1}
    wall_ns = time.time_ns()

    with BagReader(bag) as reader:
        assert reader.complete and reader.storage == storage
        assert {t: (i.msgtype, i.count) for t, i in reader.topics.items()} == {
            "/commands": ("std_msgs/msg/Float64MultiArray", k), "/joint_states": (JS, k),
            "/run_config": ("std_msgs/msg/String", 1)}
        raws = list(reader.messages(["/joint_states"]))
        decoded = [reader.deserialize(m.data, JS) for m in raws]  # rosbags: every message
        commands = list(reader.messages(["/commands"], raw=False))
        (config,) = reader.messages(["/run_config"], raw=False)
        fast = reader.read_joint_states("/joint_states")

    # Exactly what was published, in order, each once.
    assert [list(m.position) for m in decoded] == [expected_position(i) for i in range(k)]
    assert [m.header.frame_id for m in decoded[:3]] == ["base_link"] * 3
    assert [list(m.data.data) for m in commands] == [[float(i), -float(i)] for i in range(k)]
    assert config.data.data.startswith("model: quarter_car")
    # Bag time: header stamps where there is a header, receive time (wall clock) elsewhere.
    assert [m.timestamp_ns for m in raws] == [(100 + i // 1000) * 10**9 + (i % 1000) * 10**6 for i in range(k)]
    assert all(abs(m.timestamp_ns - wall_ns) < 120 * 10**9 for m in commands)
    # The fast path on the bytes Fast DDS delivered equals rosbags' deserialisation.
    np.testing.assert_array_equal(fast.position, [m.position for m in decoded])
    np.testing.assert_array_equal(fast.velocity, [m.velocity for m in decoded])
    effort = np.array([m.effort if len(m.effort) else [np.nan] * 7 for m in decoded])
    np.testing.assert_array_equal(fast.effort, effort)
    np.testing.assert_array_equal(fast.stamps_s, [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in decoded])

    # rclpy reads the recorded bytes too.
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    for i in (0, 1, k // 2, k - 1):
        msg = deserialize_message(raws[i].data, JointState)
        assert list(msg.position) == expected_position(i) and list(msg.name) == NAMES

    # The mcap library, with its own ROS 2 decoder, reads the mcap bag.
    if storage == "mcap":
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        (mcap_file,) = bag.glob("*.mcap")
        with open(mcap_file, "rb") as handle:
            reader = make_reader(handle, validate_crcs=True, decoder_factories=[DecoderFactory()])
            positions = [list(d.position) for _s, _c, _m, d in reader.iter_decoded_messages(topics=["/joint_states"])]
            n_all = sum(1 for _ in reader.iter_decoded_messages())
        assert positions == [expected_position(i) for i in range(k)]
        assert n_all == 2 * k + 1
    meta = (bag / "metadata.yaml").read_text()
    assert "transient_local" in meta and "reliable" in meta  # offered QoS kept for players


def test_sigterm_mid_stream_leaves_a_bag_that_opens(tmp_path):
    bag = tmp_path / "bag"
    with ProcessGroup() as group:
        recorder = start_recorder(group, bag, ["/joint_states|sensor_msgs/msg/JointState"])
        publisher = start_publisher(group, "-n", 20_000, "--rate", 2000)
        deadline = time.monotonic() + 20
        while "publishing" not in publisher.stdout_tail():
            assert time.monotonic() < deadline and recorder.running, recorder.stderr_tail()
            time.sleep(0.05)
        time.sleep(1.0)  # mid-stream: about 2000 messages out
        recorder.send_signal(signal.SIGTERM)
        result = recorder.wait(timeout_s=10)
        assert publisher.running  # it really was mid-stream
    assert result.returncode == 0, result.stderr_tail
    from ride_sim.ros.recorder import summary_from_output

    summary = summary_from_output(result.stdout_tail)
    assert summary["stopped_by"] == "SIGTERM"
    n = summary["counts"]["/joint_states"]
    assert 0 < n < 20_000
    with BagReader(bag) as reader:
        assert reader.complete and reader.count("/joint_states") == n
        js = reader.read_joint_states("/joint_states")
    np.testing.assert_array_equal(js.position[:, 0], np.arange(n))  # the first n, none missing


def test_recorder_refuses_bad_parameters_in_one_line(tmp_path):
    (tmp_path / "exists").mkdir()
    (tmp_path / "exists" / "metadata.yaml").write_text("x")
    cases = {
        "no_topics": {"bag": str(tmp_path / "a")},
        "bad_topic": {"bag": str(tmp_path / "b"), "topics": ["/x"]},
        "bad_type": {"bag": str(tmp_path / "c"), "topics": ["/x|nope_msgs/msg/Nope"]},
        "not_a_list": {"bag": str(tmp_path / "d"), "topics": "/x|std_msgs/msg/Float64"},
        "exists": {"bag": str(tmp_path / "exists"), "topics": ["/x|std_msgs/msg/Float64"]},
        "bad_fifo": {"bag": str(tmp_path / "e"), "topics": ["/x|std_msgs/msg/Float64"], "sched_fifo_priority": 200},
    }
    with ProcessGroup() as group:
        procs = {name: group.start_module(name, "ride_sim.ros.recorder", params) for name, params in cases.items()}
        results = group.wait(timeout_s=30)
    expect = {"no_topics": "topics", "not_a_list": "expected a string array", "bad_topic": "TOPIC|pkg/msg/Type", "bad_type": "unknown message type",
              "exists": "exists already", "bad_fifo": "sched_fifo_priority"}
    for name, text in expect.items():
        res = results[name]
        assert res.returncode == 2, (name, res.stderr_tail)
        lines = [line for line in res.stderr_tail.splitlines() if line.startswith("recorder: error:")]
        assert len(lines) == 1 and text in lines[0], (name, res.stderr_tail)
    assert procs
    assert not any((tmp_path / d).exists() for d in "abcde")  # a refused run leaves no bag folder


if __name__ == "__main__":
    if sys.argv[1:2] == ["publish"]:
        sys.exit(publisher_main(sys.argv[2:]))
    sys.exit(f"usage: {sys.argv[0]} publish -n N [--rate HZ] [--commands] [--config] [--wait-recorded]")
