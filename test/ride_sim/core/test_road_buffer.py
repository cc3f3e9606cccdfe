"""ride_sim.core.road_buffer: samples of one publisher, kept until their step, held when lost."""

from __future__ import annotations

import numpy as np

from ride_sim.core.loop_records import FaultLog, LoopCounters
from ride_sim.core.road_buffer import RoadBuffer

RATE = 100.0


def make(**kwargs) -> RoadBuffer:
    counters = LoopCounters()
    return RoadBuffer(
        ["front", "rear"],
        counters,
        FaultLog(counters, RATE),
        timeout_s=kwargs.pop("timeout_s", 1.0),
        max_ahead=kwargs.pop("max_ahead", 10),
    )


def test_a_block_is_taken_within_the_window_and_only_if_it_fits_the_contacts():
    roads = make(max_ahead=3)
    z = np.arange(10.0).reshape(5, 2)
    assert (
        roads.add_block(0, range(5), ["front", "rear"], z, -z, wall_s=2.0, source="road") == 4
    )  # step 4: too far
    assert sorted(roads.samples) == [0, 1, 2, 3] and roads.last_wall_s == 2.0
    assert list(roads.samples[1]) == [2.0, 3.0, -2.0, -3.0]  # z then dz/dt per contact
    assert roads.add_block(0, [5], ["rear", "front"], z[:1], z[:1]) == 0  # other names
    assert roads.add_block(0, [5], ["front", "rear"], z[:2], z[:1]) == 0  # shapes differ
    assert not roads.add(0, 6, ["front", "rear"], [[0.0, 0.0]], [[0.0, 0.0]])  # not 1-D
    assert roads.counters.road_rejected == 0


def test_a_second_publisher_and_a_second_sample_are_rejected_counted_and_recorded_once_a_second():
    roads = make()
    assert roads.add(0, 0, ["front", "rear"], [0.0, 0.0], [0.0, 0.0], source="road")
    assert not roads.add(0, 1, ["front", "rear"], [9.0, 9.0], [0.0, 0.0], source="rogue")
    assert not roads.add(0, 0, ["front", "rear"], [9.0, 9.0], [0.0, 0.0], source="road")
    assert roads.counters.road_rejected == 2 and roads.source == "road"
    assert [f.kind for f in roads.counters.faults] == ["road_rejected"]
    assert not roads.add(
        int(RATE), int(RATE) + 1, ["front", "rear"], [9.0, 9.0], [0.0, 0.0], source="rogue"
    )
    assert len(roads.counters.faults) == 2  # a second of sim time later: recorded again


def test_a_publisher_that_is_not_allowed_never_becomes_the_source():
    roads = make()
    z = np.zeros((2, 2))
    assert (
        roads.add_block(
            0,
            [0, 1],
            ["front", "rear"],
            z,
            z,
            source="old",
            source_allowed=False,
            source_name="/old_road",
        )
        == 0
    )
    assert roads.source is None and roads.counters.road_rejected == 2
    assert "/old_road" in roads.counters.faults[0].detail


def test_a_missing_sample_is_held_recorded_and_its_return_recorded():
    roads = make()
    u = np.full(5, 7.0)
    roads.put(0, np.array([1.0, 2.0, 3.0, 4.0]))
    roads.load(0, u)
    assert list(u) == [1.0, 2.0, 3.0, 4.0, 7.0] and roads.ready(0) and not roads.ready(1)
    roads.load(1, u)  # no sample for step 1: the last one is held
    assert (
        list(u[:4]) == [1.0, 2.0, 3.0, 4.0]
        and roads.missing
        and roads.counters.road_held_steps == 1
    )
    roads.put(2, np.zeros(4))
    roads.load(2, u)
    assert not roads.missing and list(u[:4]) == [0.0] * 4
    assert [(f.step, f.kind) for f in roads.counters.faults] == [
        (1, "road_missing"),
        (2, "road_recovered"),
    ]


def test_the_road_is_lost_only_after_waiting_longer_than_the_timeout():
    roads = make(timeout_s=0.5)
    assert not roads.expired(100.0)  # not waiting
    roads.wait_since = 1.0
    assert not roads.expired(1.5) and roads.expired(1.6)
    roads.wait_since, roads.missing = None, True
    assert roads.expired(0.0)  # declared lost
