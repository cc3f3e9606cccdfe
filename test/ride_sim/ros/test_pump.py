"""ride_sim.ros.pump: a node loop's wait, with a stand-in inbox and executor (no ROS needed)."""

from __future__ import annotations

from types import SimpleNamespace

from ride_sim.ros.pump import SPIN_PERIOD_S, LoopPump


class Inbox:
    def __init__(self, ready: int = 0):
        self.ready = ready
        self.waits = []

    def take_all(self, limit: int = 1_000_000) -> int:
        taken, self.ready = self.ready, 0
        return taken

    def wait(self, timeout_s: float) -> bool:
        self.waits.append(timeout_s)
        return False


class Executor:
    def __init__(self):
        self.spins = 0

    def spin_once(self, timeout_sec: float) -> None:
        self.spins += 1


def test_the_executor_gets_a_turn_once_per_spin_period_and_a_wait_is_bounded_by_it():
    inbox, executor = Inbox(), Executor()
    pump = LoopPump(inbox)
    pump(executor, 5.0)
    pump(executor, 5.0)
    assert executor.spins == 1  # not again within SPIN_PERIOD_S
    assert all(0 < w <= SPIN_PERIOD_S for w in inbox.waits)


def test_messages_in_are_taken_without_waiting_and_the_timer_runs_when_due():
    ticks = []
    inbox, executor = Inbox(ready=3), Executor()
    pump = LoopPump(inbox, lambda: ticks.append(1), timer_period_s=10.0)
    pump(executor, 1.0)
    assert inbox.waits == [] and ticks == [1]
    pump(executor, 0.001)
    assert ticks == [1] and inbox.waits and inbox.waits[-1] <= 0.001


def test_until_returns_when_done_or_stopped():
    inbox, executor = Inbox(), Executor()
    pump = LoopPump(inbox)
    calls = iter([False, False, True])
    assert pump.until(
        executor, SimpleNamespace(requested=False), lambda: next(calls), deadline_s=10.0
    )
    assert not pump.until(executor, SimpleNamespace(requested=False), lambda: False, deadline_s=0.0)
    assert not pump.until(executor, SimpleNamespace(requested=True), lambda: False, deadline_s=10.0)
