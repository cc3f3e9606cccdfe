"""A run's scenario: its model, road, controller and plant, built once from its configuration.

Everything the app layer does with a run (check it before any node starts, tell an external
controller how to attach, write an offline bag, compare a bag with a configuration) needs the
same four objects. :meth:`Scenario.from_config` builds them once per process, from one parse
of the configuration's model overrides (:attr:`RunConfig.model_overrides`); the nodes of the
co-simulation each build their own, once.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

from ride_controller import controller_for_run
from ride_road import road_for_run
from ride_sim.core.controller import Controller
from ride_sim.core.model import Model
from ride_sim.core.road import Road
from ride_sim.core.runconfig import RunConfig


@dataclass(frozen=True)
class Scenario:
    """The run's objects.

    Attributes:
        config: The run configuration they were built from.
        model: The vehicle model, ``config.model`` with ``config.model_set`` applied.
        road: The road (``road``, ``road_seed``, ``road_speed_m_s``).
        controller: The controller for ``model`` (a passive or an external one included).
    """

    config: RunConfig
    model: Model
    road: Road
    controller: Controller

    @classmethod
    def from_config(cls, config: RunConfig, *, model: Model | None = None) -> "Scenario":
        """Build the model, road and controller of ``config`` (the plant when first asked for).

        Args:
            config: The run configuration.
            model: Its model, when the caller has built it already (``config.build_model()``).

        Raises:
            ConfigError: One line for a model, road or controller that cannot be built.
        """
        model = config.build_model() if model is None else model
        road = road_for_run(config)
        return cls(config, model, road, controller_for_run(config, model))

    @cached_property
    def plant(self):
        """The discrete plant at the run's rate (built on first use: a check needs none)."""
        return self.config.build_plant(self.model)

    @cached_property
    def sensor_names(self) -> list[str]:
        """What the plant publishes on the sensor topic (:meth:`RunConfig.sensor_names`)."""
        return self.config.sensor_names(self.model, self.controller)

    def sensor_stage(self):
        """The run's sensor models over :attr:`sensor_names` (None: ideal sensors)."""
        return self.config.build_sensor_stage(self.sensor_names)

    def document(self) -> dict[str, Any]:
        """The full resolved run description (:meth:`RunConfig.document`)."""
        return self.config.document(self.model, self.road, self.controller)
