"""ride_sim.core.loop_records: the fault log and its once-a-second throttle."""

from __future__ import annotations

from ride_sim.core.loop_records import FaultLog, LoopCounters


def test_records_go_to_the_counters_and_a_throttled_key_is_kept_once_per_second_of_sim_time():
    counters = LoopCounters()
    log = FaultLog(counters, rate_hz=10.0)
    log.record(4, "road_missing", "gap")
    assert [(f.step, f.kind, f.detail) for f in counters.faults] == [(4, "road_missing", "gap")]
    assert log.due("a", 0) and not log.due("a", 9) and log.due("a", 10)
    assert log.due("b", 9)  # keys are throttled apart
    assert not log.due("a", 19) and log.due("a", 20)
