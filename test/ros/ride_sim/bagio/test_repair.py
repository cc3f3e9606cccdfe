"""ride_sim.bagio with real node processes: repaired bags play in full, and a recorder killed
mid-run leaves a bag every reader reads (the repair itself: test/ride_sim/bagio/test_repair.py)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
from bag_checks import copy_of, read_everywhere, write_run_bag

from ride_sim.bagio import repair


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory):
    return write_run_bag(tmp_path_factory.mktemp("run"))


def play_reads(path: Path, expected: int) -> None:
    """`ride-sim play` plays every message of the bag (publishes all of them, exit 0)."""
    import json

    from ride_sim.ros.processes import ProcessGroup

    with ProcessGroup() as group:
        group.start("play", [str(Path(sys.executable).parent / "ride-sim"), "play", str(path), "--rate-factor", "50",
                             "--discovery-s", "0.5"])
        played = group.wait(["play"], timeout_s=120)["play"]
    assert played.returncode == 0, played.stderr_tail
    out = json.loads(played.stdout_tail.strip().splitlines()[-1])
    assert out["published"] == expected, out


def test_repaired_bags_play_in_full(run_bag, tmp_path):
    """`ride-sim play` of a bag repaired after damage in the middle and after a cut."""
    zeroed, mcap_file = copy_of(run_bag, tmp_path / "zeroed")
    with open(mcap_file, "r+b") as handle:
        handle.seek(mcap_file.stat().st_size // 3)
        handle.write(b"\0" * 2**20)
    cut, mcap_file = copy_of(run_bag, tmp_path / "cut")
    os.truncate(mcap_file, int(mcap_file.stat().st_size * 0.6))
    (cut / "metadata.yaml").unlink()
    for path in (zeroed, cut):
        result = repair(path)
        assert result.readable, result.line()
        play_reads(path, result.message_count)


def test_a_recorder_killed_mid_run_leaves_a_bag_every_reader_reads(tmp_path):
    """kill -9 in the middle of a run with several topics (their stamps interleave out of log-time
    order in the file): repair, then rosbags, the mcap library, play and analyse read all of it."""
    import signal

    from ros_stand_ins import DIAGNOSTICS, RUN_CONFIG, STREAM, start_recorder, start_script, wait_for

    from ride_sim.ros.processes import ProcessGroup

    bag = tmp_path / "bag"
    with ProcessGroup() as group:
        recorder = start_recorder(group, bag, [STREAM, RUN_CONFIG, DIAGNOSTICS], flush_period_s=0.2)
        start_script(group, "plant", "plant", "-n", 50_000, "--rate", 2000, "--joints", 20, "--wait-s", 1)
        wait_for(lambda: sum(f.stat().st_size for f in bag.glob("*.mcap")) > 300_000 or not recorder.running,
                 "the recorder's first data")
        assert recorder.running, recorder.stderr_tail()
        recorder.send_signal(signal.SIGKILL)
        assert recorder.wait(timeout_s=30).returncode == -signal.SIGKILL
    assert not (bag / "metadata.yaml").exists()
    result = repair(bag)
    assert result.readable and result.message_count > 0, result.line()
    assert read_everywhere(bag) == result.message_count
    play_reads(bag, result.message_count)
