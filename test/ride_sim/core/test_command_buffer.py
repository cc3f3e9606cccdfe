"""ride_sim.core.command_buffer: commands checked, taken from one source, kept until they act."""

from __future__ import annotations

import numpy as np

from ride_sim.core.command_buffer import CommandBuffer
from ride_sim.core.loop_records import (
    REJECT_MALFORMED,
    REJECT_NO_CONTROLLER,
    REJECT_SOURCE,
    REJECT_STAMP,
    REJECT_TOKEN,
    FaultLog,
    LoopCounters,
)

RATE = 100.0


def make(**kwargs) -> CommandBuffer:
    counters = LoopCounters()
    options = dict(
        expect_commands=True,
        realtime=False,
        token="run",
        watchdog_timeout_s=0.05,
        first_command_timeout_s=2.0,
    )
    options.update(kwargs)
    return CommandBuffer(["front", "rear"], counters, FaultLog(counters, RATE), **options)


def reason(buffer: CommandBuffer, answered=0, names=("front", "rear"), forces=(1.0, 2.0), **kwargs):
    kwargs.setdefault("token", "run")
    why = buffer.check(
        answered, list(names), list(forces), published=kwargs.pop("published", 0), **kwargs
    )
    return None if why is None else why[0]


def test_each_rule_rejects_with_its_reason():
    b = make()
    assert reason(b) is None
    assert reason(b, token="other") == REJECT_TOKEN
    assert reason(b, answered=None) == REJECT_STAMP
    assert reason(b, answered=1) == REJECT_STAMP  # its measurement is not out yet
    assert reason(b, names=("front", "seat")) == REJECT_MALFORMED
    assert reason(b, names=("front", "front")) == REJECT_MALFORMED
    assert reason(b, forces=(1.0,)) == REJECT_MALFORMED
    assert reason(b, forces=(1.0, float("nan"))) == REJECT_MALFORMED
    assert reason(b, source_allowed=False) == REJECT_SOURCE
    assert reason(make(expect_commands=False)) == REJECT_NO_CONTROLLER


def test_the_first_accepted_source_locks_the_buffer_until_released():
    b = make()
    b.accept(["front", "rear"], [1.0, 2.0], 0.5, "A")
    assert b.source == "A" and b.last_wall_s == 0.5
    assert reason(b, source="B") == REJECT_SOURCE and reason(b, source="A") is None
    assert b.release_source() == "A" and b.source is None and reason(b, source="B") is None


def test_a_subset_of_actuators_in_any_order_gets_zero_for_the_others():
    b = make()
    assert list(b.accept(["rear"], [5.0], 0.0, None)) == [0.0, 5.0]
    assert list(b.accept(["rear", "front"], [5.0, 6.0], 0.0, None)) == [6.0, 5.0]


def test_rejections_are_counted_completely_and_recorded_once_a_second_per_reason():
    b = make()
    for k in range(5):
        b.reject(k, REJECT_STAMP, "x")
    b.reject(5, REJECT_TOKEN, "y")
    b.reject(int(RATE), REJECT_STAMP, "x")
    c = b.counters
    assert c.commands_rejected == 7 and c.rejected_by_reason == {REJECT_STAMP: 6, REJECT_TOKEN: 1}
    assert [(f.step, f.detail.split(":")[0]) for f in c.faults] == [
        (0, "stamp"),
        (5, "token"),
        (100, "stamp"),
    ]


def test_lockstep_keeps_every_timely_command_and_realtime_only_the_newest():
    lock = make()
    assert lock.keep(0, np.array([1.0, 1.0]), late=False) and lock.keep(
        1, np.array([2.0, 2.0]), late=False
    )
    assert not lock.keep(2, np.array([3.0, 3.0]), late=True)
    assert sorted(lock.pending) == [0, 1] and lock.has_answer(1) and not lock.has_answer(2)
    assert (
        list(lock.take(1)) == [2.0, 2.0] and list(lock.held) == [2.0, 2.0] and lock.take(1) is None
    )
    rt = make(realtime=True)
    rt.keep(3, np.array([3.0, 3.0]), late=False)
    rt.keep(2, np.array([2.0, 2.0]), late=False)  # older than the newest: not kept
    assert sorted(rt.pending) == [3] and rt.has_answer(1)  # a newer answer answers older steps
    assert rt.take(2) is None and list(rt.take(3)) == [3.0, 3.0]


def test_the_watchdog_timeout_is_the_first_commands_until_one_came():
    b = make()
    assert b.timeout_s() == 2.0
    b.accept(["front", "rear"], [0.0, 0.0], 1.0, None)
    assert b.timeout_s() == 0.05


def test_a_token_or_stamp_refusal_names_the_fix_and_is_kept_as_the_last_rejection():
    b = make()
    empty = b.check(0, ["front"], [1.0], published=0, token="")
    other = b.check(0, ["front"], [1.0], published=0, token="0123456789abcdef")
    future = b.check(5, ["front"], [1.0], published=0, token="run")
    off_grid = b.check(None, ["front"], [1.0], published=0, token="run")
    fix = "copy the measurement's header (stamp and frame_id) into the command"
    assert empty[0] == other[0] == REJECT_TOKEN and future[0] == off_grid[0] == REJECT_STAMP
    for why in (empty, other, future, off_grid):
        assert fix in why[1], why
    assert "is empty" in empty[1] and "'0123456789abcdef'" in other[1]
    assert b.last_rejection is None
    b.reject(0, *future)
    assert b.last_rejection == future
