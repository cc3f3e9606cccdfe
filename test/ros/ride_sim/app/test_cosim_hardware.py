"""Integration: the lockstep co-simulation with actuator dynamics and a semi-active damper equals
the offline engine (the lag's states and the damper's coefficient are internal to Plant.step)."""

from __future__ import annotations

import numpy as np
import pytest

from ride_sim.app import cosim
from ride_sim.analysis.rundata import load_run
from ride_sim.core.comparison import max_relative_error
from ride_sim.core.engine import simulate
from ride_sim.core.runconfig import RunConfig
from timing import LOCKSTEP_WATCHDOG_S
from ride_road import road_for_run
from ride_controller import controller_for_run

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("model_set, controller", [
    (["actuators.suspension.dynamics=hydraulic"], "lqr"),
    (["actuators.suspension.semi_active=cdc"], "skyhook_semi_active"),
])
def test_lockstep_with_hardware_models_equals_offline(tmp_path, model_set, controller):
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller=controller, duration_s=1.0,
                       model_set=model_set, watchdog_timeout_s=LOCKSTEP_WATCHDOG_S)
    outcome = cosim.run(config, tmp_path / "bag", progress=False)
    assert outcome.complete, outcome.problems
    model = config.build_model()
    expected = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=config.duration_s,
                        rate_hz=config.rate_hz, actuator_delay_steps=config.actuator_delay_steps)
    run = load_run(outcome.bag)
    got = [run.output(n) for n in model.output_names]
    assert max_relative_error(model, np.column_stack(got), expected.outputs) < 1e-9
    # the plant's clip and limit counts reach the run summary (in the bag) as offline's reach its meta
    assert outcome.plant["semi_active_clipped_samples"] == expected.meta["semi_active_clipped"]
    assert outcome.plant["actuator_limited_samples"] == expected.meta["limited_samples"]
    assert run.summary["semi_active_clipped_samples"] == expected.meta["semi_active_clipped"]
    if "semi_active" in model_set[0]:
        assert expected.meta["semi_active_clipped"] > 0
        assert any(f.startswith("semi_active_clipped@") for f in outcome.plant["faults"])
