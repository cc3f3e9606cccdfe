"""What a finished run reports (ride_sim.app.cosim): short and extra topics, the fault lines of either
mode, and why a node ended, without running nodes."""

from __future__ import annotations

import signal

from ride_sim.app import cosim


def test_more_messages_than_published_is_extra_not_short():
    published = {"/a": 10, "/b": 5, "/c": 3}
    recorded = {"/a": 10, "/b": 7, "/c": 1}
    assert cosim.short_topics(published, recorded) == {"/c": (3, 1)}
    assert cosim.extra_topics(published, recorded) == {"/b": (5, 7)}


def test_every_fault_is_a_line_in_either_mode():
    summary = {"failsafe_steps": 3, "road_held_steps": 4, "error": None}
    stalls = [{"duration_s": 10.04, "after_stamp_s": 1.15}]
    lines = cosim.summary_problems(summary, {"/a": 2}, {"/a": 1}, stalls)
    assert lines[0] == "/a: published 2, recorded 1"
    assert any(line.startswith("3 steps ran fail-safe") for line in lines)
    assert any(line.startswith("4 steps ran on a held road sample") for line in lines)
    assert any("the recorder did not run for 10.0 s (after sim time 1.15 s)" in line for line in lines)
    assert cosim.summary_problems({"failsafe_steps": 0, "road_held_steps": 0}, {"/a": 2}, {"/a": 3}) == []


class _Proc:
    def __init__(self, tail: str):
        self.tail = tail

    def stderr_tail(self, max_lines: int = 60) -> str:
        return self.tail


def test_why_a_node_ended_is_the_signal_and_its_last_warning_never_an_info_line():
    tail = "[WARN] [1.0] [road]: slow\n[INFO] [2.0] [road]: published block 7\n"
    assert cosim._stderr_line(_Proc(tail), -signal.SIGKILL) == "killed by SIGKILL; its last warning: [WARN] [1.0] [road]: slow"
    assert cosim._stderr_line(_Proc("[INFO] [2.0] [road]: fine\n"), -signal.SIGKILL) == "killed by SIGKILL"
    assert cosim._stderr_line(_Proc("road: error: bad seed\n[INFO] [3.0] [road]: bye\n"), 2) == "road: error: bad seed"
    assert cosim._stderr_line(_Proc("just a line\n"), 1) == "just a line"
    assert cosim._stderr_line(_Proc(""), 1) == "(no message)"
