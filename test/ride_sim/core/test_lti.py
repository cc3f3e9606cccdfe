"""The LTI fast path equals the per-step loop (passive and closed loop, with delays)."""

from __future__ import annotations

import numpy as np
import pytest

from ride_sim.core.comparison import max_relative_error
from ride_sim.core.engine import LoopStepper, road_inputs, simulate, time_vector
from ride_sim.core.lti import closed_loop
from ride_sim.core.model import load_model
from ride_sim.core.plant import Plant


class SmoothRoad:
    """Two sines and a bump on every contact, delayed by contact position (test-only road)."""

    description = "test road"

    def __init__(self, speed=15.0):
        self.speed = speed

    def sample(self, t, contacts, hold_s=None):  # (the Road protocol; no jumps)
        lead = max(c.x_m for c in contacts)
        z, vz = [], []
        for c in contacts:
            tt = t - (lead - c.x_m) / self.speed
            w1, w2 = 2 * np.pi * 1.3, 2 * np.pi * 7.1
            z.append(0.01 * np.sin(w1 * tt) + 0.002 * np.sin(w2 * tt))
            vz.append(0.01 * w1 * np.cos(w1 * tt) + 0.002 * w2 * np.cos(w2 * tt))
        return np.array(z), np.array(vz)


class FilteredPD:
    """A linear controller with internal state (test-only): F = -(kp s + kd * filtered ds/dt)."""

    def __init__(self, sensor, actuator, kp, kd, rate, tau=0.005):
        self.name = "test_pd"
        self.sensor_names = (sensor,)
        self.actuator_names = (actuator,)
        self.kp, self.kd = kp, kd
        self.alpha = np.exp(-1.0 / (rate * tau))
        self.rate = rate
        self.reset()

    def reset(self):
        self.filtered = 0.0
        self.previous = 0.0

    def update(self, sensors):
        s = float(sensors[0])
        derivative = (s - self.previous) * self.rate
        self.previous = s
        self.filtered = self.alpha * self.filtered + (1 - self.alpha) * derivative
        return np.array([-(self.kp * s + self.kd * self.filtered)])

    def linear_state_space(self):
        # states: [filtered, previous]; input s
        a, r = self.alpha, self.rate
        A = np.array([[a, -(1 - a) * r], [0.0, 0.0]])
        B = np.array([[(1 - a) * r], [1.0]])
        C = np.array([[-self.kd * a, self.kd * (1 - a) * r]])
        D = np.array([[-(self.kp + self.kd * (1 - a) * r)]])
        return A, B, C, D


@pytest.mark.parametrize("name", ["quarter_car", "half_car", "full_car"])
def test_passive_lti_equals_per_step(name):
    model = load_model(name)
    road = SmoothRoad()
    ref = simulate(model, road, duration_s=2.0, rate_hz=1000.0)
    system = closed_loop(model, 1000.0)
    y = system.simulate(road_inputs(model, road, ref.t_s))
    assert max_relative_error(model, y, ref.outputs) < 1e-9


@pytest.mark.parametrize("delay", [1, 3])
def test_closed_loop_lti_equals_per_step(delay):
    model = load_model("quarter_car")
    rate = 1000.0
    road = SmoothRoad()
    ctrl = FilteredPD("body.z.vel", "suspension", kp=0.0, kd=800.0, rate=rate)
    ref = simulate(model, road, ctrl, duration_s=2.0, rate_hz=rate, actuator_delay_steps=delay)
    assert ref.meta["limited_samples"] == 0
    system = closed_loop(model, rate, controller_ss=ctrl.linear_state_space(),
                         sensor_cols=[model.output_index("body.z.vel")],
                         actuator_cols=[model.input_index("actuator.suspension.force")], delay_steps=delay)
    y = system.simulate(road_inputs(model, road, ref.t_s))
    # Both sides round off every step, and the loop's slowest mode (|lambda| = 0.9998, about
    # 5,000 steps) carries the errors over the whole run, amplified by the modal basis's condition
    # number (338 with delay 1, 1122 with 3): about eps x cond x steps, whose size depends on the
    # host's BLAS kernels (1.27e-9 with delay 3 on an AVX2 host, under 1e-9 with AVX-512). The
    # bound is that estimate with a margin of 10; it stays below 1e-8.
    bound = 10 * np.finfo(float).eps * system.condition * ref.t_s.size
    assert bound < 1e-8
    assert max_relative_error(model, y, ref.outputs) < max(1e-9, bound)
    # the controller did something (the comparison can fail)
    passive = simulate(model, road, duration_s=2.0, rate_hz=rate)
    body = model.output_index("body.z.acc")
    assert abs(np.std(passive.outputs[:, body]) - np.std(ref.outputs[:, body])) > 0.01 * np.std(passive.outputs[:, body])


def test_batch_axis_is_independent_realisations():
    model = load_model("quarter_car")
    system = closed_loop(model, 500.0)
    t = time_vector(1.0, 500.0)
    roads = [SmoothRoad(speed) for speed in (10.0, 20.0, 30.0)]
    u = np.stack([road_inputs(model, r, t) for r in roads])
    batch = system.simulate(u, outputs=[model.output_index("head.z.acc")], chunk=2)
    for i, r in enumerate(roads):
        one = simulate(model, r, duration_s=1.0, rate_hz=500.0).output("head.z.acc")
        np.testing.assert_allclose(batch[i, :, 0], one, rtol=0, atol=1e-9 * np.abs(one).max())


def test_loop_stepper_delays_commands():
    model = load_model("quarter_car_2dof")
    plant = Plant(model, 1000.0)

    class Echo:
        name = "echo"
        sensor_names = ("body.z.pos",)
        actuator_names = ("suspension",)
        calls = 0

        def reset(self):
            pass

        def update(self, s):
            Echo.calls += 1
            return np.array([float(Echo.calls)])

    stepper = LoopStepper(plant, [model.input_index("actuator.suspension.force")],
                          [model.output_index("body.z.pos")], Echo(), actuator_delay_steps=2)
    applied = [stepper.step(np.zeros(plant.n_input))[model.output_index("actuator.suspension.force")] for _ in range(5)]
    assert applied == [0.0, 0.0, 1.0, 2.0, 3.0]


def test_first_order_section_in_place_equals_scipy_sosfilt():
    """The in-place call behind the fast path is scipy's sosfilt loop: equal bit for bit, real and complex."""
    import scipy.signal

    from ride_sim.core import lti

    rng = np.random.default_rng(3)
    for lam, dtype in ((0.93, float), (0.9 + 0.2j, complex)):
        x = rng.standard_normal((3, 500)).astype(dtype)
        if dtype is complex:
            x += 1j * rng.standard_normal((3, 500))
        sos = np.array([[0.0, 1.0, 0.0, 1.0, -lam, 0.0]], dtype=dtype)
        expected = scipy.signal.sosfilt(sos, x, axis=-1)
        # and the recursion itself: z[k+1] = lam z[k] + x[k], z[0] = 0
        direct = np.zeros_like(x)
        for k in range(1, x.shape[1]):
            direct[:, k] = lam * direct[:, k - 1] + x[:, k - 1]
        for fn in (lti._first_order, lti._first_order_public):
            y = x.copy()
            fn(sos, y)
            np.testing.assert_array_equal(y, expected)
        np.testing.assert_allclose(expected, direct, rtol=1e-12, atol=1e-12)


def test_output_selection_equals_the_full_output():
    model = load_model("half_car")
    system = closed_loop(model, 500.0)
    u = road_inputs(model, SmoothRoad(), time_vector(1.0, 500.0))
    full = system.simulate(u)
    rows = [model.output_index("head.z.acc"), 0, model.output_index("seat.z.acc")]
    for _ in range(2):  # the second call uses the kept plan
        np.testing.assert_allclose(system.simulate(u, outputs=rows), full[:, rows], rtol=0, atol=1e-12 * np.abs(full).max())


@pytest.mark.parametrize("block", [1, 3, 4, 7])
@pytest.mark.parametrize("n_samples", [1, 5, 1001])
def test_block_form_equals_the_per_sample_recursion_for_any_block_and_length(monkeypatch, block, n_samples):
    """Any block length, and a sample count that is not a multiple of it, give the same outputs
    as a direct x[k+1] = A x[k] + B u[k] loop (an independent computation), batch axis included.
    Each output is compared on its scale over the whole (long) input: a few samples of it are too
    short to set one."""
    from ride_sim.core import lti

    monkeypatch.setattr(lti, "_BLOCK", block)
    model = load_model("quarter_car")
    system = closed_loop(model, 1000.0)
    u_long = road_inputs(model, SmoothRoad(), time_vector(2.0, 1000.0))
    u = np.stack([u_long[:n_samples], u_long[500:500 + n_samples]])
    got = system.simulate(u)
    assert got.shape == (2, n_samples, system.C.shape[0])

    def direct(inputs):
        x = np.zeros(system.A.shape[0])
        y = np.empty((inputs.shape[0], system.C.shape[0]))
        for k in range(inputs.shape[0]):
            y[k] = system.C @ x + system.D @ inputs[k]
            x = system.A @ x + system.B @ inputs[k]
        return y

    from ride_sim.core.comparison import output_scales

    scales = output_scales(model, direct(u_long))
    for r in range(2):
        assert np.max(np.abs(got[r] - direct(u[r])) / scales) < 1e-9
