"""RunConfig: checks name the offending key; /clock cadence."""

from __future__ import annotations

import pytest

from ride_sim.errors import ConfigError
from ride_sim.runconfig import RunConfig


@pytest.mark.parametrize("value", [0, -3, 1.5, True, "2"])
def test_clock_period_steps_must_be_a_whole_number_of_at_least_one(value):
    with pytest.raises(ConfigError) as err:
        RunConfig.from_mapping({"clock_period_steps": value})
    assert "clock_period_steps" in str(err.value) and "\n" not in str(err.value)


def test_clock_period_beyond_the_road_window_is_refused():
    with pytest.raises(ConfigError, match="clock_period_steps.*road_ahead_samples"):
        RunConfig(clock_period_steps=300, road_ahead_samples=200)
    RunConfig(clock_period_steps=200, road_ahead_samples=200)  # the window itself is enough


def test_clock_due_every_n_steps_and_after_the_last():
    config = RunConfig(duration_s=0.01, rate_hz=1000.0, clock_period_steps=4)  # steps 0..9
    assert [k for k in range(config.n_steps) if config.clock_due(k)] == [3, 7, 9]
    every = RunConfig(duration_s=0.01, rate_hz=1000.0)
    assert all(every.clock_due(k) for k in range(every.n_steps))
