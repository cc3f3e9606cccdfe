"""Write rosbag2 (version 9) bags of raw CDR messages with rosbags, surviving a full disk.

A failed write (a full disk, an I/O error) stops the bag at once instead of leaving it gappy
or unreadable: the storage is closed without its index (:meth:`rosbags.rosbag2.Writer.abort`),
a reserve of disk space set aside when the bag was created (:data:`RESERVE_NAME`) is freed,
and the bag is rebuilt from what reached the disk (:func:`~ride_sim.bagio.repair.repair`):
the last complete MCAP records, the last committed SQLite transaction, and a metadata.yaml
that counts exactly those. :class:`BagWriteError` then says what happened, in one line.
"""

from __future__ import annotations

import errno
import os
import shutil
import sqlite3
from collections import defaultdict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ride_sim.core.errors import ConfigError, one_line
from ride_sim.bagio.layout import RESERVE_NAME, STORAGE_SUFFIX, STORAGES, remove_reserve  # noqa: F401 (STORAGES: public here)
from ride_sim.bagio.typestore import default_typestore

RESERVE_BYTES = 1 << 20

#: What a storage raises when the disk refuses a write.
WRITE_ERRORS = (OSError, sqlite3.Error)


class BagWriteError(RuntimeError):
    """Writing a bag failed (full disk, I/O error); the message is one line.

    Args:
        message: what failed.
        path: the bag.
        readable: the bag has been made readable as far as it was written.
        counts: messages per topic in it.
    """

    def __init__(self, message: str, *, path: Path, readable: bool, counts: Mapping[str, int]):
        super().__init__(" ".join(message.split()))
        self.path = path
        self.readable = readable
        self.counts = dict(counts)


def describe_write_error(exc: BaseException) -> str:
    """A storage exception as a short reason: 'disk full (No space left on device)'."""
    if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return f"disk full ({os.strerror(exc.errno)})"
    if isinstance(exc, sqlite3.Error) and "full" in str(exc).lower():
        return f"disk full ({one_line(exc)})"
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return one_line(exc) or type(exc).__name__


def _qos_list(qos) -> list:
    if qos is None:
        return []
    if isinstance(qos, (list, tuple)) and (not qos or not hasattr(qos, "_fields")):
        return list(qos)
    return [qos]


def looks_like_bag_folder(path: Path) -> bool:
    """An empty folder, or one with metadata.yaml or storage files and no sub-folders."""
    entries = list(path.iterdir())
    if not entries:
        return True
    if any(e.is_dir() for e in entries):
        return False
    names = {e.name for e in entries}
    return "metadata.yaml" in names or any(e.suffix in STORAGE_SUFFIX for e in entries)


def _make_reserve(path: Path, size: int) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    try:
        try:
            os.posix_fallocate(fd, 0, size)
        except OSError as exc:
            if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
                raise
            block = b"\0" * 65536
            for _ in range(0, size, len(block)):
                os.write(fd, block)
        os.fsync(fd)
    finally:
        os.close(fd)


class BagWriter:
    """A rosbag2 (version 9) writer of raw CDR messages.

    ``storage`` is ``"mcap"`` or ``"sqlite3"``. An existing ``path`` is refused (ConfigError)
    unless ``overwrite``; even then only a bag folder (or an empty folder) is replaced.
    The bag is created at once, with ``reserve_bytes`` of disk set aside (a ConfigError when
    not even that much is free); :meth:`close` (or leaving the ``with`` block, also on an
    exception) finalises it: writes the index, the statistics and metadata.yaml.

    When a write fails (see the module docstring) :meth:`write`, :meth:`flush` or
    :meth:`close` raise :class:`BagWriteError`; the writer is then stopped (``failed`` holds
    the reason, ``finalised`` stays False) and later calls do nothing but raise it again.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        storage: str = "mcap",
        overwrite: bool = False,
        *,
        typestore=None,
        custom_data: Mapping[str, str] | None = None,
        reserve_bytes: int = RESERVE_BYTES,
    ):
        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        self.path = Path(path)
        if storage not in STORAGES:
            raise ConfigError(
                f"unknown bag storage '{storage}' (choose from {', '.join(STORAGES)})",
                source="argument",
                key="storage",
            )
        self.storage = storage
        if self.path.exists() or self.path.is_symlink():
            if not overwrite:
                raise ConfigError(
                    "exists already (pass overwrite to replace it)", source=str(self.path)
                )
            if (
                not self.path.is_dir()
                or self.path.is_symlink()
                or not looks_like_bag_folder(self.path)
            ):
                raise ConfigError(
                    "exists and is not a bag folder; refusing to replace it", source=str(self.path)
                )
            shutil.rmtree(self.path)
        self._typestore = typestore or default_typestore()
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        self._writer = Writer(self.path, version=9, storage_plugin=plugin)
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(str(key), str(value))
        created = False
        try:
            self._writer.open()
            created = True
            if reserve_bytes > 0:
                _make_reserve(self.path / RESERVE_NAME, int(reserve_bytes))
        except (WriterError, *WRITE_ERRORS) as exc:
            if created:
                try:
                    self._writer.abort()
                except Exception:  # noqa: BLE001 - the folder goes anyway
                    pass
                shutil.rmtree(self.path, ignore_errors=True)
            raise ConfigError(
                f"cannot create bag ({describe_write_error(exc)})", source=str(self.path)
            ) from None
        self._connections: dict[tuple[str, str], Any] = {}
        self._counts: dict[str, int] = defaultdict(int)
        self._unflushed = 0
        self.closed = False
        #: True once :meth:`close` wrote the index and metadata.yaml
        self.finalised = False
        #: why writing stopped (None while all is well)
        self.failed: str | None = None
        #: after a failure: whether the bag was made readable, and how (a RepairResult)
        self.readable: bool | None = None
        self.repair_result = None
        self._error: BagWriteError | None = None

    # -- topics --------------------------------------------------------------------------------
    def add_topic(
        self,
        topic: str,
        msgtype: str,
        *,
        qos=None,
        msgdef: str | None = None,
        type_hash: str | None = None,
    ) -> None:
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
            raise ConfigError(
                f"topic must be absolute (start with '/'), got '{topic}'", source="argument"
            )
        if msgdef is None and msgtype not in self._typestore.types:
            raise ConfigError(
                f"unknown message type '{msgtype}' (give msgdef= and type_hash=)",
                source="argument",
                key=topic,
            )
        if msgdef is not None and type_hash is None:
            type_hash = ""
        try:
            connection = self._writer.add_connection(
                topic,
                msgtype,
                typestore=self._typestore,
                msgdef=msgdef,
                rihs01=type_hash,
                serialization_format="cdr",
                offered_qos_profiles=_qos_list(qos),
            )
        except WRITE_ERRORS as exc:
            raise self._fail(exc) from None
        self._connections[key] = connection
        self._counts.setdefault(topic, 0)

    # -- messages ------------------------------------------------------------------------------
    def write(
        self, topic: str, msgtype: str, timestamp_ns: int, raw_bytes: bytes | bytearray | memoryview
    ) -> None:
        """Write one message: exact CDR bytes, bag time ``timestamp_ns`` (int, >= 0)."""
        connection = self._connections.get((topic, msgtype))
        if connection is None:
            self.add_topic(topic, msgtype)
            connection = self._connections[(topic, msgtype)]
        if self.closed:
            self._check_open()
        if not isinstance(timestamp_ns, int) or timestamp_ns < 0:
            raise ConfigError(
                f"timestamp must be a whole number of ns >= 0, got {timestamp_ns!r}",
                source="argument",
                key=topic,
            )
        try:
            self._writer.write(connection, timestamp_ns, raw_bytes)
        except WRITE_ERRORS as exc:
            raise self._fail(exc) from None
        self._counts[topic] += 1
        self._unflushed += 1

    def set_custom_data(self, key: str, value: str) -> None:
        """A ``custom_data`` entry of the bag's metadata.yaml (written when the bag is closed)."""
        self._check_open()
        self._writer.set_custom_data(str(key), str(value))

    def flush(self) -> None:
        """Put everything written so far on disk, so it survives the writer being killed.

        MCAP: closes the pending chunk (normally closed at 1 MiB); SQLite3: commits. rosbags has no
        public flush, so this calls its storage writers' own methods (rosbags 0.11, the range
        setup.py allows; test/ride_sim/bagio/test_reader_writer.py checks they are there); a storage
        without them is left as it is.
        """
        self._check_open()
        if not self._unflushed:
            return
        storage = self._writer.storage
        try:
            if self.storage == "mcap":
                chunk = getattr(storage, "chunk", None)
                if (
                    chunk is not None
                    and getattr(chunk, "msgs", None)
                    and hasattr(storage, "close_chunk")
                ):
                    storage.close_chunk()
                bio = getattr(storage, "bio", None)
                if bio is not None:
                    bio.flush()
            else:
                conn = getattr(storage, "conn", None)
                if conn is not None:
                    conn.commit()
        except WRITE_ERRORS as exc:
            raise self._fail(exc) from None
        self._unflushed = 0

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic (after a failure: those the bag really holds)."""
        return dict(self._counts)

    @property
    def message_count(self) -> int:
        """Messages written so far, all topics."""
        return sum(self._counts.values())

    def close(self) -> None:
        """Finalise the bag (index, statistics, metadata.yaml). Safe to call twice.

        Raises :class:`BagWriteError` when writing failed, now or before.
        """
        if self.closed:
            if self._error is not None:
                raise self._error
            return
        if self._error is not None:
            self.closed = True
            raise self._error
        self.closed = True
        try:
            self._writer.close()
        except WRITE_ERRORS as exc:
            raise self._fail(exc) from None
        except BaseException:
            try:
                self._writer.abort()
            except Exception:  # noqa: BLE001 - the first error is the one to report
                pass
            raise
        self.finalised = True
        remove_reserve(self.path)

    # -- failure -------------------------------------------------------------------------------
    def _fail(self, exc: BaseException) -> BagWriteError:
        """Stop the bag after a failed write and make what reached the disk readable."""
        from ride_sim.bagio.repair import repair

        if self._error is not None:
            return self._error
        reason = describe_write_error(exc)
        written = self.message_count
        self.closed = True
        try:
            # no index: MCAP closes its file, SQLite rolls back to the last commit
            self._writer.abort()
        except Exception:  # noqa: BLE001 - e.g. the buffered MCAP tail cannot be written either
            pass
        remove_reserve(self.path)
        try:
            result = repair(self.path)
        except Exception as rexc:  # noqa: BLE001 - whatever it is, it goes into the one line
            self.readable = False
            self.failed = (
                f"{reason}: the bag stopped after {written} messages and could not "
                f"be made readable ({one_line(rexc)}; try `ride-sim bag repair {self.path}` once "
                "there is space)"
            )
        else:
            self.repair_result = result
            self.readable = result.readable
            self._counts = defaultdict(
                int, {t: result.counts.get(t, 0) for t in self._counts} | result.counts
            )
            kept = result.message_count
            lost = (
                f", the last {written - kept} (not yet on disk) are lost" if written > kept else ""
            )
            self.failed = (
                f"{reason}: the bag stopped after {written} messages; the first {kept} are readable"
                f"{lost}"
                if result.readable
                else f"{reason}: the bag stopped after {written} messages; {result.line()}"
            )
        self._error = BagWriteError(
            f"{self.path}: {self.failed}",
            path=self.path,
            readable=bool(self.readable),
            counts=self._counts,
        )
        return self._error

    def _check_open(self) -> None:
        if self._error is not None:
            raise self._error
        if self.closed:
            raise ConfigError("bag is closed", source=str(self.path))

    def __enter__(self) -> BagWriter:
        """Return the writer itself, to close on exit."""
        return self

    def __exit__(self, *exc) -> None:
        """Close the writer (index and metadata.yaml written)."""
        self.close()

    def __repr__(self) -> str:
        """The path, storage and message count."""
        return (
            f"BagWriter({str(self.path)!r}, storage={self.storage!r}, "
            f"messages={self.message_count})"
        )
