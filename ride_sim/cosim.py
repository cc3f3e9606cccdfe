"""``ride-sim run``: the co-simulation through real ROS 2 nodes in separate processes.

It starts the recorder, the controller (unless passive), the road and the plant as separate
processes in a ROS domain of their own (discovery limited to this machine), passes them one ROS
2 parameter file, waits while the plant steps, stops the other nodes cleanly once the plant has
finished, finalises the bag and checks that every message published was recorded.

Ctrl-C or SIGTERM at any moment stops every node (the recorder last, so the bag is finalised and
opens), prints one line and exits non-zero; so does the crash of any node.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import ConfigError
from .runconfig import RunConfig

NODE_MODULES = {
    "recorder": "ride_sim.ros.recorder",
    "controller": "ride_controller.node",
    "road": "ride_road.node",
    "plant": "ride_sim.ros.plant_node",
}


class RunInterrupted(Exception):
    """Ctrl-C, SIGTERM, or a node that crashed: the run stopped before its end."""


@dataclass
class RunOutcome:
    bag: Path
    config: RunConfig
    plant: dict
    recorded: dict[str, int]
    published: dict[str, int]
    log_dir: Path
    problems: list[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        return not self.problems


def _json_lines(text: str) -> list[dict]:
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("{"):
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                pass
    return out


def _last_json(path: Path | None, key: str | None = None) -> dict | None:
    if path is None or not path.exists():
        return None
    lines = _json_lines(path.read_text(errors="replace"))
    if key is not None:
        lines = [d for d in lines if key in d]
    return lines[-1] if lines else None


def write_params_file(config: RunConfig, path: Path, extra: dict | None = None) -> Path:
    """The ROS 2 parameter file every node of the run reads (``/**`` applies to all nodes)."""
    params = config.ros_parameters()
    params.update(extra or {})
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": params}}, sort_keys=False))
    return path


def prepare_bag_path(bag: Path, overwrite: bool) -> None:
    if bag.exists():
        if not overwrite:
            raise ConfigError(f"bag '{bag}' exists (use --overwrite to replace it)", source="argument", key="--bag")
        if not (bag / "metadata.yaml").exists() and any(bag.iterdir()):
            raise ConfigError(f"'{bag}' exists and is not a bag: refusing to delete it", source="argument", key="--bag")
        shutil.rmtree(bag)
    bag.parent.mkdir(parents=True, exist_ok=True)


def check_run(config: RunConfig) -> None:
    """Build everything once here, so that configuration errors are one line before any node starts."""
    from .stability import check_closed_loop

    model = config.build_model()
    config.build_road()
    controller = config.build_controller(model)
    config.sensor_names(model, controller)
    check_closed_loop(model, controller, config.rate_hz, config.actuator_delay_steps)


def run(config: RunConfig, bag: str | os.PathLike, *, storage: str = "mcap", overwrite: bool = False,
        log_dir: str | os.PathLike | None = None, progress: bool = True, startup_timeout_s: float = 60.0,
        stream=None, on_started=None) -> RunOutcome:
    """One co-simulation run (see the module docstring).

    ``on_started(group)`` is called once every node process is started (tests use it to inject
    faults into the running processes).
    """
    from .ros import interfaces as itf
    from .ros.environment import ProcessGroup, module_command

    stream = stream or sys.stderr
    bag = Path(bag)
    check_run(config)
    prepare_bag_path(bag, overwrite)
    logs = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix="ride_sim_run_"))
    logs.mkdir(parents=True, exist_ok=True)
    active = config.controller not in ("passive", "none", "")
    params = write_params_file(config, logs / "params.yaml",
                               {"expect_recorder": True, "expect_controller": active,
                                "startup_timeout_s": float(startup_timeout_s), "progress_period_s": 0.2})
    ros_params = ["--ros-args", "--params-file", str(params)]
    topics = [t.spec for t in itf.TOPICS]
    group = ProcessGroup(log_dir=logs, sigint_timeout_s=10.0, sigterm_timeout_s=3.0)
    interrupted: list[str] = []

    def on_sigterm(signum, frame):
        interrupted.append("SIGTERM")
        raise RunInterrupted("stopped by SIGTERM")

    previous = signal.signal(signal.SIGTERM, on_sigterm) if _main_thread() else None
    problems: list[str] = []
    try:
        group.start("recorder", module_command(NODE_MODULES["recorder"], {
            # sim time: messages without a stamp of their own (the run configuration) get bag
            # time on the same time base as the streams
            "bag": str(bag), "storage": storage, "topics": topics, "use_sim_time": True,
            # realtime: SCHED_FIFO just below the loop's nodes (RunConfig.priority_of)
            "sched_fifo_priority": config.priority_of("recorder")}))
        if active:
            group.start("controller", [sys.executable, "-m", NODE_MODULES["controller"], *ros_params])
        group.start("road", [sys.executable, "-m", NODE_MODULES["road"], *ros_params])
        plant = group.start("plant", [sys.executable, "-m", NODE_MODULES["plant"], *ros_params])
        if on_started is not None:
            on_started(group)
        _wait_for_plant(group, plant, config, progress, stream, startup_timeout_s, problems)
        others = [n for n in ("controller", "road") if n in group.processes]
        already = {n for n in others if group[n].returncode is not None}
        results = group.stop(others)
        for name in others:
            if name in already:
                continue
            # -2: SIGINT reached it in its last moments, after its own handler was gone
            if results[name].returncode not in (0, None, -signal.SIGINT):
                problems.append(f"{name} exited with code {results[name].returncode}: {_stderr_line(group[name])}")
        rec = group.stop(["recorder"])["recorder"]
        if rec.returncode != 0:
            problems.append(f"recorder exited with code {rec.returncode}: {_stderr_line(group['recorder'])}")
    except (KeyboardInterrupt, RunInterrupted) as exc:
        reason = "interrupted (Ctrl-C)" if isinstance(exc, KeyboardInterrupt) else str(exc)
        _stop_in_order(group)
        raise RunInterrupted(f"{reason}; the nodes were stopped and the bag at {bag} finalised") from None
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        group.close()
    plant_summary = _last_json(group["plant"]._stdout_path, "counts") or {}
    recorder_summary = _last_json(group["recorder"]._stdout_path, "counts") or {}
    published = dict(plant_summary.get("counts", {}))
    for name in ("road", "controller"):
        if name in group.processes:
            published.update((_last_json(group[name]._stdout_path, "counts") or {}).get("counts", {}))
    recorded = dict(recorder_summary.get("counts", {}))
    for topic, n in published.items():
        if recorded.get(topic, 0) != n:
            problems.append(f"{topic}: published {n}, recorded {recorded.get(topic, 0)}")
    if plant_summary.get("error"):
        problems.append(f"plant: {plant_summary['error']}")
    if plant_summary.get("failsafe_steps"):
        problems.append(f"{plant_summary['failsafe_steps']} steps ran fail-safe passive (no command in time)")
    if plant_summary.get("road_held_steps") and config.mode == "lockstep":
        problems.append(f"{plant_summary['road_held_steps']} steps ran on a held road sample")
    return RunOutcome(bag, config, plant_summary, recorded, published, logs, problems)


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _stderr_line(proc) -> str:
    tail = [line for line in proc.stderr_tail(20).splitlines() if line.strip() and not line.startswith("{")]
    return tail[-1].strip() if tail else "(no message)"


def _stop_in_order(group) -> None:
    """Plant, road and controller first, the recorder last (so it records what they sent)."""
    try:
        group.stop([n for n in ("plant", "road", "controller") if n in group.processes])
    finally:
        if "recorder" in group.processes:
            group.stop(["recorder"])


def _wait_for_plant(group, plant, config: RunConfig, progress: bool, stream, startup_timeout_s: float,
                    problems: list[str]) -> None:
    """Until the plant has finished. A lost controller or road is a fault the plant rides
    through (fail-safe passive, held road sample): noted in ``problems``, the run goes on. A lost
    recorder or plant ends the run."""
    started = time.monotonic()
    last_print = 0.0
    long_run = config.duration_s >= 2.0
    noted: set[str] = set()
    while True:
        for name, proc in group.processes.items():
            code = proc.returncode
            if code is None or name == "plant" or name in noted or (code == 0 and name == "road"):
                continue  # (the road exits 0 by itself once the plant has every sample)
            if name == "recorder":
                _stop_in_order(group)
                raise RunInterrupted(f"the recorder stopped (exit code {code}: {_stderr_line(proc)})")
            noted.add(name)
            what = "fail-safe passive (zero actuator force)" if name == "controller" else "on the last road sample"
            problems.append(f"the {name} node died (exit code {code}) during the run; the plant went on {what}")
            if progress:
                print(f"\nride-sim: warning: the {name} node died (exit code {code}); the plant goes on {what}",
                      file=stream, flush=True)
        code = plant.returncode
        if code is not None:
            if code != 0:
                _stop_in_order(group)
                raise RunInterrupted(f"the plant node stopped (exit code {code}: {_stderr_line(plant)})")
            if progress and long_run:
                print(f"\r  {config.duration_s:7.2f} / {config.duration_s:g} s simulated", file=stream, flush=True)
            return
        now = time.monotonic()
        if progress and long_run and now - last_print >= 1.0:
            last_print = now
            info = _last_json(plant._stderr_path, "progress")
            if info is not None:
                print(f"\r  {info['progress'] * config.duration_s:7.2f} / {config.duration_s:g} s simulated",
                      end="", file=stream, flush=True)
        if now - started > startup_timeout_s + 10.0 * config.duration_s + 600.0:
            _stop_in_order(group)
            raise RunInterrupted("the run took far longer than expected; stopped")
        time.sleep(0.02)


# ----------------------------------------------------------------------------------------------
# command line


def config_from_args(args: argparse.Namespace, controller: str | None = None) -> RunConfig:
    base: dict[str, Any] = {}
    if getattr(args, "params_file", None):
        from .config import load_yaml

        data = load_yaml(args.params_file)
        base.update(RunConfig.from_mapping(data, source=str(args.params_file), strict=True).to_mapping())
    values = dict(base)
    given = {
        "model": args.model, "model_set": args.model_set, "road": args.road,
        "road_seed": args.seed, "road_speed_m_s": args.speed, "controller": controller or args.controller,
        "rate_hz": args.rate, "duration_s": args.duration, "mode": getattr(args, "mode", None),
        "actuator_delay_steps": args.actuator_delay, "tyre_lift_off": args.tyre_lift_off or None,
        "bump_stops": args.bump_stops or None, "clock_period_steps": getattr(args, "clock_period_steps", None),
    }
    for key, value in given.items():
        if value is not None:
            values[key] = value
    return RunConfig.from_mapping(values, source="argument")


def print_outcome(outcome: RunOutcome, file=sys.stdout) -> None:
    p = outcome.plant
    cfg = outcome.config
    print(f"{cfg.controller}: {p.get('steps')} steps of {cfg.model} on {cfg.road} in {p.get('wall_s', 0):.2f} s wall "
          f"({p.get('steps_per_s')} steps/s, {cfg.mode})", file=file)
    if cfg.mode == "realtime":
        print(f"  deadline misses {p.get('deadline_misses')} ({100 * p.get('deadline_miss_fraction', 0):.3f} %), "
              f"commands not in time {p.get('commands_not_in_time')}, measurement-to-command latency "
              f"p50 {p.get('latency_ms_p50', float('nan')):.3f} ms, p99 {p.get('latency_ms_p99', float('nan')):.3f} ms, "
              f"max {p.get('latency_ms_max', float('nan')):.3f} ms", file=file)
    if p.get("faults"):
        print(f"  faults: {'; '.join(p['faults'][:5])}" + (" ..." if len(p["faults"]) > 5 else ""), file=file)
    total = sum(outcome.recorded.values())
    print(f"  bag: {outcome.bag} ({total} messages, every published message recorded: "
          f"{'yes' if outcome.complete else 'NO'})", file=file)
    for problem in outcome.problems:
        print(f"  problem: {problem}", file=file)


def _cmd_run(args: argparse.Namespace) -> int:
    from .report import comparison_table

    controllers = [c.strip() for c in args.compare.split(",") if c.strip()] if args.compare else [args.controller]
    configs = [config_from_args(args, c) for c in controllers]
    bag_root = Path(args.bag)
    outcomes = []
    for config in configs:
        bag = bag_root / config.controller if len(configs) > 1 else bag_root
        if len(configs) > 1:
            print(f"running {config.controller} ...", flush=True)
        try:
            outcome = run(config, bag, storage=args.storage, overwrite=args.overwrite, progress=not args.quiet,
                          log_dir=args.log_dir and Path(args.log_dir) / config.controller)
        except RunInterrupted as exc:
            sys.stderr.write(f"ride-sim: error: run: {exc}\n")
            return 1
        print_outcome(outcome)
        outcomes.append(outcome)
    bad = [o for o in outcomes if not o.complete]
    if len(outcomes) > 1 or args.compare:
        print()
        print(comparison_table([o.bag for o in outcomes]))
    if bad:
        sys.stderr.write(f"ride-sim: error: run: {len(bad)} run(s) incomplete: {bad[0].problems[0]}\n")
        return 1
    print(f"bag{'s' if len(outcomes) > 1 else ''}: " + ", ".join(str(o.bag) for o in outcomes))
    return 0


def _cmd_play(args: argparse.Namespace) -> int:
    from .ros.player import play

    return play(args.bag, rate_factor=args.rate_factor, topics=args.topic, domain_id=args.domain_id,
                wait_for_subscribers=args.wait_for_subscribers)


def add_cosim_commands(sub: Any) -> None:
    from .cli import add_run_arguments, positive_float

    p = sub.add_parser("run", help="co-simulation through ROS 2 nodes, recorded to a bag",
                       description="Start the recorder, controller, road and plant as separate ROS 2 processes "
                                   "(own domain, localhost discovery), run for the duration, stop them cleanly, "
                                   "finalise the bag and print where it is. With --compare, run each controller "
                                   "back to back and print the comparison.")
    add_run_arguments(p)
    p.add_argument("--clock-period", type=int, default=None, metavar="STEPS", dest="clock_period_steps",
                   help="publish /clock after every STEPS steps (default 1: every step; fewer messages per step)")
    p.add_argument("--mode", choices=("lockstep", "realtime"), default=None,
                   help="lockstep: deterministic, as fast as possible (default); realtime: wall-clock rate")
    p.add_argument("--bag", "-b", required=True, help="bag folder to write (with --compare: one sub-folder each)")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="bag storage (default mcap)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing bag folder")
    p.add_argument("--compare", metavar="C1,C2,...", help="run these controllers back to back and compare")
    p.add_argument("--params-file", metavar="FILE.yaml", help="ROS 2 parameter file with run parameters "
                                                              "(command-line options override it)")
    p.add_argument("--log-dir", help="keep the nodes' logs here (default: a temporary folder)")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress")
    p.set_defaults(func=_cmd_run, model_default=None)
    # the model and road have defaults when a params file gives them
    for action in p._actions:
        if action.dest in ("model", "road"):
            action.required = False
    p.set_defaults(model=None, road=None)

    q = sub.add_parser("play", help="republish a bag's topics with their original timing",
                       description="Republish a bag's topics with the original timing (scaled by --rate-factor), "
                                   "so other tools or a new controller can listen.")
    q.add_argument("bag", help="bag folder")
    q.add_argument("--rate-factor", type=positive_float, default=1.0, help="playback speed (2 = twice as fast)")
    q.add_argument("--topic", action="append", help="only this topic (repeatable; default all)")
    q.add_argument("--domain-id", type=int, default=None, help="ROS domain to publish in (default ROS_DOMAIN_ID)")
    q.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                   help="start once every topic has N subscribers (default: after 0.5 s of discovery)")
    q.set_defaults(func=_cmd_play)
