"""Scenario: a run's model, road, controller and plant, built once from its configuration."""

from __future__ import annotations

import pytest

from ride_sim.app.scenario import Scenario
from ride_sim.core.errors import ConfigError
from ride_sim.core.runconfig import RunConfig
from ride_road import road_for_run


def test_a_scenario_is_the_configurations_model_road_and_controller():
    config = RunConfig(
        model="quarter_car",
        road="seed_sine_bump",
        controller="pid_seed",
        duration_s=0.5,
        model_set=["links.seat.stiffness_n_m=20000"],
    )
    scenario = Scenario.from_config(config)
    assert scenario.model.name == "quarter_car"
    assert next(link for link in scenario.model.links if link.name == "seat").stiffness_n_m == 20000
    assert scenario.road.spec == road_for_run(config).spec
    assert (
        list(scenario.controller.actuator_names) and scenario.plant is scenario.plant
    )  # built once
    assert scenario.plant.model is scenario.model
    assert scenario.document() == config.document(
        scenario.model, scenario.road, scenario.controller
    )
    assert scenario.sensor_names == config.sensor_names(scenario.model, scenario.controller)


def test_the_model_is_built_once_per_run_check(monkeypatch):
    from ride_sim.app import cosim
    from ride_sim.core import runconfig

    built = []
    original = runconfig.RunConfig.build_model

    def counting(self):
        built.append(self.model)
        return original(self)

    monkeypatch.setattr(runconfig.RunConfig, "build_model", counting)
    config = RunConfig(model="quarter_car_2dof", road="flat", controller="skyhook", duration_s=0.2)
    scenario, estimate = cosim.prepare_run(config)
    assert built == ["quarter_car_2dof"] and estimate == 0.0
    assert scenario.model.name == "quarter_car_2dof"


def test_a_bad_override_is_one_line_before_anything_is_built():
    with pytest.raises(ConfigError, match="links.nothing"):
        Scenario.from_config(
            RunConfig(model="quarter_car", road="flat", model_set=["links.nothing.k=1"])
        )
