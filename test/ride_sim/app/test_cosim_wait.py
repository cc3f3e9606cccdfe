"""ride_sim.app.cosim's wait for the nodes: a node that has printed its final summary but never
exits (rclpy's teardown was seen to spin for good, and a Fast DDS deadlock can hold it) is
stopped, and the run goes on; one stopped before its summary says so is a problem."""

from __future__ import annotations

import json
import sys
import time

from ride_sim.app import cosim
from ride_sim.ros.processes import ProcessGroup
from ride_sim.core.runconfig import RunConfig

HUNG_AFTER_SUMMARY = f"""
print({json.dumps({"node": "plant", "counts": {}, "all_delivered": True})!r}, flush=True)
while True:
    pass
"""


def test_a_plant_hung_after_its_summary_is_stopped_and_the_wait_ends(tmp_path, monkeypatch):
    monkeypatch.setattr(cosim, "PLANT_TEARDOWN_S", 1.0)
    with ProcessGroup(log_dir=tmp_path) as group:
        plant = group.start("plant", [sys.executable, "-c", HUNG_AFTER_SUMMARY])
        started = time.monotonic()
        problems: list[str] = []
        cosim._wait_for_plant(group, plant, RunConfig(duration_s=0.1), False, None, 10.0, problems)
        waited = time.monotonic() - started
        assert plant.returncode is not None and not problems
    assert waited < 60.0


def _node_after_plant(delivered: bool | None, *, exits: bool = False) -> str:
    summary = "" if delivered is None else \
        f"print({json.dumps({'node': 'controller', 'counts': {}, 'all_delivered': delivered, 'error': None})!r}, flush=True)"
    end = "import os; os.kill(os.getpid(), 9)" if exits else "while True:\n    pass"
    ready = "import sys; print('ready', file=sys.stderr, flush=True)"
    return f"import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n{summary}\n{ready}\n{end}\n"


def _ended(tmp_path, source: str, *, by_itself: bool = False, name: str = "controller", judge=cosim._exit_problem):
    """Run ``source`` as node ``name``; stop it once it is ready (or wait for it to end by itself);
    returns what ``judge`` says of how it ended, and the result."""
    with ProcessGroup(log_dir=tmp_path) as group:
        node = group.start(name, [sys.executable, "-c", source])
        if by_itself:
            result = node.wait(timeout_s=60)
        else:
            deadline = time.monotonic() + 60
            while "ready" not in node.stderr_tail() and time.monotonic() < deadline:
                time.sleep(0.05)
            result = node.stop(sigint_timeout_s=0.5)
        return judge(node, result), result


def test_a_node_hung_in_teardown_after_a_delivered_summary_is_no_problem(tmp_path):
    """A controller that printed its summary (everything delivered) and then did not end until
    SIGTERM: its part of the run is done (bench/DESIGN_NOTES.md, "Fast DDS deadlock at node
    start-up and teardown")."""
    problem, result = _ended(tmp_path, _node_after_plant(True))
    assert result.stopped_with == "SIGTERM" and result.returncode == -15
    assert problem is None


def test_a_node_stopped_without_a_delivered_summary_is_a_problem(tmp_path):
    for delivered in (False, None):
        problem, result = _ended(tmp_path / str(delivered), _node_after_plant(delivered))
        assert result.returncode == -15
        assert problem is not None and problem.startswith("controller exited with code -15")


def test_a_node_killed_by_others_after_its_summary_is_a_problem(tmp_path):
    """Only a stop this side asked for is forgiven: a node that died of a signal by itself is not."""
    problem, result = _ended(tmp_path, _node_after_plant(True, exits=True), by_itself=True)
    assert result.stopped_with is None and result.returncode == -9
    assert problem is not None and "code -9" in problem


def _recorder_after_run(**summary) -> str:
    line = {"node": "recorder", "bag": "b", "counts": {"/x": 3}, "expected": {"/x": 3}, "missing": {},
            "short": {}, "stopped_by": "run end", "finalised": True, "readable": True, "error": None, **summary}
    return (f"import signal, sys\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\nprint({json.dumps(line)!r}, flush=True)\n"
            "print('ready', file=sys.stderr, flush=True)\nwhile True:\n    pass\n")


def _recorder_ended(tmp_path, source: str):
    return _ended(tmp_path, source, name="recorder", judge=cosim._recorder_exit_problem)


def test_a_recorder_hung_in_teardown_after_a_complete_bag_is_no_problem(tmp_path):
    problem, result = _recorder_ended(tmp_path, _recorder_after_run())
    assert result.stopped_with == "SIGTERM" and result.returncode == -15
    assert problem is None


def test_a_recorder_stopped_with_an_incomplete_or_unfinished_bag_is_a_problem(tmp_path):
    for i, summary in enumerate([{"missing": {"/x": 1}}, {"finalised": False}, {"error": "disk full"},
                                 {"short": {"/x": "2 of 3 recorded"}}, {"readable": False}]):
        problem, result = _recorder_ended(tmp_path / str(i), _recorder_after_run(**summary))
        assert result.returncode == -15
        assert problem is not None and problem.startswith("recorder exited with code -15"), summary
