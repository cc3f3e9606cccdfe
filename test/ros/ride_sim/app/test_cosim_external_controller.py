"""Outside controllers: the documented example takes the place of ride_sim's controller, and a
second or forged command publisher cannot drive the actuators (real node processes)."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ride_sim.app import cosim
from ride_sim.analysis.rundata import load_run
from ride_sim.core.comparison import max_relative_error
from ride_sim.core.engine import simulate
from ride_sim.ros.domains import isolated_ros_env, reserve_domain
from ride_sim.ros.processes import ProcessGroup
from ride_sim.core.runconfig import RunConfig
from timing import LOCKSTEP_WATCHDOG_S
from ride_controller import controller_for_run
from ride_road import road_for_run

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[4]
EXAMPLE = ROOT / "examples" / "external_controller.py"


def example_module():
    spec = importlib.util.spec_from_file_location("external_controller_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class ExampleLaw:
    """The example's control law as a ride_sim controller, for the offline engine."""

    name = "example_skyhook"
    sensor_names = ("body.z.vel",)
    actuator_names = ("suspension",)

    def __init__(self, gain: float):
        self.gain = gain
        self.law = example_module().skyhook_force

    def reset(self):
        pass

    def update(self, sensors):
        return np.array([self.law(float(sensors[0]), self.gain)])


def start_example(group, mode: str, gain: float = 3000.0, name: str = "external"):
    argv = [sys.executable, str(EXAMPLE), "--ros-args", "-p", f"gain_n_s_m:={gain}", "-p", f"mode:={mode}"]
    if mode == "realtime" and shutil.which("chrt") and os.geteuid() == 0:
        # as the contract says: in realtime, a controller runs real-time, just below the plant
        argv = ["chrt", "-f", "49", *argv]
    group.start(name, argv)


def diagnostics(run, message):
    return [d for d in run.diagnostics if d["message"] == message]


def test_the_example_controller_in_lockstep_equals_the_offline_engine(tmp_path):
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller="external", duration_s=1.5,
                       sensors=["body.z.vel"], watchdog_timeout_s=LOCKSTEP_WATCHDOG_S)
    outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                        on_started=lambda g: start_example(g, "lockstep"))
    assert outcome.complete, outcome.problems
    run = load_run(outcome.bag)
    assert run.document["run"]["controller"] == "external"
    source = diagnostics(run, "command_source")
    assert len(source) == 1 and "/external_skyhook" in source[0]["values"]["detail"]
    assert outcome.plant["command_source"] == "/external_skyhook"
    assert outcome.plant["commands_rejected"] == 0 and outcome.plant["failsafe_steps"] == 0
    model = config.build_model()
    expected = simulate(model, road_for_run(config), ExampleLaw(3000.0), duration_s=config.duration_s,
                        rate_hz=config.rate_hz)
    recorded = np.column_stack([run.output(n) for n in model.output_names])
    assert max_relative_error(model, recorded, expected.outputs) < 1e-9
    assert np.abs(run.output("actuator.suspension.force")).max() > 1.0  # it really drove the actuator
    assert np.all(run.output("actuator.seat.force") == 0.0)  # the actuator it did not name


def test_the_example_controller_in_realtime(tmp_path):
    # (SCHED_FIFO off under pytest-xdist, as in test_cosim: a FIFO loop would starve the tests
    # running beside it)
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller="external", duration_s=2.0,
                       mode="realtime", sensors=["body.z.vel"],
                       **({"realtime_priority": 0} if "PYTEST_XDIST_WORKER" in os.environ else {}))
    outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                        on_started=lambda g: start_example(g, "realtime"))
    p = outcome.plant
    assert p["steps"] == config.n_steps
    # what load does not change (how many answers arrive in time is the machine's: bench/)
    assert p["command_source"] == "/external_skyhook" and p["commands_rejected"] == 0
    assert p["commands_used"] >= 1  # at least the answer to measurement 0, before the clock started
    run = load_run(outcome.bag)
    assert run.document["run"]["controller"] == "external"
    source = diagnostics(run, "command_source")
    assert len(source) == 1 and int(source[0]["values"]["step"]) <= 1  # the loop was closed at the start


@pytest.mark.slow  # 16,000 lockstep steps with a second controller
def test_a_second_controller_is_named_and_rejected_and_the_physics_stays_right(tmp_path):
    # the common lab mistake: the same controller started twice (another node name). The plant
    # does not wait for a second controller, so it is up in the run's domain before the run
    # starts (started beside the run, a short run can end before it has imported rclpy on a
    # loaded machine). A participant that was there first is found by the run's within one of
    # Fast DDS's participant announcement periods (3 s), and the run must last several of them in
    # wall time, quiet machine or not (bench/DESIGN_NOTES.md, "Timings and incidents behind the
    # tests' margins")
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller="pid_seed", duration_s=16.0,
                       watchdog_timeout_s=LOCKSTEP_WATCHDOG_S)
    params = cosim.write_params_file(config, tmp_path / "controller2.yaml")
    with reserve_domain() as lease, ProcessGroup(domain_id=lease.domain_id, log_dir=tmp_path / "early") as early:
        second = early.start("controller2", [sys.executable, "-m", "ride_controller.node", "--ros-args",
                                             "--params-file", str(params), "-r", "__node:=controller2"])
        deadline = time.monotonic() + 120
        while "answers /ride_sim/sensors" not in second.stderr_tail() and time.monotonic() < deadline:
            assert second.returncode is None, second.stderr_tail()
            time.sleep(0.05)
        outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                            domain_id=lease.domain_id)
    p = outcome.plant
    assert p["steps"] == config.n_steps
    run = load_run(outcome.bag)
    both = diagnostics(run, "second_command_publisher")
    assert len(both) == 1
    detail = both[0]["values"]["detail"]
    assert "/controller" in detail and "/controller2" in detail
    assert p["commands_rejected_by_reason"].get("source", 0) > 0
    model = config.build_model()
    expected = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=config.duration_s,
                        rate_hz=config.rate_hz)
    recorded = np.column_stack([run.output(n) for n in model.output_names])
    assert max_relative_error(model, recorded, expected.outputs) < 1e-9


ROGUE = r'''
import sys, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from builtin_interfaces.msg import Duration
rclpy.init()
node = Node("rogue")
pub = node.create_publisher(JointState, "/ride_sim/actuator/commands",
                            QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
seen = []
EVERY = 25  # forgeries on every 25th measurement: 4 messages a step would flood a realtime run
def on_sensors(msg):
    seen.append(1)
    if len(seen) % EVERY != 1:
        return
    forged = JointState(header=msg.header, name=["suspension"], effort=[1e9])  # the live stamp and token
    pub.publish(forged)
    future = JointState(header=msg.header, name=["suspension"], effort=[500.0])
    future.header.stamp.sec = 10 ** 6
    pub.publish(future)
    stale = JointState(name=["suspension"], effort=[500.0])  # no token: a replayed or stale command
    stale.header.stamp = msg.header.stamp
    stale.header.frame_id = "0123456789abcdef"
    pub.publish(stale)
road = node.create_publisher(JointTrajectory, "/ride_sim/road",
                             QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
def forge_road(msg):
    if len(seen) % EVERY != 1:
        return
    # forged road samples for the coming steps (a 1 m step): must never reach the plant's inputs
    fake = JointTrajectory(joint_names=["wheel"])
    ns = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec + 1_000_000
    fake.header.stamp.sec, fake.header.stamp.nanosec = divmod(ns, 10 ** 9)
    for ahead in (0, 1, 2):
        fake.points.append(JointTrajectoryPoint(positions=[1.0], velocities=[0.0],
                                                time_from_start=Duration(nanosec=ahead * 1_000_000)))
    road.publish(fake)
node.create_subscription(JointState, "/ride_sim/sensors", forge_road,
                         QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
node.create_subscription(JointState, "/ride_sim/sensors", on_sensors,
                         QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
print("ready", flush=True)
while rclpy.ok() and (not seen or node.count_publishers("/ride_sim/sensors") > 0):
    rclpy.spin_once(node, timeout_sec=0.1)
'''


@pytest.mark.parametrize("mode", [pytest.param("lockstep", marks=pytest.mark.slow), "realtime"])  # (10,000 steps)
def test_forged_commands_are_rejected_counted_and_recorded(tmp_path, mode):
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller="pid_seed",
                       duration_s=10.0 if mode == "lockstep" else 4.0, mode=mode,
                       watchdog_timeout_s=LOCKSTEP_WATCHDOG_S if mode == "lockstep" else 0.0)
    # the rogue is up in the run's domain before the run starts (a realtime run is over before a
    # process started beside it on a loaded machine has even imported rclpy), and the run lasts
    # long enough for the rogue to discover the plant's publishers: the plant does not wait for it
    # (in CI a 1.5 s realtime run ended before the rogue's first forgery; a 4 s lockstep run, a
    # few seconds of wall time, once ended before the plant had matched the rogue's publisher)
    with reserve_domain() as lease:
        argv = [sys.executable, "-c", ROGUE]
        if mode == "realtime" and shutil.which("chrt") and os.geteuid() == 0:
            # beside the run's SCHED_FIFO nodes a normal process gets almost no CPU: the rogue runs
            # as a real controller would (the contract), just below the plant
            argv = ["chrt", "-f", "49", *argv]
        rogue = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                 text=True, env=isolated_ros_env(domain_id=lease.domain_id))
        try:
            assert rogue.stdout.readline().strip() == "ready", rogue.stderr.read()
            outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                                domain_id=lease.domain_id)
        finally:
            rogue.kill()
            rogue.communicate(timeout=30)
    p = outcome.plant
    assert p["steps"] == config.n_steps
    # every message the run's nodes published is in the bag (the rogue's are in it too)
    lost = {topic: counts for topic, counts in outcome.short.items() if counts[1] < counts[0]}
    assert not lost, lost
    rejected = p["commands_rejected_by_reason"]
    assert rejected.get("token", 0) > 0  # the stale ones
    assert rejected.get("source", 0) + rejected.get("stamp", 0) > 0  # the forged and future ones
    assert p["command_source"] == "/controller"
    run = load_run(outcome.bag)
    assert any(d["message"] == "command_rejected" for d in run.diagnostics)
    force = run.output("actuator.suspension.force")
    assert np.abs(force).max() < 2999.0  # never driven to its limit by the 1e9 N
    assert not np.any(force == 500.0)  # the future-stamped (and the stale) command never acted
    assert np.abs(run.output("road.wheel.z")).max() < 0.5  # the forged 1 m road samples never acted
    assert p["road_rejected"] > 0
    if mode == "realtime":  # (how much the real controller's commands acted depends on the machine's load)
        return
    model = config.build_model()
    expected = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=config.duration_s,
                        rate_hz=config.rate_hz)
    recorded = np.column_stack([run.output(n) for n in model.output_names])
    assert max_relative_error(model, recorded, expected.outputs) < 1e-9
