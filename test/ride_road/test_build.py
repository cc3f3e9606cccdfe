"""Descriptions: shipped roads, strict keys, overrides and the recorded spec."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from ride_road import Contact, RoadProfile, build_road, load_road, shipped_roads
from ride_sim.core import config
from ride_sim.core.errors import ConfigError

EXPECTED = {"seed_sine_bump", "half_sine_bump", "haversine_bump", "step", "pothole", "sine", "sine_sweep",
            "iso8608_C_filtered_noise", "measured_example", *(f"iso8608_{c}" for c in "ABCDEFGH")}
CONTACTS = [Contact("front", 1.2), Contact("rear", -1.3)]


def test_the_required_roads_are_shipped():
    assert EXPECTED <= set(shipped_roads())


@pytest.mark.parametrize("name", shipped_roads())
def test_every_shipped_road_loads_and_its_spec_rebuilds_it(name):
    road = load_road(name)
    assert isinstance(road, RoadProfile)
    assert road.description and "\n" not in road.description
    assert road.speed_m_s > 0
    spec = road.spec
    assert yaml.safe_load(yaml.safe_dump(spec)) == spec          # recordable as plain YAML
    t = np.linspace(0.0, 3.0, 301)
    again = build_road(spec)
    assert again.spec == spec
    assert np.array_equal(again.sample(t, CONTACTS)[0], road.sample(t, CONTACTS)[0])


def test_every_shipped_value_carries_a_provenance_tag():
    folder = config.config_root() / "roads"
    for path in folder.glob("*.yaml"):
        for number, line in enumerate(path.read_text().splitlines(), start=1):
            body = line.split("#", 1)[0].strip()
            if body and not body.startswith("type:") and not body.startswith("file:"):
                comment = line.split("#", 1)[1] if "#" in line else ""
                assert any(tag in comment for tag in ("[S]", "[L]", "[A]", "[derived]")), f"{path.name}:{number}"


def test_seed_bump_defaults_follow_the_seed():
    road = load_road("seed_sine_bump")
    spec = road.spec
    assert spec["type"] == "half_sine_bump"
    omega = math.pi * spec["speed_m_s"] / spec["length_m"]
    assert omega == pytest.approx(62.83, abs=0.01)
    assert spec["start_m"] / spec["speed_m_s"] == pytest.approx(0.5)
    t = np.array([0.499, 0.5, 0.525, 0.55])
    z, _ = road.sample(t, [Contact("wheel")])
    np.testing.assert_allclose(z[0], [0.0, 0.0, spec["amplitude_m"], 0.0], atol=1e-15)


def test_shipped_iso_roads_use_the_seed_method_at_20_m_s():
    for c in "ABCDEFGH":
        spec = load_road(f"iso8608_{c}").spec
        assert spec["generator"] == "harmonic" and spec["speed_m_s"] == 20.0 and spec["class"] == c
        assert spec["gd_n0_m3"] == pytest.approx(16e-6 * 4 ** "ABCDEFGH".index(c))
    assert load_road("iso8608_C_filtered_noise").spec["generator"] == "filtered_noise"


def test_sweep_covers_0_5_to_30_hz():
    spec = load_road("sine_sweep").spec
    assert (spec["start_frequency_hz"], spec["end_frequency_hz"]) == (0.5, 30.0)


def test_seed_and_speed_arguments_override_the_file():
    base = load_road("iso8608_C")
    other = load_road("iso8608_C", seed=77, speed_m_s=10.0)
    assert other.spec["seed"] == 77 and other.speed_m_s == 10.0 and base.spec["seed"] == 1
    deterministic = load_road("seed_sine_bump", seed=5)       # a seed is harmless for events
    assert "seed" not in deterministic.spec
    with pytest.raises(ConfigError) as info:
        load_road("iso8608_C", seed=-1)
    assert info.value.key == "seed"


def test_user_description_replaces_the_generated_one():
    road = build_road({"type": "flat", "description": "test track 4"})
    assert road.description == "test track 4" and road.spec["description"] == "test track 4"
    with pytest.raises(ConfigError):
        build_road({"type": "flat", "description": "two\nlines"})


@pytest.mark.parametrize("spec, key", [
    ({"type": "half_sine_bump", "amplitude_m": -0.05}, "amplitude_m"),
    ({"type": "half_sine_bump", "lenght_m": 1.0}, "lenght_m"),
    ({"type": "iso8608", "class": "Z"}, "class"),
    ({"type": "iso8608", "class": "C", "colour": "grey"}, "colour"),
    ({"type": "flat", "seed": 3}, "seed"),
    ({"type": "bumpy"}, "type"),
    ({}, "type"),
])
def test_errors_name_the_key(spec, key):
    with pytest.raises(ConfigError) as info:
        build_road(spec, source="config/roads/mine.yaml")
    assert info.value.key == key
    assert str(info.value).startswith(f"config/roads/mine.yaml: {key}: ")


def test_unknown_class_message_names_value_and_choices():
    with pytest.raises(ConfigError) as info:
        build_road({"type": "iso8608", "class": "Z"}, source="r.yaml")
    assert "'Z'" in str(info.value) and "A, B, C, D, E, F, G, H" in str(info.value)


def test_files_by_path_and_ros_parameter_files(tmp_path):
    path = tmp_path / "bump.yaml"
    path.write_text("/**:\n  ros__parameters:\n    type: haversine_bump\n    amplitude_m: 0.02\n")
    road = load_road(path)
    assert road.spec["amplitude_m"] == 0.02
    with pytest.raises(ConfigError, match="unknown road 'no_such_road'"):
        load_road("no_such_road")
    bad = tmp_path / "bad.yaml"
    bad.write_text("type: haversine_bump\namplitude_m: -1\n")
    with pytest.raises(ConfigError) as info:
        load_road(bad)
    assert info.value.source == str(bad) and info.value.key == "amplitude_m"
