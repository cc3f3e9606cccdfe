"""ride_sim.core.stall_watch: gaps between periodic checks, placed after the stamp before."""

from __future__ import annotations

from ride_sim.core.stall_watch import StallWatch


def test_only_gaps_of_the_report_length_are_stalls_and_the_first_check_only_starts_the_watch():
    watch = StallWatch(report_s=2.0)
    assert watch.check(100.0, 5) is None  # a slow start-up is no stall
    assert watch.check(101.9, 7_000_000_000) is None
    stall = watch.check(104.0, 9_000_000_000)
    assert stall == {
        "duration_s": 2.1,
        "after_stamp_s": 7.0,
    }  # after the stamp seen as of the check before
    assert watch.stalls == [stall]
    assert watch.check(104.1, 9_000_000_000) is None and len(watch.stalls) == 1
