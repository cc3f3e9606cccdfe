"""Forged measurements beside a live run (issue 30, item 4): the controller node answers only the
plant's, counts the rest, and lives on (real node processes; the forger is test/ros_stand_ins.py's
``forge-sensors``, up in the run's domain before the run starts)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from ride_sim.app import cosim
from ride_sim.wire import topics as itf
from ride_sim.analysis.rundata import load_run
from ride_sim.bagio import BagReader
from ride_sim.core.comparison import max_relative_error
from ride_sim.core.engine import simulate
from ride_sim.ros.domains import isolated_ros_env, reserve_domain
from ride_sim.core.runconfig import RunConfig
from ride_sim.core.simtime import step_of
from timing import LOCKSTEP_WATCHDOG_S
from ride_road import road_for_run
from ride_controller import controller_for_run

pytestmark = pytest.mark.ros

STAND_INS = Path(__file__).resolve().parents[3] / "ros_stand_ins.py"


@contextmanager
def forger(*args, realtime: bool = False):
    """A domain with the forger up in it: yields (domain id, a function that returns the forger's
    last line once the run is over)."""
    with reserve_domain() as lease:
        argv = [sys.executable, str(STAND_INS), "forge-sensors", *map(str, args), "--ros-args"]
        if realtime and shutil.which("chrt") and os.geteuid() == 0:
            argv = ["chrt", "-f", "49", *argv]  # beside SCHED_FIFO nodes, as a real controller would be
        proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=isolated_ros_env(domain_id=lease.domain_id))

        def result() -> dict:
            out, err = proc.communicate(timeout=60)
            lines = [line for line in out.splitlines() if line.startswith("{")]
            assert proc.returncode == 0 and lines, err
            return json.loads(lines[-1])

        try:
            assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
            yield lease.domain_id, result
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate(timeout=30)


def lockstep_config() -> RunConfig:
    # 10 s of sim time: the bump (0.5 s on) is in, and seconds of wall time, so that the forger,
    # which the run does not wait for, has matched the controller well before the end even on a
    # loaded machine (a shorter run was over before that: bench/DESIGN_NOTES.md, "Timings and
    # incidents behind the tests' margins")
    return RunConfig(model="quarter_car", road="seed_sine_bump", controller="pid_seed", duration_s=10.0,
                     watchdog_timeout_s=LOCKSTEP_WATCHDOG_S)


def run_with_forger(tmp_path, config: RunConfig, *forger_args):
    with forger(*forger_args, "--rate", config.rate_hz, realtime=config.mode == "realtime") as (domain, result):
        outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs", domain_id=domain)
        forged = result()
    return outcome, forged, load_run(outcome.bag)


def controller_summary(run) -> dict:
    summaries = [d["values"] for d in run.diagnostics if d["name"] == "ride_sim/controller/summary"]
    assert len(summaries) == 1
    return summaries[0]


def assert_equals_offline(config: RunConfig, run) -> None:
    model = config.build_model()
    expected = simulate(model, road_for_run(config), controller_for_run(config, model), duration_s=config.duration_s,
                        rate_hz=config.rate_hz)
    recorded = np.column_stack([run.output(n) for n in model.output_names])
    assert max_relative_error(model, recorded, expected.outputs) < 1e-9
    assert np.abs(run.output("actuator.suspension.force")).max() > 1.0  # the controller acted


def assert_survived(outcome, run, reasons: set[str]) -> dict:
    """The controller lived to the end, and it counted (and recorded the first of) each reason."""
    # the recorder records the wire, the forger's messages too: more on the sensor topic than the
    # plant published is the only problem of the run (a controller that died would be one)
    lost = {topic: counts for topic, counts in outcome.short.items() if counts[1] < counts[0]}
    assert not lost, lost
    surplus = f"{itf.SENSORS.name}: published {outcome.published[itf.SENSORS.name]}, recorded"
    assert [p for p in outcome.problems if not p.startswith(surplus)] == [], outcome.problems
    assert outcome.plant["steps"] == outcome.config.n_steps and outcome.plant["failsafe_steps"] == 0
    summary = controller_summary(run)
    assert summary["error"] == "" and summary["sensor_source"] == "/plant"
    by_reason = summary["measurements_rejected_by_reason"]
    assert set(by_reason) == reasons, by_reason
    assert summary["measurements_rejected"] == sum(by_reason.values())
    recorded = {d["values"]["reason"] for d in run.diagnostics if d["message"] == "measurement_rejected"}
    assert recorded == reasons
    return summary


#: forgeries enough to have tried many steps of the run, on however busy a machine
MIN_FORGED = 100


def test_forged_next_step_measurements_with_the_runs_token_never_become_a_command(tmp_path):
    # the attack of the issue: for every measurement k, a forged one for k + 1 with the live token.
    # It reaches the controller before the plant's k + 1 (not the plant's publisher: source) or
    # after it (a second, different measurement for an answered step: stamp); neither is answered
    config = lockstep_config()
    outcome, forged, run = run_with_forger(tmp_path, config)
    # (how many it forged depends on the machine: a best-effort reader on a loaded one sees fewer)
    assert forged["forged"] >= MIN_FORGED, forged
    summary = controller_summary(run)
    rejected = summary["measurements_rejected_by_reason"]
    assert set(rejected) <= {"source", "stamp"} and sum(rejected.values()) > 0, rejected
    assert_survived(outcome, run, set(rejected))
    assert_equals_offline(config, run)
    assert outcome.plant["commands_rejected"] == 0  # no command of a forged step was even offered


def test_forged_measurements_with_a_foreign_token_are_rejected_by_token(tmp_path):
    config = lockstep_config()
    outcome, forged, run = run_with_forger(tmp_path, config, "--token", "foreign")
    # (how many it forged depends on the machine: a best-effort reader on a loaded one sees fewer)
    assert forged["forged"] >= MIN_FORGED, forged
    rejected = controller_summary(run)["measurements_rejected_by_reason"]
    # (one that came before the plant's first measurement, when the token was not known yet, is
    # rejected as not the plant's)
    assert rejected.get("token", 0) > 0 and set(rejected) <= {"token", "source"}, rejected
    assert_survived(outcome, run, set(rejected))
    assert_equals_offline(config, run)


def test_one_measurement_with_an_unknown_signal_does_not_end_the_controller(tmp_path):
    # the signal the controller reads renamed: it used to end the node (the rest of the run fail-safe)
    config = lockstep_config()
    outcome, forged, run = run_with_forger(tmp_path, config, "--rename", "body.z.vel", "--at", 300)
    assert forged["forged"] == 1, forged
    summary = assert_survived(outcome, run, {"malformed"})
    assert summary["measurements_rejected_by_reason"] == {"malformed": 1}
    detail = next(d["values"]["detail"] for d in run.diagnostics if d["message"] == "measurement_rejected")
    # the sender by name, or by GID while the ROS graph does not name its node yet (a single message
    # can come before the graph shows the forger's node: the controller does not wait for it)
    assert "unknown signal 'forged.signal'" in detail and ("/forger" in detail or "an unknown node (gid " in detail)
    assert "measurement rejected (malformed): unknown signal 'forged.signal'" in \
        (tmp_path / "logs" / "controller.stderr.log").read_text()
    assert_equals_offline(config, run)


def test_in_realtime_a_forger_acts_on_no_step(tmp_path):
    # What the machine's load does not change: every command the controller sent (the plant took
    # them all, from /controller) is the control law evaluated on the plant's own measurements,
    # in the order it answered them. The plant's measurement of step k is its outputs of step k
    # (ideal sensors, delay 1), so replaying those through the controller library offline must
    # give every recorded command to rounding; one answer to a forged measurement would not.
    config = RunConfig(model="quarter_car", road="seed_sine_bump", controller="pid_seed", duration_s=3.0,
                       mode="realtime", **({"realtime_priority": 0} if "PYTEST_XDIST_WORKER" in os.environ else {}))
    outcome, forged, run = run_with_forger(tmp_path, config, "--every", 4)
    assert forged["forged"] > 0, forged
    p = outcome.plant
    assert p["steps"] == config.n_steps and p["command_source"] == "/controller" and p["commands_rejected"] == 0
    summary = controller_summary(run)
    assert summary["error"] == "" and summary["measurements_rejected"] > 0
    model = config.build_model()
    controller = controller_for_run(config, model)
    with BagReader(outcome.bag) as bag:
        commands = [(m.data.header.stamp.sec * 10**9 + m.data.header.stamp.nanosec, m.data.header.frame_id,
                     np.array(m.data.name), np.array(m.data.effort))
                    for m in bag.messages([itf.COMMANDS.name], raw=False)]
    assert len(commands) == summary["counts"][itf.COMMANDS.name] > 0
    token = run.document["run_token"]
    measured = np.column_stack([run.output(n) for n in controller.sensor_names])  # row k: measurement k
    controller.reset()
    answered = None
    for stamp, frame_id, names, effort in commands:
        assert frame_id == token and list(names) == list(controller.actuator_names)
        if stamp != answered:  # a repeated stamp is the same answer sent again (checked below)
            answered = stamp
            expected = np.asarray(controller.update(measured[step_of(stamp, config.rate_hz)]), dtype=float)
        np.testing.assert_allclose(effort, expected, rtol=0, atol=1e-9)
    assert len({c[0] for c in commands}) == len(commands) - summary["answers_resent"]
