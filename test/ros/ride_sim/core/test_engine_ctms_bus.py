"""The CTMS bus suspension example in the co-simulation: with the actuator delay at 0 the lockstep
run equals the offline engine bit for bit (the example itself: test/ride_sim/core/test_engine_ctms_bus.py)."""

from __future__ import annotations

import numpy as np
import pytest
from ctms_bus import RATE_HZ, STEP_ROAD, bus_spec, continuous_peak_m, pid_spec
from timing import LOCKSTEP_WATCHDOG_S

from ride_controller import controller_for_run
from ride_road import road_for_run
from ride_sim.core.engine import simulate

def test_doubled_gains_without_delay_in_lockstep_equal_the_offline_engine(tmp_path):
    """actuator_delay_steps 0 in the co-simulation: the plant sends measurement k before step k and
    waits for its answer; the run equals the offline engine bit for bit, peak within 1 % (derivative from
    the measured deflection rate)."""
    import yaml

    from ride_sim.core.comparison import max_relative_error
    from ride_sim.app import cosim
    from ride_sim.analysis.rundata import load_run
    from ride_sim.bagio import BagReader
    from ride_sim.wire import topics as itf
    from ride_sim.wire.cdr import JointStateDecoder
    from ride_sim.core.runconfig import RunConfig

    files = {}
    for name, spec in (("model", bus_spec()), ("road", STEP_ROAD), ("controller", pid_spec(2.0))):
        files[name] = tmp_path / f"{name}.yaml"
        files[name].write_text(yaml.safe_dump(spec))
    config = RunConfig(model=str(files["model"]), road=str(files["road"]), controller=str(files["controller"]),
                       duration_s=1.0, rate_hz=RATE_HZ, actuator_delay_steps=0, watchdog_timeout_s=LOCKSTEP_WATCHDOG_S)
    outcome = cosim.run(config, tmp_path / "bag", progress=False)
    assert outcome.complete, outcome.problems
    assert outcome.plant["commands_used"] == config.n_steps
    # a late answer can only be the second answer to a measurement sent again (a busy machine)
    assert outcome.plant["commands_late"] <= outcome.plant["measurements_resent"]
    model = config.build_model()
    expected = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=config.duration_s,
                        rate_hz=config.rate_hz, actuator_delay_steps=0)
    run = load_run(outcome.bag)
    recorded = np.column_stack([run.output(n) for n in model.output_names])
    assert max_relative_error(model, recorded, expected.outputs) < 1e-9
    np.testing.assert_array_equal(recorded, expected.outputs)  # bit for bit
    peak = float(np.max(np.abs(run.output("suspension.deflection"))))
    assert peak == pytest.approx(continuous_peak_m(2.0), rel=0.01)
    # the sensor topic holds what is known before the step's force: no body acceleration
    with BagReader(outcome.bag) as bag:
        first = JointStateDecoder().decode(next(iter(bag.messages([itf.SENSORS.name]))).data)
    assert "body.z.acc" not in first.names and "suspension.deflection" in first.names
