"""JointState messages for the bag tests, serialised with rosbags' own type store (exact CDR).

Imported by the bag tests and by the writer processes they start (with test/ on their path).
"""

from __future__ import annotations

import numpy as np

from ride_sim.bagio import default_typestore

JS = "sensor_msgs/msg/JointState"
TS = default_typestore()
T = TS.types


def joint_state(i: int, names=("z_body", "pitch", "roll"), *, frame_id="base", velocity=True, effort=True):
    k = len(names)
    return T[JS](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=i // 1000, nanosec=(i % 1000) * 1_000_000),
                                       frame_id=frame_id),
        name=list(names),
        position=np.arange(k) * 0.25 + i,
        velocity=np.arange(k) * -1.5 + 0.001 * i if velocity else np.zeros(0),
        effort=np.arange(k) * 3.0 - i if effort else np.zeros(0))


def cdr(msg, msgtype=JS) -> bytes:
    return bytes(TS.serialize_cdr(msg, msgtype))
