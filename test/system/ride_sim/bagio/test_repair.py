"""ride_sim.bagio's writer on a disk that really fills up: a small tmpfs (``small_disk``, root
only; elsewhere these skip, and the injected ENOSPC tests of test/ride_sim/bagio/test_repair.py
cover the same path)."""

from __future__ import annotations

import pytest
from bag_checks import assert_prefix, fill, read_everywhere
from bag_messages import JS, cdr, joint_state

from ride_sim.bagio import RESERVE_NAME, BagWriteError, BagWriter, ensure_bag_readable, repair
from ride_sim.core.errors import ConfigError


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_full_disk_stops_the_bag_and_keeps_what_was_written_readable(small_disk, storage):
    path = small_disk / "bag"
    bag = BagWriter(path, storage)
    written, err = fill(bag)
    message = str(err)
    assert "\n" not in message and "disk full" in message and str(path) in message, message
    assert err.readable and bag.readable and not bag.finalised and bag.failed
    kept = err.counts["/joint_states"]
    assert 0 < kept <= written and bag.counts == err.counts
    with pytest.raises(BagWriteError):  # stopped: nothing more goes in, close says why again
        bag.write("/joint_states", JS, 0, cdr(joint_state(0)))
    with pytest.raises(BagWriteError):
        bag.close()
    assert not (path / RESERVE_NAME).exists()
    assert_prefix(path, kept)  # what was written before stays readable, without gaps
    repaired, detail = ensure_bag_readable(path)
    assert repaired and detail != "finalised" and "rebuilt" in detail


def test_too_little_space_to_start_a_bag_is_one_line(small_disk):
    (small_disk / "ballast").write_bytes(b"\0" * (3 * 2**20 + 512 * 1024))
    with pytest.raises(ConfigError, match="cannot create bag .*disk full") as err:
        BagWriter(small_disk / "bag", "mcap")
    assert "\n" not in str(err.value) and not (small_disk / "bag").exists()




def test_a_full_tmpfs_leaves_a_bag_every_reader_reads(small_disk):
    path = small_disk / "bag"
    bag = BagWriter(path, "mcap")
    for i in range(50):  # a second topic, so that the bag is not in log-time order by accident
        bag.write("/config", "std_msgs/msg/String", 10**9 - i, b"\x00\x01\x00\x00\x03\x00\x00\x00ab\x00")
    _written, err = fill(bag)
    assert err.readable
    assert read_everywhere(path) == sum(err.counts.values())
    assert repair(path).was_readable


