"""Speed profiles: s(t) is the exact integral of the piecewise-linear speed."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from ride_road import build_road
from ride_sim.core.errors import ConfigError

BREAKS = [[0.0, 5.0], [2.0, 25.0], [4.5, 25.0], [6.0, 0.0], [7.0, 3.0]]


def speed_of(t):
    ts, vs = np.array(BREAKS).T
    return float(np.interp(t, ts, vs))


def test_distance_is_the_integral_of_speed():
    road = build_road({"type": "flat", "speed_profile": BREAKS})
    t = np.array([-1.0, 0.0, 0.7, 2.0, 3.3, 4.5, 5.2, 6.0, 6.5, 7.0, 9.0])
    expected = []
    for ti in t:
        if ti < 0:
            expected.append(5.0 * ti)             # first speed held before t = 0
        else:
            knots = [b[0] for b in BREAKS if 0 < b[0] < ti]
            expected.append(quad(speed_of, 0.0, ti, points=knots or None, epsabs=1e-12)[0])
    np.testing.assert_allclose(road.distance_m(t), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(road.speed.speed(t), [5.0] + [speed_of(x) for x in t[1:]], atol=1e-12)
    # nominal speed without speed_m_s: total distance / duration of the profile
    assert road.speed_m_s == pytest.approx(expected[-2] / 7.0)


def test_nominal_speed_can_be_given_and_the_spec_round_trips():
    road = build_road({"type": "flat", "speed_profile": BREAKS, "speed_m_s": 12.0})
    assert road.speed_m_s == 12.0
    again = build_road(road.spec)
    t = np.linspace(-1, 9, 41)
    assert np.array_equal(again.distance_m(t), road.distance_m(t))


@pytest.mark.parametrize("profile, key", [
    ([[0.0, 5.0]], "speed_profile"),
    ([[0.5, 5.0], [1.0, 6.0]], "speed_profile[0]"),
    ([[0.0, 5.0], [1.0, -1.0]], "speed_profile[1]"),
    ([[0.0, 5.0], [1.0, 6.0], [1.0, 7.0]], "speed_profile[2]"),
    ([[0.0, 5.0], [1.0]], "speed_profile[1]"),
    ([[0.0, 0.0], [1.0, 0.0]], "speed_profile"),
    ("fast", "speed_profile"),
])
def test_bad_speed_profiles(profile, key):
    with pytest.raises(ConfigError) as info:
        build_road({"type": "flat", "speed_profile": profile})
    assert info.value.key == key


def test_speed_override():
    assert build_road({"type": "flat", "speed_m_s": 20.0}, speed_m_s=5.0).speed_m_s == 5.0
    with pytest.raises(ConfigError) as info:
        build_road({"type": "flat", "speed_profile": BREAKS}, speed_m_s=5.0)
    assert info.value.key == "speed_profile"
    for bad in (0.0, -3.0, float("nan")):
        with pytest.raises(ConfigError) as info:
            build_road({"type": "flat"}, speed_m_s=bad)
        assert info.value.key == "speed_m_s"
    with pytest.raises(ConfigError) as info:
        build_road({"type": "flat", "speed_m_s": -20.0})
    assert info.value.key == "speed_m_s"
