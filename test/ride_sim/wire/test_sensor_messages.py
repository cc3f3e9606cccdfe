"""ride_sim.wire.sensor_messages: plant outputs to measurement messages (decoded back, no ROS)."""

from __future__ import annotations

import numpy as np

from ride_sim.core.simtime import stamp_ns
from ride_sim.wire.cdr import JointStateDecoder
from ride_sim.wire.sensor_messages import SensorMessages

OUTPUTS = ["a", "b", "c"]


class Doubling:
    """A sensor stage that doubles every reading."""

    def apply(self, values):
        return 2.0 * np.asarray(values)


def test_the_message_holds_the_named_outputs_stamped_with_the_step_and_the_token():
    sensors = SensorMessages(OUTPUTS.index, ["c", "a"], None, "tok", 1000.0)
    raw = sensors.encode(7, np.array([1.0, 2.0, 3.0]))
    assert sensors.last == raw
    msg = JointStateDecoder().decode(raw)
    assert list(msg.names) == ["c", "a"] and list(msg.position) == [3.0, 1.0]
    assert msg.stamp_ns == stamp_ns(7, 1000.0) and msg.frame_id == "tok"


def test_the_sensor_stage_is_applied_to_the_readings():
    sensors = SensorMessages(OUTPUTS.index, ["b"], Doubling(), "tok", 100.0)
    msg = JointStateDecoder().decode(sensors.encode(0, np.array([1.0, 2.0, 3.0])))
    assert list(msg.position) == [4.0]
    sensors.mark_sent(12.5)
    assert sensors.sent_wall == 12.5
