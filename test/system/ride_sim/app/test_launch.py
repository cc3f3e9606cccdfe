"""``ros2 launch ride_sim ride_sim.launch.py`` against a colcon install of the package, as a ROS 2
user runs it: the real ``ros2 launch`` (launch and launch_ros from their public source, in the
harness that test/ros2cli_harness.py finds; the tests skip without one).
"""

from __future__ import annotations

import json
import re
import time

import numpy as np
import pytest
import yaml

from ride_controller import controller_for_run
from ride_road import road_for_run
from ride_sim.analysis.rundata import load_run
from ride_sim.bagio import BagReader
from ride_sim.bagio.layout import NAMESPACE_KEY
from ride_sim.core.comparison import max_relative_error
from ride_sim.core.engine import simulate
from ride_sim.core.runconfig import RunConfig
from ride_sim.ros.domains import reserve_domain
from ride_sim.ros.processes import ProcessGroup
from ride_sim.wire import topics as itf
from ros2cli_harness import ROS2, ros2_env, setup_script

pytestmark = pytest.mark.ros

LAUNCH = ("launch", "ride_sim", "ride_sim.launch.py")
NODES = ("recorder", "controller", "road", "plant")


def json_lines(text: str, node: str) -> list[dict]:
    """The JSON lines a node printed under ``ros2 launch`` (``[plant-4] {...}``)."""
    found = []
    for line in text.splitlines():
        head, _, rest = line.partition("] ")
        if head.startswith(f"[{node}-") and rest.startswith("{"):
            try:
                found.append(json.loads(rest))
            except json.JSONDecodeError:
                continue
    return found


def offline_outputs(config: RunConfig):
    """(model, the offline engine's result) of the run ``config``: the co-simulation's reference."""
    model = config.build_model()
    result = simulate(model, road_for_run(config), controller_for_run(config, model),
                      duration_s=config.duration_s, rate_hz=config.rate_hz,
                      actuator_delay_steps=config.actuator_delay_steps)
    return model, result


def launch(env, work, logs, *arguments: str, timeout_s: float = 300.0):
    """``ros2 launch ride_sim ride_sim.launch.py ARGUMENTS`` to its end: (result, its stdout and
    stderr as one text, wall time in s)."""
    with ProcessGroup(env=env, log_dir=logs) as group:
        started = time.monotonic()
        proc = group.start("launch", [*ROS2, *LAUNCH, *arguments], cwd=work)
        result = proc.wait(timeout_s=timeout_s)
        wall = time.monotonic() - started
    text = "".join(p.read_text(errors="replace") for p in (proc.stdout_path, proc.stderr_path))
    return result, text, wall


@pytest.fixture
def harness():
    """The harness's setup.bash; skips, naming the variable, without one (before any build)."""
    return setup_script()


@pytest.fixture
def launch_env(harness, colcon_install, tmp_path):
    with reserve_domain() as lease:
        yield ros2_env(colcon_install, lease.domain_id, tmp_path / "ros_home")


def test_launch_file_is_installed(colcon_install):
    share = colcon_install / "ride_sim" / "share" / "ride_sim"
    assert (share / "launch" / "ride_sim.launch.py").is_file()


def test_ros2_launch_runs_the_four_nodes_and_the_bag_equals_the_offline_run(launch_env, tmp_path):
    bag = tmp_path / "bags" / "launched"
    work = tmp_path / "work"
    work.mkdir()
    result, text, _ = launch(launch_env, work, tmp_path / "logs", "controller:=pid_seed",
                             "duration:=2", f"bag:={bag}")
    assert result.returncode == 0, text[-4000:]
    for node in NODES:  # each started, and exited by itself with 0
        finished = rf"\[INFO\] \[{node}-\d+\]: process has finished cleanly"
        assert re.search(finished, text), (node, text[-4000:])
    assert "process has died" not in text, text[-4000:]
    assert not list(work.iterdir()), "the recorder wrote where bag:= did not say"
    summary = json_lines(text, "plant")[-1]
    assert summary["failsafe_steps"] == 0 and summary["all_delivered"], summary

    config = RunConfig(controller="pid_seed", duration_s=2.0)  # the installed file's, and these
    with BagReader(bag) as reader:  # opens, and holds the run's streams
        assert reader.topics and all(info.count > 0 for info in reader.topics.values())
    run = load_run(bag)
    assert not run.problems
    assert run.document["run"] == config.to_mapping()
    assert run.t_s.size == config.n_steps == 2000
    model, expected = offline_outputs(config)
    np.testing.assert_allclose(run.t_s, expected.t_s, rtol=0, atol=1e-12)
    recorded = np.column_stack([run.output(n) for n in model.output_names])
    assert max_relative_error(model, recorded, expected.outputs) < 1e-9
    force = run.output("actuator.suspension.force")  # the controller acted: not a passive run
    assert np.abs(force).max() > 1.0


def test_ros2_launch_in_a_namespace_records_that_vehicle_under_the_plain_names(launch_env,
                                                                              tmp_path):
    # namespace:=car1: every node in /car1, /clock remapped to /car1/clock; the bag reads as any
    bag = tmp_path / "bags" / "car1"
    work = tmp_path / "work"
    work.mkdir()
    result, text, _ = launch(launch_env, work, tmp_path / "logs", "controller:=pid_seed",
                             "duration:=1", "namespace:=car1", f"bag:={bag}")
    assert result.returncode == 0, text[-4000:]
    assert "/car1/ride_sim/sensors" in text, text[-4000:]  # the plant's log names its topics
    summary = json_lines(text, "plant")[-1]
    assert summary["failsafe_steps"] == 0 and summary["all_delivered"], summary
    assert summary["command_source"] == "/car1/controller", summary
    with BagReader(bag) as reader:
        assert set(reader.topics) == {t.name for t in itf.TOPICS}
    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())
    assert metadata["rosbag2_bagfile_information"]["custom_data"][NAMESPACE_KEY] == "/car1"
    config = RunConfig(controller="pid_seed", duration_s=1.0)
    run = load_run(bag)
    assert not run.problems and run.document["namespace"] == "/car1"
    model, expected = offline_outputs(config)
    recorded = np.column_stack([run.output(n) for n in model.output_names])
    assert max_relative_error(model, recorded, expected.outputs) < 1e-9


def test_a_node_that_fails_ends_the_launch_and_says_why(launch_env, tmp_path):
    # the recorder refuses a folder in the way of its bag; the plant, road and controller would
    # wait for it for their start-up timeout (120 s): the launch ends them at once instead
    in_the_way = tmp_path / "not_a_bag"
    in_the_way.mkdir()
    (in_the_way / "notes.txt").write_text("mine")
    work = tmp_path / "work"
    work.mkdir()
    _, text, wall = launch(launch_env, work, tmp_path / "logs", f"bag:={in_the_way}",
                           timeout_s=240)
    assert "recorder: error:" in text and str(in_the_way) in text, text[-4000:]
    ended = r"ride_sim: recorder-\d+ exited with code 2: ending the run"
    assert re.search(ended, text), text[-4000:]
    assert wall < 100, f"the launch took {wall:.0f} s: the others waited for their start-up timeout"
    assert [p.name for p in in_the_way.iterdir()] == ["notes.txt"]
    assert (in_the_way / "notes.txt").read_text() == "mine"
