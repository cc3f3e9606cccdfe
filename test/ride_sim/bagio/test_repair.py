"""ride_sim.bagio.repair and the writer's full-disk path: every bag that was started opens again.

No ROS processes here (test/ros/ride_sim/bagio/test_repair.py plays repaired bags and kills a real
recorder; test/ros/ride_sim/ros/test_recorder.py starves one). The full disk here is a storage whose
writes raise ENOSPC / SQLITE_FULL everywhere; on a real full disk (a small tmpfs):
test/system/ride_sim/bagio/test_repair.py.
"""

from __future__ import annotations

import errno
import os
import shutil
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from bag_checks import assert_prefix, copy_of, fill, read_everywhere, write_run_bag
from bag_messages import JS, cdr, joint_state  # noqa: E402

from ride_sim import cli
from ride_sim.bagio import (
    RESERVE_NAME,
    BagDamagedError,
    BagReader,
    BagWriter,
    ensure_bag_readable,
    repair,
)

ROOT = Path(__file__).resolve().parents[3]
HELPERS = ROOT / "test"

KILLED_WRITER = textwrap.dedent("""
    import os, sys
    sys.path.insert(0, {root!r})
    sys.path.insert(0, {test_dir!r})
    from bag_messages import cdr, joint_state, JS
    from ride_sim.bagio import BagWriter
    bag = BagWriter({path!r}, {storage!r})
    for i in range({flushed}):
        bag.write("/joint_states", JS, i, cdr(joint_state(i)))
        if i % 10 == 0:
            bag.write("/config", "std_msgs/msg/String", i, b"\\x00\\x01\\x00\\x00\\x03\\x00\\x00\\x00ab\\x00")
    bag.flush()
    for i in range({flushed}, {flushed} + 100):
        bag.write("/joint_states", JS, i, cdr(joint_state(i)))
    if {torn}:  # a chunk on its way out, cut short, as by a kill in the middle of write()
        storage = bag._writer.storage
        before = storage.bio.tell()
        storage.close_chunk()
        storage.bio.flush()
        os.truncate(storage.path, before + (storage.bio.tell() - before) // 3)
    os._exit(9)  # killed: no close, no metadata.yaml
""")


def killed_bag(tmp_path, storage, *, flushed=300, torn=False) -> Path:
    path = tmp_path / f"killed_{storage}"
    code = KILLED_WRITER.format(root=str(ROOT), test_dir=str(HELPERS), path=str(path), storage=storage,
                                flushed=flushed, torn=torn)
    assert subprocess.run([sys.executable, "-c", code], timeout=120).returncode == 9
    assert not (path / "metadata.yaml").exists()
    return path


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_repair_rebuilds_a_killed_writers_bag(tmp_path, storage):
    path = killed_bag(tmp_path, storage)
    assert (path / RESERVE_NAME).exists()  # the writer's disk reserve, left behind by the kill
    with pytest.raises(BagDamagedError, match="no metadata.yaml.*ride-sim bag repair"):
        BagReader(path)
    dry = repair(path, dry_run=True)
    assert not dry.was_readable and "write metadata.yaml" in dry.actions
    assert not (path / "metadata.yaml").exists()  # a dry run changes nothing

    result = repair(path)
    assert result.repaired and result.readable and not result.was_readable
    assert result.counts == {"/joint_states": 300, "/config": 30}
    assert "wrote metadata.yaml" in result.actions
    assert "\n" not in result.line() and "repaired: 330 messages on 2 topics readable" in result.line()
    assert not (path / RESERVE_NAME).exists()
    assert_prefix(path, 300)
    meta = (path / "metadata.yaml").read_text()
    assert "version: 9" in meta and f"storage_identifier: {storage}" in meta and "RIHS01_" in meta
    # rosbags reads the stored QoS back from the rebuilt metadata
    from rosbags.rosbag2 import Reader

    with Reader(path) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {"/joint_states": 300, "/config": 30}

    again = repair(path)
    assert again.was_readable and not again.repaired and "nothing to repair" in again.line()
    repaired, detail = ensure_bag_readable(path)  # "finalised" is kept for what its writer closed
    assert repaired and "rebuilt from its storage" in detail and "330 messages on 2 topics" in detail
    write_bag_ok = path.parent / "closed"
    with BagWriter(write_bag_ok, storage) as bag:
        bag.write("/joint_states", JS, 0, cdr(joint_state(0)))
    assert ensure_bag_readable(write_bag_ok) == (False, "finalised")


def test_repair_keeps_the_complete_records_of_a_torn_mcap_chunk(tmp_path):
    path = killed_bag(tmp_path, "mcap", flushed=2000, torn=True)
    (mcap_file,) = path.glob("*.mcap")
    size = mcap_file.stat().st_size
    result = repair(path)
    kept = result.counts["/joint_states"]
    # the torn chunk held messages 2000-2099, a third of its bytes reached the disk
    assert result.readable and 2000 + 20 < kept < 2100, result.line()
    assert any("cut off by the end of the file" in p for p in result.problems), result.problems
    assert_prefix(path, kept)
    (name, start, end), = result.damaged
    assert name == mcap_file.name and end == size and 0 < end - start < 2000
    (aside,) = result.kept_aside  # the torn chunk's original bytes, next to the file
    assert aside.parent == path and aside.name.startswith(f"{mcap_file.name}.damaged-bytes-")
    assert aside.stat().st_size >= end - start


def test_repair_of_a_truncated_copy_keeps_every_complete_chunk(tmp_path):
    path = tmp_path / "bag"
    names = tuple(f"joint_{k}" for k in range(60))  # 1.5 kB messages: 1 MiB chunks of about 700
    with BagWriter(path) as bag:
        for i in range(4000):
            bag.write("/joint_states", JS, i * 1_000_000, cdr(joint_state(i, names)))
    (mcap_file,) = path.glob("*.mcap")
    for fraction in (0.8, 0.7):  # the second cut goes into a repaired file
        os.truncate(mcap_file, int(mcap_file.stat().st_size * fraction))
        with pytest.raises(BagDamagedError) as err:
            BagReader(path)
        readable = err.value.counts["/joint_states"]
        result = repair(path)
        assert result.readable and result.counts == {"/joint_states": readable}
        assert 0 < readable < 4000
        assert_prefix(path, readable)


def test_ensure_bag_readable_reports_in_one_line(tmp_path):
    assert ensure_bag_readable(tmp_path / "never") == (False, "no bag folder (the recorder did not create it)")
    path = killed_bag(tmp_path, "mcap")
    repaired, detail = ensure_bag_readable(path)
    assert repaired and "\n" not in detail and "330 messages on 2 topics readable" in detail
    empty = tmp_path / "empty"
    empty.mkdir()
    repaired, detail = ensure_bag_readable(empty)
    assert not repaired and detail.startswith("cannot be made readable") and "no .mcap or .db3" in detail


def test_repair_command_line(tmp_path, capsys):
    path = killed_bag(tmp_path, "sqlite3")
    assert cli.main(["bag", "repair", "--dry-run", str(path)]) == 1
    dry = capsys.readouterr().out
    assert "would roll back the unfinished transaction" in dry and "write metadata.yaml" in dry
    assert cli.main(["bag", "repair", str(path)]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and "repaired: 330 messages on 2 topics readable" in out[0]
    assert cli.main(["bag", "repair", str(path)]) == 0
    assert "nothing to repair" in capsys.readouterr().out
    for bad, text in ((tmp_path / "missing", "no such bag"), (tmp_path, "not a rosbag2 bag")):
        assert cli.main(["bag", "repair", str(bad)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and text in err[0] and str(bad) in err[0]


def test_damage_inside_a_file_is_reported_not_hidden(tmp_path):
    import struct

    path = tmp_path / "bag"
    with BagWriter(path) as bag:
        for i in range(12_000):
            bag.write("/joint_states", JS, i, cdr(joint_state(i)))
    shutil.rmtree(path / "metadata.yaml", ignore_errors=True)
    (path / "metadata.yaml").unlink()
    (mcap_file,) = path.glob("*.mcap")
    data = bytearray(mcap_file.read_bytes())
    pos, chunks = 8, []
    while data[pos] != 0x0F:  # until DataEnd
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        if data[pos] == 0x06:
            chunks.append(pos)
        pos += 9 + length
    first_record = chunks[1] + 9 + 40
    data[first_record + 1:first_record + 9] = struct.pack("<Q", 2**40)
    mcap_file.write_bytes(bytes(data))
    result = repair(path)
    assert result.repaired and any("unreadable" in p for p in result.problems), result.problems
    assert "\n" not in result.line() and result.counts == {"/joint_states": 11_999}  # only the broken record lost
    (_name, start, end), = result.damaged
    assert start <= first_record < end


# --------------------------------------------------------------------------------------------
# Full disk
# --------------------------------------------------------------------------------------------

class _FullFile:
    """A file object whose writes fail with ENOSPC once ``limit`` bytes have gone through."""

    def __init__(self, real, limit: int):
        self._real, self._left = real, limit

    def write(self, data):
        if len(data) > self._left:
            self._real.write(bytes(data)[:self._left])  # a partial write, as a full disk gives
            self._left = 0
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self._left -= len(data)
        return self._real.write(data)

    def __getattr__(self, name):
        return getattr(self._real, name)


class _FullCursor:
    def __init__(self, real, inserts: int):
        self._real, self._left = real, inserts

    def execute(self, sql, *args):
        if sql.startswith("INSERT INTO messages"):
            if self._left <= 0:
                raise sqlite3.OperationalError("database or disk is full")
            self._left -= 1
        return self._real.execute(sql, *args)

    def __getattr__(self, name):
        return getattr(self._real, name)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_enospc_from_the_storage_stops_the_bag_cleanly(tmp_path, storage):
    """The same path without a real full disk: the storage's writes raise what a full disk raises."""
    path = tmp_path / "bag"
    bag = BagWriter(path, storage)
    for i in range(1000):
        bag.write("/joint_states", JS, i, cdr(joint_state(i)))
    bag.flush()
    written = 1000
    storage_writer = bag._writer.storage  # rosbags' storage writer (what a full disk hits)
    if storage == "mcap":
        storage_writer.bio = _FullFile(storage_writer.bio, 300_000)
    else:
        storage_writer.cursor = _FullCursor(storage_writer.cursor, 1500)
    more, err = fill(bag, flush_every=500, start=1000)
    written += more
    assert "disk full" in str(err) and err.readable
    kept = err.counts["/joint_states"]
    assert 1000 <= kept <= written
    assert_prefix(path, kept)


# --------------------------------------------------------------------------------------------
# Issue 30: damage in the middle, and every repaired bag read by all four readers
# --------------------------------------------------------------------------------------------

def analyse_reads(path: Path, capsys) -> None:
    """`ride-sim analyse` reads the bag with the strict reader (no salvage needed)."""
    from ride_sim.analysis.rundata import load_run

    assert load_run(path, salvage=False).t_s.size > 0
    assert cli.main(["analyse", str(path)]) == 0
    err = capsys.readouterr().err
    assert "damaged" not in err and "salvage" not in err, err


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory):
    return write_run_bag(tmp_path_factory.mktemp("run"))


def test_a_zeroed_megabyte_in_the_middle_loses_only_what_it_hits(run_bag, tmp_path, capsys):
    from ride_sim.bagio.mcap_map import map_mcap

    path, mcap_file = copy_of(run_bag, tmp_path / "zeroed")
    size = mcap_file.stat().st_size
    before = map_mcap(mcap_file)
    assert before.clean and len(before.chunks()) >= 8
    total = before.message_count()
    assert read_everywhere(run_bag) == total  # the writer's own output, as it closed it
    zero_start, zero_end = int(size * 0.45), int(size * 0.45) + 2**20
    # messages of the chunks (with their indexes) that lie wholly outside the zeroed bytes must all survive
    outside = sum(sum(len(v) for v in r.chunk.index.values()) for r in before.chunks()
                  if r.chunk.index_end <= zero_start or r.start >= zero_end)
    assert 0 < outside < total
    with open(mcap_file, "r+b") as handle:
        handle.seek(zero_start)
        handle.write(b"\0" * 2**20)
    with BagReader(path) as bag, pytest.raises(BagDamagedError, match="ride-sim bag repair"):
        sum(1 for _ in bag.raw_messages())

    result = repair(path)
    line = result.line()
    assert result.readable and result.repaired and "\n" not in line, line
    kept = result.message_count
    assert outside <= kept < total, (outside, kept, total)
    # the damaged range covers the zeroed bytes and is reported, with where the original went
    assert any(a <= zero_start and zero_end <= b for _n, a, b in result.damaged), result.damaged
    (_n, a, b), = result.damaged
    assert f"bytes {a}-{b}" in line and f"{total - kept} of the {total} messages" in line
    (aside,) = result.kept_aside
    assert aside.name in line and aside.stat().st_size >= zero_end - zero_start
    assert read_everywhere(path) == kept
    after = map_mcap(mcap_file)
    assert after.clean and after.message_count() == kept
    analyse_reads(path, capsys)
    again = repair(path)
    assert again.was_readable and "nothing to repair" in again.line()


@pytest.mark.parametrize("metadata", [True, False])
def test_a_truncated_run_bag_reads_everywhere_after_repair(run_bag, tmp_path, capsys, metadata):
    path, mcap_file = copy_of(run_bag, tmp_path / "cut")
    os.truncate(mcap_file, int(mcap_file.stat().st_size * 0.6))
    if not metadata:
        (path / "metadata.yaml").unlink()
    with pytest.raises(BagDamagedError) as err:
        BagReader(path)
    readable = sum(err.value.counts.values())
    result = repair(path)
    assert result.readable and result.message_count == readable > 0, result.line()
    assert any("cut off by the end of the file" in p for p in result.problems), result.problems
    assert read_everywhere(path) == readable
    analyse_reads(path, capsys)
    assert repair(path).was_readable
