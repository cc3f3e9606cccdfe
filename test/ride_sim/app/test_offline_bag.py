"""write_offline_bag: the offline engine's run, in a bag laid out as the recorder writes a co-simulation."""

from __future__ import annotations

import numpy as np
import pytest

from ride_sim.analysis.rundata import load_run
from ride_sim.bagio import BagReader
from ride_sim.core.engine import simulate
from ride_sim.core.errors import ConfigError
from ride_sim.app.offline_bag import write_offline_bag
from ride_sim.core.runconfig import RunConfig
from ride_sim.wire.topics import TOPICS
from ride_road import road_for_run
from ride_controller import controller_for_run


def test_the_bag_holds_what_simulate_computes(tmp_path):
    config = RunConfig.from_mapping({"model": "quarter_car", "road": "seed_sine_bump", "controller": "pid_seed",
                                     "duration_s": 1.0, "rate_hz": 1000.0})
    bag = write_offline_bag(config, tmp_path / "bag")
    model = config.build_model()
    expected = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=1.0, rate_hz=1000.0)
    run = load_run(bag)
    assert not run.problems and run.summary["steps"] == 1000
    np.testing.assert_array_equal(np.round(run.t_s * 1000.0), np.arange(1000))  # header stamps (sec, nanosec)
    for name in expected.output_names:
        if name in run.signals:  # every plant output but the DOF states' duplicates
            np.testing.assert_array_equal(run.output(name), expected.output(name), err_msg=name)
    np.testing.assert_array_equal(run.output("road.wheel.z"), expected.input("road.wheel.z"))
    # the command answering measurement k is the force that acts at step k + 1 (one step of delay)
    np.testing.assert_array_equal(run.commands["suspension"][:-1],
                                  expected.input("actuator.suspension.force")[1:])
    with BagReader(bag) as reader:
        counts = {t: info.count for t, info in reader.topics.items()}
        types = {t: info.msgtype for t, info in reader.topics.items()}
    # the co-simulation's messages: blocks of road_block_samples and state_block_samples steps,
    # /clock every clock_period_steps steps; the controller's topics a message a step
    road, state, clock = config.road_block_samples, config.state_block_samples, config.clock_period_steps
    assert counts == {"/clock": -(-1000 // clock), "/ride_sim/actuator/commands": 1000, "/ride_sim/diagnostics": 1,
                      "/ride_sim/outputs": -(-1000 // state), "/ride_sim/road": -(-1000 // road),
                      "/ride_sim/run_config": 1, "/ride_sim/sensors": 1000, "/ride_sim/state": -(-1000 // state)}
    assert types == {t.name: t.msgtype for t in TOPICS}


def test_blocks_of_any_length_hold_the_same_run(tmp_path):
    """state_block_samples 1 and 7 (1,000 steps: the last block holds 6) read back to the same run."""
    base = {"model": "quarter_car", "road": "iso8608_C", "controller": "skyhook", "duration_s": 1.0}
    runs = {}
    for samples in (1, 7):
        config = RunConfig.from_mapping({**base, "state_block_samples": samples, "road_block_samples": samples})
        runs[samples] = load_run(write_offline_bag(config, tmp_path / f"bag{samples}"))
        with BagReader(tmp_path / f"bag{samples}") as reader:
            assert reader.topics["/ride_sim/state"].count == -(-1000 // samples)
    assert not runs[1].problems and not runs[7].problems
    np.testing.assert_array_equal(runs[1].t_s, runs[7].t_s)
    for name in runs[1].signals:
        np.testing.assert_array_equal(runs[1].output(name), runs[7].output(name), err_msg=name)


def test_sensor_models_are_refused(tmp_path):
    config = RunConfig.from_mapping({"model": "quarter_car", "controller": "pid_seed", "duration_s": 0.1,
                                     "sensor_models": ["body.z.acc=mems_accelerometer"]})
    with pytest.raises(ConfigError, match="sensor models"):
        write_offline_bag(config, tmp_path / "bag")
