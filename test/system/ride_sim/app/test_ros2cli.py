"""The nodes under the real ROS 2 command-line tools, as a user runs them: ``ros2 run`` from the
installed parameter file, ``ros2 param`` and ``ros2 topic`` while the run is up, and the
controller node's answer to ``controller: external``. The tools come from the harness that
test/ros2cli_harness.py finds (the tests skip without one), the package from a colcon install.
"""

from __future__ import annotations

import time

import pytest

from ride_sim.bagio import BagReader
from ride_sim.ros.domains import reserve_domain
from ride_sim.ros.processes import ProcessGroup
from ride_sim.wire import topics as itf
from ros2cli_harness import ROS2, ros2, ros2_env, setup_script

pytestmark = pytest.mark.ros

NODES = ("recorder", "controller", "road", "plant")
#: how long each tool looks at the graph, s (a loaded machine is slow to discover)
SPIN = ("--no-daemon", "--spin-time", "5")


def absolute(name: str) -> str:
    """A topic name as resolved in the root namespace (what ``ros2 topic list`` prints)."""
    return "/" + name.lstrip("/")


@pytest.fixture
def harness():
    """The harness's setup.bash; skips, naming the variable, without one (before any build)."""
    return setup_script()


@pytest.fixture
def user(harness, colcon_install, tmp_path):
    """(environment of a shell that sourced the harness and the install, the installed
    parameter file)."""
    with reserve_domain() as lease:
        env = ros2_env(colcon_install, lease.domain_id, tmp_path / "ros_home")
        share = colcon_install / "ride_sim" / "share" / "ride_sim"
        yield env, share / "config" / "run" / "default.yaml"


def test_ros2_run_param_and_topic_while_a_run_is_up(user, tmp_path):
    env, params = user
    bag = tmp_path / "bag"
    work = tmp_path / "work"
    work.mkdir()
    # a long lockstep run (300 s simulated), so it is still up while the tools look; stopped below
    run = ["--ros-args", "--params-file", str(params), "-p", "controller:=pid_seed",
           "-p", "duration_s:=300.0", "-p", f"recorder:bag:={bag}"]
    with ProcessGroup(env=env, log_dir=tmp_path / "logs") as group:
        for name in NODES:
            group.start(name, [*ROS2, "run", "ride_sim", name, *run], cwd=work)
        wanted = {absolute(t.name) for t in (itf.CLOCK, itf.ROAD, itf.SENSORS, itf.COMMANDS,
                                             itf.STATE)}
        deadline = time.monotonic() + 180
        while True:  # the nodes take a while to start on a loaded machine
            listed = ros2(env, "topic", "list", *SPIN)
            topics = set(listed.stdout.split())
            if wanted <= topics or time.monotonic() > deadline:
                break
            assert all(group[n].running for n in NODES), {n: group[n].stderr_tail() for n in NODES}
            time.sleep(1.0)
        assert listed.returncode == 0 and wanted <= topics, (listed.stdout, listed.stderr)
        assert all(group[n].running for n in NODES), "the run ended before the tools looked"

        described = ros2(env, "param", "describe", "/plant", "rate_hz", *SPIN)
        assert described.returncode == 0, described.stderr
        lines = [line.strip() for line in described.stdout.splitlines()]
        assert "Parameter name: rate_hz" in lines and "Type: double" in lines, lines
        assert any(line.startswith("Description: loop rate (Hz)") for line in lines), lines
        assert "Read only: true" in lines, lines
        got = ros2(env, "param", "get", "/plant", "duration_s", *SPIN)
        assert got.returncode == 0 and got.stdout.split()[-1] == "300.0", (got.stdout, got.stderr)
        refused = ros2(env, "param", "set", "/plant", "rate_hz", "500.0", *SPIN)
        said = (refused.stdout + refused.stderr).lower()
        assert "read-only" in said or "read only" in said, said
        nodes = ros2(env, "node", "list", *SPIN)
        assert {f"/{n}" for n in NODES} <= set(nodes.stdout.split()), nodes.stdout
        assert all(group[n].running for n in NODES)
        results = group.stop(["plant", "road", "controller"])  # Ctrl-C, as a user stops a run
        group.wait(["recorder"], timeout_s=120)  # it finalises the bag once the others are gone
    assert all(r.stopped_with in (None, "SIGINT") for r in results.values()), results
    with BagReader(bag) as reader:  # what was recorded until then is a bag that opens
        counts = {name: info.count for name, info in reader.topics.items()}
    assert counts[absolute(itf.SENSORS.name)] > 0 and counts[absolute(itf.COMMANDS.name)] > 0


def test_ros2_run_controller_with_controller_external_says_what_to_do_and_exits_0(user, tmp_path):
    env, params = user
    done = ros2(env, "run", "ride_sim", "controller", "--ros-args", "--params-file", str(params),
                "-p", "controller:=external", cwd=tmp_path)
    text = done.stdout + done.stderr
    assert done.returncode == 0, text
    assert "error" not in text.lower(), text
    said = [line for line in text.splitlines() if "start your own controller node" in line]
    assert len(said) == 1 and "docs/CONTROLLER_INTERFACE.md" in said[0], text


def test_ros2_run_two_vehicles_in_one_domain_each_in_its_namespace(user, tmp_path):
    # as docs/USAGE.md says a user does it: every node of a vehicle with -r __ns:=/carN and its
    # clock remapped into the namespace; two long runs, up together while the tools look
    env, params = user
    cars = {"car1": "pid_seed", "car2": "skyhook"}
    work = tmp_path / "work"
    work.mkdir()
    with ProcessGroup(env=env, log_dir=tmp_path / "logs") as group:
        for car, controller in cars.items():
            run = ["--ros-args", "--params-file", str(params), "-p", f"controller:={controller}",
                   "-p", "duration_s:=300.0", *itf.namespace_ros_args(f"/{car}")]
            for name in NODES:
                own = ["-p", f"bag:={tmp_path / car}"] if name == "recorder" else []
                group.start(f"{car}_{name}", [*ROS2, "run", "ride_sim", name, *run, *own],
                            cwd=work)
        wanted = {f"/{car}{t.name}" for car in cars for t in itf.TOPICS}
        deadline = time.monotonic() + 180
        while True:  # the nodes take a while to start on a loaded machine
            listed = ros2(env, "topic", "list", *SPIN)
            topics = set(listed.stdout.split())
            if wanted <= topics or time.monotonic() > deadline:
                break
            assert all(p.running for p in group.processes.values()), {
                n: p.stderr_tail() for n, p in group.processes.items() if not p.running}
            time.sleep(1.0)
        assert listed.returncode == 0 and wanted <= topics, (listed.stdout, listed.stderr)
        # nothing of either vehicle in the root namespace
        assert not {t.name for t in itf.TOPICS} & topics, listed.stdout
        wanted_nodes = {f"/{car}/{n}" for car in cars for n in NODES}
        for _ in range(5):  # (a tool's look at the graph can miss a node: it looks again)
            nodes = set(ros2(env, "node", "list", *SPIN).stdout.split())
            if wanted_nodes <= nodes:
                break
        assert wanted_nodes <= nodes, nodes
        assert all(p.running for p in group.processes.values())
        loops = [f"{car}_{n}" for car in cars for n in ("plant", "road", "controller")]
        results = group.stop(loops)  # Ctrl-C, as a user stops a run
        group.wait([f"{car}_recorder" for car in cars], timeout_s=120)
    assert all(r.stopped_with in (None, "SIGINT") for r in results.values()), results
    for car, controller in cars.items():
        with BagReader(tmp_path / car) as reader:
            assert set(reader.topics) == {t.name for t in itf.TOPICS}, reader.topics
            configs = [m.data.data for m in reader.messages([itf.RUN_CONFIG.name], raw=False)]
            counts = {name: info.count for name, info in reader.topics.items()}
        # one run configuration, its own: the other vehicle's never reached this bag
        assert len(configs) == 1 and f"namespace: /{car}" in configs[0], configs
        assert f"controller: {controller}" in configs[0]
        # one command a measurement (give or take the step the stop cut): not both cars'
        assert abs(counts[itf.SENSORS.name] - counts[itf.COMMANDS.name]) <= 2, counts
