"""The co-simulation's topics: names, standard message types, units, field order.

Only standard message types are used, so a bag opens in any ROS 2 tool without this package.
Named arrays travel as sensor_msgs/JointState (a header with the sim-time stamp, names, and
parallel float64 arrays). The topic table of docs/USAGE.md is generated from :data:`TOPICS`.

Namespaces (docs/USAGE.md, "Several vehicles in one domain"): a node creates its endpoints with
:attr:`Topic.relative`, so ``--ros-args -r __ns:=/car1`` puts them under ``/car1``
(``/car1/ride_sim/sensors``). ``/clock`` stays absolute, as rclpy's time source reads it: a
namespaced run remaps it for every node (``-r /clock:=clock``, giving ``/car1/clock``).
:attr:`Topic.name` is the name in the root namespace; it is the name in a bag (the recorder
stores each topic under its name relative to its own namespace, :func:`bag_name`) and the key of
every node's message counts, so a bag of a namespaced run reads as any other.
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
        name: the topic's name in the root namespace, absolute (``/ride_sim/sensors``): the name
            in a bag and in the nodes' message counts.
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
    def relative(self) -> str:
        """The name a node creates its endpoint with, relative to the node's namespace.

        ``ride_sim/sensors``; ``/clock`` stays absolute by ROS convention (a namespaced run
        remaps it).
        """
        return self.name if self.name == CLOCK_NAME else self.name.lstrip("/")

    @property
    def spec(self) -> str:
        """``name|type[|latched]`` with the relative name: the recorder's topic parameter format."""
        return f"{self.relative}|{self.msgtype}" + ("|latched" if self.latched else "")


CLOCK_NAME = "/clock"


CLOCK = Topic(
    CLOCK_NAME,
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


def bag_name(resolved: str, namespace: str) -> str:
    """The name a topic is recorded under: ``resolved`` relative to ``namespace``, made absolute.

    Args:
        resolved: The fully resolved topic name (``/car1/ride_sim/sensors``).
        namespace: The recording node's namespace (``/car1``; ``/`` for the root).

    Returns:
        ``/ride_sim/sensors`` for ``/car1/ride_sim/sensors`` in ``/car1`` (and ``/clock`` for
        ``/car1/clock``); a name outside the namespace (``/rosout``) as it is.
    """
    prefix = namespace.rstrip("/") + "/"
    if prefix != "/" and resolved.startswith(prefix):
        return "/" + resolved[len(prefix):]
    return resolved


def check_namespace(text: str, *, key: str = "namespace") -> str:
    """A run's namespace as ROS names it: ``car1`` or ``/car1`` is ``/car1``, ``''`` the root.

    Args:
        text: The namespace given (tokens of letters, digits and ``_``, not starting with a
            digit, separated by ``/``).
        key: The option or parameter it came from, for the error.

    Returns:
        The absolute namespace without a trailing ``/`` (``/`` for the root).

    Raises:
        ConfigError: Not a valid ROS namespace, naming ``key`` and the value.
    """
    from ride_sim.core.errors import ConfigError

    tokens = text.strip().strip("/").split("/") if text.strip().strip("/") else []
    for token in tokens:
        ok = bool(token) and not token[0].isdigit() and all(
            c == "_" or (c.isascii() and c.isalnum()) for c in token)
        if not ok or "__" in token:
            raise ConfigError(f"'{text}' is not a ROS namespace (names of letters, digits and _, "
                              "not starting with a digit, separated by /, e.g. car1)",
                              source="argument", key=key)
    return "/" + "/".join(tokens)


def namespace_ros_args(namespace: str) -> list[str]:
    """The ``--ros-args`` remaps that put a node of a run in ``namespace`` (``/car1``).

    Every topic of the table is relative, so ``__ns`` moves it; ``/clock`` is absolute (rclpy's
    time source reads ``/clock``) and is remapped to ``<namespace>/clock``, so that two
    sim-time runs in one domain keep their clocks apart. Empty for the root namespace.
    """
    if namespace in ("", "/"):
        return []
    return ["-r", f"__ns:={namespace}", "-r", f"{CLOCK_NAME}:={namespace}{CLOCK_NAME}"]


def qualified_node_name(name: str, namespace: str) -> str:
    """A node name as a fully qualified one: a relative name (``road``) is in ``namespace``.

    Args:
        name: ``''`` (kept: "any node"), a fully qualified name (``/road``, kept) or a relative
            one (``road``).
        namespace: The asking node's namespace (``/car1``; ``/`` for the root).

    Returns:
        ``/car1/road`` for ``road`` in ``/car1``, ``/road`` in the root.
    """
    name = name.strip()
    if not name or name.startswith("/"):
        return name
    return namespace.rstrip("/") + "/" + name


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
