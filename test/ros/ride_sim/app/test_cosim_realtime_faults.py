"""Faults of a realtime run with the real node processes: a stopped recorder never holds the
wall-clock loop back, one stopped for a few seconds loses nothing, and a stopped road is
reported, by the run and by ``analyse`` of its bag."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from ride_sim.app import cosim
from ride_sim.analysis.rundata import load_run
from ride_sim.core.runconfig import RunConfig
from ride_sim.ros.domains import FASTDDS_PROFILE_ENV

pytestmark = pytest.mark.ros


def stop_for(name: str, seconds: float, after_s: float, record: dict):
    """An on_started hook: once the plant has taken its first command (its log says so), wait
    ``after_s``, then SIGSTOP node ``name`` for ``seconds`` and SIGCONT it."""
    def hook(group):
        def act():
            end = time.monotonic() + 300
            while "command_source" not in group["plant"].stderr_tail() and time.monotonic() < end:
                time.sleep(0.02)
            time.sleep(after_s)
            group[name].send_signal(signal.SIGSTOP)
            record["stopped"] = time.monotonic()
            try:
                time.sleep(seconds)
            finally:
                group[name].send_signal(signal.SIGCONT)
                record["resumed"] = time.monotonic()
        threading.Thread(target=act, daemon=True).start()
    return hook


@pytest.mark.slow  # a 14 s realtime run
def test_a_recorder_stopped_for_10_s_never_holds_the_realtime_loop_and_is_reported(tmp_path):
    # a 50 ms watchdog: a command a few periods late on a busy machine is not what this test is
    # about; a loop held back by the recorder (seconds, as before the fix) would trip it
    config = RunConfig(controller="pid_seed", duration_s=14.0, mode="realtime", watchdog_timeout_s=0.05)
    record: dict = {}
    outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                        on_started=stop_for("recorder", 10.0, 1.0, record))
    assert "resumed" in record, "the recorder was never stopped"
    p = outcome.plant
    assert p["steps"] == config.n_steps
    assert p["road_held_steps"] == 0
    assert p["failsafe_steps"] == 0
    # the stall is a problem of the run (the messages sent meanwhile are lost: the per-step topics
    # are read best effort in realtime), and ``ride-sim run`` exits 1 on it
    assert not outcome.complete
    assert any("the recorder did not run for" in problem for problem in outcome.problems), outcome.problems
    # analyse of the bag says so too
    run = load_run(outcome.bag)
    assert any("the recorder did not run for" in problem for problem in run.problems), run.problems
    lost = {topic for topic, (n, got) in outcome.short.items() if got < n}
    assert lost <= {"/ride_sim/sensors", "/ride_sim/actuator/commands"}, outcome.short
    for topic in lost & {"/ride_sim/sensors"}:
        assert any(problem.startswith(f"{topic}: ") for problem in run.problems), run.problems


def test_a_road_stopped_in_a_realtime_run_is_a_problem_of_the_run_and_of_its_bag(tmp_path):
    config = RunConfig(controller="pid_seed", duration_s=6.0, mode="realtime", watchdog_timeout_s=0.05)
    record: dict = {}
    outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                        on_started=stop_for("road", 2.0, 1.0, record))
    assert "resumed" in record, "the road was never stopped"
    p = outcome.plant
    assert p["steps"] == config.n_steps
    # 2 s stopped, 0.2 s of samples ahead (road_ahead_samples): well over a second held
    assert p["road_held_steps"] > config.rate_hz
    assert not outcome.complete
    assert any("steps ran on a held road sample" in problem for problem in outcome.problems), outcome.problems
    run = load_run(outcome.bag)
    assert any(f"{p['road_held_steps']} steps ran on a held road sample" in problem for problem in run.problems), \
        run.problems


@pytest.mark.parametrize("profile", ["shipped", "fastdds-defaults"])
def test_a_recorder_not_scheduled_for_3_s_loses_nothing_with_ride_sims_transport_profile(
        tmp_path, monkeypatch, profile):
    # the recorder reads the per-step topics best effort in realtime: what overflows its queues in
    # the transport is lost. Fast DDS's shared-memory defaults (512 KiB writer segments, a port
    # watchdog that drops the queue of a reader silent for 1 s) lose seconds of a 1 kHz run;
    # ride_sim's profile (config/dds/fastdds_ride_sim.xml, bench/DESIGN_NOTES.md "Transport
    # queues and a reader that is not scheduled") keeps them. The defaults run is the control: it
    # shows the stop is long enough to lose messages without the profile.
    if profile != "shipped":
        monkeypatch.setenv(FASTDDS_PROFILE_ENV, "")
    config = RunConfig(controller="pid_seed", duration_s=6.0, mode="realtime", watchdog_timeout_s=0.05,
                       **({"realtime_priority": 0} if "PYTEST_XDIST_WORKER" in os.environ else {}))
    record: dict = {}
    outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                        on_started=stop_for("recorder", 3.0, 1.0, record))
    assert "resumed" in record, "the recorder was never stopped"
    assert outcome.plant["steps"] == config.n_steps
    sensors = "/ride_sim/sensors"
    # a measurement whose answer is overdue is sent again (the plant's re-send), so a loaded machine
    # publishes more than one a step; the recorder must hold every one that was published
    published = outcome.published[sensors]
    assert published >= config.n_steps
    if profile == "shipped":
        assert not outcome.short, outcome.short
        assert outcome.recorded[sensors] == published
    else:
        # 3,000 sensor messages were sent while it was stopped
        assert outcome.recorded[sensors] < published - 100, outcome.short
