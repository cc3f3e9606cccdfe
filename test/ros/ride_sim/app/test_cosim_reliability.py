"""Faults with the real node processes: lost, hung or crashing nodes, signals, nothing lost."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from ride_sim.app import cosim
from ride_sim.wire import topics as itf
from ride_sim.analysis.rundata import load_run
from ride_sim.bagio import BagReader
from ride_sim.core.errors import ConfigError
from ride_sim.ros.domains import isolated_ros_env, reserve_domain
from ride_sim.core.runconfig import RunConfig
from ride_controller import controller_for_run
from ride_road import road_for_run

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[4]


def progress_of(group) -> float:
    path = group["plant"]._stderr_path
    if path is None or not path.exists():
        return 0.0
    lines = [json.loads(l) for l in path.read_text().splitlines() if l.startswith('{"progress"')]
    return lines[-1]["progress"] if lines else 0.0


def when_progress(fraction, action):
    """An on_started hook: run ``action(group)`` in a thread once the plant is that far."""
    def hook(group):
        def wait_and_act():
            end = time.monotonic() + 120
            while progress_of(group) < fraction and time.monotonic() < end:
                time.sleep(0.02)
            action(group)
        threading.Thread(target=wait_and_act, daemon=True).start()
    return hook


def fault_kinds(run):
    return [d["message"] for d in run.diagnostics if d["name"] == "ride_sim/plant"]


def assert_no_gap(run, config):
    steps = np.round(run.t_s * config.rate_hz).astype(int)
    np.testing.assert_array_equal(steps, np.arange(config.n_steps))


@pytest.mark.slow  # 5,000 lockstep steps around a controller hung past the watchdog
def test_hung_controller_trips_the_watchdog_and_control_resumes(tmp_path):
    # long enough that the steps run fail-safe (at full speed, nothing to wait for) while the
    # controller hangs do not reach the end of the run before it comes back: the hang starts at
    # step 500 and leaves 4,500 steps, where the road's samples ahead bound the fail-safe steps to
    # a few hundred (the assertions below need only some steps after the recovery)
    config = RunConfig(controller="pid_seed", duration_s=5.0, watchdog_timeout_s=0.3)

    def tripped(group) -> bool:
        return "watchdog_tripped" in group["plant"].stderr_tail()  # the plant logs each fault

    def hang_then_resume(group):
        # After the trip the plant runs fail-safe steps as fast as it can, which can reach the end
        # of the run in a fraction of a second. The road is stopped too, so the plant runs at most
        # its road_ahead_samples fail-safe steps and then waits for the road (well within the
        # road timeout, 5 s): the controller comes back before the run is over, however slow the
        # machine is to see the trip.
        group["road"].send_signal(signal.SIGSTOP)
        group["controller"].send_signal(signal.SIGSTOP)
        try:
            end = time.monotonic() + 3.0  # (a plant waiting for a road sample trips only once it has it)
            while not tripped(group) and time.monotonic() < end:
                time.sleep(0.02)
        finally:
            group["road"].send_signal(signal.SIGCONT)
        try:
            end = time.monotonic() + 120
            while not tripped(group) and time.monotonic() < end:
                time.sleep(0.02)
        finally:
            group["controller"].send_signal(signal.SIGCONT)

    outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                        on_started=when_progress(0.1, hang_then_resume))
    run = load_run(outcome.bag)
    assert_no_gap(run, config)
    kinds = fault_kinds(run)
    assert kinds.index("watchdog_tripped") < kinds.index("watchdog_recovered")
    recovered = int(next(d for d in run.diagnostics if d["message"] == "watchdog_recovered")["values"]["step"])
    force = run.output("actuator.suspension.force")
    assert np.abs(force[recovered:]).max() > 0.0  # active control is back
    assert outcome.plant["failsafe_steps"] > 0
    assert recovered < config.n_steps - 100, (recovered, outcome.plant["failsafe_steps"])  # control did resume


def run_cli_and_signal(tmp_path, sig, extra=()):
    bag = tmp_path / "bag"
    logs = tmp_path / "logs"
    cmd = [str(Path(sys.executable).parent / "ride-sim"), "run", "--model", "quarter_car", "--road", "seed_sine_bump",
           "--controller", "pid_seed", "--duration", "30", "--bag", str(bag), "--log-dir", str(logs), "--quiet", *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    # wait until the plant has stepped a while; on a loaded machine bringing four nodes up can take
    # a minute or more, and a signal before the first step would test something else
    deadline = time.monotonic() + 300
    stepped = False
    while not stepped and time.monotonic() < deadline and proc.poll() is None:
        plant_err = list(logs.glob("*/plant.stderr.log")) + list(logs.glob("plant.stderr.log"))
        progress = [json.loads(line)["progress"] for line in (plant_err[0].read_text().splitlines() if plant_err else [])
                    if line.startswith('{"progress"')]
        stepped = bool(progress) and progress[-1] > 0.02
        time.sleep(0.05)
    if not stepped:
        proc.kill()
        out, err = proc.communicate(timeout=60)
        pytest.fail(f"the run never reached 2 % (exit {proc.returncode}): {err[-2000:]}")
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=60)
    return proc.returncode, out, err, bag, logs


def no_process_left(logs: Path) -> bool:
    found = subprocess.run(["pgrep", "-f", str(logs)], capture_output=True, text=True).stdout.strip()
    return found == ""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_to_ride_sim_run_stops_everything_and_finalises_the_bag(tmp_path, sig):
    code, out, err, bag, logs = run_cli_and_signal(tmp_path, sig)
    assert code == 130  # interrupted (docs/USAGE.md, "Exit codes"), not a fault of the run
    lines = [l for l in err.strip().splitlines() if l.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert "stopped" in lines[0] or "interrupted" in lines[0]
    assert no_process_left(logs)
    run = load_run(bag)  # opens and analyses
    assert 0 < run.t_s.size < 30_000
    assert any("steps recorded" in p for p in run.problems)


def when_first_command(action):
    """An on_started hook: run ``action(group)`` in a thread as soon as the plant logs that it took
    its first command (step 1 of the run: the earliest crash that leaves steps to analyse)."""
    def hook(group):
        def wait_and_act():
            end = time.monotonic() + 120
            while "command_source" not in group["plant"].stderr_tail() and time.monotonic() < end:
                time.sleep(0.005)
            action(group)
        threading.Thread(target=wait_and_act, daemon=True).start()
    return hook


@pytest.mark.parametrize("when", ["first_command", "2_percent"])
def test_crashed_plant_stops_every_node_and_the_run_fails(tmp_path, when):
    # the run's description (latched, sent once before the first step) is in the bag however early
    # the plant dies: the plant steps only once the recorder says it holds it
    config = RunConfig(controller="pid_seed", duration_s=20.0)
    kill = (lambda g: g["plant"].send_signal(signal.SIGKILL))
    hook = when_first_command(kill) if when == "first_command" else when_progress(0.02, kill)
    with pytest.raises(cosim.RunInterrupted, match="plant node stopped"):
        cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs", on_started=hook)
    assert no_process_left(tmp_path / "logs")
    with BagReader(tmp_path / "bag") as bag:
        assert bag.count(itf.RUN_CONFIG.name) == 1  # the run's description, however early it died
    if when == "first_command":
        # the steps of a state block the plant had not sent yet died with it: a bag with no state
        # message yet says so, naming what it lacks, not the run configuration
        try:
            run = load_run(tmp_path / "bag")
        except ConfigError as exc:
            assert "no message on /ride_sim/state" in str(exc) and itf.RUN_CONFIG.name + " (1 message)" in str(exc)
            return
    else:
        run = load_run(tmp_path / "bag")
    assert run.document["run"]["controller"] == "pid_seed"
    assert run.t_s.size > 0
    assert any("steps recorded" in p for p in run.problems)


def test_existing_bag_needs_overwrite_on_the_command_line(tmp_path):
    bag = tmp_path / "bag"
    cmd = [str(Path(sys.executable).parent / "ride-sim"), "run", "--model", "quarter_car", "--road", "flat",
           "--duration", "0.2", "--bag", str(bag), "--quiet"]
    first = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert first.returncode == 0, first.stderr
    before = sorted(p.name for p in bag.iterdir())
    second = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert second.returncode == 2 and "--overwrite" in second.stderr and len(second.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in bag.iterdir()) == before
    third = subprocess.run(cmd + ["--overwrite"], capture_output=True, text=True, cwd=ROOT)
    assert third.returncode == 0, third.stderr


class PassiveFrom:
    """The offline counterpart of a controller lost mid-run: its commands up to the step where
    the plant's watchdog tripped, zero force from that step on."""

    def __init__(self, controller, trip_step: int, delay: int):
        self.inner = controller
        self.name = controller.name
        self.sensor_names = controller.sensor_names
        self.actuator_names = controller.actuator_names
        self.trip_step = trip_step
        self.delay = delay
        self.k = 0

    def reset(self):
        self.inner.reset()
        self.k = 0

    def update(self, sensors):
        forces = self.inner.update(sensors)
        acts_at = self.k + self.delay
        self.k += 1
        return forces if acts_at < self.trip_step else np.zeros(len(self.actuator_names))


@pytest.mark.slow  # 30,000 lockstep steps and the offline run
def test_long_run_controller_killed_equals_offline_run_turning_passive(tmp_path):
    # the case: 30 s, a 5 s watchdog, the controller killed at 10 s; the road must go on
    # (not one held sample) and the bag must equal an offline run that turns passive at the trip
    from ride_sim.core.comparison import max_relative_error
    from ride_sim.core.engine import simulate

    # (at 500 Hz: the same 30 s, 5 s and 10 s as the case, in half the steps; pid_tuned is tuned at 1 kHz,
    # but any law shows whether the bag equals the offline run)
    config = RunConfig(model="quarter_car", road="iso8608_C", controller="pid_seed", duration_s=30.0,
                       rate_hz=500.0, watchdog_timeout_s=5.0)
    outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                        on_started=when_progress(1 / 3, lambda g: g["controller"].send_signal(signal.SIGKILL)))
    assert any("controller node died" in p for p in outcome.problems)
    assert outcome.plant["steps"] == config.n_steps and outcome.plant["road_held_steps"] == 0
    run = load_run(outcome.bag)
    assert_no_gap(run, config)
    trip = next(d for d in run.diagnostics if d["message"] == "watchdog_tripped")
    trip_step = int(trip["values"]["step"])
    # after the kill at 1/3, with a passive segment long enough to show (the kill lands late on a
    # loaded machine: the plant may be far past 1/3 by then)
    assert config.n_steps / 3 < trip_step < 0.8 * config.n_steps
    force = run.output("actuator.suspension.force")
    assert np.abs(force[:trip_step]).max() > 1.0 and np.all(force[trip_step:] == 0.0)  # active, then passive
    model = config.build_model()
    controller = PassiveFrom(controller_for_run(config, model), trip_step, config.actuator_delay_steps)
    expected = simulate(model, road_for_run(config), controller, duration_s=config.duration_s, rate_hz=config.rate_hz,
                        actuator_delay_steps=config.actuator_delay_steps)
    recorded = np.column_stack([run.output(n) for n in model.output_names])
    assert max_relative_error(model, recorded, expected.outputs) < 1e-9
    # every message of the nodes that lived is in the bag (the diagnostics topic: the plant's and
    # the other live node's summary too)
    assert outcome.published[itf.SENSORS.name] == outcome.plant["counts"][itf.SENSORS.name] and not outcome.short


def test_long_run_road_killed_plant_holds_the_last_sample_to_the_end(tmp_path):
    # the plant must not die of a blocked /clock publish (the dead road's reader stays matched
    # for a while): it rides the rest of the run on the held sample, as the README says
    # (killed at 5 s of 20: long enough after the kill for a blocked publish to end the plant;
    # bench/DESIGN_NOTES.md, "Timings and incidents behind the tests' margins")
    config = RunConfig(model="quarter_car", road="iso8608_C", controller="pid_seed", duration_s=20.0, rate_hz=500.0)
    outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                        on_started=when_progress(1 / 4, lambda g: g["road"].send_signal(signal.SIGKILL)))
    assert any("road node died" in p for p in outcome.problems)
    assert any("held road sample" in p for p in outcome.problems)
    assert outcome.plant["steps"] == config.n_steps
    run = load_run(outcome.bag)
    assert_no_gap(run, config)
    assert "road_missing" in fault_kinds(run)
    z = run.output("road.wheel.z")
    held = outcome.plant["road_held_steps"]
    assert held > 100 and np.all(z[-held:] == z[-held])  # the last sample, held
    # every message of the nodes that lived is in the bag (the diagnostics topic: the plant's and
    # the other live node's summary too)
    assert outcome.published[itf.SENSORS.name] == outcome.plant["counts"][itf.SENSORS.name] and not outcome.short


def test_killed_recorder_ends_the_run_and_its_bag_is_repaired_so_it_opens(tmp_path):
    # kill -9 leaves no metadata.yaml: the parent rebuilds it from the storage file, and says so
    config = RunConfig(controller="pid_seed", duration_s=20.0)
    with pytest.raises(cosim.RunInterrupted) as info:
        cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                  on_started=when_progress(0.1, lambda g: g["recorder"].send_signal(signal.SIGKILL)))
    message = str(info.value)
    assert "recorder stopped" in message and "repaired" in message and "finalised" not in message
    assert no_process_left(tmp_path / "logs")
    # the other nodes ended by themselves (SIGINT, then SIGTERM, which ends their wait for the dead
    # recorder's confirmation), each with its final summary, not SIGKILLed after the grace periods
    for name in ("plant", "road", "controller"):
        lines = (tmp_path / "logs" / f"{name}.stdout.log").read_text().strip().splitlines()
        final = json.loads(lines[-1]) if lines else {}
        assert final.get("all_delivered") is False, (name, lines[-1:])
    run = load_run(tmp_path / "bag", salvage=False)  # the strict reader: the repaired bag is whole
    assert 0 < run.t_s.size < config.n_steps
    # and every other reader reads it to its last message: rosbags' AnyReader (in time order, as
    # ride-sim play reads it) and the mcap library, the same count as the bag's metadata
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    with AnyReader([tmp_path / "bag"]) as reader:
        times = [t for _c, t, _d in reader.messages()]
        listed = sum(c.msgcount for c in reader.connections)
    assert times == sorted(times) and len(times) == listed > 0
    in_mcap = 0
    for path in (tmp_path / "bag").glob("*.mcap"):
        with open(path, "rb") as handle:
            in_mcap += sum(1 for _ in make_reader(handle).iter_messages())
    assert in_mcap == listed


CLOCK_WATCHER = """
import sys
from rosgraph_msgs.msg import Clock
from ride_sim.ros import runtime
from ride_sim.ros.qos import STREAM_QOS
context, stop, _ = runtime.init(sys.argv)
node = runtime.rclpy.create_node("clock_watcher", context=context)
executor = runtime.make_executor("single", context)
executor.add_node(node)
until_ns = int(float(sys.argv[1]) * 1e9)
seen = []
node.create_subscription(Clock, "/clock", lambda m: seen.append(m.clock.sec * 10**9 + m.clock.nanosec), STREAM_QOS)
print("ready", flush=True)
runtime.spin_until(executor, stop, lambda: bool(seen) and seen[-1] >= until_ns, deadline_s=300)
print("sim time", seen[-1] if seen else None, flush=True)
runtime.shutdown(context, node)
"""


class SimTimeWatcher:
    """A node in a reserved ROS domain that exits once /clock has reached ``t_s``, for runs in
    any mode (the plant reports progress only in lockstep). It is up before the run starts, and
    in realtime (as root) runs SCHED_FIFO just below the run's nodes: started beside a realtime
    run it would import rclpy and discover the plant only after much of the run was over."""

    def __init__(self, t_s: float, realtime: bool):
        self.lease = reserve_domain()
        argv = [sys.executable, "-c", CLOCK_WATCHER, str(t_s)]
        if realtime and shutil.which("chrt") and os.geteuid() == 0:
            argv = ["chrt", "-f", "46", *argv]
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     env=isolated_ros_env(domain_id=self.lease.domain_id))
        assert self.proc.stdout.readline().strip() == "ready", self.proc.stderr.read()

    @property
    def domain_id(self) -> int:
        return self.lease.domain_id

    def then(self, action):
        """An on_started hook: ``action(group)`` in a thread once the watcher has exited."""
        def hook(group):
            def wait_and_act():
                try:
                    self.proc.wait(timeout=300)
                except subprocess.TimeoutExpired:
                    pass
                action(group)
            threading.Thread(target=wait_and_act, daemon=True).start()
        return hook

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.communicate(timeout=30)
        self.lease.release()


@pytest.mark.slow  # a 4 s realtime run with a stall, twice
@pytest.mark.parametrize("stalled", ["road", "controller"])
def test_stalled_node_every_late_message_is_recorded(tmp_path, stalled):
    # the realtime failure of issue 17 on a loaded machine: the road (lowest SCHED_FIFO priority)
    # falls behind, the plant holds its last sample and finishes, and the road's late blocks come
    # after the plant has left. Here the node is stopped near the end and resumed only once the
    # plant has exited and longer than the recorder's end_idle_s (1 s) has passed: the recorder
    # must wait for the node's summary and count, not close the bag once its topic was quiet.
    # (the controller the same: its late commands)
    # (SCHED_FIFO off under pytest-xdist, as in test_cosim: a FIFO loop would starve the tests
    # running beside it; the stall here is a SIGSTOP, not a priority)
    # (4 s: the stall starts once the watcher, up before the run, has seen 1 s of sim time; the
    # rest of the run only has to outlast that, what is checked happens after the plant has left)
    config = RunConfig(model="quarter_car", road="iso8608_C", controller="passive" if stalled == "road" else "pid_seed",
                       duration_s=4.0, rate_hz=500.0, mode="realtime",
                       **({"realtime_priority": 0} if "PYTEST_XDIST_WORKER" in os.environ else {}))
    resumed = threading.Event()

    def stall(group):
        group[stalled].send_signal(signal.SIGSTOP)
        try:
            end = time.monotonic() + 300
            while group["plant"].returncode is None and time.monotonic() < end:
                time.sleep(0.02)
            time.sleep(1.5)  # past the recorder's end_idle_s (1 s) after the plant has left
        finally:
            group[stalled].send_signal(signal.SIGCONT)
            resumed.set()

    watcher = SimTimeWatcher(1.0, realtime=True)
    try:
        outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                            domain_id=watcher.domain_id, on_started=watcher.then(stall))
    finally:
        watcher.close()
    assert resumed.is_set(), "the clock watcher saw no /clock of the run (its discovery was slower than the run)"
    assert outcome.plant["steps"] == config.n_steps
    node = json.loads((tmp_path / "logs" / f"{stalled}.stdout.log").read_text().strip().splitlines()[-1])
    topic = itf.ROAD.name if stalled == "road" else itf.COMMANDS.name
    published = node["counts"][topic]
    if stalled == "road":
        # the plant rode on the held sample meanwhile (by design); the road's summary came after
        # the plant had left and the road's topic had been quiet past end_idle_s. (Blocks it
        # publishes after the resume, from the /clock backlog it still gets, are in the counts
        # compared below; how many there are varies: the stopped reader loses most of the backlog.)
        assert outcome.plant["road_held_steps"] > 0
    assert outcome.published[topic] == published
    if stalled == "road":
        assert outcome.recorded[topic] == published
        assert not outcome.short  # ride-sim run's "every published message recorded: yes"
    else:
        # the commands are a per-step topic, which the recorder reads best effort in realtime (a
        # stopped recorder must not hold the loop: ride_sim.ros.qos.recorder_qos): the burst a
        # resumed controller sends can lose a few (bench/DESIGN_NOTES.md, "Timings and incidents
        # behind the tests' margins"), and then the run says so; the recorder still waited for the
        # controller's summary and its count
        lost = published - outcome.recorded[topic]
        # (a plant about 1,000 ms behind wall time once: a Fast DDS shared-memory lock held by the
        # stopped node timed out, bench/DESIGN_NOTES.md "Transport queues and a reader that is not
        # scheduled")
        assert 0 <= lost and set(outcome.short) <= {topic}, (
            outcome.short, f"plant behind wall time at most {outcome.plant.get('sim_behind_wall_ms_max')} ms")
        assert (lost == 0) == (topic not in outcome.short)
        assert lost == 0 or f"{topic}: published {published}, recorded {outcome.recorded[topic]}" in outcome.problems
    with BagReader(outcome.bag) as bag:
        assert {name: info.count for name, info in bag.topics.items()} == outcome.recorded
    # the summaries of the plant and of the stalled node are in the bag, naming their nodes
    run = load_run(outcome.bag)
    names = {d["name"]: d["values"] for d in run.diagnostics if d["name"].endswith("/summary")}
    assert names[f"ride_sim/{stalled}/summary"]["counts"][topic] == published
    assert names[f"ride_sim/{stalled}/summary"]["node"] == f"/{stalled}"
    # on a machine this busy the recorder itself can go unscheduled for seconds: the run then says
    # so ("the recorder did not run for ..."), a true report of the machine, not of the stalled node
    reported = [p for p in outcome.problems if not p.startswith("the recorder did not run for")]
    if stalled == "road":  # steps on a held road sample, a problem of the run in either mode; nothing else is wrong
        assert reported and all("held road sample" in p for p in reported), outcome.problems
    else:  # a stopped controller: fail-safe steps, by design, and commands the recorder lost, if any
        # (a controller stopped inside a Fast DDS shared-memory push holds the plant's writer for
        # the middleware's 1 s lock timeout; the plant then catches up faster than the road can
        # follow and rides on held samples for a while: reported, and allowed only with that
        # signature, the plant about 1 s behind wall time, bench/DESIGN_NOTES.md "Transport
        # queues and a reader that is not scheduled")
        held_by_lock = outcome.plant.get("sim_behind_wall_ms_max", 0) >= 900
        assert all("fail-safe" in p or p.startswith(f"{topic}: published")
                   or (held_by_lock and "held road sample" in p) for p in reported), (
            outcome.problems, f"plant behind wall time at most {outcome.plant.get('sim_behind_wall_ms_max')} ms")
