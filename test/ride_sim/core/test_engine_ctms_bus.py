"""The CTMS bus suspension example, reproduced at 1 kHz against its continuous-time solution.

University of Michigan / Carnegie Mellon "Control Tutorials for MATLAB and Simulink" (CTMS),
"Suspension: System Modeling" and "Suspension: PID Controller Design": body m1 = 2500 kg, wheel
m2 = 320 kg, suspension k1 = 80 000 N/m, b1 = 350 N s/m, tyre k2 = 500 000 N/m, b2 = 15 020 N s/m;
a force U between body and wheel from a PID on Y = X1 - X2 (Kd = 208 025, Kp = 832 100,
Ki = 624 075), U = -C(s) Y; a 0.1 m road step W. The continuous reference here is computed
independently (scipy.signal on the equations of motion, the step's W' handled as the impulse it
is), not copied: the issue quotes poles -23.9758 +- 35.1869j and -0.1098 +- 5.2504j, a peak of
9.62 mm and 5.05 mm with doubled gains.
"""

from __future__ import annotations

import numpy as np
import pytest

from ride_controller.loader import build_controller
from ride_road.build import build_road
from ride_sim.core.engine import simulate
from ride_sim.core.errors import ConfigError
from ctms_bus import (KD, KI, KP, PEAK_WINDOW_S, RATE_HZ, STEP_ROAD, bus_model, bus_spec, continuous_peak_m, pid,
                      pid_spec)


def test_open_loop_poles_are_the_ctms_ones():
    got = [m.pole for m in bus_model().modes()]  # ascending |pole|, upper of each pair
    assert got[0] == pytest.approx(-0.1098 + 5.2504j, abs=5e-4)
    assert got[1] == pytest.approx(-23.9758 + 35.1869j, abs=5e-4)


@pytest.mark.parametrize("scale, quoted_mm", [(1.0, 9.62), (2.0, 5.05)])
def test_step_peak_within_one_percent_at_1khz(scale, quoted_mm):
    """Within 1 % with the derivative taken from the measured deflection rate (:func:`pid`): +0.45 %
    and +0.53 %; not with a backward-difference derivative (+5.9 % at doubled gains)."""
    reference = continuous_peak_m(scale)
    assert reference * 1e3 == pytest.approx(quoted_mm, abs=0.006)  # our own solution gives the quoted figure
    model = bus_model()
    road = build_road(STEP_ROAD)
    res = simulate(model, road, pid(model, scale), duration_s=PEAK_WINDOW_S, rate_hz=RATE_HZ,
                   actuator_delay_steps=0)
    peak = float(np.max(np.abs(res.output("suspension.deflection"))))
    assert peak == pytest.approx(reference, rel=0.01)


def backward_difference_pid(model, scale: float, rate_hz: float = RATE_HZ):
    """The same PID with its derivative the backward difference of the deflection (no filter)."""
    spec = {"name": "ctms_pid_bd", "type": "pid", "anti_windup": "none", "integral": "backward_euler",
            "derivative_filter_s": 0.0,
            "loops": {"y": {"measure": "suspension.deflection",
                            "gains": {"p": scale * KP, "i": scale * KI, "d": scale * KD}, "actuators": "suspension"}}}
    return build_controller(spec, model, rate_hz, actuator_delay_steps=0)


@pytest.mark.parametrize("scale, rate_hz, error_percent", [(1.0, RATE_HZ, 0.20), (2.0, RATE_HZ, 5.90),
                                                           (2.0, 10 * RATE_HZ, 0.02)])
def test_backward_difference_derivative_is_not_within_one_percent_at_doubled_gains(scale, rate_hz, error_percent):
    """The condition of the README's "within 1 %": the derivative from the measured deflection rate.
    A backward-difference derivative misses by +5.9 % at doubled gains at 1 kHz (its half-sample
    lag), and is within 1 % again at 10 kHz."""
    model = bus_model()
    res = simulate(model, build_road(STEP_ROAD), backward_difference_pid(model, scale, rate_hz), duration_s=PEAK_WINDOW_S,
                   rate_hz=rate_hz, actuator_delay_steps=0)
    peak = float(np.max(np.abs(res.output("suspension.deflection"))))
    assert 100 * (peak / continuous_peak_m(scale) - 1) == pytest.approx(error_percent, abs=0.02)


def test_ideal_step_without_its_impulse_is_11_percent_low():
    """What the issue measured: dropping the b2 * step impulse (no hold) gives about 8.57 mm."""
    model = bus_model()
    road = build_road(STEP_ROAD)
    from ride_sim.core.engine import LoopStepper, actuator_columns, sensor_columns
    from ride_sim.core.plant import Plant

    t = np.arange(round(PEAK_WINDOW_S * RATE_HZ)) / RATE_HZ
    z, vz = road.sample(t, model.contacts)  # no hold_s: dz/dt = 0 at the jump
    assert not vz.any()
    plant = Plant(model, RATE_HZ)
    ctl = pid(model, 1.0)
    stepper = LoopStepper(plant, actuator_columns(model, ctl), sensor_columns(model, ctl), ctl, 0)
    row = model.output_index("suspension.deflection")
    peak = max(abs(stepper.step(np.array([z[0, k], 0.0, 0.0]))[row]) for k in range(t.size))
    assert peak / continuous_peak_m(1.0) == pytest.approx(0.891, abs=0.01)


def test_zero_delay_refused_on_an_acceleration_loop():
    model = bus_model()
    ctl = build_controller({"name": "acc", "type": "pid", "anti_windup": "none", "derivative_filter_s": 0.0,
                            "loops": {"y": {"measure": "body.z.acc", "gains": {"p": 100.0, "i": 0.0, "d": 0.0},
                                            "actuators": "suspension"}}},
                           model, RATE_HZ, actuator_delay_steps=1)
    road = build_road({"type": "flat"})
    with pytest.raises(ConfigError, match="algebraic loop: the measured 'body.z.acc' depends on the force"):
        simulate(model, road, ctl, duration_s=0.01, rate_hz=RATE_HZ, actuator_delay_steps=0)


def test_zero_delay_batch_equals_the_per_step_loop():
    """The LTI path without delay (state [x, xc]) against the engine's per-step loop."""
    from ride_sim.core.engine import simulate_batch

    model = bus_model()
    road = build_road({"type": "haversine_bump", "amplitude_m": 0.05, "length_m": 2.0, "start_m": 2.0,
                       "speed_m_s": 10.0})
    ctl = pid(model, 1.0)
    ref = simulate(model, road, ctl, duration_s=1.0, rate_hz=RATE_HZ, actuator_delay_steps=0)
    batch = simulate_batch(model, road, 1, duration_s=1.0, rate_hz=RATE_HZ, controller=ctl, actuator_delay_steps=0,
                           outputs=["suspension.deflection", "actuator.suspension.force"])
    for name in ("suspension.deflection", "actuator.suspension.force"):
        scale = np.abs(ref.output(name)).max()
        assert scale > 0
        assert np.abs(batch.output(name)[0] - ref.output(name)).max() <= 1e-9 * scale


def test_zero_delay_in_the_cosimulation_is_refused_where_the_controller_reads_the_force(tmp_path):
    """The co-simulation's controller reads a measurement sent before the step's force exists: a
    sensor that force moves at once cannot be in it. One line, naming the key and the sensor."""
    import yaml

    from ride_sim.app import cosim
    from ride_sim.core.runconfig import RunConfig

    spec = pid_spec(1.0)
    spec["loops"]["acc"] = {"measure": "body.z.acc", "gains": {"p": 1.0, "i": 0.0, "d": 0.0},
                            "actuators": "suspension"}
    model_file, ctl_file = tmp_path / "bus.yaml", tmp_path / "pid.yaml"
    model_file.write_text(yaml.safe_dump(bus_spec()))
    ctl_file.write_text(yaml.safe_dump(spec))
    config = RunConfig(model=str(model_file), controller=str(ctl_file), actuator_delay_steps=0, duration_s=0.1)
    with pytest.raises(ConfigError) as err:
        cosim.check_run(config)
    message = str(err.value)
    assert "actuator_delay_steps" in message and "'body.z.acc'" in message and "\n" not in message
    for bad in (-1, 1.5):
        with pytest.raises(ConfigError, match="actuator_delay_steps"):
            RunConfig(actuator_delay_steps=bad)
