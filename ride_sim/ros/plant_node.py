"""The plant node: steps the vehicle + human model and publishes what it measures.

``ros2 run ride_sim plant --ros-args --params-file config/run/default.yaml``

Subscribes to the road (``/ride_sim/road``) and the actuator commands
(``/ride_sim/actuator/commands``); publishes ``/clock``, the sensor signals (a message a step),
the full state and every other output (in blocks of ``state_block_samples`` steps,
ride_sim.wire.blocks; the last block, or a run's steps when it is stopped, goes out at the end),
diagnostics and (latched) the run configuration. See :mod:`ride_sim.wire.topics` for the topics.

The node only moves messages in and out; its parts have no rclpy:

- the loop rules (which command acts when, the watchdog, road gaps):
  :class:`ride_sim.core.plant_loop.PlantLoop`;
- whose commands and road samples are taken: :class:`ride_sim.wire.arbitration.SourceArbiter`;
- the realtime schedule, deadline misses and latencies: :class:`ride_sim.core.pacing.RealtimePacer`,
  driven by :class:`ride_sim.ros.plant_realtime.RealtimeRun`;
- the run summary: :class:`ride_sim.core.run_summary.PlantRunSummary`;
- the measurement messages: :class:`ride_sim.wire.sensor_messages.SensorMessages`;
- the topics, their counts and the diagnostics: :class:`ride_sim.ros.plant_io.PlantStreams`.

lockstep: the node waits until every peer is connected (road, controller, recorder), then
steps whenever the road sample and the command for the next step are in.
realtime: the plant takes step 0 and waits for its answer (the loop is closed before the wall
clock starts), then runs a wall-clock loop at the rate; late commands are held (ZOH), deadline
misses and measurement-to-command latency are counted and reported.
``actuator_delay_steps: 0``: the measurement of step k goes out before the step
(``PlantLoop.measure``); the step then waits for its answer (lockstep) or for up to one period
(realtime), and the state and outputs are published after it.

Commands (docs/CONTROLLER_INTERFACE.md): taken from one publisher only (the first whose command
is valid; another once it has fallen silent or left: a restarted controller), only with this
run's token in ``header.frame_id`` (the plant sends it in every measurement's header; a
controller copies the header of the measurement it answers) and only with the stamp of a
measurement already published. Every rejection is counted by reason and recorded on the
diagnostics topic, naming the publishing node; one refused for its token, stamp or content is
also logged at once, naming the fix (then at most a line every few seconds).

At the end it publishes the run summary on the diagnostics topic (level OK, WARN for fail-safe
steps or held road samples, ERROR for a failed run: :func:`ride_sim.core.run_summary.summary_level`),
waits until every subscriber has acknowledged every message, prints the summary as one JSON line
and exits with the code of :data:`ride_sim.core.run_summary.EXIT_CODES` (0 only for a clean run).
"""

from __future__ import annotations

import json
import secrets
import struct
import sys
import time
from typing import Sequence

import numpy as np
from rclpy.node import Node
from std_msgs.msg import String

from ride_controller import controller_for_run
from ride_road import road_for_run
from ride_sim.core.errors import ConfigError
from ride_sim.core.pacing import RealtimePacer
from ride_sim.core.parameters import PLANT as PARAMETERS
from ride_sim.core.plant_loop import PlantLoop
from ride_sim.core.run_summary import (EXIT_INTERRUPTED, PlantRunSummary, exit_code,
                                       exit_codes_text, key_values, summary_level)
from ride_sim.core.runconfig import dump_document
from ride_sim.core.simtime import measurement_step, stamp_ns, step_of
from ride_sim.ros import runtime
from ride_sim.ros.params import declare_run_parameters, usage
from ride_sim.core.loop_records import EVENTS
from ride_sim.ros.plant_io import PlantStreams, startup_lines
from ride_sim.ros.plant_realtime import RESEND_AFTER_S, RealtimeRun
from ride_sim.ros.pump import LoopPump
from ride_sim.wire import cdr
from ride_sim.wire import topics as itf
from ride_sim.wire.arbitration import SourceArbiter
from ride_sim.wire.blocks import Block, PlantBlocks
from ride_sim.wire.sensor_messages import SensorMessages
from ride_sim.wire.sources import PublisherNames, publisher_gid

__all__ = ["EVENTS", "RESEND_AFTER_S", "PlantNode", "main"]

SUMMARY = ("The plant: steps the vehicle + human model, publishes what it measures, takes actuator "
           "commands.")


class PlantNode(Node):
    """The plant node: wires the plant loop and its parts to topics and the node's loop.

    The loop rules are :class:`PlantLoop`'s, whose commands and road samples are taken under
    :class:`SourceArbiter`'s source rules; realtime runs are paced by :class:`RealtimePacer`
    (:class:`RealtimeRun`); the run summary is :class:`PlantRunSummary`'s; topics and counts are
    :class:`PlantStreams`'.
    """

    def __init__(self, *, context=None, **kwargs):
        super().__init__("plant", context=context, **kwargs)
        self.config, self.extra = declare_run_parameters(self, PARAMETERS)
        cfg, extra = self.config, self.extra
        self.model = cfg.build_model()
        road = road_for_run(cfg)
        controller = controller_for_run(cfg, self.model)
        realtime = cfg.mode == "realtime"
        token = secrets.token_hex(8)  # run-unique: measurements carry it, commands carry it back
        self.document = cfg.document(self.model, road, controller)
        self.document["run_token"] = token
        self.document["namespace"] = self.get_namespace()  # (its topics are under it)
        startup = float(extra["startup_timeout_s"])
        self.loop = PlantLoop(
            self.model, cfg.build_plant(self.model), n_steps=cfg.n_steps, realtime=realtime,
            expect_commands=cfg.has_controller and bool(self.model.actuators), token=token,
            actuator_delay_steps=cfg.actuator_delay_steps, watchdog_timeout_s=cfg.watchdog_s,
            first_command_timeout_s=cfg.watchdog_s if realtime else max(startup, cfg.watchdog_s),
            road_timeout_s=max(cfg.watchdog_s, 5.0))
        sensor_names = cfg.sensor_names(self.model, controller)
        # what real sensors add (noise, bias, quantisation, ...; None: ideal), as offline
        stage = cfg.build_sensor_stage(sensor_names)
        self.sensors = SensorMessages(self.model.output_index, sensor_names, stage, token,
                                      cfg.rate_hz)
        self.pacer = RealtimePacer(cfg.rate_hz, cfg.overrun_policy)
        self.summary = PlantRunSummary(cfg.mode, cfg.n_steps)
        # whose commands are taken: by node name (ride_sim's: /controller), else the first;
        # whose road samples: by node name (the run's road node is /road), '': the first
        # (names relative to this node's namespace: each vehicle of a domain has its own)
        namespace = self.get_namespace()
        command_node = itf.qualified_node_name(
            str(extra["command_node"]).strip()
            or ("" if cfg.external_controller else "controller"), namespace) or None
        road_node = itf.qualified_node_name(str(extra["road_node"]), namespace) or None
        # the road's publishers too: GIDs are unique across topics
        names = PublisherNames(self, (self.resolve_topic_name(itf.COMMANDS.relative),
                                      self.resolve_topic_name(itf.ROAD.relative)), command_node,
                               may_wait=lambda: not self.pacer.running)
        # refused commands are logged at once (a loop waiting for its first command takes no
        # step, and its records go out with steps)
        self.arbiter = SourceArbiter(names, self.loop, command_node=command_node,
                                     road_node=road_node,
                                     log=lambda line: self.get_logger().warning(line))
        self.streams = PlantStreams(self, cfg.mode, self.on_command, self.on_road)
        self.recorder = runtime.RecorderWatch(self) if extra["expect_recorder"] else None
        self.blocks = PlantBlocks(self.model, cfg.state_block_samples, cfg.rate_hz)
        self.decoder = cdr.JointStateDecoder()
        self.road_decoder = cdr.TrajectoryBlockDecoder()
        # lockstep: the watchdog acts even when no message arrives at all (the pump calls on_timer)
        on_timer = None if realtime else runtime.guarded(self.on_timer)
        self.pump = LoopPump(self.streams.inbox, on_timer,
                             min(max(cfg.watchdog_s / 4, 0.001), RESEND_AFTER_S))
        self.started = False
        self.finished = False

    @property
    def plant(self):
        return self.loop.plant

    @property
    def token(self) -> str:
        return self.loop.commands.token

    @property
    def rate(self) -> float:
        return self.config.rate_hz

    @property
    def realtime(self) -> bool:
        return self.loop.realtime

    @property
    def expect_commands(self) -> bool:
        return self.loop.expect_commands

    # -- start-up ------------------------------------------------------------------------------
    def missing_peers(self) -> list[str]:
        """What the plant still waits for before its first step (empty: ready)."""
        return self.streams.missing(bool(self.extra["expect_recorder"]),
                                    self.expect_commands and bool(self.extra["expect_controller"]))

    def peers_ready(self) -> bool:
        return not self.missing_peers()

    def publish_run_config(self) -> None:
        """The run's description, latched: the first message of the run, before any step."""
        self.streams.publish(self.streams.config, String(data=dump_document(self.document)))

    def run_config_recorded(self) -> bool:
        """Whether the recorder says it holds the run configuration (True without a recorder).

        A matched writer is not enough: a sample sent before the reader's side has matched
        reaches it only after the writer's next heartbeat, and a bag without its run description
        cannot be analysed."""
        return self.recorder is None or self.recorder.has({itf.RUN_CONFIG.name: 1})

    def start(self) -> None:
        self.started = True
        self.summary.wall_start = time.perf_counter()
        self.loop.started_wall_s = self.summary.wall_start

    # -- callbacks -----------------------------------------------------------------------------
    def on_road(self, raw: bytes, info=None) -> None:
        """A block of road samples (trajectory_msgs/JointTrajectory, see cdr.RoadBlockEncoder)."""
        try:
            block = cdr.decode_road_block(raw, self.road_decoder)
        except (ValueError, struct.error):  # not a JointTrajectory of the road's layout: dropped
            return
        source = publisher_gid(info)
        allowed, name = self.arbiter.road_allowed(source)
        steps = [step_of(block.stamp_ns + offset, self.rate) for offset in block.offsets_ns]
        self.loop.on_road_block(steps, block.names, block.z, block.vz, time.perf_counter(),
                                source=source, source_allowed=allowed, source_name=name)
        if not self.realtime:
            self.try_step()

    def on_command(self, raw: bytes, info=None) -> None:
        """An actuator command (sensor_msgs/JointState, effort = force in N)."""
        now = time.perf_counter()
        try:
            msg = self.decoder.decode(raw)
        except (ValueError, struct.error):  # not a JointState: dropped, as rclpy would
            return
        answered = measurement_step(msg.stamp_ns, self.rate)
        accepted = self.arbiter.take_command(answered, msg.names, msg.effort, now,
                                             token=msg.frame_id, source=publisher_gid(info))
        if self.realtime:
            if accepted:
                self.pacer.answer_taken(answered, now)
            return
        if accepted:  # lockstep: the first answer closes the loop (see PlantRunSummary)
            self.summary.loop_closed(now, self.loop.counters.steps)
        self.try_step()

    def on_timer(self) -> None:
        """Watchdog tick (lockstep): step if a timeout allows it, re-send an unanswered measurement.

        The controller reads the sensors best effort, so a sample can be lost, most likely the
        very first one, sent the moment this side sees the controller, which may not see this
        side yet. The same measurement (same stamp) is sent again while its answer is overdue; the
        controller answers a repeated stamp with its previous command, without stepping its state.
        """
        if not self.started or self.finished:
            return
        loop = self.loop
        now = time.perf_counter()
        if (self.expect_commands and loop.road_ready() and loop.awaiting_answer()
                and now - self.sensors.sent_wall > RESEND_AFTER_S
                and not loop.watchdog_expired(now)):
            self.streams.publish(self.streams.sensors, self.sensors.last)
            self.summary.resent += 1
            self.sensors.mark_sent(now)
        self.try_step()

    def drain(self, executor, limit: int = 64) -> None:
        """Handle every road sample and command that has arrived (up to ``limit``), without
        waiting: a loop running late must not let them pile up in its own queue."""
        self.streams.inbox.take_all(limit)

    def destroy_node(self):
        self.streams.close()
        return super().destroy_node()

    # -- one step ------------------------------------------------------------------------------
    def try_step(self) -> None:
        """lockstep: take every step (and delay 0: publish every measurement) that is due now."""
        if not self.started or self.finished:
            return
        loop = self.loop
        while not loop.done:
            now = time.perf_counter()
            if loop.lockstep_ready(now):
                self.do_step(now)
            elif loop.measurement_due(now):  # delay 0: measurement k goes out before step k
                self.publish_measurement(loop.k, loop.measure(now))
            else:
                break
        if loop.done:
            self.finish()

    def publish_measurement(self, k: int, y: np.ndarray) -> None:
        """The sensor message of step k from the plant outputs ``y`` (through the sensor models);
        counted by :meth:`do_step`, once per step."""
        raw = self.sensors.encode(k, y)
        if self.realtime:
            self.pacer.measurement_sent(k, time.perf_counter())
        self.streams.publish(self.streams.sensors, raw, counted=False)
        self.sensors.mark_sent(time.perf_counter())

    def do_step(self, wall_s: float) -> None:
        """Run step k; publish its measurement (delay >= 1), clock, block and new faults."""
        loop, streams = self.loop, self.streams
        k = loop.k
        y = loop.step(wall_s)
        ns = stamp_ns(k, self.rate)
        if not loop.measures_before_step:  # (delay 0: it went out before the step)
            self.publish_measurement(k, y)
        if self.config.clock_due(k):
            streams.publish(streams.clock, cdr.clock_cdr(ns))
        self.publish_block(self.blocks.add(k, y, loop.inputs))
        if loop.done:
            self.publish_block(self.blocks.flush())  # the last, shorter block
        streams.count(streams.sensors)
        if streams.faults_unsent(loop.counters.faults):
            streams.publish_faults(loop.counters.faults, ns, self.model.name)

    def publish_block(self, block: Block | None) -> None:
        """A full (or the last) block of state and outputs (ride_sim.wire.blocks); blocks are where
        non-finite outputs are found (once a block, not once a step)."""
        if block is None:
            return
        bad = self.blocks.first_non_finite_step
        if bad is not None:
            self.summary.problem(f"non-finite plant output at step {bad}")
        self.streams.publish(self.streams.state, block.state)
        self.streams.publish(self.streams.outputs, block.outputs)

    # -- end -----------------------------------------------------------------------------------
    def finish(self) -> None:
        """End the run: the last block, faults not yet sent, then the summary (:attr:`summary`)."""
        if self.finished:
            return
        self.finished = True
        self.summary.wall_end = time.perf_counter()
        loop, streams = self.loop, self.streams
        self.publish_block(self.blocks.flush())  # a run stopped mid-block: the steps it took
        ns = stamp_ns(loop.k, self.rate)
        if streams.faults_unsent(loop.counters.faults):
            # faults found after the last step (a command rejected in the last drain): in the bag
            # before the summary that counts them
            streams.publish_faults(loop.counters.faults, ns, self.model.name)
        streams.count(streams.diag)  # the summary itself, which holds the counts
        steps = loop.counters.steps
        document = self.summary.document(
            loop.counters, counts=streams.counts, command_source=self.arbiter.final_source_name(),
            actuator_limited=self.plant.limited_samples,
            semi_active_clipped=getattr(self.plant, "semi_active_clipped", 0),
            realtime=self.pacer.figures(steps) if self.realtime else None)
        streams.publish_summary(key_values(document), ns, level=summary_level(document),
                                hardware_id=self.model.name)


def _run(node: PlantNode, executor, stop) -> int:
    actuators = node.loop.commands.actuator_names if node.expect_commands else None
    for line in startup_lines(node.sensors.names, actuators, node.resolve_topic_name):
        node.get_logger().info(line)
    ready = node.pump.until(executor, stop, node.peers_ready,
                            deadline_s=float(node.extra["startup_timeout_s"]))
    if not ready:
        if stop.requested:
            return EXIT_INTERRUPTED
        raise ConfigError(f"peers did not connect within {node.extra['startup_timeout_s']} s "
                          f"({'; '.join(node.missing_peers()) or 'they came just now'}; "
                          "road, controller and recorder running in the same ROS domain?)",
                          source="plant")
    if node.realtime:
        why = runtime.realtime_priority(node.config.priority_of("plant"))
        if why:
            node.get_logger().warning(why)
        # the wall clock starts once the first road sample is in
        node.pump.until(executor, stop, node.loop.road_ready, deadline_s=10.0)
    node.publish_run_config()
    timeout = float(node.extra["startup_timeout_s"])
    if not node.pump.until(executor, stop, node.run_config_recorded, deadline_s=timeout):
        if stop.requested:
            return EXIT_INTERRUPTED
        raise ConfigError(f"the recorder did not confirm {itf.RUN_CONFIG.name} "
                          f"within {timeout:g} s "
                          f"(its status on {node.recorder.topic} shows no message on that "
                          "topic): "
                          "the run would have no description",
                          source="plant")
    node.start()
    progress_period = float(node.extra["progress_period_s"])
    next_progress = time.monotonic() + progress_period
    if node.realtime:
        RealtimeRun(node).run(executor, stop)
    else:
        node.try_step()
        while not stop.requested and not node.finished:
            node.pump(executor, 0.1)
            if progress_period > 0 and time.monotonic() >= next_progress:
                next_progress += progress_period
                print(json.dumps({"progress": node.loop.k / node.config.n_steps}), file=sys.stderr,
                      flush=True)
    if not node.finished:
        node.finish()
        node.summary.final["stopped_by"] = stop.signal_name
    streams = node.streams
    final = node.summary.final
    final["all_delivered"] = runtime.deliver(executor, node.recorder, streams.publishers,
                                             streams.counts,
                                             summary_of=node.get_fully_qualified_name())
    print(json.dumps(final), flush=True)
    interrupted = stop.requested and node.loop.k < node.config.n_steps
    return exit_code(final, delivered=final["all_delivered"], interrupted=interrupted)


def main(args: Sequence[str] | None = None) -> int:
    return runtime.node_main("plant", lambda context: PlantNode(context=context), _run, args,
                             usage=lambda: usage("plant", SUMMARY, PARAMETERS)
                             + f"\n\nexit codes:\n{exit_codes_text()}")


if __name__ == "__main__":
    sys.exit(main())
