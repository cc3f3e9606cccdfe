"""The command-line side of ``ride-sim run`` (ride_sim.cli.run): messages that say what is wrong.

No node is started: ``cosim.run`` is replaced where a run would start.
"""

from __future__ import annotations

import dataclasses
import io

import pytest

import ride_sim.cosim as cosim
from ride_sim import console
from ride_sim.cli import main
from ride_sim.cli.run import bag_name, compare_list, print_outcome
from ride_sim.runconfig import RunConfig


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
    err = capsys.readouterr().err
    assert (f"ROS domain {expected}" in err) == (expected is not None)


@pytest.mark.parametrize("argv, env, expected, words", [
    ([], None, 0, "the default"), ([], "9", 9, "from ROS_DOMAIN_ID"), (["--domain-id", "5"], "9", 5, "--domain-id"),
])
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
    assert f"play: ROS domain {expected} ({words}" in capsys.readouterr().err


def test_a_bad_ros_domain_id_is_one_line(capsys, monkeypatch, tmp_path):
    monkeypatch.setenv("ROS_DOMAIN_ID", "lots")
    assert main(["run", "-m", "quarter_car_2dof", "-r", "flat", "--bag", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "ROS_DOMAIN_ID" in err and "lots" in err
    assert not (tmp_path / "b").exists()
