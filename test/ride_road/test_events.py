"""Deterministic roads: exact extent and peak, analytic rate against finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ride_road import Contact, build_road
from ride_sim.core.errors import ConfigError

LEAD = [Contact("wheel")]


def profile_on(spec, d):
    """z and dz/dd of a road under one contact at distances d (speed 1 m/s so t = d)."""
    road = build_road({**spec, "speed_m_s": 1.0})
    z, zdot = road.sample(d, LEAD)
    return z[0], zdot[0]


BUMPS = [
    ({"type": "half_sine_bump", "amplitude_m": 0.05, "length_m": 1.0, "start_m": 10.0}, 10.0, 11.0, 0.05),
    ({"type": "haversine_bump", "amplitude_m": 0.08, "length_m": 2.5, "start_m": 3.0}, 3.0, 5.5, 0.08),
    ({"type": "pothole", "depth_m": 0.04, "length_m": 0.6, "start_m": 7.0}, 7.0, 7.6, -0.04),
    ({"type": "pothole", "depth_m": 0.04, "length_m": 0.6, "start_m": 7.0, "shape": "flat",
      "edge_length_m": 0.1}, 7.0, 7.6, -0.04),
]


@pytest.mark.parametrize("spec, begin, end, peak", BUMPS)
def test_bump_is_exactly_zero_outside_and_reaches_its_peak(spec, begin, end, peak):
    d = np.concatenate([np.linspace(begin - 5.0, begin, 501), np.linspace(end, end + 5.0, 501)])
    z, zdot = profile_on(spec, d)
    assert np.all(z == 0.0), "not exactly zero outside the extent (ends included)"
    # the slope is zero off the closed extent; the half-sine bump's edges carry its own slope
    # (+-A pi / l: see test_half_sine_bump_velocity_samples_sum_to_its_net_rise)
    assert np.all(zdot[d < begin] == 0.0) and np.all(zdot[d > end] == 0.0)
    inside = np.linspace(begin, end, 100001)[1:-1]
    z, _ = profile_on(spec, inside)
    extreme = z.max() if peak > 0 else z.min()
    assert extreme == pytest.approx(peak, rel=1e-9)
    assert np.all(np.abs(z) <= abs(peak))
    middle, _ = profile_on(spec, np.array([0.5 * (begin + end)]))
    assert middle[0] == pytest.approx(peak, rel=1e-12)


def test_seed_bump_closed_form_in_time():
    """s = A sin(pi V t / l) for the lead wheel, starting at start_m / V; omega = pi V / l."""
    road = build_road({"type": "half_sine_bump", "amplitude_m": 0.05, "length_m": 1.0, "start_m": 10.0,
                       "speed_m_s": 20.0})
    t = np.linspace(0.5, 0.55, 1001)[:-1]
    z, zdot = road.sample(t, LEAD)
    omega = math.pi * 20.0 / 1.0
    assert omega == pytest.approx(62.83, abs=0.005)
    np.testing.assert_allclose(z[0], 0.05 * np.sin(omega * (t - 0.5)), atol=1e-15)
    np.testing.assert_allclose(zdot[0], 0.05 * omega * np.cos(omega * (t - 0.5)), rtol=1e-12, atol=1e-12)


SMOOTH = [
    {"type": "half_sine_bump", "amplitude_m": 0.05, "length_m": 1.0, "start_m": 2.0},
    {"type": "haversine_bump", "amplitude_m": 0.05, "length_m": 1.0, "start_m": 2.0},
    {"type": "step", "height_m": -0.03, "rise_length_m": 0.2, "start_m": 2.0},
    {"type": "pothole", "depth_m": 0.05, "length_m": 0.5, "start_m": 2.0},
    {"type": "pothole", "depth_m": 0.05, "length_m": 0.5, "start_m": 2.0, "shape": "flat", "edge_length_m": 0.1},
    {"type": "sine", "amplitude_m": 0.01, "wavelength_m": 0.7, "start_m": 2.0},
    {"type": "sine_sweep", "start_frequency_hz": 1.0, "end_frequency_hz": 8.0, "duration_s": 2.0,
     "amplitude_m": 0.01, "start_m": 1.0, "speed_m_s": 2.0, "sweep": "linear"},
    {"type": "sine_sweep", "start_frequency_hz": 1.0, "end_frequency_hz": 8.0, "duration_s": 2.0,
     "velocity_amplitude_m_s": 0.05, "taper_s": 0.3, "start_m": 1.0, "speed_m_s": 2.0},
]


@pytest.mark.parametrize("spec", SMOOTH, ids=lambda s: s["type"] + "_" + s.get("shape", s.get("sweep", "")))
def test_rate_matches_a_finite_difference(spec):
    speed = spec.get("speed_m_s", 15.0)
    road = build_road({**spec, "speed_m_s": speed})
    h = 1e-6
    t = np.linspace(0.0, 0.5 + 10.0 / speed, 4001)
    zp, _ = road.sample(t + h, LEAD)
    zm, _ = road.sample(t - h, LEAD)
    _, zdot = road.sample(t, LEAD)
    fd = (zp - zm) / (2 * h)
    # skip the samples next to slope jumps (ends of the half sine, start of the sine and sweep)
    jumps = np.abs(np.diff(zdot[0])) > 0.05 * np.abs(zdot).max()
    near = np.convolve(np.append(jumps, False).astype(float), np.ones(5), mode="same") > 0
    ok = ~near
    assert ok.sum() > 0.95 * t.size
    np.testing.assert_allclose(zdot[0, ok], fd[0, ok], rtol=0, atol=1e-6 * max(1.0, np.abs(zdot).max()))


def test_step_reaches_its_height_and_ideal_step_jumps():
    z, _ = profile_on({"type": "step", "height_m": 0.03, "rise_length_m": 0.1, "start_m": 5.0},
                      np.array([4.0, 5.0, 5.05, 5.1, 9.0]))
    np.testing.assert_allclose(z, [0.0, 0.0, 0.015, 0.03, 0.03], atol=1e-15)
    assert z[0] == 0.0 and z[1] == 0.0 and z[3] == 0.03
    z, zdot = profile_on({"type": "step", "height_m": 0.03, "start_m": 5.0}, np.array([4.999, 5.0, 6.0]))
    assert list(z) == [0.0, 0.03, 0.03] and list(zdot) == [0.0, 0.0, 0.0]


def test_sine_amplitude_wavelength_and_flat_lead_in():
    d = np.linspace(0.0, 40.0, 40001)
    z, _ = profile_on({"type": "sine", "amplitude_m": 0.01, "wavelength_m": 8.0, "start_m": 10.0}, d)
    assert np.all(z[d < 10.0] == 0.0)
    np.testing.assert_allclose(z[d >= 10.0], 0.01 * np.sin(2 * np.pi * (d[d >= 10.0] - 10.0) / 8.0), atol=1e-15)


@pytest.mark.parametrize("sweep", ["linear", "logarithmic"])
def test_sweep_instantaneous_frequency_follows_the_law(sweep):
    """Zero crossings of the lead wheel's input against f(t) integrated independently."""
    f0, f1, T, V = 0.5, 30.0, 20.0, 20.0
    road = build_road({"type": "sine_sweep", "start_frequency_hz": f0, "end_frequency_hz": f1, "duration_s": T,
                       "sweep": sweep, "amplitude_m": 0.01, "start_m": 10.0, "speed_m_s": V})
    t = np.arange(0, int((T + 1.0) * 20000)) / 20000.0
    z, _ = road.sample(t, LEAD)
    z = z[0]
    assert np.all(z[t < 0.5] == 0.0) and np.all(z[t >= 0.5 + T] == 0.0)
    tau = t - 0.5
    s = np.sign(z)
    idx = np.nonzero((s[:-1] < 0) & (s[1:] > 0))[0]              # upward zero crossings: phase 2 pi k
    crossing = tau[idx] - z[idx] * (tau[idx + 1] - tau[idx]) / (z[idx + 1] - z[idx])
    if sweep == "linear":
        cycles = f0 * crossing + 0.5 * (f1 - f0) / T * crossing ** 2
    else:
        k = f1 / f0
        cycles = f0 * T / math.log(k) * (k ** (crossing / T) - 1.0)
    np.testing.assert_allclose(cycles, np.round(cycles), atol=2e-3)
    total = 0.5 * (f0 + f1) * T if sweep == "linear" else f0 * T * (f1 / f0 - 1.0) / math.log(f1 / f0)
    assert cycles.size == math.ceil(total) - 1     # every whole cycle inside (0, T), none added


def test_sweep_velocity_amplitude_is_constant():
    road = build_road({"type": "sine_sweep", "start_frequency_hz": 0.5, "end_frequency_hz": 30.0,
                       "duration_s": 20.0, "velocity_amplitude_m_s": 0.05, "start_m": 0.0})
    t = np.arange(0, 20.0, 1e-4)
    z, zdot = road.sample(t, LEAD)
    for lo, hi in ((1.0, 3.0), (9.0, 11.0), (18.0, 19.9)):
        window = (t >= lo) & (t < hi)
        assert np.abs(zdot[0, window]).max() == pytest.approx(0.05, rel=0.01)
    # displacement amplitude v / (2 pi f(t)) at the extremes (where dz/dt changes sign)
    turn = np.nonzero(np.sign(zdot[0, :-1]) != np.sign(zdot[0, 1:]))[0][1:-1]
    f = 0.5 * 60.0 ** (t[turn] / 20.0)
    np.testing.assert_allclose(np.abs(z[0, turn]), 0.05 / (2 * np.pi * f), rtol=0.01)


def test_side_restricts_an_event_to_one_wheel_track():
    road = build_road({"type": "haversine_bump", "side": "left"})
    contacts = [Contact("fl", 1.0, 0.7), Contact("fr", 1.0, -0.7)]
    z, _ = road.sample(np.linspace(0.0, 1.0, 1001), contacts)
    assert z[0].max() == pytest.approx(0.05, rel=1e-6) and np.all(z[1] == 0.0)


@pytest.mark.parametrize("spec, key", [
    ({"type": "half_sine_bump", "amplitude_m": -0.01}, "amplitude_m"),
    ({"type": "haversine_bump", "length_m": 0.0}, "length_m"),
    ({"type": "pothole", "depth_m": -0.02}, "depth_m"),
    ({"type": "pothole", "edge_length_m": 0.1}, "edge_length_m"),
    ({"type": "pothole", "shape": "flat", "length_m": 0.3, "edge_length_m": 0.2}, "edge_length_m"),
    ({"type": "sine", "amplitude_m": -1.0}, "amplitude_m"),
    ({"type": "sine", "wavelength_m": "long"}, "wavelength_m"),
    ({"type": "step", "rise_length_m": -0.1}, "rise_length_m"),
    ({"type": "sine_sweep", "amplitude_m": 0.01, "velocity_amplitude_m_s": 0.1}, "velocity_amplitude_m_s"),
    ({"type": "sine_sweep", "velocity_amplitude_m_s": -0.1}, "velocity_amplitude_m_s"),
    ({"type": "sine_sweep", "taper_s": 30.0}, "taper_s"),
    ({"type": "sine_sweep", "sweep": "quadratic"}, "sweep"),
    ({"type": "half_sine_bump", "side": "middle"}, "side"),
    ({"type": "half_sine_bump", "amplitude": 0.05}, "amplitude"),
    ({"type": "speed_bump"}, "type"),
])
def test_bad_event_descriptions_name_the_key(spec, key):
    with pytest.raises(ConfigError) as info:
        build_road(spec, source="bad.yaml")
    assert info.value.key == key
    assert str(info.value).startswith(f"bad.yaml: {key}: ")


def test_ideal_step_with_hold_carries_its_rise_in_one_sample():
    """Sum of dz/dt * hold over the run = the jump (the held velocity integrates to z)."""
    from ride_road.build import build_road
    from ride_sim.core.contact import Contact

    road = build_road({"type": "step", "height_m": 0.04, "rise_length_m": 0.0, "start_m": 1.0005, "speed_m_s": 10.0})
    t = np.arange(400) / 1000.0
    c = [Contact("w", 0.0, 0.0)]
    z, vz = road.sample(t, c, hold_s=1e-3)
    k = np.flatnonzero(vz[0])
    assert k.tolist() == [100]                      # d(t_100) = 1.000 <= 1.0005 < d(t_101) = 1.010
    assert vz[0, 100] * 1e-3 == pytest.approx(0.04, rel=1e-12)
    assert z[0, 100] == 0.0 and z[0, 101] == 0.04  # the jump lies inside interval 100
    z0, vz0 = road.sample(t, c)                     # without a hold: the rate is not represented
    assert not vz0.any() and np.array_equal(z0, z)
    halves = np.hstack([road.sample(t[:137], c, hold_s=1e-3)[1], road.sample(t[137:], c, hold_s=1e-3)[1]])
    assert np.array_equal(halves, vz)               # still element-wise in t


def test_half_sine_bump_velocity_samples_sum_to_its_net_rise():
    """Both edges carry the bump's own slope (+-A pi V / l), so sum(dz/dt) dt = 0 = net rise."""
    from ride_road.build import build_road
    from ride_sim.core.contact import Contact

    a, length, v = 0.05, 1.0, 20.0
    road = build_road({"type": "half_sine_bump", "amplitude_m": a, "length_m": length, "start_m": 10.0,
                       "speed_m_s": v})
    t = np.arange(1000) / 1000.0
    _, vz = road.sample(t, [Contact("w", 0.0, 0.0)])
    assert vz[0, 500] == pytest.approx(a * np.pi * v / length, rel=1e-12)
    assert vz[0, 550] == pytest.approx(-a * np.pi * v / length, rel=1e-12)
    assert vz[0, 551] == 0.0
    assert abs(vz[0].sum() * 1e-3) < 1e-12
