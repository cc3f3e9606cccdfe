"""The hand-written CDR codec against rclpy's own serialisation (against rosbags':
test/ride_sim/wire/test_cdr.py)."""

from __future__ import annotations

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from ride_sim.wire.cdr import JointStateDecoder, JointStateEncoder


def test_decoder_reads_rclpy_serialised_messages():
    msg = JointState(name=["front", "rear"], position=[0.1, -0.2], velocity=[1.5, 2.5])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345_000_000
    d = JointStateDecoder().decode(serialize_message(msg))
    assert d.stamp_ns == 12_345_000_000 and list(d.names) == ["front", "rear"]
    np.testing.assert_array_equal(d.position, [0.1, -0.2])
    np.testing.assert_array_equal(d.velocity, [1.5, 2.5])
    assert len(d.effort) == 0


def test_rclpy_reads_the_encoders_bytes():
    raw = JointStateEncoder(["front", "rear"], ("position", "effort"), frame_id="tok").encode(
        12_345_000_000, np.array([0.1, -0.2]), np.array([3.0, -4.5]))
    msg = deserialize_message(raw, JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345_000_000) and msg.header.frame_id == "tok"
    assert list(msg.name) == ["front", "rear"] and list(msg.velocity) == []
    np.testing.assert_array_equal(msg.position, [0.1, -0.2])
    np.testing.assert_array_equal(msg.effort, [3.0, -4.5])
