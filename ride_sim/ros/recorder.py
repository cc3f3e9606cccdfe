"""Recorder node: subscribes to topics raw and writes the exact CDR bytes to a rosbag2 bag.

As a ROS 2 user runs it, with nothing but the run's parameter file::

    ros2 run ride_sim recorder --ros-args --params-file config/run/default.yaml

it records ride_sim's whole topic table into a new folder ``ride_sim_YYYY_MM_DD-HH_MM_SS``
(like ``ros2 bag record``) and exits by itself once the run has ended. Its parameters
(:data:`ride_sim.core.parameters.RECORDER`, ``--help`` lists them) come from the file's
``recorder:`` section or ``-p NAME:=VALUE``; the run parameters of the ``/**`` section are
tolerated (it reads only ``executor`` and ``mode``).

``topics``: plain names take their type from the topic table
(:data:`ride_sim.wire.topics.TOPICS`) or, for other names, from the first publisher that
appears in the graph (its QoS is matched: transient-local and best-effort publishers too).
Names are resolved as any node's are (relative ones in the recorder's namespace, remaps
applied); a topic is stored in the bag under its name relative to the recorder's namespace
(:func:`ride_sim.wire.topics.bag_name`): ``/car1/ride_sim/sensors`` recorded in ``/car1`` is
``/ride_sim/sensors`` in the bag, as in a run without a namespace, and the namespace is in the
bag's metadata (custom_data :data:`~ride_sim.bagio.layout.NAMESPACE_KEY`). Counts, the status
and the summary use those bag names too.
``"TOPIC|pkg/msg/Type"`` and ``"TOPIC|pkg/msg/Type|latched"`` name the type themselves. Latched
topics are subscribed transient-local (:data:`~ride_sim.ros.qos.LATCHED_QOS`), the others with
:data:`~ride_sim.ros.qos.STREAM_QOS` (reliable, keep-all).

``take_period_s``: how the messages are taken from the middleware. With a period (default 5 ms)
a timer takes every message that has arrived, all topics, in one batch: the recorder's thread
wakes this often instead of once per message, which in lockstep is most of what a message costs
it (bench/DESIGN_NOTES.md, "Lockstep: what a message costs, and the recorder's batched takes").
A message waits at most that long in
the middleware's queue, which holds it (reliable, keep-all): nothing is lost, the bag is the
same. 0 takes each message as it arrives (a callback per message in the executor).

``stamp`` (``header`` | ``receive``): bag time of each message. ``header``: ``header.stamp`` for
types whose first field is a std_msgs/Header (in ride_sim: sim time, exactly the step the message
belongs to, however late it was received); other types get the receive time. ``receive``: receive
time for every message (what ``ros2 bag record`` does). Receive time is the node clock, so in a
sim-time run pass ``use_sim_time:=true`` (and publish /clock) to keep one time base. With a
``take_period_s`` the receive time is when the batch was taken (at most that period later).

**End of the run** (``exit_at_run_end``): the plant publishes its summary on
/ride_sim/diagnostics at its end (a DiagnosticStatus named :data:`RUN_END_STATUS`, message
``finished``, with a ``counts`` value: JSON of what it published per topic, and ``node``: its
fully qualified name); the road and the controller publish theirs (``ride_sim/road/summary``,
``ride_sim/controller/summary``, see :func:`ride_sim.ros.runtime.node_summary`) when they
finish. Every status named ``.../summary`` counts: the counts of different summaries add up
(the diagnostics topic has several publishers, each counting its own messages). A node that
publishes on the diagnostics topic owes a summary: until its summary is in (or it has left the
graph), every topic it publishes is waited for, however long it has been quiet (a road that fell
behind delivers its last blocks after the plant has left). Once the plant's summary is in, a
topic is complete when no node publishing it owes a summary and it holds what the summaries say
was published, or no publisher is left on it, or (a topic no summary counts, like an external
controller's commands: it need not publish a summary) the plant has left the graph and nothing
came on it for ``end_idle_s``; ``end_timeout_s`` after the plant left, the recorder stops
waiting and says what is short. (A node killed by a signal stays in the graph until its DDS
lease runs out, about 20 s: ``ride-sim run``, which sees the process die, then stops the
recorder itself.) With every topic complete it drains what the middleware holds, finalises the bag and
exits 0. So it never stops before the plant's last step, whatever the wall clock says; a
wall-clock cap is ``max_wall_time_s`` (off by default). SIGINT or SIGTERM finalise the bag too.

While recording, the node publishes ``~/status`` (diagnostic_msgs/msg/DiagnosticStatus, latched):
``message`` is ``recording`` or ``closed``, ``values`` holds ``bag``, one ``TOPIC -> count`` pair
per topic (:func:`ride_sim.ros.runtime.counts_from_status` reads them), ``summaries`` (JSON list
of the nodes whose summary is in: a node waits for its own name there before it exits) and, once
closed, ``finalised``. At the end it
prints one JSON line on stdout (:func:`summary_from_output` reads it)::

    {"bag", "storage", "counts", "expected", "short", "stopped_by", "finalised", "readable", "error", ...}

``finalised`` is true only when the bag was closed normally (index, metadata.yaml). A write that
fails (a full disk) stops the recording at once: the error is logged in one line, the bag keeps
(readable) what reached the disk before (:class:`~ride_sim.bagio.BagWriteError`), ``finalised`` is
false, and the exit code is 1. Messages go to the ROS logger (console and /rosout); a mistake in
the parameters is one line ``recorder: error: ...`` and exit code 2.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Mapping, Sequence
from datetime import datetime
from pathlib import Path
from typing import NamedTuple

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ride_sim.wire import topics as itf
from ride_sim.core.parameters import RECORDER
from ride_sim.bagio import BagWriteError, BagWriter
from ride_sim.bagio.recording import Recording
from ride_sim.bagio.layout import NAMESPACE_KEY, RECORDER_STALLS_KEY
from ride_sim.core.errors import ConfigError, one_line
from ride_sim.core.parameters import run_parameters
from ride_sim.ros import params as node_params
from ride_sim.ros import runtime
from ride_sim.core.stall_watch import StallWatch
from ride_sim.ros.qos import LATCHED_QOS, STREAM_QOS, recorder_qos, to_rosbags_qos
from ride_sim.wire.run_end import RUN_END_STATUS, RUN_END_TOPIC, RunEnd

STAMPS = ("header", "receive")  # (the parameter table checks stamp against these)
STATUS_TYPE = "diagnostic_msgs/msg/DiagnosticStatus"
__all__ = ["RUN_END_STATUS", "RUN_END_TOPIC", "RecorderNode", "TopicSpec", "default_bag_path", "main",
           "make_status", "parse_topic_spec", "summary_from_output"]
#: A recorder that did not run for this long (stopped, starved of CPU) reports it, s: in its
#: summary, in its log and in the bag's metadata (custom_data STALLS_KEY, JSON), where analyse finds it.
STALL_REPORT_S = 2.0
STALL_CHECK_S = 0.1  # how often the recorder looks at its own clock, s
STALLS_KEY = RECORDER_STALLS_KEY
EXECUTOR = next(p for p in run_parameters() if p.name == "executor")  # the run's: one name, one meaning
MODE = next(p for p in run_parameters() if p.name == "mode")  # realtime: per-step topics read best effort

SUMMARY = """\
Record topics to a rosbag2 bag (mcap or sqlite3), as the exact bytes received. By default: ride_sim's
whole topic table, into a new folder ride_sim_YYYY_MM_DD-HH_MM_SS here, until the run has ended (the
plant's summary is in and every topic holds what was published); SIGINT/SIGTERM also finalise the bag.
Prints one JSON line at the end ("finalised": whether the bag was closed normally)."""



class TopicSpec(NamedTuple):
    """A topic to record. ``msgtype`` None: a plain name whose type comes from the graph."""

    name: str
    msgtype: str | None
    latched: bool = False

    def format(self) -> str:
        if self.msgtype is None:
            return self.name
        return f"{self.name}|{self.msgtype}" + ("|latched" if self.latched else "")


_TABLE = {t.name: t for t in itf.TOPICS}


def parse_topic_spec(text: str) -> TopicSpec:
    """``"TOPIC"``, ``"TOPIC|pkg/msg/Type"`` or ``"TOPIC|pkg/msg/Type|latched"``.

    A plain name of ride_sim's topic table gets the table's type (and latching); any other
    plain name gets its type from the graph once a publisher appears.
    """
    parts = [p.strip() for p in text.split("|")]
    if not parts[0] or len(parts) > 3 or (len(parts) >= 2 and not parts[1]) or (len(parts) == 3 and parts[2] != "latched"):
        raise ConfigError(f"expected 'TOPIC', 'TOPIC|pkg/msg/Type' or 'TOPIC|pkg/msg/Type|latched', got '{text}'",
                          source="parameter", key="topics")
    if len(parts) == 1:
        known = _TABLE.get(parts[0]) or _TABLE.get("/" + parts[0])  # (a relative name too)
        return TopicSpec(parts[0], known.msgtype, known.latched) if known else TopicSpec(parts[0], None)
    return TopicSpec(parts[0], parts[1], len(parts) == 3)


def _as_spec(item) -> TopicSpec:
    if isinstance(item, TopicSpec):
        return item
    if isinstance(item, str):
        return parse_topic_spec(item)
    if isinstance(item, (tuple, list)) and len(item) in (2, 3):
        return TopicSpec(str(item[0]), str(item[1]), bool(item[2]) if len(item) == 3 else False)
    raise ConfigError(f"cannot use {item!r} as a topic (name, msgtype[, latched])", source="argument", key="topics")


def default_topics() -> list[TopicSpec]:
    """ride_sim's whole topic table, by the names nodes use (relative to the namespace)."""
    return [TopicSpec(t.relative, t.msgtype, t.latched) for t in itf.TOPICS]


def default_bag_path(folder: str | Path = ".", now: datetime | None = None) -> Path:
    """``ride_sim_YYYY_MM_DD-HH_MM_SS`` in ``folder`` (as ``ros2 bag record`` names its bags);
    ``_2``, ``_3``, ... appended when that exists, so nothing is ever replaced."""
    stamp = (now or datetime.now()).strftime("%Y_%m_%d-%H_%M_%S")
    base = Path(folder) / f"ride_sim_{stamp}"
    path, n = base, 1
    while path.exists() or path.is_symlink():
        n += 1
        path = base.with_name(f"{base.name}_{n}")
    return path


def _has_header(msg_class) -> bool:
    """Whether the CDR bytes start with a stamp: a std_msgs/Header, or a builtin_interfaces/Time
    as the first field (rosgraph_msgs/Clock): both put sec, nanosec at byte 4."""
    fields = msg_class.get_fields_and_field_types()
    first = next(iter(fields.items()), None)
    return first is not None and first[1] in ("std_msgs/Header", "std_msgs/msg/Header", "builtin_interfaces/Time",
                                               "builtin_interfaces/msg/Time")


def _full_type(msgtype: str) -> str:
    return msgtype if msgtype.count("/") == 2 else msgtype.replace("/", "/msg/", 1)


def _matching_qos(infos) -> QoSProfile:
    """A reader QoS that matches every publisher in ``infos`` (TopicEndpointInfo), keeping all."""
    reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    transient = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(history=HistoryPolicy.KEEP_ALL,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)


def plan_topics(specs: Sequence[TopicSpec], resolve, mode: str,
                namespace: str = "/") -> tuple[list[tuple], dict[str, str]]:
    """The subscriptions to make for ``specs``: (planned, pending).

    Args:
        specs: The topics to record.
        resolve: The node's ``resolve_topic_name`` (expands in its namespace, applies remaps).
        mode: The run's mode (realtime: the per-step topics are read best effort).
        namespace: The recorder's namespace: bag names are relative to it
            (:func:`ride_sim.wire.topics.bag_name`).

    Returns:
        ``planned``: (resolved name, bag name, full message type, message class, QoS) per topic
        of known type; ``pending``: resolved name -> bag name of the topics whose type comes
        from the graph.

    Raises:
        ConfigError: A topic listed twice, or of an unknown type.
    """
    planned, pending = [], {}
    seen: set[str] = set()
    for spec in specs:
        name = resolve(spec.name)
        stored = itf.bag_name(name, namespace)
        if name in seen or stored in seen:
            raise ConfigError(f"topic '{name}' listed twice", source="parameter", key="topics")
        seen.update((name, stored))
        known = _TABLE.get(stored)
        if spec.msgtype is None and known is not None:
            spec = TopicSpec(name, known.msgtype, known.latched)
        per_step = known is not None and known.per_step
        if spec.msgtype is None:
            pending[name] = stored
            continue
        try:
            cls = runtime.message_class(spec.msgtype)
        except ConfigError as exc:
            raise ConfigError(exc.detail, source="parameter", key="topics") from None
        qos = recorder_qos(mode, latched=spec.latched, per_step=per_step)
        planned.append((name, stored, _full_type(spec.msgtype), cls, qos))
    return planned, pending


class _BagNamedGraph:
    """The recorder's graph as :class:`RunEnd` asks it: by bag names, answered for the resolved
    names the bag names stand for (a namespaced recorder's ``/ride_sim/road`` is
    ``/car1/ride_sim/road`` in the graph)."""

    def __init__(self, node, resolved: dict[str, str]):
        self._node = node
        self.resolved = resolved  # bag name -> resolved name

    def _name(self, topic: str) -> str:
        return self.resolved.get(topic, topic)

    def get_publishers_info_by_topic(self, topic: str):
        return self._node.get_publishers_info_by_topic(self._name(topic))

    def count_publishers(self, topic: str) -> int:
        return self._node.count_publishers(self._name(topic))

    def get_logger(self):
        return self._node.get_logger()

    def get_fully_qualified_name(self) -> str:
        return self._node.get_fully_qualified_name()


class RecorderNode(Node):
    """The recorder (see the module docstring): reads its parameters, creates the bag, subscribes.

    Give parameters as a ROS user does (a parameter file, ``-p``) or, in Python, as
    ``parameter_overrides=[Parameter("bag", value="out/run1"), ...]``. ``counts`` /
    :meth:`recorded` tell how many messages were recorded; :meth:`run_complete` whether the run
    has ended and everything is in; :meth:`close` finalises the bag. Its parts: the bag side
    (:class:`Recording`), the end-of-run rules (:class:`RunEnd`), the stall check (:class:`StallWatch`).
    """

    def __init__(self, *, node_name: str = "recorder", context=None,
                 parameter_overrides: Sequence[Parameter] | None = None, **node_kwargs):
        super().__init__(node_name, context=context, parameter_overrides=parameter_overrides,
                         automatically_declare_parameters_from_overrides=False, **node_kwargs)
        self.error: str | None = None
        self.closed = False
        self._subs = []
        self._own_timers = []
        p = self._read_parameters()
        self.settings = p
        # take_period_s > 0: the recorded topics are this inbox's, taken in batches by a timer
        self._inbox = runtime.InfoInbox(self) if p["take_period_s"] > 0 else None
        self.stamp = p["stamp"]
        self.executor_kind = p["executor"]
        # Check every topic before the bag folder exists, so a mistake leaves nothing behind.
        specs = [_as_spec(t) for t in p["topics"]] if p["topics"] else default_topics()
        namespace = self.get_namespace()
        planned, self._pending = plan_topics(specs, self.resolve_topic_name, p["mode"], namespace)
        self.bag_path = Path(p["bag"]) if p["bag"] else default_bag_path()
        # bag name -> resolved name: the graph is asked by resolved names
        self._graph = _BagNamedGraph(self, {stored: name for name, stored, *_ in planned})
        self._graph.resolved.update({stored: name for name, stored in self._pending.items()})
        self._graph.resolved.setdefault(RUN_END_TOPIC, self.resolve_topic_name(itf.DIAGNOSTICS.relative))
        # the end of the run: expected counts from the summaries, and when things happened
        self.run_end = RunEnd(self._graph, end_idle_s=p["end_idle_s"], end_timeout_s=p["end_timeout_s"])
        clock = self.get_clock()
        bag = BagWriter(self.bag_path, p["storage"], overwrite=bool(p["overwrite"]),
                        custom_data={NAMESPACE_KEY: namespace})
        self.recording = Recording(bag,
                                   receive_ns=lambda: clock.now().nanoseconds, on_error=self._stop_on,
                                   last_rx=self.run_end.last_rx)
        self._counts = self.recording.counts  # (the recording's: messages recorded per topic)
        try:
            for name, stored, msgtype, cls, qos in planned:
                self._subscribe(name, stored, msgtype, cls, qos)
            if RUN_END_TOPIC not in self._counts:  # not recorded: watched all the same
                from diagnostic_msgs.msg import DiagnosticArray

                self._subs.append(self.create_subscription(
                    DiagnosticArray, self._graph.resolved[RUN_END_TOPIC], self._on_diagnostics,
                    STREAM_QOS))
        except BaseException:
            self.recording.bag.close()
            raise
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._status_pub = self.create_publisher(_status_class(), "~/status", LATCHED_QOS)
        self._status_sent: tuple | None = None
        self._own_timers.append(self.create_timer(p["status_period_s"], self._publish_status, clock=steady))
        #: times it did not run for STALL_REPORT_S or more
        self.stall_watch = StallWatch(STALL_REPORT_S)
        self._own_timers.append(self.create_timer(STALL_CHECK_S, self._check_stall, clock=steady))
        if self._inbox is not None:
            self._own_timers.append(self.create_timer(p["take_period_s"], self.take, clock=steady))
        if p["flush_period_s"] > 0:
            self._own_timers.append(self.create_timer(p["flush_period_s"], self._flush, clock=steady))
        if self._pending:
            self._own_timers.append(self.create_timer(0.2, self._discover, clock=steady))
        self._publish_status()
        what = ", ".join([self._graph.resolved.get(n, n) for n in self._counts]
                         + [f"{n} (type from the graph)" for n in self._pending])
        self.get_logger().info(f"recording to {self.bag_path} ({p['storage']}): {what}")

    # -- parameters ----------------------------------------------------------------------------
    def _read_parameters(self) -> dict:
        own = [*RECORDER, EXECUTOR, MODE]
        node_params.lock_use_sim_time(self)
        values = node_params.declare(self, own)
        node_params.refuse_unknown_parameters(self, [q.name for q in own])
        # types and ranges: checked by declare, from the parameter table (ride_sim.core.parameters)
        return values

    # -- recording -----------------------------------------------------------------------------
    def _subscribe(self, name: str, stored: str, msgtype: str, cls, qos) -> None:
        """Subscribe to the resolved ``name``; its messages go to the bag as ``stored``."""
        watch = self._on_diagnostics_raw if stored == RUN_END_TOPIC else None
        callback = self.recording.add_topic(stored, msgtype, to_rosbags_qos(qos),
                                            header=self.stamp == "header" and _has_header(cls),
                                            watch=watch)
        if self._inbox is not None:
            self._subs.append(self._inbox.subscribe(cls, name, qos, lambda raw, _info: callback(raw)))
        else:
            self._subs.append(self.create_subscription(cls, name, callback, qos, raw=True))

    def take(self) -> int:
        """Record every message that has arrived on the batched subscriptions; how many."""
        if self._inbox is None or self.closed or self.error is not None:
            return 0
        taken = self._inbox.take_all()
        if runtime._fatal and self.error is None:  # a callback failed (take_all keeps the reason)
            self.error = runtime._fatal[0]
            self.recording.stop()
            self.get_logger().error(self.error)
        return taken

    def _stop_on(self, exc: BaseException, what: str) -> None:
        if self.error is None:
            self.error = one_line(exc) if isinstance(exc, BagWriteError) else f"{what}: {one_line(exc)}"
            self.recording.stop()
            self.get_logger().error(self.error)

    def _discover(self) -> None:
        """Subscribe to plain-named topics once a publisher shows their type (as ros2 bag record)."""
        for name, stored in list(self._pending.items()):
            infos = self.get_publishers_info_by_topic(name)
            if not infos:
                continue
            types = sorted({i.topic_type for i in infos})
            del self._pending[name]
            if len(types) > 1:
                self.get_logger().warning(f"{name} is published with several types ({', '.join(types)}); "
                                          f"recording {types[0]}")
            try:
                cls = runtime.message_class(types[0])
                self._subscribe(name, stored, _full_type(types[0]), cls, _matching_qos(infos))
            except ConfigError as exc:
                self.get_logger().warning(f"not recording {name}: {exc.detail}")
                continue
            except Exception as exc:  # noqa: BLE001 - e.g. the disk is full
                self._stop_on(exc, f"adding {name}")
                return
            self.get_logger().info(f"recording {name} ({types[0]})")

    # -- the end of the run --------------------------------------------------------------------
    def _on_diagnostics_raw(self, raw: bytes) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.serialization import deserialize_message

        try:
            self._on_diagnostics(deserialize_message(raw, DiagnosticArray))
        except Exception as exc:  # noqa: BLE001 - a foreign message must not stop the recording
            self.get_logger().warning(f"unreadable message on {RUN_END_TOPIC}: {one_line(exc)}")

    def _on_diagnostics(self, msg) -> None:
        self.run_end.on_diagnostics(msg.status)

    @property
    def run_ended(self) -> bool:
        return self.run_end.ended

    def run_complete(self) -> bool:
        """True once the run has ended and every topic is complete (see the module docstring)."""
        return self.run_end.complete(self._counts, [*self._counts, *self._pending.values()])

    def missing(self) -> dict[str, int]:
        """Topics holding fewer messages than the summaries say were published: {topic: missing}."""
        return self.run_end.missing(self._counts)

    @property
    def short(self) -> dict[str, str]:
        """Topics the recorder stopped waiting for at ``end_timeout_s``, and why."""
        return self.run_end.short

    @property
    def stalls(self) -> list[dict]:
        """Times it did not run for STALL_REPORT_S or more: {"duration_s", "after_stamp_s"} each."""
        return self.stall_watch.stalls

    # -- state ---------------------------------------------------------------------------------
    @property
    def counts(self) -> dict[str, int]:
        """Messages recorded per topic (bag names: relative to the recorder's namespace)."""
        return dict(self._counts)

    @property
    def expected(self) -> dict[str, int]:
        """What the run summaries say was published, per recorded topic."""
        return {t: n for t, n in self.run_end.expected.items() if t in self._counts}

    def recorded(self, topic: str) -> int:
        """How many messages of ``topic`` are in the bag so far."""
        if topic not in self._counts:
            topic = itf.bag_name(self.resolve_topic_name(topic), self.get_namespace())
        n = self.recording.recorded(topic)
        if n is None:
            raise ConfigError(f"not recording '{topic}' (recording: {', '.join(self._counts)})", source="argument")
        return n

    def _flush(self) -> None:
        if not self.closed and self.error is None:
            try:
                self.recording.bag.flush()
            except Exception as exc:  # noqa: BLE001
                self._stop_on(exc, "flushing")

    def _publish_status(self, force: bool = False) -> None:
        state = "closed" if self.closed else "recording"
        key = (state, tuple(self._counts.values()), self.error, len(self.run_end.summaries_from))
        if not force and key == self._status_sent:
            return
        self._status_sent = key
        extra = {runtime.SUMMARIES_KEY: json.dumps(sorted(self.run_end.summaries_from))}
        if self.closed:
            extra["finalised"] = str(self.recording.finalised).lower()
        self._status_pub.publish(make_status(self.get_name(), state, self.bag_path, self._counts, self.error, extra))

    def _check_stall(self) -> None:
        """Note a time this node did not run (a timer of STALL_CHECK_S that fired that late)."""
        stall = self.stall_watch.check(time.monotonic(), self.recording.newest_stamp_ns)
        if stall is not None:
            self.get_logger().warning(f"did not run for {stall['duration_s']:.1f} s (after sim time "
                                      f"{stall['after_stamp_s']:g} s; stopped or starved of CPU): in realtime the "
                                      "messages sent meanwhile may be lost")

    def close(self) -> dict[str, int]:
        """Stop recording and finalise the bag; returns the counts. Safe to call twice."""
        if not self.closed:
            self.take()
            self._check_stall()
            self.closed = True
            self.recording.stop()
            for timer in self._own_timers:
                timer.cancel()
            bag = self.recording.bag
            if self.stalls and not bag.failed:
                try:
                    bag.set_custom_data(STALLS_KEY, json.dumps(self.stalls))
                except Exception:  # noqa: BLE001 - the bag is already broken: its close says why
                    pass
            try:
                bag.close()
            except Exception as exc:  # noqa: BLE001 - a full disk at the very end
                self._stop_on(exc, "finalising the bag")
            if bag.failed:
                self._counts.update(bag.counts)
            self._publish_status(force=True)
        return self.counts

    def destroy_node(self) -> None:
        try:
            self.close()
        finally:
            if self._inbox is not None:
                self._inbox.close()
            super().destroy_node()


def _status_class():
    from diagnostic_msgs.msg import DiagnosticStatus

    return DiagnosticStatus


def make_status(node_name: str, state: str, bag_path, counts: Mapping[str, int], error: str | None = None,
                extra: Mapping[str, str] | None = None):
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    status = DiagnosticStatus()
    status.level = DiagnosticStatus.ERROR if error else DiagnosticStatus.OK
    status.name = node_name
    status.message = state if not error else f"{state}: {error}"
    status.hardware_id = "ride_sim"
    status.values = [KeyValue(key="bag", value=str(bag_path))] + [
        KeyValue(key=topic, value=str(count)) for topic, count in counts.items()] + [
        KeyValue(key=k, value=v) for k, v in (extra or {}).items()]
    return status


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
    last_total, last_change = node.recording.total, time.monotonic()
    while time.monotonic() < end and node.error is None:
        executor.spin_once(timeout_sec=0.02)
        node.take()
        now = time.monotonic()
        if node.recording.total != last_total:
            last_total, last_change = node.recording.total, now
        elif now - last_change >= quiet_s:
            return


def usage() -> str:
    return node_params.usage("recorder", SUMMARY, RECORDER, run=False) + (
        f"\nOf the run parameters (the file's '/**:' section) the recorder reads {EXECUTOR.name} ({EXECUTOR.description}) "
        f"and {MODE.name} (realtime: the per-step topics, sensors and commands, are read best effort, so a stalled "
        "recorder never holds the loop; what it misses is reported); the others (model, road, rate_hz, ...) are "
        "accepted and not used.")


def _extra_arguments(argv: Sequence[str]) -> list[str]:
    from rclpy.utilities import remove_ros_args

    return remove_ros_args(args=list(argv))[1:]


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run ride_sim recorder [--ros-args ...]`` (and ``python -m ride_sim.ros.recorder``)."""
    argv = list(sys.argv if args is None else args)
    if runtime.wants_help(argv):
        print(usage())
        return 0
    extra = _extra_arguments(argv)
    if extra:
        print(f"recorder: error: unexpected argument '{extra[0]}' (parameters go after --ros-args as -p NAME:=VALUE; "
              "see --help)", file=sys.stderr, flush=True)
        return 2
    # no blas.limit_threads here, unlike the nodes: the recorder does no numerics and imports no
    # numpy before rclpy.init (a slow start delayed its discovery under load)
    context, stop, _rest = runtime.init(argv)
    node = None
    started = time.monotonic()
    try:
        with runtime.middleware_watchdog(runtime.STARTUP_WATCHDOG_S):
            node = RecorderNode(context=context)
            executor = runtime.make_executor(node.executor_kind, context)
            executor.add_node(node)
        runtime.freeze_startup_objects()
        why = runtime.realtime_priority(int(node.settings["sched_fifo_priority"]))
        if why:
            node.get_logger().warning(why)
        cap = float(node.settings["max_wall_time_s"])
        at_end = bool(node.settings["exit_at_run_end"])
        complete = runtime.spin_until(executor, stop, lambda: node.error is not None or (at_end and node.run_complete()),
                                      deadline_s=cap if cap > 0 else None)
        if node.error is not None:
            stopped_by = "error"
        elif stop.requested:
            stopped_by = stop.signal_name
        elif complete:
            stopped_by = "run end"
        else:
            stopped_by = "max_wall_time_s"
            node.get_logger().warning(f"max_wall_time_s ({cap:g} s) reached: stopping"
                                      + ("" if node.run_ended else " before the run has ended"))
        _drain(executor, node)
        counts = node.close()
        executor.spin_once(timeout_sec=0.05)  # let the final status go out
        missing = node.missing()
        if node.error is None:  # (after an error, its line stays the last: the reason the run gives)
            for topic, n in missing.items():
                node.get_logger().warning(f"{topic}: {n} of {node.expected[topic]} published messages not recorded")
            for topic, why in node.short.items():
                node.get_logger().warning(f"{topic}: stopped waiting {node.settings['end_timeout_s']:g} s after the "
                                          f"plant left ({why})")
        if node.recording.finalised:
            node.get_logger().info(f"bag {node.bag_path} finalised: {sum(counts.values())} messages")
        print(json.dumps({
            "node": "recorder", "bag": str(node.bag_path), "storage": node.settings["storage"], "counts": counts,
            "expected": node.expected, "missing": missing, "short": node.short, "stopped_by": stopped_by,
            "finalised": node.recording.finalised, "readable": node.recording.readable, "error": node.error,
            "clamped_stamps": node.recording.clamped_stamps, "stalls": node.stalls,
            "elapsed_s": round(time.monotonic() - started, 3)}), flush=True)
        return 1 if node.error else 0
    except ConfigError as exc:
        print(f"recorder: error: {one_line(exc)}", file=sys.stderr, flush=True)
        return 2
    except KeyboardInterrupt:
        return 130
    finally:
        with runtime.middleware_watchdog(runtime.TEARDOWN_WATCHDOG_S):
            runtime.shutdown(context, *(n for n in (node,) if n is not None))
        stop.restore()


if __name__ == "__main__":
    sys.exit(main())
