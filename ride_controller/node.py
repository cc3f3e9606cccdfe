"""The controller node: sensor signals in, actuator force commands out, one per measurement.

``ros2 run ride_sim controller --ros-args --params-file config/run/default.yaml``

It answers every valid measurement on ``/ride_sim/sensors`` (sensor_msgs/JointState, values in
``position``) with one ``/ride_sim/actuator/commands`` message (name = actuators, effort = force
in N) carrying the measurement's header. It has no timers, so it runs the same in lockstep and
realtime (where it keeps only the newest measurement), and a controller of your own can take its
place on the same two topics: the contract is docs/CONTROLLER_INTERFACE.md, which also says
which measurements it answers (:mod:`ride_controller.measurements`). When the run's last
measurement is answered, or the plant has left, it publishes its summary on
``/ride_sim/diagnostics`` (status ``ride_sim/controller/summary``) and exits once the recorder
holds its messages.
"""

from __future__ import annotations

from dataclasses import dataclass

import struct
import sys
import time
from typing import Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ride_controller.measurements import REJECT_MALFORMED, REJECT_SOURCE, MeasurementGate
from ride_sim.wire import cdr
from ride_sim.wire import topics as itf
from ride_sim.core.controller import EXTERNAL
from ride_sim.core.errors import ConfigError, one_line
from ride_sim.core.parameters import CONTROLLER as PARAMETERS
from ride_sim.ros import runtime
from ride_sim.ros.params import PlantConfigCheck, declare_run_parameters, usage
from ride_sim.ros.qos import STREAM_QOS, controller_input_qos, loop_stream_qos
from ride_sim.ros.pump import LoopPump
from ride_sim.wire.source_lock import SourceLock
from ride_sim.wire.sources import PublisherNames, publisher_gid
from ride_sim.core.simtime import measurement_step, stamp_ns
from ride_controller import controller_for_run

SUMMARY = "The controller: sensor signals in, actuator force commands out, one per measurement."
SUMMARY_STATUS = "ride_sim/controller/summary"
# message measurement_rejected: the first rejection of each reason
REJECTED_STATUS = "ride_sim/controller"


class Answers:
    """A controller node's command messages (JointState, effort = force in N, CDR bytes).

    Each answer carries the ``header.frame_id`` (the run token) of the measurement it answers;
    the last one is kept, to be sent again for a repeated measurement.

    Args:
        actuator_names: The actuators, in the order of the forces.
    """

    def __init__(self, actuator_names):
        self.actuator_names = list(actuator_names)
        # made for the frame_id of the measurements
        self._encoder: cdr.JointStateEncoder | None = None
        self.last = b""

    def encode(self, stamp_ns: int, forces: np.ndarray, frame_id: str) -> bytes:
        """The answer to one measurement, as CDR bytes; also kept as :attr:`last`.

        Args:
            stamp_ns: the measurement's stamp, ns of sim time.
            forces: the forces in N, in ``actuator_names`` order.
            frame_id: the measurement's ``header.frame_id`` (the run token).
        """
        if self._encoder is None or self._encoder.frame_id != frame_id:
            self._encoder = cdr.JointStateEncoder(
                self.actuator_names, ("effort",), frame_id=frame_id
            )
        self.last = self._encoder.encode(stamp_ns, forces)
        return self.last


@dataclass
class AnswerTally:
    """What the controller node has sent, for its summary."""

    answered: int = 0  # commands sent
    resent: int = 0  # answers sent again for a repeated measurement (the plant's re-send)
    diagnostics_sent: int = 0  # measurement_rejected records (the summary is counted apart)
    seen_plant: bool = False  # a measurement of the plant's came


class ControllerNode(Node):
    """The ``controller`` node: the run's controller answering the plant's measurements.

    Its parameters are the run parameters and :data:`ride_sim.core.parameters.CONTROLLER`. A
    passive run, or ``controller: external``, makes an idle node that says so and exits 0.

    Args:
        context: the rclpy context to create the node in (None: the default one).
        **kwargs: passed on to :class:`rclpy.node.Node`.
    """

    def __init__(self, *, context=None, **kwargs):
        super().__init__("controller", context=context, **kwargs)
        self.config, self.extra = declare_run_parameters(self, PARAMETERS)
        # a passive run has nothing to control, and with controller 'external' a node of the
        # user's own takes this one's place: either way the node says so and exits 0 (see _run)
        if self.idle:
            return
        # the plant's latched run configuration must hash as this node's (else: refused, see _run)
        self.plant_config = PlantConfigCheck(self, self.config)
        model = self.config.build_model()
        self.controller = controller_for_run(self.config, model)
        self.controller.reset()
        self.pub = self.create_publisher(
            JointState, itf.COMMANDS.relative, loop_stream_qos(self.config.mode)
        )
        # created now: a node that publishes on the diagnostics topic owes the recorder a summary
        self.pub_diag = self.create_publisher(DiagnosticArray, itf.DIAGNOSTICS.relative, STREAM_QOS)
        # best effort, so that a hung controller cannot block the plant (see controller_input_qos);
        # lockstep: a deep queue, every measurement answered; realtime: only the newest (a
        # controller that falls behind skips stale samples instead of answering a backlog)
        qos = controller_input_qos(1 if self.config.mode == "realtime" else 10_000)
        # raw: read by cdr.JointStateDecoder; commands sent as exact CDR bytes (ride_sim.wire.cdr).
        # With MessageInfo (the publisher's GID): measurements are taken from the plant only;
        # taken by the node's own loop (self.pump), not by the executor (runtime.InfoInbox)
        self.inbox = runtime.InfoInbox(self)
        self.sensors_topic = self.resolve_topic_name(itf.SENSORS.relative)
        self.sub = self.inbox.subscribe(
            JointState, itf.SENSORS.relative, qos, runtime.guarded(self.on_sensors)
        )
        self.decoder = cdr.JointStateDecoder()
        self.answers = Answers(self.controller.actuator_names)
        # whose measurements are answered: the plant's ('': the first publisher whose measurement
        # is valid; a relative name is in this node's namespace: each vehicle has its own plant)
        plant_node = itf.qualified_node_name(str(self.extra["plant_node"]),
                                             self.get_namespace()) or None
        self.sources = SourceLock(PublisherNames(self, self.sensors_topic, plant_node))
        self.gate = MeasurementGate(
            signals=self.config.sensor_names(model, self.controller),
            needed=self.controller.sensor_names,
            rate_hz=self.config.rate_hz,
            n_steps=self.config.n_steps,
        )
        self.tally = AnswerTally()
        self.error: str | None = None
        # set once the summary's counts are taken: a late measurement (the plant has left, its
        # queued samples still arriving while this node delivers) is not answered uncounted
        self.summarised = False
        self._ready = False
        self.pump = LoopPump(self.inbox)  # the node's own loop takes the measurements (see _run)
        self.recorder = runtime.RecorderWatch(self) if self.extra["expect_recorder"] else None
        # (a ROS user sees it is up, and a test knows when it can be discovered)
        self.get_logger().info(
            f"controller '{self.config.controller}': answers {self.sensors_topic} "
            f"({', '.join(self.controller.sensor_names)}) on {self.pub.topic_name} "
            f"({', '.join(self.controller.actuator_names)})"
        )

    @property
    def idle(self) -> bool:
        """No controller to run here: a passive run, or ``controller: external`` (the user's)."""
        return not self.config.has_controller or self.config.external_controller

    def subscribers_ready(self) -> bool:
        """Whether the plant (and the recorder, when expected) subscribe to the commands."""
        return self.pub.get_subscription_count() >= 1 + (1 if self.extra["expect_recorder"] else 0)

    def wait_for_subscribers(self) -> None:
        """Hold the first answer until this side has matched the plant and the recorder too.

        Discovery is not symmetric: the plant may see this publisher before it sees the plant's
        subscription, and a command sent before that match would be lost. Discovery runs in the
        middleware's own threads, so waiting here (in a callback) does not stall it.
        """
        deadline = time.monotonic() + float(self.extra["startup_timeout_s"])
        while not self.subscribers_ready():
            if time.monotonic() > deadline:
                raise ConfigError(
                    "the plant (and recorder) never subscribed to the commands", source="controller"
                )
            time.sleep(0.001)
        self._ready = True

    def on_sensors(self, raw: bytes, info=None) -> None:
        """Answer one measurement, or reject it (counted by reason).

        Args:
            raw: the CDR bytes of the sensor_msgs/JointState.
            info: its MessageInfo (the publisher's GID); None only when called in-process.
        """
        if self.plant_config.problem is not None and self.error is None:
            self.error = self.plant_config.problem
        if self.error or self.summarised:  # after the summary's counts, nothing more is sent
            return
        gid = publisher_gid(info)
        try:
            msg = self.decoder.decode(raw)
        except (ValueError, struct.error):  # not a JointState
            self.reject(REJECT_MALFORMED, f"not a JointState ({len(raw)} bytes)", gid)
            return
        stamp = msg.stamp_ns
        index = self.gate.check(raw, stamp, msg.names, msg.position, msg.frame_id)
        if isinstance(index, tuple):
            self.reject(*index, gid)
            return
        # (the source the node is locked to was allowed when it was taken: no graph lookup per
        # message)
        if not self.sources.is_source(gid) and not self.take_source(gid):
            return
        if not self._ready:
            try:
                self.wait_for_subscribers()
            except ConfigError as exc:
                self.error = one_line(exc)
                return
        if self.gate.is_repeat(stamp):
            # the plant asking again, byte for byte: the same answer, without stepping the law
            self.tally.resent += 1
        else:
            forces = np.asarray(self.controller.update(msg.position[index]), dtype=float)
            self.answers.encode(stamp, forces, msg.frame_id)
            self.gate.accept(raw, stamp, msg.frame_id)
        runtime.publish(self.pub, self.answers.last)
        self.tally.answered += 1
        self.tally.seen_plant = True

    def take_source(self, gid: bytes | None) -> bool:
        """Whether a measurement that passed the gate's checks comes from the plant.

        The first publisher of the node named ``plant_node`` is locked to, any other is rejected.
        """
        why = self.sources.refusal(gid)
        if why is not None:
            self.reject(REJECT_SOURCE, why, gid)
            return False
        name = self.sources.lock(gid)
        self.get_logger().info(
            f"measurements taken from {name}"
            + ("" if gid is None else f" (publisher gid {gid.hex()})")
        )
        return True

    def reject(self, reason: str, detail: str, gid: bytes | None) -> None:
        """Count a rejected measurement; the first of each reason is logged and recorded."""
        if self.gate.count(reason) > 1:
            return
        who = "a message without MessageInfo" if gid is None else self.sources.names.name(gid)
        line = (
            f"measurement rejected ({reason}): {detail}; from {who} (further ones are counted only)"
        )
        self.get_logger().warning(line)
        msg = DiagnosticArray()
        answered = self.gate.answered_ns or 0
        itf.set_stamp(msg.header.stamp, answered)
        step = (
            measurement_step(answered, self.config.rate_hz)
            if self.gate.answered_ns is not None
            else -1
        )
        msg.status.append(
            DiagnosticStatus(
                level=DiagnosticStatus.WARN,
                name=REJECTED_STATUS,
                message="measurement_rejected",
                hardware_id="ride_sim",
                values=[
                    KeyValue(key="reason", value=reason),
                    KeyValue(key="step", value=str(step)),
                    KeyValue(key="detail", value=f"{detail}; from {who}"),
                ],
            )
        )
        runtime.publish(self.pub_diag, msg)
        self.tally.diagnostics_sent += 1

    def destroy_node(self):
        """Close the measurement inbox, then destroy the node as rclpy does."""
        if not self.idle:
            self.inbox.close()
        return super().destroy_node()

    @property
    def run_over(self) -> bool:
        """Whether the run is over for this node.

        True when the last measurement is answered, or when the plant has left after the run
        started (a publisher left on the topic, a forger's, does not keep the node).
        """
        if self.gate.run_answered:
            return True
        if not self.tally.seen_plant:
            return False
        if self.sub.get_publisher_count() == 0:
            return True
        source = self.sources.gid
        return source is not None and not self.sources.names.present(source, time.perf_counter())

    def summary_values(self) -> dict:
        """What the summary adds to the counts: the error, and what was rejected and re-sent."""
        return {
            "error": self.error or "",
            "sensor_source": self.sources.name or "",
            "measurements_rejected": self.gate.rejected,
            "measurements_rejected_by_reason": dict(self.gate.rejected_by_reason),
            "answers_resent": self.tally.resent,
        }


def _run(node: ControllerNode, executor, stop) -> int:
    if node.idle and node.config.external_controller:
        node.get_logger().info(
            f"controller '{EXTERNAL}': start your own controller node in this "
            "one's place; the contract is docs/CONTROLLER_INTERFACE.md (exiting)"
        )
        return 0
    if node.idle:
        node.get_logger().info(
            f"controller '{node.config.controller}': a passive run has no controller to run; "
            "exiting (set controller to pid_seed, pid_tuned, skyhook, ... for an active run)"
        )
        return 0
    if node.config.mode == "realtime":
        why = runtime.realtime_priority(node.config.priority_of("controller"))
        if why:
            node.get_logger().warning(why)
    while not stop.requested and node.error is None and not node.run_over:
        node.pump(executor, 0.1)
        if node.plant_config.problem is not None:
            node.error = node.plant_config.problem
    node.summarised = True
    counts = {
        itf.COMMANDS.name: node.tally.answered,
        itf.DIAGNOSTICS.name: node.tally.diagnostics_sent + 1,
    }
    end_ns = stamp_ns(node.config.n_steps, node.config.rate_hz)  # t_n, as the plant's summary
    values = node.summary_values()
    runtime.finish_with_summary(
        node, executor, stop, "controller", SUMMARY_STATUS, end_ns, counts, values,
        printed={**values, "error": node.error}, failed=bool(node.error),
    )
    if node.error:
        print(f"controller: error: {node.error}", file=sys.stderr, flush=True)
        return 2
    return 0


def main(args: Sequence[str] | None = None) -> int:
    """The ``controller`` console script: run the node until the run ends.

    Args:
        args: the command line (None: ``sys.argv``), ROS arguments included.

    Returns:
        The exit status (:func:`ride_sim.ros.runtime.node_main`): 0 when done (or idle), 2 for a
        refused configuration or a run error (one line on stderr), 1 on another failure, 130
        when stopped by a signal.
    """
    return runtime.node_main(
        "controller",
        lambda context: ControllerNode(context=context),
        _run,
        args,
        usage=lambda: usage("controller", SUMMARY, PARAMETERS),
    )


if __name__ == "__main__":
    sys.exit(main())
