"""The discrete plant: exact zero-order-hold stepping of a model at a fixed rate.

``Plant.step(u)`` takes the input vector (road displacement and velocity per contact, actuator
force commands, in ``model.input_names`` order) held constant over one sample, returns the
outputs at the start of the step (``model.output_names`` order) and advances the state by one
sample. The linear model is stepped with the exact ZOH matrices (matrix exponential), so a
linear run has no integration error beyond the input hold itself.

Actuators: commanded forces are limited to the actuator's force limit and slew-rate limit before
they act (``applied_forces``); the number of limited samples is counted.

Optional nonlinearities (off by default):

* ``tyre_lift_off``: a tyre cannot pull on the road. When the total tyre force (static load
  plus dynamic force) would become negative the tyre link is removed and the wheel flies.
* ``bump_stops``: links with a ``bump_stop`` get a stiff extra spring beyond their clearances.

Each combination of lifted tyres and engaged stops is an affine system of its own, discretised
exactly (cached). A step whose mode changes between its start and its end is re-done in
``substeps`` sub-steps, each in the mode of its start, so a contact or stop event is located to
dt / substeps; the states stay continuous through the event.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .model import Model


def discretise(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation: Ad = e^{A dt}, Bd = int_0^dt e^{A s} ds B."""
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n] = A
    block[:n, n:] = B
    e = scipy.linalg.expm(block * dt)
    return e[:n, :n], e[:n, n:]


@dataclass
class PlantSnapshot:
    """Everything needed to resume a plant exactly (state, step count, actuator memory)."""

    state: np.ndarray
    step: int
    applied_forces: np.ndarray
    mode: tuple


class Plant:
    """A model stepped at ``rate_hz`` (see the module docstring)."""

    def __init__(self, model: Model, rate_hz: float, *, tyre_lift_off: bool = False,
                 bump_stops: bool = False, substeps: int = 32):
        if not rate_hz > 0:
            raise ValueError("rate_hz must be positive")
        self.model = model
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.substeps = int(substeps)
        self.tyre_lift_off = tyre_lift_off
        self.bump_stops = bump_stops
        nx = model.n_state  # [q, dq/dt] and the actuators' force states (dynamics)
        self.n_state = nx
        self.n_input = len(model.input_names)
        self.n_output = len(model.output_names)
        nc = len(model.contacts)
        self._force_slice = slice(2 * nc, self.n_input)
        self.force_limit_n = np.array([a.force_limit_n for a in model.actuators])
        self.rate_limit_n_s = np.array([a.rate_limit_n_s for a in model.actuators])
        # z = [x, u, 1]: one vector, so each step is two matrix-vector products.
        self._z = np.zeros(nx + self.n_input + 1)
        self._z[-1] = 1.0
        self._x = self._z[:nx]
        self._u = self._z[nx:nx + self.n_input]
        self._forces = self._z[nx:nx + self.n_input][self._force_slice]
        self._x_next = np.zeros(nx)
        self._y = np.zeros(self.n_output)
        self._previous_forces = np.zeros(len(model.actuators))
        self._force_lo = np.zeros(len(model.actuators))
        self._force_hi = np.zeros(len(model.actuators))
        self._rate_step_n = self.rate_limit_n_s * self.dt  # largest force change in one sample
        self._outside = np.zeros(len(model.actuators), dtype=bool)
        self._x_start = np.zeros(nx)
        self._elements = model.mode_elements(tyre_lift_off=tyre_lift_off, bump_stops=bump_stops)
        self._discrete_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._guards = self._guard_matrix() if self._elements else None
        self._guard_values = np.zeros(len(self._elements))
        self.linear_mode: tuple = tuple(False for _ in self._elements)
        self.mode: tuple = self.linear_mode
        self._step_matrix, self._output_matrix = self._mode_matrices(self.mode, self.dt)
        self.steps = 0
        self.limited_samples = 0
        self.mode_changes = 0

    # -- matrices ------------------------------------------------------------------------------
    def _mode_key(self, mode: tuple) -> tuple:
        return tuple((element, on) for element, on in zip(self._elements, mode) if on)

    def _mode_matrices(self, mode: tuple, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """[Ad Bd] and [C D] acting on z = [x, u, 1] for one mode and step size."""
        key = (mode, dt)
        if key not in self._discrete_cache:
            mats = self.model.assemble(self._mode_key(mode))
            Ad, Bd = discretise(mats.A, mats.B, dt)
            step = np.ascontiguousarray(np.hstack([Ad, Bd]))
            out = np.ascontiguousarray(np.hstack([mats.C, mats.D]))
            self._discrete_cache[key] = (step, out)
        return self._discrete_cache[key]

    def _guard_matrix(self) -> np.ndarray:
        """Rows g(z) = H z; element i is active (lifted / engaged) while g_i > 0."""
        base = self.model.assemble(())
        CD = np.hstack([base.C, base.D])
        names = self.model.output_names
        rows = []
        for kind, link_index, side in self._elements:
            link = self.model.links[link_index]
            if kind == "lift_off":
                row = -CD[names.index(f"{link.name}.force")].copy()
                row[-1] -= self.model.static_link_forces_n[link_index]  # -(static + dynamic)
            else:
                row = CD[names.index(f"{link.name}.deflection")].copy()
                if side == "compression":
                    row = -row
                    row[-1] -= link.bump_stop.compression_clearance_m
                else:
                    row[-1] -= link.bump_stop.rebound_clearance_m
            rows.append(row)
        return np.array(rows)

    def _mode_of(self, z: np.ndarray) -> tuple:
        np.dot(self._guards, z, out=self._guard_values)
        return tuple(bool(g > 0.0) for g in self._guard_values)

    # -- state ---------------------------------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """The state x = [q, dq/dt, actuator force states] (``model.state_names``), a read-only view."""
        view = self._x.view()
        view.flags.writeable = False
        return view

    @property
    def time_s(self) -> float:
        return self.steps * self.dt

    @property
    def applied_forces(self) -> np.ndarray:
        return self._previous_forces.copy()

    def reset(self, state: np.ndarray | None = None) -> None:
        """Back to static equilibrium (or ``state``), step 0, actuators at zero force."""
        self._x[:] = 0.0 if state is None else state
        self._u[:] = 0.0
        self._previous_forces[:] = 0.0
        self.steps = 0
        self.limited_samples = 0
        self.mode_changes = 0
        self.mode = self._mode_of(self._z) if self._elements else self.linear_mode
        self._step_matrix, self._output_matrix = self._mode_matrices(self.mode, self.dt)

    def snapshot(self) -> PlantSnapshot:
        return PlantSnapshot(self._x.copy(), self.steps, self._previous_forces.copy(), self.mode)

    def restore(self, snap: PlantSnapshot) -> None:
        self._x[:] = snap.state
        self.steps = snap.step
        self._previous_forces[:] = snap.applied_forces
        self.mode = snap.mode
        self._step_matrix, self._output_matrix = self._mode_matrices(self.mode, self.dt)

    # -- stepping ------------------------------------------------------------------------------
    def _limit_forces(self) -> None:
        forces = self._forces
        if not forces.size:
            return
        np.subtract(self._previous_forces, self._rate_step_n, out=self._force_lo)
        np.maximum(self._force_lo, -self.force_limit_n, out=self._force_lo)
        np.add(self._previous_forces, self._rate_step_n, out=self._force_hi)
        np.minimum(self._force_hi, self.force_limit_n, out=self._force_hi)
        np.less(forces, self._force_lo, out=self._outside)
        limited = bool(self._outside.any())
        if not limited:
            np.greater(forces, self._force_hi, out=self._outside)
            limited = bool(self._outside.any())
        if limited:
            np.clip(forces, self._force_lo, self._force_hi, out=forces)
            self.limited_samples += 1
        self._previous_forces[:] = forces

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
        u = z[self.n_state:self.n_state + self.n_input]
        u[:] = inputs
        forces = u[self._force_slice]
        if forces.size:
            lo = np.maximum(self._previous_forces - self._rate_step_n, -self.force_limit_n)
            hi = np.minimum(self._previous_forces + self._rate_step_n, self.force_limit_n)
            np.clip(forces, lo, hi, out=forces)
        mode = self._mode_of(z) if self._elements else self.mode
        return self._mode_matrices(mode, self.dt)[1] @ z

    def step(self, inputs: np.ndarray) -> np.ndarray:
        """Apply ``inputs`` for one sample; return the outputs at the step's start.

        The returned array is the plant's own buffer, overwritten by the next step: copy it
        to keep it.
        """
        self._u[:] = inputs
        self._limit_forces()
        z = self._z
        if self._elements:
            self._step_nonlinear(z)
        else:
            np.dot(self._output_matrix, z, out=self._y)
            np.dot(self._step_matrix, z, out=self._x_next)
            self._x[:] = self._x_next
        self.steps += 1
        return self._y

    def _step_nonlinear(self, z: np.ndarray) -> None:
        mode = self._mode_of(z)
        if mode != self.mode:
            self.mode_changes += 1
        step_matrix, output_matrix = self._mode_matrices(mode, self.dt)
        np.dot(output_matrix, z, out=self._y)
        np.dot(step_matrix, z, out=self._x_next)
        self._x_start[:] = self._x
        self._x[:] = self._x_next
        end_mode = self._mode_of(z)
        if end_mode != mode:
            # An event inside the step: redo it in sub-steps, each in the mode of its start.
            self._x[:] = self._x_start
            sub_dt = self.dt / self.substeps
            for _ in range(self.substeps):
                sub_mode = self._mode_of(z)
                sub_step, _ = self._mode_matrices(sub_mode, sub_dt)
                np.dot(sub_step, z, out=self._x_next)
                self._x[:] = self._x_next
            end_mode = self._mode_of(z)
        if end_mode != mode:
            self.mode_changes += 1
        self.mode = end_mode
