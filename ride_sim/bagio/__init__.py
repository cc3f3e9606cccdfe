"""Write, read and repair rosbag2 bags (version 9, MCAP or SQLite3) from raw CDR, without rclpy.

:class:`BagWriter` is what the recorder node writes with; :class:`BagReader` is what analysis
reads with; :func:`repair` (``ride-sim bag repair BAG``) makes a bag whose writer was killed or
stopped by a full disk open again. Only rosbags' public API and the ``mcap`` library are used,
so bags can be analysed on a machine without ROS 2.

Writing::

    with BagWriter("out/run1", storage="mcap") as bag:
        bag.write("/joint_states", "sensor_msgs/msg/JointState", stamp_ns, raw_cdr)

``raw_cdr`` must be the exact CDR message: the bytes a ``raw=True`` subscription receives, or
``typestore.serialize_cdr(...)`` (``rclpy.serialization.serialize_message`` can return a few
bytes more, which rosbags refuses on reading). A write that fails stops the bag and leaves what
reached the disk readable (:class:`BagWriteError`).

Reading::

    with BagReader("out/run1") as bag:
        bag.topics                                    # {name: TopicInfo(name, msgtype, count)}
        for m in bag.messages(["/joint_states"], raw=False):
            m.timestamp_ns, m.data.position           # deserialised with the rosbags typestore
        js = bag.read_joint_states("/joint_states")  # stamps_s, names, position, velocity, effort

A damaged bag raises :class:`BagDamagedError` (a ConfigError, one line, with ``counts`` and
``problems``); ``BagReader(path, salvage=True)`` reads what is sound. How damaged bags are read
and which type store decodes what: bench/DESIGN_NOTES.md, "ride_sim.bagio: damaged bags and
type stores".
"""

from ride_sim.wire.joint_states import JOINT_STATE, JointStates, decode_joint_states
from ride_sim.bagio.reader import (
    BagDamagedError,
    BagMessage,
    BagReader,
    TopicInfo,
    read_joint_states,
)
from ride_sim.bagio.repair import RepairResult, ensure_bag_readable, repair
from ride_sim.bagio.typestore import default_typestore
from ride_sim.bagio.writer import RESERVE_NAME, STORAGES, BagWriteError, BagWriter

__all__ = [
    "JOINT_STATE",
    "RESERVE_NAME",
    "STORAGES",
    "BagDamagedError",
    "BagMessage",
    "BagReader",
    "BagWriteError",
    "BagWriter",
    "JointStates",
    "RepairResult",
    "TopicInfo",
    "decode_joint_states",
    "default_typestore",
    "ensure_bag_readable",
    "read_joint_states",
    "repair",
]
