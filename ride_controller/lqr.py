"""LQR full-state feedback on the suspension (or seat) actuators, designed at the loop rate.

Cost (discrete, at the loop rate): J = sum_k [ z_k' Q z_k + c_k' R c_k ], z the weighted plant
outputs (body acceleration, suspension travel, tyre deflection, any output by name),
Q = diag(weights), c the force commands (N) and R = diag(force weight). The design solves the
discrete ARE on the exact ZOH plant (``scipy.linalg.solve_discrete_are``), keeping the cross
term that an acceleration in the cost brings. With ``design_delay_steps`` d >= 1 (default: the
loop's actuator delay) the state is augmented with the d commands in flight, which the
controller knows and feeds back: c_k = -Kx x_k - Kp [p1 .. pd], the exact optimum for the
delayed loop; ``design_delay_steps: 0`` is the textbook design, kept for comparison. The
controller's sensors are the full state as plant outputs (``model.state_names``). The design in
full: ride_controller/README.md, "The LQR design".
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import scipy.linalg

from ride_sim.core.errors import ConfigError
from ride_sim.core.model import Model

from ride_controller.closed_loop import DiscretePlant, discrete_plant
from ride_controller.common import ActuatorLimits


# Semantic weight groups: name -> function(model) -> output names
def _vehicle_acc(model: Model, coord: str) -> list[str]:
    return [
        f"{b.name}.{coord}.acc"
        for b in model.bodies
        if b.group == "vehicle" and coord in b.coordinates
    ]


WEIGHT_GROUPS = {
    "body_acceleration": lambda m: _vehicle_acc(m, "z"),
    "body_pitch_acceleration": lambda m: _vehicle_acc(m, "pitch"),
    "body_roll_acceleration": lambda m: _vehicle_acc(m, "roll"),
    "seat_acceleration": lambda m: [f"{b.name}.z.acc" for b in m.bodies if b.group == "seat"],
    "suspension_travel": lambda m: [
        f"{l.name}.deflection" for l in m.links if l.kind == "suspension"
    ],
    "tyre_deflection": lambda m: [f"{l.name}.deflection" for l in m.links if l.kind == "tyre"],
}


def expand_weights(model: Model, weights: Mapping[str, float]) -> dict[str, float]:
    """Group names and output names -> {output name: weight} (weights add).

    A group is "every such output of the model" and may be empty (a pitch group on a quarter
    car), so one file serves every model; an output name must exist.
    """
    out: dict[str, float] = {}
    for key, w in weights.items():
        if key in WEIGHT_GROUPS:
            names = WEIGHT_GROUPS[key](model)
        elif key in model.output_names:
            names = [key]
        else:
            raise ConfigError(
                f"'{key}' is neither a weight group ({', '.join(WEIGHT_GROUPS)}) nor an output of "
                f"model '{model.name}'"
            )
        for n in names:
            out[n] = out.get(n, 0.0) + float(w)
    out = {k: v for k, v in out.items() if v != 0.0}
    if not out:
        raise ConfigError(f"no weight applies to model '{model.name}'")
    return out


@dataclass
class LQRDesign:
    """The gain and the matrices it came from (with the commands in flight when d >= 1)."""

    K: np.ndarray  # (n_act, n_x + d n_act): c = -K [x, p1 .. pd]
    P: np.ndarray
    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    N: np.ndarray
    delay_steps: int
    n_state: int

    @property
    def closed_loop_eigenvalues(self) -> np.ndarray:
        """The eigenvalues of A - B K of the design's (augmented) system."""
        return np.linalg.eigvals(self.A - self.B @ self.K)


def design_lqr(
    plant: DiscretePlant,
    actuator_names: Sequence[str],
    output_weights: Mapping[str, float],
    force_weight: Sequence[float] | float,
    delay_steps: int = 1,
) -> LQRDesign:
    """Solve the discrete LQR of the module docstring. ``output_weights``: {output name: weight}."""
    model = plant.model
    nx = plant.Ad.shape[0]
    f_cols = [model.input_index(f"actuator.{a}.force") for a in actuator_names]
    na = len(f_cols)
    if na == 0:
        raise ConfigError("LQR needs at least one actuator")
    rows = [model.output_index(n) for n in output_weights]
    Qz = np.diag([float(w) for w in output_weights.values()])
    Cz = plant.C[rows]
    Dz = plant.D[rows][:, f_cols]
    R = np.diag(np.broadcast_to(np.asarray(force_weight, dtype=float), (na,)).copy())
    if np.any(np.diag(R) <= 0):
        raise ConfigError("force_weight must be positive (the Riccati equation needs R > 0)")
    Bf = plant.Bd[:, f_cols]
    if delay_steps == 0:
        A, B = plant.Ad, Bf
        Q = Cz.T @ Qz @ Cz
        N = Cz.T @ Qz @ Dz
        Rt = R + Dz.T @ Qz @ Dz
        P = scipy.linalg.solve_discrete_are(A, B, Q, Rt, s=N)
        K = np.linalg.solve(Rt + B.T @ P @ B, B.T @ P @ A + N.T)
        return LQRDesign(K, P, A, B, Q, Rt, N, 0, nx)
    d = int(delay_steps)
    n = nx + d * na
    A = np.zeros((n, n))
    A[:nx, :nx] = plant.Ad
    A[:nx, nx : nx + na] = Bf
    for j in range(d - 1):
        A[nx + j * na : nx + (j + 1) * na, nx + (j + 1) * na : nx + (j + 2) * na] = np.eye(na)
    B = np.zeros((n, na))
    B[nx + (d - 1) * na :] = np.eye(na)
    H = np.zeros((len(rows), n))
    H[:, :nx] = Cz
    H[:, nx : nx + na] = Dz
    Q = H.T @ Qz @ H
    N = np.zeros((n, na))
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    return LQRDesign(K, P, A, B, Q, R, N, d, nx)


class LQRController:
    """c_k = -Kx x_k - Kp [p1 .. pd] with x read from the state outputs (see module docstring)."""

    def __init__(
        self,
        model: Model,
        design: LQRDesign,
        actuator_names: Sequence[str],
        limits: ActuatorLimits,
        name: str = "lqr",
        spec: dict | None = None,
    ):
        self.name = name
        self.design = design
        self.sensor_names = tuple(model.state_names)
        self.actuator_names = tuple(actuator_names)
        self.limits = limits
        nx = design.n_state
        self.Kx = design.K[:, :nx]
        self.Kp = design.K[:, nx:]
        self._d = design.delay_steps
        na = len(self.actuator_names)
        self._pending: deque[np.ndarray] = deque()
        self._prev = np.zeros(na)
        self._spec = spec or {"type": "lqr"}
        self.saturated_samples = 0
        self.reset()

    def reset(self) -> None:
        """Return the controller to its initial state (memory of the previous forces cleared)."""
        na = len(self.actuator_names)
        self._pending = deque(np.zeros(na) for _ in range(self._d))
        self._prev = np.zeros(na)
        self.saturated_samples = 0

    def update(self, sensors: np.ndarray) -> np.ndarray:
        """Force commands for one sample's sensor values (SI units, ``sensor_names`` order).

        Returns:
            Forces in N, ``actuator_names`` order, after the actuators' force (and rate) limits.
        """
        c = -self.Kx @ np.asarray(sensors, dtype=float)
        if self._d:
            c = c - self.Kp @ np.concatenate(self._pending)
        lo, hi = self.limits.bounds(self._prev)
        cs = np.clip(c, lo, hi)
        if np.any(cs != c):
            self.saturated_samples += 1
        self._prev = cs
        if self._d:
            self._pending.popleft()
            self._pending.append(cs.copy())
        return cs

    def linear_state_space(self, dt: float | None = None):
        """The LTI form, state xc = [p1 .. pd] (the commands in flight); at the design rate only."""
        na = len(self.actuator_names)
        ns = len(self.sensor_names)
        d = self._d
        if d == 0:
            return np.zeros((0, 0)), np.zeros((0, ns)), np.zeros((na, 0)), -self.Kx.copy()
        n = d * na
        A = np.zeros((n, n))
        for j in range(d - 1):
            A[j * na : (j + 1) * na, (j + 1) * na : (j + 2) * na] = np.eye(na)
        A[(d - 1) * na :] -= self.Kp
        B = np.zeros((n, ns))
        B[(d - 1) * na :] = -self.Kx
        return A, B, -self.Kp.copy(), -self.Kx.copy()

    def linear_initial_state(self, sensors0: np.ndarray) -> np.ndarray:
        """No command in flight at the start: zeros of shape (d n_act, ...)."""
        return np.zeros((self._d * len(self.actuator_names),) + np.shape(sensors0)[1:])

    def spec(self) -> dict:
        """The description that rebuilds this controller (a controller file's entry)."""
        return dict(self._spec)

    def describe(self) -> str:
        """One line: the law and its gains."""
        return f"LQR on {', '.join(self.actuator_names)} (delay {self._d})"


def lqr_controller(
    model: Model,
    rate_hz: float,
    actuator_names: Sequence[str],
    weights: Mapping[str, float],
    force_weight: Sequence[float] | float,
    *,
    delay_steps: int = 1,
    limits: ActuatorLimits,
    name: str = "lqr",
    spec: dict | None = None,
    plant: DiscretePlant | None = None,
) -> LQRController:
    """Design an LQR on the exact ZOH plant at ``rate_hz`` and wrap it as a controller.

    Args:
        model: the plant model.
        rate_hz: the loop rate in Hz.
        actuator_names: the actuators it drives.
        weights: output name (or a named group) -> weight of its square in the cost.
        force_weight: the weight per N^2 of each command (one number for all).
        delay_steps: the design delay d (commands in flight).
        limits: the actuators' limits, applied as the plant applies them.
        name: the controller's name.
        spec: the description that rebuilds it.
        plant: the discrete plant, when already made.

    Returns:
        The controller.
    """
    plant = plant or discrete_plant(model, rate_hz)
    design = design_lqr(
        plant, actuator_names, expand_weights(model, weights), force_weight, delay_steps
    )
    return LQRController(model, design, actuator_names, limits, name, spec)
