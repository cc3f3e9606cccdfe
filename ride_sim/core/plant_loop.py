"""The plant side of the co-simulation loop, without ROS: what to step, when, and with what.

The plant node is a thin adapter around :class:`PlantLoop`: it feeds it road samples and
actuator commands as they arrive, asks it whether step k can run, and publishes what a step
returns. The offline engine (``ride_sim.core.engine.LoopStepper``) drives the same object with its own
road samples and controller, so the timing rule below exists once, and the lockstep
co-simulation calls exactly what the offline engine calls: ``Plant.step`` with the same inputs in
the same order. Keeping this logic free of rclpy makes it testable sample by sample.

Timing (every mode): the command answering the measurement of step k (stamped t_k) acts in step
k + actuator_delay_steps; before any command can exist the force is zero.

``actuator_delay_steps: 0`` (with commands): the measurement of step k is taken before the step,
with the step's forces not yet known (:meth:`PlantLoop.measure`, the plant outputs at t_k for
zero force), and step k waits for the command answering it (lockstep), or for up to one period
(realtime: the command for the same tick; if it is late the newest one is held). That is exact
where the measured outputs do not depend on the force in the same step (``Plant.feedthrough``
from the forces to the sensors zero); the run configuration refuses 0 otherwise
(``RunConfig.sensor_names``).

lockstep
    step k runs once the road sample k and the command answering step k - delay are there.
    If the plant has waited ``watchdog_timeout_s`` (wall clock) for that command, the step runs
    fail-safe passive (zero force) and a fault is recorded; the run never hangs. If it has
    waited ``road_timeout_s`` for the road sample, the road is lost: the plant holds the last
    sample to the end and a fault is recorded (and another if samples return). A wait counts
    only while the plant waits for that peer: a stall of one is never taken for the loss of
    the other. Before the first command the plant waits ``first_command_timeout_s``.
realtime
    step k runs on the wall-clock tick; the newest command received is held (zero-order hold)
    and the road sample k is used, or the last one held if it is missing. The watchdog trips
    when no valid command has come for ``watchdog_timeout_s``.

Watchdog (both modes): forces go to zero (fail-safe passive) until commands return. Commands
are checked (see :class:`PlantLoop`: names, values, stamp window, run token, one source);
rejected ones are counted by reason. Forces beyond the actuator limits are clamped by the
plant's actuator stage and counted there, as are commands a semi-active damper cannot give
(clipped); both are recorded as faults too (once a second of sim time at most).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from ride_sim.core.model import Model
from ride_sim.core.plant import Plant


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
    road_rejected: int = 0  # road samples from a second road publisher, or a second sample for a step
    rejected_by_reason: dict[str, int] = field(default_factory=dict)  # REJECT_* -> count
    faults: list[Fault] = field(default_factory=list)


# Why a command was rejected (the keys of LoopCounters.rejected_by_reason).
REJECT_MALFORMED = "malformed"  # unknown actuator name, a name twice, wrong length, non-finite force
REJECT_STAMP = "stamp"  # not the stamp of a measurement the plant has published
REJECT_TOKEN = "token"  # header.frame_id is not this run's token (a replayed bag, another run)
REJECT_SOURCE = "source"  # from a second command publisher (see PlantLoop.on_command)
REJECT_NO_CONTROLLER = "no_controller"  # the run has no controller (passive)


class PlantLoop:
    """Bookkeeping of one co-simulation run on the plant side (see the module docstring).

    The actuators are the model's: a command may name any subset of them, in any order, and an
    actuator that a command does not name gets zero force from it. ``expect_commands`` says
    whether the run has a controller at all (False: a passive run, every command is rejected).

    A command is accepted only when all of these hold, else it is rejected, counted by reason
    (:data:`LoopCounters.rejected_by_reason`) and recorded as a ``command_rejected`` fault (one
    record per reason and second of sim time at most, with the running count):

    * it names actuators of the model, each once, with one finite force each;
    * its stamp is the stamp of a measurement the plant has already published (step 0 to
      :attr:`published`, on the step grid): a command from the future or off the grid is no answer;
    * its token (``header.frame_id``) equals ``token``, when the loop has one;
    * it comes from the command source the loop is locked to: the first allowed source whose
      command passed the checks above; :meth:`release_source` unlocks it (its publisher left).

    ``actuator_names``: the actuators a command may name (default: the model's); a force vector
    of the loop (:meth:`put_command`, :attr:`inputs`) has one entry per name, in this order.

    ``first_command_timeout_s`` (lockstep): how long the plant waits for the very first command
    before the watchdog may trip; a controller that is still connecting is not a lost one.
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
        self._latest_answered = -1  # realtime: the newest command's measurement step
        self.rate_hz = plant.rate_hz
        self.n_steps = int(n_steps)
        self.delay = int(actuator_delay_steps)
        self.watchdog_timeout_s = float(watchdog_timeout_s)
        self.first_command_timeout_s = float(first_command_timeout_s if first_command_timeout_s is not None
                                             else watchdog_timeout_s)
        self.road_timeout_s = float(road_timeout_s)
        # the actuators commands are for (default: every one of the model's); the others get no force
        self.actuator_names = [a.name for a in model.actuators] if actuator_names is None else list(actuator_names)
        self._actuator_index = {name: i for i, name in enumerate(self.actuator_names)}
        self._actuator_key = tuple(self.actuator_names)
        self.expect_commands = bool(expect_commands) and bool(self.actuator_names)
        self.token = token
        self.source: object | None = None  # the command source the loop is locked to
        self.road_source: object | None = None  # the road publisher the loop is locked to
        # delay 0 with commands: step k's measurement is taken (measure) before the step runs
        self.measures_before_step = self.delay == 0 and self.expect_commands
        self._last_road_reject_step: int | None = None
        self.actuator_cols = np.array([model.input_index(f"actuator.{a}.force") for a in self.actuator_names], dtype=int)
        # the force columns as a slice where they are contiguous (they are: model order), else the index
        cols = self.actuator_cols
        contiguous = cols.size and np.array_equal(cols, np.arange(cols[0], cols[0] + cols.size))
        self._force_cols = slice(int(cols[0]), int(cols[0]) + cols.size) if contiguous else cols
        self.contact_names = [c.name for c in model.contacts]
        nc = len(self.contact_names)
        self._road: dict[int, np.ndarray] = {}
        self._commands: dict[int, np.ndarray] = {}  # keyed by the step whose measurement they answer
        self._held_road = np.zeros(2 * nc)
        self._held_forces = np.zeros(len(self.actuator_names))
        self._u = np.zeros(plant.n_input)  # the force columns stay zero in a run without commands
        self._n_road = 2 * nc
        self._road_loaded = -1  # the step whose road sample is in self._u
        self._zero_forces = np.zeros(len(self.actuator_names))
        self.max_road_ahead = max_road_ahead
        self.k = 0
        self.published = -1  # the newest step whose measurement is out (a command may answer up to it)
        self.counters = LoopCounters()
        self.watchdog_tripped = False
        self.road_missing = False
        self.last_command_wall_s: float | None = None
        self.last_road_wall_s: float | None = None
        self._last_reject_step: dict[str, int] = {}
        self._last_limit_step: int | None = None
        self._last_clip_step: int | None = None
        self.started_wall_s: float | None = None
        self._road_wait_since: float | None = None  # lockstep: since when step k waits for its road sample
        self._command_wait_since: float | None = None  # lockstep: since when step k waits for its command
        self._controller_back = False  # lockstep: a command came while the watchdog was tripped
        self._command_columns: dict[tuple, np.ndarray] = {}  # names of valid commands -> their force columns

    @property
    def inputs(self) -> np.ndarray:
        """The inputs of the last step taken: road z and dz/dt, then the actuator forces (read-only view)."""
        view = self._u.view()
        view.flags.writeable = False
        return view

    # -- messages ------------------------------------------------------------------------------
    def on_road(self, step: int, names: Sequence[str], z: Sequence[float], vz: Sequence[float],
                wall_s: float | None = None, *, source: object | None = None, source_allowed: bool = True,
                source_name: str | None = None) -> bool:
        """A road sample for step ``step``; False (ignored) when it does not fit the model.

        Like commands, road samples are taken from one publisher (``source``): the first whose
        sample fits; a sample of another publisher, or a second one for a step, is rejected,
        counted (``road_rejected``) and recorded (``road_rejected`` fault, once a second at most).
        """
        z = np.asarray(z, dtype=float)
        vz = np.asarray(vz, dtype=float)
        if z.ndim != 1 or vz.ndim != 1:
            return False
        return self.on_road_block([step], names, z[np.newaxis, :], vz[np.newaxis, :], wall_s, source=source,
                                  source_allowed=source_allowed, source_name=source_name) == 1

    def on_road_block(self, steps: Sequence[int], names: Sequence[str], z: np.ndarray, vz: np.ndarray,
                      wall_s: float | None = None, *, source: object | None = None, source_allowed: bool = True,
                      source_name: str | None = None) -> int:
        """Road samples for ``steps`` (z and dz/dt of shape (samples, contacts)), each taken as
        :meth:`on_road` takes one; how many were taken. The checks that hold for the whole block
        (its names and shape, which samples are finite) run once, not once per sample.

        ``source_allowed``: False for a publisher known not to be the run's road node (another
        node name, ``source_name``): its samples are rejected, counted and recorded, and it never
        becomes the road source, however early it publishes."""
        nc = len(self.contact_names)
        m = len(steps)
        if list(names) != self.contact_names or np.shape(z) != (m, nc) or np.shape(vz) != (m, nc):
            return 0
        if not source_allowed:
            self._reject_road(m, f"road samples from {source_name or 'a node'}, which is not the run's road node")
            return 0
        values = np.concatenate([np.asarray(z, dtype=float), np.asarray(vz, dtype=float)], axis=1)
        finite = np.isfinite(values).all(axis=1).tolist()
        taken = 0
        for i, step in enumerate(steps):
            if not finite[i]:
                continue
            second = self.road_source is not None and source != self.road_source
            if not second and (step < self.k or step > self.k + self.max_road_ahead):
                continue
            if self.road_source is None:
                self.road_source = source
            elif second or step in self._road or step == self._road_loaded:
                why = "from a second road publisher" if source != self.road_source else f"a second sample for step {step}"
                self._reject_road(1, f"road sample {why}")
                continue
            self._road[step] = values[i]
            taken += 1
        if taken and wall_s is not None:
            self.last_road_wall_s = wall_s
        return taken

    def _reject_road(self, n: int, why: str) -> None:
        """Count ``n`` rejected road samples; record why (once a second of sim time at most)."""
        self.counters.road_rejected += n
        if self._last_road_reject_step is None or self.k - self._last_road_reject_step >= self.rate_hz:
            self._last_road_reject_step = self.k
            self.record("road_rejected", f"{why} ({self.counters.road_rejected} rejected so far)")

    def check_command(self, answered_step: int | None, names: Sequence[str], forces: Sequence[float],
                      token: str | None = None, source: object | None = None,
                      source_allowed: bool = True) -> tuple[str, str] | None:
        """Why a command would be rejected, as (REJECT_* reason, detail), or None if acceptable."""
        if not self.expect_commands:
            return REJECT_NO_CONTROLLER, "this run has no controller (passive): commands are not taken"
        if self.token is not None and token != self.token:
            return REJECT_TOKEN, (f"header.frame_id '{str(token)[:40]}' is not this run's token "
                                  "(a replayed bag or a process of another run?)")
        if answered_step is None:
            return REJECT_STAMP, "stamp is not the stamp of any measurement (off the step grid, or negative)"
        if answered_step > self.published:
            return REJECT_STAMP, (f"stamp of step {answered_step}, whose measurement is not published yet "
                                  f"(the newest is step {self.published})")
        key = tuple(names)
        if key not in self._command_columns:  # names not seen in a valid command before: check them
            names = list(names)
            unknown = [n for n in names if n not in self._actuator_index]
            if unknown:
                return REJECT_MALFORMED, f"unknown actuator '{unknown[0]}' (the model has: {', '.join(self.actuator_names)})"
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
            return REJECT_SOURCE, "from a second command publisher (the loop takes commands from the first only)"
        return None

    def on_command(self, answered_step: int | None, names: Sequence[str], forces: Sequence[float], wall_s: float,
                   *, token: str | None = None, source: object | None = None, source_allowed: bool = True) -> bool:
        """A command answering the measurement of ``answered_step`` (None: its stamp is no step's);
        False when rejected (see the class docstring). ``source_allowed``: False for a publisher
        that is known not to be the run's controller (another node name)."""
        self.counters.commands_received += 1
        why = self.check_command(answered_step, names, forces, token, source, source_allowed)
        if why is not None:
            self._reject(*why)
            return False
        if self.source is None:
            self.source = source
        key = tuple(names)
        columns = self._command_columns.get(key)
        if columns is None:  # (checked above: known, distinct actuator names)
            columns = self._command_columns[key] = np.array([self._actuator_index[n] for n in key], dtype=int)
        if key == self._actuator_key:  # every actuator, in order: one copy
            values = np.array(forces, dtype=float)
        else:
            values = np.zeros(len(self.actuator_names))
            values[columns] = np.asarray(forces, dtype=float)
        self.last_command_wall_s = wall_s  # the controller is alive, even if this one is late
        if self.watchdog_tripped and not self.realtime:
            # lockstep: it is back; wait for its proper command again (up to the timeout)
            self._controller_back = True
            self._command_wait_since = None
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

    def put_road(self, step: int, values: np.ndarray) -> None:
        """The offline engine's road sample for ``step`` (z then dz/dt per contact), unchecked."""
        self._road[step] = values

    def put_command(self, answered_step: int, forces: np.ndarray) -> None:
        """The offline engine's command answering measurement ``answered_step`` (one force per
        name of ``actuator_names``, in order; kept, not copied), unchecked: its own controller's."""
        self._commands[answered_step] = forces

    def release_source(self) -> object | None:
        """Unlock the command source (its publisher has left); the next valid command's source
        becomes the new one. Returns the source that was released."""
        previous, self.source = self.source, None
        return previous

    def _reject(self, reason: str, detail: str) -> None:
        c = self.counters
        c.commands_rejected += 1
        c.rejected_by_reason[reason] = c.rejected_by_reason.get(reason, 0) + 1
        # one fault record per reason and second of sim time at most, so a broken or hostile
        # publisher cannot flood the bag; the counts are complete (and in the run summary)
        last = self._last_reject_step.get(reason)
        if last is None or self.k - last >= self.rate_hz:
            self._last_reject_step[reason] = self.k
            self.record("command_rejected", f"{reason}: {detail} ({c.rejected_by_reason[reason]} rejected for this "
                                            f"reason so far)")

    # -- stepping ------------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.k >= self.n_steps

    def road_ready(self) -> bool:
        return self.k in self._road or self._road_loaded == self.k

    def command_needed(self) -> bool:
        return self.expect_commands and self.k - self.delay >= 0

    def has_answer(self, step: int) -> bool:
        """Whether a command answering the measurement of ``step`` (or, in realtime, a newer one) is in."""
        return step in self._commands or (self.realtime and self._latest_answered >= step)

    def command_ready(self) -> bool:
        return not self.command_needed() or (self.k - self.delay) in self._commands

    def awaiting_answer(self) -> bool:
        """Whether step k waits for the answer to a measurement that is out (it may be re-sent)."""
        return self.command_needed() and not self.command_ready() and self.published >= self.k - self.delay

    def measurement_due(self, wall_s: float) -> bool:
        """delay 0 (lockstep): step k's measurement is to be taken and published now (its road
        sample is in, or the road is lost), before the step can wait for its answer."""
        return (self.measures_before_step and self.published < self.k
                and (self.road_ready() or self.road_expired(wall_s)))

    def _command_timeout(self) -> float:
        return self.watchdog_timeout_s if self.last_command_wall_s is not None else self.first_command_timeout_s

    def watchdog_expired(self, wall_s: float) -> bool:
        """Whether the command for step k is overdue.

        realtime: no valid command for longer than the timeout (before the first command:
        ``first_command_timeout_s`` since the start). lockstep: the plant has waited longer than
        the timeout for this step's command; a wait for the road before it does not count, so a
        stall elsewhere is never taken for a lost controller.
        """
        if not self.command_needed():
            return False
        if self.realtime:
            reference = self.last_command_wall_s if self.last_command_wall_s is not None else self.started_wall_s
            return reference is not None and wall_s - reference > self._command_timeout()
        since = self._command_wait_since
        return since is not None and wall_s - since > self._command_timeout()

    def road_expired(self, wall_s: float) -> bool:
        """lockstep: the road is lost (declared earlier, or the plant has waited longer than
        ``road_timeout_s`` for this step's sample; a wait for a command does not count)."""
        if self.road_missing:
            return True
        since = self._road_wait_since
        return since is not None and wall_s - since > self.road_timeout_s

    def lockstep_ready(self, wall_s: float) -> bool:
        """Whether step k may run now in lockstep: its road sample and the command answering
        step k - delay are in; or the road is lost (the step runs on the last sample held); or
        the command is overdue (the watchdog trips and the step runs fail-safe, as every step
        after it does at once until a command comes back)."""
        if self.started_wall_s is None:
            self.started_wall_s = wall_s
        if not self.road_ready():
            if self._road_wait_since is None:
                self._road_wait_since = wall_s
            if not self.road_expired(wall_s):
                return False
        if self.measures_before_step and self.published < self.k:
            return False  # delay 0: measure first (measurement_due), then wait for its answer
        if self.command_ready() or (self.watchdog_tripped and not self._controller_back):
            return True
        if self._command_wait_since is None:
            self._command_wait_since = wall_s
        return self.watchdog_expired(wall_s)

    def _load_road(self, k: int) -> None:
        """Put step k's road sample (or the last one held, when it is missing) into the inputs."""
        road = self._road.pop(k, None)
        if road is not None and not self.road_missing:  # (the usual case first)
            self._held_road = road
        elif road is None:
            self.counters.road_held_steps += 1
            if not self.road_missing:
                self.road_missing = True
                self.record("road_missing", f"no road sample for step {k}: holding the last one")
        else:
            if self.road_missing:
                self.road_missing = False
                self.record("road_recovered", f"road samples back at step {k}")
            self._held_road = road
        self._u[: self._n_road] = self._held_road
        self._road_loaded = k

    def measure(self, wall_s: float, forces: np.ndarray | None = None) -> np.ndarray:
        """delay 0: the plant outputs at t_k before step k runs (a new array), with the step's
        forces zero (or ``forces``, ``actuator_names`` order: the offline engine's trial command, see
        ``ride_sim.core.engine.LoopStepper``); from now on a command may answer step k. Nothing is
        stepped or counted; :meth:`step` then runs the step on the same road sample."""
        if self.started_wall_s is None:
            self.started_wall_s = wall_s
        k = self.k
        if self._road_loaded != k:
            self._load_road(k)
        u = self._u
        u[self._force_cols] = self._zero_forces if forces is None else forces
        self.published = k
        return self.plant.outputs(u)

    def step(self, wall_s: float) -> np.ndarray:
        """Run step k with what is there; returns the plant outputs at t_k (plant's buffer)."""
        if self.started_wall_s is None:
            self.started_wall_s = wall_s
        k = self.k
        u = self._u
        if self._road_loaded != k:
            self._load_road(k)
        if self.expect_commands:  # (without commands the force columns stay zero)
            u[self._force_cols] = self._choose_forces(k, wall_s)
        plant = self.plant
        limited_before = plant.limited_samples
        clipped_before = plant.semi_active_clipped
        y = plant.step(u)
        if plant.limited_samples != limited_before and (
                self._last_limit_step is None or k - self._last_limit_step >= self.rate_hz):
            self._last_limit_step = k
            self.record("actuator_limited", f"commanded force beyond the actuator's force or rate limit: clamped "
                                            f"({plant.limited_samples} samples so far)")
        if plant.semi_active_clipped != clipped_before and (
                self._last_clip_step is None or k - self._last_clip_step >= self.rate_hz):
            self._last_clip_step = k
            self.record("semi_active_clipped", f"commanded force a semi-active damper cannot give (it would feed "
                                               f"power in, or is beyond its range): clipped "
                                               f"({plant.semi_active_clipped} samples so far)")
        self.k = k + 1
        self.published = k  # the outputs returned are step k's measurement
        self.counters.steps += 1
        self._road_wait_since = self._command_wait_since = None
        return y

    def _choose_forces(self, k: int, wall_s: float) -> np.ndarray:
        wanted = k - self.delay
        if wanted < 0:
            return self._zero_forces
        if self.realtime:
            # the newest command that answers a measurement old enough to act now
            ready = [s for s in self._commands if s <= wanted]
            command = self._commands.pop(ready[0]) if ready else None
        else:
            command = self._commands.pop(wanted, None)
        if command is not None:
            self._held_forces = command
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
            self.record("watchdog_tripped", f"no command for {self._command_timeout():g} s: actuator forces set to zero")
        if self.watchdog_tripped:
            self.counters.failsafe_steps += 1
            return self._zero_forces
        return self._held_forces

    def record(self, kind: str, detail: str) -> None:
        """Record a fault or event at the current step (published on the diagnostics topic)."""
        self.counters.faults.append(Fault(self.k, kind, detail))


def duration_steps(duration_s: float, rate_hz: float) -> int:
    n = int(round(duration_s * rate_hz))
    if n < 1 or not math.isfinite(duration_s):
        raise ValueError("duration too short for one step")
    return n
