"""The recorder node on a disk that really fills up: a 4 MiB tmpfs (``small_disk``, root only)
and real node processes (marked ``ros``); its other tests: test/ros/ride_sim/ros/test_recorder.py."""

from __future__ import annotations

import numpy as np
import pytest
from ros_stand_ins import DIAGNOSTICS, RUN_CONFIG, STREAM, error_lines, start_recorder, start_script

from ride_sim.bagio import BagReader
from ride_sim.ros.processes import ProcessGroup

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_full_disk_stops_the_recorder_in_one_line_and_the_bag_stays_readable(small_disk, storage):
    bag = small_disk / "bag"
    with ProcessGroup() as group:
        recorder = start_recorder(group, bag, [STREAM, RUN_CONFIG, DIAGNOSTICS], storage=storage, flush_period_s=0.2)
        plant = start_script(group, "plant", "plant", "-n", 50_000, "--rate", 5000, "--joints", 100, "--wait-s", 1)
        result = recorder.wait(timeout_s=120)
        plant.stop()
    from ride_sim.ros.recorder import summary_from_output

    assert result.returncode == 1, result.stderr_tail
    assert "Traceback" not in result.stderr_tail
    errors = error_lines(result.stderr_tail)
    assert len(errors) == 1 and "disk full" in errors[0] and str(bag) in errors[0], result.stderr_tail
    summary = summary_from_output(result.stdout_tail)
    assert summary["finalised"] is False and summary["readable"] is True and summary["stopped_by"] == "error"
    n = summary["counts"][STREAM]
    assert n > 0
    with BagReader(bag) as reader:  # what was written before stays readable, without gaps
        assert reader.complete and reader.count(STREAM) == n
        js = reader.read_joint_states(STREAM)
    np.testing.assert_array_equal(js.position[:, 0], np.arange(n))
