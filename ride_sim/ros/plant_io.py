"""The plant node's topics and its message pump: what the plant publishes and takes in, counted.

:class:`PlantStreams` owns the plant's publishers (with a count of what each sent, which the
recorder must confirm before the plant exits), its two raw subscriptions (commands and road,
taken with their MessageInfo by :class:`ride_sim.ros.runtime.InfoInbox`) and the diagnostics it
publishes.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from ride_sim.core.loop_records import Fault
from ride_sim.ros import runtime
from ride_sim.ros.qos import LATCHED_QOS, PEER_STREAM_QOS, STREAM_QOS, describe, loop_stream_qos
from ride_sim.wire import topics as itf
from ride_sim.core.loop_records import is_event

#: recorded with the faults, but not faults: published with level OK


def startup_lines(sensor_names: Sequence[str], actuator_names: Sequence[str] | None,
                  resolve: Callable[[str], str] | None = None) -> list[str]:
    """What the plant tells a user at start-up: the sensors, and how to attach a controller.

    Args:
        sensor_names: The signals of the sensor messages, in order.
        actuator_names: The actuators commands are taken for (None: a passive run).
        resolve: The node's ``resolve_topic_name``, so the lines name the topics as the graph
            does (in the node's namespace, remapped); None: the root-namespace names.
    """
    sensors, commands = (
        (itf.SENSORS.name, itf.COMMANDS.name) if resolve is None
        else (resolve(itf.SENSORS.relative), resolve(itf.COMMANDS.relative)))
    lines = [
        f"sensors on {sensors} ({itf.SENSORS.msgtype}, position, SI units): "
        + ", ".join(sensor_names)
    ]
    if actuator_names is None:
        lines.append("passive run: no commands are taken")
    else:
        lines.append(
            f"waiting for commands on {commands} ({itf.COMMANDS.msgtype}, "
            f"effort = force in N; QoS {describe(STREAM_QOS)}; "
            f"actuators: {', '.join(actuator_names)}; "
            "header copied from the measurement answered; see docs/CONTROLLER_INTERFACE.md)"
        )
    return lines


class PlantStreams:
    """The plant's publishers, their message counts, its subscriptions and its diagnostics.

    The two streams that nodes other than the recorder read (sensors, clock) never block on
    them (:data:`ride_sim.ros.qos.PEER_STREAM_QOS`); the recorder's streams are keep-all in
    lockstep (a slow recorder slows the loop, nothing is lost) and keep-last in realtime (a
    stalled recorder must never hold the wall-clock loop; see ``qos.loop_stream_qos``).

    Args:
        node: The plant node (publishers and subscriptions are created on it).
        mode: ``lockstep`` or ``realtime``.
        on_command: Called with (bytes, MessageInfo) for each command message.
        on_road: Called with (bytes, MessageInfo) for each road block.
    """

    def __init__(
        self,
        node,
        mode: str,
        on_command: Callable[[bytes, Any], None],
        on_road: Callable[[bytes, Any], None],
    ):
        self._node = node
        # sensors first: it is on the loop's critical path
        self.sensors = node.create_publisher(JointState, itf.SENSORS.relative, PEER_STREAM_QOS)
        self.clock = node.create_publisher(ClockMsg, itf.CLOCK.relative, PEER_STREAM_QOS)
        recorder_qos = loop_stream_qos(mode)
        self.state = node.create_publisher(JointTrajectory, itf.STATE.relative, recorder_qos)
        self.outputs = node.create_publisher(JointTrajectory, itf.OUTPUTS.relative, recorder_qos)
        self.diag = node.create_publisher(DiagnosticArray, itf.DIAGNOSTICS.relative, recorder_qos)
        self.config = node.create_publisher(String, itf.RUN_CONFIG.relative, LATCHED_QOS)
        self.publishers = [
            self.sensors,
            self.clock,
            self.state,
            self.outputs,
            self.diag,
            self.config,
        ]
        self._topic = dict(
            zip(
                self.publishers,
                (
                    itf.SENSORS.name,
                    itf.CLOCK.name,
                    itf.STATE.name,
                    itf.OUTPUTS.name,
                    itf.DIAGNOSTICS.name,
                    itf.RUN_CONFIG.name,
                ),
            )
        )
        # messages sent, per topic, by root-namespace name (the bag's; ride_sim.wire.topics)
        self.counts = {name: 0 for name in self._topic.values()}
        # raw, with MessageInfo (the publisher's GID: commands and road samples are taken from one
        # publisher only), taken by the plant's own loop; commands first (the inbox takes in this
        # order, and a command a step is on the loop's critical path, a road block is not)
        self.inbox = runtime.InfoInbox(node)
        self.commands = self.inbox.subscribe(
            JointState, itf.COMMANDS.relative, STREAM_QOS, runtime.guarded(on_command)
        )
        self.road = self.inbox.subscribe(
            JointTrajectory, itf.ROAD.relative, STREAM_QOS, runtime.guarded(on_road)
        )
        self._faults_sent = 0

    def publish(self, pub, msg, *, counted: bool = True) -> None:
        """Publish ``msg`` on ``pub``; counted unless ``counted`` is False (see :meth:`count`)."""
        runtime.publish(pub, msg)
        if counted:
            self.counts[self._topic[pub]] += 1

    def count(self, pub) -> None:
        """Count one message of ``pub`` (a sensor message is counted by its step, not sending)."""
        self.counts[self._topic[pub]] += 1

    def missing(self, recorder: bool, controller: bool) -> list[str]:
        """What the plant still waits for before its first step (empty: ready).

        Matched endpoints, not graph entries: a message sent before the match is lost (the
        latched run configuration too, until a heartbeat seconds later).

        Args:
            recorder: Whether a recorder is expected.
            controller: Whether a controller is expected.
        """
        rec, ctl = int(recorder), int(controller)
        wanted = [
            (self.sensors, rec + ctl, "recorder and controller"),
            (self.clock, rec + 1, "recorder and road"),
            (self.state, rec, "recorder"),
            (self.outputs, rec, "recorder"),
            (self.diag, rec, "recorder"),
            (self.config, rec, "recorder"),
        ]
        missing = []
        for pub, n, who in wanted:
            got = pub.get_subscription_count()
            if got < n:
                missing.append(f"{pub.topic_name} has {got} of {n} subscribers ({who})")
        if self.road.get_publisher_count() < 1:
            missing.append(f"no publisher on {self.road.topic_name} (road)")
        if ctl and self.commands.get_publisher_count() < 1:
            missing.append(f"no publisher on {self.commands.topic_name} (controller)")
        return missing

    def faults_unsent(self, faults: Sequence[Fault]) -> bool:
        """Whether ``faults`` (the loop's, append-only) has records not yet published."""
        return len(faults) > self._faults_sent

    def publish_faults(self, faults: Sequence[Fault], stamp_ns: int, hardware_id: str) -> None:
        """Publish the records of ``faults`` not yet sent, as one DiagnosticArray stamped
        ``stamp_ns``; on the console (and /rosout) too, as a ROS user watches a run. Events
        (:func:`ride_sim.core.loop_records.is_event`) have level OK, faults WARN."""
        new = faults[self._faults_sent :]
        self._faults_sent = len(faults)
        msg = DiagnosticArray()
        itf.set_stamp(msg.header.stamp, stamp_ns)
        log = self._node.get_logger()
        for fault in new:
            ok = is_event(fault.kind)
            line = f"{fault.kind} at step {fault.step}: {fault.detail}"
            if ok:  # (rclpy fixes a call site's severity: one call per level)
                log.info(line)
            else:
                log.warning(line)
            msg.status.append(
                DiagnosticStatus(
                    level=DiagnosticStatus.OK if ok else DiagnosticStatus.WARN,
                    name="ride_sim/plant",
                    message=fault.kind,
                    hardware_id=hardware_id,
                    values=[
                        KeyValue(key="step", value=str(fault.step)),
                        KeyValue(key="detail", value=fault.detail),
                    ],
                )
            )
        self.publish(self.diag, msg)

    def publish_summary(
        self, values: Sequence[tuple[str, str]], stamp_ns: int, *, level: int, hardware_id: str
    ) -> None:
        """Publish the run summary (key/value strings) as the ``ride_sim/plant/summary`` status of
        ``level`` (DiagnosticStatus OK, WARN or ERROR), naming this node (the recorder tells the
        plant's leaving from the other nodes' by it).
        Not counted: the caller counts it before the summary, which holds the counts."""
        msg = DiagnosticArray()
        itf.set_stamp(msg.header.stamp, stamp_ns)
        kv = [KeyValue(key=k, value=v) for k, v in values]
        kv.append(KeyValue(key=runtime.NODE_KEY, value=self._node.get_fully_qualified_name()))
        msg.status.append(
            DiagnosticStatus(
                level=bytes([level]),
                name="ride_sim/plant/summary",
                message="finished",
                hardware_id=hardware_id,
                values=kv,
            )
        )
        runtime.publish(self.diag, msg)

    def close(self) -> None:
        """Destroy the raw subscriptions."""
        self.inbox.close()
