"""How a node's own loop waits for its messages and lets the rest of the node run.

The plant and the controller take their loop's messages themselves
(:class:`ride_sim.ros.runtime.InfoInbox`), not through the executor; :class:`LoopPump` is that
wait. Imports no rclpy (the executor and the inbox are passed in).
"""

from __future__ import annotations

import time
from typing import Callable

SPIN_PERIOD_S = (
    0.1  # how often the loop lets the executor run (the recorder's status; a spin_once(0)
)
# of the EventsExecutor yields the CPU, which a busy machine may not give back for milliseconds), s


class LoopPump:
    """How a node's own loop waits for messages and lets the rest of the node run.

    Each call waits up to a timeout for the inbox's messages and handles every one that is in
    (in the calling thread); the executor (the recorder's status) gets a turn every
    SPIN_PERIOD_S, and ``on_timer`` (when given: the plant's lockstep watchdog) every
    ``timer_period_s``.

    Args:
        inbox: The node's own subscriptions (:class:`ride_sim.ros.runtime.InfoInbox`).
        on_timer: Called every ``timer_period_s`` (None: never).
        timer_period_s: The period of ``on_timer``, s (unused without one).
    """

    def __init__(
        self, inbox, on_timer: Callable[[], None] | None = None, timer_period_s: float = 0.0
    ):
        self.inbox = inbox
        self.on_timer = on_timer
        self.timer_period_s = timer_period_s
        self._next_timer = 0.0
        self._next_spin = 0.0

    def __call__(self, executor, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` (s) for messages and handle them (see the class docstring)."""
        now = time.perf_counter()
        if now >= self._next_spin:
            self._next_spin = now + SPIN_PERIOD_S
            executor.spin_once(timeout_sec=0.0)
        timer = self.on_timer is not None
        if timer and now >= self._next_timer:
            self._next_timer = now + self.timer_period_s
            self.on_timer()
        wait = min(timeout_s, self._next_spin - now, SPIN_PERIOD_S)
        if timer:
            wait = min(wait, self._next_timer - now)
        if self.inbox.take_all() == 0 and wait > 0:
            if self.inbox.wait(wait):
                self.inbox.take_all()

    def until(self, executor, stop, done: Callable[[], bool], *, deadline_s: float) -> bool:
        """Pump until ``done()`` (True), a stop request or ``deadline_s`` seconds (False)."""
        end = time.monotonic() + deadline_s
        while not stop.requested:
            if done():
                return True
            if time.monotonic() >= end:
                return False
            self(executor, 0.01)
        return bool(done())
