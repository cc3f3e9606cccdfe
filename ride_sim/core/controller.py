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
    """The controller protocol: ``update`` maps sensor values to actuator forces once a sample.

    Attributes:
        name: the controller's name (the run parameter ``controller``).
        sensor_names: the plant outputs ``update`` reads, in order (SI units).
        actuator_names: the actuators whose forces (N) ``update`` returns, in order.
    """

    name: str
    sensor_names: Sequence[str]
    actuator_names: Sequence[str]

    def reset(self) -> None:
        """Return the controller's own state (integrators, filters) to its initial state."""

    def update(self, sensors: np.ndarray) -> np.ndarray:
        """Actuator force commands for step k's sensor values.

        Args:
            sensors: shape (len(sensor_names),), the plant outputs at step k in SI units.

        Returns:
            Shape (len(actuator_names),): forces in N, applied at step k + actuator_delay_steps.
        """


class PassiveController:
    """No control: no sensors, no commands (every actuator force stays zero)."""

    name = "passive"
    sensor_names: tuple[str, ...] = ()
    actuator_names: tuple[str, ...] = ()

    def __init__(self) -> None:
        self._empty = np.zeros(0)

    def reset(self) -> None:
        """Nothing to reset: a passive controller has no state."""
        pass

    def update(self, sensors: np.ndarray) -> np.ndarray:
        """Return no commands (an empty array): there are no actuators."""
        return self._empty

    def spec(self) -> dict:
        """The description that rebuilds this controller: ``{type: passive}``."""
        return {"type": "passive"}


class ExternalController:
    """What the plant knows of an external controller; ride_sim never calls it.

    It may drive any of the model's actuators and reads the default sensors (plus the run's
    ``sensors``); another process sends the commands.

    Args:
        model: the model whose actuators the external controller may drive.
    """

    name = EXTERNAL
    sensor_names: tuple[str, ...] = ()

    def __init__(self, model):
        self.actuator_names = tuple(a.name for a in model.actuators)

    def reset(self) -> None:
        """Nothing to reset: the external process holds the state."""
        pass

    def update(self, sensors):
        """Never called: an external controller runs in its own process.

        Raises:
            RuntimeError: always.
        """
        raise RuntimeError("an external controller runs in its own process")

    def spec(self) -> dict:
        """The description that names this controller: ``{type: external}``."""
        return {"type": EXTERNAL}
