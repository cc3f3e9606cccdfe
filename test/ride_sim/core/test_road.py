"""The Road protocol of the core: every road of ride_road (and every road-like object the engine
is given in ride_sim) takes ``hold_s`` in ``sample`` and ``sample_batch`` and says its spec."""

from __future__ import annotations

import numpy as np
import pytest

from ride_road import load_road, shipped_roads
from ride_sim.core import engine
from ride_sim.core.contact import Contact
from ride_sim.core.model import load_model
from ride_sim.core.road import Road

CONTACTS = [Contact("front", 1.2), Contact("rear", -1.3)]


@pytest.mark.parametrize("name", shipped_roads())
def test_every_shipped_road_is_a_road(name):
    road = load_road(name)
    assert isinstance(road, Road)
    assert isinstance(road.spec, dict) and road.description
    t = np.arange(50) / 1000.0
    z, vz = road.sample(t, CONTACTS, hold_s=1e-3)
    zb, vzb = road.sample_batch(t, CONTACTS, 2, 0, hold_s=1e-3)
    assert z.shape == vz.shape == (2, 50) and zb.shape == vzb.shape == (2, 2, 50)


def test_the_engine_samples_for_its_hold_without_asking_the_road_what_it_takes():
    # an ideal step keeps its rise as a one-sample velocity pulse: rise / dt in the sample
    # that holds it
    model = load_model("quarter_car")
    from ride_road import build_road

    road = build_road(
        {"type": "step", "height_m": 0.02, "start_m": 1.0, "rise_length_m": 0.0, "speed_m_s": 10.0}
    )
    rate = 1000.0
    t = np.arange(400) / rate
    held = engine.road_inputs(model, road, t, rate)
    free = engine.road_inputs(model, road, t)
    nc = len(model.contacts)
    jump = held[:, nc] - free[:, nc]
    assert np.count_nonzero(jump) == 1 and np.isclose(jump.sum() / rate, 0.02)


def test_a_road_that_takes_no_hold_is_refused_by_the_protocol():
    class NoHold:
        spec = {}
        description = "old"

        def sample(self, t, contacts):
            return np.zeros((1, np.size(t))), np.zeros((1, np.size(t)))

    with pytest.raises(TypeError, match="hold_s"):
        engine.road_inputs(load_model("quarter_car"), NoHold(), np.arange(3) / 100.0, 100.0)
