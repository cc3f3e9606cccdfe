"""Skyhook and groundhook damping: static velocity feedback on the actuators.

Skyhook (Karnopp): a damper between the body and the inertial "sky". On an actuator whose upper
point moves with absolute vertical velocity v_up (m/s), F = -c_sky * v_up: the force (positive
pushes the body up) opposes the body's motion. On a seat actuator the same law damps the seat.

Groundhook: a damper between the wheel and the ground. The actuator pushes its lower point (the
wheel) DOWN with F, so a force -c_gnd * v_wheel on the wheel is F = +c_gnd * v_wheel.

Both act on top of the passive suspension damper (the actuator is in parallel with it). The
measured velocity defaults to the actuator's own upper (skyhook) or lower (groundhook) point
(``actuator.<name>.upper.vel`` / ``.lower.vel``, see :mod:`ride_controller.signals`), so one file
serves the quarter, half and full car. The law is static, so the controller is LTI with no
states until a limit is reached.
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from ride_controller.common import ActuatorLimits
from ride_controller.signals import describe, sensor_matrix


class StaticGainController:
    """F = clip(K s): a memoryless linear law on the sensors (skyhook, groundhook, P-only)."""

    def __init__(
        self,
        name: str,
        sensor_names: Sequence[str],
        actuator_names: Sequence[str],
        K: np.ndarray,
        limits: ActuatorLimits,
        spec: dict | None = None,
    ):
        self.name = name
        self.sensor_names = tuple(sensor_names)
        self.actuator_names = tuple(actuator_names)
        self.K = np.asarray(K, dtype=float).reshape(
            len(self.actuator_names), len(self.sensor_names)
        )
        self.limits = limits
        self._spec = spec or {"type": "static_gain"}
        self._prev = np.zeros(len(self.actuator_names))
        self.saturated_samples = 0

    def reset(self) -> None:
        """Return the controller to its initial state (memory of the previous forces cleared)."""
        self._prev[:] = 0.0
        self.saturated_samples = 0

    def update(self, sensors: np.ndarray) -> np.ndarray:
        """Force commands for one sample's sensor values (SI units, ``sensor_names`` order).

        Returns:
            Forces in N, ``actuator_names`` order, after the actuators' force (and rate) limits.
        """
        F = self.K @ np.asarray(sensors, dtype=float)
        lo, hi = self.limits.bounds(self._prev)
        Fs = np.clip(F, lo, hi)
        if np.any(Fs != F):
            self.saturated_samples += 1
        self._prev[:] = Fs
        return Fs

    def linear_state_space(self, dt: float | None = None):
        """The LTI form: no state, Dc = K (valid while no limit is reached)."""
        ns, na = len(self.sensor_names), len(self.actuator_names)
        return np.zeros((0, 0)), np.zeros((0, ns)), np.zeros((na, 0)), self.K.copy()

    def linear_initial_state(self, sensors0: np.ndarray) -> np.ndarray:
        """No state: an empty initial state of shape (0, ...)."""
        return np.zeros((0,) + np.shape(sensors0)[1:])

    def spec(self) -> dict:
        """The description that rebuilds this controller (a controller file's entry)."""
        return dict(self._spec)


def hook_controller(
    kind: str,
    terms: Mapping[str, tuple[float, Mapping[str, float]]],
    limits: ActuatorLimits,
    name: str | None = None,
) -> StaticGainController:
    """Skyhook (``kind='skyhook'``, F = -c v) or groundhook (``'groundhook'``, F = +c v).

    ``terms`` maps each actuator to (damping N s/m, measured velocity {output: weight}).
    """
    sign = -1.0 if kind == "skyhook" else 1.0
    actuators = list(terms)
    names, W = sensor_matrix([t[1] for t in terms.values()])
    K = np.array([sign * c for c, _ in terms.values()])[:, np.newaxis] * W
    spec = {
        "type": kind,
        "actuators": {
            a: {"damping_n_s_m": c, "measure": describe(m)} for a, (c, m) in terms.items()
        },
    }
    return StaticGainController(name or kind, names, actuators, K, limits, spec)
