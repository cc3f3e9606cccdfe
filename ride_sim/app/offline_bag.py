"""A run of the offline engine written as the recorder would write its co-simulation: a long bag, fast.

:func:`write_offline_bag` steps the offline engine's loop (:class:`ride_sim.core.engine.LoopStepper`,
the same ``Plant.step`` and ``Controller.update`` as the nodes) and writes every step's messages
with :class:`ride_sim.bagio.BagWriter`, encoded by the nodes' own encoders
(:mod:`ride_sim.wire.cdr`, :mod:`ride_sim.wire.blocks`, no rclpy) into the same messages: the run
configuration, the road's blocks of ``road_block_samples`` (written ``road_ahead_samples`` ahead,
as the road node publishes them), the sensors, ``/clock`` every ``clock_period_steps``, the state
and outputs in blocks of ``state_block_samples``, the commands and, at the end, a run summary on
the diagnostics topic. Bag time is the
header stamp (the recorder's default ``stamp: header``); the run configuration, which has no
header, is at bag time 0.

What differs from a recorded co-simulation: no re-sent measurements, no ``command_source`` fault
message, and the summary says ``node: offline`` (it has no wall-clock figures). It exists to
make endurance-length bags for the analysis benchmark and tests in minutes, where a lockstep
co-simulation of one hour would take several hours. Sensor models are not applied (refused).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ride_sim.core.errors import ConfigError
from ride_sim.core.runconfig import RunConfig, dump_document
from ride_sim.app.scenario import Scenario

#: Steps whose road samples are computed at once.
ROAD_BLOCK_STEPS = 10_000
SUMMARY_NAME = "ride_sim/plant/summary"
TOKEN = "offline"


def _string_cdr(typestore, text: str) -> bytes:
    cls = typestore.types["std_msgs/msg/String"]
    return bytes(typestore.serialize_cdr(cls(data=text), "std_msgs/msg/String"))


def _summary_cdr(typestore, stamp_ns: int, hardware_id: str, values: dict) -> bytes:
    t = typestore.types
    Time, Header = t["builtin_interfaces/msg/Time"], t["std_msgs/msg/Header"]
    KeyValue, Status = t["diagnostic_msgs/msg/KeyValue"], t["diagnostic_msgs/msg/DiagnosticStatus"]
    Array = t["diagnostic_msgs/msg/DiagnosticArray"]
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    kvs = [KeyValue(key=k, value=v if isinstance(v, str) else json.dumps(v)) for k, v in values.items()]
    status = Status(level=0, name=SUMMARY_NAME, message="finished", hardware_id=hardware_id, values=kvs)
    msg = Array(header=Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=""), status=[status])
    return bytes(typestore.serialize_cdr(msg, "diagnostic_msgs/msg/DiagnosticArray"))


def write_offline_bag(config: RunConfig, bag: str | os.PathLike, *, storage: str = "mcap",
                      overwrite: bool = False) -> Path:
    """Run ``config`` (``duration_s`` at ``rate_hz``) through the offline engine into the bag folder ``bag``."""
    from ride_sim.core import engine
    from ride_sim.wire import topics as itf
    from ride_sim.bagio import BagWriter, default_typestore
    from ride_sim.wire.blocks import PlantBlocks
    from ride_sim.wire.cdr import JointStateEncoder, RoadBlockEncoder, clock_cdr
    from ride_sim.core.simtime import stamp_ns

    if config.sensor_model_map():
        raise ConfigError("the offline bag writer does not apply sensor models", source="argument",
                          key="sensor_models")
    if config.external_controller:
        raise ConfigError("an external controller cannot run offline", source="argument", key="controller")
    scenario = Scenario.from_config(config)
    model, road, controller, plant = scenario.model, scenario.road, scenario.controller, scenario.plant
    rate = float(config.rate_hz)
    n = config.n_steps
    document = scenario.document()
    document["run_token"] = TOKEN
    stepper = engine.LoopStepper(plant, engine.actuator_columns(model, controller),
                                 engine.sensor_columns(model, controller), controller,
                                 config.actuator_delay_steps)
    controller.reset()
    active = bool(controller.actuator_names)

    sensor_names = scenario.sensor_names
    sensor_cols = np.array([model.output_index(s) for s in sensor_names], dtype=int)
    enc_sensors = JointStateEncoder(sensor_names, ("position",), frame_id=TOKEN)
    blocks = PlantBlocks(model, config.state_block_samples, rate)
    enc_road = RoadBlockEncoder([c.name for c in model.contacts])
    road_samples = config.road_block_samples
    enc_cmd = JointStateEncoder(list(controller.actuator_names), ("effort",), frame_id=TOKEN) if active else None
    nc = len(model.contacts)
    ahead = max(1, int(config.road_ahead_samples))
    typestore = default_typestore()
    counts = {itf.SENSORS.name: 0, itf.CLOCK.name: 0, itf.STATE.name: 0, itf.OUTPUTS.name: 0,
              itf.DIAGNOSTICS.name: 0, itf.RUN_CONFIG.name: 0, itf.ROAD.name: 0}

    road_block: dict[int, np.ndarray] = {}

    def road_row(k: int) -> np.ndarray:
        block = k // ROAD_BLOCK_STEPS
        if block not in road_block:
            if len(road_block) > 2:  # the road is written ahead: keep the current and the next block
                road_block.clear()
            k0 = block * ROAD_BLOCK_STEPS
            t = np.arange(k0, min(n, k0 + ROAD_BLOCK_STEPS)) / rate
            road_block[block] = engine.road_inputs(model, road, t, rate)
        return road_block[block][k - block * ROAD_BLOCK_STEPS]

    js = itf.SENSORS.msgtype
    u = np.zeros(plant.n_input)
    with BagWriter(bag, storage, overwrite=overwrite) as writer:
        for topic in itf.TOPICS:
            if topic is not itf.COMMANDS or active:
                writer.add_topic(topic.name, topic.msgtype)
        writer.write(itf.RUN_CONFIG.name, itf.RUN_CONFIG.msgtype, 0, _string_cdr(typestore, dump_document(document)))
        counts[itf.RUN_CONFIG.name] += 1

        def write_road_block(k0: int) -> None:
            # the road node's message: road_block_samples samples from step k0 (ride_sim.wire.topics.ROAD)
            steps = range(k0, min(n, k0 + road_samples))
            rows = np.array([road_row(k) for k in steps])
            first = stamp_ns(k0, rate)
            writer.write(itf.ROAD.name, itf.ROAD.msgtype, first,
                         enc_road.encode(first, [stamp_ns(k, rate) - first for k in steps], rows[:, :nc],
                                         rows[:, nc:2 * nc]))
            counts[itf.ROAD.name] += 1

        def write_block(block) -> None:
            if block is not None:
                writer.write(itf.STATE.name, itf.STATE.msgtype, block.stamp_ns, block.state)
                writer.write(itf.OUTPUTS.name, itf.OUTPUTS.msgtype, block.stamp_ns, block.outputs)
                counts[itf.STATE.name] += 1
                counts[itf.OUTPUTS.name] += 1

        road_written = 0  # steps whose road sample is in the bag (it is written ahead, as the road node does)
        for k in range(n):
            while road_written < min(n, k + ahead):
                write_road_block(road_written)
                road_written = min(n, road_written + road_samples)
            u[:] = 0.0
            u[:2 * nc] = road_row(k)
            y = stepper.step(u)
            ns = stamp_ns(k, rate)
            writer.write(itf.SENSORS.name, js, ns, enc_sensors.encode(ns, y[sensor_cols]))
            if config.clock_due(k):
                writer.write(itf.CLOCK.name, itf.CLOCK.msgtype, ns, clock_cdr(ns))
                counts[itf.CLOCK.name] += 1
            write_block(blocks.add(k, y, u))
            if enc_cmd is not None:
                writer.write(itf.COMMANDS.name, js, ns, enc_cmd.encode(ns, stepper.last_command))
        write_block(blocks.flush())
        counts[itf.SENSORS.name] = n
        counts[itf.DIAGNOSTICS.name] += 1
        summary = {"node": "offline", "mode": config.mode, "steps": n, "n_steps": n, "counts": counts,
                   "actuator_limited_samples": int(plant.limited_samples), "faults": [], "error": None}
        writer.write(itf.DIAGNOSTICS.name, itf.DIAGNOSTICS.msgtype, stamp_ns(n, rate),
                     _summary_cdr(typestore, stamp_ns(n, rate), model.name, summary))
    return Path(bag)
