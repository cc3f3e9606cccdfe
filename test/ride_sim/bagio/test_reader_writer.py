"""ride_sim.bagio: rosbag2 v9 bags from raw CDR, read back by rosbags, the mcap library and the fast path.

No ROS processes here (test/ros/ride_sim/ros/test_recorder.py records real traffic); messages are serialised with
rosbags' own type store, which writes exact CDR.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from bag_messages import JS, TS, T, cdr, joint_state  # noqa: E402

from ride_sim.bagio import (
    RESERVE_NAME,
    BagDamagedError,
    BagReader,
    BagWriter,
    decode_joint_states,
    read_joint_states,
)
from ride_sim.core.errors import ConfigError

ROOT = Path(__file__).resolve().parents[3]
HELPERS = ROOT / "test"


def write_bag(path, n=200, storage="mcap"):
    with BagWriter(path, storage) as bag:
        for i in range(n):
            bag.write("/joint_states", JS, i * 1_000_000, cdr(joint_state(i)))
            if i % 10 == 0:
                bag.write("/clock", "rosgraph_msgs/msg/Clock", i * 1_000_000,
                          cdr(T["rosgraph_msgs/msg/Clock"](clock=T["builtin_interfaces/msg/Time"](sec=0, nanosec=i)),
                              "rosgraph_msgs/msg/Clock"))
        bag.write("/config", "std_msgs/msg/String", 0, cdr(T["std_msgs/msg/String"](data="run: 1"), "std_msgs/msg/String"))
    return Path(path)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_round_trip_topics_counts_and_messages(tmp_path, storage):
    path = write_bag(tmp_path / "bag", storage=storage)
    assert (path / "metadata.yaml").is_file()
    assert "version: 9" in (path / "metadata.yaml").read_text()
    with BagReader(path) as bag:
        assert bag.complete and bag.problems == [] and bag.storage == storage
        assert {t: (i.msgtype, i.count) for t, i in bag.topics.items()} == {
            "/clock": ("rosgraph_msgs/msg/Clock", 20), "/config": ("std_msgs/msg/String", 1),
            "/joint_states": (JS, 200)}
        assert bag.count("/joint_states") == 200 and bag.message_count == 221
        stamps = [m.timestamp_ns for m in bag.messages(["/joint_states"])]
        assert stamps == [i * 1_000_000 for i in range(200)]
        decoded = [m.data for m in bag.messages(raw=False)]
        assert len(decoded) == 221
        config = next(bag.messages(["/config"], raw=False))
        assert config.data.data == "run: 1" and config.msgtype == "std_msgs/msg/String"
        with pytest.raises(ConfigError, match="no topic '/nope'"):
            list(bag.messages(["/nope"]))
    with BagReader(path, salvage=True) as bag:  # an intact bag stays complete in salvage mode
        assert bag.complete and bag.problems == [] and bag.count("/joint_states") == 200


def test_the_mcap_library_reads_what_we_write(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = write_bag(tmp_path / "bag", n=50)
    (mcap_file,) = path.glob("*.mcap")
    with open(mcap_file, "rb") as handle:
        reader = make_reader(handle, validate_crcs=True, decoder_factories=[DecoderFactory()])
        got = [(c.topic, m.log_time, d) for _s, c, m, d in reader.iter_decoded_messages(topics=["/joint_states"])]
        assert reader.get_summary().statistics.message_count == 56
    assert len(got) == 50
    assert got[7][1] == 7_000_000
    assert list(got[7][2].position) == list(np.arange(3) * 0.25 + 7)
    assert got[7][2].name == ["z_body", "pitch", "roll"]


def test_existing_folder_refused_without_overwrite(tmp_path):
    path = write_bag(tmp_path / "bag", n=3)
    with pytest.raises(ConfigError) as err:
        BagWriter(path)
    assert "exists already" in str(err.value) and "\n" not in str(err.value)
    with BagWriter(path, overwrite=True) as bag:  # a bag folder may be replaced
        bag.write("/x", "std_msgs/msg/Float64", 5, cdr(T["std_msgs/msg/Float64"](data=1.5), "std_msgs/msg/Float64"))
    with BagReader(path) as bag:
        assert list(bag.topics) == ["/x"]
    other = tmp_path / "notes"
    other.mkdir()
    (other / "important.txt").write_text("keep me")
    with pytest.raises(ConfigError, match="not a bag folder"):
        BagWriter(other, overwrite=True)
    assert (other / "important.txt").exists()
    with pytest.raises(ConfigError, match="unknown bag storage"):
        BagWriter(tmp_path / "b2", storage="rosbag1")
    with pytest.raises(ConfigError, match="unknown message type"):
        BagWriter(tmp_path / "b3").write("/x", "my_pkg/msg/Nope", 0, b"\0\1\0\0")


def test_context_manager_finalises_after_an_exception(tmp_path):
    path = tmp_path / "bag"
    with pytest.raises(RuntimeError):
        with BagWriter(path) as bag:
            for i in range(10):
                bag.write("/joint_states", JS, i, cdr(joint_state(i)))
            raise RuntimeError("the run failed")
    with BagReader(path) as bag:
        assert bag.complete and bag.count("/joint_states") == 10


def test_not_a_bag_is_one_line(tmp_path):
    with pytest.raises(ConfigError, match="no such bag"):
        BagReader(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="not a rosbag2 bag") as err:
        BagReader(tmp_path / "empty")
    assert "\n" not in str(err.value)
    (tmp_path / "file.txt").write_text("hello")
    with pytest.raises(ConfigError, match="not a rosbag2 bag"):
        BagReader(tmp_path / "file.txt")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_fast_joint_states_equal_rosbags_deserialisation(tmp_path, storage):
    path = write_bag(tmp_path / "bag", n=500, storage=storage)
    with BagReader(path) as bag:
        fast = bag.read_joint_states("/joint_states")
        slow = [m.data for m in bag.messages(["/joint_states"], raw=False)]
        bag_times = bag.read_joint_states("/joint_states", stamps="bag").stamps_s
    assert fast.names == ["z_body", "pitch", "roll"]
    assert fast.position.shape == fast.velocity.shape == fast.effort.shape == (500, 3)
    np.testing.assert_array_equal(fast.position, np.array([m.position for m in slow]))
    np.testing.assert_array_equal(fast.velocity, np.array([m.velocity for m in slow]))
    np.testing.assert_array_equal(fast.effort, np.array([m.effort for m in slow]))
    np.testing.assert_array_equal(fast.stamps_s, [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in slow])
    np.testing.assert_allclose(bag_times, np.arange(500) * 1e-3, rtol=0, atol=1e-12)
    assert read_joint_states(path, "/joint_states").position.tobytes() == fast.position.tobytes()
    with BagReader(path) as bag, pytest.raises(ConfigError, match="not sensor_msgs/msg/JointState"):
        bag.read_joint_states("/clock")


def test_fast_path_handles_mixed_layouts_like_the_slow_path():
    names = ("a", "b")
    msgs = [joint_state(0, names), joint_state(1, names, frame_id="a_longer_frame"),
            joint_state(2, names, velocity=False), joint_state(3, names), joint_state(4, names, effort=False)]
    raws = [cdr(m) for m in msgs]
    raws.append(raws[3] + b"\0" * 8)  # trailing bytes, as rclpy.serialization can produce
    js = decode_joint_states(raws)
    assert js.names == ["a", "b"]
    np.testing.assert_array_equal(js.position[:5], np.array([m.position for m in msgs]))
    assert np.isnan(js.velocity[2]).all() and np.isnan(js.effort[4]).all()
    np.testing.assert_array_equal(js.velocity[3], msgs[3].velocity)
    np.testing.assert_array_equal(js.position[5], msgs[3].position)
    np.testing.assert_array_equal(js.stamps_s, [0.0, 0.001, 0.002, 0.003, 0.004, 0.003])
    with pytest.raises(ConfigError, match="joint names change at message 1"):
        decode_joint_states([cdr(joint_state(0, names)), cdr(joint_state(1, ("a", "c")))])
    empty = decode_joint_states([])
    assert empty.position.shape == (0, 0) and empty.names == []


def test_fast_path_reads_big_endian_cdr():
    msg = joint_state(1234)
    little = cdr(msg)
    big = bytes(TS.serialize_cdr(msg, JS, little_endian=False))
    assert big[1] == 0
    a, b = decode_joint_states([little]), decode_joint_states([big])
    np.testing.assert_array_equal(a.position, b.position)
    assert a.stamps_s[0] == b.stamps_s[0] == pytest.approx(1.234)


def test_truncated_mcap_reports_what_is_readable_and_salvage_reads_it(tmp_path):
    path = tmp_path / "bag"
    with BagWriter(path) as bag:  # 1 MiB chunks: several of them
        for i in range(12_000):
            bag.write("/joint_states", JS, i * 1_000_000, cdr(joint_state(i)))
    (mcap_file,) = path.glob("*.mcap")
    size = mcap_file.stat().st_size
    os.truncate(mcap_file, size // 2)
    with pytest.raises(BagDamagedError) as err:
        BagReader(path)
    damaged = err.value
    assert isinstance(damaged, ConfigError) and "\n" not in str(damaged)
    assert "damaged bag" in str(damaged) and "salvage=True" in str(damaged)
    readable = damaged.counts["/joint_states"]
    assert 0 < readable < 12_000
    assert any("cut off" in p for p in damaged.problems)
    with BagReader(path, salvage=True) as bag:
        assert not bag.complete and bag.problems
        assert bag.count("/joint_states") == readable
        js = bag.read_joint_states("/joint_states")
        assert js.position.shape == (readable, 3)
        np.testing.assert_array_equal(js.position[:, 0], np.arange(readable))  # the first ones, in order
        assert sum(1 for _ in bag.messages(raw=False)) == readable


def test_corrupt_chunk_found_while_reading_and_skipped_in_salvage(tmp_path):
    import struct

    path = tmp_path / "bag"
    with BagWriter(path) as bag:
        for i in range(12_000):
            bag.write("/joint_states", JS, i, cdr(joint_state(i)))
    (mcap_file,) = path.glob("*.mcap")
    data = bytearray(mcap_file.read_bytes())
    # Break the length of the first message record inside the second chunk (MCAP records are
    # op:u8, length:u64, body; a chunk body has 40 bytes of fields before its records). The
    # index in the summary stays intact, so the bag opens and the damage shows while reading.
    pos, chunks = 8, []
    while data[pos] != 0x0F:  # until DataEnd
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if data[pos] == 0x06:
            chunks.append(pos)
        pos += 9 + length
    first_record = chunks[1] + 9 + 40
    data[first_record + 1:first_record + 9] = struct.pack("<Q", 2**40)
    mcap_file.write_bytes(bytes(data))
    with BagReader(path) as bag, pytest.raises(BagDamagedError) as err:
        sum(1 for _ in bag.messages())
    assert "reading stopped after" in str(err.value) and "\n" not in str(err.value)
    readable = err.value.counts["/joint_states"]
    assert 0 < readable < 12_000
    with BagReader(path, salvage=True) as bag:
        assert not bag.complete and any("unreadable" in p for p in bag.problems), bag.problems
        # only the broken record is lost: the rest of its chunk is found again after it
        assert bag.count("/joint_states") == readable == 11_999
        assert sum(1 for _ in bag.messages(raw=False)) == 11_999


KILLED_WRITER = textwrap.dedent("""
    import os, sys
    sys.path.insert(0, {root!r})
    sys.path.insert(0, {test_dir!r})
    from bag_messages import cdr, joint_state, JS
    from ride_sim.bagio import BagWriter
    bag = BagWriter({path!r}, {storage!r})
    for i in range(300):
        bag.write("/joint_states", JS, i, cdr(joint_state(i)))
    bag.flush()
    for i in range(300, 400):
        bag.write("/joint_states", JS, i, cdr(joint_state(i)))
    os._exit(9)  # killed: no close, no metadata.yaml
""")


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_killed_writer_keeps_what_it_flushed(tmp_path, storage):
    path = tmp_path / "bag"
    code = KILLED_WRITER.format(root=str(ROOT), test_dir=str(HELPERS), path=str(path), storage=storage)
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 9
    assert not (path / "metadata.yaml").exists()
    with pytest.raises(BagDamagedError, match="no metadata.yaml") as err:
        BagReader(path)
    assert err.value.counts == {"/joint_states": 300}
    with BagReader(path, salvage=True) as bag:
        assert bag.count("/joint_states") == 300
        js = bag.read_joint_states("/joint_states")
        np.testing.assert_array_equal(js.position[:, 0], np.arange(300))


def test_flush_puts_messages_on_disk_with_the_pinned_rosbags(tmp_path):
    """rosbags has no public flush: BagWriter.flush calls its storage writers' own methods, and
    setup.py pins rosbags to the range where they exist. This says so when an upgrade breaks it."""
    from rosbags.rosbag2.storage_mcap import McapWriter
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

    assert callable(getattr(McapWriter, "close_chunk", None))
    for storage in ("mcap", "sqlite3"):
        path = tmp_path / storage
        bag = BagWriter(path, storage)
        assert isinstance(bag._writer.storage, McapWriter if storage == "mcap" else Sqlite3Writer)
        for i in range(50):
            bag.write("/joint_states", JS, i, cdr(joint_state(i)))
        bag.flush()
        with BagReader(path, salvage=True) as reader:  # another reader, the writer still open
            assert reader.count("/joint_states") == 50
        bag.close()
        assert bag.finalised and not (path / RESERVE_NAME).exists()


def test_read_60k_joint_states_faster_than_rosbags_per_message(tmp_path):
    """The analysis case: 60 s at 1 kHz, read at least as fast per message as rosbags' own
    reader deserialises them, measured in the same run as CPU time of this process (a loaded
    machine preempting one of the two timings does not count against it)."""
    import time

    from rosbags.highlevel import AnyReader

    raw = [cdr(joint_state(i, names=tuple(f"j{k}" for k in range(7)))) for i in range(0, 60_000, 100)]
    path = tmp_path / "bag"
    with BagWriter(path) as bag:
        for i in range(60_000):
            bag.write("/joint_states", JS, i * 1_000_000, raw[i // 100])
    start = time.process_time()
    js = read_joint_states(path, "/joint_states")
    ours = time.process_time() - start
    assert js.position.shape == (60_000, 7)
    np.testing.assert_array_equal(js.position[::100, 0], np.arange(0, 60_000, 100))
    start = time.process_time()
    with AnyReader([path]) as reader:
        for n, (connection, _, data) in enumerate(reader.messages()):
            reader.deserialize(data, connection.msgtype)
            if n + 1 == 6_000:
                break
    theirs = (time.process_time() - start) * 10  # per message, scaled to 60,000
    assert ours < theirs, f"60,000 JointStates: {ours:.2f} s here, rosbags {theirs:.2f} s"


def test_a_topic_of_trajectory_blocks_reads_as_one_row_per_point(tmp_path):
    """ride_sim's state and outputs: JointTrajectory blocks, a row per point stamped header +
    time_from_start (or bag time + time_from_start); a corrupt block is left out only on request."""
    from ride_sim.wire.blocks import StateOutputBlocks

    jt = "trajectory_msgs/msg/JointTrajectory"
    blocks = StateOutputBlocks(["body.z"], ["a", "b"], samples=4, rate_hz=1000.0)
    path = tmp_path / "bag"
    written = []
    with BagWriter(path) as bag:
        for k in range(10):
            block = blocks.add(k, [k], [-k], [2 * k], [k, 10 * k])
            written.append(block)
        written.append(blocks.flush())  # steps 8, 9
        for i, block in enumerate(b for b in written if b is not None):
            bag.write("/ride_sim/state", jt, block.stamp_ns + 5, block.state)
            bag.write("/ride_sim/outputs", jt, block.stamp_ns, block.outputs)
            if i == 1:
                bag.write("/ride_sim/state", jt, block.stamp_ns + 6, b"\x00\x01\x00\x00garbage")
    with BagReader(path) as reader:
        with pytest.raises(ConfigError, match="not a JointTrajectory block"):
            reader.read_joint_states("/ride_sim/state")
        state_stream = reader.iter_joint_states(["/ride_sim/state"], chunk_messages=2, skip_corrupt=True)
        state = [c for _t, c in state_stream]
        outputs = reader.read_joint_states("/ride_sim/outputs", stamps="bag")
    assert state_stream.left_out == {"/ride_sim/state": 1} and state_stream.messages == {"/ride_sim/state": 4}
    rows = np.concatenate([c.position for c in state])
    np.testing.assert_array_equal(rows[:, 0], np.arange(10))
    np.testing.assert_array_equal(np.concatenate([c.velocity for c in state])[:, 0], -np.arange(10))
    np.testing.assert_array_equal(np.concatenate([c.effort for c in state])[:, 0], 2 * np.arange(10))
    np.testing.assert_array_equal(np.round(np.concatenate([c.stamps_s for c in state]) * 1000), np.arange(10))
    assert outputs.names == ["a", "b"] and np.all(np.isnan(outputs.velocity))
    np.testing.assert_array_equal(outputs.position, np.column_stack([np.arange(10), 10 * np.arange(10)]))
    np.testing.assert_array_equal(np.round(outputs.stamps_s * 1000), np.arange(10))
