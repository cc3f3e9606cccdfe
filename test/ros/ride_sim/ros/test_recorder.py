"""ride_sim.ros.recorder with real processes in an isolated domain: nothing lost, bags anyone reads,
the end of a run found by itself, every bag that was started opens.

The publishers these tests start are test/ros_stand_ins.py.
"""

from __future__ import annotations

import contextlib
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_stand_ins import (  # noqa: E402
    COMMANDS,
    DIAGNOSTICS,
    JS,
    NAMES,
    RUN_CONFIG,
    STREAM,
    expected_position,
    finish,
    start_publisher,
    start_recorder,
    start_script,
    wait_for,
)

from ride_sim.bagio import BagReader, ensure_bag_readable
from ride_sim.ros.processes import ProcessGroup

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[4]


def bag_bytes(bag: Path) -> int:
    """Bytes the bag's files hold on disk now (what the recorder has flushed)."""
    return sum(f.stat().st_size for f in bag.glob("*") if f.is_file()) if bag.is_dir() else 0


def wait_for_flushed_data(bag: Path, recorder, min_bytes: int = 20_000) -> None:
    """Until the recorder has flushed ``min_bytes`` more than its bag held at the start: it has
    really received messages (a fixed pause is not enough on a busy machine)."""
    start = bag_bytes(bag)
    wait_for(lambda: bag_bytes(bag) >= start + min_bytes or not recorder.running, "the recorder's first data")
    assert recorder.running, recorder.stderr_tail()


# --------------------------------------------------------------------------------------------
# Tests: recording
# --------------------------------------------------------------------------------------------

# take_period_s: messages taken in batches (the default, 5 ms) or each as it arrives (0)
@pytest.mark.parametrize("storage,executor,take_period_s", [("mcap", "events", 0.005), ("sqlite3", "single", 0.005),
                                                            ("mcap", "events", 0.0)])
def test_recorder_loses_nothing_and_its_bag_reads_everywhere(tmp_path, storage, executor, take_period_s):
    k = 3000 if storage == "mcap" else 1000
    bag = tmp_path / "bag"
    with ProcessGroup() as group:
        publisher = start_publisher(group, "-n", k, "--commands", "--config", "--wait-recorded")
        time.sleep(0.3)  # the latched configuration is out before the recorder exists
        recorder = start_recorder(group, bag, ["/joint_states|sensor_msgs/msg/JointState",
                                               "/commands|std_msgs/msg/Float64MultiArray",
                                               "/run_config|std_msgs/msg/String|latched"],
                                  storage=storage, executor=executor, take_period_s=take_period_s)
        summary = finish(group, publisher, recorder)
    assert summary["counts"] == {"/joint_states": k, "/commands": k, "/run_config": 1}
    assert summary["finalised"] is True and summary["stopped_by"] == "SIGINT"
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
        recorder = start_recorder(group, bag, ["/joint_states|sensor_msgs/msg/JointState"], flush_period_s=0.2)
        publisher = start_publisher(group, "-n", 20_000, "--rate", 2000)
        wait_for(lambda: "publishing" in publisher.stdout_tail() or not recorder.running, "the publisher")
        wait_for_flushed_data(bag, recorder)  # mid-stream
        assert publisher.running  # it really is mid-stream (and 0 < n < 20,000 below says so too)
        recorder.send_signal(signal.SIGTERM)
        result = recorder.wait(timeout_s=30)
    assert result.returncode == 0, result.stderr_tail
    from ride_sim.ros.recorder import summary_from_output

    summary = summary_from_output(result.stdout_tail)
    assert summary["stopped_by"] == "SIGTERM" and summary["finalised"] is True
    n = summary["counts"]["/joint_states"]
    assert 0 < n < 20_000
    with BagReader(bag) as reader:
        assert reader.complete and reader.count("/joint_states") == n
        js = reader.read_joint_states("/joint_states")
    np.testing.assert_array_equal(js.position[:, 0], np.arange(n))  # the first n, none missing


# --------------------------------------------------------------------------------------------
# Tests: as a ROS user runs it, and the end of a run
# --------------------------------------------------------------------------------------------

def test_from_the_run_parameter_file_alone_it_records_the_run_and_exits_by_itself(tmp_path):
    """ros2 run ride_sim recorder --ros-args --params-file config/run/default.yaml: a new timestamped
    bag of the whole topic table, finalised once the plant's last step is in. The file's run
    duration (0.5 s) is the run's, not the recorder's: 3 s of realtime publishing all arrive.
    A controller that never exits does not keep it waiting."""
    import yaml

    document = yaml.safe_load((ROOT / "config" / "run" / "default.yaml").read_text())
    document["/**"]["ros__parameters"]["duration_s"] = 0.5
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(document))
    work = tmp_path / "work"
    work.mkdir()
    (work / "ride_sim_2000_01_01-00_00_00").mkdir()  # an older bag folder stays as it is
    n = 3000
    with ProcessGroup() as group:
        recorder = start_recorder(group, None, cwd=work, params_file=params)
        controller = start_script(group, "controller", "controller", "-n", 25)
        # its commands are in before the run can end (the plant does not wait for them)
        wait_for(lambda: "commands out" in controller.stdout_tail() or not controller.running, "the commands",
                 timeout_s=120)
        plant = start_script(group, "plant", "plant", "-n", n, "--rate", 1000)
        result = recorder.wait(timeout_s=120)
        assert controller.running  # it never exited: the recorder did not wait for it
        assert plant.wait(timeout_s=60).returncode == 0
    assert result.returncode == 0 and result.stopped_with is None, result.stderr_tail
    from ride_sim.ros.recorder import summary_from_output

    summary = summary_from_output(result.stdout_tail)
    assert summary["stopped_by"] == "run end" and summary["finalised"] is True and summary["missing"] == {}
    bags = sorted(p for p in work.iterdir() if p.name != "ride_sim_2000_01_01-00_00_00")
    assert len(bags) == 1 and bags[0].name.startswith("ride_sim_20") and summary["bag"].endswith(bags[0].name)
    assert not any((work / "ride_sim_2000_01_01-00_00_00").iterdir())
    assert summary["counts"][STREAM] == n and summary["counts"][COMMANDS] == 25
    assert summary["expected"] == {STREAM: n, RUN_CONFIG: 1, DIAGNOSTICS: 1}
    with BagReader(bags[0]) as reader:
        from ride_sim.wire import topics as itf

        assert set(reader.topics) == {t.name for t in itf.TOPICS}  # the whole table, recorded or not
        assert {t: i.count for t, i in reader.topics.items() if i.count} == {
            STREAM: n, RUN_CONFIG: 1, DIAGNOSTICS: 1, COMMANDS: 25}
        js = reader.read_joint_states(STREAM)
    np.testing.assert_array_equal(js.position[:, 0], np.arange(n))
    assert "[INFO]" in result.stderr_tail and "[recorder]" in result.stderr_tail  # through the ROS logger


def test_plain_topic_names_take_their_type_from_the_table_or_the_graph(tmp_path):
    bag = tmp_path / "bag"
    with ProcessGroup() as group:
        recorder = start_recorder(group, bag, [STREAM, "/joint_states", RUN_CONFIG, DIAGNOSTICS])
        wait_for(lambda: "recording to" in recorder.stderr_tail() or not recorder.running, "the recorder")
        publisher = start_publisher(group, "-n", 500, "--wait-recorded")  # /joint_states: from the graph
        wait_for(lambda: "published" in publisher.stdout_tail() or not publisher.running, "the publisher")
        plant = start_script(group, "plant", "plant", "-n", 200)
        result = recorder.wait(timeout_s=120)
        assert publisher.wait(timeout_s=60).returncode == 0 and plant.wait(timeout_s=60).returncode == 0
    from ride_sim.ros.recorder import summary_from_output

    summary = summary_from_output(result.stdout_tail)
    assert result.returncode == 0 and summary["stopped_by"] == "run end", result.stderr_tail
    assert summary["counts"] == {STREAM: 200, RUN_CONFIG: 1, DIAGNOSTICS: 1, "/joint_states": 500}
    with BagReader(bag) as reader:
        assert reader.msgtype("/joint_states") == JS and reader.count("/joint_states") == 500


def test_recorder_refuses_bad_parameters_in_one_line(tmp_path):
    (tmp_path / "exists").mkdir()
    (tmp_path / "exists" / "metadata.yaml").write_text("x")
    good = ["/x|std_msgs/msg/Float64"]
    cases = {
        "bad_topic": ({"bag": str(tmp_path / "b"), "topics": ["/x|std_msgs/msg/Float64|sometimes"]}, "TOPIC|pkg/msg/Type"),
        "bad_type": ({"bag": str(tmp_path / "c"), "topics": ["/x|nope_msgs/msg/Nope"]}, "unknown message type"),
        "not_a_list": ({"bag": str(tmp_path / "d"), "topics": "/x|std_msgs/msg/Float64"}, "expected a string array"),
        "exists": ({"bag": str(tmp_path / "exists"), "topics": good}, "exists already"),
        "bad_fifo": ({"bag": str(tmp_path / "e"), "topics": good, "sched_fifo_priority": 200}, "sched_fifo_priority"),
        "typo": ({"bag": str(tmp_path / "f"), "topcs": good}, "topcs: unknown parameter (did you mean 'topics'?)"),
        "old_cap": ({"bag": str(tmp_path / "g"), "max_wall_time_s": -1.0}, "max_wall_time_s: must be >= 0"),
        "storage": ({"bag": str(tmp_path / "h"), "storage": "rosbag1"}, "unknown storage 'rosbag1'"),
        "double_as_int": ({"bag": str(tmp_path / "i"), "flush_period_s": "often"}, "flush_period_s: expected a double"),
        "take": ({"bag": str(tmp_path / "j"), "take_period_s": -0.001}, "take_period_s: must be >= 0"),
    }
    # Each start in a domain of its own. In one domain, one of these processes leaving while
    # another was still being built deadlocked the latter inside Fast DDS for good (2 in 300
    # processes under load: its receive thread removing the leaver's writer waits for the event
    # thread, which waits for the discovery mutex the receive thread holds; eProsima/Fast-DDS#6502).
    # A node refusing its parameters must not depend on what other nodes in its domain are doing,
    # and these starts are independent of each other.
    with contextlib.ExitStack() as stack:
        groups = {name: stack.enter_context(ProcessGroup()) for name in cases}
        for name, (params, _) in cases.items():
            groups[name].start_module(name, "ride_sim.ros.recorder", params)
        # ten node processes start at once: on a busy machine their imports alone take minutes
        deadline = time.monotonic() + 300
        results = {name: group.wait(timeout_s=max(1.0, deadline - time.monotonic()))[name]
                   for name, group in groups.items()}
    for name, (_, text) in cases.items():
        res = results[name]
        assert res.returncode == 2, (name, res.stderr_tail)
        lines = [line for line in res.stderr_tail.splitlines() if line.strip()]
        assert len(lines) == 1 and lines[0].startswith("recorder: error:") and text in lines[0], (name, res.stderr_tail)
        assert "Traceback" not in res.stderr_tail
    assert not any((tmp_path / d).exists() for d in "bcdefghij")  # a refused start leaves no bag folder


def test_help_prints_usage_and_starts_no_node(tmp_path):
    for module in ("ride_sim.ros.recorder", "ride_sim.ros.player"):
        proc = subprocess.run([sys.executable, "-m", module, "--help"], capture_output=True, text=True, timeout=60,
                              cwd=tmp_path)
        assert proc.returncode == 0 and proc.stdout.startswith("usage: ros2 run ride_sim"), proc.stderr
        assert "rate_factor" in proc.stdout if module.endswith("player") else "max_wall_time_s" in proc.stdout
        assert proc.stderr == "" and not list(tmp_path.iterdir())  # no node, no bag


def test_every_parameter_has_its_own_read_only_descriptor():
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from ride_sim.core.parameters import RECORDER
    from ride_sim.ros.domains import isolate_this_process
    from ride_sim.ros.recorder import RecorderNode

    domain = isolate_this_process()
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            node = RecorderNode(context=context, parameter_overrides=[
                Parameter("bag", value=str(Path(tmp) / "bag")), Parameter("model", value="half_car")])
            try:
                for p in [*RECORDER]:
                    d = node.describe_parameter(p.name)
                    unit = f" [{p.unit}]" if p.unit else ""  # the descriptor says the unit
                    assert d.name == p.name and d.description == p.description + unit and d.read_only
                    assert d.type != 0 and not d.dynamic_typing
                result = node.set_parameters([Parameter("storage", value="sqlite3")])[0]
                assert not result.successful and "read-only" in result.reason.lower()
                assert not node.has_parameter("model")  # a run parameter: tolerated, not used
                assert node.get_parameter("executor").value == "events"
            finally:
                node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_a_failing_batch_callback_stops_the_recorder_with_its_reason(tmp_path):
    """With batched takes (take_period_s) a message's callback runs inside InfoInbox.take_all,
    which keeps the reason of an exception instead of raising it: the recorder must turn that
    into its error (logged, exit code 1), not stop without a word."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    from ride_sim.ros import runtime
    from ride_sim.ros.domains import isolate_this_process
    from ride_sim.ros.qos import STREAM_QOS
    from ride_sim.ros.recorder import RecorderNode

    domain = isolate_this_process()
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = pub_node = None
    try:
        node = RecorderNode(context=context, parameter_overrides=[
            Parameter("bag", value=str(tmp_path / "bag")), Parameter("topics", value=["/x|std_msgs/msg/Float64"])])
        handle, msg_type, _ = node._inbox._entries[0]

        def broken(raw, info):
            raise ValueError("broken on purpose")

        node._inbox._entries[0] = (handle, msg_type, broken)
        pub_node = rclpy.create_node("pub", context=context)
        pub = pub_node.create_publisher(Float64, "/x", STREAM_QOS)
        deadline = time.monotonic() + 30
        while node.error is None and time.monotonic() < deadline:
            pub.publish(Float64(data=1.0))
            node.take()
            time.sleep(0.05)
        assert node.error is not None and "broken on purpose" in node.error
        assert node.take() == 0  # stopped: nothing more is taken
    finally:
        runtime._fatal.clear()
        for n in (pub_node, node):
            if n is not None:
                n.destroy_node()
        rclpy.shutdown(context=context)


# --------------------------------------------------------------------------------------------
# Tests: every bag that was started opens
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_recorder_killed_with_sigkill_leaves_a_bag_that_repair_opens(tmp_path, storage):
    bag = tmp_path / "bag"
    with ProcessGroup() as group:
        recorder = start_recorder(group, bag, ["/joint_states|sensor_msgs/msg/JointState"], storage=storage,
                                  flush_period_s=0.2)
        publisher = start_publisher(group, "-n", 20_000, "--rate", 2000)
        wait_for(lambda: "publishing" in publisher.stdout_tail() or not recorder.running, "the publisher")
        wait_for_flushed_data(bag, recorder)
        recorder.send_signal(signal.SIGKILL)
        assert recorder.wait(timeout_s=30).returncode == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()
    repaired, detail = ensure_bag_readable(bag)
    assert repaired and "\n" not in detail and "messages on 1 topics readable" in detail, detail
    with BagReader(bag) as reader:
        n = reader.count("/joint_states")
        js = reader.read_joint_states("/joint_states")
    assert n > 0
    np.testing.assert_array_equal(js.position[:, 0], np.arange(n))  # what was flushed, in order, no gap


def test_a_node_that_owes_a_summary_is_waited_for_after_the_plant_has_left(tmp_path):
    """A road that fell behind: its messages come after the plant has left and after the
    recorder's end_idle_s of quiet. The node publishes on the diagnostics topic, so it owes a
    summary: the recorder waits for it and for what it counts, and the counts of the two
    summaries on the diagnostics topic add up."""
    bag = tmp_path / "late"
    k = 300
    with ProcessGroup() as group:
        recorder = start_recorder(group, bag, [STREAM, RUN_CONFIG, DIAGNOSTICS, "/joint_states|sensor_msgs/msg/JointState"])
        late = start_script(group, "late", "late", "-n", k)
        # the recorder must know of the late node before the plant's summary could end the run
        wait_for(lambda: "up" in late.stdout_tail() or not late.running, "the late node", timeout_s=120)
        plant = start_script(group, "plant", "plant", "-n", 200)
        result = recorder.wait(timeout_s=180)
        assert plant.wait(timeout_s=60).returncode == 0
        late_result = late.wait(timeout_s=60)
    assert result.returncode == 0 and result.stopped_with is None, result.stderr_tail
    assert late_result.returncode == 0 and '"all_delivered": true' in late_result.stdout_tail, late_result.stderr_tail
    from ride_sim.ros.recorder import summary_from_output

    summary = summary_from_output(result.stdout_tail)
    assert summary["stopped_by"] == "run end" and summary["short"] == {} and summary["missing"] == {}
    assert summary["counts"] == {STREAM: 200, RUN_CONFIG: 1, DIAGNOSTICS: 2, "/joint_states": k}
    assert summary["expected"] == summary["counts"]
    with BagReader(bag) as reader:
        assert reader.topics["/joint_states"].count == k


def test_a_node_that_never_sends_its_summary_holds_the_recorder_only_until_end_timeout_s(tmp_path):
    bag = tmp_path / "hung"
    with ProcessGroup() as group:
        recorder = start_recorder(group, bag, [STREAM, RUN_CONFIG, DIAGNOSTICS, "/joint_states|sensor_msgs/msg/JointState"],
                                  end_timeout_s=3.0)
        late = start_script(group, "late", "late", "-n", 10, "--hang")
        wait_for(lambda: "up" in late.stdout_tail() or not late.running, "the late node", timeout_s=120)
        plant = start_script(group, "plant", "plant", "-n", 200)
        result = recorder.wait(timeout_s=180)
        assert plant.wait(timeout_s=60).returncode == 0
        assert late.running  # still there, owing its summary
    assert result.returncode == 0 and result.stopped_with is None, result.stderr_tail
    from ride_sim.ros.recorder import summary_from_output

    summary = summary_from_output(result.stdout_tail)
    assert summary["stopped_by"] == "run end" and summary["finalised"] is True
    assert summary["short"] == {t: "no summary from /late" for t in (DIAGNOSTICS, "/joint_states")}
    assert summary["counts"][STREAM] == 200


def test_the_run_end_rules_read_the_key_the_nodes_name_themselves_by():
    from ride_sim.ros import runtime
    from ride_sim.wire.run_end import NODE_KEY

    assert NODE_KEY == runtime.NODE_KEY


def test_a_namespaced_recorder_subscribes_in_its_namespace_and_stores_the_plain_names(tmp_path):
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from ride_sim.bagio.layout import NAMESPACE_KEY
    from ride_sim.ros.domains import isolate_this_process
    from ride_sim.ros.recorder import RecorderNode
    from ride_sim.wire import topics as itf

    domain = isolate_this_process()
    context = Context()
    # as `ride-sim run --namespace car1` starts it: in /car1, /clock remapped into it
    rclpy.init(args=["recorder", "--ros-args", *itf.namespace_ros_args("/car1")], context=context,
               domain_id=domain)
    bag = tmp_path / "bag"
    try:
        node = RecorderNode(context=context, parameter_overrides=[
            Parameter("bag", value=str(bag)),
            Parameter("topics", value=[t.spec for t in itf.TOPICS] + ["/other|std_msgs/msg/String"])])
        try:
            assert node.get_fully_qualified_name() == "/car1/recorder"
            # what the graph says it subscribes to: every topic of the table in /car1, /clock too
            subscribed = {name for name, _types in
                          node.get_subscriber_names_and_types_by_node("recorder", "/car1")}
            assert {"/car1" + t.name for t in itf.TOPICS} | {"/other"} <= subscribed, subscribed
            assert not {t.name for t in itf.TOPICS} & subscribed, subscribed
            assert set(node.counts) == {t.name for t in itf.TOPICS} | {"/other"}
            assert node.recorded("ride_sim/sensors") == 0 == node.recorded("/ride_sim/sensors")
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    import yaml

    with BagReader(bag) as reader:  # stored under the root-namespace names
        assert set(reader.topics) == {t.name for t in itf.TOPICS} | {"/other"}
    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())
    assert metadata["rosbag2_bagfile_information"]["custom_data"][NAMESPACE_KEY] == "/car1"
