"""Faults of a realtime run with the real node processes: a stopped recorder never holds the
wall-clock loop back, one stopped for a few seconds loses nothing, and a stopped road is
reported, by the run and by ``analyse`` of its bag."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest
from rosbags.highlevel import AnyReader

from ride_sim.app import cosim
from ride_sim.analysis.rundata import load_run
from ride_sim.core.runconfig import RunConfig
from ride_sim.ros.domains import FASTDDS_PROFILE_ENV
from ride_sim.wire.topics import TOPICS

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


#: The per-step topics, read best effort by the recorder in realtime (ride_sim.ros.qos.recorder_qos),
#: and the others, read reliably: nothing of those may be lost
PER_STEP = tuple(t.name for t in TOPICS if t.per_step)
RELIABLE_IN_REALTIME = tuple(t.name for t in TOPICS if not t.per_step)


def lost_fraction(outcome, topics) -> float:
    """The largest share of a topic's published messages that the bag lacks, over ``topics``."""
    return max((1 - outcome.recorded.get(t, 0) / outcome.published[t] for t in topics if outcome.published.get(t)),
               default=0.0)


def stamps_in_bag(bag, topics, after_s: float) -> dict[str, set[int]]:
    """{topic: the distinct header stamps, ns, the bag holds from sim time ``after_s`` on}."""
    found: dict[str, set[int]] = {t: set() for t in topics}
    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic in found]
        for connection, stamp_ns, _ in reader.messages(connections=connections, start=int(after_s * 1e9)):
            found[connection.topic].add(stamp_ns)
    return found


@pytest.mark.slow  # a 14 s realtime run
def test_a_recorder_stopped_for_10_s_never_holds_the_realtime_loop_and_records_on_after_it(tmp_path):
    # a 0.25 s watchdog: a command a few periods late on a busy machine (the recorder takes a 10 s
    # backlog when it resumes, on two cores) is not what this test is about; a loop held back by
    # the recorder (seconds, as before the fix) trips it
    config = RunConfig(controller="pid_seed", duration_s=14.0, mode="realtime", watchdog_timeout_s=0.25)
    record: dict = {}
    outcome = cosim.run(config, tmp_path / "bag", progress=False, log_dir=tmp_path / "logs",
                        on_started=stop_for("recorder", 10.0, 1.0, record))
    assert "resumed" in record, "the recorder was never stopped"
    p = outcome.plant
    assert p["steps"] == config.n_steps
    assert p["road_held_steps"] == 0
    assert p["failsafe_steps"] == 0
    # the stall is a problem of the run, and ``ride-sim run`` exits 1 on it
    assert not outcome.complete
    assert any("the recorder did not run for" in problem for problem in outcome.problems), outcome.problems
    # analyse of the bag says so too
    run = load_run(outcome.bag)
    assert any("the recorder did not run for" in problem for problem in run.problems), run.problems
    # the recorder's transport profile (config/dds/fastdds_ride_sim_recorder.xml) takes it for
    # dead only after 15 s without a take: after a 10 s stop the recording goes on (with a 5 s
    # watchdog nothing after the stop reached the bag, reliable topics included). The reliable
    # topics are complete; what the best-effort per-step topics lost is reported, and every
    # measurement of the run's last second is in the bag (measured losses: bench/DESIGN_NOTES.md,
    # "Transport queues and a reader that is not scheduled")
    assert lost_fraction(outcome, RELIABLE_IN_REALTIME) == 0, outcome.short
    for topic in outcome.short:
        assert any(problem.startswith(f"{topic}: ") for problem in run.problems), run.problems
    last_second = stamps_in_bag(outcome.bag, PER_STEP, after_s=config.duration_s - 1.0)
    assert len(last_second["/ride_sim/sensors"]) == config.rate_hz  # the plant measures every step
    # the controller answers the newest measurement, so it skips a step now and then (about 1 %)
    assert len(last_second["/ride_sim/actuator/commands"]) >= 0.9 * config.rate_hz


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
    # ride_sim's profile (config/dds/fastdds_ride_sim_recorder.xml, bench/DESIGN_NOTES.md "Transport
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
        # nothing lost on a quiet machine; under load (two busy loops beside a second run) a few
        # samples can be lost while the recorder takes its backlog (2 of 6,000 seen), never 3 s
        assert lost_fraction(outcome, RELIABLE_IN_REALTIME) == 0, outcome.short
        assert lost_fraction(outcome, PER_STEP) < 0.01, outcome.short
    else:
        # 3,000 sensor messages were sent while it was stopped
        assert outcome.recorded[sensors] < published - 100, outcome.short
