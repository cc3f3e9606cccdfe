"""Every node parameter in one table: RunConfig, the shipped parameter file, docs/PARAMETERS.md and
the checks of every value all come from it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from ride_sim.core import parameters as table
from ride_sim.core.errors import ConfigError
from ride_sim.core.parameters import (
    NODE_PARAMETERS,
    ROS_PARAMETERS_IN_FILE,
    RUN,
    markdown_table,
    parameter_file_text,
    run_parameters,
    whole_number,
    with_docs_table,
)
from ride_sim.core.runconfig import RUN_PARAMETER_DOCS, RunConfig

ROOT = Path(__file__).resolve().parents[3]


def test_every_run_parameter_is_described():
    assert set(RUN_PARAMETER_DOCS) == set(RunConfig.names())
    assert all(text.strip() for text in RUN_PARAMETER_DOCS.values())
    assert all(
        p.description.strip() and p.type in table.TYPES
        for ps in (RUN, *NODE_PARAMETERS.values())
        for p in ps
    )


def test_runconfig_has_one_field_per_run_parameter_with_its_type_and_default():
    python = {"bool": bool, "integer": int, "double": float, "string": str, "string array": list}
    fields = dataclasses.fields(RunConfig)
    assert [f.name for f in fields] == [p.name for p in RUN]
    default = RunConfig()
    for f, p in zip(fields, RUN):
        assert f.type is python[p.type], p.name
        assert (
            getattr(default, p.name) == p.default
            and type(getattr(default, p.name)) is python[p.type]
        ), p.name
    # a fresh list each: one configuration's list is not another's
    assert RunConfig().sensors is not RunConfig().sensors


def test_the_shipped_parameter_file_is_the_generated_one():
    shipped = (ROOT / "config" / "run" / "default.yaml").read_text()
    assert shipped == parameter_file_text(), (
        "regenerate: python -m ride_sim.core.parameters --write"
    )


def test_the_shipped_file_lists_every_parameter_of_every_node_with_its_default_and_a_comment():
    text = (ROOT / "config" / "run" / "default.yaml").read_text()
    data = yaml.safe_load(text)
    assert data["/**"]["ros__parameters"] == {p.name: p.ros_default for p in run_parameters()}
    for node, params in NODE_PARAMETERS.items():
        ros_own = {name: value for name, (value, _) in ROS_PARAMETERS_IN_FILE.get(node, {}).items()}
        assert data[node]["ros__parameters"] == {
            **{p.name: p.ros_default for p in params},
            **ros_own,
        }, node
    for line in text.splitlines():
        if line.startswith("    ") and ":" in line:
            assert "  # " in line, f"no comment: {line}"
    # and RunConfig reads the shared section as it is
    assert (
        RunConfig.from_mapping(data["/**"]["ros__parameters"], source="default.yaml") == RunConfig()
    )


def test_the_docs_table_is_the_generated_one():
    doc = (ROOT / "docs" / "PARAMETERS.md").read_text()
    assert with_docs_table(doc) == doc, "regenerate: python -m ride_sim.core.parameters --write"
    assert markdown_table() in doc
    rows = [line for line in markdown_table().splitlines()[2:]]
    assert len(rows) == len(RUN) + sum(len(ps) for ps in NODE_PARAMETERS.values())


def test_each_node_parameter_once_per_node():
    for node, params in NODE_PARAMETERS.items():
        names = [p.name for p in params]
        assert len(names) == len(set(names)), node
        assert not set(names) & set(RunConfig.names()), node
        assert all(p.nodes == (node,) for p in params), node


def test_every_default_passes_its_own_check():
    values: dict = {}
    for p in RUN:
        assert p.problem(p.default, values) is None, p.name
        values[p.name] = p.default
    for params in NODE_PARAMETERS.values():
        for p in params:
            assert p.problem(p.ros_default, {}) is None, p.name


# -- the checks: one line naming the key and the value -------------------------------------------

BAD_RUN_VALUES = [
    ("rate_hz", 0.0),
    ("rate_hz", float("nan")),
    ("rate_hz", "fast"),
    ("duration_s", -1.0),
    ("duration_s", 1e-5),
    ("road_speed_m_s", -2.0),
    ("road_speed_m_s", float("inf")),
    ("mode", "turbo"),
    ("actuator_delay_steps", -1),
    ("actuator_delay_steps", 1.5),
    ("actuator_delay_steps", True),
    ("road_ahead_samples", 0),
    ("road_block_samples", 201),
    ("state_block_samples", 0),
    ("clock_period_steps", 0),
    ("clock_period_steps", 152),
    ("overrun_policy", "drop"),
    ("realtime_priority", 3),
    ("realtime_priority", 100),
    ("sensor_seed", -1),
    ("road_seed", -2),
    ("road_seed", 2**63),
    ("executor", "multi"),
    ("watchdog_timeout_s", -0.5),
    ("tyre_lift_off", 1),
    ("model", 5),
    ("sensors", "body.z.vel"),
    ("model_set", [3]),
]


@pytest.mark.parametrize(
    "key, value", BAD_RUN_VALUES, ids=[f"{k}={v!r}" for k, v in BAD_RUN_VALUES]
)
def test_a_bad_run_value_is_one_line_naming_the_key_and_the_value(key, value):
    with pytest.raises(ConfigError) as err:
        RunConfig.from_mapping({key: value}, source="argument")
    message = str(err.value)
    assert "\n" not in message and err.value.key == key and message.startswith(f"argument: {key}: ")
    assert repr(value) in message or str(value) in message, message
    with pytest.raises(ConfigError):  # and the constructor is as strict
        RunConfig(**{key: value})


def test_the_cross_checks_name_the_bound_they_break():
    with pytest.raises(ConfigError, match="road_block_samples: must be a whole number 1-100 "):
        RunConfig(road_ahead_samples=100, road_block_samples=101)
    with pytest.raises(ConfigError, match=r"clock_period_steps: 60 .* road_ahead_samples \(100\)"):
        RunConfig(road_ahead_samples=100, road_block_samples=50, clock_period_steps=60)
    RunConfig(
        road_ahead_samples=100, road_block_samples=50, clock_period_steps=51
    )  # exactly at the bound


def test_values_come_in_their_fields_form():
    config = RunConfig.from_mapping(
        {"rate_hz": 500, "sensors": [""], "model_set": None, "sensor_models": ""}
    )
    assert config.rate_hz == 500.0 and isinstance(config.rate_hz, float)
    assert config.sensors == [] and config.model_set == [] and config.sensor_models == []
    assert config.ros_parameters()["sensors"] == [""]


def test_a_bad_own_parameter_of_a_node_is_one_line_too():
    by_name = {p.name: p for p in table.RECORDER}
    with pytest.raises(
        ConfigError, match="recorder: sched_fifo_priority: must be a whole number 0-99"
    ):
        table.check_value(by_name["sched_fifo_priority"], 200, "recorder")
    with pytest.raises(ConfigError, match="status_period_s: must be a positive number, got 0.0"):
        table.check_value(by_name["status_period_s"], 0.0, "recorder")


@pytest.mark.parametrize(
    "value, minimum, words",
    [
        (0.5, 1, "must be a whole number >= 1, got 0.5"),
        (True, None, "must be a whole number, got True"),
        (-1, 0, "got -1"),
        (11, None, None),
    ],
)
def test_whole_number_is_the_one_check_of_whole_numbers(value, minimum, words):
    import numpy as np

    if words is None:
        assert whole_number(value, "n") == 11 and whole_number(np.int64(3), "n", minimum=1) == 3
        assert (
            whole_number(4.0, "n", integral_floats=True) == 4
            and type(whole_number(4.0, "n", integral_floats=True)) is int
        )
        return
    with pytest.raises(ConfigError) as err:
        whole_number(value, "n", source="argument", minimum=minimum)
    assert (
        str(err.value) == f"argument: n: {words}"
        if words.startswith("must")
        else words in str(err.value)
    )


def test_the_help_of_an_option_is_its_parameters_description():
    text = table.cli_help("rate_hz")
    assert (
        text.startswith(table.run_parameter("rate_hz").description)
        and "run parameter rate_hz" in text
    )
    assert "default 1000.0" in text and "default the road's own" in table.cli_help(
        "road_seed", "the road's own"
    )


def test_the_run_help_shows_each_option_with_its_parameter(capsys):
    from ride_sim.cli import main

    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    for name in (
        "rate_hz",
        "duration_s",
        "road_seed",
        "actuator_delay_steps",
        "clock_period_steps",
        "mode",
        "sensor_seed",
        "tyre_lift_off",
    ):
        assert f"run parameter {name}" in out, name
