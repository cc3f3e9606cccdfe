"""Every parameter of every ride_sim node, in one table, without ROS.

Each entry (:class:`Parameter`) holds a parameter's name, type, default, unit, description, the
nodes that take it, whether it is fixed for the node's life and its check. Everything else is
generated from it:

* :class:`~ride_sim.core.runconfig.RunConfig` (its fields, defaults and validation:
  :func:`check_run_values`),
* the nodes' ROS parameter descriptors (:mod:`ride_sim.ros.params`),
* the ``--help`` of the command-line options that set a run parameter (:func:`cli_help`),
* the shipped parameter file ``config/run/default.yaml`` (:func:`parameter_file_text`,
  ``python -m ride_sim.core.parameters --write``) and the table of docs/PARAMETERS.md
  (:func:`markdown_table`); ``test/ride_sim/core/test_parameters.py`` checks that both files are
  what the table generates.

A ROS 2 parameter file has the run parameters (:data:`RUN`, shared by every node) in its
``/**:`` section, and each node's own in a section named after the node. This module loads
nothing heavy (the command line's ``--help`` imports it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from ride_sim.core.errors import ConfigError

#: every node of a run reads the run parameters
ALL_NODES = ("plant", "road", "controller", "recorder", "player")
INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1  # what a ROS 2 integer parameter holds
TYPES = ("bool", "integer", "double", "string", "string array")

MODES = ("lockstep", "realtime")
OVERRUN_POLICIES = ("skip", "catch_up")
EXECUTORS = ("events", "single")

#: a check of one value: (value, every run value checked so far) -> the problem, or None
Problem = Callable[[Any, Mapping[str, Any]], "str | None"]


@dataclass(frozen=True)
class Check:
    """A parameter's constraint: its wording (``>= 1``) and the test that names a violation.

    Attributes:
        text: The constraint in words, for the docs and the ROS descriptor's
            ``additional_constraints``; also what an integer's type error says it must be.
        problem: ``problem(value, values)`` returns the one-line message for a bad ``value``
            (``values``: the run values before it in the table, already checked) or None.
    """

    text: str
    problem: Problem


@dataclass(frozen=True)
class Parameter:
    """One parameter: what it is, its type and default, and its check.

    Attributes:
        name: The ROS parameter name (and RunConfig field of a run parameter).
        type: One of :data:`TYPES` (the ROS parameter type).
        default: The default; a string array's is a list (``[]``: none; ``['']`` in ROS).
        unit: SI unit of a number (``s``, ``Hz``, ``m/s``), or ``""``.
        description: What it means, one line.
        nodes: The nodes that declare it (:data:`ALL_NODES` for a run parameter).
        read_only: Fixed for the node's life (``ros2 param set`` is refused).
        check: Its constraint beyond the type (None: any value of the type).
        physics: A run parameter the run's numbers depend on: it is in the configuration hash
            (:func:`ride_sim.core.runconfig.RunConfig.physics_hash`) that the road and
            controller compare with the plant's.
    """

    name: str
    type: str
    default: Any
    unit: str
    description: str
    nodes: tuple[str, ...]
    read_only: bool = True
    check: Check | None = None
    physics: bool = False

    def __post_init__(self) -> None:
        """Check the entry itself.

        Raises:
            ValueError: an unknown type, or a default that is not of the type (a bug in the table).
        """
        if self.type not in TYPES:
            raise ValueError(f"parameter {self.name}: unknown type {self.type!r}")
        if type_problem(self, self.default) is not None:
            raise ValueError(
                f"parameter {self.name}: default {self.default!r} is not a {self.type}"
            )

    @property
    def ros_default(self) -> Any:
        """The default as ROS holds it (an empty string array is ``['']``, so it keeps its type)."""
        return ros_value(self.type, self.default)

    def problem(self, value: Any, values: Mapping[str, Any]) -> str | None:
        """Why ``value`` is not a valid value of this parameter (None: it is)."""
        wrong = type_problem(self, value)
        if wrong is not None:
            return wrong
        if self.type == "integer" and not INT64_MIN <= value <= INT64_MAX:
            return (
                f"{value} does not fit a 64-bit integer (at most {INT64_MAX:,} = 2^63 - 1, "
                "what a ROS 2 integer parameter holds)"
            )
        return None if self.check is None else self.check.problem(value, values)


def ros_value(kind: str, value: Any) -> Any:
    """``value`` of a parameter of type ``kind`` as ROS holds it (empty string array: ``['']``)."""
    return (list(value) or [""]) if kind == "string array" else value


def type_problem(parameter: Parameter, value: Any) -> str | None:
    """Why ``value`` is not of the parameter's type (an int is a double too), or None."""
    kind = parameter.type
    if kind == "bool":
        return None if isinstance(value, bool) else f"expected true or false, got {value!r}"
    if kind == "integer":
        if isinstance(value, int) and not isinstance(value, bool):
            return None
        must = f" {parameter.check.text}" if parameter.check is not None else ""
        return f"must be a whole number{must}, got {value!r}"
    if kind == "double":
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return None
        must = f" {parameter.check.text}" if parameter.check is not None else ""
        return f"must be a number{must}, got {value!r}"
    if kind == "string":
        return None if isinstance(value, str) else f"expected a string, got {value!r}"
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
        return None
    return f"expected a list of strings, got {value!r}"


def kind(value: Any) -> str:
    """The ROS parameter type name of a value (``bool``, ``integer``, ``double``, ...)."""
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


# -- checks ----------------------------------------------------------------------------------
def at_least(minimum: float, note: str = "") -> Check:
    """A number or whole number ``>= minimum``.

    ``note`` says what the bound means, e.g. ``0: automatic``.
    """
    text = f">= {minimum:g}" + (f" ({note})" if note else "")

    def problem(value, values):
        if isinstance(value, float) and not math.isfinite(value) and not value > 0:
            return f"must be {text}, got {value!r}"
        if not value >= minimum:
            whole = "a whole number " if isinstance(value, int) else ""
            return f"must be {whole}{text}, got {value!r}"
        return None

    return Check(text, problem)


def finite_at_least(minimum: float, note: str = "") -> Check:
    """A finite number ``>= minimum``."""
    text = f">= {minimum:g}" + (f" ({note})" if note else "")

    def problem(value, values):
        if math.isfinite(value) and value >= minimum:
            return None
        return f"must be {text}, got {value!r}"

    return Check(text, problem)


def positive() -> Check:
    """A finite number > 0."""

    def problem(value, values):
        if math.isfinite(value) and value > 0:
            return None
        return f"must be a positive number, got {value!r}"

    return Check("> 0", problem)


def one_of(what: str, choices: tuple[str, ...]) -> Check:
    """One of ``choices`` (``what``: the word for the value in the message, e.g. ``mode``)."""

    def problem(value, values):
        if value in choices:
            return None
        return f"unknown {what} '{value}' (choose from {', '.join(choices)})"

    return Check(f"one of {', '.join(choices)}", problem)


def _block_within_window(value, values):
    ahead = values["road_ahead_samples"]
    if 1 <= value <= ahead:
        return None
    return f"must be a whole number 1-{ahead} (road_ahead_samples), got {value!r}"


def _clock_within_window(value, values):
    if value < 1:
        return f"must be a whole number >= 1, got {value!r}"
    block, ahead = values["road_block_samples"], values["road_ahead_samples"]
    if value + block - 1 <= ahead:
        return None
    # the road follows /clock and sends whole blocks only: between two clock messages the plant
    # takes clock_period_steps steps, all of whose road samples must already be out
    return (
        f"{value} with road_block_samples {block} is more than road_ahead_samples ({ahead}) "
        "allows (clock_period_steps + road_block_samples - 1 <= road_ahead_samples): the plant "
        "would wait for the road"
    )


def _priority(value, values):
    if value == 0 or 4 <= value <= 99:
        return None
    return f"must be 0 (normal scheduling) or 4-99, got {value!r}"


def _at_least_one_step(value, values):
    if not (math.isfinite(value) and value > 0):
        return f"must be a positive number, got {value!r}"
    rate = values["rate_hz"]
    return None if round(value * rate) >= 1 else f"{value} s at {rate} Hz is not one step"


WHOLE_AT_LEAST_ONE = at_least(1)


# -- the table -------------------------------------------------------------------------------
# The table is laid out by hand, one parameter per entry; the formatter would split every field
# onto its own line.
# fmt: off
def _run(name, type_, default, unit, description, check=None, *, physics=False) -> Parameter:
    return Parameter(name, type_, default, unit, description, ALL_NODES, True, check, physics)


#: the run parameters: every node reads them (read-only: fixed for the run); RunConfig's fields
RUN: tuple[Parameter, ...] = (
    _run("model", "string", "quarter_car", "",
         "shipped model name (config/models) or path to a model YAML", physics=True),
    _run("model_set", "string array", [], "",
         "KEY=VALUE model overrides by dotted key, e.g. 'parameters.seat_x_m=-0.4' ([''] for "
         "none)", physics=True),
    _run("road", "string", "seed_sine_bump", "",
         "shipped road name (config/roads) or path to a road YAML", physics=True),
    _run("road_seed", "integer", -1, "",
         "random-road seed; -1: the road file's own seed", at_least(-1, "-1: the road's own seed"),
         physics=True),
    _run("road_speed_m_s", "double", 0.0, "m/s",
         "vehicle speed over the road (m/s); 0: the road file's own speed",
         finite_at_least(0, "0: the road's own"), physics=True),
    _run("controller", "string", "passive", "",
         "passive, pid_seed, pid_tuned, skyhook, groundhook, lqr, a controller YAML path, or "
         "external (no ride_sim controller: one of your own publishes the commands)", physics=True),
    _run("rate_hz", "double", 1000.0, "Hz",
         "loop rate (Hz): one plant step, one measurement and one command per period", positive(),
         physics=True),
    _run("duration_s", "double", 5.0, "s", "simulated time of the run (s)",
         Check("> 0, at least one step", _at_least_one_step), physics=True),
    _run("mode", "string", "lockstep", "",
         "lockstep (deterministic, as fast as the loop answers) or realtime (wall-clock rate)",
         one_of("mode", MODES)),
    _run("actuator_delay_steps", "integer", 1, "",
         "the command answering measurement k acts in step k + this (>= 0; 0 only if the "
         "controller's sensors do not depend on the force at once)", at_least(0), physics=True),
    _run("tyre_lift_off", "bool", False, "",
         "tyres may leave the road (unilateral contact); false: linear tyre", physics=True),
    _run("bump_stops", "bool", False, "",
         "suspension bump stops (stiff end stops beyond the free travel)", physics=True),
    _run("sensors", "string array", [], "",
         "plant outputs published on /ride_sim/sensors besides the default set (ride-sim model "
         "info M --sensors) and what the controller reads, e.g. ['body.z.vel'] ([''] for none)",
         physics=True),
    _run("sensor_models", "string array", [], "",
         "sensor models, 'SENSOR=PRESET' (mems_accelerometer, lvdt) or 'SENSOR={noise_density: "
         "2e-4, bias: 0.01, quantisation: 0, lowpass_hz: 250, sample_rate_hz: 1000}' (SI units); "
         "[''] : ideal sensors", physics=True),
    _run("sensor_seed", "integer", 0, "",
         "seed of the sensor models' noise (each sensor draws from its own stream)", at_least(0),
         physics=True),
    _run("watchdog_timeout_s", "double", 0.0, "s",
         "fail-safe passive (zero actuator force) after this long without a command (s); 0: 5 "
         "periods in realtime, 5 s of wall time in lockstep", at_least(0, "0: automatic")),
    _run("road_ahead_samples", "integer", 200, "",
         "how many samples the road node publishes ahead of the plant", WHOLE_AT_LEAST_ONE),
    _run("road_block_samples", "integer", 50, "",
         "road samples per /ride_sim/road message (<= road_ahead_samples)",
         Check("1-road_ahead_samples", _block_within_window)),
    _run("state_block_samples", "integer", 50, "",
         "steps per /ride_sim/state and /ride_sim/outputs message (blocks; fewer messages per "
         "step; the last block may be shorter)", WHOLE_AT_LEAST_ONE),
    _run("clock_period_steps", "integer", 10, "",
         "/clock after every this many steps, and after the last (clock_period_steps + "
         "road_block_samples - 1 <= road_ahead_samples)", Check(">= 1", _clock_within_window)),
    _run("overrun_policy", "string", "catch_up", "",
         "realtime: what the plant does with ticks whose deadline passed while it was late: skip "
         "(take one step now, drop the missed ticks' deadlines and count them; sim time falls "
         "behind wall time, and the summary says by how much) or catch_up (take every missed "
         "step at once, sim time stays on wall time)", one_of("overrun policy", OVERRUN_POLICIES)),
    _run("realtime_priority", "integer", 50, "",
         "realtime mode: SCHED_FIFO priority of the plant's threads; controller -1, recorder -2, "
         "road -3 (0: normal scheduling; needs root or CAP_SYS_NICE)",
         Check("0 (normal scheduling) or 4-99", _priority)),
    _run("executor", "string", "events", "",
         "rclpy executor of the nodes: events (EventsExecutor) or single (SingleThreadedExecutor)",
         one_of("executor", EXECUTORS)),
    _run("run_id", "string", "", "",
         "a name for the run, recorded in the bag ('' : none)"),
)


def _own(node: str, name: str, type_: str, default: Any, unit: str, description: str,
         check: Check | None = None, read_only: bool = True) -> Parameter:
    return Parameter(name, type_, default, unit, description, (node,), read_only, check)


def _non_negative_s(note: str = "") -> Check:
    return finite_at_least(0, note)


PLANT = (
    _own("plant", "expect_recorder", "bool", True, "",
         "wait until a recorder subscribes to every topic before the first step, and until it "
         "holds everything before exiting"),
    _own("plant", "expect_controller", "bool", True, "",
         "wait for a publisher on the commands topic before the first step (only when the run has "
         "a controller)"),
    _own("plant", "startup_timeout_s", "double", 120.0, "s",
         "give up (exit 2, naming what is missing) if the peers do not connect within this (s); "
         "also how long the first command may take", positive()),
    _own("plant", "progress_period_s", "double", 1.0, "s",
         'print {"progress": fraction} to stderr this often (s; 0: never)',
         _non_negative_s("0: never")),
    _own("plant", "command_node", "string", "", "",
         "name of the node whose commands are taken, e.g. /my_controller (a relative name is in "
         "the plant's namespace; '': controller, the run's, for a ride_sim controller; for an "
         "external one, the first publisher whose command is valid)"),
    _own("plant", "road_node", "string", "road", "",
         "name of the node whose road samples are taken (a relative name, as the default, is in "
         "the plant's namespace; '': the first publisher whose sample fits; any other publisher "
         "is rejected, so a road publisher already in the domain cannot become the run's road)"),
)
ROAD = (
    _own("road", "expect_recorder", "bool", True, "",
         "wait for a recorder before publishing, and until it holds every road sample before "
         "exiting"),
    _own("road", "startup_timeout_s", "double", 120.0, "s",
         "give up if the plant (and recorder) do not subscribe to the road, or the plant's "
         "/clock does not reach this node, within this (s)", positive()),
)
CONTROLLER = (
    _own("controller", "expect_recorder", "bool", True, "",
         "before exiting, wait until a recorder holds every command sent"),
    _own("controller", "startup_timeout_s", "double", 120.0, "s",
         "give up if the plant (and recorder) do not subscribe to the commands within this (s)",
         positive()),
    _own("controller", "plant_node", "string", "plant", "",
         "name of the node whose measurements are answered (the run's plant; a relative name, as "
         "the default, is in the controller's namespace; '': the first publisher whose "
         "measurement is valid)"),
)

# The recorder and the player also read the run parameter ``executor`` (recorder) and tolerate
# every other run parameter of the file's ``/**`` section, which they do not use.
RECORDER = (
    _own("recorder", "bag", "string", "", "",
         "bag folder to create; '': a new folder ride_sim_YYYY_MM_DD-HH_MM_SS in the working "
         "directory (as ros2 bag record; an existing folder is never replaced unless overwrite)"),
    _own("recorder", "topics", "string array", [""], "",
         "what to record: topic names (the type from ride_sim's topic table, else from the first "
         "publisher seen), or 'NAME|pkg/msg/Type[|latched]'; ['']: ride_sim's whole topic table"),
    _own("recorder", "storage", "string", "mcap", "", "bag storage: mcap or sqlite3",
         one_of("storage", ("mcap", "sqlite3"))),
    _own("recorder", "overwrite", "bool", False, "",
         "replace the bag folder named by bag if it exists (only a bag folder)"),
    _own("recorder", "stamp", "string", "header", "",
         "bag time of a message: header (its header stamp, the sim time of its step; receive "
         "time for types without one) or receive (receive time for all)",
         one_of("stamp", ("header", "receive"))),
    _own("recorder", "flush_period_s", "double", 1.0, "s",
         "put what was recorded on disk this often, s (what a kill -9 can lose; 0: only at the "
         "end)", _non_negative_s("0: only at the end")),
    _own("recorder", "take_period_s", "double", 0.005, "s",
         "take the messages that have arrived this often, s, all in one batch (one wake-up per "
         "batch, not per message; a message waits at most this long in the middleware's queue, "
         "nothing is lost); 0: each as it arrives", _non_negative_s("0: each as it arrives")),
    _own("recorder", "status_period_s", "double", 0.2, "s",
         "publish ~/status (latched: messages recorded per topic) at most this often, s",
         positive()),
    _own("recorder", "exit_at_run_end", "bool", True, "",
         "finalise the bag and exit 0 once the run has ended: the plant's summary is in, every "
         "node publishing on the diagnostics topic has sent its summary (or left), and every "
         "topic holds what the summaries say was published or has no publisher left (false: "
         "record until SIGINT/SIGTERM)"),
    _own("recorder", "end_idle_s", "double", 1.0, "s",
         "after the run's end, a topic that no summary counts (an external controller's "
         "commands) is complete once the plant has left and nothing came on it for this long, s",
         _non_negative_s()),
    _own("recorder", "end_timeout_s", "double", 30.0, "s",
         "after the run's end, finalise at the latest this long after the plant has left, s, "
         "naming what is short (0: until every publisher has left)",
         _non_negative_s("0: until every publisher has left")),
    _own("recorder", "max_wall_time_s", "double", 0.0, "s",
         "stop recording after this much wall-clock time, s (a cap, not the run's duration; 0: "
         "no cap)", _non_negative_s("0: no cap")),
    _own("recorder", "sched_fifo_priority", "integer", 0, "",
         "SCHED_FIFO priority of every thread of the recorder, 1-99 (0: normal scheduling; "
         "ride-sim run sets it in realtime mode)",
         Check("0-99 (0: normal scheduling)", lambda v, _: None if 0 <= v <= 99 else
               f"must be a whole number 0-99 (0: normal scheduling), got {v!r}")),
)

PLAYER = (
    _own("player", "bag", "string", "", "", "bag folder to play (required)"),
    _own("player", "rate_factor", "double", 1.0, "",
         "playback speed: 2.0 plays twice as fast", positive()),
    _own("player", "topics", "string array", [""], "",
         "topics to play (['']: every topic of the bag)"),
    _own("player", "wait_for_subscribers", "integer", 0, "",
         "start once every topic has this many subscribers (0: after discovery_s and half a "
         "second for subscribers to match)", at_least(0)),
    _own("player", "wait_timeout_s", "double", 30.0, "s",
         "give up (exit 2) when the subscribers have not come within this, s; also how long the "
         "last messages may take to be acknowledged at the end", _non_negative_s()),
    _own("player", "discovery_s", "double", 2.0, "s",
         "look at the ROS graph this long before publishing, s: a live run there (a plant node "
         "or a run_config publisher) is refused with exit code 2", _non_negative_s()),
)

#: ROS's own parameters that the shipped file sets for a node (value, why)
ROS_PARAMETERS_IN_FILE: dict[str, dict[str, tuple[Any, str]]] = {
    "recorder": {"use_sim_time": (True, "ROS's own: bag time of the messages without a header "
                                        "stamp (the run configuration) on the run's sim time, as "
                                        "every stream's")},
}

#: node name -> its own parameters (besides the run parameters)
NODE_PARAMETERS: dict[str, tuple[Parameter, ...]] = {
    "plant": PLANT, "road": ROAD, "controller": CONTROLLER, "recorder": RECORDER, "player": PLAYER}

# fmt: on
RUN_BY_NAME: dict[str, Parameter] = {p.name: p for p in RUN}
PHYSICS: tuple[str, ...] = tuple(p.name for p in RUN if p.physics)

#: kept for the callers that name the old class
NodeParameter = Parameter


def run_parameters() -> list[Parameter]:
    """The run parameters every node declares (read-only: fixed for the run), in table order."""
    return list(RUN)


def run_parameter(name: str) -> Parameter:
    """The run parameter ``name`` (KeyError for another name)."""
    return RUN_BY_NAME[name]


def normalise_run_value(parameter: Parameter, value: Any) -> Any:
    """A run value in its field's form.

    An int for a double becomes a float; a string array a list without empty strings (ROS's
    ``['']``, None and ``''`` mean none). Other values are returned unchanged.
    """
    if parameter.type == "double" and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if parameter.type == "string array":
        if value in (None, ""):
            return []
        if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value):
            return [v for v in value if v]
    return value


def check_run_values(values: Mapping[str, Any], source: str = "run") -> None:
    """Check every run value against the table, in table order.

    Args:
        values: A value for every run parameter (normalised, :func:`normalise_run_value`).
        source: Where the values come from, for the message.

    Raises:
        ConfigError: One line naming the first bad key and its value.
    """
    seen: dict[str, Any] = {}
    for p in RUN:
        problem = p.problem(values[p.name], seen)
        if problem is not None:
            raise ConfigError(problem, source=source, key=p.name)
        seen[p.name] = values[p.name]


def check_value(parameter: Parameter, value: Any, source: str) -> None:
    """Check one value of a node's own parameter (its type and check), one line naming it."""
    problem = parameter.problem(value, {})
    if problem is not None:
        raise ConfigError(problem, source=source, key=parameter.name)


def cli_help(name: str, default: str | None = None) -> str:
    """``--help`` of a command-line option that sets the run parameter ``name``.

    Args:
        name: The run parameter.
        default: What the option does when not given, when that is not the table's default
            (e.g. "the road's own"); None: the table's default; "": say none (a required
            option, or one whose default the command states itself).

    Returns:
        The parameter's description, the run parameter it sets, and its default (argparse's
        ``%`` escaped).
    """
    p = RUN_BY_NAME[name]
    shown = _yaml_value(p.ros_default) if default is None else default
    said = f"; default {shown}" if shown else ""
    return f"{p.description} (run parameter {name}{said})".replace("%", "%%")


def whole_number(
    value: Any,
    key: str,
    *,
    source: str | None = None,
    minimum: int | None = None,
    maximum: int | None = None,
    note: str = "",
    integral_floats: bool = False,
) -> int:
    """The one whole-number check of ride_sim's inputs: ``value`` as an int, or one line naming it.

    Args:
        value: An int or a numpy integer (bool is refused; with ``integral_floats`` also a float
            that is a whole number, e.g. 3.0).
        key: The key, option or argument the value came as, for the message.
        source: Where it came from (a file, "argument", ...), for the message.
        minimum: The least value allowed (None: no bound).
        maximum: The largest value allowed (None: no bound).
        note: What a bound means, e.g. "-1: the road's own seed", shown after it.
        integral_floats: Whether a float that is a whole number is taken too.

    Returns:
        The value as a Python int.

    Raises:
        ConfigError: "must be a whole number >= 1, got 0.5" (the range as given).
    """
    if minimum is not None and maximum is not None:
        text = f" {minimum}-{maximum}"
    elif minimum is not None:
        text = f" >= {minimum}"
    elif maximum is not None:
        text = f" <= {maximum}"
    else:
        text = ""
    text += f" ({note})" if note else ""
    number = value
    if integral_floats and isinstance(value, float) and value.is_integer():
        number = int(value)
    elif not isinstance(value, (bool, int)) and hasattr(value, "__index__"):  # numpy integers
        number = value.__index__()
    below = minimum is not None and isinstance(number, int) and number < minimum
    above = maximum is not None and isinstance(number, int) and number > maximum
    if isinstance(number, bool) or not isinstance(number, int) or below or above:
        raise ConfigError(f"must be a whole number{text}, got {value!r}", source=source, key=key)
    return number


# -- generated files -------------------------------------------------------------------------
def _yaml_value(value: Any) -> str:
    import yaml

    text = yaml.safe_dump(value, default_flow_style=True, width=10_000)
    return text.strip().removesuffix("...").strip()


def _section(lines: list[str], header: str, params) -> None:
    lines.append(header)
    lines.append("  ros__parameters:")
    ros_own = ROS_PARAMETERS_IN_FILE.get(header.rstrip(":"), {})
    entries = [(p.name, p.ros_default, p.description, p.read_only) for p in params]
    entries += [(name, value, why, True) for name, (value, why) in ros_own.items()]
    width = max(len(f"{name}: {_yaml_value(value)}") for name, value, _, _ in entries)
    for name, value, description, read_only in entries:
        entry = f"{name}: {_yaml_value(value)}"
        ro = "" if read_only else " [settable while running]"
        lines.append(f"    {entry.ljust(width)}  # {description}{ro}")


def parameter_file_text(nodes: Mapping[str, tuple[Parameter, ...]] | None = None) -> str:
    """The shipped ``config/run/default.yaml``: every parameter of every node with its default."""
    nodes = NODE_PARAMETERS if nodes is None else nodes
    lines = [
        "# Every parameter of every ride_sim node, with its default (generated from "
        "ride_sim/core/parameters.py;",
        "# test/ride_sim/core/test_parameters.py checks that this file is what it generates). "
        "One file for the whole run:",
        "#   ros2 run ride_sim plant --ros-args --params-file config/run/default.yaml   "
        "(and road, controller,",
        "#   recorder, player), or ride-sim run --params-file config/run/default.yaml "
        "--bag out/bags/x",
        "# '/**' holds the run parameters, which every node reads (read-only); each node's "
        "own follow in",
        "# the section named after it.",
        "",
    ]
    _section(lines, "/**:", RUN)
    for node, params in nodes.items():
        if params:
            lines.append("")
            _section(lines, f"{node}:", params)
    return "\n".join(lines) + "\n"


def _row(node: str, p: Parameter) -> str:
    ro = "" if p.read_only else " (settable while running)"
    constraint = p.check.text if p.check is not None else ""
    return (
        f"| {node} | `{p.name}` | {p.type} | `{_yaml_value(p.ros_default)}` | {p.unit} | "
        f"{constraint} | "
        f"{p.description}{ro} |"
    )


def markdown_table(nodes: Mapping[str, tuple[Parameter, ...]] | None = None) -> str:
    """The parameter table of docs/PARAMETERS.md: every parameter of every node."""
    nodes = NODE_PARAMETERS if nodes is None else nodes
    rows = [
        "| node | parameter | type | default | unit | valid | meaning |",
        "|---|---|---|---|---|---|---|",
    ]
    rows += [_row("all (`/**`)", p) for p in RUN]
    for node, params in nodes.items():
        rows += [_row(node, p) for p in params]
    return "\n".join(rows)


def main(argv=None) -> int:
    """``python -m ride_sim.core.parameters [--write]``: print (or write) config/run/default.yaml.

    With ``--write`` it also writes the table of docs/PARAMETERS.md, between its markers.

    Returns:
        The exit status, 0.
    """
    import sys
    from pathlib import Path

    from ride_sim.core.files import write_text_atomic

    args = sys.argv[1:] if argv is None else argv
    text = parameter_file_text()
    if "--write" in args:
        root = Path(__file__).resolve().parents[2]
        path = root / "config" / "run" / "default.yaml"
        write_text_atomic(path, text)
        print(f"wrote {path}")
        docs = root / "docs" / "PARAMETERS.md"
        write_text_atomic(docs, with_docs_table(docs.read_text()))
        print(f"wrote {docs}")
    else:
        sys.stdout.write(text)
    return 0


DOCS_BEGIN = "<!-- parameter table: generated by ride_sim.core.parameters.markdown_table -->"
DOCS_END = "<!-- end of parameter table -->"


def with_docs_table(doc: str) -> str:
    """docs/PARAMETERS.md's text with the generated table between its two marker lines."""
    head, sep, rest = doc.partition(DOCS_BEGIN)
    _, sep_end, tail = rest.partition(DOCS_END)
    if not sep or not sep_end:
        raise ValueError(f"docs/PARAMETERS.md lacks the lines {DOCS_BEGIN} and {DOCS_END}")
    return f"{head}{DOCS_BEGIN}\n{markdown_table()}\n{DOCS_END}{tail}"


if __name__ == "__main__":
    raise SystemExit(main())
