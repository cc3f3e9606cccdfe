"""The controller node: sensor signals in, actuator force commands out, one per measurement.

``ros2 run ride_sim controller --ros-args --params-file config/run/default.yaml``

Subscribes to ``/ride_sim/sensors`` only (sensor_msgs/JointState, values in ``position``),
picks the signals its controller needs by name, and answers every measurement with one
``/ride_sim/actuator/commands`` message (sensor_msgs/JointState: name = actuators, effort =
force in N) carrying the header (stamp and frame_id, the run's token) of the measurement it
answers (docs/CONTROLLER_INTERFACE.md). It is purely reactive: no timers,
so it runs the same in lockstep and realtime, and a real actuator driver or another controller
can take its place on the same two topics. In realtime mode it keeps only the newest
measurement (queue depth 1), as a hardware controller would. It exits by itself once it has
answered the run's last measurement, or once the plant has left, after publishing its summary on
``/ride_sim/diagnostics`` (status ``ride_sim/controller/summary``: the messages it published per
topic, see :func:`ride_sim.ros.runtime.node_summary`; the recorder waits for late commands by it)
and once the recorder holds them. (A controller of your own need not publish a summary: the
recorder then ends the commands topic by its ``end_idle_s``.)
"""

from __future__ import annotations

import json
import struct
import sys
import time
from typing import Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ride_sim import cdr
from ride_sim import topics as itf
from ride_sim.errors import ConfigError, one_line
from ride_sim.nodeparams import CONTROLLER as PARAMETERS
from ride_sim.ros import runtime
from ride_sim.ros.params import declare_run_parameters, usage
from ride_sim.ros.qos import STREAM_QOS, controller_input_qos, loop_stream_qos
from ride_sim.simtime import stamp_ns

SUMMARY = "The controller: sensor signals in, actuator force commands out, one per measurement."
SUMMARY_STATUS = "ride_sim/controller/summary"


class ControllerNode(Node):
    def __init__(self, *, context=None, **kwargs):
        super().__init__("controller", context=context, **kwargs)
        self.config, self.extra = declare_run_parameters(self, PARAMETERS)
        if self.config.external_controller:
            raise ConfigError("'external' means a controller of your own takes this node's place: start that one "
                              "instead (docs/CONTROLLER_INTERFACE.md)", source=f"parameters of node {self.get_name()}",
                              key="controller")
        # a passive run has nothing to control: the node says so and exits 0 (see _run)
        self.idle = not self.config.has_controller
        if self.idle:
            return
        self.model = self.config.build_model()
        self.controller = self.config.build_controller(self.model)
        self.controller.reset()
        self.pub = self.create_publisher(JointState, itf.COMMANDS.name, loop_stream_qos(self.config.mode))
        # created now: a node that publishes on the diagnostics topic owes the recorder a summary
        self.pub_diag = self.create_publisher(DiagnosticArray, itf.DIAGNOSTICS.name, STREAM_QOS)
        # best effort, so that a hung controller cannot block the plant (see controller_input_qos);
        # lockstep: a deep queue, every measurement answered; realtime: only the newest (a
        # controller that falls behind skips stale samples instead of answering a backlog)
        qos = controller_input_qos(1 if self.config.mode == "realtime" else 10_000)
        # raw: read by cdr.JointStateDecoder; commands sent as exact CDR bytes (see ride_sim.cdr)
        self.sub = self.create_subscription(JointState, itf.SENSORS.name, runtime.guarded(self.on_sensors), qos,
                                            raw=True)
        self.decoder = cdr.JointStateDecoder()
        self.encoder: cdr.JointStateEncoder | None = None  # made for the frame_id (token) of the measurements
        self.msg = b""
        self._names: list[str] | None = None
        self._index = np.zeros(0, dtype=int)
        self.count = 0
        self.error: str | None = None
        # set once the summary's counts are taken: a late measurement (the plant has left, its
        # queued samples still arriving while this node delivers) is not answered uncounted
        self.summarised = False
        self._ready = False
        self._answered: int | None = None  # stamp (ns) of the last measurement answered
        self.last_stamp_ns = stamp_ns(self.config.n_steps - 1, self.config.rate_hz)
        self.seen_plant = False
        self.recorder = runtime.RecorderWatch(self) if self.extra["expect_recorder"] else None
        # (a ROS user sees it is up, and a test knows when it can be discovered)
        self.get_logger().info(f"controller '{self.config.controller}': answers {itf.SENSORS.name} "
                               f"({', '.join(self.controller.sensor_names)}) on {itf.COMMANDS.name} "
                               f"({', '.join(self.controller.actuator_names)})")

    def _map(self, names: list[str]) -> None:
        missing = [n for n in self.controller.sensor_names if n not in names]
        if missing:
            raise ConfigError(f"the sensor topic does not carry {missing[0]} (it carries: {', '.join(names)})",
                              source="controller", key="sensors")
        self._names = names
        self._index = np.array([names.index(n) for n in self.controller.sensor_names], dtype=int)

    def subscribers_ready(self) -> bool:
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
                raise ConfigError("the plant (and recorder) never subscribed to the commands", source="controller")
            time.sleep(0.001)
        self._ready = True

    def on_sensors(self, raw: bytes) -> None:
        if self.error or self.summarised:  # after the summary's counts, nothing more is sent
            return
        try:
            msg = self.decoder.decode(raw)
        except (ValueError, struct.error):  # not a JointState: dropped, as rclpy would
            return
        if not self._ready:
            try:
                self.wait_for_subscribers()
            except ConfigError as exc:
                self.error = one_line(exc)
                return
        names = msg.names
        if names is not self._names and names != self._names:
            try:
                self._map(names)
            except ConfigError as exc:
                self.error = one_line(exc)
                return
        values = msg.position
        if values.size != len(names):
            return
        stamp = msg.stamp_ns
        if stamp != self._answered:
            # a repeated stamp is the plant asking again: answer it again, without stepping
            forces = np.asarray(self.controller.update(values[self._index]), dtype=float)
            if self.encoder is None or self.encoder.frame_id != msg.frame_id:
                self.encoder = cdr.JointStateEncoder(list(self.controller.actuator_names), ("effort",),
                                                     frame_id=msg.frame_id)
            self.msg = self.encoder.encode(stamp, forces)
            self._answered = stamp
        runtime.publish(self.pub, self.msg)
        self.count += 1
        self.seen_plant = True

    @property
    def run_over(self) -> bool:
        """The last measurement is answered, or the plant has left after the run started."""
        return self._answered == self.last_stamp_ns or (self.seen_plant and self.sub.get_publisher_count() == 0)


def _run(node: ControllerNode, executor, stop) -> int:
    if node.idle:
        node.get_logger().info(f"controller '{node.config.controller}': a passive run has no controller to run; "
                               "exiting (set controller to pid_seed, pid_tuned, skyhook, ... for an active run)")
        return 0
    if node.config.mode == "realtime":
        why = runtime.realtime_priority(node.config.priority_of("controller"))
        if why:
            node.get_logger().warning(why)
    runtime.spin_until(executor, stop, lambda: node.error is not None or node.run_over)
    node.summarised = True
    counts = {itf.COMMANDS.name: node.count, itf.DIAGNOSTICS.name: 1}
    end_ns = stamp_ns(node.config.n_steps, node.config.rate_hz)  # t_n, as the plant's summary
    runtime.publish(node.pub_diag, runtime.node_summary(node, SUMMARY_STATUS, end_ns, counts,
                                                        {"error": node.error or ""}))
    delivered = runtime.deliver(executor, node.recorder, [node.pub, node.pub_diag], counts,
                                summary_of=node.get_fully_qualified_name())
    print(json.dumps({"node": "controller", "counts": counts, "all_delivered": delivered,
                      "stopped_by": stop.signal_name, "error": node.error}), flush=True)
    if node.error:
        print(f"controller: error: {node.error}", file=sys.stderr, flush=True)
        return 2
    return 0


def main(args: Sequence[str] | None = None) -> int:
    return runtime.node_main("controller", lambda context: ControllerNode(context=context), _run, args,
                             usage=lambda: usage("controller", SUMMARY, PARAMETERS))


if __name__ == "__main__":
    sys.exit(main())
