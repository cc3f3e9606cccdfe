"""ride_sim.bagio.recording: messages written to a bag at their stamps, counted (no ROS)."""

from __future__ import annotations

from bag_messages import JS, cdr, joint_state  # noqa: E402

from ride_sim.bagio import BagReader, BagWriter
from ride_sim.bagio.recording import Recording


def test_messages_are_written_at_their_header_stamp_or_the_receive_time_and_counted(tmp_path):
    errors, last_rx = [], {}
    rec = Recording(
        BagWriter(tmp_path / "bag", "mcap"),
        receive_ns=lambda: 777,
        on_error=lambda e, w: errors.append(w),
        last_rx=last_rx,
    )
    watched = []
    stamped = rec.add_topic("/js", JS, None, header=True, watch=watched.append)
    received = rec.add_topic("/plain", JS, None, header=False)
    first, second = cdr(joint_state(1500)), cdr(joint_state(2000))
    stamped(first)
    stamped(second)
    received(first)
    assert rec.counts == {"/js": 2, "/plain": 1} and rec.total == 3 and rec.recorded("/js") == 2
    assert rec.recorded("/other") is None
    assert (
        rec.newest_stamp_ns == 2_000_000_000
        and watched == [first, second]
        and set(last_rx) == {"/js", "/plain"}
    )
    rec.stop()
    stamped(first)  # stopped: nothing more is written
    assert rec.counts["/js"] == 2
    rec.bag.close()
    assert rec.finalised and rec.readable and not errors
    with BagReader(tmp_path / "bag") as bag:
        stamps = {t: [m.timestamp_ns for m in bag.messages([t])] for t in ("/js", "/plain")}
    assert stamps == {"/js": [1_500_000_000, 2_000_000_000], "/plain": [777]}


def test_a_negative_stamp_is_written_at_zero_and_counted(tmp_path):
    rec = Recording(
        BagWriter(tmp_path / "bag", "mcap"),
        receive_ns=lambda: 0,
        on_error=lambda e, w: None,
        last_rx={},
    )
    write = rec.add_topic("/js", JS, None, header=True)
    write(cdr(joint_state(-5000)))
    assert rec.clamped_stamps == 1 and rec.newest_stamp_ns == 0
    rec.bag.close()


def test_a_failed_write_is_reported_and_not_counted(tmp_path):
    class Failing(BagWriter):
        def write(self, *args, **kwargs):
            raise OSError("disk full")

    errors = []
    rec = Recording(
        Failing(tmp_path / "bag", "mcap"),
        receive_ns=lambda: 0,
        on_error=lambda exc, what: errors.append((str(exc), what)),
        last_rx={},
    )
    rec.add_topic("/js", JS, None, header=True)(cdr(joint_state(1)))
    assert errors == [("disk full", "writing /js")] and rec.counts == {"/js": 0}
    rec.bag.close()
