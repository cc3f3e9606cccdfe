"""The plant node's realtime loop: close the loop on step 0, then step on the wall clock.

Imports no rclpy: it drives a :class:`ride_sim.ros.plant_node.PlantNode` through its public
members, and keeps its schedule and figures in the node's
:class:`ride_sim.core.pacing.RealtimePacer`.
"""

from __future__ import annotations

import time

from ride_sim.core.errors import ConfigError

RESEND_AFTER_S = 0.05  # send a measurement again when its answer is this late, s


class RealtimeRun:
    """One realtime run of a plant node (see :meth:`run`).

    Args:
        node: The plant node: its ``loop``, ``pacer``, ``pump``, ``streams``, ``sensors``,
            ``summary``, ``publish_measurement``, ``do_step``, ``drain`` and ``finish``.
    """

    def __init__(self, node):
        self.node = node
        self.pacer = node.pacer

    def run(self, executor, stop) -> None:
        """Close the loop (:meth:`close_loop`), then run step k at its deadline
        (:meth:`RealtimePacer.deadline`) until the last step or a stop request, and finish.

        With ``actuator_delay_steps: 0`` a step's measurement goes out first and the step waits
        up to one period for its answer; late commands are held (ZOH) and counted.
        """
        node, loop, pacer = self.node, self.node.loop, self.pacer
        period = pacer.period_s
        if not self.close_loop(executor, stop):
            return
        # step 0 is taken: the clock starts now, with step 1 due at once
        start = time.perf_counter()
        pacer.start(start)
        node.summary.wall_start = start - period
        loop.started_wall_s = start
        delay = node.config.actuator_delay_steps
        k = 1
        while not loop.done and not stop.requested:
            deadline = pacer.deadline(k)
            while True:
                remaining = deadline - time.perf_counter()
                if remaining <= 0:
                    break
                # block until a message or the deadline: under SCHED_FIFO a busy wait would
                # starve the other threads on this core
                node.pump(executor, min(remaining, 0.002))
            now = time.perf_counter()
            pacer.begin_step(k, now)
            if loop.measures_before_step:  # delay 0: measure, then up to one period for the answer
                node.publish_measurement(k, loop.measure(time.perf_counter()))
                self.await_answer(executor, stop, k, now + period)
            # the command answering measurement k - delay should be here by now
            if node.expect_commands and k >= delay and not loop.command_ready():
                pacer.command_missing()
            node.do_step(now)
            event = pacer.track_drift(k, now - node.summary.wall_start)
            if event is not None:
                loop.record(*event)
            k += 1
            node.drain(executor)
        node.finish()

    def await_answer(self, executor, stop, k: int, until: float) -> None:
        """Take messages until the answer to measurement ``k`` is in or wall time ``until`` (s)."""
        node = self.node
        while not node.loop.has_answer(k) and not stop.requested:
            remaining = until - time.perf_counter()
            if remaining <= 0:
                return
            node.pump(executor, min(remaining, 0.002))

    def close_loop(self, executor, stop) -> bool:
        """Take step 0, then wait until the controller has answered it.

        Discovery and the controller's first update take an unknown time; a wall clock started
        before the loop is closed would run its first steps fail-safe (the watchdog is a few
        periods). Measurement 0 is sent again every RESEND_AFTER_S (the controller reads best
        effort).

        Returns:
            True when the loop is closed (or the run has no controller), False on a stop request.

        Raises:
            ConfigError: No answer within ``startup_timeout_s``.
        """
        node, loop = self.node, self.node.loop
        loop.started_wall_s = time.perf_counter()
        first_measured = loop.measures_before_step  # delay 0: step 0 runs on its own answer
        if first_measured:
            node.publish_measurement(0, loop.measure(time.perf_counter()))
        else:
            node.do_step(time.perf_counter())
        if not node.expect_commands:
            return True
        timeout = float(node.extra["startup_timeout_s"])
        end = time.monotonic() + timeout
        sent = time.monotonic()
        while not loop.has_answer(0):
            if stop.requested:
                return False
            if time.monotonic() > end:
                raise ConfigError(
                    f"no answer to the first measurement on {node.streams.commands.topic_name} "
                    f"within {timeout:g} s "
                    "(is the controller running, and does it copy the measurement's header?)",
                    source="plant",
                )
            if time.monotonic() - sent > RESEND_AFTER_S:
                node.streams.publish(node.streams.sensors, node.sensors.last)
                node.summary.resent += 1
                sent = time.monotonic()
            node.pump(executor, 0.005)
        if first_measured:
            node.do_step(time.perf_counter())
        return True
