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
* Parameters fixed for the run (all the run parameters, what a node cannot change while it
  runs, and ROS's own ``use_sim_time``) are read-only: ``ros2 param set`` on one is refused.
* A parameter in the file or on the command line that no node of ride_sim declares (a typo
  such as ``modle``) stops the node with one line naming it and the nearest known name
  (:func:`refuse_unknown_parameters`, exit code 2). ROS's own parameters (``use_sim_time``,
  ``qos_overrides.*``, ...) are allowed.
"""

from __future__ import annotations

import difflib
import math
import re
import sys
from typing import Any, Iterable, Iterator, Mapping, Sequence

import yaml
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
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
    parameters = list(parameters)
    command_line_values(node, parameters, sys.argv, check=check)  # before the file's: see there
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


def _param_rules(argv: Sequence[str]) -> Iterator[tuple[str, str]]:
    """Each ``-p TARGET:=VALUE`` (``--param``) rule inside ``--ros-args`` of ``argv``, in order:
    (TARGET as written, ``NAME`` or ``NODE:NAME``; VALUE as written)."""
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
            target, sep, value = argv[i].partition(":=")
            if sep:
                yield target, value
        i += 1


def command_line_parameters(argv: Sequence[str]) -> dict[str, str]:
    """The ``-p NAME:=VALUE`` (``--param``) rules of the ROS arguments in ``argv`` that name no
    node, which ROS applies to every node: {NAME: VALUE as written}, the last one of a name."""
    return {name: value for name, value in _param_rules(argv) if ":" not in name}


# How rcl types a plain (unquoted) scalar of a parameter value (rcl_yaml_param_parser's
# get_value): these words are booleans, then what C's strtol reads whole is an integer, then
# what strtod reads whole is a double, else a string. A quoted scalar is always a string.
_RCL_TRUE = frozenset("Y y yes Yes YES true True TRUE on On ON".split())
_RCL_FALSE = frozenset("N n no No NO false False FALSE off Off OFF".split())
_RCL_SPECIAL = {f"{sign}.{word}": float(f"{sign or '+'}{word.lower()}")
                for sign in ("", "+", "-") for word in ("inf", "Inf", "INF")}
_RCL_SPECIAL.update({f".{word}": float("nan") for word in ("nan", "NaN", "NAN")})
_STRTOL = re.compile(r"\s*([+-]?)(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)")
_STRTOD = re.compile(r"\s*[+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|inf(inity)?|nan)",
                     re.IGNORECASE)


def rcl_scalar(text: str, quoted: bool = False) -> Any:
    """One scalar of a parameter value typed as rcl types it.

    Args:
        text: The scalar's text.
        quoted: Whether it was single- or double-quoted (then it is a string).

    Returns:
        A bool, int, float or str: what the node receives for it.
    """
    if quoted:
        return text
    if text in _RCL_TRUE or text in _RCL_FALSE:
        return text in _RCL_TRUE
    whole = _STRTOL.fullmatch(text)
    if whole:
        digits = whole.group(2)
        base = 16 if digits[:2] in ("0x", "0X") else 8 if len(digits) > 1 and digits[0] == "0" else 10
        value = int(whole.group(1) + digits, base)
        if -(2 ** 63) <= value < 2 ** 63:  # strtol's range; past it, strtod's turn
            return value
    if text in _RCL_SPECIAL:
        return _RCL_SPECIAL[text]
    if _STRTOD.fullmatch(text):
        value = float(text)
        if math.isfinite(value) or "inf" in text.lower() or "nan" in text.lower():
            return value  # (an overflow is ERANGE for strtod: rcl keeps the text)
    return text


def rcl_value(text: str) -> Any:
    """The value of ``-p NAME:=VALUE`` as the node receives it: ``VALUE`` read as YAML by rcl,
    scalars typed by :func:`rcl_scalar`, a flow sequence (``[a, b]``) as a list of them."""
    try:
        node = yaml.compose(text)
    except yaml.YAMLError:
        return text
    if isinstance(node, yaml.ScalarNode):
        return rcl_scalar(node.value, quoted=node.style in ("'", '"'))
    if isinstance(node, yaml.SequenceNode) and all(isinstance(n, yaml.ScalarNode) for n in node.value):
        return [rcl_scalar(n.value, quoted=n.style in ("'", '"')) for n in node.value]
    return text


def node_command_line_rules(node_names: Iterable[str], argv: Sequence[str]
                            ) -> dict[str, list[str]]:
    """The ``-p [NODE:]NAME:=VALUE`` rules of the ROS arguments in ``argv`` that reach a node:
    those naming no node and those naming one of ``node_names`` (its name, its fully qualified
    name); {NAME: [VALUE as written, ...]} in their order on the command line."""
    names = set(node_names)
    rules: dict[str, list[str]] = {}
    for target, value in _param_rules(argv):
        who, colon, name = target.rpartition(":")
        if not colon or who in names:
            rules.setdefault(name, []).append(value)
    return rules


def command_line_values(node: Node, parameters: Sequence[Parameter], argv: Sequence[str], *,
                        check: bool = True) -> dict[str, Any]:
    """The values that ``-p`` rules in ``argv`` give ``parameters`` of ``node``, checked.

    rcl drops a ``-p NAME:=VALUE`` of another type than a parameter file's entry of that name
    without a word (the file's value stays), so a wrong value on the command line must be
    found here, from the arguments, not from what the node received.

    Args:
        node: The node (its name and fully qualified name select the rules that reach it).
        parameters: Entries of the parameter table.
        argv: The process's arguments.
        check: Also check each value against its entry's constraint (a run parameter's may
            name other run parameters: :func:`declare_run_parameters` checks those).

    Returns:
        {name: value} of the parameters a rule gives (the last rule of a name), in the
        parameter's type.

    Raises:
        ConfigError: One line naming the parameter and the value given: of the wrong type, out
            of range or not one of its choices.
    """
    rules = node_command_line_rules((node.get_name(), node.get_fully_qualified_name()), argv)
    values: dict[str, Any] = {}
    for p in parameters:
        for text in rules.get(p.name, ()):  # every one: rcl does not say which one it kept
            source = _rule_source(node, p.name, text)
            value = coerce(p, rcl_value(text), source)
            if check:
                check_value(p, value, source)
            values[p.name] = value
    return values


def _rule_source(node: Node, name: str, text: str) -> str:
    return f"command line of node {node.get_name()} (-p {name}:={text})"


def shadowed_command_line_parameters(node_name: str, overrides: Mapping[str, RosParameter],
                                     declared: Mapping[str, Any], argv: Sequence[str]) -> list[str]:
    """A warning for each ``-p NAME:=VALUE`` in ``argv`` that did not take effect on this node.

    ROS puts a node's own section of a parameter file (``recorder:`` in
    config/run/default.yaml) over ``-p NAME:=VALUE``, which is for every node, whatever their
    order on the command line, and a file given after ``-p`` over it too;
    ``-p NODE:NAME:=VALUE`` after the file names the node and wins. So ``-p bag:=DIR`` with the
    default parameter file would record to the default folder, without a word.
    """
    lines = []
    for name, text in command_line_parameters(argv).items():
        if name not in declared or name not in overrides:
            continue
        wanted = rcl_value(text)
        got = overrides[name].value
        if isinstance(got, (int, float)) and not isinstance(got, bool):
            same = isinstance(wanted, (int, float)) and not isinstance(wanted, bool) \
                and float(got) == float(wanted)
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
    # the run parameters a node takes without using them (the recorder's, the player's): a bad
    # value is refused all the same, as the nodes that use it refuse it
    unused = [p for p in run_parameters() if p.name not in set(declared)]
    source = f"parameters of node {node.get_name()}"
    given = {p.name: coerce(p, overrides[p.name].value, source) for p in unused if p.name in overrides}
    check_run_rules(node, unused, given)
    RunConfig.from_mapping(given, source=source)


#: Why a node refuses to change ``use_sim_time`` (``ros2 param set NODE use_sim_time ...``).
USE_SIM_TIME_FIXED = ("use_sim_time is read-only: a ride_sim node keeps the time base it started "
                      "with for the whole run (give it at the start: -p use_sim_time:=true or the "
                      "parameter file)")


def lock_use_sim_time(node: Node) -> None:
    """Make ROS's own ``use_sim_time`` of ``node`` read-only: a SetParameters request for it (any
    value) is refused with :data:`USE_SIM_TIME_FIXED` as the reason.

    rclpy declares it on every node, changeable; a node whose clock switched between wall and
    sim time mid-run would stamp one run on two time bases.
    """
    def refuse(parameters):
        if any(p.name == "use_sim_time" for p in parameters):
            return SetParametersResult(successful=False, reason=USE_SIM_TIME_FIXED)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(refuse)


def declare_run_parameters(node: Node, extra: Sequence[Parameter] = ()
                           ) -> tuple[RunConfig, dict[str, Any]]:
    """Declare the run parameters and ``extra`` node-specific ones; return the run
    configuration and the extras' values. Unknown parameters are refused, and ``use_sim_time``
    made read-only (:func:`lock_use_sim_time`)."""
    run = run_parameters()
    lock_use_sim_time(node)
    values = declare(node, run, check=False)
    values.update(declare(node, extra))
    refuse_unknown_parameters(node, [p.name for p in extra])
    source = f"parameters of node {node.get_name()}"
    run_values = {p.name: values[p.name] for p in run}
    check_run_rules(node, run, run_values)
    config = RunConfig.from_mapping(run_values, source=source)
    return config, {p.name: values[p.name] for p in extra}


def check_run_rules(node: Node, parameters: Sequence[Parameter], run_values: Mapping[str, Any]
                    ) -> None:
    """Check each ``-p`` rule of ``argv`` for a run parameter among ``parameters``, whether or not
    it took effect (see :func:`command_line_values`), with the run's other values
    ``run_values`` (what the node holds; missing ones: their defaults), as the table's checks of
    one run parameter may name others.

    Raises:
        ConfigError: One line naming the parameter and the value given.
    """
    rules = node_command_line_rules((node.get_name(), node.get_fully_qualified_name()), sys.argv)
    for p in parameters:
        for text in rules.get(p.name, ()):
            source = _rule_source(node, p.name, text)
            value = coerce(p, rcl_value(text), source)
            RunConfig.from_mapping({**run_values, p.name: value}, source=source)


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
