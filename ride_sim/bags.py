"""Write and read rosbag2 bags (version 9, MCAP or SQLite3) from raw CDR bytes, without rclpy.

:class:`BagWriter` is what the recorder node writes with; :class:`BagReader` is what analysis
reads with. Both use rosbags only, so bags can be analysed on a machine without ROS 2.

Writing::

    with BagWriter("out/run1", storage="mcap") as bag:
        bag.write("/joint_states", "sensor_msgs/msg/JointState", stamp_ns, raw_cdr)

``raw_cdr`` must be the exact CDR message: the bytes a ``raw=True`` subscription receives, or
``typestore.serialize_cdr(...)``. ``rclpy.serialization.serialize_message`` can return a few
bytes more than the message here, and rosbags refuses such messages on reading.

Reading::

    with BagReader("out/run1") as bag:
        bag.topics                                    # {name: TopicInfo(name, msgtype, count)}
        for m in bag.messages(["/joint_states"], raw=False):
            m.timestamp_ns, m.data.position           # deserialised with the rosbags typestore
        js = bag.read_joint_states("/joint_states")  # stamps_s, names, position, velocity, effort

Damaged bags (the writer was killed, a file was truncated or corrupted): ``BagReader(path)``
raises :class:`BagDamagedError` (a :class:`~ride_sim.errors.ConfigError`, one line) that says what
is wrong and carries ``counts`` (messages per topic that can still be read) and ``problems``.
``BagReader(path, salvage=True)`` opens the bag anyway and reads those messages; its
``complete`` is False and ``problems`` lists what was skipped. A writer that called
:meth:`BagWriter.flush` loses at most what it wrote after the last flush.

Standard messages (std_msgs, sensor_msgs, rosgraph_msgs, diagnostic_msgs, builtin_interfaces,
geometry_msgs, ...) deserialise with rosbags' own ROS 2 Kilted type store (identical to Jazzy
for these); other types are taken from the message definitions stored in the bag.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import struct
import tempfile
import zlib
from collections import defaultdict
from collections.abc import Iterable, Iterator, Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .errors import ConfigError

STORAGES = ("mcap", "sqlite3")
JOINT_STATE = "sensor_msgs/msg/JointState"
_STORAGE_SUFFIX = {".mcap": "mcap", ".db3": "sqlite3"}


# --------------------------------------------------------------------------------------------
# Type store
# --------------------------------------------------------------------------------------------

def _new_typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_KILTED)


@lru_cache(maxsize=1)
def default_typestore():
    """rosbags' ROS 2 Kilted type store (shared; do not register types into it)."""
    return _new_typestore()


def _qos_list(qos) -> list:
    if qos is None:
        return []
    if isinstance(qos, (list, tuple)) and (not qos or not hasattr(qos, "_fields")):
        return list(qos)
    return [qos]


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------

def _looks_like_bag_folder(path: Path) -> bool:
    entries = list(path.iterdir())
    if not entries:
        return True
    if any(e.is_dir() for e in entries):
        return False
    names = {e.name for e in entries}
    return "metadata.yaml" in names or any(e.suffix in _STORAGE_SUFFIX for e in entries)


class BagWriter:
    """A rosbag2 (version 9) writer of raw CDR messages.

    ``storage`` is ``"mcap"`` or ``"sqlite3"``. An existing ``path`` is refused (ConfigError)
    unless ``overwrite``; even then only a bag folder (or an empty folder) is replaced.
    The bag is created at once; :meth:`close` (or leaving the ``with`` block, also on an
    exception) finalises it: writes the index, the statistics and metadata.yaml.
    """

    def __init__(self, path: str | os.PathLike, storage: str = "mcap", overwrite: bool = False, *,
                 typestore=None, custom_data: Mapping[str, str] | None = None):
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        self.path = Path(path)
        if storage not in STORAGES:
            raise ConfigError(f"unknown bag storage '{storage}' (choose from {', '.join(STORAGES)})",
                              source="argument", key="storage")
        self.storage = storage
        if self.path.exists() or self.path.is_symlink():
            if not overwrite:
                raise ConfigError("exists already (pass overwrite to replace it)", source=str(self.path))
            if not self.path.is_dir() or self.path.is_symlink() or not _looks_like_bag_folder(self.path):
                raise ConfigError("exists and is not a bag folder; refusing to replace it",
                                  source=str(self.path))
            shutil.rmtree(self.path)
        self._typestore = typestore or default_typestore()
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._writer = Writer(self.path, version=9, storage_plugin=plugin)
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(str(key), str(value))
        try:
            self._writer.open()
        except (WriterError, OSError) as exc:
            raise ConfigError(f"cannot create bag ({exc})", source=str(self.path)) from None
        self._connections: dict[tuple[str, str], Any] = {}
        self._counts: dict[str, int] = defaultdict(int)
        self._unflushed = 0
        self.closed = False

    # -- topics --------------------------------------------------------------------------------
    def add_topic(self, topic: str, msgtype: str, *, qos=None, msgdef: str | None = None,
                  type_hash: str | None = None) -> None:
        """Register a topic before its first message (optional: :meth:`write` does it too).

        ``qos``: the offered QoS, a ``rosbags.interfaces.Qos`` or a list of them
        (ride_sim.ros.qos.to_rosbags_qos makes one), stored in the metadata for players.
        ``msgdef``/``type_hash``: for a type rosbags' store does not know (ros2msg text and
        RIHS01 hash); standard types need neither.
        """
        self._check_open()
        key = (topic, msgtype)
        if key in self._connections:
            return
        if not topic.startswith("/"):
            raise ConfigError(f"topic must be absolute (start with '/'), got '{topic}'", source="argument")
        if msgdef is None and msgtype not in self._typestore.types:
            raise ConfigError(f"unknown message type '{msgtype}' (give msgdef= and type_hash=)",
                              source="argument", key=topic)
        if msgdef is not None and type_hash is None:
            type_hash = ""
        self._connections[key] = self._writer.add_connection(
            topic, msgtype, typestore=self._typestore, msgdef=msgdef, rihs01=type_hash,
            serialization_format="cdr", offered_qos_profiles=_qos_list(qos))
        self._counts.setdefault(topic, 0)

    # -- messages ------------------------------------------------------------------------------
    def write(self, topic: str, msgtype: str, timestamp_ns: int, raw_bytes: bytes | bytearray | memoryview) -> None:
        """Write one message: exact CDR bytes, bag time ``timestamp_ns`` (int, >= 0)."""
        connection = self._connections.get((topic, msgtype))
        if connection is None:
            self.add_topic(topic, msgtype)
            connection = self._connections[(topic, msgtype)]
        if self.closed:
            self._check_open()
        if not isinstance(timestamp_ns, int) or timestamp_ns < 0:
            raise ConfigError(f"timestamp must be a whole number of ns >= 0, got {timestamp_ns!r}",
                              source="argument", key=topic)
        self._writer.write(connection, timestamp_ns, raw_bytes)
        self._counts[topic] += 1
        self._unflushed += 1

    def flush(self) -> None:
        """Put everything written so far on disk, so it survives the writer being killed.

        MCAP: closes the pending chunk (normally closed at 1 MiB); SQLite3: commits. Reaches into
        rosbags' storage writers (0.11.x); a storage without these hooks is left as it is.
        """
        self._check_open()
        if not self._unflushed:
            return
        storage = self._writer.storage
        if self.storage == "mcap":
            chunk = getattr(storage, "chunk", None)
            if chunk is not None and getattr(chunk, "msgs", None) and hasattr(storage, "close_chunk"):
                storage.close_chunk()
            bio = getattr(storage, "bio", None)
            if bio is not None:
                bio.flush()
        else:
            conn = getattr(storage, "conn", None)
            if conn is not None:
                conn.commit()
        self._unflushed = 0

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic."""
        return dict(self._counts)

    @property
    def message_count(self) -> int:
        return sum(self._counts.values())

    def close(self) -> None:
        """Finalise the bag (index, statistics, metadata.yaml). Safe to call twice."""
        if self.closed:
            return
        self.closed = True
        try:
            self._writer.close()
        except BaseException:
            try:
                self._writer.abort()
            finally:
                raise

    def _check_open(self) -> None:
        if self.closed:
            raise ConfigError("bag is closed", source=str(self.path))

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"BagWriter({str(self.path)!r}, storage={self.storage!r}, messages={self.message_count})"


# --------------------------------------------------------------------------------------------
# Reader
# --------------------------------------------------------------------------------------------

class TopicInfo(NamedTuple):
    name: str
    msgtype: str
    count: int


class BagMessage(NamedTuple):
    topic: str
    msgtype: str
    timestamp_ns: int
    #: exact CDR bytes (raw=True) or the rosbags message object (raw=False)
    data: Any


class JointStates(NamedTuple):
    """A JointState topic as arrays: row i is message i, column j is joint ``names[j]``.

    ``position``/``velocity``/``effort`` are NaN where a message left that array empty.
    """

    stamps_s: np.ndarray
    names: list[str]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class BagDamagedError(ConfigError):
    """A bag that cannot be read completely. ``counts``: messages per topic that are readable."""

    def __init__(self, path: Path, problems: Sequence[str], counts: Mapping[str, int]):
        self.path = Path(path)
        self.problems = list(problems)
        self.counts = dict(counts)
        total = sum(self.counts.values())
        readable = (f"{total} messages on {len(self.counts)} topics readable" if total
                    else "no messages readable")
        super().__init__(f"damaged bag: {self.problems[0] if self.problems else 'unreadable'}; "
                         f"{readable} (BagReader(path, salvage=True) reads them)", source=str(path))


class _Raw(NamedTuple):
    conn_id: int
    timestamp_ns: int
    data: bytes


class _Salvage:
    """What could be read of a damaged bag: connections {id: (topic, msgtype, msgdef)}, messages."""

    def __init__(self):
        self.connections: dict[int, tuple[str, str, str]] = {}
        self.messages: list[_Raw] = []
        self.problems: list[str] = []

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = defaultdict(int)
        for topic, _t, _d in self.connections.values():
            out.setdefault(topic, 0)
        for m in self.messages:
            if m.conn_id in self.connections:
                out[self.connections[m.conn_id][0]] += 1
        return dict(out)


_MCAP_MAGIC = b"\x89MCAP0\r\n"


def _mcap_string(buf: memoryview, pos: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise ValueError("string runs past its record")
    return bytes(buf[pos:pos + n]).decode(), pos + n


def _decompress(data: bytes, compression: str, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        try:
            from compression import zstd  # Python 3.14
        except ImportError:
            from backports import zstd
        return zstd.decompress(data)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise ValueError(f"unsupported chunk compression '{compression}'")


def _salvage_mcap(path: Path, out: _Salvage, id_offset: int) -> None:
    """Read every complete record of an MCAP file, however it ends; note what was lost."""
    data = path.read_bytes()
    name = path.name
    if not data.startswith(_MCAP_MAGIC):
        out.problems.append(f"{name}: not an MCAP file" if data else f"{name}: empty file")
        return
    view = memoryview(data)
    schemas: dict[int, tuple[str, str]] = {}
    channels: dict[int, tuple[str, int]] = {}

    def records(buf: memoryview, pos: int, end: int, where: str, top: bool) -> int:
        """Parse records in buf[pos:end]; returns where parsing stopped."""
        while pos < end:
            if end - pos < 9:
                out.problems.append(f"{name}: {where}ends inside a record header at byte {pos}")
                return pos
            op = buf[pos]
            (length,) = struct.unpack_from("<Q", buf, pos + 1)
            body = pos + 9
            if body + length > end:
                out.problems.append(f"{name}: {where}record at byte {pos} is cut off "
                                    f"({end - body} of {length} bytes)")
                return pos
            rec = buf[body:body + length]
            try:
                if op == 0x02 and top:  # footer
                    return body + length
                if op == 0x03:
                    (sid,) = struct.unpack_from("<H", rec, 0)
                    sname, p = _mcap_string(rec, 2)
                    _enc, p = _mcap_string(rec, p)
                    sdata, p = _mcap_string(rec, p)
                    schemas.setdefault(sid, (sname, sdata))
                elif op == 0x04:
                    cid, sid = struct.unpack_from("<HH", rec, 0)
                    topic, p = _mcap_string(rec, 4)
                    if cid not in channels:
                        channels[cid] = (topic, sid)
                        sname, sdata = schemas.get(sid, ("", ""))
                        out.connections[id_offset + cid] = (topic, sname, sdata)
                elif op == 0x05:
                    cid, _seq, log_time = struct.unpack_from("<HIQ", rec, 0)
                    out.messages.append(_Raw(id_offset + cid, log_time, bytes(rec[22:])))
                elif op == 0x06 and top:
                    _start, _end, usize, crc = struct.unpack_from("<QQQI", rec, 0)
                    compression, p = _mcap_string(rec, 28)
                    (csize,) = struct.unpack_from("<Q", rec, p)
                    p += 8
                    if p + csize > len(rec):
                        raise ValueError("chunk data runs past its record")
                    inner = _decompress(bytes(rec[p:p + csize]), compression, usize)
                    if len(inner) != usize:
                        raise ValueError(f"chunk size {len(inner)} != {usize}")
                    if crc and zlib.crc32(inner) != crc:
                        raise ValueError("chunk checksum mismatch")
                    records(memoryview(inner), 0, len(inner), f"chunk at byte {pos} ", False)
            except (ValueError, struct.error, UnicodeDecodeError) as exc:
                out.problems.append(f"{name}: record at byte {pos} (op 0x{op:02x}) skipped: {exc}")
            pos = body + length
        return pos

    end_pos = records(view, 8, len(data), "", True)
    if end_pos >= len(data) and not data.endswith(_MCAP_MAGIC):
        if not any("cut off" in p or "ends inside" in p for p in out.problems):
            out.problems.append(f"{name}: ends without MCAP footer (the writer did not finish)")


def _salvage_sqlite(path: Path, out: _Salvage, id_offset: int) -> None:
    """Read the committed part of a SQLite3 bag (a copy is rolled back, the bag is not touched)."""
    with tempfile.TemporaryDirectory(prefix="ride_sim_salvage_") as tmp:
        copy = Path(tmp) / path.name
        for suffix in ("", "-journal", "-wal", "-shm"):
            src = Path(str(path) + suffix)
            if src.exists():
                shutil.copyfile(src, Path(str(copy) + suffix))
        try:
            conn = sqlite3.connect(copy)
            try:
                topics = conn.execute("SELECT id, name, type FROM topics").fetchall()
                try:
                    defs = dict(conn.execute(
                        "SELECT topic_type, encoded_message_definition FROM message_definitions").fetchall())
                except sqlite3.DatabaseError:
                    defs = {}
                for tid, topic, msgtype in topics:
                    out.connections[id_offset + tid] = (topic, msgtype, defs.get(msgtype, ""))
                for tid, ts, blob in conn.execute(
                        "SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id"):
                    out.messages.append(_Raw(id_offset + tid, ts, bytes(blob)))
            finally:
                conn.close()
        except sqlite3.DatabaseError as exc:
            out.problems.append(f"{path.name}: {exc}")


def _storage_files(path: Path) -> list[Path]:
    if path.is_file():
        return [path]
    files = sorted(p for p in path.iterdir() if p.suffix in _STORAGE_SUFFIX and p.is_file())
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


def _salvage(path: Path) -> _Salvage:
    out = _Salvage()
    for index, file in enumerate(_storage_files(path)):
        offset = index * 65536
        if file.suffix == ".mcap":
            _salvage_mcap(file, out, offset)
        else:
            _salvage_sqlite(file, out, offset)
    return out


class BagReader:
    """Read a rosbag2 bag folder (or a single .mcap / .db3 file) written by anybody.

    Opens at once; use as a context manager or call :meth:`close`. See the module docstring
    for ``salvage``: with it, the bag is also checked record by record (one extra pass), so a
    bag whose index is intact but whose data is not is read as far as it is sound. ``typestore`` defaults to rosbags' ROS 2 Kilted store.
    """

    def __init__(self, path: str | os.PathLike, *, salvage: bool = False, typestore=None):
        self.path = Path(path)
        self.complete = True
        self.problems: list[str] = []
        self._reader = None
        self._salvaged: _Salvage | None = None
        self._typestore = typestore or default_typestore()
        self._own_typestore = typestore is not None
        self._registered: set[str] = set()

        if not self.path.exists():
            raise ConfigError("no such bag", source=str(self.path))
        if self.path.is_file():
            if self.path.suffix not in _STORAGE_SUFFIX:
                raise ConfigError("not a rosbag2 bag (expected a bag folder, a .mcap or a .db3 file)",
                                  source=str(self.path))
        else:
            has_meta = (self.path / "metadata.yaml").is_file()
            if not has_meta and not _storage_files(self.path):
                raise ConfigError("not a rosbag2 bag (no metadata.yaml, no .mcap or .db3 file)",
                                  source=str(self.path))
        files = _storage_files(self.path)
        self.storage = _STORAGE_SUFFIX.get(files[0].suffix, "unknown") if files else "unknown"

        problem = self._open_rosbags()
        if problem is None and not salvage:
            return
        salvaged = _salvage(self.path)
        if problem is None:
            if not salvaged.problems:
                return  # intact: read with rosbags
            self.close()
            problems = salvaged.problems
        else:
            problems = [problem, *salvaged.problems]
        if not salvage:
            raise BagDamagedError(self.path, problems, salvaged.counts())
        self.complete = False
        self.problems = problems
        self._salvaged = salvaged

    def _open_rosbags(self) -> str | None:
        """Open with rosbags; the problem as a sentence when the bag is not intact."""
        from rosbags.rosbag2 import Reader, ReaderError

        target = self.path
        if target.is_dir() and not (target / "metadata.yaml").is_file():
            return "no metadata.yaml (the writer did not finish)"
        try:
            reader = Reader(target)
            reader.open()
        except (ReaderError, OSError, KeyError, ValueError, TypeError) as exc:
            text = " ".join(str(exc).split()) or type(exc).__name__
            return f"{type(exc).__name__}: {text}" if not isinstance(exc, ReaderError) else text
        except Exception as exc:  # noqa: BLE001 - e.g. apsw errors from a corrupt database
            return " ".join(str(exc).split()) or type(exc).__name__
        self._reader = reader
        return None

    # -- metadata ------------------------------------------------------------------------------
    @property
    def topics(self) -> dict[str, TopicInfo]:
        """{topic: TopicInfo(name, msgtype, count)} in name order."""
        out: dict[str, TopicInfo] = {}
        if self._reader is not None:
            for conn in self._reader.connections:
                prev = out.get(conn.topic)
                out[conn.topic] = TopicInfo(conn.topic, conn.msgtype, conn.msgcount + (prev.count if prev else 0))
        else:
            counts = self._salvaged.counts()
            for topic, msgtype, _def in self._salvaged.connections.values():
                out[topic] = TopicInfo(topic, msgtype, counts.get(topic, 0))
        return dict(sorted(out.items()))

    def count(self, topic: str) -> int:
        return self._topic(topic).count

    def msgtype(self, topic: str) -> str:
        return self._topic(topic).msgtype

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def _topic(self, topic: str) -> TopicInfo:
        topics = self.topics
        if topic not in topics:
            raise ConfigError(f"no topic '{topic}' in the bag (topics: {', '.join(topics) or 'none'})",
                              source=str(self.path))
        return topics[topic]

    # -- messages ------------------------------------------------------------------------------
    def raw_messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        """Messages in bag-time order (file order for a salvaged MCAP), data as exact CDR bytes."""
        wanted = None if topics is None else set(topics)
        if wanted is not None:
            for t in wanted:
                self._topic(t)
        if self._reader is not None:
            conns = [c for c in self._reader.connections if wanted is None or c.topic in wanted]
            if not conns:
                return
            yielded = 0
            try:
                for conn, timestamp, data in self._reader.messages(connections=conns):
                    yield BagMessage(conn.topic, conn.msgtype, timestamp, data)
                    yielded += 1
            except Exception as exc:  # noqa: BLE001 - rosbags/apsw errors on corrupt data
                salvaged = _salvage(self.path)
                raise BagDamagedError(
                    self.path, [f"reading stopped after {yielded} messages ({' '.join(str(exc).split())})",
                                *salvaged.problems], salvaged.counts()) from None
        else:
            conns = self._salvaged.connections
            for raw in self._salvaged.messages:
                conn = conns.get(raw.conn_id)
                if conn is not None and (wanted is None or conn[0] in wanted):
                    yield BagMessage(conn[0], conn[1], raw.timestamp_ns, raw.data)

    def messages(self, topics: Iterable[str] | None = None, *, raw: bool = True) -> Iterator[BagMessage]:
        """Messages of ``topics`` (default all); ``raw=False`` deserialises them (rosbags)."""
        if raw:
            yield from self.raw_messages(topics)
            return
        for msg in self.raw_messages(topics):
            yield msg._replace(data=self.deserialize(msg.data, msg.msgtype))

    def deserialize(self, raw_bytes: bytes, msgtype: str):
        """One CDR message as a rosbags message object."""
        if msgtype not in self._typestore.types:
            self._register(msgtype)
        try:
            return self._typestore.deserialize_cdr(raw_bytes, msgtype)
        except Exception as exc:  # noqa: BLE001 - rosbags raises several types for bad CDR
            raise ConfigError(f"cannot deserialise a {msgtype} message: {' '.join(str(exc).split())}",
                              source=str(self.path)) from None

    def _register(self, msgtype: str) -> None:
        from rosbags.typesys import get_types_from_msg

        msgdef = ""
        if self._reader is not None:
            for conn in self._reader.connections:
                if conn.msgtype == msgtype and conn.msgdef.data:
                    msgdef = conn.msgdef.data
        else:
            for _topic, ctype, cdef in self._salvaged.connections.values():
                if ctype == msgtype and cdef:
                    msgdef = cdef
        if not msgdef or msgdef.startswith("=" * 80 + "\nIDL: "):
            raise ConfigError(f"message type '{msgtype}' is unknown and the bag has no .msg definition for it",
                              source=str(self.path))
        if not self._own_typestore:
            self._typestore = _new_typestore()
            self._own_typestore = True
        self._typestore.register(get_types_from_msg(msgdef, msgtype))

    def read_joint_states(self, topic: str, *, stamps: str = "header") -> JointStates:
        """A sensor_msgs/msg/JointState topic as arrays, decoded straight from the CDR bytes.

        ``stamps="header"``: header.stamp in s (sim time in ride_sim); ``"bag"``: bag time in s.
        Joint names must be the same in every message.
        """
        info = self._topic(topic)
        if info.msgtype != JOINT_STATE:
            raise ConfigError(f"topic '{topic}' is {info.msgtype}, not {JOINT_STATE}", source=str(self.path))
        if stamps not in ("header", "bag"):
            raise ConfigError(f"stamps must be 'header' or 'bag', got '{stamps}'", source="argument")
        raws: list[bytes] = []
        times: list[int] = []
        for msg in self.raw_messages([topic]):
            raws.append(msg.data)
            times.append(msg.timestamp_ns)
        result = decode_joint_states(raws, source=f"{self.path}:{topic}")
        if stamps == "bag":
            result = result._replace(stamps_s=np.asarray(times, dtype=np.int64) * 1e-9)
        return result

    # -- lifetime ------------------------------------------------------------------------------
    def close(self) -> None:
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "complete" if self.complete else "salvaged"
        return f"BagReader({str(self.path)!r}, {self.storage}, {self.message_count} messages, {state})"


def read_joint_states(path: str | os.PathLike, topic: str, *, stamps: str = "header") -> JointStates:
    """:meth:`BagReader.read_joint_states` of one bag, opened and closed here."""
    with BagReader(path) as bag:
        return bag.read_joint_states(topic, stamps=stamps)


# --------------------------------------------------------------------------------------------
# sensor_msgs/msg/JointState CDR decoding
# --------------------------------------------------------------------------------------------

class _Layout(NamedTuple):
    sec: int
    nanosec: int
    names: list[str]
    arrays: tuple[tuple[int, int], tuple[int, int], tuple[int, int]]  # (byte offset, length) x3
    #: byte positions that must equal the first message's for the same layout (no stamp,
    #: no doubles, no padding)
    fixed: np.ndarray


def _parse_joint_state(buf: bytes) -> tuple[_Layout, np.ndarray, np.ndarray, np.ndarray]:
    """Parse one JointState CDR message (either byte order) the slow, careful way."""
    if len(buf) < 4 or buf[0] != 0 or buf[1] not in (0, 1):
        raise ValueError("not a CDR message (bad encapsulation header)")
    end = "<" if buf[1] == 1 else ">"
    fixed: list[range] = [range(2)]
    pos = 4

    def align(n: int) -> None:
        nonlocal pos
        pos += (-(pos - 4)) % n

    def u32() -> int:
        nonlocal pos
        align(4)
        fixed.append(range(pos, pos + 4))
        (v,) = struct.unpack_from(end + "I", buf, pos)
        pos += 4
        return v

    def string() -> str:
        nonlocal pos
        n = u32()
        if n == 0 or pos + n > len(buf):
            raise ValueError("bad string length")
        fixed.append(range(pos, pos + n))
        s = bytes(buf[pos:pos + n - 1]).decode()
        pos += n
        return s

    sec, nanosec = struct.unpack_from(end + "iI", buf, pos)
    pos += 8
    string()  # frame_id
    names = [string() for _ in range(u32())]
    arrays = []
    values = []
    for _ in range(3):
        count = u32()
        if count:
            align(8)
        if pos + 8 * count > len(buf):
            raise ValueError("array runs past the end of the message")
        arrays.append((pos, count))
        values.append(np.frombuffer(buf, dtype=end + "f8", count=count, offset=pos).astype(np.float64))
        pos += 8 * count
    fixed_idx = np.fromiter((i for r in fixed for i in r), dtype=np.int64)
    layout = _Layout(sec, nanosec, names, tuple(arrays), fixed_idx)
    return layout, values[0], values[1], values[2]


def decode_joint_states(raws: Sequence[bytes], *, source: str = "message") -> JointStates:
    """Decode many sensor_msgs/msg/JointState CDR messages into arrays (see :class:`JointStates`).

    Fast path: messages are grouped by length; within a group, those with the group's first
    message's byte layout (names, frame_id, array sizes; little-endian) are decoded together
    with numpy. Any other message is parsed on its own. Names must not change (ConfigError).
    """
    n = len(raws)
    if n == 0:
        empty = np.zeros((0, 0))
        return JointStates(np.zeros(0), [], empty, empty.copy(), empty.copy())

    def parse(i: int):
        try:
            return _parse_joint_state(raws[i])
        except (ValueError, struct.error) as exc:
            raise ConfigError(f"message {i} is not a JointState: {exc}", source=source) from None

    names = parse(0)[0].names
    k = len(names)
    stamps = np.empty(n, dtype=np.float64)
    out = [np.full((n, k), np.nan) for _ in range(3)]
    done = np.zeros(n, dtype=bool)

    def check(i: int, layout: _Layout) -> None:
        if layout.names != names:
            raise ConfigError(f"joint names change at message {i}: {layout.names} after {names}", source=source)
        for j, (_offset, count) in enumerate(layout.arrays):
            if count not in (0, k):
                raise ConfigError(f"message {i}: {('position', 'velocity', 'effort')[j]} has {count} "
                                  f"values for {k} joints", source=source)

    lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=n)
    unique, first_of = np.unique(lengths, return_index=True)
    for length, first in zip(unique.tolist(), first_of.tolist()):
        layout, *_ = parse(first)
        check(first, layout)
        if raws[first][1] != 1:  # big-endian: the slow path below
            continue
        rows = np.flatnonzero(lengths == length)
        block = np.frombuffer(b"".join([raws[i] for i in rows]), dtype=np.uint8).reshape(rows.size, length)
        template = block[rows.searchsorted(first)]
        match = (block[:, layout.fixed] == template[layout.fixed]).all(axis=1)
        rows, good = rows[match], block[match]
        sec = np.ascontiguousarray(good[:, 4:8]).view("<i4")[:, 0]
        nsec = np.ascontiguousarray(good[:, 8:12]).view("<u4")[:, 0]
        stamps[rows] = sec.astype(np.float64) + nsec.astype(np.float64) * 1e-9
        for j, (offset, count) in enumerate(layout.arrays):
            if count:
                out[j][rows] = np.ascontiguousarray(good[:, offset:offset + 8 * count]).view("<f8")
        done[rows] = True
    for i in np.flatnonzero(~done).tolist():
        layout, *values = parse(i)
        check(i, layout)
        stamps[i] = layout.sec + layout.nanosec * 1e-9
        for j, vals in enumerate(values):
            if vals.size:
                out[j][i] = vals
    return JointStates(stamps, list(names), out[0], out[1], out[2])
