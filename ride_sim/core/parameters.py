"""Every parameter of every ride_sim node, in one place, without ROS.

The nodes declare these (:mod:`ride_sim.ros.params`), ``--help`` lists them, and the shipped
parameter file ``config/run/default.yaml`` and the parameter table of docs/PARAMETERS.md are generated from
them (:func:`parameter_file_text`, :func:`markdown_table`); ``test/ride_sim/core/test_parameters.py`` checks
that the shipped file and docs/PARAMETERS.md are what these generate.

A ROS 2 parameter file has the run parameters (:data:`~ride_sim.core.runconfig.RUN_PARAMETER_DOCS`,
shared by every node) in its ``/**:`` section, and each node's own in a section named after the
node.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ride_sim.core.files import write_text_atomic
from ride_sim.core.runconfig import RUN_PARAMETER_DOCS, RunConfig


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
    NodeParameter("startup_timeout_s", 120.0, "give up (exit 2, naming what is missing) if the peers do not connect "
                                             "within this (s); also how long the first command may take"),
    NodeParameter("progress_period_s", 1.0, 'print {"progress": fraction} to stderr this often (s; 0: never)'),
    NodeParameter("command_node", "", "fully qualified name of the node whose commands are taken, e.g. "
                                      "/my_controller ('': /controller for a ride_sim controller; for an external "
                                      "one, the first publisher whose command is valid)"),
    NodeParameter("road_node", "/road", "fully qualified name of the node whose road samples are taken ('': the "
                                        "first publisher whose sample fits; any other publisher is rejected, so a "
                                        "road publisher already in the domain cannot become the run's road)"),
)
ROAD = (
    NodeParameter("expect_recorder", True, "wait for a recorder before publishing, and until it holds every road "
                                           "sample before exiting"),
    NodeParameter("startup_timeout_s", 120.0, "give up if the plant (and recorder) do not subscribe to the road, "
                                             "or the plant's /clock does not reach this node, within this (s)"),
)
CONTROLLER = (
    NodeParameter("expect_recorder", True, "before exiting, wait until a recorder holds every command sent"),
    NodeParameter("startup_timeout_s", 120.0, "give up if the plant (and recorder) do not subscribe to the commands "
                                             "within this (s)"),
    NodeParameter("plant_node", "/plant", "fully qualified name of the node whose measurements are answered (the "
                                          "run's plant; '': the first publisher whose measurement is valid)"),
)

# The recorder and the player also read the run parameter ``executor`` (recorder) and tolerate
# every other run parameter of the file's ``/**`` section, which they do not use.
RECORDER = (
    NodeParameter("bag", "", "bag folder to create; '': a new folder ride_sim_YYYY_MM_DD-HH_MM_SS in the working "
                             "directory (as ros2 bag record; an existing folder is never replaced unless overwrite)"),
    NodeParameter("topics", [""], "what to record: topic names (the type from ride_sim's topic table, else from the "
                                  "first publisher seen), or 'NAME|pkg/msg/Type[|latched]'; ['']: ride_sim's whole "
                                  "topic table"),
    NodeParameter("storage", "mcap", "bag storage: mcap or sqlite3"),
    NodeParameter("overwrite", False, "replace the bag folder named by bag if it exists (only a bag folder)"),
    NodeParameter("stamp", "header", "bag time of a message: header (its header stamp, the sim time of its step; "
                                     "receive time for types without one) or receive (receive time for all)"),
    NodeParameter("flush_period_s", 1.0, "put what was recorded on disk this often, s (what a kill -9 can lose; "
                                         "0: only at the end)"),
    NodeParameter("take_period_s", 0.005, "take the messages that have arrived this often, s, all in one batch "
                                          "(one wake-up per batch, not per message; a message waits at most this "
                                          "long in the middleware's queue, nothing is lost); 0: each as it arrives"),
    NodeParameter("status_period_s", 0.2, "publish ~/status (latched: messages recorded per topic) at most this "
                                          "often, s"),
    NodeParameter("exit_at_run_end", True, "finalise the bag and exit 0 once the run has ended: the plant's summary "
                                           "is in, every node publishing on the diagnostics topic has sent its "
                                           "summary (or left), and every topic holds what the summaries say was "
                                           "published or has no publisher left (false: record until SIGINT/SIGTERM)"),
    NodeParameter("end_idle_s", 1.0, "after the run's end, a topic that no summary counts (an external controller's "
                                     "commands) is complete once the plant has left and nothing came on it for this "
                                     "long, s"),
    NodeParameter("end_timeout_s", 30.0, "after the run's end, finalise at the latest this long after the plant has "
                                         "left, s, naming what is short (0: until every publisher has left)"),
    NodeParameter("max_wall_time_s", 0.0, "stop recording after this much wall-clock time, s (a cap, not the run's "
                                          "duration; 0: no cap)"),
    NodeParameter("sched_fifo_priority", 0, "SCHED_FIFO priority of every thread of the recorder, 1-99 "
                                            "(0: normal scheduling; ride-sim run sets it in realtime mode)"),
)

PLAYER = (
    NodeParameter("bag", "", "bag folder to play (required)"),
    NodeParameter("rate_factor", 1.0, "playback speed: 2.0 plays twice as fast"),
    NodeParameter("topics", [""], "topics to play (['']: every topic of the bag)"),
    NodeParameter("wait_for_subscribers", 0, "start once every topic has this many subscribers (0: after "
                                             "discovery_s and half a second for subscribers to match)"),
    NodeParameter("wait_timeout_s", 30.0, "give up (exit 2) when the subscribers have not come within this, s; "
                  "also how long the last messages may take to be acknowledged at the end"),
    NodeParameter("discovery_s", 2.0, "look at the ROS graph this long before publishing, s: a live run there (a "
                                      "plant node or a run_config publisher) is refused with exit code 2"),
)

#: ROS's own parameters that the shipped file sets for a node (value, why)
ROS_PARAMETERS_IN_FILE: dict[str, dict[str, tuple[Any, str]]] = {
    "recorder": {"use_sim_time": (True, "ROS's own: bag time of the messages without a header stamp (the run "
                                        "configuration) on the run's sim time, as every stream's")},
}

#: node name -> its own parameters (besides the run parameters)
NODE_PARAMETERS: dict[str, tuple[NodeParameter, ...]] = {
    "plant": PLANT, "road": ROAD, "controller": CONTROLLER, "recorder": RECORDER, "player": PLAYER}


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
    ros_own = ROS_PARAMETERS_IN_FILE.get(header.rstrip(":"), {})
    params = [*params, *(NodeParameter(name, value, why) for name, (value, why) in ros_own.items())]
    width = max(len(f"{p.name}: {_yaml_value(p.default)}") for p in params)
    for p in params:
        entry = f"{p.name}: {_yaml_value(p.default)}"
        ro = "" if p.read_only else " [settable while running]"
        lines.append(f"    {entry.ljust(width)}  # {p.description}{ro}")


def parameter_file_text(nodes: dict[str, tuple[NodeParameter, ...]] | None = None) -> str:
    """The shipped ``config/run/default.yaml``: every parameter of every node with its default."""
    nodes = NODE_PARAMETERS if nodes is None else nodes
    lines = ["# Every parameter of every ride_sim node, with its default (generated from ride_sim/core/parameters.py;",
             "# test/ride_sim/core/test_parameters.py checks that this file is what it generates). One file for the whole run:",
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
    """The parameter table of docs/PARAMETERS.md: every parameter of every node."""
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
    """``python -m ride_sim.core.parameters [--write]``: print (or write) config/run/default.yaml."""
    import sys
    from pathlib import Path

    args = sys.argv[1:] if argv is None else argv
    text = parameter_file_text()
    if "--write" in args:
        path = Path(__file__).resolve().parents[2] / "config" / "run" / "default.yaml"
        write_text_atomic(path, text)
        print(f"wrote {path}")
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
