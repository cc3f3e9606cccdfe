"""What can still be read of a bag whose writer was killed or whose files were damaged.

MCAP files are mapped record by record (:func:`~ride_sim.bagio.mcap_map.map_mcap`): a record
that is not sound is skipped up to the next one that is (inside a chunk too), so damage loses
only the records it hits, and a record that runs past the end of the file (the torn tail of a
killed writer, a truncated copy) ends the file there.

SQLite3 files are copied with their journal and opened once with :mod:`sqlite3` (which rolls
an unfinished transaction back, in the copy), then read with rosbags' public reader.
"""

from __future__ import annotations

import shutil
import sqlite3
import tempfile
from collections import defaultdict
from pathlib import Path
from typing import NamedTuple

from ride_sim.bagio.layout import STORAGE_SUFFIX
from ride_sim.bagio.mcap_map import (
    MCAP_MAGIC,  # noqa: F401 (public here)
    McapMap,
    describe_damage,
    iter_map_messages,
    map_mcap,
)


class RawMessage(NamedTuple):
    """One message read from a damaged file.

    Attributes:
        conn_id: the connection (channel) id, offset per file.
        timestamp_ns: the log (bag) time, ns.
        data: the exact CDR bytes.
    """

    conn_id: int
    timestamp_ns: int
    data: bytes


class Salvage:
    """What could be read of a damaged bag: connections {id: (topic, msgtype, msgdef)}, messages."""

    def __init__(self):
        self.connections: dict[int, tuple[str, str, str]] = {}
        self.messages: list[RawMessage] = []
        self.problems: list[str] = []

    def counts(self) -> dict[str, int]:
        """Messages read per topic (topics without any readable message: 0)."""
        out: dict[str, int] = defaultdict(int)
        for topic, _t, _d in self.connections.values():
            out.setdefault(topic, 0)
        for m in self.messages:
            if m.conn_id in self.connections:
                out[self.connections[m.conn_id][0]] += 1
        return dict(out)


# --------------------------------------------------------------------------------------------
# MCAP
# --------------------------------------------------------------------------------------------


def scan_mcap(path: Path, out: Salvage | None = None, id_offset: int = 0) -> McapMap:
    """Map an MCAP file however it is damaged (:func:`~ride_sim.bagio.mcap_map.map_mcap`).

    When ``out`` is given, the file's readable messages, channels and schemas go into it
    (connection ids offset by ``id_offset``), and what is damaged into ``out.problems``.

    Returns:
        The file's map.
    """
    m = map_mcap(path)
    if out is None:
        return m
    for cid, channel in m.channels.items():
        schema = m.schemas.get(channel.schema_id)
        out.connections.setdefault(
            id_offset + cid,
            (
                channel.topic,
                schema.name if schema else "",
                schema.data.decode(errors="replace") if schema else "",
            ),
        )
    for cid, log_time, data in iter_map_messages(m):
        out.messages.append(RawMessage(id_offset + cid, log_time, data))
    out.problems.extend(m.problems)
    out.problems.extend(describe_damage(m))
    if m.is_mcap and m.data_end_at is None and not m.damage:
        out.problems.append(f"{path.name}: ends without MCAP footer (the writer did not finish)")
    return m


# --------------------------------------------------------------------------------------------
# SQLite3
# --------------------------------------------------------------------------------------------


def settle_sqlite(path: Path) -> str | None:
    """Open a SQLite3 bag file read-write once, rolling back what a killed writer left unfinished.

    That is the transaction in its journal.

    Returns:
        A problem (a failed integrity check, not a database), or None.
    """
    try:
        conn = sqlite3.connect(path)
        try:
            result = conn.execute("PRAGMA quick_check").fetchone()
            conn.execute("BEGIN IMMEDIATE")  # takes the write lock: a stale journal is cleared
            conn.rollback()
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        return f"{path.name}: {exc}"
    if result and result[0] != "ok":
        return f"{path.name}: integrity check: {result[0]}"
    return None


def scan_sqlite(path: Path, out: Salvage, id_offset: int) -> None:
    """Read the committed part of a SQLite3 bag (from a copy: the bag is not touched)."""
    from rosbags.rosbag2 import Reader

    with tempfile.TemporaryDirectory(prefix="ride_sim_salvage_") as tmp:
        copy = Path(tmp) / path.name
        for suffix in ("", "-journal", "-wal", "-shm"):
            src = Path(str(path) + suffix)
            if src.exists():
                shutil.copyfile(src, Path(str(copy) + suffix))
        problem = settle_sqlite(copy)
        if problem is not None:
            out.problems.append(problem)
            if "integrity" not in problem:
                return
        try:
            reader = Reader(copy)
            reader.open()
        except Exception as exc:  # noqa: BLE001 - rosbags raises several types for a broken file
            out.problems.append(f"{path.name}: {' '.join(str(exc).split()) or type(exc).__name__}")
            return
        try:
            for conn in reader.connections:
                out.connections[id_offset + conn.id] = (conn.topic, conn.msgtype, conn.msgdef.data)
            try:
                for conn, timestamp, data in reader.messages():
                    out.messages.append(RawMessage(id_offset + conn.id, timestamp, bytes(data)))
            except Exception as exc:  # noqa: BLE001
                out.problems.append(f"{path.name}: reading stopped ({' '.join(str(exc).split())})")
        finally:
            reader.close()


# --------------------------------------------------------------------------------------------
# A bag folder
# --------------------------------------------------------------------------------------------


def storage_files(path: Path) -> list[Path]:
    """The bag's storage files: those metadata.yaml lists (in its order), then any others."""
    if path.is_file():
        return [path]
    files = sorted(p for p in path.iterdir() if p.suffix in STORAGE_SUFFIX and p.is_file())
    meta = path / "metadata.yaml"
    if meta.is_file():
        try:
            import yaml

            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            listed = [path / Path(p).name for p in info["relative_file_paths"]]
            files = [p for p in listed if p.exists()] + [p for p in files if p not in listed]
        except Exception:  # noqa: BLE001 - a broken metadata.yaml is reported elsewhere
            pass
    return files


def salvage(path: Path) -> Salvage:
    """Everything readable of the bag at ``path`` (a folder or one storage file)."""
    out = Salvage()
    for index, file in enumerate(storage_files(path)):
        offset = index * 65536
        if file.suffix == ".mcap":
            out.problems.extend(scan_mcap(file, out, offset).problems)
        else:
            scan_sqlite(file, out, offset)
    return out
