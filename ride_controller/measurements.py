"""Which measurements the controller node answers: the checks on what it reads, without ROS.

The plant takes a command only with the run's token, from the run's controller, for a
measurement it has published (:class:`ride_sim.core.plant_loop.PlantLoop`); the controller node
checks what it reads the same way, so that a measurement nobody measured never becomes a
command. A measurement is answered only when all of these hold, else it is rejected and counted
by reason (``REJECT_*``):

* ``malformed``: it is a JointState whose names are signals of the run's sensor topic (each
  once, every signal the controller needs among them) with one finite value each;
* ``token``: its ``header.frame_id`` is the run's token: the one the plant's first measurement
  carried (the plant makes it; the latched run configuration has it too, but the controller
  does not wait for that);
* ``stamp``: its stamp is a step's (on the step grid, within the run), newer than the last one
  answered; the same stamp again is answered again, with the same command and without stepping
  the control law, only when the message is byte for byte the one answered (the plant's lockstep
  re-send of a measurement whose answer is late);
* ``source``: it comes from the plant (checked by the node: the publisher's node name and GID).

The token and the stamps are taken over only from measurements that passed every check
(:meth:`MeasurementGate.accept`), so a rejected message changes nothing but the counts.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ride_sim.core.simtime import measurement_step, stamp_ns

# not a JointState, a signal unknown, twice or missing, a count or value wrong
REJECT_MALFORMED = "malformed"
# header.frame_id is not the run's token (a replayed bag, another run, a forger)
REJECT_TOKEN = "token"
# off the step grid, beyond the run, older than the last answered, or a changed repeat
REJECT_STAMP = "stamp"
REJECT_SOURCE = "source"  # not from the plant's sensor publisher
REASONS = (REJECT_MALFORMED, REJECT_TOKEN, REJECT_STAMP, REJECT_SOURCE)


class MeasurementGate:
    """The checks of the module docstring except the source, and the counts of every rejection.

    ``signals``: the run's sensor signals (what the plant publishes); ``needed``: those the
    controller reads, in its order (:meth:`check` returns their columns in a message).
    """

    def __init__(
        self, *, signals: Sequence[str], needed: Sequence[str], rate_hz: float, n_steps: int
    ):
        self.signals = frozenset(signals)
        self.needed = tuple(needed)
        self.rate_hz = float(rate_hz)
        self.n_steps = int(n_steps)
        self.last_stamp = stamp_ns(self.n_steps - 1, self.rate_hz)  # the run's last measurement
        self.token: str | None = None  # the run's token, from the first accepted measurement
        self.answered_ns: int | None = None  # stamp of the last measurement answered
        self._answered_raw = b""
        self.rejected_by_reason: dict[str, int] = {}
        # names of valid measurements -> needed columns
        self._columns: dict[tuple[str, ...], np.ndarray] = {}
        # the names object of the last valid layout (decoder's, reused)
        self._names: list[str] | None = None
        self._index = np.zeros(0, dtype=int)

    @property
    def rejected(self) -> int:
        """Measurements refused so far (every reason)."""
        return sum(self.rejected_by_reason.values())

    def count(self, reason: str) -> int:
        """Count one rejection for ``reason``; return its count so far (1: the first)."""
        n = self.rejected_by_reason.get(reason, 0) + 1
        self.rejected_by_reason[reason] = n
        return n

    def columns(self, names: Sequence[str]) -> np.ndarray | str:
        """The columns of the needed signals in a message with ``names``, or why they are bad."""
        if names is self._names:
            return self._index
        key = tuple(names)
        index = self._columns.get(key)
        if index is None:
            unknown = [n for n in key if n not in self.signals]
            if unknown:
                return (
                    f"unknown signal '{str(unknown[0])[:60]}' "
                    f"(the run's sensor signals: {', '.join(sorted(self.signals))})"
                )
            if len(set(key)) != len(key):
                return f"a signal named twice in {list(key)}"
            missing = [n for n in self.needed if n not in key]
            if missing:
                return (
                    f"the controller's signal '{missing[0]}' is missing "
                    f"(it carries: {', '.join(key)})"
                )
            if (
                len(self._columns) < 64
            ):  # a forger's endless name sets must not grow it without bound
                self._columns[key] = index = np.array(
                    [key.index(n) for n in self.needed], dtype=int
                )
            else:
                index = np.array([key.index(n) for n in self.needed], dtype=int)
        self._names, self._index = names, index
        return index

    def check(
        self, raw: bytes, stamp: int, names: Sequence[str], values: np.ndarray, token: str
    ) -> tuple[str, str] | np.ndarray:
        """Whether and how to answer one measurement.

        Returns:
            Why it must not be answered, as (REJECT_* reason, detail); or the columns of the needed
            signals in ``values`` (then :attr:`is_repeat` says whether to answer it again).
        """
        # the layout first: a message that is not a measurement of this run is malformed, whatever
        # its stamp or token, and the reason does not depend on when it arrived
        index = self.columns(names)
        if isinstance(index, str):
            return REJECT_MALFORMED, index
        if values.size != len(names):
            return REJECT_MALFORMED, f"{values.size} values for {len(names)} signal names"
        for v in values.tolist():
            if not math.isfinite(v):
                return REJECT_MALFORMED, "a non-finite value"
        if self.token is not None and token != self.token:
            return REJECT_TOKEN, (
                f"header.frame_id '{str(token)[:40]}' is not this run's token "
                "(a replayed bag, a process of another run, or a forger?)"
            )
        step = measurement_step(stamp, self.rate_hz)
        if step is None:
            return REJECT_STAMP, f"stamp {stamp} ns is no step's (off the step grid, or negative)"
        if step >= self.n_steps:
            return (
                REJECT_STAMP,
                f"stamp of step {step}, beyond the run's last step {self.n_steps - 1}",
            )
        if self.answered_ns is not None:
            if stamp < self.answered_ns:
                return REJECT_STAMP, (
                    f"stamp of step {step}, older than step "
                    f"{measurement_step(self.answered_ns, self.rate_hz)} already answered"
                )
            if stamp == self.answered_ns and raw != self._answered_raw:
                return (
                    REJECT_STAMP,
                    f"a second, different measurement for step {step}, already answered",
                )
        return index

    def is_repeat(self, stamp: int) -> bool:
        """After a passing :meth:`check`: the message is the one answered last (answer it again)."""
        return stamp == self.answered_ns

    def accept(self, raw: bytes, stamp: int, token: str) -> None:
        """Answer a measurement that passed every check (the source too): take its token and stamp.

        The first accepted token becomes the run's.
        """
        if self.token is None:
            self.token = token
        self.answered_ns = stamp
        self._answered_raw = bytes(raw)

    @property
    def run_answered(self) -> bool:
        """The run's last measurement is answered."""
        return self.answered_ns == self.last_stamp
