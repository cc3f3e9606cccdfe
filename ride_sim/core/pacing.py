"""Realtime pacing of the plant loop: when each step is due, and how late the loop ran.

Free of ROS and of any clock: the caller passes the wall times (``time.perf_counter``, s), so
the schedule and the figures can be checked with made-up times.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

DRIFT_REPORT_PERIODS = 10  # sim time this many periods behind wall time is recorded


def percentile(values: Sequence[float], q: float) -> float:
    """The ``q``-th percentile of ``values`` (NaN for none)."""
    return float(np.percentile(values, q)) if len(values) else float("nan")


class RealtimePacer:
    """The wall-clock schedule of a realtime run and what it measured.

    Step k (k >= 1) is due at ``start + (k - 1 + ticks_skipped)`` periods: step 0 is taken
    before the clock starts (the loop is closed first), step 1 at once. A step that starts more
    than a period after its deadline is a deadline miss; with the ``skip`` overrun policy the
    deadlines that passed meanwhile are dropped (``ticks_skipped``) instead of being run late.

    Args:
        rate_hz: The loop rate, Hz.
        overrun_policy: ``skip`` (drop the deadlines a late step passed) or any other value
            (run every step, late ones at once).
    """

    def __init__(self, rate_hz: float, overrun_policy: str):
        self.rate_hz = rate_hz
        self.period_s = 1.0 / rate_hz
        self.overrun_policy = overrun_policy
        self.start_s: float | None = None  # the wall time step 1 was due at (None: not started), s
        self.ticks_skipped = 0
        self.deadline_misses = 0
        self.commands_not_in_time = 0  # steps whose command was not in when they ran
        self.lateness_s: list[float] = []  # per step: start time minus deadline, s
        self.latencies_s: list[float] = []  # per answered measurement: measurement to command, s
        self._sent: dict[int, float] = {}  # step -> wall time its measurement went out, s
        self.drift_s = self.drift_max_s = 0.0  # sim time behind wall time (last, max), s
        self._drift_reported = False
        self._drift_noted_step = -(10**9)

    @property
    def running(self) -> bool:
        """Whether the wall clock has started (a loop that must not wait on anything else)."""
        return self.start_s is not None

    def start(self, wall_s: float) -> None:
        """Start the clock: step 1 is due at ``wall_s``."""
        self.start_s = wall_s

    def deadline(self, k: int) -> float:
        """The wall time step ``k`` is due at, s (after :meth:`start`)."""
        return self.start_s + (k - 1 + self.ticks_skipped) * self.period_s

    def begin_step(self, k: int, wall_s: float) -> float:
        """Record that step ``k`` starts at wall time ``wall_s`` (s).

        Its lateness is kept, a miss counted (and, with ``skip``, the deadlines passed dropped).

        Returns:
            The step's lateness, s.
        """
        period = self.period_s
        late = wall_s - self.deadline(k)
        self.lateness_s.append(late)
        if late > period:
            self.deadline_misses += 1
            if self.overrun_policy == "skip":
                self.ticks_skipped += int(late / period)
        return late

    def command_missing(self) -> None:
        """The step about to run has no command answering its measurement (it holds the last)."""
        self.commands_not_in_time += 1

    def measurement_sent(self, k: int, wall_s: float) -> None:
        """Measurement ``k`` went out at ``wall_s``; those a second old are forgotten."""
        self._sent[k] = wall_s
        if len(self._sent) > self.rate_hz:
            del self._sent[next(iter(self._sent))]

    def answer_taken(self, k: int, wall_s: float) -> None:
        """A command answering measurement ``k`` was taken at ``wall_s``: its latency is kept."""
        sent = self._sent.pop(k, None)
        if sent is not None:
            self.latencies_s.append(wall_s - sent)

    def track_drift(self, k: int, wall_s: float) -> tuple[str, str] | None:
        """Sim time (step k at k / rate) against ``wall_s`` since the start of the run.

        Keeps the last and the largest lag; reports (at most once per second of sim time each)
        when it passes DRIFT_REPORT_PERIODS periods and when it is back within them.

        Returns:
            (kind, detail) of the event to record (``sim_time_behind``, ``sim_time_on_time``),
            or None.
        """
        behind = wall_s - k / self.rate_hz
        self.drift_s = behind
        self.drift_max_s = max(self.drift_max_s, behind)
        limit = DRIFT_REPORT_PERIODS / self.rate_hz
        if (behind > limit) == self._drift_reported or k - self._drift_noted_step < self.rate_hz:
            return None
        self._drift_reported = behind > limit
        self._drift_noted_step = k
        if self._drift_reported:
            return "sim_time_behind", (
                f"sim time {1e3 * behind:.1f} ms behind wall time at step {k} "
                f"(overrun policy {self.overrun_policy}; {self.ticks_skipped} ticks skipped)"
            )
        return (
            "sim_time_on_time",
            f"sim time back within {DRIFT_REPORT_PERIODS} periods of wall time at step {k}",
        )

    def figures(self, steps: int) -> dict:
        """The realtime part of the run summary, for a run of ``steps`` steps (times in ms)."""
        lat = np.array(self.latencies_s) * 1e3
        late = np.array(self.lateness_s) * 1e3
        return {
            "overrun_policy": self.overrun_policy,
            "ticks_skipped": self.ticks_skipped,
            "sim_behind_wall_ms_end": round(1e3 * self.drift_s, 3),
            "sim_behind_wall_ms_max": round(1e3 * self.drift_max_s, 3),
            "deadline_misses": self.deadline_misses,
            "deadline_miss_fraction": self.deadline_misses / max(steps, 1),
            "commands_not_in_time": self.commands_not_in_time,
            "commands_not_in_time_fraction": self.commands_not_in_time / max(steps, 1),
            "latency_ms_p50": percentile(lat, 50),
            "latency_ms_p99": percentile(lat, 99),
            "latency_ms_max": float(lat.max()) if lat.size else float("nan"),
            "tick_lateness_ms_p50": percentile(late, 50),
            "tick_lateness_ms_p99": percentile(late, 99),
            "tick_lateness_ms_max": float(late.max()) if late.size else float("nan"),
            "latency_samples": int(lat.size),
        }
