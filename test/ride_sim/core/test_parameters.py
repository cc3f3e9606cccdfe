"""Every node parameter in one table: the shipped parameter file and docs/PARAMETERS.md agree with it."""

from __future__ import annotations

from pathlib import Path

import yaml

from ride_sim.core.parameters import (
    NODE_PARAMETERS,
    ROS_PARAMETERS_IN_FILE,
    markdown_table,
    parameter_file_text,
    run_parameters,
)
from ride_sim.core.runconfig import RUN_PARAMETER_DOCS, RunConfig

ROOT = Path(__file__).resolve().parents[3]


def test_every_run_parameter_is_described():
    assert set(RUN_PARAMETER_DOCS) == set(RunConfig.names())
    assert all(text.strip() for text in RUN_PARAMETER_DOCS.values())


def test_the_shipped_parameter_file_is_the_generated_one():
    shipped = (ROOT / "config" / "run" / "default.yaml").read_text()
    assert shipped == parameter_file_text(), "regenerate: python -m ride_sim.core.parameters --write"


def test_the_shipped_file_lists_every_parameter_of_every_node_with_its_default_and_a_comment():
    text = (ROOT / "config" / "run" / "default.yaml").read_text()
    data = yaml.safe_load(text)
    assert data["/**"]["ros__parameters"] == {p.name: p.default for p in run_parameters()}
    for node, params in NODE_PARAMETERS.items():
        ros_own = {name: value for name, (value, _) in ROS_PARAMETERS_IN_FILE.get(node, {}).items()}
        assert data[node]["ros__parameters"] == {**{p.name: p.default for p in params}, **ros_own}, node
    for line in text.splitlines():
        if line.startswith("    ") and ":" in line:
            assert "  # " in line, f"no comment: {line}"
    # and RunConfig reads the shared section as it is
    RunConfig.from_mapping(data["/**"]["ros__parameters"], source="default.yaml")


def test_the_docs_table_is_the_generated_one():
    doc = (ROOT / "docs" / "PARAMETERS.md").read_text()
    assert markdown_table() in doc


def test_each_node_parameter_once_per_node():
    for node, params in NODE_PARAMETERS.items():
        names = [p.name for p in params]
        assert len(names) == len(set(names)), node
        assert not set(names) & set(RunConfig.names()), node
