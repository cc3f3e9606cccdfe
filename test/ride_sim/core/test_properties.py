"""Property-based: random and malformed configs never crash a parser.

A parser either builds the thing or raises ConfigError (one line, naming where). The node
callbacks under random messages are in test/ros/ride_sim/core/test_properties.py.
"""

from __future__ import annotations

import copy

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ride_sim.core.errors import ConfigError
from ride_sim.core.model import build_model, load_model
from ride_sim.core.runconfig import RunConfig

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-10**6, 10**6),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
)
values = st.recursive(scalars, lambda children: st.one_of(st.lists(children, max_size=4),
                                                          st.dictionaries(st.text(max_size=8), children, max_size=4)),
                      max_leaves=12)

BASE_MODEL = load_model("quarter_car").spec


def paths(tree, prefix=()):
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield prefix + (key,)
            yield from paths(value, prefix + (key,))


ALL_PATHS = list(paths(BASE_MODEL))


def one_line_config_error(call):
    try:
        call()
    except ConfigError as exc:
        assert "\n" not in str(exc) and str(exc)
        return False
    return True


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from(ALL_PATHS), values), min_size=1, max_size=3))
def test_mutated_model_builds_or_is_refused_with_config_error(mutations):
    spec = copy.deepcopy(BASE_MODEL)
    for path, value in mutations:
        node = spec
        for key in path[:-1]:
            if not isinstance(node, dict) or key not in node:
                break
            node = node[key]
        else:
            if isinstance(node, dict):
                node[path[-1]] = value
    if one_line_config_error(lambda: build_model(spec, source="fuzz.yaml")):
        model = build_model(spec, source="fuzz.yaml")
        assert np.all(np.isfinite(model.M)) and np.all(np.isfinite(model.K))


@SETTINGS
@given(st.dictionaries(st.text(max_size=10), values, max_size=6))
def test_random_mapping_is_never_a_crash_for_any_parser(data):
    from ride_controller import build_controller
    from ride_road import build_road

    model = load_model("quarter_car_2dof")
    one_line_config_error(lambda: build_model(data, source="fuzz"))
    one_line_config_error(lambda: build_road(data, source="fuzz"))
    one_line_config_error(lambda: build_controller(data, model, 1000.0, source="fuzz"))
    one_line_config_error(lambda: RunConfig.from_mapping(data, source="fuzz"))


ROAD_TYPES = ["half_sine_bump", "haversine_bump", "step", "pothole", "sine", "sine_sweep", "iso8608", "flat"]


@SETTINGS
@given(st.sampled_from(ROAD_TYPES), st.dictionaries(
    st.sampled_from(["amplitude_m", "length_m", "speed_m_s", "start_m", "class", "generator", "waviness",
                     "gd_n0_m3", "harmonics", "seed", "band_cycles_m", "wavelength_m", "f0_hz", "f1_hz",
                     "duration_s", "lateral", "side", "depth_m", "height_m"]), values, max_size=4))
def test_road_specs_with_random_values(kind, extra):
    from ride_road import build_road

    def build():
        road = build_road({"type": kind, **extra}, source="fuzz")
        from ride_road import Contact

        z, vz = road.sample(np.arange(50) / 100.0, [Contact("c", 0.0)])
        assert np.all(np.isfinite(z)) and np.all(np.isfinite(vz))

    one_line_config_error(build)


run_keys = st.sampled_from(RunConfig.names())


@SETTINGS
@given(st.dictionaries(run_keys, values, max_size=4))
def test_run_parameters_with_random_values(data):
    one_line_config_error(lambda: RunConfig.from_mapping(data, source="params.yaml"))

