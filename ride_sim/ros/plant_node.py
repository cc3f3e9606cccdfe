"""The plant node: steps the vehicle + human model and publishes what it measures.

``ros2 run ride_sim plant --ros-args --params-file config/run/default.yaml``

Subscribes to the road (``/ride_sim/road``) and the actuator commands
(``/ride_sim/actuator/commands``); publishes ``/clock``, the sensor signals (a message a step),
the full state and every other output (in blocks of ``state_block_samples`` steps, ride_sim.wire.blocks;
the last block, or a run's steps when it is stopped, goes out at the end), diagnostics and
(latched) the run configuration. All the loop rules (which
command acts when, the watchdog, road gaps) live in :class:`ride_sim.core.plant_loop.PlantLoop`; this
node only moves messages in and out. See :mod:`ride_sim.wire.topics` for the topics.

lockstep: the node waits until every peer is connected (road, controller, recorder), then
steps whenever the road sample and the command for the next step are in.
realtime: the plant takes step 0 and waits for its answer (the loop is closed before the wall
clock starts), then runs a wall-clock loop at the rate; late commands are held (ZOH), deadline
misses and measurement-to-command latency are counted and reported.
``actuator_delay_steps: 0``: the measurement of step k goes out before the step
(``PlantLoop.measure``); the step then waits for its answer (lockstep) or for up to one period
(realtime), and the state and outputs are published after it.

Commands (docs/CONTROLLER_INTERFACE.md): taken from one publisher only (the first whose command
is valid), only with this run's token in ``header.frame_id`` (the plant sends it in every
measurement's header; a controller copies the header of the measurement it answers) and only
with the stamp of a measurement already published. Every rejection is counted by reason and
recorded on the diagnostics topic, naming the publishing node.

At the end it publishes the run summary on the diagnostics topic, waits until every subscriber
has acknowledged every message, prints the summary as one JSON line and exits 0.
"""

from __future__ import annotations

import json
import secrets
import struct
import sys
import time
from typing import Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from ride_sim.wire import cdr
from ride_sim.wire import topics as itf
from ride_sim.wire.blocks import Block, PlantBlocks
from ride_sim.core.errors import ConfigError
from ride_sim.core.parameters import PLANT as PARAMETERS
from ride_sim.core.plant_loop import REJECT_SOURCE, PlantLoop
from ride_sim.core.runconfig import dump_document
from ride_sim.core.simtime import measurement_step, stamp_ns, step_of
from ride_sim.ros import runtime
from ride_sim.ros.params import declare_run_parameters, usage
from ride_sim.ros.qos import LATCHED_QOS, PEER_STREAM_QOS, STREAM_QOS, describe, loop_stream_qos
from ride_sim.wire.sources import NAME_WAIT_S, PublisherNames, gid_key
from ride_road import road_for_run
from ride_controller import controller_for_run

RESEND_AFTER_S = 0.05  # lockstep: send a measurement again when its answer is this late
EVENTS = ("command_source", "sim_time_on_time")  # recorded with the faults, but not faults: level OK
DRIFT_REPORT_PERIODS = 10  # realtime: sim time this many periods behind wall time is recorded
SPIN_PERIOD_S = 0.1  # how often the plant's loop lets the executor run (the recorder's status; a spin_once(0)
# of the EventsExecutor yields the CPU, which a busy machine may not give back for milliseconds), s
SUMMARY = "The plant: steps the vehicle + human model, publishes what it measures, takes actuator commands."


def percentile(values: Sequence[float], q: float) -> float:
    return float(np.percentile(values, q)) if len(values) else float("nan")


class PlantNode(Node):
    def __init__(self, *, context=None, **kwargs):
        super().__init__("plant", context=context, **kwargs)
        self.config, extra = declare_run_parameters(self, PARAMETERS)
        self.extra = extra
        cfg = self.config
        self.model = cfg.build_model()
        road = road_for_run(cfg)
        controller = controller_for_run(cfg, self.model)
        self.expect_commands = cfg.has_controller and bool(self.model.actuators)
        self.actuators = [a.name for a in self.model.actuators] if self.expect_commands else []
        self.sensor_names = cfg.sensor_names(self.model, controller)
        # what real sensors add (noise, bias, quantisation, ...; None: ideal), as the offline engine applies it
        self.sensor_stage = cfg.build_sensor_stage(self.sensor_names)
        # run-unique: a measurement carries it in header.frame_id, a command must carry it back
        self.token = secrets.token_hex(8)
        self.document = cfg.document(self.model, road, controller)
        self.document["run_token"] = self.token
        self.plant = cfg.build_plant(self.model)
        self.realtime = cfg.mode == "realtime"
        startup = float(extra["startup_timeout_s"])
        self.loop = PlantLoop(self.model, self.plant, n_steps=cfg.n_steps, expect_commands=self.expect_commands,
                              actuator_delay_steps=cfg.actuator_delay_steps,
                              watchdog_timeout_s=cfg.watchdog_s, realtime=self.realtime,
                              first_command_timeout_s=cfg.watchdog_s if self.realtime else max(startup, cfg.watchdog_s),
                              road_timeout_s=max(cfg.watchdog_s, 5.0), token=self.token)
        self.command_source_name: str | None = None
        self.noted_sources: set[bytes] = set()  # second publishers already named in a diagnostic
        self.clock_running = False  # realtime: the wall-clock loop has started
        # whose commands are taken: by node name (a ride_sim controller is /controller), else the first
        name = str(extra["command_node"]).strip()
        self.command_node: str | None = name or (None if cfg.external_controller else "/controller")
        # whose road samples are taken: by node name (the run's road node is /road), '': the first
        self.road_node: str | None = str(extra["road_node"]).strip() or None
        # the node of each command (and road) publisher, from the graph (shared with the controller's
        # sensor check; the road's publishers too: GIDs are unique across topics)
        self.command_sources = PublisherNames(self, (itf.COMMANDS.name, itf.ROAD.name), self.command_node,
                                              may_wait=lambda: not (self.realtime and self.clock_running))
        self.rate = cfg.rate_hz
        self.sensor_cols = np.array([self.model.output_index(n) for n in self.sensor_names], dtype=int)

        # publishers (sensors first: it is on the loop's critical path); the two streams that
        # nodes other than the recorder read never block on them (see qos.PEER_STREAM_QOS)
        self.pub_sensors = self.create_publisher(JointState, itf.SENSORS.name, PEER_STREAM_QOS)
        self.pub_clock = self.create_publisher(ClockMsg, itf.CLOCK.name, PEER_STREAM_QOS)
        # the recorder's streams: keep-all in lockstep (a slow recorder slows the loop, nothing is
        # lost), keep-last in realtime (a stalled recorder must never hold the wall-clock loop: it
        # loses what it missed, and the run reports it, see qos.loop_stream_qos)
        recorder_qos = loop_stream_qos(cfg.mode)
        self.pub_state = self.create_publisher(JointTrajectory, itf.STATE.name, recorder_qos)
        self.pub_outputs = self.create_publisher(JointTrajectory, itf.OUTPUTS.name, recorder_qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, itf.DIAGNOSTICS.name, recorder_qos)
        self.pub_config = self.create_publisher(String, itf.RUN_CONFIG.name, LATCHED_QOS)
        self.publishers_ = [self.pub_sensors, self.pub_clock, self.pub_state, self.pub_outputs, self.pub_diag,
                            self.pub_config]
        self.counts = {itf.SENSORS.name: 0, itf.CLOCK.name: 0, itf.STATE.name: 0, itf.OUTPUTS.name: 0,
                       itf.DIAGNOSTICS.name: 0, itf.RUN_CONFIG.name: 0}
        # raw: the bytes are read by cdr.JointStateDecoder, not turned into Python messages by rclpy
        # with MessageInfo too: road samples are taken from one publisher only
        # taken by the plant's own loop (self.pump), not by the executor
        # (the commands first: the inbox takes in this order, and a command a step is on the
        # loop's critical path, a road block every road_block_samples steps is not)
        self.inbox = runtime.InfoInbox(self)
        # with MessageInfo (the publisher's GID): commands are taken from one publisher only
        self.sub_cmd = self.inbox.subscribe(JointState, itf.COMMANDS.name, STREAM_QOS,
                                            runtime.guarded(self.on_command_with_info))
        self.sub_road = self.inbox.subscribe(JointTrajectory, itf.ROAD.name, STREAM_QOS,
                                             runtime.guarded(self.on_road_with_info))
        self.recorder = runtime.RecorderWatch(self) if self.extra["expect_recorder"] else None

        # the streams as exact CDR bytes, names serialised once (see ride_sim.wire.cdr)
        self.enc_sensors = cdr.JointStateEncoder(self.sensor_names, ("position",), frame_id=self.token)
        self.blocks = PlantBlocks(self.model, cfg.state_block_samples, self.rate)
        self.decoder = cdr.JointStateDecoder()
        self.road_decoder = cdr.TrajectoryBlockDecoder()
        self.last_sensors = b""

        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.started = False
        self.finished = False
        self.faults_sent = 0
        # realtime measurements
        self.sensor_wall: dict[int, float] = {}
        self.latencies_s: list[float] = []
        self.lateness_s: list[float] = []
        self.deadline_misses = 0
        self.ticks_skipped = 0  # realtime, overrun policy skip: deadlines dropped
        self.drift_s = self.drift_max_s = 0.0  # realtime: sim time behind wall time (last, max), s
        self.drift_reported = False
        self._drift_noted_step = -10**9
        self.commands_not_in_time = 0
        self.wall_start = 0.0
        self.wall_end = 0.0
        # lockstep with a controller: when its first answer came, and how many steps had run by then
        self.loop_closed_wall: float | None = None
        self.steps_before_loop_closed = 0
        self.error: str | None = None
        # lockstep: the watchdog must act even when no message arrives at all (self.pump calls on_timer)
        self.timer_period_s = min(max(cfg.watchdog_s / 4, 0.001), RESEND_AFTER_S)
        self._next_timer = 0.0
        self._on_timer = runtime.guarded(self.on_timer)
        self._next_spin = 0.0
        self.sensors_sent_wall = 0.0
        self.resent = 0
        self.messages_in = 0  # road samples and commands taken (drain() stops when none came)

    def pump_until(self, executor, stop, done, *, deadline_s: float) -> bool:
        """:meth:`pump` until ``done()`` (True), a signal or ``deadline_s`` (False)."""
        end = time.monotonic() + deadline_s
        while not stop.requested:
            if done():
                return True
            if time.monotonic() >= end:
                return False
            self.pump(executor, 0.01)
        return bool(done())

    # -- start-up ------------------------------------------------------------------------------
    def missing_peers(self) -> list[str]:
        """What the plant still waits for before its first step (empty: ready)."""
        rec = 1 if self.extra["expect_recorder"] else 0
        ctl = 1 if (self.expect_commands and self.extra["expect_controller"]) else 0
        missing = []
        # matched endpoints, not just graph entries: a message sent before the match is lost (the
        # latched run configuration too: a late match gets it only after a heartbeat, seconds
        # later, and a run stopped before that had a bag without it)
        wanted = [(self.pub_sensors, rec + ctl, "recorder and controller"), (self.pub_clock, rec + 1, "recorder and road"),
                  (self.pub_state, rec, "recorder"), (self.pub_outputs, rec, "recorder"), (self.pub_diag, rec, "recorder"),
                  (self.pub_config, rec, "recorder")]
        for pub, n, who in wanted:
            got = pub.get_subscription_count()
            if got < n:
                missing.append(f"{pub.topic_name} has {got} of {n} subscribers ({who})")
        if self.sub_road.get_publisher_count() < 1:
            missing.append(f"no publisher on {self.sub_road.topic_name} (road)")
        if ctl and self.sub_cmd.get_publisher_count() < 1:
            missing.append(f"no publisher on {self.sub_cmd.topic_name} (controller)")
        return missing

    def startup_lines(self) -> list[str]:
        """What the plant tells a user at start-up: the sensors, and how to attach a controller."""
        lines = [f"sensors on {itf.SENSORS.name} ({itf.SENSORS.msgtype}, position, SI units): "
                 + ", ".join(self.sensor_names)]
        if self.expect_commands:
            lines.append(f"waiting for commands on {itf.COMMANDS.name} ({itf.COMMANDS.msgtype}, effort = force in N; "
                         f"QoS {describe(STREAM_QOS)}; actuators: {', '.join(self.actuators)}; header copied from "
                         f"the measurement answered; see docs/CONTROLLER_INTERFACE.md)")
        else:
            lines.append("passive run: no commands are taken")
        return lines

    def peers_ready(self) -> bool:
        return not self.missing_peers()

    def publish_run_config(self) -> None:
        """The run's description, latched: the first message of the run, before any step."""
        msg = String(data=dump_document(self.document))
        runtime.publish(self.pub_config, msg)
        self.counts[itf.RUN_CONFIG.name] += 1

    def run_config_recorded(self) -> bool:
        """Whether the recorder says it holds the run configuration (True without a recorder).

        A matched writer is not enough: DDS matches a writer to a reader and the reader to the
        writer separately, and a sample sent before the reader's side has matched reaches it
        only after the writer's next heartbeat, seconds later. A plant that crashed before that
        left a bag without its run description, which nothing can analyse."""
        return self.recorder is None or self.recorder.has({itf.RUN_CONFIG.name: 1})

    def start(self) -> None:
        self.started = True
        self.wall_start = time.perf_counter()
        self.loop.started_wall_s = self.wall_start

    # -- callbacks -----------------------------------------------------------------------------
    def _decode(self, raw: bytes):
        try:
            return self.decoder.decode(raw)
        except (ValueError, struct.error):  # not a JointState: dropped, as rclpy would
            return None

    def on_road_with_info(self, raw: bytes, info) -> None:
        self.on_road(raw, info)

    def on_road(self, raw: bytes, info=None) -> None:
        """A block of road samples (trajectory_msgs/JointTrajectory, see ride_sim.wire.cdr.RoadBlockEncoder)."""
        self.messages_in += 1
        try:
            block = cdr.decode_road_block(raw, self.road_decoder)
        except (ValueError, struct.error):  # not a JointTrajectory of the road's layout: dropped
            return
        source = gid_key(info["publisher_gid"]) if info and info.get("publisher_gid") else None
        # (the source the loop is locked to was allowed when it was taken: no graph lookup a block)
        allowed = self.road_node is None or source is None or source == self.loop.road_source \
            or self.resolve_name(source) == self.road_node
        now = time.perf_counter()
        steps = [step_of(block.stamp_ns + offset, self.rate) for offset in block.offsets_ns]
        self.loop.on_road_block(steps, block.names, block.z, block.vz, now, source=source, source_allowed=allowed,
                                source_name=None if allowed else self.source_name(source))
        if not self.realtime:
            self.try_step()

    def on_command_with_info(self, raw: bytes, info) -> None:
        self.on_command(raw, info)

    def destroy_node(self):
        self.inbox.close()
        return super().destroy_node()

    def pump(self, executor, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` for road samples or commands and handle every one that is in
        (in this thread); the executor (the recorder's status) gets a turn every SPIN_PERIOD_S,
        and in lockstep the watchdog (on_timer) every ``timer_period_s``."""
        now = time.perf_counter()
        if now >= self._next_spin:
            self._next_spin = now + SPIN_PERIOD_S
            executor.spin_once(timeout_sec=0.0)
        if not self.realtime and now >= self._next_timer:
            self._next_timer = now + self.timer_period_s
            self._on_timer()
        wait = min(timeout_s, self._next_spin - now, SPIN_PERIOD_S)
        if not self.realtime:
            wait = min(wait, self._next_timer - now)
        if self.inbox.take_all() == 0 and wait > 0:
            if self.inbox.wait(wait):
                self.inbox.take_all()

    def source_name(self, gid: bytes) -> str:
        """The node that owns publisher ``gid`` (see PublisherNames.name)."""
        return self.command_sources.name(gid)

    def resolve_name(self, gid: bytes, wait_s: float = NAME_WAIT_S) -> str:
        """``source_name``, waiting for the graph to name a new publisher (see PublisherNames.resolve)."""
        return self.command_sources.resolve(gid, wait_s)

    def source_allowed(self, gid: bytes | None) -> bool:
        """Whether publisher ``gid`` may be the command source: the node named ``command_node``
        (for a ride_sim controller, /controller); anyone for an external one without a name."""
        return self.command_sources.allowed(gid)

    def _source_present(self, gid: bytes, now: float) -> bool:
        """Whether publisher ``gid`` is still in the graph (see PublisherNames.present)."""
        return self.command_sources.present(gid, now)

    def on_command(self, raw: bytes, info=None) -> None:
        self.messages_in += 1
        now = time.perf_counter()
        msg = self._decode(raw)
        if msg is None:
            return
        loop = self.loop
        source = gid_key(info["publisher_gid"]) if info and info.get("publisher_gid") else None
        answered = measurement_step(msg.stamp_ns, self.rate)
        if source is not None and loop.source is not None and source != loop.source \
                and not self._source_present(loop.source, now):
            # the first publisher has left (a controller restarted): the next valid one takes over
            old = loop.release_source()
            loop.record("command_source_lost", f"{self.source_name(old)} no longer publishes commands")
        before = loop.counters.rejected_by_reason.get(REJECT_SOURCE, 0)
        had_source = loop.source is not None
        # (the source the loop is locked to was allowed when it was taken: no graph lookup a step)
        allowed = (source is not None and source == loop.source) or self.source_allowed(source)
        accepted = loop.on_command(answered, msg.names, msg.effort, now, token=msg.frame_id, source=source,
                                   source_allowed=allowed)
        if accepted and self.loop_closed_wall is None and not self.realtime:
            # lockstep: the first answer closes the loop (see summary: stepping_s)
            self.loop_closed_wall, self.steps_before_loop_closed = now, loop.counters.steps
        if accepted and not had_source:
            self.command_source_name = self.resolve_name(source) if source is not None else "unknown"
            loop.record("command_source", f"commands taken from {self.command_source_name}"
                        + ("" if source is None else f" (publisher gid {source.hex()})"))
        elif loop.counters.rejected_by_reason.get(REJECT_SOURCE, 0) > before and source not in self.noted_sources:
            # the first command of a second publisher: name both
            self.noted_sources.add(source)
            taken = self.command_source_name or self.command_node
            loop.record("second_command_publisher", f"{self.source_name(source)} also publishes commands: rejected; "
                        f"commands are taken from {taken}")
        if self.realtime:
            sent = self.sensor_wall.pop(answered, None) if accepted else None
            if sent is not None:
                self.latencies_s.append(now - sent)
        else:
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
                and now - self.sensors_sent_wall > RESEND_AFTER_S and not loop.watchdog_expired(now)):
            runtime.publish(self.pub_sensors, self.last_sensors)
            self.counts[itf.SENSORS.name] += 1
            self.resent += 1
            self.sensors_sent_wall = now
        self.try_step()

    def try_step(self) -> None:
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

    # -- one step ------------------------------------------------------------------------------
    def publish_measurement(self, k: int, y: np.ndarray) -> None:
        """The sensor message of step k from the plant outputs ``y`` (through the sensor models)."""
        ns = stamp_ns(k, self.rate)
        readings = y[self.sensor_cols] if self.sensor_stage is None else self.sensor_stage.apply(y[self.sensor_cols])
        self.last_sensors = self.enc_sensors.encode(ns, readings)
        if self.realtime:
            self.sensor_wall[k] = time.perf_counter()
            if len(self.sensor_wall) > self.rate:  # measurements a second old are never answered now
                del self.sensor_wall[next(iter(self.sensor_wall))]
        runtime.publish(self.pub_sensors, self.last_sensors)
        self.sensors_sent_wall = time.perf_counter()

    def do_step(self, wall_s: float) -> None:
        k = self.loop.k
        y = self.loop.step(wall_s)
        ns = stamp_ns(k, self.rate)
        if not self.loop.measures_before_step:  # (delay 0: it went out before the step)
            self.publish_measurement(k, y)
        if self.config.clock_due(k):
            runtime.publish(self.pub_clock, cdr.clock_cdr(ns))
            self.counts[itf.CLOCK.name] += 1
        self.publish_block(self.blocks.add(k, y, self.loop.inputs))
        if self.loop.done:
            self.publish_block(self.blocks.flush())  # the last, shorter block
        self.counts[itf.SENSORS.name] += 1
        if len(self.loop.counters.faults) > self.faults_sent:
            self.publish_faults(ns)

    def publish_block(self, block: Block | None) -> None:
        """A full (or the last) block of state and outputs (ride_sim.wire.blocks); the blocks are where
        non-finite outputs are found (once a block, not once a step)."""
        if block is None:
            return
        bad = self.blocks.first_non_finite_step
        if bad is not None and self.error is None:
            self.error = f"non-finite plant output at step {bad}"
        runtime.publish(self.pub_state, block.state)
        runtime.publish(self.pub_outputs, block.outputs)
        self.counts[itf.STATE.name] += 1
        self.counts[itf.OUTPUTS.name] += 1

    def publish_faults(self, ns: int) -> None:
        new = self.loop.counters.faults[self.faults_sent:]
        self.faults_sent = len(self.loop.counters.faults)
        msg = DiagnosticArray()
        itf.set_stamp(msg.header.stamp, ns)
        log = self.get_logger()
        for fault in new:
            level = DiagnosticStatus.OK if fault.kind in EVENTS or fault.kind.endswith("recovered") \
                else DiagnosticStatus.WARN
            # on the console (and /rosout) too, as a ROS user watches a run; faults are few (each
            # kind at most once per second of sim time for rejected commands). (rclpy fixes a
            # call site's severity: one call per level)
            line = f"{fault.kind} at step {fault.step}: {fault.detail}"
            if level == DiagnosticStatus.OK:
                log.info(line)
            else:
                log.warning(line)
            msg.status.append(DiagnosticStatus(level=level, name="ride_sim/plant", message=fault.kind,
                                               hardware_id=self.model.name,
                                               values=[KeyValue(key="step", value=str(fault.step)),
                                                       KeyValue(key="detail", value=fault.detail)]))
        runtime.publish(self.pub_diag, msg)
        self.counts[itf.DIAGNOSTICS.name] += 1

    # -- realtime ------------------------------------------------------------------------------
    def run_realtime(self, executor, stop) -> None:
        """The wall-clock loop: step k is due at start + (k - 1) periods, shifted by the ticks the
        overrun policy skipped (see RunConfig.overrun_policy and :meth:`track_drift`)."""
        period = 1.0 / self.rate
        if not self.close_loop(executor, stop):
            return
        skip = self.config.overrun_policy == "skip"
        # step 0 is taken: the clock starts now, with step 1 due at once
        self.clock_running = True
        start = time.perf_counter()
        self.wall_start = start - period
        self.loop.started_wall_s = start
        k = 1
        while not self.loop.done and not stop.requested:
            deadline = start + (k - 1 + self.ticks_skipped) * period
            while True:
                now = time.perf_counter()
                remaining = deadline - now
                if remaining <= 0:
                    break
                # block until a message or the deadline: under SCHED_FIFO a busy wait would
                # starve the other threads on this core
                self.pump(executor, min(remaining, 0.002))
            now = time.perf_counter()
            late = now - deadline
            self.lateness_s.append(late)
            if late > period:
                self.deadline_misses += 1
                if skip:
                    # this step now; the deadlines that passed meanwhile are dropped, not run late
                    self.ticks_skipped += int(late / period)
            if self.loop.measures_before_step:  # delay 0: measure, then up to one period for the answer
                self.publish_measurement(k, self.loop.measure(time.perf_counter()))
                self.await_answer(executor, stop, k, now + period)
            # the command answering measurement k - delay should be here by now
            if self.actuators and k >= self.config.actuator_delay_steps and not self.loop.command_ready():
                self.commands_not_in_time += 1
            self.do_step(now)
            self.track_drift(k, now - self.wall_start)
            k += 1
            self.drain(executor)
        self.finish()

    def track_drift(self, k: int, wall_s: float) -> None:
        """How far sim time (step k at k / rate) is behind wall time since the start: kept (the
        maximum and the last, in the summary) and recorded on the diagnostics topic whenever it
        passes DRIFT_REPORT_PERIODS periods (``sim_time_behind``) and when it is back within them
        (``sim_time_on_time``); at most once per second of sim time each."""
        behind = wall_s - k / self.rate
        self.drift_s = behind
        self.drift_max_s = max(self.drift_max_s, behind)
        limit = DRIFT_REPORT_PERIODS / self.rate
        if (behind > limit) != self.drift_reported and k - self._drift_noted_step >= self.rate:
            self.drift_reported = behind > limit
            self._drift_noted_step = k
            if self.drift_reported:
                self.loop.record("sim_time_behind", f"sim time {1e3 * behind:.1f} ms behind wall time at step {k} "
                                 f"(overrun policy {self.config.overrun_policy}; {self.ticks_skipped} ticks skipped)")
            else:
                self.loop.record("sim_time_on_time", f"sim time back within {DRIFT_REPORT_PERIODS} periods of wall "
                                 f"time at step {k}")
    def await_answer(self, executor, stop, k: int, until: float) -> None:
        """realtime, delay 0: take messages until the answer to measurement k is in or ``until``."""
        while not self.loop.has_answer(k) and not stop.requested:
            remaining = until - time.perf_counter()
            if remaining <= 0:
                return
            self.pump(executor, min(remaining, 0.002))

    def close_loop(self, executor, stop) -> bool:
        """Realtime start: take step 0, then wait until the controller has answered it.

        Discovery and the controller's first update take an unknown time; a wall clock started
        before the loop is closed would run its first steps fail-safe (the watchdog is a few
        periods). Measurement 0 is sent again every RESEND_AFTER_S (the controller reads best
        effort); no answer within ``startup_timeout_s`` is an error (exit 2).
        """
        self.loop.started_wall_s = time.perf_counter()
        first_measured = self.loop.measures_before_step  # delay 0: step 0 runs on its own answer
        if first_measured:
            self.publish_measurement(0, self.loop.measure(time.perf_counter()))
        else:
            self.do_step(time.perf_counter())
        if not self.expect_commands:
            return True
        timeout = float(self.extra["startup_timeout_s"])
        end = time.monotonic() + timeout
        sent = time.monotonic()
        while not self.loop.has_answer(0):
            if stop.requested:
                return False
            if time.monotonic() > end:
                raise ConfigError(f"no answer to the first measurement on {itf.COMMANDS.name} within {timeout:g} s "
                                  f"(is the controller running, and does it copy the measurement's header?)",
                                  source="plant")
            if time.monotonic() - sent > RESEND_AFTER_S:
                runtime.publish(self.pub_sensors, self.last_sensors)
                self.counts[itf.SENSORS.name] += 1
                self.resent += 1
                sent = time.monotonic()
            self.pump(executor, 0.005)
        if first_measured:
            self.do_step(time.perf_counter())
        return True

    def drain(self, executor, limit: int = 64) -> None:
        """Handle every road sample and command that has arrived (up to ``limit``), without waiting.

        A loop that runs late (no wait before its next tick) and took only one message per tick
        would let the road samples and commands pile up in its own queue, and fall further
        behind on them every tick.
        """
        self.inbox.take_all(limit)

    # -- end -----------------------------------------------------------------------------------
    def stepping_figures(self) -> dict:
        """How fast the loop stepped once it was closed (the summary's ``steps_per_s``).

        ``wall_s`` runs from the start (every peer matched) to the end. In lockstep with a
        controller the loop is closed by the controller's first answer, which can come seconds
        later: discovery is not symmetric, and a controller holds its first answer until it has
        matched the plant and the recorder (in realtime the wall clock starts only then, see
        :meth:`close_loop`). ``first_answer_wait_s`` is that wait; ``stepping_s`` and
        ``steps_per_s`` cover the steps after it, the loop's own speed.
        """
        c = self.loop.counters
        start, steps = self.wall_start, c.steps
        figures: dict = {}
        if self.loop_closed_wall is not None:
            figures["first_answer_wait_s"] = round(self.loop_closed_wall - self.wall_start, 6)
            start, steps = self.loop_closed_wall, c.steps - self.steps_before_loop_closed
        stepping = self.wall_end - start
        figures["stepping_s"] = round(stepping, 6)
        figures["steps_per_s"] = round(steps / stepping, 1) if stepping > 0 else None
        return figures

    def summary(self) -> dict:
        c = self.loop.counters
        if self.loop.source is not None and isinstance(self.loop.source, bytes):
            # the name may not have been in the graph yet when the lock was taken
            self.command_sources.ask_again()
            self.command_source_name = self.source_name(self.loop.source)
        lat = np.array(self.latencies_s) * 1e3
        summary = {
            "node": "plant", "mode": self.config.mode, "steps": c.steps, "n_steps": self.config.n_steps,
            "counts": dict(self.counts), "commands_received": c.commands_received, "commands_used": c.commands_used,
            "commands_rejected": c.commands_rejected, "commands_rejected_by_reason": dict(c.rejected_by_reason),
            "command_source": self.command_source_name, "commands_late": c.commands_late,
            "failsafe_steps": c.failsafe_steps, "road_held_steps": c.road_held_steps, "road_rejected": c.road_rejected,
            "measurements_resent": self.resent,
            "actuator_limited_samples": self.plant.limited_samples,
            "semi_active_clipped_samples": getattr(self.plant, "semi_active_clipped", 0),
            "faults": [f"{f.kind}@{f.step}: {f.detail}" for f in c.faults],
            "wall_s": round(self.wall_end - self.wall_start, 6),
            **self.stepping_figures(),
            "error": self.error,
        }
        if self.realtime:
            late = np.array(self.lateness_s) * 1e3
            summary.update({
                "overrun_policy": self.config.overrun_policy, "ticks_skipped": self.ticks_skipped,
                "sim_behind_wall_ms_end": round(1e3 * self.drift_s, 3),
                "sim_behind_wall_ms_max": round(1e3 * self.drift_max_s, 3),
                "deadline_misses": self.deadline_misses,
                "deadline_miss_fraction": self.deadline_misses / max(c.steps, 1),
                "commands_not_in_time": self.commands_not_in_time,
                "commands_not_in_time_fraction": self.commands_not_in_time / max(c.steps, 1),
                "latency_ms_p50": percentile(lat, 50), "latency_ms_p99": percentile(lat, 99),
                "latency_ms_max": float(lat.max()) if lat.size else float("nan"),
                "tick_lateness_ms_p50": percentile(late, 50), "tick_lateness_ms_p99": percentile(late, 99),
                "tick_lateness_ms_max": float(late.max()) if late.size else float("nan"),
                "latency_samples": int(lat.size),
            })
        return summary

    def finish(self) -> None:
        if self.finished:
            return
        self.finished = True
        self.wall_end = time.perf_counter()
        self.publish_block(self.blocks.flush())  # a run stopped mid-block: the steps it took
        if len(self.loop.counters.faults) > self.faults_sent:
            # faults found after the last step (a command rejected in the last drain): in the bag
            # before the summary that counts them
            self.publish_faults(stamp_ns(self.loop.k, self.rate))
        summary = self.summary()
        self.counts[itf.DIAGNOSTICS.name] += 1
        summary["counts"] = dict(self.counts)
        msg = DiagnosticArray()
        itf.set_stamp(msg.header.stamp, stamp_ns(self.loop.k, self.rate))
        values = [KeyValue(key=k, value=json.dumps(v) if not isinstance(v, str) else v) for k, v in summary.items()]
        # who sent it: the recorder tells the plant's leaving from the other nodes' (runtime.node_summary)
        values.append(KeyValue(key=runtime.NODE_KEY, value=self.get_fully_qualified_name()))
        msg.status.append(DiagnosticStatus(level=DiagnosticStatus.OK if not self.error else DiagnosticStatus.ERROR,
                                           name="ride_sim/plant/summary", message="finished",
                                           hardware_id=self.model.name, values=values))
        runtime.publish(self.pub_diag, msg)
        self.summary_ = summary


def _run(node: PlantNode, executor, stop) -> int:
    for line in node.startup_lines():
        node.get_logger().info(line)
    ready = node.pump_until(executor, stop, node.peers_ready, deadline_s=float(node.extra["startup_timeout_s"]))
    if not ready:
        if stop.requested:
            return 130
        raise ConfigError(f"peers did not connect within {node.extra['startup_timeout_s']} s "
                          f"({'; '.join(node.missing_peers()) or 'they came just now'}; road, controller and recorder "
                          "running in the same ROS domain?)", source="plant")
    if node.realtime:
        why = runtime.realtime_priority(node.config.priority_of("plant"))
        if why:
            node.get_logger().warning(why)
        # the wall clock starts once the first road sample is in
        node.pump_until(executor, stop, node.loop.road_ready, deadline_s=10.0)
    node.publish_run_config()
    timeout = float(node.extra["startup_timeout_s"])
    if not node.pump_until(executor, stop, node.run_config_recorded, deadline_s=timeout):
        if stop.requested:
            return 130
        raise ConfigError(f"the recorder did not confirm {itf.RUN_CONFIG.name} within {timeout:g} s (its status on "
                          "/recorder/status shows no message on that topic): the run would have no description",
                          source="plant")
    node.start()
    progress_period = float(node.extra["progress_period_s"])
    next_progress = time.monotonic() + progress_period
    if node.realtime:
        node.run_realtime(executor, stop)
    else:
        node.try_step()
        while not stop.requested and not node.finished:
            node.pump(executor, 0.1)
            if progress_period > 0 and time.monotonic() >= next_progress:
                next_progress += progress_period
                print(json.dumps({"progress": node.loop.k / node.config.n_steps}), file=sys.stderr, flush=True)
    if not node.finished:
        node.finish()
        node.summary_["stopped_by"] = stop.signal_name
    node.summary_["all_delivered"] = runtime.deliver(executor, node.recorder, node.publishers_, node.counts,
                                                     summary_of=node.get_fully_qualified_name())
    print(json.dumps(node.summary_), flush=True)
    if stop.requested and node.loop.k < node.config.n_steps:
        return 1
    return 0 if not node.error else 1


def main(args: Sequence[str] | None = None) -> int:
    return runtime.node_main("plant", lambda context: PlantNode(context=context), _run, args,
                             usage=lambda: usage("plant", SUMMARY, PARAMETERS))


if __name__ == "__main__":
    sys.exit(main())
