"""The hand-written CDR codec against rosbags' own serialisation (against rclpy's:
test/ros/ride_sim/wire/test_cdr.py)."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from ride_sim.wire.cdr import (JointStateDecoder, TrajectoryBlockDecoder, JointStateEncoder, RoadBlockEncoder, TrajectoryBlockEncoder, clock_cdr,
                           clock_stamp_ns, decode_road_block, decode_trajectory_block)

STORE = get_typestore(Stores.ROS2_KILTED if hasattr(Stores, "ROS2_KILTED") else Stores.LATEST)
JS = "sensor_msgs/msg/JointState"


def rosbags_joint_state(names, stamp_ns, position=(), velocity=(), effort=()):
    T = STORE.types
    msg = T[JS](header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
        sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=""), name=list(names),
        position=np.asarray(position, dtype=float), velocity=np.asarray(velocity, dtype=float),
        effort=np.asarray(effort, dtype=float))
    return bytes(STORE.serialize_cdr(msg, JS))


@pytest.mark.parametrize("names", [["wheel"], ["front", "rear"], ["body.z.acc", "seat.z.acc", "a", "bc", "def"]])
@pytest.mark.parametrize("fields", [("position",), ("position", "velocity"), ("position", "velocity", "effort"),
                                    ("effort",)])
def test_encoder_bytes_equal_rosbags_serialisation(names, fields):
    rng = np.random.default_rng(len(names) + len(fields))
    arrays = [rng.normal(size=len(names)) for _ in fields]
    stamp = 1_234_567_891_011
    got = JointStateEncoder(names, fields).encode(stamp, *arrays)
    expected = rosbags_joint_state(names, stamp, **dict(zip(fields, arrays)))
    assert got == expected


def big_endian_joint_state(names, stamp_ns, position=()):
    """A JointState in big-endian CDR (no velocity, no effort): what another DDS may send."""
    out, pos = bytearray(b"\x00\x00\x00\x00"), 0

    def put(fmt, *values):
        nonlocal pos
        size = struct.calcsize(fmt)
        pad = (-pos) % min(size, 8)
        out.extend(b"\x00" * pad + struct.pack(">" + fmt, *values))
        pos += pad + size

    def string(text):
        nonlocal pos
        put("I", len(text) + 1)
        out.extend(text.encode() + b"\x00")
        pos += len(text) + 1

    put("i", stamp_ns // 10**9)
    put("I", stamp_ns % 10**9)
    string("")
    put("I", len(names))
    for name in names:
        string(name)
    put("I", len(position))
    for value in position:
        put("d", value)
    put("I", 0)
    put("I", 0)
    return bytes(out)


def test_decoder_reads_a_message_of_a_remembered_length_but_another_layout_as_its_own():
    """The decoder remembers a layout by length; a message of the same length with other names,
    another frame_id, its values in another array, or the other byte order is read for what it is."""
    decoder = JointStateDecoder()
    first = rosbags_joint_state(["front", "rear"], 1_000, position=[1.0, 2.0])
    assert decoder.decode(first).names == ["front", "rear"]
    others = {
        "other names": (rosbags_joint_state(["alpha", "omega"], 2_000, position=[3.0, 4.0]),
                        ["alpha", "omega"], [3.0, 4.0], []),
        "values in effort": (rosbags_joint_state(["front", "rear"], 3_000, effort=[5.0, 6.0]),
                             ["front", "rear"], [], [5.0, 6.0]),
        "big-endian": (big_endian_joint_state(["front", "rear"], 4_000, [7.0, 8.0]), ["front", "rear"], [7.0, 8.0], []),
    }
    for why, (raw, names, position, effort) in others.items():
        assert len(raw) == len(first), why
        for _ in range(2):  # learnt, then read as known
            d = decoder.decode(raw)
            assert d.names == names, why
            np.testing.assert_array_equal(d.position, position, err_msg=why)
            np.testing.assert_array_equal(d.effort, effort, err_msg=why)
    again = decoder.decode(rosbags_joint_state(["front", "rear"], 5_000, position=[9.0, 10.0]))
    assert again.stamp_ns == 5_000 and again.names == ["front", "rear"]
    np.testing.assert_array_equal(again.position, [9.0, 10.0])
    tagged = JointStateEncoder(["front", "rear"], ("position",), frame_id="xy").encode(6_000, np.array([1.0, 2.0]))
    other_tag = JointStateEncoder(["front", "rear"], ("position",), frame_id="zw").encode(7_000, np.array([1.0, 2.0]))
    assert decoder.decode(tagged).frame_id == "xy" and decoder.decode(other_tag).frame_id == "zw"


def test_clock_round_trip_against_rosbags():
    T = STORE.types
    stamp = 98_765_432_100
    msg = T["rosgraph_msgs/msg/Clock"](clock=T["builtin_interfaces/msg/Time"](sec=98, nanosec=765_432_100))
    assert clock_cdr(stamp) == bytes(STORE.serialize_cdr(msg, "rosgraph_msgs/msg/Clock"))
    assert clock_stamp_ns(clock_cdr(stamp)) == stamp


JT = "trajectory_msgs/msg/JointTrajectory"


def rosbags_road_block(names, stamp_ns, offsets_ns, z, vz, big_endian=False):
    T = STORE.types
    points = [T["trajectory_msgs/msg/JointTrajectoryPoint"](
        positions=np.asarray(zi, dtype=float), velocities=np.asarray(vi, dtype=float), accelerations=np.zeros(0),
        effort=np.zeros(0), time_from_start=T["builtin_interfaces/msg/Duration"](sec=o // 10**9, nanosec=o % 10**9))
        for o, zi, vi in zip(offsets_ns, z, vz)]
    msg = T[JT](header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
        sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=""), joint_names=list(names), points=points)
    if big_endian:
        return bytes(STORE.serialize_cdr(msg, JT, little_endian=False))
    return bytes(STORE.serialize_cdr(msg, JT))


@pytest.mark.parametrize("names", [["wheel"], ["front", "rear"], ["fl", "front_right", "rl", "rr"]])
@pytest.mark.parametrize("samples", [1, 2, 7])
def test_road_block_bytes_equal_rosbags_serialisation_and_read_back(names, samples):
    rng = np.random.default_rng(len(names) * 10 + samples)
    z, vz = rng.normal(size=(samples, len(names))), rng.normal(size=(samples, len(names)))
    stamp = 3_000_000_001
    offsets = [i * 1_000_333 for i in range(samples)]  # not a whole number of microseconds: nanoseconds kept
    got = RoadBlockEncoder(names).encode(stamp, offsets, z, vz)
    assert got == rosbags_road_block(names, stamp, offsets, z, vz)
    for raw in (got, rosbags_road_block(names, stamp, offsets, z, vz, big_endian=True)):
        block = decode_road_block(raw)
        assert block.stamp_ns == stamp and block.names == names and block.offsets_ns == offsets
        np.testing.assert_array_equal(block.z, z)
        np.testing.assert_array_equal(block.vz, vz)


def test_road_block_decoder_refuses_points_that_do_not_fit_the_names():
    T = STORE.types
    point = T["trajectory_msgs/msg/JointTrajectoryPoint"](
        positions=np.zeros(1), velocities=np.zeros(2), accelerations=np.zeros(0), effort=np.zeros(0),
        time_from_start=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0))
    msg = T[JT](header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                                 frame_id=""), joint_names=["a", "b"], points=[point])
    with pytest.raises(ValueError):
        decode_road_block(bytes(STORE.serialize_cdr(msg, JT)))
    with pytest.raises((ValueError, struct.error)):
        decode_road_block(rosbags_road_block(["a"], 0, [0], [[1.0]], [[2.0]])[:-6])


def rosbags_block(names, stamp_ns, offsets_ns, arrays: dict, big_endian=False):
    T = STORE.types
    m = len(offsets_ns)
    def field(name, i):
        return np.asarray(arrays[name][i], dtype=float) if name in arrays else np.zeros(0)
    points = [T["trajectory_msgs/msg/JointTrajectoryPoint"](
        positions=field("positions", i), velocities=field("velocities", i), accelerations=field("accelerations", i),
        effort=np.zeros(0), time_from_start=T["builtin_interfaces/msg/Duration"](sec=o // 10**9, nanosec=o % 10**9))
        for i, o in zip(range(m), offsets_ns)]
    msg = T[JT](header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
        sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=""), joint_names=list(names), points=points)
    return bytes(STORE.serialize_cdr(msg, JT, little_endian=not big_endian))


@pytest.mark.parametrize("fields", [("positions",), ("positions", "velocities", "accelerations"),
                                    ("velocities", "accelerations")])
@pytest.mark.parametrize("names,samples", [(["body.z", "seat.z", "head.pitch"], 10), (["x"], 1), (["a", "bc"], 3)])
def test_trajectory_block_bytes_equal_rosbags_serialisation_and_read_back(fields, names, samples):
    rng = np.random.default_rng(samples)
    arrays = {f: rng.normal(size=(samples, len(names))) for f in fields}
    stamp, offsets = 12_000_000_007, [i * 999_999 for i in range(samples)]
    got = TrajectoryBlockEncoder(names, fields).encode(stamp, offsets, *(arrays[f] for f in fields))
    assert got == rosbags_block(names, stamp, offsets, arrays)
    for raw in (got, rosbags_block(names, stamp, offsets, arrays, big_endian=True)):
        block = decode_trajectory_block(raw)
        assert block.stamp_ns == stamp and block.names == names and block.offsets_ns == offsets
        for f in ("positions", "velocities", "accelerations"):
            if f in fields:
                np.testing.assert_array_equal(getattr(block, f), arrays[f])
            else:
                assert getattr(block, f) is None


def test_trajectory_block_points_must_fill_the_same_arrays():
    T = STORE.types
    def point(velocities):
        return T["trajectory_msgs/msg/JointTrajectoryPoint"](
            positions=np.zeros(1), velocities=np.zeros(velocities), accelerations=np.zeros(0), effort=np.zeros(0),
            time_from_start=T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0))
    msg = T[JT](header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=0, nanosec=0),
                                                 frame_id=""), joint_names=["a"], points=[point(1), point(0)])
    with pytest.raises(ValueError, match="other arrays"):
        decode_trajectory_block(bytes(STORE.serialize_cdr(msg, JT)))


def _same_block(a, b):
    assert (a.stamp_ns, a.names, a.offsets_ns) == (b.stamp_ns, b.names, b.offsets_ns)
    for f in ("positions", "velocities", "accelerations"):
        x, y = getattr(a, f), getattr(b, f)
        assert (x is None) == (y is None)
        if x is not None:
            np.testing.assert_array_equal(x, y)


def test_block_decoder_with_a_memory_reads_what_decode_trajectory_block_reads():
    """The known-layout path equals the careful one on a stream of blocks (new stamps, values and
    offsets each time, a negative second too), and anything that differs in its structure (other
    names of the same length, another serialiser, a corrupt count) goes the careful way."""
    rng = np.random.default_rng(5)
    decoder = TrajectoryBlockDecoder()
    fields = ("positions", "velocities", "accelerations")
    enc = TrajectoryBlockEncoder(["body.z", "seat.z"], fields)
    for _ in range(20):
        arrays = [rng.normal(size=(4, 2)) for _ in fields]
        offsets = [int(x) for x in rng.integers(-3 * 10**9, 3 * 10**9, 4)]
        raw = enc.encode(int(rng.integers(0, 10**12)), offsets, *arrays)
        _same_block(decoder.decode(raw), decode_trajectory_block(raw))
    assert len(decoder._known) == 1
    # same length, other names: not the known layout
    other = TrajectoryBlockEncoder(["body.x", "seat.z"], fields).encode(5, [0, 1, 2, 3], *arrays)
    assert len(other) == len(raw)
    _same_block(decoder.decode(other), decode_trajectory_block(other))
    assert decoder.decode(other).names == ["body.x", "seat.z"]
    # rosbags' bytes (little and big endian) and a road block
    road = {"positions": rng.normal(size=(3, 2)), "velocities": rng.normal(size=(3, 2))}
    for big in (False, True):
        theirs = rosbags_block(["fl", "fr"], 7, [0, 5, 10], road, big_endian=big)
        _same_block(decoder.decode(theirs), decode_trajectory_block(theirs))
        block = decode_road_block(theirs, decoder)
        np.testing.assert_array_equal(block.z, road["positions"])
    # a corrupt point count, after its layout is known: refused as before
    bad = bytearray(raw)
    pos = bytes(raw).index(struct.pack("<I", 4), 40)  # the point count after the names
    bad[pos:pos + 4] = struct.pack("<I", 40)
    with pytest.raises((ValueError, struct.error)):
        decoder.decode(bytes(bad))
