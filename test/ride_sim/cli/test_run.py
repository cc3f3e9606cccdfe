"""The command-line side of ``ride-sim run`` (ride_sim.cli.run): messages that say what is wrong.

No node is started: ``cosim.run`` is replaced where a run would start.
"""

from __future__ import annotations

import dataclasses
import io
import re
from pathlib import Path

import pytest
import yaml

import ride_sim.app.cosim as cosim
from ride_sim.core import console
from ride_sim.cli import main
from ride_sim.cli.run import bag_name, compare_list, print_outcome
from ride_sim.core.runconfig import RunConfig


def outcome(tmp_path, problems=(), published=None, recorded=None):
    published = {"/clock": 100, "/ride_sim/state": 100} if published is None else published
    recorded = dict(published) if recorded is None else recorded
    return cosim.RunOutcome(tmp_path / "bag", RunConfig(controller="pid_seed"), {"steps": 100, "wall_s": 1.0},
                            recorded, published, tmp_path, list(problems))


def test_fail_safe_steps_are_not_reported_as_lost_messages(tmp_path):
    out = io.StringIO()
    print_outcome(outcome(tmp_path, ["3 steps ran fail-safe passive (no command in time)"]), file=out)
    text = out.getvalue()
    assert "every published message recorded: yes" in text
    assert "  problem: 3 steps ran fail-safe passive (no command in time)" in text


def test_lost_messages_are_reported_as_such(tmp_path):
    out = io.StringIO()
    print_outcome(outcome(tmp_path, ["/ride_sim/state: published 100, recorded 97"],
                                recorded={"/clock": 100, "/ride_sim/state": 97}), file=out)
    assert "every published message recorded: NO (1 topic short)" in out.getvalue()
    out = io.StringIO()
    print_outcome(outcome(tmp_path, ["plant: could not publish"], published={}, recorded={}), file=out)
    assert "recorded: unknown" in out.getvalue()


def test_an_error_after_the_progress_line_starts_on_a_line_of_its_own(capsys, monkeypatch, tmp_path):
    def interrupted_run(config, bag, **kwargs):
        console.progress("   12.00 / 30 s simulated")  # what _wait_for_plant prints, on stderr
        raise cosim.RunInterrupted("the plant node stopped (exit code 1: boom)")

    monkeypatch.setattr(cosim, "run", interrupted_run)
    rc = main(["run", "-m", "quarter_car_2dof", "-r", "flat", "--duration", "0.5", "--bag", str(tmp_path / "b")])
    err = capsys.readouterr().err
    assert rc == 1
    assert "simulated\nride-sim: error: run: the plant node stopped" in err
    assert err.splitlines()[-1].startswith("ride-sim: error: run:")


def test_compare_checks_every_bag_before_the_first_run(capsys, monkeypatch, tmp_path):
    calls = []
    monkeypatch.setattr(cosim, "run", lambda config, bag, **kw: calls.append(bag))
    (tmp_path / "cmp" / "pid_seed").mkdir(parents=True)
    (tmp_path / "cmp" / "pid_seed" / "metadata.yaml").write_text("x")
    rc = main(["run", "-m", "quarter_car", "-r", "flat", "--duration", "0.5", "--bag", str(tmp_path / "cmp"),
               "--compare", "passive,pid_seed"])
    err = capsys.readouterr().err
    assert rc == 2 and not calls  # the second bag exists: refused before passive ran
    assert "pid_seed' exists (use --overwrite" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("text, names", [("passive,pid_seed", ["passive", "pid_seed"]),
                                         (" passive , lqr ", ["passive", "lqr"])])
def test_compare_list(text, names):
    assert compare_list(text, "x") == names
    assert compare_list(None, "lqr") == ["lqr"]


def test_compare_bag_names_of_controller_files():
    assert bag_name("config/controllers/lqr.yaml") == "lqr"
    assert bag_name("pid_seed") == "pid_seed"


def test_play_arguments(capsys, tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    for argv, words in ((["play", str(tmp_path / "none")], "no such bag"),
                        (["play", str(bag), "--domain-id", "300"], "--domain-id"),
                        (["play", str(bag), "--wait-for-subscribers", "-1"], "--wait-for-subscribers")):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and words in err


@pytest.mark.parametrize("namespace", ["1car", "car-1", "a//b"])
def test_run_refuses_a_namespace_ros_refuses_in_one_line_writing_nothing(capsys, tmp_path,
                                                                          namespace):
    bag = tmp_path / "bag"
    with pytest.raises(SystemExit) as exited:  # (refused by argparse, as every bad option)
        main(["run", "--namespace", namespace, "--duration", "0.1", "--bag", str(bag)])
    assert exited.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--namespace" in err and namespace in err
    assert not bag.exists()


def test_play_without_ros_2_says_so_in_one_line(capsys, monkeypatch, tmp_path):
    import sys

    monkeypatch.setitem(sys.modules, "ride_sim.ros.player", None)  # as without rclpy: the import fails
    bag = tmp_path / "bag"
    bag.mkdir()
    assert main(["play", str(bag)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "needs ROS 2 (rclpy)" in err and "requirements-ros.txt" in err


def test_check_run_alone_checks_only_what_the_machine_cannot_do():
    # a library call (no budget): 2e7 steps is allowed, a delay longer than the run is not
    assert cosim.check_run(RunConfig(model="quarter_car_2dof", road="flat", duration_s=0.5)) == 0.0
    with pytest.raises(Exception, match="longer than the run"):
        cosim.check_run(RunConfig(model="quarter_car_2dof", road="flat", duration_s=0.01, actuator_delay_steps=50,
                                  controller="pid_seed"))


def test_the_summary_line_names_a_long_wait_for_the_first_answer(tmp_path):
    # steps/s is the loop's rate after the first answer; a wall time that holds a long wait for it says so
    base = outcome(tmp_path, [])
    quick = io.StringIO()
    print_outcome(base, file=quick)
    assert "first answer" not in quick.getvalue()
    slow = io.StringIO()
    late = dataclasses.replace(base, plant={**base.plant, "wall_s": 4.0, "first_answer_wait_s": 2.9,
                                            "stepping_s": 1.1, "steps_per_s": 90.0})
    print_outcome(late, file=slow)
    assert "in 4.00 s wall (90.0 steps/s, lockstep; the first answer came 2.9 s after the start)" in slow.getvalue()


# -- one domain rule for run, play and verify (ride_sim.ros.domains.choose_domain) -------------

@pytest.mark.parametrize("argv, env, expected", [
    ([], None, None),                               # a free one, reserved by the run
    ([], "9", 9),                                   # the exported ROS_DOMAIN_ID (was ignored by run)
    (["--domain-id", "5"], "9", 5),
])
def test_run_takes_the_domain_by_the_rule(capsys, monkeypatch, tmp_path, argv, env, expected):
    seen = []

    def fake_run(config, bag, **kw):
        seen.append(kw["domain_id"])
        raise cosim.RunInterrupted("stop here")

    if env is None:
        monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    else:
        monkeypatch.setenv("ROS_DOMAIN_ID", env)
    monkeypatch.setattr(cosim, "run", fake_run)
    main(["run", "-m", "quarter_car_2dof", "-r", "flat", "--duration", "0.5", "--bag", str(tmp_path / "b"), *argv])
    assert seen == [expected]
    out = capsys.readouterr().out
    assert (f"ROS domain {expected}" in out) == (expected is not None)


@pytest.mark.parametrize("argv, env, expected, words", [
    ([], None, 0, "the default"), ([], "9", 9, "from ROS_DOMAIN_ID"), (["--domain-id", "5"], "9", 5, "--domain-id"),
])
@pytest.mark.ros
def test_play_takes_the_domain_by_the_rule_and_says_which(capsys, monkeypatch, tmp_path, argv, env, expected, words):
    import ride_sim.ros.player as player

    seen = []
    monkeypatch.setattr(player, "play", lambda bag, **kw: seen.append(kw["domain_id"]) or 0)
    if env is None:
        monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    else:
        monkeypatch.setenv("ROS_DOMAIN_ID", env)
    bag = tmp_path / "bag"
    bag.mkdir()
    assert main(["play", str(bag), *argv]) == 0
    assert seen == [expected]
    assert f"play: ROS domain {expected} ({words}" in capsys.readouterr().out


def test_a_bad_ros_domain_id_is_one_line(capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("ROS_DOMAIN_ID", "lots")
    assert main(["run", "-m", "quarter_car_2dof", "-r", "flat", "--bag", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "ROS_DOMAIN_ID" in err and "lots" in err
    assert not (tmp_path / "b").exists()


# -- results where a user looks: a_w and comfort of every segment, events apart from faults ----

def test_normal_events_are_not_faults(tmp_path):
    base = outcome(tmp_path, [])
    events = ["command_source@1: commands taken from /controller", "sim_time_on_time@900: back",
              "watchdog_recovered@50: commands back"]
    faults = ["watchdog_tripped@40: no command for 3 steps", "command_rejected@7: wrong token"]
    out = io.StringIO()
    print_outcome(dataclasses.replace(base, plant={**base.plant, "faults": events[:1]}), file=out)
    assert "faults:" not in out.getvalue() and "  events: command_source@1: commands taken from" in out.getvalue()
    out = io.StringIO()
    print_outcome(dataclasses.replace(base, plant={**base.plant, "faults": faults + events}), file=out)
    lines = out.getvalue().splitlines()
    fault_line = next(line for line in lines if line.startswith("  faults: "))
    event_line = next(line for line in lines if line.startswith("  events: "))
    assert all(f in fault_line for f in faults) and not any(e in fault_line for e in events)
    assert all(e in event_line for e in events)


def test_the_events_are_the_plants_level_ok_kinds():
    from ride_sim.cli.run import split_faults
    from ride_sim.core.loop_records import EVENTS

    assert split_faults([f"{kind}@3: x" for kind in EVENTS]) == ([], [f"{kind}@3: x" for kind in EVENTS])
    assert split_faults(["road_missing@3: x"]) == (["road_missing@3: x"], [])


def _offline_run(calls):
    """cosim.run replaced by the offline engine's bag of the same configuration (no ROS)."""
    from ride_sim.app.offline_bag import write_offline_bag

    def run(config, bag, **kw):
        calls.append(kw)
        write_offline_bag(config, bag)
        summary = {"steps": config.n_steps, "wall_s": 0.1, "steps_per_s": 1.0,
                   "faults": ["command_source@1: commands taken from /controller"] if config.has_controller else []}
        return cosim.RunOutcome(bag, config, summary, {}, {}, bag.parent)

    return run


def test_compare_prints_a_w_and_comfort_writes_the_figure_and_the_next_command(capsys, monkeypatch, tmp_path):
    from ride_sim.analysis.metrics import comfort_reaction
    from ride_sim.analysis.report_run import analyse_bag
    from ride_sim.cli.run import COMPARISON_FIGURE

    calls = []
    monkeypatch.setattr(cosim, "run", _offline_run(calls))
    root = tmp_path / "bags" / "default"
    rc = main(["run", "-m", "quarter_car", "-r", "seed_sine_bump", "--duration", "1", "--bag", str(root),
               "--compare", "passive,skyhook", "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0 and len(calls) == 2
    assert "faults:" not in out and out.count("  events: command_source@1") == 1
    for name in ("passive", "skyhook"):
        block = out.split(f"running {name} ...", 1)[1].split("running", 1)[0]
        assert "ISO 2631-1: a_w" in block
        for s in analyse_bag(root / name).segments:  # each segment's a_w and class, as analyse gives them
            line = rf"^    {re.escape(s['label'])} +Wk a_w +{s['a_w']:.4g} m/s\^2 +{re.escape(comfort_reaction(s['a_w']))}$"
            assert re.search(line, block, re.M), (line, block)
    assert "Comparison: ISO 2631-1 weighted RMS a_w" in out
    figure = root / COMPARISON_FIGURE
    assert figure.stat().st_size > 5_000 and f"figure: {figure}" in out
    assert not [p for p in root.iterdir() if p.name.startswith(".")]  # no partial file left
    assert out.rstrip().splitlines()[-1].startswith(f"next: ride-sim analyse {root} --out ")
    # a second --compare into the folder does not replace the figure without --overwrite
    rc = main(["run", "-m", "quarter_car", "-r", "flat", "--duration", "1", "--bag", str(root),
               "--compare", "lqr,groundhook", "--quiet"])
    assert rc == 2 and "comfort.png' exists" in capsys.readouterr().err and len(calls) == 2


def test_a_single_run_prints_its_comfort_too(capsys, monkeypatch, tmp_path):
    monkeypatch.setattr(cosim, "run", _offline_run([]))
    assert main(["run", "-m", "quarter_car_2dof", "-r", "seed_sine_bump", "--duration", "0.5", "--bag",
                 str(tmp_path / "b"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "vehicle body  Wk a_w" in out and "figure:" not in out and "Comparison" not in out


# -- --params-file: the file is the base, the options given override it ------------------------

SHIPPED_PARAMS = Path(__file__).resolve().parents[3] / "config" / "run" / "default.yaml"


def _runs_seen(monkeypatch):
    """cosim.run replaced by one that records (config, bag, keyword arguments) and stops."""
    seen = []

    def fake_run(config, bag, **kw):
        seen.append((config, Path(bag), kw))
        raise cosim.RunInterrupted("stop here")

    monkeypatch.setattr(cosim, "run", fake_run)
    return seen


def _params_file(tmp_path, run=None, **nodes):
    """The shipped parameter file with ``run`` changed in '/**' and ``nodes`` in node sections."""
    data = yaml.safe_load(SHIPPED_PARAMS.read_text())
    data["/**"]["ros__parameters"].update(run or {})
    for node, values in nodes.items():
        data.setdefault(node, {"ros__parameters": {}})["ros__parameters"].update(values)
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_the_shipped_parameter_file_is_taken_as_its_header_says(capsys, monkeypatch, tmp_path):
    # the file's own header: ride-sim run --params-file config/run/default.yaml --bag ...
    seen = _runs_seen(monkeypatch)
    argv = ["run", "--params-file", str(SHIPPED_PARAMS), "--bag", str(tmp_path / "b"), "-q"]
    assert main(argv) == 1  # (the run stopped by the stand-in)
    assert capsys.readouterr().err.strip() == "ride-sim: error: run: stop here"
    (config, bag, kw), = seen
    shipped = yaml.safe_load(SHIPPED_PARAMS.read_text())["/**"]["ros__parameters"]
    assert config == RunConfig.from_mapping(shipped)  # every run parameter the file's
    assert bag == tmp_path / "b" and kw["storage"] == "mcap" and "recorder_parameters" not in kw


FILE_RUN = {"model": "quarter_car_2dof", "road": "flat", "controller": "skyhook", "rate_hz": 500.0,
            "duration_s": 2.0, "mode": "lockstep", "actuator_delay_steps": 2,
            "sensors": ["body.z.vel"], "road_seed": 7, "road_speed_m_s": 12.0,
            "clock_period_steps": 5, "sensor_seed": 3, "watchdog_timeout_s": 0.5,
            "tyre_lift_off": True}


@pytest.mark.parametrize("option, key, value", [
    ([], None, None),
    (["--model", "quarter_car"], "model", "quarter_car"),
    (["--road", "seed_sine_bump"], "road", "seed_sine_bump"),
    (["--controller", "lqr"], "controller", "lqr"),
    (["--rate", "2000"], "rate_hz", 2000.0),
    (["--duration", "0.5"], "duration_s", 0.5),
    (["--actuator-delay", "1"], "actuator_delay_steps", 1),
    (["--sensors", "body.z.acc,body.z.vel"], "sensors", ["body.z.acc", "body.z.vel"]),
    (["--seed", "1"], "road_seed", 1),
    (["--speed", "20"], "road_speed_m_s", 20.0),
    (["--clock-period", "10"], "clock_period_steps", 10),
    (["--sensor-seed", "9"], "sensor_seed", 9),
])
def test_an_option_given_overrides_the_file_and_one_not_given_does_not(monkeypatch, tmp_path,
                                                                        option, key, value):
    seen = _runs_seen(monkeypatch)
    path = _params_file(tmp_path, FILE_RUN)
    main(["run", "--params-file", str(path), "--bag", str(tmp_path / "b"), "-q", *option])
    (config, _, _), = seen
    expected = {**RunConfig().to_mapping(), **FILE_RUN}
    if key is not None:
        expected[key] = value
    assert config.to_mapping() == expected


def test_without_a_file_an_option_not_given_is_the_default(monkeypatch, tmp_path):
    seen = _runs_seen(monkeypatch)
    main(["run", "-m", "quarter_car", "-r", "flat", "--bag", str(tmp_path / "b"), "-q"])
    (config, _, _), = seen
    assert config == RunConfig(model="quarter_car", road="flat")


def test_sensors_option_is_what_the_plant_publishes_for_an_outside_controller(monkeypatch,
                                                                              tmp_path):
    from ride_controller import controller_for_run

    seen = _runs_seen(monkeypatch)
    main(["run", "-m", "quarter_car", "-r", "flat", "-c", "external", "--sensors", "body.z.vel",
          "--bag", str(tmp_path / "b"), "-q"])
    (config, _, _), = seen
    model = config.build_model()
    assert "body.z.vel" in config.sensor_names(model, controller_for_run(config, model))


def test_the_recorder_section_is_the_base_of_bag_storage_and_its_timing(monkeypatch, tmp_path):
    seen = _runs_seen(monkeypatch)
    recorder = {"bag": str(tmp_path / "from_file"), "storage": "sqlite3", "take_period_s": 0,
                "end_timeout_s": 5.0}
    path = _params_file(tmp_path, recorder=recorder, plant={"startup_timeout_s": 30.0})
    main(["run", "--params-file", str(path), "-q"])
    main(["run", "--params-file", str(path), "-q", "--bag", str(tmp_path / "given"),
          "--storage", "mcap"])
    (_, bag1, kw1), (_, bag2, kw2) = seen
    assert bag1 == tmp_path / "from_file" and kw1["storage"] == "sqlite3"
    assert kw1["recorder_parameters"] == {"take_period_s": 0.0, "end_timeout_s": 5.0}
    assert kw1["startup_timeout_s"] == 30.0
    assert bag2 == tmp_path / "given" and kw2["storage"] == "mcap"


def _section(name, **params):
    return {name: {"ros__parameters": params}}


@pytest.mark.parametrize("edit, words", [
    (_section("plantt", road_node="/road"), ["plantt", "unknown section"]),
    (_section("recorder", bagg="x"), ["recorder.bagg", "did you mean 'bag'"]),
    (_section("plant", model="half_car"), ["plant.model", "'/**'"]),
    (_section("plant", startup_timeout_s="soon"), ["plant.startup_timeout_s", "expected a double"]),
    (_section("recorder", topics=["/clock"]), ["recorder.topics", "ride-sim run sets this"]),
    (_section("plant", road_node=""), ["plant.road_node", "ride-sim run sets this"]),
    ({"road": "nothing"}, ["road", "ros__parameters"]),
    (_section("/**", modle="half_car"), ["modle", "unknown key"]),
    (_section("/**", rate_hz="fast"), ["rate_hz", "fast"]),
])
def test_a_bad_parameter_file_is_one_line_naming_the_key(capsys, monkeypatch, tmp_path, edit,
                                                          words):
    seen = _runs_seen(monkeypatch)
    data = yaml.safe_load(SHIPPED_PARAMS.read_text())
    for section, body in edit.items():
        if isinstance(body, dict) and section in data:
            data[section]["ros__parameters"].update(body["ros__parameters"])
        else:
            data[section] = body
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    assert main(["run", "--params-file", str(path), "--bag", str(tmp_path / "b"), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(path) in err and all(w in err for w in words), err
    assert not seen and not (tmp_path / "b").exists()


@pytest.mark.parametrize("argv, words", [
    (["--sensors", "body.z.vel,,seat.z.acc"], ["--sensors", "NAME[,NAME...]"]),
    (["--sensors", "body.z.vell"], ["body.z.vell"]),
    ([], ["--bag", "required"]),
])
def test_bad_sensors_and_no_bag_are_one_line(capsys, monkeypatch, tmp_path, argv, words):
    seen = _runs_seen(monkeypatch)
    bag = [] if not argv else ["--bag", str(tmp_path / "b")]
    try:
        code = main(["run", "-m", "quarter_car", "-r", "flat", "-q", *bag, *argv])
    except SystemExit as exc:  # argparse refused the value
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err
    assert not seen and not (tmp_path / "b").exists()
