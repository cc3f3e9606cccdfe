"""ride_sim.ros.player with real processes: played as a ROS user starts it, exits by itself, and
never publishes into a live run's domain."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from ros_stand_ins import (  # noqa: E402
    DIAGNOSTICS,
    RUN_CONFIG,
    STREAM,
    start_recorder,
    start_script,
    wait_for,
)

from ride_sim.bagio import BagReader, BagWriter, default_typestore
from ride_sim.ros.processes import ProcessGroup

pytestmark = pytest.mark.ros

TS = default_typestore()
T = TS.types
N = 300


def recorded_run(path: Path) -> Path:
    """A bag like a short run's: configuration, 300 states at 1 kHz, the plant's summary."""
    def time_(ns):
        return T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)

    with BagWriter(path) as bag:
        config = T["std_msgs/msg/String"](data="model: stand_in\n")
        bag.write(RUN_CONFIG, "std_msgs/msg/String", 0, bytes(TS.serialize_cdr(config, "std_msgs/msg/String")))
        for i in range(N):
            msg = T["sensor_msgs/msg/JointState"](
                header=T["std_msgs/msg/Header"](stamp=time_(i * 10**6), frame_id=""), name=["a", "b"],
                position=np.array([i, -i], dtype=float), velocity=np.zeros(0), effort=np.zeros(0))
            bag.write(STREAM, "sensor_msgs/msg/JointState", i * 10**6,
                      bytes(TS.serialize_cdr(msg, "sensor_msgs/msg/JointState")))
        counts = {STREAM: N, RUN_CONFIG: 1, DIAGNOSTICS: 1}
        status = T["diagnostic_msgs/msg/DiagnosticStatus"](
            level=0, name="ride_sim/plant/summary", message="finished", hardware_id="stand_in",
            values=[T["diagnostic_msgs/msg/KeyValue"](key="counts", value=json.dumps(counts))])
        summary = T["diagnostic_msgs/msg/DiagnosticArray"](
            header=T["std_msgs/msg/Header"](stamp=time_(N * 10**6), frame_id=""), status=[status])
        bag.write(DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", N * 10**6,
                  bytes(TS.serialize_cdr(summary, "diagnostic_msgs/msg/DiagnosticArray")))
    return path


def start_player(group: ProcessGroup, name: str = "player", **params):
    return group.start_module(name, "ride_sim.ros.player", params)


def one_error_line(result, prefix: str) -> str:
    lines = [line for line in result.stderr_tail.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(prefix), result.stderr_tail
    assert "Traceback" not in result.stderr_tail
    return lines[0]


def test_player_takes_its_bag_and_rate_as_parameters_and_exits_at_the_end(tmp_path):
    original = recorded_run(tmp_path / "original")
    again = tmp_path / "again"
    with ProcessGroup() as group:
        recorder = start_recorder(group, again, [STREAM, RUN_CONFIG, DIAGNOSTICS])
        wait_for(lambda: "recording to" in recorder.stderr_tail() or not recorder.running, "the recorder")
        started = time.monotonic()
        # rate_factor:=4 is an integer on the command line: taken as 4.0
        player = start_player(group, bag=str(original), rate_factor=4, wait_for_subscribers=1, wait_timeout_s=120.0)
        played = player.wait(timeout_s=90)
        elapsed = time.monotonic() - started
        recorded = recorder.wait(timeout_s=90)  # the played summary ends the recording by itself
    assert played.returncode == 0 and played.stopped_with is None, played.stderr_tail
    out = json.loads(played.stdout_tail.strip().splitlines()[-1])
    assert out["published"] == N + 2 and out["acknowledged"] is True
    assert "[INFO]" in played.stderr_tail and "[player]" in played.stderr_tail  # through the ROS logger
    assert recorded.returncode == 0, recorded.stderr_tail
    assert elapsed > 0.3 / 4  # the bag's 0.3 s at four times the speed, at least
    with BagReader(original) as a, BagReader(again) as b:
        assert {t: i.count for t, i in a.topics.items()} == {t: i.count for t, i in b.topics.items()}
        first, second = a.read_joint_states(STREAM), b.read_joint_states(STREAM)
        # (the middleware pads a played message to 4 bytes: compare what it says)
        assert [m.data.data for m in a.messages([RUN_CONFIG], raw=False)] == \
            [m.data.data for m in b.messages([RUN_CONFIG], raw=False)]
    np.testing.assert_array_equal(first.position, second.position)
    np.testing.assert_array_equal(first.stamps_s, second.stamps_s)


def test_player_refuses_a_domain_with_a_live_run(tmp_path):
    bag = recorded_run(tmp_path / "old")
    with ProcessGroup() as group:
        # a live run's plant: it publishes the run configuration and waits for its recorder
        plant = start_script(group, "plant", "plant", "-n", 10, "--wait-s", 1)
        wait_for(lambda: "up" in plant.stdout_tail() or not plant.running, "the plant")
        # a player looks until it sees the live run, at most discovery_s (the plant lives 60 s
        # without its recorder): generous, since a busy machine's discovery can take seconds
        start_player(group, "node_player", bag=str(bag), discovery_s=30.0)
        group.start("cli_player", [str(Path(sys.executable).parent / "ride-sim"), "play", str(bag),
                                   "--domain-id", str(group.domain_id), "--discovery-s", "30"])
        results = group.wait(["node_player", "cli_player"], timeout_s=90)
        assert plant.running
    line = one_error_line(results["node_player"], "player: error:")
    assert results["node_player"].returncode == 2 and f"ROS domain {group.domain_id} has a live run" in line
    # the plant's node, or its run_config publisher (DDS may show the endpoint before the node's name)
    assert ("plant" in line or RUN_CONFIG in line) and '"published"' not in results["node_player"].stdout_tail
    line = one_error_line(results["cli_player"], "ride-sim: error:")
    assert results["cli_player"].returncode == 2 and "has a live run" in line


def test_player_plays_into_its_namespace_beside_a_live_run_of_another(tmp_path):
    # a live run in the root namespace; a player and a recorder in /car3: the player is not
    # refused (nothing it publishes reaches the run), and /car3's recorder gets exactly the bag
    original = recorded_run(tmp_path / "original")
    again = tmp_path / "again"
    car3 = ["-r", "__ns:=/car3", "-r", "/clock:=/car3/clock"]
    with ProcessGroup() as group:
        plant = start_script(group, "plant", "plant", "-n", 10, "--wait-s", 1)
        wait_for(lambda: "up" in plant.stdout_tail() or not plant.running, "the plant")
        recorder = group.start("recorder", [
            sys.executable, "-m", "ride_sim.ros.recorder", "--ros-args", "-p", f"bag:={again}",
            "-p", f"topics:=['{STREAM.lstrip('/')}', '{RUN_CONFIG.lstrip('/')}', "
                  f"'{DIAGNOSTICS.lstrip('/')}']", *car3])
        wait_for(lambda: "recording to" in recorder.stderr_tail() or not recorder.running,
                 "the recorder")
        player = group.start("player", [
            sys.executable, "-m", "ride_sim.ros.player", "--ros-args", "-p", f"bag:={original}",
            "-p", "rate_factor:=4.0", "-p", "wait_for_subscribers:=1", "-p", "wait_timeout_s:=120.0",
            "-p", "discovery_s:=3.0", *car3])
        played = player.wait(timeout_s=120)
        recorded = recorder.wait(timeout_s=90)  # the played summary ends the recording
        assert plant.running  # (the live run was up all along)
    assert played.returncode == 0, played.stderr_tail
    assert recorded.returncode == 0, recorded.stderr_tail
    assert "/car3/ride_sim/sensors" in recorded.stderr_tail  # it subscribed in /car3
    with BagReader(original) as a, BagReader(again) as b:
        assert {t: i.count for t, i in a.topics.items()} == {t: i.count for t, i in b.topics.items()}
        np.testing.assert_array_equal(a.read_joint_states(STREAM).position,
                                      b.read_joint_states(STREAM).position)


def test_player_mistakes_are_one_line(tmp_path):
    bag = recorded_run(tmp_path / "bag")
    (tmp_path / "cut").mkdir()
    (tmp_path / "cut" / "cut.mcap").write_bytes((bag / "bag.mcap").read_bytes()[:3000])
    cases = {
        "no_bag": ({}, "bag: missing"),
        "missing": ({"bag": str(tmp_path / "nope")}, "no such bag"),
        "damaged": ({"bag": str(tmp_path / "cut")}, "damaged bag"),
        "typo": ({"bag": str(bag), "rate_facter": 2.0}, "rate_facter: unknown parameter (did you mean 'rate_factor'?)"),
        "rate": ({"bag": str(bag), "rate_factor": -1.0}, "rate_factor: must be a positive number"),
        "topic": ({"bag": str(bag), "topics": ["/nope"]}, "the bag has no topic '/nope'"),
    }
    with ProcessGroup() as group:
        for name, (params, _) in cases.items():
            start_player(group, name, **params)
        results = group.wait(timeout_s=300)  # six processes starting at once on a busy machine
    for name, (_, text) in cases.items():
        assert results[name].returncode == 2, (name, results[name].stderr_tail)
        assert text in one_error_line(results[name], "player: error:"), name


@pytest.mark.parametrize("text", ["x", "300", "-1"])
def test_a_bad_ros_domain_id_is_refused_by_the_rule_every_command_shares(monkeypatch, text):
    from ride_sim.core.errors import ConfigError
    from ride_sim.ros import player

    monkeypatch.setenv("ROS_DOMAIN_ID", text)
    with pytest.raises(ConfigError, match=r"ROS_DOMAIN_ID: must be a whole number in 0\.\.232"):
        player._isolate(None)
