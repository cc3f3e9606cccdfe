"""The discrete plant against closed forms and an independent ODE integration."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ride_sim.core.model import build_model, load_model
from ride_sim.core.plant import Plant

M, K, C = 12.0, 4800.0, 30.0  # 1-DOF: 3.18 Hz, zeta 0.0625


def one_dof():
    return build_model({
        "contacts": {"c": {}},
        "bodies": {"mass": {"mass_kg": M}},
        "links": {"spring": {"kind": "tyre", "lower": "road.c", "upper": "mass", "stiffness_n_m": K,
                             "damping_n_s_m": C}},
    }, source="one_dof")


def damped_closed_form(t, x0):
    """Free response of m x'' + c x' + k x = 0 from x(0) = x0, x'(0) = 0."""
    wn = np.sqrt(K / M)
    zeta = C / (2 * np.sqrt(K * M))
    wd = wn * np.sqrt(1 - zeta**2)
    return x0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t))


def test_one_dof_free_response_is_exact():
    plant = Plant(one_dof(), 500.0)
    x0 = 0.01
    plant.reset(np.array([x0, 0.0]))
    t = np.arange(2000) / 500.0
    pos = plant.model.output_index("mass.z.pos")
    got = np.array([plant.step(np.zeros(2))[pos] for _ in t])
    np.testing.assert_allclose(got, damped_closed_form(t, x0), rtol=0, atol=1e-12)


def test_one_dof_step_response_is_exact():
    # Road displacement step h with zero road velocity: m x'' + c x' + k x = k h.
    plant = Plant(one_dof(), 1000.0)
    h = 0.02
    t = np.arange(3000) / 1000.0
    pos = plant.model.output_index("mass.z.pos")
    got = np.array([plant.step(np.array([h, 0.0]))[pos] for _ in t])
    expected = h - damped_closed_form(t, h)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", ["quarter_car", "half_car", "full_car", "quarter_car_boileau_rakheja"])
def test_energy_never_grows_in_passive_free_response(name):
    model = load_model(name)
    plant = Plant(model, 1000.0)
    rng = np.random.default_rng(3)
    n = model.n_dof
    plant.reset(np.concatenate([rng.normal(0, 0.01, n), rng.normal(0, 0.1, n)]))
    zero = np.zeros(plant.n_input)
    energies = []
    for _ in range(4000):
        x = plant.state
        q, v = x[:n], x[n:]
        energies.append(0.5 * v @ model.M @ v + 0.5 * q @ model.K @ q)
        plant.step(zero)
    energies = np.array(energies)
    assert np.all(np.diff(energies) <= 1e-12 * energies[0])
    assert energies[-1] < 0.5 * energies[0]  # and it does dissipate


def zoh_input(model, t):
    """A smooth road input (z, vz consistent) for every contact, as a function of time."""
    omega = 2 * np.pi * 2.3
    z = 0.01 * np.sin(omega * t) + 0.004 * np.sin(3.1 * omega * t)
    vz = 0.01 * omega * np.cos(omega * t) + 0.004 * 3.1 * omega * np.cos(3.1 * omega * t)
    u = np.zeros(len(model.input_names))
    for c in model.contacts:
        u[model.input_names.index(f"road.{c.name}.z")] = z
        u[model.input_names.index(f"road.{c.name}.vz")] = vz
    return u


@pytest.mark.parametrize("name", ["quarter_car", "half_car"])
def test_zoh_plant_matches_fine_rk45(name):
    model = load_model(name)
    rate = 1000.0
    dt = 1.0 / rate
    plant = Plant(model, rate)
    A, B, _, _ = model.state_space()
    n_steps = 800
    held = [zoh_input(model, k * dt) for k in range(n_steps)]
    states = []
    for u in held:
        states.append(plant.state.copy())
        plant.step(u)
    states.append(plant.state.copy())
    # Independent: RK45 over each hold interval with the same held input.
    x = np.zeros(2 * model.n_dof)
    worst = 0.0
    scale = np.abs(np.array(states)).max(axis=0) + 1e-30
    for k, u in enumerate(held):
        sol = solve_ivp(lambda _t, y, u=u: A @ y + B @ u, (0.0, dt), x, method="RK45", rtol=1e-11, atol=1e-14)
        x = sol.y[:, -1]
        worst = max(worst, float(np.max(np.abs(x - states[k + 1]) / scale)))
    assert worst < 1e-6
    # Against the continuous input the hold costs O(dt): still close at 1 kHz.
    sol = solve_ivp(lambda t, y: A @ y + B @ zoh_input(model, t), (0.0, n_steps * dt), np.zeros(2 * model.n_dof),
                    method="RK45", rtol=1e-10, atol=1e-13, t_eval=np.arange(n_steps + 1) * dt)
    body = model.dof_names.index("body.z")
    err = np.abs(sol.y[body] - np.array(states)[:, body]).max() / np.abs(sol.y[body]).max()
    assert err < 0.01


def test_snapshot_restore_resumes_exactly():
    model = load_model("quarter_car")
    plant = Plant(model, 1000.0)
    u = zoh_input(model, 0.1)
    for _ in range(50):
        plant.step(u)
    snap = plant.snapshot()
    first = [plant.step(u).copy() for _ in range(20)]
    plant.restore(snap)
    again = [plant.step(u).copy() for _ in range(20)]
    np.testing.assert_array_equal(first, again)


def test_actuator_force_and_rate_limits():
    model = load_model("quarter_car_2dof")
    plant = Plant(model, 1000.0)
    col = model.input_names.index("actuator.suspension.force")
    out = model.output_index("actuator.suspension.force")
    u = np.zeros(plant.n_input)
    u[col] = 1e6
    forces = []
    for _ in range(20):
        forces.append(plant.step(u)[out])
    # rate limit 300 kN/s -> 300 N per 1 ms sample, until the 3 kN force limit
    np.testing.assert_allclose(forces[:10], 300.0 * np.arange(1, 11))
    assert max(forces) == 3000.0
    assert plant.limited_samples == 20


def test_one_actuator_limits_follow_the_written_rule_exactly():
    """The force and rate limits of one actuator (run on Python floats) against the rule written
    out: F_k = clip(command_k, max(F_{k-1} - r dt, -F_max), min(F_{k-1} + r dt, F_max))."""
    model = load_model("quarter_car_2dof")
    plant = Plant(model, 1000.0)
    col = model.input_names.index("actuator.suspension.force")
    out = model.output_index("actuator.suspension.force")
    commands = np.random.default_rng(3).normal(0.0, 2500.0, 400)
    u = np.zeros(plant.n_input)
    got, expected, limited, previous = [], [], 0, 0.0
    for c in commands:
        u[col] = c
        got.append(plant.step(u)[out])
        lo, hi = max(previous - 300.0, -3000.0), min(previous + 300.0, 3000.0)
        outside = c < lo or c > hi
        limited += outside
        previous = min(max(c, lo), hi) if outside else c
        expected.append(previous)
    np.testing.assert_array_equal(got, expected)
    assert 100 < limited < 400
    assert plant.limited_samples == limited


def test_limits_of_several_actuators_follow_the_written_rule_exactly():
    """The same rule for each actuator of a model with two (suspension and seat), each against
    its own limits, and one limited sample counted for a step in which any of them is clamped.
    ``outputs`` (the sensors read before a command, no step) limits the same way and neither
    counts nor remembers anything."""
    model = load_model("quarter_car")
    plant = Plant(model, 1000.0)
    names = [a.name for a in model.actuators]
    assert len(names) >= 2
    cols = [model.input_names.index(f"actuator.{n}.force") for n in names]
    outs = [model.output_index(f"actuator.{n}.force") for n in names]
    steps = [a.rate_limit_n_s / 1000.0 for a in model.actuators]
    limits = [a.force_limit_n for a in model.actuators]
    commands = np.random.default_rng(4).normal(0.0, 1.0, (400, len(names))) * np.array(limits)
    u = np.zeros(plant.n_input)
    previous = [0.0] * len(names)
    limited = 0
    for row in commands:
        u[cols] = row
        peek = plant.outputs(u)[outs]
        got = plant.step(u)[outs]
        any_outside = False
        for i, c in enumerate(row):
            lo, hi = max(previous[i] - steps[i], -limits[i]), min(previous[i] + steps[i], limits[i])
            outside = c < lo or c > hi
            any_outside = any_outside or outside
            previous[i] = min(max(c, lo), hi) if outside else c
        limited += any_outside
        np.testing.assert_array_equal(got, previous)
        np.testing.assert_array_equal(peek, previous)
    assert 50 < limited < 400
    assert plant.limited_samples == limited


def big_bump_run(model, plant, amplitude, rate=2000.0, duration=1.2):
    t = np.arange(int(duration * rate)) / rate
    length, speed, start = 0.5, 15.0, 0.1
    w = np.pi * speed / length
    on = (t >= start) & (t <= start + length / speed)
    z = np.where(on, amplitude * np.sin(w * (t - start)), 0.0)
    vz = np.where(on, amplitude * w * np.cos(w * (t - start)), 0.0)
    ys = []
    for k in range(t.size):
        u = np.zeros(plant.n_input)
        u[0], u[1] = z[k], vz[k]
        ys.append(plant.step(u).copy())
    return t, z, vz, np.array(ys)


def test_tyre_lift_off_never_pulls_and_matches_independent_integration():
    model = load_model("quarter_car_2dof")
    rate = 2000.0
    plant = Plant(model, rate, tyre_lift_off=True)
    t, z, vz, ys = big_bump_run(model, plant, 0.08, rate)
    static = model.static_tyre_load_n("tyre")
    total = static + ys[:, model.output_index("tyre.force")]
    assert total.min() >= -1e-9 and (total <= 1e-9).sum() > 10  # it did lift off, and never pulled
    linear = Plant(model, rate)
    _, _, _, ys_lin = big_bump_run(model, linear, 0.08, rate)
    assert (static + ys_lin[:, model.output_index("tyre.force")]).min() < -0.5 * static  # linear would pull

    body = integrate_quarter_car(t, z, vz, rate, static_load=static)
    got = ys[:, model.output_index("body.z.pos")]
    assert np.abs(got - body[:, 1]).max() < 2e-3 * np.abs(body[:, 1]).max()


def integrate_quarter_car(t, z, vz, rate, *, static_load=None, stop=None):
    """The 2-DOF quarter car's nonlinear ODE integrated directly (RK45, small max step).

    static_load: tyre force law max(0, static + dynamic); stop: (compression clearance,
    rebound clearance, stiffness) of the stops on the suspension deflection x2 - x1."""
    m1, m2, k1, c1, k2, c2 = 60.0, 375.0, 200000.0, 7.0, 15000.0, 475.0
    dt = 1.0 / rate

    def rhs(tt, y):
        k = min(int(tt / dt + 1e-9), t.size - 1)
        x1, x2, v1, v2 = y
        tyre = k1 * (z[k] - x1) + c1 * (vz[k] - v1)
        if static_load is not None:
            tyre = max(0.0, static_load + tyre) - static_load
        susp = k2 * (x1 - x2) + c2 * (v1 - v2)
        if stop is not None and (x2 - x1) < -stop[0]:
            susp += stop[2] * (-(x2 - x1) - stop[0])
        if stop is not None and (x2 - x1) > stop[1]:
            susp -= stop[2] * ((x2 - x1) - stop[1])
        return [v1, v2, (tyre - susp) / m1, susp / m2]

    y = np.zeros(4)
    states = []
    for k in range(t.size):
        states.append(y.copy())
        y = solve_ivp(rhs, (k * dt, (k + 1) * dt), y, method="RK45", rtol=1e-9, atol=1e-12,
                      max_step=dt / 8).y[:, -1]
    return np.array(states)


def test_bump_stop_limits_compression():
    model = load_model("quarter_car_2dof")
    free = Plant(model, 2000.0)
    stopped = Plant(model, 2000.0, bump_stops=True)
    _, _, _, y_free = big_bump_run(model, free, 0.12)
    t, z, vz, y_stop = big_bump_run(model, stopped, 0.12)
    d = model.output_index("suspension.deflection")
    clearance = 0.08
    beyond_free = -y_free[:, d].min() - clearance
    beyond_stop = -y_stop[:, d].min() - clearance
    assert beyond_free > 0.02  # the bump drives the suspension through its clearance
    assert beyond_stop < 0.85 * beyond_free  # the stop resists (tyre compliance limits how much)
    assert stopped.mode_changes >= 2
    states = integrate_quarter_car(t, z, vz, 2000.0, stop=(clearance, 0.10, 500000.0))
    np.testing.assert_allclose(y_stop[:, d], states[:, 1] - states[:, 0], rtol=0, atol=2e-3 * clearance)
    # below the clearance the stop changes nothing
    small_free = Plant(model, 2000.0)
    small_stop = Plant(model, 2000.0, bump_stops=True)
    _, _, _, a = big_bump_run(model, small_free, 0.01)
    _, _, _, b = big_bump_run(model, small_stop, 0.01)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
