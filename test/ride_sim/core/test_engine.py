"""The offline engine: what it writes, and agreement with independent simulators."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from ride_road import load_road
from ride_sim.core.comparison import max_relative_error
from ride_sim.core.engine import simulate, simulate_batch
from ride_sim.core.model import load_model


def test_npz_holds_time_every_input_and_output(tmp_path):
    model = load_model("quarter_car")
    road = load_road("seed_sine_bump")
    result = simulate(model, road, duration_s=2.0, rate_hz=1000.0)
    path = result.save_npz(tmp_path / "run.npz")
    data = np.load(path)
    assert data["t"].shape == (2000,)
    for name in model.input_names + model.output_names:
        assert data[name].shape == (2000,), name
    assert list(data["output_names"]) == model.output_names
    # the road input is the road's own sample
    z, vz = road.sample(data["t"], model.contacts)
    np.testing.assert_array_equal(data["road.wheel.z"], z[0])
    np.testing.assert_array_equal(data["road.wheel.vz"], vz[0])


def test_passive_run_matches_scipy_lsim():
    # scipy.signal.lsim with interp=False holds the input over each sample (ZOH), like the plant.
    model = load_model("quarter_car")
    road = load_road("seed_sine_bump")
    rate = 1000.0
    result = simulate(model, road, duration_s=3.0, rate_hz=rate)
    A, B, C, D = model.state_space()
    nc = len(model.contacts)
    u = result.inputs[:, : 2 * nc]
    _, y, _ = scipy.signal.lsim((A, B[:, : 2 * nc], C, D[:, : 2 * nc]), u, result.t_s, interp=False)
    assert max_relative_error(model, result.outputs, y) < 1e-9


def test_acceleration_output_is_derivative_of_velocity():
    model = load_model("half_car")
    result = simulate(model, load_road("iso8608_C"), duration_s=2.0, rate_hz=2000.0)
    for name in ("head.z", "body.pitch", "front_axle.z"):
        vel = result.output(f"{name}.vel")
        acc = result.output(f"{name}.acc")
        fd = np.gradient(vel, result.t_s)
        inner = slice(10, -10)
        assert np.abs(fd[inner] - acc[inner]).max() < 0.03 * np.abs(acc).max(), name


def test_rear_wheel_sees_the_front_track_later():
    model = load_model("half_car")
    road = load_road("seed_sine_bump")
    result = simulate(model, road, duration_s=2.0, rate_hz=1000.0)
    front = result.input("road.front.z")
    rear = result.input("road.rear.z")
    delay = (1.098 + 1.468) / road.speed_m_s
    first_front = result.t_s[np.argmax(front > 0)]
    first_rear = result.t_s[np.argmax(rear > 0)]
    assert abs((first_rear - first_front) - delay) <= 1.0 / 1000.0


def test_batch_equals_single_runs():
    model = load_model("quarter_car")
    road = load_road("iso8608_C")
    batch = simulate_batch(model, road, 3, seed=11, duration_s=1.0, rate_hz=1000.0,
                           outputs=["head.z.acc", "suspension.deflection"])
    assert batch.outputs.shape == (3, 1000, 2)
    for i in range(3):
        single = simulate(model, load_road("iso8608_C", seed=11 + i), duration_s=1.0, rate_hz=1000.0)
        head = single.output("head.z.acc")
        np.testing.assert_allclose(batch.output("head.z.acc")[i], head, rtol=0, atol=1e-9 * np.abs(head).max())
    assert not np.allclose(batch.output("head.z.acc")[0], batch.output("head.z.acc")[1])


def test_negative_actuator_delay_is_refused():
    from ride_sim.core.errors import ConfigError

    with pytest.raises(ConfigError, match="actuator_delay_steps.*>= 0"):
        simulate(load_model("quarter_car"), load_road("flat"), duration_s=0.1, rate_hz=100.0, actuator_delay_steps=-1)


def test_zero_delay_velocity_feedback_acts_in_the_same_step():
    """Skyhook on body velocity (no feedthrough from the force): delay 0 allowed; the force at
    step k is -c v_k of the same sample, exactly."""
    from ride_controller.loader import load_controller

    model = load_model("quarter_car_2dof")
    ctl = load_controller("skyhook", model, 1000.0, actuator_delay_steps=0)
    res = simulate(model, load_road("seed_sine_bump"), ctl, duration_s=1.0, rate_hz=1000.0, actuator_delay_steps=0)
    force = res.input("actuator.suspension.force")
    v = res.output("body.z.vel")  # the actuator's upper point is the body's reference point
    c = ctl.spec()["actuators"]["suspension"]["damping_n_s_m"]
    assert res.meta["limited_samples"] == 0
    assert np.abs(force).max() > 10.0
    np.testing.assert_allclose(force, -c * v, rtol=0, atol=1e-9 * np.abs(force).max())


def test_zero_delay_refused_with_one_line_on_an_acceleration_sensor():
    from ride_controller.loader import build_controller
    from ride_sim.core.errors import ConfigError

    model = load_model("quarter_car_2dof")
    ctl = build_controller({"name": "acc", "type": "pid", "loops": {"b": {
        "measure": "body.z.acc", "gains": {"p": 50.0, "i": 0.0, "d": 0.0}, "actuators": "suspension"}}},
        model, 1000.0)
    with pytest.raises(ConfigError) as err:
        simulate(model, load_road("flat"), ctl, duration_s=0.1, rate_hz=1000.0, actuator_delay_steps=0)
    assert "\n" not in str(err.value) and "algebraic loop" in str(err.value)


def test_a_damped_tyre_on_an_ideal_step_is_warned_about_and_keeps_its_impulse(capsys):
    """quarter_car_2dof's tyre has 7 N s/m: the step's sample carries dz/dt = height * rate."""
    from ride_road import build_road

    road = build_road({"type": "step", "height_m": 0.03, "rise_length_m": 0.0, "start_m": 1.0, "speed_m_s": 10.0})
    res = simulate(load_model("quarter_car_2dof"), road, duration_s=0.3, rate_hz=1000.0)
    assert "ideal jump and tyre 'tyre' is damped" in capsys.readouterr().err
    vz = res.input("road.wheel.vz")
    assert np.flatnonzero(vz).tolist() == [100] and vz[100] == pytest.approx(30.0, rel=1e-12)
    smooth = build_road({"type": "step", "height_m": 0.03, "rise_length_m": 0.5, "start_m": 1.0, "speed_m_s": 10.0})
    simulate(load_model("quarter_car_2dof"), smooth, duration_s=0.3, rate_hz=1000.0)
    assert "warning" not in capsys.readouterr().err


def test_batch_engine_keeps_an_ideal_steps_impulse_like_the_per_step_engine():
    """An ideal step (a road jump) is sampled with hold_s = 1 / rate in simulate_batch too: the
    one-sample velocity pulse that carries the tyre damper's impulse c * jump is there, and the
    batch equals the per-step engine."""
    from ride_road.build import build_road
    from ride_sim.core import engine as eng
    from ride_sim.core.model import load_model as load

    model = load("quarter_car_2dof")
    road = build_road({"type": "step", "speed_m_s": 20.0, "height_m": 0.03, "rise_length_m": 0.0, "start_m": 10.0,
                       "side": "both"}, source="test")
    assert road.jumps_m()
    ref = eng.simulate(model, road, None, duration_s=1.0, rate_hz=500.0)
    batch = eng.simulate_batch(model, road, 2, seed=0, duration_s=1.0, rate_hz=500.0)
    names = list(model.output_names)
    scale = np.abs(ref.outputs).max(axis=0) + 1e-12
    for j in range(2):
        assert np.max(np.abs(batch.outputs[j] - ref.outputs[:, [model.output_index(n) for n in names]]) / scale) < 1e-9
    z, vz = eng.batch_road_inputs(road, eng.time_vector(1.0, 500.0), model.contacts, 1, 0, 500.0)
    assert np.abs(vz).max() * (1 / 500.0) == pytest.approx(abs(road.jumps_m()[0][1]), rel=1e-12)
