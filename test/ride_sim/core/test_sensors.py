"""Sensor models against closed forms: noise PSD level, low-pass step, hold, quantisation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from ride_sim.core.errors import ConfigError
from ride_sim.core.sensors import LVDT_NOISE_RMS_M, SENSOR_PRESETS, SensorStage, noise_rms

FS = 1000.0


def readings(stage: SensorStage, values: np.ndarray) -> np.ndarray:
    return np.array([stage.apply(v) for v in values])


@pytest.mark.parametrize("density", [1e-3, 2.5e-4])
def test_white_noise_psd_is_the_density_squared(density):
    n = 1 << 17
    stage = SensorStage(["a"], {"a": {"noise_density": density}}, FS, seed=4)
    x = readings(stage, np.zeros((n, 1)))[:, 0]
    f, p = scipy.signal.welch(x, fs=FS, nperseg=4096)
    band = (f > 5) & (f < 480)
    # one-sided PSD of the white noise: density^2; the mean over ~1900 Welch bins x 63 segments
    # has a standard error well under 1 %
    assert np.mean(p[band]) == pytest.approx(density**2, rel=0.02)
    assert np.std(x) == pytest.approx(density * math.sqrt(FS / 2), rel=0.01)


def filtered_noise_psd(f: np.ndarray, rms: float, a: float) -> np.ndarray:
    """One-sided PSD of the stationary AR(1) n_k+1 = a n_k + w_k of variance rms^2 at FS."""
    return 2.0 / FS * rms**2 * (1 - a * a) / np.abs(1 - a * np.exp(-2j * np.pi * f / FS)) ** 2


def test_mems_preset_noise_level_and_step():
    m = SENSOR_PRESETS["mems_accelerometer"]
    assert m.noise_density == pytest.approx(75e-6 * 9.80665)  # ADXL357 data sheet: 75 ug/sqrt(Hz)
    assert m.quantisation == pytest.approx(9.80665 / 51_200)  # 51 200 LSB/g at +-10 g
    n = 1 << 16
    stage = SensorStage(["body.z.acc"], {"body.z.acc": "mems_accelerometer"}, FS, seed=1)
    x = readings(stage, np.zeros((n, 1)))[:, 0]
    f, p = scipy.signal.welch(x, fs=FS, nperseg=2048)
    band = (f > 5) & (f < 480)
    # the noise goes through the 250 Hz low-pass (the sampled continuous filter), plus uniform
    # quantisation noise q^2 / 12 spread over 0..fs/2
    a = math.exp(-2 * math.pi * m.lowpass_hz / FS)
    expected = filtered_noise_psd(f[band], noise_rms(m), a) + m.quantisation**2 / 12 / (FS / 2)
    assert np.mean(p[band] / expected) == pytest.approx(1.0, rel=0.03)
    # its r.m.s.: the density over the filter's noise bandwidth pi f_c / 2 (1.49 mg), plus q^2 / 12
    assert noise_rms(m) == pytest.approx(m.noise_density * math.sqrt(math.pi * 250.0 / 2))
    assert np.std(x) == pytest.approx(math.sqrt(noise_rms(m) ** 2 + m.quantisation**2 / 12), rel=0.02)
    # well below the corner the first-order filter sampled at 4 f_c reads 1.2 x the density^2:
    # the filtered noise above f_s / 2 aliases down (docs/HARDWARE_PRESETS.md)
    low = (f > 5) & (f < 20)
    assert np.mean(p[low]) / m.noise_density**2 == pytest.approx(
        math.pi * m.lowpass_hz / FS * (1 + a) / (1 - a), rel=0.05)
    assert np.all(np.abs(x / m.quantisation - np.round(x / m.quantisation)) < 1e-6)


@pytest.mark.parametrize("rate_hz", [1000.0, 4000.0])
def test_lvdt_preset_reads_its_documented_rms_at_any_loop_rate(rate_hz):
    """docs/HARDWARE_PRESETS.md: 10 um rms at the output of the 250 Hz low-pass (10.04 um with the
    3.05 um converter steps), on zero input. The tolerance is 4 standard errors of the variance
    estimate of n samples of the AR(1) noise: var(s^2) = 2 sigma^4 / n (1 + a^2) / (1 - a^2)."""
    m = SENSOR_PRESETS["lvdt"]
    assert noise_rms(m) == pytest.approx(LVDT_NOISE_RMS_M, rel=1e-12) and LVDT_NOISE_RMS_M == 1e-5
    assert m.quantisation == pytest.approx(0.2 / 2**16)
    n = 1 << 15
    stage = SensorStage(["suspension.deflection"], {"suspension.deflection": "lvdt"}, rate_hz, seed=3)
    x = readings(stage, np.zeros((n, 1)))[:, 0]
    a = math.exp(-2 * math.pi * m.lowpass_hz / rate_hz)
    documented = math.sqrt(LVDT_NOISE_RMS_M**2 + m.quantisation**2 / 12)
    assert documented * 1e6 == pytest.approx(10.04, abs=0.005)
    standard_error = math.sqrt(2.0 / n * (1 + a * a) / (1 - a * a)) * documented**2
    assert abs(np.mean(x**2) - documented**2) < 4 * standard_error


def test_low_pass_step_is_the_exact_first_order_response():
    fc = 20.0
    stage = SensorStage(["s"], {"s": {"lowpass_hz": fc}}, FS)
    x = np.ones((200, 1))
    x[0] = 0.0
    y = readings(stage, x)[:, 0]
    k = np.arange(200)
    a = math.exp(-2 * math.pi * fc / FS)
    expected = np.where(k >= 1, 1.0 - a ** np.maximum(k - 1, 0), 0.0)
    np.testing.assert_allclose(y, expected, rtol=0, atol=1e-15)
    # the same as the continuous filter at the samples: 1 - exp(-2 pi fc (t - t_1))
    np.testing.assert_allclose(y[1:], 1 - np.exp(-2 * math.pi * fc * (k[1:] - 1) / FS), atol=1e-12)


def test_sample_rate_holds_and_quantisation_rounds_and_bias_adds():
    stage = SensorStage(["s"], {"s": {"sample_rate_hz": 250.0, "quantisation": 0.5, "bias": 0.2}}, FS)
    x = np.arange(12, dtype=float)[:, None] * 0.3
    y = readings(stage, x)[:, 0]
    held = np.repeat(x[::4, 0] + 0.2, 4)
    np.testing.assert_array_equal(y, 0.5 * np.round(held / 0.5))


def test_a_sensor_reads_the_same_whatever_the_other_sensors():
    """Seeded by (seed, name): the offline engine's set and the plant node's larger set agree."""
    values = np.random.default_rng(0).normal(size=(500, 3))
    one = SensorStage(["b"], {"b": "lvdt"}, FS, seed=7)
    three = SensorStage(["a", "b", "c"], {"a": "mems_accelerometer", "b": "lvdt"}, FS, seed=7)
    np.testing.assert_array_equal(readings(one, values[:, 1:2])[:, 0], readings(three, values)[:, 1])
    np.testing.assert_array_equal(readings(three, values)[:, 2], values[:, 2])  # no model: untouched
    three.reset()
    again = readings(three, values)
    three.reset()
    np.testing.assert_array_equal(readings(three, values), again)


def test_bad_sensor_models_are_one_line():
    with pytest.raises(ConfigError, match="unknown sensor preset 'laser'"):
        SensorStage(["s"], {"s": "laser"}, FS)
    with pytest.raises(ConfigError, match="does not divide the loop rate"):
        SensorStage(["s"], {"s": {"sample_rate_hz": 300.0}}, FS)
    with pytest.raises(ConfigError, match="no sensor 'x'"):
        SensorStage(["s"], {"x": "lvdt"}, FS)


def test_engine_reads_through_the_sensors_and_records_them():
    from ride_controller.loader import load_controller
    from ride_road import build_road
    from ride_sim.core.engine import simulate
    from ride_sim.core.model import load_model

    model = load_model("quarter_car_2dof")
    ctl = load_controller("skyhook", model, FS)
    road = build_road({"type": "haversine_bump", "amplitude_m": 0.02, "length_m": 2.0, "start_m": 2.0})
    noisy = {"body.z.vel": {"noise_density": 1e-3}}
    clean = simulate(model, road, ctl, duration_s=0.5, rate_hz=FS)
    a = simulate(model, road, ctl, duration_s=0.5, rate_hz=FS, sensor_models=noisy, sensor_seed=3)
    b = simulate(model, road, ctl, duration_s=0.5, rate_hz=FS, sensor_models=noisy, sensor_seed=3)
    assert clean.meta["sensor_models"] is None
    assert a.meta["sensor_models"] == {"seed": 3, "models": {"body.z.vel": {"noise_density": 1e-3, "bias": 0.0,
                                                                            "quantisation": 0.0}}}
    np.testing.assert_array_equal(a.outputs, b.outputs)
    # the command is -c times the noisy reading of the previous sample: recover the noise
    force = a.input("actuator.suspension.force")
    noise = -force[1:] / 2500.0 - a.output("body.z.vel")[:-1]
    assert np.std(noise) == pytest.approx(1e-3 * math.sqrt(FS / 2), rel=0.1)
