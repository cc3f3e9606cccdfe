"""Write, read and repair rosbag2 bags (version 9, MCAP or SQLite3) from raw CDR bytes, without rclpy.

:class:`BagWriter` is what the recorder node writes with; :class:`BagReader` is what analysis
reads with; :func:`repair` (``ride-sim bag repair BAG``) makes a bag whose writer was killed or
stopped by a full disk open again. They use rosbags' public API and the ``mcap`` library only,
so bags can be analysed on a machine without ROS 2.

Writing::

    with BagWriter("out/run1", storage="mcap") as bag:
        bag.write("/joint_states", "sensor_msgs/msg/JointState", stamp_ns, raw_cdr)

``raw_cdr`` must be the exact CDR message: the bytes a ``raw=True`` subscription receives, or
``typestore.serialize_cdr(...)``. ``rclpy.serialization.serialize_message`` can return a few
bytes more than the message here, and rosbags refuses such messages on reading. A write that
fails (a full disk) stops the bag and leaves what reached the disk readable
(:class:`BagWriteError`, see :mod:`ride_sim.bagio.writer`).

Reading::

    with BagReader("out/run1") as bag:
        bag.topics                                    # {name: TopicInfo(name, msgtype, count)}
        for m in bag.messages(["/joint_states"], raw=False):
            m.timestamp_ns, m.data.position           # deserialised with the rosbags typestore
        js = bag.read_joint_states("/joint_states")  # stamps_s, names, position, velocity, effort

Damaged bags (the writer was killed, a file was truncated or corrupted): ``BagReader(path)``
raises :class:`BagDamagedError` (a :class:`~ride_sim.core.errors.ConfigError`, one line) that says what
is wrong and carries ``counts`` (messages per topic that can still be read) and ``problems``.
``BagReader(path, salvage=True)`` opens the bag anyway and reads those messages; its
``complete`` is False and ``problems`` lists what was skipped. A writer that called
:meth:`BagWriter.flush` loses at most what it wrote after the last flush. :func:`repair`
rebuilds the bag on disk instead (metadata.yaml, the MCAP footer), as ``ros2 bag reindex`` does.

Standard messages (std_msgs, sensor_msgs, rosgraph_msgs, diagnostic_msgs, builtin_interfaces,
geometry_msgs, ...) deserialise with rosbags' own ROS 2 Kilted type store (identical to Jazzy
for these); other types are taken from the message definitions stored in the bag.

Implementation, in the package :mod:`ride_sim.bagio`: :mod:`~ride_sim.bagio.writer`,
:mod:`~ride_sim.bagio.reader`, :mod:`~ride_sim.bagio.salvage` (reading damaged files),
:mod:`~ride_sim.bagio.repair`, :mod:`~ride_sim.wire.joint_states` (the JointState fast path).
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
