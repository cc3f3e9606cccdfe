"""Generic recorder node: subscribes to topics raw and writes the exact CDR bytes to a bag.

Run it as a process::

    python -m ride_sim.ros.recorder --ros-args -p bag:=out/run1 \\
        -p "topics:=['/joint_states|sensor_msgs/msg/JointState', '/run_config|std_msgs/msg/String|latched']"

Parameters (ROS):

``bag`` (string, required)
    bag folder to create (refused if it exists, unless ``overwrite:=true``).
``topics`` (string array, required)
    ``"TOPIC|pkg/msg/Type"`` or ``"TOPIC|pkg/msg/Type|latched"``; latched topics are
    subscribed transient-local (:data:`~ride_sim.ros.qos.LATCHED_QOS`), the others with
    :data:`~ride_sim.ros.qos.STREAM_QOS` (reliable). Relative names are resolved in the node's
    namespace.
``storage`` (``mcap`` | ``sqlite3``, default ``mcap``), ``overwrite`` (bool, false).
``stamp`` (``header`` | ``receive``, default ``header``)
    bag time of each message. ``header``: ``header.stamp`` for types whose first field is a
    std_msgs/Header (in ride_sim: sim time, exactly the step the message belongs to, however
    late it was received); other types get the receive time. ``receive``: receive time for
    every message (what ``ros2 bag record`` does). Receive time is the node clock, so in a
    sim-time run pass ``use_sim_time:=true`` (and publish /clock) to keep one time base.
``executor`` (``events`` | ``single``, default ``events``), ``flush_period_s`` (1.0: data is on
disk at most this old if the recorder is killed hard), ``status_period_s`` (0.2),
``duration_s`` (0: until SIGINT/SIGTERM), ``sched_fifo_priority`` (0: normal scheduling; 1-99:
SCHED_FIFO for every thread; ``ride-sim run`` puts it just below the plant and controller in
realtime mode, see ``RunConfig.priority_of``).

While recording, the node publishes ``~/status`` (diagnostic_msgs/msg/DiagnosticStatus,
latched): ``message`` is ``recording`` or ``closed``, ``values`` holds ``bag`` and one
``TOPIC -> count`` pair per topic (:func:`counts_from_status` reads it). On SIGINT or SIGTERM it
stops taking new work, drains what the middleware already holds, finalises the bag, publishes
the final status and prints one JSON line ``{"bag": ..., "counts": {...}, ...}`` on stdout
(:func:`summary_from_output` reads it), then exits 0.
"""

from __future__ import annotations

import json
import struct
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import NamedTuple

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..bags import STORAGES, BagWriter
from ..errors import ConfigError, one_line
from . import runtime
from .qos import LATCHED_QOS, STREAM_QOS, to_rosbags_qos

STAMPS = ("header", "receive")
STATUS_TYPE = "diagnostic_msgs/msg/DiagnosticStatus"

_STAMP_LE = struct.Struct("<iI")
_STAMP_BE = struct.Struct(">iI")


class TopicSpec(NamedTuple):
    name: str
    msgtype: str
    latched: bool = False

    def format(self) -> str:
        return f"{self.name}|{self.msgtype}" + ("|latched" if self.latched else "")


def parse_topic_spec(text: str) -> TopicSpec:
    """``"TOPIC|pkg/msg/Type"`` or ``"TOPIC|pkg/msg/Type|latched"``."""
    parts = [p.strip() for p in text.split("|")]
    if len(parts) not in (2, 3) or not parts[0] or not parts[1] or (len(parts) == 3 and parts[2] != "latched"):
        raise ConfigError(f"expected 'TOPIC|pkg/msg/Type' or 'TOPIC|pkg/msg/Type|latched', got '{text}'",
                          source="parameter", key="topics")
    return TopicSpec(parts[0], parts[1], len(parts) == 3)


def _as_spec(item) -> TopicSpec:
    if isinstance(item, TopicSpec):
        return item
    if isinstance(item, str):
        return parse_topic_spec(item)
    if isinstance(item, (tuple, list)) and len(item) in (2, 3):
        return TopicSpec(str(item[0]), str(item[1]), bool(item[2]) if len(item) == 3 else False)
    raise ConfigError(f"cannot use {item!r} as a topic (name, msgtype[, latched])", source="argument", key="topics")


def _has_header(msg_class) -> bool:
    """Whether the CDR bytes start with a stamp: a std_msgs/Header, or a builtin_interfaces/Time
    as the first field (rosgraph_msgs/Clock): both put sec, nanosec at byte 4."""
    fields = msg_class.get_fields_and_field_types()
    first = next(iter(fields.items()), None)
    return first is not None and first[1] in ("std_msgs/Header", "std_msgs/msg/Header", "builtin_interfaces/Time",
                                               "builtin_interfaces/msg/Time")


class RecorderNode(Node):
    """Records ``topics`` [(name, msgtype) or (name, msgtype, latched) or "name|type[|latched]"].

    Every message is written as the exact CDR bytes received (``raw=True`` subscription).
    ``counts`` / :meth:`recorded` tell how many were recorded; :meth:`close` finalises the bag.
    """

    def __init__(self, topics: Sequence, bag_path: str | Path, storage: str = "mcap", *,
                 node_name: str = "recorder", context=None, stamp: str = "header",
                 overwrite: bool = False, flush_period_s: float = 1.0, status_period_s: float = 0.2,
                 parameter_overrides: Sequence[Parameter] | None = None, **node_kwargs):
        super().__init__(node_name, context=context, parameter_overrides=parameter_overrides, **node_kwargs)
        specs = [_as_spec(t) for t in topics]
        if not specs:
            raise ConfigError("no topics to record", source="parameter", key="topics")
        if stamp not in STAMPS:
            raise ConfigError(f"unknown stamp '{stamp}' (choose from {', '.join(STAMPS)})",
                              source="parameter", key="stamp")
        self.stamp = stamp
        self.bag_path = Path(bag_path)
        self.error: str | None = None
        self.clamped_stamps = 0
        self._counts: dict[str, int] = {}
        # Check every topic before the bag folder exists, so a mistake leaves nothing behind.
        planned = []
        for spec in specs:
            name = self.resolve_topic_name(spec.name)
            if any(p[0] == name for p in planned):
                raise ConfigError(f"topic '{name}' listed twice", source="parameter", key="topics")
            cls = runtime.message_class(spec.msgtype)
            msgtype = spec.msgtype if spec.msgtype.count("/") == 2 else spec.msgtype.replace("/", "/msg/", 1)
            planned.append((name, msgtype, cls, LATCHED_QOS if spec.latched else STREAM_QOS))
        self._bag = BagWriter(self.bag_path, storage, overwrite=overwrite)
        self._subscriptions = []
        try:
            for name, msgtype, cls, qos in planned:
                self._bag.add_topic(name, msgtype, qos=to_rosbags_qos(qos))
                self._counts[name] = 0
                callback = self._make_callback(name, msgtype, self.stamp == "header" and _has_header(cls))
                self._subscriptions.append(self.create_subscription(cls, name, callback, qos, raw=True))
        except BaseException:
            self._bag.close()
            raise
        self.topics = list(self._counts)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._status_pub = self.create_publisher(_status_class(), "~/status", LATCHED_QOS)
        self._status_sent: tuple | None = None
        self._status_timer = self.create_timer(status_period_s, self._publish_status, clock=steady)
        self._flush_timer = (self.create_timer(flush_period_s, self._flush, clock=steady)
                             if flush_period_s > 0 else None)
        self.closed = False
        self._publish_status()

    # -- recording -----------------------------------------------------------------------------
    def _make_callback(self, topic: str, msgtype: str, header: bool):
        write = self._bag.write
        counts = self._counts
        clock = self.get_clock()

        def on_message(raw: bytes) -> None:
            if self.closed:
                return
            if header and len(raw) >= 12:
                sec, nsec = (_STAMP_LE if raw[1] == 1 else _STAMP_BE).unpack_from(raw, 4)
                stamp_ns = sec * 1_000_000_000 + nsec
                if stamp_ns < 0:
                    self.clamped_stamps += 1
                    stamp_ns = 0
            else:
                stamp_ns = clock.now().nanoseconds
            try:
                write(topic, msgtype, stamp_ns, raw)
            except Exception as exc:  # noqa: BLE001 - a disk error must stop the recording
                if self.error is None:
                    self.error = f"writing {topic}: {one_line(exc)}"
                    self.get_logger().error(self.error)
                return
            counts[topic] += 1

        return on_message

    @property
    def counts(self) -> dict[str, int]:
        """Messages recorded per topic (resolved names)."""
        return dict(self._counts)

    def recorded(self, topic: str) -> int:
        """How many messages of ``topic`` are in the bag so far."""
        name = topic if topic in self._counts else self.resolve_topic_name(topic)
        if name not in self._counts:
            raise ConfigError(f"not recording '{topic}' (recording: {', '.join(self._counts)})", source="argument")
        return self._counts[name]

    @property
    def total(self) -> int:
        return sum(self._counts.values())

    def _flush(self) -> None:
        if not self.closed:
            try:
                self._bag.flush()
            except Exception as exc:  # noqa: BLE001
                self.error = self.error or f"flushing: {one_line(exc)}"

    def _publish_status(self, force: bool = False) -> None:
        state = "closed" if self.closed else "recording"
        key = (state, tuple(self._counts.values()), self.error)
        if not force and key == self._status_sent:
            return
        self._status_sent = key
        self._status_pub.publish(make_status(self.get_name(), state, self.bag_path, self._counts, self.error))

    def close(self) -> dict[str, int]:
        """Stop recording and finalise the bag; returns the counts. Safe to call twice."""
        if not self.closed:
            self.closed = True
            for timer in (self._status_timer, self._flush_timer):
                if timer is not None:
                    timer.cancel()
            self._bag.close()
            self._publish_status(force=True)
        return self.counts

    def destroy_node(self) -> None:
        try:
            self.close()
        finally:
            super().destroy_node()


def _status_class():
    from diagnostic_msgs.msg import DiagnosticStatus

    return DiagnosticStatus


def make_status(node_name: str, state: str, bag_path, counts: Mapping[str, int], error: str | None = None):
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    status = DiagnosticStatus()
    status.level = DiagnosticStatus.ERROR if error else DiagnosticStatus.OK
    status.name = node_name
    status.message = state if not error else f"{state}: {error}"
    status.hardware_id = "ride_sim"
    status.values = [KeyValue(key="bag", value=str(bag_path))] + [
        KeyValue(key=topic, value=str(count)) for topic, count in counts.items()]
    return status


def counts_from_status(status) -> dict[str, int]:
    """{topic: count} from a recorder's ``~/status`` message (any object with ``.values``)."""
    return {kv.key: int(kv.value) for kv in status.values if kv.key.startswith("/")}


def summary_from_output(stdout: str) -> dict:
    """The recorder's closing JSON line (``{"bag", "counts", "storage", ...}``) from its stdout."""
    for line in reversed(stdout.strip().splitlines()):
        line = line.strip()
        if line.startswith("{") and '"counts"' in line:
            return json.loads(line)
    raise ConfigError("the recorder printed no summary (did it finish?)", source="recorder")


def _drain(executor, node: RecorderNode, *, quiet_s: float = 0.15, limit_s: float = 2.0) -> None:
    """Take what the middleware already holds: spin until no message came for ``quiet_s``."""
    end = time.monotonic() + limit_s
    last_total, last_change = node.total, time.monotonic()
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)
        now = time.monotonic()
        if node.total != last_total:
            last_total, last_change = node.total, now
        elif now - last_change >= quiet_s:
            return


def _declare(node: Node) -> dict:
    from rcl_interfaces.msg import ParameterDescriptor

    from rclpy.exceptions import InvalidParameterTypeException, ParameterUninitializedException

    def declare(name: str, default, description: str, ptype=None):
        try:
            node.declare_parameter(name, default if ptype is None else ptype,
                                   ParameterDescriptor(description=description))
            value = node.get_parameter(name).value
        except ParameterUninitializedException:
            return default
        except InvalidParameterTypeException:
            kind = "a string array like \"['/t|pkg/msg/Type']\"" if ptype is not None else f"a {type(default).__name__}"
            raise ConfigError(f"expected {kind}", source="parameter", key=name) from None
        return default if value is None else value

    return {
        "bag": declare("bag", "", "bag folder to create"),
        "topics": declare("topics", None, "'TOPIC|pkg/msg/Type[|latched]' entries", Parameter.Type.STRING_ARRAY),
        "storage": declare("storage", "mcap", "mcap or sqlite3"),
        "overwrite": declare("overwrite", False, "replace an existing bag folder"),
        "stamp": declare("stamp", "header", "header or receive"),
        "executor": declare("executor", "events", "events or single"),
        "flush_period_s": declare("flush_period_s", 1.0, "flush the bag this often (0: never)"),
        "status_period_s": declare("status_period_s", 0.2, "publish ~/status at most this often"),
        "duration_s": declare("duration_s", 0.0, "stop after this long (0: until a signal)"),
        # not "realtime_priority": that run parameter (the plant's) is in the same parameter files
        "sched_fifo_priority": declare("sched_fifo_priority", 0, "SCHED_FIFO priority, all threads (0: normal)"),
    }


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m ride_sim.ros.recorder --ros-args -p bag:=DIR -p topics:=[...]``."""
    argv = list(sys.argv if args is None else args)
    # no blas.limit_threads here, unlike the nodes: the recorder does no numerics, and importing
    # numpy and scipy first delayed its start enough that, under load, the plant's /clock
    # writer then matched neither the recorder nor the road for 60 s (seen in 3 parallel test
    # runs and 1 serial one with that import, in none of 3 without; the cause inside the
    # middleware was not found)
    context, stop, _rest = runtime.init(argv)
    node = None
    started = time.monotonic()
    try:
        # A bare node reads the parameters; the recorder itself is created with the values.
        probe = Node("recorder", context=context, automatically_declare_parameters_from_overrides=False)
        try:
            params = _declare(probe)
            name = probe.get_name()
            namespace = probe.get_namespace()
        finally:
            probe.destroy_node()
        if not params["bag"]:
            raise ConfigError("missing (give -p bag:=DIR)", source="parameter", key="bag")
        if not params["topics"]:
            raise ConfigError("missing (give -p \"topics:=['/t|pkg/msg/Type']\")", source="parameter", key="topics")
        fifo = params["sched_fifo_priority"]
        if isinstance(fifo, bool) or not isinstance(fifo, int) or not 0 <= fifo <= 99:
            raise ConfigError(f"must be a whole number 0-99 (0: normal scheduling), got {fifo!r}",
                              source="parameter", key="sched_fifo_priority")
        if params["storage"] not in STORAGES:
            raise ConfigError(f"unknown storage '{params['storage']}' (choose from {', '.join(STORAGES)})",
                              source="parameter", key="storage")
        node = RecorderNode(
            list(params["topics"]), params["bag"], params["storage"], node_name=name, namespace=namespace,
            context=context, stamp=params["stamp"], overwrite=bool(params["overwrite"]),
            flush_period_s=float(params["flush_period_s"]), status_period_s=float(params["status_period_s"]),
            automatically_declare_parameters_from_overrides=True)
        executor = runtime.make_executor(params["executor"], context)
        executor.add_node(node)
        why = runtime.realtime_priority(int(params["sched_fifo_priority"]))
        if why:
            node.get_logger().warning(why)
        duration_s = float(params["duration_s"])
        runtime.spin_until(executor, stop, lambda: node.error is not None,
                           deadline_s=duration_s if duration_s > 0 else None)
        _drain(executor, node)
        counts = node.close()
        executor.spin_once(timeout_sec=0.05)  # let the final status go out
        print(json.dumps({
            "bag": str(node.bag_path), "storage": params["storage"], "counts": counts,
            "stopped_by": stop.signal_name or ("duration" if duration_s > 0 else None),
            "error": node.error, "clamped_stamps": node.clamped_stamps,
            "elapsed_s": round(time.monotonic() - started, 3)}), flush=True)
        return 1 if node.error else 0
    except ConfigError as exc:
        print(f"recorder: error: {one_line(exc)}", file=sys.stderr, flush=True)
        return 2
    finally:
        runtime.shutdown(context, *(n for n in (node,) if n is not None))
        stop.restore()


if __name__ == "__main__":
    sys.exit(main())
