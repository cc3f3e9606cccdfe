"""Discrete PID: hand-written difference equations, closed forms, anti-windup, LTI form, bumpless."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ride_controller.pid import PIDController, PIDGains, PIDLoop

DT = 0.01


def one_loop(p, i, d, *, tf=0.05, integral="backward_euler", on="measurement", limit=math.inf, rate=math.inf,
             anti_windup="conditional", filter_n=None, reference=0.0):
    loop = PIDLoop("x", {"y": 1.0}, PIDGains(p, i, d), {"a": 1.0}, reference=reference, integral=integral,
                   derivative_filter_s=None if filter_n else tf, derivative_filter_n=filter_n, derivative_on=on)
    return PIDController([loop], rate_hz=1.0 / DT, force_limit_n={"a": limit}, rate_limit_n_s={"a": rate},
                         anti_windup=anti_windup)


def run(ctl, measurements):
    ctl.reset()
    return np.array([ctl.update(np.atleast_1d(m))[0] for m in measurements])


def test_step_response_matches_hand_written_difference_equations():
    kp, ki, kd, tf = 2.0, 3.0, 0.5, 0.05
    m = np.where(np.arange(40) >= 3, 1.0, 0.0)       # measurement steps up at k = 3, so e = -1
    u = run(one_loop(kp, ki, kd, tf=tf), m)
    # By hand: e_k = 0 - m_k; I_k = I_{k-1} + ki dt e_k; the filtered derivative of the
    # (step-invariant) Kd s / (Tf s + 1):  D_k = a D_{k-1} + (kd / tf) (d_k - d_{k-1}), d = -m,
    # a = exp(-dt / tf); u_k = kp e_k + I_k + D_k.
    a = math.exp(-DT / tf)
    I = D = 0.0
    d_prev = -m[0]
    expected = []
    for mk in m:
        e = -mk
        I += ki * DT * e
        D = a * D + (kd / tf) * (-mk - d_prev)
        d_prev = -mk
        expected.append(kp * e + I + D)
    np.testing.assert_allclose(u, expected, rtol=1e-13, atol=1e-13)
    # ... and the closed form after the step: u_k = -kp - ki dt (k - 2) - (kd / tf) a^(k - 3)
    k = np.arange(3, 40)
    np.testing.assert_allclose(u[3:], -kp - ki * DT * (k - 2) - (kd / tf) * a ** (k - 3), rtol=1e-12)
    assert np.all(u[:3] == 0.0)


def test_derivative_on_error_kicks_on_a_reference_step_but_on_measurement_does_not():
    # R = 1 from the start (so the first error is 1, taken as constant before the start),
    # measurement zero: e = 1, no derivative term either way (bumpless start).
    for on in ("error", "measurement"):
        u = run(one_loop(1.0, 0.0, 0.2, tf=0.0, on=on, reference=1.0), np.zeros(5))
        np.testing.assert_allclose(u, 1.0)
    # A measurement step of 0.5 at k = 2 with R = 1: backward difference D = kd (d_k - d_{k-1}) / dt
    m = np.array([0.0, 0.0, 0.5, 0.5, 0.5])
    for on in ("error", "measurement"):
        u = run(one_loop(1.0, 0.0, 0.2, tf=0.0, on=on, reference=1.0), m)
        expected = 1.0 - m + np.array([0, 0, -0.2 * 0.5 / DT, 0, 0])
        np.testing.assert_allclose(u, expected, atol=1e-12)


def test_ramp_response_closed_forms_backward_euler_and_tustin():
    c = 0.7                                           # m_k = c k dt, e_k = -c k dt
    n = 60
    k = np.arange(n)
    m = c * k * DT
    # integral only, backward Euler: I_k = -ki c dt^2 k (k + 1) / 2
    ki = 4.0
    u = run(one_loop(0.0, ki, 0.0), m)
    np.testing.assert_allclose(u, -ki * c * DT ** 2 * k * (k + 1) / 2, rtol=1e-12, atol=1e-15)
    # Tustin integrates a ramp exactly: I_k = -ki c (k dt)^2 / 2
    u = run(one_loop(0.0, ki, 0.0, integral="tustin"), m)
    np.testing.assert_allclose(u, -ki * c * (k * DT) ** 2 / 2, rtol=1e-12, atol=1e-15)
    # filtered derivative: D_k = -(kd / tf) c dt (1 - a^k) / (1 - a), tending to -kd c
    kd, tf = 0.3, 0.02
    a = math.exp(-DT / tf)
    u = run(one_loop(0.0, 0.0, kd, tf=tf), m)
    np.testing.assert_allclose(u, -(kd / tf) * c * DT * (1 - a ** k) / (1 - a), rtol=1e-12, atol=1e-15)
    # its limit is the staircase's sampled value (dt / tf) / (1 - a) kd c, not kd c: the
    # step-invariant filter sees the held ramp, whose value right after each step is above the mean
    assert u[-1] == pytest.approx(-kd * c * (DT / tf) / (1 - a), rel=1e-4)
    # backward difference: exactly -kd c from k = 1
    u = run(one_loop(0.0, 0.0, kd, tf=0.0), m)
    np.testing.assert_allclose(u, np.where(k >= 1, -kd * c, 0.0), rtol=1e-12, atol=1e-15)
    # Td / N filter: Tf = (kd / kp) / N
    u = run(one_loop(1.5, 0.0, kd, filter_n=8.0), m)
    tf = kd / 1.5 / 8.0
    a = math.exp(-DT / tf)
    np.testing.assert_allclose(u, -1.5 * c * k * DT - (kd / tf) * c * DT * (1 - a ** k) / (1 - a), rtol=1e-12)


def test_conditional_integration_stops_the_integrator_in_saturation_and_recovers_at_once():
    limit = 5.0
    kp, ki = 1.0, 10.0
    m = np.concatenate([np.full(200, -10.0), np.full(2500, 1.0)])  # e = +10 (saturates) then e = -1
    results = {}
    for aw in ("conditional", "none", "back_calculation"):
        ctl = one_loop(kp, ki, 0.0, limit=limit, anti_windup=aw)
        ctl.reset()
        u, integ = [], []
        for mk in m:
            u.append(ctl.update(np.array([mk]))[0])
            integ.append(ctl.integrator_n[0])
        results[aw] = (np.array(u), np.array(integ))
    u, integ = results["conditional"]
    assert np.all(u[:200] == limit)
    # In saturation the integrator does not grow at all (each increment pushes further in).
    assert np.all(integ[:200] == 0.0)
    # The moment the error changes sign the output leaves the limit: u = kp e + I = -1 - ki dt.
    assert u[200] == pytest.approx(-kp - ki * DT)
    # Without anti-windup the integrator winds up to ki dt e k and holds the output at the limit
    # until kp e + I < limit:  I_200 = 10 * 0.01 * 10 * 200 = 200, unwinding 0.1 per step.
    u_none, integ_none = results["none"]
    assert integ_none[199] == pytest.approx(ki * DT * 10.0 * 200)
    stuck = int(np.argmax(u_none[200:] < limit))
    expected_stuck = math.ceil((integ_none[199] - limit - kp) / (ki * DT))  # I_200 - 0.1 n - 1 < 5
    assert abs(stuck - expected_stuck) <= 1 and stuck > 1000
    # back-calculation keeps the integrator bounded and recovers within a few tracking times
    u_bc, integ_bc = results["back_calculation"]
    assert np.max(integ_bc[:200]) < 0.05 * integ_none[199]
    assert int(np.argmax(u_bc[200:] < limit)) < 0.05 * stuck


def test_anti_windup_on_a_saturating_loop_removes_the_windup_overshoot():
    # A 1 kg mass, force-limited to 1 N, PID position control to a 1 m setpoint from rest
    # (simulated here by its exact ZOH recursion, one-sample actuator delay like the engine).
    def run_loop(anti_windup):
        loop = PIDLoop("pos", {"y": 1.0}, PIDGains(4.0, 1.0, 3.0), {"a": 1.0}, reference=1.0, derivative_filter_s=0.0)
        ctl = PIDController([loop], rate_hz=100.0, force_limit_n={"a": 1.0}, anti_windup=anti_windup)
        ctl.reset()
        x, v, f = 0.0, 0.0, 0.0
        dt = 0.01
        ys = []
        for _ in range(3000):
            ys.append(x)
            cmd = ctl.update(np.array([x]))[0]
            x, v = x + v * dt + 0.5 * f * dt * dt, v + f * dt
            f = cmd
        return np.array(ys)

    with_aw = run_loop("conditional")
    without = run_loop("none")
    over_aw = with_aw.max() - 1.0
    over_none = without.max() - 1.0
    assert over_none > 0.2                  # windup: a large overshoot
    assert over_aw < 0.5 * over_none        # anti-windup: more than half of it gone
    # and it settles (within 2 cm for good) much earlier
    def settle(y):
        outside = np.nonzero(np.abs(y - 1.0) > 0.02)[0]
        return outside[-1] + 1 if outside.size else 0
    assert settle(with_aw) < 0.8 * settle(without)


def test_rate_limit_is_applied_like_the_plant_does():
    ctl = one_loop(100.0, 0.0, 0.0, rate=50.0)  # 50 N/s -> 0.5 N per sample
    u = run(ctl, np.full(10, -1.0))             # wants +100 N at once
    np.testing.assert_allclose(u, 0.5 * np.arange(1, 11))


def _ss_run(ctl, S):
    A, B, C, D = ctl.linear_state_space()
    x = ctl.linear_initial_state(S[0])
    out = []
    for s in S:
        out.append(C @ x + D @ s)
        x = A @ x + B @ s
    return np.array(out)


@pytest.mark.parametrize("integral,on,tf,n", [("backward_euler", "measurement", 0.03, None),
                                              ("tustin", "error", 0.0, None),
                                              ("tustin", "measurement", None, 5.0)])
def test_linear_state_space_reproduces_update_sample_by_sample(integral, on, tf, n):
    rng = np.random.default_rng(3)
    kw = dict(integral=integral, derivative_on=on, derivative_filter_s=tf, derivative_filter_n=n)
    loops = [PIDLoop("bounce", {"zf": 0.5, "zr": 0.5}, PIDGains(120.0, 40.0, 8.0), {"front": 0.6, "rear": 0.4}, **kw),
             PIDLoop("pitch", {"p": 1.0, "zf": 0.1}, PIDGains(300.0, 0.0, 20.0), {"front": 0.4, "rear": -0.4}, **kw),
             PIDLoop("seat", {"s": 1.0}, PIDGains(0.0, 9.0, 0.0), {"seat": 1.0}, **kw)]
    if n is not None:
        loops[2] = PIDLoop("seat", {"s": 1.0}, PIDGains(2.0, 9.0, 0.0), {"seat": 1.0}, **kw)
    ctl = PIDController(loops, rate_hz=500.0)
    S = rng.normal(size=(400, len(ctl.sensor_names)))          # first sample nonzero on purpose
    ctl.reset()
    got = np.array([ctl.update(s) for s in S])
    np.testing.assert_allclose(_ss_run(ctl, S), got, rtol=1e-10, atol=1e-10)
    # states: an integrator for loops with I, a derivative memory for loops with D
    A = ctl.linear_state_space()[0]
    assert A.shape == (2 + 1 + 1, 2 + 1 + 1)


def test_bumpless_reset_with_forces_and_online_gain_change():
    ctl = one_loop(10.0, 5.0, 1.0)
    ctl.reset(forces=[7.0])
    u0 = ctl.update(np.array([0.3]))[0]
    assert u0 == pytest.approx(7.0)                  # the first output continues the given force
    for _ in range(20):
        ctl.update(np.array([0.3]))
    before = ctl.update(np.array([0.3]))[0]
    ctl.set_gains("x", PIDGains(25.0, 5.0, 1.0))
    after = ctl.update(np.array([0.3]))[0]
    # constant error: without the bumpless correction the output would jump by -15 * 0.3 = -4.5;
    # with it only the integrator's own increment (ki dt e) separates successive outputs
    assert after - before == pytest.approx(5.0 * DT * (-0.3), abs=1e-12)


@pytest.mark.parametrize("anti_windup", ["conditional", "back_calculation", "none"])
@pytest.mark.parametrize("integral, on", [("backward_euler", "measurement"), ("tustin", "error")])
def test_one_loop_float_path_equals_the_array_path_bit_for_bit(anti_windup, integral, on):
    """update() of one loop on one actuator runs on Python floats (_update_one); the array code
    (_update_vector, every other controller) must give the same forces, integrators and
    saturation counts to the last bit: in and out of force and rate saturation, with a preload
    and an online gain change."""
    rng = np.random.default_rng(7)
    m = 0.02 * np.cumsum(rng.normal(0.0, 0.4, 600))
    pair = []
    for use_floats in (True, False):
        ctl = one_loop(40.0, 30.0, 0.5, tf=0.02, integral=integral, on=on, limit=15.0, rate=5000.0,
                       anti_windup=anti_windup, reference=0.3)
        assert ctl._one
        ctl._one = use_floats
        ctl.reset(forces=[3.0])
        out = [ctl.update(np.atleast_1d(x))[0] for x in m[:300]]
        ctl.set_gains(0, PIDGains(25.0, 15.0, 0.2))
        out += [ctl.update(np.atleast_1d(x))[0] for x in m[300:]]
        pair.append((np.array(out), ctl.integrator_n, ctl.saturated_samples))
    (f1, i1, s1), (f2, i2, s2) = pair
    assert 50 < s1 < 550  # the run is in and out of saturation
    assert s1 == s2
    np.testing.assert_array_equal(f1, f2)
    np.testing.assert_array_equal(i1, i2)
