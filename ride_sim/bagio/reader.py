"""Read rosbag2 bags (a folder, or one .mcap / .db3 file) written by anybody, with rosbags.

Damaged bags: see :class:`BagDamagedError` and ``BagReader(path, salvage=True)``
(:mod:`ride_sim.bagio.salvage`); :func:`ride_sim.bagio.repair.repair` makes a bag whose writer
was killed open again.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ride_sim.core.errors import ConfigError
from ride_sim.core.parameters import whole_number
from ride_sim.wire.joint_states import (
    ARRAY_TYPES,
    JOINT_TRAJECTORY,
    JointStates,
    concatenate_joint_states,
    decode_joint_states,
    decode_trajectory_blocks,
)
from ride_sim.bagio.layout import STORAGE_SUFFIX
from ride_sim.bagio.salvage import Salvage, storage_files
from ride_sim.bagio.salvage import salvage as salvage_bag
from ride_sim.bagio.typestore import default_typestore, new_typestore


#: Messages of one topic decoded at once by :meth:`BagReader.iter_joint_states`: bounds what a
#: reader holds (about 3 x this x the message size) whatever the bag's length.
CHUNK_MESSAGES = 8192


class TopicInfo(NamedTuple):
    """One topic of a bag.

    Attributes:
        name: the topic name.
        msgtype: the message type (``pkg/msg/Type``).
        count: messages that can be read.
    """

    name: str
    msgtype: str
    count: int


class BagMessage(NamedTuple):
    """One message of a bag.

    Attributes:
        topic: the topic name.
        msgtype: the message type.
        timestamp_ns: the bag (receive) time, ns.
        data: exact CDR bytes (raw=True) or the rosbags message object (raw=False).
    """

    topic: str
    msgtype: str
    timestamp_ns: int
    #: exact CDR bytes (raw=True) or the rosbags message object (raw=False)
    data: Any


class BagDamagedError(ConfigError):
    """A bag that cannot be read completely. ``counts``: messages per topic that are readable."""

    def __init__(self, path: Path, problems: Sequence[str], counts: Mapping[str, int]):
        self.path = Path(path)
        self.problems = list(problems)
        self.counts = dict(counts)
        total = sum(self.counts.values())
        readable = (
            f"{total} messages on {len(self.counts)} topics readable"
            if total
            else "no messages readable"
        )
        super().__init__(
            f"damaged bag: {self.problems[0] if self.problems else 'unreadable'}; "
            f"{readable} (`ride-sim bag repair` makes it read in full, keeping all that is "
            "readable; "
            "BagReader(path, salvage=True) reads them)",
            source=str(path),
        )


class BagReader:
    """Read a rosbag2 bag folder (or a single .mcap / .db3 file) written by anybody.

    Opens at once; use as a context manager or call :meth:`close`.

    Args:
        path: the bag folder or storage file.
        salvage: open a damaged bag anyway and read what is sound (``complete`` is then False and
            ``problems`` lists what was skipped); the bag is also checked record by record (one
            extra pass), so a bag whose index is intact but whose data is not is read as far as it
            is sound.
        typestore: the rosbags type store (default: rosbags' ROS 2 Kilted store).

    Raises:
        BagDamagedError: a damaged bag, without ``salvage``.
        ConfigError: no bag at ``path``.
    """

    def __init__(self, path: str | os.PathLike, *, salvage: bool = False, typestore=None):
        self.path = Path(path)
        self.complete = True
        self.problems: list[str] = []
        self._reader = None
        self._salvaged: Salvage | None = None
        self._typestore = typestore or default_typestore()
        self._own_typestore = typestore is not None
        self._registered: set[str] = set()

        if not self.path.exists():
            raise ConfigError("no such bag", source=str(self.path))
        if self.path.is_file():
            if self.path.suffix not in STORAGE_SUFFIX:
                raise ConfigError(
                    "not a rosbag2 bag (expected a bag folder, a .mcap or a .db3 file)",
                    source=str(self.path),
                )
        else:
            has_meta = (self.path / "metadata.yaml").is_file()
            if not has_meta and not storage_files(self.path):
                raise ConfigError(
                    "not a rosbag2 bag (no metadata.yaml, no .mcap or .db3 file)",
                    source=str(self.path),
                )
        files = storage_files(self.path)
        self.storage = STORAGE_SUFFIX.get(files[0].suffix, "unknown") if files else "unknown"

        problem = self._open_rosbags()
        if problem is None and not salvage:
            return
        salvaged = salvage_bag(self.path)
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
                out[conn.topic] = TopicInfo(
                    conn.topic, conn.msgtype, conn.msgcount + (prev.count if prev else 0)
                )
        else:
            counts = self._salvaged.counts()
            for topic, msgtype, _def in self._salvaged.connections.values():
                out[topic] = TopicInfo(topic, msgtype, counts.get(topic, 0))
        return dict(sorted(out.items()))

    def count(self, topic: str) -> int:
        """Messages on ``topic`` that can be read.

        Raises:
            ConfigError: no such topic in the bag.
        """
        return self._topic(topic).count

    def msgtype(self, topic: str) -> str:
        """The message type of ``topic``.

        Raises:
            ConfigError: no such topic in the bag.
        """
        return self._topic(topic).msgtype

    @property
    def message_count(self) -> int:
        """Messages that can be read, all topics."""
        return sum(t.count for t in self.topics.values())

    def _topic(self, topic: str) -> TopicInfo:
        topics = self.topics
        if topic not in topics:
            raise ConfigError(
                f"no topic '{topic}' in the bag (topics: {', '.join(topics) or 'none'})",
                source=str(self.path),
            )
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
                salvaged = salvage_bag(self.path)
                raise BagDamagedError(
                    self.path,
                    [
                        f"reading stopped after {yielded} messages ({' '.join(str(exc).split())})",
                        *salvaged.problems,
                    ],
                    salvaged.counts(),
                ) from None
        else:
            conns = self._salvaged.connections
            for raw in self._salvaged.messages:
                conn = conns.get(raw.conn_id)
                if conn is not None and (wanted is None or conn[0] in wanted):
                    yield BagMessage(conn[0], conn[1], raw.timestamp_ns, raw.data)

    def messages(
        self, topics: Iterable[str] | None = None, *, raw: bool = True
    ) -> Iterator[BagMessage]:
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
            raise ConfigError(
                f"cannot deserialise a {msgtype} message: {' '.join(str(exc).split())}",
                source=str(self.path),
            ) from None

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
            raise ConfigError(
                f"message type '{msgtype}' is unknown and the bag has no .msg definition for it",
                source=str(self.path),
            )
        if not self._own_typestore:
            self._typestore = new_typestore()
            self._own_typestore = True
        self._typestore.register(get_types_from_msg(msgdef, msgtype))

    def read_joint_states(self, topic: str, *, stamps: str = "header") -> JointStates:
        """A JointState or JointTrajectory-block topic as arrays, decoded straight from CDR.

        A sensor_msgs/msg/JointState topic gives a row per message; a
        trajectory_msgs/msg/JointTrajectory topic of blocks a row per point (ride_sim's road, state
        and outputs; see :func:`ride_sim.wire.joint_states.decode_trajectory_blocks`). Decoded chunk
        by chunk (:meth:`iter_joint_states`), so the reader holds the arrays and one chunk of bytes.

        Args:
            topic: the topic.
            stamps: ``"header"``: header.stamp in s (sim time in ride_sim); ``"bag"``: bag time
                in s.

        Raises:
            ConfigError: no such topic, a message that is not of the type, or joint names that
            change.
        """
        return concatenate_joint_states(
            [chunk for _topic, chunk in self.iter_joint_states([topic], stamps=stamps)]
        )

    def iter_joint_states(
        self,
        topics: Iterable[str],
        *,
        chunk_messages: int = CHUNK_MESSAGES,
        stamps: str = "header",
        skip_corrupt: bool = False,
    ) -> JointStateStream:
        """JointState (or JointTrajectory block) topics read in one pass, in chunks.

        Each chunk holds at most ``chunk_messages`` messages. Chunks of one topic come in bag order;
        chunks of several topics interleave as their messages do (a chunk is yielded when
        ``chunk_messages`` of its topic have been read), so memory stays bounded whatever the bag's
        length. Joint names must be the same in every message of a topic.

        Args:
            topics: the topics to read.
            chunk_messages: messages per chunk at most.
            stamps: ``"header"`` (header.stamp in s) or ``"bag"`` (bag time in s).
            skip_corrupt: leave out (and count in the stream's ``left_out``) a message that is not a
                JointState, or whose names differ from the topic's first good message, instead of
                raising; a topic with no good message at all still raises.

        Returns:
            The stream of chunks (:class:`JointStateStream`).
        """
        return JointStateStream(
            self, topics, chunk_messages=chunk_messages, stamps=stamps, skip_corrupt=skip_corrupt
        )

    # -- lifetime ------------------------------------------------------------------------------
    def close(self) -> None:
        """Close the bag's files (idempotent)."""
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()

    def __enter__(self) -> BagReader:
        """Return the reader itself, to close on exit."""
        return self

    def __exit__(self, *exc) -> None:
        """Close the reader."""
        self.close()

    def __repr__(self) -> str:
        """The path, storage, message count and whether the bag is complete."""
        state = "complete" if self.complete else "salvaged"
        return (
            f"BagReader({str(self.path)!r}, {self.storage}, {self.message_count} messages, {state})"
        )


class _TopicDecoder:
    """Decodes the chunks of one JointState topic; remembers its names and what it left out."""

    def __init__(self, topic: str, source: str, stamps: str, skip_corrupt: bool, msgtype: str = ""):
        self.topic = topic
        self.blocks = msgtype == JOINT_TRAJECTORY
        self.source = source
        self.bag_stamps = stamps == "bag"
        self.skip_corrupt = skip_corrupt
        self.names: list[str] | None = None
        self.messages = 0
        self.left_out = 0
        self.first_error: ConfigError | None = None

    def decode(self, raws: list[bytes], times_ns: list[int]) -> JointStates | None:
        first = self.messages
        self.messages += len(raws)
        if self.blocks:
            return self._decode_blocks(raws, times_ns, first)
        try:
            chunk = decode_joint_states(raws, source=self.source, first_index=first)
            if self.names is not None and chunk.names != self.names:
                raise ConfigError(
                    f"joint names change at message {first}: {chunk.names} after {self.names}",
                    source=self.source,
                )
            kept = None
        except ConfigError as exc:
            if not self.skip_corrupt:
                raise
            self.first_error = self.first_error or exc
            chunk, kept = self._one_by_one(raws, first)
            if chunk is None:
                return None
        if self.names is None:
            self.names = chunk.names
        if self.bag_stamps:
            times = np.asarray(times_ns, dtype=np.int64)
            chunk = chunk._replace(stamps_s=(times if kept is None else times[kept]) * 1e-9)
        return chunk

    def _decode_blocks(
        self, raws: list[bytes], times_ns: list[int], first: int
    ) -> JointStates | None:
        """JointTrajectory blocks: one row per point (decode_trajectory_blocks)."""
        times = times_ns if self.bag_stamps else None
        try:
            chunk, kept = decode_trajectory_blocks(
                raws, source=self.source, first_index=first, times_ns=times
            )
            if self.names is not None and raws and chunk.names != self.names:
                raise ConfigError(
                    f"joint names change at message {first}: {chunk.names} after {self.names}",
                    source=self.source,
                )
        except ConfigError as exc:
            if not self.skip_corrupt:
                raise
            self.first_error = self.first_error or exc
            chunk, kept = decode_trajectory_blocks(
                raws, source=self.source, first_index=first, times_ns=times, skip_corrupt=True
            )
            if self.names is not None and kept and chunk.names != self.names:
                kept = []  # a whole chunk of other names (the first good block decides)
            self.left_out += len(raws) - len(kept)
            if not kept:
                return None
        if self.names is None and kept:
            self.names = chunk.names
        return chunk if kept else None

    def _one_by_one(self, raws: list[bytes], first: int) -> tuple[JointStates | None, np.ndarray]:
        good: list[JointStates] = []
        kept: list[int] = []
        for i, raw in enumerate(raws):
            try:
                one = decode_joint_states([raw], source=self.source, first_index=first + i)
            except ConfigError:
                continue
            if self.names is None:
                self.names = one.names
            if one.names == self.names:
                good.append(one)
                kept.append(i)
        self.left_out += len(raws) - len(good)
        return (concatenate_joint_states(good) if good else None), np.asarray(kept, dtype=np.int64)


class JointStateStream:
    """What :meth:`BagReader.iter_joint_states` returns: ``(topic, JointStates)`` chunks.

    Iterate it once; afterwards ``messages`` and ``left_out`` say per topic how many messages were
    read and how many of them were left out as corrupt.
    """

    def __init__(
        self,
        reader: BagReader,
        topics: Iterable[str],
        *,
        chunk_messages: int,
        stamps: str,
        skip_corrupt: bool,
    ):
        self.topics = list(dict.fromkeys(topics))
        for topic in self.topics:
            info = reader._topic(topic)
            if info.msgtype not in ARRAY_TYPES:
                raise ConfigError(
                    f"topic '{topic}' is {info.msgtype}, not {' or '.join(ARRAY_TYPES)}",
                    source=str(reader.path),
                )
        if stamps not in ("header", "bag"):
            raise ConfigError(
                f"stamps must be 'header' or 'bag', got '{stamps}'", source="argument"
            )
        whole_number(chunk_messages, "chunk_messages", source="argument", minimum=1)
        self._reader = reader
        self._chunk = chunk_messages
        self._decoders = {
            t: _TopicDecoder(
                t, f"{reader.path}:{t}", stamps, skip_corrupt, reader._topic(t).msgtype
            )
            for t in self.topics
        }

    @property
    def messages(self) -> dict[str, int]:
        """Messages read per topic so far."""
        return {t: d.messages for t, d in self._decoders.items()}

    @property
    def left_out(self) -> dict[str, int]:
        """Messages left out as corrupt per topic so far (``skip_corrupt``)."""
        return {t: d.left_out for t, d in self._decoders.items()}

    def __iter__(self) -> Iterator[tuple[str, JointStates]]:
        """Yield ``(topic, JointStates)`` chunks in bag order, in one pass."""
        pending: dict[str, tuple[list[bytes], list[int]]] = {t: ([], []) for t in self.topics}
        for msg in self._reader.raw_messages(self.topics):
            raws, times = pending[msg.topic]
            raws.append(msg.data)
            times.append(msg.timestamp_ns)
            if len(raws) >= self._chunk:
                pending[msg.topic] = ([], [])
                chunk = self._decoders[msg.topic].decode(raws, times)
                if chunk is not None:
                    yield msg.topic, chunk
        for topic, (raws, times) in pending.items():
            if raws:
                chunk = self._decoders[topic].decode(raws, times)
                if chunk is not None:
                    yield topic, chunk
        for decoder in self._decoders.values():
            if decoder.names is None and decoder.first_error is not None:
                raise decoder.first_error  # not one good message on the topic


def read_joint_states(
    path: str | os.PathLike, topic: str, *, stamps: str = "header"
) -> JointStates:
    """:meth:`BagReader.read_joint_states` of one bag, opened and closed here."""
    with BagReader(path) as bag:
        return bag.read_joint_states(topic, stamps=stamps)
