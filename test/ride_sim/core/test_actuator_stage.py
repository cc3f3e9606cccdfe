"""ride_sim.core.actuator_stage: force and slew-rate limits from the previous sample, reset."""

from __future__ import annotations

import numpy as np

from ride_sim.core.actuator_stage import ActuatorStage
from ride_sim.core.model import load_model
from ride_sim.core.plant import Plant


def stage_of(model_name: str) -> ActuatorStage:
    model = load_model(model_name)
    return Plant(model, 1000.0).actuators


def test_forces_are_clamped_to_the_rate_step_from_the_previous_sample_and_to_the_force_limit():
    stage = stage_of("quarter_car_2dof")
    limit, step = float(stage.force_limit_n[0]), float(stage.rate_limit_n_s[0]) * 1e-3
    forces = np.array([10.0 * limit])
    stage.limit(forces)
    expected = min(step, limit)  # from zero: at most one rate step, and never beyond the limit
    assert forces[0] == expected and stage.limited_samples == 1
    assert list(stage.previous) == [expected] and list(stage.acted) == [expected]
    within = np.array([expected])  # no change: nothing to clamp
    stage.limit(within)
    assert stage.limited_samples == 1
    values, limited = stage.limited([-10.0 * limit])
    assert limited and values[0] == max(expected - step, -limit)
    stage.reset()
    assert stage.limited_samples == 0 and not stage.previous.any() and not stage.acted.any()
