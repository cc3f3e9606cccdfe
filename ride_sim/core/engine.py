"""Offline engine: the closed (or open) loop of road, plant and controller without ROS.

The loop at sample k (t_k = k / rate):

1. the road gives z_r(t_k) and dz_r/dt(t_k) for every contact;
2. the actuator force f_k is the command computed from the measurement of step
   k - actuator_delay_steps (zero before the first command exists);
3. the plant returns the outputs y_k at t_k (with the inputs of step k) and advances;
4. the controller reads its sensors from y_k and computes the command for step
   k + actuator_delay_steps.

The timing rule (which command acts in which step) is
:class:`ride_sim.core.plant_loop.PlantLoop`'s, driven here as the plant node drives it in the
co-simulation, whose nodes call the same ``Plant.step`` and ``Controller.update`` with the same
values in the same order (``ride_sim.app.cosim``): the two agree by construction.
``actuator_delay_steps: 0`` is taken where it makes no algebraic loop
(:func:`zero_delay_refusal`). The road is sampled for a zero-order hold of 1 / rate
(:class:`ride_sim.core.road.Road`), so a road jump keeps the impulse a damped tyre passes on.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ride_sim import __version__
from ride_sim.core.controller import Controller, PassiveController
from ride_sim.core.errors import ConfigError
from ride_sim.core.model import Model
from ride_sim.core.parameters import whole_number
from ride_sim.core.plant import Plant
from ride_sim.core.road import Road


@dataclass
class SimResult:
    """One run: time, every named input and every named output, sample by sample."""

    t_s: np.ndarray
    input_names: list[str]
    inputs: np.ndarray  # (n_samples, n_inputs), the inputs that acted (forces after limits)
    output_names: list[str]
    outputs: np.ndarray  # (n_samples, n_outputs)
    rate_hz: float
    meta: dict = field(default_factory=dict)

    def input(self, name: str) -> np.ndarray:
        """The input ``name`` over time, (n_samples,), SI units (forces: after the limits)."""
        return self.inputs[:, self.input_names.index(name)]

    def output(self, name: str) -> np.ndarray:
        """The output ``name`` over time, (n_samples,), SI units.

        Raises:
            KeyError: no output of that name.
        """
        try:
            return self.outputs[:, self.output_names.index(name)]
        except ValueError:
            raise KeyError(f"no output '{name}'") from None

    def signals(self) -> dict[str, np.ndarray]:
        """``t`` and every input and output by name, each (n_samples,)."""
        out = {"t": self.t_s}
        out.update({n: self.inputs[:, i] for i, n in enumerate(self.input_names)})
        out.update({n: self.outputs[:, i] for i, n in enumerate(self.output_names)})
        return out

    def first_non_finite(self) -> tuple[float, str] | None:
        """(t, name) of the first sample that is inf or NaN (inputs before outputs), or None."""
        first: tuple[int, str] | None = None
        for names, values in ((self.input_names, self.inputs), (self.output_names, self.outputs)):
            bad = ~np.isfinite(values)
            if not bad.any():
                continue
            row = int(np.argmax(bad.any(axis=1)))
            if first is None or row < first[0]:
                first = (row, names[int(np.argmax(bad[row]))])
        if first is None:
            return None
        return float(self.t_s[first[0]]), first[1]

    def save_npz(self, path: str | Path) -> Path:
        """Write ``t``, one array per input and output name, the name lists and the run metadata."""
        path = Path(path)
        from ride_sim.core.files import atomic_output

        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(path) as tmp:  # whole or not at all
            np.savez_compressed(
                tmp,
                **self.signals(),
                input_names=np.array(self.input_names),
                output_names=np.array(self.output_names),
                meta=np.array(json.dumps(self.meta, default=str)),
            )
        return path


def road_inputs(
    model: Model, road: Road, t_s: np.ndarray, rate_hz: float | None = None
) -> np.ndarray:
    """Road part of the input matrix, (n_samples, 2 n_contacts): z for every contact, then dz/dt.

    Args:
        model: The model whose contacts are sampled.
        road: The road (:class:`ride_sim.core.road.Road`).
        t_s: Sample times, s.
        rate_hz: The loop rate: the road is sampled for a zero-order hold of 1 / rate (an ideal
            step keeps its rise as a one-sample velocity pulse); None: no hold.
    """
    hold_s = None if rate_hz is None else 1.0 / rate_hz
    z, vz = road.sample(t_s, model.contacts, hold_s=hold_s)
    return np.ascontiguousarray(np.vstack([z, vz]).T)


def batch_road_inputs(
    road: Road, t_s: np.ndarray, contacts: Sequence, n_realisations: int, seed: int, rate_hz: float
) -> tuple[np.ndarray, np.ndarray]:
    """The road's z (m) and dz/dt (m/s) for :func:`simulate_batch`, each (n_real, n_contacts, n_t).

    The road's ``sample_batch`` with ``hold_s`` = 1 / rate (as :func:`simulate` samples), so a
    jump of a deterministic road (an ideal step, a sharp pothole edge) keeps its one-sample
    velocity pulse, the tyre damper's impulse, in the batch too.
    """
    return road.sample_batch(t_s, contacts, n_realisations, seed, hold_s=1.0 / rate_hz)


def ideal_step_warning(model: Model, road: Road) -> str | None:
    """A sentence when a damped tyre meets a road jump (ideal step, sharp pothole), else None."""
    jumps = getattr(road, "jumps_m", None)
    if not callable(jumps) or not jumps():
        return None
    damped = [link.name for link in model.tyre_links if link.damping_n_s_m > 0]
    if not damped:
        return None
    return (
        f"the road has an ideal jump and tyre '{damped[0]}' is damped: its impulse "
        f"(damping x jump) is applied as a road-velocity pulse of jump / dt over the one sample "
        f"that holds the jump (exact impulse, timing to one sample); the ROS road node keeps it "
        f"only if it samples with hold_s"
    )


def zero_delay_refusal(model: Model, controller: Controller, rate_hz: float) -> str | None:
    """Why ``actuator_delay_steps: 0`` would make an algebraic loop, or None when it does not.

    The loop is algebraic when the controller's direct feedthrough Dc times the plant's
    feedthrough from the commanded forces to the measured outputs (Sw) is not zero. A controller
    without a state-space form counts as feeding through, so it needs Sw = 0.
    """
    if not controller.actuator_names:
        return None
    _, _, _, D = model.state_space()
    Sw = D[np.ix_(sensor_columns(model, controller), actuator_columns(model, controller))]
    if not np.any(Sw):
        return None
    ss = (
        linear_controller_ss(controller, rate_hz)
        if hasattr(controller, "linear_state_space")
        else None
    )
    if ss is not None:
        Dc = np.atleast_2d(np.asarray(ss[3], dtype=float))
        if not np.any(Dc @ Sw):
            return None
    row, col = np.argwhere(Sw != 0)[0]
    return (
        f"0 would make an algebraic loop: the measured '{controller.sensor_names[row]}' depends "
        f"on the force of actuator '{controller.actuator_names[col]}' in the same step; "
        f"use 1 or more"
    )


def actuator_columns(model: Model, controller: Controller) -> list[int]:
    """Input columns of the forces a controller commands (its actuator names, in order)."""
    return [model.input_index(f"actuator.{name}.force") for name in controller.actuator_names]


def sensor_columns(model: Model, controller: Controller) -> list[int]:
    """Output columns of the signals a controller reads (its sensor names, in order)."""
    return [model.output_index(name) for name in controller.sensor_names]


def time_vector(duration_s: float, rate_hz: float) -> np.ndarray:
    """The sample times t_k = k / rate_hz, s, of a run of ``duration_s`` (round(duration * rate)).

    Raises:
        ConfigError: a duration or rate that is not positive.
    """
    if not duration_s > 0:
        raise ConfigError(f"must be positive, got {duration_s!r}", key="duration")
    if not rate_hz > 0:
        raise ConfigError(f"must be positive, got {rate_hz!r}", key="rate")
    n = int(round(duration_s * rate_hz))
    return np.arange(n) / rate_hz


def simulate(
    model: Model,
    road: Road,
    controller: Controller | None = None,
    *,
    duration_s: float,
    rate_hz: float,
    actuator_delay_steps: int = 1,
    tyre_lift_off: bool = False,
    bump_stops: bool = False,
    meta: dict | None = None,
    sensor_models: Mapping[str, Any] | None = None,
    sensor_seed: int = 0,
) -> SimResult:
    """Run the loop for ``duration_s`` at ``rate_hz`` (see the module docstring).

    Args:
        model: the model.
        road: the road under its contacts.
        controller: the controller (None: passive, no forces).
        duration_s: simulated time, s.
        rate_hz: the loop rate, Hz.
        actuator_delay_steps: the command answering measurement k acts in step k + this (>= 0).
        tyre_lift_off: tyres may leave the road.
        bump_stops: links with a ``bump_stop`` get their stops.
        meta: extra entries of the result's ``meta`` (a callable value is called at the end).
        sensor_models: {controller sensor name: preset or mapping} (:mod:`ride_sim.core.sensors`):
            noise, bias, quantisation, a low-pass and a sample rate between the plant outputs and
            what the controller reads; recorded in ``meta['sensor_models']``. None: the
            controller reads the plant outputs themselves.
        sensor_seed: the seed of the sensor models' noise.

    Returns:
        The run, sample by sample (inputs as they acted, outputs at t_k).

    Raises:
        ConfigError: a bad delay (negative, or 0 where it makes an algebraic loop), duration or
            rate.
    """
    controller = controller or PassiveController()
    check_delay(model, controller, rate_hz, actuator_delay_steps)
    t = time_vector(duration_s, rate_hz)
    plant = Plant(model, rate_hz, tyre_lift_off=tyre_lift_off, bump_stops=bump_stops)
    warning = ideal_step_warning(model, road)
    if warning is not None:
        import sys

        sys.stderr.write(f"ride-sim: warning: {warning}\n")
    U = np.zeros((t.size, plant.n_input))
    U[:, : 2 * len(model.contacts)] = road_inputs(model, road, t, rate_hz)
    Y = np.zeros((t.size, plant.n_output))
    act_cols = actuator_columns(model, controller)
    sens_cols = sensor_columns(model, controller)
    controller.reset()
    stage = None
    if sensor_models:
        from ride_sim.core.sensors import SensorStage

        stage = SensorStage(controller.sensor_names, sensor_models, rate_hz, sensor_seed)
    stepper = LoopStepper(
        plant, act_cols, sens_cols, controller, actuator_delay_steps, sensors=stage
    )
    for k in range(t.size):
        Y[k] = stepper.step(U[k])
        U[k, plant.force_columns] = plant.acted_forces
    info = {
        "model": model.name,
        "model_source": model.source,
        "road": getattr(road, "description", type(road).__name__),
        "controller": getattr(controller, "name", type(controller).__name__),
        "controller_spec": _spec_of(controller),
        "rate_hz": rate_hz,
        "duration_s": duration_s,
        "actuator_delay_steps": actuator_delay_steps,
        "tyre_lift_off": tyre_lift_off,
        "bump_stops": bump_stops,
        "limited_samples": plant.limited_samples,
        "semi_active_clipped": plant.semi_active_clipped,
        "mode_changes": plant.mode_changes,
        "ride_sim_version": __version__,
        "sensor_models": stage.config() if stage is not None else None,
    }
    info.update({k: (v() if callable(v) else v) for k, v in (meta or {}).items()})
    return SimResult(t, list(model.input_names), U, list(model.output_names), Y, rate_hz, info)


def _spec_of(controller: Any) -> Any:
    spec = getattr(controller, "spec", None)
    return spec() if callable(spec) else spec


def check_delay(
    model: Model, controller: Controller, rate_hz: float, actuator_delay_steps: int
) -> None:
    """ConfigError (one line) for a negative delay, or 0 where it makes an algebraic loop."""
    actuator_delay_steps = whole_number(
        actuator_delay_steps, "actuator_delay_steps", minimum=0, integral_floats=True
    )
    if actuator_delay_steps == 0:
        reason = zero_delay_refusal(model, controller, rate_hz)
        if reason is not None:
            raise ConfigError(reason, key="actuator_delay_steps")


class LoopStepper:
    """One sample of the offline engine's closed loop.

    The controller side (sensor models, ``Controller.update``) around the co-simulation plant's
    own :class:`PlantLoop`, which holds the commands in flight and decides which one acts in
    which step (the rule exists once).

    Args:
        plant: the plant.
        actuator_cols: input columns of the forces the controller commands.
        sensor_cols: output columns of the signals it reads.
        controller: the controller.
        actuator_delay_steps: the command answering measurement k acts in step k + this.
        sensors: a :class:`ride_sim.core.sensors.SensorStage` between outputs and controller, or
            None.
    """

    def __init__(
        self,
        plant: Plant,
        actuator_cols: Sequence[int],
        sensor_cols: Sequence[int],
        controller: Controller,
        actuator_delay_steps: int = 1,
        sensors: Any = None,
    ):
        from ride_sim.core.plant_loop import PlantLoop

        model = plant.model
        self.plant = plant
        self.controller = controller
        self.sensors = sensors if sensors is not None and sensors.active else None  # a SensorStage
        self.actuator_cols = np.asarray(actuator_cols, dtype=int)
        self.sensor_cols = np.asarray(sensor_cols, dtype=int)
        self.delay = int(actuator_delay_steps)
        force_names = {
            model.input_index(f"actuator.{a.name}.force"): a.name for a in model.actuators
        }
        self.loop = PlantLoop(
            model,
            plant,
            n_steps=2**62,
            expect_commands=bool(self.actuator_cols.size),
            actuator_delay_steps=self.delay,
            max_road_ahead=0,
            actuator_names=[force_names[int(c)] for c in self.actuator_cols],
        )
        self._n_road = 2 * len(model.contacts)
        self._commands = bool(self.actuator_cols.size)
        #: the command the controller gave in the latest step (N per actuator, actuator_cols order)
        self.last_command = np.zeros(self.actuator_cols.size)
        # delay 0: do the measured outputs depend on the forces (then the command is found on a
        # copy of the controller first; see zero_delay_refusal for when that is exact)
        D = plant.feedthrough
        self._sensors_see_forces = bool(
            self.delay == 0
            and self.actuator_cols.size
            and np.any(D[np.ix_(self.sensor_cols, self.actuator_cols)])
        )

    def _read(self, values: np.ndarray) -> np.ndarray:
        """What the controller reads: the plant outputs through the sensor models, if any."""
        return values if self.sensors is None else self.sensors.apply(values)

    def step(self, inputs: np.ndarray) -> np.ndarray:
        """Run one sample.

        Args:
            inputs: one row of the input matrix; its road part is used, the forces are the loop's.

        Returns:
            The plant outputs at t_k (the plant's buffer, overwritten by the next step).
        """
        loop = self.loop
        k = loop.k
        loop.put_road(k, inputs[: self._n_road])
        if not self._commands:
            return loop.step(0.0)
        if loop.measures_before_step:
            self._command_now(k)
            return loop.step(0.0)
        y = loop.step(0.0)
        self.last_command = np.array(
            self.controller.update(self._read(y[self.sensor_cols])), dtype=float
        )
        loop.put_command(k, self.last_command)
        return y

    def _command_now(self, k: int) -> None:
        """No delay: measure y_k (forces not yet known), command; the loop applies it in step k."""
        loop = self.loop
        sensors = loop.measure(0.0)[self.sensor_cols]
        if self._sensors_see_forces:
            # Dc Sw = 0: the command does not depend on the force's share of the sensors, but the
            # controller's state does; find the command on a copy, then feed the true sensors.
            import copy

            trial = copy.deepcopy(self.sensors) if self.sensors is not None else None
            read = sensors if trial is None else trial.apply(sensors)
            command = np.array(copy.deepcopy(self.controller).update(read), dtype=float)
            sensors = loop.measure(0.0, command)[self.sensor_cols]
        self.last_command = np.array(self.controller.update(self._read(sensors)), dtype=float)
        loop.put_command(k, self.last_command)


@dataclass
class BatchResult:
    """Many road realisations of one linear run: outputs (n_realisations, n_samples, n_selected)."""

    t_s: np.ndarray
    output_names: list[str]
    outputs: np.ndarray
    seeds: list[int]

    def output(self, name: str) -> np.ndarray:
        """The output ``name`` of every realisation, (n_realisations, n_samples)."""
        return self.outputs[..., self.output_names.index(name)]


def linear_controller_ss(controller: Controller, rate_hz: float) -> tuple | None:
    """The controller's discrete (Ac, Bc, Cc, Dc) at the loop rate, or None if it has none."""
    if isinstance(controller, PassiveController) or not controller.actuator_names:
        return None
    getter = getattr(controller, "linear_state_space", None)
    if getter is None:
        raise ConfigError(
            f"controller '{controller.name}' is not linear: it has no state-space form for a "
            f"batch run"
        )
    return getter(1.0 / rate_hz)


def simulate_batch(
    model: Model,
    road: Road,
    n_realisations: int,
    *,
    seed: int = 0,
    duration_s: float,
    rate_hz: float,
    controller: Controller | None = None,
    actuator_delay_steps: int = 1,
    outputs: Sequence[str] | None = None,
    chunk: int = 64,
) -> BatchResult:
    """Run ``n_realisations`` road realisations at once through the linear closed loop.

    Vectorised: the loop is one discrete LTI system (:mod:`ride_sim.core.lti`), so no Python loop
    runs per sample. Realisation i uses the road's realisation i for ``seed`` (see the road's
    ``sample_batch``). Valid while no actuator limit is reached: the forces are checked
    afterwards and a run that would have saturated is refused (use :func:`simulate` instead).
    """
    from ride_sim.core.lti import closed_loop

    controller = controller or PassiveController()
    check_delay(model, controller, rate_hz, actuator_delay_steps)
    semi = [a.name for a in model.actuators if a.semi_active is not None]
    if semi:
        raise ConfigError(
            f"actuator '{semi[0]}' is a semi-active damper (c(t) times the stroke rate): the loop "
            f"is not linear; use simulate()"
        )
    t = time_vector(duration_s, rate_hz)
    z, vz = batch_road_inputs(road, t, model.contacts, n_realisations, seed, rate_hz)
    u = np.concatenate([z, vz], axis=1).transpose(0, 2, 1)  # (n, N, 2 nc)
    ss = linear_controller_ss(controller, rate_hz)
    system = closed_loop(
        model,
        rate_hz,
        controller_ss=ss,
        sensor_cols=sensor_columns(model, controller),
        actuator_cols=actuator_columns(model, controller),
        delay_steps=actuator_delay_steps,
    )
    names = list(outputs) if outputs is not None else list(model.output_names)
    rows = [model.output_index(n) for n in names]
    force_names = [f"actuator.{a}.force" for a in controller.actuator_names]
    check = [model.output_index(n) for n in force_names if n not in names]
    y = system.simulate(u, rows + check, chunk=chunk)
    if controller.actuator_names:
        limits = np.array(
            [
                model.actuators[[a.name for a in model.actuators].index(n)].force_limit_n
                for n in controller.actuator_names
            ]
        )
        force_rows = [(rows + check).index(model.output_index(n)) for n in force_names]
        peak = np.abs(y[..., force_rows]).max(axis=(0, 1))
        if np.any(peak > limits):
            i = int(np.argmax(peak / limits))
            raise ConfigError(
                f"the batch would reach the force limit of actuator "
                f"'{controller.actuator_names[i]}' ({peak[i]:.0f} N > {limits[i]:.0f} N): the loop "
                f"is not linear; use simulate()"
            )
    return BatchResult(t, names, y[..., : len(rows)], list(range(seed, seed + n_realisations)))
