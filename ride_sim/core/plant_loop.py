"""The plant side of the co-simulation loop, without ROS: what to step, when, and with what.

The plant node feeds :class:`PlantLoop` road samples and actuator commands as they arrive, asks
it whether step k can run, and publishes what a step returns; the offline engine
(``ride_sim.core.engine.LoopStepper``) drives the same object with its own road samples and
controller, so the timing rule exists once and is testable sample by sample without rclpy.

The rule: the command answering the measurement of step k (stamped t_k) acts in step
k + actuator_delay_steps; before any command can exist the force is zero. Lockstep: step k runs
once road sample k and that command are in; after ``watchdog_timeout_s`` of waiting for the
command it runs fail-safe passive (zero force), after ``road_timeout_s`` of waiting for the road
on the last sample held, each recorded as a fault (a wait counts only while the plant waits for
that peer). Realtime: step k runs on the wall-clock tick with the newest command held. What a
user's controller sees of this (delay 0, the watchdog, which commands are taken):
docs/CONTROLLER_INTERFACE.md, "Timing", "The watchdog" and "Which commands are taken".
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ride_sim.core.command_buffer import CommandBuffer
from ride_sim.core.loop_records import (REJECT_MALFORMED, REJECT_NO_CONTROLLER, REJECT_SOURCE,
                                        REJECT_STAMP, REJECT_TOKEN, Fault, FaultLog, LoopCounters)
from ride_sim.core.model import Model
from ride_sim.core.plant import Plant
from ride_sim.core.road_buffer import RoadBuffer

__all__ = ["REJECT_MALFORMED", "REJECT_NO_CONTROLLER", "REJECT_SOURCE", "REJECT_STAMP",
           "REJECT_TOKEN", "Fault", "LoopCounters", "PlantLoop", "duration_steps"]


class PlantLoop:
    """Bookkeeping of one co-simulation run on the plant side (see the module docstring).

    The loop holds the timing rule (which command acts in which step), the watchdog and the
    plant; the road samples waiting for their step are :attr:`roads` (:class:`RoadBuffer`), the
    commands in flight :attr:`commands` (:class:`CommandBuffer`, which says when a command is
    accepted). ``expect_commands``: whether the run has a controller at all (False: a passive
    run, every command is rejected). ``actuator_names``: the actuators a command may name
    (default: the model's); a force vector of the loop (:meth:`put_command`) has one entry per
    name, in this order. ``first_command_timeout_s`` (lockstep): how long the plant waits for
    the first command before the watchdog may trip (a controller still connecting is not lost).
    """

    def __init__(self, model: Model, plant: Plant, *, n_steps: int, expect_commands: bool = True,
                 actuator_delay_steps: int = 1, watchdog_timeout_s: float = 0.05,
                 first_command_timeout_s: float | None = None, road_timeout_s: float = 1.0,
                 max_road_ahead: int = 100_000, realtime: bool = False, token: str | None = None,
                 actuator_names: Sequence[str] | None = None):
        if actuator_delay_steps < 0:
            raise ValueError("actuator_delay_steps must be >= 0")
        self.model = model
        self.plant = plant
        self.realtime = realtime
        self.n_steps = int(n_steps)
        self.delay = int(actuator_delay_steps)
        # the actuators commands are for (default: the model's); the others get no force
        names = ([a.name for a in model.actuators] if actuator_names is None
                 else list(actuator_names))
        self.expect_commands = bool(expect_commands) and bool(names)
        self.counters = LoopCounters()
        self.log = FaultLog(self.counters, plant.rate_hz)
        self.roads = RoadBuffer([c.name for c in model.contacts], self.counters, self.log,
                                timeout_s=road_timeout_s, max_ahead=max_road_ahead)
        first = watchdog_timeout_s if first_command_timeout_s is None else first_command_timeout_s
        self.commands = CommandBuffer(
            names, self.counters, self.log, realtime=realtime, token=token,
            expect_commands=self.expect_commands, watchdog_timeout_s=watchdog_timeout_s,
            first_command_timeout_s=first)
        # delay 0 with commands: step k's measurement is taken (measure) before the step runs
        self.measures_before_step = self.delay == 0 and self.expect_commands
        self.actuator_cols = np.array([model.input_index(f"actuator.{a}.force") for a in names],
                                      dtype=int)
        # the force columns as a slice where contiguous (they are: model order), else the index
        cols = self.actuator_cols
        contiguous = cols.size and np.array_equal(cols, np.arange(cols[0], cols[0] + cols.size))
        self._force_cols = slice(int(cols[0]), int(cols[0]) + cols.size) if contiguous else cols
        self._u = np.zeros(plant.n_input)  # the force columns stay zero in a run without commands
        self.k = 0
        self.published = -1  # the newest step whose measurement is out (a command may answer it)
        self.watchdog_tripped = False
        self.started_wall_s: float | None = None
        self._controller_back = False  # lockstep: a command came while the watchdog was tripped

    @property
    def inputs(self) -> np.ndarray:
        """The inputs of the last step: road z and dz/dt, then the actuator forces (read-only)."""
        view = self._u.view()
        view.flags.writeable = False
        return view

    # -- messages ------------------------------------------------------------------------------
    def on_road(self, step: int, names: Sequence[str], z: Sequence[float], vz: Sequence[float],
                wall_s: float | None = None, *, source: object | None = None,
                source_allowed: bool = True, source_name: str | None = None) -> bool:
        """A road sample for ``step``; False when not taken (see :meth:`RoadBuffer.add_block`)."""
        return self.roads.add(self.k, step, names, z, vz, wall_s, source=source,
                              source_allowed=source_allowed, source_name=source_name)

    def on_road_block(self, steps: Sequence[int], names: Sequence[str], z: np.ndarray,
                      vz: np.ndarray, wall_s: float | None = None, *, source: object | None = None,
                      source_allowed: bool = True, source_name: str | None = None) -> int:
        """Road samples for ``steps``; how many were taken (see :meth:`RoadBuffer.add_block`)."""
        return self.roads.add_block(self.k, steps, names, z, vz, wall_s, source=source,
                                    source_allowed=source_allowed, source_name=source_name)

    def on_command(self, answered_step: int | None, names: Sequence[str], forces: Sequence[float],
                   wall_s: float, *, token: str | None = None, source: object | None = None,
                   source_allowed: bool = True) -> bool:
        """Take a command answering measurement ``answered_step`` (None: its stamp is no step's).

        Returns:
            Whether it was kept: False when rejected or, in lockstep, late (see
            :class:`CommandBuffer`).
        """
        self.counters.commands_received += 1
        commands = self.commands
        why = commands.check(answered_step, names, forces, published=self.published, token=token,
                             source=source, source_allowed=source_allowed)
        if why is not None:
            commands.reject(self.k, *why)
            return False
        values = commands.accept(names, forces, wall_s, source)
        if self.watchdog_tripped and not self.realtime:
            # lockstep: it is back; wait for its proper command again (up to the timeout)
            self._controller_back = True
            commands.wait_since = None
        late = answered_step + self.delay < self.k
        if late:
            self.counters.commands_late += 1
        return commands.keep(answered_step, values, late)

    def put_road(self, step: int, values: np.ndarray) -> None:
        """The offline engine's road sample for ``step`` (z then dz/dt per contact), unchecked."""
        self.roads.put(step, values)

    def put_command(self, answered_step: int, forces: np.ndarray) -> None:
        """Keep the offline engine's own command answering ``answered_step``, unchecked.

        ``forces``: one force (N) per actuator name, kept, not copied.
        """
        self.commands.put(answered_step, forces)

    def release_source(self) -> object | None:
        """Unlock the command source (its publisher left); returns it (see CommandBuffer)."""
        return self.commands.release_source()

    # -- stepping ------------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        """Whether every step of the run has been taken."""
        return self.k >= self.n_steps

    def road_ready(self) -> bool:
        """Whether road sample k is in."""
        return self.roads.ready(self.k)

    def command_needed(self) -> bool:
        """Whether step k needs a command (the run has a controller and k >= the delay)."""
        return self.expect_commands and self.k - self.delay >= 0

    def has_answer(self, step: int) -> bool:
        """Whether a command answering measurement ``step`` (realtime: or a newer one) is in."""
        return self.commands.has_answer(step)

    def command_ready(self) -> bool:
        """Whether step k has its command (or needs none)."""
        return not self.command_needed() or (self.k - self.delay) in self.commands.pending

    def awaiting_answer(self) -> bool:
        """Whether step k waits for the answer to a measurement that is out (it may be re-sent)."""
        return (self.command_needed() and not self.command_ready()
                and self.published >= self.k - self.delay)

    def measurement_due(self, wall_s: float) -> bool:
        """Delay 0 (lockstep): whether step k's measurement is due now (road sample in, or lost)."""
        return (self.measures_before_step and self.published < self.k
                and (self.road_ready() or self.road_expired(wall_s)))

    def watchdog_expired(self, wall_s: float) -> bool:
        """Whether the command for step k is overdue.

        realtime: no valid command for longer than the timeout (before the first command:
        ``first_command_timeout_s`` since the start). lockstep: the plant has waited longer than
        the timeout for this step's command; a wait for the road before it does not count, so a
        stall elsewhere is never taken for a lost controller.
        """
        if not self.command_needed():
            return False
        commands = self.commands
        if self.realtime:
            last = commands.last_wall_s
            reference = last if last is not None else self.started_wall_s
            return reference is not None and wall_s - reference > commands.timeout_s()
        since = commands.wait_since
        return since is not None and wall_s - since > commands.timeout_s()

    def road_expired(self, wall_s: float) -> bool:
        """Lockstep: whether the road is lost (see :meth:`RoadBuffer.expired`)."""
        return self.roads.expired(wall_s)

    def lockstep_ready(self, wall_s: float) -> bool:
        """Whether step k may run now in lockstep.

        It may when its road sample and the command answering step k - delay are in; or when the
        road is lost (the step runs on the last sample held); or when the command is overdue (the
        watchdog trips and the step runs fail-safe, as every step after it does at once until a
        command comes back).
        """
        if self.started_wall_s is None:
            self.started_wall_s = wall_s
        roads = self.roads
        if not roads.ready(self.k):
            if roads.wait_since is None:
                roads.wait_since = wall_s
            if not roads.expired(wall_s):
                return False
        if self.measures_before_step and self.published < self.k:
            return False  # delay 0: measure first (measurement_due), then wait for its answer
        if self.command_ready() or (self.watchdog_tripped and not self._controller_back):
            return True
        if self.commands.wait_since is None:
            self.commands.wait_since = wall_s
        return self.watchdog_expired(wall_s)

    def measure(self, wall_s: float, forces: np.ndarray | None = None) -> np.ndarray:
        """Delay 0: the plant outputs at t_k before step k runs (a new array, SI units).

        The step's forces are taken as zero (or ``forces``, N in ``actuator_names`` order: the
        offline engine's trial command, see ``ride_sim.core.engine.LoopStepper``); from now on a
        command may answer step k. Nothing is stepped or counted; :meth:`step` then runs the step
        on the same road sample.
        """
        if self.started_wall_s is None:
            self.started_wall_s = wall_s
        k = self.k
        if self.roads.loaded != k:
            self.roads.load(k, self._u)
        u = self._u
        u[self._force_cols] = self.commands.zero if forces is None else forces
        self.published = k
        return self.plant.outputs(u)

    def step(self, wall_s: float) -> np.ndarray:
        """Run step k with what is there; returns the plant outputs at t_k (plant's buffer)."""
        if self.started_wall_s is None:
            self.started_wall_s = wall_s
        k = self.k
        u = self._u
        if self.roads.loaded != k:
            self.roads.load(k, u)
        if self.expect_commands:  # (without commands the force columns stay zero)
            u[self._force_cols] = self._choose_forces(k, wall_s)
        plant = self.plant
        limited_before = plant.limited_samples
        clipped_before = plant.semi_active_clipped
        y = plant.step(u)
        if plant.limited_samples != limited_before and self.log.due("actuator_limited", k):
            self.record("actuator_limited", "commanded force beyond the actuator's force or rate "
                        f"limit: clamped ({plant.limited_samples} samples so far)")
        if plant.semi_active_clipped != clipped_before and self.log.due("semi_active_clipped", k):
            self.record("semi_active_clipped", "commanded force a semi-active damper cannot give "
                        "(it would feed power in, or is beyond its range): clipped "
                        f"({plant.semi_active_clipped} samples so far)")
        self.k = k + 1
        self.published = k  # the outputs returned are step k's measurement
        self.counters.steps += 1
        self.roads.wait_since = self.commands.wait_since = None
        return y

    def _choose_forces(self, k: int, wall_s: float) -> np.ndarray:
        wanted = k - self.delay
        commands = self.commands
        if wanted < 0:
            return commands.zero
        command = commands.take(wanted)
        if command is not None:
            self.counters.commands_used += 1
            self._controller_back = False
            if not self.watchdog_tripped:
                return command
            self.watchdog_tripped = False
            self.record("watchdog_recovered", f"commands back at step {k}: active control resumed")
            return command
        if not self.watchdog_tripped and (not self.realtime or self.watchdog_expired(wall_s)):
            # (lockstep: a step runs without its command only once the wait for it expired)
            self.watchdog_tripped = True
            self.record("watchdog_tripped",
                        f"no command for {commands.timeout_s():g} s: actuator forces set to zero")
        if self.watchdog_tripped:
            self.counters.failsafe_steps += 1
            return commands.zero
        return commands.held

    def record(self, kind: str, detail: str) -> None:
        """Record a fault or event at the current step (published on the diagnostics topic)."""
        self.log.record(self.k, kind, detail)


def duration_steps(duration_s: float, rate_hz: float) -> int:
    """Steps of a run of ``duration_s`` at ``rate_hz``: round(duration * rate).

    Raises:
        ValueError: fewer than one step.
    """
    n = int(round(duration_s * rate_hz))
    if n < 1 or not math.isfinite(duration_s):
        raise ValueError("duration too short for one step")
    return n
