"""ride_controller.measurements: which measurements the controller node answers, message by message."""

from __future__ import annotations

import numpy as np
import pytest

from ride_controller.measurements import (REJECT_MALFORMED, REJECT_STAMP, REJECT_TOKEN, MeasurementGate)
from ride_sim.wire.cdr import JointStateDecoder, JointStateEncoder
from ride_sim.core.simtime import stamp_ns

RATE = 1000.0
SIGNALS = ["body.z.acc", "body.z.vel", "wheel.z.pos"]
TOKEN = "0123456789abcdef"


def gate(n_steps: int = 100) -> MeasurementGate:
    return MeasurementGate(signals=SIGNALS, needed=["wheel.z.pos", "body.z.vel"], rate_hz=RATE, n_steps=n_steps)


def message(step: int | None = None, values=(1.0, 2.0, 3.0), names=SIGNALS, token=TOKEN, ns: int | None = None):
    """(raw bytes, decoded) of a measurement as the plant sends it."""
    raw = JointStateEncoder(list(names), ("position",), frame_id=token).encode(
        stamp_ns(step, RATE) if ns is None else ns, np.asarray(values, dtype=float))
    return raw, JointStateDecoder().decode(raw)


def check(g: MeasurementGate, raw, msg):
    return g.check(raw, msg.stamp_ns, msg.names, msg.position, msg.frame_id)


def answer(g: MeasurementGate, step: int, **kwargs):
    raw, msg = message(step, **kwargs)
    index = check(g, raw, msg)
    assert isinstance(index, np.ndarray), index
    g.accept(raw, msg.stamp_ns, msg.frame_id)
    return index, msg


def test_a_valid_measurement_gives_the_needed_signals_in_the_controllers_order():
    g = gate()
    index, msg = answer(g, 0, values=(10.0, 20.0, 30.0))
    np.testing.assert_array_equal(msg.position[index], [30.0, 20.0])
    # any order of the run's signals: still by name
    index, msg = answer(g, 1, names=list(reversed(SIGNALS)), values=(30.0, 20.0, 10.0))
    np.testing.assert_array_equal(msg.position[index], [30.0, 20.0])
    assert g.answered_ns == stamp_ns(1, RATE) and g.rejected == 0


def test_the_token_of_the_first_answered_measurement_is_the_runs():
    g = gate()
    raw, msg = message(0, token="f" * 16)
    assert isinstance(check(g, raw, msg), np.ndarray)  # before any answer: the source decides (the node)
    answer(g, 0)
    assert g.token == TOKEN
    raw, msg = message(1, token="f" * 16)
    reason, detail = check(g, raw, msg)
    assert reason == REJECT_TOKEN and "ffff" in detail


@pytest.mark.parametrize("ns, why", [(stamp_ns(3, RATE) + 1, "off the step grid"), (-1_000_000, "off the step grid"),
                                     (stamp_ns(100, RATE), "beyond the run's last step 99")])
def test_a_stamp_that_is_no_step_of_the_run_is_rejected(ns, why):
    g = gate()
    raw, msg = message(ns=ns)
    reason, detail = check(g, raw, msg)
    assert reason == REJECT_STAMP and why in detail


def test_stamps_move_forward_and_only_a_byte_identical_repeat_is_answered_again():
    g = gate()
    answer(g, 5, values=(1.0, 2.0, 3.0))
    raw, msg = message(5, values=(1.0, 2.0, 3.0))  # the plant's re-send: the same bytes
    assert isinstance(check(g, raw, msg), np.ndarray) and g.is_repeat(msg.stamp_ns)
    raw, msg = message(5, values=(1.0, 2.0, 3.5))  # the same stamp, another measurement: a forgery
    reason, detail = check(g, raw, msg)
    assert reason == REJECT_STAMP and "a second, different measurement for step 5" in detail
    raw, msg = message(4)  # older than the last answered
    reason, detail = check(g, raw, msg)
    assert reason == REJECT_STAMP and "older than step 5" in detail
    raw, msg = message(7)  # a step skipped (realtime keeps only the newest): forward is enough
    assert isinstance(check(g, raw, msg), np.ndarray) and not g.is_repeat(msg.stamp_ns)


@pytest.mark.parametrize("names, values, why", [
    (["body.z.acc", "body.z.vel", "nonsense"], (1.0, 2.0, 3.0), "unknown signal 'nonsense'"),
    (["body.z.vel", "body.z.vel", "wheel.z.pos"], (1.0, 2.0, 3.0), "named twice"),
    (["body.z.acc", "body.z.vel"], (1.0, 2.0), "the controller's signal 'wheel.z.pos' is missing"),
    (SIGNALS, (1.0, float("nan"), 3.0), "non-finite"),
    (SIGNALS, (1.0, 2.0, float("inf")), "non-finite"),
])
def test_names_and_values_that_are_not_the_runs_signals_are_malformed(names, values, why):
    g = gate()
    raw, msg = message(0, names=names, values=values)
    reason, detail = check(g, raw, msg)
    assert reason == REJECT_MALFORMED and why in detail


def test_a_count_of_values_other_than_of_names_is_malformed():
    g = gate()
    raw, msg = message(0)
    reason, detail = g.check(raw, msg.stamp_ns, msg.names, msg.position[:2], msg.frame_id)
    assert reason == REJECT_MALFORMED and "2 values for 3 signal names" in detail


def test_a_rejected_measurement_changes_nothing_but_the_counts():
    g = gate()
    answer(g, 2)
    before = (g.token, g.answered_ns)
    for raw, msg in (message(3, token="x"), message(3, names=["a", "b", "c"]), message(ns=1)):
        assert isinstance(check(g, raw, msg), tuple)
    assert (g.token, g.answered_ns) == before
    assert g.count(REJECT_STAMP) == 1 and g.count(REJECT_STAMP) == 2 and g.count(REJECT_TOKEN) == 1
    assert g.rejected_by_reason == {REJECT_STAMP: 2, REJECT_TOKEN: 1} and g.rejected == 3
    answer(g, 3)  # the real next one is still answered


def test_the_last_measurement_of_the_run_ends_it():
    g = gate(n_steps=3)
    for k in range(2):
        answer(g, k)
        assert not g.run_answered
    answer(g, 2)
    assert g.run_answered

