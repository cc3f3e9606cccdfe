"""PlantLoop: the co-simulation's timing and fault rules, sample by sample, without ROS."""

from __future__ import annotations

import numpy as np

from ride_sim.core.model import load_model
from ride_sim.core.plant import Plant
from ride_sim.core.plant_loop import PlantLoop
from ride_sim.core.simtime import stamp_ns, step_of


def make_loop(**kwargs):
    model = load_model("quarter_car_2dof")
    plant = Plant(model, 1000.0)
    loop = PlantLoop(model, plant, n_steps=kwargs.pop("n_steps", 50), **kwargs)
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
    road(loop, 0)
    loop.step(0.0)
    assert not loop.on_command(0, ["suspension"], [float("nan")], 0.0)
    assert not loop.on_command(0, ["suspension"], [float("inf")], 0.0)
    assert not loop.on_command(0, ["suspension"], [1.0, 2.0], 0.0)
    assert not loop.on_command(0, ["seat"], [1.0], 0.0)
    assert not loop.on_command(0, ["suspension", "suspension"], [1.0, 1.0], 0.0)
    assert loop.counters.commands_rejected == 5
    assert loop.counters.rejected_by_reason == {"malformed": 5}
    # recorded once per reason and second of sim time at most: a broken controller cannot flood the bag
    assert [f.kind for f in loop.counters.faults] == ["command_rejected"]
    assert "(5 rejected" not in loop.counters.faults[0].detail  # the record says how many so far
    assert "1 rejected" in loop.counters.faults[0].detail


def test_commands_from_the_future_or_off_the_step_grid_are_rejected():
    _, _, loop = make_loop(realtime=True)
    road(loop, 0)
    loop.step(0.0)  # measurement 0 is out, measurement 1 is not
    assert not loop.on_command(1, ["suspension"], [5.0], 0.0)
    assert not loop.on_command(10 ** 9, ["suspension"], [5.0], 0.0)  # the "sec = 10^6" freeze
    assert not loop.on_command(None, ["suspension"], [5.0], 0.0)  # measurement_step() found no step
    assert loop.counters.rejected_by_reason == {"stamp": 3}
    # the newest-command hold was not moved by them: a real answer to measurement 0 still acts
    assert loop.on_command(0, ["suspension"], [7.0], 0.0)
    road(loop, 1)
    assert loop.step(0.001)[loop.model.output_index("actuator.suspension.force")] == 7.0


def test_measurement_step_accepts_only_stamps_on_the_grid():
    from ride_sim.core.simtime import measurement_step

    assert measurement_step(stamp_ns(42, 1000.0), 1000.0) == 42
    assert measurement_step(stamp_ns(42, 1000.0) + 1, 1000.0) is None
    assert measurement_step(-1_000_000, 1000.0) is None


def test_token_and_source_lock():
    _, _, loop = make_loop(token="abc")
    road(loop, 0)
    loop.step(0.0)
    assert not loop.on_command(0, ["suspension"], [1.0], 0.0, token="old-run", source="A")
    assert loop.commands.source is None  # a rejected command does not take the lock
    assert loop.on_command(0, ["suspension"], [1.0], 0.0, token="abc", source="A")
    assert loop.commands.source == "A"
    assert not loop.on_command(0, ["suspension"], [2.0], 0.0, token="abc", source="B")
    assert loop.counters.rejected_by_reason == {"token": 1, "source": 1}
    assert loop.release_source() == "A"
    assert loop.on_command(0, ["suspension"], [3.0], 0.0, token="abc", source="B")
    assert loop.commands.source == "B"


def test_a_passive_run_takes_no_commands_and_never_waits():
    model, _, loop = make_loop(expect_commands=False)
    for k in range(5):
        road(loop, k)
        assert loop.lockstep_ready(100.0 * k)  # never waits, the watchdog never trips
        if k:
            assert not loop.on_command(k - 1, ["suspension"], [9.0], 0.0)
        assert loop.step(100.0 * k)[model.output_index("actuator.suspension.force")] == 0.0
    assert loop.counters.rejected_by_reason == {"no_controller": 4}
    assert not loop.watchdog_tripped


def test_commands_may_name_any_subset_of_the_actuators_in_any_order():
    model = load_model("half_car")
    names = [a.name for a in model.actuators]
    assert len(names) == 3  # front, rear, seat
    plant = Plant(model, 1000.0)
    loop = PlantLoop(model, plant, n_steps=10)
    contacts = [c.name for c in model.contacts]
    zero = [0.0] * len(contacts)
    cols = [model.output_index(f"actuator.{a}.force") for a in names]
    loop.on_road(0, contacts, zero, zero)
    loop.step(0.0)
    assert loop.on_command(0, [names[1], names[0]], [20.0, 10.0], 0.0)  # reversed order
    loop.on_road(1, contacts, zero, zero)
    y = loop.step(0.0)
    assert [y[c] for c in cols] == [10.0, 20.0, 0.0]  # the one not named is unforced
    assert loop.on_command(1, [names[2], names[1]], [30.0, 40.0], 0.0)
    loop.on_road(2, contacts, zero, zero)
    y = loop.step(0.0)
    assert [y[c] for c in cols] == [0.0, 40.0, 30.0]


def test_the_first_command_may_take_longer_than_the_watchdog():
    # a controller that is still connecting is not a lost one: before the first command the
    # plant waits first_command_timeout_s, afterwards watchdog_timeout_s
    _, _, loop = make_loop(watchdog_timeout_s=0.5, first_command_timeout_s=30.0)
    road(loop, 0)
    assert loop.lockstep_ready(0.0)
    loop.step(0.0)
    road(loop, 1)
    assert not loop.lockstep_ready(5.0)  # (waiting since 5 s)
    assert not loop.lockstep_ready(34.0)
    assert loop.lockstep_ready(35.1)  # still, it does not wait for ever
    loop.on_command(0, ["suspension"], [1.0], 35.1)
    loop.step(35.1)
    road(loop, 2)
    assert not loop.lockstep_ready(35.1)
    assert not loop.lockstep_ready(35.5)
    assert loop.lockstep_ready(35.7)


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
    assert not loop.lockstep_ready(0.3)  # waiting for road sample 5 (since 0.3 s)
    assert not loop.lockstep_ready(0.7)
    assert loop.lockstep_ready(0.9)  # the road is lost: hold the last sample
    loop.step(0.9)
    assert loop.counters.road_held_steps == 1
    assert loop.inputs[0] == 0.01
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
    assert not loop.lockstep_ready(0.2)  # (waiting since 0.2 s)
    # ... until the timeout, then runs fail-safe without waiting
    assert loop.lockstep_ready(0.75)
    assert loop.step(0.75)[out] == 0.0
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


def test_a_wait_for_one_peer_never_counts_against_the_other():
    # the controller lost for 5 s stalls the plant, so the road (paced by /clock) sends nothing
    # meanwhile: that silence is no road loss; and a slow road is no lost controller
    model, plant, loop = make_loop(watchdog_timeout_s=5.0, road_timeout_s=5.0, n_steps=100)
    road(loop, 0)
    loop.step(0.0)
    loop.on_command(0, ["suspension"], [1.0], 0.0)
    assert not loop.lockstep_ready(0.0)  # step 1 waits for its road sample
    road(loop, 1)
    assert loop.lockstep_ready(9.0)  # came late (9 s): the command answering step 0 is old, yet valid
    loop.step(9.0)
    road(loop, 2)
    assert not loop.lockstep_ready(9.0)  # waits for the command answering step 1 ...
    assert loop.lockstep_ready(14.1)  # ... for 5 s, then fail-safe
    loop.step(14.1)
    assert loop.watchdog_tripped and not loop.roads.missing
    assert not loop.lockstep_ready(14.1)  # road sample 3 is not there: the road was idle, not lost
    road(loop, 3)
    assert loop.lockstep_ready(14.2)
    loop.step(14.2)
    assert loop.counters.road_held_steps == 0


def test_road_samples_come_from_one_publisher():
    _, _, loop = make_loop()
    assert loop.on_road(0, ["wheel"], [0.01], [0.0], source="road")
    assert not loop.on_road(1, ["wheel"], [9.0], [0.0], source="rogue")  # a second publisher
    assert loop.on_road(1, ["wheel"], [0.02], [0.0], source="road")
    assert not loop.on_road(1, ["wheel"], [9.0], [0.0], source="road")  # a second sample for a step
    assert loop.counters.road_rejected == 2
    assert [f.kind for f in loop.counters.faults] == ["road_rejected"]
    loop.step(0.0)
    assert loop.inputs[0] == 0.01


def test_road_samples_of_a_node_that_is_not_the_road_never_become_the_road():
    """A publisher the node knows is not the run's road node (an earlier road publisher in the
    domain) is rejected even before the road source is locked, and the real road is taken after it."""
    _, _, loop = make_loop()
    assert not loop.on_road(0, ["wheel"], [0.35], [0.0], source="early", source_allowed=False, source_name="/old_road")
    assert loop.roads.source is None and loop.counters.road_rejected == 1
    assert "/old_road" in loop.counters.faults[0].detail
    assert loop.on_road(0, ["wheel"], [0.01], [0.0], source="road")
    assert loop.roads.source == "road"
    loop.step(0.0)
    assert loop.inputs[0] == 0.01


def test_a_road_block_is_taken_as_its_samples_one_by_one():
    """on_road_block (what the plant node calls for each message) against on_road per sample:
    the same samples taken, rejected and counted, with a non-finite sample, a duplicate, a step
    out of range and a second publisher in the block."""
    steps = [0, 1, 2, 2, 3, 200_000]  # (the last beyond max_road_ahead)
    z = np.array([[0.01], [np.nan], [0.03], [0.04], [0.05], [0.06]])
    vz = np.zeros_like(z)
    results = []
    for by_block in (True, False):
        _, _, loop = make_loop()
        if by_block:
            taken = loop.on_road_block(steps, ["wheel"], z, vz, source="road")
            taken += loop.on_road_block([4], ["wheel"], z[:1], vz[:1], source="rogue")
        else:
            taken = sum(loop.on_road(k, ["wheel"], zk, vk, source="road") for k, zk, vk in zip(steps, z, vz))
            taken += loop.on_road(4, ["wheel"], z[0], vz[0], source="rogue")
        results.append((taken, loop.counters.road_rejected, sorted(loop.roads.samples), [loop.roads.samples[k][0] for k in sorted(loop.roads.samples)]))
    assert results[0] == results[1]
    assert results[0][:3] == (3, 2, [0, 2, 3])
    _, _, loop = make_loop()
    assert loop.on_road_block([0], ["front"], z[:1], vz[:1]) == 0  # not the model's contacts
    assert loop.on_road_block([0, 1], ["wheel"], z[:1], vz[:1]) == 0  # steps and samples differ


# -- actuator_delay_steps 0 ------------------------------------------------------------------------
def test_delay_zero_lockstep_measures_first_then_the_answer_acts_in_the_same_step():
    model, plant, loop = make_loop(actuator_delay_steps=0)
    force_out = model.output_index("actuator.suspension.force")
    assert not loop.lockstep_ready(0.0) and not loop.measurement_due(0.0)  # no road sample yet
    road(loop, 0)
    assert not loop.lockstep_ready(0.0)  # the measurement of step 0 is not out yet ...
    assert loop.measurement_due(0.0)
    assert not loop.on_command(0, ["suspension"], [5.0], 0.0)  # ... so nothing can answer it
    loop.measure(0.0)
    assert loop.published == 0 and not loop.measurement_due(0.0)
    assert not loop.lockstep_ready(0.0)  # waits for the answer to measurement 0 itself
    assert loop.awaiting_answer()  # (the node may send it again)
    assert loop.on_command(0, ["suspension"], [123.0], 0.0)
    assert loop.lockstep_ready(0.0)
    assert loop.step(0.0)[force_out] == 123.0  # acts in step 0: no delay
    assert loop.counters.commands_late == 0 and loop.counters.rejected_by_reason == {"stamp": 1}
    # a second road sample for a step already measured is rejected
    assert loop.on_road(1, ["wheel"], [0.001], [0.0], source="road")
    loop.measure(0.001)
    assert not loop.on_road(1, ["wheel"], [0.5], [0.0], source="road")
    assert loop.counters.road_rejected == 1


def test_delay_zero_measurement_is_the_step_output_where_the_sensors_see_no_force():
    """What goes out before the step (forces still zero) equals what the step returns, bit for bit,
    for every output without feedthrough from the force: only those can be sent with delay 0."""
    model, plant, loop = make_loop(actuator_delay_steps=0)
    D = plant.feedthrough
    force_free = ~np.any(D[:, loop.actuator_cols] != 0, axis=1)
    assert force_free.sum() > 10 and not force_free.all()
    for k in range(20):
        road(loop, k)
        before = loop.measure(0.001 * k).copy()
        loop.on_command(k, ["suspension"], [50.0 + 10.0 * np.sin(k)], 0.001 * k)
        after = loop.step(0.001 * k)
        np.testing.assert_array_equal(before[force_free], after[force_free])
        if k:
            assert before[~force_free].tolist() != after[~force_free].tolist()


def test_delay_zero_watchdog_runs_the_step_failsafe_after_its_measurement():
    model, plant, loop = make_loop(actuator_delay_steps=0, watchdog_timeout_s=0.5, first_command_timeout_s=0.5)
    out = model.output_index("actuator.suspension.force")
    road(loop, 0)
    loop.measure(0.0)
    assert not loop.lockstep_ready(0.0)
    assert not loop.lockstep_ready(0.4)
    assert loop.lockstep_ready(0.6)  # waited past the timeout
    assert loop.step(0.6)[out] == 0.0 and loop.watchdog_tripped
    road(loop, 1)
    assert not loop.lockstep_ready(0.6)  # tripped: no more waiting, but the measurement still goes out first
    assert loop.measurement_due(0.6)
    loop.measure(0.6)
    assert loop.lockstep_ready(0.6)
    loop.step(0.6)
    assert loop.counters.failsafe_steps == 2


def test_delay_zero_realtime_uses_the_same_ticks_answer_else_holds_the_newest():
    model, plant, loop = make_loop(actuator_delay_steps=0, realtime=True, watchdog_timeout_s=1.0)
    out = model.output_index("actuator.suspension.force")
    road(loop, 0)
    loop.measure(0.0)
    loop.on_command(0, ["suspension"], [10.0], 0.0002)
    assert loop.has_answer(0)
    assert loop.step(0.0003)[out] == 10.0
    road(loop, 1)
    loop.measure(0.001)
    assert not loop.has_answer(1)
    assert loop.step(0.002)[out] == 10.0  # its answer did not come within the tick: held
    loop.on_command(1, ["suspension"], [20.0], 0.0021)  # late: the newest, used from step 2 on
    assert loop.counters.commands_late == 1
    road(loop, 2)
    loop.measure(0.002)
    assert loop.step(0.003)[out] == 20.0


def test_negative_delay_is_refused():
    import pytest

    with pytest.raises(ValueError, match=">= 0"):
        make_loop(actuator_delay_steps=-1)
