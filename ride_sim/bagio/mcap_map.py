"""A map of an MCAP file, however damaged: its sound records and the byte ranges that are not.

:func:`map_mcap` walks the file record by record (its own strict parser over a read-only
memory map, not the ``mcap`` library, which stops at the first bad record). Every record is
checked against its layout in the MCAP spec (a chunk's fields add up to its length, its
records fill it exactly, a message index has whole entries, strings are UTF-8 ...). Where a
record is not sound, the walk *resynchronises*: it looks for the next offset at which a
record of the data section is sound (a chunk whose records parse completely, or a record the
next record also follows soundly) and goes on from there; the bytes in between are a damaged
range. The same is done inside an uncompressed chunk, so damage in one loses only the records
it hits. A record that runs past the end of the file with nothing sound after it is the
*torn tail* of a writer that was stopped; the complete records of a torn uncompressed chunk
are kept too.

Damage that starts inside the payload of a message cannot be seen (rosbags writes no CRCs),
so the record just before a damaged range is not trusted: it counts as damaged too (a torn
tail, where the file simply ends, needs no such caution).

Used by the salvage reader (:mod:`ride_sim.bagio.salvage`) and by ``ride-sim bag repair``
(:mod:`ride_sim.bagio.repair`), which writes what the map keeps into a file with a complete
summary.
"""

from __future__ import annotations

import mmap
import re
import struct
from dataclasses import dataclass, field
from pathlib import Path

MCAP_MAGIC = b"\x89MCAP0\r\n"

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX = (
    1,
    2,
    3,
    4,
    5,
    6,
    7,
)
OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX, OP_STATISTICS, OP_METADATA = 8, 9, 10, 11, 12
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 13, 14, 15

#: records a data section holds (what a resynchronisation may land on)
DATA_OPS = frozenset(
    {
        OP_SCHEMA,
        OP_CHANNEL,
        OP_MESSAGE,
        OP_CHUNK,
        OP_MESSAGE_INDEX,
        OP_ATTACHMENT,
        OP_METADATA,
        OP_DATA_END,
    }
)
SUMMARY_OPS = frozenset(
    {
        OP_SCHEMA,
        OP_CHANNEL,
        OP_CHUNK_INDEX,
        OP_ATTACHMENT_INDEX,
        OP_STATISTICS,
        OP_METADATA_INDEX,
        OP_SUMMARY_OFFSET,
    }
)
CHUNK_OPS = frozenset({OP_SCHEMA, OP_CHANNEL, OP_MESSAGE})
_RESYNC_TOP = re.compile(b"[" + re.escape(bytes(sorted(DATA_OPS))) + b"]")
_RESYNC_CHUNK = re.compile(b"[" + re.escape(bytes(sorted(CHUNK_OPS))) + b"]")
COMPRESSIONS = ("", "zstd", "lz4")

_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_HEAD = struct.Struct("<BQ")


class _Bad(Exception):
    """Not a sound record here."""


@dataclass
class Schema:
    """An MCAP Schema record.

    Attributes:
        id: the schema id (nonzero).
        name: the message type name.
        encoding: the schema encoding (``ros2msg``).
        data: the message definition.
    """

    id: int
    name: str
    encoding: str
    data: bytes


@dataclass
class Channel:
    """An MCAP Channel record.

    Attributes:
        id: the channel id.
        schema_id: the schema of its messages.
        topic: the topic name.
        message_encoding: ``cdr`` for ROS 2.
        metadata: the channel's metadata (rosbag2: offered QoS, type hash).
    """

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass
class ChunkMap:
    """A chunk's header fields and what of its records is sound (offsets inside its records)."""

    start_time: int
    end_time: int
    uncompressed_size: int
    crc: int
    compression: str
    compressed_size: int
    #: file offset of its records (uncompressed chunks: damage is reported in file offsets)
    records_at: int
    #: sound inner records: (opcode, start, end) inside the chunk's uncompressed records
    records: list[tuple[int, int, int]] = field(default_factory=list)
    #: channel id -> [(log_time, offset of the message record inside the chunk)]
    index: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    #: damaged ranges inside the chunk's records
    damage: list[tuple[int, int]] = field(default_factory=list)
    #: the chunk was cut off by the end of the file (only its complete records are kept)
    torn: bool = False
    #: channel id -> file offset of the message index records that follow it (when complete and
    #: right)
    index_offsets: dict[int, int] = field(default_factory=dict)
    #: end of those message index records (== the chunk's end when there are none)
    index_end: int = 0
    #: its message index records are all there and match its messages
    indexed: bool = False


@dataclass
class Record:
    """One sound record of the data section.

    Attributes:
        op: the MCAP opcode.
        start: file offset of the record's opcode byte.
        end: file offset after the record.
        chunk: what of a chunk's records is sound (None: not a chunk).
    """

    op: int
    start: int
    end: int
    chunk: ChunkMap | None = None


@dataclass
class McapMap:
    """What :func:`map_mcap` found in one file."""

    path: Path
    size: int
    is_mcap: bool = False
    #: sound records of the data section, in file order (a chunk's message indexes included)
    records: list[Record] = field(default_factory=list)
    #: damaged byte ranges [start, end) of the file, merged, in order
    damage: list[tuple[int, int]] = field(default_factory=list)
    #: the file ends inside a record (a writer that was stopped): [start, end of file)
    torn_at: int | None = None
    #: offset of the data-end record (None: the data section does not end)
    data_end_at: int | None = None
    #: a footer and the closing magic end the file
    complete: bool = False
    #: a summary with statistics and a chunk index for every chunk, all matching the data
    indexed: bool = False
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    @property
    def clean(self) -> bool:
        """Nothing damaged, nothing torn, a complete file with an index that matches its data."""
        return (
            self.is_mcap
            and not self.damage
            and self.torn_at is None
            and self.complete
            and self.indexed
        )

    def chunks(self) -> list[Record]:
        """The records that are chunks, in file order."""
        return [r for r in self.records if r.chunk is not None]

    def message_count(self) -> int:
        """Messages in the sound records: in chunks (by their index) and outside."""
        n = 0
        for r in self.records:
            if r.chunk is not None:
                n += sum(len(v) for v in r.chunk.index.values())
            elif r.op == OP_MESSAGE:
                n += 1
        return n


# --------------------------------------------------------------------------------------------
# Record layouts
# --------------------------------------------------------------------------------------------


class _Body:
    """Fields read off a record's body, raising _Bad on anything that does not fit."""

    def __init__(self, buf, start: int, end: int):
        self.buf, self.pos, self.end = buf, start, end

    def take(self, n: int) -> int:
        pos = self.pos
        if n < 0 or pos + n > self.end:
            raise _Bad("field runs past the record")
        self.pos = pos + n
        return pos

    def u16(self) -> int:
        return _U16.unpack_from(self.buf, self.take(2))[0]

    def u32(self) -> int:
        return _U32.unpack_from(self.buf, self.take(4))[0]

    def u64(self) -> int:
        return _U64.unpack_from(self.buf, self.take(8))[0]

    def raw(self) -> bytes:
        n = self.u32()
        at = self.take(n)
        return bytes(self.buf[at : at + n])

    def string(self) -> str:
        try:
            return self.raw().decode("utf-8")
        except UnicodeDecodeError:
            raise _Bad("not UTF-8") from None

    def str_map(self) -> dict[str, str]:
        n = self.u32()
        inner = _Body(self.buf, self.take(n), self.pos)
        out = {}
        while inner.pos < inner.end:
            key = inner.string()
            out[key] = inner.string()
        return out

    def done(self) -> None:
        if self.pos != self.end:
            raise _Bad("record longer than its fields")


def parse_schema(buf, start: int, end: int) -> Schema:
    """Parse a Schema record's body, ``buf[start:end]``.

    Raises:
        _Bad: (or struct.error) a body that is not a sound Schema, or schema id 0.
    """
    b = _Body(buf, start, end)
    out = Schema(b.u16(), b.string(), b.string(), b.raw())
    b.done()
    if out.id == 0:
        raise _Bad("schema id 0")
    return out


def parse_channel(buf, start: int, end: int) -> Channel:
    """Parse a Channel record's body, ``buf[start:end]``.

    Raises:
        _Bad: (or struct.error) a body that is not a sound Channel.
    """
    b = _Body(buf, start, end)
    out = Channel(b.u16(), b.u16(), b.string(), b.string(), b.str_map())
    b.done()
    return out


def _check_body(buf, op: int, start: int, end: int) -> None:
    """Raise _Bad unless the body [start, end) has the layout of record ``op``.

    Of a chunk, only the header fields are checked.
    """
    length = end - start
    b = _Body(buf, start, end)
    if op == OP_HEADER:
        b.string(), b.string()
        b.done()
    elif op == OP_FOOTER:
        if length != 20:
            raise _Bad("footer length")
    elif op == OP_SCHEMA:
        parse_schema(buf, start, end)
    elif op == OP_CHANNEL:
        parse_channel(buf, start, end)
    elif op == OP_MESSAGE:
        if length < 22:
            raise _Bad("message too short")
    elif op == OP_MESSAGE_INDEX:
        b.u16()
        n = b.u32()
        if n % 16 or length != 6 + n:
            raise _Bad("message index length")
    elif op == OP_METADATA:
        b.string(), b.str_map()
        b.done()
    elif op == OP_DATA_END:
        if length != 4:
            raise _Bad("data end length")
    elif (
        op
        in (
            OP_CHUNK_INDEX,
            OP_ATTACHMENT,
            OP_ATTACHMENT_INDEX,
            OP_STATISTICS,
            OP_METADATA_INDEX,
            OP_SUMMARY_OFFSET,
        )
        or op >= 0x80
    ):
        pass  # not needed for the messages: only their length is checked
    else:
        raise _Bad(f"unknown opcode 0x{op:02x}")


def _chunk_header(buf, start: int, end: int | None, records_end: int) -> ChunkMap:
    """A chunk's fixed fields; ``end`` None: the record is cut off (only the fields must be in)."""
    b = _Body(buf, start, records_end if end is None else end)
    start_time, end_time, usize, crc = b.u64(), b.u64(), b.u64(), b.u32()
    compression = b.string()
    csize = b.u64()
    if compression not in COMPRESSIONS or start_time > end_time and usize:
        raise _Bad("chunk header")
    if compression == "" and csize != usize:
        raise _Bad("chunk sizes")
    if end is not None and b.pos + csize != end:
        raise _Bad("chunk length")
    return ChunkMap(start_time, end_time, usize, crc, compression, csize, b.pos)


def _chunk_data(buf, chunk: ChunkMap):
    """The chunk's uncompressed records (a memoryview into the file for an uncompressed chunk)."""
    at, n = chunk.records_at, chunk.compressed_size
    if chunk.compression == "":
        return memoryview(buf)[at : at + n]
    raw = bytes(buf[at : at + n])
    try:
        if chunk.compression == "zstd":
            import zstandard

            data = zstandard.ZstdDecompressor().decompress(
                raw, max_output_size=chunk.uncompressed_size
            )
        else:
            import lz4.frame

            data = lz4.frame.decompress(raw)
    except Exception as exc:  # noqa: BLE001 - any failure: the chunk is damaged
        raise _Bad(f"cannot decompress ({type(exc).__name__})") from None
    if len(data) != chunk.uncompressed_size:
        raise _Bad("uncompressed size")
    return data


# --------------------------------------------------------------------------------------------
# Walking
# --------------------------------------------------------------------------------------------


class _Walker:
    """Walks the records of one level, with resynchronisation.

    A level is the file's data section, or a chunk's records.
    """

    def __init__(
        self,
        buf,
        start: int,
        end: int,
        ops: frozenset,
        pattern,
        in_chunk: bool,
        cut_at: int | None = None,
    ):
        self.buf, self.start, self.end, self.ops, self.pattern = buf, start, end, ops, pattern
        self.in_chunk = in_chunk
        #: a chunk cut off by the end of the file: a record running past ``end`` is torn, not
        #: damaged
        self.cut = cut_at is not None

    def header(self, pos: int) -> tuple[int, int]:
        if pos + 9 > self.end:
            raise _Bad("record header cut off")
        op, length = _HEAD.unpack_from(self.buf, pos)
        return op, length

    def sound(self, pos: int, ops, private: bool = False) -> tuple[int, int]:
        """(opcode, end) of a sound record at ``pos`` (chunks: their header fields checked).

        ``private``: a record of a private opcode (0x80 and up) is accepted too.

        Raises:
            _Bad: the record at ``pos`` is not sound.
        """
        op, length = self.header(pos)
        if op not in ops and not (private and op >= 0x80):
            raise _Bad(f"opcode 0x{op:02x}")
        end = pos + 9 + length
        if end > self.end:
            raise _Bad("runs past the end")
        if op == OP_CHUNK:
            _chunk_header(self.buf, pos + 9, end, end)
        else:
            _check_body(self.buf, op, pos + 9, end)
        return op, end

    def resync(self, pos: int, chunk_ok) -> int | None:
        """The first offset after ``pos`` where a sound record starts; None: none up to the end.

        Sound means the next record also follows soundly, or a chunk whose records all parse.
        """
        search = self.pattern.search
        q = pos + 1
        while True:
            m = search(self.buf, q, self.end)
            if m is None:
                return None
            q = m.start()
            try:
                op, end = self.sound(q, self.ops)
                if op == OP_CHUNK:
                    if chunk_ok(q, end):
                        return q
                elif end == self.end and self.in_chunk:
                    return q  # the chunk's last record ends exactly at its end
                else:
                    nop, _nend = self.sound(end, self.ops | SUMMARY_OPS | {OP_FOOTER})
                    if nop != OP_CHUNK or chunk_ok(end, _nend):
                        return q
            except (_Bad, struct.error):
                pass
            q += 1


def _walk_chunk(buf, chunk: ChunkMap, data, cut_end: int | None) -> None:
    """Fill ``chunk.records``/``index``/``damage`` from its records ``data``.

    ``cut_end``: the chunk is torn.
    """
    n = len(data) if cut_end is None else cut_end
    w = _Walker(data, 0, n, CHUNK_OPS, _RESYNC_CHUNK, in_chunk=True, cut_at=cut_end)
    pos = 0
    while pos < n:
        try:
            op, end = w.sound(pos, CHUNK_OPS)
        except (_Bad, struct.error):
            if w.cut:
                try:
                    op, length = w.header(pos)
                    cut = op in CHUNK_OPS and pos + 9 + length > n
                except (_Bad, struct.error):
                    cut = True
            else:
                cut = False
            nxt = w.resync(pos, lambda a, b: False)
            if nxt is None and cut:
                chunk.torn = True
                chunk.damage.append((pos, n))
                return
            start = pos
            if chunk.records:  # the record before damage may hold its first bytes
                sop, sstart, _ = chunk.records.pop()
                start = sstart
                if sop == OP_MESSAGE:
                    _unindex(chunk, sstart)
            chunk.damage.append((start, n if nxt is None else nxt))
            if nxt is None:
                return
            pos = nxt
            continue
        chunk.records.append((op, pos, end))
        if op == OP_MESSAGE:
            cid = _U16.unpack_from(data, pos + 9)[0]
            log_time = _U64.unpack_from(data, pos + 9 + 6)[0]
            chunk.index.setdefault(cid, []).append((log_time, pos))
        pos = end


def _unindex(chunk: ChunkMap, offset: int) -> None:
    for cid, entries in list(chunk.index.items()):
        if entries and entries[-1][1] == offset:
            entries.pop()
            if not entries:
                del chunk.index[cid]
            return


def _full_chunk(buf, start: int, end: int) -> ChunkMap:
    chunk = _chunk_header(buf, start + 9, end, end)
    data = _chunk_data(buf, chunk)
    if chunk.crc:
        import zlib

        if zlib.crc32(data) != chunk.crc:
            raise _Bad("chunk CRC mismatch")
    _walk_chunk(buf, chunk, data, None)
    return chunk


def map_mcap(path: Path) -> McapMap:
    """Map one MCAP file (see the module docstring); never raises for a damaged file."""
    path = Path(path)
    size = path.stat().st_size
    out = McapMap(path, size)
    name = path.name
    if size < len(MCAP_MAGIC) + 9:
        out.problems.append(
            f"{name}: empty file" if size == 0 else f"{name}: not an MCAP file (too short)"
        )
        return out
    with open(path, "rb") as handle, mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ) as buf:
        if buf[: len(MCAP_MAGIC)] != MCAP_MAGIC:
            out.problems.append(f"{name}: not an MCAP file")
            return out
        _map(buf, out)
    return out


def _map(buf, out: McapMap) -> None:
    size, name = out.size, out.path.name
    w = _Walker(buf, len(MCAP_MAGIC), size, DATA_OPS, _RESYNC_TOP, in_chunk=False)
    try:
        op, end = w.sound(len(MCAP_MAGIC), {OP_HEADER})
    except (_Bad, struct.error):
        out.problems.append(f"{name}: no MCAP header")
        return
    out.is_mcap = True
    out.records.append(Record(OP_HEADER, len(MCAP_MAGIC), end))
    records, damage = out.records, out.damage

    def chunk_ok(start: int, end: int) -> bool:
        try:
            chunk = _full_chunk(buf, start, end)
        except (_Bad, struct.error):
            return False
        return not chunk.damage

    pos = end
    pending_chunk: Record | None = None  # the last chunk, while its message indexes are read
    while pos < size:
        try:
            op, end = w.sound(pos, DATA_OPS, private=True)
            chunk = _full_chunk(buf, pos, end) if op == OP_CHUNK else None
        except (_Bad, struct.error):
            torn_chunk = _torn_chunk(buf, pos, size)
            if torn_chunk is not None:
                _finish_index(buf, pending_chunk)
                pending_chunk = None
                rec = Record(OP_CHUNK, pos, size, torn_chunk)
                records.append(rec)
                for a, b in torn_chunk.damage:
                    damage.append((torn_chunk.records_at + a, torn_chunk.records_at + b))
                out.torn_at = (
                    torn_chunk.records_at + torn_chunk.damage[-1][0] if torn_chunk.damage else size
                )
                break
            cut = _cut_here(buf, pos, size)
            nxt = w.resync(pos, chunk_ok)
            if nxt is None and cut:
                out.torn_at = pos
                damage.append((pos, size))
                break
            start, popped = _distrust_before(records, damage, pos)
            if pending_chunk is not None:
                _finish_index(buf, pending_chunk)
                if popped is not None and popped.op == OP_MESSAGE_INDEX:
                    pending_chunk.chunk.indexed = False
                pending_chunk = None
            damage.append((start, size if nxt is None else nxt))
            if nxt is None:
                break
            pos = nxt
            continue
        if op == OP_MESSAGE_INDEX and pending_chunk is not None:
            records.append(Record(op, pos, end))
            cid = _U16.unpack_from(buf, pos + 9)[0]
            pending_chunk.chunk.index_offsets.setdefault(cid, pos)
            pending_chunk.chunk.index_end = end
            pos = end
            continue
        _finish_index(buf, pending_chunk)
        pending_chunk = None
        if op == OP_DATA_END:
            out.data_end_at = pos
            _summary(buf, end, out)
            break
        rec = Record(op, pos, end, chunk)
        records.append(rec)
        if chunk is not None:
            chunk.index_end = end
            for a, b in chunk.damage:
                damage.append(
                    (chunk.records_at + a, chunk.records_at + b)
                    if chunk.compression == ""
                    else (pos, end)
                )
            pending_chunk = rec
            _take_definitions(
                buf if chunk.compression == "" else _chunk_data(buf, chunk), chunk, out
            )
        elif op == OP_SCHEMA:
            s = parse_schema(buf, pos + 9, end)
            out.schemas.setdefault(s.id, s)
        elif op == OP_CHANNEL:
            c = parse_channel(buf, pos + 9, end)
            out.channels.setdefault(c.id, c)
        pos = end
    _finish_index(buf, pending_chunk)
    merged: list[tuple[int, int]] = []
    for a, b in sorted(damage):
        if merged and a <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(b, merged[-1][1]))
        else:
            merged.append((a, b))
    out.damage[:] = merged


def _distrust_before(records: list[Record], damage: list, pos: int) -> tuple[int, Record | None]:
    """Drop the sound record just before damage found at ``pos``: its end may be damaged too.

    Returns:
        (where the damaged range starts, the record dropped; for a chunk, its last record was).
    """
    if not records or records[-1].end != pos or records[-1].op == OP_HEADER:
        return pos, None
    last = records[-1]
    chunk = last.chunk
    if chunk is None:
        records.pop()
        return last.start, last
    if (
        chunk.compression
        or not chunk.records
        or chunk.damage
        and chunk.damage[-1][1] == chunk.compressed_size
    ):
        # a compressed chunk that decompressed whole, or one whose end is damaged already
        return (
            pos,
            None,
        )
    op, start, _end = chunk.records.pop()
    if op == OP_MESSAGE:
        _unindex(chunk, start)
    chunk.damage.append((start, chunk.compressed_size))
    damage.append((chunk.records_at + start, pos))
    return chunk.records_at + start, last


def _cut_here(buf, pos: int, size: int) -> bool:
    """The record at ``pos`` runs past the end of the file (or its header does): a torn tail."""
    if pos + 9 > size:
        return True
    op, length = _HEAD.unpack_from(buf, pos)
    return (op in DATA_OPS or op >= 0x80) and pos + 9 + length > size


def _torn_chunk(buf, pos: int, size: int) -> ChunkMap | None:
    """An uncompressed chunk cut off by the end of the file: its complete records."""
    if pos + 9 > size:
        return None
    op, length = _HEAD.unpack_from(buf, pos)
    if op != OP_CHUNK or pos + 9 + length <= size:
        return None
    try:
        chunk = _chunk_header(buf, pos + 9, None, size)
    except (_Bad, struct.error):
        return None
    if chunk.compression != "" or chunk.records_at + chunk.compressed_size != pos + 9 + length:
        return None
    data = memoryview(buf)[chunk.records_at : size]
    _walk_chunk(buf, chunk, data, size - chunk.records_at)
    # (when its records end where the file does, only bytes past the end are missing)
    chunk.torn = True
    chunk.index_end = size
    return chunk


def _take_definitions(data, chunk: ChunkMap, out: McapMap) -> None:
    base = chunk.records_at if chunk.compression == "" else 0
    for op, start, end in chunk.records:
        if op == OP_SCHEMA:
            s = parse_schema(data, base + start + 9, base + end)
            out.schemas.setdefault(s.id, s)
        elif op == OP_CHANNEL:
            c = parse_channel(data, base + start + 9, base + end)
            out.channels.setdefault(c.id, c)


def _finish_index(buf, rec: Record | None) -> None:
    """Set ``indexed``: the message index records after a sound chunk list exactly its messages.

    Otherwise a repair indexes the chunk anew.
    """
    if rec is None:
        return
    chunk = rec.chunk
    chunk.indexed = False
    if chunk.damage or chunk.torn or set(chunk.index_offsets) != set(chunk.index):
        return
    for cid, at in chunk.index_offsets.items():
        n = _U32.unpack_from(buf, at + 11)[0]
        entries = [struct.unpack_from("<QQ", buf, at + 15 + 16 * k) for k in range(n // 16)]
        if sorted(entries) != sorted(chunk.index[cid]):
            return
    chunk.indexed = True


def _summary(buf, pos: int, out: McapMap) -> None:
    """Read the summary after the data end, then the footer.

    That is the schemas and channels (definitions the data may have lost), and whether its index
    matches the data.
    """
    size = out.size
    w = _Walker(buf, pos, size, SUMMARY_OPS | {OP_FOOTER}, _RESYNC_TOP, in_chunk=False)
    chunk_starts: set[int] = set()
    stats = False
    while pos < size:
        try:
            op, end = w.sound(pos, SUMMARY_OPS | {OP_FOOTER})
        except (_Bad, struct.error):
            out.problems.append(f"{out.path.name}: summary unreadable at byte {pos}")
            return
        if op == OP_FOOTER:
            out.complete = end + len(MCAP_MAGIC) == size and buf[end:size] == MCAP_MAGIC
            if not out.complete:
                out.problems.append(f"{out.path.name}: no closing magic after the footer")
            summary_start = _U64.unpack_from(buf, pos + 9)[0]
            chunks = {r.start for r in out.records if r.chunk is not None}
            loose = any(r.op == OP_MESSAGE for r in out.records)
            out.indexed = (
                bool(summary_start)
                and stats
                and chunk_starts == chunks
                and not loose
                and all(r.chunk.indexed for r in out.records if r.chunk is not None)
            )
            return
        if op == OP_SCHEMA:
            s = parse_schema(buf, pos + 9, end)
            out.schemas.setdefault(s.id, s)
        elif op == OP_CHANNEL:
            c = parse_channel(buf, pos + 9, end)
            out.channels.setdefault(c.id, c)
        elif op == OP_CHUNK_INDEX and end - pos >= 9 + 24:
            chunk_starts.add(_U64.unpack_from(buf, pos + 9 + 16)[0])
        elif op == OP_STATISTICS:
            stats = True
        pos = end
    out.problems.append(f"{out.path.name}: ends inside its summary, without a footer")


def iter_map_messages(m: McapMap):
    """The kept messages of a mapped file, in file order: (channel id, log time, data)."""
    if not m.is_mcap:
        return
    with (
        open(m.path, "rb") as handle,
        mmap.mmap(handle.fileno(), 0, access=mmap.ACCESS_READ) as buf,
    ):
        for r in m.records:
            if r.chunk is not None:
                data = _chunk_data(buf, r.chunk)
                try:
                    for op, s, e in r.chunk.records:
                        if op == OP_MESSAGE:
                            yield _message(data, s, e)
                finally:
                    if isinstance(data, memoryview):
                        data.release()  # (the map cannot close while a view of it is exported)
                    del data
            elif r.op == OP_MESSAGE:
                yield _message(buf, r.start, r.end)


def _message(data, start: int, end: int) -> tuple[int, int, bytes]:
    return (
        _U16.unpack_from(data, start + 9)[0],
        _U64.unpack_from(data, start + 15)[0],
        bytes(data[start + 31 : end]),
    )


def describe_damage(m: McapMap) -> list[str]:
    """One phrase per damaged range ('bytes A-B (N KiB) of F unreadable' / 'a torn tail ...')."""
    out = []
    for a, b in m.damage:
        what = f"{m.path.name}: bytes {a}-{b} ({_size(b - a)})"
        if m.torn_at is not None and b == m.size and a >= m.torn_at:
            out.append(f"{what} are a record cut off by the end of the file")
        else:
            out.append(f"{what} unreadable")
    return out


def _size(n: int) -> str:
    return (
        f"{n} bytes"
        if n < 10_000
        else f"{n / 1024:.0f} KiB"
        if n < 10_000_000
        else f"{n / 2**20:.0f} MiB"
    )
