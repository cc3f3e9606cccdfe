"""The co-simulation's topics: names, standard message types, units, field order.

Only standard message types are used, so a bag opens in any ROS 2 tool without this package.
Named arrays travel as sensor_msgs/JointState (a header with the sim-time stamp, names, and
parallel float64 arrays). The topic table of docs/USAGE.md is generated from :data:`TOPICS`.
"""

from __future__ import annotations

import array
from dataclasses import dataclass

import numpy as np

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class Topic:
    """One topic of the co-simulation: what it carries and who publishes it.

    Attributes:
        name: the topic name.
        msgtype: the ROS message type (``pkg/msg/Type``).
        publisher: the node that publishes it.
        content: what the message holds (units, stamps), for the docs table.
        latched: transient local: a late subscriber gets the last message.
        per_step: one message a step (the loop's measurement and command): in realtime the recorder
            reads it best effort (see ride_sim.ros.qos.recorder_qos).
    """

    name: str
    msgtype: str
    publisher: str
    content: str
    latched: bool = False
    #: one message a step (the loop's measurement and command): in realtime the recorder reads it
    #: best effort (see ride_sim.ros.qos.recorder_qos)
    per_step: bool = False

    @property
    def spec(self) -> str:
        """``name|type[|latched]``, the recorder's topic parameter format."""
        return f"{self.name}|{self.msgtype}" + ("|latched" if self.latched else "")


CLOCK = Topic(
    "/clock",
    "rosgraph_msgs/msg/Clock",
    "plant",
    "sim time t_k = k / rate of the step just taken; after every step, or every "
    "clock_period_steps steps (and after the last)",
)
ROAD = Topic(
    "/ride_sim/road",
    "trajectory_msgs/msg/JointTrajectory",
    "road",
    "a block of road_block_samples samples: stamp = t_k of the first; joint_names = contacts "
    "(model order); one point per sample: positions = road elevation z (m, up), velocities = "
    "dz/dt (m/s), time_from_start = its t_k minus the stamp; published ahead of the plant",
)
SENSORS = Topic(
    "/ride_sim/sensors",
    "sensor_msgs/msg/JointState",
    "plant",
    "stamp t_k; frame_id = the run's token; name = sensor signals (plant output names, e.g. "
    "body.z.acc); position = measured values in SI units (m, m/s, m/s^2, rad, rad/s, N); the only "
    "topic the controller reads",
    per_step=True,
)
COMMANDS = Topic(
    "/ride_sim/actuator/commands",
    "sensor_msgs/msg/JointState",
    "controller",
    "header = the header (stamp and token) of the measurement it answers; name = any of the "
    "model's actuators; effort = force (N), positive pushing the actuator's two points apart; "
    "what an actuator driver subscribes to",
    per_step=True,
)
STATE = Topic(
    "/ride_sim/state",
    "trajectory_msgs/msg/JointTrajectory",
    "plant",
    "a block of state_block_samples steps (the last may be shorter): stamp = t_k of the first; "
    "joint_names = DOFs (body.z, body.pitch, ...); one point per step: positions = displacement "
    "from static equilibrium (m or rad), velocities (m/s or rad/s), accelerations = absolute "
    "acceleration (m/s^2 or rad/s^2), time_from_start = its t_k minus the stamp",
)
OUTPUTS = Topic(
    "/ride_sim/outputs",
    "trajectory_msgs/msg/JointTrajectory",
    "plant",
    "blocks as /ride_sim/state: joint_names = every other plant output (link deflections and "
    "forces, tyre load ratios, named points, actuator force and stroke) then the inputs that "
    "acted (road.<contact>.z, road.<contact>.vz); positions = value (SI)",
)
DIAGNOSTICS = Topic(
    "/ride_sim/diagnostics",
    "diagnostic_msgs/msg/DiagnosticArray",
    "plant, road, controller",
    "stamp t_k; faults and events as they happen (command source, watchdog, rejected "
    "commands, road gaps) and the run summary at the end (counts, deadline misses, latency); "
    "at t_n each node's summary (ride_sim/NODE/summary: node, counts = messages it published "
    "per topic), what the recorder waits for",
)
RUN_CONFIG = Topic(
    "/ride_sim/run_config",
    "std_msgs/msg/String",
    "plant",
    "YAML of the whole resolved run configuration (model, road, controller, parameters, "
    "software version); latched (transient local); no stamp (std_msgs/String has none)",
    latched=True,
)

TOPICS = (CLOCK, ROAD, SENSORS, COMMANDS, STATE, OUTPUTS, DIAGNOSTICS, RUN_CONFIG)


def stamp_to_ns(stamp) -> int:
    """A ROS ``builtin_interfaces/Time`` (sec, nanosec) as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def set_stamp(stamp, ns: int) -> None:
    """Write integer nanoseconds ``ns`` into a ROS ``builtin_interfaces/Time`` in place."""
    stamp.sec, stamp.nanosec = divmod(int(ns), NS_PER_S)


def float_array(values: np.ndarray) -> array.array:
    """A float64 sequence field value without a per-element Python check."""
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


def as_numpy(field) -> np.ndarray:
    """A float64 sequence field as a numpy array (no copy for array.array)."""
    if isinstance(field, array.array):
        return np.frombuffer(field, dtype=np.float64) if len(field) else np.zeros(0)
    return np.asarray(field, dtype=np.float64)


def outputs_topic_names(model) -> list[str]:
    """The names on the outputs topic: plant outputs that are not DOF states, then the inputs."""
    dof = {f"{d}.{q}" for d in model.dof_names for q in ("pos", "vel", "acc")}
    names = [n for n in model.output_names if n not in dof]
    return names + [n for n in model.input_names if n.startswith("road.")]


def markdown_table() -> str:
    """The topics as a Markdown table (topic, type, publisher, content), for the docs."""
    rows = ["| topic | type | published by | content |", "|---|---|---|---|"]
    for t in TOPICS:
        rows.append(f"| `{t.name}` | `{t.msgtype}` | {t.publisher} | {t.content} |")
    return "\n".join(rows)
