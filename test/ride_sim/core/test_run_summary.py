"""ride_sim.core.run_summary: the plant's run summary from counters and wall times."""

from __future__ import annotations

import json

import pytest

from ride_sim.core.loop_records import Fault, LoopCounters
from ride_sim.core.run_summary import PlantRunSummary, key_values


def summary_of(run: PlantRunSummary, counters: LoopCounters, **kwargs) -> dict:
    return run.document(
        counters,
        counts={"/clock": 3},
        command_source="/controller",
        actuator_limited=2,
        semi_active_clipped=0,
        **kwargs,
    )


def test_the_document_holds_the_counters_and_is_kept_as_final():
    c = LoopCounters(
        steps=10,
        commands_received=9,
        commands_used=8,
        commands_rejected=1,
        rejected_by_reason={"stamp": 1},
        faults=[Fault(3, "command_rejected", "stamp: ...")],
    )
    run = PlantRunSummary("lockstep", 10)
    run.wall_start, run.wall_end = 1.0, 3.0
    doc = summary_of(run, c)
    assert run.final is doc
    assert doc["steps"] == 10 and doc["n_steps"] == 10 and doc["mode"] == "lockstep"
    assert doc["commands_rejected_by_reason"] == {"stamp": 1} and doc["faults"] == [
        "command_rejected@3: stamp: ..."
    ]
    assert doc["counts"] == {"/clock": 3} and doc["command_source"] == "/controller"
    assert doc["wall_s"] == 2.0 and doc["stepping_s"] == 2.0 and doc["steps_per_s"] == 5.0
    assert (
        "first_answer_wait_s" not in doc and "deadline_misses" not in doc and doc["error"] is None
    )


def test_stepping_figures_count_only_the_steps_after_the_loop_was_closed():
    run = PlantRunSummary("lockstep", 100)
    run.wall_start, run.wall_end = 0.0, 5.0
    run.loop_closed(3.0, 1)
    run.loop_closed(4.0, 50)  # only the first answer closes the loop
    f = run.stepping_figures(101)
    assert f == {"first_answer_wait_s": 3.0, "stepping_s": 2.0, "steps_per_s": 50.0}
    run.wall_end = 3.0
    assert run.stepping_figures(1)["steps_per_s"] is None  # no time: no rate


def test_the_first_problem_is_kept_and_realtime_figures_are_appended():
    run = PlantRunSummary("realtime", 5)
    run.problem("non-finite plant output at step 3")
    run.problem("another")
    doc = summary_of(run, LoopCounters(), realtime={"deadline_misses": 0})
    assert doc["error"] == "non-finite plant output at step 3" and doc["deadline_misses"] == 0


def test_key_values_keep_strings_and_encode_the_rest_as_json():
    pairs = dict(key_values({"node": "plant", "steps": 3, "error": None, "counts": {"/clock": 1}}))
    assert pairs["node"] == "plant" and json.loads(pairs["steps"]) == 3
    assert pairs["error"] == "null" and json.loads(pairs["counts"]) == {"/clock": 1}


def _summary(**changes) -> dict:
    clean = {"steps": 100, "n_steps": 100, "failsafe_steps": 0, "road_held_steps": 0, "error": None}
    return {**clean, **changes}


@pytest.mark.parametrize("changes, level", [
    ({}, "OK"),
    ({"failsafe_steps": 3}, "WARN"),
    ({"road_held_steps": 1}, "WARN"),
    ({"error": "non-finite plant output at step 7"}, "ERROR"),
    ({"steps": 60}, "ERROR"),  # stopped before its last step
    ({"steps": 60, "failsafe_steps": 3}, "ERROR"),  # the worse of the two
])
def test_the_summary_level_is_ok_only_for_a_clean_run(changes, level):
    from ride_sim.core import run_summary as rs

    levels = {rs.LEVEL_OK: "OK", rs.LEVEL_WARN: "WARN", rs.LEVEL_ERROR: "ERROR"}
    assert levels[rs.summary_level(_summary(**changes))] == level


def test_the_exit_code_is_0_only_for_a_clean_delivered_run():
    from ride_sim.core import run_summary as rs

    assert rs.exit_code(_summary(), delivered=True) == rs.EXIT_COMPLETE == 0
    assert rs.exit_code(_summary(), delivered=False) == rs.EXIT_FAULTS == 1
    assert rs.exit_code(_summary(failsafe_steps=1), delivered=True) == rs.EXIT_FAULTS
    assert rs.exit_code(_summary(error="x"), delivered=True) == rs.EXIT_FAULTS
    assert rs.exit_code(_summary(steps=5), delivered=True, interrupted=True) == rs.EXIT_INTERRUPTED == 130
    # one meaning per code, the bad configuration's too (ride-sim's exit code for it)
    from ride_sim.core.errors import EXIT_USAGE

    codes = [code for code, _ in rs.EXIT_CODES]
    assert codes == sorted(set(codes)) and rs.EXIT_CONFIG == EXIT_USAGE in codes
