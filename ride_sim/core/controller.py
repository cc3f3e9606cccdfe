"""What every controller is to the plant: sensor values in, actuator forces out, once a sample.

A controller is driven at the loop rate. ``update`` receives the values of the plant outputs
named in ``sensor_names`` (SI units, in that order) measured at step k and returns the force
commands (N) for the actuators named in ``actuator_names``; the plant applies them at step
k + actuator_delay_steps (one by default, as on real hardware). Controllers hold their own state
(integrators, filters) and ``reset`` returns it to the initial state.
"""

from __future__ import annotations

from typing import Protocol, Sequence, runtime_checkable

import numpy as np

#: the run parameter ``controller`` of a controller that ride_sim does not start (another process
#: sends the commands)
EXTERNAL = "external"

#: the run parameter ``controller`` values that mean no control
PASSIVE_NAMES = ("", "passive", "none")


@runtime_checkable
class Controller(Protocol):
    name: str
    sensor_names: Sequence[str]
    actuator_names: Sequence[str]

    def reset(self) -> None: ...

    def update(self, sensors: np.ndarray) -> np.ndarray: ...


class PassiveController:
    """No control: no sensors, no commands (every actuator force stays zero)."""

    name = "passive"
    sensor_names: tuple[str, ...] = ()
    actuator_names: tuple[str, ...] = ()

    def __init__(self) -> None:
        self._empty = np.zeros(0)

    def reset(self) -> None:
        pass

    def update(self, sensors: np.ndarray) -> np.ndarray:
        return self._empty

    def spec(self) -> dict:
        return {"type": "passive"}


class ExternalController:
    """What the plant knows of an external controller: it may drive any of the model's actuators
    and reads the default sensors (plus the run's ``sensors``); ride_sim never calls it."""

    name = EXTERNAL
    sensor_names: tuple[str, ...] = ()

    def __init__(self, model):
        self.actuator_names = tuple(a.name for a in model.actuators)

    def reset(self) -> None:
        pass

    def update(self, sensors):
        raise RuntimeError("an external controller runs in its own process")

    def spec(self) -> dict:
        return {"type": EXTERNAL}
