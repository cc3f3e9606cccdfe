"""The discrete plant: exact zero-order-hold stepping of a model at a fixed rate.

``Plant.step(u)`` takes the input vector (road displacement m and velocity m/s per contact, then
actuator force commands N, in ``model.input_names`` order) held constant over one sample,
returns the outputs at the start of the step (``model.output_names`` order, SI units) and
advances the state by one sample. The linear model is stepped with the exact ZOH matrices, so a
linear run has no integration error beyond the input hold itself.

Commanded forces are limited to each actuator's force and slew-rate limits before they act
(``applied_forces``; limited samples are counted). A semi-active damper gives only F = -c v,
c_min <= c <= c_max, following the command through its response time; commands it cannot give
are clipped and counted (``semi_active_clipped``). Optional nonlinearities (off by default):
``tyre_lift_off`` and ``bump_stops``; a step whose mode changes is re-done in ``substeps``
sub-steps. The equations: docs/MODELS.md, "How the plant steps".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ride_sim.core.actuator_stage import ActuatorStage
from ride_sim.core.model import Model
from ride_sim.core.plant_modes import DampedDiscretisation, ModeMatrices, discretise

__all__ = [
    "ActuatorStage",
    "DampedDiscretisation",
    "ModeMatrices",
    "Plant",
    "PlantSnapshot",
    "discretise",
]


@dataclass
class PlantSnapshot:
    """Everything needed to resume a plant exactly (state, step count, actuator memory)."""

    state: np.ndarray
    step: int
    applied_forces: np.ndarray
    mode: tuple
    damper_c: tuple = ()  # semi-active dampers: (c now, c commanded) per damper


class Plant:
    """A model stepped at ``rate_hz`` (see the module docstring).

    Args:
        model: the assembled model.
        rate_hz: the loop rate in Hz (positive).
        tyre_lift_off: a tyre cannot pull on the road (its link is removed while it would).
        bump_stops: links with a ``bump_stop`` get a stiff extra spring beyond their clearances.
        substeps: sub-steps of a step whose mode changes, which locate the event to dt / substeps.

    Its discrete matrices are :attr:`modes` (:class:`ModeMatrices`), its actuators' limits and
    dampers :attr:`actuators` (:class:`ActuatorStage`).

    Raises:
        ValueError: ``rate_hz`` is not positive.
    """

    def __init__(
        self,
        model: Model,
        rate_hz: float,
        *,
        tyre_lift_off: bool = False,
        bump_stops: bool = False,
        substeps: int = 32,
    ):
        if not rate_hz > 0:
            raise ValueError("rate_hz must be positive")
        self.model = model
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.substeps = int(substeps)
        nx = model.n_state  # [q, dq/dt] and the actuators' force states (dynamics)
        n_input = len(model.input_names)
        nc = len(model.contacts)
        self._force_slice = slice(2 * nc, n_input)
        # z = [x, u, 1]: one vector, so each step is two matrix-vector products.
        self._z = np.zeros(nx + n_input + 1)
        self._z[-1] = 1.0
        self._x = self._z[:nx]
        self._u = self._z[nx : nx + n_input]
        self._forces = self._z[nx : nx + n_input][self._force_slice]
        self._x_next = np.zeros(nx)
        self._y = np.zeros(len(model.output_names))
        self._x_start = np.zeros(nx)
        semi = [
            (j, a.semi_active) for j, a in enumerate(model.actuators) if a.semi_active is not None
        ]
        self.modes = ModeMatrices(
            model, tyre_lift_off=tyre_lift_off, bump_stops=bump_stops, semi=semi
        )
        self.mode: tuple = self.modes.linear_mode
        self._step_matrix, self._output_matrix = self.modes.matrices(self.mode, self.dt)
        self.steps = 0
        self.mode_changes = 0
        self.actuators = ActuatorStage(model, self.dt, self._output_matrix)

    # -- sizes and settings --------------------------------------------------------------------
    @property
    def n_state(self) -> int:
        """Length of the state vector (``model.state_names``)."""
        return self.model.n_state

    @property
    def n_input(self) -> int:
        """Length of the input vector (``model.input_names``)."""
        return self._u.size

    @property
    def n_output(self) -> int:
        """Length of the output vector (``model.output_names``)."""
        return self._y.size

    @property
    def tyre_lift_off(self) -> bool:
        """Whether a tyre may leave the road."""
        return self.modes.tyre_lift_off

    @property
    def bump_stops(self) -> bool:
        """Whether links with a ``bump_stop`` get their stops."""
        return self.modes.bump_stops

    @property
    def linear_mode(self) -> tuple:
        """The mode with every nonlinear element off (no tyre lifted, no stop engaged)."""
        return self.modes.linear_mode

    @property
    def force_limit_n(self) -> np.ndarray:
        """Each actuator's force limit, N: |F| <= this, in actuator order."""
        return self.actuators.force_limit_n

    @property
    def rate_limit_n_s(self) -> np.ndarray:
        """Each actuator's slew-rate limit, N/s (inf: none), in actuator order."""
        return self.actuators.rate_limit_n_s

    @property
    def limited_samples(self) -> int:
        """Samples in which a commanded force was clamped to a limit."""
        return self.actuators.limited_samples

    @property
    def semi_active_clipped(self) -> int:
        """Samples in which a semi-active damper could not give its command."""
        return self.actuators.semi_active_clipped

    # -- state ---------------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """The state x = [q, dq/dt, actuator force states] (``model.state_names``), read-only."""
        view = self._x.view()
        view.flags.writeable = False
        return view

    @property
    def time_s(self) -> float:
        """Sim time in s: steps taken times dt."""
        return self.steps * self.dt

    @property
    def force_columns(self) -> slice:
        """The columns of the input vector that hold the actuator forces (after the road inputs)."""
        return self._force_slice

    @property
    def applied_forces(self) -> np.ndarray:
        """The commands after the force and slew-rate limits (what the actuators were told)."""
        return self.actuators.previous.copy()

    @property
    def acted_forces(self) -> np.ndarray:
        """The force (N) each actuator gave at the last step's start.

        The limited command, or for a semi-active damper -c_k v_k; a view, overwritten by the next
        step.
        """
        return self.actuators.acted

    @property
    def damper_coefficients_n_s_m(self) -> np.ndarray:
        """The coefficient c (N s/m) of every semi-active damper during the last step.

        In the model's order of those actuators; empty without semi-active dampers.
        """
        return self.actuators.c_now.copy() if self.actuators.semi else np.zeros(0)

    def reset(self, state: np.ndarray | None = None) -> None:
        """Back to static equilibrium (or ``state``), step 0, actuators at zero force."""
        self._x[:] = 0.0 if state is None else state
        self._u[:] = 0.0
        self.steps = 0
        self.mode_changes = 0
        self.actuators.reset()
        self.mode = self.modes.mode_of(self._z) if self.modes.elements else self.modes.linear_mode
        self._step_matrix, self._output_matrix = self.modes.matrices(self.mode, self.dt)

    def snapshot(self) -> PlantSnapshot:
        """Everything needed to resume this plant exactly (:meth:`restore`), as copies."""
        stage = self.actuators
        dampers = (stage.c_now.copy(), stage.c_cmd.copy()) if stage.semi else ()
        return PlantSnapshot(self._x.copy(), self.steps, stage.previous.copy(), self.mode, dampers)

    def restore(self, snap: PlantSnapshot) -> None:
        """Resume exactly from ``snap``, a :meth:`snapshot` of this plant."""
        self._x[:] = snap.state
        self.steps = snap.step
        self.actuators.previous[:] = snap.applied_forces
        self.mode = snap.mode
        if self.actuators.semi and snap.damper_c:
            self.actuators.set_dampers(*snap.damper_c)
        self._step_matrix, self._output_matrix = self.modes.matrices(self.mode, self.dt)

    # -- stepping ------------------------------------------------------------------------------
    @property
    def feedthrough(self) -> np.ndarray:
        """D of the linear model: outputs per unit input in the same sample (inputs order)."""
        return self.model.state_space()[3]

    def outputs(self, inputs: np.ndarray) -> np.ndarray:
        """The outputs at the step's start for ``inputs``, without stepping (a new array).

        The forces are limited as :meth:`step` would limit them, but nothing is counted or
        remembered: the loop without delay reads its sensors here before it commands.
        """
        z = self._z.copy()
        nx = self._x.size
        u = z[nx : nx + self._u.size]
        u[:] = inputs
        forces = u[self._force_slice]
        if forces.size:
            forces[:] = self.actuators.limited(forces.tolist())[0]
        modes = self.modes
        mode = modes.mode_of(z) if modes.elements else self.mode
        return modes.matrices(mode, self.dt, self.actuators.damping)[1] @ z

    def step(self, inputs: np.ndarray) -> np.ndarray:
        """Apply ``inputs`` for one sample; return the outputs at the step's start.

        The returned array is the plant's own buffer, overwritten by the next step: copy it
        to keep it.
        """
        self._u[:] = inputs
        stage = self.actuators
        stage.limit(self._forces)
        z = self._z
        elements = self.modes.elements
        if stage.semi:
            stage.realise_dampers(z, self._forces)
            if not elements:
                self._step_matrix, self._output_matrix = self.modes.matrices(
                    self.mode, self.dt, stage.damping
                )
        if elements:
            self._step_nonlinear(z)
        else:
            np.dot(self._output_matrix, z, out=self._y)
            np.dot(self._step_matrix, z, out=self._x_next)
            self._x[:] = self._x_next
        self.steps += 1
        return self._y

    def _step_nonlinear(self, z: np.ndarray) -> None:
        modes, damping = self.modes, self.actuators.damping
        mode = modes.mode_of(z)
        if mode != self.mode:
            self.mode_changes += 1
        step_matrix, output_matrix = modes.matrices(mode, self.dt, damping)
        np.dot(output_matrix, z, out=self._y)
        np.dot(step_matrix, z, out=self._x_next)
        self._x_start[:] = self._x
        self._x[:] = self._x_next
        end_mode = modes.mode_of(z)
        if end_mode != mode:
            # An event inside the step: redo it in sub-steps, each in the mode of its start.
            self._x[:] = self._x_start
            sub_dt = self.dt / self.substeps
            for _ in range(self.substeps):
                sub_mode = modes.mode_of(z)
                sub_step, _ = modes.matrices(sub_mode, sub_dt, damping)
                np.dot(sub_step, z, out=self._x_next)
                self._x[:] = self._x_next
            end_mode = modes.mode_of(z)
        if end_mode != mode:
            self.mode_changes += 1
        self.mode = end_mode
