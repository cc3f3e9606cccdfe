"""load_run on bags that are not ride_sim runs, or too damaged to be one (no ROS needed)."""

from __future__ import annotations

import pytest
from rosbags.typesys import Stores, get_typestore

from ride_sim.analysis.rundata import load_run
from ride_sim.bagio import BagWriter
from ride_sim.core.errors import ConfigError

STORE = get_typestore(Stores.ROS2_JAZZY)


def chatter_bag(path, n):
    raw = bytes(STORE.serialize_cdr(STORE.types["std_msgs/msg/String"](data="x" * 200), "std_msgs/msg/String"))
    with BagWriter(path, "mcap") as bag:
        for i in range(n):
            bag.write("/chatter", "std_msgs/msg/String", i * 1000, raw)
    return path


def test_a_bag_of_another_tool_names_what_is_missing(tmp_path):
    bag = chatter_bag(tmp_path / "other", 10)
    with pytest.raises(ConfigError) as err:
        load_run(bag)
    message = str(err.value)
    assert "missing /ride_sim/run_config, /ride_sim/state, /ride_sim/outputs" in message and "/chatter" in message
    assert "damaged" not in message


def test_a_cut_bag_without_the_ride_sim_topics_says_it_is_damaged_once(tmp_path):
    bag = chatter_bag(tmp_path / "cut", 20000)
    (mcap,) = bag.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    with pytest.raises(ConfigError) as err:
        load_run(bag)
    message = str(err.value)
    assert "missing /ride_sim/run_config" in message and "the bag is damaged" in message
    damage = message.split("the bag is damaged: ", 1)[1].split("; ")
    assert len(damage) == len(set(damage))


def test_a_run_config_topic_without_a_message_is_not_called_missing(tmp_path):
    """The recorder had the topic (it is in the bag's list) but its one message never came."""
    with BagWriter(tmp_path / "run", "mcap") as bag:
        bag.add_topic("/ride_sim/run_config", "std_msgs/msg/String")
        raw = bytes(STORE.serialize_cdr(STORE.types["std_msgs/msg/String"](data="x"), "std_msgs/msg/String"))
        bag.write("/chatter", "std_msgs/msg/String", 0, raw)
    with pytest.raises(ConfigError) as err:
        load_run(tmp_path / "run")
    message = str(err.value)
    assert "no message on /ride_sim/run_config" in message
    assert "missing /ride_sim/run_config" not in message
    assert "/ride_sim/run_config (0 messages)" in message
    assert "missing /ride_sim/state, /ride_sim/outputs" in message


def test_analyse_names_the_empty_run_config_in_one_line(tmp_path, capsys):
    from ride_sim.cli import main

    with BagWriter(tmp_path / "run", "mcap") as bag:
        bag.add_topic("/ride_sim/run_config", "std_msgs/msg/String")
    assert main(["analyse", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no message on /ride_sim/run_config" in err[0]


def test_analyse_reports_held_road_samples_missing_messages_and_recorder_stalls(tmp_path, monkeypatch):
    import json

    import yaml

    from ride_sim.analysis import rundata
    from ride_sim.bagio.layout import RECORDER_STALLS_KEY
    from ride_sim.app.offline_bag import write_offline_bag
    from ride_sim.core.runconfig import RunConfig

    bag = write_offline_bag(RunConfig(controller="pid_seed", duration_s=0.2), tmp_path / "bag")
    assert load_run(bag).problems == []  # a complete offline run reports nothing
    # the same bag as a run whose plant held road samples and published more sensor messages
    # than the bag holds, and whose recorder stalled
    original = rundata._header

    def header(path, reader, problems):
        document, diagnostics = original(path, reader, [])
        summary = next(d["values"] for d in diagnostics if d["name"] == "ride_sim/plant/summary")
        summary["road_held_steps"] = 7
        summary["counts"] = dict(summary["counts"], **{"/ride_sim/sensors": summary["counts"]["/ride_sim/sensors"] + 5})
        # and whose controller (its own summary) published 3 commands more than the bag holds
        commands = reader.topics["/ride_sim/actuator/commands"].count
        diagnostics.append({"stamp_ns": 0, "name": "ride_sim/controller/summary", "message": "finished", "level": 0,
                            "values": {"counts": {"/ride_sim/actuator/commands": commands + 3}}})
        problems.extend(rundata.recording_problems(path, reader, diagnostics))
        return document, diagnostics

    meta = bag / "metadata.yaml"
    info = yaml.safe_load(meta.read_text())
    info["rosbag2_bagfile_information"]["custom_data"] = {
        RECORDER_STALLS_KEY: json.dumps([{"duration_s": 10.1, "after_stamp_s": 0.05}])}
    meta.write_text(yaml.safe_dump(info))
    monkeypatch.setattr(rundata, "_header", header)
    problems = load_run(bag).problems
    assert "7 steps ran on a held road sample (the road's samples came late or not at all)" in problems
    assert "/ride_sim/sensors: 5 of 205 published messages not in the bag" in problems
    assert any(p.startswith("/ride_sim/actuator/commands: 3 of ") for p in problems), problems
    assert any(p.startswith("the recorder did not run for 10.1 s (after sim time 0.05 s)") for p in problems)
