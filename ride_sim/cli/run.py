"""``ride-sim run`` and ``ride-sim play``: co-simulation runs (one, or several with --compare) and
the replay of a bag."""

from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ride_sim.core import console
from ride_sim.core.errors import ConfigError
from ride_sim.core.run_summary import EXIT_FAULTS, EXIT_INTERRUPTED
from ride_sim.cli.paths import bag_folder, input_path, output_folder
from ride_sim.ros.domains import choose_domain
from ride_sim.cli.common import add_run_arguments, close_names, number, positive_float, whole_number
from ride_sim.core.parameters import MODES, cli_help, run_parameter

if TYPE_CHECKING:  # imported by the commands when they run: `ride-sim --help` loads none of them
    from ride_sim.app import cosim
    from ride_sim.core.runconfig import RunConfig


#: a parameter file's recorder parameters that ``ride-sim run`` passes to its recorder
RECORDER_PASSED = ("stamp", "flush_period_s", "take_period_s", "status_period_s", "end_idle_s",
                   "end_timeout_s", "max_wall_time_s")
#: a parameter file's node parameters that are the base of a ``ride-sim run`` option (or, for
#: the start-up timeouts, of the one timeout the run gives every node)
OPTION_BASES = {("recorder", "bag"): "--bag", ("recorder", "storage"): "--storage",
                ("recorder", "overwrite"): "--overwrite", ("plant", "startup_timeout_s"): "",
                ("road", "startup_timeout_s"): "", ("controller", "startup_timeout_s"): ""}
#: nodes ``ride-sim run`` never starts: their sections are checked, not used
NOT_STARTED = ("player",)


@dataclass
class ParamsFile:
    """A ROS 2 parameter file as ``ride-sim run`` takes it.

    Attributes:
        run: the run parameters of the ``/**`` section (RunConfig names), as written.
        nodes: each node's own parameters as written ({node: {name: value}}), every name and
            type checked against ride_sim.core.parameters.NODE_PARAMETERS.
        source: the file's path, for messages.
    """

    run: dict[str, Any] = field(default_factory=dict)
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    source: str = ""

    def node_value(self, node: str, name: str) -> Any:
        """The node parameter as the file gives it, else None."""
        return self.nodes.get(node, {}).get(name)

    def recorder_parameters(self) -> dict[str, Any]:
        """The recorder parameters of :data:`RECORDER_PASSED` the file sets other than their
        defaults (s as floats)."""
        from ride_sim.core.parameters import RECORDER

        defaults = {p.name: p.default for p in RECORDER}
        given = self.nodes.get("recorder", {})
        return {k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                for k, v in given.items() if k in RECORDER_PASSED and v != defaults[k]}

    def startup_timeout_s(self) -> float | None:
        """The run's one start-up timeout for every node, s: the largest ``startup_timeout_s``
        the file sets other than its default for the plant, road or controller, else None."""
        from ride_sim.core.parameters import NODE_PARAMETERS

        given = []
        for node in ("plant", "road", "controller"):
            default = {p.name: p.default for p in NODE_PARAMETERS[node]}["startup_timeout_s"]
            value = self.node_value(node, "startup_timeout_s")
            if value is not None and float(value) != default:
                given.append(float(value))
        return max(given) if given else None

    def check_node_values_run_can_take(self) -> None:
        """Refuse a node value ``ride-sim run`` cannot honour: one it sets itself (the bag's
        topics, the peers a node waits for, ...) given other than its default.

        Raises:
            ConfigError: naming ``node.name`` and the value, for the first such value.
        """
        from ride_sim.core.parameters import NODE_PARAMETERS, ROS_PARAMETERS_IN_FILE

        for node, given in self.nodes.items():
            if node in NOT_STARTED:
                continue
            defaults = {p.name: p.default for p in NODE_PARAMETERS[node]}
            defaults.update({k: v for k, (v, _) in ROS_PARAMETERS_IN_FILE.get(node, {}).items()})
            for name, value in given.items():
                if (node, name) in OPTION_BASES or (node == "recorder" and name in RECORDER_PASSED):
                    continue
                default = defaults[name]
                empty = isinstance(default, list) and default == [""] and list(value) in ([], [""])
                if value != default and not empty:
                    raise ConfigError(f"{value!r}: ride-sim run sets this itself (it is for ros2 "
                                      f"run and ros2 launch); remove it from the file or set it "
                                      f"to {default!r}", source=self.source, key=f"{node}.{name}")


def _type_matches(value: Any, default: Any) -> bool:
    """Whether ``value`` is of the ROS parameter type of ``default`` (an integer is a double)."""
    from ride_sim.core.parameters import kind

    if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
        return True
    if isinstance(default, list):
        return isinstance(value, list) and all(isinstance(v, str) for v in value)
    return kind(value) == kind(default)


def read_params_file(path: str | os.PathLike) -> ParamsFile:
    """Read a ROS 2 parameter file of the shape of config/run/default.yaml.

    The ``/**`` section holds run parameters (every node reads them); a section named after a
    node (``plant``, ``road``, ``controller``, ``recorder``, ``player``, or with a leading
    ``/``) holds that node's own. A plain mapping of run parameters (no sections) is taken too.
    The file is read with the limits of every input YAML (ride_sim.core.config.safe_load_text).

    Args:
        path: the file.

    Returns:
        The file's run parameters and node parameters, names and types checked.

    Raises:
        ConfigError: one line naming the file and the section or ``node.name`` at fault: an
            unknown section, a section not of the form ``NAME: {ros__parameters: {...}}``, an
            unknown parameter (with the nearest known name), a value of the wrong type, or a
            run parameter in a node's section.
    """
    from ride_sim.core.config import read_text_file, safe_load_text
    from ride_sim.core.parameters import NODE_PARAMETERS, ROS_PARAMETERS_IN_FILE, kind
    from ride_sim.core.runconfig import RunConfig

    source = str(path)
    data = safe_load_text(read_text_file(path, what="YAML file"), source)
    if not isinstance(data, dict):
        raise ConfigError("expected a YAML mapping at the top level (a ROS 2 parameter file: "
                          "'/**:' and node sections)", source=source)
    sectioned = "/**" in data or any(isinstance(v, dict) and "ros__parameters" in v
                                     for v in data.values())
    if not sectioned:
        return ParamsFile(run={str(k): v for k, v in data.items()}, source=source)
    result = ParamsFile(source=source)
    run_names = set(RunConfig.names())
    for section, body in data.items():
        name = str(section)
        if not (isinstance(body, dict) and set(body) == {"ros__parameters"}
                and isinstance(body["ros__parameters"], dict)):
            raise ConfigError("expected a section of the form NAME: {ros__parameters: {...}}",
                              source=source, key=name)
        params = {str(k): v for k, v in body["ros__parameters"].items()}
        if name == "/**":
            result.run.update(params)
            continue
        node = name.removeprefix("/")
        if node not in NODE_PARAMETERS:
            raise ConfigError(f"unknown section (a parameter file has '/**' and the sections of "
                              f"the nodes: {', '.join(NODE_PARAMETERS)})", source=source, key=name)
        defaults = {p.name: p.default for p in NODE_PARAMETERS[node]}
        defaults.update({k: v for k, (v, _) in ROS_PARAMETERS_IN_FILE.get(node, {}).items()})
        for key, value in params.items():
            where = f"{node}.{key}"
            if key in run_names:
                raise ConfigError("a run parameter: put it in the '/**' section (every node "
                                  "reads it)", source=source, key=where)
            if key not in defaults:
                near = close_names(key, list(defaults))
                raise ConfigError(f"unknown parameter of node {node}; {near}it takes: "
                                  f"{', '.join(defaults)}", source=source, key=where)
            if not _type_matches(value, defaults[key]):
                raise ConfigError(f"expected a {kind(defaults[key])}, got {value!r} "
                                  f"({kind(value)})", source=source, key=where)
        result.nodes.setdefault(node, {}).update(params)
    return result


def config_from_args(args: argparse.Namespace, controller: str | None = None,
                     defaults: list[str] | None = None,
                     params: ParamsFile | None = None) -> RunConfig:
    """The run configuration: the parameter file's run parameters as the base, each option
    given on the command line over it; what neither gives is RunConfig's default.

    Args:
        args: the parsed command line (an option not given is None).
        controller: this run's controller (one of --compare), else ``args.controller``.
        defaults: gets the names of ``model`` and ``road`` when neither gives them (the run
            says which it takes).
        params: the ``--params-file``, read (read here from ``args.params_file`` when None).

    Returns:
        The checked RunConfig.

    Raises:
        ConfigError: one line naming the file's key or the option at fault.
    """
    from ride_sim.core.runconfig import RunConfig

    if params is None and getattr(args, "params_file", None):
        params = read_params_file(args.params_file)
    values: dict[str, Any] = {}
    chosen: set[str] = set()  # keys the params file or the command line gives
    if params is not None:
        chosen |= set(params.run)
        try:
            base = RunConfig.from_mapping(params.run, source=params.source, strict=True)
        except ConfigError as exc:  # (a value RunConfig's own check refuses names no file)
            if exc.source != "run":
                raise
            raise ConfigError(exc.detail, source=params.source, key=exc.key) from None
        values.update(base.to_mapping())
    given = {
        "model": args.model, "model_set": args.model_set, "road": args.road,
        "road_seed": args.seed, "road_speed_m_s": args.speed,
        "controller": controller or args.controller, "rate_hz": args.rate,
        "duration_s": args.duration, "mode": getattr(args, "mode", None),
        "actuator_delay_steps": args.actuator_delay, "tyre_lift_off": args.tyre_lift_off or None,
        "bump_stops": args.bump_stops or None,
        "clock_period_steps": getattr(args, "clock_period_steps", None),
        "sensors": getattr(args, "sensors", None),
        "sensor_models": getattr(args, "sensor_models", None),
        "sensor_seed": getattr(args, "sensor_seed", None),
    }
    for key, value in given.items():
        if value is not None:
            values[key] = value
            chosen.add(key)
    if defaults is not None:
        defaults += [key for key in ("model", "road") if key not in chosen]
    return RunConfig.from_mapping(values, source="argument")


def sensor_list(text: str) -> list[str]:
    """An argparse type: ``NAME[,NAME...]`` as a list of names (refused: an empty name)."""
    names = [n.strip() for n in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"expected NAME[,NAME...], e.g. body.z.vel,seat.z.acc; "
                                         f"got '{text}'")
    return names


def print_outcome(outcome: cosim.RunOutcome, file=None) -> None:
    p = outcome.plant
    file = sys.stdout if file is None else file  # the stdout of the time of the call
    cfg = outcome.config
    wait = p.get("first_answer_wait_s") or 0.0
    # (steps/s is the loop's: the steps after the controller's first answer, when that took a while)
    waited = f"; the first answer came {wait:.1f} s after the start" if wait >= 0.1 else ""
    print(f"{cfg.controller}: {p.get('steps')} steps of {cfg.model} on {cfg.road} in {p.get('wall_s', 0):.2f} s wall "
          f"({p.get('steps_per_s')} steps/s, {cfg.mode}{waited})", file=file)
    if cfg.mode == "realtime":
        print(f"  deadline misses {p.get('deadline_misses')} ({100 * p.get('deadline_miss_fraction', 0):.3f} %), "
              f"commands not in time {p.get('commands_not_in_time')}, measurement-to-command latency "
              f"p50 {p.get('latency_ms_p50', float('nan')):.3f} ms, p99 {p.get('latency_ms_p99', float('nan')):.3f} ms, "
              f"max {p.get('latency_ms_max', float('nan')):.3f} ms", file=file)
    faults, events = split_faults(p.get("faults") or [])
    for what, items in (("faults", faults), ("events", events)):
        if items:
            print(f"  {what}: {'; '.join(items[:5])}" + (f" ... ({len(items)} in all)" if len(items) > 5 else ""),
                  file=file)
    total = sum(outcome.recorded.values())
    # only what the line says: the counts of the nodes against the recorder's; any other
    # problem (fail-safe steps, a held road, a node lost) is a line of its own below
    if not outcome.published:
        recorded = "unknown (the nodes reported no counts)"
    else:
        short = outcome.short
        recorded = "yes" if not short else f"NO ({len(short)} topic{'s' if len(short) > 1 else ''} short)"
    print(f"  bag: {outcome.bag} ({total} messages, every published message recorded: {recorded})", file=file)
    for topic, (n, got) in outcome.extra.items():
        print(f"  note: {topic}: {got - n} messages more than the run's nodes published (another publisher in the "
              "domain)", file=file)
    for problem in outcome.problems:
        print(f"  problem: {problem}", file=file)


#: the figure of a --compare run, beside its bags (what ride_sim.analysis.figures.comfort_bars writes)
COMPARISON_FIGURE = "comfort.png"


def split_faults(entries: list[str]) -> tuple[list[str], list[str]]:
    """The plant summary's ``faults`` (``kind@step: detail``) as (faults, events): an event is what
    the plant records with level OK (ride_sim.core.loop_records.EVENTS, such as
    which node the commands are taken from, and a ``*_recovered``), not a fault."""
    from ride_sim.core.loop_records import is_event

    faults: list[str] = []
    events: list[str] = []
    for entry in entries:
        kind = str(entry).split("@", 1)[0].split(":", 1)[0].strip()
        (events if is_event(kind) else faults).append(str(entry))
    return faults, events


def comfort_lines(segments: list[dict]) -> list[str]:
    """The ISO 2631-1 summary of a run: each body segment's frequency-weighted a_w and its Annex C
    comfort class (``segments``: rows of ride_sim.analysis.report_run, keys label, weighting, a_w,
    unit, comfort)."""
    if not segments:
        return []
    width = max(len(s["label"]) for s in segments)
    lines = ["  ISO 2631-1: a_w (frequency-weighted r.m.s. acceleration) and comfort (Annex C class of a_w):"]
    for s in segments:
        comfort = s.get("comfort") or "(rotation: no comfort class)"
        lines.append(f"    {s['label']:{width}s}  {s['weighting']} a_w {s['a_w']:8.4g} {s['unit']:8s} {comfort}")
    return lines


def _analyse(outcome: cosim.RunOutcome):
    """The analysis of the run's bag (ride_sim.analysis.report_run), or None when the bag cannot be
    analysed (said on a line of its own: the run's own lines said why)."""
    from ride_sim.analysis.report_run import analyse_bag

    try:
        return analyse_bag(outcome.bag)
    except (ConfigError, OSError) as exc:
        print(f"  ISO 2631-1: the bag could not be analysed ({' '.join(str(exc).split())})")
        return None


def _compare(analyses: list, bag_root: Path) -> None:
    """The comparison of --compare: peak and a_w side by side with the % decrease (the tables of
    ``ride-sim analyse``), and the comfort figure beside the bags."""
    from ride_sim.analysis import figures
    from ride_sim.analysis.report_run import comparison_tables, unique_labels

    for a, label in zip(analyses, unique_labels([a.run for a in analyses])):
        a.label = label
    tables = {t.name: t for t in comparison_tables(analyses)}
    print()
    print("\n\n".join(tables[name].markdown() for name in ("compare_peak", "compare_a_w")))
    try:
        made = figures.comfort_bars(analyses, bag_root)  # written whole or not at all (ride_sim.core.files.atomic_output)
    except (OSError, ValueError) as exc:
        console.warning(f"run: the comparison figure could not be written: {' '.join(str(exc).split())}")
        return
    for path, caption in made:
        print(f"\nfigure: {path} ({caption[0].lower() + caption[1:]})")


def command_name() -> str:
    """How to call ride-sim again from here: ``ride-sim`` when that is on the PATH and the program
    running, else the path it was called by (``make run`` calls .venv/bin/ride-sim)."""
    import shutil

    called = sys.argv[0] if sys.argv and Path(sys.argv[0]).name == "ride-sim" else None
    if called is None:
        return "ride-sim"
    found = shutil.which("ride-sim")
    return "ride-sim" if found and Path(found).resolve() == Path(called).resolve() else called


def compare_list(text: str | None, default: str | None) -> list[str | None]:
    """The controllers of ``--compare C1,C2,...`` (refused: an empty name, one given twice)."""
    if text is None:
        return [default]
    names = [c.strip() for c in text.split(",")]
    if not any(names):
        raise ConfigError(f"'{text}' names no controller (give C1,C2,...)", source="argument", key="--compare")
    if not all(names):
        raise ConfigError(f"'{text}' has an empty controller name", source="argument", key="--compare")
    folders = [bag_name(c) for c in names]
    twice = sorted({f for f in folders if folders.count(f) > 1})
    if twice:
        raise ConfigError(f"'{text}' gives '{twice[0]}' twice (each controller gets a bag folder of that name)",
                          source="argument", key="--compare")
    return names


def bag_name(controller: str) -> str:
    """The sub-folder of a --compare run: the controller's name (a path: its file name without .yaml)."""
    return Path(controller).stem if controller.endswith((".yaml", ".yml")) or os.sep in controller else controller


def namespace_option(text: str) -> str:
    """An argparse type: a ROS namespace (``car1``, ``/fleet/car1``), as ``/car1``.

    Raises:
        argparse.ArgumentTypeError: Not a valid ROS namespace (the reason in one line).
    """
    from ride_sim.wire.topics import check_namespace

    try:
        return check_namespace(text, key="--namespace")
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(exc.detail) from None


def _cmd_run(args: argparse.Namespace) -> int:
    from ride_sim.app import cosim, limits

    params = read_params_file(args.params_file) if args.params_file else ParamsFile()
    params.check_node_values_run_can_take()
    controllers = compare_list(args.compare, args.controller)
    defaults: list[str] = []
    configs = [config_from_args(args, c, defaults, params) for c in controllers]
    # the recorder's section is the base of --bag, --storage and --overwrite
    bag = args.bag or params.node_value("recorder", "bag")
    if not bag:
        raise ConfigError("the bag folder to write is required: give --bag DIR (or bag in the "
                          "recorder section of the --params-file)", source="argument", key="--bag")
    storage = args.storage or params.node_value("recorder", "storage") or "mcap"
    if storage not in ("mcap", "sqlite3"):
        raise ConfigError(f"unknown storage '{storage}' (choose from mcap, sqlite3)",
                          source=params.source, key="recorder.storage")
    args.storage = storage
    args.overwrite = bool(args.overwrite or params.node_value("recorder", "overwrite"))
    node_options: dict[str, Any] = {}
    if params.recorder_parameters():
        node_options["recorder_parameters"] = params.recorder_parameters()
    if params.startup_timeout_s() is not None:
        node_options["startup_timeout_s"] = params.startup_timeout_s()
    bag_root = Path(bag)
    several = len(configs) > 1
    names = [bag_name(c.controller) for c in configs]
    bags = [bag_root / n if several else bag_root for n in names]
    logs = [Path(args.log_dir) / n for n in names] if args.log_dir else [None] * len(configs)
    # every path, the budget and the disk, for every run, before the first starts
    budget = limits.Budget(allow_large=args.allow_large)
    if args.log_dir:
        output_folder(args.log_dir, option="--log-dir", create=False)
    reserved = 0.0
    scenarios = []  # each run's model, road and controller: built once, here
    for config, bag, log in zip(configs, bags, logs):
        bag_folder(bag, option="--bag", overwrite=args.overwrite)
        if log is not None:
            output_folder(log, option="--log-dir", create=False)
        scenario, estimate = cosim.prepare_run(config, budget=budget, bag=bag, storage=args.storage,
                                               reserved=reserved)
        scenarios.append(scenario)
        reserved += estimate
    if several:  # the comparison figure beside the bags: not replaced without --overwrite either
        figure = bag_root / COMPARISON_FIGURE
        if os.path.lexists(figure) and (not figure.is_file() or not args.overwrite):
            raise ConfigError(f"'{figure}' exists (the comparison figure of an earlier --compare; use --overwrite "
                              "to replace it)" if figure.is_file() else f"'{figure}' is in the way of the "
                              "comparison figure (not a file)", source="argument", key="--bag")
    domain = choose_domain(args.domain_id, default=None)  # --domain-id, else ROS_DOMAIN_ID, else a free one
    for key in dict.fromkeys(defaults):  # a run without --road must say which road it drives on
        print(f"{key}: {getattr(configs[0], key)} (default; --{key} to choose)", flush=True)
    if domain.domain_id is not None:  # on stdout: an error after it is still the one line on stderr
        print(domain.describe(), flush=True)
    outcomes = []
    analyses = []
    for config, bag, log, scenario in zip(configs, bags, logs, scenarios):
        if several:
            print(f"running {config.controller} ...", flush=True)
        try:
            outcome = cosim.run(config, bag, storage=args.storage, overwrite=args.overwrite,
                                progress=not args.quiet, log_dir=log, domain_id=domain.domain_id,
                                scenario=scenario, namespace=args.namespace, **node_options)
        except cosim.RunInterrupted as exc:
            console.error(f"run: {exc}")
            return EXIT_INTERRUPTED if exc.by_signal else EXIT_FAULTS
        print_outcome(outcome)
        analysis = _analyse(outcome)
        if analysis is not None:
            print("\n".join(comfort_lines(analysis.segments)), flush=True)
            # a linear tyre in tension: a validity warning (from the same analysis of the bag)
            from ride_sim.analysis.validity import print_lines

            print_lines(analysis.warnings, indent="  ")
        outcomes.append(outcome)
        analyses.append(analysis)
    bad = [o for o in outcomes if not o.complete]
    if several and all(a is not None for a in analyses):
        _compare(analyses, bag_root)
    if bad:
        console.error(f"run: {len(bad)} run(s) incomplete: {bad[0].problems[0]}")
        return EXIT_FAULTS
    print(f"\nbag{'s' if several else ''}: " + ", ".join(str(o.bag) for o in outcomes))
    print(f"next: {command_name()} analyse {bag_root} --out {bag_root.parent / (bag_root.name + '_analysis')}"
          f"   (every metric{' side by side' if several else ''}, figures and an HTML report)")
    return 0


def _cmd_play(args: argparse.Namespace) -> int:
    input_path(args.bag, option="BAG")
    domain = choose_domain(args.domain_id, default=0)  # --domain-id, else ROS_DOMAIN_ID, else 0
    if args.wait_for_subscribers < 0:
        raise ConfigError(f"must be >= 0, got {args.wait_for_subscribers}", source="argument",
                          key="--wait-for-subscribers")
    if not (math.isfinite(args.discovery_s) and args.discovery_s >= 0):
        raise ConfigError(f"must be a number >= 0, got {args.discovery_s:g}", source="argument", key="--discovery-s")
    if not (math.isfinite(args.wait_timeout_s) and args.wait_timeout_s > 0):
        raise ConfigError(f"must be a number > 0, got {args.wait_timeout_s:g}", source="argument",
                          key="--wait-timeout-s")
    try:  # after the arguments: those are checked the same with or without ROS 2
        from ride_sim.ros.player import play
    except ImportError as exc:  # the ROS 2 wheels (requirements-ros.txt) are not installed
        raise ConfigError(f"needs ROS 2 (rclpy) to publish, which this Python cannot import ({exc}); "
                          "install requirements-ros.txt (make setup does)", source="play") from None
    print(f"play: {domain.describe()}", flush=True)  # stdout: an error is the one line on stderr
    return play(args.bag, rate_factor=args.rate_factor, topics=args.topic, domain_id=domain.domain_id,
                wait_for_subscribers=args.wait_for_subscribers, wait_timeout_s=args.wait_timeout_s,
                discovery_s=args.discovery_s)


def add_run_commands(sub: Any) -> None:
    p = sub.add_parser("run", help="co-simulation through ROS 2 nodes, recorded to a bag",
                       description="Start the recorder, controller, road and plant as separate ROS 2 processes "
                                   "(own domain, localhost discovery), run for the duration, stop them cleanly, "
                                   "finalise the bag and print where it is. With --compare, run each controller "
                                   "back to back and print the comparison.")
    add_run_arguments(p)
    p.add_argument("--clock-period", type=whole_number, default=None, metavar="STEPS", dest="clock_period_steps",
                   help=cli_help("clock_period_steps"))
    p.add_argument("--mode", choices=MODES, default=None, help=cli_help("mode"))
    p.add_argument("--bag", "-b",
                   help="bag folder to write, created with its parents (with --compare: one "
                        "sub-folder each); the disk space it needs is checked first (required, "
                        "unless the --params-file's recorder section names one)")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default=None,
                   help="bag storage (default: the --params-file's, else mcap)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing bag folder")
    p.add_argument("--compare", metavar="C1,C2,...", help="run these controllers back to back and compare (each "
                                                          "once; every bag and limit is checked before the first)")
    p.add_argument("--params-file", metavar="FILE.yaml",
                   help="ROS 2 parameter file of the shape of config/run/default.yaml: the base "
                        "of the run (its '/**' run parameters, and the recorder's bag, storage "
                        "and timing); an option given on the command line overrides it, one not "
                        "given does not")
    p.add_argument("--sensors", type=sensor_list, default=None, metavar="NAME[,NAME...]",
                   help="plant outputs published on the sensors topic besides the default set, "
                        "e.g. body.z.vel for a controller of your own (ride-sim model info M "
                        "--sensors lists them)")
    p.add_argument("--log-dir", help="keep the nodes' logs here (default: a temporary folder)")
    p.add_argument("--sensor-model", action="append", dest="sensor_models", metavar="SENSOR=MODEL",
                   help=f"{cli_help('sensor_models', 'ideal sensors')} (repeatable)")
    p.add_argument("--sensor-seed", type=whole_number, default=None, metavar="N", help=cli_help("sensor_seed"))
    p.add_argument("--domain-id", type=whole_number, default=None, metavar="N",
                   help="run in this ROS domain (default: ROS_DOMAIN_ID when set, else a free one; printed at the "
                        "start); with --controller external, where your controller waits")
    p.add_argument("--namespace", type=namespace_option, default="/", metavar="NAME",
                   help="run every node in this ROS namespace (-r __ns:=/NAME; /clock remapped to "
                        "/NAME/clock), so that several runs share one ROS domain (--domain-id), "
                        "each recording only its own vehicle (default: none)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress")
    # an option not given is None: the --params-file's value, else the table's default, is taken
    p.set_defaults(func=_cmd_run, model_default=None, controller=None, duration=None, rate=None,
                   actuator_delay=None)
    # the model and road have defaults when a params file gives them (the table's: no RunConfig,
    # whose import loads numpy, is needed for --help)
    for action in p._actions:
        if action.dest in ("model", "road"):
            action.required = False
            action.help += (f" (default: the --params-file's, else {run_parameter(action.dest).default}, said "
                            "at the start)")
    p.set_defaults(model=None, road=None)

    q = sub.add_parser("play", help="republish a bag's topics with their original timing",
                       description="Republish a bag's topics with the original timing (scaled by --rate-factor), "
                                   "so other tools or a new controller can listen.")
    q.add_argument("bag", help="bag folder")
    q.add_argument("--rate-factor", type=positive_float, default=1.0, help="playback speed (2 = twice as fast)")
    q.add_argument("--topic", action="append", help="only this topic (repeatable; default all)")
    q.add_argument("--domain-id", type=whole_number, default=None, help="ROS domain to publish in (default: ROS_DOMAIN_ID when set, else 0; said at the start)")
    q.add_argument("--wait-for-subscribers", type=whole_number, default=0, metavar="N",
                   help="start once every topic has N subscribers (default: half a second after the publishers "
                        "exist)")
    q.add_argument("--wait-timeout-s", type=number("in s", "30 or 2.5", positive=False), default=30.0, metavar="S",
                   help="give up (exit 2) when the --wait-for-subscribers subscribers have not come within S "
                        "seconds; also how long the last messages may take to be acknowledged (default 30)")
    q.add_argument("--discovery-s", type=number("in s", "2 or 0.5", positive=False), default=2.0, metavar="S",
                   help="look at the ROS graph for S seconds before publishing, and refuse a domain with a live "
                        "run (default 2; a busy machine may need longer to discover a run's nodes)")
    q.set_defaults(func=_cmd_play)
