"""``ride-sim run``: the co-simulation through real ROS 2 nodes in separate processes.

It starts the recorder, the controller (unless passive), the road and the plant as separate
processes in a ROS domain of their own (discovery limited to this machine), passes them one ROS
2 parameter file, waits while the plant steps, stops the other nodes cleanly once the plant has
finished, finalises the bag and checks that every message published was recorded.

Ctrl-C or SIGTERM at any moment stops every node (the recorder last, so the bag is finalised and
opens), prints one line and exits non-zero; so does the crash of any node.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from ride_sim.core import console
from ride_sim.core.errors import ConfigError
from ride_sim.core.run_summary import EXIT_FAULTS
from ride_sim.core.runconfig import RunConfig
from ride_sim.app.scenario import Scenario

NODE_MODULES = {
    "recorder": "ride_sim.ros.recorder",
    "controller": "ride_controller.node",
    "road": "ride_road.node",
    "plant": "ride_sim.ros.plant_node",
}


NODES_EXIT_S = 10.0  # how long road and controller get to exit by themselves after the plant
RECORDER_EXIT_S = 45.0  # how long the recorder gets to exit by itself (its end_timeout_s is 30 s)
DEAD_PEER_GRACE_S = 5.0  # the same once a node was killed (it lingers in the graph; see run)


def _wait_quietly(group, names, timeout_s: float) -> None:
    try:
        group.wait(names, timeout_s=timeout_s)
    except TimeoutError:
        pass


class RunInterrupted(Exception):
    """Ctrl-C, SIGTERM, or a node that crashed: the run stopped before its end.

    ``by_signal``: Ctrl-C or SIGTERM stopped it (exit code EXIT_INTERRUPTED), not a fault.
    """

    def __init__(self, message: str, *, by_signal: bool = False):
        super().__init__(message)
        self.by_signal = by_signal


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

    @property
    def short(self) -> dict[str, tuple[int, int]]:
        """Topics whose recorded count differs from the published one: {topic: (published, recorded)}."""
        return short_topics(self.published, self.recorded)

    @property
    def extra(self) -> dict[str, tuple[int, int]]:
        """Topics of which the bag holds more than the run's nodes published: {topic: (published, recorded)}."""
        return extra_topics(self.published, self.recorded)


def short_topics(published: dict[str, int], recorded: dict[str, int]) -> dict[str, tuple[int, int]]:
    """{topic: (published, recorded)} for every topic a node counted of which the bag holds fewer
    messages than the run's nodes published (the run's completeness check and ``ride-sim run``'s
    "every published message recorded" line both use it). More is not short: see extra_topics."""
    return {t: (n, recorded.get(t, 0)) for t, n in published.items() if recorded.get(t, 0) < n}


def extra_topics(published: dict[str, int], recorded: dict[str, int]) -> dict[str, tuple[int, int]]:
    """{topic: (published, recorded)} for the topics of which the bag holds more messages than the
    run's nodes published: another publisher in the domain (its messages are recorded as received;
    the plant rejects and counts what it does not take)."""
    return {t: (n, recorded[t]) for t, n in published.items() if recorded.get(t, 0) > n}


def published_counts(*summaries: dict) -> dict[str, int]:
    """What the nodes published per topic, summed over their summaries' ``counts`` (the plant, the
    road and the controller each count their own messages on the diagnostics topic)."""
    total: dict[str, int] = {}
    for summary in summaries:
        for topic, n in (summary or {}).get("counts", {}).items():
            total[topic] = total.get(topic, 0) + int(n)
    return total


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


def write_params_file(config: RunConfig, path: Path, node_params: dict[str, dict] | None = None,
                      namespace: str = "/") -> Path:
    """The ROS 2 parameter file every node of the run reads.

    Args:
        config: The run parameters, written in ``/**`` (all nodes).
        path: The file to write.
        node_params: Each node's own parameters, in the section named after it (its fully
            qualified name in ``namespace``: a section ``plant`` is only ``/plant``'s).
        namespace: The run's namespace (``/car1``; ``/`` for the root).

    Returns:
        ``path``.
    """
    document = {"/**": {"ros__parameters": config.ros_parameters()}}
    prefix = "" if namespace in ("", "/") else namespace + "/"
    for node, params in (node_params or {}).items():
        document[prefix + node] = {"ros__parameters": dict(params)}
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def prepare_bag_path(bag: Path, overwrite: bool) -> None:
    if bag.exists():
        if not overwrite:
            raise ConfigError(f"bag '{bag}' exists (use --overwrite to replace it)", source="argument", key="--bag")
        if not (bag / "metadata.yaml").exists() and any(bag.iterdir()):
            raise ConfigError(f"'{bag}' exists and is not a bag: refusing to delete it", source="argument", key="--bag")
        shutil.rmtree(bag)
    bag.parent.mkdir(parents=True, exist_ok=True)


def check_run(config: RunConfig, *, budget=None, bag: str | os.PathLike | None = None, storage: str = "mcap",
              reserved: float = 0.0) -> float:
    """:func:`prepare_run`'s checks; returns the bag estimate in bytes (0 without ``bag``)."""
    return prepare_run(config, budget=budget, bag=bag, storage=storage, reserved=reserved)[1]


def prepare_run(config: RunConfig, *, budget=None, bag: str | os.PathLike | None = None, storage: str = "mcap",
                reserved: float = 0.0) -> tuple[Scenario, float]:
    """Build the run's scenario once here, so that configuration errors are one line before any node starts.

    Limits (:mod:`ride_sim.app.limits`), before anything large is built: always what the machine
    allows (an actuator delay within the run, memory for the loop's check); with ``budget`` (the
    command line) also the budget; with ``bag`` the bag's estimated size against the budget and
    the free disk at its folder (``reserved``: bytes earlier runs of the same command take
    there). Returns the scenario (for :func:`run`) and the bag estimate in bytes (0 without ``bag``).
    """
    from ride_sim.app import limits
    from ride_sim.core.stability import check_closed_loop

    lifted = limits.Budget(allow_large=True)
    steps = limits.check_steps(config.duration_s, config.rate_hz, lifted)  # countable at all
    model = config.build_model()
    # before the controller is built: its stability check forms the closed loop with the delay
    limits.check_delay_for_model(model, config.controller if config.has_controller else None,
                                 config.actuator_delay_steps, steps, budget or lifted, hard_only=budget is None)
    scenario = Scenario.from_config(config, model=model)
    controller = scenario.controller
    sensors = scenario.sensor_names
    scenario.sensor_stage()  # the sensor models name sensors of this run, with valid settings
    estimate = 0.0
    if bag is not None:
        from ride_sim.wire.topics import outputs_topic_names

        topics = limits.stream_topics(
            dof_names=list(model.dof_names), outputs_names=outputs_topic_names(model), sensor_names=sensors,
            contact_names=[c.name for c in model.contacts],
            actuator_names=list(getattr(controller, "actuator_names", ()) or ()) if config.has_controller else [],
            clock_period_steps=config.clock_period_steps, road_block_samples=config.road_block_samples,
            state_block_samples=config.state_block_samples)
        estimate = limits.check_bag(steps, topics, bag, storage=storage, budget=budget or lifted, reserved=reserved)
        per_step = limits.bag_bytes_per_step(topics, storage)
    else:
        per_step = None
    if budget is not None:
        limits.check_steps(config.duration_s, config.rate_hz, budget, per_step_bytes=per_step, what="of bag")
    if not config.external_controller:  # an external controller's law is not known here
        check_closed_loop(model, controller, config.rate_hz, config.actuator_delay_steps)
    return scenario, estimate


def attach_lines(config: RunConfig, domain_id: int, params_file: Path,
                 scenario: Scenario | None = None, namespace: str = "/") -> list[str]:
    """How to attach an external controller to a run in ``domain_id``: what it reads and writes,
    and the exact shell lines (``scenario``: the run's, else built here; ``namespace``: the
    run's, ``/`` for the root)."""
    from ride_sim.wire import topics as itf
    from ride_sim.ros.qos import STREAM_QOS, describe

    scenario = scenario or Scenario.from_config(config)
    model, sensors = scenario.model, scenario.sensor_names
    prefix = "" if namespace in ("", "/") else namespace
    remaps = "".join(f" {a}" for a in itf.namespace_ros_args(namespace))
    return [f"read  {prefix}{itf.SENSORS.name} ({itf.SENSORS.msgtype}, best effort): {', '.join(sensors)}",
            f"write {prefix}{itf.COMMANDS.name} ({itf.COMMANDS.msgtype}, {describe(STREAM_QOS)}; "
            "effort = force in N) "
            f"for any of: {', '.join(a.name for a in model.actuators)}; copy the header of the measurement answered",
            "contract: docs/CONTROLLER_INTERFACE.md; an example:",
            f"export ROS_DOMAIN_ID={domain_id} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST",
            f"python examples/external_controller.py --ros-args --params-file {params_file}{remaps}"]


def run(config: RunConfig, bag: str | os.PathLike, *, storage: str = "mcap", overwrite: bool = False,
        log_dir: str | os.PathLike | None = None, progress: bool = True, startup_timeout_s: float = 120.0,
        stream=None, on_started=None, domain_id: int | None = None,
        recorder_parameters: dict | None = None, scenario: Scenario | None = None,
        namespace: str = "") -> RunOutcome:
    """One co-simulation run (see the module docstring).

    ``recorder_parameters`` sets the recorder's own parameters (ride_sim.core.parameters.RECORDER),
    e.g. ``{"take_period_s": 0.0}``; bag, storage and topics come from this call.

    ``on_started(group)`` is called once every node process is started (tests use it to inject
    faults into the running processes). ``domain_id``: join this ROS domain instead of reserving
    a free one (an external controller waits there). With ``controller: external`` no
    controller is started: the plant waits ``startup_timeout_s`` for one. ``scenario``: the
    run's (:class:`Scenario`), when the caller has built it; else it is built here, once.

    ``namespace`` (``car1``): every node runs in it (``-r __ns:=/car1``, and ``/clock`` remapped
    to ``/car1/clock``: ride_sim.wire.topics.namespace_ros_args), so several runs can share one
    ROS domain (``domain_id``), each recording only its own vehicle; the bag reads as one of a
    run without a namespace (its topics are stored relative to the namespace).
    """
    from ride_sim.wire import topics as itf
    from ride_sim.ros.domains import recorder_profile_env
    from ride_sim.ros.processes import ProcessGroup, module_command

    stream = stream or sys.stderr
    bag = Path(bag)
    namespace = itf.check_namespace(namespace, key="--namespace")
    if scenario is None:
        scenario = prepare_run(config)[0]
    prepare_bag_path(bag, overwrite)
    logs = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix="ride_sim_run_"))
    logs.mkdir(parents=True, exist_ok=True)
    start_controller = config.has_controller and not config.external_controller
    peers = {"expect_recorder": True, "startup_timeout_s": float(startup_timeout_s)}
    params = write_params_file(config, logs / "params.yaml", {
        "plant": {**peers, "expect_controller": config.has_controller, "progress_period_s": 0.2},
        "road": peers, "controller": peers}, namespace=namespace)
    in_namespace = itf.namespace_ros_args(namespace)
    ros_params = ["--ros-args", "--params-file", str(params), *in_namespace]
    topics = [t.spec for t in itf.TOPICS]
    group = ProcessGroup(log_dir=logs, sigint_timeout_s=10.0, sigterm_timeout_s=3.0, domain_id=domain_id)
    if config.external_controller:
        print(f"ride-sim: external controller: the run waits {startup_timeout_s:g} s for it in ROS domain "
              f"{group.domain_id}; attach it with:", file=stream, flush=True)
        for line in attach_lines(config, group.domain_id, params, scenario, namespace):
            print(f"    {line}", file=stream, flush=True)
    elif progress:
        where = "" if namespace == "/" else f", namespace {namespace}"
        print(f"ride-sim: ROS domain {group.domain_id} (localhost discovery){where}", file=stream,
              flush=True)
    interrupted: list[str] = []

    def on_sigterm(signum, frame):
        interrupted.append("SIGTERM")
        raise RunInterrupted("stopped by SIGTERM", by_signal=True)

    previous = signal.signal(signal.SIGTERM, on_sigterm) if _main_thread() else None
    problems: list[str] = []
    try:
        group.start("recorder", module_command(NODE_MODULES["recorder"], {
            # sim time: messages without a stamp of their own (the run configuration) get bag
            # time on the same time base as the streams
            "bag": str(bag), "storage": storage, "topics": topics, "use_sim_time": True, "mode": config.mode,
            # realtime: SCHED_FIFO just below the loop's nodes (RunConfig.priority_of)
            "sched_fifo_priority": config.priority_of("recorder"), **(recorder_parameters or {})})
            + in_namespace, env_overrides=recorder_profile_env())
        if start_controller:
            group.start("controller", [sys.executable, "-m", NODE_MODULES["controller"], *ros_params])
        group.start("road", [sys.executable, "-m", NODE_MODULES["road"], *ros_params])
        plant = group.start("plant", [sys.executable, "-m", NODE_MODULES["plant"], *ros_params])
        if on_started is not None:
            on_started(group)
        _wait_for_plant(group, plant, config, progress, stream, startup_timeout_s, problems)
        # every node exits by itself once the run is over (the recorder once it holds everything):
        # give them the time to, then stop what is left
        others = [n for n in group.processes if n not in ("plant", "recorder")]
        already = {n for n in others if group[n].returncode is not None}
        _wait_quietly(group, others, NODES_EXIT_S)
        results = group.stop(others)
        for name in ("controller", "road"):
            if name not in others or name in already:
                continue
            problem = _exit_problem(group[name], results[name])
            if problem is not None:
                problems.append(problem)
            elif results[name].stopped_with is not None and results[name].returncode not in (0, -signal.SIGINT) \
                    and progress:
                console.warning(f"the {name} node printed its summary but did not exit within "
                                f"{NODES_EXIT_S:g} s of the plant (ROS teardown); stopped with "
                                f"{results[name].stopped_with}", stream)
        # a node killed by a signal stays in the ROS graph until its DDS lease runs out (about
        # 20 s), and the recorder waits for a node there that owes it a summary; every other node
        # has exited, so what the dead one sent is all the recorder will ever get: it is told to
        # finish (SIGINT finalises the bag) after a short grace instead
        killed = [n for n in others if results[n].returncode < 0 and results[n].stopped_with is None]
        _wait_quietly(group, ["recorder"], DEAD_PEER_GRACE_S if killed else RECORDER_EXIT_S)
        rec = group.stop(["recorder"])["recorder"]
        problem = _recorder_exit_problem(group["recorder"], rec)
        if problem is not None:
            problems.append(f"{problem}; {_bag_state(bag)}")
        elif rec.returncode != 0 and progress:
            console.warning(f"the recorder finalised the bag with every message but did not exit within "
                            f"{RECORDER_EXIT_S:g} s (ROS teardown); stopped with {rec.stopped_with}", stream)
    except (KeyboardInterrupt, RunInterrupted) as exc:
        reason = "interrupted (Ctrl-C)" if isinstance(exc, KeyboardInterrupt) else str(exc)
        _stop_in_order(group)
        by_signal = isinstance(exc, KeyboardInterrupt) or exc.by_signal
        raise RunInterrupted(f"{reason}; the nodes were stopped and {_bag_state(bag)}",
                             by_signal=by_signal) from None
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        group.close()
    plant_summary = _last_json(group["plant"].stdout_path, "counts") or {}
    recorder_summary = _last_json(group["recorder"].stdout_path, "counts") or {}
    published = published_counts(plant_summary, *(_last_json(group[name].stdout_path, "counts")
                                                   for name in ("road", "controller") if name in group.processes))
    recorded = dict(recorder_summary.get("counts", {}))
    problems.extend(summary_problems(plant_summary, published, recorded, recorder_summary.get("stalls") or ()))
    return RunOutcome(bag, config, plant_summary, recorded, published, logs, problems)


def summary_problems(plant_summary: dict, published: dict[str, int], recorded: dict[str, int],
                     recorder_stalls=()) -> list[str]:
    """The faults a finished run reports, one line each, in either mode (``ride-sim analyse``
    reports the same from the bag, ride_sim.analysis.rundata.bag_problems): messages the bag
    misses, a plant error, fail-safe steps, steps on a held road sample, a recorder that stalled."""
    problems = [f"{topic}: published {n}, recorded {got}" for topic, (n, got) in short_topics(published, recorded).items()]
    if plant_summary.get("error"):
        problems.append(f"plant: {plant_summary['error']}")
    if plant_summary.get("failsafe_steps"):
        problems.append(f"{plant_summary['failsafe_steps']} steps ran fail-safe passive (no command in time)")
    if plant_summary.get("road_held_steps"):
        problems.append(f"{plant_summary['road_held_steps']} steps ran on a held road sample (the road's samples "
                        "came late or not at all)")
    for stall in recorder_stalls:
        problems.append(f"the recorder did not run for {stall['duration_s']:.1f} s (after sim time "
                        f"{stall['after_stamp_s']:g} s): stopped or starved of CPU")
    return problems


def _bag_state(bag: Path) -> str:
    """What became of the bag of a run that ended badly, in words; a bag whose recorder died is
    repaired first (metadata rebuilt from the storage file, as ``ros2 bag reindex`` does)."""
    from ride_sim.bagio import ensure_bag_readable

    repaired, detail = ensure_bag_readable(bag)
    if detail == "finalised":
        return f"the bag at {bag} finalised"
    if repaired:
        return f"the bag at {bag} repaired ({detail})"
    return f"the bag at {bag} cannot be opened ({detail})"


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


#: the start of a log line that says what went wrong (an INFO line says what went right)
_FAULT_MARKS = ("[ERROR]", "[FATAL]", "[WARN]", "Traceback", "error:", "Error")


def _stderr_line(proc, code: int | None = None) -> str:
    """Why a node ended, in a line: a signal that killed it by name, then its last error or
    warning line (its last line only if it logged neither, never a routine INFO line)."""
    tail = [line.strip() for line in proc.stderr_tail(40).splitlines() if line.strip() and not line.startswith("{")]
    faults = [line for line in tail if any(mark in line for mark in _FAULT_MARKS)]
    killed = None
    if code is not None and code < 0:
        try:
            killed = f"killed by {signal.Signals(-code).name}"
        except ValueError:
            killed = f"killed by signal {-code}"
    if killed:
        return killed + (f"; its last warning: {faults[-1]}" if faults else "")
    if faults:
        return faults[-1]
    return tail[-1] if tail else "(no message)"


#: After SIGINT, how long the nodes get before SIGTERM once the recorder is gone: ending the loop
#: and printing the summary takes well under this; what they would wait for after it, the
#: recorder's confirmation, will not come (SIGTERM ends that wait, ride_sim.ros.runtime.deliver).
NO_RECORDER_GRACE_S = 2.0


def _stop_in_order(group) -> None:
    """Plant, road and controller first, the recorder last (so it records what they sent)."""
    recorder_gone = "recorder" in group.processes and group["recorder"].returncode is not None
    try:
        group.stop([n for n in ("plant", "road", "controller") if n in group.processes],
                   sigint_timeout_s=NO_RECORDER_GRACE_S if recorder_gone else None)
    finally:
        if "recorder" in group.processes:
            group.stop(["recorder"])


PLANT_TEARDOWN_S = 30.0  # how long the plant may take to exit after printing its final summary


def _exit_problem(proc, result) -> str | None:
    """What is wrong with how the road or controller node ended after the plant (None: nothing).

    0 is a clean exit, and -2 a SIGINT that reached it in its last moments, after its own
    handler was gone. A node that had to be stopped is a problem unless its final summary says
    everything it published was delivered, without an error: then its part of the run is done,
    and what did not end is the ROS teardown after it (a controller that printed its summary and
    hung until SIGTERM: bench/DESIGN_NOTES.md, "Fast DDS deadlock at node start-up and teardown").
    """
    code = result.returncode
    if code in (0, None, -signal.SIGINT):
        return None
    summary = _last_json(proc.stdout_path, "all_delivered")
    if result.stopped_with is not None and summary and summary.get("all_delivered") is True \
            and not summary.get("error"):
        return None
    return f"{proc.name} exited with code {code}: {_stderr_line(proc, code)}"


def _recorder_exit_problem(proc, result) -> str | None:
    """What is wrong with how the recorder ended (None: nothing).

    As for the road and controller (:func:`_exit_problem`), a recorder this side had to stop is
    no problem when its final summary says the bag is finalised and readable, with every
    message and no error: what did not end is its ROS teardown (a Fast DDS deadlock can hold it
    for good, eProsima/Fast-DDS#6502; see ride_sim.ros.runtime.middleware_watchdog).
    """
    code = result.returncode
    if code == 0:
        return None
    summary = _last_json(proc.stdout_path, "finalised")
    if result.stopped_with is not None and summary and summary.get("finalised") is True \
            and summary.get("readable") is not False and not summary.get("missing") \
            and not summary.get("short") and not summary.get("error"):
        return None
    return f"recorder exited with code {code}: {_stderr_line(proc, code)}"


def _wait_for_plant(group, plant, config: RunConfig, progress: bool, stream, startup_timeout_s: float,
                    problems: list[str]) -> None:
    """Until the plant has finished. A lost controller or road is a fault the plant rides
    through (fail-safe passive, held road sample): noted in ``problems``, the run goes on. A lost
    recorder or plant ends the run."""
    started = time.monotonic()
    last_print = 0.0
    long_run = config.duration_s >= 2.0
    noted: set[str] = set()
    summary_seen: float | None = None  # when the plant's final summary line was first seen
    while True:
        for name, proc in group.processes.items():
            code = proc.returncode
            if code is None or name == "plant" or name in noted or code == 0:
                continue  # (road and controller exit 0 by themselves once their part of the run is done)
            if name == "recorder":
                _stop_in_order(group)
                raise RunInterrupted(f"the recorder stopped (exit code {code}: {_stderr_line(proc, code)})")
            noted.add(name)
            what = "on the last road sample" if name == "road" else "fail-safe passive (zero actuator force)"
            problems.append(f"the {name} node died (exit code {code}: {_stderr_line(proc, code)}) during the run; "
                            f"the plant went on {what}")
            if progress:
                console.warning(f"the {name} node died (exit code {code}); the plant goes on {what}", stream)
        code = plant.returncode
        if code is not None:
            # EXIT_FAULTS after its final summary: the run ended, its faults are in the summary
            # (summary_problems); any other non-zero code stopped the run
            finished = code == EXIT_FAULTS and _last_json(plant.stdout_path, "all_delivered") is not None
            if code != 0 and not finished:
                _stop_in_order(group)
                raise RunInterrupted(f"the plant node stopped (exit code {code}: {_stderr_line(plant, code)})")
            if progress and long_run:
                console.progress(f"  {config.duration_s:7.2f} / {config.duration_s:g} s simulated", stream)
            console.fresh_line()
            return
        now = time.monotonic()
        # The plant prints its summary once every subscriber holds all it sent; what is left is
        # rclpy's teardown, which can spin for good holding the GIL (bench/DESIGN_NOTES.md, "Fast
        # DDS deadlock at node start-up and teardown"): past PLANT_TEARDOWN_S the plant is
        # stopped and the run, complete, goes on.
        if summary_seen is None and _last_json(plant.stdout_path, "all_delivered") is not None:
            summary_seen = now
        if summary_seen is not None and now - summary_seen > PLANT_TEARDOWN_S:
            plant.send_signal(signal.SIGKILL)
            plant.wait(timeout_s=30)
            if progress:
                console.warning(f"the plant node did not exit within {PLANT_TEARDOWN_S:g} s of its summary "
                                "(ROS teardown); stopped", stream)
            console.fresh_line()
            return
        if progress and long_run and now - last_print >= 1.0:
            last_print = now
            info = _last_json(plant.stderr_path, "progress")
            if info is not None:  # rewritten in place; console.fresh_line() ends it before any other line
                console.progress(f"  {info['progress'] * config.duration_s:7.2f} / {config.duration_s:g} s simulated",
                                 stream)
        if now - started > startup_timeout_s + 10.0 * config.duration_s + 600.0:
            _stop_in_order(group)
            raise RunInterrupted("the run took far longer than expected; stopped")
        time.sleep(0.02)
