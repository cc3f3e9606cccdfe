"""The road node: publishes every contact's elevation and vertical velocity, ahead of the plant.

``ros2 run ride_sim road --ros-args --params-file config/run/default.yaml``

It evaluates the run's road (the ``road`` parameter, with ``road_seed`` and ``road_speed_m_s``)
for the model's contacts at t_k = k / rate and publishes ``/ride_sim/road`` in blocks of
``road_block_samples`` samples (trajectory_msgs/JointTrajectory: joint_names = contacts, one
point per sample with positions = z in m, velocities = dz/dt in m/s and time_from_start = t_k
minus the block's stamp, header stamp = the block's first t_k). It follows the plant's
``/clock`` and stays at most ``road_ahead_samples`` samples ahead of it, so the plant never
waits for the road and the road never floods the plant; a block goes out once it fits in that
window whole (the last one may be shorter). When it is done (every sample out and the plant's
last step taken, or the plant gone; a road that fell behind first answers every /clock it has
received) it publishes its summary on ``/ride_sim/diagnostics``
(status ``ride_sim/road/summary``: the messages it published per topic, see
:func:`ride_sim.ros.runtime.node_summary`), so that the recorder waits for road blocks that come
late, and exits once the recorder holds them. Samples are
computed in chunks with the offline engine's own sampling (:func:`ride_sim.core.engine.road_inputs`, a
zero-order hold of 1 / rate), a pure function of t, so the values equal the offline engine's bit
for bit.
"""

from __future__ import annotations

import json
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
# because a chunk is one burst of work that publishes nothing until it is done: 1,000 samples of
# the ISO 8608 road (2,000 harmonics) took 17-24 ms, longer than the lead the road keeps at 2 kHz
# once it is starved, and the plant held the road at every 1,000th step; 100 take 1.4 ms, and
# cost less per sample too (14 us against 17-24: the work arrays stay in the cache).
CHUNK = 100
SUMMARY_STATUS = "ride_sim/road/summary"
SUMMARY = "The road: publishes every contact's elevation and vertical velocity, ahead of the plant."


class RoadNode(Node):
    def __init__(self, *, context=None, **kwargs):
        super().__init__("road", context=context, **kwargs)
        self.config, self.extra = declare_run_parameters(self, PARAMETERS)
        # the plant's latched run configuration must hash as this node's (else: refused, see _run)
        self.plant_config = PlantConfigCheck(self, self.config)
        self.model = self.config.build_model()
        self.road = road_for_run(self.config)
        self.pub = self.create_publisher(
            JointTrajectory, itf.ROAD.name, loop_stream_qos(self.config.mode)
        )
        # created now: a node that publishes on the diagnostics topic owes the recorder a summary
        self.pub_diag = self.create_publisher(DiagnosticArray, itf.DIAGNOSTICS.name, STREAM_QOS)
        # raw clock in, exact CDR bytes out (see ride_sim.wire.cdr)
        self.sub = self.create_subscription(
            ClockMsg, itf.CLOCK.name, runtime.guarded(self.on_clock), STREAM_QOS, raw=True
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
        return self.config.rate_hz

    @property
    def n_steps(self) -> int:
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
        that never comes while the plant waits for the road. A lockstep run of the test suite
        ended that way once: the road published its first 4 blocks (200 samples) and no more, and
        the plant ran the other 1,800 steps on a held road sample after its 30 s watchdog. This
        wait is the likely cure (the run's logs were gone before the road's /clock count was read).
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
        return not self.missing_peers()

    def _samples(self, k: int, m: int) -> tuple[np.ndarray, np.ndarray]:
        """z and dz/dt of samples k .. k + m - 1, shape (m, contacts)."""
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
        """Every sample is out and the plant has taken its last step, or the plant has left, or
        the plant's run configuration differs from this node's."""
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
    runtime.publish(
        node.pub_diag,
        runtime.node_summary(
            node, SUMMARY_STATUS, stamp_ns(node.n_steps, node.rate), counts, {"samples": node.count}
        ),
    )
    delivered = runtime.deliver(
        executor,
        node.recorder,
        [node.pub, node.pub_diag],
        counts,
        summary_of=node.get_fully_qualified_name(),
    )
    print(
        json.dumps(
            {
                "node": "road",
                "counts": counts,
                "samples": node.count,
                "all_delivered": delivered,
                "stopped_by": stop.signal_name,
            }
        ),
        flush=True,
    )
    return 0


def main(args: Sequence[str] | None = None) -> int:
    return runtime.node_main(
        "road",
        lambda context: RoadNode(context=context),
        _run,
        args,
        usage=lambda: usage("road", SUMMARY, PARAMETERS),
    )


if __name__ == "__main__":
    sys.exit(main())
