"""Write what :func:`~ride_sim.bagio.mcap_map.map_mcap` kept of an MCAP file as a complete MCAP.

The sound prefix of the data section (every chunk with its own message indexes, nothing damaged
before it) stays byte for byte; everything readable after it is written again: its messages go
into new uncompressed chunks (a chunk of the original gives a chunk), each followed by its
message indexes, with the schema and channel records that a message needs written before it;
metadata records are copied. Then a data-end record and a summary as the MCAP spec has it:
schemas, channels, a chunk index for every chunk, metadata indexes, statistics, summary offsets
and the footer. rosbags reads such a file through its index (in log-time order, whatever the
order in the file), as the ``mcap`` library does.
"""

from __future__ import annotations

import struct
import zlib
from io import BytesIO

from ride_sim.bagio.mcap_map import (
    MCAP_MAGIC,
    OP_ATTACHMENT,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    OP_SUMMARY_OFFSET,
    Channel,
    McapMap,
    Record,
    Schema,
    _chunk_data,
)

CHUNK_BYTES = 1 << 20
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")


def _string(text: str) -> bytes:
    data = text.encode("utf-8")
    return _U32.pack(len(data)) + data


def _record(op: int, body: bytes) -> bytes:
    return bytes([op]) + _U64.pack(len(body)) + body


def schema_record(s: Schema) -> bytes:
    """A Schema record (opcode, length and body) as bytes."""
    return _record(
        OP_SCHEMA,
        _U16.pack(s.id) + _string(s.name) + _string(s.encoding) + _U32.pack(len(s.data)) + s.data,
    )


def channel_record(c: Channel) -> bytes:
    """A Channel record (opcode, length and body) as bytes."""
    meta = b"".join(_string(k) + _string(v) for k, v in c.metadata.items())
    return _record(
        OP_CHANNEL,
        _U16.pack(c.id)
        + _U16.pack(c.schema_id)
        + _string(c.topic)
        + _string(c.message_encoding)
        + _U32.pack(len(meta))
        + meta,
    )


def sound_prefix(m: McapMap, buf) -> tuple[int, int, set[int], set[int]]:
    """The data section's longest run of sound records from the header on that can stay as it is.

    Returns:
        (K, its length in bytes; the number of records in it; the schema ids and the channel ids it
        defines).
    """
    schemas: set[int] = set()
    channels: set[int] = set()
    records = m.records
    end = records[0].end
    i = 1
    while i < len(records):
        r = records[i]
        if r.start != end or r.op in (OP_MESSAGE, OP_MESSAGE_INDEX):
            break
        if r.op == OP_CHUNK:
            chunk = r.chunk
            if not chunk.indexed:
                break
            data = _chunk_data(buf, chunk)  # (offsets are those of the chunk's records)
            inner_s, inner_c = set(), set()
            for op, s, _e in chunk.records:
                if op == OP_SCHEMA:
                    inner_s.add(_U16.unpack_from(data, s + 9)[0])
                elif op == OP_CHANNEL:
                    inner_c.add(_U16.unpack_from(data, s + 9)[0])
            if not set(chunk.index) <= channels | inner_c:
                break
            schemas |= inner_s
            channels |= inner_c
            j = i + 1
            while (
                j < len(records)
                and records[j].op == OP_MESSAGE_INDEX
                and records[j].start < chunk.index_end
            ):
                j += 1
            end = chunk.index_end
            i = j
            continue
        if r.op == OP_SCHEMA:
            schemas.add(_U16.unpack_from(buf, r.start + 9)[0])
        elif r.op == OP_CHANNEL:
            channels.add(_U16.unpack_from(buf, r.start + 9)[0])
        end = r.end
        i += 1
    return end, i, schemas, channels


class Rebuilder:
    """Writes the records after the kept prefix, then the summary, to ``out``.

    ``out`` is a binary file positioned at ``at``.
    """

    def __init__(
        self, m: McapMap, buf, out, at: int, kept: int, schemas: set[int], channels: set[int]
    ):
        self.m, self.buf, self.out, self.pos = m, buf, out, at
        self.schemas_done, self.channels_done = set(schemas), set(channels)
        self.chunk_indexes: list[bytes] = []
        self.metadata: list[tuple[int, int, str]] = []
        self.counts: dict[int, int] = {cid: 0 for cid in channels}
        self.start_time, self.end_time = None, None
        #: messages left out: channel id -> count (no channel or schema record anywhere)
        self.orphans: dict[int, int] = {}
        self._body = BytesIO()
        self._index: dict[int, list[tuple[int, int]]] = {}
        self._times: tuple[int, int] | None = None
        for r in m.records[1:kept]:
            self._account_prefix(r)

    def _write(self, data: bytes) -> int:
        at = self.pos
        self.out.write(data)
        self.pos += len(data)
        return at

    def _time(self, t: int) -> None:
        self.start_time = t if self.start_time is None else min(self.start_time, t)
        self.end_time = t if self.end_time is None else max(self.end_time, t)

    def _account_prefix(self, r: Record) -> None:
        chunk = r.chunk
        if chunk is not None:
            for cid, entries in chunk.index.items():
                self.counts[cid] = self.counts.get(cid, 0) + len(entries)
                for t, _o in entries:
                    self._time(t)
            self.chunk_indexes.append(
                self._chunk_index(
                    chunk.start_time,
                    chunk.end_time,
                    r.start,
                    r.end - r.start,
                    chunk.index_offsets,
                    chunk.index_end - r.end,
                    chunk.compression,
                    chunk.compressed_size,
                    chunk.uncompressed_size,
                )
            )
        elif r.op == OP_METADATA:
            (n,) = _U32.unpack_from(self.buf, r.start + 9)
            name = bytes(self.buf[r.start + 13 : r.start + 13 + n]).decode("utf-8")
            self.metadata.append((r.start, r.end - r.start, name))

    @staticmethod
    def _chunk_index(
        start_time, end_time, offset, length, index_offsets, index_length, compression, csize, usize
    ):
        offsets = b"".join(
            _U16.pack(c) + _U64.pack(o)
            for c, o in sorted(index_offsets.items(), key=lambda x: x[1])
        )
        return (
            _U64.pack(start_time)
            + _U64.pack(end_time)
            + _U64.pack(offset)
            + _U64.pack(length)
            + _U32.pack(len(offsets))
            + offsets
            + _U64.pack(index_length)
            + _string(compression)
            + _U64.pack(csize)
            + _U64.pack(usize)
        )

    # -- records after the prefix --------------------------------------------------------------
    def add(self, records: list[Record]) -> None:
        """Write ``records`` (sound records after the kept prefix) again.

        Messages go into new chunks (one per original chunk), metadata and attachments are copied.
        """
        buf = self.buf
        for r in records:
            if r.chunk is not None:
                data = _chunk_data(buf, r.chunk) if r.chunk.compression else buf
                base = r.chunk.records_at if not r.chunk.compression else 0
                for op, s, e in r.chunk.records:
                    if op == OP_MESSAGE:
                        self._message(data, base + s, base + e)
                self.flush()
            elif r.op == OP_MESSAGE:
                self._message(buf, r.start, r.end)
            elif r.op in (OP_METADATA, OP_ATTACHMENT):
                self.flush()
                at = self._write(bytes(buf[r.start : r.end]))
                if r.op == OP_METADATA:
                    (n,) = _U32.unpack_from(buf, r.start + 9)
                    self.metadata.append(
                        (
                            at,
                            r.end - r.start,
                            bytes(buf[r.start + 13 : r.start + 13 + n]).decode("utf-8"),
                        )
                    )
            # schemas and channels are written before their first message; message indexes anew

    def _message(self, data, start: int, end: int) -> None:
        cid = _U16.unpack_from(data, start + 9)[0]
        log_time = _U64.unpack_from(data, start + 9 + 6)[0]
        if cid not in self.channels_done:
            channel = self.m.channels.get(cid)
            schema = (
                self.m.schemas.get(channel.schema_id)
                if channel is not None and channel.schema_id
                else None
            )
            if channel is None or (channel.schema_id and schema is None):
                self.orphans[cid] = self.orphans.get(cid, 0) + 1
                return
            if schema is not None and schema.id not in self.schemas_done:
                self._body.write(schema_record(schema))
                self.schemas_done.add(schema.id)
            self._body.write(channel_record(channel))
            self.channels_done.add(cid)
        self._index.setdefault(cid, []).append((log_time, self._body.tell()))
        self._body.write(bytes(data[start:end]))
        self.counts[cid] = self.counts.get(cid, 0) + 1
        self._time(log_time)
        t0, t1 = self._times or (log_time, log_time)
        self._times = (min(t0, log_time), max(t1, log_time))
        if self._body.tell() >= CHUNK_BYTES:
            self.flush()

    def flush(self) -> None:
        """Write the pending chunk and its message indexes."""
        records = self._body.getvalue()
        if not records:
            return
        t0, t1 = self._times or (0, 0)
        body = (
            _U64.pack(t0)
            + _U64.pack(t1)
            + _U64.pack(len(records))
            + _U32.pack(zlib.crc32(records))
            + _string("")
            + _U64.pack(len(records))
            + records
        )
        start = self._write(_record(OP_CHUNK, body))
        chunk_end = self.pos
        offsets = {}
        for cid, entries in self._index.items():
            offsets[cid] = self._write(
                _record(
                    OP_MESSAGE_INDEX,
                    _U16.pack(cid)
                    + _U32.pack(16 * len(entries))
                    + b"".join(_U64.pack(t) + _U64.pack(o) for t, o in entries),
                )
            )
        self.chunk_indexes.append(
            self._chunk_index(
                t0,
                t1,
                start,
                chunk_end - start,
                offsets,
                self.pos - chunk_end,
                "",
                len(records),
                len(records),
            )
        )
        self._body = BytesIO()
        self._index = {}
        self._times = None

    # -- the end -------------------------------------------------------------------------------
    def finish(self) -> None:
        """Data end, summary, footer, magic."""
        self.flush()
        self._write(_record(OP_DATA_END, _U32.pack(0)))
        summary_start = self.pos
        groups = []

        def group(op: int, items: list[bytes]) -> None:
            if items:
                at = self.pos
                for item in items:
                    self._write(item)
                groups.append((op, at, self.pos - at))

        m = self.m
        group(
            OP_SCHEMA,
            [schema_record(m.schemas[i]) for i in sorted(self.schemas_done) if i in m.schemas],
        )
        group(
            OP_CHANNEL,
            [channel_record(m.channels[i]) for i in sorted(self.channels_done) if i in m.channels],
        )
        group(OP_CHUNK_INDEX, [_record(OP_CHUNK_INDEX, c) for c in self.chunk_indexes])
        group(
            OP_METADATA_INDEX,
            [
                _record(OP_METADATA_INDEX, _U64.pack(o) + _U64.pack(n) + _string(name))
                for o, n, name in self.metadata
            ],
        )
        counts = {c: n for c, n in self.counts.items() if c in self.channels_done}
        stats = (
            _U64.pack(sum(counts.values()))
            + _U16.pack(len(self.schemas_done))
            + _U32.pack(len(self.channels_done))
            + _U32.pack(0)
            + _U32.pack(len(self.metadata))
            + _U32.pack(len(self.chunk_indexes))
            + _U64.pack(self.start_time or 0)
            + _U64.pack(self.end_time or 0)
            + _U32.pack(10 * len(counts))
            + b"".join(_U16.pack(c) + _U64.pack(n) for c, n in sorted(counts.items()))
        )
        group(OP_STATISTICS, [_record(OP_STATISTICS, stats)])
        offsets_start = self.pos
        for op, at, n in groups:
            self._write(_record(OP_SUMMARY_OFFSET, bytes([op]) + _U64.pack(at) + _U64.pack(n)))
        self._write(
            _record(OP_FOOTER, _U64.pack(summary_start) + _U64.pack(offsets_start) + _U32.pack(0))
        )
        self._write(MCAP_MAGIC)
