"""Every parameter of every ride_sim node, in one place, without ROS.

The nodes declare these (:mod:`ride_sim.ros.params`), ``--help`` lists them, and the shipped
parameter file ``config/run/default.yaml`` and the README's parameter tables are generated from
them (:func:`parameter_file_text`, :func:`markdown_table`); ``test/test_nodeparams.py`` checks
that the shipped file and the README are what these generate.

A ROS 2 parameter file has the run parameters (:data:`~ride_sim.runconfig.RUN_PARAMETER_DOCS`,
shared by every node) in its ``/**:`` section, and each node's own in a section named after the
node.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .runconfig import RUN_PARAMETER_DOCS, RunConfig


@dataclass(frozen=True)
class NodeParameter:
    """One parameter of one node: name, default (its type is the parameter's type), what it is.

    ``read_only``: fixed for the node's life (``ros2 param set`` is refused)."""

    name: str
    default: Any
    description: str
    read_only: bool = True


def run_parameters() -> list[NodeParameter]:
    """The run parameters every node declares (read-only: fixed for the run)."""
    defaults = RunConfig().ros_parameters()
    return [NodeParameter(name, default, RUN_PARAMETER_DOCS[name]) for name, default in defaults.items()]


PLANT = (
    NodeParameter("expect_recorder", True, "wait until a recorder subscribes to every topic before the first step, "
                                           "and until it holds everything before exiting"),
    NodeParameter("expect_controller", True, "wait for a publisher on the commands topic before the first step (only "
                                             "when the run has a controller)"),
    NodeParameter("startup_timeout_s", 30.0, "give up (exit 2, naming what is missing) if the peers do not connect "
                                             "within this (s); also how long the first command may take"),
    NodeParameter("progress_period_s", 1.0, 'print {"progress": fraction} to stderr this often (s; 0: never)'),
)
ROAD = (
    NodeParameter("expect_recorder", True, "wait for a recorder before publishing, and until it holds every road "
                                           "sample before exiting"),
    NodeParameter("startup_timeout_s", 30.0, "give up if the plant (and recorder) do not subscribe within this (s)"),
)
CONTROLLER = (
    NodeParameter("expect_recorder", True, "before exiting, wait until a recorder holds every command sent"),
    NodeParameter("startup_timeout_s", 30.0, "give up if the plant (and recorder) do not subscribe to the commands "
                                             "within this (s)"),
)

#: node name -> its own parameters (besides the run parameters). The recorder's and player's
#: are added by their modules' tables below.
NODE_PARAMETERS: dict[str, tuple[NodeParameter, ...]] = {"plant": PLANT, "road": ROAD, "controller": CONTROLLER}


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    if isinstance(value, (list, tuple)):
        return "string array"
    return type(value).__name__


def kind(value: Any) -> str:
    """The ROS parameter type name of a default value."""
    return _kind(value)


def _yaml_value(value: Any) -> str:
    import yaml

    return yaml.safe_dump(value, default_flow_style=True, width=10_000).strip().removesuffix("...").strip()


def _section(lines: list[str], header: str, params) -> None:
    lines.append(header)
    lines.append("  ros__parameters:")
    width = max(len(f"{p.name}: {_yaml_value(p.default)}") for p in params)
    for p in params:
        entry = f"{p.name}: {_yaml_value(p.default)}"
        ro = "" if p.read_only else " [settable while running]"
        lines.append(f"    {entry.ljust(width)}  # {p.description}{ro}")


def parameter_file_text(nodes: dict[str, tuple[NodeParameter, ...]] | None = None) -> str:
    """The shipped ``config/run/default.yaml``: every parameter of every node with its default."""
    nodes = NODE_PARAMETERS if nodes is None else nodes
    lines = ["# Every parameter of every ride_sim node, with its default (generated from ride_sim/nodeparams.py;",
             "# test/test_nodeparams.py checks that this file is what it generates). One file for the whole run:",
             "#   ros2 run ride_sim plant --ros-args --params-file config/run/default.yaml   (and road, controller,",
             "#   recorder, player), or ride-sim run --params-file config/run/default.yaml --bag out/bags/x",
             "# '/**' holds the run parameters, which every node reads (read-only); each node's own follow in",
             "# the section named after it.",
             ""]
    _section(lines, "/**:", run_parameters())
    for node, params in nodes.items():
        if params:
            lines.append("")
            _section(lines, f"{node}:", params)
    return "\n".join(lines) + "\n"


def markdown_table(nodes: dict[str, tuple[NodeParameter, ...]] | None = None) -> str:
    """The README's parameter table: every parameter of every node."""
    nodes = NODE_PARAMETERS if nodes is None else nodes
    rows = ["| node | parameter | type | default | meaning |", "|---|---|---|---|---|"]
    for p in run_parameters():
        rows.append(f"| all (`/**`) | `{p.name}` | {_kind(p.default)} | `{_yaml_value(p.default)}` | {p.description} |")
    for node, params in nodes.items():
        for p in params:
            ro = "" if p.read_only else " (settable while running)"
            rows.append(f"| {node} | `{p.name}` | {_kind(p.default)} | `{_yaml_value(p.default)}` | {p.description}{ro} |")
    return "\n".join(rows)


def main(argv=None) -> int:
    """``python -m ride_sim.nodeparams [--write]``: print (or write) config/run/default.yaml."""
    import sys
    from pathlib import Path

    args = sys.argv[1:] if argv is None else argv
    text = parameter_file_text()
    if "--write" in args:
        path = Path(__file__).resolve().parents[1] / "config" / "run" / "default.yaml"
        path.write_text(text)
        print(f"wrote {path}")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
