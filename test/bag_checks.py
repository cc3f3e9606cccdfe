"""Checks and a recorded run shared by the bag tests: a bag's messages read back by every reader.

The readers are rosbags' AnyReader, the mcap library and the strict BagReader.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
from bag_messages import JS, cdr, joint_state

from ride_sim.bagio import BagReader, BagWriteError, BagWriter


def assert_prefix(path: Path, n: int) -> None:
    """The bag holds messages 0 .. n-1 of /joint_states, in order, none missing, and the mcap
    library reads the same (for an MCAP bag)."""
    with BagReader(path) as bag:
        assert bag.complete and bag.count("/joint_states") == n
        js = bag.read_joint_states("/joint_states")
        assert sum(1 for _ in bag.messages(raw=False)) == bag.message_count
    np.testing.assert_array_equal(js.position[:, 0], np.arange(n))
    for mcap_file in path.glob("*.mcap"):
        from mcap.reader import make_reader

        with open(mcap_file, "rb") as handle:
            got = sum(1 for _ in make_reader(handle).iter_messages(topics=["/joint_states"]))
        assert got == n


def fill(bag: BagWriter, flush_every: int = 2000, start: int = 0) -> tuple[int, BagWriteError]:
    """Write messages start, start + 1, ... until the bag fails; (messages accepted, the error)."""
    accepted = 0
    for i in range(start, 10**7):
        try:
            bag.write("/joint_states", JS, i, cdr(joint_state(i)))
            accepted += 1
            if i % flush_every == flush_every - 1:
                bag.flush()
        except BagWriteError as exc:
            return accepted, exc
    raise AssertionError("the disk never filled up")


def read_everywhere(path: Path) -> int:
    """Every message of the bag, read in full by rosbags' AnyReader (in time order), the mcap
    library and the strict BagReader: the same count, which is returned."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        times = [t for _c, t, _d in reader.messages()]
        listed = sum(c.msgcount for c in reader.connections)
    assert times == sorted(times) and len(times) == listed
    got = 0
    for mcap_file in path.glob("*.mcap"):
        with open(mcap_file, "rb") as handle:
            got += sum(1 for _ in make_reader(handle).iter_messages())
    assert got == len(times) or not list(path.glob("*.mcap"))
    with BagReader(path) as bag:
        assert bag.complete and sum(1 for _ in bag.raw_messages()) == len(times)
    return len(times)


def write_run_bag(folder: Path) -> Path:
    """An offline run of 8 s at 1 kHz written to ``folder``/run: 10 MB in 10 chunks (and its map)."""
    from ride_sim.app.offline_bag import write_offline_bag
    from ride_sim.core.runconfig import RunConfig

    path = folder / "run"
    write_offline_bag(RunConfig.from_mapping(dict(model="half_car", road="iso8608_C", controller="passive",
                                                  duration_s=8.0, rate_hz=1000.0)), path)
    return path


def copy_of(run_bag: Path, dest: Path) -> tuple[Path, Path]:
    shutil.copytree(run_bag, dest)
    (mcap_file,) = dest.glob("*.mcap")
    return dest, mcap_file
