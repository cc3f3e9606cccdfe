"""The plant loop's actuator commands: checked, taken from one source, kept until they act.

See :class:`CommandBuffer`; which command acts in which step is the rule of
:mod:`ride_sim.core.plant_loop`.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ride_sim.core.loop_records import (
    REJECT_MALFORMED,
    REJECT_NO_CONTROLLER,
    REJECT_SOURCE,
    REJECT_STAMP,
    REJECT_TOKEN,
    FaultLog,
    LoopCounters,
)

#: What a controller refused for its token or stamp must do (docs/CONTROLLER_INTERFACE.md).
HEADER_FIX = (
    "copy the measurement's header (stamp and frame_id) into the command "
    "(docs/CONTROLLER_INTERFACE.md)"
)


class CommandBuffer:
    """Commands in flight, keyed by the step whose measurement they answer, and the one held.

    A force vector has one entry per name of ``actuator_names``, in that order; a command may
    name any subset of them in any order (the others get zero force from it).

    A command is accepted only when all of these hold, else it is rejected, counted by reason
    (``counters.rejected_by_reason``) and recorded as a ``command_rejected`` fault (one record
    per reason and second of sim time at most, with the running count):

    * it names actuators of ``actuator_names``, each once, with one finite force each;
    * its stamp is the stamp of a measurement already published (step 0 to ``published``, on
      the step grid): a command from the future or off the grid is no answer;
    * its token (``header.frame_id``) equals ``token``, when there is one;
    * it comes from the source the buffer is locked to: the first allowed source whose command
      passed the checks above; :meth:`release_source` unlocks it (its publisher left).

    Args:
        actuator_names: The actuators a command may name.
        counters: The loop's counters (``commands_rejected``, ``rejected_by_reason``).
        log: The loop's fault log (``command_rejected`` records, throttled per reason).
        expect_commands: False: a passive run, every command is rejected.
        realtime: True: only the newest command is kept (zero-order hold).
        token: The run token a command must carry (None: not checked).
        watchdog_timeout_s: How long without a command the watchdog allows, s.
        first_command_timeout_s: The same before the first command, s.
    """

    def __init__(
        self,
        actuator_names: Sequence[str],
        counters: LoopCounters,
        log: FaultLog,
        *,
        expect_commands: bool,
        realtime: bool,
        token: str | None,
        watchdog_timeout_s: float,
        first_command_timeout_s: float,
    ):
        self.actuator_names = list(actuator_names)
        self._index = {name: i for i, name in enumerate(self.actuator_names)}
        self._all_names = tuple(self.actuator_names)
        self.counters = counters
        self.log = log
        self.expect_commands = expect_commands
        self.realtime = realtime
        self.token = token
        self.watchdog_timeout_s = float(watchdog_timeout_s)
        self.first_command_timeout_s = float(first_command_timeout_s)
        self.pending: dict[int, np.ndarray] = {}  # answered step -> forces
        self._columns: dict[
            tuple, np.ndarray
        ] = {}  # names of valid commands -> their force columns
        self.latest_answered = -1  # realtime: the newest command's measurement step
        self.zero = np.zeros(len(self.actuator_names))
        self.held = self.zero  # the forces of the last command used
        self.source: object | None = None  # the command source the buffer is locked to
        self.last_wall_s: float | None = None  # wall time of the latest valid command, s
        self.wait_since: float | None = None  # lockstep: since when the current step waits, s
        self.last_rejection: tuple[str, str] | None = None  # (reason, detail) of the latest

    def check(
        self,
        answered_step: int | None,
        names: Sequence[str],
        forces: Sequence[float],
        *,
        published: int,
        token: str | None = None,
        source: object | None = None,
        source_allowed: bool = True,
    ) -> tuple[str, str] | None:
        """Why a command would be rejected (see the class docstring).

        Args:
            answered_step: The step whose measurement it answers (None: its stamp is no step's).
            names: The actuators it names.
            forces: One force per name, N.
            published: The newest step whose measurement is out.
            token: Its ``header.frame_id``.
            source: Its publisher.
            source_allowed: False for a publisher known not to be the run's controller.

        Returns:
            (REJECT_* reason, detail), or None if the command is acceptable.
        """
        if not self.expect_commands:
            return (
                REJECT_NO_CONTROLLER,
                "this run has no controller (passive): commands are not taken",
            )
        if self.token is not None and token != self.token:
            if not token:
                return REJECT_TOKEN, f"header.frame_id is empty, not this run's token: {HEADER_FIX}"
            return REJECT_TOKEN, (
                f"header.frame_id '{str(token)[:40]}' is not this run's token (a controller "
                f"that does not copy the header, a replayed bag or a process of another run): "
                f"{HEADER_FIX}"
            )
        if answered_step is None:
            return REJECT_STAMP, (
                "stamp is not the stamp of any measurement (off the step grid, or negative): "
                f"{HEADER_FIX}"
            )
        if answered_step > published:
            return REJECT_STAMP, (
                f"stamp of step {answered_step}, whose measurement is not published yet "
                f"(the newest is step {published}): {HEADER_FIX}"
            )
        key = tuple(names)
        if key not in self._columns:  # names not seen in a valid command before: check them
            names = list(names)
            unknown = [n for n in names if n not in self._index]
            if unknown:
                return (
                    REJECT_MALFORMED,
                    f"unknown actuator '{unknown[0]}' "
                    f"(the model has: {', '.join(self.actuator_names)})",
                )
            if len(set(names)) != len(names):
                return REJECT_MALFORMED, f"an actuator named twice in {names}"
        if len(forces) != len(key):
            return REJECT_MALFORMED, f"{len(forces)} forces for {len(key)} actuator names"
        for f in forces.tolist() if isinstance(forces, np.ndarray) else forces:
            if not math.isfinite(f):
                return REJECT_MALFORMED, "non-finite force"
        if not source_allowed:
            return REJECT_SOURCE, "from a node that is not the run's controller"
        if self.source is not None and source != self.source:
            return (
                REJECT_SOURCE,
                "from a second command publisher (the loop takes commands from the first only)",
            )
        return None

    def reject(self, k: int, reason: str, detail: str) -> None:
        """Count a rejected command at step ``k``; record it (once per reason and sim second).

        The latest rejection is kept as ``last_rejection`` (reason, detail).
        """
        c = self.counters
        self.last_rejection = (reason, detail)
        c.commands_rejected += 1
        c.rejected_by_reason[reason] = c.rejected_by_reason.get(reason, 0) + 1
        if self.log.due(f"command_rejected:{reason}", k):
            self.log.record(
                k,
                "command_rejected",
                f"{reason}: {detail} ({c.rejected_by_reason[reason]} rejected "
                f"for this reason so far)",
            )

    def accept(
        self, names: Sequence[str], forces: Sequence[float], wall_s: float, source: object | None
    ) -> np.ndarray:
        """A command that passed :meth:`check`: lock its source, note its time, return its forces.

        Args:
            names: The actuators it names (checked: known, each once).
            forces: One force per name, N.
            wall_s: Its wall time of arrival, s.
            source: Its publisher (becomes the source if there is none yet).

        Returns:
            The force vector, one entry per ``actuator_names`` (a new array).
        """
        if self.source is None:
            self.source = source
        key = tuple(names)
        columns = self._columns.get(key)
        if columns is None:
            columns = self._columns[key] = np.array([self._index[n] for n in key], dtype=int)
        if key == self._all_names:  # every actuator, in order: one copy
            values = np.array(forces, dtype=float)
        else:
            values = np.zeros(len(self.actuator_names))
            values[columns] = np.asarray(forces, dtype=float)
        self.last_wall_s = wall_s  # the controller is alive, even if this one is late
        return values

    def keep(self, answered_step: int, values: np.ndarray, late: bool) -> bool:
        """Keep an accepted command until it acts; whether it was kept.

        realtime: the newest command is kept (zero-order hold), late or not. lockstep: a late
        one (its step has run) is dropped.
        """
        if self.realtime:
            if answered_step > self.latest_answered:
                self.latest_answered = answered_step
                self.pending = {answered_step: values}
            return True
        if late:
            return False
        self.pending[answered_step] = values
        return True

    def put(self, answered_step: int, forces: np.ndarray) -> None:
        """Keep ``forces`` (kept, not copied) as the answer to ``answered_step``, unchecked."""
        self.pending[answered_step] = forces

    def take(self, wanted: int) -> np.ndarray | None:
        """The command (forces, N) to act now, answering measurement ``wanted``; None if none.

        Realtime: the newest one that answers a measurement old enough. A command taken is held.
        """
        if self.realtime:
            ready = [s for s in self.pending if s <= wanted]
            command = self.pending.pop(ready[0]) if ready else None
        else:
            command = self.pending.pop(wanted, None)
        if command is not None:
            self.held = command
        return command

    def has_answer(self, step: int) -> bool:
        """Whether a command answering ``step`` (or, in realtime, a newer one) is in."""
        return step in self.pending or (self.realtime and self.latest_answered >= step)

    def release_source(self) -> object | None:
        """Unlock the source (its publisher has left); returns the source released."""
        previous, self.source = self.source, None
        return previous

    def timeout_s(self) -> float:
        """The watchdog's timeout now: ``first_command_timeout_s`` before the first command, s."""
        return (
            self.watchdog_timeout_s
            if self.last_wall_s is not None
            else self.first_command_timeout_s
        )
