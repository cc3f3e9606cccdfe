"""PlantLoop: the co-simulation's timing and fault rules, sample by sample, without ROS."""

from __future__ import annotations

import numpy as np

from ride_sim.model import load_model
from ride_sim.plant import Plant
from ride_sim.plant_loop import PlantLoop, stamp_ns, step_of


def make_loop(**kwargs):
    model = load_model("quarter_car_2dof")
    plant = Plant(model, 1000.0)
    loop = PlantLoop(model, plant, actuator_names=["suspension"], n_steps=kwargs.pop("n_steps", 50), **kwargs)
    return model, plant, loop


def road(loop, k):
    assert loop.on_road(k, ["wheel"], [0.001 * k], [0.0])


def test_stamps_round_trip():
    for rate in (500.0, 1000.0, 2000.0, 5000.0):
        for k in (0, 1, 7, 123_456):
            assert step_of(stamp_ns(k, rate), rate) == k


def test_lockstep_waits_for_road_and_command_then_applies_command_one_step_later():
    model, plant, loop = make_loop()
    force_out = model.output_index("actuator.suspension.force")
    assert not loop.lockstep_ready(0.0)  # no road yet
    road(loop, 0)
    assert loop.lockstep_ready(0.0)  # step 0 needs no command (none can exist yet)
    y = loop.step(0.0)
    assert y[force_out] == 0.0
    road(loop, 1)
    assert not loop.lockstep_ready(0.001)  # step 1 waits for the answer to measurement 0
    assert loop.on_command(0, ["suspension"], [123.0], 0.001)
    assert loop.lockstep_ready(0.001)
    assert loop.step(0.001)[force_out] == 123.0


def test_invalid_commands_are_rejected_and_counted():
    _, _, loop = make_loop()
    assert not loop.on_command(0, ["suspension"], [float("nan")], 0.0)
    assert not loop.on_command(0, ["suspension"], [float("inf")], 0.0)
    assert not loop.on_command(0, ["suspension"], [1.0, 2.0], 0.0)
    assert not loop.on_command(0, ["seat"], [1.0], 0.0)
    assert loop.counters.commands_rejected == 4
    # recorded once per second of sim time at most: a broken controller cannot flood the bag
    assert [f.kind for f in loop.counters.faults] == ["command_rejected"]


def test_forces_beyond_the_actuator_limit_are_clamped_by_the_plant():
    model, plant, loop = make_loop(n_steps=200)
    out = model.output_index("actuator.suspension.force")
    applied = []
    for k in range(200):
        road(loop, k)
        if k:
            loop.on_command(k - 1, ["suspension"], [1e9], 0.0)
        applied.append(loop.step(0.0)[out])
    assert max(applied) == 3000.0 and plant.limited_samples > 0
    assert np.all(np.isfinite(plant.state))
    assert [f.kind for f in loop.counters.faults] == ["actuator_limited"]


def test_lockstep_goes_on_with_the_last_road_sample_when_the_road_is_lost():
    model, plant, loop = make_loop(road_timeout_s=0.5, n_steps=20)
    for k in range(5):
        loop.on_road(k, ["wheel"], [0.01], [0.0], wall_s=0.01 * k)
        if k:
            loop.on_command(k - 1, ["suspension"], [0.0], wall_s=0.01 * k)
        loop.step(0.01 * k)
    loop.on_command(4, ["suspension"], [0.0], wall_s=0.05)
    assert not loop.lockstep_ready(0.3)  # waiting for road sample 5
    assert loop.lockstep_ready(0.6)  # the road is lost: hold the last sample
    loop.step(0.6)
    assert loop.counters.road_held_steps == 1
    assert loop._u[0] == 0.01
    assert [f.kind for f in loop.counters.faults] == ["road_missing"]


def test_lockstep_watchdog_trips_fail_safe_and_recovers():
    model, plant, loop = make_loop(watchdog_timeout_s=0.5, n_steps=100)
    out = model.output_index("actuator.suspension.force")
    for k in range(10):
        road(loop, k)
        if k:
            loop.on_command(k - 1, ["suspension"], [50.0], wall_s=float(k) * 0.01)
        loop.step(float(k) * 0.01)
    # the controller dies after answering measurement 9: step 10 waits ...
    road(loop, 10)
    assert not loop.lockstep_ready(0.2)
    # ... until the timeout, then runs fail-safe without waiting
    assert loop.lockstep_ready(0.7)
    assert loop.step(0.7)[out] == 0.0
    assert loop.watchdog_tripped
    for k in range(11, 20):
        road(loop, k)
        assert loop.lockstep_ready(0.8)
        assert loop.step(0.8)[out] == 0.0
    # it comes back: a (late) answer proves it alive; the plant waits for the proper one again
    loop.on_command(12, ["suspension"], [70.0], wall_s=0.9)
    road(loop, 20)
    assert not loop.lockstep_ready(0.91)
    loop.on_command(19, ["suspension"], [80.0], wall_s=0.92)
    assert loop.lockstep_ready(0.92)
    assert loop.step(0.92)[out] == 80.0
    kinds = [f.kind for f in loop.counters.faults]
    assert kinds == ["watchdog_tripped", "watchdog_recovered"]
    assert loop.counters.failsafe_steps == 10


def test_realtime_holds_the_newest_command_and_the_last_road_sample():
    model, plant, loop = make_loop(watchdog_timeout_s=0.005, realtime=True, n_steps=100)
    out = model.output_index("actuator.suspension.force")
    road(loop, 0)
    loop.step(0.0)
    loop.on_command(0, ["suspension"], [10.0], 0.0005)
    road(loop, 1)
    assert loop.step(0.001)[out] == 10.0
    # no new command, no road sample for step 2: both are held
    assert loop.step(0.002)[out] == 10.0
    assert loop.counters.road_held_steps == 1
    assert [f.kind for f in loop.counters.faults] == ["road_missing"]
    # a late answer still becomes the newest command
    loop.on_command(1, ["suspension"], [20.0], 0.0025)
    road(loop, 3)
    assert loop.step(0.003)[out] == 20.0
    assert loop.counters.commands_late == 1
    # silence past the timeout: fail-safe zero force
    road(loop, 4)
    assert loop.step(0.0100)[out] == 0.0
    assert loop.watchdog_tripped


def test_road_samples_that_do_not_fit_are_ignored():
    _, _, loop = make_loop()
    assert not loop.on_road(0, ["front"], [0.0], [0.0])
    assert not loop.on_road(0, ["wheel"], [float("nan")], [0.0])
    assert not loop.on_road(0, ["wheel"], [0.0, 1.0], [0.0])
    assert not loop.on_road(-1, ["wheel"], [0.0], [0.0])
