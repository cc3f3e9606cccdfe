"""The plant side of the co-simulation loop, without ROS: what to step, when, and with what.

The plant node is a thin adapter around :class:`PlantLoop`: it feeds it road samples and
actuator commands as they arrive, asks it whether step k can run, and publishes what a step
returns. Keeping this logic free of rclpy makes it testable sample by sample (and with random
messages), and makes the lockstep co-simulation call exactly what the offline engine calls:
``Plant.step`` with the same inputs in the same order.

Timing (both modes): the command answering the measurement of step k (stamped t_k) acts in step
k + actuator_delay_steps; before any command can exist the force is zero.

lockstep
    step k runs once the road sample k and the command answering step k - delay are there.
    If that command does not come within ``watchdog_timeout_s`` (wall clock), the step runs
    fail-safe passive (zero force) and a fault is recorded; the run never hangs.
    Without road samples for ``road_timeout_s`` the plant holds the last one and goes on;
    a fault is recorded (and another when samples return).
realtime
    step k runs on the wall-clock tick; the newest command received is held (zero-order hold)
    and the road sample k is used, or the last one held if it is missing.

Watchdog (both modes): when no valid command has arrived for ``watchdog_timeout_s``, forces go to
zero (fail-safe passive) until commands return. Invalid commands (wrong names or length,
non-finite values) are rejected and counted; forces beyond the actuator limits are clamped by
the plant's actuator stage and counted there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .model import Model
from .plant import Plant

NS_PER_S = 1_000_000_000


def stamp_ns(step: int, rate_hz: float) -> int:
    """Sim-time stamp of step k in integer nanoseconds (exact for rates dividing 1e9)."""
    return int(round(step * NS_PER_S / rate_hz))


def step_of(ns: int, rate_hz: float) -> int:
    return int(round(ns * rate_hz / NS_PER_S))


@dataclass
class Fault:
    """One recorded event: a watchdog trip or recovery, a rejected command, a road gap."""

    step: int
    kind: str  # watchdog_tripped, watchdog_recovered, command_rejected, road_missing, road_recovered
    detail: str


@dataclass
class LoopCounters:
    steps: int = 0
    commands_received: int = 0
    commands_used: int = 0
    commands_rejected: int = 0
    commands_late: int = 0  # arrived after the step they were for had run
    failsafe_steps: int = 0  # steps run with zero force because the watchdog had tripped
    road_held_steps: int = 0
    faults: list[Fault] = field(default_factory=list)


class PlantLoop:
    """Bookkeeping of one co-simulation run on the plant side (see the module docstring)."""

    def __init__(self, model: Model, plant: Plant, *, actuator_names: Sequence[str], n_steps: int,
                 actuator_delay_steps: int = 1, watchdog_timeout_s: float = 0.05,
                 road_timeout_s: float = 1.0, max_road_ahead: int = 100_000, realtime: bool = False):
        if actuator_delay_steps < 1:
            raise ValueError("actuator_delay_steps must be >= 1")
        self.model = model
        self.plant = plant
        self.realtime = realtime
        self._latest_answered = -1  # realtime: the newest command's measurement step
        self.rate_hz = plant.rate_hz
        self.n_steps = int(n_steps)
        self.delay = int(actuator_delay_steps)
        self.watchdog_timeout_s = float(watchdog_timeout_s)
        self.road_timeout_s = float(road_timeout_s)
        self.actuator_names = list(actuator_names)
        self.actuator_cols = np.array([model.input_index(f"actuator.{a}.force") for a in self.actuator_names], dtype=int)
        self.contact_names = [c.name for c in model.contacts]
        nc = len(self.contact_names)
        self._road: dict[int, np.ndarray] = {}
        self._commands: dict[int, np.ndarray] = {}  # keyed by the step whose measurement they answer
        self._held_road = np.zeros(2 * nc)
        self._held_forces = np.zeros(len(self.actuator_names))
        self._u = np.zeros(plant.n_input)
        self.max_road_ahead = max_road_ahead
        self.k = 0
        self.counters = LoopCounters()
        self.watchdog_tripped = False
        self.road_missing = False
        self.last_command_wall_s: float | None = None
        self.last_road_wall_s: float | None = None
        self._last_reject_step: int | None = None
        self._last_limit_step: int | None = None
        self.started_wall_s: float | None = None

    # -- messages ------------------------------------------------------------------------------
    def on_road(self, step: int, names: Sequence[str], z: Sequence[float], vz: Sequence[float],
                wall_s: float | None = None) -> bool:
        """A road sample for step ``step``; False (ignored) when it does not fit the model."""
        nc = len(self.contact_names)
        if list(names) != self.contact_names or len(z) != nc or len(vz) != nc:
            return False
        values = np.concatenate([np.asarray(z, dtype=float), np.asarray(vz, dtype=float)])
        if not np.all(np.isfinite(values)) or step < self.k or step > self.k + self.max_road_ahead:
            return False
        self._road[step] = values
        if wall_s is not None:
            self.last_road_wall_s = wall_s
        return True

    def on_command(self, answered_step: int, names: Sequence[str], forces: Sequence[float], wall_s: float) -> bool:
        """A command answering the measurement of ``answered_step``; False when rejected."""
        self.counters.commands_received += 1
        reason = None
        if list(names) != self.actuator_names:
            reason = f"actuator names {list(names)} != {self.actuator_names}"
        elif len(forces) != len(self.actuator_names):
            reason = f"{len(forces)} forces for {len(self.actuator_names)} actuators"
        else:
            values = np.asarray(forces, dtype=float)
            if not np.all(np.isfinite(values)):
                reason = "non-finite force"
        if reason is not None:
            self.counters.commands_rejected += 1
            # one fault record per second of sim time at most, so a broken controller cannot flood
            if self._last_reject_step is None or self.k - self._last_reject_step >= self.rate_hz:
                self._last_reject_step = self.k
                self._fault("command_rejected", f"{reason} ({self.counters.commands_rejected} rejected so far)")
            return False
        self.last_command_wall_s = wall_s  # the controller is alive, even if this one is late
        late = answered_step + self.delay < self.k
        if late:
            self.counters.commands_late += 1
        if self.realtime:
            # zero-order hold on the newest command, late or not
            if answered_step > self._latest_answered:
                self._latest_answered = answered_step
                self._commands = {answered_step: values}
            return True
        if late:
            return False
        self._commands[answered_step] = values
        return True

    # -- stepping ------------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.k >= self.n_steps

    def road_ready(self) -> bool:
        return self.k in self._road

    def command_needed(self) -> bool:
        return bool(self.actuator_names) and self.k - self.delay >= 0

    def command_ready(self) -> bool:
        return not self.command_needed() or (self.k - self.delay) in self._commands

    def watchdog_expired(self, wall_s: float) -> bool:
        """No valid command for longer than the timeout (counted from the start when none came)."""
        if not self.command_needed():
            return False
        reference = self.last_command_wall_s if self.last_command_wall_s is not None else self.started_wall_s
        return reference is not None and wall_s - reference > self.watchdog_timeout_s

    def road_expired(self, wall_s: float) -> bool:
        """No road sample for longer than ``road_timeout_s`` (the road node is lost)."""
        reference = self.last_road_wall_s if self.last_road_wall_s is not None else self.started_wall_s
        return reference is not None and wall_s - reference > self.road_timeout_s

    def lockstep_ready(self, wall_s: float) -> bool:
        """Whether step k may run now in lockstep (it also may once the watchdog has expired,
        and without its road sample once the road has been silent for ``road_timeout_s``)."""
        if self.started_wall_s is None:
            self.started_wall_s = wall_s
        if not self.road_ready() and not self.road_expired(wall_s):
            return False
        # Once the watchdog has expired every step runs fail-safe at once; any command coming
        # back (even a late one) resets it, and the plant waits for the proper command again.
        return self.command_ready() or self.watchdog_expired(wall_s)

    def step(self, wall_s: float) -> np.ndarray:
        """Run step k with what is there; returns the plant outputs at t_k (plant's buffer)."""
        if self.started_wall_s is None:
            self.started_wall_s = wall_s
        k = self.k
        road = self._road.pop(k, None)
        if road is None:
            self.counters.road_held_steps += 1
            if not self.road_missing:
                self.road_missing = True
                self._fault("road_missing", f"no road sample for step {k}: holding the last one")
        else:
            if self.road_missing:
                self.road_missing = False
                self._fault("road_recovered", f"road samples back at step {k}")
            self._held_road = road
        u = self._u
        u[:] = 0.0
        u[: self._held_road.size] = self._held_road
        if self.actuator_names:
            forces = self._choose_forces(k, wall_s)
            u[self.actuator_cols] = forces
        limited_before = self.plant.limited_samples
        y = self.plant.step(u)
        if self.plant.limited_samples != limited_before and (
                self._last_limit_step is None or k - self._last_limit_step >= self.rate_hz):
            self._last_limit_step = k
            self._fault("actuator_limited", f"commanded force beyond the actuator's force or rate limit: clamped "
                                            f"({self.plant.limited_samples} samples so far)")
        self.k += 1
        self.counters.steps += 1
        return y

    def _choose_forces(self, k: int, wall_s: float) -> np.ndarray:
        wanted = k - self.delay
        if wanted < 0:
            return np.zeros(len(self.actuator_names))
        if self.realtime:
            # the newest command that answers a measurement old enough to act now
            ready = [s for s in self._commands if s <= wanted]
            command = self._commands.pop(ready[0]) if ready else None
        else:
            command = self._commands.pop(wanted, None)
        if command is not None:
            self._held_forces = command
            self.counters.commands_used += 1
            if self.watchdog_tripped:
                self.watchdog_tripped = False
                self._fault("watchdog_recovered", f"commands back at step {k}: active control resumed")
        elif self.watchdog_expired(wall_s) and not self.watchdog_tripped:
            self.watchdog_tripped = True
            self._fault("watchdog_tripped", f"no command for {self.watchdog_timeout_s:g} s: actuator forces set to zero")
        if self.watchdog_tripped:
            self.counters.failsafe_steps += 1
            return np.zeros(len(self.actuator_names))
        return self._held_forces

    def _fault(self, kind: str, detail: str) -> None:
        self.counters.faults.append(Fault(self.k, kind, detail))


def duration_steps(duration_s: float, rate_hz: float) -> int:
    n = int(round(duration_s * rate_hz))
    if n < 1 or not math.isfinite(duration_s):
        raise ValueError("duration too short for one step")
    return n
