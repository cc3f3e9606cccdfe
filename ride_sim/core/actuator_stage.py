"""What the plant's actuators make of the commanded forces (see :mod:`ride_sim.core.plant`).

Force and slew-rate limits on every actuator; for a semi-active damper, the coefficient it sets
for a commanded force, following the command through its response time.
"""

from __future__ import annotations

import numpy as np

from ride_sim.core.model import Model


class ActuatorStage:
    """The actuators' limits and the semi-active dampers' coefficients, with their memory.

    Args:
        model: The model (its ``actuators``, in force order).
        dt: The sample time, s.
        output_matrix: [C D] of the linear mode on z = [x, u, 1] (the dampers' stroke-rate rows
            are taken from it).
    """

    def __init__(self, model: Model, dt: float, output_matrix: np.ndarray):
        self.force_limit_n = np.array([a.force_limit_n for a in model.actuators])
        self.rate_limit_n_s = np.array([a.rate_limit_n_s for a in model.actuators])
        # as Python floats, for limited: the largest force change in one sample, and |F|'s limit
        self._rate_steps_n = (self.rate_limit_n_s * dt).tolist()
        self._force_limits_n = self.force_limit_n.tolist()
        self.previous = np.zeros(len(model.actuators))  # the limited commands of the last step, N
        self.acted = np.zeros(
            len(model.actuators)
        )  # the force each actuator gave at the last step's start, N
        self.limited_samples = 0
        self.semi_active_clipped = 0
        # semi-active dampers: (actuator index, SemiActive); their stroke-rate rows act on z
        self.semi = [
            (j, a.semi_active) for j, a in enumerate(model.actuators) if a.semi_active is not None
        ]
        self.damping: tuple = ()  # ((actuator index, c now), ...) of the dampers, N s/m
        if self.semi:
            rows = [
                model.output_index(f"actuator.{model.actuators[j].name}.stroke_rate")
                for j, _ in self.semi
            ]
            self._stroke_rows = output_matrix[rows].copy()
            self.c_now = np.array([sa.c_min_n_s_m for _, sa in self.semi])
            self.c_cmd = self.c_now.copy()
            self._c_decay = np.array(
                [
                    np.exp(-dt / sa.response_time_s) if sa.response_time_s > 0 else 0.0
                    for _, sa in self.semi
                ]
            )
            self.damping = tuple((j, float(c)) for (j, _), c in zip(self.semi, self.c_now))

    def reset(self) -> None:
        """Zero force, no samples counted, every damper at c_min."""
        self.previous[:] = 0.0
        self.limited_samples = 0
        self.semi_active_clipped = 0
        self.acted[:] = 0.0
        if self.semi:
            self.c_now[:] = [sa.c_min_n_s_m for _, sa in self.semi]
            self.c_cmd[:] = self.c_now
            self.damping = tuple((j, float(c)) for (j, _), c in zip(self.semi, self.c_now))

    def set_dampers(self, c_now: np.ndarray, c_cmd: np.ndarray) -> None:
        """Restore the dampers' coefficients (now, commanded), N s/m."""
        self.c_now[:], self.c_cmd[:] = c_now, c_cmd
        self.damping = tuple((j, float(c)) for (j, _), c in zip(self.semi, self.c_now))

    def limited(self, values: list[float]) -> tuple[list[float], bool]:
        """Clamp commanded forces to each actuator's rate and force limits; report whether any was.

        The limits are taken from the forces of the previous sample. On Python floats, one actuator
        after the other: a model has a few actuators, and numpy's per-call overhead on arrays that
        small would dominate a co-simulation step's own work.

        Args:
            values: the commanded forces in N, in actuator order.

        Returns:
            (the limited forces, whether any was limited).
        """
        out, limited = [], False
        for f, previous, step, limit in zip(
            values, self.previous.tolist(), self._rate_steps_n, self._force_limits_n
        ):
            lo = max(previous - step, -limit)
            hi = min(previous + step, limit)
            if f < lo or f > hi:
                f = min(max(f, lo), hi)
                limited = True
            out.append(f)
        return out, limited

    def limit(self, forces: np.ndarray) -> None:
        """Clamp the commanded ``forces`` (N) in place (:meth:`limited`); count a limited sample."""
        if not forces.size:
            return
        values, limited = self.limited(forces.tolist())
        if limited:
            forces[:] = values
            self.limited_samples += 1
        self.previous[:] = values
        self.acted[:] = values

    def realise_dampers(self, z: np.ndarray, forces: np.ndarray) -> None:
        """Set each semi-active damper's c for this step from its command.

        Args:
            z: the state at the step's start, z = [x, u, 1].
            forces: the limited commands in N, actuator order (read only; the force a damper
                gives, -c v, goes to ``acted``).
        """
        v = self._stroke_rows @ z
        clipped = False
        for i, (j, sa) in enumerate(self.semi):
            command = forces[j]
            if v[i] != 0.0:
                wanted = -command / v[i]
                c = min(max(wanted, sa.c_min_n_s_m), sa.c_max_n_s_m)
                if c != wanted:
                    # what it gives differs from the command by more than round-off
                    clipped = clipped or abs(command + c * v[i]) > 1e-9 * max(1.0, abs(command))
                self.c_cmd[i] = c
            elif command != 0.0:
                clipped = True  # no stroke rate: no force, whatever c
            a = self._c_decay[i]
            self.c_now[i] = self.c_cmd[i] + (self.c_now[i] - self.c_cmd[i]) * a
            self.acted[j] = -self.c_now[i] * v[i]
        if clipped:
            self.semi_active_clipped += 1
        self.damping = tuple((j, float(c)) for (j, _), c in zip(self.semi, self.c_now))
