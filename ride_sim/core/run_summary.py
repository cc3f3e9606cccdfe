"""The plant's run summary: what the run did, as one document (the last diagnostic of a run).

Free of ROS: the plant node fills it with wall times and counts and publishes
:meth:`PlantRunSummary.document` (as key/value pairs, :func:`key_values`) and prints it as one
JSON line. ``cli/run.py`` and the bag analysis read these keys.
"""

from __future__ import annotations

import json

from ride_sim.core.errors import EXIT_USAGE
from ride_sim.core.loop_records import LoopCounters

#: A node's and ``ride-sim run``'s exit codes, one meaning each (docs/USAGE.md, "Exit codes").
EXIT_COMPLETE = 0
EXIT_FAULTS = 1
EXIT_CONFIG = EXIT_USAGE
EXIT_INTERRUPTED = 130
EXIT_CODES = (
    (EXIT_COMPLETE, "the run completed: every step, no fault, every message delivered"),
    (EXIT_FAULTS, "the run ended with faults or failed: fail-safe steps, held road samples, "
                  "messages not delivered, an error (the summary's level and lines say which)"),
    (EXIT_CONFIG, "bad configuration: a parameter, file or peer refused, one line; no run"),
    (EXIT_INTERRUPTED, "interrupted (Ctrl-C, SIGINT or SIGTERM) before the run's end"),
)

#: The summary's diagnostic levels (diagnostic_msgs/DiagnosticStatus: OK 0, WARN 1, ERROR 2).
LEVEL_OK, LEVEL_WARN, LEVEL_ERROR = 0, 1, 2


def exit_codes_text(indent: str = "  ") -> str:
    """:data:`EXIT_CODES` as lines of text (a node's ``--help``)."""
    return "\n".join(f"{indent}{code:<4d}{meaning}" for code, meaning in EXIT_CODES)


def summary_level(summary: dict) -> int:
    """The diagnostic level of a plant run summary (:meth:`PlantRunSummary.document`).

    Returns:
        :data:`LEVEL_ERROR` when the run failed (an error, or it stopped before its last step),
        :data:`LEVEL_WARN` when it ran through faults (fail-safe steps, steps on a held road
        sample), else :data:`LEVEL_OK`.
    """
    if summary.get("error") or summary.get("steps", 0) < summary.get("n_steps", 0):
        return LEVEL_ERROR
    if summary.get("failsafe_steps") or summary.get("road_held_steps"):
        return LEVEL_WARN
    return LEVEL_OK


def exit_code(summary: dict, *, delivered: bool, interrupted: bool = False) -> int:
    """A node's exit code from its run summary (see :data:`EXIT_CODES`).

    Args:
        summary: The plant's summary (:func:`summary_level` reads it).
        delivered: Whether every subscriber (the recorder) holds what the node published.
        interrupted: Whether a signal stopped the node before the run's end.

    Returns:
        :data:`EXIT_INTERRUPTED`, :data:`EXIT_FAULTS` (a level other than OK, or messages not
        delivered) or :data:`EXIT_COMPLETE`.
    """
    if interrupted:
        return EXIT_INTERRUPTED
    if summary_level(summary) != LEVEL_OK or not delivered:
        return EXIT_FAULTS
    return EXIT_COMPLETE


def key_values(summary: dict) -> list[tuple[str, str]]:
    """The summary as (key, value) strings: strings as they are, anything else as JSON."""
    return [(k, v if isinstance(v, str) else json.dumps(v)) for k, v in summary.items()]


class PlantRunSummary:
    """Wall times, re-sends and the first problem of a run, and the summary built from them.

    ``wall_start`` is when the run started (every peer matched; in realtime one period before
    step 1 was due), ``wall_end`` when it ended (s, ``time.perf_counter``). In lockstep with a
    controller the loop is closed by the controller's first answer (:meth:`loop_closed`), which
    can come seconds after the start: a controller holds its first answer until it has matched
    the plant and the recorder. The stepping figures cover the steps after it.

    Args:
        mode: ``lockstep`` or ``realtime``.
        n_steps: The steps the run was to take.
    """

    def __init__(self, mode: str, n_steps: int):
        self.mode = mode
        self.n_steps = n_steps
        self.wall_start = 0.0
        self.wall_end = 0.0
        self.loop_closed_wall: float | None = None  # lockstep: when the first answer came, s
        self.steps_before_loop_closed = 0
        self.resent = 0  # measurements sent again (their answer was overdue)
        self.error: str | None = None  # the first problem that makes the run fail
        self.final: dict | None = None  # the summary as published (see document)

    def loop_closed(self, wall_s: float, steps: int) -> None:
        """Record that the controller's first accepted answer came at ``wall_s`` (s).

        ``steps``: the steps run before it. Only the first call counts.
        """
        if self.loop_closed_wall is None:
            self.loop_closed_wall, self.steps_before_loop_closed = wall_s, steps

    def problem(self, error: str) -> None:
        """Note a problem that fails the run; the first one is kept."""
        if self.error is None:
            self.error = error

    def stepping_figures(self, steps: int) -> dict:
        """How fast the loop stepped once it was closed, for a run of ``steps`` steps.

        Returns:
            ``stepping_s`` (s) and ``steps_per_s`` (None for no time) over the steps after the
            loop was closed, and ``first_answer_wait_s`` (s) when a controller closed it.
        """
        start = self.wall_start
        figures: dict = {}
        if self.loop_closed_wall is not None:
            figures["first_answer_wait_s"] = round(self.loop_closed_wall - self.wall_start, 6)
            start, steps = self.loop_closed_wall, steps - self.steps_before_loop_closed
        stepping = self.wall_end - start
        figures["stepping_s"] = round(stepping, 6)
        figures["steps_per_s"] = round(steps / stepping, 1) if stepping > 0 else None
        return figures

    def document(
        self,
        c: LoopCounters,
        *,
        counts: dict[str, int],
        command_source: str | None,
        actuator_limited: int,
        semi_active_clipped: int,
        realtime: dict | None = None,
    ) -> dict:
        """The run summary (kept as :attr:`final`).

        Args:
            c: The loop's counters.
            counts: Messages published per topic.
            command_source: The node whose commands were taken (None: none).
            actuator_limited: Force samples the actuator stage clamped.
            semi_active_clipped: Force samples a semi-active damper could not give.
            realtime: The pacing figures (:meth:`RealtimePacer.figures`), for a realtime run.

        Returns:
            The summary, keys in a fixed order.
        """
        summary = {
            "node": "plant",
            "mode": self.mode,
            "steps": c.steps,
            "n_steps": self.n_steps,
            "counts": dict(counts),
            "commands_received": c.commands_received,
            "commands_used": c.commands_used,
            "commands_rejected": c.commands_rejected,
            "commands_rejected_by_reason": dict(c.rejected_by_reason),
            "command_source": command_source,
            "commands_late": c.commands_late,
            "failsafe_steps": c.failsafe_steps,
            "road_held_steps": c.road_held_steps,
            "road_rejected": c.road_rejected,
            "measurements_resent": self.resent,
            "actuator_limited_samples": actuator_limited,
            "semi_active_clipped_samples": semi_active_clipped,
            "faults": [f"{f.kind}@{f.step}: {f.detail}" for f in c.faults],
            "wall_s": round(self.wall_end - self.wall_start, 6),
            **self.stepping_figures(c.steps),
            "error": self.error,
        }
        if realtime is not None:
            summary.update(realtime)
        self.final = summary
        return summary
