"""Actuator dynamics: the applied force follows the command through a lag that is part of the
exact ZOH plant (its states are plant states)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ride_sim.core.engine import simulate
from ride_sim.core.errors import ConfigError
from ride_sim.core.model import ACTUATOR_PRESETS, load_model
from ride_sim.core.plant import Plant

RATE_HZ = 1000.0
FAST = {"actuators.suspension.rate_limit_n_s": 1e12}  # no slew limit on the command: the lag alone


def step_force(model, command_n: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Applied force and command outputs for a constant command from t = 0 (flat road)."""
    plant = Plant(model, RATE_HZ)
    u = np.zeros(plant.n_input)
    u[model.input_index("actuator.suspension.force")] = command_n
    f_row = model.output_index("actuator.suspension.force")
    c_row = model.output_index("actuator.suspension.command")
    out = np.array([plant.step(u)[[f_row, c_row]] for _ in range(n)])
    return out[:, 0], out[:, 1]


def test_first_order_lag_step_response_is_the_closed_form():
    tau = 0.02
    model = load_model("quarter_car_2dof", {**FAST, "actuators.suspension.dynamics": {"type": "first_order",
                                                                                      "time_constant_s": tau}})
    force, command = step_force(model, 1000.0, 200)
    t = np.arange(200) / RATE_HZ
    np.testing.assert_allclose(force, 1000.0 * (1.0 - np.exp(-t / tau)), rtol=0, atol=1e-9)
    assert np.all(command == 1000.0)
    assert model.state_names[-1] == "actuator.suspension.force"


@pytest.mark.parametrize("preset", sorted(ACTUATOR_PRESETS))
def test_each_preset_steps_as_the_lag_its_source_gives(preset):
    # hydraulic: 1/(1 + s/60) (MathWorks' active suspension example); electromagnetic: a 92 Hz
    # first-order corner (East et al. 2021, docs/HARDWARE_PRESETS.md)
    tau = {"hydraulic": 1.0 / 60.0, "electromagnetic": 1.0 / (2 * math.pi * 92.0)}[preset]
    assert ACTUATOR_PRESETS[preset].kind == "first_order"
    model = load_model("quarter_car_2dof", {**FAST, "actuators.suspension.dynamics": preset})
    force, _ = step_force(model, 1000.0, 200)
    t = np.arange(200) / RATE_HZ
    np.testing.assert_allclose(force, 1000.0 * (1.0 - np.exp(-t / tau)), rtol=0, atol=1e-9)


def test_second_order_step_response_is_the_closed_form():
    bandwidth_hz, zeta = 10.0, 0.7
    w = 2 * math.pi * bandwidth_hz
    dynamics = {"type": "second_order", "bandwidth_hz": bandwidth_hz, "damping_ratio": zeta}
    model = load_model("quarter_car_2dof", {**FAST, "actuators.suspension.dynamics": dynamics})
    force, _ = step_force(model, 500.0, 300)
    t = np.arange(300) / RATE_HZ
    wd = w * math.sqrt(1 - zeta**2)
    closed = 500.0 * (1 - np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)))
    np.testing.assert_allclose(force, closed, rtol=0, atol=1e-9)
    # overshoot of a second-order step: exp(-pi zeta / sqrt(1 - zeta^2)) = 4.6 % at zeta 0.7
    assert force.max() / 500.0 - 1 == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), abs=2e-4)


def test_the_lag_acts_on_the_body_like_the_force_it_applies():
    """The body's acceleration sees the applied (lagged) force, not the command: on a flat road,
    m_body a_body = F_applied - (suspension spring and damper force)."""
    model = load_model("quarter_car_2dof", {**FAST, "actuators.suspension.dynamics": "electromagnetic"})
    plant = Plant(model, RATE_HZ)
    u = np.zeros(plant.n_input)
    u[model.input_index("actuator.suspension.force")] = 800.0
    names = ["body.z.acc", "actuator.suspension.force", "suspension.force"]
    rows = [model.output_index(n) for n in names]
    ys = np.array([plant.step(u)[rows] for _ in range(50)])
    # suspension.force is the compressive dynamic link force: it pushes the body up
    np.testing.assert_allclose(375.0 * ys[:, 0], ys[:, 1] + ys[:, 2], rtol=0, atol=1e-9)
    assert ys[1, 1] == pytest.approx(800.0 * (1 - math.exp(-1e-3 * 2 * math.pi * 92.0)), rel=1e-12)


def test_unknown_preset_is_one_line():
    with pytest.raises(ConfigError, match="unknown preset 'pneumatic'"):
        load_model("quarter_car_2dof", {"actuators.suspension.dynamics": "pneumatic"})


def test_lqr_and_batch_runs_take_the_actuator_states():
    """The LTI path and the per-step engine agree with the lag in the loop (state feedback includes it)."""
    from ride_controller.loader import load_controller
    from ride_road import build_road
    from ride_sim.core.engine import simulate_batch

    second_order = {"type": "second_order", "bandwidth_hz": 10.0, "damping_ratio": 0.7}  # two actuator states
    model = load_model("quarter_car_2dof", {"actuators.suspension.dynamics": second_order})
    ctl = load_controller("lqr", model, RATE_HZ)
    assert "actuator.suspension.force_rate" in ctl.sensor_names
    road = build_road({"type": "haversine_bump", "amplitude_m": 0.02, "length_m": 2.0, "start_m": 2.0})
    ref = simulate(model, road, ctl, duration_s=1.0, rate_hz=RATE_HZ)
    batch = simulate_batch(model, road, 1, duration_s=1.0, rate_hz=RATE_HZ, controller=ctl,
                           outputs=["body.z.acc", "actuator.suspension.force"])
    for name in ("body.z.acc", "actuator.suspension.force"):
        scale = np.abs(ref.output(name)).max()
        assert scale > 0
        assert np.abs(batch.output(name)[0] - ref.output(name)).max() <= 1e-9 * scale


def staircase_lag(t: np.ndarray, levels: list[float], dt: float, tau: float) -> np.ndarray:
    """Closed form: a first-order lag driven by a command that takes ``levels[k]`` from k dt on."""
    steps = np.diff([0.0] + levels)
    return sum(d * np.where(t > k * dt, 1.0 - np.exp(-(t - k * dt) / tau), 0.0) for k, d in enumerate(steps))


def time_to_63_percent(levels: list[float], dt: float, tau: float) -> float:
    import scipy.optimize

    final = levels[-1]
    return scipy.optimize.brentq(lambda t: staircase_lag(np.array([t]), levels, dt, tau)[0] - (1 - math.exp(-1)) * final,
                                 1e-9, 0.1)


@pytest.mark.parametrize("rate_limit, t63_ms", [(3e5, 3.21), (3.1e6, 1.73)])
def test_electromagnetic_step_with_the_slew_limit_takes_the_time_the_docs_state(rate_limit, t63_ms):
    """docs/HARDWARE_PRESETS.md: the 1.73 ms is the lag alone; with the shipped models' command slew
    limit of 3e5 N/s a 1 kN step reaches 63 % after 3.21 ms at 1 kHz (the command rises 300 N a
    sample), with 3.1e6 N/s (F_peak / tau of East et al.'s actuator) at the lag itself."""
    tau = 1.0 / (2 * math.pi * 92.0)
    model = load_model("quarter_car_2dof", {"actuators.suspension.rate_limit_n_s": rate_limit,
                                            "actuators.suspension.dynamics": "electromagnetic"})
    assert model.actuators[0].rate_limit_n_s == rate_limit
    force, command = step_force(model, 1000.0, 30)
    dt = 1.0 / RATE_HZ
    levels = [min(1000.0, rate_limit * dt * (k + 1)) for k in range(30)]
    np.testing.assert_allclose(command, levels, rtol=0, atol=1e-9)  # the slew-limited command
    t = np.arange(30) * dt
    np.testing.assert_allclose(force, staircase_lag(t, levels, dt, tau), rtol=0, atol=1e-9)
    assert time_to_63_percent(levels, dt, tau) * 1e3 == pytest.approx(t63_ms, abs=0.005)


def test_electromagnetic_lag_under_the_shipped_slew_limit_as_a_continuous_ramp():
    """As the loop rate grows the 3e5 N/s command becomes a ramp: 63 % of 1 kN after 3.66 ms."""
    tau = 1.0 / (2 * math.pi * 92.0)
    ramp_s = 1000.0 / 3e5
    # ramp of slope R to F over T, then held: y(t > T) = F - R tau e^(-t/tau) (e^(T/tau) - 1)
    t63 = -tau * math.log((1 - (1 - math.exp(-1))) * 1000.0 / (3e5 * tau * (math.exp(ramp_s / tau) - 1)))
    assert t63 * 1e3 == pytest.approx(3.66, abs=0.005)
    dt = 1e-6
    levels = [min(1000.0, 3e5 * dt * (k + 1)) for k in range(int(ramp_s / dt) + 2)]
    assert time_to_63_percent(levels, dt, tau) == pytest.approx(t63, rel=1e-3)
