"""Node parameters: one typed, described descriptor each, read back checked; typos refused.

Every node of a run declares the run parameters (:data:`ride_sim.core.parameters.RUN`, the
fields of :class:`~ride_sim.core.runconfig.RunConfig`), so one ROS 2 parameter file (``/**:``
section, see ``config/run/default.yaml``) configures them all, plus its own
(:data:`ride_sim.core.parameters.NODE_PARAMETERS`, in the file's section named after the node).

* Each parameter gets a descriptor of its own, generated from the parameter table
  (``ros2 param describe`` reads its name, type, description and constraints from it),
  statically typed; an integer given for a floating-point parameter (``rate_hz:=2000``) is
  taken as that number. A node's own parameters are checked against the table's constraint
  as they are declared, the run parameters by :meth:`RunConfig.from_mapping` (one line naming
  the key and value).
* Parameters fixed for the run (all the run parameters, and what a node cannot change while
  it runs) are read-only: ``ros2 param set`` on one is refused.
* A parameter in the file or on the command line that no node of ride_sim declares (a typo
  such as ``modle``) stops the node with one line naming it and the nearest known name
  (:func:`refuse_unknown_parameters`, exit code 2). ROS's own parameters (``use_sim_time``,
  ``qos_overrides.*``, ...) are allowed.
"""

from __future__ import annotations

import difflib
import sys
from typing import Any, Iterable, Mapping, Sequence

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter as RosParameter
from std_msgs.msg import String

from ride_sim.core.errors import ConfigError
from ride_sim.core.parameters import Parameter, check_value, run_parameters
from ride_sim.core.parameters import kind as _kind
from ride_sim.core.runconfig import RunConfig
from ride_sim.ros.qos import LATCHED_QOS
from ride_sim.wire.topics import RUN_CONFIG

# Parameters every rclpy node has, or that ROS tools set on any node.
ROS_OWN_PARAMETERS = ("use_sim_time", "start_type_description_service", "start_parameter_event_publisher")
ROS_OWN_PREFIXES = ("qos_overrides.",)


def coerce(parameter: Parameter, given: Any, source: str) -> Any:
    """``given`` as a value of the parameter's type, or a one-line ConfigError naming it."""
    want = parameter.type
    if want == "double" and isinstance(given, int) and not isinstance(given, bool):
        return float(given)
    if want == "string array":
        if isinstance(given, (list, tuple)) and all(isinstance(v, str) for v in given):
            return list(given) or [""]
        if given in ("", None):
            return [""]
    elif _kind(given) == want:
        return given
    raise ConfigError(f"expected a {want}, got {given!r} ({_kind(given)})", source=source, key=parameter.name)


def descriptor(p: Parameter) -> ParameterDescriptor:
    """The ROS descriptor of a parameter of the table: name, type, description (with its unit),
    constraint and read-only flag."""
    unit = f" [{p.unit}]" if p.unit else ""
    return ParameterDescriptor(
        name=p.name, description=f"{p.description}{unit}", read_only=p.read_only,
        type=RosParameter.Type.from_parameter_value(p.ros_default).value,
        additional_constraints=p.check.text if p.check is not None else "")


def declare(node: Node, parameters: Iterable[Parameter], *, check: bool = True) -> dict[str, Any]:
    """Declare ``parameters`` on ``node`` (each with its own descriptor) from the node's overrides
    (parameter files, ``-p``); returns their values.

    Args:
        node: The node.
        parameters: Entries of the parameter table.
        check: Check each value against its entry's constraint (a run parameter's constraints
            may name other run parameters: :func:`declare_run_parameters` checks those whole).

    Raises:
        ConfigError: One line naming a value of the wrong type or outside its constraint.
    """
    overrides: Mapping[str, RosParameter] = getattr(node, "_parameter_overrides", {})  # rclpy has no public getter
    source = f"parameters of node {node.get_name()}"
    values: dict[str, Any] = {}
    for p in parameters:
        value = coerce(p, overrides[p.name].value, source) if p.name in overrides else p.ros_default
        if check:
            check_value(p, value, source)
        node.declare_parameter(p.name, value, descriptor(p), ignore_override=True)
        values[p.name] = value if not (isinstance(value, list) and value == [""]) else []
    for line in shadowed_command_line_parameters(node.get_name(), overrides, values, sys.argv):
        node.get_logger().warning(line)
    return values


def command_line_parameters(argv: Sequence[str]) -> dict[str, str]:
    """The ``-p NAME:=VALUE`` (``--param``) rules of the ROS arguments in ``argv`` that name no
    node, which ROS applies to every node: {NAME: VALUE as written}, the last one of a name."""
    rules: dict[str, str] = {}
    in_ros = False
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg == "--ros-args":
            in_ros = True
        elif arg == "--":
            in_ros = False
        elif in_ros and arg in ("-p", "--param") and i + 1 < len(argv):
            i += 1
            name, sep, value = argv[i].partition(":=")
            if sep and ":" not in name:
                rules[name] = value
        i += 1
    return rules


def shadowed_command_line_parameters(node_name: str, overrides: Mapping[str, RosParameter],
                                     declared: Mapping[str, Any], argv: Sequence[str]) -> list[str]:
    """A warning for each ``-p NAME:=VALUE`` in ``argv`` that did not take effect on this node.

    ROS puts a node's own section of a parameter file (``recorder:`` in
    config/run/default.yaml) over ``-p NAME:=VALUE``, which is for every node, whatever their
    order on the command line, and a file given after ``-p`` over it too;
    ``-p NODE:NAME:=VALUE`` after the file names the node and wins. So ``-p bag:=DIR`` with the
    default parameter file would record to the default folder, without a word.
    """
    import yaml

    lines = []
    for name, text in command_line_parameters(argv).items():
        if name not in declared or name not in overrides:
            continue
        try:
            wanted = yaml.safe_load(text) if text.strip() else ""
        except yaml.YAMLError:
            continue
        got = overrides[name].value
        if isinstance(got, (int, float)) and not isinstance(got, bool):
            try:  # (rcl reads 1e-3 as a number, YAML 1.1 as a string)
                same = float(got) == float(wanted)
            except (TypeError, ValueError):
                same = False
        else:
            same = (list(got) if isinstance(got, (list, tuple)) else got) == wanted
        if not same:
            lines.append(f"-p {name}:={text} does not apply to node {node_name}: a parameter file sets {name} "
                         f"({got!r}) over it (a node's own section of a file wins over -p NAME:=VALUE, which is for "
                         f"every node, and so does a file given after it); to set it, put "
                         f"-p {node_name}:{name}:={text} after --params-file")
    return lines


def _edit_distance(a: str, b: str) -> int:
    """Optimal string alignment distance: insertions, deletions, substitutions, adjacent swaps."""
    d = [[max(i, j) if i == 0 or j == 0 else 0 for j in range(len(b) + 1)] for i in range(len(a) + 1)]
    for i in range(1, len(a) + 1):
        for j in range(1, len(b) + 1):
            cost = a[i - 1] != b[j - 1]
            d[i][j] = min(d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost)
            if i > 1 and j > 1 and a[i - 1] == b[j - 2] and a[i - 2] == b[j - 1]:
                d[i][j] = min(d[i][j], d[i - 2][j - 2] + 1)
    return d[-1][-1]


def nearest(name: str, known: Iterable[str]) -> str | None:
    """The known name a typo most likely meant (a swap counts as one edit; ties: the same length)."""
    ranked = sorted(known, key=lambda k: (_edit_distance(name, k), abs(len(k) - len(name)),
                                          -difflib.SequenceMatcher(None, name, k).ratio()))
    if ranked and _edit_distance(name, ranked[0]) <= max(2, len(name) // 3):
        return ranked[0]
    return None


def known_to_ros(name: str) -> bool:
    return name in ROS_OWN_PARAMETERS or name.startswith(ROS_OWN_PREFIXES)


def refuse_unknown_parameters(node: Node, declared: Iterable[str]) -> None:
    """A ConfigError for the first override that is neither declared, a run parameter nor ROS's own."""
    overrides = getattr(node, "_parameter_overrides", {})
    known = set(declared) | set(RunConfig.names())
    for name in overrides:
        if name in known or known_to_ros(name):
            continue
        near = nearest(name, known)
        hint = f" (did you mean '{near}'?)" if near else ""
        own = sorted(set(declared))
        raise ConfigError(f"unknown parameter{hint}; besides the run parameters (config/run/default.yaml) node "
                          f"{node.get_name()} takes: {', '.join(own) or 'none'}",
                          source=f"parameters of node {node.get_name()}", key=name)


def declare_run_parameters(node: Node, extra: Sequence[Parameter] = ()
                           ) -> tuple[RunConfig, dict[str, Any]]:
    """Declare the run parameters and ``extra`` node-specific ones; return the run
    configuration and the extras' values. Unknown parameters are refused."""
    run = run_parameters()
    values = declare(node, run, check=False)
    values.update(declare(node, extra))
    refuse_unknown_parameters(node, [p.name for p in extra])
    source = f"parameters of node {node.get_name()}"
    config = RunConfig.from_mapping({p.name: values[p.name] for p in run}, source=source)
    return config, {p.name: values[p.name] for p in extra}


class PlantConfigCheck:
    """The plant's latched run configuration, compared with this node's (road, controller).

    Subscribes to the run-config topic (latched: a late subscriber gets it too). On its message
    :attr:`problem` becomes None (the configuration hashes agree,
    :meth:`RunConfig.physics_hash`) or one line naming the keys that differ; the node then stops
    with that line and a non-zero exit code (its ``_run``).
    """

    def __init__(self, node: Node, config: RunConfig):
        self.config = config
        self.received = False
        self.problem: str | None = None
        self.subscription = node.create_subscription(String, RUN_CONFIG.relative, self._on_message,
                                                     LATCHED_QOS)

    def _on_message(self, msg) -> None:
        self.received = True
        self.problem = self.config.plant_mismatch(msg.data)


def _usage_line(p: Parameter) -> str:
    unit = f" {p.unit}" if p.unit else ""
    valid = f"; {p.check.text}" if p.check is not None else ""
    return f"  {p.name} ({p.type}{unit}, default {p.ros_default!r}{valid}): {p.description}"


def usage(node_name: str, summary: str, extra: Sequence[Parameter] = (), run: bool = True) -> str:
    """``--help`` text of a node: how to start it and every parameter it takes."""
    lines = [f"usage: ros2 run ride_sim {node_name} [--help] [--ros-args --params-file FILE.yaml "
             "[-p NAME:=VALUE ...]]", "", summary.strip(), ""]
    if extra:
        lines.append(f"parameters of {node_name} (section '{node_name}:' of the parameter file):")
        lines += [_usage_line(p) for p in extra]
        lines.append("")
    if run:
        lines.append("run parameters (section '/**:' of the parameter file, shared by every node; read-only):")
        lines += [_usage_line(p) for p in run_parameters()]
        lines.append("")
    lines.append("config/run/default.yaml (installed as share/ride_sim/config/run/default.yaml) lists them all.")
    return "\n".join(lines)
