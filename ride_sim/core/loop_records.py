"""What the plant loop records: its counters, its faults and events, and why commands are refused.

Shared by :class:`ride_sim.core.plant_loop.PlantLoop` and the buffers it holds
(:mod:`ride_sim.core.road_buffer`, :mod:`ride_sim.core.command_buffer`).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Fault:
    """One recorded event: a watchdog trip or recovery, a rejected command, a road gap."""

    step: int
    kind: (
        str  # watchdog_tripped, watchdog_recovered, command_rejected, road_missing, road_recovered
    )
    detail: str


@dataclass
class LoopCounters:
    """What the plant loop counts over a run: steps, commands, failsafe steps, road samples."""

    steps: int = 0
    commands_received: int = 0
    commands_used: int = 0
    commands_rejected: int = 0
    commands_late: int = 0  # arrived after the step they were for had run
    failsafe_steps: int = 0  # steps run with zero force because the watchdog had tripped
    road_held_steps: int = 0
    road_rejected: int = (
        0  # road samples from a second road publisher, or a second sample for a step
    )
    rejected_by_reason: dict[str, int] = field(default_factory=dict)  # REJECT_* -> count
    faults: list[Fault] = field(default_factory=list)


# Why a command was rejected (the keys of LoopCounters.rejected_by_reason).
#: record kinds that are events, not faults: the plant publishes them with level OK, and a run that
#: has them ran as it should (as have the ``*recovered`` kinds)
EVENTS = ("command_source", "sim_time_on_time")


def is_event(kind: str) -> bool:
    """Whether a record of ``kind`` is an event (level OK), not a fault (level WARN)."""
    return kind in EVENTS or kind.endswith("recovered")


REJECT_MALFORMED = (
    "malformed"  # unknown actuator name, a name twice, wrong length, non-finite force
)
REJECT_STAMP = "stamp"  # not the stamp of a measurement the plant has published
REJECT_TOKEN = "token"  # header.frame_id is not this run's token (a replayed bag, another run)
REJECT_SOURCE = "source"  # from a second command publisher (see PlantLoop.on_command)
REJECT_NO_CONTROLLER = "no_controller"  # the run has no controller (passive)


class FaultLog:
    """Appends faults to ``counters.faults``; some kinds at most once per second of sim time.

    A broken or hostile publisher must not flood the bag with records: a throttled record is
    kept only if none of the same key was kept within the last ``rate_hz`` steps. The counts
    stay complete (they are the counters', not the records').

    Args:
        counters: The loop's counters; their ``faults`` list receives the records.
        rate_hz: Steps per second of sim time (the throttling window), Hz.
    """

    def __init__(self, counters: LoopCounters, rate_hz: float):
        self.counters = counters
        self.rate_hz = rate_hz
        self._last_kept: dict[str, int] = {}  # throttle key -> step of its last record

    def record(self, step: int, kind: str, detail: str) -> None:
        """Record a fault or event of ``kind`` at ``step``."""
        self.counters.faults.append(Fault(step, kind, detail))

    def due(self, key: str, step: int) -> bool:
        """Whether a throttled record of ``key`` may be kept at ``step`` (if so, it counts as kept).

        Args:
            key: What is throttled together (a kind, or a kind and reason).
            step: The current step.

        Returns:
            True when no record of ``key`` was kept in the ``rate_hz`` steps before ``step``.
        """
        last = self._last_kept.get(key)
        if last is not None and step - last < self.rate_hz:
            return False
        self._last_kept[key] = step
        return True
