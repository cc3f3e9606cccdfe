"""RunConfig: checks name the offending key; /clock cadence."""

from __future__ import annotations

import pytest

from ride_sim.core.errors import ConfigError
from ride_sim.core.runconfig import RunConfig
from ride_controller import controller_for_run


@pytest.mark.parametrize("value", [0, -3, 1.5, True, "2"])
def test_clock_period_steps_must_be_a_whole_number_of_at_least_one(value):
    with pytest.raises(ConfigError) as err:
        RunConfig.from_mapping({"clock_period_steps": value})
    assert "clock_period_steps" in str(err.value) and "\n" not in str(err.value)


def test_clock_period_beyond_the_road_window_is_refused():
    with pytest.raises(ConfigError, match="clock_period_steps.*road_ahead_samples"):
        RunConfig(clock_period_steps=300, road_ahead_samples=200)
    RunConfig(clock_period_steps=200, road_ahead_samples=200, road_block_samples=1)  # the window itself is enough
    # whole blocks only: after the clock of step c the road has sent up to c + 1 + ahead - (block - 1)
    RunConfig(clock_period_steps=191, road_ahead_samples=200, road_block_samples=10)
    with pytest.raises(ConfigError, match="clock_period_steps.*road_block_samples"):
        RunConfig(clock_period_steps=192, road_ahead_samples=200, road_block_samples=10)


@pytest.mark.parametrize("value", [0, -1, 201, 2.5, True])
def test_road_block_samples_is_a_whole_number_within_the_road_window(value):
    with pytest.raises(ConfigError, match="road_block_samples"):
        RunConfig.from_mapping({"road_block_samples": value, "road_ahead_samples": 200, "clock_period_steps": 1})


def test_overrun_policy_is_skip_or_catch_up():
    assert {RunConfig(overrun_policy=p).overrun_policy for p in ("skip", "catch_up")} == {"skip", "catch_up"}
    with pytest.raises(ConfigError, match="overrun_policy.*skip, catch_up"):
        RunConfig(overrun_policy="drop")


def test_clock_due_every_n_steps_and_after_the_last():
    config = RunConfig(duration_s=0.01, rate_hz=1000.0, clock_period_steps=4)  # steps 0..9
    assert [k for k in range(config.n_steps) if config.clock_due(k)] == [3, 7, 9]
    every = RunConfig(duration_s=0.01, rate_hz=1000.0, clock_period_steps=1)
    assert all(every.clock_due(k) for k in range(every.n_steps))


@pytest.mark.parametrize("value", [-1, 1, 3, 100, 2.0, True])
def test_realtime_priority_is_off_or_leaves_room_for_the_four_nodes(value):
    with pytest.raises(ConfigError, match="realtime_priority"):
        RunConfig.from_mapping({"realtime_priority": value})


def test_priorities_in_realtime_order_the_loop_first_and_lockstep_has_none():
    rt = RunConfig(mode="realtime", realtime_priority=60)
    # the recorder lowest: in realtime no writer waits for it (ride_sim.ros.qos.recorder_qos)
    order = [rt.priority_of(n) for n in ("plant", "controller", "road", "recorder")]
    assert order == [60, 59, 58, 57]
    assert RunConfig(mode="realtime", realtime_priority=0).priority_of("plant") == 0
    assert all(RunConfig(mode="lockstep").priority_of(n) == 0 for n in ("plant", "controller", "recorder", "road"))


def test_sensors_add_to_the_default_set_and_model_info_lists_it(capsys):
    from ride_sim.cli import main
    from ride_sim.core.runconfig import default_sensors

    config = RunConfig(model="quarter_car", controller="passive", sensors=["body.z.vel"])
    model = config.build_model()
    names = config.sensor_names(model, controller_for_run(config, model))
    assert names == default_sensors(model) + ["body.z.vel"]
    assert main(["model", "info", "quarter_car", "--sensors"]) == 0
    out = capsys.readouterr().out
    assert ", ".join(default_sensors(model)) in out and "actuators (/ride_sim/actuator/commands" in out


def test_external_controller_drives_any_actuator_and_reads_the_default_sensors():
    config = RunConfig(model="half_car", controller="external")
    model = config.build_model()
    controller = controller_for_run(config, model)
    assert config.has_controller and config.external_controller
    assert list(controller.actuator_names) == [a.name for a in model.actuators]
    assert config.document(model, None, controller)["controller_name"] == "external"


# -- model overrides, parsed once; the configuration hash ---------------------------------------

def test_model_overrides_are_parsed_once_when_the_configuration_is_made():
    config = RunConfig(model_set=["links.seat.stiffness_n_m=20000", "parameters.seat_x_m=-0.4"])
    assert config.model_overrides == {"links.seat.stiffness_n_m": 20000, "parameters.seat_x_m": -0.4}
    config.model_overrides["x"] = 1  # a copy: the configuration's own stays as parsed
    assert "x" not in config.model_overrides
    with pytest.raises(ConfigError, match="--set.*expected KEY=VALUE"):
        RunConfig(model_set=["links.seat.stiffness_n_m"])


def test_the_configuration_hash_covers_exactly_the_physics_parameters():
    from dataclasses import replace

    from ride_sim.core.parameters import PHYSICS, RUN

    base = RunConfig(controller="pid_seed", duration_s=1.0)
    changed = {"model": "half_car", "model_set": ["links.tyre.stiffness_n_m=2e5"], "road": "flat", "road_seed": 3,
               "road_speed_m_s": 12.0, "controller": "skyhook", "rate_hz": 500.0, "duration_s": 2.0,
               "actuator_delay_steps": 2, "tyre_lift_off": True, "bump_stops": True, "sensors": ["body.z.vel"],
               "sensor_models": ["body.z.acc=mems_accelerometer"], "sensor_seed": 1,
               "mode": "realtime", "watchdog_timeout_s": 1.0, "road_ahead_samples": 400, "road_block_samples": 20,
               "state_block_samples": 10, "clock_period_steps": 5, "overrun_policy": "skip",
               "realtime_priority": 0, "executor": "single", "run_id": "x"}
    assert set(changed) == {p.name for p in RUN}
    for key, value in changed.items():
        other = replace(base, **{key: value})
        assert (other.physics_hash() != base.physics_hash()) == (key in PHYSICS), key
        assert base.physics_differences(other) == ([key] if key in PHYSICS else []), key
    # two spellings of one override are one configuration
    a = replace(base, model_set=["links.tyre.stiffness_n_m=200000"])
    b = replace(base, model_set=["links.tyre.stiffness_n_m=2.0e5"])
    assert a.physics_hash() == b.physics_hash()


def test_a_plants_configuration_that_differs_is_named_key_by_key():
    from dataclasses import replace

    from ride_sim.core.runconfig import dump_document

    mine = RunConfig(controller="pid_seed", duration_s=1.0)
    assert mine.plant_mismatch(dump_document({"run": mine.to_mapping()})) is None
    # what is not physics may differ (the run's name, its blocks)
    assert mine.plant_mismatch(dump_document({"run": replace(mine, run_id="b", state_block_samples=10).to_mapping()})) is None
    plant = replace(mine, rate_hz=500.0, model_set=["parameters.seat_x_m=-0.4"])
    line = mine.plant_mismatch(dump_document({"run": plant.to_mapping()}))
    assert "\n" not in line and "model_set, rate_hz" in line and "plant 500.0, this node 1000.0" in line
    assert mine.physics_hash() in line and plant.physics_hash() in line
    assert "cannot be read" in mine.plant_mismatch("not: [a run")
    assert "cannot be read" in mine.plant_mismatch(dump_document({"run": {"rate_hz": -1.0}}))
