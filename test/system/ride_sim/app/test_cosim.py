"""The co-simulation as installed and deployed: nodes started with ``ros2 run`` from a colcon
install tree, and the controller on a network host of its own (two network namespaces).

Both spin the real nodes (marked ``ros``); the colcon build is the session fixture
``colcon_install`` and the namespaces need root and iproute2 (``two_hosts``): each skips, saying
why, where the machine cannot give it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest

from ride_controller import controller_for_run
from ride_road import road_for_run
from ride_sim.analysis.rundata import load_run
from ride_sim.app import cosim
from ride_sim.core.comparison import max_relative_error
from ride_sim.core.engine import simulate
from ride_sim.core.runconfig import RunConfig
from ride_sim.wire import topics as itf

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[4]


def offline(config: RunConfig):
    model = config.build_model()
    result = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=config.duration_s,
                      rate_hz=config.rate_hz, actuator_delay_steps=config.actuator_delay_steps,
                      tyre_lift_off=config.tyre_lift_off, bump_stops=config.bump_stops)
    return model, result


def recorded_outputs(run, model) -> np.ndarray:
    return np.column_stack([run.output(n) for n in model.output_names])


# ----------------------------------------------------------------------------------------------
# ros2 run: the executables resolved through the ament index of a colcon install tree


def ros2_run_path(package: str, executable: str, env: dict) -> Path:
    """What `ros2 run PACKAGE EXECUTABLE` runs: PREFIX/lib/PACKAGE/EXECUTABLE, PREFIX from the
    ament index (share/ament_index/resource_index/packages/PACKAGE) on AMENT_PREFIX_PATH."""
    code = ("import sys; from ament_index_python.packages import get_package_prefix; "
            "print(get_package_prefix(sys.argv[1]))")
    prefix = subprocess.run([sys.executable, "-c", code, package], env=env, capture_output=True, text=True,
                            check=True).stdout.strip()
    path = Path(prefix) / "lib" / package / executable
    assert path.is_file() and os.access(path, os.X_OK), path
    return path


@pytest.mark.parametrize("controller", ["passive", "pid_seed"])
def test_ros2_run_as_the_readme_says_records_a_complete_bag(colcon_install, tmp_path, controller):
    # the README's lines: every node from the installed parameter file, nothing else (an active
    # run sets its controller with the same -p for every node); each exits by itself
    from ride_sim.ros.processes import ProcessGroup

    env = dict(os.environ, AMENT_PREFIX_PATH=str(colcon_install / "ride_sim"))
    exes = {name: ros2_run_path("ride_sim", name, env) for name in ("plant", "road", "controller", "recorder")}
    params = colcon_install / "ride_sim" / "share" / "ride_sim" / "config" / "run" / "default.yaml"
    extra = [] if controller == "passive" else ["-p", f"controller:={controller}"]
    site = next((colcon_install / "ride_sim" / "lib").glob("python3*/site-packages"))
    work = tmp_path / "work"
    work.mkdir()
    with ProcessGroup(log_dir=tmp_path / "logs") as group:
        group_env = {"AMENT_PREFIX_PATH": env["AMENT_PREFIX_PATH"], "PYTHONPATH": str(site)}
        for name in ("recorder", "controller", "road", "plant"):
            group.start(name, [str(exes[name]), "--ros-args", "--params-file", str(params), *extra],
                        env_overrides=group_env, cwd=work)
        results = group.wait(timeout_s=180)  # all of them, by themselves
    for name, result in results.items():
        assert result.returncode == 0, (name, group[name].stderr_tail())
    bags = [p for p in work.iterdir() if (p / "metadata.yaml").exists()]
    assert len(bags) == 1 and bags[0].name.startswith("ride_sim_")
    config = RunConfig(controller=controller)  # the file's defaults
    from rosbags.rosbag2 import Reader

    with Reader(bags[0]) as reader:  # one time base: the run configuration is on sim time too
        assert reader.start_time == 0 and reader.duration <= config.duration_s * 1e9 + 1  # (the summary at t_n)
    run = load_run(bags[0])
    assert run.t_s.size == config.n_steps and not run.problems
    summary = json.loads(group["plant"].stdout_tail().strip().splitlines()[-1])
    assert summary["failsafe_steps"] == 0 and summary["all_delivered"]
    model, expected = offline(config)
    assert max_relative_error(model, recorded_outputs(run, model), expected.outputs) < 1e-9


# ----------------------------------------------------------------------------------------------
# the controller on another host: two network namespaces joined by a veth pair


def _ip(*args, check=True):
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check)


@pytest.fixture
def two_hosts():
    """Two network namespaces (only lo and one veth end each) on a private /30 of their own."""
    if shutil.which("ip") is None:
        pytest.skip("no `ip` command (iproute2): network namespaces cannot be created here")
    tag = uuid.uuid4().hex[:6]
    a, b = f"rsA{tag}", f"rsB{tag}"
    va, vb = f"va{tag}", f"vb{tag}"
    probe = _ip("netns", "add", a, check=False)
    if probe.returncode != 0:
        pytest.skip(f"cannot create a network namespace here: {probe.stderr.strip()}")
    try:
        _ip("netns", "add", b)
        _ip("link", "add", va, "type", "veth", "peer", "name", vb)
        _ip("link", "set", va, "netns", a)
        _ip("link", "set", vb, "netns", b)
        for ns, dev, addr in ((a, va, "10.213.0.1/30"), (b, vb, "10.213.0.2/30")):
            _ip("-n", ns, "addr", "add", addr, "dev", dev)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "set", dev, "up")
            _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)  # DDS discovery multicast stays on the veth
        yield a, b, va
    finally:
        for ns in (a, b):
            _ip("netns", "del", ns, check=False)


def test_controller_on_its_own_network_host_closes_the_loop(two_hosts, tmp_path):
    host_a, host_b, veth_a = two_hosts
    config = RunConfig(controller="pid_seed", duration_s=1.0)  # the bump starts at 0.5 s
    params = cosim.write_params_file(config, tmp_path / "params.yaml")
    bag = tmp_path / "bag"
    env = dict(os.environ)
    env.update({
        "ROS_DOMAIN_ID": "42",
        # inside these namespaces the only interfaces are lo and the veth: SUBNET cannot leave them
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
        "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",  # no shared memory: the samples must cross the veth
        "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
        "PYTHONPATH": str(ROOT),
        "PYTHONUNBUFFERED": "1",
    })
    for var in ("ROS_STATIC_PEERS", "ROS_DISCOVERY_SERVER"):
        env.pop(var, None)
    before = int(_ip("-n", host_a, "-s", "-j", "link", "show", veth_a).stdout.split('"rx":{"bytes":')[1].split(",")[0])
    topics = "[" + ", ".join(f"'{t.spec}'" for t in itf.TOPICS) + "]"
    procs = {}
    logs = {}

    def start(name, ns, argv):
        logs[name] = open(tmp_path / f"{name}.log", "w")
        procs[name] = subprocess.Popen(["ip", "netns", "exec", ns, *argv], env=env, stdout=logs[name],
                                       stderr=subprocess.STDOUT, start_new_session=True)

    py = sys.executable
    try:
        start("recorder", host_a, [py, "-m", "ride_sim.ros.recorder", "--ros-args", "-p", f"bag:={bag}", "-p",
                                   f"topics:={topics}"])
        start("controller", host_b, [py, "-m", "ride_controller.node", "--ros-args", "--params-file", str(params)])
        start("road", host_a, [py, "-m", "ride_road.node", "--ros-args", "--params-file", str(params)])
        start("plant", host_a, [py, "-m", "ride_sim.ros.plant_node", "--ros-args", "--params-file", str(params)])
        assert procs["plant"].wait(timeout=120) == 0, (tmp_path / "plant.log").read_text()[-2000:]
        for name in ("controller", "road", "recorder"):
            procs[name].send_signal(2)
            procs[name].wait(timeout=30)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                os.killpg(proc.pid, 9)
                proc.wait()
        for f in logs.values():
            f.close()
    after = int(_ip("-n", host_a, "-s", "-j", "link", "show", veth_a).stdout.split('"rx":{"bytes":')[1].split(",")[0])
    assert after - before > 100_000  # the commands really crossed the link
    run = load_run(bag)
    model, expected = offline(config)
    assert max_relative_error(model, recorded_outputs(run, model), expected.outputs) < 1e-9
    assert np.abs(run.output("actuator.suspension.force")).max() > 1.0


