"""The harmonic ISO 8608 road by FFT (chirp z-transform) equals the direct sum of harmonics."""

from __future__ import annotations

import time

import numpy as np
import pytest

from ride_road import build_road, load_road
from ride_road.iso8608 import chirp_sum
from ride_sim.core.model import load_model

ROAD = {"type": "iso8608", "class": "D", "harmonics": 2000, "seed": 3}


@pytest.mark.parametrize("h, m, theta", [(1, 5, 0.3), (7, 3, 1.1), (50, 200, 2.3e-4), (64, 64, 2 * np.pi / 64)])
def test_chirp_sum_equals_the_direct_sum(h, m, theta):
    rng = np.random.default_rng(h)
    x = rng.normal(size=(2, h)) + 1j * rng.normal(size=(2, h))
    direct = np.exp(1j * theta * np.outer(np.arange(m), np.arange(h))) @ x.T
    assert np.allclose(chirp_sum(x, theta, m), direct.T, rtol=0, atol=1e-12 * np.abs(x).sum())


CASES = {
    "quarter car, 10 s at 1 kHz": ("quarter_car", {}, np.arange(10_000) / 1000.0),
    "half car (rear offset), fade-in": ("half_car", {"fade_in_m": 20.0}, np.arange(10_000) / 1000.0),
    "full car, independent tracks, 30 m/s, 2 s from t = 3.5 s at 500 Hz":
        ("full_car", {"lateral": "independent", "speed_m_s": 30.0}, 3.5 + np.arange(1001) / 500.0),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_fft_road_equals_the_direct_sum_to_rounding(name):
    """Measured: about 1e-12 of the peak elevation and slope. The direct sum carries phases
    k d up to 17.8 rad/m x 200 m, 3.6e3 rad, so its own rounding is ~4e-13 rad a term."""
    model_name, extra, t = CASES[name]
    road = build_road({**ROAD, **extra})
    model = load_model(model_name)
    z, vz = road.sample_batch(t, model.contacts, 3, 11)
    z0, vz0 = road.sample_batch_direct(t, model.contacts, 3, 11)
    assert z.shape == z0.shape == (3, len(model.contacts), t.size)
    assert np.abs(z - z0).max() <= 1e-10 * np.abs(z0).max()
    assert np.abs(vz - vz0).max() <= 1e-10 * np.abs(vz0).max()
    assert np.abs(z0).max() > 0.01  # a class D road, not zeros


def test_speed_profile_and_uneven_times_take_the_direct_sum():
    model = load_model("quarter_car")
    varying = build_road({**ROAD, "speed_profile": [[0.0, 10.0], [1.0, 20.0]]})
    t = np.arange(2000) / 1000.0
    for road, times in ((varying, t), (build_road(ROAD), np.sort(np.r_[t, 0.0005]))):
        z, vz = road.sample_batch(times, model.contacts, 2, 1)
        z0, vz0 = road.sample_batch_direct(times, model.contacts, 2, 1)
        assert np.array_equal(z, z0) and np.array_equal(vz, vz0)


def test_fft_road_is_faster_than_the_direct_sum():
    """The point of it: O(N log N). 10 s at 1 kHz, 2,000 harmonics, one realisation; the bound
    leaves a wide margin over what a shared host gave (bench/DESIGN_NOTES.md, "Timings and
    incidents behind the tests' margins")."""
    road = load_road("iso8608_C")
    contacts = load_model("quarter_car").contacts
    t = np.arange(10_000) / 1000.0
    road.sample_batch(t[:100], contacts, 1, 1)  # imports and FFT set-up

    def best(f):
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            f(t, contacts, 1, 1)
            times.append(time.perf_counter() - t0)
        return min(times)

    assert best(road.sample_batch) * 5 < best(road.sample_batch_direct)
