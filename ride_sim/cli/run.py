"""``ride-sim run`` and ``ride-sim play``: co-simulation runs (one, or several with --compare) and
the replay of a bag."""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ride_sim.core import console
from ride_sim.core.errors import ConfigError
from ride_sim.cli.paths import bag_folder, input_path, output_folder
from ride_sim.ros.domains import choose_domain
from ride_sim.cli.common import add_run_arguments, number, positive_float, whole_number
from ride_sim.core.parameters import MODES, cli_help, run_parameter

if TYPE_CHECKING:  # imported by the commands when they run: `ride-sim --help` loads none of them
    from ride_sim.app import cosim
    from ride_sim.core.runconfig import RunConfig


def config_from_args(args: argparse.Namespace, controller: str | None = None,
                     defaults: list[str] | None = None) -> RunConfig:
    """The RunConfig of the command line over the ``--params-file``; ``defaults`` gets the names of
    the model and road taken by default (given by neither)."""
    from ride_sim.core.config import load_yaml
    from ride_sim.core.runconfig import RunConfig

    base: dict[str, Any] = {}
    chosen: set[str] = set()  # keys the params file or the command line gives
    if getattr(args, "params_file", None):
        data = load_yaml(args.params_file)
        chosen |= {str(k) for k in data}
        base.update(RunConfig.from_mapping(data, source=str(args.params_file), strict=True).to_mapping())
    values = dict(base)
    given = {
        "model": args.model, "model_set": args.model_set, "road": args.road,
        "road_seed": args.seed, "road_speed_m_s": args.speed, "controller": controller or args.controller,
        "rate_hz": args.rate, "duration_s": args.duration, "mode": getattr(args, "mode", None),
        "actuator_delay_steps": args.actuator_delay, "tyre_lift_off": args.tyre_lift_off or None,
        "bump_stops": args.bump_stops or None, "clock_period_steps": getattr(args, "clock_period_steps", None),
        "sensor_models": getattr(args, "sensor_models", None), "sensor_seed": getattr(args, "sensor_seed", None),
    }
    for key, value in given.items():
        if value is not None:
            values[key] = value
            chosen.add(key)
    if defaults is not None:
        defaults += [key for key in ("model", "road") if key not in chosen]
    return RunConfig.from_mapping(values, source="argument")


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
    the plant records with level OK (ride_sim.ros.plant_node.publish_faults: its EVENTS, such as
    which node the commands are taken from, and a ``*_recovered``), not a fault."""
    from ride_sim.ros.plant_node import EVENTS

    faults: list[str] = []
    events: list[str] = []
    for entry in entries:
        kind = str(entry).split("@", 1)[0].split(":", 1)[0].strip()
        (events if kind in EVENTS or kind.endswith("recovered") else faults).append(str(entry))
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


def compare_list(text: str | None, default: str) -> list[str]:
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


def _cmd_run(args: argparse.Namespace) -> int:
    from ride_sim.app import cosim, limits

    controllers = compare_list(args.compare, args.controller)
    defaults: list[str] = []
    configs = [config_from_args(args, c, defaults) for c in controllers]
    bag_root = Path(args.bag)
    several = len(configs) > 1
    bags = [bag_root / bag_name(c) if several else bag_root for c in controllers]
    logs = [Path(args.log_dir) / bag_name(c) for c in controllers] if args.log_dir else [None] * len(controllers)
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
            outcome = cosim.run(config, bag, storage=args.storage, overwrite=args.overwrite, progress=not args.quiet,
                                log_dir=log, domain_id=domain.domain_id, scenario=scenario)
        except cosim.RunInterrupted as exc:
            console.error(f"run: {exc}")
            return 1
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
        return 1
    print(f"\nbag{'s' if several else ''}: " + ", ".join(str(o.bag) for o in outcomes))
    print(f"next: {command_name()} analyse {bag_root} --out {bag_root.parent / (bag_root.name + '_analysis')}"
          f"   (every metric{' side by side' if several else ''}, figures and an HTML report)")
    return 0


def _cmd_play(args: argparse.Namespace) -> int:
    from ride_sim.ros.player import play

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
    p.add_argument("--bag", "-b", required=True, help="bag folder to write, created with its parents (with --compare: "
                                                      "one sub-folder each); the disk space it needs is checked "
                                                      "first")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="bag storage (default mcap)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing bag folder")
    p.add_argument("--compare", metavar="C1,C2,...", help="run these controllers back to back and compare (each "
                                                          "once; every bag and limit is checked before the first)")
    p.add_argument("--params-file", metavar="FILE.yaml", help="ROS 2 parameter file with run parameters "
                                                              "(command-line options override it)")
    p.add_argument("--log-dir", help="keep the nodes' logs here (default: a temporary folder)")
    p.add_argument("--sensor-model", action="append", dest="sensor_models", metavar="SENSOR=MODEL",
                   help=f"{cli_help('sensor_models', 'ideal sensors')} (repeatable)")
    p.add_argument("--sensor-seed", type=whole_number, default=None, metavar="N", help=cli_help("sensor_seed"))
    p.add_argument("--domain-id", type=whole_number, default=None, metavar="N",
                   help="run in this ROS domain (default: ROS_DOMAIN_ID when set, else a free one; printed at the "
                        "start); with --controller external, where your controller waits")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress")
    p.set_defaults(func=_cmd_run, model_default=None)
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
