"""Semi-active dampers: F = -c(t) v, c_min <= c <= c_max, enforced by the plant."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ride_controller.loader import build_controller, load_controller
from ride_road import build_road
from ride_sim.core.engine import simulate, simulate_batch
from ride_sim.core.errors import ConfigError
from ride_sim.core.model import load_model

RATE_HZ = 1000.0
C_MIN, C_MAX = 300.0, 3000.0
ROAD = {"type": "iso8608", "class": "C", "seed": 3, "fade_in_m": 5.0, "speed_m_s": 20.0}


def semi_model(tau_s: float = 0.0):
    return load_model("quarter_car_2dof", {
        "actuators.suspension.semi_active": {"c_min_n_s_m": C_MIN, "c_max_n_s_m": C_MAX, "response_time_s": tau_s},
        "actuators.suspension.rate_limit_n_s": 1e12, "actuators.suspension.force_limit_n": 1e9})


def run(model, controller, duration_s=2.0, delay=1):
    return simulate(model, build_road(ROAD), controller, duration_s=duration_s, rate_hz=RATE_HZ,
                    actuator_delay_steps=delay)


def test_damper_power_is_never_negative_and_infeasible_commands_are_clipped_and_counted():
    """An active skyhook command (it asks for power about half the time) through the damper:
    the damper's power -F v is >= 0 at every sample, c stays in range, commands it could give
    are given exactly and the others are clipped and counted."""
    model = semi_model()
    ctl = load_controller("skyhook", model, RATE_HZ)
    res = run(model, ctl)
    force = res.output("actuator.suspension.force")
    v = res.output("actuator.suspension.stroke_rate")
    power = -force * v
    assert power.min() >= 0.0
    assert np.any(power > 0.0)
    moving = np.abs(v) > 1e-6
    c = -force[moving] / v[moving]
    assert c.min() >= C_MIN * (1 - 1e-12) and c.max() <= C_MAX * (1 + 1e-12)
    # the command (skyhook, delay 1) against what the damper gave: feasible ones exactly
    body_v = res.output("body.z.vel")
    command = np.concatenate([[0.0], -2500.0 * body_v[:-1]])
    wanted = np.full(command.shape, np.nan)
    wanted[moving] = -command[moving] / v[moving]
    feasible = moving & (wanted >= C_MIN) & (wanted <= C_MAX)
    assert feasible.sum() > 100 and (~feasible & moving).sum() > 100
    np.testing.assert_allclose(force[feasible], command[feasible], rtol=1e-9, atol=1e-9)
    wanted_all = np.divide(-command, v, out=np.full(v.shape, np.nan), where=v != 0)
    # clipped: beyond the range while moving (a zero command too: c_min v is the least it gives),
    # or any force asked of a damper at rest
    clipped = np.where(v != 0, ~((wanted_all >= C_MIN) & (wanted_all <= C_MAX)), command != 0)
    assert res.meta["semi_active_clipped"] == int(clipped.sum())
    # the recorded input that acted is the damper's force
    np.testing.assert_allclose(res.input("actuator.suspension.force"), force, rtol=1e-12, atol=1e-12)


def test_damper_with_one_coefficient_is_the_passive_car_with_that_much_more_damping():
    """c_min = c_max = c and a command always beyond it (F = -1e7 v, no delay, clipped every
    sample): the run equals the passive model whose suspension damper has 475 + c N s/m."""
    model = load_model("quarter_car_2dof", {
        "actuators.suspension.semi_active": {"c_min_n_s_m": C_MAX, "c_max_n_s_m": C_MAX, "response_time_s": 0.0},
        "actuators.suspension.rate_limit_n_s": 1e12, "actuators.suspension.force_limit_n": 1e9})
    ctl = build_controller({"name": "hard", "type": "pid", "loops": {"v": {
        "measure": "actuator.suspension.stroke_rate", "gains": {"p": 1e7, "i": 0.0, "d": 0.0},
        "actuators": "suspension"}}}, model, RATE_HZ, actuator_delay_steps=0, check_stability=False)
    res = run(model, ctl, delay=0)
    passive = load_model("quarter_car_2dof", {"links.suspension.damping_n_s_m": 475.0 + C_MAX})
    ref = run(passive, None)
    z = ref.output("body.z.acc")
    np.testing.assert_allclose(res.output("body.z.acc"), z, rtol=0, atol=1e-9 * np.abs(z).max())


def test_response_time_is_a_first_order_lag_of_c():
    """From c_min, a constant demand of c_max: c_k = c_max + (c_min - c_max) exp(-k dt / tau)."""
    tau = 0.01
    model = semi_model(tau)
    ctl = build_controller({"name": "hard", "type": "pid", "loops": {"v": {
        "measure": "actuator.suspension.stroke_rate", "gains": {"p": 1e7, "i": 0.0, "d": 0.0},
        "actuators": "suspension"}}}, model, RATE_HZ, actuator_delay_steps=0, check_stability=False)
    res = run(model, ctl, duration_s=1.5, delay=0)
    force = res.output("actuator.suspension.force")
    v = res.output("actuator.suspension.stroke_rate")
    k0 = int(np.flatnonzero(v)[0])  # before it the damper does not move and keeps c_min
    k = np.arange(force.size)
    moving = (np.abs(v) > 1e-4) & (k >= k0)
    c_expected = C_MAX + (C_MIN - C_MAX) * np.exp(-(k - k0 + 1) / RATE_HZ / tau)
    assert moving[k0:k0 + 20].sum() >= 10  # the lag is seen while it acts
    np.testing.assert_allclose(-force[moving] / v[moving], c_expected[moving], rtol=1e-9)


def test_batch_refuses_a_semi_active_model():
    model = semi_model()
    with pytest.raises(ConfigError, match="semi-active damper.*not linear"):
        simulate_batch(model, build_road(ROAD), 1, duration_s=0.1, rate_hz=RATE_HZ)


def test_bad_range_is_one_line():
    with pytest.raises(ConfigError, match="c_max_n_s_m.*must be >= c_min_n_s_m"):
        load_model("quarter_car_2dof", {"actuators.suspension.semi_active": {
            "c_min_n_s_m": 5000.0, "c_max_n_s_m": 1000.0, "response_time_s": 0.0}})
    assert math.isfinite(C_MAX)


def test_semi_active_skyhook_is_karnopps_clipped_law():
    """skyhook_semi_active with no delay and no response time: F_k = -clip(c_sky v_body / v,
    c_min, c_max) v at every sample (closed form), so the plant has nothing left to clip."""
    model = semi_model()
    ctl = load_controller("skyhook_semi_active", model, RATE_HZ, actuator_delay_steps=0)
    res = run(model, ctl, delay=0)
    v = res.output("actuator.suspension.stroke_rate")
    vb = res.output("body.z.vel")
    c = np.clip(np.divide(2500.0 * vb, v, out=np.zeros_like(v), where=v != 0), C_MIN, C_MAX)
    expected = np.where(v != 0, -c * v, 0.0)
    force = res.output("actuator.suspension.force")
    moving = v != 0
    np.testing.assert_allclose(force[moving], expected[moving], rtol=1e-9, atol=1e-12)
    assert res.meta["semi_active_clipped"] == 0
    assert ctl.clipped_samples > 100  # the law asked for power, and the controller clipped it
    assert ctl.spec()["semi_active"] is True


@pytest.mark.parametrize("name", ["skyhook_semi_active", "groundhook_semi_active", "lqr_clipped"])
def test_semi_active_controllers_need_a_semi_active_damper(name):
    ctl = load_controller(name, semi_model(), RATE_HZ)
    assert "actuator.suspension.stroke_rate" in ctl.sensor_names
    with pytest.raises(ConfigError, match="semi_active.*none of the actuators"):
        load_controller(name, load_model("quarter_car_2dof"), RATE_HZ)


# -- the interpolated discretisation (Plant steps a damper of any c without an exponential) ----

def _exact_step(plant, c):
    from ride_sim.core.plant import discretise

    joints = [j for j, _ in plant.modes.semi]
    mats = plant.modes.continuous(plant.mode, tuple(zip(joints, c)))
    return np.hstack(discretise(mats.A, mats.B, plant.dt))


@pytest.mark.parametrize("name, dampers", [("quarter_car", ["suspension"]), ("half_car", ["front", "rear"])])
def test_the_interpolated_discretisation_equals_the_matrix_exponential_anywhere_in_range(name, dampers):
    from ride_sim.core.plant import Plant

    model = load_model(name, {f"actuators.{d}.semi_active": "cdc" for d in dampers})
    plant = Plant(model, RATE_HZ)
    fit = plant.modes.damped_fit(plant.mode, plant.dt)
    assert fit is not None and fit.ok and fit.max_error <= fit.TOL
    rng = np.random.default_rng(7)
    lo, hi = fit.lo, fit.hi
    for c in [lo, hi] + [lo + (hi - lo) * rng.random(len(dampers)) for _ in range(40)]:
        want = _exact_step(plant, [float(v) for v in c])
        got = fit([float(v) for v in c])
        scale = np.abs(want).max(axis=0)
        assert np.max(np.abs(got - want) / np.where(scale > 0, scale, 1.0)) < 1e-12


def test_a_run_on_the_interpolant_equals_one_with_an_exponential_every_step(monkeypatch):
    from ride_sim.core.plant import Plant

    model = load_model("quarter_car", {"actuators.suspension.semi_active": "cdc"})
    j = model.input_index("actuator.suspension.force")
    road = build_road(ROAD)

    # 1 s: the commands (periods of 134 and 483 steps) take c over the damper's whole range, from
    # its minimum to within 1 % of its maximum, and clip it, in each plant (asserted)
    steps = 1000
    z_all, vz_all = road.sample(np.arange(steps) / RATE_HZ, model.contacts)
    semi = next(a.semi_active for a in model.actuators if a.name == "suspension")

    def outputs(plant):
        u = np.zeros(plant.n_input)
        ys, cs = [], []
        for k in range(steps):
            u[:2 * len(model.contacts)] = np.concatenate([z_all[:, k], vz_all[:, k]])
            u[j] = 2000.0 * math.sin(0.013 * k) - 800.0 * math.cos(0.047 * k)
            ys.append(plant.step(u).copy())
            cs.append(float(plant.actuators.c_now[0]))
        assert min(cs) == semi.c_min_n_s_m and max(cs) > 0.99 * semi.c_max_n_s_m, (min(cs), max(cs))
        return np.array(ys)

    fast = Plant(model, RATE_HZ)
    y_fast = outputs(fast)
    assert fast.modes._damped_fits and all(f is not None for f in fast.modes._damped_fits.values())
    exact = Plant(model, RATE_HZ)
    monkeypatch.setattr(exact.modes, "damped_fit", lambda mode, dt: None)
    y_exact = outputs(exact)
    assert fast.semi_active_clipped == exact.semi_active_clipped > 0
    scale = np.abs(y_exact).max(axis=0)
    assert np.max(np.abs(y_fast - y_exact) / np.where(scale > 0, scale, 1.0)) < 1e-10


def test_four_dampers_are_stepped_with_the_exponential():
    from ride_sim.core.plant import Plant

    corners = ["front_left", "front_right", "rear_left", "rear_right"]
    plant = Plant(load_model("full_car", {f"actuators.{d}.semi_active": "cdc" for d in corners}), RATE_HZ)
    plant.step(np.zeros(plant.n_input))
    assert plant.modes.damped_fit(plant.mode, plant.dt) is None
