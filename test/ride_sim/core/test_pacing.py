"""ride_sim.core.pacing: the realtime schedule and its figures, with made-up wall times."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ride_sim.core.pacing import DRIFT_REPORT_PERIODS, RealtimePacer, percentile

RATE = 100.0
PERIOD = 1.0 / RATE


def test_step_k_is_due_k_minus_one_periods_after_the_start():
    pacer = RealtimePacer(RATE, "catch_up")
    assert not pacer.running
    pacer.start(10.0)
    assert pacer.running
    for k in (1, 2, 50):
        assert pacer.deadline(k) == pytest.approx(10.0 + (k - 1) * PERIOD)


def test_only_a_step_more_than_a_period_late_is_a_miss_and_without_skip_no_deadline_is_dropped():
    pacer = RealtimePacer(RATE, "catch_up")
    pacer.start(0.0)
    assert pacer.begin_step(1, 0.5 * PERIOD) == pytest.approx(0.5 * PERIOD)
    pacer.begin_step(2, pacer.deadline(2) + 3.5 * PERIOD)
    assert pacer.deadline_misses == 1 and pacer.ticks_skipped == 0
    assert pacer.deadline(3) == pytest.approx(2 * PERIOD)  # still due on the original grid


def test_skip_drops_the_deadlines_a_late_step_passed():
    pacer = RealtimePacer(RATE, "skip")
    pacer.start(0.0)
    late_by = 3.5 * PERIOD
    pacer.begin_step(1, late_by)
    assert pacer.deadline_misses == 1 and pacer.ticks_skipped == 3
    # the schedule moved by the dropped ticks: step 2 is due 1 + 3 periods after the start
    assert pacer.deadline(2) == pytest.approx(4 * PERIOD)


def test_latency_is_from_the_measurement_to_its_answer_and_unanswered_ones_are_forgotten():
    pacer = RealtimePacer(RATE, "skip")
    pacer.measurement_sent(0, 1.0)
    pacer.answer_taken(0, 1.004)
    pacer.answer_taken(0, 1.009)  # a second answer to the same measurement: no second sample
    pacer.answer_taken(7, 2.0)  # never sent
    assert pacer.latencies_s == [pytest.approx(0.004)]
    for k in range(1, int(RATE) + 5):
        pacer.measurement_sent(k, float(k))
    pacer.answer_taken(1, 100.0)  # more than a second of measurements later: forgotten
    assert len(pacer.latencies_s) == 1


def test_drift_is_reported_when_it_passes_the_limit_and_when_it_is_back_at_most_once_a_second():
    pacer = RealtimePacer(RATE, "skip")
    limit = DRIFT_REPORT_PERIODS * PERIOD
    assert pacer.track_drift(1, 1 * PERIOD) is None  # on time
    kind, detail = pacer.track_drift(2, 2 * PERIOD + 2 * limit)
    assert kind == "sim_time_behind" and "behind wall time at step 2" in detail
    assert pacer.track_drift(3, 3 * PERIOD) is None  # back, but within a second of the last report
    assert pacer.track_drift(2 + int(RATE), (2 + RATE) * PERIOD)[0] == "sim_time_on_time"
    assert pacer.drift_max_s == pytest.approx(2 * limit)
    assert pacer.drift_s == pytest.approx(0.0, abs=1e-12)


def test_figures_are_in_milliseconds_and_fractions_of_the_steps():
    pacer = RealtimePacer(RATE, "skip")
    pacer.start(0.0)
    for k, late in ((1, 0.001), (2, 0.002), (3, 0.003)):
        pacer.begin_step(k, pacer.deadline(k) + late)
    pacer.command_missing()
    f = pacer.figures(steps=4)
    assert f["tick_lateness_ms_p50"] == pytest.approx(2.0) and f[
        "tick_lateness_ms_max"
    ] == pytest.approx(3.0)
    assert f["commands_not_in_time"] == 1 and f["commands_not_in_time_fraction"] == 0.25
    assert (
        f["deadline_misses"] == 0 and f["latency_samples"] == 0 and math.isnan(f["latency_ms_p50"])
    )
    assert f["overrun_policy"] == "skip"


def test_percentile_of_nothing_is_nan():
    assert math.isnan(percentile([], 50))
    assert percentile(np.array([1.0, 3.0]), 50) == 2.0
