"""The road node: publishes every contact's elevation and vertical velocity, ahead of the plant.

``ros2 run ride_sim road --ros-args --params-file config/run/default.yaml``

It samples the run's road (``road``, ``road_seed``, ``road_speed_m_s``) under the model's
contacts at t_k = k / rate (z in m, dz/dt in m/s) and publishes ``/ride_sim/road`` in blocks of
``road_block_samples`` samples (the layout: docs/USAGE.md, the topic table), at most
``road_ahead_samples`` ahead of the plant's ``/clock``. The samples are the offline engine's
(:func:`ride_sim.core.engine.road_inputs`), bit for bit. When done it publishes its summary on
``/ride_sim/diagnostics`` (status ``ride_sim/road/summary``) and exits once the recorder holds
its messages.
"""

from __future__ import annotations

import struct
import sys
from typing import Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from trajectory_msgs.msg import JointTrajectory

from ride_sim.wire import cdr
from ride_sim.wire import topics as itf
from ride_sim.core.engine import road_inputs
from ride_sim.core.errors import ConfigError
from ride_sim.core.parameters import ROAD as PARAMETERS
from ride_sim.ros import runtime
from ride_sim.ros.params import PlantConfigCheck, declare_run_parameters, usage
from ride_sim.ros.qos import STREAM_QOS, loop_stream_qos
from ride_sim.core.simtime import stamp_ns, step_of
from ride_road import road_for_run

# Samples computed at a time (bit-identical whatever the chunk, see ride_road.iso8608). Small,
# because a chunk is one burst of work that publishes nothing until it is done: it must take less
# than the lead the road keeps at 2 kHz once it is starved, and smaller chunks cost less per sample
# too, their work arrays staying in the cache (bench/DESIGN_NOTES.md, "Figures behind constants
# in the code").
CHUNK = 100
SUMMARY_STATUS = "ride_sim/road/summary"
SUMMARY = "The road: publishes every contact's elevation and vertical velocity, ahead of the plant."


class RoadNode(Node):
    """The ``road`` node: the run's road samples, published ahead of the plant's ``/clock``.

    Its parameters are the run parameters and :data:`ride_sim.core.parameters.ROAD`.

    Args:
        context: the rclpy context to create the node in (None: the default one).
        **kwargs: passed on to :class:`rclpy.node.Node`.
    """

    def __init__(self, *, context=None, **kwargs):
        super().__init__("road", context=context, **kwargs)
        self.config, self.extra = declare_run_parameters(self, PARAMETERS)
        # the plant's latched run configuration must hash as this node's (else: refused, see _run)
        self.plant_config = PlantConfigCheck(self, self.config)
        self.model = self.config.build_model()
        self.road = road_for_run(self.config)
        self.pub = self.create_publisher(
            JointTrajectory, itf.ROAD.relative, loop_stream_qos(self.config.mode)
        )
        # created now: a node that publishes on the diagnostics topic owes the recorder a summary
        self.pub_diag = self.create_publisher(DiagnosticArray, itf.DIAGNOSTICS.relative, STREAM_QOS)
        # raw clock in, exact CDR bytes out (see ride_sim.wire.cdr)
        self.sub = self.create_subscription(
            ClockMsg, itf.CLOCK.relative, runtime.guarded(self.on_clock), STREAM_QOS, raw=True
        )
        self.encoder = cdr.RoadBlockEncoder([c.name for c in self.contacts])
        self.recorder = runtime.RecorderWatch(self) if self.extra["expect_recorder"] else None
        self.next_step = 0
        self.plant_step = -1
        self.clocks_received = 0
        self.count = 0  # road samples published
        self.messages = 0  # road messages (blocks) published
        # set once the summary's counts are taken: a /clock that arrives after that (a starved
        # road, spinning to deliver its last messages) publishes nothing the summary would miss
        self.summarised = False
        self._chunk_start = 0
        self._z = np.zeros((0, len(self.contacts)))
        self._vz = self._z

    @property
    def contacts(self):
        """The model's contacts, in the order of a block's columns."""
        return self.model.contacts

    @property
    def rate(self) -> float:
        """The loop rate, Hz."""
        return self.config.rate_hz

    @property
    def n_steps(self) -> int:
        """Steps of the run: samples the road publishes in all."""
        return self.config.n_steps

    @property
    def ahead(self) -> int:
        """How many samples the road keeps ahead of the plant's /clock."""
        return self.config.road_ahead_samples

    @property
    def block(self) -> int:
        """Samples per road message."""
        return self.config.road_block_samples

    def missing_peers(self) -> list[str]:
        """What the road still waits for before its first block (empty: ready).

        Matched endpoints on both sides: the plant's (and recorder's) readers of the road, and this
        node's reader of the plant's /clock. Discovery is not symmetric: the plant sees this reader
        before this reader has matched the plant's writer, and a /clock sent in between is lost
        (volatile). The road follows /clock, so after its first blocks it would wait for a /clock
        that never comes while the plant waits for the road (bench/DESIGN_NOTES.md, "Road and
        plant discovery at start-up"). This wait is the likely cure.
        """
        missing = []
        wanted = 1 + (1 if self.extra["expect_recorder"] else 0)
        got = self.pub.get_subscription_count()
        if got < wanted:
            missing.append(
                f"{self.pub.topic_name} has {got} of {wanted} subscribers (plant"
                + (" and recorder)" if wanted > 1 else ")")
            )
        if self.sub.get_publisher_count() < 1:
            missing.append(f"no publisher on {self.sub.topic_name} (plant)")
        return missing

    def peers_ready(self) -> bool:
        """Whether :meth:`missing_peers` is empty."""
        return not self.missing_peers()

    def _samples(self, k: int, m: int) -> tuple[np.ndarray, np.ndarray]:
        """The elevation z (m) and dz/dt (m/s) of samples k .. k + m - 1, each (m, contacts)."""
        if k < self._chunk_start or k + m > self._chunk_start + self._z.shape[0]:
            self._chunk_start = k
            t = np.arange(k, min(k + max(CHUNK, m), self.n_steps)) / self.rate
            # the engine's own sampling (a zero-order hold of 1 / rate: an ideal step keeps its
            # tyre-damper impulse), so the samples equal the offline run's bit for bit
            inputs = road_inputs(self.model, self.road, t, self.rate)
            nc = len(self.contacts)
            self._z, self._vz = inputs[:, :nc], inputs[:, nc:]
        i = k - self._chunk_start
        return self._z[i : i + m], self._vz[i : i + m]

    def publish_ahead(self) -> None:
        """Publish every whole block that fits within ``road_ahead_samples`` of the plant's step.

        The last block of the run may be shorter.
        """
        limit = min(self.n_steps, self.plant_step + 1 + self.ahead)
        while self.next_step < limit and (
            limit - self.next_step >= self.block or limit == self.n_steps
        ):
            k = self.next_step
            m = min(self.block, limit - k)
            z, vz = self._samples(k, m)
            first = stamp_ns(k, self.rate)
            offsets = [stamp_ns(k + i, self.rate) - first for i in range(m)]
            runtime.publish(self.pub, self.encoder.encode(first, offsets, z, vz))
            self.count += m
            self.messages += 1
            self.next_step += m

    def on_clock(self, raw: bytes) -> None:
        """Take the plant's step from a raw /clock message and publish what it lets out.

        Args:
            raw: the CDR bytes of a rosgraph_msgs/Clock (anything else is dropped).
        """
        try:
            ns = cdr.clock_stamp_ns(raw)
        except (ValueError, struct.error):  # not a Clock: dropped, as rclpy would
            return
        self.clocks_received += 1
        self.plant_step = max(self.plant_step, step_of(ns, self.rate))
        if not self.summarised and self.plant_config.problem is None:
            self.publish_ahead()

    @property
    def done(self) -> bool:
        """Whether the road is done.

        True when every sample is out and the plant has taken its last step, when the plant has
        left, or when the plant's run configuration differs from this node's.
        """
        if self.plant_config.problem is not None:
            return True
        if self.next_step >= self.n_steps and self.plant_step >= self.n_steps - 1:
            return True
        return self.plant_step >= 0 and self.sub.get_publisher_count() == 0


def _run(node: RoadNode, executor, stop) -> int:
    if node.config.mode == "realtime":
        # the lowest of the loop's processes (RunConfig.priority_of): it works road_ahead_samples
        # ahead, so it can wait; at normal priority the loop would starve it
        why = runtime.realtime_priority(node.config.priority_of("road"))
        if why:
            node.get_logger().warning(why)

    def mismatch() -> bool:
        return node.plant_config.problem is not None

    if not runtime.spin_until(
        executor,
        stop,
        lambda: node.peers_ready() or mismatch(),
        timeout_sec=0.01,
        deadline_s=float(node.extra["startup_timeout_s"]),
    ):
        if stop.requested:
            return 130
        raise ConfigError(
            f"the plant (and recorder) did not connect in time: {'; '.join(node.missing_peers())}",
            source="road",
        )
    if not mismatch():
        node.publish_ahead()
        runtime.spin_until(executor, stop, lambda: node.done)
    if mismatch():
        raise ConfigError(node.plant_config.problem, source="road")
    # a road that fell behind (starved, stopped) still answers every /clock it has received, so
    # the bag's road topic covers every step the plant announced, held or not
    while not stop.requested:
        before = node.clocks_received
        executor.spin_once(timeout_sec=0.05)
        if node.clocks_received == before:
            break
    node.summarised = True
    counts = {itf.ROAD.name: node.messages, itf.DIAGNOSTICS.name: 1}
    runtime.finish_with_summary(
        node, executor, stop, "road", SUMMARY_STATUS, stamp_ns(node.n_steps, node.rate), counts,
        {"samples": node.count}, printed={"samples": node.count},
    )
    return 0


def main(args: Sequence[str] | None = None) -> int:
    """The ``road`` console script: run the node until the run ends.

    Args:
        args: the command line (None: ``sys.argv``), ROS arguments included.

    Returns:
        The exit status (:func:`ride_sim.ros.runtime.node_main`): 0 when done, 2 for a refused
        configuration (one line on stderr), 1 on another failure, 130 when stopped by a signal.
    """
    return runtime.node_main(
        "road",
        lambda context: RoadNode(context=context),
        _run,
        args,
        usage=lambda: usage("road", SUMMARY, PARAMETERS),
    )


if __name__ == "__main__":
    sys.exit(main())
