"""The road source rule with real node processes: a road publisher that is already in the domain
when a run starts never becomes the run's road (the plant takes road samples from its
``road_node`` only, /road by default)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from ride_sim.app import cosim
from ride_sim.analysis.rundata import load_run
from ride_sim.core.comparison import max_relative_error
from ride_sim.core.engine import simulate
from ride_sim.ros.domains import isolated_ros_env, reserve_domain
from ride_sim.core.runconfig import RunConfig
from timing import LOCKSTEP_WATCHDOG_S
from ride_controller import controller_for_run
from ride_road import road_for_run

pytestmark = pytest.mark.ros

FORGED_Z_M = 0.35

# A road node of an earlier run (or anyone's) left in the domain: it publishes road blocks for the
# first steps of a run before the run's road node is even up, and then for the steps just ahead of
# every measurement it sees, all at FORGED_Z_M.
EARLY_ROAD = r'''
import sys, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, HistoryPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from builtin_interfaces.msg import Duration
Z, RATE = float(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = Node("old_road")
road = node.create_publisher(JointTrajectory, "/ride_sim/road",
                             QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE))
def block(first_ns, n):
    fake = JointTrajectory(joint_names=["wheel"])
    fake.header.stamp.sec, fake.header.stamp.nanosec = divmod(first_ns, 10 ** 9)
    for ahead in range(n):
        fake.points.append(JointTrajectoryPoint(positions=[Z], velocities=[0.0],
                                                time_from_start=Duration(nanosec=int(ahead * 1e9 / RATE))))
    return fake
seen = []
def on_sensors(msg):
    seen.append(1)
    if len(seen) % 10 == 1:
        ns = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec + int(1e9 / RATE)
        road.publish(block(ns, 3))
node.create_subscription(JointState, "/ride_sim/sensors", on_sensors,
                         QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT))
# the first steps of any run, again and again until the run has begun
node.create_timer(0.02, lambda: None if seen else road.publish(block(0, 20)))
print("ready", flush=True)
while rclpy.ok() and (not seen or node.count_publishers("/ride_sim/sensors") > 0):
    rclpy.spin_once(node, timeout_sec=0.1)
'''


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_road_publisher_already_in_the_domain_never_becomes_the_road(tmp_path, mode):
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller="pid_seed",
                       duration_s=3.0, mode=mode,
                       watchdog_timeout_s=LOCKSTEP_WATCHDOG_S if mode == "lockstep" else 0.0)
    with reserve_domain() as lease:
        argv = [sys.executable, "-c", EARLY_ROAD, str(FORGED_Z_M), str(config.rate_hz)]
        if mode == "realtime" and shutil.which("chrt") and os.geteuid() == 0:
            argv = ["chrt", "-f", "49", *argv]  # beside the run's SCHED_FIFO nodes, as a real node would run
        early = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                 env=isolated_ros_env(domain_id=lease.domain_id))
        try:
            assert early.stdout.readline().strip() == "ready", early.stderr.read()
            outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                                domain_id=lease.domain_id)
        finally:
            early.kill()
            early.communicate(timeout=30)
    p = outcome.plant
    assert p["steps"] == config.n_steps
    assert p["road_rejected"] > 0  # it did publish into the run, and was refused
    run = load_run(outcome.bag)
    rejected = [d for d in run.diagnostics if d["message"] == "road_rejected"]
    assert rejected and "/old_road" in rejected[0]["values"]["detail"], rejected[:1]
    z = run.output("road.wheel.z")
    assert not np.any(z == FORGED_Z_M)  # no step drove on the forged road
    model = config.build_model()
    expected = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=config.duration_s,
                        rate_hz=config.rate_hz)
    # realtime: the road node's samples arrive in time on a quiet machine, but on a loaded one a
    # sample can be held (ZOH of the previous one): what acted is the real road, held or not
    held = p["road_held_steps"]
    if mode == "lockstep":
        assert held == 0
        recorded = np.column_stack([run.output(n) for n in model.output_names])
        assert max_relative_error(model, recorded, expected.outputs) < 1e-9
    else:
        offline = expected.input("road.wheel.z")
        assert np.all(np.isin(z, offline)), "a road height that is not the run's road acted"
