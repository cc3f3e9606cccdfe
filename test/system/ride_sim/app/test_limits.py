"""ride_sim.app.limits on a disk that really is small: a 4 MiB tmpfs (``small_disk``, root only;
the reserve arithmetic on a faked disk: test/ride_sim/app/test_limits.py)."""

from __future__ import annotations

import pytest

from ride_sim.app import limits
from ride_sim.core.errors import ConfigError
from ride_sim.core.model import load_model
from ride_sim.core.runconfig import default_sensors
from ride_sim.wire.topics import outputs_topic_names


def _quarter_car_topics():
    model = load_model("quarter_car")
    return limits.stream_topics(
        dof_names=list(model.dof_names), outputs_names=outputs_topic_names(model), sensor_names=default_sensors(model),
        contact_names=[c.name for c in model.contacts], actuator_names=["suspension"])


def test_a_bag_on_a_real_small_disk(small_disk):
    topics = _quarter_car_topics()  # a 4 MiB tmpfs: 0.4 MiB reserve
    assert limits.check_bag(500, topics, small_disk / "bag") < 3e6
    with pytest.raises(ConfigError, match="less a reserve of 419 kB kept free"):
        limits.check_bag(10_000, topics, small_disk / "bag")
