"""Integration: real road, plant, controller and recorder processes over DDS, recorded to bags.

Every run here uses a ROS domain of its own with discovery limited to this machine
(``ride_sim.ros.domains``). The runs from a colcon install tree and across two network
namespaces are in test/system/ride_sim/app/test_cosim.py.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ride_sim.app import cosim
from ride_sim.wire import topics as itf
from ride_sim.analysis.rundata import load_run
from ride_sim.bagio import BagReader
from ride_sim.core.comparison import max_relative_error
from ride_sim.core.engine import simulate
from ride_sim.core.runconfig import RunConfig
from timing import LOCKSTEP_WATCHDOG_S
from ride_sim.core.simtime import stamp_ns
from ride_road import road_for_run
from ride_controller import controller_for_run

pytestmark = pytest.mark.ros


def offline(config: RunConfig):
    model = config.build_model()
    result = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=config.duration_s,
                      rate_hz=config.rate_hz, actuator_delay_steps=config.actuator_delay_steps,
                      tyre_lift_off=config.tyre_lift_off, bump_stops=config.bump_stops)
    return model, result


def recorded_outputs(run, model) -> np.ndarray:
    return np.column_stack([run.output(n) for n in model.output_names])


@pytest.fixture(scope="module")
def lockstep_run(tmp_path_factory):
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller="pid_seed", duration_s=1.5,
                       watchdog_timeout_s=LOCKSTEP_WATCHDOG_S)
    bag = tmp_path_factory.mktemp("cosim") / "lockstep"
    outcome = cosim.run(config, bag, progress=False)
    return config, outcome


def test_lockstep_run_equals_offline_engine(lockstep_run):
    config, outcome = lockstep_run
    assert outcome.complete, outcome.problems
    model, expected = offline(config)
    run = load_run(outcome.bag)
    assert run.t_s.size == config.n_steps and not run.problems
    np.testing.assert_array_equal(np.round(run.t_s * config.rate_hz), np.arange(config.n_steps))
    np.testing.assert_allclose(run.t_s, expected.t_s, rtol=0, atol=1e-12)
    assert max_relative_error(model, recorded_outputs(run, model), expected.outputs) < 1e-9
    # the controller acted (this is not a passive run in disguise)
    force = run.output("actuator.suspension.force")
    assert np.abs(force).max() > 1.0
    np.testing.assert_allclose(force, expected.output("actuator.suspension.force"), rtol=0, atol=1e-9)


def test_every_published_message_is_recorded(lockstep_run):
    config, outcome = lockstep_run
    n = config.n_steps
    resent = outcome.plant["measurements_resent"]  # a lost best-effort sample is asked for again
    assert outcome.published[itf.SENSORS.name] == n + resent
    # the road in blocks of road_block_samples (the last one may be shorter)
    assert outcome.published[itf.ROAD.name] == -(-n // config.road_block_samples)
    # one answer per measurement received: every step's, plus the repeats that got through
    assert n <= outcome.published[itf.COMMANDS.name] <= n + resent
    assert outcome.published == {t: outcome.recorded[t] for t in outcome.published}
    with BagReader(outcome.bag) as bag:
        counts = {name: info.count for name, info in bag.topics.items()}
    assert counts == outcome.recorded


def test_road_blocks_in_the_bag_hold_every_step_once_as_the_plant_used_it(lockstep_run):
    from rosbags.rosbag2 import Reader

    from ride_sim.wire.cdr import decode_road_block

    config, outcome = lockstep_run
    steps, z, vz = [], [], []
    with Reader(outcome.bag) as reader:
        conn = [c for c in reader.connections if c.topic == itf.ROAD.name]
        assert [c.msgtype for c in conn] == [itf.ROAD.msgtype]
        for _, _, raw in reader.messages(connections=conn):
            block = decode_road_block(raw)
            assert block.names == ["wheel"] and len(block.offsets_ns) <= config.road_block_samples
            steps += [round((block.stamp_ns + o) * config.rate_hz / 1e9) for o in block.offsets_ns]
            z.append(block.z[:, 0])
            vz.append(block.vz[:, 0])
    np.testing.assert_array_equal(steps, np.arange(config.n_steps))
    run = load_run(outcome.bag)  # what acted, as the plant reports it on the outputs topic
    np.testing.assert_array_equal(np.concatenate(z), run.output("road.wheel.z"))
    np.testing.assert_array_equal(np.concatenate(vz), run.output("road.wheel.vz"))


def test_commands_carry_the_stamp_of_the_measurement_they_answer(lockstep_run):
    _, outcome = lockstep_run
    run = load_run(outcome.bag)
    # both decoded from header stamps; a re-sent measurement is answered again, same stamp
    np.testing.assert_array_equal(np.unique(run.commands["stamp_s"]), run.t_s)


def test_bag_readable_by_rosbags_and_independently_by_mcap(lockstep_run):
    _, outcome = lockstep_run
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_KILTED if hasattr(Stores, "ROS2_KILTED") else Stores.LATEST)
    per_topic: dict[str, int] = {}
    with Reader(outcome.bag) as reader:
        for conn, _stamp, raw in reader.messages():
            msg = store.deserialize_cdr(raw, conn.msgtype)
            per_topic[conn.topic] = per_topic.get(conn.topic, 0) + 1
            if conn.topic == itf.STATE.name:  # a block: one point per step, every array per DOF
                assert all(len(p.positions) == len(p.velocities) == len(p.accelerations) == len(msg.joint_names)
                           for p in msg.points)
    assert per_topic == outcome.recorded
    mcap_files = list(Path(outcome.bag).glob("*.mcap"))
    assert len(mcap_files) == 1
    seen: dict[str, int] = {}
    with open(mcap_files[0], "rb") as f:
        for _schema, channel, _message, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            if channel.topic == itf.RUN_CONFIG.name:
                assert "model_spec" in decoded.data
    assert seen == outcome.recorded
    # and rclpy reads the bytes too
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    with Reader(outcome.bag) as reader:
        conn = [c for c in reader.connections if c.topic == itf.SENSORS.name]
        _, _, raw = next(reader.messages(connections=conn))
        assert list(deserialize_message(raw, JointState).name)
        conn = [c for c in reader.connections if c.topic == itf.OUTPUTS.name]
        _, _, raw = next(reader.messages(connections=conn))
        block = deserialize_message(raw, JointTrajectory)
        assert len(block.points) == outcome.config.state_block_samples and list(block.joint_names)


def test_bag_alone_reproduces_the_run(lockstep_run):
    _, outcome = lockstep_run
    run = load_run(outcome.bag)
    config = RunConfig.from_mapping(run.document["run"])
    model = run.model()  # rebuilt from the stored specification, not from config/
    result = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=config.duration_s,
                      rate_hz=config.rate_hz)
    assert max_relative_error(model, recorded_outputs(run, model), result.outputs) < 1e-9


def test_half_car_two_loops_lockstep_equals_offline(tmp_path):
    config = RunConfig(model="half_car", road="seed_sine_bump", controller="pid_seed", duration_s=0.8,
                       watchdog_timeout_s=LOCKSTEP_WATCHDOG_S)
    outcome = cosim.run(config, tmp_path / "half", storage="sqlite3", progress=False)
    assert outcome.complete, outcome.problems
    assert list(Path(outcome.bag).glob("*.db3"))
    model, expected = offline(config)
    run = load_run(outcome.bag)
    assert max_relative_error(model, recorded_outputs(run, model), expected.outputs) < 1e-9


def test_clock_every_n_steps_leaves_the_physics_unchanged(tmp_path):
    # 7 does not divide the 800 steps: /clock after steps 6, 13, ..., 797 and after the last (799)
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller="pid_seed", duration_s=0.8,
                       clock_period_steps=7, watchdog_timeout_s=LOCKSTEP_WATCHDOG_S)
    outcome = cosim.run(config, tmp_path / "clock7", progress=False)
    assert outcome.complete, outcome.problems
    expected_steps = [k for k in range(config.n_steps) if (k + 1) % 7 == 0] + [config.n_steps - 1]
    assert outcome.published[itf.CLOCK.name] == len(expected_steps) == outcome.recorded[itf.CLOCK.name]
    with BagReader(outcome.bag) as bag:
        clock = [cdr_clock_ns(msg.data) for msg in bag.messages([itf.CLOCK.name])]
    assert clock == [stamp_ns(k, config.rate_hz) for k in expected_steps]
    model, expected = offline(config)
    run = load_run(outcome.bag)
    assert max_relative_error(model, recorded_outputs(run, model), expected.outputs) < 1e-9


def cdr_clock_ns(raw: bytes) -> int:
    from ride_sim.wire import cdr

    return cdr.clock_stamp_ns(raw)


def test_realtime_run_reports_sane_latency_and_misses(tmp_path):
    # under pytest-xdist other tests run beside this one: a loop under SCHED_FIFO would leave
    # their processes about a quarter of the two cores and break their timing, so the priority
    # is off there (test/ros/ride_sim/ros/test_runtime.py checks the priority itself; make test runs this serially)
    parallel = "PYTEST_XDIST_WORKER" in os.environ
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller="pid_seed", duration_s=3.0,
                       mode="realtime", realtime_priority=0 if parallel else 50)
    outcome = cosim.run(config, tmp_path / "rt", progress=False, log_dir=tmp_path / "logs")
    p = outcome.plant
    if not parallel and os.geteuid() == 0:  # permitted here: no warning, the loop ran under SCHED_FIFO
        assert "SCHED_FIFO" not in (tmp_path / "logs" / "plant.stderr.log").read_text()
    assert p["steps"] == config.n_steps
    # What load does not change: the loop closed (the controller answered measurements, each
    # latency sample is one answer the plant matched to its measurement), its summary is
    # self-consistent, and nothing grew without bound. How often the controller keeps up is
    # speed, for bench/RESULTS.md: it answers the newest measurement only and skips under load.
    assert 0 < p["latency_samples"] <= p["commands_received"]
    assert 0 < p["commands_used"] <= config.n_steps
    assert p["commands_rejected"] == 0
    assert p["latency_ms_p50"] <= p["latency_ms_p99"] <= p["latency_ms_max"]
    # a backlog that grew without bound would reach seconds within this run
    assert 0.0 < p["latency_ms_p50"] < 1000.0
    assert 0.0 <= p["deadline_miss_fraction"] <= 1.0
    # it ran on the wall clock: never faster than real time; slower only by the late ticks
    assert p["wall_s"] >= config.duration_s - 2.0 / config.rate_hz
    run = load_run(outcome.bag)
    summary = run.summary
    assert summary["deadline_misses"] == p["deadline_misses"]  # recorded in the bag too


def test_existing_bag_is_not_overwritten(tmp_path):
    from ride_sim.core.errors import ConfigError

    bag = tmp_path / "keep"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("precious")
    with pytest.raises(ConfigError, match="--overwrite"):
        cosim.run(RunConfig(duration_s=0.1), bag, progress=False)
    assert (bag / "metadata.yaml").read_text() == "precious"


def test_play_republishes_the_bag_with_its_timing(lockstep_run, tmp_path):
    from ride_sim.ros.processes import ProcessGroup

    _, outcome = lockstep_run
    replay = tmp_path / "replay"
    topics = "[" + ", ".join(f"'{t.spec}'" for t in itf.TOPICS) + "]"
    with ProcessGroup(log_dir=tmp_path / "logs") as group:
        group.start("recorder", [sys.executable, "-m", "ride_sim.ros.recorder", "--ros-args", "-p", f"bag:={replay}",
                                 "-p", f"topics:={topics}"])
        recorder = group["recorder"]
        deadline = time.monotonic() + 120
        while "recording to" not in recorder.stderr_tail() and recorder.running and time.monotonic() < deadline:
            time.sleep(0.05)  # the recorder is up; the player waits for it to subscribe
        started = time.monotonic()
        player = group.start("player", [str(Path(sys.executable).parent / "ride-sim"), "play", str(outcome.bag),
                                        "--rate-factor", "3", "--domain-id", str(group.domain_id),
                                        "--wait-for-subscribers", "1", "--wait-timeout-s", "120"])
        assert player.wait(timeout_s=300).returncode == 0, player.stderr_tail()
        elapsed = time.monotonic() - started
        # the played summaries end the recording by itself once their counts are in (a stop after
        # a fixed pause could cut a recorder that a busy machine has left behind)
        recorded = group.wait(["recorder"], timeout_s=120)["recorder"]
    assert recorded.returncode == 0 and recorded.stopped_with is None, recorded.stderr_tail
    original = load_run(outcome.bag)
    again = load_run(replay)
    # same messages, same stamps, same values
    np.testing.assert_array_equal(again.t_s, original.t_s)
    np.testing.assert_array_equal(again.output("head.z.acc"), original.output("head.z.acc"))
    with BagReader(replay) as bag:
        counts = {name: info.count for name, info in bag.topics.items()}
    assert counts == outcome.recorded
    # original timing, three times as fast: 1.5 s of bag time takes about 0.5 s
    assert elapsed > 1.5 / 3


def test_lockstep_with_sensor_models_equals_the_offline_engine(tmp_path):
    # noisy, biased, quantised, filtered sensors: the plant node applies the same seeded stage as
    # the offline engine, so the loop is still equal bit for bit; the bag holds the readings
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller="skyhook", duration_s=1.0,
                       sensor_models=["body.z.vel={preset: mems_accelerometer, bias: 0.02}"], sensor_seed=7,
                       watchdog_timeout_s=LOCKSTEP_WATCHDOG_S)
    outcome = cosim.run(config, tmp_path / "bag", progress=False)
    assert outcome.complete, outcome.problems
    model = config.build_model()
    expected = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=config.duration_s,
                        rate_hz=config.rate_hz, sensor_models=config.sensor_model_map(),
                        sensor_seed=config.sensor_seed)
    run = load_run(outcome.bag)
    assert max_relative_error(model, recorded_outputs(run, model), expected.outputs) < 1e-9
    assert run.document["sensor_models"]["seed"] == 7
    with BagReader(outcome.bag) as bag:
        from ride_sim.wire.cdr import JointStateDecoder

        decoder = JointStateDecoder()
        readings = [decoder.decode(m.data) for m in bag.messages([itf.SENSORS.name])]
    # a measurement whose answer is late is sent again with the same stamp (and the same values):
    # one reading per step
    by_stamp = {}
    for r in readings:
        by_stamp.setdefault(r.stamp_ns, r)
    assert all(np.array_equal(by_stamp[r.stamp_ns].position, r.position) for r in readings)
    readings = [by_stamp[k] for k in sorted(by_stamp)]
    assert len(readings) == config.n_steps
    i = readings[0].names.index("body.z.vel")
    measured = np.array([r.position[i] for r in readings])
    true = run.output("body.z.vel")
    assert abs(np.mean(measured - true) - 0.02) < 0.005  # the bias, plus zero-mean noise
    assert np.std(measured - true) > 0  # and noise


def test_lockstep_without_delay_and_with_sensor_models_equals_the_offline_engine(tmp_path):
    # delay 0: the measurement of step k (through the seeded sensor stage) goes out before the
    # step, the step waits for its answer; the offline engine measures the same way (PlantLoop)
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller="skyhook", duration_s=1.0,
                       actuator_delay_steps=0, sensor_models=["body.z.vel=mems_accelerometer"], sensor_seed=3,
                       watchdog_timeout_s=LOCKSTEP_WATCHDOG_S)
    outcome = cosim.run(config, tmp_path / "bag", progress=False)
    assert outcome.complete, outcome.problems
    assert outcome.plant["commands_used"] == config.n_steps
    # a late answer can only be the second answer to a measurement sent again (a busy machine)
    assert outcome.plant["commands_late"] <= outcome.plant["measurements_resent"]
    model = config.build_model()
    expected = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=config.duration_s,
                        rate_hz=config.rate_hz, actuator_delay_steps=0, sensor_models=config.sensor_model_map(),
                        sensor_seed=config.sensor_seed)
    run = load_run(outcome.bag)
    np.testing.assert_array_equal(recorded_outputs(run, model), expected.outputs)  # bit for bit
    force = expected.output("actuator.suspension.force")
    assert force[0] != 0.0  # the answer to measurement 0 acted in step 0: no delay
    # commands answer the measurement of the very step they act in
    np.testing.assert_array_equal(np.unique(run.commands["stamp_s"]), run.t_s)


def test_realtime_without_delay_closes_the_loop_each_tick(tmp_path):
    # delay 0 in realtime: measurement k, then up to one period for its answer, then step k.
    # How often the answer is in time is speed (bench/); what must hold: the loop closed, and
    # the summary is consistent
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller="skyhook", duration_s=1.0,
                       mode="realtime", realtime_priority=0, actuator_delay_steps=0)
    outcome = cosim.run(config, tmp_path / "rt", progress=False)
    p = outcome.plant
    assert p["steps"] == config.n_steps
    assert 0 < p["latency_samples"] <= p["commands_received"]
    assert 0 < p["commands_used"] <= config.n_steps
    assert p["commands_rejected"] == 0
    assert 0 <= p["commands_not_in_time"] <= config.n_steps
    assert p["wall_s"] >= config.duration_s - 2.0 / config.rate_hz
